"""Evaluation throughput of the full NRNS agent, in one run: agent steps per second
(render + G_EA + encoder + G_T + G_D + G_LP) with 1 and with 2 worker processes, and the
share of time in each module.

The agent is the learned one (depth G_EA, G_T and G_D networks; their weights are freshly
initialised, which costs what trained ones cost) on episodes made for the bench in test
scenes at 120x160. Each worker keeps to one thread (torch, BLAS, llvmpipe), as the evaluator
does with one worker per core.

    python tools/bench_eval.py [--scenes 4] [--per-setting 2] [--max-steps 150]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections import defaultdict
from pathlib import Path

os.environ.setdefault("LP_NUM_THREADS", "1")
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import nrns.sim.embedded  # noqa: E402,F401  (headless pyglet before miniworld loads)

MODULES = ("render", "G_EA", "encoder", "G_T", "G_D", "G_LP", "agent other")


def timed(function, name: str, totals: dict):
    def wrapper(*args, **kwargs):
        began = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            totals[name] += time.perf_counter() - began

    return wrapper


def run_episodes(task: tuple) -> dict:
    """Run episodes in this process; returns summed seconds per module and the step count."""
    import torch

    from nrns.agent.nrns_agent import NRNSAgent
    from nrns.sim import make_simulator
    from nrns.sim.protocol import Action

    world, spec, episodes, max_steps = task
    torch.set_num_threads(1)
    sim = make_simulator(world)
    totals: dict[str, float] = defaultdict(float)
    steps = 0
    began_episodes = time.time()
    for episode in episodes:
        obs = sim.reset(episode.scene_id, episode.start, seed=0)
        goal_rgb, _ = sim.render(episode.goal)
        agent = NRNSAgent(spec, world.camera, world.agent)
        agent.reset(goal_rgb)
        agent.explorable = timed(agent.explorable, "G_EA", totals)
        agent.target = timed(agent.target, "G_T", totals)
        agent.distance = timed(agent.distance, "G_D", totals)
        agent._encode = timed(agent._encode, "encoder", totals)
        agent.local.act = timed(agent.local.act, "G_LP", totals)
        for _ in range(max_steps):
            began = time.perf_counter()
            action = agent.act(obs)
            totals["agent"] += time.perf_counter() - began
            steps += 1
            if action == Action.STOP:
                break
            began = time.perf_counter()
            obs = sim.step(action)
            totals["render"] += time.perf_counter() - began
    ended_episodes = time.time()
    sim.close()
    inner = sum(totals[m] for m in MODULES if m not in ("render", "agent other"))
    totals["agent other"] = totals.pop("agent") - inner
    return {"totals": dict(totals), "steps": steps, "span": (began_episodes, ended_episodes)}


def measure(tasks: list[tuple], workers: int) -> tuple[float, dict]:
    """Wall seconds of the episode loops (worker start-up and scene loading left out) and
    summed results for the tasks, on ``workers`` processes."""
    import multiprocessing

    if workers == 1:
        results = [run_episodes(task) for task in tasks]
        wall = sum(r["span"][1] - r["span"][0] for r in results)
    else:
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            results = pool.map(run_episodes, tasks)
        wall = max(r["span"][1] for r in results) - min(r["span"][0] for r in results)
    totals: dict[str, float] = defaultdict(float)
    for result in results:
        for name, seconds in result["totals"].items():
            totals[name] += seconds
    return wall, {"totals": totals, "steps": sum(r["steps"] for r in results)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=4)
    parser.add_argument("--per-setting", type=int, default=2)
    parser.add_argument("--max-steps", type=int, default=150)
    args = parser.parse_args()

    import torch

    from nrns.agent.nrns_agent import AgentSpec
    from nrns.eval.episodes import EpisodeGenerationConfig, generate_episodes
    from nrns.models.distance import DistanceNetwork
    from nrns.models.target import TargetNetwork
    from nrns.sim import make_simulator
    from nrns.sim.config import BuildingConfig, WorldConfig

    world = WorldConfig(building=BuildingConfig(family="apartment"))
    sim = make_simulator(world)
    episodes = generate_episodes(sim, EpisodeGenerationConfig(split="test", scenes=args.scenes, per_setting=args.per_setting))
    sim.close()
    with tempfile.TemporaryDirectory() as folder:
        torch.manual_seed(0)
        distance, target = Path(folder) / "distance.pt", Path(folder) / "target.pt"
        torch.save(DistanceNetwork().state_dict(), distance)
        torch.save(TargetNetwork().state_dict(), target)
        spec = AgentSpec(distance_checkpoint=distance, target_checkpoint=target)
        # Two halves, so that both worker counts run exactly the same episodes.
        tasks = [(world, spec, episodes[i::2], args.max_steps) for i in range(2)]
        wall_1, one = measure(tasks, 1)
        wall_2, two = measure(tasks, 2)

    print(f"{len(episodes)} episodes in {args.scenes} apartment test scenes, 120x160, learned agent, at most {args.max_steps} steps each")
    print(f"agent steps/s: 1 worker {one['steps'] / wall_1:.1f}, 2 workers {two['steps'] / wall_2:.1f} ({(two['steps'] / wall_2) / (one['steps'] / wall_1):.2f}x), {one['steps']} steps")
    totals, steps = one["totals"], one["steps"]
    whole = sum(totals[m] for m in MODULES)
    print("\n| module | ms per step | share |\n|---|---|---|")
    for name in MODULES:
        print(f"| {name} | {1000 * totals[name] / steps:.3f} | {100 * totals[name] / whole:.1f}% |")
    decision = sum(totals[m] for m in MODULES if m != "render") / steps
    render = totals["render"] / steps
    print(f"\nagent decision time per step {1000 * decision:.3f} ms, render (simulator step) time per step {1000 * render:.3f} ms: ratio {decision / render:.2f} (goal <= 1)")


if __name__ == "__main__":
    main()
