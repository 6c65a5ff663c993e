"""The agent's topological map on hand-made graphs."""

import math

import numpy as np
import pytest

from nrns.agent.topomap import MapConfig, TopologicalMap
from nrns.geometry import Pose2

FEATURE = np.ones(512, np.float32)


def corridor_map():
    """Explored 0 -(1 m)- 1 -(1 m)- 2 along +x; frontier 3 left of node 0, frontier 4 ahead of node 2."""
    m = TopologicalMap(MapConfig())
    a = m.add_explored(Pose2(0, 0, 0), FEATURE)
    b = m.add_explored(Pose2(1, 0, 0), FEATURE, previous=a)
    c = m.add_explored(Pose2(2, 0, 0), FEATURE, previous=b)
    left = m.add_frontier(a, math.pi / 2)
    ahead = m.add_frontier(c, 0.0)
    return m, (a, b, c, left, ahead)


def test_travel_cost_on_a_hand_made_graph():
    m, (a, b, c, left, ahead) = corridor_map()
    costs = m.travel_costs(c)
    assert costs[[a, b, c, left, ahead]].tolist() == pytest.approx([2.0, 1.0, 0.0, 3.0, 1.0])
    lone = m.add_explored(Pose2(10, 10, 0), FEATURE)
    assert np.isinf(m.travel_costs(a)[lone])


def test_frontier_merges_with_nodes_already_there():
    m, (a, b, c, left, ahead) = corridor_map()
    count = len(m)
    # 1 m ahead of node 0 is node 1: only an edge.
    assert m.add_frontier(a, 0.0) == b and len(m) == count
    # A spot 15 degrees off from an existing frontier node is within 0.5 m of it: reused.
    assert m.add_frontier(a, math.pi / 2 - math.radians(15)) == left


def test_arriving_at_a_frontier_explores_it_and_views_merge_by_heading():
    m, (a, b, c, left, ahead) = corridor_map()
    assert not m.nodes[ahead].explored
    arrived = m.add_explored(Pose2(3.1, 0.05, 0.0), FEATURE, previous=c)
    assert arrived == ahead and m.nodes[ahead].explored and m.nodes[ahead].pose.x == pytest.approx(3.1)
    # Same place, same heading: the same explored node; facing back: a new view.
    assert m.add_explored(Pose2(1.1, 0.0, 0.1), FEATURE) == b
    assert m.add_explored(Pose2(1.1, 0.0, math.pi), FEATURE) == len(m) - 1 != b


def test_graph_arrays_for_g_d():
    m, (a, b, c, left, ahead) = corridor_map()
    arrays = m.graph_arrays()
    assert arrays["x"].shape == (5, 512)
    assert np.all(arrays["x"][[left, ahead]] == 0) and np.all(arrays["x"][[a, b, c]] == 1)
    assert arrays["edge_index"].shape == (2, 8) and arrays["edge_attr"].shape == (8, 16)
    forward = [i for i, (s, t) in enumerate(arrays["edge_index"].T) if (s, t) == (a, b)][0]
    assert arrays["edge_attr"][forward].reshape(4, 4)[0, 3] == pytest.approx(1.0)


def test_frontier_bearings_count_from_the_pose_they_were_seen_from():
    m, (a, b, c, left, ahead) = corridor_map()
    # The agent stands at node 2's place but has turned 30 degrees left: it merges into
    # node 2 (recorded facing 0), and a frontier straight ahead of its view lies at 30 deg.
    turned = Pose2(2.0, 0.0, math.radians(30))
    assert m.add_explored(turned, FEATURE) == c
    node = m.add_frontier(c, 0.0, seen_from=turned)
    assert m.nodes[node].pose.x == pytest.approx(2.0 + math.cos(math.radians(30)))
    assert m.nodes[node].pose.y == pytest.approx(math.sin(math.radians(30)))
