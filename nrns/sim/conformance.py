"""The backend conformance suite: what every `Simulator` must do, as executable checks.

Each check draws its poses from the backend's own navigation map (with a seed), so the same
suite runs on any scene of any backend: the embedded world in ``make test``, Habitat's on a
user's machine through ``nrns sim check``. Checks that need exact motion run with the noise
off; the wall check runs with sliding off; the seeded-noise check with both noises on.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from nrns.errors import ConfigError
from nrns.geometry import Pose2, wrap_angle
from nrns.sim.config import WorldConfig
from nrns.sim.protocol import Action, Simulator

POSITION_TOLERANCE = 0.01  # metres
HEADING_TOLERANCE = 1e-3  # radians
DEPTH_TOLERANCE = 0.02  # metres
GOAL_TOLERANCE = 0.5  # metres from the goal where the shortest-path follower stops
WALK_LIMIT = 400  # steps


class CheckFailed(AssertionError):
    """A check's expectation does not hold; the message says what was seen."""


@dataclass(frozen=True)
class CheckResult:
    name: str
    passed: bool
    detail: str

    def line(self) -> str:
        return f"{'PASS' if self.passed else 'FAIL'}  {self.name}: {self.detail}"


@dataclass
class Suite:
    """The simulator of the check at hand: exact (noise off), without sliding, or noisy (the
    world's noise models, on), made from the world config; one at a time, as habitat-sim
    allows one per process, so the checks run grouped by variant."""

    make: Callable[[WorldConfig], Simulator]
    world: WorldConfig
    scene: str
    seed: int
    variant: str | None = None
    current: Simulator | None = None

    def sim(self, variant: str = "exact") -> Simulator:
        if variant != self.variant:
            self.close()
            quiet = dataclasses.replace(self.world.noise, actuation=False, sensor=False)
            worlds = {
                "exact": dataclasses.replace(self.world, noise=quiet),
                "no sliding": dataclasses.replace(
                    self.world, noise=quiet, agent=dataclasses.replace(self.world.agent, allow_sliding=False)
                ),
                "noisy": dataclasses.replace(
                    self.world, noise=dataclasses.replace(self.world.noise, actuation=True, sensor=True)
                ),
            }
            self.current, self.variant = self.make(worlds[variant]), variant
            self.current.load(self.scene)
        return self.current

    def rng(self, check: str) -> np.random.Generator:
        return np.random.default_rng([self.seed, sum(map(ord, check))])

    def close(self) -> None:
        if self.current is not None:
            self.current.close()
        self.current, self.variant = None, None


def expect(condition: bool, detail: str) -> None:
    if not condition:
        raise CheckFailed(detail)


def free_pose(sim: Simulator, rng: np.random.Generator, clear: float) -> Pose2:
    """A navigable pose with ``clear`` metres of navigable floor straight ahead."""
    navmap = sim.navigation_map()
    for _ in range(200):
        point = sim.sample_navigable_point(rng)
        for heading in rng.permutation(np.linspace(-math.pi, math.pi, 24, endpoint=False)):
            ahead = point + clear * np.array([math.cos(heading), math.sin(heading)])
            if navmap.segment_is_free(point, ahead) and sim.is_navigable(ahead):
                return Pose2(float(point[0]), float(point[1]), float(heading))
    raise CheckFailed(f"no pose with {clear} m of free floor ahead found in 200 draws")


def moved(a: Pose2, b: Pose2) -> float:
    return float(np.linalg.norm(b.xy - a.xy))


def check_reset_pose(suite: Suite) -> str:
    sim = suite.sim()
    pose = free_pose(sim, suite.rng("reset"), 0.5)
    observation = sim.reset(suite.scene, pose, seed=suite.seed)
    truth, camera = sim.true_pose, suite.world.camera
    expect(moved(pose, truth) < POSITION_TOLERANCE, f"reset at {pose} put the agent at {truth}")
    expect(
        abs(wrap_angle(truth.heading - pose.heading)) < HEADING_TOLERANCE, f"heading {truth.heading} != {pose.heading}"
    )
    expect(observation.odometry.as_array().tolist() == [0.0, 0.0, 0.0], f"odometry {observation.odometry} at the start")
    expect(
        observation.rgb.shape == (camera.height, camera.width, 3) and observation.rgb.dtype == np.uint8,
        f"rgb {observation.rgb.shape} {observation.rgb.dtype}, expected ({camera.height}, {camera.width}, 3) uint8",
    )
    expect(
        observation.depth.shape == (camera.height, camera.width) and observation.depth.dtype == np.float32,
        f"depth {observation.depth.shape} {observation.depth.dtype}, expected {(camera.height, camera.width)} float32",
    )
    return f"at {truth}, images {observation.rgb.shape[1]}x{observation.rgb.shape[0]}"


