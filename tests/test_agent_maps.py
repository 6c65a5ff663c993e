"""G_D samples from the agent's own maps: recorded decision by decision, stored once per
node feature, read back as the maps G_D saw, collected resumably, and trained on."""

import json

import numpy as np
import pytest
import torch

from nrns.agent.last_mile import LastMileConfig
from nrns.agent.modules import OracleDistance
from nrns.agent.topomap import MapConfig, TopologicalMap
from nrns.cli import main as cli
from nrns.data.agent_maps import JOURNAL, MAPS, EpisodeMaps, MapRecorder, collect_agent_maps
from nrns.data.datamodules import _AgentMapSamples
from nrns.data.npz import write_npz
from nrns.errors import CheckpointError, GraphError, InputError, RunFolderError
from nrns.eval.episodes import EpisodeGenerationConfig, generate_episodes, save_episodes
from nrns.eval.runner import EvalConfig
from nrns.geometry import Pose2
from nrns.models.checkpoints import save_network
from nrns.models.distance import DistanceNetwork, start_from
from nrns.sim.config import WorldConfig
from tests.helpers import ROOT, all_oracle_agent


def feature(value: float) -> np.ndarray:
    return np.full(512, value, dtype=np.float32)


def test_each_decision_reads_back_as_the_map_g_d_saw_with_each_feature_stored_once(tmp_path):
    topomap, recorder, goal = TopologicalMap(MapConfig()), MapRecorder(), feature(9.0)
    first = topomap.add_explored(Pose2(0.0, 0.0, 0.0), feature(1.0))
    topomap.add_frontier(first, 0.0)
    topomap.add_frontier(first, np.pi / 2)
    seen = [topomap.graph_arrays()]
    recorder.add(topomap, goal, np.array([4.0, 3.0, np.inf]))  # the left spot is off the floor
    second = topomap.add_explored(topomap.nodes[1].pose, feature(2.0), previous=first)  # walks to the spot ahead
    topomap.add_frontier(second, 0.0)
    seen.append(topomap.graph_arrays())
    recorder.add(topomap, goal, np.array([4.0, 3.0, np.inf, 2.0]))
    recorder.maps().save(tmp_path / "ep.npz")

    maps = EpisodeMaps.load(tmp_path / "ep.npz")
    assert maps.decisions == 2 and len(maps.features) == 2, "node 0's feature is stored once for both decisions"
    for decision, arrays in enumerate(seen):
        sample = maps.sample(decision)
        for name in ("x", "edge_index", "edge_attr"):
            np.testing.assert_allclose(getattr(sample, name), arrays[name], atol=1e-6)
        np.testing.assert_array_equal(sample.goal, goal)
    np.testing.assert_array_equal(maps.sample(0).frontier, [False, True, False])
    np.testing.assert_array_equal(maps.sample(1).frontier, [False, False, False, True])
    np.testing.assert_array_equal(maps.sample(1).spot, maps.sample(1).frontier)
    assert maps.sample(1).distance[3] == pytest.approx(2.0)


def test_a_damaged_or_foreign_map_file_is_named_with_its_field(tmp_path):
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(GraphError, match="bad.npz: not a readable .npz"):
        EpisodeMaps.load(tmp_path / "bad.npz")
    write_npz(tmp_path / "graph.npz", {"pose": np.zeros((2, 3))})
    with pytest.raises(GraphError, match="graph.npz: field explored is missing: not an agent-map file"):
        EpisodeMaps.load(tmp_path / "graph.npz")
    recorder, topomap = MapRecorder(), TopologicalMap(MapConfig())
    topomap.add_frontier(topomap.add_explored(Pose2(0.0, 0.0, 0.0), feature(1.0)), 0.0)
    recorder.add(topomap, feature(2.0), np.array([1.0, 2.0]))
    maps = recorder.maps()
    maps.feature_row = np.array([3, -1], dtype=np.int32)
    maps.save(tmp_path / "rows.npz")
    with pytest.raises(GraphError, match="rows.npz: field feature_row points outside features"):
        EpisodeMaps.load(tmp_path / "rows.npz")


