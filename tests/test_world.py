"""The embedded world with real renders."""

import math

import numpy as np
import pytest

from nrns.geometry import Pose2, relative_pose
from nrns.sim.config import AgentConfig, CameraConfig, WorldConfig
from nrns.sim.embedded.building import Building, Room
from nrns.sim.embedded.world import EmbeddedSimulator
from nrns.sim.protocol import Action, Simulator


def test_implements_the_protocol(apartment_sim):
    apartment_sim.reset("apartment_00001")
    assert isinstance(apartment_sim, Simulator)
    assert apartment_sim.scene_ids("test")[0] == "apartment_00900"


def test_same_seed_same_first_frame_and_different_seeds_differ(apartment_sim):
    first = apartment_sim.reset("apartment_00005", seed=3)
    building = apartment_sim.building
    apartment_sim.reset("apartment_00006", seed=3)
    again = apartment_sim.reset("apartment_00005", seed=3)
    assert apartment_sim.building == building
    np.testing.assert_array_equal(first.rgb, again.rgb)
    np.testing.assert_array_equal(first.depth, again.depth)
    assert first.rgb.shape == (120, 160, 3) and first.rgb.dtype == np.uint8
    assert first.depth.shape == (120, 160) and first.depth.dtype == np.float32
    other = apartment_sim.reset("apartment_00006", seed=3)
    assert apartment_sim.building != building
    assert not np.array_equal(first.rgb, other.rgb)


def test_a_twin_runs_its_own_episode_in_the_same_scene(apartment_sim):
    apartment_sim.reset("apartment_00005", seed=3)
    twin = apartment_sim.twin()
    assert twin.building is apartment_sim.building and twin.navigation_map() is apartment_sim.navigation_map()
    pose = apartment_sim.true_pose
    twin.reset("apartment_00005", seed=4)
    assert twin.building is apartment_sim.building, "the scene is not loaded again"
    assert twin.true_pose != pose
    for _ in range(3):
        twin.step(Action.TURN_LEFT)
    assert apartment_sim.true_pose == pose
    again = apartment_sim.step(Action.TURN_LEFT)
    np.testing.assert_array_equal(again.rgb, twin.render(apartment_sim.true_pose)[0])
    assert relative_pose(pose, apartment_sim.true_pose).heading == pytest.approx(math.radians(15))


@pytest.mark.parametrize("distance", [0.75, 2.0, 4.5])
def test_depth_to_a_wall_at_a_known_distance(apartment_sim, distance):
    room = Building("apartment", 0, 2.6, (Room("office", 0.0, 0.0, 6.0, 4.0),), (), (), ())
    obs = apartment_sim.reset(room, Pose2(6.0 - distance, 2.0, 0.0))
    center = obs.depth[55:65, 75:85]
    assert np.abs(center - distance).max() < 0.02
    # z-depth: every pixel of the row whose ray meets the facing wall reads the same distance.
    columns = np.arange(160)
    lateral = distance * np.abs((80 - columns - 0.5) / 80 * math.tan(math.radians(60)))
    on_wall = lateral < 1.8
    assert on_wall.sum() >= 20
    assert np.abs(obs.depth[60, on_wall] - distance).max() < 0.02


def test_resolution_is_configurable():
    sim = EmbeddedSimulator(WorldConfig(camera=CameraConfig(height=48, width=64)))
    obs = sim.reset("apartment_00001")
    assert obs.rgb.shape == (48, 64, 3) and obs.depth.shape == (48, 64)


def test_a_pose_seen_again_within_the_last_views_is_not_rendered_again(apartment_sim, monkeypatch):
    from nrns.sim.embedded.world import RECENT_VIEWS

    room = Building("apartment", 0, 2.6, (Room("office", 0.0, 0.0, 6.0, 4.0),), (), (), ())
    apartment_sim.reset(room, Pose2(5.7, 2.0, 0.0))
    renders = []
    render = apartment_sim.renderer.render
    monkeypatch.setattr(apartment_sim.renderer, "render", lambda pose: renders.append(pose) or render(pose))
    pressed = [apartment_sim.step(Action.FORWARD) for _ in range(3)]  # against the wall ahead
    assert all(obs.collided for obs in pressed) and apartment_sim.true_pose == Pose2(5.7, 2.0, 0.0)
    back = [apartment_sim.step(action) for action in (Action.TURN_LEFT, Action.TURN_RIGHT)][-1]
    assert len(renders) == 1, "only the turn left's view is new"
    np.testing.assert_array_equal(back.rgb, render(apartment_sim.true_pose)[0])
    np.testing.assert_array_equal(back.depth, render(apartment_sim.true_pose)[1])
    for _ in range(RECENT_VIEWS):
        apartment_sim.step(Action.TURN_LEFT)
    assert len(renders) == 1 + RECENT_VIEWS - 1, "the turn left's pose comes again, within the last views"
    apartment_sim.step(Action.TURN_LEFT)
    apartment_sim.reset(room, Pose2(5.7, 2.0, 0.0))
    assert len(renders) == RECENT_VIEWS + 2, "a new episode renders its first view"


