"""The image encoder: a ResNet18 trunk giving 512-d features, as in the paper.

The paper uses a frozen Places365 ResNet18. Weights cannot be downloaded here, so the
encoder starts random (seeded), loads any torchvision-format ResNet18 checkpoint a user has
(the Places365 one included: its ``module.`` prefix and 365-class head are handled), or
loads our own self-supervised checkpoint, which is written in that same format.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import torch
import torchvision
from torch import nn
from torch.nn import functional as F

from nrns.errors import ConfigError
from nrns.models.checkpoints import file_version, load_state_dict, read_state_dict, shared
from nrns.models.encoder_config import FEATURE_DIM, ONNX_RUNTIMES, RUNTIMES, EncoderConfig

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class ResNetEncoder(nn.Module):
    """ResNet18 without its classifier: RGB in, 512-d globally pooled features out.

    Weights and inputs are kept channels-last, which runs the convolutions about 1.3x
    faster on a CPU core (the evaluator encodes one frame at a time)."""

    def __init__(self, input_height: int = 96, input_width: int = 128):
        super().__init__()
        self.init_args = {"input_height": input_height, "input_width": input_width}
        self.input_size = (input_height, input_width)
        self.trunk = torchvision.models.resnet18(weights=None)
        self.trunk.fc = nn.Identity()
        self.trunk.to(memory_format=torch.channels_last)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def preprocess(self, rgb: torch.Tensor) -> torch.Tensor:
        """uint8 (B, H, W, 3) frames to normalised float (B, 3, h, w) at the input size."""
        x = rgb.permute(0, 3, 1, 2).float() / 255.0
        if tuple(x.shape[-2:]) != self.input_size:
            x = F.interpolate(x, size=self.input_size, mode="bilinear", align_corners=False, antialias=True)
        return ((x - self.mean) / self.std).contiguous(memory_format=torch.channels_last)

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        return self.trunk(self.preprocess(rgb))


def trunk_state_dict(state: dict) -> dict:
    """Keys of a torchvision ResNet18 trunk from a checkpoint's state dict: strips
    ``module.`` (DataParallel) and ``trunk.`` (a saved `ResNetEncoder`), and drops the
    ``fc`` classifier (365 Places classes)."""
    cleaned = {}
    for key, value in state.items():
        key = key.removeprefix("module.").removeprefix("trunk.")
        if not key.startswith("fc."):
            cleaned[key] = value
    return cleaned


def load_trunk(encoder: ResNetEncoder, path: Path, key: str = "encoder.checkpoint") -> None:
    """Load a torchvision-format ResNet18 checkpoint (given by config key ``key``) into
    ``encoder``'s trunk."""
    state = trunk_state_dict(read_state_dict(path, key))
    load_state_dict(encoder.trunk, state, path, key)


def build_encoder(config: EncoderConfig, key: str = "encoder.checkpoint") -> ResNetEncoder:
    """The encoder ``config`` describes; ``key`` is where the config gives its checkpoint."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        encoder = ResNetEncoder(config.input_height, config.input_width)
    if config.checkpoint is not None:
        load_trunk(encoder, config.checkpoint, key)
    return encoder.eval()


def inference_encoder(config: EncoderConfig, key: str = "agent.encoder.checkpoint") -> ResNetEncoder:
    """`build_encoder`'s encoder, built once per process for agents that only run it
    (`nrns.models.checkpoints.shared`). A checkpoint rewritten since is loaded again."""
    version = ("encoder", file_version(config.checkpoint), config.seed, config.input_height, config.input_width)
    return shared(version, lambda: build_encoder(config, key))


_onnx_graphs: dict[tuple, bytes] = {}


def _calibration_key(key: str) -> str:
    """The config key of the calibration folder beside the runtime's ``key``."""
    return f"{key.removesuffix('.runtime')}.calibration"


def _graph_version(config: EncoderConfig, key: str, runtime: str) -> tuple:
    """What tells `onnx_graph`'s graphs apart: the runtime, the checkpoint's version, the
    input size and, for ``onnx-int8``, the calibration dataset's version."""
    from nrns.data.shards import MANIFEST

    if runtime not in ONNX_RUNTIMES:
        raise ValueError(f"{key}: {runtime!r} does not run on ONNX Runtime, expected one of {', '.join(ONNX_RUNTIMES)}")
    version = (runtime, file_version(config.checkpoint), config.seed, config.input_height, config.input_width)
    if runtime == "onnx":
        return version
    folder = getattr(config, "calibration", None)
    if folder is None:
        raise ConfigError(
            f"{key} is onnx-int8, which needs {_calibration_key(key)}: a video dataset folder to calibrate on"
        )
    return (*version, str(folder), file_version(Path(folder) / MANIFEST))


def onnx_graph(config: EncoderConfig, key: str = "agent.encoder.runtime", runtime: str = "onnx") -> bytes:
    """The shared encoder's trunk as an ONNX graph (`nrns.models.encoder_onnx.trunk_graph`),
    float (``onnx``) or quantized (``onnx-int8``, on ``config.calibration``'s frames), made
    once per process and `_graph_version`, or handed over by the process that made it
    (`onnx_graphs`)."""
    from nrns.models.encoder_onnx import calibration_frames, trunk_graph

    version = _graph_version(config, key, runtime)
    if version not in _onnx_graphs:
        calibration = None
        if runtime == "onnx-int8":
            frames = calibration_frames(Path(config.calibration), _calibration_key(key))
            with torch.inference_mode():
                calibration = inference_encoder(config).preprocess(torch.as_tensor(frames))
        _onnx_graphs[version] = trunk_graph(inference_encoder(config), key, calibration)
    return _onnx_graphs[version]


