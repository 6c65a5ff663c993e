"""The NRNS agent (Algorithm 1 of the paper) behind the two-method agent interface.

At the start and at every sub-goal reached, the agent expands its topological map: the
current place becomes an explored node (with its image feature), G_EA adds unexplored nodes
in the free directions. Then G_T looks for the goal: past the switch threshold the agent
drives to the predicted goal position with G_LP and stops (when it cannot get there, G_T is
not heeded again before the agent has moved to another node). Otherwise G_D scores the
unexplored nodes and the one with the least predicted distance plus travel cost from the
current node becomes the next sub-goal, reached with G_LP. A sub-goal that did not become an
explored node (G_LP gave up, or stopped at a spot that merged elsewhere) is not chosen again;
nor is an unexplored node predicted infinitely far (an oracle's unwalkable spot).

The camera sees 120 degrees, so the frontier in view may lead nowhere: where nothing is
expected yet (the start, a place revisited), and whenever the best unexplored node is
predicted no closer to the goal than the sub-goal that brought the agent here, the agent
first turns a quarter turn and looks again (up to three times per place), which adds the
frontier of the new view. When no unexplored node is left after a
full look around, it goes back to the nearest explored node not yet looked all around from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Optional, Protocol

import numpy as np

from nrns.agent.explorable import ExplorableAreaConfig
from nrns.agent.local_policy import LocalPolicy, LocalPolicyConfig
from nrns.agent.modules import DISTANCE, EXPLORABLE, TARGET, GroundTruth
from nrns.agent.topomap import MapConfig, TopologicalMap
from nrns.geometry import Pose2, relative_pose
from nrns.models.encoder import EncoderConfig
from nrns.sim.config import AgentConfig, CameraConfig
from nrns.sim.protocol import Action, Observation

LOOKS_PER_PLACE = 3  # quarter turns: with the first view, all around


class Agent(Protocol):
    """What the evaluator runs: NRNS, its oracle variants and the baselines alike. ``log``
    holds a line per decision, and why (recordings show it)."""

    log: list[str]

    def reset(self, goal_image: np.ndarray) -> None:
        """Start an episode whose goal is the place ``goal_image`` (RGB) was taken from."""

    def act(self, observation: Observation) -> Action:
        """The next action."""


@dataclass
class AgentSpec:
    """Which agent, which modules it uses, and their settings.

    Args:
        policy: ``nrns`` (Algorithm 1 with the modules below) or ``bc`` (the BC w/ ResNet +
            GRU baseline; it uses only ``bc_checkpoint`` and ``encoder``).
        explorable: G_EA, ``learned`` (depth heuristic) or ``oracle`` (navigation map).
        target: G_T, ``learned`` or ``oracle`` (true goal position and visibility).
        distance: G_D, ``learned``, ``oracle`` (true geodesics) or ``random`` (the
            random-frontier baseline).
        distance_checkpoint: network.pt of a trained G_D (for ``distance: learned``).
        target_checkpoint: network.pt of a trained G_T (for ``target: learned``).
        bc_checkpoint: network.pt of a trained BC network (for ``policy: bc``).
        encoder: the image encoder the checkpoints were trained with.
        switch_threshold: G_T switch probability at which the agent heads for the goal.
        stop_radius: when G_LP gives up on the predicted goal position this close to it,
            the agent stops there anyway (success counts within 1 m).
        look_around: turn to look again where the frontier in view leads nowhere closer.
        map: topological map merging thresholds.
        local_policy: G_LP settings.
        explorable_area: G_EA settings.
    """

    policy: Literal["nrns", "bc"] = "nrns"
    explorable: Literal["learned", "oracle"] = "learned"
    target: Literal["learned", "oracle"] = "learned"
    distance: Literal["learned", "oracle", "random"] = "learned"
    distance_checkpoint: Optional[Path] = None
    target_checkpoint: Optional[Path] = None
    bc_checkpoint: Optional[Path] = None
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    switch_threshold: float = 0.5
    stop_radius: float = 0.75
    map: MapConfig = field(default_factory=MapConfig)
    local_policy: LocalPolicyConfig = field(default_factory=LocalPolicyConfig)
    explorable_area: ExplorableAreaConfig = field(default_factory=ExplorableAreaConfig)
    look_around: bool = True

    @property
    def uses_ground_truth(self) -> bool:
        return self.policy == "nrns" and "oracle" in (self.explorable, self.target, self.distance)

    @property
    def needs_features(self) -> bool:
        """Whether any network reads image features (the BC network, a learned G_T or G_D;
        oracles do not, so they skip the encoder)."""
        return self.policy == "bc" or "learned" in (self.target, self.distance)

    @property
    def checkpoints(self) -> str:
        """The checkpoints this agent reads, for results headers."""
        nrns = self.policy == "nrns"
        return (f"G_D {self.distance_checkpoint if nrns and self.distance == 'learned' else '-'}, "
                f"G_T {self.target_checkpoint if nrns and self.target == 'learned' else '-'}, "
                f"BC {self.bc_checkpoint if self.policy == 'bc' else '-'}, encoder {self.encoder.description}")

    @property
    def label(self) -> str:
        if self.policy == "bc":
            return f"BC w/ ResNet + GRU ({self.bc_checkpoint})"
        return f"G_EA {self.explorable}, G_T {self.target}, G_D {self.distance}"


def make_agent(spec: AgentSpec, camera: CameraConfig, body: AgentConfig, truth: GroundTruth | None = None, seed: int = 0) -> Agent:
    """The agent ``spec`` describes, ready for `Agent.reset`."""
    if spec.policy == "bc":
        from nrns.agent.behavior import BehaviorCloningAgent

        return BehaviorCloningAgent(spec.bc_checkpoint, spec.encoder)
    return NRNSAgent(spec, camera, body, truth=truth, seed=seed)


@dataclass
class Expansion:
    """One expansion of the map and what was decided there, kept for recordings: the node
    the agent stood at, its pose estimate, the bearings G_EA found free (radians), G_T's
    switch probability, G_D's prediction per node (metres; None when G_T sent the agent to
    the goal), the sub-goal chosen, or the explored node to go back to and look around from."""

    node: int
    pose: Pose2
    free_bearings: np.ndarray
    switch: float
    predicted: np.ndarray | None = None
    subgoal: int | None = None
    revisit: int | None = None


class NRNSAgent:
    def __init__(self, spec: AgentSpec, camera: CameraConfig, body: AgentConfig, truth: GroundTruth | None = None, seed: int = 0):
        if spec.uses_ground_truth and truth is None:
            raise ValueError(f"agent '{spec.label}' has oracle modules and needs ground truth")
        self.spec = spec
        self.body = body
        self.explorable = EXPLORABLE[spec.explorable](camera.hfov_deg, camera.sensor_height, spec.explorable_area, frontier_distance=spec.map.frontier_distance, truth=truth)
        self.target = TARGET[spec.target](spec.target_checkpoint, truth=truth)
        self.distance = DISTANCE[spec.distance](spec.distance_checkpoint, truth=truth, seed=seed)
        self.local = LocalPolicy(spec.local_policy, body, camera.hfov_deg, camera.sensor_height)
        self._start_episode(None)

    def _start_episode(self, goal_feature: np.ndarray | None) -> None:
        """Everything an episode builds up, emptied: map, sub-goals, turns, log."""
        self.goal_feature = goal_feature
        self.map = TopologicalMap(self.spec.map)
        self.current: int | None = None
        self.subgoal: int | None = None
        self.failed: set[int] = set()
        self.heading_for_goal = False
        self.goal_unreachable_from: int | None = None
        self.navigating = False
        self.turns_left = 0
        self.looks = 0
        self.surveyed: list[np.ndarray] = []
        self.expected = math.inf
        self.log: list[str] = []
        self.expansion: Expansion | None = None

    def _encode(self, rgb: np.ndarray) -> np.ndarray | None:
        if not self.spec.needs_features:
            return None
        from nrns.models.encoder import encode_frame

        return encode_frame(self.spec.encoder, rgb).numpy()[0]

    def reset(self, goal_image: np.ndarray) -> None:
        self._start_episode(self._encode(goal_image))

    def act(self, observation: Observation) -> Action:
        if self.turns_left:
            self.turns_left -= 1
            if self.turns_left:
                return Action.TURN_LEFT
            return self._expand_and_decide(observation)
        if self.navigating:
            action = self._local_step(observation)
            if action is not None:
                return action
        return self._expand_and_decide(observation)

    def _expand_and_decide(self, observation: Observation) -> Action:
        pose = observation.odometry
        feature = self._encode(observation.rgb)
        node = self.map.add_explored(pose, feature, observation.rgb, observation.depth, previous=self.current)
        self.current = node
        if self.subgoal is not None and not self.map.nodes[self.subgoal].explored:
            # G_LP stopped short of it (or at a snapped spot that merged elsewhere): tried.
            self.failed.add(self.subgoal)
        self.subgoal = None
        free = self.explorable(observation)
        for bearing in free:
            self.map.add_frontier(node, float(bearing), seen_from=pose)
        estimate = self.target(feature, self.goal_feature, observation)
        self.expansion = Expansion(node, pose, np.asarray(free, dtype=float), estimate.switch)
        if estimate.switch >= self.spec.switch_threshold and node != self.goal_unreachable_from:
            self.heading_for_goal = True
            self.log.append(f"goal in sight (switch {estimate.switch:.2f}): drive {estimate.distance:.2f} m at {math.degrees(estimate.bearing):.0f} deg")
            return self._navigate(observation, estimate.distance, estimate.bearing)
        predicted = self.distance(self.map, self.goal_feature)
        self.expansion.predicted = predicted
        candidates = [i for i, n in enumerate(self.map.nodes) if not n.explored and i not in self.failed and math.isfinite(predicted[i])]
        travel = self.map.travel_costs(node)
        if not candidates:
            if self.looks < LOOKS_PER_PLACE:
                return self._look_around(pose, "no unexplored node left")
            return self._revisit(observation, travel)
        score = np.array([predicted[i] + travel[i] for i in candidates])
        best = candidates[int(np.argmin(score))]
        if self.spec.look_around and self.looks < LOOKS_PER_PLACE and (math.isinf(self.expected) or predicted[best] >= self.expected - 0.1):
            return self._look_around(pose, f"best sub-goal {best} predicted {predicted[best]:.2f} m, no closer than expected here ({self.expected:.2f} m)")
        self.subgoal = self.expansion.subgoal = best
        self.looks, self.expected = 0, float(predicted[best])
        self.log.append(f"sub-goal {self.subgoal}: predicted {predicted[self.subgoal]:.2f} m + travel {travel[self.subgoal]:.2f} m")
        return self._navigate_to(observation, self.subgoal)

    def _look_around(self, pose, reason: str) -> Action:
        """Turn a quarter turn to the left, then expand and decide again; after the third,
        the place counts as surveyed."""
        self.looks += 1
        if self.looks == LOOKS_PER_PLACE:
            self.surveyed.append(pose.xy)
        self.turns_left = int(round(90.0 / self.body.turn_deg)) - 1
        self.log.append(f"{reason}: look around")
        return Action.TURN_LEFT

    def _revisit(self, observation: Observation, travel: np.ndarray) -> Action:
        """Nothing left to explore from here, all around: go back to the nearest explored
        node (along the graph) whose place was not looked all around yet."""
        radius = self.spec.map.merge_distance
        unsurveyed = [i for i, n in enumerate(self.map.nodes) if n.explored and math.isfinite(travel[i]) and i != self.current
                      and all(np.linalg.norm(n.pose.xy - p) > radius for p in self.surveyed)]
        if not unsurveyed:
            self.log.append("no unexplored node left anywhere: turn")
            return Action.TURN_LEFT
        node = self.expansion.revisit = min(unsurveyed, key=lambda i: travel[i])
        self.looks, self.expected = 0, math.inf
        self.log.append(f"no unexplored node left here: back to node {node} ({travel[node]:.2f} m) to look around there")
        return self._navigate_to(observation, node)

    def _navigate_to(self, observation: Observation, node: int) -> Action:
        target = relative_pose(observation.odometry, self.map.nodes[node].pose)
        return self._navigate(observation, math.hypot(target.x, target.y), math.atan2(target.y, target.x))

    def _navigate(self, observation: Observation, distance: float, bearing: float) -> Action:
        self.local.start(observation.odometry, distance, bearing)
        self.navigating = True
        action = self._local_step(observation)
        return Action.TURN_LEFT if action is None else action

    def _local_step(self, observation: Observation) -> Action | None:
        """G_LP's next action; when it stops: STOP if that was the goal and it got there,
        otherwise None (time to expand and decide again), remembering sub-goals given up."""
        action = self.local.act(observation.odometry, observation.depth, observation.collided)
        if action != Action.STOP:
            return action
        self.navigating = False
        if self.heading_for_goal:
            if self.local.reached:
                self.log.append("reached the predicted goal position: stop")
                return Action.STOP
            remaining = self.local.remaining(observation.odometry)
            if remaining <= self.spec.stop_radius:
                self.log.append(f"stuck {remaining:.2f} m from the predicted goal position, within the stop radius: stop")
                return Action.STOP
            self.heading_for_goal = False
            self.goal_unreachable_from = self.current
            self.log.append("could not reach the predicted goal position: explore on")
        elif self.subgoal is not None and not self.local.reached:
            self.log.append(f"gave up on sub-goal {self.subgoal}")
        return None
