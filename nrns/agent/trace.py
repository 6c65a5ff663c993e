"""What an agent says about each step it takes, for whoever watches (recordings): the action
with a `StepTrace`, as habitat-baselines' policies return ``policy_info`` beside their
actions. A watcher reads only these types and the `Simulator` protocol's, never the agent.

Positions are the agent's own estimates, in the frame of its odometry (the episode's start
pose is the origin).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nrns.geometry import Pose2
from nrns.sim.protocol import Action


@dataclass(frozen=True)
class ExpansionTrace:
    """One expansion of the map and what was decided there.

    ``positions``, ``explored`` and ``edges`` are the whole map after the expansion;
    ``pose`` is where the agent stood; ``directions`` are the bearings G_EA tested (radians)
    and ``free`` which of them it found free, each with an unexplored node
    ``frontier_distance`` metres away; ``switch`` is G_T's probability that the goal is in
    sight; ``predicted`` is G_D's distance per node (None when G_T sent the agent to the
    goal); ``subgoal`` the node chosen next, or ``revisit`` the explored node gone back to,
    to look around from."""

    positions: np.ndarray  # (N, 2)
    explored: np.ndarray  # (N,) bool
    edges: list[tuple[int, int]]
    pose: Pose2
    directions: np.ndarray  # (9,) radians
    free: np.ndarray  # (9,) bool
    frontier_distance: float
    switch: float
    predicted: np.ndarray | None = None
    subgoal: int | None = None
    revisit: int | None = None


@dataclass(frozen=True)
class PlanTrace:
    """A plan of G_LP, made or walked again at this step, in its local frame ``frame`` (a
    pose estimate): the ``goal`` it leads to and the ``path`` there (local metres), and,
    when the plan is new (else None), its grid, with the lower-left corner at ``origin``
    and ``cell_size`` metres per cell: ``occupied`` (obstacle cells) and ``navigable``
    (cells the agent's centre may take; the rest is the obstacles' inflated margin)."""

    frame: Pose2
    path: np.ndarray  # (P, 2)
    goal: np.ndarray  # (2,)
    origin: np.ndarray  # (2,)
    cell_size: float
    occupied: np.ndarray | None = None  # (rows, cols) bool
    navigable: np.ndarray | None = None  # (rows, cols) bool


@dataclass(frozen=True)
class StepTrace:
    """An agent's action and why: the decision log lines of this step, the expansion and
    the plan it made here (None when it made none)."""

    action: Action
    log: list[str] = field(default_factory=list)
    expansion: ExpansionTrace | None = None
    plan: PlanTrace | None = None
