"""Per-frame encoding as agents do it, by torch and by ONNX Runtime (`AgentEncoderConfig.runtime`),
in one run: ms per frame at batch 1 on one thread, with one process and with two at once
(the evaluator runs one worker per core), the ratios, and the largest feature difference.

    python tools/bench_encoder_runtime.py [--frames 300] [--encoder-size 48 64] [--checkpoint network.pt]
"""

from __future__ import annotations

import argparse
import multiprocessing
import time

import numpy as np


def per_frame_ms(runtime: str, size: tuple[int, int], checkpoint: str | None, count: int, start=None) -> float:
    """ms per frame of ``count`` distinct frames encoded one at a time by ``runtime``."""
    import torch

    from nrns.models.encoder import encode_frame
    from nrns.models.encoder_config import EncoderConfig

    torch.set_num_threads(1)
    config = EncoderConfig(checkpoint=checkpoint, input_height=size[0], input_width=size[1])
    frames = np.random.default_rng(0).integers(0, 256, (count, 120, 160, 3), dtype=np.uint8)
    encode_frame(config, frames[0], runtime)  # build (and for onnx, export) outside the timing
    if start is not None:
        start.wait()
    began = time.perf_counter()
    for frame in frames:
        encode_frame(config, frame, runtime)
    return 1000.0 * (time.perf_counter() - began) / count


def two_at_once(runtime: str, size, checkpoint, count: int) -> float:
    """Mean ms per frame of two processes encoding at the same time."""
    context = multiprocessing.get_context("spawn")
    start = context.Manager().Barrier(2)
    with context.Pool(2) as pool:
        times = pool.starmap(per_frame_ms, [(runtime, size, checkpoint, count, start)] * 2)
    return float(np.mean(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--encoder-size", type=int, nargs=2, default=(48, 64))
    parser.add_argument("--checkpoint", default=None, help="encoder weights (default: a random ResNet18)")
    args = parser.parse_args()
    size = tuple(args.encoder_size)

    import torch

    from nrns.models.encoder import encode_frame
    from nrns.models.encoder_config import EncoderConfig

    config = EncoderConfig(checkpoint=args.checkpoint, input_height=size[0], input_width=size[1])
    frames = np.random.default_rng(1).integers(0, 256, (20, 120, 160, 3), dtype=np.uint8)
    difference = max(
        float((encode_frame(config, f, "onnx") - encode_frame(config, f, "torch")).abs().max()) for f in frames
    )
    torch.set_num_threads(1)
    alone = {r: per_frame_ms(r, size, args.checkpoint, args.frames) for r in ("torch", "onnx")}
    paired = {r: two_at_once(r, size, args.checkpoint, args.frames) for r in ("torch", "onnx")}
    print(f"encoder {size[0]}x{size[1]}, {args.frames} frames at batch 1, one thread per process")
    print(f"{'':>22} {'torch ms':>9} {'onnx ms':>8} {'ratio':>6}")
    for name, times in (("one process", alone), ("two processes at once", paired)):
        print(f"{name:>22} {times['torch']:9.2f} {times['onnx']:8.2f} {times['torch'] / times['onnx']:6.2f}")
    print(f"largest feature difference, onnx against torch: {difference:.2e}")


if __name__ == "__main__":
    main()
