"""The baselines: BC w/ ResNet + GRU (training data, Lightning CLI, agent in the runner) and
the random-frontier agent; and ablation sweeps."""

import csv
import json
import math

import numpy as np
import pytest
import torch

from nrns.agent.behavior import BCAgentSpec, BCMapAgentSpec
from nrns.agent.metric_map import MetricMapConfig, RecentMap
from nrns.agent.modules import RandomDistance
from nrns.agent.nrns_agent import NRNSAgentSpec
from nrns.cli import main as cli
from nrns.data.datamodules import BehaviorData
from nrns.errors import CheckpointError, ConfigError
from nrns.eval.episodes import EpisodeGenerationConfig, generate_episodes, load_episodes, save_episodes
from nrns.eval.runner import RESULTS, EvalConfig, episode_seed, lockstep_groups, run_episode, run_evaluation
from nrns.eval.sweep import SweepRow, run_sweep
from nrns.geometry import Pose2
from nrns.models.behavior import BehaviorCloningNetwork
from nrns.models.encoder_config import AgentEncoderConfig, EncoderConfig
from nrns.sim.config import WorldConfig
from nrns.sim.protocol import Action
from nrns.viz.readback import recording_rows
from tests.helpers import ROOT, all_oracle_agent, evaluate, fast_fit_args, rerun_verify

ENCODER = EncoderConfig(input_height=48, input_width=64)
AGENT_ENCODER = AgentEncoderConfig(input_height=48, input_width=64)


def datasets(tiny_graphs):
    return {split: folder.parent.parent for split, folder in tiny_graphs.items()}


def bc_fit(model: str, tiny_graphs, out) -> list[str]:
    """`nrns train fit` of a BC baseline (conf/train/MODEL.yaml) for one batch on the tiny videos."""
    folders = datasets(tiny_graphs)
    data = [f"--data.init_args.train_dataset={folders['train']}", f"--data.init_args.val_dataset={folders['val']}"]
    encoder = ["--data.init_args.encoder.input_height=48", "--data.init_args.encoder.input_width=64"]
    return fast_fit_args(model, [*data, *encoder], out)


def test_behavior_sequences_end_with_stop_at_the_goal_frame(tiny_graphs):
    data = BehaviorData(
        train_dataset=datasets(tiny_graphs)["train"],
        val_dataset=datasets(tiny_graphs)["val"],
        encoder=ENCODER,
        sequences_per_video=5,
        max_length=12,
    )
    data.setup("fit")
    sequences = data.datasets["train"]
    assert len(sequences) == 6 * 5
    for index in range(len(sequences)):
        item = sequences[index]
        video, start, end = sequences.segments[index]
        length = int(item["mask"].sum())
        assert length == end - start + 1 <= 12
        assert item["action"][length - 1] == Action.STOP, "the goal frame's action is STOP"
        torch.testing.assert_close(item["goal"], item["current"][length - 1])
        torch.testing.assert_close(
            item["action"][: length - 1], torch.from_numpy(sequences.actions[video][start:end]).long()
        )


def test_bc_fast_dev_run_through_the_cli_and_the_agent_runs_in_the_evaluator(tiny_graphs, tmp_path, apartment_sim):
    assert cli(bc_fit("bc", tiny_graphs, tmp_path)) == 0
    checkpoint = tmp_path / "checkpoints" / "network.pt"
    BehaviorCloningNetwork().load_state_dict(torch.load(checkpoint, weights_only=True)["state_dict"])
    episodes = tmp_path / "episodes.json.gz"
    save_episodes(
        episodes, generate_episodes(apartment_sim, EpisodeGenerationConfig(scenes=1, per_setting=1, seed=5))[:2]
    )
    spec = BCAgentSpec(checkpoint=checkpoint, encoder=AGENT_ENCODER)
    records = evaluate(spec, episodes, tmp_path / "eval", 20, record="all", lockstep=12)
    assert len(records) == 2 and all(0 < r["metrics"]["steps"] <= 20 for r in records)
    # The two episodes of one scene ran side by side, their frames encoded together: each as alone.
    both = load_episodes(episodes)
    assert lockstep_groups(WorldConfig(), spec, both, 12) == [tuple(both)]
    assert lockstep_groups(WorldConfig(), spec, both, 1) == [(e,) for e in both]
    alone = [run_episode(apartment_sim, spec, WorldConfig(), e, episode_seed(0, e.episode_id), 20) for e in both]
    assert [r["metrics"] for r in records] == [r["metrics"] for r in alone]
    torch_spec = BCAgentSpec(
        checkpoint=checkpoint, encoder=AgentEncoderConfig(input_height=48, input_width=64, runtime="torch")
    )
    assert lockstep_groups(WorldConfig(), torch_spec, both, 12) == [(e,) for e in both]
    assert "BC w/ ResNet + GRU" in (tmp_path / "eval" / "results.md").read_text()
    # Recordings of a map-less agent: what it saw and where it went, no graph.
    recordings = sorted((tmp_path / "eval" / "recordings").glob("*.rrd"))
    assert len(recordings) == 2
    rerun_verify(recordings)
    rows = recording_rows(tmp_path / "eval" / "recordings" / f"{records[0]['episode_id']}.rrd")
    assert len(rows["/camera/rgb"]) >= records[0]["metrics"]["steps"] and not any(
        e.startswith("/world/graph") for e in rows
    )


