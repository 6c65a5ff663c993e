"""What an encoder is (its weights and input size) and the key its cached features are
filed under, without torch: commands that only name an encoder (data generation, graph
settings, pipeline plans) start without loading it."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Optional

from jsonargparse.typing import NonNegativeInt, PositiveInt

from nrns.errors import CheckpointError

FEATURE_DIM = 512


@dataclass
class EncoderConfig:
    """Which encoder weights, and at what input resolution.

    Args:
        checkpoint: torchvision-format ResNet18 state dict file; None starts from a
            random initialisation drawn from ``seed``.
        seed: seed of the random initialisation.
        input_height: frames are resized to this many rows before the trunk.
        input_width: and this many columns.
    """

    checkpoint: Optional[Path] = None
    seed: NonNegativeInt = 0
    input_height: PositiveInt = 96
    input_width: PositiveInt = 128

    @property
    def description(self) -> str:
        return f"{self.checkpoint or f'random seed {self.seed}'} ({self.input_height}x{self.input_width})"


RUNTIMES = ("onnx", "onnx-int8", "torch")
ONNX_RUNTIMES = ("onnx", "onnx-int8")  # the runtimes that run the trunk on ONNX Runtime


@dataclass
class AgentEncoderConfig(EncoderConfig):
    """An encoder as agents run it, one frame at a time.

    Args:
        runtime: what runs the trunk on each frame: ``onnx`` (ONNX Runtime, about 1.5x
            faster than torch on one CPU core, features within a few 1e-6 of torch's;
            tools/bench_encoder_runtime.py), ``onnx-int8`` (ONNX Runtime on a copy of the
            trunk quantized to 8 bits, its activation ranges calibrated on ``calibration``'s
            frames: several times faster again on a CPU with VNNI, features close to but not
            those of the others; docs/results.md) or ``torch``. Training, graphs and feature
            caches encode in batches with torch either way.
        calibration: for ``onnx-int8``, a video dataset folder (`nrns data videos`) whose
            frames, spread evenly over its videos, set the 8-bit activation ranges.
    """

    runtime: Literal["onnx", "onnx-int8", "torch"] = "onnx"
    calibration: Optional[Path] = None


def encoder_key(config: EncoderConfig) -> str:
    """What cached features are keyed by: the checkpoint's hash (or the random seed) and
    the input resolution."""
    if config.checkpoint is not None:
        if not Path(config.checkpoint).is_file():
            raise CheckpointError(f"{config.checkpoint}: encoder checkpoint does not exist (encoder.checkpoint)")
        digest = hashlib.sha256(Path(config.checkpoint).read_bytes()).hexdigest()[:16]
        source = f"ckpt-{digest}"
    else:
        source = f"random-{config.seed}"
    return f"{source}-{config.input_height}x{config.input_width}"
