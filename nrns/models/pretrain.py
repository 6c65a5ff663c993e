"""Self-supervised encoder pretraining on passive frames only.

Pose-contrastive learning: two frames of the same video whose odometry poses are close
(within ``max_distance`` metres and ``max_heading_deg`` degrees) are a positive pair; the
other pairs of the batch are negatives (InfoNCE, symmetric), except those of the same video
that are not at least ``negative_distance`` metres or ``negative_heading_deg`` degrees away
(the same place seen again is no negative). Batches drawn within one scene
(`FramePairData.batches`) make the negatives other places of the same scene. Odometry is all it needs, so
it runs on any passive video, RealEstate10K included (pairs:
`nrns.data.datamodules.FramePairData`). The encoder is exported as ``checkpoints/network.pt``
(a `ResNetEncoder`: its ResNet18 trunk's weights under ``trunk.``) that
`EncoderConfig.checkpoint` loads.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
from torch import nn
from torch.nn import functional as F

from nrns.errors import CheckpointError, ConfigError
from nrns.models.checkpoints import load_state_dict, read_state_dict
from nrns.models.encoder import ResNetEncoder
from nrns.models.encoder_config import FEATURE_DIM
from nrns.models.staged import StagedModule


def augment(rgb: torch.Tensor) -> torch.Tensor:
    """Photometric jitter of uint8 frames (B, H, W, 3): brightness, contrast, colour balance,
    drawn on the frames' own device."""
    x = rgb.float()
    batch = x.shape[0]
    brightness = torch.empty(batch, 1, 1, 1, device=x.device).uniform_(-25, 25)
    contrast = torch.empty(batch, 1, 1, 1, device=x.device).uniform_(0.7, 1.3)
    balance = torch.empty(batch, 1, 1, 3, device=x.device).uniform_(0.9, 1.1)
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = ((x - mean) * contrast + mean + brightness) * balance
    return x.clamp(0, 255).to(torch.uint8)


