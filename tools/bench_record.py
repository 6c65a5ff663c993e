"""Cost of recording episodes (`nrns eval run --record all`) at the default 120x160, in one
run: every episode runs twice in the same process, without and with a recording,
alternating, so machine noise hits both alike. Prints seconds, the overhead, and the size
of the recordings, for the learned agent (fresh weights) and for the all-oracle agent.

    python tools/bench_record.py [--scenes 3] [--per-setting 2] [--max-steps 150]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("LP_NUM_THREADS", "1")
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from bench_eval import bench_episodes, learned_agent  # noqa: E402

import nrns.sim.embedded  # noqa: E402,F401  (headless pyglet before miniworld loads)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=3)
    parser.add_argument("--per-setting", type=int, default=2)
    parser.add_argument("--max-steps", type=int, default=150)
    args = parser.parse_args()

    import torch

    from nrns.agent.modules import OracleDistance, OracleExplorableArea, OracleTarget
    from nrns.agent.nrns_agent import NRNSAgentSpec
    from nrns.eval.runner import run_episode
    from nrns.sim import make_simulator

    torch.set_num_threads(1)
    world, episodes = bench_episodes(args.scenes, args.per_setting)
    sim = make_simulator(world)
    with tempfile.TemporaryDirectory() as folder:
        agents = {
            "learned (fresh weights)": learned_agent(Path(folder)),
            "all oracle": NRNSAgentSpec(OracleExplorableArea(), OracleTarget(), OracleDistance()),
        }
        print(
            f"{len(episodes)} episodes in {args.scenes} apartment test scenes, 120x160, at most {args.max_steps} "
            "steps each, 1 process"
        )
        print(
            "\n| agent | steps | s without | s with recording | overhead | ms per step | MB per episode "
            "|\n|---|---|---|---|---|---|---|"
        )
        for name, spec in agents.items():
            seconds = {"none": 0.0, "all": 0.0}
            steps = 0
            recordings = Path(folder) / name.split()[0]
            run_episode(sim, spec, world, episodes[0], 0, 5)  # warm-up: encoder, scene, fields
            for episode in episodes:
                for mode in ("none", "all"):
                    began = time.perf_counter()
                    record = run_episode(sim, spec, world, episode, 0, args.max_steps, mode, recordings)
                    seconds[mode] += time.perf_counter() - began
                steps += int(record["metrics"]["steps"])
            size = sum(p.stat().st_size for p in recordings.glob("*.rrd")) / len(episodes) / 1e6
            overhead = seconds["all"] / seconds["none"] - 1
            print(
                f"| {name} | {steps} | {seconds['none']:.2f} | {seconds['all']:.2f} | {100 * overhead:+.1f}% | "
                f"{1000 * (seconds['all'] - seconds['none']) / steps:.2f} | {size:.2f} |"
            )
    sim.close()
    print("\ngoal: overhead at most +25%")


if __name__ == "__main__":
    main()
