"""Video to topological graph, on tiny hand-made videos with known answers."""

import numpy as np
import pytest

from nrns.data.graphs import ClusteringError, GraphConfig, VideoGraph, build_graph, cluster_frames
from nrns.data.shards import Video
from nrns.geometry import Pose2, relative_transform

OPEN = 30.0  # depth of a frame that sees nothing within range
WALL = 0.8  # depth of a frame facing a wall close by


def walk_video(places, frames_per_place=4, depth=OPEN, with_depth=True):
    """A walk that dwells at each (x, y, heading) of ``places``, 2 cm forward per frame;
    each place has its own look (a one-hot feature)."""
    rows = []
    for x, y, heading in places:
        for k in range(frames_per_place):
            rows.append((x + 0.02 * k * np.cos(heading), y + 0.02 * k * np.sin(heading), heading))
    odometry = np.array(rows)
    t = len(rows)
    features = np.zeros((t, 512), dtype=np.float32)
    for i in range(t):
        features[i, i // frames_per_place] = 1.0
    video = Video(
        video_id="toy_v0000",
        scene="toy",
        rgb=np.zeros((t, 12, 16, 3), np.uint8),
        depth=np.full((t, 60, 80), depth, np.float32) if with_depth else None,
        true_pose=odometry.copy(),
        odometry=odometry,
        action=np.array([1] * (t - 1) + [0], np.int8),
        frame_index=np.arange(t, dtype=np.int32),
    )
    return video, features


def straight_video(places=3, frames_per_place=4, spacing=1.0, depth=OPEN, with_depth=True):
    """A walk along +x that dwells at ``places`` spots ``spacing`` apart."""
    return walk_video([(p * spacing, 0.0, 0.0) for p in range(places)], frames_per_place, depth, with_depth)


def test_clustering_finds_the_places_of_a_synthetic_trajectory():
    video, features = straight_video(places=4, frames_per_place=5, spacing=1.5)
    labels, exemplars = cluster_frames(features, video.odometry, GraphConfig())
    assert labels.tolist() == [k for k in range(4) for _ in range(5)]
    assert [labels[e] for e in exemplars] == [0, 1, 2, 3]


def test_clustering_that_oscillates_at_the_configured_damping_is_retried_higher(monkeypatch):
    # Frames on a few repeated grid positions: equally good exemplars make affinity
    # propagation oscillate at damping 0.9 (it converges at 0.95).
    from nrns.data import graphs

    xy = np.round(np.random.default_rng(20).uniform(0, 3, (30, 2)))
    odometry = np.hstack([xy, np.zeros((30, 1))])
    config = GraphConfig(feature_weight=0.0, heading_weight=0.0)
    features = np.ones((30, 512), np.float32)
    labels, exemplars = cluster_frames(features, odometry, config)
    assert len(labels) == 30 and [labels[e] for e in exemplars] == list(range(len(exemplars)))
    monkeypatch.setattr(graphs, "RETRY_DAMPINGS", ())
    with pytest.raises(ClusteringError, match="did not converge on 30 frames with damping 0.9$"):
        cluster_frames(features, odometry, config)


def test_edges_follow_consecutive_frames_and_carry_relative_poses():
    video, features = straight_video(depth=WALL)
    graph = build_graph(video, features)
    assert graph.explored.all() and graph.nodes == 3, "a wall ahead everywhere adds no frontier"
    pairs = set(map(tuple, graph.edge_index.T.tolist()))
    assert pairs == {(0, 1), (1, 0), (1, 2), (2, 1)}
    for (a, b), attr in zip(graph.edge_index.T, graph.edge_attr):
        expected = relative_transform(Pose2.from_array(graph.pose[a]), Pose2.from_array(graph.pose[b]))
        np.testing.assert_allclose(attr.reshape(4, 4), expected, atol=1e-6)
    forward = graph.edge_attr[[i for i, (a, b) in enumerate(graph.edge_index.T) if (a, b) == (0, 1)][0]].reshape(4, 4)
    assert forward[0, 3] == pytest.approx(graph.pose[1, 0] - graph.pose[0, 0], abs=1e-6)
    np.testing.assert_allclose(graph.feature[1, :3], [0.0, 1.0, 0.0])


def test_labels_are_distances_along_the_trajectory():
    video, features = straight_video(places=3, frames_per_place=4, spacing=2.0, depth=WALL)
    graph = build_graph(video, features)
    # Nodes touch the trajectory at every member frame: the closest members are 2 - 0.06 m apart.
    assert graph.distance[0, 1] == pytest.approx(2.0 - 0.06, abs=1e-5)
    assert graph.distance[0, 2] == pytest.approx(4.0 - 0.06, abs=1e-5)
    np.testing.assert_allclose(graph.distance, graph.distance.T)
    assert np.all(np.diag(graph.distance) == 0)


def test_frontier_nodes_merge_with_existing_nodes():
    video, features = straight_video(places=3, frames_per_place=4, spacing=1.0, depth=OPEN)
    graph = build_graph(video, features, GraphConfig(merge_radius=0.5))
    explored = np.nonzero(graph.explored)[0]
    assert len(explored) == 3
    # Straight ahead of node 0, 1 m away, is node 1: an edge, not a new node.
    unexplored = graph.pose[~graph.explored]
    ahead_of_0 = np.array([graph.pose[0, 0] + 1.0, 0.0])
    assert np.min(np.linalg.norm(unexplored[:, :2] - ahead_of_0, axis=1)) > 0.5
    assert not graph.explored[graph.parent >= 0].any()
    # No two nodes closer than the merge radius, except explored ones from the video itself.
    positions = graph.pose[:, :2]
    for u in np.nonzero(~graph.explored)[0]:
        others = np.delete(positions, u, axis=0)
        assert np.linalg.norm(others - positions[u], axis=1).min() > 0.5
        parent = graph.parent[u]
        assert np.linalg.norm(positions[u] - positions[parent]) == pytest.approx(1.0)
        assert {(parent, u), (u, parent)} <= set(map(tuple, graph.edge_index.T.tolist()))
    # The frontier off the last node (nothing of the video near it) is 1 m beyond it.
    last = graph.first_frame.argmax()
    beyond = [u for u in np.nonzero(~graph.explored)[0] if graph.parent[u] == last and abs(graph.pose[u, 1]) < 1e-9]
    assert beyond and graph.distance[beyond[0], 0] == pytest.approx(graph.distance[last, 0] + 1.0, abs=1e-5)


@pytest.mark.parametrize("label_radius", [0.5, 1.5])
def test_a_spot_toward_where_the_video_goes_later_is_labelled_nearer(label_radius):
    """A U-turn: 2 m along +x, then back along y = 1.2 m to the goal above the start. The
    start's spot on the left (toward the way back) is 0.6 m from the goal's frames; the
    one on the right only reaches the goal along about the whole walk. Within 0.5 m no
    frame is near either, and both take the start's distance plus one metre."""
    places = [
        (0.0, 0.0, 0.0),
        (1.0, 0.0, 0.0),
        (2.0, 0.0, 0.0),
        (2.0, 1.2, np.pi),
        (1.0, 1.2, np.pi),
        (0.0, 1.2, np.pi),
    ]
    video, features = walk_video(places)
    graph = build_graph(video, features, GraphConfig(label_radius=label_radius))
    goal = graph.cluster_of_frame[-1]
    spots = [u for u in np.nonzero(graph.parent == graph.cluster_of_frame[0])[0]]
    left = max(spots, key=lambda u: graph.pose[u, 1])
    right = min(spots, key=lambda u: graph.pose[u, 1])
    assert graph.pose[left, 1] > 0.8 and graph.pose[right, 1] < -0.8
    start_to_goal = graph.distance[graph.cluster_of_frame[0], goal]
    assert start_to_goal > 5.0
    assert graph.distance[right, goal] > start_to_goal - 0.5
    if label_radius < 0.6:
        assert graph.distance[left, goal] == pytest.approx(start_to_goal + 1.0, abs=0.1)
    else:
        assert graph.distance[left, goal] < 1.0


def test_videos_without_depth_take_frontiers_from_the_trajectory():
    video, features = straight_video(places=4, frames_per_place=3, spacing=0.5, with_depth=False)
    graph = build_graph(video, features, GraphConfig(merge_radius=0.3))
    assert graph.explored.all(), "spots on the trajectory merge into its explored nodes"
    pairs = set(map(tuple, graph.edge_index.T.tolist()))
    # Node 2 lies 1 m ahead of node 0, in view: linked although not consecutive.
    assert (0, 2) in pairs and (1, 3) in pairs
    assert (0, 3) not in pairs


def test_save_and_load(tmp_path):
    video, features = straight_video()
    graph = build_graph(video, features)
    graph.save(tmp_path / "g.npz")
    back = VideoGraph.load(tmp_path / "g.npz")
    assert back.video_id == "toy_v0000" and back.nodes == graph.nodes
    np.testing.assert_array_equal(back.edge_index, graph.edge_index)


def test_graphs_command_builds_resumes_and_refuses_other_settings(tmp_path, capsys):
    from nrns.cli import main
    from nrns.data.graphs import load_graphs
    from tests.helpers import make_dataset, tiny_video

    make_dataset(tmp_path, [tiny_video(video_id="toy_v0000", frames=6), tiny_video(video_id="toy_v0001", frames=4)])
    args = ["data", "graphs", f"--dataset={tmp_path}", "--encoder.input_height=32", "--encoder.input_width=32"]
    assert main(args) == 0
    folder = tmp_path / "graphs" / "random-0-32x32"
    graphs = load_graphs(folder)
    assert [g.video_id for g in graphs] == ["toy_v0000", "toy_v0001"]
    assert (folder / "config.yaml").is_file() and (folder / "run.json").is_file()
    stamp = (folder / "toy_v0000.npz").stat().st_mtime_ns
    assert main(args) == 0
    assert (folder / "toy_v0000.npz").stat().st_mtime_ns == stamp
    config = (folder / "config.yaml").read_text()
    assert main(args + ["--graph.merge_radius=0.3"]) == 1
    assert (
        "graphs.json: this folder holds graphs made with other settings (graph.merge_radius differs: 0.5 there, "
        "0.3 now)" in capsys.readouterr().err
    )
    assert (folder / "config.yaml").read_text() == config, "a refused run leaves the folder's config as it was"
