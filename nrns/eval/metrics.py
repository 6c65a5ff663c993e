"""Episode metrics, one class each, with declared dependencies (as in habitat-lab: SPL needs
a success and the distance travelled).

Two success rules, reported side by side and labelled:
- ``success`` (NRNS): the final position is within 1 m (Euclidean) of the goal, within
  the episode's step limit (the paper's: 500); calling stop is not needed.
- ``habitat_success``: stop was called, within the step limit, with the geodesic distance
  to the goal within 1 m.
SPL = success x shortest / max(shortest, taken), for each rule.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np

SUCCESS_DISTANCE = 1.0


@dataclass
class EpisodeTrace:
    """What happened in one episode, from ground truth (metrics may read it; agents not).

    ``positions`` are the true planar positions after reset and after every step;
    ``max_steps`` is the episode's step limit.
    """

    positions: np.ndarray  # (steps + 1, 2)
    goal: np.ndarray  # (2,)
    shortest_path: float  # geodesic start -> goal, metres
    called_stop: bool
    collisions: int
    geodesic_to_goal: Callable[[np.ndarray], float]
    max_steps: int

    @property
    def steps(self) -> int:
        return len(self.positions) - 1


class Metric:
    """A named value of an episode, computed after the metrics it depends on."""

    name: ClassVar[str]
    dependencies: ClassVar[tuple[str, ...]] = ()

    def compute(self, trace: EpisodeTrace, done: dict[str, float]) -> float:
        raise NotImplementedError(f"{type(self).__name__} must define compute")


class Steps(Metric):
    name = "steps"

    def compute(self, trace, done):
        return float(trace.steps)


class Collisions(Metric):
    name = "collisions"

    def compute(self, trace, done):
        return float(trace.collisions)


class PathLength(Metric):
    name = "path_length"

    def compute(self, trace, done):
        return float(np.linalg.norm(np.diff(trace.positions, axis=0), axis=1).sum())


class DistanceToGoal(Metric):
    """Geodesic distance from the final position to the goal."""

    name = "distance_to_goal"

    def compute(self, trace, done):
        return float(trace.geodesic_to_goal(trace.positions[-1]))


class EuclideanDistanceToGoal(Metric):
    name = "euclidean_distance_to_goal"

    def compute(self, trace, done):
        return float(np.linalg.norm(trace.positions[-1] - trace.goal))


class Success(Metric):
    """NRNS: within 1 m (Euclidean) at the end, within the step limit; no stop needed."""

    name = "success"
    dependencies = ("euclidean_distance_to_goal", "steps")

    def compute(self, trace, done):
        return float(done["euclidean_distance_to_goal"] <= SUCCESS_DISTANCE and done["steps"] <= trace.max_steps)


class HabitatSuccess(Metric):
    """Habitat: stop called within the step limit at a geodesic distance of at most 1 m."""

    name = "habitat_success"
    dependencies = ("distance_to_goal", "steps")

    def compute(self, trace, done):
        return float(
            trace.called_stop and done["distance_to_goal"] <= SUCCESS_DISTANCE and done["steps"] <= trace.max_steps
        )


class SPL(Metric):
    name = "spl"
    success = "success"
    dependencies = ("success", "path_length")

    def compute(self, trace, done):
        shortest = trace.shortest_path
        return done[self.success] * shortest / max(shortest, done["path_length"], 1e-9)


class HabitatSPL(SPL):
    name = "habitat_spl"
    success = "habitat_success"
    dependencies = ("habitat_success", "path_length")


ALL_METRICS: tuple[type[Metric], ...] = (
    Steps,
    Collisions,
    PathLength,
    DistanceToGoal,
    EuclideanDistanceToGoal,
    Success,
    HabitatSuccess,
    SPL,
    HabitatSPL,
)


def evaluate(trace: EpisodeTrace, metrics: tuple[type[Metric], ...] = ALL_METRICS) -> dict[str, float]:
    """Every metric of ``metrics`` (and what they depend on), in dependency order."""
    registry = {m.name: m for m in ALL_METRICS}
    for metric in metrics:
        registry.setdefault(metric.name, metric)
    done: dict[str, float] = {}

    def run(name: str, chain: tuple[str, ...] = ()) -> None:
        if name in done:
            return
        if name in chain:
            raise ValueError(f"metric dependency cycle: {' -> '.join(chain + (name,))}")
        if name not in registry:
            raise KeyError(f"unknown metric {name!r} (needed by {chain[-1] if chain else 'the caller'})")
        metric = registry[name]
        for dependency in metric.dependencies:
            run(dependency, chain + (name,))
        done[name] = metric().compute(trace, done)

    for metric in metrics:
        run(metric.name)
    return {m.name: done[m.name] for m in metrics}
