"""The `Simulator` protocol: what every world backend offers to the rest of the code.

Agents see only `Observation`s. The ground-truth half of the protocol (true pose, geodesic
distance, navigability, the navigation map, sampling, shortest paths) exists for data
generation, oracles, metrics and recordings; code that predicts must not call it.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol, Sequence, Union, runtime_checkable

import numpy as np

from nrns.geometry import Pose2
from nrns.sim.navmap import NavMap


class Action(IntEnum):
    """Discrete actions, numbered as in Habitat."""

    STOP = 0
    FORWARD = 1
    TURN_LEFT = 2
    TURN_RIGHT = 3

    @classmethod
    def parse(cls, value: Union["Action", int, str]) -> "Action":
        """Accept an `Action`, its number, or its name (``forward``, ``turn_left``...)."""
        if isinstance(value, str):
            try:
                return cls[value.upper()]
            except KeyError:
                names = ", ".join(a.name.lower() for a in cls)
                raise ValueError(f"unknown action {value!r}; expected one of {names}") from None
        return cls(value)


@dataclass(frozen=True)
class Observation:
    """What the agent perceives after a reset or a step.

    ``odometry`` is the pose estimate relative to the episode's start pose (the start is
    ``(0, 0, 0)``); with sensor noise on it drifts from the truth. ``rgb`` and ``depth`` may
    be the simulator's own arrays (the embedded world gives the same ones for a pose seen
    again): read them, never change them in place.
    """

    rgb: np.ndarray
    depth: np.ndarray
    odometry: Pose2
    collided: bool


@runtime_checkable
class Simulator(Protocol):
    """A world an agent can be reset in and stepped through."""

    def scene_ids(self, split: str) -> Sequence[str]:
        """Scenes of a split (``train``, ``val`` or ``test``)."""

    def load(self, scene: str) -> object:
        """Make ``scene`` current (for ground-truth queries) without starting an episode."""

    def reset(self, scene: str, pose: Pose2 | None = None, seed: int = 0) -> Observation:
        """Load ``scene``, place the agent at ``pose`` (a random navigable one when None)
        and seed the noise models."""

    def step(self, action: Action | int | str) -> Observation:
        """Execute one action; ``stop`` leaves the agent where it is."""

    def render(self, pose: Pose2) -> tuple[np.ndarray, np.ndarray]:
        """RGB and depth seen from any pose of the current scene (goal images), without
        moving the agent."""

    @property
    def true_pose(self) -> Pose2:
        """The agent's true pose in the world frame (ground truth)."""

    def geodesic_distance(self, a: np.ndarray, b: np.ndarray) -> float:
        """Shortest navigable path length between two points; ``inf`` when unreachable."""

    def is_navigable(self, point: np.ndarray) -> bool:
        """Whether the agent can stand at ``point``."""

    def navigation_map(self) -> NavMap:
        """The current scene's navigation map (top-down free space, for recordings)."""

    def sample_navigable_point(self, rng: np.random.Generator) -> np.ndarray:
        """A point drawn uniformly from the largest connected navigable region."""

    def shortest_path_next_action(self, goal: np.ndarray) -> Action:
        """The shortest-path follower's next action from the current true pose (closed
        loop, so it also steers a noisy agent); ``stop`` once near ``goal``."""

    def close(self) -> None:
        """Release the renderer and any other resources."""
