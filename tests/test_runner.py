"""The NRNS agent with oracles, and the resumable evaluation runner."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from nrns.agent.modules import (
    DistanceModule,
    LearnedDistance,
    OracleExplorableArea,
    OracleTarget,
    RandomDistance,
    TargetEstimate,
)
from nrns.agent.nrns_agent import GoalApproach, NRNSAgent, NRNSAgentSpec
from nrns.errors import CheckpointError, ConfigError
from nrns.eval.episodes import Episode, EpisodeGenerationConfig, generate_episodes, save_episodes
from nrns.eval.runner import RESULTS, EvalConfig, run_episode, run_evaluation, select_episodes
from nrns.geometry import Pose2
from nrns.sim.config import WorldConfig
from nrns.sim.protocol import Action
from tests.helpers import ROOT, RoomSim, all_oracle_agent, goal_ahead, rerun_verify, room_with_a_block

ORACLES = all_oracle_agent()
ORACLE_EVAL = [  # `nrns eval run` of ORACLES, in a process of its own (untracked: MLflow's start costs seconds)
    sys.executable,
    "-m",
    "nrns.cli",
    "eval",
    "run",
    "--agent.explorable=OracleExplorableArea",
    "--agent.target=OracleTarget",
    "--agent.distance=OracleDistance",
    "--tracking.enabled=false",
]


def test_oracle_agent_reaches_a_goal_behind_a_block(apartment_sim):
    room = room_with_a_block()
    episode = Episode("room_ep0000", "room", Pose2(1.2, 3.0, 0.0), Pose2(6.8, 3.0, 0.0), 6.0, 5.6, "curved", "hard")
    apartment_sim.load(room)
    record = run_episode(RoomSim(apartment_sim, room), ORACLES, WorldConfig(), episode, seed=0, max_steps=300)
    assert record["metrics"]["success"] == 1.0 and record["metrics"]["habitat_success"] == 1.0
    assert record["metrics"]["collisions"] <= 1


def test_agents_with_oracles_need_ground_truth():
    with pytest.raises(ValueError, match="needs ground truth"):
        NRNSAgent(ORACLES, WorldConfig().camera, WorldConfig().agent)
    with pytest.raises(CheckpointError, match="agent.distance.checkpoint is needed"):
        LearnedDistance().check("agent.distance")


@pytest.fixture(scope="module")
def episode_file(tmp_path_factory, apartment_sim):
    path = tmp_path_factory.mktemp("episodes") / "episodes.json.gz"
    save_episodes(path, generate_episodes(apartment_sim, EpisodeGenerationConfig(scenes=2, per_setting=1, seed=3)))
    return path


def metrics_by_episode(folder: Path) -> dict:
    records = [json.loads(line) for line in (folder / RESULTS).read_text().splitlines()]
    return {r["episode_id"]: r["metrics"] for r in records}


def test_resume_after_a_kill_gives_the_same_results(episode_file, tmp_path):
    config = EvalConfig(episodes=episode_file, max_steps=120, seed=1)
    reference = tmp_path / "reference"
    run_evaluation(WorldConfig(), ORACLES, config, reference, workers=1, progress=False)
    killed = tmp_path / "killed"
    args = [
        *ORACLE_EVAL,
        f"--out={killed}",
        "--workers=1",
        f"--evaluation.episodes={episode_file}",
        "--evaluation.max_steps=120",
        "--evaluation.seed=1",
        "--record=all",
    ]
    process = subprocess.Popen(
        args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    deadline = time.time() + 300
    while time.time() < deadline and process.poll() is None:
        if (killed / RESULTS).exists() and (killed / RESULTS).read_text().count("\n") >= 2:
            break
        time.sleep(0.05)
    assert process.poll() is None, "the evaluation finished before it could be killed"
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    assert not (killed / "results.md").exists()
    with open(killed / RESULTS, "a") as handle:
        handle.write('{"episode_id": "apartm')  # a line cut short by the kill
    run_evaluation(WorldConfig(), ORACLES, config, killed, workers=1, progress=False, record="all")
    assert metrics_by_episode(killed) == metrics_by_episode(reference)
    # Every episode recorded once, whole: the one in flight at the kill was recorded again.
    recordings = sorted((killed / "recordings").iterdir())
    assert [p.name for p in recordings] == sorted(f"{e}.rrd" for e in metrics_by_episode(killed))
    rerun_verify(recordings)
    assert (killed / "results.csv").read_text() == (reference / "results.csv").read_text()
    table = (killed / "results.md").read_text()
    assert "| Straight |" in table and "G_EA oracle, G_T oracle, G_D oracle" in table and "sliding on" in table
    assert (killed / "results.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_shards_in_separate_processes_add_up_to_the_unsharded_run(episode_file, tmp_path):
    from nrns.cli import main as cli

    config = EvalConfig(episodes=episode_file, max_steps=80, per_setting=1, seed=1)
    reference = tmp_path / "reference"
    run_evaluation(WorldConfig(), ORACLES, config, reference, workers=1, progress=False, record="failures")
    sharded = tmp_path / "sharded"
    args = [
        *ORACLE_EVAL,
        f"--evaluation.episodes={episode_file}",
        "--evaluation.max_steps=80",
        "--evaluation.per_setting=1",
        "--evaluation.seed=1",
        f"--out={sharded}",
        "--workers=1",
    ]
    first = subprocess.run([*args, "--shard=1/2"], cwd=ROOT, capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    assert not (sharded / "results.md").exists() and "the tables follow the last shard" in first.stderr
    assert cli(["eval", "merge", str(sharded)]) == 1, "a shard is missing"
    assert subprocess.run([*args, "--shard=2/2"], cwd=ROOT, stderr=subprocess.DEVNULL).returncode == 0
    assert metrics_by_episode(sharded) == metrics_by_episode(reference)
    assert list(metrics_by_episode(sharded)) == [e.episode_id for e in select_episodes(config)]
    assert (sharded / "results.csv").read_bytes() == (reference / "results.csv").read_bytes()
    assert sorted(p.name for p in (sharded / "recordings").iterdir()) == sorted(
        p.name for p in (reference / "recordings").iterdir()
    )
    (sharded / "results.csv").unlink()
    assert cli(["eval", "merge", str(sharded)]) == 0
    assert (sharded / "results.csv").read_bytes() == (reference / "results.csv").read_bytes()
    assert cli([*args[3:], "--shard=3/2"]) == 2, "a shard beyond the count is refused"


@pytest.mark.parametrize(
    "goal, depth_ahead, in_sight",
    [
        (Pose2(3.5, 3.0, 0.0), 4.0, True),  # 1.5 m ahead, the view reaches 4 m
        (Pose2(3.5, 3.0, 0.0), 0.8, False),  # a wall 0.8 m ahead hides it
        (Pose2(4.5, 3.0, 0.0), 4.0, False),  # 2.5 m: beyond sight distance
        (Pose2(1.0, 3.0, 0.0), 4.0, False),  # behind the agent
    ],
)
def test_target_oracle_sees_the_goal_only_when_nothing_hides_it(apartment_sim, goal, depth_ahead, in_sight):
    from nrns.agent.modules import GroundTruth, ModuleContext, OracleTarget
    from nrns.sim.protocol import Observation

    apartment_sim.load(room_with_a_block())
    start = Pose2(2.0, 3.0, 0.0)
    apartment_sim.reset(room_with_a_block(), start)
    oracle = OracleTarget().build(ModuleContext(WorldConfig().camera, GroundTruth(apartment_sim, start, goal)))
    depth = np.full((120, 160), depth_ahead, dtype=np.float32)
    estimate = oracle(None, None, Observation(np.zeros((120, 160, 3), np.uint8), depth, Pose2(0.0, 0.0, 0.0), False))
    assert estimate.switch == (1.0 if in_sight else 0.0)
    assert estimate.distance == pytest.approx(math.hypot(goal.x - start.x, goal.y - start.y))


class _ShortSightedTarget(OracleTarget):
    """A G_T that sees the goal up to 3.5 m but reports it at most 1.8 m away, as a G_T
    whose distance head only learnt positives within 2 m does."""

    def __init__(self):
        super().__init__(sight_distance=3.5)

    def build(self, context):
        target = super().build(context)

        def short(current_feature, goal_feature, observation):
            estimate = target(current_feature, goal_feature, observation)
            return TargetEstimate(estimate.switch, min(estimate.distance, 1.8), estimate.bearing)

        return short


@pytest.mark.parametrize("closed_loop", [True, False])
def test_a_switch_that_fires_far_away_ends_the_episode_only_in_open_loop(apartment_sim, closed_loop):
    spec = ORACLES.with_settings(target=_ShortSightedTarget(), approach=GoalApproach(closed_loop=closed_loop))
    metrics = goal_ahead(apartment_sim, spec)
    if closed_loop:
        assert metrics["success"] == 1.0 and metrics["habitat_success"] == 1.0
    else:  # it stopped after the first 1.8 m, about 1.2 m short
        assert metrics["success"] == 0.0 and 1.0 < metrics["euclidean_distance_to_goal"] < 1.5


class _FooledOnceTarget(OracleTarget):
    """A G_T whose first answer is a false positive half a metre ahead; the oracle after."""

    def build(self, context):
        target = super().build(context)
        calls = []

        def fooled_once(current_feature, goal_feature, observation):
            calls.append(1)
            if len(calls) == 1:
                return TargetEstimate(0.9, 0.5, 0.0)
            return target(current_feature, goal_feature, observation)

        return fooled_once


@pytest.mark.parametrize("confirm", [True, False])
def test_one_false_sighting_nearby_ends_the_episode_only_without_confirmation(apartment_sim, confirm):
    spec = ORACLES.with_settings(target=_FooledOnceTarget(), approach=GoalApproach(confirm=confirm))
    metrics = goal_ahead(apartment_sim, spec)
    if confirm:  # it drove the half metre, looked again, and found the goal was not there
        assert metrics["success"] == 1.0
    else:
        assert metrics["success"] == 0.0 and metrics["euclidean_distance_to_goal"] == pytest.approx(3.0, abs=0.1)


@pytest.mark.parametrize("stop_similarity", [-1.0, 1.01])
def test_a_stop_needs_a_view_alike_the_goal_image(apartment_sim, stop_similarity):
    """With every view alike enough (-1) the oracle agent stops at the goal; with none
    (above 1) it looks around there and explores on, never stopping."""
    spec = ORACLES.with_settings(approach=GoalApproach(stop_similarity=stop_similarity))
    assert spec.needs_features
    metrics = goal_ahead(apartment_sim, spec, max_steps=120)
    assert metrics["habitat_success"] == (1.0 if stop_similarity < 0 else 0.0)


class _SightedOnceTarget(OracleTarget):
    """A G_T that answers as the oracle until it places the goal within reach once, and
    never sees the goal again after."""

    def build(self, context):
        target = super().build(context)
        seen = []

        def sighted_once(current_feature, goal_feature, observation):
            if seen:
                return TargetEstimate(0.0, 0.0, 0.0)
            estimate = target(current_feature, goal_feature, observation)
            if estimate.switch >= 0.5 and estimate.distance <= 0.75:
                seen.append(estimate)
            return estimate

        return sighted_once


@pytest.mark.parametrize("head_back", [True, False])
def test_the_agent_heads_back_to_its_best_sighting_as_its_steps_run_out(apartment_sim, head_back):
    """The goal 1.5 m ahead: G_T places it within reach once and never again, so the stop is
    not confirmed; a random G_D then leads the agent away. With ``head_back`` it comes back, as its steps
    run out, to where G_T saw the goal best, and stops there; without, it ends the episode
    wherever the search is."""
    spec = ORACLES.with_settings(
        target=_SightedOnceTarget(), distance=RandomDistance(), approach=GoalApproach(confirm=True, head_back=head_back)
    )
    metrics = goal_ahead(apartment_sim, spec, max_steps=240, metres=1.5)
    if head_back:
        assert metrics["habitat_success"] == 1.0 and metrics["steps"] < 240
    else:
        assert metrics["habitat_success"] == 0.0 and metrics["euclidean_distance_to_goal"] > 1.0


class _SightedFirstTarget(OracleTarget):
    """A G_T that answers as the oracle at the first expansion only, and never sees the goal
    after."""

    def build(self, context):
        target, asked = super().build(context), []

        def sighted_first(current_feature, goal_feature, observation):
            asked.append(True)
            return (
                target(current_feature, goal_feature, observation) if len(asked) == 1 else TargetEstimate(0.0, 0.0, 0.0)
            )

        return sighted_first


@pytest.mark.parametrize("to_goal", [True, False])
def test_the_head_back_goes_on_to_where_g_t_placed_the_goal(apartment_sim, to_goal):
    """The goal 1.75 m ahead, placed by G_T from the start only: a random G_D leads the agent
    away, and as its steps run out it heads back to the start, then with ``head_back_to_goal``
    on to the goal G_T placed from there, stopping within reach of it; without, it stops at
    the start."""
    approach = GoalApproach(head_back=True, head_back_to_goal=to_goal)
    spec = ORACLES.with_settings(target=_SightedFirstTarget(), distance=RandomDistance(), approach=approach)
    metrics = goal_ahead(apartment_sim, spec, max_steps=240, metres=1.75)
    if to_goal:
        assert metrics["habitat_success"] == 1.0 and metrics["steps"] < 240
    else:
        assert metrics["habitat_success"] == 0.0 and metrics["euclidean_distance_to_goal"] > 1.5


class _MisplacedOnceTarget(OracleTarget):
    """A G_T that at the first expansion places the goal 1.5 m away 50 degrees to the left
    (1.4 m from the goal, which is 1.75 m ahead), and never sees it after."""

    def build(self, context):
        asked = []

        def misplaced_once(current_feature, goal_feature, observation):
            asked.append(True)
            return TargetEstimate(1.0, 1.5, math.radians(50.0)) if len(asked) == 1 else TargetEstimate(0, 0, 0)

        return misplaced_once


class _NearnessFeatures:
    """Features whose likeness to the goal image's falls with the true distance to the goal
    (the first frame after `clear` is the goal image)."""

    def __init__(self, truth):
        self.truth, self.goal_next = truth, True

    def clear(self):
        self.goal_next = True

    def __call__(self, rgb):
        distance = 0.0 if self.goal_next else math.dist(self.truth.sim.true_pose.xy, self.truth.goal.xy)
        self.goal_next = False
        angle = min(distance, 5.0) / 5.0 * math.pi / 2
        return torch.tensor([[math.cos(angle), math.sin(angle)]])


class _NearnessLikenessSpec(NRNSAgentSpec):
    """The agent with `_NearnessFeatures` for its encoder."""

    def make(self, camera, body, truth=None, seed=0, max_steps=None):
        agent = super().make(camera, body, truth=truth, seed=seed, max_steps=max_steps)
        agent.features = _NearnessFeatures(truth)
        return agent


@pytest.mark.parametrize("head_back_to", ["likeness", "sighting"])
def test_the_head_back_to_the_view_most_alike_the_goal_image(apartment_sim, head_back_to):
    """G_T misplaces the goal 1.4 m from where it is, once; the oracle G_D leads the agent
    around the goal, views alike the goal image the nearer they are. As the steps run out
    the agent heads back: with ``likeness`` to where its view was most alike the goal image,
    within reach of the goal; to G_T's sighting, where it misplaced the goal."""
    approach = GoalApproach(head_back=True, head_back_to=head_back_to, head_back_to_goal=head_back_to == "sighting")
    settings = ORACLES.with_settings(target=_MisplacedOnceTarget(), approach=approach).init_args()
    metrics = goal_ahead(apartment_sim, _NearnessLikenessSpec(**settings), max_steps=240, metres=1.75)
    if head_back_to == "likeness":
        assert metrics["habitat_success"] == 1.0
    else:
        assert metrics["habitat_success"] == 0.0 and metrics["euclidean_distance_to_goal"] == pytest.approx(
            1.4, abs=0.3
        )


