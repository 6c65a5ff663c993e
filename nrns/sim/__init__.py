"""Worlds: the `Simulator` protocol and its backends."""

from __future__ import annotations


def make_simulator(world):
    """The simulator a world config describes (the embedded world for `WorldConfig`)."""
    from nrns.sim.embedded.world import EmbeddedSimulator

    return EmbeddedSimulator(world)