@pytest.fixture(scope="module")
def train_episodes(tmp_path_factory, apartment_sim):
    path = tmp_path_factory.mktemp("episodes") / "episodes.json.gz"
    config = EpisodeGenerationConfig(split="train", scenes=2, per_setting=1, seed=5)
    save_episodes(path, generate_episodes(apartment_sim, config)[:3])
    return path


def test_collection_keeps_every_decision_with_true_distances_and_resumes(train_episodes, tmp_path):
    world, agent = WorldConfig(), all_oracle_agent()
    config = EvalConfig(episodes=train_episodes, max_steps=150)
    records = collect_agent_maps(world, agent, config, tmp_path, workers=1)
    assert len(records) == 3 and sum(r["decisions"] for r in records) > 0
    for record in records:
        maps = EpisodeMaps.load(tmp_path / MAPS / f"{record['episode_id']}.npz")
        assert maps.decisions == record["decisions"]
        for decision in range(maps.decisions):
            sample = maps.sample(decision)
            assert np.isfinite(sample.distance).all() and (sample.x[sample.frontier] == 0).all()
            assert (np.abs(sample.x[~sample.frontier]).sum(axis=1) > 0).sum() >= 1, "explored nodes carry features"
    journal = (tmp_path / JOURNAL).read_text()
    assert collect_agent_maps(world, agent, config, tmp_path, workers=1) == records
    assert (tmp_path / JOURNAL).read_text() == journal, "a finished collection runs nothing again"
    with pytest.raises(RunFolderError, match="agent maps"):
        collect_agent_maps(world, agent, EvalConfig(episodes=train_episodes, max_steps=90), tmp_path, workers=1)


def test_g_d_fine_tunes_on_agent_maps_through_the_cli(train_episodes, tmp_path):
    maps = tmp_path / "maps"
    collect_agent_maps(WorldConfig(), all_oracle_agent(), EvalConfig(episodes=train_episodes, max_steps=150), maps, 1)
    start = DistanceNetwork(conv="transformer")
    save_network(start, tmp_path / "start.pt")
    args = [
        "train",
        "fit",
        "--config",
        str(ROOT / "conf/train/distance_agent_maps.yaml"),
        "--trainer.fast_dev_run=true",
        f"--trainer.default_root_dir={tmp_path / 'run'}",
        "--trainer.accelerator=cpu",
        "--trainer.enable_progress_bar=false",
        "--tracking.enabled=false",
        f"--model.init_args.init_from={tmp_path / 'start.pt'}",
        f"--data.init_args.train_maps={maps}",
        f"--data.init_args.val_maps={maps}",
        "--data.init_args.num_workers=0",
    ]
    samples = _AgentMapSamples(maps, None, 0)
    files, decisions = samples.items.T
    assert (np.diff(decisions) >= 0).all() and files[0] != files[1], "episodes in turn: neighbours have other goals"
    assert cli(args) == 0
    exported = torch.load(tmp_path / "run" / "checkpoints" / "network.pt", weights_only=True)
    assert exported["init_args"] == start.init_args
    assert json.loads((tmp_path / "run" / "checkpoints" / "network.json").read_text())["monitor"] == "val/rank_acc"


def test_fine_tuning_starts_from_the_weights_given_and_refuses_another_network(tmp_path):
    trained = DistanceNetwork(hidden_dim=64)
    torch.nn.init.normal_(trained.out.weight)
    save_network(trained, tmp_path / "network.pt")
    network = DistanceNetwork(hidden_dim=64)
    start_from(network, tmp_path / "network.pt", "model.init_args.init_from")
    assert torch.equal(network.out.weight, trained.out.weight)
    with pytest.raises(CheckpointError, match=r"hidden_dim 64 \(configured 512\).*model.init_args.init_from"):
        start_from(DistanceNetwork(), tmp_path / "network.pt", "model.init_args.init_from")


def test_recorded_distance_drives_as_its_driver():
    from nrns.data.agent_maps import RecordedDistance

    recorded = RecordedDistance(OracleDistance())
    assert recorded.kind == "oracle" and recorded.needs_truth and recorded.checkpoints() == {}


def likeness_tool():
    import importlib.util

    spec = importlib.util.spec_from_file_location("likeness", ROOT / "tools" / "check_goal_likeness_on_agent_maps.py")
    likeness = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(likeness)
    return likeness


