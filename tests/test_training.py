"""Training samples, G_D and G_T, and the Lightning CLI (fast_dev_run, resume, DDP)."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from nrns.data.graphs import VideoGraph
from nrns.data.samples import SightRule, distance_candidates, distance_sample, sample_per_scene, sight_pairs
from nrns.models.distance import DistanceNetwork, distance_to_label, frontier_ranking, label_to_distance
from nrns.models.target import TargetNetwork
from tests.helpers import training_args as common

ROOT = Path(__file__).resolve().parent.parent


def hand_made_graph() -> VideoGraph:
    """Explored 0 -> 1 -> 2 along +x (1 m apart, first seen at frames 0, 3, 6); unexplored 3
    hangs off node 0 (to the left), unexplored 4 off node 2 (ahead)."""
    pose = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, math.pi / 2], [3, 0, 0]], dtype=float)
    edges = [(0, 1), (1, 2), (0, 3), (2, 4)]
    edge_index = np.array(edges + [(b, a) for a, b in edges]).T
    feature = np.zeros((5, 512), np.float32)
    feature[:3, :3] = np.eye(3)
    distance = np.array(
        [[0, 1, 2, 1, 3], [1, 0, 1, 2, 2], [2, 1, 0, 3, 1], [1, 2, 3, 0, 4], [3, 2, 1, 4, 0]], dtype=np.float32
    )
    return VideoGraph(
        video_id="toy_v0000",
        scene="toy",
        pose=pose,
        explored=np.array([1, 1, 1, 0, 0], bool),
        feature=feature,
        edge_index=edge_index,
        edge_attr=np.zeros((edge_index.shape[1], 16), np.float32),
        distance=distance,
        frame=np.array([0, 3, 6, -1, -1], np.int32),
        first_frame=np.array([0, 3, 6, -1, -1], np.int32),
        parent=np.array([-1, -1, -1, 0, 2], np.int32),
        cluster_of_frame=np.repeat([0, 1, 2], 3).astype(np.int32),
    )


def test_label_transform_and_its_inverse():
    d = torch.tensor([0.0, 3.0, 7.5, 20.0])
    label = distance_to_label(d, 7.5)
    assert label.tolist() == pytest.approx([1.0, 0.6, 0.0, 0.0])
    assert label_to_distance(label, 7.5).tolist() == pytest.approx([0.0, 3.0, 7.5, 7.5])


def test_sub_graph_at_the_start_of_the_walk():
    graph = hand_made_graph()
    sample = distance_sample(graph, t=0, goal=2, frontier="all")
    # Visited: node 0. Frontier: node 1 (explored later, next to 0) and node 3 (G_EA's).
    assert sample.x.shape == (3, 512)
    assert sample.frontier.tolist() == [False, True, True]
    assert sample.spot.tolist() == [False, False, True]
    assert np.all(sample.x[1:] == 0) and sample.x[0, 0] == 1
    assert sample.distance.tolist() == [2.0, 1.0, 3.0]
    np.testing.assert_array_equal(sample.goal[:3], [0, 0, 1])
    assert set(map(tuple, sample.edge_index.T.tolist())) == {(0, 1), (1, 0), (0, 2), (2, 0)}
    spots = distance_sample(graph, t=0, goal=2)  # the agent's frontier: G_EA's spots alone
    assert spots.frontier.tolist() == [False, True] and spots.distance.tolist() == [2.0, 3.0]
    assert set(map(tuple, spots.edge_index.T.tolist())) == {(0, 1), (1, 0)}
    exemplars = np.arange(5 * 512, dtype=np.float32).reshape(5, 512)
    assert distance_sample(graph, t=0, goal=2, features=exemplars).goal[0] == exemplars[2, 0]


def test_sub_graph_later_and_candidates():
    graph = hand_made_graph()
    sample = distance_sample(graph, t=6, goal=0, frontier="all")
    assert sample.frontier.tolist() == [False, False, False, True, True]
    assert sample.distance[3:].tolist() == [1.0, 3.0]
    assert sorted(distance_candidates(graph)) == [(0, 0, 1), (0, 0, 2), (0, 3, 0), (0, 3, 2), (0, 6, 0), (0, 6, 1)]
    picked = sample_per_scene({"a": list(range(10)), "b": list(range(3))}, 4, np.random.default_rng(0))
    assert len(picked) == 7 and len(set(picked[:4])) == 4


def test_unseen_goals_lie_outside_a_stretch_of_the_walk_on_both_sides():
    graph = hand_made_graph()
    assert sorted(distance_candidates(graph, "unseen")) == [
        (0, 0, 1), (0, 0, 2), (0, 3, 2), (3, 3, 0), (3, 3, 2), (3, 6, 0), (6, 6, 0), (6, 6, 1)
    ]  # fmt: skip
    # The walk from node 1 to node 2, the goal node 0 behind it: only node 2's spot is a
    # frontier (node 3 hangs off node 0, never visited), and node 0's image is not in the graph.
    sample = distance_sample(graph, t=6, goal=0, start=3)
    assert sample.frontier.tolist() == [False, False, True]
    assert sample.distance.tolist() == [1.0, 2.0, 3.0]
    assert sample.x[:2, 1:3].tolist() == [[1, 0], [0, 1]] and sample.goal[0] == 1


def _labels(poses, along, rule=SightRule()) -> dict:
    pairs = sight_pairs(np.array(poses, dtype=float), np.array(along, dtype=float), rule)
    return {(int(a), int(b)): float(s) for a, b, s in zip(pairs.current, pairs.goal, pairs.switch)}


def test_sight_rule_tiers():
    # 0 at the origin facing +x; 1 2.5 m ahead facing the same way, walked straight; 2 2.5 m
    # ahead facing away (+y); 3 2.5 m ahead, same heading, reached by a 4 m walk; 4 11 m
    # along the video.
    poses = [[0, 0, 0], [2.5, 0, 0], [2.5, 0, math.pi / 2], [2.5, 0, 0], [0, 0.5, 0]]
    along = np.array(
        [[0, 2.5, 2.5, 4, 11], [2.5, 0, 0, 1.5, 11], [2.5, 0, 0, 1.5, 11], [4, 1.5, 1.5, 0, 11], [11, 11, 11, 11, 0]]
    )
    labels = _labels(poses, along)
    assert labels[(0, 1)] == 1.0  # the third tier: 2.5 m, 0 deg, straight
    assert labels[(0, 2)] == 0.0  # 2.5 m in view but facing away: a negative
    assert labels[(0, 3)] == 0.0  # not walked to in a straight line
    assert (1, 0) not in labels  # within a tier but behind: left out
    assert (0, 4) not in labels and (4, 0) not in labels  # 11 m along the video
    assert labels[(1, 2)] == 0.0  # the same spot turned by 90 degrees: another view
    past = _labels(poses, along, SightRule(behind_negatives_beyond=1.0))
    assert past[(1, 0)] == 0.0  # 2.5 m past the goal camera, facing as it did: a negative
    assert past[(0, 1)] == 1.0 and past[(0, 2)] == 0.0
    older = _labels(poses, along, SightRule(tiers=((2.0, 180.0, 1000.0),)))
    assert older[(0, 1)] == 0.0 and older[(1, 2)] == 1.0  # within 2 m in view, whatever the heading


def test_target_pairs_of_frames_and_of_nodes(tiny_graphs):
    from nrns.data.datamodules import TargetData

    for views in ("frames", "nodes"):
        data = TargetData(
            tiny_graphs["train"], tiny_graphs["val"], samples_per_scene=200, views=views, positive_fraction=0.5
        )
        data.setup("fit")
        train = data.datasets["train"]
        assert len(train) > 0 and train.index["switch"].mean() == 0.5
        item = train[0]
        assert item["current"].shape == (512,) and item["in_view"].dtype == torch.bool
    frames, nodes = (
        TargetData(tiny_graphs["train"], tiny_graphs["val"], samples_per_scene=10**6, views=views)
        for views in ("frames", "nodes")
    )
    frames.setup("fit"), nodes.setup("fit")
    assert len(frames.datasets["train"]) > 5 * len(nodes.datasets["train"]), "single frames give many more pairs"
    fewer = TargetData(tiny_graphs["train"], tiny_graphs["val"], samples_per_scene=200)  # the default: a quarter
    fewer.setup("fit")
    assert fewer.datasets["train"].index["switch"].mean() == pytest.approx(0.25, abs=0.02)


def test_frontier_ranking_on_known_predictions():
    predicted = torch.tensor([5.0, 1.0, 2.0, 9.0, 3.0, 1.0])
    true = torch.tensor([0.0, 2.0, 1.0, 0.0, 4.0, 4.0])
    frontier = torch.tensor([False, True, True, False, True, True])
    batch = torch.tensor([0, 0, 0, 1, 1, 1])
    hits, chance = frontier_ranking(predicted, true, frontier, batch, 2)
    assert hits.tolist() == [0.0, 1.0]  # graph 0 picks node 1 (true 2, best is 1); graph 1: both closest
    assert chance.tolist() == [0.5, 1.0]
    constant = torch.ones(6)
    hits, chance = frontier_ranking(constant, true, frontier, batch, 2)
    assert hits.tolist() == chance.tolist() == [0.5, 1.0], "a constant prediction scores chance"


def test_listwise_loss_is_lowest_for_the_true_order_whatever_the_offset():
    from nrns.models.distance import listwise_loss

    true = torch.tensor([1.0, 2.0, 4.0, 0.5, 3.0])
    batch = torch.tensor([0, 0, 0, 1, 1])

    def loss(predicted):
        return listwise_loss(torch.tensor(predicted), true, batch, 3, 0.5).item()  # graph 2 has no frontier

    right, reversed_order = loss([1.0, 2.0, 4.0, 0.5, 3.0]), loss([4.0, 2.0, 1.0, 3.0, 0.5])
    assert right < reversed_order
    assert loss([3.0, 4.0, 6.0, 0.5, 3.0]) == pytest.approx(right), "an offset per graph changes nothing"
    assert loss([1.0, 4.0, 2.0, 0.5, 3.0]) > right, "two far nodes swapped cost less than the near pair swapped"
    assert loss([1.0, 4.0, 2.0, 0.5, 3.0]) < loss([2.0, 1.0, 4.0, 0.5, 3.0])


def test_a_decision_on_an_agent_map_is_scored_among_its_unexplored_nodes():
    import importlib.util

    spec = importlib.util.spec_from_file_location("check", ROOT / "tools" / "check_distance_on_agent_maps.py")
    check = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(check)
    true = np.array([0.0, 3.0, 1.0, 2.0, np.inf])
    frontier = np.array([False, True, True, True, False])  # node 0 explored, node 4 unwalkable
    # The lowest prediction overall is the explored node's; among the frontier, node 3 (2 m,
    # the closest is 1 m away): a miss with 1 m of regret.
    assert check.score(np.array([-1.0, 5.0, 4.0, 3.0, 0.0]), true, frontier) == pytest.approx((0.0, 1 / 3, 1.0))
    hit, _, regret = check.score(np.array([9.0, 5.0, 0.5, 3.0, 0.0]), true, frontier)
    assert (hit, regret) == (1.0, 0.0)


def test_the_ranking_check_scores_means_gaps_and_noisy_truth_on_hand_made_samples():
    import importlib.util
    from types import SimpleNamespace

    spec = importlib.util.spec_from_file_location("check", ROOT / "tools" / "check_distance_ranking.py")
    check = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(check)
    # Two samples: spots 1-2 of graph 0 (true 2.0 and 2.3 m), spots 4-5 of graph 1 (1.0, 3.0 m).
    batch = SimpleNamespace(
        distance=torch.tensor([0.5, 2.0, 2.3, 0.2, 1.0, 3.0]),
        frontier=torch.tensor([False, True, True, False, True, True]),
        spot=torch.ones(6, dtype=torch.bool),
        batch=torch.tensor([0, 0, 0, 1, 1, 1]),
        num_graphs=2,
    )
    first = torch.tensor([9.0, 3.0, 1.0, 9.0, 1.0, 2.0])  # wrong on graph 0, right on graph 1
    second = torch.tensor([9.0, 1.0, 2.0, 9.0, 4.0, 2.0])  # right on graph 0, wrong on graph 1
    assert check.spot_rank_accuracy([batch], [first]) == check.spot_rank_accuracy([batch], [second]) == 0.5
    mean = [(first + second) / 2]  # graph 0: 2.0 against 1.5; graph 1: 2.5 against 2.0
    assert check.spot_rank_accuracy([batch], mean) == 0.0, "two G_Ds wrong on other samples can be wrong together"
    np.testing.assert_allclose(check.closest_gaps([batch]), [0.3, 2.0], rtol=1e-6)
    assert check.spot_rank_accuracy([batch], check.noisy_truth([batch], 0.0)) == 1.0
    noisy = [check.spot_rank_accuracy([batch], check.noisy_truth([batch], 0.3, seed)) for seed in range(200)]
    # 0.3 m on each of graph 0's spots, 0.3 m apart, flips its pick 24% of the time, graph 1's almost never
    assert 0.82 < np.mean(noisy) < 0.94
    hits, chance, present = check.spot_hits([batch], [first])
    np.testing.assert_array_equal(hits, [0.0, 1.0])
    np.testing.assert_array_equal(chance, [0.5, 0.5])
    np.testing.assert_array_equal(present, [True, True])


def test_networks_shapes_and_head_on_selected_nodes():
    from torch_geometric.data import Batch, Data

    torch.manual_seed(0)
    net = DistanceNetwork().eval()
    graphs = [
        Data(
            x=torch.randn(n, 512),
            edge_index=torch.tensor([[0, 1], [1, 0]]),
            edge_attr=torch.randn(2, 16),
            goal=torch.randn(1, 512),
        )
        for n in (3, 5)
    ]
    batch = Batch.from_data_list(graphs)
    out = net(batch.x, batch.edge_index, batch.edge_attr, batch.goal, batch.batch)
    assert out.shape == (8,) and torch.all((out > 0) & (out < 1))
    mask = torch.tensor([0, 1, 0, 1, 1, 0, 0, 1], dtype=torch.bool)
    selected = net(batch.x, batch.edge_index, batch.edge_attr, batch.goal, batch.batch, mask)
    torch.testing.assert_close(selected, out[mask])
    target = TargetNetwork().eval()(torch.randn(4, 512), torch.randn(4, 512))
    assert {k: v.shape for k, v in target.items()} == {k: (4,) for k in ("distance", "bearing", "switch_logit")}


def test_g_d_gradients_are_the_same_run_to_run_on_two_threads():
    """A study's G_D trained twice with the same data and seed gave other weights: the goal's
    spread to the nodes summed their gradients in a varying order on two threads."""
    from torch_geometric.data import Batch, Data

    generator = torch.Generator().manual_seed(0)
    sizes = torch.randint(2, 26, (32,), generator=generator).tolist()  # a training batch's graphs
    graphs = [
        Data(
            x=torch.randn(n, 512, generator=generator) * (torch.rand(n, 1, generator=generator) < 0.5),  # 0: unexplored
            edge_index=torch.randint(0, n, (2, 2 * n), generator=generator),
            edge_attr=torch.randn(2 * n, 16, generator=generator),
            goal=torch.randn(1, 512, generator=generator),
        )
        for n in sizes
    ]
    batch = Batch.from_data_list(graphs)
    torch.manual_seed(0)
    network = DistanceNetwork(dropout=0.0)

    def gradients() -> list[torch.Tensor]:
        network.zero_grad()
        network(batch.x, batch.edge_index, batch.edge_attr, batch.goal, batch.batch).sum().backward()
        return [p.grad.clone() for p in network.parameters()]

    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        first, *others = [gradients() for _ in range(10)]
    finally:
        torch.set_num_threads(threads)
    assert all(torch.equal(a, b) for other in others for a, b in zip(first, other))


def _fitted(network: DistanceNetwork, batch, steps: int) -> DistanceNetwork:
    """``network`` after ``steps`` of Adam on the labelled nodes of ``batch``, in eval mode."""
    optimizer = torch.optim.Adam(network.parameters(), lr=1e-3)
    for _ in range(steps):
        optimizer.zero_grad()
        out = network(batch.x, batch.edge_index, batch.edge_attr, batch.goal, batch.batch)
        loss = torch.nn.functional.mse_loss(out[batch.label > 0], batch.label[batch.label > 0])
        loss.backward()
        optimizer.step()
    return network.eval()


def _one_parent_two_spots(feature, left_closer: bool):
    """An explored node with two frontier spots, 1 m to its left and to its right; the
    closer one is given by ``left_closer`` alone (the parent's feature says nothing)."""
    from torch_geometric.data import Data

    def edge(y):
        transform = torch.eye(4)
        transform[1, 3] = y
        return transform.flatten()

    x = torch.zeros(3, 512)
    x[0] = feature
    edges = torch.tensor([[0, 0, 1, 2], [1, 2, 0, 0]])
    attr = torch.stack([edge(1.0), edge(-1.0), edge(-1.0), edge(1.0)])
    label = torch.tensor([0.0, 0.9, 0.1] if left_closer else [0.0, 0.1, 0.9])
    return Data(x=x, edge_index=edges, edge_attr=attr, goal=feature[None], label=label)


@pytest.mark.parametrize("conv, observed_flag", [("gat", False), ("transformer", True)])
def test_which_spot_of_one_parent_is_closer_is_learnt_from_its_direction(conv, observed_flag, tmp_path):
    """Two spots of one parent differ only in their edge's pose: both graph layers rank
    them (GAT through its attention weights, the transformer through its messages), and
    the trained network comes back from its checkpoint with its layer."""
    from torch_geometric.data import Batch

    from nrns.models.checkpoints import load_network, save_network

    torch.manual_seed(0)
    features = torch.randn(16, 512)
    batch = Batch.from_data_list([_one_parent_two_spots(f, i % 2 == 0) for i, f in enumerate(features)])
    network = _fitted(DistanceNetwork(hidden_dim=32, dropout=0.0, conv=conv, observed_flag=observed_flag), batch, 100)
    out = network(batch.x, batch.edge_index, batch.edge_attr, batch.goal, batch.batch).view(-1, 3)
    ranked = ((out[:, 1] > out[:, 2]) == (batch.label.view(-1, 3)[:, 1] > 0.5)).float().mean().item()
    assert ranked == 1.0
    save_network(network, tmp_path / "network.pt")
    loaded = load_network(DistanceNetwork, tmp_path / "network.pt", "agent.distance.checkpoint")
    assert (loaded.init_args["conv"], loaded.init_args["observed_flag"]) == (conv, observed_flag)
    again = loaded(batch.x, batch.edge_index, batch.edge_attr, batch.goal, batch.batch).view(-1, 3)
    torch.testing.assert_close(again, out)


def _two_places_two_spots(features, goal_at: int):
    """Two explored nodes 2 m apart, each with a spot 1 m beyond it, and a goal that looks
    like node ``goal_at``: its spot is the closer one (labels here are distances)."""
    from torch_geometric.data import Data

    def edge(x):
        transform = torch.eye(4)
        transform[0, 3] = x
        return transform.flatten()

    x = torch.zeros(4, features.shape[1])
    x[:2] = features
    edges = torch.tensor([[0, 1, 0, 2, 1, 3], [1, 0, 2, 0, 3, 1]])
    attr = torch.stack([edge(2.0), edge(-2.0), edge(-1.0), edge(1.0), edge(1.0), edge(-1.0)])
    goal = features[goal_at] + 0.3 * torch.randn(features.shape[1])
    label = torch.tensor([0.0, 0.0, 0.1, 0.9] if goal_at == 0 else [0.0, 0.0, 0.9, 0.1])
    return Data(x=x, edge_index=edges, edge_attr=attr, goal=goal[None], label=label)


@pytest.mark.parametrize("goal_input", ["goal_similarity", "goal_product", None])
def test_the_spot_beside_the_place_alike_the_goal_is_ranked_closer_with_the_goal_in_the_graph_layers(goal_input):
    """Which spot is closer depends on which explored node looks like the goal. With the
    similarity, or the features times the goal's, as an input the graph layers carry it to
    the spots, and graphs with features never seen in training are ranked right; with the
    goal joining after them only, they are not (16 feature dimensions: with 512 random ones,
    64 graphs are learnt by heart either way)."""
    from torch_geometric.data import Batch

    torch.manual_seed(0)

    def graphs(count):
        return Batch.from_data_list([_two_places_two_spots(torch.randn(2, 16), i % 2) for i in range(count)])

    train, held_out = graphs(64), graphs(64)
    options = {goal_input: True} if goal_input else {}
    network = DistanceNetwork(16, hidden_dim=32, dropout=0.0, conv="transformer", **options)
    network = _fitted(network, train, 200)
    out = network(held_out.x, held_out.edge_index, held_out.edge_attr, held_out.goal, held_out.batch).view(-1, 4)
    ranked = ((out[:, 2] < out[:, 3]) == (held_out.label.view(-1, 4)[:, 2] < 0.5)).float().mean().item()
    if goal_input:
        assert ranked == 1.0
    else:
        assert ranked < 0.8


def test_an_unknown_graph_layer_is_refused():
    with pytest.raises(ValueError, match="conv: expected one of"):
        DistanceNetwork(conv="gcn")


def cli(args):
    from nrns.cli import main

    return main(args)


@pytest.mark.parametrize(
    "model, options", [("distance", []), ("distance", ["--model.init_args.rank_weight=1.0"]), ("target", [])]
)
def test_fast_dev_run_through_the_cli(tiny_graphs, tmp_path, model, options):
    assert (
        cli(
            [
                "train",
                "fit",
                "--config",
                str(ROOT / f"conf/train/{model}.yaml"),
                "--trainer.fast_dev_run=true",
                *common(tiny_graphs, tmp_path),
                *options,
            ]
        )
        == 0
    )
    exported = torch.load(tmp_path / "checkpoints" / "network.pt", weights_only=True)
    network = DistanceNetwork(conv="transformer") if model == "distance" else TargetNetwork()  # the configs'
    assert exported["class_path"] == f"nrns.models.{model}.{type(network).__name__}"
    assert exported["init_args"] == network.init_args
    network.load_state_dict(exported["state_dict"])


class _Trainer:
    """What ExportNetwork reads of a trainer."""

    def __init__(self):
        self.current_epoch, self.callback_metrics = 0, {}


def test_g_t_exports_the_best_auc_among_epochs_that_meet_the_false_positive_target():
    from nrns.models.target import TargetModule, selection_score

    epochs = [(0.94, 0.11), (0.93, 0.06), (0.92, 0.09), (0.95, 0.15)]  # (AUC, FPR 2-4 m)
    scores = [selection_score(auc, fpr, 0.10) for auc, fpr in epochs]
    assert int(np.argmax(scores)) == 1
    assert selection_score(0.8, 0.2, 0.10) < selection_score(0.6, 0.0, 0.10)
    assert TargetModule.monitor == ("val/selection", "max")


def test_the_best_epoch_is_exported_not_the_last(tmp_path):
    from types import SimpleNamespace

    from nrns.train import ExportNetwork

    export, trainer = ExportNetwork(tmp_path, "val/switch_auc", "max"), _Trainer()
    module = SimpleNamespace(network=TargetNetwork())
    weights = []
    for epoch, auc in enumerate([0.7, 0.9, 0.8]):
        torch.nn.init.normal_(module.network.switch.weight)
        weights.append(module.network.switch.weight.detach().clone())
        trainer.current_epoch, trainer.callback_metrics = epoch, {"val/switch_auc": torch.tensor(auc)}
        export.on_train_epoch_end(trainer, module)
    exported = torch.load(tmp_path / "network.pt", weights_only=True)
    assert torch.equal(exported["state_dict"]["switch.weight"], weights[1])
    assert json.loads((tmp_path / "network.json").read_text()) == {
        "epoch": 1,
        "monitor": "val/switch_auc",
        "value": pytest.approx(0.9),
    }
    trainer.current_epoch, trainer.callback_metrics = 3, {}  # an epoch without validation
    export.on_train_epoch_end(trainer, module)
    assert json.loads((tmp_path / "network.json").read_text())["epoch"] == 1
    resumed = ExportNetwork(tmp_path, "val/switch_auc", "max")
    resumed.load_state_dict(export.state_dict())
    trainer.current_epoch, trainer.callback_metrics = 3, {"val/switch_auc": torch.tensor(0.85)}
    resumed.on_train_epoch_end(trainer, module)
    assert json.loads((tmp_path / "network.json").read_text())["epoch"] == 1, "a resumed run keeps the best"


def test_a_distance_network_of_another_size_and_cap_gives_its_distances_in_the_agent(tmp_path):
    from nrns.agent.modules import LearnedDistance, ModuleContext
    from nrns.agent.topomap import MapConfig, TopologicalMap
    from nrns.geometry import Pose2
    from nrns.models.checkpoints import save_network
    from nrns.sim.config import CameraConfig

    network = DistanceNetwork(hidden_dim=64, distance_cap=5.0)
    torch.nn.init.zeros_(network.out.weight)
    torch.nn.init.constant_(network.out.bias, math.log(0.6 / 0.4))  # every label 0.6: 40% of the cap
    save_network(network, tmp_path / "network.pt")
    topomap = TopologicalMap(MapConfig())
    node = topomap.add_explored(Pose2(0, 0, 0), np.ones(512, np.float32))
    topomap.add_frontier(node, 0.0)
    distance = LearnedDistance(tmp_path / "network.pt").build(ModuleContext(CameraConfig()))
    np.testing.assert_allclose(distance(topomap, np.ones(512, np.float32)), [2.0, 2.0], rtol=1e-5)


def test_fit_writes_run_folder_and_resumes_from_last(tiny_graphs, tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    args = [
        "train",
        "fit",
        "--config",
        str(ROOT / "conf/train/distance.yaml"),
        *common(tiny_graphs, tmp_path),
        "--trainer.limit_train_batches=2",
        f"--tracking.uri={uri}",
    ]
    assert cli(args + ["--trainer.max_epochs=1"]) == 0
    assert (tmp_path / "checkpoints" / "last.ckpt").is_file()
    assert (tmp_path / "logs" / "version_0" / "config.yaml").is_file() and (
        tmp_path / "logs" / "version_0" / "run.json"
    ).is_file()
    assert cli(args + ["--trainer.max_epochs=2", "--ckpt_path=last", "--data.init_args.num_workers=0"]) == 0
    assert (tmp_path / "logs" / "version_1" / "config.yaml").is_file()
    import csv

    with open(tmp_path / "logs" / "version_1" / "metrics.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert {row["epoch"] for row in rows} == {"1"}, "the resumed run trains only the epoch that was left"
    assert {"val/rank_acc", "val/rank_chance", "val/distance_error_m", "val/rank_acc_spots_other_goal"} <= set(rows[0])
    assert torch.load(tmp_path / "checkpoints" / "last.ckpt", weights_only=False)["global_step"] == 4
    assert (tmp_path / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", "curves of both runs"
    check_one_mlflow_run(uri, tiny_graphs)
    rest = [a for a in args[2:] if not a.startswith("--trainer.limit_train_batches")]
    for subcommand in ("validate", "test", "predict"):
        assert cli(["train", subcommand, *rest, f"--ckpt_path={tmp_path / 'checkpoints' / 'last.ckpt'}"]) == 0


def check_one_mlflow_run(uri: str, tiny_graphs) -> None:
    """The fit and its resume are one MLflow run: params, tags, both epochs, files."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    (run,) = client.search_runs([e.experiment_id for e in client.search_experiments()])
    assert run.info.status == "FINISHED" and run.info.run_name.startswith("train ")
    assert run.data.params["model.class_path"] == "nrns.models.distance.DistanceModule"
    assert run.data.params["trainer.max_epochs"] == "1", "params are kept as first logged"
    assert run.data.params["num_workers"] == "None" and run.data.tags["resumed.num_workers"] == "0"
    assert run.data.tags["command"].startswith("nrns train fit --config")
    assert run.data.tags["input.train_graphs"].startswith(f"{tiny_graphs['train']} sha256:")
    assert len(run.data.tags["mlflow.source.git.commit"]) == 40
    assert len(client.get_metric_history(run.info.run_id, "val/rank_acc")) == 2, "both epochs, across the resume"
    files = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"config.yaml", "curves.png", "network.json"} <= files


def test_one_epoch_with_ddp_over_two_cpu_processes(tiny_graphs, tmp_path):
    args = [
        sys.executable,
        "-m",
        "nrns.cli",
        "train",
        "fit",
        "--config",
        str(ROOT / "conf/train/distance.yaml"),
        *common(tiny_graphs, tmp_path),
        "--trainer.strategy=ddp",
        "--trainer.devices=2",
        "--trainer.max_epochs=1",
        "--trainer.limit_train_batches=2",
        "--trainer.limit_val_batches=1",
        "--tracking.enabled=false",
    ]
    result = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "DDPStrategy" in (tmp_path / "logs" / "version_0" / "run.json").read_text()
    assert (tmp_path / "checkpoints" / "last.ckpt").is_file()


def test_encoder_pretraining_fast_dev_run_exports_a_loadable_encoder(tiny_graphs, tmp_path):
    from nrns.models.encoder import build_encoder
    from nrns.models.encoder_config import EncoderConfig

    datasets = {split: folder.parent.parent for split, folder in tiny_graphs.items()}
    status = cli(
        [
            "train",
            "fit",
            "--config",
            str(ROOT / "conf/train/encoder.yaml"),
            "--trainer.fast_dev_run=true",
            f"--data.init_args.train_dataset={datasets['train']}",
            f"--data.init_args.val_dataset={datasets['val']}",
            "--data.init_args.batch_size=8",
            f"--trainer.default_root_dir={tmp_path}",
            "--trainer.accelerator=cpu",
        ]
    )
    assert status == 0
    build_encoder(EncoderConfig(checkpoint=tmp_path / "checkpoints" / "network.pt", input_height=48, input_width=64))