def check_forward(suite: Suite) -> str:
    sim, step = suite.sim(), suite.world.agent.forward_step
    pose = free_pose(sim, suite.rng("forward"), 1.0)
    sim.reset(suite.scene, pose, seed=suite.seed)
    observation = sim.step(Action.FORWARD)
    distance = moved(pose, sim.true_pose)
    expect(not observation.collided, "a forward step in free space reported a collision")
    expect(abs(distance - step) < POSITION_TOLERANCE, f"moved {distance:.4f} m, expected {step}")
    expect(abs(wrap_angle(sim.true_pose.heading - pose.heading)) < HEADING_TOLERANCE, "the heading changed")
    expect(abs(observation.odometry.x - step) < POSITION_TOLERANCE, f"odometry {observation.odometry}")
    return f"moved {distance:.3f} m, no collision"


def check_wall(suite: Suite) -> str:
    sim = suite.sim("no sliding")
    sim.reset(suite.scene, free_pose(sim, suite.rng("wall"), 0.5), seed=suite.seed)
    for steps in range(1, WALK_LIMIT + 1):
        before = sim.true_pose
        observation = sim.step(Action.FORWARD)
        if observation.collided:
            shift = moved(before, sim.true_pose)
            expect(shift < POSITION_TOLERANCE, f"collided after {steps} steps but moved {shift:.4f} m (sliding off)")
            return f"collision after {steps} steps, moved {shift:.4f} m"
    raise CheckFailed(f"walked {WALK_LIMIT} steps straight ahead without a collision")


def check_turns(suite: Suite) -> str:
    sim, turn = suite.sim(), math.radians(suite.world.agent.turn_deg)
    pose = free_pose(sim, suite.rng("turns"), 0.5)
    sim.reset(suite.scene, pose, seed=suite.seed)
    for action, sign in ((Action.TURN_LEFT, 1.0), (Action.TURN_RIGHT, -1.0)):
        before = sim.true_pose
        observation = sim.step(action)
        turned = wrap_angle(sim.true_pose.heading - before.heading)
        expect(
            abs(turned - sign * turn) < HEADING_TOLERANCE,
            f"{action.name.lower()} turned {math.degrees(turned):.3f} deg",
        )
        expect(moved(before, sim.true_pose) < POSITION_TOLERANCE and not observation.collided, "a turn moved the agent")
    return f"{suite.world.agent.turn_deg} deg each way, in place"


