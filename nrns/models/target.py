"""G_T, the target network: from the current and the goal image features, whether the goal
is in sight (switch), and its distance and bearing.

512-512 ReLU on each input, Hadamard product, 512-256 ReLU, dropout 0.25, three heads;
smooth-L1 on distance and bearing (positive pairs only), BCE on the switch; Xavier init.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F
from torchmetrics.classification import BinaryAccuracy, BinaryAUROC

from nrns.models.staged import StagedModule


class TargetNetwork(nn.Module):
    """Outputs a dict: ``distance`` (m), ``bearing`` (rad), ``switch_logit``."""

    def __init__(self, feature_dim: int = 512, dropout: float = 0.25):
        super().__init__()
        self.current = nn.Sequential(nn.Linear(feature_dim, 512), nn.ReLU())
        self.goal = nn.Sequential(nn.Linear(feature_dim, 512), nn.ReLU())
        self.joint = nn.Sequential(nn.Linear(512, 256), nn.ReLU(), nn.Dropout(dropout))
        self.distance = nn.Linear(256, 1)
        self.bearing = nn.Linear(256, 1)
        self.switch = nn.Linear(256, 1)
        for module in self.modules():
            if isinstance(module, nn.Linear):
                nn.init.xavier_uniform_(module.weight)
                nn.init.zeros_(module.bias)

    def forward(self, current: torch.Tensor, goal: torch.Tensor) -> dict[str, torch.Tensor]:
        h = self.joint(self.current(current) * self.goal(goal))
        return {
            "distance": self.distance(h).squeeze(1),
            "bearing": self.bearing(h).squeeze(1),
            "switch_logit": self.switch(h).squeeze(1),
        }


class TargetModule(StagedModule):
    """Trains a `TargetNetwork`.

    Args:
        network: the plain network (default: the paper's).
        lr: Adam learning rate.
    """

    monitor = ("val/switch_auc", "max")

    def __init__(self, network: TargetNetwork | None = None, lr: float = 1e-4):
        super().__init__()
        self.save_hyperparameters(ignore=["network"])
        self.network = network if network is not None else TargetNetwork()
        self.lr = lr
        self.switch_metrics = nn.ModuleDict(
            {
                f"{stage}_{name}": metric()
                for stage in ("val", "test")
                for name, metric in (("acc", BinaryAccuracy), ("auc", BinaryAUROC))
            }
        )

    def _step(self, batch, stage: str):
        out = self.network(batch["current"], batch["goal"])
        switch = batch["switch"]
        positive = switch > 0.5
        loss = F.binary_cross_entropy_with_logits(out["switch_logit"], switch)
        if positive.any():
            loss = loss + F.smooth_l1_loss(out["distance"][positive], batch["distance"][positive])
            loss = loss + F.smooth_l1_loss(out["bearing"][positive], batch["bearing"][positive])
        size = len(switch)
        self.log(f"{stage}/loss", loss, batch_size=size, prog_bar=stage == "train", sync_dist=stage != "train")
        if stage != "train":
            probability = torch.sigmoid(out["switch_logit"])
            for name in ("acc", "auc"):
                metric = self.switch_metrics[f"{stage}_{name}"]
                metric(probability, switch.long())
                self.log(f"{stage}/switch_{name}", metric, batch_size=size, prog_bar=name == "acc")
            if positive.any():
                self.log(
                    f"{stage}/distance_error_m",
                    (out["distance"] - batch["distance"]).abs()[positive].mean(),
                    batch_size=size,
                    sync_dist=True,
                )
                self.log(
                    f"{stage}/bearing_error_deg",
                    torch.rad2deg((out["bearing"] - batch["bearing"]).abs()[positive]).mean(),
                    batch_size=size,
                    sync_dist=True,
                )
        return loss

    def predict_step(self, batch, batch_idx):
        out = self.network(batch["current"], batch["goal"])
        return {"switch": torch.sigmoid(out["switch_logit"]), "distance": out["distance"], "bearing": out["bearing"]}
