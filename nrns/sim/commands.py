"""`nrns sim ...` commands."""

from __future__ import annotations

from pathlib import Path

from jsonargparse.typing import NonNegativeInt, PositiveInt

from nrns.sim.config import WorldConfig


def preview(
    world: WorldConfig = WorldConfig(),
    seed: NonNegativeInt = 0,
    out: Path = Path("runs/preview"),
    views: PositiveInt = 6,
) -> None:
    """Write a top-down map (topdown.png) and a strip of RGB and depth views (views.png)
    of one procedural building.

    Args:
        world: the embedded world (building family, camera, agent, noise).
        seed: building seed; the scene is ``<family>_<seed>``.
        out: output folder.
        views: number of viewpoints, one per room, largest rooms first.
    """
    from nrns.sim.embedded.building import scene_id
    from nrns.sim.embedded.preview import write_preview
    from nrns.sim.embedded.world import EmbeddedSimulator

    sim = EmbeddedSimulator(world)
    scene = scene_id(world.building.family, seed)
    for path in write_preview(sim, scene, Path(out), views):
        print(f"wrote {path}")
    sim.close()
