"""The behaviour-cloning baseline agents: a network trained on passive videos
(`nrns.models.behavior`, `conf/train/bc.yaml`, `conf/train/bc_map.yaml`) acting from the
current and the goal image, and, for BC w/ ResNet + Metric Map, the metric map of its depth
images; no topological map. It stops when the network says STOP."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import torch

from nrns.agent.metric_map import RecentMap
from nrns.agent.modules import GroundTruth
from nrns.agent.spec import AgentSpec
from nrns.agent.trace import StepTrace
from nrns.models.behavior import BehaviorCloningNetwork, MetricMapBCNetwork
from nrns.models.checkpoints import load_network
from nrns.models.encoder import EpisodeFeatures
from nrns.models.encoder_config import AgentEncoderConfig
from nrns.sim.config import AgentConfig, CameraConfig
from nrns.sim.protocol import Action, Observation


class BCAgentSpec(AgentSpec):
    """The BC w/ ResNet + GRU baseline.

    Args:
        checkpoint: network.pt of a trained BC network (conf/train/bc.yaml).
        encoder: the image encoder it was trained with.
    """

    network_class = BehaviorCloningNetwork
    name = "BC w/ ResNet + GRU"

    def __init__(self, checkpoint: Optional[Path] = None, encoder: AgentEncoderConfig = AgentEncoderConfig()):
        self.checkpoint = checkpoint
        self.encoder = encoder

    @property
    def label(self) -> str:
        return f"{self.name} ({self.checkpoint})"

    @property
    def encodes_every_frame(self) -> bool:
        return True

    def checkpoints(self) -> dict[str, Path | None]:
        return {"checkpoint": self.checkpoint}

    def network(self, key: str = "agent.checkpoint") -> torch.nn.Module:
        return load_network(self.network_class, self.checkpoint, key)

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
        network = self.network()
        recent = (
            None if network.map_config is None else RecentMap(network.map_config, camera.hfov_deg, camera.sensor_height)
        )
        return BehaviorCloningAgent(network, self.encoder, recent)


class BCMapAgentSpec(BCAgentSpec):
    """The BC w/ ResNet + Metric Map baseline.

    Args:
        checkpoint: network.pt of a trained BC network with a metric map (conf/train/bc_map.yaml).
        encoder: the image encoder it was trained with.
    """

    network_class = MetricMapBCNetwork
    name = "BC w/ ResNet + Metric Map"


class BehaviorCloningAgent:
    def __init__(self, network: torch.nn.Module, encoder: AgentEncoderConfig, recent: RecentMap | None = None):
        self.network = network
        self.features = EpisodeFeatures(encoder, encoder.runtime)
        self.recent = recent
        self.goal = None
        self.hidden = None

    def reset(self, goal_image: np.ndarray) -> None:
        self.features.clear()
        self.goal = self.features(goal_image)
        self.hidden = None
        if self.recent is not None:
            self.recent.frames.clear()

    def act(self, observation: Observation) -> StepTrace:
        maps = None
        if self.recent is not None:
            self.recent.add(observation.odometry, observation.depth)
            maps = torch.from_numpy(self.recent.grid(observation.odometry))[None, None]
        with torch.inference_mode():
            logits, self.hidden = self.network(self.features(observation.rgb)[:, None], self.goal, maps, self.hidden)
        action = Action(int(logits[0, -1].argmax()))
        lines = (
            [f"the BC network chose stop (p = {float(logits[0, -1].softmax(0)[action]):.2f})"]
            if action == Action.STOP
            else []
        )
        return StepTrace(action, lines)