class ContrastivePretraining(StagedModule):
    """Trains a `ResNetEncoder` (``network``) with a projection head by symmetric InfoNCE.

    Args:
        network: the encoder (default: ResNet18 at 96x128 input).
        projection_dim: output size of the projection head.
        temperature: InfoNCE temperature.
        lr: Adam learning rate.
        negative_distance: metres apart (odometry, same video) from which another pair is
            a negative.
        negative_heading_deg: degrees apart in heading from which another pair is a
            negative.
        distance_weight: weight of a graded term beside InfoNCE (0: off): for each pair, the
            batch's other pairs of its video, whose likeness should fall with their odometry
            distance (soft targets ``softmax(-distance / distance_scale)``), so that features
            tell near from far beyond the same place, which G_D's goal needs. Batches drawn
            within one scene (`FramePairData.batches: scene`) hold several pairs per video.
        distance_scale: metres over which the graded targets fall by e.
        pose_weight: weight of a relative-pose term beside InfoNCE (0: off): from the features
            of each pair's first frame and of a third frame of its video nearby
            (`FramePairData.pose_range`), a head regresses where the third stands and faces in
            the first's frame (ahead and left over ``pose_scale``, and the turn's sine and
            cosine; smooth L1), so that features carry where a view is from another, which
            G_D needs of the goal image and does not get from same-place recognition.
        pose_scale: metres the positions are divided by in the pose term.
        init_checkpoint: a training checkpoint of this module (``.ckpt``) whose weights,
            encoder and projection head, and Adam's state the fit starts from, at this run's
            input size: FixRes, a short fine-tune at the size the agent runs the encoder at
            after pretraining at a smaller, cheaper one (docs/learning.md). A fresh fit, not
            a resume: its own epochs alone decide which is exported. Adam's moments carry
            over because a fresh Adam's first steps move every weight by about ``lr``: the
            epoch at 96x128 reached a val pair accuracy of 0.722 without them, 0.751 with
            them and 0.774 resumed (704 pairs; docs/results.md, twenty-seventh pass).
    """

    monitor = ("val/pair_acc", "max")

    def __init__(
        self,
        network: ResNetEncoder | None = None,
        projection_dim: int = 128,
        temperature: float = 0.1,
        lr: float = 3e-4,
        negative_distance: float = 2.0,
        negative_heading_deg: float = 45.0,
        distance_weight: float = 0.0,
        distance_scale: float = 1.0,
        pose_weight: float = 0.0,
        pose_scale: float = 3.0,
        init_checkpoint: Path | None = None,
    ):
        super().__init__()
        self.save_hyperparameters(ignore=["network", "init_checkpoint"])
        self.network = network if network is not None else ResNetEncoder()
        self.projection = nn.Sequential(nn.Linear(FEATURE_DIM, 512), nn.ReLU(), nn.Linear(512, projection_dim))
        self.temperature = temperature
        self.lr = lr
        self.negative_distance = negative_distance
        self.negative_heading = math.radians(negative_heading_deg)
        self.distance_weight = distance_weight
        self.distance_scale = distance_scale
        self.pose_weight, self.pose_scale = pose_weight, pose_scale
        self.pose_head = (
            nn.Sequential(nn.Linear(3 * FEATURE_DIM, 256), nn.ReLU(), nn.Linear(256, 4)) if pose_weight else None
        )
        self.init_optimizer = None
        if init_checkpoint is not None:
            key = "model.init_args.init_checkpoint"
            load_state_dict(self, read_state_dict(init_checkpoint, key), init_checkpoint, key)
            states = torch.load(init_checkpoint, map_location="cpu", weights_only=True).get("optimizer_states")
            if not states:
                raise CheckpointError(
                    f"{init_checkpoint}: no optimizer state; expected a .ckpt of nrns train fit ({key})"
                )
            self.init_optimizer = states[0]

    def configure_optimizers(self):
        optimizer = super().configure_optimizers()
        if self.init_optimizer is not None:
            optimizer.load_state_dict(self.init_optimizer)
        return optimizer

    def same_place(self, places: torch.Tensor) -> torch.Tensor:
        """(B, B) whether pairs i and j (places: video, x, y, heading) are of one video
        and neither ``negative_distance`` nor ``negative_heading_deg`` apart; not the
        diagonal."""
        video, xy, heading = places[:, 0], places[:, 1:3], places[:, 3]
        turn = torch.remainder(heading[:, None] - heading[None] + math.pi, 2 * math.pi) - math.pi
        near = (torch.cdist(xy, xy) < self.negative_distance) & (turn.abs() < self.negative_heading)
        same = (video[:, None] == video[None]) & near
        return same & ~torch.eye(len(places), dtype=torch.bool, device=places.device)

    def graded_loss(self, similarity: torch.Tensor, places: torch.Tensor) -> torch.Tensor:
        """Cross-entropy of each pair's likeness (``similarity``, (B, B): its first frame
        against every pair's second) over the other pairs of its video, against targets that
        fall with the odometry distance; pairs alone in the batch with their video add nothing."""
        video, xy = places[:, 0], places[:, 1:3]
        same_video = video[:, None] == video[None]
        rows = same_video.sum(dim=1) > 1
        if not rows.any():
            return similarity.new_zeros(())
        targets = (-torch.cdist(xy, xy) / self.distance_scale).masked_fill(~same_video, float("-inf")).softmax(dim=1)
        log_likeness = (similarity / self.temperature).masked_fill(~same_video, float("-inf")).log_softmax(dim=1)
        per_row = -(targets * log_likeness.masked_fill(~same_video, 0.0)).sum(dim=1)
        return per_row[rows].mean()

    def pose_loss(self, first: torch.Tensor, third: torch.Tensor, relative: torch.Tensor, stage: str) -> torch.Tensor:
        """The relative-pose term: smooth L1 of the head's (ahead, left) over ``pose_scale``
        and (sin, cos) of the turn from features ``first`` and ``third`` against
        ``relative`` (ahead, left, turn); logs the position error in metres."""
        predicted = self.pose_head(torch.cat([first, third, first * third], dim=1))
        turn = relative[:, 2]
        target = torch.stack([*(relative[:, :2] / self.pose_scale).T, turn.sin(), turn.cos()], dim=1)
        error = ((predicted[:, :2] - target[:, :2]) * self.pose_scale).norm(dim=1).mean()
        self.log(f"{stage}/pose_error_m", error, sync_dist=stage != "train", batch_size=len(first))
        return F.smooth_l1_loss(predicted, target)

    def _step(self, batch, stage: str):
        first, second, places, *posed = batch
        if bool(posed) != bool(self.pose_weight):
            raise ConfigError(
                "model.init_args.pose_weight and data.init_args.pose_range go together: got pose_weight "
                f"{self.pose_weight} with {'' if posed else 'no '}third frames (pose_range 0 is off)"
            )
        frames = [first, second, *posed[:1]]
        if stage == "train":
            frames = [augment(f) for f in frames]
        features = self.network(torch.cat(frames))
        z = F.normalize(self.projection(features[: 2 * len(first)]), dim=1)
        za, zb = z.chunk(2)
        logits = (za @ zb.T / self.temperature).masked_fill(self.same_place(places), float("-inf"))
        labels = torch.arange(len(za), device=z.device)
        loss = (F.cross_entropy(logits, labels) + F.cross_entropy(logits.T, labels)) / 2
        if self.distance_weight:
            graded = self.graded_loss(za @ zb.T, places)
            self.log(f"{stage}/graded_loss", graded, sync_dist=stage != "train", batch_size=len(za))
            loss = loss + self.distance_weight * graded
        if posed:
            pose = self.pose_loss(features[: len(first)], features[2 * len(first) :], posed[1], stage)
            self.log(f"{stage}/pose_loss", pose, sync_dist=stage != "train", batch_size=len(za))
            loss = loss + self.pose_weight * pose
        accuracy = (logits.argmax(dim=1) == labels).float().mean()
        self.log(f"{stage}/loss", loss, prog_bar=True, sync_dist=stage != "train", batch_size=len(za))
        self.log(
            f"{stage}/pair_acc", accuracy, prog_bar=stage != "train", sync_dist=stage != "train", batch_size=len(za)
        )
        return loss