@pytest.mark.parametrize("sliding", [True, False])
def test_forward_steps_never_enter_occupied_space(sliding):
    from nrns.sim.config import NoiseConfig

    config = WorldConfig(agent=AgentConfig(allow_sliding=sliding), noise=NoiseConfig(actuation=True, multiplier=2.0))
    sim = EmbeddedSimulator(config)
    sim.reset("apartment_00002", seed=1)
    rng = np.random.default_rng(0)
    collisions = 0
    for _ in range(600):
        action = Action.FORWARD if rng.uniform() < 0.7 else Action(int(rng.integers(2, 4)))
        before = sim.true_pose
        obs = sim.step(action)
        pose = sim.true_pose
        assert sim.navmap.is_navigable(pose.xy)
        assert sim.navmap.segment_is_free(before.xy, pose.xy)
        collisions += obs.collided
        if not sliding and obs.collided:
            assert (pose.x, pose.y) == (before.x, before.y)
    assert collisions > 0, "a long random walk should bump into something"


def test_noise_free_odometry_is_the_true_motion_since_start(apartment_sim):
    start = apartment_sim.reset("apartment_00003", seed=2).odometry
    assert start == Pose2(0.0, 0.0, 0.0)
    origin = apartment_sim.true_pose
    for action in ["forward", "turn_left", "forward", "forward", "turn_right", "stop"]:
        obs = apartment_sim.step(action)
    expected = relative_pose(origin, apartment_sim.true_pose)
    assert obs.odometry.as_array() == pytest.approx(expected.as_array(), abs=1e-9)


@pytest.mark.parametrize("scene", ["apartment_00007", "home_00003"])
def test_shortest_path_follower_reaches_its_goal(scene, apartment_config, home_config):
    config = apartment_config if scene.startswith("apartment") else home_config
    sim = EmbeddedSimulator(config)
    sim.load(scene)
    rng = np.random.default_rng(5)
    for _ in range(8):
        start = Pose2(*sim.sample_navigable_point(rng), rng.uniform(-math.pi, math.pi))
        goal = sim.sample_navigable_point(rng)
        sim.reset(scene, start)
        actions = []
        while (action := sim.shortest_path_next_action(goal)) != Action.STOP and len(actions) < 1000:
            sim.step(action)
            actions.append(action)
        assert action == Action.STOP
        assert np.linalg.norm(sim.true_pose.xy - goal) <= 0.25
        forward_length = 0.25 * actions.count(Action.FORWARD)
        assert forward_length <= 1.3 * sim.geodesic_distance(start.xy, goal) + 0.5


def test_bad_start_pose_and_scene_are_rejected(apartment_sim):
    with pytest.raises(ValueError, match="not navigable"):
        apartment_sim.reset("apartment_00003", Pose2(-50.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="family"):
        apartment_sim.reset("home_00003")
    with pytest.raises(ValueError, match="unknown action"):
        apartment_sim.reset("apartment_00003")
        apartment_sim.step("jump")


def test_torch_imports_after_the_renderer_started():
    """Mesa's llvmpipe and triton's LLVM must not both initialise (a segfault)."""
    import subprocess
    import sys

    code = (
        "from nrns.sim import make_simulator\n"
        "from nrns.sim.config import WorldConfig\n"
        "make_simulator(WorldConfig()).reset('apartment_00001')\n"
        "import torch, torchvision, torch_geometric\n"
        "from nrns.models.distance import DistanceNetwork\n"
        "DistanceNetwork()\n"
        "print('survived')\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0 and "survived" in result.stdout, result.stderr[-2000:]