class _WatchedNearnessLikenessSpec(_NearnessLikenessSpec):
    """`_NearnessLikenessSpec` keeping its last agent and the odometry it was given at each step."""

    def make(self, camera, body, truth=None, seed=0, max_steps=None):
        agent = super().make(camera, body, truth=truth, seed=seed, max_steps=max_steps)
        act, self.__class__.agent, self.__class__.odometry = agent.act, agent, []

        def watched(observation):
            self.odometry.append(observation.odometry.xy)
            return act(observation)

        agent.act = watched
        return agent


@pytest.mark.parametrize("reach, tolerance", [(None, 0.25), (0.125, 0.125)])
def test_the_head_back_ends_within_its_reach_of_the_view(apartment_sim, reach, tolerance):
    """The head back of the test above drives its last leg, to the view's place, with
    ``head_back_reach`` for G_LP's tolerance (by default G_LP's own), and ends within it."""
    approach = GoalApproach(head_back=True, head_back_to="likeness", head_back_reach=reach)
    settings = ORACLES.with_settings(target=_MisplacedOnceTarget(), approach=approach).init_args()
    goal_ahead(apartment_sim, _WatchedNearnessLikenessSpec(**settings), max_steps=240, metres=1.75)
    agent = _WatchedNearnessLikenessSpec.agent
    gap = np.linalg.norm(_WatchedNearnessLikenessSpec.odometry[-1] - agent.sighted_goal)
    assert agent.route == [] and agent.local.tolerance == tolerance and gap <= tolerance


