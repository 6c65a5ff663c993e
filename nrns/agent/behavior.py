"""The BC w/ ResNet + GRU baseline agent: a behaviour-cloning network trained on passive
videos (`nrns.models.behavior`, `conf/train/bc.yaml`) acting from the current and the goal
image alone, with no map. It stops when the network says STOP."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from nrns.models.behavior import BehaviorCloningNetwork
from nrns.models.checkpoints import load_network
from nrns.models.encoder import EncoderConfig, encode_frame
from nrns.sim.protocol import Action, Observation


class BehaviorCloningAgent:
    def __init__(self, checkpoint: Path | None, encoder: EncoderConfig):
        self.network = load_network(BehaviorCloningNetwork, checkpoint, "the BC agent needs agent.bc_checkpoint (conf/train/bc.yaml)")
        self.encoder = encoder
        self.goal = None
        self.hidden = None
        self.log: list[str] = []

    def reset(self, goal_image: np.ndarray) -> None:
        self.goal = encode_frame(self.encoder, goal_image)
        self.hidden = None
        self.log = []

    def act(self, observation: Observation) -> Action:
        with torch.inference_mode():
            logits, self.hidden = self.network(encode_frame(self.encoder, observation.rgb)[:, None], self.goal, self.hidden)
        action = Action(int(logits[0, -1].argmax()))
        if action == Action.STOP:
            self.log.append(f"the BC network chose stop (p = {float(logits[0, -1].softmax(0)[action]):.2f})")
        return action
