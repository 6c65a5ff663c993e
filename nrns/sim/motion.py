"""Agent dynamics on a navigation map: nominal action motion, noise models, collisions.

Pure functions of their inputs (randomness comes in through an explicit Generator), shared
by every backend that steps on a `NavMap` and by the shortest-path follower.
"""

from __future__ import annotations

import math

import numpy as np

from nrns.geometry import Pose2, compose
from nrns.sim.config import AgentConfig, NoiseConfig
from nrns.sim.navmap import NavMap
from nrns.sim.protocol import Action

ZERO_MOTION = Pose2(0.0, 0.0, 0.0)


def nominal_motion(action: Action, agent: AgentConfig) -> Pose2:
    """Body-frame motion an action commands, without noise."""
    if action == Action.FORWARD:
        return Pose2(agent.forward_step, 0.0, 0.0)
    if action == Action.TURN_LEFT:
        return Pose2(0.0, 0.0, math.radians(agent.turn_deg))
    if action == Action.TURN_RIGHT:
        return Pose2(0.0, 0.0, -math.radians(agent.turn_deg))
    return ZERO_MOTION


def actuation_noise(action: Action, noise: NoiseConfig, rng: np.random.Generator) -> Pose2:
    """Body-frame perturbation added to the commanded motion of one action."""
    if not noise.actuation or action == Action.STOP:
        return ZERO_MOTION
    k = noise.multiplier
    if action == Action.FORWARD:
        along, lateral = rng.normal(0.0, [k * noise.forward_along_std, k * noise.forward_lateral_std])
        turn = rng.normal(0.0, k * math.radians(noise.forward_rotation_std_deg))
    else:
        along, lateral = rng.normal(0.0, k * noise.turn_translation_std, size=2)
        turn = rng.normal(0.0, k * math.radians(noise.turn_rotation_std_deg))
    return Pose2(along, lateral, turn)


def sensor_noise(noise: NoiseConfig, rng: np.random.Generator) -> Pose2:
    """Body-frame error the odometry adds to the motion it measures in one step."""
    if not noise.sensor:
        return ZERO_MOTION
    k = noise.multiplier
    dx, dy = rng.normal(0.0, k * noise.sensor_translation_std, size=2)
    return Pose2(dx, dy, rng.normal(0.0, k * math.radians(noise.sensor_rotation_std_deg)))


def add_motions(a: Pose2, b: Pose2) -> Pose2:
    """Component-wise sum of two small body-frame motions."""
    return Pose2(a.x + b.x, a.y + b.y, a.heading + b.heading)


def move(navmap: NavMap, pose: Pose2, motion: Pose2, allow_sliding: bool) -> tuple[Pose2, bool]:
    """Apply a body-frame motion, stopping at obstacles. Returns the new pose and whether
    the translation was blocked. With sliding, a blocked move keeps whichever axis-aligned
    part of it is free (walls and furniture are axis-aligned), as the agent slides along
    the obstacle; without it the agent does not translate at all."""
    target = compose(pose, motion)
    heading_only = Pose2(pose.x, pose.y, target.heading)
    if motion.x == 0.0 and motion.y == 0.0:
        return target, False
    if navmap.segment_is_free(pose.xy, target.xy):
        return target, False
    if allow_sliding:
        slides = [np.array([target.x, pose.y]), np.array([pose.x, target.y])]
        free = [p for p in slides if navmap.segment_is_free(pose.xy, p)]
        if free:
            best = max(free, key=lambda p: float(np.linalg.norm(p - pose.xy)))
            return Pose2(best[0], best[1], target.heading), True
    return heading_only, True
