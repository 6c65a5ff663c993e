"""Shortest-path follower: noise-free actions that drive the agent down a geodesic field.

At each step the follower looks a short distance ahead along the steepest descent of the
fast-marching field, turns toward that point when it is more than half a turn off the
heading, and otherwise steps forward. It simulates the same dynamics the simulator uses.
"""

from __future__ import annotations

import math

import numpy as np

from nrns.geometry import Pose2, wrap_angle
from nrns.sim.config import AgentConfig
from nrns.sim.motion import move, nominal_motion
from nrns.sim.navmap import NavMap
from nrns.sim.protocol import Action

_NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


class NoPathError(RuntimeError):
    """Raised when the goal cannot be reached from the start."""


def _lookahead_point(navmap: NavMap, field: np.ndarray, position: np.ndarray, distance: float) -> np.ndarray:
    """The farthest cell centre, walking downhill from ``position`` up to ``distance``
    along the path, that is in straight free sight of ``position``."""
    cell = navmap.to_cell(position)[0]
    target = navmap.cell_center(cell)[0]
    rows, cols = field.shape
    for _ in range(int(4 * distance / navmap.cell_size) + 4):
        best, best_value = None, field[cell[0], cell[1]]
        for dr, dc in _NEIGHBOURS:
            r, c = cell[0] + dr, cell[1] + dc
            if 0 <= r < rows and 0 <= c < cols and field[r, c] < best_value:
                best, best_value = (r, c), field[r, c]
        if best is None:
            break
        cell = np.array(best)
        point = navmap.cell_center(cell)[0]
        if np.linalg.norm(point - position) > distance:
            break
        if navmap.segment_is_free(position, point):
            target = point
    return target


def shortest_path_actions(
    navmap: NavMap,
    start: Pose2,
    goal: np.ndarray,
    agent: AgentConfig,
    success_distance: float = 0.25,
    lookahead: float = 1.0,
) -> list[Action]:
    """Actions from ``start`` to within ``success_distance`` of ``goal``, ending with STOP."""
    goal = np.asarray(goal, dtype=float).reshape(2)
    field = navmap.planning_field(goal)
    start_distance = navmap.geodesic_distance(start.xy, goal)
    if not math.isfinite(start_distance):
        raise NoPathError(f"no path from {start} to {goal.tolist()}")
    half_turn = math.radians(agent.turn_deg) / 2.0
    budget = int(6 * start_distance / agent.forward_step + 4 * math.pi / math.radians(agent.turn_deg)) + 50
    pose, actions = start, []
    while np.linalg.norm(pose.xy - goal) > success_distance:
        if len(actions) >= budget:
            raise NoPathError(f"follower did not reach {goal.tolist()} from {start} in {budget} actions")
        target = goal if navmap.segment_is_free(pose.xy, goal) and np.linalg.norm(goal - pose.xy) < lookahead else _lookahead_point(navmap, field, pose.xy, lookahead)
        error = wrap_angle(math.atan2(target[1] - pose.y, target[0] - pose.x) - pose.heading)
        if abs(error) > half_turn:
            action = Action.TURN_LEFT if error > 0 else Action.TURN_RIGHT
        else:
            action = Action.FORWARD
        pose, _ = move(navmap, pose, nominal_motion(action, agent), agent.allow_sliding)
        actions.append(action)
    actions.append(Action.STOP)
    return actions
