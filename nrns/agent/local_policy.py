"""G_LP, the local policy: drive to a sub-goal (rho, phi) with a metric map built from depth
and the pose estimate, and a fast-marching planner.

At the start of each sub-goal the map is empty and its frame is the current pose estimate.
Every step the depth image is back-projected (as G_EA does), points between the height
bounds are counted into the map, the agent's own footprint is cleared (it stands there), and
when the obstacles changed the planner is rebuilt: a `NavMap` of the local grid (obstacles
inflated by the agent radius, unknown space free) and the shortest-path follower's own
decision rule (`nrns.sim.follower.next_action`) on it. The map is dropped at the next
sub-goal. Nothing here reads ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nrns.agent.explorable import back_project
from nrns.geometry import Pose2, body_to_world, polar_to_body, relative_pose
from nrns.sim.config import AgentConfig
from nrns.sim.follower import next_action
from nrns.sim.navmap import NavMap
from nrns.sim.protocol import Action


@dataclass(frozen=True)
class LocalPolicyConfig:
    """Parameters of G_LP.

    Args:
        map_size: side of the square local map in metres, centred on the sub-goal's start.
        cell_size: metres per map cell.
        min_height: points lower than this are floor.
        max_height: points higher than this do not block.
        min_points: points a cell needs to be an obstacle.
        pixel_stride: use every n-th depth pixel row and column.
        goal_tolerance: metres from the sub-goal at which it counts as reached.
        max_steps: actions allowed per sub-goal.
        planning_margin: metres of clearance kept beyond the agent radius, for corners the
            camera saw only partly.
        goal_snap: a sub-goal inside an (inflated) obstacle moves to the nearest free cell
            when that is at most this far; farther, the sub-goal is given up.
    """

    map_size: float = 12.0
    cell_size: float = 0.05
    min_height: float = 0.1
    max_height: float = 1.6
    min_points: int = 2
    pixel_stride: int = 2
    goal_tolerance: float = 0.25
    max_steps: int = 60
    planning_margin: float = 0.1
    goal_snap: float = 0.5


class LocalPolicy:
    """Steers toward one sub-goal at a time; `act` returns STOP when it is reached, or when
    ``max_steps`` ran out or no path is left (then `reached` is False)."""

    def __init__(self, config: LocalPolicyConfig, agent: AgentConfig, hfov_deg: float, sensor_height: float):
        self.config = config
        self.agent = agent
        self.hfov_deg = hfov_deg
        self.sensor_height = sensor_height
        cells = int(round(config.map_size / config.cell_size))
        self.origin = (-config.map_size / 2, -config.map_size / 2)
        self.counts = np.zeros((cells, cells), dtype=np.int32)
        self.frame = Pose2(0.0, 0.0, 0.0)
        self.goal = np.zeros(2)
        self.steps = 0
        self.reached = False
        self._navmap: NavMap | None = None
        self._occupied: np.ndarray | None = None
        self._goal: np.ndarray | None = None

    def start(self, odometry: Pose2, rho: float, phi: float) -> None:
        """A new sub-goal ``rho`` metres away at bearing ``phi`` from the current pose
        estimate: a fresh map in that pose's frame."""
        self.frame = odometry
        self.goal = polar_to_body(rho, phi)
        self.counts[:] = 0
        self.steps = 0
        self.reached = False
        self._navmap = None
        self._occupied = None

    def local_pose(self, odometry: Pose2) -> Pose2:
        return relative_pose(self.frame, odometry)

    def _cells(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cols = np.floor((points[:, 0] - self.origin[0]) / self.config.cell_size).astype(int)
        rows = np.floor((points[:, 1] - self.origin[1]) / self.config.cell_size).astype(int)
        inside = (rows >= 0) & (rows < self.counts.shape[0]) & (cols >= 0) & (cols < self.counts.shape[1])
        return rows[inside], cols[inside]

    def observe(self, pose: Pose2, depth: np.ndarray) -> None:
        """Count the obstacle points of a depth image (taken at local ``pose``) into the map."""
        points = back_project(depth, self.hfov_deg, self.sensor_height, self.config.pixel_stride)
        obstacle = (points[:, 2] > self.config.min_height) & (points[:, 2] < self.config.max_height)
        rows, cols = self._cells(body_to_world(pose, points[obstacle, :2]))
        np.add.at(self.counts, (rows, cols), 1)

    def occupied(self, pose: Pose2) -> np.ndarray:
        """Obstacle cells, with the agent's own footprint cleared (it is standing there)."""
        occupied = self.counts >= self.config.min_points
        cell = self.config.cell_size
        reach = self.agent.radius + self.config.planning_margin + cell
        rows, cols = occupied.shape
        r0 = max(0, int(math.floor((pose.y - reach - self.origin[1]) / cell)))
        r1 = min(rows, int(math.ceil((pose.y + reach - self.origin[1]) / cell)) + 1)
        c0 = max(0, int(math.floor((pose.x - reach - self.origin[0]) / cell)))
        c1 = min(cols, int(math.ceil((pose.x + reach - self.origin[0]) / cell)) + 1)
        ys = self.origin[1] + (np.arange(r0, r1) + 0.5) * cell
        xs = self.origin[0] + (np.arange(c0, c1) + 0.5) * cell
        footprint = (ys[:, None] - pose.y) ** 2 + (xs[None, :] - pose.x) ** 2 <= reach**2
        occupied[r0:r1, c0:c1][footprint] = False
        return occupied

    def _planner(self, occupied: np.ndarray, pose: Pose2, margin: float) -> tuple[NavMap, np.ndarray | None]:
        """The local navigation map with obstacles inflated by radius + ``margin``, and the
        goal to plan to (None when there is no path from ``pose``)."""
        navmap = NavMap(occupied, self.origin, self.config.cell_size, self.agent.radius + margin)
        goal = self._plan_goal(navmap)
        if goal is None or not math.isfinite(navmap.field_value(navmap.planning_field(goal), pose.xy)):
            return navmap, None
        return navmap, goal

    def _plan_goal(self, navmap: NavMap) -> np.ndarray | None:
        """The sub-goal, or the navigable cell nearest to it (within ``goal_snap``) when it
        lies in an obstacle."""
        if navmap.is_navigable(self.goal):
            return self.goal
        cells = np.argwhere(navmap.navigable)
        if len(cells) == 0:
            return None
        centres = navmap.cell_center(cells)
        nearest = centres[np.argmin(np.linalg.norm(centres - self.goal, axis=1))]
        return nearest if np.linalg.norm(nearest - self.goal) <= self.config.goal_snap else None

    def act(self, odometry: Pose2, depth: np.ndarray) -> Action:
        pose = self.local_pose(odometry)
        if np.linalg.norm(pose.xy - self.goal) <= self.config.goal_tolerance:
            self.reached = True
            return Action.STOP
        if self.steps >= self.config.max_steps:
            return Action.STOP
        self.observe(pose, depth)
        occupied = self.occupied(pose)
        if self._navmap is None or not np.array_equal(occupied, self._occupied):
            self._occupied = occupied
            self._navmap, goal = self._planner(occupied, pose, self.config.planning_margin)
            if goal is None:
                # No path with the extra margin: try with the agent radius alone (a narrow
                # passage), before giving up.
                self._navmap, goal = self._planner(occupied, pose, 0.0)
            self._goal = goal
        goal = self._goal
        if goal is None:
            return Action.STOP
        self.steps += 1
        action = next_action(self._navmap, pose, goal, self.agent, self.config.goal_tolerance)
        if action == Action.STOP:
            self.reached = True
        return action