class _CountedNearnessLikenessSpec(_NearnessLikenessSpec):
    """`_NearnessLikenessSpec` counting the views its encoder is given (the goal image aside)."""

    encoded = 0

    def make(self, camera, body, truth=None, seed=0, max_steps=None):
        agent = super().make(camera, body, truth=truth, seed=seed, max_steps=max_steps)
        features, self.__class__.encoded = agent.features, -1

        def counted(rgb):
            self.__class__.encoded += 1
            return features(rgb)

        counted.clear = features.clear
        agent.features = counted
        return agent


def test_a_likeness_stride_encodes_fewer_views_and_still_heads_back_to_the_goal(apartment_sim):
    """The head back of the tests above with the likeness of every second step's view (and
    of the expansions', encoded whatever the stride): about 60% of the views encoded, the
    goal still reached."""
    encoded = {}
    for stride in (1, 2):
        approach = GoalApproach(head_back=True, head_back_to="likeness", likeness_stride=stride)
        settings = ORACLES.with_settings(target=_MisplacedOnceTarget(), approach=approach).init_args()
        metrics = goal_ahead(apartment_sim, _CountedNearnessLikenessSpec(**settings), max_steps=240, metres=1.75)
        assert metrics["habitat_success"] == 1.0
        encoded[stride] = _CountedNearnessLikenessSpec.encoded
    assert 0 < encoded[2] < 0.65 * encoded[1]
    with pytest.raises(ConfigError, match="approach.likeness_stride: expected steps at or above 1"):
        GoalApproach(head_back=True, head_back_to="likeness", likeness_stride=0)
    with pytest.raises(ConfigError, match="above 1 only with approach.head_back_to: likeness"):
        GoalApproach(head_back=True, likeness_stride=2)


