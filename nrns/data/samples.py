"""Training samples cut from video graphs, for G_D and for G_T.

G_D: the agent has walked the video from frame ``start`` to frame ``t``. Its sub-graph
holds the explored nodes visited in between (with their features) and their frontier: the
unexplored nodes G_EA added to them (``spots``, the only frontier an agent has) and, with
``frontier="all"``, also the explored nodes not visited next to them, all with zero
features (the agent has not seen them). The goal is an explored node; the targets are the
frontier nodes' distances to it along the trajectory.

G_T: pairs (current view, goal view) of one video, labelled by a `SightRule` (the authors'
tiers of distance, heading difference and straightness); the views are frames (features of
single frames, as the agent has) or explored graph nodes. Targets: the switch, and the
goal's distance and bearing from the current view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from nrns.data.graphs import VideoGraph
from nrns.geometry import pairwise_polar


@dataclass
class DistanceSample:
    x: np.ndarray  # (n, 512) float32; zeros on frontier nodes
    edge_index: np.ndarray  # (2, e) int64, local node numbers
    edge_attr: np.ndarray  # (e, 16) float32
    goal: np.ndarray  # (512,) float32
    frontier: np.ndarray  # (n,) bool
    spot: np.ndarray  # (n,) bool: a frontier node G_EA added (not an explored node not yet visited)
    distance: np.ndarray  # (n,) float32 metres to the goal (meaningful on the frontier)


GOALS = ("any", "unseen")
GOAL_FRAMES = ("node", "member")


def other_member_frame(graph: VideoGraph, goal: int, rng: np.random.Generator) -> int:
    """A frame of explored node ``goal``'s cluster other than its exemplar (the exemplar
    when it is the only one): an agent's goal image is never one of the frames its map
    holds, only near one."""
    members = np.nonzero(graph.cluster_of_frame == goal)[0]
    others = members[members != graph.frame[goal]]
    return int(rng.choice(others)) if len(others) else int(graph.frame[goal])


def distance_candidates(graph: VideoGraph, goals: str = "any") -> list[tuple[int, int, int]]:
    """Every (frame start, frame t, goal node) a G_D sample can be cut at, t where the walk
    enters a new explored node. ``any`` (the authors' samples): the walk from the video's
    start, the goal any explored node other than the current one, so half the goals are
    already in the sub-graph and the others lie ahead, where the walk goes on. ``unseen``:
    the walk from where it enters one explored node to t, the goal any explored node it is
    never in, before it or after it along the video. An agent's goal is one it has not seen
    (or G_T would have fired), and with goals on both sides of the walk only the goal image
    tells which frontier leads to it (trained on ``any``, G_D keeps two thirds of its
    margin over chance when given another graph's goal: docs/results.md)."""
    explored = np.nonzero(graph.explored)[0]
    candidates = []
    if goals == "any":
        for current in explored:
            t = int(graph.first_frame[current])
            candidates += [(0, t, int(goal)) for goal in explored if goal != current]
        return candidates
    entries = sorted(int(graph.first_frame[n]) for n in explored)
    for i, start in enumerate(entries):
        for t in entries[i:]:
            inside = set(np.unique(graph.cluster_of_frame[start : t + 1]).tolist())
            candidates += [(start, t, int(goal)) for goal in explored if int(goal) not in inside]
    return candidates


FRONTIERS = ("spots", "all")


def observed_nodes(graph: VideoGraph, start: int, t: int, frontier: str = "spots"):
    """Masks over the graph's nodes of what the walk from frame ``start`` to ``t`` has seen:
    (visited explored nodes, spots added from them, the frontier)."""
    visited = np.zeros(graph.nodes, dtype=bool)
    visited[graph.cluster_of_frame[start : t + 1]] = True
    src, dst = graph.edge_index
    spots = ~graph.explored & (graph.parent >= 0) & visited[graph.parent]  # a spot added from a visited node
    on_frontier = spots.copy()
    if frontier == "all" or graph.explored.all():  # a video without depth: its spots merged
        touches = np.zeros(graph.nodes, dtype=bool)
        touches[dst[visited[src]]] = True
        on_frontier |= graph.explored & ~visited & touches
    return visited, spots, on_frontier


def distance_sample(
    graph: VideoGraph,
    t: int,
    goal: int,
    frontier: str = "spots",
    features: np.ndarray | None = None,
    start: int = 0,
    goal_feature: np.ndarray | None = None,
) -> DistanceSample | None:
    """The sub-graph observed from frame ``start`` to frame ``t`` with goal node ``goal``;
    None without frontier. ``features`` replaces the graph's node features (explored nodes'
    rows); ``goal_feature`` the goal node's own as the goal image's."""
    visited, spots, on_frontier = observed_nodes(graph, start, t, frontier)
    if not on_frontier.any():
        return None
    src, dst = graph.edge_index
    keep = visited | on_frontier
    local = -np.ones(graph.nodes, dtype=np.int64)
    local[keep] = np.arange(keep.sum())
    inside = keep[src] & keep[dst]
    node_features = graph.feature if features is None else features
    x = node_features[keep].copy()
    x[on_frontier[keep]] = 0.0
    return DistanceSample(
        x=x.astype(np.float32),
        edge_index=np.stack([local[src[inside]], local[dst[inside]]]),
        edge_attr=graph.edge_attr[inside].astype(np.float32),
        goal=(node_features[goal] if goal_feature is None else goal_feature).astype(np.float32),
        frontier=on_frontier[keep],
        spot=spots[keep],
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


@dataclass(frozen=True)
class SightRule:
    """When a goal image counts as in sight from a current one: the goal's position within
    one tier's metres, the two views' headings within its degrees, and the walk between
    them along the video at most its straightness times the straight line (the authors'
    rule: nothing hides a goal walked to in a straight line); and the goal inside the field
    of view. Pairs within a tier but outside the view are left out (the views overlap but
    the goal is behind), unless the goal is farther than ``behind_negatives_beyond``
    metres: then they are negatives, for the view a metre or two past the goal camera,
    facing as it did, looks like the goal image (closer up), and an agent never taught
    otherwise stops there. Every other pair within ``negative_within`` metres along the
    video is a negative. ``tiers: [[2.0, 180.0, 1000.0]]`` is close to the older rule (within
    2 m in view, any heading, any walk; the older one also left out in-view pairs 2-3 m
    away, and counted pairs behind and pairs farther along the video as negatives).

    Args:
        tiers: (metres, degrees, straightness) of each tier.
        negative_within: metres along the video within which pairs are negatives.
        hfov_deg: the camera's horizontal field of view.
        behind_negatives_beyond: metres beyond which a pair within a tier with the goal
            outside the view is a negative (None: all such pairs are left out, the
            authors' rule). Success counts within 1 m.
    """

    tiers: tuple[tuple[float, float, float], ...] = ((1.0, 60.0, 1.1), (2.25, 45.0, 1.01), (3.5, 25.0, 1.001))
    negative_within: float = 10.0
    hfov_deg: float = 120.0
    behind_negatives_beyond: Optional[float] = None


@dataclass
class SightPairs:
    """Labelled (current, goal) pairs of one video, as indices into its views."""

    current: np.ndarray  # (P,) int64
    goal: np.ndarray  # (P,) int64
    switch: np.ndarray  # (P,) float32, 1 in sight
    distance: np.ndarray  # (P,) float32 metres from the current view
    bearing: np.ndarray  # (P,) float32 radians, left positive
    in_view: np.ndarray  # (P,) bool: the goal's position inside the field of view


def sight_pairs(poses: np.ndarray, along: np.ndarray, rule: SightRule = SightRule()) -> SightPairs:
    """Every labelled ordered pair of distinct views with planar ``poses`` (n, 3) and
    metres ``along`` (n, n) the video between them (`SightRule`)."""
    rho, phi, turn = pairwise_polar(poses)
    straightness = along / np.maximum(rho, 1e-5)
    tiered = np.zeros(rho.shape, dtype=bool)
    for metres, degrees, bound in rule.tiers:
        tiered |= (rho <= metres) & (turn <= math.radians(degrees)) & (straightness <= bound)
    in_view = np.abs(phi) <= math.radians(rule.hfov_deg) / 2
    positive = tiered & in_view
    negative = ~tiered & (along <= rule.negative_within)
    if rule.behind_negatives_beyond is not None:
        negative |= tiered & ~in_view & (rho > rule.behind_negatives_beyond)
    labelled = (positive | negative) & ~np.eye(len(poses), dtype=bool)
    a, b = np.nonzero(labelled)
    return SightPairs(
        current=a,
        goal=b,
        switch=positive[a, b].astype(np.float32),
        distance=rho[a, b].astype(np.float32),
        bearing=phi[a, b].astype(np.float32),
        in_view=in_view[a, b],
    )


def along_video(odometry: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """(F, F) metres walked between every two of ``frames`` of a video, from its odometry."""
    steps = np.linalg.norm(np.diff(np.asarray(odometry)[:, :2], axis=0), axis=1)
    walked = np.concatenate([[0.0], np.cumsum(steps)])[frames]
    return np.abs(walked[:, None] - walked[None])
