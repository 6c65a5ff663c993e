"""Contracts between the parts: every bad input a one-line error naming the file (and the key
or field), no silently wrong result, nothing already written lost (issue 11's cases)."""

import ast
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from nrns.cli import main as cli
from nrns.data.graphs import VideoGraph, build_graph, graph_arrays, load_graphs
from nrns.data.shards import MANIFEST, manifest_text, read_manifest, write_shard
from nrns.errors import GraphError
from nrns.eval.episodes import EpisodeGenerationConfig, generate_episodes, save_episodes
from nrns.models.distance import DistanceNetwork
from nrns.models.target import TargetNetwork
from tests.helpers import ROOT, fast_fit_args, make_dataset, tiny_video

ENCODER = ["--encoder.input_height=32", "--encoder.input_width=32"]


def one_line_error(capsys, *fragments) -> str:
    """The command's stderr: one line (no traceback) holding every fragment."""
    err = capsys.readouterr().err.strip()
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1 and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


@pytest.fixture
def dataset(tiny_graphs, tmp_path):
    """A copy of the tiny training dataset, with its features and graphs."""
    root = tmp_path / "dataset"
    shutil.copytree(tiny_graphs["train"].parent.parent, root)
    return root


@pytest.fixture
def toy_dataset(tmp_path):
    """Two tiny videos with their features and graphs (32x32 encoder)."""
    root = tmp_path / "toy"
    make_dataset(root, [tiny_video(video_id="toy_v0000", frames=6), tiny_video(video_id="toy_v0001", frames=4)])
    assert cli(["data", "graphs", f"--dataset={root}", *ENCODER]) == 0
    return root


def train_args(graphs: Path, val: Path, root: Path, model: str = "distance") -> list[str]:
    data = [f"--data.init_args.train_graphs={graphs}", f"--data.init_args.val_graphs={val}"]
    return fast_fit_args(model, [*data, "--data.init_args.samples_per_scene=20"], root)


# 1. A corrupted graph file


@pytest.mark.parametrize("damage", ["truncate", "flip"])
def test_a_damaged_graph_file_stops_training_with_one_line_naming_it(dataset, tiny_graphs, tmp_path, capsys, damage):
    graphs = dataset / "graphs" / tiny_graphs["train"].name
    victim = sorted(graphs.glob("*.npz"))[1]
    data = bytearray(victim.read_bytes())
    if damage == "truncate":
        data = data[: len(data) // 2]
    else:
        data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))
    assert cli(train_args(graphs, tiny_graphs["val"], tmp_path / "train")) == 1
    one_line_error(capsys, str(victim), "not a readable .npz")


def test_graph_fields_are_checked(toy_dataset):
    path = next((toy_dataset / "graphs").glob("*/toy_v0000.npz"))
    graph = VideoGraph.load(path)
    graph.edge_index = graph.edge_index + 100
    graph.save(path)
    with pytest.raises(GraphError, match=r"toy_v0000.npz: field edge_index holds a value outside"):
        VideoGraph.load(path)


# 2. A truncated feature cache


def test_a_truncated_feature_cache_is_said_and_rebuilt(toy_dataset, capsys):
    cache = next((toy_dataset / "features").glob("*/toy_v0001.npz"))
    intact = cache.read_bytes()
    cache.write_bytes(intact[:100])
    assert cli(["data", "graphs", f"--dataset={toy_dataset}", *ENCODER]) == 0
    err = capsys.readouterr().err
    assert f"{cache}: not a readable .npz" in err and "computing it again" in err
    assert "toy_v0001.npz" not in err.replace(str(cache), "")  # the intact shard is not blamed
    assert cache.read_bytes() == intact


# 3. A checkpoint that is not one, or is missing: found before any worker starts


@pytest.fixture(scope="module")
def episodes(tmp_path_factory, apartment_sim):
    path = tmp_path_factory.mktemp("episodes") / "episodes.json.gz"
    save_episodes(path, generate_episodes(apartment_sim, EpisodeGenerationConfig(scenes=1, per_setting=1, seed=2))[:2])
    return path


def learned_run(episodes: Path, out: Path, distance: Path, target: Path, *extra: str) -> list[str]:
    return [
        "eval",
        "run",
        "--config",
        str(ROOT / "conf/eval/nrns.yaml"),
        f"--agent.distance.checkpoint={distance}",
        f"--agent.target.checkpoint={target}",
        f"--evaluation.episodes={episodes}",
        "--evaluation.max_steps=5",
        f"--out={out}",
        "--workers=2",
        *extra,
    ]


