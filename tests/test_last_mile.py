"""The keypoint-and-PnP last-mile module: its geometry on known poses, and fixes on real views."""

import math

import cv2
import numpy as np
import pytest

from nrns.agent.last_mile import DenseAlignmentConfig, LastMile, LastMileConfig, camera_matrix, goal_fix_from_pnp
from nrns.explorable import back_project
from nrns.geometry import Pose2, relative_pose
from nrns.sim.protocol import Action


def test_camera_matrix_projects_back_projected_depth_onto_its_pixels():
    depth = np.full((6, 8), 2.0, np.float32)
    body = back_project(depth, 120.0, 0.0)  # forward, left, up: the pixels' centres at 2 m
    camera = np.stack([-body[:, 1], -body[:, 2], body[:, 0]], axis=1)  # OpenCV: right, down, forward
    pixels = (camera_matrix(6, 8, 120.0) @ camera.T).T
    rows, cols = np.nonzero(np.ones((6, 8)))
    np.testing.assert_allclose(pixels[:, :2] / pixels[:, 2:], np.stack([cols, rows], axis=1), atol=1e-9)


@pytest.mark.parametrize("forward, left, turn_deg", [(1.5, 0.0, 0.0), (2.0, 0.5, 20.0), (1.0, -0.3, -35.0)])
def test_goal_fix_from_a_known_relative_pose(forward, left, turn_deg):
    # The goal camera sits ``forward`` ahead and ``left`` to the left, turned ``turn_deg``
    # to the left. PnP's (R, t) maps current-camera points into the goal camera.
    turn = math.radians(turn_deg)
    centre = np.array([-left, 0.0, forward])  # OpenCV axes of the current camera
    yaw = np.array([[math.cos(turn), 0, -math.sin(turn)], [0, 1, 0], [math.sin(turn), 0, math.cos(turn)]])
    rotation = yaw.T  # current -> goal camera
    rvec, _ = cv2.Rodrigues(rotation)
    tvec = -rotation @ centre
    distance, bearing, heading, up = goal_fix_from_pnp(rvec, tvec)
    assert distance == pytest.approx(math.hypot(forward, left))
    assert bearing == pytest.approx(math.atan2(left, forward))
    assert heading == pytest.approx(turn) and up == pytest.approx(0.0, abs=1e-12)


def test_fixes_the_goal_ahead_in_a_real_scene_and_not_in_another(apartment_sim):
    start = apartment_sim.reset("apartment_00800", None, 8)
    start_pose = apartment_sim.true_pose
    for _ in range(6):
        goal = apartment_sim.step(Action.FORWARD)
    true = relative_pose(start_pose, apartment_sim.true_pose)
    last_mile = LastMile(LastMileConfig(), goal.rgb, 120.0)
    fix = last_mile.fix(start.rgb, start.depth)
    assert fix is not None and int(fix.evidence.split()[0]) >= 8
    assert fix.distance == pytest.approx(math.hypot(true.x, true.y), abs=0.15)
    assert abs(fix.bearing - math.atan2(true.y, true.x)) < math.radians(10)
    elsewhere = apartment_sim.reset("apartment_00801", None, 3)
    assert last_mile.fix(elsewhere.rgb, elsewhere.depth) is None


@pytest.mark.parametrize("behind_heading_deg", [None, 30.0])
def test_fixes_a_goal_walked_past_only_when_asked_to(apartment_sim, behind_heading_deg):
    goal = apartment_sim.reset("apartment_00800", None, 8)
    goal_pose = apartment_sim.true_pose
    for _ in range(6):
        current = apartment_sim.step(Action.FORWARD)
    true = relative_pose(apartment_sim.true_pose, goal_pose)  # 1.5 m behind, facing the same way
    last_mile = LastMile(LastMileConfig(behind_heading_deg=behind_heading_deg), goal.rgb, 120.0)
    fix = last_mile.fix(current.rgb, current.depth)
    if behind_heading_deg is None:
        assert fix is None
    else:
        assert fix is not None and fix.distance == pytest.approx(math.hypot(true.x, true.y), abs=0.2)
        assert abs(abs(fix.bearing) - math.pi) < math.radians(15) and abs(fix.heading) < math.radians(10)


