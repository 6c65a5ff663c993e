"""The encoder's trunk run by ONNX Runtime, for agents' per-frame encoding.

At batch 1 on one CPU core torch's ResNet18 trunk spends most of its time outside the
arithmetic; ONNX Runtime runs the same graph about 1.5x faster (tools/bench_encoder_runtime.py)
with features within a few 1e-6 of torch's, and gives a frame the same features whatever
batch it is in. The graph is exported from the loaded trunk in memory, once per process.
"""

from __future__ import annotations

import io
import warnings

import numpy as np
import torch

from nrns.errors import ConfigError
from nrns.models.encoder import ResNetEncoder


class OnnxTrunk:
    """``trunk(x)`` for preprocessed frames ``x`` (B, 3, h, w), by ONNX Runtime on as many
    threads as torch uses (the evaluator's workers use one)."""

    def __init__(self, encoder: ResNetEncoder, key: str):
        try:
            import onnxruntime
        except ImportError as error:
            raise ConfigError(
                f"{key} is onnx, which needs onnxruntime (pip install onnxruntime); or set it to torch"
            ) from error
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
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = torch.get_num_threads()
        options.inter_op_num_threads = 1
        self.session = onnxruntime.InferenceSession(graph.getvalue(), options, providers=["CPUExecutionProvider"])

    def __call__(self, frames: torch.Tensor) -> torch.Tensor:
        (features,) = self.session.run(None, {"frames": np.ascontiguousarray(frames.numpy())})
        return torch.from_numpy(features)
