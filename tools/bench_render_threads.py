"""The embedded world's render under llvmpipe's thread settings, alone and beside a busy
process, in one run.

Mesa's llvmpipe rasterises on ``LP_NUM_THREADS`` worker threads (one per core when unset)
and the rendering thread waits for them; ``0`` rasterises in the rendering thread itself.
At the study's 120x160 a frame is a handful of tiles, so the hand-over can cost more than it
shares, and the evaluator already runs one process per core. Each figure is from a fresh
process with the setting made before the renderer loads: CPU milliseconds a frame (all the
process's threads: what a pool of one worker per core pays) and wall milliseconds a frame,
over the same random poses of one scene; "busy" runs a spinning Python process beside it
(as another evaluation worker would be). The pixels of every setting are compared with the
default's.

    python tools/bench_render_threads.py [--frames 400] [--scene apartment_00900]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

SETTINGS = (None, "1", "2", "0")  # None: llvmpipe's default
SIZES = ((120, 160), (480, 640))
REPOSITORY = Path(__file__).resolve().parent.parent

CHILD = r"""
import hashlib, json, resource, sys, time
import numpy as np
import nrns.sim.embedded
from nrns.geometry import Pose2
from nrns.sim.config import BuildingConfig, CameraConfig, WorldConfig
from nrns.sim.embedded.building import parse_scene_id
from nrns.sim.embedded.world import EmbeddedSimulator

scene, frames, height, width = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
family, _ = parse_scene_id(scene)
config = WorldConfig(building=BuildingConfig(family=family), camera=CameraConfig(height=height, width=width))
sim = EmbeddedSimulator(config)
sim.reset(scene, seed=0)
rng = np.random.default_rng(0)
poses = [Pose2(*sim.navmap.sample_point(rng), rng.uniform(-np.pi, np.pi)) for _ in range(frames)]
sim.render(poses[0])  # the first frame uploads the textures
digest = hashlib.sha256()
usage, began = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
for pose in poses:
    rgb, depth = sim.render(pose)
    digest.update(rgb.tobytes()); digest.update(depth.tobytes())
wall, after = time.perf_counter() - began, resource.getrusage(resource.RUSAGE_SELF)
cpu = after.ru_utime + after.ru_stime - usage.ru_utime - usage.ru_stime
print(json.dumps({"cpu_ms": 1000 * cpu / frames, "wall_ms": 1000 * wall / frames, "pixels": digest.hexdigest()}))
"""

SPIN = "while True: pass"


def measure(setting: str | None, scene: str, frames: int, height: int, width: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "LP_NUM_THREADS"}
    env["LP_NUM_THREADS"] = "" if setting is None else setting  # empty: llvmpipe's default (nrns sets 0 where unset)
    env["PYTHONPATH"] = os.pathsep.join([str(REPOSITORY), env.get("PYTHONPATH", "")])
    command = [sys.executable, "-c", CHILD, scene, str(frames), str(height), str(width)]
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=400)
    parser.add_argument("--scene", default="apartment_00900")
    args = parser.parse_args()
    print(f"scene {args.scene}, {args.frames} frames per figure, {os.cpu_count()} cores")
    print(
        f"{'size':>8} {'beside':>6} {'LP_NUM_THREADS':>15} {'cpu ms':>7} {'wall ms':>8} {'cpu vs default':>15} pixels"
    )
    for height, width in SIZES:
        for beside in ("alone", "busy"):
            spinner = subprocess.Popen([sys.executable, "-c", SPIN]) if beside == "busy" else None
            try:
                figures = {s: measure(s, args.scene, args.frames, height, width) for s in SETTINGS}
            finally:
                if spinner is not None:
                    spinner.kill()
            default = figures[None]
            for setting, figure in figures.items():
                same = "same" if figure["pixels"] == default["pixels"] else "DIFFER"
                print(
                    f"{height}x{width:<4} {beside:>6} {setting or 'default':>15} {figure['cpu_ms']:7.3f} "
                    f"{figure['wall_ms']:8.3f} {default['cpu_ms'] / figure['cpu_ms']:14.2f}x {same}"
                )


if __name__ == "__main__":
    main()
