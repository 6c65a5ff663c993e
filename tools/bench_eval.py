"""Evaluation throughput of the full NRNS agent, in one run: agent steps per second
(render + G_EA + encoder + G_T + G_D + G_LP) with 1 and with 2 worker processes, and the
share of time in each module.

The agent is the learned one (depth G_EA, G_T and G_D networks; their weights are freshly
initialised, which costs what trained ones cost) on episodes made for the bench in test
scenes at 120x160. Each worker keeps to one thread (torch, BLAS, llvmpipe), as the evaluator
does with one worker per core.

    python tools/bench_eval.py [--scenes 4] [--per-setting 4] [--max-steps 150] [--encoder-size 48 64]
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
            totals[f"{name} calls"] += 1

    return wrapper


_worker: dict = {}


def start_worker(world, spec, max_steps: int) -> None:
    """One simulator per worker process and torch on one thread, as in the evaluator."""
    import torch

    from nrns.sim import make_simulator

    torch.set_num_threads(1)
    _worker.update(sim=make_simulator(world), world=world, spec=spec, max_steps=max_steps)


def run_episode(episode) -> dict:
    """One episode in this worker; returns summed seconds per module, the step count and
    the wall-clock span of the episode."""
    from nrns.agent.nrns_agent import NRNSAgent
    from nrns.sim.protocol import Action

    sim, world, spec = _worker["sim"], _worker["world"], _worker["spec"]
    totals: dict[str, float] = defaultdict(float)
    steps = 0
    began_episode = time.time()
    obs = sim.reset(episode.scene_id, episode.start, seed=0)
    goal_rgb, _ = sim.render(episode.goal)
    agent = NRNSAgent(spec, world.camera, world.agent)
    agent.reset(goal_rgb)
    agent.explorable = timed(agent.explorable, "G_EA", totals)
    agent.target = timed(agent.target, "G_T", totals)
    agent.distance = timed(agent.distance, "G_D", totals)
    agent._encode = timed(agent._encode, "encoder", totals)
    agent.local.act = timed(agent.local.act, "G_LP", totals)
    for _ in range(_worker["max_steps"]):
        began = time.perf_counter()
        action = agent.act(obs).action
        totals["agent"] += time.perf_counter() - began
        steps += 1
        if action == Action.STOP:
            break
        began = time.perf_counter()
        obs = sim.step(action)
        totals["render"] += time.perf_counter() - began
    inner = sum(totals[m] for m in MODULES if m not in ("render", "agent other"))
    totals["agent other"] = totals.pop("agent") - inner
    return {"totals": dict(totals), "steps": steps, "span": (began_episode, time.time())}


def measure(episodes: list, setup: tuple, workers: int) -> tuple[float, dict]:
    """Wall seconds from the first episode's start to the last one's end (worker start-up
    left out) and summed results, with episodes handed out one at a time to ``workers``
    processes, as the evaluator does."""
    import multiprocessing

    if workers == 1:
        start_worker(*setup)
        results = [run_episode(episode) for episode in episodes]
        _worker["sim"].close()
    else:
        with multiprocessing.get_context("spawn").Pool(workers, start_worker, setup) as pool:
            results = list(pool.imap_unordered(run_episode, episodes))
    wall = max(r["span"][1] for r in results) - min(r["span"][0] for r in results)
    totals: dict[str, float] = defaultdict(float)
    for result in results:
        for name, seconds in result["totals"].items():
            totals[name] += seconds
    return wall, {"totals": totals, "steps": sum(r["steps"] for r in results)}


def bench_episodes(scenes: int, per_setting: int) -> tuple:
    """The apartment world at 120x160 and episodes made for benches in its test scenes."""
    from nrns.eval.episodes import EpisodeGenerationConfig, generate_episodes
    from nrns.sim import make_simulator
    from nrns.sim.config import BuildingConfig, WorldConfig

    world = WorldConfig(building=BuildingConfig(family="apartment"))
    sim = make_simulator(world)
    episodes = generate_episodes(sim, EpisodeGenerationConfig(split="test", scenes=scenes, per_setting=per_setting))
    sim.close()
    return world, episodes


def learned_agent(folder: Path, encoder_size: tuple[int, int] = (96, 128)):
    """The learned NRNS agent, with freshly initialised G_D and G_T saved in ``folder``, and
    an encoder taking ``encoder_size`` (rows, columns) inputs."""
    import torch

    from nrns.agent.modules import LearnedDistance, LearnedTarget
    from nrns.agent.nrns_agent import NRNSAgentSpec
    from nrns.models.distance import DistanceNetwork
    from nrns.models.encoder_config import AgentEncoderConfig
    from nrns.models.target import TargetNetwork

    torch.manual_seed(0)
    distance, target = folder / "distance.pt", folder / "target.pt"
    torch.save(DistanceNetwork().state_dict(), distance)
    torch.save(TargetNetwork().state_dict(), target)
    encoder = AgentEncoderConfig(input_height=encoder_size[0], input_width=encoder_size[1])
    return NRNSAgentSpec(target=LearnedTarget(target), distance=LearnedDistance(distance), encoder=encoder)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=4)
    parser.add_argument("--per-setting", type=int, default=4)
    parser.add_argument("--max-steps", type=int, default=150)
    parser.add_argument(
        "--encoder-size",
        type=int,
        nargs=2,
        default=(96, 128),
        metavar=("ROWS", "COLS"),
        help="encoder input (96 128 by default; 48 64 as conf/train/encoder.yaml pretrains)",
    )
    args = parser.parse_args()

    world, episodes = bench_episodes(args.scenes, args.per_setting)
    with tempfile.TemporaryDirectory() as folder:
        spec = learned_agent(Path(folder), tuple(args.encoder_size))
        # Longest first, so that the two workers finish close together.
        episodes = sorted(episodes, key=lambda e: -e.geodesic_distance)
        setup = (world, spec, args.max_steps)
        wall_1, one = measure(episodes, setup, 1)
        wall_2, two = measure(episodes, setup, 2)

    print(
        f"{len(episodes)} episodes in {args.scenes} apartment test scenes, 120x160, learned agent (encoder input "
        f"{args.encoder_size[0]}x{args.encoder_size[1]}), at most {args.max_steps} steps each"
    )
    print(
        f"agent steps/s: 1 worker {one['steps'] / wall_1:.1f}, 2 workers {two['steps'] / wall_2:.1f} "
        f"({(two['steps'] / wall_2) / (one['steps'] / wall_1):.2f}x), {one['steps']} steps"
    )
    totals, steps = one["totals"], one["steps"]
    whole = sum(totals[m] for m in MODULES)
    print("\n| module | ms per step | share |\n|---|---|---|")
    for name in MODULES:
        print(f"| {name} | {1000 * totals[name] / steps:.3f} | {100 * totals[name] / whole:.1f}% |")
    decision = sum(totals[m] for m in MODULES if m != "render") / steps
    render = totals["render"] / steps
    print(
        f"\nagent decision time per step {1000 * decision:.3f} ms, render (simulator step) time per step "
        f"{1000 * render:.3f} ms: ratio {decision / render:.2f} (goal <= 1)"
    )
    encodes = totals["encoder calls"]
    without_encoder = decision - totals["encoder"] / steps
    print(
        f"without the encoder (ResNet18, {encodes / steps:.2f} frames per step, "
        f"{1000 * totals['encoder'] / max(encodes, 1):.1f} ms per frame): ratio {without_encoder / render:.2f}"
    )


if __name__ == "__main__":
    main()
