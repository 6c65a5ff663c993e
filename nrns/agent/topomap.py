"""The agent's topological map: explored nodes (pose, feature), unexplored nodes (pose only),
edges between them, node merging, and travel cost over the graph.

Poses are the agent's own estimates (odometry), never ground truth. Unexplored nodes go
where G_EA puts them (`nrns.explorable.frontier_spot`), and the map turns into the arrays G_D
reads through the function passive-video graphs use (`nrns.data.graphs.graph_arrays`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from nrns.data.graphs import graph_arrays
from nrns.explorable import frontier_spot
from nrns.geometry import Pose2


@dataclass(frozen=True)
class MapConfig:
    """Merging thresholds of the topological map.

    Args:
        merge_distance: metres within which a new node is an existing one.
        merge_heading_deg: an explored node merges only with explored nodes facing within
            this many degrees (a place seen in another direction is another view).
    """

    merge_distance: float = 0.5
    merge_heading_deg: float = 45.0


@dataclass
class Node:
    pose: Pose2
    explored: bool
    feature: np.ndarray | None = None


@dataclass
class TopologicalMap:
    config: MapConfig = field(default_factory=MapConfig)
    nodes: list[Node] = field(default_factory=list)
    edges: set[tuple[int, int]] = field(default_factory=set)

    def __len__(self) -> int:
        return len(self.nodes)

    @property
    def explored(self) -> np.ndarray:
        return np.array([n.explored for n in self.nodes], dtype=bool)

    @property
    def positions(self) -> np.ndarray:
        return np.array([[n.pose.x, n.pose.y] for n in self.nodes]).reshape(-1, 2)

    def connect(self, a: int, b: int) -> None:
        if a != b:
            self.edges.add((min(a, b), max(a, b)))

    def _nearest(self, position: np.ndarray, candidates: np.ndarray) -> int | None:
        if not candidates.any():
            return None
        distance = np.linalg.norm(self.positions - position, axis=1)
        distance[~candidates] = np.inf
        index = int(np.argmin(distance))
        return index if distance[index] <= self.config.merge_distance else None

    def add_explored(self, pose: Pose2, feature: np.ndarray | None, previous: int | None = None) -> int:
        """Record the agent's current place. It merges into an explored node close by and
        facing alike, or turns an unexplored node close by into an explored one, or becomes
        a new node; ``previous`` (the node the agent came from) is connected to it."""
        node = None
        if len(self):
            headings = np.array([n.pose.heading for n in self.nodes])
            alike = self.explored & (
                np.abs(np.angle(np.exp(1j * (headings - pose.heading)))) <= math.radians(self.config.merge_heading_deg)
            )
            node = self._nearest(pose.xy, alike)
            if node is None:
                node = self._nearest(pose.xy, ~self.explored)
        if node is None:
            self.nodes.append(Node(pose, True, feature))
            node = len(self.nodes) - 1
        elif not self.nodes[node].explored:
            self.nodes[node] = Node(pose, True, feature)
        if previous is not None:
            self.connect(previous, node)
        return node

    def add_frontier(self, parent: int, bearing: float, seen_from: Pose2 | None = None) -> int:
        """An unexplored node where G_EA puts the one of ``bearing`` (radians, left
        positive) seen from the pose ``seen_from`` (default: the parent's; it differs when
        the agent's place merged into a node recorded facing elsewhere), linked to
        ``parent``, or only an edge to a node that is already there."""
        spot = frontier_spot(self.nodes[parent].pose if seen_from is None else seen_from, bearing)
        others = np.ones(len(self), dtype=bool)
        others[parent] = False
        node = self._nearest(spot.xy, others)
        if node is None:
            self.nodes.append(Node(spot, False))
            node = len(self.nodes) - 1
        self.connect(parent, node)
        return node

    def travel_costs(self, source: int) -> np.ndarray:
        """Shortest path length (metres, along edges) from ``source`` to every node; inf
        where unconnected."""
        if not self.edges:
            costs = np.full(len(self), np.inf)
            costs[source] = 0.0
            return costs
        return dijkstra(self._edge_lengths(sorted(self.edges)), directed=True, indices=source)

    def _edge_lengths(self, edges: list[tuple[int, int]]) -> csr_matrix:
        """The (N, N) sparse matrix of ``edges``' lengths in metres, both directions."""
        a, b = np.array(edges).T
        length = np.linalg.norm(self.positions[a] - self.positions[b], axis=1)
        both = (np.concatenate([length, length]), (np.concatenate([a, b]), np.concatenate([b, a])))
        return csr_matrix(both, shape=(len(self), len(self)))

    def route(self, source: int, target: int) -> list[int]:
        """The nodes after ``source`` on the shortest way to ``target`` along edges between
        explored nodes (the places the agent has been), or along any edges where those do
        not connect them; ``[target]`` where nothing does."""
        explored = self.explored
        for edges in ([e for e in sorted(self.edges) if explored[list(e)].all()], sorted(self.edges)):
            if not edges:
                continue
            _, previous = dijkstra(self._edge_lengths(edges), indices=source, return_predecessors=True)
            if previous[target] >= 0:
                path = [target]
                while path[-1] != source:
                    path.append(int(previous[path[-1]]))
                return path[-2::-1]
        return [] if source == target else [target]

    def graph_arrays(self, feature_dim: int = 512) -> dict[str, np.ndarray]:
        """x (zeros on unexplored nodes), edge_index and edge_attr (both directions) as G_D
        reads them."""
        features = np.zeros((len(self), feature_dim), dtype=np.float32)
        for i, node in enumerate(self.nodes):
            if node.feature is not None:
                features[i] = node.feature
        return graph_arrays([n.pose for n in self.nodes], features, self.explored, self.edges)
