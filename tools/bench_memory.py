"""Peak memory of training against the size of the dataset, and training throughput.

Builds (or reuses, under ``--root``) a training dataset of the largest size, the smaller
ones as subsets of it (the same shards, hard-linked) and one small validation dataset, with
their graphs. Then runs `nrns train fit` for the encoder, G_T, G_D and BC for a fixed number
of training steps on each size, in a fresh process, and samples the proportional set size
(PSS: shared pages counted once) of the process and its DataLoader workers together. Prints
each run's peak, the ratio of the largest size's peak to the smallest's, and training
samples per second (steps x batch size over Lightning's `run_training_epoch` time).

    python tools/bench_memory.py [--sizes 100 400] [--steps 30] [--root runs/bench_memory]
    python tools/bench_memory.py --checkout /path/to/other/commit   # the same runs, that code
    python tools/bench_memory.py --baseline /path/to/other/commit --rounds 3

``--checkout`` runs another clone's code (and its conf/) with this interpreter.
``--baseline`` runs both codes, one after the other, ``--rounds`` times, and prints the
median figures of each and their ratios (this code over the baseline's): on a shared
machine one run's throughput moves by more than the difference being measured.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VIDEOS_PER_SCENE = 10
ENCODER = ["--encoder.input_height", "48", "--encoder.input_width", "64"]
GRAPHS = "graphs/random-0-48x64"
BATCH = {"encoder": 64, "target": 256, "distance": 32, "bc": 32}


def nrns(args: list[str], checkout: Path, **kwargs) -> subprocess.CompletedProcess:
    """`nrns ARGS` run with ``checkout``'s code and configs."""
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    command = [sys.executable, "-m", "nrns.cli", *args]
    return subprocess.run(command, cwd=checkout, env=env, text=True, capture_output=True, **kwargs)


def checked(result: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(result.args)} failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}")
    return result


def subset(full: Path, out: Path, videos: int) -> None:
    """A dataset of the first ``videos`` videos of ``full``: its manifest lines, shards hard-linked."""
    if (out / "manifest.jsonl").is_file():
        return
    lines = (full / "manifest.jsonl").read_text().splitlines(keepends=True)[:videos]
    for line in lines:
        file = json.loads(line)["file"]
        (out / file).parent.mkdir(parents=True, exist_ok=True)
        if not (out / file).exists():
            os.link(full / file, out / file)
    for name in ("dataset.json", "config.yaml", "run.json"):
        if (full / name).is_file():
            (out / name).write_text((full / name).read_text())
    (out / "manifest.jsonl").write_text("".join(lines))


def build_datasets(root: Path, sizes: list[int]) -> dict:
    """Train datasets of every size and one val dataset, each with its graphs."""
    largest = max(sizes)
    folders = {size: root / f"train_{size}" for size in sizes}
    video_args = ["--config", "conf/data/apartment_videos.yaml", "--videos.videos_per_scene", str(VIDEOS_PER_SCENE)]
    scenes = -(-largest // VIDEOS_PER_SCENE)
    checked(nrns(["data", "videos", *video_args, "--videos.scenes", str(scenes), "--out", str(folders[largest])], ROOT))
    val = root / "val"
    checked(
        nrns(["data", "videos", *video_args, "--videos.split", "val", "--videos.scenes", "2", "--out", str(val)], ROOT)
    )
    for size in sizes:
        subset(folders[largest], folders[size], size)
    for folder in [*folders.values(), val]:
        checked(nrns(["data", "graphs", "--dataset", str(folder), *ENCODER], ROOT))
    return {"train": folders, "val": val}


def stage_args(stage: str, train: Path, val: Path) -> list[str]:
    if stage in ("encoder", "bc"):
        data = ["--data.init_args.train_dataset", str(train), "--data.init_args.val_dataset", str(val)]
        if stage == "bc":
            data += ["--data.init_args.encoder.input_height", "48", "--data.init_args.encoder.input_width", "64"]
        return data
    return ["--data.init_args.train_graphs", str(train / GRAPHS), "--data.init_args.val_graphs", str(val / GRAPHS)]


def process_tree(pid: int) -> list[int]:
    """``pid`` and every process below it."""
    children = {}
    for status in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = status.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(status.parent.name))
    tree, todo = [], [pid]
    while todo:
        current = todo.pop()
        tree.append(current)
        todo += children.get(current, [])
    return tree


def pss_mb(pids: list[int]) -> float:
    total = 0
    for pid in pids:
        try:
            text = Path(f"/proc/{pid}/smaps_rollup").read_text()
        except OSError:
            continue
        match = re.search(r"^Pss:\s+(\d+) kB", text, re.MULTILINE)
        total += int(match.group(1)) if match else 0
    return total / 1024