def test_views_rendered_again_give_the_features_the_agent_saw(train_episodes, tmp_path, capsys):
    """The tool renders each explored node's view again from the maps' poses: with the
    agent's own encoder it must give back the stored likeness; keypoints match the goal
    image best where the view is the goal's; G_D's frontier pick with an overwhelming weight
    on the parent view's cue is the cue's own pick."""
    from nrns.eval.episodes import load_episodes
    from nrns.models.encoder import inference_encoder
    from nrns.sim.embedded.world import EmbeddedSimulator

    tool, world, agent = likeness_tool(), WorldConfig(), all_oracle_agent()
    records = collect_agent_maps(world, agent, EvalConfig(episodes=train_episodes, max_steps=80), tmp_path, workers=1)
    episode, sim = load_episodes(train_episodes)[0], EmbeddedSimulator(world)
    maps = EpisodeMaps.load(tmp_path / MAPS / f"{episode.episode_id}.npz")
    views, goal_view = tool.node_views(maps, episode, sim)
    assert len(views) == len(maps.features) >= 2
    np.testing.assert_allclose(
        tool.encoder_cue(views, goal_view, inference_encoder(agent.encoder)),
        tool.cosine(maps.features, maps.goal),
        atol=1e-4,
        err_msg="float32 poses: the same views within rounding",
    )
    matches = tool.keypoint_cue([goal_view, *views], goal_view, LastMileConfig(), world.camera.hfov_deg)
    assert matches[0] > matches[1:].max()

    tool.likeness_on_agent_maps(tmp_path)
    tool.likeness_on_agent_maps(tmp_path, train_episodes, world, encoder=agent.encoder)
    own, rendered = (line.rsplit("; cue: ", 1) for line in capsys.readouterr().out.splitlines())
    assert own[0] == rendered[0] and own[1] == "the maps' own features" and rendered[1] == agent.encoder.description
    assert sum(r["decisions"] for r in records) > 0
    with pytest.raises(InputError, match="episodes_sha256"):
        tool.likeness_on_agent_maps(tmp_path, tmp_path / JOURNAL, world)

    torch.manual_seed(0)
    network = DistanceNetwork().eval()
    cue_of = lambda maps, _: tool.cosine(maps.features, maps.goal)  # noqa: E731
    frontier = tool.check(tmp_path, cue_of, network, (0.0, 1e6))["frontier"]
    by_cue = []
    for path in sorted((tmp_path / MAPS).glob("*.npz")):
        episode_maps = EpisodeMaps.load(path)
        for decision in range(episode_maps.decisions):
            nodes = slice(episode_maps.node_ptr[decision], episode_maps.node_ptr[decision + 1])
            spots = ~episode_maps.explored[nodes] & np.isfinite(episode_maps.distance[nodes])
            if spots.sum() >= 2:
                parent = tool.parent_cue(episode_maps, decision, cue_of(episode_maps, path.stem))[spots]
                predicted = tool.gd_prediction(network, episode_maps, decision)[spots]
                best_parent = parent >= parent.max() - 1e-9  # G_D breaks the cue's ties
                score = np.where(best_parent, -predicted, -np.inf)
                by_cue.append(tool.pick(score, episode_maps.distance[nodes][spots])[0])
    assert frontier[0] == len(by_cue) > 0
    assert frontier[2][1e6][0] == pytest.approx(np.mean(by_cue))


def test_the_place_most_like_the_goal_is_scored_against_the_closest():
    tool = likeness_tool()
    goal = np.array([1.0, 0.0])
    likeness = tool.cosine(np.array([[0.0, 1.0], [1.0, 0.1], [1.0, 1.0]]), goal)  # node 1 most like the goal
    assert tool.pick(likeness, np.array([1.0, 3.0, 2.0])) == pytest.approx((0.0, 1 / 3, 2.0))
    assert tool.pick(likeness, np.array([4.0, 0.5, 0.5])) == pytest.approx((1.0, 2 / 3, 0.0))
    tied = np.array([3.0, 0.0, 3.0])  # keypoint counts: nodes 0 and 2 share the pick
    assert tool.pick(tied, np.array([1.0, 3.0, 2.0])) == pytest.approx((0.5, 1 / 3, 0.5))