def test_the_head_back_reach_is_metres_above_zero_with_the_head_back():
    with pytest.raises(ConfigError, match="approach.head_back_reach: expected metres above 0"):
        GoalApproach(head_back_reach=0.1)
    with pytest.raises(ConfigError, match="approach.head_back_reach: expected metres above 0"):
        GoalApproach(head_back=True, head_back_reach=0.0)


def test_the_head_back_to_the_likeness_goes_to_the_view_itself():
    with pytest.raises(ConfigError, match="approach.head_back_to: likeness needs approach.head_back: true"):
        GoalApproach(head_back=True, head_back_to="likeness", head_back_to_goal=True)


def test_heading_on_to_the_goal_needs_the_head_back():
    with pytest.raises(ConfigError, match="approach.head_back_to_goal needs approach.head_back: true"):
        GoalApproach(head_back_to_goal=True)


def watch_traces(monkeypatch) -> list:
    """The step traces of every NRNS agent made from now on, in order."""
    traces = []
    real = NRNSAgentSpec.make

    class Watched:
        def __init__(self, agent):
            self.agent = agent

        def reset(self, goal_image):
            self.agent.reset(goal_image)

        def act(self, observation):
            traces.append(self.agent.act(observation))
            return traces[-1]

    monkeypatch.setattr(NRNSAgentSpec, "make", lambda *args, **kwargs: Watched(real(*args, **kwargs)))
    return traces


