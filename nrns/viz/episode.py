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
pose (the origin of its odometry), so drift shows as an offset from the true path. The
recorder is a sink: it reads the agent's `StepTrace` of each step and the `Simulator`
protocol's types, never the agent itself.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Callable

import numpy as np
import rerun as rr

from nrns.agent.trace import ExpansionTrace, PlanTrace, StepTrace
from nrns.eval.episodes import Episode
from nrns.geometry import Pose2, body_to_world, compose
from nrns.sim.navmap import NavMap
from nrns.sim.protocol import Action, Observation
from nrns.viz import draw
from nrns.viz.blueprints import episode_blueprint

SUCCESS_RADIUS = 1.0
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
        self.plan_shown = False  # whether world/local holds a plan to clear at the next expansion
        self.columns = draw.StepColumns(self.stream, "step")
        s = self.stream
        s.log("world/map", draw.scene_map(navmap), static=True)
        around = np.linspace(0.0, 2.0 * np.pi, 49)
        circle = episode.goal.xy + SUCCESS_RADIUS * np.stack([np.cos(around), np.sin(around)], axis=1)
        s.log(
            "world/goal",
            rr.Points3D(
                draw.floor_points(episode.goal.xy),
                colors=draw.GOAL_COLOR,
                radii=0.15,
                labels=["goal"],
                show_labels=True,
            ),
            static=True,
        )
        s.log(
            "world/goal/success_radius",
            rr.LineStrips3D([draw.floor_points(circle)], colors=draw.GOAL_COLOR, radii=0.01),
            static=True,
        )
        s.log("goal/rgb", draw.jpeg(goal_rgb), static=True)
        s.log("episode/info", draw.markdown(f"Episode {episode.episode_id}", info), static=True)

    def step(self, step: int, observation: Observation, true_pose: Pose2, trace: StepTrace, collisions: int) -> None:
        """What the agent saw at ``step`` and what it decided on it (``trace``)."""
        s, columns = self.stream, self.columns
        s.set_time("step", sequence=step)
        columns.add("camera/rgb", step, draw.jpeg_bytes(observation.rgb))
        columns.add("camera/depth", step, draw.depth_millimetres(observation.depth))
        columns.add("world/estimate", step, draw.floor_points(compose(self.episode.start, observation.odometry).xy)[0])
        self._log_pose(step, true_pose, collisions)
        if trace.expansion is not None:
            self._log_expansion(step, trace.expansion)
        if trace.plan is not None:
            self._log_plan(trace.plan)
        for index, line in enumerate(trace.log):
            stops = trace.action == Action.STOP and index == len(trace.log) - 1
            s.log("log", rr.TextLog(line, level="WARN" if stops else "INFO"))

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

    def _log_expansion(self, step: int, expansion: ExpansionTrace) -> None:
        s, start = self.stream, self.episode.start
        positions = body_to_world(start, expansion.positions)
        predicted = expansion.predicted
        draw.log_graph(s, "world/graph", positions, expansion.explored, expansion.edges, predicted)
        if expansion.subgoal is not None:
            draw.highlight(
                s,
                "world/graph/subgoal",
                positions[expansion.subgoal],
                f"sub-goal {expansion.subgoal}: {predicted[expansion.subgoal]:.2f} m",
            )
            self.columns.add("metrics/predicted_distance", step, float(predicted[expansion.subgoal]))
        elif expansion.revisit is not None:
            draw.highlight(
                s, "world/graph/subgoal", positions[expansion.revisit], f"back to {expansion.revisit} to look around"
            )
        else:
            draw.highlight(s, "world/graph/subgoal", None)
        self._log_explorable(compose(start, expansion.pose), expansion)
        self.columns.add("metrics/switch", step, expansion.switch)
        if self.plan_shown:
            s.log("world/local", rr.Clear(recursive=True))
            self.plan_shown = False

    def _log_explorable(self, seen_from: Pose2, expansion: ExpansionTrace) -> None:
        """G_EA's tested directions from where it looked, as far as its unexplored nodes go,
        free ones green."""
        angles, free = expansion.directions, expansion.free
        ends = body_to_world(
            seen_from, expansion.frontier_distance * np.stack([np.cos(angles), np.sin(angles)], axis=1)
        )
        rays = np.stack(
            [np.broadcast_to(draw.floor_points(seen_from.xy), (len(ends), 3)), draw.floor_points(ends)], axis=1
        )
        colors = np.where(free[:, None], draw.FREE_COLOR, draw.BLOCKED_COLOR).astype(np.uint8)
        labels = [f"{math.degrees(a):+.0f} deg {'free' if f else 'blocked'}" for a, f in zip(angles, free)]
        self.stream.log("world/gea", rr.LineStrips3D(rays, colors=colors, radii=0.015, labels=labels))

    def _log_plan(self, plan: PlanTrace) -> None:
        """G_LP's map and goal when the plan is new, and its path."""
        s = self.stream
        frame = compose(self.episode.start, plan.frame)
        if plan.occupied is not None:
            cells = np.where(plan.occupied, 100, np.where(plan.navigable, 0, 60))
            s.log(
                "world/local/map",
                draw.grid_map(cells, compose(frame, Pose2(plan.origin[0], plan.origin[1], 0.0)), plan.cell_size),
            )
            s.log(
                "world/local/goal",
                rr.Points3D(
                    draw.floor_points(body_to_world(frame, plan.goal)),
                    colors=draw.SUBGOAL_COLOR,
                    radii=0.08,
                    labels=["G_LP goal"],
                ),
            )
        s.log(
            "world/local/path",
            rr.LineStrips3D(
                [draw.floor_points(body_to_world(frame, plan.path))], colors=draw.SUBGOAL_COLOR, radii=0.025
            ),
        )
        self.plan_shown = True

    def finish(self, step: int, true_pose: Pose2, collisions: int, record: dict, keep: bool) -> Path | None:
        """Log where the episode ended and its metrics; the file lands when ``keep``."""
        self.stream.set_time("step", sequence=step)
        if step >= self.positions:
            self._log_pose(step, true_pose, collisions)
        self.columns.send()
        result = [f"{name}: {value:.4g}" for name, value in record["metrics"].items()] + [
            f"seconds: {record['seconds']}",
            f"seed: {record['seed']}",
        ]
        self.stream.log("episode/result", draw.markdown("Result", result), static=True)
        return self.close(keep)

    def close(self, keep: bool) -> Path | None:
        """Close the stream (once); the file lands when ``keep`` and is removed otherwise
        (an episode that raised leaves nothing behind)."""
        if self.closed:
            return None
        self.closed = True
        return draw.close_recording(self.stream, self.part, keep)


