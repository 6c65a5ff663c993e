"""The BC w/ ResNet + GRU baseline agent: a behaviour-cloning network trained on passive
videos (`nrns.models.behavior`, `conf/train/bc.yaml`) acting from the current and the goal
image alone, with no map. It stops when the network says STOP."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import torch

from nrns.agent.modules import GroundTruth
from nrns.agent.spec import AgentSpec
from nrns.agent.trace import StepTrace
from nrns.models.behavior import BehaviorCloningNetwork
from nrns.models.checkpoints import load_network
from nrns.models.encoder import EncoderConfig, encode_frame
from nrns.sim.config import AgentConfig, CameraConfig
from nrns.sim.protocol import Action, Observation


class BCAgentSpec(AgentSpec):
    """The BC w/ ResNet + GRU baseline.

    Args:
        checkpoint: network.pt of a trained BC network (conf/train/bc.yaml).
        encoder: the image encoder it was trained with.
    """

    def __init__(self, checkpoint: Optional[Path] = None, encoder: EncoderConfig = EncoderConfig()):
        self.checkpoint = checkpoint
        self.encoder = encoder

    @property
    def label(self) -> str:
        return f"BC w/ ResNet + GRU ({self.checkpoint})"

    def checkpoints(self) -> dict[str, Path | None]:
        return {"checkpoint": self.checkpoint}

    def network(self, key: str = "agent.checkpoint") -> BehaviorCloningNetwork:
        return load_network(BehaviorCloningNetwork, self.checkpoint, key)

    def check(self, key: str = "agent", module_keys: dict[str, str] | None = None) -> None:
        self.network(f"{key}.checkpoint")
        super().check(key)

    def make(
        self,
        camera: CameraConfig,
        body: AgentConfig,
        truth: GroundTruth | None = None,
        seed: int = 0,
        max_steps: int | None = None,
    ) -> "BehaviorCloningAgent":
        return BehaviorCloningAgent(self.network(), self.encoder)


class BehaviorCloningAgent:
    def __init__(self, network: BehaviorCloningNetwork, encoder: EncoderConfig):
        self.network = network
        self.encoder = encoder
        self.goal = None
        self.hidden = None

    def reset(self, goal_image: np.ndarray) -> None:
        self.goal = encode_frame(self.encoder, goal_image)
        self.hidden = None

    def act(self, observation: Observation) -> StepTrace:
        with torch.inference_mode():
            logits, self.hidden = self.network(
                encode_frame(self.encoder, observation.rgb)[:, None], self.goal, self.hidden
            )
        action = Action(int(logits[0, -1].argmax()))
        lines = (
            [f"the BC network chose stop (p = {float(logits[0, -1].softmax(0)[action]):.2f})"]
            if action == Action.STOP
            else []
        )
        return StepTrace(action, lines)