def test_an_unknown_keypoint_kind_is_a_config_error():
    from nrns.agent.nrns_agent import GoalMatches
    from nrns.errors import ConfigError
    from tests.helpers import all_oracle_agent

    with pytest.raises(ConfigError, match="agent.last_mile.keypoints is 'surf', expected one of sift, orb"):
        all_oracle_agent(last_mile=LastMileConfig(keypoints="surf")).check("agent")
    with pytest.raises(ConfigError, match="agent.goal_matches.matching.keypoints is 'surf', expected one of sift"):
        all_oracle_agent(goal_matches=GoalMatches(matching=LastMileConfig(keypoints="surf"))).check("agent")
    with pytest.raises(ConfigError, match="goal_matches.matching.dense must be null"):
        GoalMatches(matching=LastMileConfig(dense=DenseAlignmentConfig()))


def test_a_stop_needs_no_keypoint_fix_where_none_is_found(apartment_sim):
    """A last mile that never fixes the goal (no fix has a million inliers) leaves the stop
    to G_T: the oracle agent still stops at a goal 3 m ahead."""
    from tests.helpers import all_oracle_agent, goal_ahead

    spec = all_oracle_agent(last_mile=LastMileConfig(min_inliers=10**6))
    assert goal_ahead(apartment_sim, spec, max_steps=150)["habitat_success"] == 1.0


@pytest.mark.parametrize("forward, left", [(0.0, 1.2), (-1.5, 0.0)], ids=["goal beside", "goal walked past"])
def test_dense_alignment_places_a_goal_camera_beside_or_behind(apartment_sim, forward, left):
    """The goal camera 1.2 m beside the agent, or 1.5 m behind it facing as it does (the
    stops G_T gets wrong): the dense alignment places it within 0.3 m, where keypoints
    give no fix at all by default. (How often it does, per distance:
    `tools/probe_stops.py`.)"""
    start = apartment_sim.reset("apartment_00800", None, 56)  # an open view; both goal spots navigable
    current = apartment_sim.true_pose
    goal_pose = Pose2(
        current.x + forward * math.cos(current.heading) - left * math.sin(current.heading),
        current.y + forward * math.sin(current.heading) + left * math.cos(current.heading),
        current.heading,
    )
    assert apartment_sim.is_navigable(goal_pose.xy)
    goal_rgb, _ = apartment_sim.render(goal_pose)
    assert LastMile(LastMileConfig(), goal_rgb, 120.0).fix(start.rgb, start.depth) is None
    fix = LastMile(LastMileConfig(dense=DenseAlignmentConfig()), goal_rgb, 120.0).fix(start.rgb, start.depth)
    assert fix is not None and fix.evidence.startswith("correlation")
    placed = np.array([fix.distance * math.cos(fix.bearing), fix.distance * math.sin(fix.bearing)])
    assert np.linalg.norm(placed - np.array([forward, left])) < 0.3
    assert abs(fix.heading) < math.radians(10)


def test_dense_alignment_scores_each_pose_as_it_would_alone(apartment_sim, monkeypatch):
    """Poses are scored in chunks (`CORRELATION_CHUNK`): each gets the score it gets alone,
    -1 where its projection leaves the goal image."""
    import nrns.agent.last_mile as last_mile

    view = apartment_sim.reset("apartment_00800", None, 56)
    goal = last_mile.LastMile(LastMileConfig(dense=DenseAlignmentConfig()), view.rgb, 120.0).goal_grey
    points = back_project(view.depth, 120.0, 0.0, 4).astype(np.float32)
    sampled = view.depth[::4, ::4]
    values = last_mile.grey(view.rgb)[::4, ::4][np.isfinite(sampled) & (sampled > 0)]
    focal = (goal.shape[1] / 2.0) / math.tan(math.radians(60.0))
    rng = np.random.default_rng(0)
    poses = np.stack([rng.uniform(-2, 2, 150), rng.uniform(-2, 2, 150), rng.uniform(-1.5, 1.5, 150)], axis=1)
    poses[0] = 0.0  # the view's own pose explains it best (the goal grey is at half size)
    chunked = last_mile.correlations(points, values, goal, focal, poses, 0.3)
    monkeypatch.setattr(last_mile, "CORRELATION_CHUNK", 1)
    alone = last_mile.correlations(points, values, goal, focal, poses, 0.3)
    np.testing.assert_allclose(chunked, alone, rtol=0, atol=1e-12)
    assert chunked[0] == chunked.max() > 0.9 and (chunked == -1.0).any() and (chunked > -1.0).sum() > 10