class PendingRecording:
    """An episode recorded only if it is kept (``record: failures``): its steps are held
    until the end, and a successful episode costs no recording at all (the recording is a
    sixth of a learned agent's step). Once the frames held pass ``hold_bytes`` (large
    frames, long episodes), the recording is made from ``make`` and goes on live. The
    frames are held as copies, so a simulator may reuse its buffers."""

    hold_bytes = 256 * 2**20

    def __init__(self, make: Callable[[], EpisodeRecorder]):
        self.make = make
        self.held: list[tuple] = []
        self.bytes = 0
        self.recorder: EpisodeRecorder | None = None

    def step(self, step: int, observation: Observation, true_pose: Pose2, trace: StepTrace, collisions: int) -> None:
        if self.recorder is not None:
            self.recorder.step(step, observation, true_pose, trace, collisions)
            return
        held = dataclasses.replace(observation, rgb=observation.rgb.copy(), depth=observation.depth.copy())
        self.held.append((step, held, true_pose, trace, collisions))
        self.bytes += held.rgb.nbytes + held.depth.nbytes
        if self.bytes > self.hold_bytes:
            self._start()

    def _start(self) -> None:
        self.recorder = self.make()
        for held in self.held:
            self.recorder.step(*held)
        self.held = []

    def finish(self, step: int, true_pose: Pose2, collisions: int, record: dict, keep: bool) -> Path | None:
        if self.recorder is None:
            if not keep:
                self.held = []
                return None
            self._start()
        return self.recorder.finish(step, true_pose, collisions, record, keep)

    def close(self, keep: bool) -> Path | None:
        self.held = []
        return None if self.recorder is None else self.recorder.close(keep)
