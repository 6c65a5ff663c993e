"""G_EA, the explorable-area heuristic: which of 9 directions are free for 3 m (or, where
none is, for 1.5 m), from one depth image alone, and where the unexplored node of a free
direction goes (`FRONTIER_DISTANCE` ahead along the free ray of its 15-degree sector nearest
its centre). The agent and graph building on passive videos both use this module, so that,
with the same `ExplorableAreaConfig`, the frontier a G_D is trained on is the one it is
asked about.

The depth image is back-projected to points, points between ``min_height`` and
``max_height`` above the floor are counted into a top-down grid in the body frame (as the
paper and Active Neural SLAM do), and each direction is blocked when any occupied cell lies
within ``clearance`` of its ray before ``distance``. The agent uses this to add unexplored
nodes; graph building uses the very same function on passive videos. Back-projection and
point counting are shared with G_LP's local map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Optional

import numpy as np

from nrns.errors import ConfigError
from nrns.geometry import Pose2, compose

DIRECTIONS_DEG = (0.0, 15.0, -15.0, 30.0, -30.0, 45.0, -45.0, 60.0, -60.0)
FRONTIER_DISTANCE = 1.0  # metres from a node to the unexplored node of a free direction
SECTOR_DEG = 15.0  # each direction stands for the 15 degrees around it


def sector_bearings(rays: int) -> np.ndarray:
    """(directions, rays) bearings in degrees that G_EA tests: ``rays`` spread evenly over
    each direction's sector, the direction's own ray first, then outward (``rays`` 1: the
    paper's one ray per direction). Finer rays find a corridor narrower than the spacing of
    the directions at a metre (0.26 m): the agent turns in 15-degree steps, so without them
    it only ever tests the same bearings (docs/results.md, twenty-first pass)."""
    spacing = SECTOR_DEG / rays
    offsets = sorted((k * spacing for k in range(-(rays // 2), rays // 2 + 1)), key=abs)
    return np.array(DIRECTIONS_DEG)[:, None] + np.array(offsets)[None, :]


def check_sector_rays(rays: int, key: str) -> None:
    if rays < 1 or rays % 2 == 0:
        raise ConfigError(f"{key} is {rays}, expected an odd number of at least 1 (the direction's own ray first)")


def first_free_bearings(free: np.ndarray, bearings: np.ndarray) -> np.ndarray:
    """Radians: per direction with a free ray (``free``, like ``bearings``: directions x
    rays) the first of them."""
    rows = np.flatnonzero(free.any(axis=1))
    return np.radians(bearings[rows, np.argmax(free[rows], axis=1)])


def frontier_spot(origin: Pose2, bearing: float) -> Pose2:
    """Where the unexplored node of direction ``bearing`` (radians, left positive) seen from
    ``origin`` goes, facing that way."""
    return compose(origin, Pose2(FRONTIER_DISTANCE * math.cos(bearing), FRONTIER_DISTANCE * math.sin(bearing), bearing))


@dataclass(frozen=True)
class ExplorableAreaConfig:
    """Parameters of G_EA.

    Args:
        distance: metres of free space a direction needs.
        fallback_distance: where no direction has ``distance`` free, the directions with
            this much (None: none then, the paper's rule). Small rooms and doorways seldom
            show 3 m of free floor, and without a frontier there the agent cannot go on.
        clearance: half-width of the corridor tested along each direction: less than the
            agent's radius (0.18 m), as walls back-projected from depth come out thicker
            than they are and a doorway between two directions showed through neither; G_LP
            tells whether the agent gets through (docs/results.md, eighteenth pass).
        min_height: points lower than this are floor.
        max_height: points higher than this (ceiling, door lintels) do not block.
        cell_size: metres per cell of the top-down map.
        min_points: points a cell needs to count as an obstacle (rejects stray pixels).
        pixel_stride: use every n-th pixel row and column.
        sector_rays: rays tested per direction, over its 15-degree sector (odd; 1: the
            paper's single ray); a direction is free when one of them is, and its node goes
            along the free one nearest the direction (`sector_bearings`).
    """

    distance: float = 3.0
    fallback_distance: Optional[float] = 1.5
    clearance: float = 0.12
    min_height: float = 0.1
    max_height: float = 1.6
    cell_size: float = 0.05
    min_points: int = 2
    pixel_stride: int = 2
    sector_rays: int = 1

    def __post_init__(self) -> None:
        check_sector_rays(self.sector_rays, "explorable_area.sector_rays")


def back_project(depth: np.ndarray, hfov_deg: float, sensor_height: float, stride: int = 1) -> np.ndarray:
    """(N, 3) body-frame points ``(forward, left, height above floor)`` of valid depth pixels."""
    depth = np.asarray(depth, dtype=np.float32)[::stride, ::stride]
    rows, cols = depth.shape
    height, width = rows * stride, cols * stride
    focal = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    u = (np.arange(cols) * stride + 0.5 * stride) - width / 2.0
    v = (np.arange(rows) * stride + 0.5 * stride) - height / 2.0
    valid = np.isfinite(depth) & (depth > 0)
    z = depth[valid]
    vv, uu = np.nonzero(valid)
    left = -u[uu] / focal * z
    up = -v[vv] / focal * z
    return np.stack([z, left, sensor_height + up], axis=1)


def add_counts(counts: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> None:
    """Add one to ``counts[row, col]`` per (row, col) pair, repeats included, in place (a
    bincount: about 15x faster than ``np.add.at`` for the few thousand points of a depth
    image)."""
    counts += (
        np.bincount(rows * counts.shape[1] + cols, minlength=counts.size).reshape(counts.shape).astype(counts.dtype)
    )


def top_down_map(points: np.ndarray, config: ExplorableAreaConfig) -> np.ndarray:
    """Obstacle counts in a body-frame grid: rows along ``+x`` (forward) from 0, columns
    along ``+y`` (left) centred on the agent, ``config.cell_size`` metres per cell."""
    reach = config.distance + config.clearance
    cells = int(math.ceil(reach / config.cell_size))
    counts = np.zeros((cells, 2 * cells), dtype=np.int32)
    obstacle = (points[:, 2] > config.min_height) & (points[:, 2] < config.max_height)
    pts = points[obstacle]
    rows = np.floor(pts[:, 0] / config.cell_size).astype(int)
    cols = np.floor(pts[:, 1] / config.cell_size).astype(int) + cells
    inside = (rows >= 0) & (rows < counts.shape[0]) & (cols >= 0) & (cols < counts.shape[1])
    add_counts(counts, rows[inside], cols[inside])
    return counts


@lru_cache(maxsize=8)
def _corridor_masks(
    shape: tuple[int, int], cell_size: float, distance: float, clearance: float, directions: tuple[float, ...]
) -> np.ndarray:
    """(directions, rows, cols): cells within ``clearance`` of each ray, up to ``distance``."""
    rows, cols = shape
    x = (np.arange(rows) + 0.5) * cell_size
    y = (np.arange(cols) + 0.5) * cell_size - cols * cell_size / 2
    xx, yy = np.meshgrid(x, y, indexing="ij")
    masks = []
    for angle in directions:
        ux, uy = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        along = xx * ux + yy * uy
        across = np.abs(-xx * uy + yy * ux)
        masks.append((along > 0) & (along < distance) & (across < clearance))
    return np.stack(masks)


def free_directions(
    depth: np.ndarray, hfov_deg: float, sensor_height: float, config: ExplorableAreaConfig = ExplorableAreaConfig()
) -> np.ndarray:
    """Angles (radians, left positive), one per direction of [0, +-15, +-30, +-45, +-60]
    degrees with a ray of ``config.distance`` metres of free space in its sector (or, where
    there are none, of ``config.fallback_distance``), judged from the depth image."""
    points = back_project(depth, hfov_deg, sensor_height, config.pixel_stride)
    counts = top_down_map(points, config)
    occupied = counts >= config.min_points
    bearings = sector_bearings(config.sector_rays)
    free = np.zeros(bearings.shape, dtype=bool)
    for distance in (config.distance, config.fallback_distance):
        if distance is None:
            break
        masks = _corridor_masks(counts.shape, config.cell_size, distance, config.clearance, tuple(bearings.ravel()))
        free = ~(masks & occupied[None]).any(axis=(1, 2)).reshape(bearings.shape)
        if free.any():
            break
    return first_free_bearings(free, bearings)
