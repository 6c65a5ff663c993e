"""Network files (``network.pt``): a network's class, init arguments and state dict on CPU,
written atomically, and read back into a network built with those arguments, so that a
network trained with another size or label setting (G_D's distance cap) runs as trained. A
bare state dict (the published Places365 ResNet18, older files) builds the network with
its defaults. A file that is missing, not a checkpoint, or of another network is a
`CheckpointError` naming the file and the config key that gave it. Networks for inference
are loaded once per process (`shared`)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Callable, TypeVar

import torch
from torch import nn

from nrns.errors import CheckpointError
from nrns.runinfo import atomic_write_bytes


def _cpu_state(module: nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().cpu() for k, v in module.state_dict().items()}


def _write(content, path: Path) -> None:
    buffer = io.BytesIO()
    torch.save(content, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def save_state_dict(module: nn.Module, path: Path) -> None:
    """A bare state dict, as torchvision's and the published weights are."""
    _write(_cpu_state(module), path)


def class_path(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def plain_values(value):
    """Python's own int, float, str, list and dict for the values of init arguments
    (jsonargparse's restricted numbers such as PositiveInt are subclasses, which
    ``torch.load(weights_only=True)`` refuses to read back)."""
    if isinstance(value, dict):
        return {key: plain_values(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain_values(item) for item in value]
    for kind in (bool, int, float, str):
        if isinstance(value, kind):
            return kind(value)
    return value


def save_network(network: nn.Module, path: Path) -> None:
    """``network.pt``: ``class_path``, ``init_args`` (the network's ``init_args``: numbers,
    strings and dicts of them) and ``state_dict``; loadable with ``torch.load(weights_only=True)``."""
    _write(
        {
            "class_path": class_path(type(network)),
            "init_args": plain_values(dict(network.init_args)),
            "state_dict": _cpu_state(network),
        },
        path,
    )


_shared: dict[tuple, nn.Module] = {}


def file_version(path: Path | None) -> tuple | None:
    """What tells a file's versions apart cheaply: its path, modification time and size
    (None for no file); a checkpoint rewritten since is another version."""
    if path is None:
        return None
    path = Path(path)
    stat = path.stat() if path.is_file() else None
    return str(path), stat and stat.st_mtime_ns, stat and stat.st_size


Shared = TypeVar("Shared")


def shared(key: tuple, build: Callable[[], Shared]) -> Shared:
    """The module (or runtime session) ``build`` makes, made once per process and ``key``. Agents are made per
    episode and only run their networks (eval mode, inference only), so they share them:
    building and loading one costs 10-100 ms."""
    if key not in _shared:
        _shared[key] = build()
    return _shared[key]


def read_checkpoint(path: Path | None, key: str) -> tuple[dict | None, dict[str, torch.Tensor]]:
    """The network description (``class_path`` and ``init_args``, None for a bare state
    dict) and the tensors of a checkpoint file given by config key ``key`` (loaded with
    ``weights_only=True``: no pickled code runs; a ``state_dict`` entry is unwrapped)."""
    if path is None:
        raise CheckpointError(f"{key} is needed (a network.pt from nrns train fit)")
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint file does not exist ({key})")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except MemoryError:
        raise
    except Exception as error:  # torch.load raises a dozen types for bytes that are not a checkpoint
        raise CheckpointError(
            f"{path}: not a checkpoint ({key}): torch cannot read it as a file of tensors ({type(error).__name__})"
        ) from error
    description = None
    if isinstance(state, dict) and isinstance(state.get("state_dict"), dict):
        if "class_path" in state:
            description = {"class_path": state["class_path"], "init_args": state.get("init_args")}
            if not isinstance(description["class_path"], str) or not isinstance(description["init_args"], dict):
                raise CheckpointError(f"{path}: its class_path and init_args are not a class name and a dict ({key})")
        state = state["state_dict"]  # a network.pt, or a training checkpoint that wraps its weights
    if not isinstance(state, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()
    ):
        raise CheckpointError(f"{path}: not a state dict of tensors ({key})")
    return description, state


def read_state_dict(path: Path | None, key: str) -> dict[str, torch.Tensor]:
    """The tensors of a checkpoint file (`read_checkpoint`)."""
    return read_checkpoint(path, key)[1]


def load_state_dict(network: nn.Module, state: dict[str, torch.Tensor], path: Path, key: str) -> None:
    """``state`` into ``network``, every key and shape matching; batch-norm step counters
    (``num_batches_tracked``) may be missing, as in checkpoints of PyTorch before 0.4 (the
    published Places365 ResNet18): the network keeps its own."""
    expected = network.state_dict()
    missing = sorted(k for k in set(expected) - set(state) if not k.endswith("num_batches_tracked"))
    unexpected = sorted(set(state) - set(expected))
    wrong = [k for k in expected if k in state and state[k].shape != expected[k].shape]
    if missing or unexpected or wrong:
        raise CheckpointError(
            f"{path}: not a checkpoint of {type(network).__name__} ({key}): missing {missing[:3]}, unexpected "
            f"{unexpected[:3]}, other shapes {wrong[:3]}"
        )
    network.load_state_dict(state, strict=False)


def load_network(network_class: type, checkpoint: Path | None, key: str) -> nn.Module:
    """A ``network_class`` built with the init arguments ``checkpoint`` (a network.pt given
    by config key ``key``) records, or its defaults for a bare state dict, with its
    weights, in eval mode, shared in this process (`shared`)."""

    def build() -> nn.Module:
        description, state = read_checkpoint(checkpoint, key)
        init_args = {}
        if description is not None:
            if description["class_path"] != class_path(network_class):
                raise CheckpointError(
                    f"{checkpoint}: a checkpoint of {description['class_path']}, expected {class_path(network_class)} "
                    f"({key})"
                )
            init_args = description["init_args"]
        try:
            network = network_class(**init_args)
        except (TypeError, ValueError) as error:
            raise CheckpointError(
                f"{checkpoint}: init_args {init_args} do not build {network_class.__name__} ({key}): {error}"
            ) from error
        load_state_dict(network, state, checkpoint, key)
        return network.eval()

    return shared((network_class, file_version(checkpoint)), build)