def test_looking_around_turns_a_quarter_turn_between_views(apartment_sim, monkeypatch):
    """Where no view is alike the goal image (above 1) the agent looks around; each look is
    a quarter turn: six turns of 15 degrees from one view to the next."""
    traces = watch_traces(monkeypatch)
    goal_ahead(apartment_sim, ORACLES.with_settings(approach=GoalApproach(stop_similarity=1.01)), max_steps=120)
    looks = [i for i, trace in enumerate(traces) if trace.log and trace.log[-1].endswith(": look around")]
    assert len(looks) >= 3
    for i in looks:
        following = [j for j in range(i + 1, len(traces)) if traces[j].expansion is not None]
        if following:
            assert following[0] - i == 90 / 15
            assert all(trace.action == Action.TURN_LEFT for trace in traces[i : following[0]])


def test_a_scan_turns_all_around_one_body_turn_at_a_time_once_per_place(apartment_sim, monkeypatch):
    """Where no view is alike the goal image (above 1), a scan at the goal looks at 24 views
    15 degrees apart with no expansion between them, then the agent explores on; it never
    stops, and no place is scanned twice."""
    traces = watch_traces(monkeypatch)
    spec = ORACLES.with_settings(approach=GoalApproach(stop_similarity=1.01, scan=True))
    metrics = goal_ahead(apartment_sim, spec, max_steps=200)
    assert metrics["habitat_success"] == 0.0 and metrics["steps"] == 200
    scans = [i for i, trace in enumerate(traces) if trace.log and trace.log[-1].endswith(": scan all around")]
    unlike_looks = [line for trace in traces for line in trace.log if "alike" in line and line.endswith("look around")]
    assert scans and not unlike_looks
    for i in scans:  # the view it started at, then 23 turns, each to a view looked at
        if i + 23 < len(traces):
            assert all(trace.action == Action.TURN_LEFT and trace.expansion is None for trace in traces[i + 1 : i + 23])
            assert traces[i + 23].log[0].startswith("scanned all around") and traces[i + 23].expansion is not None
    places = [traces[i].expansion.pose.xy for i in scans]
    assert all(np.linalg.norm(a - b) > spec.map.merge_distance for k, a in enumerate(places) for b in places[:k])


