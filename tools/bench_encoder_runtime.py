"""Per-frame encoding as agents do it, by torch, by ONNX Runtime and, given calibration frames,
by ONNX Runtime on the int8 trunk (`AgentEncoderConfig.runtime`), in one run: ms per frame at
batch 1 on one thread, with one process and with two at once (the evaluator runs one worker
per core), each runtime's speed against torch's, and how far its features are from torch's.

    python tools/bench_encoder_runtime.py [--frames 300] [--encoder-size 48 64] [--checkpoint network.pt]
        [--calibration VIDEO_DATASET] [--frames-from VIDEO_DATASET]

``--frames-from`` takes the frames from a video dataset (its videos' frames in turn) instead of
random pixels: an int8 trunk's error is only meaningful on images like those it calibrated on.
"""

from __future__ import annotations

import argparse
import multiprocessing
import time

import numpy as np


def bench_frames(count: int, source: str | None) -> np.ndarray:
    """``count`` frames (120x160 random pixels, or a video dataset's frames in turn)."""
    if source is None:
        return np.random.default_rng(0).integers(0, 256, (count, 120, 160, 3), dtype=np.uint8)
    from nrns.data.shards import VideoDataset

    dataset, frames = VideoDataset(source), []
    for video_id in dataset.video_ids:
        frames.extend(dataset.load(video_id).rgb)
        if len(frames) >= count:
            break
    return np.stack(frames[:count])


def encoder_config(runtime: str, size: tuple[int, int], checkpoint: str | None, calibration: str | None):
    from nrns.models.encoder_config import AgentEncoderConfig

    return AgentEncoderConfig(
        checkpoint=checkpoint, input_height=size[0], input_width=size[1], runtime=runtime, calibration=calibration
    )


def per_frame_ms(runtime: str, size, checkpoint, calibration, frames: np.ndarray, start=None) -> float:
    """ms per frame of ``frames`` encoded one at a time by ``runtime``."""
    import torch

    from nrns.models.encoder import encode_frame

    torch.set_num_threads(1)
    config = encoder_config(runtime, size, checkpoint, calibration)
    encode_frame(config, frames[0], runtime)  # build (for onnx, export; for int8, quantize) outside the timing
    if start is not None:
        start.wait()
    began = time.perf_counter()
    for frame in frames:
        encode_frame(config, frame, runtime)
    return 1000.0 * (time.perf_counter() - began) / len(frames)


def two_at_once(runtime: str, size, checkpoint, calibration, frames) -> float:
    """Mean ms per frame of two processes encoding at the same time."""
    context = multiprocessing.get_context("spawn")
    start = context.Manager().Barrier(2)
    with context.Pool(2) as pool:
        times = pool.starmap(per_frame_ms, [(runtime, size, checkpoint, calibration, frames, start)] * 2)
    return float(np.mean(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--encoder-size", type=int, nargs=2, default=(48, 64))
    parser.add_argument("--checkpoint", default=None, help="encoder weights (default: a random ResNet18)")
    parser.add_argument("--calibration", default=None, help="a video dataset: adds the onnx-int8 runtime")
    parser.add_argument("--frames-from", default=None, help="a video dataset whose frames are encoded")
    args = parser.parse_args()
    size = tuple(args.encoder_size)
    runtimes = ("torch", "onnx", "onnx-int8") if args.calibration else ("torch", "onnx")
    frames = bench_frames(args.frames, args.frames_from)

    import torch

    from nrns.models.encoder import encode_frame

    checked = frames[:: max(1, len(frames) // 40)]
    exact = torch.cat([encode_frame(encoder_config("torch", size, args.checkpoint, None), f) for f in checked])
    errors = {}
    for runtime in runtimes[1:]:
        config = encoder_config(runtime, size, args.checkpoint, args.calibration)
        features = torch.cat([encode_frame(config, f, runtime) for f in checked])
        likeness = torch.nn.functional.cosine_similarity(features, exact)
        errors[runtime] = (float((features - exact).abs().max()), float(likeness.min()))
    torch.set_num_threads(1)
    alone = {r: per_frame_ms(r, size, args.checkpoint, args.calibration, frames) for r in runtimes}
    paired = {r: two_at_once(r, size, args.checkpoint, args.calibration, frames) for r in runtimes}
    source = args.frames_from or "random pixels"
    print(f"encoder {size[0]}x{size[1]}, {len(frames)} frames ({source}) at batch 1, one thread per process")
    print(
        f"{'':>22}"
        + "".join(f" {r + ' ms':>13}" for r in runtimes)
        + "".join(f" {'torch/' + r:>16}" for r in runtimes[1:])
    )
    for name, times in (("one process", alone), ("two processes at once", paired)):
        ratios = "".join(f" {times['torch'] / times[r]:16.2f}" for r in runtimes[1:])
        print(f"{name:>22}" + "".join(f" {times[r]:13.2f}" for r in runtimes) + ratios)
    for runtime, (largest, likeness) in errors.items():
        print(f"{runtime} against torch: largest feature difference {largest:.2e}, lowest cosine {likeness:.6f}")


if __name__ == "__main__":
    main()
