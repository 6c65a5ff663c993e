"""The NRNS agent (Algorithm 1 of the paper) behind the two-method agent interface.

At the start and at every sub-goal reached, the agent expands its topological map: the
current place becomes an explored node (with its image feature), G_EA adds unexplored nodes
in the free directions. Then G_T looks for the goal: past the switch threshold the agent
drives to the predicted goal position with G_LP. There, in closed loop (the default), it
asks G_T again and stops only when G_T places the goal within ``approach.stop_distance``;
a goal still farther is driven to again (``approach.max_legs`` times at most before the
agent explores on), a goal no longer in sight sends it exploring, looking around first. The
paper's agent (``approach.closed_loop: false``) stops on arrival. When G_LP cannot get
there, G_T is not heeded again before the agent has moved to another node. Otherwise G_D scores the
unexplored nodes and the one with the least predicted distance plus travel cost from the
current node becomes the next sub-goal, reached with G_LP (with ``goal_matches``, beyond the
paper, less a bonus for the keypoint matches with the goal image of the view each was seen
from). A sub-goal that did not become an
explored node (G_LP gave up, or stopped at a spot that merged elsewhere) is not chosen again
while other unexplored nodes are left; once none is, it is tried again from where the agent
then stands (``subgoal_retries`` times): a way G_LP did not get through from one side at times
opens from a step closer. An unexplored node predicted infinitely far (an oracle's
unwalkable spot) is never chosen.

The camera sees 120 degrees, so the frontier in view may lead nowhere: where nothing is
expected yet (the start, a place revisited), and whenever the best unexplored node is
predicted no closer to the goal than the sub-goal that brought the agent here, the agent
first turns a quarter turn and looks again (up to three times per place, and not again
where it has looked all around before), which adds the frontier of the new view. When no
unexplored node is left after a full look around, it goes back to the nearest explored
node not yet looked all around from (each at most once); where there is none, it wanders (a step forward where
the floor ahead is free and the last step did not bump, a turn otherwise) until a frontier
shows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Optional

import numpy as np
from jsonargparse.typing import NonNegativeInt, PositiveFloat

from nrns.agent.last_mile import KEYPOINTS, LastMile, LastMileConfig
from nrns.agent.local_policy import LocalPolicy, LocalPolicyConfig
from nrns.agent.modules import (
    DepthExplorableArea,
    DistanceModule,
    ExplorableModule,
    GroundTruth,
    LearnedDistance,
    LearnedTarget,
    ModuleContext,
    TargetEstimate,
    TargetModule,
)
from nrns.agent.spec import AgentSpec
from nrns.agent.topomap import MapConfig, TopologicalMap
from nrns.agent.trace import ExpansionTrace, PlanTrace, StepTrace
from nrns.errors import ConfigError
from nrns.explorable import DIRECTIONS_DEG, FRONTIER_DISTANCE, SECTOR_DEG, ExplorableAreaConfig, free_directions
from nrns.geometry import Pose2, body_to_world, polar_to_body, relative_pose
from nrns.models.encoder_config import AgentEncoderConfig
from nrns.sim.config import AgentConfig, CameraConfig
from nrns.sim.protocol import Action, Observation

LOOKS_PER_PLACE = 3  # quarter turns: with the first view, all around
# The floor ahead a step out of a dead end needs: half a metre, the agent's full width.
WANDER_FREE = ExplorableAreaConfig(distance=0.5, fallback_distance=None, clearance=AgentConfig().radius)
MODULE_SLOTS = ("explorable", "target", "distance")


@dataclass(frozen=True)
class GoalMatches:
    """Keypoint matches with the goal image as a cue beside G_D's frontier scores.

    Each explored node's view is matched once with the goal image (the last mile's matching:
    keypoints, upscale, contrast threshold and ratio of ``matching``); an unexplored node's
    cue is the most matches among the views it was seen from. On the agent's own maps the
    spot G_D ranks first is a closest one 0.20 of the time, 0.25 with this cue at weight 2
    (docs/results.md, fifteenth pass).

    Args:
        weight: metres taken off a frontier node's score per standard deviation of the cue
            above the candidates' mean.
        matching: the keypoint settings (the PnP settings are not used).
    """

    weight: float = 2.0
    matching: LastMileConfig = LastMileConfig()

    def __post_init__(self) -> None:
        if self.matching.dense is not None:
            raise ConfigError("goal_matches.matching.dense must be null: the cue counts keypoint matches")


def frontier_scores(
    predicted: np.ndarray, travel: np.ndarray, cue: np.ndarray, travel_weight: float, cue_weight: float
) -> np.ndarray:
    """Scores of frontier nodes (least is the next sub-goal): predicted metres to the goal,
    plus ``travel_weight`` per metre of travel, less ``cue_weight`` per standard deviation of
    ``cue`` above its mean over these nodes (none where the cue is the same for all)."""
    spread = cue.std()
    z = (cue - cue.mean()) / spread if spread > 0 else np.zeros_like(cue, dtype=float)
    return predicted + travel_weight * travel - cue_weight * z


@dataclass(frozen=True)
class GoalApproach:
    """How the agent closes in on the goal once G_T's switch fires.

    Args:
        closed_loop: ask G_T again at each spot reached and stop only when it places the
            goal within ``stop_distance``; false drives G_T's first estimate and stops
            there (the paper's agent), or when stuck within ``stop_radius`` of it.
        stop_distance: metres of G_T's distance estimate within which the agent stops
            (closed loop; success counts within 1 m).
        max_legs: drives toward G_T's estimates in a row before the agent explores on
            (closed loop).
        stop_radius: when G_LP gives up on the predicted goal position this close to it,
            the agent stops there anyway (open loop).
        confirm: a stop needs the goal within ``stop_distance`` at two expansions in a row
            (closed loop): at the first, the agent drives to the estimate and asks again
            from there, a step closer and from another view.
        stop_similarity: the cosine similarity between the encoder's features of the
            current view and of the goal image that a stop needs as well (None: no such
            check); below it, the agent looks around where it stands for a view alike the
            goal's, then explores on.
        head_back: when the steps left are about those the way back needs, go back along
            the map to where G_T saw the goal best (highest switch; nearest estimate among
            equals) and stop there, rather than end the episode wherever the search is.
        head_back_to_goal: on the way back, go on from that place to where G_T placed the
            goal from it (as far as G_LP gets) before stopping: the head back otherwise
            ends where G_T saw the goal, 1-2 m from it (docs/results.md, sixteenth pass).
        head_back_to: where the head back goes: ``sighting``, where G_T saw the goal best
            (above); ``likeness``, where the agent stood at the view most alike the goal
            image (each step's view is encoded for it): G_T's surest sightings are 1-7 m
            from the goal in most head backs that fail, G_T placing the goal within reach
            there again (docs/results.md, thirty-first pass).
        head_back_reach: metres from the head back's last point (the place of the best
            sighting, or the view) within which it counts as reached (None: G_LP's
            ``goal_tolerance``); G_LP's 0.25 m steps land within half a step for sure. G_LP's
            0.25 m left the likeness head back ending 1.06-1.10 m from goals its views were
            0.93-0.99 m from (docs/results.md, thirty-second pass).
        likeness_stride: with ``head_back_to: likeness``, encode the view of every n-th step
            for it (1: every step's); views of the map's expansions, which G_T's features
            encode anyway, count whatever the stride. The encoding was 38% of the all-learned
            row's time (docs/results.md, thirty-second pass).
        scan: where a stop waits only on the view's likeness, turn all around one body turn
            at a time and stop at the first view at least ``stop_similarity`` alike the goal
            image, instead of looking around in quarter turns (which see headings up to 45
            deg from the goal camera's, where likeness tells little: docs/results.md, tenth
            pass); after a full turn without one, explore on and scan no more at that place.
    """

    closed_loop: bool = True
    stop_distance: float = 0.75
    max_legs: int = 4
    stop_radius: float = 0.75
    confirm: bool = False
    stop_similarity: Optional[float] = None
    head_back: bool = False
    head_back_to_goal: bool = False
    head_back_to: Literal["sighting", "likeness"] = "sighting"
    head_back_reach: Optional[float] = None
    likeness_stride: int = 1
    scan: bool = False

    def __post_init__(self) -> None:
        if self.head_back_to_goal and not self.head_back:
            raise ConfigError("approach.head_back_to_goal needs approach.head_back: true")
        if self.head_back_to == "likeness" and (not self.head_back or self.head_back_to_goal):
            raise ConfigError(
                "approach.head_back_to: likeness needs approach.head_back: true and approach.head_back_to_goal: "
                "false (it heads back to the view itself)"
            )
        if self.head_back_reach is not None and (not self.head_back or self.head_back_reach <= 0):
            raise ConfigError(
                f"approach.head_back_reach: expected metres above 0 with approach.head_back: true, got "
                f"{self.head_back_reach!r} with head_back {self.head_back}"
            )
        if self.likeness_stride < 1 or (self.likeness_stride > 1 and self.head_back_to != "likeness"):
            raise ConfigError(
                f"approach.likeness_stride: expected steps at or above 1, above 1 only with approach.head_back_to: "
                f"likeness; got {self.likeness_stride!r} with head_back_to {self.head_back_to!r}"
            )
        if self.scan and (self.stop_similarity is None or not self.closed_loop):
            raise ConfigError("approach.scan needs approach.stop_similarity and approach.closed_loop: true")


class NRNSAgentSpec(AgentSpec):
    """The NRNS agent: its three modules, each learned or an oracle, and its settings.

    Args:
        explorable: G_EA (``DepthExplorableArea``, the default, or ``OracleExplorableArea``).
        target: G_T (``LearnedTarget``, the default, or ``OracleTarget``).
        distance: G_D (``LearnedDistance``, the default, ``OracleDistance`` or
            ``RandomDistance``, the random-frontier baseline).
        encoder: the image encoder the learned modules were trained with.
        switch_threshold: G_T switch probability at which the agent heads for the goal.
        approach: how it closes in on the goal once the switch fires.
        last_mile: the keypoint-and-PnP goal fix (`nrns.agent.last_mile`, beyond the
            paper): at every expansion where it finds the goal image's view, its fix
            replaces G_T's estimate, to drive on and to stop on; where it finds none,
            G_T's estimate decides alone (a stop needing a fix kept agents that had
            reached the goal looking for one until their steps ran out).
        goal_matches: keypoint matches with the goal image beside G_D's scores of the
            frontier (`GoalMatches`, beyond the paper; None: G_D and travel alone).
        travel_weight: metres of predicted distance one metre of travel along the map
            costs when choosing the next sub-goal (the paper adds it at full weight).
        look_around: turn to look again where the frontier in view leads nowhere closer.
        look_margin: metres by which the best sub-goal must be predicted closer than the one
            that brought the agent here for it to go on without looking around; None looks
            around only where nothing is expected yet (the start, a place revisited, after
            a drive toward the goal): fewer steps spent turning, but the easy episodes lose
            the looks that find their goal (docs/results.md, eleventh pass).
        look_spacing: metres from a place already looked all around from within which the
            agent does not look around again: the map holds the views, frontier and G_T's
            answers of that place (None: anywhere again, the agent before the eleventh pass).
        subgoal_retries: times a sub-goal G_LP did not reach is tried again, once no other
            unexplored node is left, from wherever the agent then is (0: never, the agent
            before; docs/results.md, eighteenth pass).
        retry_from: metres from where each try at such a sub-goal began beyond which it is
            a candidate again (up to ``subgoal_retries`` times) while other unexplored nodes
            are left: the one way on that G_LP did not get through from one side, tried from
            another (docs/results.md, twenty-first pass). None: only once none is left.
        map: topological map merging thresholds.
        local_policy: G_LP settings.
    """

    def __init__(
        self,
        explorable: Optional[ExplorableModule] = None,
        target: Optional[TargetModule] = None,
        distance: Optional[DistanceModule] = None,
        encoder: AgentEncoderConfig = AgentEncoderConfig(),
        switch_threshold: float = 0.5,
        approach: GoalApproach = GoalApproach(),
        last_mile: Optional[LastMileConfig] = None,
        goal_matches: Optional[GoalMatches] = None,
        travel_weight: float = 1.0,
        look_around: bool = True,
        look_margin: Optional[float] = 0.1,
        look_spacing: Optional[float] = 0.5,
        subgoal_retries: NonNegativeInt = 1,
        retry_from: Optional[PositiveFloat] = None,
        map: MapConfig = MapConfig(),
        local_policy: LocalPolicyConfig = LocalPolicyConfig(),
    ):
        self.explorable = explorable if explorable is not None else DepthExplorableArea()
        self.target = target if target is not None else LearnedTarget()
        self.distance = distance if distance is not None else LearnedDistance()
        self.encoder = encoder
        self.switch_threshold = switch_threshold
        self.approach = approach
        self.last_mile = last_mile
        self.goal_matches = goal_matches
        self.travel_weight = travel_weight
        self.look_around = look_around
        self.look_margin = look_margin
        self.look_spacing = look_spacing
        self.subgoal_retries = subgoal_retries
        self.retry_from = retry_from
        self.map = map
        self.local_policy = local_policy

    @property
    def modules(self) -> dict[str, ExplorableModule | TargetModule | DistanceModule]:
        return {slot: getattr(self, slot) for slot in MODULE_SLOTS}

    def with_settings(self, **settings) -> "NRNSAgentSpec":
        """This agent with some init arguments replaced (modules: ``explorable=``,
        ``target=``, ``distance=``)."""
        return NRNSAgentSpec(**{**self.init_args(), **settings})

    @property
    def label(self) -> str:
        kinds = f"G_EA {self.explorable.kind}, G_T {self.target.kind}, G_D {self.distance.kind}"
        last_mile = f", last mile {self.last_mile.method}" if self.last_mile else ""
        matches = f", goal matches x {self.goal_matches.weight}" if self.goal_matches else ""
        return f"{kinds}{last_mile}{matches}; switch threshold {self.switch_threshold}"

    @property
    def needs_truth(self) -> bool:
        return any(m.needs_truth for m in self.modules.values())

    @property
    def needs_features(self) -> bool:
        likeness = self.approach.stop_similarity is not None or self.approach.head_back_to == "likeness"
        return likeness or any(m.needs_features for m in self.modules.values())

    def checkpoints(self) -> dict[str, Path | None]:
        return {
            f"{slot}.{name}": path
            for slot, module in self.modules.items()
            for name, path in module.checkpoints().items()
        }

    def check(self, key: str = "agent", module_keys: dict[str, str] | None = None) -> None:
        for slot, module in self.modules.items():
            module.check((module_keys or {}).get(slot, f"{key}.{slot}"))
        matchings = {"last_mile": self.last_mile, "goal_matches.matching": getattr(self.goal_matches, "matching", None)}
        for name, matching in matchings.items():
            if matching is not None and matching.keypoints not in KEYPOINTS:
                raise ConfigError(
                    f"{key}.{name}.keypoints is {matching.keypoints!r}, expected one of {', '.join(KEYPOINTS)}"
                )
        super().check(key)

    def make(
        self,
        camera: CameraConfig,
        body: AgentConfig,
        truth: GroundTruth | None = None,
        seed: int = 0,
        max_steps: int | None = None,
    ) -> "NRNSAgent":
        return NRNSAgent(self, camera, body, truth=truth, seed=seed, max_steps=max_steps)


def cosine_similarity(a: np.ndarray | None, b: np.ndarray | None) -> float:
    """Cosine similarity of two feature vectors (NaN without features)."""
    if a is None or b is None:
        return math.nan
    return float(np.dot(a, b) / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-12))


class NRNSAgent:
    def __init__(
        self,
        spec: NRNSAgentSpec,
        camera: CameraConfig,
        body: AgentConfig,
        truth: GroundTruth | None = None,
        seed: int = 0,
        max_steps: int | None = None,
    ):
        if spec.needs_truth and truth is None:
            raise ValueError(f"agent '{spec.label}' has oracle modules and needs ground truth")
        self.spec = spec
        self.body = body
        context = ModuleContext(camera, truth, seed)
        self.explorable = spec.explorable.build(context)
        self.target = spec.target.build(context)
        self.distance = spec.distance.build(context)
        self.local = LocalPolicy(spec.local_policy, body, camera.hfov_deg, camera.sensor_height)
        self.hfov_deg = camera.hfov_deg
        self.sensor_height = camera.sensor_height
        self.max_steps = max_steps
        self.features = None
        if spec.needs_features:
            from nrns.models.encoder import EpisodeFeatures

            self.features = EpisodeFeatures(spec.encoder, spec.encoder.runtime)
        self._start_episode(None, None, None)

    def _start_episode(
        self, goal_feature: np.ndarray | None, last_mile: LastMile | None, goal_matcher: LastMile | None
    ) -> None:
        """Everything an episode builds up, emptied: map, sub-goals, turns, plans reported."""
        self.goal_feature = goal_feature
        self.last_mile = last_mile
        self.goal_matcher = goal_matcher
        self.view_matches: dict[int, int] = {}  # explored node: its first view's matches with the goal image
        self.map = TopologicalMap(self.spec.map)
        self.current: int | None = None
        self.subgoal: int | None = None
        self.failed: dict[int, list[np.ndarray]] = {}  # unexplored node: where each try G_LP did not finish began
        self.revisited: set[int] = set()  # explored nodes gone back to, to look around there
        self.heading_for_goal = False
        self.goal_legs = 0  # drives toward G_T's estimates since the last sub-goal
        self.near_before = False  # the last expansion placed the goal within stop_distance
        self.steps = 0  # actions so far
        self.best_sighting: tuple[float, float, int] | None = None  # (switch, -distance, node) or (likeness, 0, node)
        self.sighted_goal: np.ndarray | None = None  # where G_T placed the goal at the best sighting, or the view was
        self.way_back = math.inf  # metres along the map from the last expansion to the best sighting
        self.route: list[np.ndarray] | None = None  # positions still to pass on the way back
        self.goal_unreachable_from: int | None = None
        self.navigating = False
        self.turns_left = 0
        self.looks = 0
        self.surveyed: list[np.ndarray] = []
        self.scan_views = 0  # views still to look at in this scan for one alike the goal image
        self.scanned: list[np.ndarray] = []  # places scanned all around
        self.expected = math.inf
        self.plan_reported = self.local.revision
        self.lines: list[str] = []  # this step's decision log
        self.expansion: dict | None = None  # this step's expansion, as it is decided

    def _encode(self, rgb: np.ndarray) -> np.ndarray | None:
        if self.features is None:
            return None
        return self.features(rgb).numpy()[0]

    def reset(self, goal_image: np.ndarray) -> None:
        if self.features is not None:
            self.features.clear()
        config, cue = self.spec.last_mile, self.spec.goal_matches
        self._start_episode(
            self._encode(goal_image),
            LastMile(config, goal_image, self.hfov_deg) if config else None,
            LastMile(cue.matching, goal_image, self.hfov_deg) if cue else None,
        )

    def act(self, observation: Observation) -> StepTrace:
        self.lines, self.expansion = [], None
        action = self._decide(observation)
        self.steps += 1
        expansion = (
            ExpansionTrace(self.map.positions, self.map.explored, sorted(self.map.edges), **self.expansion)
            if self.expansion
            else None
        )
        return StepTrace(action, self.lines, expansion, self._plan_trace())

    def _decide(self, observation: Observation) -> Action:
        approach = self.spec.approach
        if approach.head_back_to == "likeness" and self.route is None and self.current is not None:
            if self.steps % approach.likeness_stride == 0:
                self._note_view(observation)
        if self.route is None and self._time_to_head_back():
            sighting = self.best_sighting
            self.route = [self.map.nodes[n].pose.xy for n in self.map.route(self.current, sighting[2])]
            if self.spec.approach.head_back_to_goal or self.spec.approach.head_back_to == "likeness":
                self.route.append(self.sighted_goal)
            self.navigating, self.turns_left, self.heading_for_goal, self.subgoal = False, 0, False, None
            self.scan_views = 0
            self.lines.append(
                f"{self.max_steps - self.steps} steps left, about what the {self.way_back:.2f} m back to node "
                f"{sighting[2]} need, {self._best_place()}: head back"
            )
        if self.route is not None:
            return self._head_back(observation)
        if self.scan_views:
            return self._scan_step(observation)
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

    def _time_to_head_back(self) -> bool:
        """Whether the steps left are down to those the way back to the best sighting
        needs, with room to spare: twice the forward steps of its length, and two full
        turns."""
        if not self.spec.approach.head_back or self.max_steps is None or self.best_sighting is None:
            return False
        needed = 2.0 * self.way_back / self.body.forward_step + 2.0 * 360.0 / self.body.turn_deg
        return self.max_steps - self.steps <= needed

    def _head_back(self, observation: Observation) -> Action:
        """The next action on the way back to the best sighting; STOP there."""
        if self.navigating:
            action = self.local.act(observation.odometry, observation.depth, observation.collided)
            if action != Action.STOP:
                return action
            self.navigating = False
        while self.route:
            x, y = self.route.pop(0)
            there = relative_pose(observation.odometry, Pose2(float(x), float(y), 0.0))
            distance = math.hypot(there.x, there.y)
            reach = self.spec.approach.head_back_reach
            tolerance = reach if reach is not None and not self.route else self.local.config.goal_tolerance
            if distance > tolerance:
                self.local.start(observation.odometry, distance, math.atan2(there.y, there.x), tolerance)
                self.navigating = True
                return self._head_back(observation)
        place = "at the goal G_T placed from" if self.spec.approach.head_back_to_goal else "back"
        self.lines.append(f"{place} {self._best_place()}: stop")
        return Action.STOP

    def _best_place(self) -> str:
        """Where the head back goes, in words."""
        if self.spec.approach.head_back_to == "likeness":
            return f"where the view was most alike the goal image ({self.best_sighting[0]:.3f})"
        return f"where G_T saw the goal best (switch {self.best_sighting[0]:.2f})"

    def _plan_trace(self) -> PlanTrace | None:
        """G_LP's plan when it made one or walked it again since the last report, while
        driving (a finished sub-goal's plan stays with G_LP until the next one starts)."""
        local, plan = self.local, self.local.plan
        if not self.navigating or plan is None or local.revision == self.plan_reported:
            return None
        grid = (plan.occupied, plan.navmap.navigable) if local.plan_revision > self.plan_reported else (None, None)
        self.plan_reported = local.revision
        return PlanTrace(local.frame, plan.path, plan.goal, local.origin, local.config.cell_size, *grid)

    def _expand_and_decide(self, observation: Observation) -> Action:
        pose = observation.odometry
        feature = self._encode(observation.rgb)
        node = self.map.add_explored(pose, feature, previous=self.current)
        self.current = node
        if self.goal_matcher is not None and node not in self.view_matches:
            self.view_matches[node] = len(self.goal_matcher.matches(observation.rgb)[0])
        if self.subgoal is not None and not self.map.nodes[self.subgoal].explored:
            # G_LP stopped short of it (or at a snapped spot that merged elsewhere): tried.
            self.failed.setdefault(self.subgoal, []).append(self.local.frame.xy)
            if self.local.reached:
                self.lines.append(f"stopped short of sub-goal {self.subgoal}, at a spot that is another node")
        self.subgoal = None
        free = self.explorable(observation)
        for bearing in free:
            self.map.add_frontier(node, float(bearing), seen_from=pose)
        estimate = self.target(feature, self.goal_feature, observation)
        asked = self.last_mile is not None and self.spec.last_mile.asked(estimate.switch, estimate.distance)
        fix = self.last_mile.fix(observation.rgb, observation.depth) if asked else None
        if fix is not None:
            self.lines.append(
                f"last mile ({self.spec.last_mile.method}) fixes the goal {fix.distance:.2f} m away at "
                f"{math.degrees(fix.bearing):.0f} deg "
                f"({fix.evidence}; G_T switch {estimate.switch:.2f})"
            )
            estimate = TargetEstimate(1.0, fix.distance, fix.bearing)
        directions = np.radians(DIRECTIONS_DEG)
        in_sector = np.abs(directions[:, None] - np.reshape(free, (1, -1))) <= math.radians(SECTOR_DEG / 2) + 1e-9
        free_flags = in_sector.any(axis=1)
        self.expansion = {
            "pose": pose,
            "directions": directions,
            "free": free_flags,
            "frontier_distance": FRONTIER_DISTANCE,
            "switch": estimate.switch,
        }
        approach = self.spec.approach
        confirmed, self.near_before = self.near_before or not approach.confirm, False
        travel = self.map.travel_costs(node)  # the map is whole for this expansion
        if approach.head_back:
            self._note_sighting(node, observation, estimate, travel)
        if estimate.switch >= self.spec.switch_threshold:
            sighting = f"goal in sight (switch {estimate.switch:.2f}) {estimate.distance:.2f} m away"
            near = approach.closed_loop and estimate.distance <= approach.stop_distance
            if near and not confirmed:
                sighting += f", within {approach.stop_distance:.2f} m for the first time"
            if near and confirmed:
                similarity = cosine_similarity(feature, self.goal_feature)
                if approach.stop_similarity is None or similarity >= approach.stop_similarity:
                    self.lines.append(f"{sighting}, within {approach.stop_distance:.2f} m: stop")
                    return Action.STOP
                unlike = f"the view is {similarity:.2f} alike the goal image (a stop needs {approach.stop_similarity})"
                if approach.scan:
                    if not self._near_any(pose, self.scanned):
                        return self._start_scan(pose, f"{sighting}, but {unlike}")
                    self.lines.append(f"{sighting}, but {unlike}, scanned all around here before: explore on")
                elif self.looks < LOOKS_PER_PLACE:
                    self.near_before = True  # confirmed; only the view is not the goal's yet
                    return self._look_around(pose, f"{sighting}, but {unlike}")
                else:
                    self.lines.append(f"{sighting}, but {unlike}, looking all around: explore on")
            elif node == self.goal_unreachable_from:
                self.lines.append(f"{sighting}, but G_LP could not get there from here: explore on")
            elif not approach.closed_loop or self.goal_legs < approach.max_legs:
                self.heading_for_goal = True
                self.goal_legs += 1
                if approach.closed_loop:  # where the goal is not confirmed on arrival, look around first
                    self.looks, self.expected = 0, math.inf
                self.near_before = near
                self.lines.append(f"{sighting}: drive there, at {math.degrees(estimate.bearing):.0f} deg")
                return self._navigate(observation, estimate.distance, estimate.bearing)
            else:
                self.lines.append(f"{sighting}, but {approach.max_legs} drives toward it did not get there: explore on")
        predicted = self.distance(self.map, self.goal_feature)
        self.expansion["predicted"] = predicted
        open_nodes = [i for i, n in enumerate(self.map.nodes) if not n.explored and math.isfinite(predicted[i])]
        candidates = [i for i in open_nodes if i not in self.failed or self._retry_from_here(i, pose)]
        spacing = self.spec.look_spacing
        may_look = self.looks < LOOKS_PER_PLACE and (
            spacing is None or not self._near_any(pose, self.surveyed, spacing)
        )
        retry = ""
        if not candidates:
            if may_look:
                return self._look_around(pose, "no unexplored node left")
            candidates = [i for i in open_nodes if len(self.failed.get(i, ())) <= self.spec.subgoal_retries]
            if not candidates:
                return self._revisit(observation, travel)
            retry = ", tried again: no other unexplored node is left"
        seen = self._seen_matches()
        cue = np.array([seen.get(i, 0) for i in candidates], dtype=float)
        weight = self.spec.goal_matches.weight if self.spec.goal_matches else 0.0
        score = frontier_scores(predicted[candidates], travel[candidates], cue, self.spec.travel_weight, weight)
        best = candidates[int(np.argmin(score))]
        if best in self.failed and not retry:
            retry = f", tried again: over {self.spec.retry_from:.2f} m from where each try began"
        if self.spec.look_around and may_look and (math.isinf(self.expected) or self._no_closer(predicted[best])):
            return self._look_around(
                pose,
                f"best sub-goal {best} predicted {predicted[best]:.2f} m, no closer than expected here "
                f"({self.expected:.2f} m)",
            )
        self.subgoal = self.expansion["subgoal"] = best
        self.looks, self.expected, self.goal_legs = 0, float(predicted[best]), 0
        matches = f", seen in a view with {seen.get(best, 0)} goal matches" if self.goal_matcher else ""
        self.lines.append(
            f"sub-goal {self.subgoal}: predicted {predicted[self.subgoal]:.2f} m + travel {travel[self.subgoal]:.2f} m"
            f"{matches}{retry}"
        )
        return self._navigate_to(observation, self.subgoal)

    def _retry_from_here(self, node: int, pose: Pose2) -> bool:
        """Whether a sub-goal G_LP did not reach may be tried again from ``pose``."""
        far = self.spec.retry_from
        return (
            far is not None
            and len(self.failed[node]) <= self.spec.subgoal_retries
            and all(np.linalg.norm(pose.xy - start) >= far for start in self.failed[node])
        )

    def _seen_matches(self) -> dict[int, int]:
        """Per node joined to a matched view, the most keypoint matches with the goal image
        among the views it was seen from (empty without the cue)."""
        seen: dict[int, int] = {}
        for a, b in self.map.edges if self.view_matches else ():
            for node, view in ((a, b), (b, a)):
                if view in self.view_matches:
                    seen[node] = max(seen.get(node, 0), self.view_matches[view])
        return seen

    def _no_closer(self, predicted: float) -> bool:
        """Whether a sub-goal predicted this far is no closer than expected here."""
        margin = self.spec.look_margin
        return margin is not None and predicted >= self.expected - margin

    def _note_sighting(self, node: int, observation: Observation, estimate: TargetEstimate, travel: np.ndarray) -> None:
        """Keep the best sighting so far (with where G_T placed the goal from this view; or the
        view most alike the goal image), and the way back to it from ``node`` (``travel``: the
        map's travel costs from there)."""
        sighting = (estimate.switch, -estimate.distance, node)
        if self.spec.approach.head_back_to == "likeness":
            self._note_view(observation)
        elif estimate.switch >= self.spec.switch_threshold and sighting > (self.best_sighting or (-math.inf,)):
            self.best_sighting = sighting
            pose = observation.odometry
            self.sighted_goal = body_to_world(pose, polar_to_body(estimate.distance, estimate.bearing))[0]
        if self.best_sighting is not None:
            best = self.best_sighting[2]
            straight = float(np.linalg.norm(self.map.nodes[best].pose.xy - self.map.nodes[node].pose.xy))
            self.way_back = float(travel[best]) if math.isfinite(travel[best]) else straight
            if self.spec.approach.head_back_to_goal:
                self.way_back -= self.best_sighting[1]  # and on to the goal G_T placed from there

    def _note_view(self, observation: Observation) -> None:
        """Keep the view most alike the goal image so far (``head_back_to: likeness``): where
        it was seen, on the way from the current node."""
        similarity = cosine_similarity(self._encode(observation.rgb), self.goal_feature)
        if similarity > (self.best_sighting or (-math.inf,))[0]:
            self.best_sighting, self.sighted_goal = (similarity, 0.0, self.current), observation.odometry.xy

    def _look_around(self, pose, reason: str) -> Action:
        """Turn a quarter turn to the left, then expand and decide again; after the third,
        the place counts as surveyed."""
        self.looks += 1
        if self.looks == LOOKS_PER_PLACE:
            self.surveyed.append(pose.xy)
        self.turns_left = int(round(90.0 / self.body.turn_deg))  # the turns after this one, then the expansion
        self.lines.append(f"{reason}: look around")
        return Action.TURN_LEFT

    def _near_any(self, pose, places: list[np.ndarray], radius: float | None = None) -> bool:
        """Whether ``pose`` is within ``radius`` (the map's merge distance) of one of ``places``."""
        radius = self.spec.map.merge_distance if radius is None else radius
        return any(np.linalg.norm(pose.xy - p) <= radius for p in places)

    def _start_scan(self, pose, reason: str) -> Action:
        """Turn the first body turn of a scan all around for a view alike the goal image."""
        self.scan_views = int(round(360.0 / self.body.turn_deg)) - 1
        self.scanned.append(pose.xy)
        self.lines.append(f"{reason}: scan all around")
        return Action.TURN_LEFT

    def _scan_step(self, observation: Observation) -> Action:
        """STOP at a view alike the goal image; otherwise turn on, and after the last view
        expand and decide again (the place is scanned: a stop there is not waited for again)."""
        similarity = cosine_similarity(self._encode(observation.rgb), self.goal_feature)
        threshold = self.spec.approach.stop_similarity
        if similarity >= threshold:
            self.scan_views = 0
            self.lines.append(f"scanning: the view is {similarity:.2f} alike the goal image (>= {threshold}): stop")
            return Action.STOP
        self.scan_views -= 1
        if self.scan_views:
            return Action.TURN_LEFT
        self.lines.append(f"scanned all around, no view {threshold} alike the goal image")
        return self._expand_and_decide(observation)

    def _revisit(self, observation: Observation, travel: np.ndarray) -> Action:
        """Nothing left to explore from here, all around: go back to the nearest explored
        node (along the graph) whose place was not looked all around yet, and not gone back
        to before (G_LP may stop where the place counts as looked around from, short of the
        node itself)."""
        unsurveyed = [
            i
            for i, n in enumerate(self.map.nodes)
            if n.explored
            and math.isfinite(travel[i])
            and i != self.current
            and i not in self.revisited
            and not self._near_any(n.pose, self.surveyed)
        ]
        if not unsurveyed:
            free = 0.0 in free_directions(observation.depth, self.hfov_deg, self.sensor_height, WANDER_FREE)
            if free and not observation.collided:
                self.lines.append("no unexplored node left anywhere: step forward where the floor is free")
                return Action.FORWARD
            self.lines.append("no unexplored node left anywhere: turn")
            return Action.TURN_LEFT
        node = self.expansion["revisit"] = min(unsurveyed, key=lambda i: travel[i])
        self.revisited.add(node)
        self.looks, self.expected = 0, math.inf
        self.lines.append(
            f"no unexplored node left here: back to node {node} ({travel[node]:.2f} m) to look around there"
        )
        return self._navigate_to(observation, node)

    def _toward(self, observation: Observation, node: int) -> tuple[float, float]:
        """Distance and bearing of ``node`` from the current pose estimate."""
        target = relative_pose(observation.odometry, self.map.nodes[node].pose)
        return math.hypot(target.x, target.y), math.atan2(target.y, target.x)

    def _navigate_to(self, observation: Observation, node: int) -> Action:
        return self._navigate(observation, *self._toward(observation, node))

    def _navigate(self, observation: Observation, distance: float, bearing: float) -> Action:
        self.local.start(observation.odometry, distance, bearing)
        self.navigating = True
        action = self._local_step(observation)
        return Action.TURN_LEFT if action is None else action

    def _local_step(self, observation: Observation) -> Action | None:
        """G_LP's next action; when it stops: STOP if that was the goal and it got there
        (open loop), otherwise None (time to expand and decide again: in closed loop G_T is
        asked there), remembering sub-goals given up."""
        action = self.local.act(observation.odometry, observation.depth, observation.collided)
        if action != Action.STOP:
            return action
        self.navigating = False
        if self.heading_for_goal:
            closed_loop = self.spec.approach.closed_loop
            if self.local.reached:
                if closed_loop:
                    self.heading_for_goal = False
                    self.lines.append("reached the predicted goal position: look for the goal again")
                    return None
                self.lines.append("reached the predicted goal position: stop")
                return Action.STOP
            remaining = self.local.remaining(observation.odometry)
            if not closed_loop and remaining <= self.spec.approach.stop_radius:
                self.lines.append(
                    f"stuck {remaining:.2f} m from the predicted goal position, within the stop radius: stop"
                )
                return Action.STOP
            self.heading_for_goal = False
            self.goal_unreachable_from = self.current
            self.lines.append("could not reach the predicted goal position: explore on")
        elif self.subgoal is not None and not self.local.reached:
            self.lines.append(f"gave up on sub-goal {self.subgoal}")
        return None
