"""Training samples cut from video graphs, for G_D and for G_T.

G_D: the agent has walked the video up to frame ``t``. Its sub-graph holds the explored
nodes visited so far (with their features) and their frontier: the unexplored nodes G_EA
added to them and the not-yet-visited explored nodes next to them, both with zero features
(the agent has not seen them). The goal is an explored node; the targets are the frontier
nodes' distances to it along the trajectory.

G_T: pairs (current node, goal node) of explored nodes. The goal is "in sight" (positive)
when it lies within ``positive_distance`` and inside the camera's field of view from the
current node; pairs clearly out of sight are negatives; pairs in between are left out.
Targets: the switch, and the goal's distance and bearing from the current node.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nrns.data.graphs import VideoGraph
from nrns.geometry import Pose2, relative_pose


@dataclass
class DistanceSample:
    x: np.ndarray  # (n, 512) float32; zeros on frontier nodes
    edge_index: np.ndarray  # (2, e) int64, local node numbers
    edge_attr: np.ndarray  # (e, 16) float32
    goal: np.ndarray  # (512,) float32
    frontier: np.ndarray  # (n,) bool
    distance: np.ndarray  # (n,) float32 metres to the goal (meaningful on the frontier)


def distance_candidates(graph: VideoGraph) -> list[tuple[int, int]]:
    """Every (frame t, goal node) a G_D sample can be cut at: t where the walk enters a new
    explored node, goals any explored node other than the current one."""
    explored = np.nonzero(graph.explored)[0]
    candidates = []
    for current in explored:
        t = int(graph.first_frame[current])
        candidates += [(t, int(goal)) for goal in explored if goal != current]
    return candidates


def distance_sample(graph: VideoGraph, t: int, goal: int) -> DistanceSample | None:
    """The sub-graph observed at frame ``t`` with goal node ``goal``; None without frontier."""
    visited = graph.explored & (graph.first_frame >= 0) & (graph.first_frame <= t)
    src, dst = graph.edge_index
    touches = np.zeros(graph.nodes, dtype=bool)
    touches[dst[visited[src]]] = True
    unseen_explored = graph.explored & ~visited & touches
    frontier_unexplored = ~graph.explored & np.isin(graph.parent, np.nonzero(visited)[0])
    frontier = unseen_explored | frontier_unexplored
    if not frontier.any():
        return None
    keep = visited | frontier
    local = -np.ones(graph.nodes, dtype=np.int64)
    local[keep] = np.arange(keep.sum())
    inside = keep[src] & keep[dst]
    x = graph.feature[keep].copy()
    x[frontier[keep]] = 0.0
    return DistanceSample(
        x=x.astype(np.float32),
        edge_index=np.stack([local[src[inside]], local[dst[inside]]]),
        edge_attr=graph.edge_attr[inside].astype(np.float32),
        goal=graph.feature[goal].astype(np.float32),
        frontier=frontier[keep],
        distance=graph.distance[keep, goal].astype(np.float32),
    )


def sample_per_scene(candidates: dict[str, list], count: int, rng: np.random.Generator) -> list:
    """Up to ``count`` candidates of each scene, uniformly without replacement."""
    chosen = []
    for scene in sorted(candidates):
        items = candidates[scene]
        picks = rng.choice(len(items), size=min(count, len(items)), replace=False)
        chosen += [items[i] for i in sorted(picks)]
    return chosen


@dataclass
class TargetPair:
    current: np.ndarray  # (512,)
    goal: np.ndarray  # (512,)
    switch: float
    distance: float  # metres
    bearing: float  # radians, left positive


def target_pairs(
    graph: VideoGraph, positive_distance: float = 2.0, hfov_deg: float = 120.0, margin: float = 1.0
) -> list[TargetPair]:
    """All labelled (current, goal) pairs of explored nodes of one graph."""
    explored = np.nonzero(graph.explored)[0]
    half_fov = math.radians(hfov_deg) / 2
    pairs = []
    for a in explored:
        origin = Pose2.from_array(graph.pose[a])
        for b in explored:
            if a == b:
                continue
            rel = relative_pose(origin, Pose2.from_array(graph.pose[b]))
            rho, phi = math.hypot(rel.x, rel.y), math.atan2(rel.y, rel.x)
            if rho <= positive_distance and abs(phi) <= half_fov:
                switch = 1.0
            elif rho > positive_distance + margin or abs(phi) > half_fov + math.radians(15):
                switch = 0.0
            else:
                continue
            pairs.append(TargetPair(graph.feature[a], graph.feature[b], switch, rho, phi))
    return pairs
