"""Shortest-path follower: noise-free actions that drive the agent to a goal.

At each step the follower walks down the navigation map's planning field (a travel time that
slows near obstacles, so paths keep to the middle of doors), aims at the farthest point of
that path in straight free sight, turns toward it when it is more than half a turn off the
heading, and otherwise steps forward. It simulates the dynamics the simulator uses.
"""

from __future__ import annotations

import math

import numpy as np

from nrns.geometry import Pose2, wrap_angle
from nrns.sim.config import AgentConfig
from nrns.sim.navmap import NavMap
from nrns.sim.protocol import Action

_NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def descent_path(navmap: NavMap, field: np.ndarray, position: np.ndarray, distance: float) -> np.ndarray:
    """Cell centres (N, 2) met walking downhill on ``field`` from ``position``, to the
    goal or until one lies farther than ``distance`` from ``position`` (that one excluded)."""
    cell = navmap.to_cell(position)[0]
    rows, cols = field.shape
    position = np.asarray(position, dtype=float)
    path = []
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
        path.append(point)
    return np.array(path).reshape(-1, 2)


def _lookahead_point(navmap: NavMap, field: np.ndarray, position: np.ndarray, distance: float) -> np.ndarray:
    """The farthest cell centre, walking downhill from ``position`` up to ``distance``
    along the path, that is in straight free sight of ``position``."""
    path = descent_path(navmap, field, position, distance)
    free = np.flatnonzero(navmap.segments_are_free(position, path))
    return path[free[-1]] if len(free) else navmap.cell_center(navmap.to_cell(position))[0]


def next_action(
    navmap: NavMap,
    pose: Pose2,
    goal: np.ndarray,
    agent: AgentConfig,
    success_distance: float = 0.25,
    lookahead: float = 1.0,
) -> Action:
    """The follower's action at ``pose``: STOP within ``success_distance`` of ``goal``."""
    goal = np.asarray(goal, dtype=float).reshape(2)
    gap = float(np.linalg.norm(goal - pose.xy))
    if gap <= success_distance:
        return Action.STOP
    if gap < lookahead and navmap.segment_is_free(pose.xy, goal):
        target = goal
    else:
        target = _lookahead_point(navmap, navmap.planning_field(goal), pose.xy, lookahead)
    error = wrap_angle(math.atan2(target[1] - pose.y, target[0] - pose.x) - pose.heading)
    if abs(error) <= math.radians(agent.turn_deg) / 2.0:
        return Action.FORWARD
    return Action.TURN_LEFT if error > 0 else Action.TURN_RIGHT
