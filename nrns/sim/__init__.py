"""Worlds: the `Simulator` protocol and its backends."""

from __future__ import annotations


def make_simulator(world):
    """The simulator a world config describes: Habitat's when it has a ``habitat`` section,
    else the embedded world."""
    if world.habitat is not None:
        from nrns.sim.habitat.simulator import HabitatSimulator

        return HabitatSimulator(world)
    from nrns.sim.embedded.world import EmbeddedSimulator

    return EmbeddedSimulator(world)
