"""The cost of one evaluation with this code and with another checkout's, alternating.

Runs the same `nrns eval run` (the arguments after ``--``; ``--out`` and ``--workers 1`` are
set here) with each code in a fresh process, ``--rounds`` times, alternating, and prints
each run's CPU seconds (user + system, of the process and its children) and wall seconds,
the medians of each code and their ratio (this code over the baseline's). CPU seconds move
less than wall seconds on a shared machine, but both are printed. Then it checks that both
codes gave every episode the same metrics: a change that makes the evaluation cheaper must
not change what it measures.

    python tools/bench_eval_codes.py --baseline /path/to/other/clone --rounds 3 -- \\
        --config conf/eval/bc.yaml --evaluation.episodes runs/episodes/apartment_val/episodes.json.gz \\
        --evaluation.per_setting 2 --record failures --agent.checkpoint ...

Paths in the evaluation's arguments are taken from this checkout's folder (both codes run
there, each with its own ``nrns`` package first on the path).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def python(code: Path) -> tuple[list[str], dict]:
    """The interpreter command and environment that import ``code``'s ``nrns``: ``-P`` keeps
    the working folder (this checkout) off the front of the path, where ``-m`` puts it."""
    return [sys.executable, "-P"], {**os.environ, "PYTHONPATH": str(code), "OMP_NUM_THREADS": "1"}


def check_imports(code: Path) -> None:
    command, env = python(code)
    result = subprocess.run(
        [*command, "-c", "import nrns; print(nrns.__file__)"],
        cwd=ROOT,
        env=env,
        text=True,
        capture_output=True,
        check=True,
    )
    imported = Path(result.stdout.strip()).resolve()
    if not imported.is_relative_to(code):
        raise SystemExit(f"the run meant for {code} imports {imported}")


def evaluate(code: Path, args: list[str], out: Path) -> tuple[float, float]:
    """CPU and wall seconds of `nrns eval run ARGS` with ``code``'s package, into ``out``."""
    command, env = python(code)
    command = [*command, "-m", "nrns.cli", "eval", "run", *args, "--workers", "1", "--out", str(out)]
    cpu, wall = children_cpu(), time.perf_counter()
    result = subprocess.run(command, cwd=ROOT, env=env, text=True, capture_output=True)
    cpu, wall = children_cpu() - cpu, time.perf_counter() - wall
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed (code {code}):\n{result.stderr[-3000:]}")
    return cpu, wall


def episode_metrics(out: Path) -> dict[str, dict]:
    lines = (out / "episodes.jsonl").read_text().splitlines()
    return {record["episode_id"]: record["metrics"] for record in map(json.loads, lines)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--baseline", type=Path, required=True, help="another clone, run alternately with this one")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("eval_args", nargs=argparse.REMAINDER, help="-- then the arguments of nrns eval run")
    args = parser.parse_args()
    eval_args = args.eval_args[1:] if args.eval_args[:1] == ["--"] else args.eval_args
    codes = {"this": ROOT, "baseline": args.baseline.resolve()}
    runs: dict[str, list[tuple[float, float]]] = {name: [] for name in codes}
    metrics: dict[str, dict] = {}
    for code in codes.values():
        check_imports(code)
    with tempfile.TemporaryDirectory(prefix="bench_eval_codes_") as scratch:
        for round_ in range(args.rounds):
            for name, code in codes.items():
                out = Path(scratch) / f"{name}{round_}"
                cpu, wall = evaluate(code, eval_args, out)
                runs[name].append((cpu, wall))
                metrics[name] = episode_metrics(out)
                print(f"round {round_ + 1} {name}: {cpu:.1f} s CPU, {wall:.1f} s wall, {len(metrics[name])} episodes")
    medians = {name: [statistics.median(run[i] for run in runs[name]) for i in (0, 1)] for name in codes}
    print()
    print("| code | CPU s (median) | wall s (median) |")
    print("|---|---|---|")
    for name in codes:
        print(f"| {name} | {medians[name][0]:.1f} | {medians[name][1]:.1f} |")
    cpu_ratio = medians["this"][0] / medians["baseline"][0]
    wall_ratio = medians["this"][1] / medians["baseline"][1]
    print(f"\nthis / baseline: CPU {cpu_ratio:.2f}, wall {wall_ratio:.2f}")
    same = metrics["this"] == metrics["baseline"]
    print(f"the same metrics for every episode: {'yes' if same else 'NO'}")
    if not same:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
