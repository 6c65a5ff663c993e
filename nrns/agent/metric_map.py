"""The metric map of the BC w/ ResNet + Metric Map baseline: what the depth images of the
last few steps showed, around the agent, in its own frame.

The paper's baseline "keeps a metric map built from the depth images", encoded by a linear
layer. Here the map holds the depth points of the last ``window`` frames, placed with the
odometry and cut out as a square of ``size`` x ``size`` cells centred on the agent, in its
frame (rows run along its forward axis, columns along its left): one channel for obstacles
(points between ``min_height`` and ``max_height`` above the floor), one for floor seen. The
window bounds the cost and the map's size in episodes of any length. Training builds each
video frame's map from its own window (`video_maps`), so a segment's first maps also hold
frames from before the segment; an agent's map at an episode's first steps holds only the
steps so far.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from jsonargparse.typing import PositiveFloat, PositiveInt

from nrns.explorable import back_project
from nrns.geometry import Pose2, body_to_world, world_to_body

CHANNELS = 2  # obstacles, floor


@dataclass(frozen=True)
class MetricMapConfig:
    """The BC baseline's metric map.

    Args:
        size: cells along each side of the square around the agent.
        cell_size: metres per cell.
        window: the frames whose depth points the map holds (the current one and those before).
        pixel_stride: every this many depth pixels, each way, become a point.
        min_height: metres above the floor from which a point is an obstacle.
        max_height: metres above the floor up to which a point is an obstacle.
    """

    size: PositiveInt = 32
    cell_size: PositiveFloat = 0.2
    window: PositiveInt = 40
    pixel_stride: PositiveInt = 4
    min_height: PositiveFloat = 0.2
    max_height: PositiveFloat = 1.5


def frame_points(config: MetricMapConfig, depth: np.ndarray, hfov_deg: float, sensor_height: float) -> np.ndarray:
    """(N, 3) body-frame points of one depth image: forward, left, channel (0 obstacle, 1 floor)."""
    points = back_project(depth, hfov_deg, sensor_height, config.pixel_stride)
    height = points[:, 2]
    obstacle = (height > config.min_height) & (height < config.max_height)
    floor = height <= config.min_height
    keep = obstacle | floor
    return np.column_stack([points[keep, :2], floor[keep].astype(np.float64)])


def egocentric_grid(config: MetricMapConfig, points: np.ndarray, pose: Pose2) -> np.ndarray:
    """(2, size, size) float32 map of ``points`` (N, 3: x, y, channel, in the odometry frame)
    seen from ``pose``: 1 where a cell holds a point of that channel."""
    grid = np.zeros((CHANNELS, config.size, config.size), dtype=np.float32)
    if not len(points):
        return grid
    local = world_to_body(pose, points[:, :2])
    half = config.size * config.cell_size / 2.0
    rows = np.floor((local[:, 0] + half) / config.cell_size).astype(int)
    cols = np.floor((local[:, 1] + half) / config.cell_size).astype(int)
    inside = (rows >= 0) & (rows < config.size) & (cols >= 0) & (cols < config.size)
    grid[points[inside, 2].astype(int), rows[inside], cols[inside]] = 1.0
    return grid


class RecentMap:
    """The map of an agent as it moves: ``add`` each observation, ``grid`` for the map now."""

    def __init__(self, config: MetricMapConfig, hfov_deg: float, sensor_height: float):
        self.config = config
        self.hfov_deg = hfov_deg
        self.sensor_height = sensor_height
        self.frames: deque[np.ndarray] = deque(maxlen=config.window)

    def add(self, odometry: Pose2, depth: np.ndarray) -> None:
        points = frame_points(self.config, depth, self.hfov_deg, self.sensor_height)
        self.frames.append(np.column_stack([body_to_world(odometry, points[:, :2]), points[:, 2]]))

    def grid(self, odometry: Pose2) -> np.ndarray:
        points = np.concatenate(list(self.frames)) if self.frames else np.zeros((0, 3))
        return egocentric_grid(self.config, points, odometry)


def video_maps(config: MetricMapConfig, depth: np.ndarray, odometry: np.ndarray, hfov_deg: float, sensor_height: float):
    """(T, 2, size, size) uint8 maps of every frame of a video (depth (T, H, W), odometry
    (T, 3)), each from its window of frames, as the agent builds them."""
    recent = RecentMap(config, hfov_deg, sensor_height)
    maps = np.zeros((len(depth), CHANNELS, config.size, config.size), dtype=np.uint8)
    for t, (image, pose) in enumerate(zip(depth, odometry)):
        pose = Pose2(*pose)
        recent.add(pose, image)
        maps[t] = recent.grid(pose)
    return maps