def oracle_run(episodes: Path, out: Path, max_steps: int) -> list[str]:
    config = ["--config", str(ROOT / "conf/eval/oracle.yaml"), f"--evaluation.episodes={episodes}"]
    return [
        "eval",
        "run",
        *config,
        f"--evaluation.max_steps={max_steps}",
        f"--out={out}",
        "--workers=1",
        "--record=none",
    ]


@pytest.fixture(scope="module")
def networks(tmp_path_factory):
    folder = tmp_path_factory.mktemp("networks")
    torch.save(DistanceNetwork().state_dict(), folder / "distance.pt")
    torch.save(TargetNetwork().state_dict(), folder / "target.pt")
    return folder / "distance.pt", folder / "target.pt"


def test_a_checkpoint_that_is_not_one_is_named_with_its_key_before_workers_start(episodes, networks, tmp_path, capsys):
    garbage = tmp_path / "g.pt"
    garbage.write_text("garbage\n")
    out = tmp_path / "eval"
    assert cli(learned_run(episodes, out, garbage, networks[1])) == 1
    line = one_line_error(capsys, f"{garbage}: not a checkpoint (agent.distance.checkpoint)")
    assert "weights_only" not in line and "RemoteTraceback" not in line
    assert not out.exists(), "nothing ran, nothing was written"
    assert cli(learned_run(episodes, out, tmp_path / "missing.pt", networks[1])) == 1
    one_line_error(capsys, "missing.pt: checkpoint file does not exist (agent.distance.checkpoint)")
    assert cli(learned_run(episodes, out, networks[1], networks[1])) == 1  # G_T's weights where G_D's go
    one_line_error(capsys, "not a checkpoint of DistanceNetwork (agent.distance.checkpoint)")


# 4. A resume with other settings is refused, and nothing written is lost


def test_eval_run_into_a_folder_made_with_other_settings_is_refused(episodes, tmp_path, capsys):
    args = oracle_run(episodes, tmp_path, 40)
    assert cli(args) == 0
    written = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    capsys.readouterr()
    assert cli([*args, "--evaluation.max_steps=10"]) == 1
    one_line_error(
        capsys,
        "evaluation.json: this folder holds an evaluation made with other settings (max_steps differs: 40 there, "
        "10 now)",
    )
    assert cli([*args, "--agent.target.sight_distance=3"]) == 1
    one_line_error(capsys, "agent.init_args.target.init_args.sight_distance differs: 2.0 there, 3.0 now")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == written
    assert cli([*args, "--workers=2"]) == 0, "what does not change results may change"


def test_training_into_a_folder_trained_otherwise_is_refused(tiny_graphs, tmp_path, capsys):
    args = train_args(tiny_graphs["train"], tiny_graphs["val"], tmp_path, "target")
    assert cli(args) == 0
    assert cli([*args, "--model.init_args.lr=0.5"]) == 1
    one_line_error(
        capsys, "training.json: this folder holds a training run made with other settings (model.init_args.lr differs"
    )


# 5. An output folder that cannot be written


def test_an_output_folder_that_cannot_be_written_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder\n")
    assert cli(["sim", "preview", "--out", str(blocker / "preview")]) == 1
    one_line_error(capsys, f"{blocker / 'preview'}", "cannot write")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_output_folder_is_one_line(tmp_path, capsys):
    folder = tmp_path / "locked"
    folder.mkdir(mode=0o555)
    assert cli(["sim", "preview", "--out", str(folder)]) == 1
    one_line_error(capsys, str(folder), "Permission denied")


# 6. Help and version


def test_help_lists_each_group_and_train_names_itself(capsys):
    assert cli(["data", "--help"]) == 0
    out = capsys.readouterr().out
    assert all(f"nrns data {c}" in out for c in ("videos", "import-realestate", "graphs", "info", "inspect"))
    assert cli(["eval", "--help"]) == 0
    assert "nrns eval run" in capsys.readouterr().out
    assert cli(["--version"]) == 0
    assert re.fullmatch(r"nrns \d+\.\d+\.\d+\n", capsys.readouterr().out)
    with pytest.raises(SystemExit):
        cli(["train", "--help"])
    assert capsys.readouterr().out.startswith("usage: nrns train ")
    with pytest.raises(SystemExit):
        cli(["train", "fit", "--trainer.max_epochz", "1"])
    assert "nrns train fit --help" in capsys.readouterr().err


# 7. The smaller ones