class _BlindTarget(OracleTarget):
    """A G_T that never sees the goal."""

    def build(self, context):
        return lambda current_feature, goal_feature, observation: TargetEstimate(0.0, 0.0, 0.0)


class _FlatDistance(DistanceModule):
    """A G_D that tells nothing: every node 5 m from the goal."""

    kind = "flat"

    def build(self, context):
        return lambda topomap, goal_feature: np.full(len(topomap), 5.0)


@pytest.mark.parametrize("look_margin", [0.1, None])
def test_a_g_d_that_tells_nothing_sends_the_agent_looking_around_only_with_a_margin(
    apartment_sim, monkeypatch, look_margin
):
    """Every node predicted 5 m away: no sub-goal is ever closer than the one before. With a
    margin the agent looks around at every place it reaches; without, only where nothing is
    expected yet (its start)."""
    traces = watch_traces(monkeypatch)
    spec = ORACLES.with_settings(target=_BlindTarget(), distance=_FlatDistance(), look_margin=look_margin)
    goal_ahead(apartment_sim, spec, max_steps=150)
    looks = [line for trace in traces for line in trace.log if line.endswith("look around")]
    at_start = [line for line in looks if "(inf m)" in line]
    assert len(at_start) == 3
    places = {tuple(np.round(trace.expansion.pose.xy, 2)) for trace in traces if trace.expansion is not None}
    assert len(places) >= 4, "the agent got somewhere"
    assert (len(looks) > len(at_start)) == (look_margin is not None)


class _FrontierOnceArea(OracleExplorableArea):
    """A G_EA that answers as the oracle at the first view only (the start looks like a dead end after)."""

    def build(self, context):
        explorable, views = super().build(context), []

        def once(observation):
            views.append(observation)
            return self.first(explorable(observation)) if len(views) == 1 else np.array([])

        return once

    def first(self, free: np.ndarray) -> np.ndarray:
        """The directions kept of the oracle's answer at the first view."""
        return free


def test_an_agent_with_nothing_left_to_explore_wanders_rather_than_turns_on_the_spot(apartment_sim, monkeypatch):
    """No frontier after the first view, no G_T sighting: once every explored place is
    looked all around, the agent steps forward where the floor is free, turns where it is
    not, and so keeps moving without bumping into walls."""
    traces = watch_traces(monkeypatch)
    spec = ORACLES.with_settings(explorable=_FrontierOnceArea(), target=_BlindTarget())
    metrics = goal_ahead(apartment_sim, spec, max_steps=300)
    wandering = [t for t in traces if t.log and t.log[-1].startswith("no unexplored node left anywhere")]
    steps = [t for t in wandering if t.action == Action.FORWARD]
    assert len(wandering) > 20 and len(steps) > 10
    assert metrics["path_length"] > 8.0
    assert metrics["collisions"] <= len(steps) / 4


