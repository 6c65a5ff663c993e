"""G_LP in the embedded world: reach sub-goals, go around obstacles, never read ground truth."""

import math

import numpy as np
import pytest

from nrns.agent.local_policy import LocalPolicy, LocalPolicyConfig
from nrns.errors import ConfigError
from nrns.geometry import Pose2, relative_pose
from nrns.sim.config import AgentConfig
from nrns.sim.protocol import Action
from tests.helpers import room_with_a_block


def drive(sim, policy, start, rho, phi, limit=120, tolerance=None):
    obs = sim.reset(room_with_a_block() if start is not None else sim.building, start)
    policy.start(obs.odometry, rho, phi, tolerance)
    collisions, poses = 0, [sim.true_pose]
    for _ in range(limit):
        action = policy.act(obs.odometry, obs.depth)
        if action == Action.STOP:
            break
        obs = sim.step(action)
        collisions += obs.collided
        poses.append(sim.true_pose)
    return collisions, poses


@pytest.fixture
def policy():
    return LocalPolicy(LocalPolicyConfig(max_steps=100), AgentConfig(), hfov_deg=120.0, sensor_height=1.25)


def test_reaches_a_sub_goal_around_an_obstacle(apartment_sim, policy):
    start = Pose2(1.5, 3.0, 0.0)
    goal = np.array([6.5, 3.0])  # straight ahead, behind the block
    rel = relative_pose(start, Pose2(goal[0], goal[1], 0.0))
    collisions, poses = drive(apartment_sim, policy, start, math.hypot(rel.x, rel.y), math.atan2(rel.y, rel.x))
    assert policy.reached
    assert np.linalg.norm(poses[-1].xy - goal) <= 0.3
    assert collisions == 0
    # It went around: some pose left the block's rows.
    assert max(abs(p.y - 3.0) for p in poses) > 0.9


def test_reaches_a_sub_goal_behind_it(apartment_sim, policy):
    start = Pose2(6.5, 1.0, 0.0)
    collisions, poses = drive(apartment_sim, policy, start, 1.0, math.pi)  # 1 m behind
    assert policy.reached and collisions == 0
    assert np.linalg.norm(poses[-1].xy - np.array([5.5, 1.0])) <= 0.3


@pytest.mark.parametrize("tolerance, gap", [(None, 0.2), (0.125, 0.05)])
def test_a_sub_goal_counts_as_reached_within_its_tolerance(apartment_sim, policy, tolerance, gap):
    """0.95 m straight ahead: the config's 0.25 m stops 0.2 m short after three steps, a
    0.125 m tolerance takes the fourth step and lands 0.05 m past it."""
    start = Pose2(1.5, 1.0, 0.0)
    _, poses = drive(apartment_sim, policy, start, 0.95, 0.0, tolerance=tolerance)
    assert policy.reached
    assert np.linalg.norm(poses[-1].xy - np.array([2.45, 1.0])) == pytest.approx(gap, abs=0.01)


def test_gives_up_on_a_sub_goal_inside_an_obstacle(apartment_sim, policy):
    start = Pose2(1.5, 3.0, 0.0)
    collisions, poses = drive(apartment_sim, policy, start, 2.5, 0.0)  # the block's centre
    assert collisions == 0
    assert np.linalg.norm(poses[-1].xy - np.array([4.0, 3.0])) > 0.5


def test_a_collision_marks_the_strip_ahead_and_the_map_fits_the_sub_goal(policy):
    policy.start(Pose2(0.0, 0.0, 0.0), 2.0, 0.0)
    cell = policy.config.cell_size
    # The map spans the start and the sub-goal, padded on every side.
    assert policy.counts.shape[1] * cell >= 2.0 + 2 * policy.config.map_padding - cell
    assert policy.counts.shape[0] * cell >= 2 * policy.config.map_padding - cell
    policy.mark_collision(Pose2(0.0, 0.0, 0.0))
    occupied = policy.occupied(Pose2(0.0, 0.0, 0.0))
    rows, cols = np.nonzero(occupied)
    xs = policy.origin[0] + (cols + 0.5) * cell
    ys = policy.origin[1] + (rows + 0.5) * cell
    assert len(xs) and xs.min() > policy.agent.radius and xs.max() < policy.agent.radius + 0.25
    assert np.abs(ys).max() <= policy.agent.radius + cell


def test_a_last_plan_squeezes_through_a_doorway_the_depth_map_draws_too_narrow():
    """A wall 1 m ahead whose gap leaves 0.15 m of clearance at its middle: the agent's
    0.18 m radius does not pass, the radius less a 0.05 m squeeze does."""
    blank = np.zeros((12, 16), dtype=np.float32)  # no valid depth: the map holds the wall alone

    def first_action(squeeze):
        policy = LocalPolicy(LocalPolicyConfig(squeeze=squeeze), AgentConfig(), hfov_deg=120.0, sensor_height=1.25)
        policy.start(Pose2(0.0, 0.0, 0.0), 2.0, 0.0)
        cell = policy.config.cell_size
        ys = policy.origin[1] + (np.arange(policy.counts.shape[0]) + 0.5) * cell
        wall_column = int((1.0 - policy.origin[0]) / cell)
        policy.counts[np.abs(ys) > 0.15, wall_column] = policy.config.min_points
        return policy, policy.act(Pose2(0.0, 0.0, 0.0), blank)

    policy, action = first_action(0.0)
    assert action == Action.STOP and policy.plan is None and not policy.reached
    policy, action = first_action(0.05)
    assert action == Action.FORWARD
    path = policy.plan.path
    crossing = path[np.argmin(np.abs(path[:, 0] - 1.0))]
    assert abs(crossing[1]) < 0.15 and np.linalg.norm(path[-1] - [2.0, 0.0]) < 0.05


@pytest.mark.parametrize("squeeze", [-0.01, 0.1])
def test_a_squeeze_of_two_cells_or_below_zero_is_refused(squeeze):
    with pytest.raises(ConfigError, match="local_policy.squeeze"):
        LocalPolicyConfig(squeeze=squeeze)
