"""`nrns sim ...` commands."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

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


def check(
    world: WorldConfig = WorldConfig(),
    scene: Optional[str] = None,
    seed: NonNegativeInt = 0,
    checks: Optional[list[str]] = None,
) -> int:
    """Run the backend conformance suite (nrns/sim/conformance.py) on one scene and print a
    PASS or FAIL line per check; the exit status is 1 when any check fails.

    Args:
        world: the world: conf/sim/apartment.yaml, or conf/sim/habitat_gibson.yaml and
            conf/sim/habitat_mp3d.yaml for the Habitat backend.
        scene: the scene id (``Cantwell``, ``apartment_00900``); None takes the first test scene.
        seed: seed of the poses the checks draw.
        checks: the checks to run, by name (``[wall collision, turns]``); None runs all.
    """
    from nrns.sim import make_simulator
    from nrns.sim.conformance import run_conformance

    backend = "habitat-sim" if world.habitat is not None else "embedded world"
    if scene is None:
        probe = make_simulator(world)
        scene = probe.scene_ids("test")[0]
        probe.close()
    print(f"conformance of the {backend} backend on scene {scene}:", flush=True)
    results = run_conformance(make_simulator, world, scene, seed, checks)
    for result in results:
        print(result.line(), flush=True)
    failed = [r.name for r in results if not r.passed]
    print(
        f"{len(results) - len(failed)} of {len(results)} checks passed"
        + (f"; failed: {', '.join(failed)}" if failed else "")
    )
    return 1 if failed else 0