def looks_again(traces, merge_distance: float) -> int:
    """Look-arounds begun within ``merge_distance`` of a place already looked all around
    from (three looks in a row there)."""
    sequences = []  # [place, looks in a row there]
    for trace in traces:
        if trace.log and trace.log[-1].endswith("look around"):
            place = trace.expansion.pose.xy
            if sequences and np.linalg.norm(sequences[-1][0] - place) < 0.05:
                sequences[-1][1] += 1
            else:
                sequences.append([place, 1])
    return sum(
        any(looks == 3 and np.linalg.norm(place - done) <= merge_distance for done, looks in sequences[:k])
        for k, (place, _) in enumerate(sequences)
    )


@pytest.mark.parametrize("look_spacing", [0.5, None])
def test_a_place_looked_all_around_from_is_not_looked_around_again(apartment_sim, monkeypatch, look_spacing):
    """A G_T that never sees the goal and a G_D that tells nothing keep the agent wandering
    over the same few metres; it looks all around again within the merge distance of where
    it has before only with no spacing (None)."""
    traces = watch_traces(monkeypatch)
    spec = ORACLES.with_settings(target=_BlindTarget(), distance=_FlatDistance(), look_spacing=look_spacing)
    goal_ahead(apartment_sim, spec, max_steps=400)
    assert (looks_again(traces, spec.map.merge_distance) > 0) == (look_spacing is None)


def test_a_scan_needs_a_likeness_to_stop_on():
    from nrns.errors import ConfigError

    with pytest.raises(ConfigError, match="approach.scan needs approach.stop_similarity"):
        GoalApproach(scan=True)


def test_sign_test_on_known_values():
    from nrns.eval.stats import sign_test

    assert sign_test(0, 0) == 1.0 and sign_test(3, 3) == 1.0
    assert sign_test(10, 0) == pytest.approx(2 / 1024) and sign_test(0, 10) == sign_test(10, 0)
    assert sign_test(76, 129) == pytest.approx(0.00027, abs=5e-5)  # docs/results.md, Table 4


def test_wilson_interval_on_known_values():
    from nrns.eval.stats import wilson_interval

    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)


def test_clustered_interval_counts_alike_samples_of_one_cluster_less():
    from nrns.eval.stats import clustered_interval

    values = np.array([1.0, 1.0, 0.0, 0.0])
    mean, half = clustered_interval(values, np.array([7, 7, 9, 9]))  # deviations sum to +1 and -1
    assert mean == 0.5 and half == pytest.approx(1.96 * np.sqrt(2) / 4)
    _, independent = clustered_interval(values, np.arange(4))
    assert independent == pytest.approx(1.96 * 0.5 / 2) and independent < half, "alike samples of one video count less"


def test_bootstrap_interval_is_seeded_and_holds_the_mean():
    from nrns.eval.stats import bootstrap_interval

    values = np.random.default_rng(1).uniform(0, 1, 100)
    low, high = bootstrap_interval(values)
    assert low < values.mean() < high and high - low < 0.2
    assert bootstrap_interval(values) == (low, high), "the same episodes give the same interval"
    assert bootstrap_interval(np.full(10, 0.3)) == pytest.approx((0.3, 0.3))


