"""The three swappable modules of the NRNS agent, each learned or a ground-truth oracle.

- explorable area (G_EA): which directions to add unexplored nodes in;
- target (G_T): is the goal in sight, and where;
- distance (G_D): how far each unexplored node is from the goal.

Learned modules see only what the agent sees (depth, features, its pose estimate). Oracles
are separate classes that get a `GroundTruth` handle; they are chosen by name in the agent
config (`EXPLORABLE`, `TARGET`, `DISTANCE` registries), and nothing else gets that handle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nrns.agent.explorable import DIRECTIONS_DEG, ExplorableAreaConfig, free_directions
from nrns.agent.topomap import TopologicalMap
from nrns.geometry import Pose2, compose, relative_pose
from nrns.sim.protocol import Observation, Simulator


@dataclass
class GroundTruth:
    """What oracles may read: the simulator's ground truth for one episode. The agent's
    pose estimates are relative to ``start`` (the true start pose)."""

    sim: Simulator
    start: Pose2
    goal: Pose2

    def to_world(self, odometry_pose: Pose2) -> Pose2:
        return compose(self.start, odometry_pose)


# ------------------------------------------------------------------------ explorable


class DepthExplorableArea:
    """G_EA from the depth image (`nrns.agent.explorable`)."""

    def __init__(self, hfov_deg: float, sensor_height: float, config: ExplorableAreaConfig = ExplorableAreaConfig(), frontier_distance: float = 1.0, truth: GroundTruth | None = None):
        self.hfov_deg, self.sensor_height, self.config = hfov_deg, sensor_height, config

    def __call__(self, observation: Observation) -> np.ndarray:
        return free_directions(observation.depth, self.hfov_deg, self.sensor_height, self.config)


class OracleExplorableArea:
    """G_EA from the world's navigation map: a direction is explorable when the spot where
    its unexplored node would go (``frontier_distance`` ahead of the true pose) is
    navigable and at most ``detour`` times that far to walk to."""

    def __init__(self, hfov_deg: float, sensor_height: float, config: ExplorableAreaConfig = ExplorableAreaConfig(), frontier_distance: float = 1.0, truth: GroundTruth | None = None, detour: float = 1.5):
        if truth is None:
            raise ValueError("the explorable-area oracle needs ground truth")
        self.truth, self.reach, self.detour = truth, frontier_distance, detour

    def __call__(self, observation: Observation) -> np.ndarray:
        sim = self.truth.sim
        pose = sim.true_pose
        free = []
        for angle in np.radians(DIRECTIONS_DEG):
            spot = compose(pose, Pose2(self.reach * math.cos(angle), self.reach * math.sin(angle), 0.0)).xy
            if sim.is_navigable(spot) and sim.geodesic_distance(spot, pose.xy) <= self.detour * self.reach:
                free.append(angle)
        return np.array(free)


# ---------------------------------------------------------------------------- target


@dataclass
class TargetEstimate:
    switch: float  # probability that the goal is in sight
    distance: float  # metres from the current pose
    bearing: float  # radians, left positive


class LearnedTarget:
    """G_T on (current feature, goal feature)."""

    def __init__(self, checkpoint: Path | None, truth: GroundTruth | None = None):
        import torch

        from nrns.models.checkpoints import load_network
        from nrns.models.target import TargetNetwork

        self.network = load_network(TargetNetwork, checkpoint, "a learned G_T needs agent.target_checkpoint")
        self._torch = torch

    def __call__(self, current_feature: np.ndarray, goal_feature: np.ndarray, observation: Observation) -> TargetEstimate:
        torch = self._torch
        with torch.inference_mode():
            out = self.network(torch.as_tensor(current_feature)[None], torch.as_tensor(goal_feature)[None])
        return TargetEstimate(float(torch.sigmoid(out["switch_logit"])[0]), float(out["distance"][0]), float(out["bearing"][0]))


class OracleTarget:
    """G_T from the true goal: in sight when within ``sight_distance``, inside the field of
    view and not hidden behind anything the camera sees; distance and bearing are the true
    ones."""

    def __init__(self, checkpoint: Path | None = None, truth: GroundTruth | None = None, sight_distance: float = 2.0, hfov_deg: float = 120.0):
        if truth is None:
            raise ValueError("the target oracle needs ground truth")
        self.truth, self.sight_distance, self.half_fov = truth, sight_distance, math.radians(hfov_deg) / 2

    def __call__(self, current_feature, goal_feature, observation) -> TargetEstimate:
        pose = self.truth.sim.true_pose
        rel = relative_pose(pose, self.truth.goal)
        distance, bearing = math.hypot(rel.x, rel.y), math.atan2(rel.y, rel.x)
        visible = distance <= self.sight_distance and abs(bearing) <= self.half_fov and self._unblocked(observation.depth, distance, bearing)
        return TargetEstimate(1.0 if visible else 0.0, distance, bearing)

    def _unblocked(self, depth: np.ndarray, distance: float, bearing: float, tolerance: float = 0.25) -> bool:
        """Whether nothing stands between the camera and the goal place: the depth image's
        middle row, in the goal's column, reaches at least as far as the goal."""
        rows, cols = depth.shape
        focal = (cols / 2) / math.tan(self.half_fov)
        col = int(np.clip(math.floor(cols / 2 - focal * math.tan(bearing)), 0, cols - 1))
        return bool(depth[rows // 2, col] >= distance * math.cos(bearing) - tolerance)


# -------------------------------------------------------------------------- distance


class LearnedDistance:
    """G_D on the topological map and the goal feature: metres per node."""

    def __init__(self, checkpoint: Path | None, truth: GroundTruth | None = None, seed: int = 0, distance_cap: float = 7.5):
        import torch

        from nrns.models.checkpoints import load_network
        from nrns.models.distance import DistanceNetwork

        self.network = load_network(DistanceNetwork, checkpoint, "a learned G_D needs agent.distance_checkpoint")
        self.cap = distance_cap
        self._torch = torch

    def __call__(self, topomap: TopologicalMap, goal_feature: np.ndarray) -> np.ndarray:
        from nrns.models.distance import label_to_distance

        torch = self._torch
        arrays = topomap.graph_arrays()
        with torch.inference_mode():
            label = self.network(
                torch.from_numpy(arrays["x"]),
                torch.from_numpy(arrays["edge_index"]),
                torch.from_numpy(arrays["edge_attr"]),
                torch.as_tensor(goal_feature)[None],
                torch.zeros(len(topomap), dtype=torch.long),
            )
        return label_to_distance(label, self.cap).numpy()


class OracleDistance:
    """G_D from true geodesic distances of the nodes' (estimated) positions to the goal."""

    def __init__(self, checkpoint: Path | None = None, truth: GroundTruth | None = None, seed: int = 0):
        if truth is None:
            raise ValueError("the distance oracle needs ground truth")
        self.truth = truth

    def __call__(self, topomap: TopologicalMap, goal_feature: np.ndarray) -> np.ndarray:
        distances = []
        for node in topomap.nodes:
            world = self.truth.to_world(node.pose)
            d = self.truth.sim.geodesic_distance(world.xy, self.truth.goal.xy) if self.truth.sim.is_navigable(world.xy) else math.inf
            distances.append(d)
        return np.array(distances)


class RandomDistance:
    """The random-frontier baseline: a random score per node, so a random unexplored node
    becomes the sub-goal (seeded per episode)."""

    def __init__(self, checkpoint: Path | None = None, truth: GroundTruth | None = None, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def __call__(self, topomap: TopologicalMap, goal_feature: np.ndarray) -> np.ndarray:
        return self.rng.uniform(0.0, 100.0, size=len(topomap))


EXPLORABLE = {"learned": DepthExplorableArea, "oracle": OracleExplorableArea}
TARGET = {"learned": LearnedTarget, "oracle": OracleTarget}
DISTANCE = {"learned": LearnedDistance, "oracle": OracleDistance, "random": RandomDistance}
