"""Passive-video generation throughput, in one run: frames per second written with 1 and
with 2 worker processes (same dataset, byte-identical output), bytes per frame on disk, and
peak memory of the main process and of the workers for two dataset sizes.

    python tools/bench_data.py [--scenes 10] [--videos-per-scene 9]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_RUN = """
import json, resource, sys, time
from pathlib import Path
from nrns.data.videos import VideoGenerationConfig, generate_videos
from nrns.sim.config import WorldConfig
out, workers, scenes, per_scene = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
start = time.perf_counter()
config = VideoGenerationConfig(scenes=scenes, videos_per_scene=per_scene, seed=1)
entries = generate_videos(WorldConfig(), config, out, workers=workers, progress=False)
seconds = time.perf_counter() - start
print(json.dumps({
    "seconds": seconds,
    "videos": len(entries),
    "frames": sum(e["frames"] for e in entries),
    "bytes": sum(e["bytes"] for e in entries),
    "main_peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    "worker_peak_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
}))
"""


def run(out: Path, workers: int, scenes: int, per_scene: int) -> dict:
    """One generation in a fresh process, so that peak memory is its own."""
    result = subprocess.run(
        [sys.executable, "-c", _RUN, str(out), str(workers), str(scenes), str(per_scene)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(result.stdout.strip().splitlines()[-1])


def digest(root: Path) -> str:
    return (root / "manifest.jsonl").read_text()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--videos-per-scene", type=int, default=9)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        one = run(tmp / "one", 1, args.scenes, args.videos_per_scene)
        two = run(tmp / "two", 2, args.scenes, args.videos_per_scene)
        assert digest(tmp / "one") == digest(tmp / "two"), "1 and 2 workers must write the same dataset"
        small = run(tmp / "small", 2, args.scenes, max(1, args.videos_per_scene // 3))
    print(f"dataset: {one['videos']} videos, {one['frames']} frames, 120x160 RGB-D, {args.scenes} apartments")
    for name, r in (("1 worker", one), ("2 workers", two)):
        print(f"{name:>10}: {r['frames'] / r['seconds']:7.1f} frames/s  ({r['seconds']:.1f} s, start-up included)")
    print(f"   speed-up: {(two['frames'] / two['seconds']) / (one['frames'] / one['seconds']):.2f}x with 2 workers")
    print(f"  disk size: {one['bytes'] / one['frames']:.0f} bytes per frame (PNG RGB + 16-bit PNG depth)")
    print("peak memory (2 workers, same scenes, 3x the videos):")
    for r in (small, two):
        print(
            f"  {r['videos']:4d} videos: main {r['main_peak_mb']:6.1f} MB, largest worker {r['worker_peak_mb']:6.1f} MB"
        )


if __name__ == "__main__":
    main()
