"""Plain network files: a network's state dict on CPU, written atomically, and read back
into a fresh network with a clear error when the file is missing."""

from __future__ import annotations

import io
from pathlib import Path

import torch
from torch import nn

from nrns.runinfo import atomic_write_bytes


def save_state_dict(module: nn.Module, path: Path) -> None:
    buffer = io.BytesIO()
    torch.save({k: v.detach().cpu() for k, v in module.state_dict().items()}, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def load_network(network: nn.Module, checkpoint: Path | None, what: str) -> nn.Module:
    """``network`` with the weights of ``checkpoint`` (a network.pt), in eval mode;
    ``what`` names the config key that gives the file, for the error when it is None."""
    if checkpoint is None:
        raise ValueError(f"{what} is needed (a network.pt from nrns train fit)")
    network.load_state_dict(torch.load(checkpoint, map_location="cpu", weights_only=True))
    return network.eval()
