"""Plain network files: a network's state dict on CPU, written atomically, and read back
into a fresh network with a clear error when the file is missing; networks for inference
are loaded once per process (`shared`)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Callable

import torch
from torch import nn

from nrns.runinfo import atomic_write_bytes


def save_state_dict(module: nn.Module, path: Path) -> None:
    buffer = io.BytesIO()
    torch.save({k: v.detach().cpu() for k, v in module.state_dict().items()}, buffer)
    atomic_write_bytes(path, buffer.getvalue())


_shared: dict[tuple, nn.Module] = {}


def file_version(path: Path | None) -> tuple | None:
    """What tells a file's versions apart cheaply: its path, modification time and size
    (None for no file); a checkpoint rewritten since is another version."""
    if path is None:
        return None
    path = Path(path)
    stat = path.stat() if path.is_file() else None
    return str(path), stat and stat.st_mtime_ns, stat and stat.st_size


def shared(key: tuple, build: Callable[[], nn.Module]) -> nn.Module:
    """The module ``build`` makes, made once per process and ``key``. Agents are made per
    episode and only run their networks (eval mode, inference only), so they share them:
    building and loading one costs 10-100 ms."""
    if key not in _shared:
        _shared[key] = build()
    return _shared[key]


def load_network(make: Callable[[], nn.Module], checkpoint: Path | None, what: str) -> nn.Module:
    """The network ``make`` builds, with the weights of ``checkpoint`` (a network.pt), in
    eval mode, shared in this process (`shared`); ``what`` names the config key that gives
    the file, for the error when it is None."""
    if checkpoint is None:
        raise ValueError(f"{what} is needed (a network.pt from nrns train fit)")

    def build() -> nn.Module:
        network = make()
        network.load_state_dict(torch.load(checkpoint, map_location="cpu", weights_only=True))
        return network.eval()

    return shared((make, file_version(checkpoint)), build)
