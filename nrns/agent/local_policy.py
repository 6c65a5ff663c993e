"""G_LP, the local policy: drive to a sub-goal (rho, phi) with a metric map built from depth
and the pose estimate, and a fast-marching planner.

At the start of each sub-goal the map is empty, its frame is the current pose estimate, and
it covers the start and the sub-goal with ``map_padding`` around them. Every step the depth
image is back-projected (as G_EA does), points between the height bounds are counted into
the map, and the agent's own footprint is cleared (it stands there). A forward step that
collided marks the cells just ahead as obstacles: low furniture closer than the camera's
lower edge reaches is not in the depth image (the map is new at each sub-goal). A plan is a `NavMap` of
the local grid (obstacles inflated by the agent radius plus a margin; where no path keeps
that, by the bare radius, then by the radius less a squeeze; unknown space free),
its planning field to the goal, and the path down that field; actions follow the
shortest-path follower's own rule (`nrns.sim.follower.next_action`). Unknown space only ever
turns into obstacles, so the plan is remade only when a new obstacle comes within the
inflation radius of the path still ahead. A goal inside an obstacle, or cut off from the
agent, moves to the nearest cell the agent can reach, when that is close enough. The map is
dropped at the next sub-goal. Nothing here reads ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nrns.errors import ConfigError
from nrns.explorable import add_counts, back_project
from nrns.geometry import Pose2, body_to_world, polar_to_body, relative_pose
from nrns.sim.config import AgentConfig
from nrns.sim.follower import descent_path, next_action
from nrns.sim.navmap import NavMap, grid_cells
from nrns.sim.protocol import Action


@dataclass(frozen=True)
class LocalPolicyConfig:
    """Parameters of G_LP.

    Args:
        map_padding: metres of map beyond the start and the sub-goal on every side.
        cell_size: metres per map cell.
        min_height: points lower than this are floor.
        max_height: points higher than this do not block.
        min_points: points a cell needs to be an obstacle.
        pixel_stride: use every n-th depth pixel row and column.
        goal_tolerance: metres from the sub-goal at which it counts as reached.
        max_steps: actions allowed per sub-goal.
        planning_margin: metres of clearance kept beyond the agent radius, for corners the
            camera saw only partly; dropped when no path keeps it (a narrow passage).
        squeeze: metres less than the agent radius a last plan keeps from the map's
            obstacles where no path keeps the radius: walls back-projected from depth come
            out thicker than they are, and close a doorway the agent fits through (it
            slides along a wall it grazes; docs/results.md, seventeenth pass). 0: none.
        goal_snap: a sub-goal inside an (inflated) obstacle, or cut off from the agent,
            moves to the nearest reachable cell when that is at most this far; farther,
            the sub-goal is given up.
    """

    map_padding: float = 2.0
    cell_size: float = 0.05
    min_height: float = 0.1
    max_height: float = 1.6
    min_points: int = 2
    pixel_stride: int = 2
    goal_tolerance: float = 0.25
    max_steps: int = 60
    planning_margin: float = 0.1
    squeeze: float = 0.05
    goal_snap: float = 0.5

    def __post_init__(self) -> None:
        if not 0.0 <= self.squeeze < self.cell_size * 2:
            raise ConfigError(
                f"local_policy.squeeze is {self.squeeze}, expected at least 0 and less than two cells "
                f"({2 * self.cell_size} m): more lets plans through walls"
            )


@dataclass
class LocalPlan:
    """A plan: the map it was made on, the goal it leads to, and the path there."""

    navmap: NavMap
    goal: np.ndarray
    path: np.ndarray
    occupied: np.ndarray


class LocalPolicy:
    """Steers toward one sub-goal at a time; `act` returns STOP when it is reached, or when
    ``max_steps`` ran out or no path is left (then `reached` is False). ``revision`` counts
    the plans made and paths walked again (``plan_revision``: at the current plan), so that
    whoever reports plans can tell what changed."""

    def __init__(self, config: LocalPolicyConfig, agent: AgentConfig, hfov_deg: float, sensor_height: float):
        self.config = config
        self.agent = agent
        self.hfov_deg = hfov_deg
        self.sensor_height = sensor_height
        self.origin = np.zeros(2)
        self.counts = np.zeros((1, 1), dtype=np.int32)
        self.frame = Pose2(0.0, 0.0, 0.0)
        self.goal = np.zeros(2)
        self.tolerance = config.goal_tolerance
        self.steps = 0
        self.reached = False
        self.plan: LocalPlan | None = None
        self.last_action: Action | None = None
        self.revision = self.plan_revision = 0

    def start(self, odometry: Pose2, rho: float, phi: float, tolerance: float | None = None) -> None:
        """A new sub-goal ``rho`` metres away at bearing ``phi`` from the current pose
        estimate: a fresh map in that pose's frame, around the start and the sub-goal;
        reached within ``tolerance`` metres (None: the config's ``goal_tolerance``)."""
        self.frame = odometry
        self.tolerance = self.config.goal_tolerance if tolerance is None else tolerance
        self.goal = polar_to_body(rho, phi)
        cell, pad = self.config.cell_size, self.config.map_padding
        low = np.floor((np.minimum(self.goal, 0.0) - pad) / cell) * cell
        high = np.maximum(self.goal, 0.0) + pad
        cols, rows = np.ceil((high - low) / cell).astype(int)
        self.origin = low
        self.counts = np.zeros((rows, cols), dtype=np.int32)
        self.steps = 0
        self.reached = False
        self.plan = None
        self.last_action = None

    def local_pose(self, odometry: Pose2) -> Pose2:
        return relative_pose(self.frame, odometry)

    def remaining(self, odometry: Pose2) -> float:
        """Metres from the pose estimate ``odometry`` to the sub-goal."""
        return float(np.linalg.norm(self.local_pose(odometry).xy - self.goal))

    def observe(self, pose: Pose2, depth: np.ndarray) -> None:
        """Count the obstacle points of a depth image (taken at local ``pose``) into the map."""
        points = back_project(depth, self.hfov_deg, self.sensor_height, self.config.pixel_stride)
        obstacle = (points[:, 2] > self.config.min_height) & (points[:, 2] < self.config.max_height)
        add_counts(self.counts, *self._cells(body_to_world(pose, points[obstacle, :2])))

    def mark_collision(self, pose: Pose2) -> None:
        """Obstacles in a strip just ahead of the agent's footprint (a forward step hit
        something there)."""
        cell, radius = self.config.cell_size, self.agent.radius
        ahead = np.arange(radius + cell, radius + 2 * cell + 0.1, cell / 2)
        across = np.arange(-radius, radius + cell / 2, cell / 2)
        strip = np.stack(np.meshgrid(ahead, across, indexing="ij"), axis=-1).reshape(-1, 2)
        cells = self._cells(body_to_world(pose, strip))
        self.counts[cells] = np.maximum(self.counts[cells], self.config.min_points)

    def _cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of the map cells holding local points (N, 2); points outside dropped."""
        rows, cols = grid_cells(xy, self.origin, self.config.cell_size).T
        inside = (rows >= 0) & (rows < self.counts.shape[0]) & (cols >= 0) & (cols < self.counts.shape[1])
        return rows[inside], cols[inside]

    def occupied(self, pose: Pose2) -> np.ndarray:
        """Obstacle cells, with the agent's own footprint (and half a cell of slack)
        cleared: it is standing there."""
        occupied = self.counts >= self.config.min_points
        cell = self.config.cell_size
        reach = self.agent.radius + cell / 2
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

    def _make_plan(self, occupied: np.ndarray, pose: Pose2) -> LocalPlan | None:
        """A plan from ``pose``, keeping the planning margin where a path does, else with
        the bare agent radius, else the radius less the squeeze; None when the goal cannot
        be reached even so."""
        for margin in dict.fromkeys((self.config.planning_margin, 0.0, -self.config.squeeze)):
            inflation = self.agent.radius + margin
            try:
                navmap = NavMap(occupied, tuple(self.origin), self.config.cell_size, inflation)
            except ValueError:
                continue
            goal = self._reachable_goal(navmap, pose)
            if goal is not None:
                return LocalPlan(navmap, goal, self._path(navmap, goal, pose), occupied)
        return None

    def _path(self, navmap: NavMap, goal: np.ndarray, pose: Pose2) -> np.ndarray:
        """Cell centres from ``pose`` down the planning field to ``goal``, ``pose`` first."""
        return np.vstack([pose.xy, descent_path(navmap, navmap.planning_field(goal), pose.xy, self._span)])

    @property
    def _span(self) -> float:
        return float(np.hypot(*self.counts.shape)) * self.config.cell_size

    def _reachable_goal(self, navmap: NavMap, pose: Pose2) -> np.ndarray | None:
        """The sub-goal, or the cell nearest to it (within ``goal_snap``) among those the
        agent can reach from ``pose``."""
        own = navmap.region_at(pose.xy)
        if own == 0:
            return None
        if navmap.region_at(self.goal) == own:
            return self.goal
        centres = navmap.cell_center(np.argwhere(navmap.labels == own))
        nearest = centres[np.argmin(np.linalg.norm(centres - self.goal, axis=1))]
        return nearest if np.linalg.norm(nearest - self.goal) <= self.config.goal_snap else None

    def _plan_is_stale(self, occupied: np.ndarray, pose: Pose2) -> bool:
        """Whether the agent stands where the plan's map is not navigable (it slid there),
        or an obstacle seen since the last step lies within the inflation radius of the path
        still ahead (the path is re-walked when the agent left it)."""
        plan = self.plan
        if not plan.navmap.is_navigable(pose.xy):
            return True
        cell = self.config.cell_size
        ahead = np.linalg.norm(plan.path - pose.xy, axis=1)
        nearest = int(np.argmin(ahead))
        if ahead[nearest] > 2 * cell:
            plan.path = self._path(plan.navmap, plan.goal, pose)
            self.revision += 1
            nearest = 0
        new = np.argwhere(occupied & ~plan.occupied)
        plan.occupied = occupied
        if not len(new):
            return False
        centres = plan.navmap.cell_center(new)
        gaps = np.linalg.norm(centres[:, None, :] - plan.path[None, nearest:, :], axis=2)
        return bool((gaps <= plan.navmap.agent_radius + cell).any())

    def act(self, odometry: Pose2, depth: np.ndarray, collided: bool = False) -> Action:
        """The next action toward the sub-goal; ``collided`` tells whether the last step
        (this policy's own, when it was FORWARD) hit something."""
        pose = self.local_pose(odometry)
        if np.linalg.norm(pose.xy - self.goal) <= self.tolerance:
            self.reached = True
            return Action.STOP
        if self.steps >= self.config.max_steps:
            return Action.STOP
        self.observe(pose, depth)
        if collided and self.last_action == Action.FORWARD:
            self.mark_collision(pose)
        occupied = self.occupied(pose)
        if self.plan is None or self._plan_is_stale(occupied, pose):
            self.plan = self._make_plan(occupied, pose)
            self.revision += 1
            self.plan_revision = self.revision
        if self.plan is None:
            return Action.STOP
        self.steps += 1
        action = next_action(self.plan.navmap, pose, self.plan.goal, self.agent, self.tolerance)
        if action == Action.STOP:
            self.reached = True
        self.last_action = action
        return action