def fit(stage: str, train: Path, val: Path, steps: int, out: Path, checkout: Path) -> dict:
    """One `nrns train fit` of ``steps`` training steps; its peak PSS and throughput."""
    args = [
        "train",
        "fit",
        "--config",
        f"conf/train/{stage}.yaml",
        *stage_args(stage, train, val),
        "--trainer.max_epochs",
        "1",
        "--trainer.limit_train_batches",
        str(steps),
        "--trainer.limit_val_batches",
        "2",
        "--trainer.num_sanity_val_steps",
        "0",
        "--trainer.accelerator",
        "cpu",
        "--trainer.enable_progress_bar",
        "false",
        "--trainer.profiler",
        "simple",
        "--trainer.default_root_dir",
        str(out),
        "--tracking.enabled",
        "false",
    ]
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    start = time.perf_counter()
    process = subprocess.Popen(
        [sys.executable, "-m", "nrns.cli", *args],
        cwd=checkout,
        env=env,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    output: list[str] = []
    reader = threading.Thread(target=lambda: output.extend(process.stdout), daemon=True)
    reader.start()
    peak = 0.0
    while process.poll() is None:
        peak = max(peak, pss_mb(process_tree(process.pid)))
        time.sleep(0.1)
    reader.join()
    text = "".join(output)
    if process.returncode != 0:
        raise SystemExit(f"{stage} on {train} failed:\n{text[-4000:]}")
    epoch = re.search(r"run_training_epoch\s*\|\s*([0-9.]+)\s*\|\s*\d+\s*\|\s*([0-9.]+)", text)
    seconds = float(epoch.group(2)) if epoch else float("nan")
    return {"peak_mb": peak, "samples_per_s": steps * BATCH[stage] / seconds, "wall_s": time.perf_counter() - start}


def measure(stage: str, datasets: dict, sizes: list[int], steps: int, root: Path, checkout: Path) -> dict:
    """One fit per dataset size with ``checkout``'s code, each printed as it ends."""
    results = {}
    for size in sizes:
        out = root / "fits" / f"{checkout.name}-{stage}-{size}-{time.time_ns()}"
        results[size] = r = fit(stage, datasets["train"][size], datasets["val"], steps, out, checkout)
        print(
            f"  {stage:>8} {size:4d} videos: peak {r['peak_mb']:7.1f} MB, {r['samples_per_s']:8.1f} samples/s "
            f"(wall {r['wall_s']:.0f} s)",
            flush=True,
        )
    ratio = results[sizes[-1]]["peak_mb"] / results[sizes[0]]["peak_mb"]
    print(f"  {stage:>8} peak ratio {sizes[-1]}/{sizes[0]}: {ratio:.2f}", flush=True)
    return results


def label(checkout: Path) -> str:
    return checkout.name if checkout != ROOT else "this checkout"


def print_medians(runs: dict, codes: list[Path], stages: list[str], sizes: list[int]) -> None:
    """Each code's median peak and throughput per stage and size, and this code's over
    the baseline's."""
    import statistics

    print(f"medians of {len(runs[codes[0]][stages[0]])} rounds; ratio: {label(codes[0])} / {label(codes[1])}")
    for stage in stages:
        for size in sizes:
            figures = {
                code: {
                    k: statistics.median(r[size][k] for r in runs[code][stage]) for k in ("peak_mb", "samples_per_s")
                }
                for code in codes
            }
            first, second = (figures[code] for code in codes)
            print(
                f"  {stage:>8} {size:4d} videos: peak {first['peak_mb']:7.1f} / {second['peak_mb']:7.1f} MB, "
                f"{first['samples_per_s']:8.1f} / {second['samples_per_s']:8.1f} samples/s, "
                f"throughput ratio {first['samples_per_s'] / second['samples_per_s']:.2f}"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 400], help="training videos")
    parser.add_argument("--steps", type=int, default=30, help="training steps per run")
    parser.add_argument("--stages", nargs="+", default=list(BATCH), choices=list(BATCH))
    parser.add_argument("--root", type=Path, default=ROOT / "runs/bench_memory")
    parser.add_argument("--checkout", type=Path, default=ROOT, help="the clone whose code and configs train")
    parser.add_argument("--baseline", type=Path, default=None, help="another clone, run alternately with it")
    parser.add_argument("--rounds", type=int, default=1, help="runs of each code, alternating (with --baseline)")
    args = parser.parse_args()
    root = args.root.resolve()
    codes = [args.checkout.resolve()] + ([args.baseline.resolve()] if args.baseline else [])
    datasets = build_datasets(root, args.sizes)
    sizes = sorted(args.sizes)
    runs = {code: {stage: [] for stage in args.stages} for code in codes}
    for _ in range(args.rounds if args.baseline else 1):
        for code in codes:
            print(f"code: {label(code)}; {args.steps} training steps per run; PSS of the process and its workers")
            for stage in args.stages:
                runs[code][stage].append(measure(stage, datasets, sizes, args.steps, root, code))
    if args.baseline:
        print_medians(runs, codes, args.stages, sizes)


if __name__ == "__main__":
    main()
