"""The part every thin LightningModule here shares: one ``_step(batch, stage)`` serves
training, validation and test, and Adam at ``self.lr`` (with ``self.weight_decay``) optimises all
parameters."""

from __future__ import annotations

import lightning as L
import torch


class StagedModule(L.LightningModule):
    lr: float
    weight_decay: float = 0.0

    def _step(self, batch, stage: str):
        raise NotImplementedError(f"{type(self).__name__} must define _step(batch, stage)")

    def training_step(self, batch, batch_idx):
        return self._step(batch, "train")

    def validation_step(self, batch, batch_idx):
        self._step(batch, "val")

    def test_step(self, batch, batch_idx):
        self._step(batch, "test")

    def configure_optimizers(self):
        return torch.optim.Adam(self.parameters(), lr=self.lr, weight_decay=self.weight_decay)