def test_dense_alignment_finds_no_fix_for_a_goal_image_of_another_scene(apartment_sim):
    elsewhere = apartment_sim.reset("apartment_00801", None, 3)
    current = apartment_sim.reset("apartment_00800", None, 8)
    last_mile = LastMile(LastMileConfig(dense=DenseAlignmentConfig()), elsewhere.rgb, 120.0)
    assert last_mile.fix(current.rgb, current.depth) is None


@pytest.mark.parametrize("within, asked", [(None, [True, True, False]), (1.5, [True, False, False])])
def test_a_fix_is_looked_for_only_where_g_t_places_the_goal_within_reach(within, asked):
    config = LastMileConfig(min_switch=0.5, within=within)
    assert [config.asked(switch, distance) for switch, distance in [(0.9, 1.0), (0.9, 2.5), (0.3, 1.0)]] == asked


def test_frontier_scores_take_off_the_goal_matches_of_the_view_a_spot_was_seen_from():
    from nrns.agent.nrns_agent import frontier_scores

    predicted, travel = np.array([3.0, 3.0, 3.5]), np.array([1.0, 1.0, 0.0])
    matches = np.array([0.0, 12.0, 0.0])
    assert np.argmin(frontier_scores(predicted, travel, matches, 1.0, 0.0)) == 2  # G_D and travel alone
    scores = frontier_scores(predicted, travel, matches, 1.0, 2.0)
    assert np.argmin(scores) == 1 and scores[0] == pytest.approx(4.0 + 2.0 * np.sqrt(0.5))
    alike = frontier_scores(predicted, travel, np.full(3, 5.0), 1.0, 2.0)
    assert np.array_equal(alike, predicted + travel)  # a cue the same everywhere changes nothing


def test_the_first_sub_goal_is_seen_from_the_view_that_matches_the_goal_image(apartment_sim):
    """G_D random, G_T never heeded: after looking all around at the start, the sub-goal is a
    frontier spot of the view facing the goal (the only one whose keypoints match its image)."""
    from nrns.agent.modules import GroundTruth, OracleExplorableArea, OracleTarget, RandomDistance
    from nrns.agent.nrns_agent import GoalMatches, NRNSAgentSpec
    from nrns.sim.config import WorldConfig

    apartment_sim.reset("apartment_00802", None, 5)
    start_pose = apartment_sim.true_pose
    for _ in range(5):
        goal = apartment_sim.step(Action.FORWARD)
    goal_pose = apartment_sim.true_pose
    world = WorldConfig()
    spec = NRNSAgentSpec(
        OracleExplorableArea(), OracleTarget(), RandomDistance(), switch_threshold=2.0, goal_matches=GoalMatches(1e3)
    )
    agent = spec.make(world.camera, world.agent, truth=GroundTruth(apartment_sim, start_pose, goal_pose))
    agent.reset(goal.rgb)
    observation = apartment_sim.reset("apartment_00802", start_pose, 5)
    while agent.subgoal is None:
        trace = agent.act(observation)
        observation = apartment_sim.step(trace.action)
    facing_goal = 0  # the start view's node, the first of the map
    assert len(agent.view_matches) == 4 and agent.view_matches[facing_goal] >= 50
    assert max(v for n, v in agent.view_matches.items() if n != facing_goal) <= 20
    assert tuple(sorted((facing_goal, agent.subgoal))) in agent.map.edges
    assert f"seen in a view with {agent.view_matches[facing_goal]} goal matches" in " ".join(trace.log)
