"""Training samples, G_D and G_T, and the Lightning CLI (fast_dev_run, resume, DDP)."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from nrns.data.graphs import VideoGraph
from nrns.data.samples import distance_candidates, distance_sample, sample_per_scene, target_pairs
from nrns.models.distance import DistanceNetwork, distance_to_label, frontier_ranking, label_to_distance
from nrns.models.target import TargetNetwork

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
    sample = distance_sample(graph, t=0, goal=2)
    # Visited: node 0. Frontier: node 1 (explored later, next to 0) and node 3 (G_EA's).
    assert sample.x.shape == (3, 512)
    assert sample.frontier.tolist() == [False, True, True]
    assert np.all(sample.x[1:] == 0) and sample.x[0, 0] == 1
    assert sample.distance.tolist() == [2.0, 1.0, 3.0]
    np.testing.assert_array_equal(sample.goal[:3], [0, 0, 1])
    assert set(map(tuple, sample.edge_index.T.tolist())) == {(0, 1), (1, 0), (0, 2), (2, 0)}


def test_sub_graph_later_and_candidates():
    graph = hand_made_graph()
    sample = distance_sample(graph, t=6, goal=0)
    assert sample.frontier.tolist() == [False, False, False, True, True]
    assert sample.distance[3:].tolist() == [1.0, 3.0]
    assert sorted(distance_candidates(graph)) == [(0, 1), (0, 2), (3, 0), (3, 2), (6, 0), (6, 1)]
    picked = sample_per_scene({"a": list(range(10)), "b": list(range(3))}, 4, np.random.default_rng(0))
    assert len(picked) == 7 and len(set(picked[:4])) == 4


def test_target_pairs_label_goals_in_sight():
    pairs = {
        (round(p.distance, 3), round(p.bearing, 3)): p.switch
        for p in target_pairs(hand_made_graph(), positive_distance=1.5)
    }
    assert pairs[(1.0, 0.0)] == 1.0  # node 1 seen from node 0: 1 m straight ahead
    assert pairs[(1.0, round(math.pi, 3))] == 0.0  # node 0 seen from node 1: behind
    assert (2.0, 0.0) not in pairs  # 2 m ahead: between in sight and clearly out of it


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


def cli(args):
    from nrns.cli import main

    return main(args)


def common(tiny_graphs, root):
    return [
        f"--data.init_args.train_graphs={tiny_graphs['train']}",
        f"--data.init_args.val_graphs={tiny_graphs['val']}",
        "--data.init_args.samples_per_scene=50",
        f"--trainer.default_root_dir={root}",
        "--trainer.accelerator=cpu",
        "--trainer.enable_progress_bar=false",
    ]


@pytest.mark.parametrize("model", ["distance", "target"])
def test_fast_dev_run_through_the_cli(tiny_graphs, tmp_path, model):
    assert (
        cli(
            [
                "train",
                "fit",
                "--config",
                str(ROOT / f"conf/train/{model}.yaml"),
                "--trainer.fast_dev_run=true",
                *common(tiny_graphs, tmp_path),
            ]
        )
        == 0
    )
    state = torch.load(tmp_path / "checkpoints" / "network.pt", weights_only=True)
    network = DistanceNetwork() if model == "distance" else TargetNetwork()
    network.load_state_dict(state)


def test_fit_writes_run_folder_and_resumes_from_last(tiny_graphs, tmp_path):
    args = [
        "train",
        "fit",
        "--config",
        str(ROOT / "conf/train/distance.yaml"),
        *common(tiny_graphs, tmp_path),
        "--trainer.limit_train_batches=2",
    ]
    assert cli(args + ["--trainer.max_epochs=1"]) == 0
    assert (tmp_path / "checkpoints" / "last.ckpt").is_file()
    assert (tmp_path / "logs" / "version_0" / "config.yaml").is_file() and (
        tmp_path / "logs" / "version_0" / "run.json"
    ).is_file()
    assert cli(args + ["--trainer.max_epochs=2", "--ckpt_path=last"]) == 0
    assert (tmp_path / "logs" / "version_1" / "config.yaml").is_file()
    import csv

    with open(tmp_path / "logs" / "version_1" / "metrics.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert {row["epoch"] for row in rows} == {"1"}, "the resumed run trains only the epoch that was left"
    assert {"val/rank_acc", "val/rank_chance", "val/distance_error_m"} <= set(rows[0])
    assert torch.load(tmp_path / "checkpoints" / "last.ckpt", weights_only=False)["global_step"] == 4
    rest = [a for a in args[2:] if not a.startswith("--trainer.limit_train_batches")]
    for subcommand in ("validate", "test", "predict"):
        assert cli(["train", subcommand, *rest, f"--ckpt_path={tmp_path / 'checkpoints' / 'last.ckpt'}"]) == 0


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
    ]
    result = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "DDPStrategy" in (tmp_path / "logs" / "version_0" / "run.json").read_text()
    assert (tmp_path / "checkpoints" / "last.ckpt").is_file()


def test_encoder_pretraining_fast_dev_run_exports_a_loadable_encoder(tiny_graphs, tmp_path):
    from nrns.models.encoder import EncoderConfig, build_encoder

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