def test_metric_map_places_what_depth_shows_around_the_agent():
    config = MetricMapConfig(size=32, cell_size=0.2, window=2)
    recent = RecentMap(config, hfov_deg=120.0, sensor_height=1.25)
    start = Pose2(0.0, 0.0, 0.0)
    recent.add(start, np.full((120, 160), 2.0, np.float32))  # a wall 2 m ahead
    grid = recent.grid(start)
    assert set(np.nonzero(grid[0].any(axis=1))[0]) == {26}, "rows run forward from the centre: 16 + 2 m / 0.2 m"
    turned = recent.grid(Pose2(0.0, 0.0, math.pi / 2))
    assert set(np.nonzero(turned[0].any(axis=0))[0]) == {6}, "turned left, the wall is 2 m to the right"
    for _ in range(2):
        recent.add(start, np.full((120, 160), 1.0, np.float32))
    assert set(np.nonzero(recent.grid(start)[0].any(axis=1))[0]) == {21}, "the map holds the last 2 frames"


def test_bc_with_a_metric_map_trains_and_runs_in_the_evaluator(tiny_graphs, tmp_path, apartment_sim, capsys):
    fit = bc_fit("bc_map", tiny_graphs, tmp_path)
    mismatch = [f"--trainer.default_root_dir={tmp_path / 'mismatch'}", "--data.init_args.metric_map.size=16"]
    assert cli([*fit, *mismatch]) == 2
    assert "must be the network's metric_map" in capsys.readouterr().err
    assert cli(fit) == 0
    episodes = tmp_path / "episodes.json.gz"
    save_episodes(
        episodes, generate_episodes(apartment_sim, EpisodeGenerationConfig(scenes=1, per_setting=1, seed=5))[:1]
    )
    spec = BCMapAgentSpec(checkpoint=tmp_path / "checkpoints" / "network.pt", encoder=AGENT_ENCODER)
    (record,) = evaluate(spec, episodes, tmp_path / "eval", 10)
    assert 0 < record["metrics"]["steps"] <= 10
    assert "BC w/ ResNet + Metric Map" in (tmp_path / "eval" / "results.md").read_text()


def test_bc_agent_needs_a_checkpoint():
    with pytest.raises(CheckpointError, match="agent.checkpoint is needed"):
        BCAgentSpec().check()


@pytest.fixture(scope="module")
def sweep_episodes(tmp_path_factory, apartment_sim):
    path = tmp_path_factory.mktemp("sweep") / "episodes.json.gz"
    save_episodes(path, generate_episodes(apartment_sim, EpisodeGenerationConfig(scenes=2, per_setting=1, seed=7)))
    return path


def test_sweep_runs_every_row_into_one_table_and_resumes(sweep_episodes, tmp_path):
    rows = [
        SweepRow("all oracle", oracle=["explorable", "target", "distance"]),
        SweepRow("random frontier", oracle=["explorable", "target"], distance=RandomDistance()),
    ]
    config = EvalConfig(episodes=sweep_episodes, max_steps=80)
    records = run_sweep(
        WorldConfig(), NRNSAgentSpec(), rows, config, tmp_path, workers=1, progress=False, record="failures"
    )
    assert set(records) == {"all oracle", "random frontier"}
    for row in rows:
        failed = sorted(f"{r['episode_id']}.rrd" for r in records[row.name] if r["metrics"]["success"] < 1)
        assert sorted(p.name for p in (tmp_path / row.slug / "recordings").glob("*")) == failed
        rerun_verify(sorted((tmp_path / row.slug / "recordings").glob("*.rrd")))
    assert all(len(r) == 6 for r in records.values())
    table = list(csv.DictReader((tmp_path / "results.csv").open()))
    assert {(r["agent"], r["path_type"], r["difficulty"]) for r in table} == {
        (a, p, d) for a in records for p in ("straight", "curved") for d in ("easy", "medium", "hard")
    }
    markdown = (tmp_path / "results.md").read_text()
    assert "| all oracle |" in markdown and "| random frontier |" in markdown and "G_D random" in markdown
    # Resume: drop one finished episode of one row; a rerun redoes only that one, same tables.
    journal = tmp_path / "random_frontier" / RESULTS
    lines = journal.read_text().splitlines()
    journal.write_text("\n".join(lines[:-1]) + "\n")
    before = (tmp_path / "results.csv").read_text()
    again = run_sweep(WorldConfig(), NRNSAgentSpec(), rows, config, tmp_path, workers=1, progress=False)
    assert (tmp_path / "results.csv").read_text() == before
    assert [r["metrics"] for r in again["random frontier"]] == [r["metrics"] for r in records["random frontier"]]


def test_sweep_rows_need_distinct_names(tmp_path):
    with pytest.raises(ConfigError, match="distinct names"):
        run_sweep(WorldConfig(), NRNSAgentSpec(), [SweepRow("a b"), SweepRow("a-b")], EvalConfig(), tmp_path)


