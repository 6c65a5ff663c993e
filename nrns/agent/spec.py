"""The agent interface the evaluator runs, and the base of the agents' configs.

An agent has two methods, `Agent.reset` and `Agent.act`; ``act`` returns the action with
its `StepTrace`. Each kind of agent has its own config class, chosen in the evaluation
config with ``class_path`` (`nrns.agent.nrns_agent.NRNSAgentSpec` for NRNS and its oracle
variants, `nrns.agent.behavior.BCAgentSpec` for the behaviour-cloning baseline); the config
makes the agent for one episode.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from nrns.agent.modules import GroundTruth
from nrns.agent.trace import StepTrace
from nrns.config import Configurable
from nrns.models.encoder_config import ONNX_RUNTIMES, AgentEncoderConfig
from nrns.sim.config import AgentConfig, CameraConfig
from nrns.sim.protocol import Observation


class Agent(Protocol):
    """What the evaluator runs: NRNS, its oracle variants and the baselines alike."""

    def reset(self, goal_image: np.ndarray) -> None:
        """Start an episode whose goal is the place ``goal_image`` (RGB) was taken from."""

    def act(self, observation: Observation) -> StepTrace:
        """The next action, with what the agent did and decided on this step."""


class AgentSpec(Configurable):
    """An agent's config. ``encoder`` is the image encoder its networks were trained with."""

    encoder: AgentEncoderConfig

    @property
    def label(self) -> str:
        """The agent in a results table."""
        raise NotImplementedError

    @property
    def needs_truth(self) -> bool:
        """Whether the agent has oracles (it then gets the episode's `GroundTruth`)."""
        return False

    @property
    def needs_features(self) -> bool:
        """Whether any of its networks reads image features (else it skips the encoder)."""
        return True

    @property
    def encodes_every_frame(self) -> bool:
        """Whether its agents encode each new frame they see at each step, first thing in
        `Agent.act`, through their ``features`` (`nrns.models.encoder.EpisodeFeatures`): the
        evaluator then runs several episodes side by side and encodes their frames in one
        batch (`nrns.eval.runner.run_lockstep`)."""
        return False

    def checkpoints(self) -> dict[str, Path | None]:
        """Every checkpoint the agent reads, by its config key below ``agent``."""
        raise NotImplementedError

    def check(self, key: str = "agent", module_keys: dict[str, str] | None = None) -> None:
        """Read every file the agent needs (its checkpoints, the encoder's), so that a bad
        one is found before any episode runs; errors name the config key under ``key``
        (or, for a module, ``module_keys[module]`` where given)."""
        from nrns.models.encoder import inference_encoder, onnx_trunk

        if self.needs_features:
            inference_encoder(self.encoder, f"{key}.encoder.checkpoint")
            if self.encoder.runtime in ONNX_RUNTIMES:
                onnx_trunk(self.encoder, f"{key}.encoder.runtime", self.encoder.runtime)

    def make(
        self,
        camera: CameraConfig,
        body: AgentConfig,
        truth: GroundTruth | None = None,
        seed: int = 0,
        max_steps: int | None = None,
    ) -> Agent:
        """The agent for one episode, ready for `Agent.reset`; ``max_steps`` is the
        episode's step limit (part of the task), for agents that plan against it."""
        raise NotImplementedError

    @property
    def checkpoint_text(self) -> str:
        """The checkpoints, for results headers."""
        files = ", ".join(f"{key} {path}" for key, path in self.checkpoints().items())
        return f"{files or 'none'}; encoder {self.encoder.description if self.needs_features else '-'}"