def test_a_cells_interval_holds_its_mean_and_plots(tmp_path):
    from nrns.eval.runner import RATES, summarise
    from nrns.plots import plot_results

    records = [
        {"path_type": "straight", "difficulty": "easy", "metrics": {k: 1.0 for k in RATES} | {"spl": 0.973}}
        for _ in range(100)
    ]
    cell = summarise(records)[("straight", "easy")]
    assert cell["success_low"] <= cell["success"] <= cell["success_high"] == 1.0
    assert cell["spl_low"] <= cell["spl"] <= cell["spl_high"]
    plot_results(tmp_path / "results.png", {"": summarise(records)})
    assert (tmp_path / "results.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_table_cells_carry_episodes_and_intervals():
    from nrns.eval.runner import RATES, summarise, table_row

    records = [
        {"path_type": "straight", "difficulty": "easy", "metrics": {k: float(i < 5) for k in RATES}} for i in range(10)
    ]
    table = summarise(records)
    assert table[("straight", "easy")]["success_low"] == pytest.approx(0.2366, abs=1e-4)
    row = table_row("agent", table, "straight", "success", "spl")
    assert row.startswith("| agent | 10 | 50.0 [23.7, 76.3] | 50.0 [") and row.endswith("| - | - | - | - | - | - |")


class _AheadOnceArea(_FrontierOnceArea):
    """A G_EA that answers at the first view only, and only straight ahead: one way on."""

    def first(self, free: np.ndarray) -> np.ndarray:
        return free[np.isclose(free, 0.0)]


def give_up_on_the_first_drive(monkeypatch) -> list:
    """G_LP stops at once, short of its sub-goal, on its first drive, and drives as it does
    after; the step traces of the agents made from now on, as `watch_traces`."""
    from nrns.agent.local_policy import LocalPolicy

    real_act, calls = LocalPolicy.act, []

    def act(self, odometry, depth, collided=False):
        calls.append(odometry)
        return Action.STOP if len(calls) == 1 else real_act(self, odometry, depth, collided)

    monkeypatch.setattr(LocalPolicy, "act", act)
    return watch_traces(monkeypatch)


@pytest.mark.parametrize("retries", [1, 0])
def test_a_sub_goal_g_lp_gave_up_on_is_tried_again_once_nothing_else_is_left(apartment_sim, monkeypatch, retries):
    """The only unexplored node is 1 m ahead and G_LP gives up on its first drive there:
    with a retry the agent drives there again once nothing else is left, and gets there."""
    traces = give_up_on_the_first_drive(monkeypatch)
    spec = ORACLES.with_settings(explorable=_AheadOnceArea(), target=_BlindTarget(), subgoal_retries=retries)
    goal_ahead(apartment_sim, spec, max_steps=100)
    log = [line for trace in traces for line in trace.log]
    assert "gave up on sub-goal 1" in log
    retried = [i for i, trace in enumerate(traces) if any("tried again" in line for line in trace.log)]
    assert bool(retried) == (retries > 0)
    if retried:
        later = [t.expansion for t in traces[retried[0] + 1 :] if t.expansion is not None]
        assert later and later[0].explored[1], "the retry got there"


@pytest.mark.parametrize("retry_from, again", [(None, False), (0.5, True)])
def test_a_sub_goal_g_lp_gave_up_on_is_tried_again_from_elsewhere_while_others_are_left(
    apartment_sim, monkeypatch, retry_from, again
):
    """G_LP gives up on the first drive, to the node straight ahead (toward the goal), where
    it stands; other unexplored nodes are left. With ``retry_from`` the node is tried again
    once the agent stands that far from where the try began; without, not while others are."""
    traces = give_up_on_the_first_drive(monkeypatch)
    spec = ORACLES.with_settings(explorable=_FrontierOnceArea(), target=_BlindTarget(), retry_from=retry_from)
    goal_ahead(apartment_sim, spec, max_steps=60)
    log = [line for trace in traces for line in trace.log]
    assert "gave up on sub-goal 1" in log
    retries = [line for line in log if line.startswith("sub-goal 1:") and "tried again: over 0.50 m" in line]
    assert bool(retries) == again


def test_an_explored_node_is_gone_back_to_once():
    """G_LP may stop short of a node gone back to, where the place counts as looked all
    around from: the agent does not go back to that node again (it wandered there before,
    back and forth for hundreds of steps)."""
    from nrns.agent.modules import DepthExplorableArea, GroundTruth
    from nrns.sim.protocol import Observation

    spec = ORACLES.with_settings(explorable=DepthExplorableArea(), target=_BlindTarget(), distance=_FlatDistance())
    agent = spec.make(
        WorldConfig().camera, WorldConfig().agent, truth=GroundTruth(None, Pose2(0, 0, 0), Pose2(0, 0, 0))
    )
    agent.reset(np.zeros((120, 160, 3), dtype=np.uint8))
    agent.map.add_explored(Pose2(0.0, 0.0, 0.0), None)
    agent.current = agent.map.add_explored(Pose2(2.0, 0.0, 0.0), None, previous=0)
    agent.surveyed = [np.array([2.0, 0.0])]
    view = Observation(np.zeros((120, 160, 3), np.uint8), np.full((120, 160), 0.3, np.float32), Pose2(2, 0, 0), False)
    lines = []
    for _ in range(2):
        agent.lines, agent.expansion = [], {}
        agent._revisit(view, agent.map.travel_costs(agent.current))
        lines += agent.lines
    assert lines[0].startswith("no unexplored node left here: back to node 0")
    assert lines[1] == "no unexplored node left anywhere: turn"