def onnx_graphs() -> dict[tuple, bytes]:
    """The ONNX graphs this process made, for its worker processes to start with
    (`adopt_onnx_graphs`): a worker that quantizes the trunk again spends about 4 s on it."""
    return dict(_onnx_graphs)


def adopt_onnx_graphs(graphs: dict[tuple, bytes]) -> None:
    _onnx_graphs.update(graphs)


def onnx_trunk(config: EncoderConfig, key: str = "agent.encoder.runtime", runtime: str = "onnx"):
    """The shared encoder's trunk on ONNX Runtime (`onnx_graph`'s graph in a session), made
    once per process, graph and thread count."""
    from nrns.models.encoder_onnx import OnnxTrunk

    version = ("onnx session", *_graph_version(config, key, runtime), torch.get_num_threads())
    return shared(version, lambda: OnnxTrunk(onnx_graph(config, key, runtime), key))


def onnx_features(config: EncoderConfig, frames: torch.Tensor, runtime: str = "onnx") -> torch.Tensor:
    """(B, 512) features of uint8 frames (B, H, W, 3), preprocessed as torch does, the trunk
    on ONNX Runtime by ``runtime`` (a frame's features are the same in any batch)."""
    return onnx_trunk(config, runtime=runtime)(inference_encoder(config).preprocess(frames))


@torch.no_grad()
def encode_frame(config: EncoderConfig, rgb, runtime: str = "torch") -> torch.Tensor:
    """(1, 512) feature of one uint8 frame (H, W, 3) by the process's shared encoder
    (`inference_encoder`), its trunk run by ``runtime`` (`RUNTIMES`): what agents call at
    each view."""
    if runtime not in RUNTIMES:
        raise ValueError(f"encoder runtime must be one of {', '.join(RUNTIMES)}, got {runtime!r}")
    with torch.inference_mode():
        frames = torch.as_tensor(rgb)[None]
        if runtime == "torch":
            return encode_frames(inference_encoder(config), frames)
        return onnx_features(config, frames, runtime)


class EpisodeFeatures:
    """`encode_frame` for the frames of one episode, each distinct frame encoded once.

    An agent pressed against a wall, or turning back and forth, sees the same frame again:
    the trained BC w/ ResNet + GRU had seen 59% of its frames before in the same episode on
    the val episodes, and the encoder is half of its step. A frame is known by a 128-bit
    digest of its pixels and its shape; the features are those `encode_frame` gives (by
    ``runtime``), bit for bit. `clear` at each episode's start keeps the memory to one
    episode's frames."""

    def __init__(self, config: EncoderConfig, runtime: str = "torch"):
        self.config = config
        self.runtime = runtime
        self.known: dict[tuple, torch.Tensor] = {}

    def __call__(self, rgb: np.ndarray) -> torch.Tensor:
        """(1, 512) feature of one uint8 frame (H, W, 3); callers must not change it in place."""
        frame = np.ascontiguousarray(rgb)
        key = frame_key(frame)
        feature = self.known.get(key)
        if feature is None:
            feature = self.known[key] = encode_frame(self.config, frame, self.runtime)
        return feature

    def clear(self) -> None:
        self.known.clear()


def frame_key(frame: np.ndarray) -> tuple:
    """What tells a contiguous frame from another: its shape and a digest of its pixels."""
    return frame.shape, hashlib.blake2b(frame.data, digest_size=16).digest()


@torch.no_grad()
def encode_new_frames(caches: list[EpisodeFeatures], frames: list[np.ndarray]) -> list[int]:
    """File in each cache (all of one encoder on ONNX Runtime) the features of its frame
    where it has none yet, the new frames encoded in one batch (each gets the features it
    gets alone); returns how many each cache got (0 or 1)."""
    frames = [np.ascontiguousarray(rgb) for rgb in frames]
    keys = [frame_key(frame) for frame in frames]
    new = [i for i, (cache, key) in enumerate(zip(caches, keys)) if key not in cache.known]
    if new:
        config, runtime = caches[new[0]].config, caches[new[0]].runtime
        if runtime not in ONNX_RUNTIMES or any(caches[i].config != config or caches[i].runtime != runtime for i in new):
            raise ValueError("frames are encoded together only by one encoder on ONNX Runtime")
        with torch.inference_mode():
            batch = torch.as_tensor(np.stack([frames[i] for i in new]))
            features = onnx_features(config, batch, runtime)
        for i, feature in zip(new, features):
            caches[i].known[keys[i]] = feature[None].clone()
    return [int(i in new) for i in range(len(caches))]


def encode_frames(encoder: ResNetEncoder, rgb, batch_size: int = 64) -> torch.Tensor:
    """(T, 512) features of uint8 frames (T, H, W, 3), in batches."""
    frames = torch.as_tensor(rgb)
    outputs = [encoder(frames[i : i + batch_size]) for i in range(0, len(frames), batch_size)]
    return torch.cat(outputs) if outputs else torch.zeros(0, FEATURE_DIM)
