"""Embedded-world throughput, in one run: frames per second of our render, of a full
`step` (render + dynamics + noise + odometry), and of miniworld's own ``render_obs`` (RGB,
multisampled) and ``render_obs`` + ``render_depth`` on the same scene and the same poses,
at 120x160 and 480x640. Pinned to one CPU core, llvmpipe with one thread.

    python tools/bench_sim.py [--steps 1500] [--scene apartment_00000]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("LP_NUM_THREADS", "1")
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import nrns.sim.embedded  # noqa: E402,F401  (headless pyglet before miniworld loads)
from nrns.sim.config import BuildingConfig, CameraConfig, NoiseConfig, WorldConfig  # noqa: E402
from nrns.sim.protocol import Action  # noqa: E402


def rate(count: int, seconds: float) -> float:
    return count / seconds if seconds > 0 else float("inf")


def bench(scene: str, height: int, width: int, steps: int) -> dict[str, float]:
    from miniworld.opengl import FrameBuffer

    from nrns.sim.embedded.building import parse_scene_id
    from nrns.sim.embedded.render import shared_world, to_miniworld
    from nrns.sim.embedded.world import EmbeddedSimulator

    family, _ = parse_scene_id(scene)
    config = WorldConfig(
        building=BuildingConfig(family=family),
        camera=CameraConfig(height=height, width=width),
        noise=NoiseConfig(actuation=True, sensor=True),
    )
    sim = EmbeddedSimulator(config)
    sim.reset(scene, seed=0)
    rng = np.random.default_rng(0)
    actions = [Action.FORWARD if rng.uniform() < 0.6 else Action(int(rng.integers(2, 4))) for _ in range(steps)]
    sim.step(Action.FORWARD)  # warm-up: first frame pays for texture upload

    poses = []
    start = time.perf_counter()
    for action in actions:
        sim.step(action)
        poses.append(sim.true_pose)
    step_fps = rate(steps, time.perf_counter() - start)

    start = time.perf_counter()
    for pose in poses:
        sim.render(pose)
    render_fps = rate(steps, time.perf_counter() - start)

    world = shared_world(sim.building, width, height)
    bare_fb = FrameBuffer(width, height, 8)
    world.render_obs(bare_fb)

    def place(pose):
        world.agent.pos = to_miniworld(pose.x, pose.y)
        world.agent.dir = pose.heading

    start = time.perf_counter()
    for pose in poses:
        place(pose)
        world.render_obs(bare_fb)
    bare_rgb_fps = rate(steps, time.perf_counter() - start)

    start = time.perf_counter()
    for pose in poses:
        place(pose)
        world.render_obs(bare_fb)
        world.render_depth(bare_fb)
    bare_rgbd_fps = rate(steps, time.perf_counter() - start)
    sim.close()
    return {"render": render_fps, "step": step_fps, "bare_rgb": bare_rgb_fps, "bare_rgbd": bare_rgbd_fps}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--scene", default="apartment_00000")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    print(f"scene {args.scene}, {args.steps} steps per figure, one core, LP_NUM_THREADS={os.environ['LP_NUM_THREADS']}")
    header = (
        f"{'resolution':>10} {'render/s':>9} {'step/s':>8} {'bare rgb/s':>11} {'bare rgbd/s':>12}"
        f" {'step/bare rgb':>14} {'step/bare rgbd':>15}"
    )
    print(header)
    for height, width in ((120, 160), (480, 640)):
        steps = args.steps if height <= 120 else max(100, args.steps // 5)
        r = bench(args.scene, height, width, steps)
        print(
            f"{f'{height}x{width}':>10} {r['render']:9.0f} {r['step']:8.0f} {r['bare_rgb']:11.0f} "
            f"{r['bare_rgbd']:12.0f}"
            f" {r['step'] / r['bare_rgb']:14.2f} {r['step'] / r['bare_rgbd']:15.2f}"
        )


if __name__ == "__main__":
    main()
