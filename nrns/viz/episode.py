"""Episode recordings: everything an evaluated episode saw and decided, on timeline ``step``.

Entity paths:

- ``camera/rgb`` (JPEG), ``camera/depth`` (metric): the observation each action was chosen on;
- ``world/map`` (static): the scene's free-space map; ``world/goal`` (static) with its 1 m
  success circle; ``world/agent`` (true pose), ``world/path`` (true path so far),
  ``world/estimate`` (the agent's own pose estimate, drawn in the world frame);
- ``world/graph/{explored,unexplored,edges}``: the topological map at every expansion, nodes
  labelled with G_D's predicted distance, unexplored ones coloured by it;
  ``world/graph/subgoal``: the sub-goal chosen there (or the node gone back to, to look
  around from);
- ``world/gea``: the nine directions G_EA tested at that expansion, free ones green;
- ``world/local/{map,path,goal}``: G_LP's local map (obstacles, inflated margin) and planned
  path, whenever it plans while driving to a sub-goal or to the goal;
- ``metrics/{geodesic_to_goal,collisions}`` every step (the true geodesic distance at the
  agent's cell of the navigation map; collisions so far), ``metrics/switch`` at every
  expansion, ``metrics/predicted_distance`` when a sub-goal is chosen;
- ``log``: the agent's decision log, a line per decision (the one that stops at WARN);
- ``goal/rgb`` and ``episode/info`` (static), ``episode/result`` (static, at the end).

Nodes and plans are the agent's own estimates, placed in the world through the true start
pose (the origin of its odometry), so drift shows as an offset from the true path.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import rerun as rr

from nrns.agent.explorable import DIRECTIONS_DEG
from nrns.agent.local_policy import LocalPlan
from nrns.agent.nrns_agent import Agent, Expansion, NRNSAgent
from nrns.eval.episodes import Episode
from nrns.geometry import Pose2, body_to_world, compose
from nrns.sim.navmap import NavMap
from nrns.sim.protocol import Action, Observation
from nrns.viz import draw
from nrns.viz.blueprints import episode_blueprint

SUCCESS_RADIUS = 1.0
GEA_ANGLES = np.radians(DIRECTIONS_DEG)
GEA_LABELS = {flag: [f"{d:+.0f} deg {'free' if flag else 'blocked'}" for d in DIRECTIONS_DEG] for flag in (False, True)}
SEND_EVERY = 50  # steps of per-step entities buffered before they are sent as columns


class EpisodeRecorder:
    """Records one episode into ``path`` (written as ``path.part`` until `finish`)."""

    def __init__(self, path: Path, episode: Episode, navmap: NavMap, goal_rgb: np.ndarray, info: list[str]):
        self.stream, self.part = draw.open_recording(path, episode.episode_id, episode_blueprint(*navmap.corners))
        self.closed = False
        self.episode, self.navmap = episode, navmap
        self.goal_field = navmap.geodesic_field(episode.goal.xy)
        self.trail = np.zeros((64, 3), dtype=np.float32)  # true positions so far, grown by doubling
        self.positions = 0
        self.lines_logged = 0
        self.expansion: Expansion | None = None
        self.plan: LocalPlan | None = None  # the plan whose map was logged last
        self.plan_path: np.ndarray | None = None  # and its path
        self.columns = draw.StepColumns(self.stream, "step")
        s = self.stream
        s.log("world/map", draw.scene_map(navmap), static=True)
        around = np.linspace(0.0, 2.0 * np.pi, 49)
        circle = episode.goal.xy + SUCCESS_RADIUS * np.stack([np.cos(around), np.sin(around)], axis=1)
        s.log("world/goal", rr.Points3D(draw.floor_points(episode.goal.xy), colors=draw.GOAL_COLOR, radii=0.15, labels=["goal"], show_labels=True), static=True)
        s.log("world/goal/success_radius", rr.LineStrips3D([draw.floor_points(circle)], colors=draw.GOAL_COLOR, radii=0.01), static=True)
        s.log("goal/rgb", draw.jpeg(goal_rgb), static=True)
        s.log("episode/info", draw.markdown(f"Episode {episode.episode_id}", info), static=True)

    def step(self, step: int, observation: Observation, true_pose: Pose2, agent: Agent, action: Action, collisions: int) -> None:
        """What the agent saw at ``step`` and what it decided on it."""
        s, columns = self.stream, self.columns
        s.set_time("step", sequence=step)
        columns.add("camera/rgb", step, draw.jpeg_bytes(observation.rgb))
        columns.add("camera/depth", step, draw.depth_millimetres(observation.depth))
        columns.add("world/estimate", step, draw.floor_points(compose(self.episode.start, observation.odometry).xy)[0])
        self._log_pose(step, true_pose, collisions)
        if isinstance(agent, NRNSAgent):
            if agent.expansion is not self.expansion:
                self._log_expansion(step, agent)
            self._log_plan(agent)
        log = agent.log
        for index in range(self.lines_logged, len(log)):
            stops = action == Action.STOP and index == len(log) - 1
            s.log("log", rr.TextLog(log[index], level="WARN" if stops else "INFO"))
        self.lines_logged = len(log)

    def _log_pose(self, step: int, true_pose: Pose2, collisions: int) -> None:
        columns = self.columns
        if self.positions == len(self.trail):
            self.trail = np.vstack([self.trail, np.zeros_like(self.trail)])
        self.trail[self.positions] = draw.floor_points(true_pose.xy)[0]
        self.positions += 1
        columns.add("world/agent", step, draw.heading_arrow(true_pose))
        columns.add("world/path", step, self.trail[: self.positions].copy())
        columns.add("metrics/geodesic_to_goal", step, self._geodesic_to_goal(true_pose.xy))
        columns.add("metrics/collisions", step, float(collisions))
        if self.positions % SEND_EVERY == 0:
            columns.send()

    def _geodesic_to_goal(self, xy: np.ndarray) -> float:
        """The geodesic field's value at the cell holding ``xy`` (inf off the navigable map)."""
        row, col = self.navmap.to_cell(xy)[0]
        inside = 0 <= row < self.navmap.shape[0] and 0 <= col < self.navmap.shape[1]
        value = self.goal_field[row, col] if inside else np.nan
        return float(value) if np.isfinite(value) else math.inf

    def _log_expansion(self, step: int, agent: NRNSAgent) -> None:
        s, start, expansion = self.stream, self.episode.start, agent.expansion
        self.expansion = expansion
        positions = body_to_world(start, agent.map.positions)
        predicted = expansion.predicted
        draw.log_graph(s, "world/graph", positions, agent.map.explored, agent.map.edges, predicted)
        if expansion.subgoal is not None:
            draw.highlight(s, "world/graph/subgoal", positions[expansion.subgoal], f"sub-goal {expansion.subgoal}: {predicted[expansion.subgoal]:.2f} m")
            self.columns.add("metrics/predicted_distance", step, float(predicted[expansion.subgoal]))
        elif expansion.revisit is not None:
            draw.highlight(s, "world/graph/subgoal", positions[expansion.revisit], f"back to {expansion.revisit} to look around")
        else:
            draw.highlight(s, "world/graph/subgoal", None)
        self._log_explorable(compose(start, expansion.pose), expansion.free_bearings, agent.spec.map.frontier_distance)
        self.columns.add("metrics/switch", step, expansion.switch)
        if self.plan is not None:
            s.log("world/local", rr.Clear(recursive=True))
            self.plan = self.plan_path = None

    def _log_explorable(self, seen_from: Pose2, free_bearings: np.ndarray, reach: float) -> None:
        """G_EA's nine tested directions from where it looked, ``reach`` metres long, free
        ones green."""
        free = np.isclose(GEA_ANGLES[:, None], np.reshape(free_bearings, (1, -1))).any(axis=1)
        ends = body_to_world(seen_from, reach * np.stack([np.cos(GEA_ANGLES), np.sin(GEA_ANGLES)], axis=1))
        rays = np.stack([np.broadcast_to(draw.floor_points(seen_from.xy), (len(ends), 3)), draw.floor_points(ends)], axis=1)
        colors = np.where(free[:, None], draw.FREE_COLOR, draw.BLOCKED_COLOR).astype(np.uint8)
        self.stream.log("world/gea", rr.LineStrips3D(rays, colors=colors, radii=0.015, labels=[GEA_LABELS[bool(f)][i] for i, f in enumerate(free)]))

    def _log_plan(self, agent: NRNSAgent) -> None:
        """G_LP's map each time it makes a plan, and its path each time it makes or
        re-walks one, while the agent drives (a finished sub-goal's plan stays with G_LP
        until the next one starts)."""
        plan = agent.local.plan
        if not agent.navigating or plan is None or (plan is self.plan and plan.path is self.plan_path):
            return
        s, local = self.stream, agent.local
        frame = compose(self.episode.start, local.frame)
        if plan is not self.plan:
            cells = np.where(plan.occupied, 100, np.where(plan.navmap.navigable, 0, 60))
            s.log("world/local/map", draw.grid_map(cells, compose(frame, Pose2(local.origin[0], local.origin[1], 0.0)), local.config.cell_size))
            s.log("world/local/goal", rr.Points3D(draw.floor_points(body_to_world(frame, plan.goal)), colors=draw.SUBGOAL_COLOR, radii=0.08, labels=["G_LP goal"]))
        s.log("world/local/path", rr.LineStrips3D([draw.floor_points(body_to_world(frame, plan.path))], colors=draw.SUBGOAL_COLOR, radii=0.025))
        self.plan, self.plan_path = plan, plan.path

    def finish(self, step: int, true_pose: Pose2, collisions: int, record: dict, keep: bool) -> Path | None:
        """Log where the episode ended and its metrics; the file lands when ``keep``."""
        self.stream.set_time("step", sequence=step)
        if step >= self.positions:
            self._log_pose(step, true_pose, collisions)
        self.columns.send()
        result = [f"{name}: {value:.4g}" for name, value in record["metrics"].items()] + [f"seconds: {record['seconds']}", f"seed: {record['seed']}"]
        self.stream.log("episode/result", draw.markdown("Result", result), static=True)
        return self.close(keep)

    def close(self, keep: bool) -> Path | None:
        """Close the stream (once); the file lands when ``keep`` and is removed otherwise
        (an episode that raised leaves nothing behind)."""
        if self.closed:
            return None
        self.closed = True
        return draw.close_recording(self.stream, self.part, keep)
