import math

import numpy as np
import pytest

from nrns.geometry import Pose2, relative_pose
from nrns.sim.config import NoiseConfig, WorldConfig
from nrns.sim.embedded.building import Building, Room
from nrns.sim.embedded.world import EmbeddedSimulator
from nrns.sim.motion import actuation_noise, sensor_noise
from nrns.sim.protocol import Action

SAMPLES = 20000


def stats(samples):
    values = np.array([s.as_array() for s in samples])
    return values.mean(axis=0), values.std(axis=0)


def test_actuation_noise_matches_its_parameters():
    noise = NoiseConfig(actuation=True, multiplier=1.5)
    rng = np.random.default_rng(0)
    mean, std = stats(actuation_noise(Action.FORWARD, noise, rng) for _ in range(SAMPLES))
    expected = 1.5 * np.array(
        [noise.forward_along_std, noise.forward_lateral_std, math.radians(noise.forward_rotation_std_deg)]
    )
    np.testing.assert_allclose(std, expected, rtol=0.04)
    np.testing.assert_allclose(mean, 0.0, atol=4 * expected.max() / math.sqrt(SAMPLES))
    mean, std = stats(actuation_noise(Action.TURN_LEFT, noise, rng) for _ in range(SAMPLES))
    expected = 1.5 * np.array(
        [noise.turn_translation_std, noise.turn_translation_std, math.radians(noise.turn_rotation_std_deg)]
    )
    np.testing.assert_allclose(std, expected, rtol=0.04)
    assert actuation_noise(Action.STOP, noise, rng) == Pose2(0, 0, 0)
    assert actuation_noise(Action.FORWARD, NoiseConfig(actuation=False), rng) == Pose2(0, 0, 0)


def test_sensor_noise_matches_its_parameters():
    noise = NoiseConfig(sensor=True)
    rng = np.random.default_rng(1)
    mean, std = stats(sensor_noise(noise, rng) for _ in range(SAMPLES))
    expected = np.array(
        [noise.sensor_translation_std, noise.sensor_translation_std, math.radians(noise.sensor_rotation_std_deg)]
    )
    np.testing.assert_allclose(std, expected, rtol=0.04)
    np.testing.assert_allclose(mean, 0.0, atol=4 * expected.max() / math.sqrt(SAMPLES))


def turning_in_place(noise: NoiseConfig, steps: int, seed: int):
    """True and measured per-step motions of an agent turning in a large empty hall."""
    hall = Building("apartment", 0, 2.6, (Room("living_room", 0.0, 0.0, 20.0, 20.0),), (), (), ())
    sim = EmbeddedSimulator(WorldConfig(noise=noise))
    obs = sim.reset(hall, Pose2(10.0, 10.0, 0.0), seed=seed)
    true_steps, measured_steps = [], []
    for i in range(steps):
        before_true, before_odometry = sim.true_pose, obs.odometry
        obs = sim.step(Action.TURN_LEFT if i % 2 == 0 else Action.TURN_RIGHT)
        true_steps.append(relative_pose(before_true, sim.true_pose))
        measured_steps.append(relative_pose(before_odometry, obs.odometry))
    return true_steps, measured_steps


def test_simulator_applies_actuation_noise_with_its_statistics():
    noise = NoiseConfig(actuation=True)
    true_steps, _ = turning_in_place(noise, 1500, seed=4)
    turn = math.radians(15.0)
    errors = np.array([s.heading - (turn if i % 2 == 0 else -turn) for i, s in enumerate(true_steps)])
    assert errors.std() == pytest.approx(math.radians(noise.turn_rotation_std_deg), rel=0.1)
    translations = np.array([[s.x, s.y] for s in true_steps])
    assert translations.std(axis=0) == pytest.approx([noise.turn_translation_std] * 2, rel=0.1)


def test_simulator_odometry_drifts_with_sensor_noise_only():
    noise = NoiseConfig(sensor=True)
    true_steps, measured = turning_in_place(noise, 1500, seed=5)
    errors = np.array([relative_pose(t, m).as_array() for t, m in zip(true_steps, measured)])
    expected = [noise.sensor_translation_std, noise.sensor_translation_std, math.radians(noise.sensor_rotation_std_deg)]
    np.testing.assert_allclose(errors.std(axis=0), expected, rtol=0.1)
    assert all(abs(abs(s.heading) - math.radians(15)) < 1e-9 for s in true_steps), "no actuation noise"


def test_noise_is_seeded():
    noise = NoiseConfig(actuation=True, sensor=True)
    a = turning_in_place(noise, 50, seed=9)
    b = turning_in_place(noise, 50, seed=9)
    c = turning_in_place(noise, 50, seed=10)
    assert a == b and a != c