def centre_depth(depth: np.ndarray) -> float:
    rows, cols = depth.shape
    return float(np.median(depth[rows // 2 - 1 : rows // 2 + 1, cols // 2 - 1 : cols // 2 + 1]))


def check_depth(suite: Suite) -> str:
    sim, step = suite.sim(), suite.world.agent.forward_step
    pose = free_pose(sim, suite.rng("depth"), 1.0)
    before = centre_depth(sim.reset(suite.scene, pose, seed=suite.seed).depth)
    after = centre_depth(sim.step(Action.FORWARD).depth)
    expect(0.0 < after < before, f"the surface ahead at {before:.3f} m, then {after:.3f} m after a step toward it")
    expect(
        abs(before - after - step) < DEPTH_TOLERANCE,
        f"a {step} m step toward a surface at {before:.3f} m shortened its depth by {before - after:.3f} m",
    )
    return f"{before:.3f} m -> {after:.3f} m after {step} m"


def check_geodesic(suite: Suite) -> str:
    sim, rng = suite.sim(), suite.rng("geodesic")
    ratios = []
    for _ in range(20):
        a, b = sim.sample_navigable_point(rng), sim.sample_navigable_point(rng)
        geodesic, euclidean = sim.geodesic_distance(a, b), float(np.linalg.norm(b - a))
        expect(math.isfinite(geodesic), f"no path between two points of the largest region: {a}, {b}")
        expect(
            geodesic >= euclidean - 2 * suite.world.cell_size, f"geodesic {geodesic:.3f} < Euclidean {euclidean:.3f}"
        )
        ratios.append(geodesic / max(euclidean, 1e-9))
    outside = a + 1000.0
    expect(sim.geodesic_distance(a, outside) == math.inf, f"a finite geodesic distance to {outside}, off the scene")
    return f"20 pairs, geodesic / Euclidean {min(ratios):.2f}-{max(ratios):.2f}; inf off the scene"


def check_shortest_path(suite: Suite) -> str:
    sim, rng = suite.sim(), suite.rng("path")
    for _ in range(200):
        start, goal = sim.sample_navigable_point(rng), sim.sample_navigable_point(rng)
        if 2.0 <= sim.geodesic_distance(start, goal) <= 8.0:
            break
    else:
        raise CheckFailed("no start and goal 2-8 m apart found in 200 draws")
    sim.reset(suite.scene, Pose2(float(start[0]), float(start[1]), float(rng.uniform(-math.pi, math.pi))), suite.seed)
    for steps in range(WALK_LIMIT):
        action = sim.shortest_path_next_action(goal)
        if action == Action.STOP:
            gap = float(np.linalg.norm(sim.true_pose.xy - goal))
            expect(gap <= GOAL_TOLERANCE, f"the follower stopped {gap:.3f} m from the goal")
            return f"reached the goal ({gap:.2f} m) in {steps} steps"
        sim.step(action)
    raise CheckFailed(f"the follower did not stop within {WALK_LIMIT} steps")


NOISY_ACTIONS = [Action.FORWARD] * 4 + [Action.TURN_LEFT] * 2 + [Action.FORWARD] * 3 + [Action.TURN_RIGHT] * 3


def trajectory(sim: Simulator, scene: str, pose: Pose2, seed: int) -> list[list[float]]:
    sim.reset(scene, pose, seed=seed)
    poses = []
    for action in NOISY_ACTIONS:
        observation = sim.step(action)
        poses.append(sim.true_pose.as_array().tolist() + observation.odometry.as_array().tolist())
    return poses


def check_seeded_noise(suite: Suite) -> str:
    sim = suite.sim("noisy")
    pose = free_pose(sim, suite.rng("noise"), 1.5)
    first = trajectory(sim, suite.scene, pose, seed=7)
    expect(trajectory(sim, suite.scene, pose, seed=7) == first, "the same seed gave another noisy trajectory")
    expect(trajectory(sim, suite.scene, pose, seed=8) != first, "another seed gave the same noisy trajectory")
    return f"{len(NOISY_ACTIONS)} noisy steps repeat with their seed"


def check_render(suite: Suite) -> str:
    sim = suite.sim()
    pose = free_pose(sim, suite.rng("render"), 0.5)
    observation = sim.reset(suite.scene, pose, seed=suite.seed)
    sim.step(Action.TURN_LEFT)
    standing = sim.true_pose
    rgb, depth = sim.render(pose)
    expect(np.array_equal(rgb, observation.rgb), "render(pose) RGB differs from the reset's at that pose")
    expect(np.array_equal(depth, observation.depth), "render(pose) depth differs from the reset's at that pose")
    expect(sim.true_pose == standing, "render moved the agent")
    return "identical RGB and depth; the agent stays where it was"


CHECKS: dict[str, Callable[[Suite], str]] = {  # grouped by the simulator variant they use
    "reset at a pose": check_reset_pose,
    "forward step": check_forward,
    "turns": check_turns,
    "metric depth": check_depth,
    "geodesic distance": check_geodesic,
    "shortest path": check_shortest_path,
    "render at a pose": check_render,
    "wall collision": check_wall,
    "seeded noise": check_seeded_noise,
}


def run_conformance(
    make: Callable[[WorldConfig], Simulator],
    world: WorldConfig,
    scene: str,
    seed: int = 0,
    checks: Sequence[str] | None = None,
) -> list[CheckResult]:
    """The checks named (all by default) on ``scene``; one that raises fails with its error
    as the detail (a simulator that cannot open the scene at all raises)."""
    unknown = sorted(set(checks or ()) - set(CHECKS))
    if unknown:
        raise ConfigError(f"checks: unknown {unknown}; expected some of {list(CHECKS)}")
    suite = Suite(make, world, scene, seed)
    results = []
    try:
        suite.sim()
        for name, check in CHECKS.items():
            if checks is not None and name not in checks:
                continue
            try:
                results.append(CheckResult(name, True, check(suite)))
            except Exception as error:  # a check that crashes is a failed check, named
                results.append(CheckResult(name, False, f"{type(error).__name__}: {error}"))
    finally:
        suite.close()
    return results
