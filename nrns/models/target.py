"""G_T, the target network: from the current and the goal image features, whether the goal
is in sight (switch), and its distance and bearing.

512-512 ReLU on each input, Hadamard product, 512-256 ReLU, dropout 0.25, three heads;
smooth-L1 on distance and bearing (positive pairs only), BCE on the switch; Xavier init.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F
from torchmetrics.classification import BinaryAccuracy, BinaryAUROC, BinaryPrecision, BinaryRecall

from nrns.models.staged import StagedModule


class TargetNetwork(nn.Module):
    """Outputs a dict: ``distance`` (m), ``bearing`` (rad), ``switch_logit``."""

    def __init__(self, feature_dim: int = 512, dropout: float = 0.25):
        super().__init__()
        self.init_args = {"feature_dim": feature_dim, "dropout": dropout}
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


DISTANCE_BANDS = ((0.0, 1.0), (1.0, 2.25), (2.25, 3.5))  # metres: the sight rule's tiers
CLOSE_NEGATIVE_BAND = (2.0, 4.0)  # metres: in view and near, yet not in sight


class TargetModule(StagedModule):
    """Trains a `TargetNetwork`.

    Validation logs, beside the loss: the switch's accuracy and AUC; at ``threshold`` its
    precision, recall and ``switch_fpr_2_4m``, the share of goals in view 2-4 m away but not
    in sight (another heading, no straight walk) that fire, where an agent stops short;
    the distance head's error on goals in sight by band of true distance, and the bearing's.

    Args:
        network: the plain network (default: the paper's).
        lr: Adam learning rate.
        weight_decay: Adam weight decay.
        threshold: switch probability the diagnostics count as firing (the agent's
            ``switch_threshold``).
        max_fpr: the ``switch_fpr_2_4m`` an exported epoch should meet: ``val/selection``,
            which picks the exported epoch, is the AUC, less 1 where the epoch misses it
            (that rate moves by several points from one epoch to the next).
    """

    monitor = ("val/selection", "max")

    def __init__(
        self,
        network: TargetNetwork | None = None,
        lr: float = 1e-4,
        weight_decay: float = 0.0,
        threshold: float = 0.5,
        max_fpr: float = 0.10,
    ):
        super().__init__()
        self.save_hyperparameters(ignore=["network"])
        self.network = network if network is not None else TargetNetwork()
        self.lr = lr
        self.weight_decay = weight_decay
        self.threshold = threshold
        self.max_fpr = max_fpr
        self.close_negatives = torch.zeros(2)  # (fired, all) this validation epoch
        metrics = (
            ("acc", lambda: BinaryAccuracy(threshold=threshold)),
            ("auc", BinaryAUROC),
            ("precision", lambda: BinaryPrecision(threshold=threshold)),
            ("recall", lambda: BinaryRecall(threshold=threshold)),
        )
        self.switch_metrics = nn.ModuleDict(
            {f"{stage}_{name}": metric() for stage in ("val", "test") for name, metric in metrics}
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
            self._diagnostics(out, batch, stage)
        return loss

    def _diagnostics(self, out, batch, stage: str) -> None:
        switch, distance = batch["switch"], batch["distance"]
        positive = switch > 0.5
        probability = torch.sigmoid(out["switch_logit"])
        for name in ("acc", "auc", "precision", "recall"):
            metric = self.switch_metrics[f"{stage}_{name}"]
            metric(probability, switch.long())
            self.log(f"{stage}/switch_{name}", metric, batch_size=len(switch), prog_bar=name == "acc")

        def log_mean(name, values, mask):
            if mask.any():  # weighted by the count: the epoch's value is over all such pairs
                self.log(f"{stage}/{name}", values[mask].float().mean(), batch_size=int(mask.sum()), sync_dist=True)

        low, high = CLOSE_NEGATIVE_BAND
        close_negative = ~positive & batch["in_view"] & (distance >= low) & (distance <= high)
        log_mean("switch_fpr_2_4m", probability >= self.threshold, close_negative)
        if stage == "val":
            fired = (probability >= self.threshold)[close_negative].sum().item()
            self.close_negatives += torch.tensor([fired, close_negative.sum().item()])
        error = (out["distance"] - distance).abs()
        log_mean("distance_error_m", error, positive)
        for low, high in DISTANCE_BANDS:
            log_mean(f"distance_error_m_{low:g}-{high:g}", error, positive & (distance >= low) & (distance < high))
        log_mean("bearing_error_deg", torch.rad2deg((out["bearing"] - batch["bearing"]).abs()), positive)

    def predict_step(self, batch, batch_idx):
        out = self.network(batch["current"], batch["goal"])
        return {"switch": torch.sigmoid(out["switch_logit"]), "distance": out["distance"], "bearing": out["bearing"]}

    def on_validation_epoch_start(self) -> None:
        self.close_negatives.zero_()

    def on_validation_epoch_end(self) -> None:
        """Log ``val/selection`` from the epoch's AUC metric (its state is still whole here:
        Lightning resets it after this hook) and the close negatives counted."""
        auc = self.switch_metrics["val_auc"]
        if auc.update_count == 0:
            return
        fired, negatives = self.close_negatives.tolist()
        fpr = fired / negatives if negatives else 0.0
        self.log("val/selection", selection_score(float(auc.compute()), fpr, self.max_fpr))


def selection_score(auc: float, fpr: float, max_fpr: float) -> float:
    """What picks G_T's exported epoch: the switch AUC, less 1 where the false-positive rate
    on in-view 2-4 m negatives is above ``max_fpr`` (any epoch that meets it beats all
    that do not)."""
    return auc - (1.0 if fpr > max_fpr else 0.0)
