"""The encoder's trunk run by ONNX Runtime, for agents' per-frame encoding.

At batch 1 on one CPU core torch's ResNet18 trunk spends most of its time outside the
arithmetic; ONNX Runtime runs the same graph about 1.5x faster (tools/bench_encoder_runtime.py)
with features within a few 1e-6 of torch's, and gives a frame the same features whatever
batch it is in. The graph is exported from the loaded trunk in memory, once per process.

Quantized (``onnx-int8``), the graph's convolutions run on 8-bit integers: weights per output
channel, each activation's range the minimum and maximum it takes on calibration frames from
a video dataset. The encoder is the costliest of a learned agent's networks, and integer
convolutions with VNNI are several times faster than float ones on one core. The same checkpoint and frames give
the same quantized graph, so its features are as reproducible as the float graph's.
"""

from __future__ import annotations

import io
import tempfile
import warnings
from pathlib import Path

import numpy as np
import torch

from nrns.errors import ConfigError, InputError
from nrns.models.encoder import ResNetEncoder

CALIBRATION_FRAMES = 64  # frames whose activations set the 8-bit ranges
CALIBRATION_BATCH = 16


def _onnxruntime(key: str):
    try:
        import onnxruntime
    except ImportError as error:
        raise ConfigError(
            f"{key} is onnx, which needs onnxruntime (pip install onnxruntime); or set it to torch"
        ) from error
    return onnxruntime


def trunk_graph(encoder: ResNetEncoder, key: str, calibration: torch.Tensor | None = None) -> bytes:
    """``encoder``'s trunk as an ONNX graph, quantized to 8 bits on the ranges of
    ``calibration`` (preprocessed frames) where given."""
    _onnxruntime(key)
    graph = io.BytesIO()
    example = torch.zeros(1, 3, *encoder.input_size)
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore", DeprecationWarning)  # the TorchScript exporter: torch is pinned
        torch.onnx.export(
            encoder.trunk,
            (example,),
            graph,
            dynamo=False,
            input_names=["frames"],
            output_names=["features"],
            dynamic_axes={"frames": {0: "batch"}, "features": {0: "batch"}},
        )
    return graph.getvalue() if calibration is None else quantized(graph.getvalue(), calibration)


class OnnxTrunk:
    """``trunk(x)`` for preprocessed frames ``x`` (B, 3, h, w): the graph ``model``
    (`trunk_graph`) run by ONNX Runtime on as many threads as torch uses (the evaluator's
    workers use one)."""

    def __init__(self, model: bytes, key: str):
        onnxruntime = _onnxruntime(key)
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = torch.get_num_threads()
        options.inter_op_num_threads = 1
        self.session = onnxruntime.InferenceSession(model, options, providers=["CPUExecutionProvider"])

    def __call__(self, frames: torch.Tensor) -> torch.Tensor:
        (features,) = self.session.run(None, {"frames": np.ascontiguousarray(frames.numpy())})
        return torch.from_numpy(features)


class _CalibrationBatches:
    """The calibration frames in batches, as ONNX Runtime's calibrator reads them."""

    def __init__(self, frames: torch.Tensor):
        batches = torch.split(frames, CALIBRATION_BATCH)
        self.batches = iter([{"frames": np.ascontiguousarray(b.numpy())} for b in batches])

    def get_next(self) -> dict | None:
        return next(self.batches, None)


def quantized(model: bytes, calibration: torch.Tensor) -> bytes:
    """The ONNX graph ``model`` quantized to 8 bits (QDQ: unsigned activations, signed
    weights per output channel), each activation's range its minimum and maximum over the
    preprocessed frames ``calibration``."""
    from onnxruntime.quantization import QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    with tempfile.TemporaryDirectory(prefix="nrns-int8-") as folder:
        exported, prepared, result = (Path(folder) / name for name in ("float.onnx", "prepared.onnx", "int8.onnx"))
        exported.write_bytes(model)
        quant_pre_process(str(exported), str(prepared))
        quantize_static(
            str(prepared),
            str(result),
            _CalibrationBatches(calibration),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
        )
        return result.read_bytes()


def calibration_frames(folder: Path, key: str, count: int = CALIBRATION_FRAMES) -> np.ndarray:
    """(count, H, W, 3) uint8 frames (all of them where it holds fewer) of the video dataset
    ``folder`` (given by config key ``key``), evenly spread over its videos in manifest order:
    the same frames every time."""
    from nrns.data.shards import VideoDataset

    try:
        dataset = VideoDataset(folder)
        lengths = np.array([entry["frames"] for entry in dataset.entries])
        if not len(lengths):
            raise InputError(f"{folder}: the dataset holds no videos")
        picks = np.unique(np.linspace(0, lengths.sum() - 1, count).round().astype(int))
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        frames = []
        for index, video_id in enumerate(dataset.video_ids):
            inside = picks[(picks >= starts[index]) & (picks < starts[index] + lengths[index])]
            if len(inside):
                stored = dataset.stored(video_id)[1]
                frames.extend(stored.frame(int(t - starts[index])) for t in inside)
    except InputError as error:
        raise ConfigError(f"{key}: the calibration frames of onnx-int8 cannot be read: {error}") from error
    shapes = {frame.shape for frame in frames}
    if len(shapes) != 1:
        raise ConfigError(f"{key}: {folder} holds frames of several sizes {sorted(shapes)}, expected one")
    return np.stack(frames)
