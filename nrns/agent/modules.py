"""The three swappable modules of the NRNS agent, each learned or a ground-truth oracle.

- explorable area (G_EA): which directions to add unexplored nodes in;
- target (G_T): is the goal in sight, and where;
- distance (G_D): how far each unexplored node is from the goal.

Each module is a typed config of its own, chosen in the agent config with jsonargparse's
``class_path`` (``--agent.target=OracleTarget --agent.target.sight_distance=3``), as the
trainer's models are. `build` makes the module for one episode from a `ModuleContext`.
Learned modules see only what the agent sees (depth, features, its pose estimate); oracles
read the `GroundTruth` of the context, and nothing else gets it. `check` reads every file a
module needs before any episode runs, so a bad checkpoint is found before workers start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, ClassVar, Optional

import numpy as np

from nrns.agent.topomap import TopologicalMap
from nrns.config import Configurable
from nrns.explorable import (
    FRONTIER_DISTANCE,
    ExplorableAreaConfig,
    check_sector_rays,
    free_directions,
    frontier_spot,
    sector_bearings,
)
from nrns.geometry import Pose2, compose, relative_pose
from nrns.sim.config import CameraConfig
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


@dataclass(frozen=True)
class ModuleContext:
    """What a module is built with for one episode: the camera, the episode's ground truth
    (only for agents with oracles) and its seed."""

    camera: CameraConfig
    truth: GroundTruth | None = None
    seed: int = 0


class Module(Configurable):
    """A module's config. ``kind`` (``learned``, ``oracle`` or ``random``) labels result
    tables; ``needs_truth`` and ``needs_features`` say what the agent must provide."""

    kind: ClassVar[str]
    needs_truth: ClassVar[bool] = False
    needs_features: ClassVar[bool] = False

    def checkpoints(self) -> dict[str, Path | None]:
        """Files the module reads, by init argument name."""
        return {}

    def check(self, key: str) -> None:
        """Read every file the module needs; errors name ``key`` (where the config gives it)."""

    def _truth(self, context: ModuleContext) -> GroundTruth:
        if context.truth is None:
            raise ValueError(f"{type(self).__name__} is an oracle and needs the episode's ground truth")
        return context.truth


class ExplorableModule(Module):
    """G_EA: ``build(context)(observation)`` gives the free bearings (radians, left positive)."""

    def build(self, context: ModuleContext) -> Callable[[Observation], np.ndarray]:
        raise NotImplementedError


class TargetModule(Module):
    """G_T: ``build(context)(current_feature, goal_feature, observation)`` gives a
    `TargetEstimate`."""

    def build(
        self, context: ModuleContext
    ) -> Callable[[np.ndarray | None, np.ndarray | None, Observation], "TargetEstimate"]:
        raise NotImplementedError


class DistanceModule(Module):
    """G_D: ``build(context)(topomap, goal_feature)`` gives metres to the goal per node."""

    def build(self, context: ModuleContext) -> Callable[[TopologicalMap, np.ndarray | None], np.ndarray]:
        raise NotImplementedError


class LearnedModule(Module):
    """A module running a network trained by ``nrns train fit`` (its ``network.pt``)."""

    kind = "learned"
    needs_features = True

    def __init__(self, checkpoint: Optional[Path] = None):
        self.checkpoint = checkpoint

    def checkpoints(self) -> dict[str, Path | None]:
        return {"checkpoint": self.checkpoint}

    def network_class(self):
        raise NotImplementedError

    def network(self, key: str | None = None):
        from nrns.models.checkpoints import load_network

        return load_network(self.network_class(), self.checkpoint, key or f"{type(self).__name__}.checkpoint")

    def check(self, key: str) -> None:
        self.network(f"{key}.checkpoint")


# ------------------------------------------------------------------------ explorable


class DepthExplorableArea(ExplorableModule):
    """G_EA from the depth image (`nrns.explorable`).

    Args:
        area: the heuristic's settings.
    """

    kind = "learned"

    def __init__(self, area: ExplorableAreaConfig = ExplorableAreaConfig()):
        self.area = area

    def build(self, context: ModuleContext) -> Callable[[Observation], np.ndarray]:
        camera = context.camera
        return lambda observation: free_directions(observation.depth, camera.hfov_deg, camera.sensor_height, self.area)


class OracleExplorableArea(ExplorableModule):
    """G_EA from the world's navigation map: a direction is explorable when the spot where
    the unexplored node of a ray in its sector would go is navigable and at most ``detour``
    times as far to walk to as it is away; the node goes along the first such ray.

    Args:
        detour: walking distance to the spot over its straight-line distance, at most.
        sector_rays: rays tested per direction, as `ExplorableAreaConfig.sector_rays`.
    """

    kind = "oracle"
    needs_truth = True

    def __init__(self, detour: float = 1.5, sector_rays: int = 1):
        check_sector_rays(sector_rays, "explorable.init_args.sector_rays")
        self.detour = detour
        self.sector_rays = sector_rays

    def build(self, context: ModuleContext) -> Callable[[Observation], np.ndarray]:
        sim = self._truth(context).sim
        bearings = sector_bearings(self.sector_rays)

        def reachable(pose: Pose2, bearing_deg: float) -> bool:
            spot = frontier_spot(pose, math.radians(bearing_deg))
            return sim.is_navigable(spot.xy) and (
                sim.geodesic_distance(spot.xy, pose.xy) <= self.detour * FRONTIER_DISTANCE
            )

        def explorable(observation: Observation) -> np.ndarray:
            pose = sim.true_pose
            first = (next((b for b in rays if reachable(pose, b)), None) for rays in bearings)
            return np.radians([b for b in first if b is not None])

        return explorable


# ---------------------------------------------------------------------------- target


@dataclass
class TargetEstimate:
    switch: float  # probability that the goal is in sight
    distance: float  # metres from the current pose
    bearing: float  # radians, left positive


class LearnedTarget(LearnedModule, TargetModule):
    """G_T on (current feature, goal feature).

    Args:
        checkpoint: network.pt of a trained G_T (conf/train/target.yaml).
    """

    def network_class(self):
        from nrns.models.target import TargetNetwork

        return TargetNetwork

    def build(self, context: ModuleContext):
        import torch

        network = self.network()

        def target(current_feature, goal_feature, observation) -> TargetEstimate:
            with torch.inference_mode():
                out = network(torch.as_tensor(current_feature)[None], torch.as_tensor(goal_feature)[None])
            return TargetEstimate(
                float(torch.sigmoid(out["switch_logit"])[0]), float(out["distance"][0]), float(out["bearing"][0])
            )

        return target


def goal_unblocked(
    depth: np.ndarray, hfov_deg: float, distance: float, bearing: float, tolerance: float = 0.25
) -> bool:
    """Whether nothing stands between the camera and a place ``distance`` metres away at
    ``bearing``: the depth image's middle row, in that place's column, reaches as far."""
    rows, cols = depth.shape
    focal = (cols / 2) / math.tan(math.radians(hfov_deg) / 2)
    col = int(np.clip(math.floor(cols / 2 - focal * math.tan(bearing)), 0, cols - 1))
    return bool(depth[rows // 2, col] >= distance * math.cos(bearing) - tolerance)


class OracleTarget(TargetModule):
    """G_T from the true goal: in sight when within ``sight_distance``, inside the camera's
    field of view and not hidden behind anything the camera sees; distance and bearing are
    the true ones.

    Args:
        sight_distance: metres within which the goal counts as in sight.
    """

    kind = "oracle"
    needs_truth = True

    def __init__(self, sight_distance: float = 2.0):
        self.sight_distance = sight_distance

    def build(self, context: ModuleContext):
        truth, hfov_deg = self._truth(context), context.camera.hfov_deg

        def target(current_feature, goal_feature, observation) -> TargetEstimate:
            rel = relative_pose(truth.sim.true_pose, truth.goal)
            distance, bearing = math.hypot(rel.x, rel.y), math.atan2(rel.y, rel.x)
            visible = (
                distance <= self.sight_distance
                and abs(bearing) <= math.radians(hfov_deg) / 2
                and goal_unblocked(observation.depth, hfov_deg, distance, bearing)
            )
            return TargetEstimate(1.0 if visible else 0.0, distance, bearing)

        return target


# -------------------------------------------------------------------------- distance


class LearnedDistance(LearnedModule, DistanceModule):
    """G_D on the topological map and the goal feature: metres per node.

    Args:
        checkpoint: network.pt of a trained G_D (conf/train/distance.yaml); it carries its
            size and the distance cap of its labels.
    """

    def network_class(self):
        from nrns.models.distance import DistanceNetwork

        return DistanceNetwork

    def build(self, context: ModuleContext):
        import torch

        from nrns.models.distance import label_to_distance

        network = self.network()

        def distance(topomap: TopologicalMap, goal_feature) -> np.ndarray:
            arrays = topomap.graph_arrays()
            with torch.inference_mode():
                label = network(
                    torch.from_numpy(arrays["x"]),
                    torch.from_numpy(arrays["edge_index"]),
                    torch.from_numpy(arrays["edge_attr"]),
                    torch.as_tensor(goal_feature)[None],
                    torch.zeros(len(topomap), dtype=torch.long),
                )
            return label_to_distance(label, network.distance_cap).numpy()

        return distance


class OracleDistance(DistanceModule):
    """G_D from true geodesic distances of the nodes' (estimated) positions to the goal."""

    kind = "oracle"
    needs_truth = True

    def build(self, context: ModuleContext):
        truth = self._truth(context)
        sim = truth.sim

        def distance(topomap: TopologicalMap, goal_feature) -> np.ndarray:
            spots = [truth.to_world(node.pose).xy for node in topomap.nodes]
            return np.array(
                [sim.geodesic_distance(xy, truth.goal.xy) if sim.is_navigable(xy) else math.inf for xy in spots]
            )

        return distance


class RandomDistance(DistanceModule):
    """The random-frontier baseline: a random score per node, so a random unexplored node
    becomes the sub-goal (seeded per episode)."""

    kind = "random"

    def build(self, context: ModuleContext):
        rng = np.random.default_rng(context.seed)
        return lambda topomap, goal_feature: rng.uniform(0.0, 100.0, size=len(topomap))
