"""Training steps under OpenMP's two wait policies, alone and beside a busy process, in one run.

Torch's CPU kernels run on OpenMP threads (one per core). With the default wait policy a
thread that finished its share spins for the others; when another process holds a core,
the spinning thread waits for one that is not running. A GRU's many small kernels per
step make that wait most of a step. Each figure is the median seconds of one full
optimisation step (forward, loss, backward, Adam) in a fresh process with the policy set
before torch loads: the BC w/ ResNet + GRU network (batch 32, 40 steps, 512 hidden, as
conf/train/bc.yaml) and the encoder's ResNet18 trunk (batch 64 at 48x64, as
conf/train/encoder.yaml). "Busy" runs a spinning Python process beside it, at nice 19 (a
background job) or at the same priority (another program).

    python tools/bench_threads.py [--steps 12] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

POLICIES = ("ACTIVE", "PASSIVE")  # OpenMP's default on this build spins as ACTIVE does
BESIDE = {"alone": None, "busy, nice 19": 19, "busy, nice 0": 0}

CHILD = r"""
import json, statistics, sys, time
import torch
from torch.nn import functional as F
from nrns.models.behavior import BehaviorCloningNetwork
from nrns.models.encoder import ResNetEncoder

steps = int(sys.argv[1])
torch.manual_seed(0)

def timed(step):
    step()
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        step()
        times.append(time.perf_counter() - start)
    return statistics.median(times)

bc = BehaviorCloningNetwork()
bc_optimiser = torch.optim.Adam(bc.parameters())
current, goal = torch.randn(32, 40, 512), torch.randn(32, 512)
actions = torch.randint(0, 4, (32, 40))

def bc_step():
    logits, _ = bc(current, goal)
    loss = F.cross_entropy(logits.reshape(-1, 4), actions.reshape(-1))
    bc_optimiser.zero_grad()
    loss.backward()
    bc_optimiser.step()

encoder = ResNetEncoder(input_height=48, input_width=64)
encoder_optimiser = torch.optim.Adam(encoder.parameters())
frames = torch.randint(0, 256, (64, 48, 64, 3), dtype=torch.uint8)

def encoder_step():
    loss = encoder(frames).pow(2).mean()
    encoder_optimiser.zero_grad()
    loss.backward()
    encoder_optimiser.step()

print(json.dumps({"bc": timed(bc_step), "encoder": timed(encoder_step), "threads": torch.get_num_threads()}))
"""


def measure(policy: str, nice: int | None, steps: int) -> dict:
    busy = None
    if nice is not None:
        spin = [sys.executable, "-c", "while True: pass"]
        busy = subprocess.Popen(["nice", "-n", str(nice), *spin], stdout=subprocess.DEVNULL)
        time.sleep(0.5)
    try:
        env = {**os.environ, "OMP_WAIT_POLICY": policy}
        result = subprocess.run(
            [sys.executable, "-P", "-c", CHILD, str(steps)], env=env, check=True, capture_output=True, text=True
        )
        return json.loads(result.stdout.strip().splitlines()[-1])
    finally:
        if busy is not None:
            busy.kill()
            busy.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=12, help="timed steps per figure")
    parser.add_argument("--rounds", type=int, default=3, help="rounds, the policies alternating within each")
    args = parser.parse_args()
    figures: dict[tuple[str, str], list[dict]] = {}
    for _ in range(args.rounds):
        for beside, nice in BESIDE.items():
            for policy in POLICIES:
                figures.setdefault((beside, policy), []).append(measure(policy, nice, args.steps))
    threads = next(iter(figures.values()))[0]["threads"]
    print(f"median seconds per training step over {args.rounds} rounds, torch threads {threads}")
    print("| beside | network | ACTIVE | PASSIVE | PASSIVE / ACTIVE |")
    print("|---|---|---|---|---|")
    for beside in BESIDE:
        for network in ("bc", "encoder"):
            active, passive = (statistics.median(f[network] for f in figures[(beside, p)]) for p in POLICIES)
            print(f"| {beside} | {network} | {active:.3f} | {passive:.3f} | {passive / active:.2f} |")


if __name__ == "__main__":
    main()