def test_an_override_before_a_config_file_is_refused(capsys):
    assert cli(["eval", "run", "--evaluation.max_steps=10", "--config", str(ROOT / "conf/eval/oracle.yaml")]) == 2
    assert "--evaluation.max_steps=10 comes before --config" in capsys.readouterr().err


def test_commands_print_nothing_from_miniworld(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "nrns.cli", "sim", "preview", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert result.returncode == 0 and "Falling back" not in result.stdout + result.stderr


def test_data_info_on_a_broken_dataset_says_the_totals_are_not_verified(toy_dataset, capsys):
    shard = toy_dataset / "videos" / "toy_v0001.npz"
    shard.write_bytes(shard.read_bytes()[:-10])
    assert cli(["data", "info", str(toy_dataset)]) == 1
    out = capsys.readouterr().out
    assert "verified  no: 1 of 2 shards are broken, the totals below are the manifest's" in out
    assert "toy_v0001: " in out and "truncated" in out


def test_graphs_from_a_shard_since_replaced_are_refused_then_rebuilt(toy_dataset, capsys):
    graphs = next((toy_dataset / "graphs").glob("*/"))
    entries = read_manifest(toy_dataset / MANIFEST)
    replaced = tiny_video(video_id="toy_v0001", frames=4)
    replaced.rgb = 255 - replaced.rgb
    entries[1] = {"file": entries[1]["file"], **write_shard(toy_dataset / entries[1]["file"], replaced)}
    (toy_dataset / MANIFEST).write_text(manifest_text(entries))
    with pytest.raises(GraphError, match=r"toy_v0001.npz: made from another version of video toy_v0001"):
        load_graphs(graphs)
    assert cli(["data", "graphs", f"--dataset={toy_dataset}", *ENCODER]) == 0
    err = capsys.readouterr().err
    assert "features" in err and "computing it again" in err and "building it again" in err
    assert [g.video_id for g in load_graphs(graphs)] == ["toy_v0000", "toy_v0001"]


def test_graphs_from_a_shard_since_corrupted_are_refused(toy_dataset):
    graphs = next((toy_dataset / "graphs").glob("*/"))
    shard = toy_dataset / "videos" / "toy_v0000.npz"
    data = bytearray(shard.read_bytes())
    data[-100] ^= 0x01  # same size; the manifest still lists the intact checksum
    shard.write_bytes(bytes(data))
    with pytest.raises(
        GraphError, match=r"toy_v0000.npz: its shard .* was corrupted or replaced after this file was made"
    ):
        load_graphs(graphs)


def test_a_damaged_line_in_the_middle_of_a_journal_is_refused(episodes, tmp_path, capsys):
    args = oracle_run(episodes, tmp_path, 20)
    assert cli(args) == 0
    journal = tmp_path / "episodes.jsonl"
    lines = journal.read_text().splitlines()
    damaged = "\n".join([lines[0], "garbage", *lines[1:]]) + "\n"
    journal.write_text(damaged)
    written = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    capsys.readouterr()
    assert cli(args) == 1
    one_line_error(capsys, f"{journal}: line 2 is not valid JSON", "journal is damaged")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == written, "nothing rewritten"


def test_an_import_from_missing_folders_writes_nothing(tmp_path, capsys):
    out = tmp_path / "re10k"
    assert (
        cli(
            [
                "data",
                "import-realestate",
                f"--source.cameras={tmp_path / 'nope'}",
                f"--source.frames={tmp_path}",
                f"--out={out}",
            ]
        )
        == 1
    )
    one_line_error(capsys, "nope: camera folder does not exist (source.cameras)")
    assert not out.exists()


def test_the_data_format_doc_names_the_shard_paths_the_writers_use():
    from nrns.data.videos import shard_file

    doc = (ROOT / "docs" / "data-format.md").read_text()
    assert (
        "videos/<scene>/<video_id>.npz" in doc
        and shard_file("apartment_00003", 7) == "videos/apartment_00003/apartment_00003_v0007.npz"
    )
    assert "videos/re10k/<clip>.npz" in doc
    source = (ROOT / "nrns" / "data" / "realestate.py").read_text()
    assert 'f"videos/re10k/{clip}.npz"' in source


# The code review's contracts


def test_a_bug_keeps_its_traceback(monkeypatch):
    import nrns.data.commands

    def broken(path: Path):
        raise ValueError("a bug, not bad input")

    broken.positional = ("path",)
    monkeypatch.setattr(nrns.data.commands, "info", broken)
    with pytest.raises(ValueError, match="a bug, not bad input"):
        cli(["data", "info", "somewhere"])


def test_oracle_settings_are_typed_configs():
    from nrns.agent.modules import OracleExplorableArea, OracleTarget
    from nrns.config import parse_command
    from nrns.eval.commands import run

    parsed = parse_command(
        "nrns eval run",
        run,
        [
            "--config",
            str(ROOT / "conf/eval/oracle.yaml"),
            "--agent.target.sight_distance=3",
            "--agent.explorable.detour=2",
        ],
    )
    agent = parsed.kwargs["agent"]
    assert isinstance(agent.target, OracleTarget) and agent.target.sight_distance == 3.0
    assert isinstance(agent.explorable, OracleExplorableArea) and agent.explorable.detour == 2.0
    assert "sight_distance: 3.0" in parsed.config_yaml


def test_the_target_oracle_sees_with_the_camera_it_is_given(apartment_sim):
    import math

    from nrns.agent.modules import GroundTruth, ModuleContext, OracleTarget
    from nrns.geometry import Pose2
    from nrns.sim.config import CameraConfig
    from nrns.sim.protocol import Observation
    from tests.helpers import room_with_a_block

    start = Pose2(2.0, 3.0, 0.0)
    goal = Pose2(2.0 + math.cos(math.radians(50)), 3.0 + math.sin(math.radians(50)), 0.0)  # 1 m away, 50 deg left
    apartment_sim.reset(room_with_a_block(), start)
    depth = np.full((120, 160), 5.0, dtype=np.float32)
    seen = Observation(np.zeros((120, 160, 3), np.uint8), depth, Pose2(0.0, 0.0, 0.0), False)
    for hfov, in_sight in ((120.0, 1.0), (90.0, 0.0)):
        oracle = OracleTarget().build(
            ModuleContext(CameraConfig(hfov_deg=hfov), GroundTruth(apartment_sim, start, goal))
        )
        assert oracle(None, None, seen).switch == in_sight


def test_the_agent_map_and_a_video_graph_give_g_d_the_same_arrays():
    """The agent's map, holding a video graph's nodes and edges, turns into exactly the
    arrays the dataset gives G_D; unexplored nodes are where G_EA puts them for both."""
    from nrns.agent.topomap import Node, TopologicalMap
    from nrns.explorable import frontier_spot
    from nrns.geometry import Pose2

    video = tiny_video(frames=8)
    features = np.random.default_rng(1).normal(size=(8, 512)).astype(np.float32)
    graph = build_graph(video, features)
    poses = [Pose2.from_array(p) for p in graph.pose]
    topomap = TopologicalMap(
        nodes=[Node(p, bool(e), f if e else None) for p, e, f in zip(poses, graph.explored, graph.feature)]
    )
    topomap.edges = {(int(a), int(b)) for a, b in graph.edge_index.T if a < b}
    arrays = topomap.graph_arrays()
    np.testing.assert_array_equal(arrays["x"], graph.feature)
    np.testing.assert_array_equal(arrays["edge_index"], graph.edge_index)
    np.testing.assert_array_equal(arrays["edge_attr"], graph.edge_attr)
    np.testing.assert_array_equal(
        graph_arrays(poses, graph.feature, graph.explored, topomap.edges)["edge_attr"], graph.edge_attr
    )
    for node in np.nonzero(~graph.explored)[0]:
        parent = poses[graph.parent[node]]
        bearing = np.arctan2(*(poses[node].xy - parent.xy)[::-1]) - parent.heading
        np.testing.assert_allclose(frontier_spot(parent, bearing).xy, poses[node].xy, atol=1e-9)
        parent_map = TopologicalMap(nodes=[Node(parent, True, features[0])])
        added = parent_map.add_frontier(0, float(bearing))
        np.testing.assert_allclose(parent_map.nodes[added].pose.xy, poses[node].xy, atol=1e-9)


def test_the_recorder_reads_only_the_trace_of_the_agent():
    for path in (ROOT / "nrns" / "viz").glob("*.py"):
        tree = ast.parse(path.read_text())
        imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module}
        imported |= {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
        from_agent = {m for m in imported if m.startswith("nrns.agent")}
        assert from_agent <= {"nrns.agent.trace"}, (path.name, from_agent)


def test_the_feature_cache_records_its_shard(toy_dataset):
    cache = next((toy_dataset / "features").glob("*/toy_v0000.npz"))
    with np.load(cache) as archive:
        assert (
            str(archive["source_sha256"]) == json.loads((toy_dataset / MANIFEST).read_text().splitlines()[0])["sha256"]
        )
