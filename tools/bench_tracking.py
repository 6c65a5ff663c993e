"""What MLflow tracking adds to `nrns eval run`: the same evaluation (the all-oracle agent on
about 100 test episodes, each run into a fresh folder) with tracking on and off,
alternating, in one run of this script; prints every wall time and the ratio of the totals.

The oracle agent's episodes are short, so tracking's fixed cost (importing MLflow, opening
the SQLite store, logging params, metrics and artifacts) weighs more here than beside a
learned agent: the ratio is an upper bound. Options after ``--`` go to every `nrns eval run`
(another agent and its checkpoints, say).

    python tools/bench_tracking.py [--rounds 2] [--per-setting 17] [--workers 2] [-- OPTIONS]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NRNS = [sys.executable, "-m", "nrns.cli"]


def nrns(*args: str) -> float:
    """Run one `nrns` command; its wall time in seconds."""
    began = time.perf_counter()
    subprocess.run([*NRNS, *args], cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - began


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2, help="pairs of runs (on, off)")
    parser.add_argument("--per-setting", type=int, default=17, help="episodes per setting (6 settings)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("eval_options", nargs=argparse.REMAINDER, help="after --: options of every nrns eval run")
    args = parser.parse_args()
    extra = [option for option in args.eval_options if option != "--"]
    with tempfile.TemporaryDirectory(prefix="bench-tracking-") as tmp:
        tmp = Path(tmp)
        episodes = tmp / "episodes"
        nrns("eval", "episodes", "--config", "conf/eval/apartment_episodes.yaml", "--episodes.scenes=10",
             f"--episodes.per_setting={args.per_setting}", f"--out={episodes}")  # fmt: skip
        common = ["eval", "run", "--config", "conf/eval/oracle.yaml", *extra,
                  f"--evaluation.episodes={episodes / 'episodes.json.gz'}", f"--workers={args.workers}"]  # fmt: skip
        store = f"--tracking.uri=sqlite:///{tmp / 'mlflow.db'}"
        walls = {"on": [], "off": []}
        for round_ in range(args.rounds):
            for mode in ("on", "off") if round_ % 2 == 0 else ("off", "on"):
                option = store if mode == "on" else "--tracking.enabled=false"
                walls[mode].append(nrns(*common, f"--out={tmp / f'{mode}{round_}'}", option))
                print(f"round {round_}, tracking {mode}: {walls[mode][-1]:.1f} s", flush=True)
    episodes_run = 6 * args.per_setting
    on, off = sum(walls["on"]), sum(walls["off"])
    print(f"{episodes_run} episodes, {args.workers} workers, {args.rounds} rounds alternating")
    print(f"tracking on: {on:.1f} s in all, off: {off:.1f} s; on / off = {on / off:.3f} (goal: at most 1.05)")


if __name__ == "__main__":
    main()
