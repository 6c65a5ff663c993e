"""The paper's behaviour-cloning baselines: cloning the passive videos' own actions,
conditioned on a goal image.

- BC w/ ResNet + GRU: per step the (frozen) ResNet18 feature of the current frame and that
  of the goal frame are joined by a 1024-512 ReLU layer, a GRU (hidden 512) carries the
  history, and a linear head gives logits over the four actions (STOP, FORWARD, TURN_LEFT,
  TURN_RIGHT).
- BC w/ ResNet + Metric Map: no recurrence; the metric map built from depth
  (`nrns.agent.metric_map`) is encoded by a linear layer, joined with the two features and
  passed through an MLP to the same logits.

Both are trained with cross-entropy on every valid step of a sequence; the sequence's last
step is STOP (the goal is its frame). Both networks take ``(current (B, T, F), goal (B, F),
maps (B, T, 2, S, S) or None, hidden)`` and return ``(logits (B, T, 4), hidden)``.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn
from torch.nn import functional as F

from nrns.agent.metric_map import CHANNELS, MetricMapConfig
from nrns.errors import ConfigError
from nrns.models.staged import StagedModule

ACTIONS = 4


class BehaviorCloningNetwork(nn.Module):
    """BC w/ ResNet + GRU (no map: ``maps`` must be None)."""

    map_config = None

    def __init__(self, feature_dim: int = 512, hidden_dim: int = 512):
        super().__init__()
        self.init_args = {"feature_dim": feature_dim, "hidden_dim": hidden_dim}
        self.joint = nn.Sequential(nn.Linear(2 * feature_dim, hidden_dim), nn.ReLU())
        self.gru = nn.GRU(hidden_dim, hidden_dim, batch_first=True)
        self.head = nn.Linear(hidden_dim, ACTIONS)

    def forward(
        self,
        current: torch.Tensor,
        goal: torch.Tensor,
        maps: torch.Tensor | None = None,
        hidden: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        goal = goal[:, None, :].expand(-1, current.shape[1], -1)
        out, hidden = self.gru(self.joint(torch.cat([current, goal], dim=-1)), hidden)
        return self.head(out), hidden


class MetricMapBCNetwork(nn.Module):
    """BC w/ ResNet + Metric Map: the map's linear encoding (``map_dim``, ReLU) joined with
    the current and goal features, then an MLP (``hidden_dim``, ReLU) to the logits. The map
    it was trained on is part of its init arguments, so the agent builds the same one."""

    def __init__(
        self,
        feature_dim: int = 512,
        hidden_dim: int = 512,
        map_dim: int = 256,
        metric_map: MetricMapConfig | dict = MetricMapConfig(),
    ):
        super().__init__()
        self.map_config = metric_map if isinstance(metric_map, MetricMapConfig) else MetricMapConfig(**metric_map)
        self.init_args = {
            "feature_dim": feature_dim,
            "hidden_dim": hidden_dim,
            "map_dim": map_dim,
            "metric_map": dataclasses.asdict(self.map_config),
        }
        cells = CHANNELS * self.map_config.size**2
        self.map_encoder = nn.Sequential(nn.Flatten(-3), nn.Linear(cells, map_dim), nn.ReLU())
        self.mlp = nn.Sequential(
            nn.Linear(2 * feature_dim + map_dim, hidden_dim), nn.ReLU(), nn.Linear(hidden_dim, ACTIONS)
        )

    def forward(
        self, current: torch.Tensor, goal: torch.Tensor, maps: torch.Tensor, hidden: None = None
    ) -> tuple[torch.Tensor, None]:
        goal = goal[:, None, :].expand(-1, current.shape[1], -1)
        return self.mlp(torch.cat([current, goal, self.map_encoder(maps.float())], dim=-1)), None


class BehaviorCloningModule(StagedModule):
    """Trains a BC network on sequences from `BehaviorData` (with its ``metric_map`` set
    to the network's for `MetricMapBCNetwork`).

    Args:
        network: the plain network: `BehaviorCloningNetwork` (the default: ResNet18
            features, GRU 512) or `MetricMapBCNetwork`.
        lr: Adam learning rate.
    """

    monitor = ("val/accuracy", "max")

    def __init__(self, network: nn.Module | None = None, lr: float = 1e-4):
        super().__init__()
        self.save_hyperparameters(ignore=["network"])
        self.network = network if network is not None else BehaviorCloningNetwork()
        self.lr = lr

    def on_fit_start(self) -> None:
        data = getattr(self.trainer.datamodule, "metric_map", None)
        if data != self.network.map_config:
            raise ConfigError(
                f"data.init_args.metric_map ({data}) must be the network's metric_map ({self.network.map_config}): "
                "the maps it trains on are the maps the agent builds"
            )
        super().on_fit_start()

    def _step(self, batch, stage: str):
        logits, _ = self.network(batch["current"], batch["goal"], batch.get("map"))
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
        logits, _ = self.network(batch["current"], batch["goal"], batch.get("map"))
        return {"action": logits.argmax(-1), "mask": batch["mask"]}