def test_random_frontier_agent_differs_from_the_oracle_distance(sweep_episodes, tmp_path):
    oracle = all_oracle_agent()
    random = oracle.with_settings(distance=RandomDistance())
    config = EvalConfig(episodes=sweep_episodes, max_steps=80)
    a = run_evaluation(WorldConfig(), oracle, config, tmp_path / "oracle", workers=1, progress=False)
    b = run_evaluation(WorldConfig(), random, config, tmp_path / "random", workers=1, progress=False)
    again = run_evaluation(WorldConfig(), random, config, tmp_path / "random_again", workers=1, progress=False)
    assert [r["metrics"] for r in b] == [r["metrics"] for r in again], "seeded per episode"
    assert np.mean([r["metrics"]["spl"] for r in a]) > np.mean([r["metrics"]["spl"] for r in b])
    assert json.loads((tmp_path / "random" / RESULTS).read_text().splitlines()[0])["metrics"]


def test_a_sweep_row_can_add_the_last_mile():
    from nrns.agent.last_mile import LastMileConfig
    from nrns.eval.sweep import Oracles

    row = SweepRow("all learned + last mile", last_mile=LastMileConfig(keypoints="orb"))
    agent, _ = row.apply(NRNSAgentSpec(), Oracles(), 0)
    assert agent.last_mile == LastMileConfig(keypoints="orb") and "last mile orb" in agent.label
    assert SweepRow("all learned").apply(agent, Oracles(), 1)[0].last_mile == agent.last_mile


def ablation_rows() -> dict:
    """The agent of each row of conf/sweep/ablation.yaml, by row name."""
    from nrns.config import parse_command
    from nrns.eval.commands import sweep

    parsed = parse_command("nrns sweep", sweep, ["--config", str(ROOT / "conf/sweep/ablation.yaml")]).kwargs
    return {row.name: row.apply(parsed["agent"], parsed["oracles"], i)[0] for i, row in enumerate(parsed["rows"])}


def test_the_ablation_sweeps_last_mile_row_aligns_the_view_densely():
    from nrns.agent.last_mile import DenseAlignmentConfig

    agent = ablation_rows()["all learned + last mile"]
    assert agent.last_mile.dense == DenseAlignmentConfig(min_correlation=0.8) and agent.last_mile.within == 1.5
    assert "last mile dense" in agent.label
    assert not agent.approach.scan and agent.approach.stop_similarity == 0.915
    assert agent.approach.head_back_to == "likeness" and agent.approach.head_back_reach == 0.125


def test_the_ablation_sweeps_learned_g_t_rows_scan_for_a_view_alike():
    from nrns.agent.nrns_agent import GoalApproach

    rows = ablation_rows()
    checked = GoalApproach(
        confirm=True,
        scan=True,
        stop_similarity=0.96,
        head_back=True,
        head_back_to="likeness",
        head_back_reach=0.125,
        likeness_stride=2,
    )
    for name in ("G_EA + G_T learned", "all learned", "random frontier"):
        assert rows[name].approach == checked, name
    assert rows["all learned + last mile"].approach.likeness_stride == 2
    assert rows["all oracle"].approach == GoalApproach()


def test_another_encoders_stop_likeness_replaces_the_rows_own_where_named(capsys):
    from nrns.config import parse_command
    from nrns.eval.commands import sweep
    from nrns.eval.sweep import with_stop_similarities

    argv = ["--config", str(ROOT / "conf/sweep/ablation.yaml")]
    argv += ["--stop_similarities", '{"all learned": 0.97, "all learned + last mile": 0.94}']
    parsed = parse_command("nrns sweep", sweep, argv).kwargs
    rows = {row.name: row for row in with_stop_similarities(parsed["rows"], parsed["stop_similarities"])}
    assert rows["all learned"].approach.stop_similarity == 0.97 and rows["all learned"].approach.scan
    assert rows["all learned + last mile"].approach.stop_similarity == 0.94
    assert rows["random frontier"].approach.stop_similarity == 0.96, "a row not named keeps its own"
    with pytest.raises(ConfigError, match=r"names no row of the sweep: \['all lerned'\]"):
        with_stop_similarities(parsed["rows"], {"all lerned": 0.97})
    with pytest.raises(ConfigError, match=r"rows\[0\] \(all oracle\) a likeness, but its approach checks none"):
        with_stop_similarities(parsed["rows"], {"all oracle": 0.97})


def test_a_sweep_row_can_close_in_on_the_goal_its_own_way():
    from nrns.agent.nrns_agent import GoalApproach
    from nrns.eval.sweep import Oracles

    checked = GoalApproach(confirm=True, stop_similarity=0.9)
    agent, _ = SweepRow("all learned", approach=checked).apply(NRNSAgentSpec(), Oracles(), 0)
    assert agent.approach == checked and agent.needs_features
    oracle, _ = SweepRow("all oracle", oracle=["explorable", "target", "distance"]).apply(NRNSAgentSpec(), Oracles(), 1)
    assert oracle.approach == GoalApproach() and not oracle.needs_features
