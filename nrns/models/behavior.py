"""The BC w/ ResNet + GRU baseline of the paper: behaviour cloning of the passive videos'
own actions, conditioned on a goal image.

Per step the (frozen) ResNet18 feature of the current frame and that of the goal frame are
joined by a 1024-512 ReLU layer, a GRU (hidden 512) carries the history, and a linear head
gives logits over the four actions (STOP, FORWARD, TURN_LEFT, TURN_RIGHT). Cross-entropy on
every valid step of a sequence; the sequence's last step is STOP (the goal is its frame).
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from nrns.models.staged import StagedModule

ACTIONS = 4


class BehaviorCloningNetwork(nn.Module):
    """``forward(current (B, T, F), goal (B, F), hidden)`` -> logits (B, T, 4), hidden."""

    def __init__(self, feature_dim: int = 512, hidden_dim: int = 512):
        super().__init__()
        self.init_args = {"feature_dim": feature_dim, "hidden_dim": hidden_dim}
        self.joint = nn.Sequential(nn.Linear(2 * feature_dim, hidden_dim), nn.ReLU())
        self.gru = nn.GRU(hidden_dim, hidden_dim, batch_first=True)
        self.head = nn.Linear(hidden_dim, ACTIONS)

    def forward(
        self, current: torch.Tensor, goal: torch.Tensor, hidden: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        goal = goal[:, None, :].expand(-1, current.shape[1], -1)
        out, hidden = self.gru(self.joint(torch.cat([current, goal], dim=-1)), hidden)
        return self.head(out), hidden


class BehaviorCloningModule(StagedModule):
    """Trains a `BehaviorCloningNetwork` on sequences from `BehaviorData`.

    Args:
        network: the plain network (default: ResNet18 features, GRU 512).
        lr: Adam learning rate.
    """

    monitor = ("val/accuracy", "max")

    def __init__(self, network: BehaviorCloningNetwork | None = None, lr: float = 1e-4):
        super().__init__()
        self.save_hyperparameters(ignore=["network"])
        self.network = network if network is not None else BehaviorCloningNetwork()
        self.lr = lr

    def _step(self, batch, stage: str):
        logits, _ = self.network(batch["current"], batch["goal"])
        valid = batch["mask"]
        loss = F.cross_entropy(logits[valid], batch["action"][valid])
        size = int(valid.sum())
        self.log(f"{stage}/loss", loss, batch_size=size, prog_bar=stage == "train", sync_dist=stage != "train")
        if stage != "train":
            chosen = logits.argmax(-1)
            self.log(
                f"{stage}/accuracy",
                (chosen == batch["action"])[valid].float().mean(),
                batch_size=size,
                prog_bar=True,
                sync_dist=True,
            )
            stops = valid & (batch["action"] == 0)
            if stops.any():
                self.log(
                    f"{stage}/stop_recall",
                    (chosen == 0)[stops].float().mean(),
                    batch_size=int(stops.sum()),
                    sync_dist=True,
                )
        return loss

    def predict_step(self, batch, batch_idx):
        logits, _ = self.network(batch["current"], batch["goal"])
        return {"action": logits.argmax(-1), "mask": batch["mask"]}
