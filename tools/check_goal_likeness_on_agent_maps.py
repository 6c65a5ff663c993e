"""How well the encoder's features tell which place of the agent's map is nearest the goal:
for every decision of an agent-map folder (`nrns data agent-maps`), the explored node whose
feature is most like the goal's (cosine) against the truly closest explored nodes.

    python tools/check_goal_likeness_on_agent_maps.py runs/data/agent_maps_val
    python tools/check_goal_likeness_on_agent_maps.py --config conf/sim/apartment.yaml \
        --world.camera.height 120 --world.camera.width 160 --folder runs/data/agent_maps_val \
        --episodes runs/episodes/apartment_val60_seed1/episodes.json.gz \
        --encoder.checkpoint runs/train/encoder_x/checkpoints/network.pt \
        --encoder.input_height 48 --encoder.input_width 64

G_D can only use the goal image through such likeness; near chance here, no training of G_D
on these features can rank the frontier by the goal. With ``--episodes`` (the maps'
episodes, checked by checksum) and ``--encoder``, the same maps are scored for another
encoder: each explored node's view and the goal image are rendered again (the world must be
the maps', noise off: odometry is then the true pose from the start) and encoded with it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from nrns.config import parse_command
from nrns.data.agent_maps import MAPS, SETTINGS, EpisodeMaps
from nrns.errors import InputError
from nrns.eval.episodes import Episode, load_episodes
from nrns.geometry import Pose2, compose
from nrns.models.encoder import encode_frames, inference_encoder
from nrns.models.encoder_config import EncoderConfig
from nrns.sim.config import WorldConfig, world_settings


def likeness_pick(features: np.ndarray, goal: np.ndarray, distance: np.ndarray) -> tuple[float, float, float]:
    """(hit, chance, regret in metres) of picking the explored node most like the goal:
    hit when it is a truly closest one; chance the share of closest nodes."""
    similarity = features @ goal / (np.linalg.norm(features, axis=1) * np.linalg.norm(goal) + 1e-9)
    pick = int(np.argmax(similarity))
    closest = distance <= distance.min() + 1e-6
    return float(closest[pick]), float(closest.mean()), float(distance[pick] - distance.min())


def reencoded(maps: EpisodeMaps, episode: Episode, sim, encoder) -> EpisodeMaps:
    """``maps`` with each explored node's feature and the goal's made again by ``encoder``
    (a `ResNetEncoder`) from views rendered where the agent took them."""
    first_node = {row: node for node, row in reversed(list(enumerate(maps.feature_row))) if row >= 0}
    sim.reset(episode.scene_id, episode.start)
    views = [
        sim.render(compose(episode.start, Pose2(*map(float, maps.pose[first_node[row]]))))[0]
        for row in range(len(maps.features))
    ]
    goal_view = sim.render(episode.goal)[0]
    with torch.inference_mode():
        features = encode_frames(encoder, np.stack([*views, goal_view])).numpy()
    return dataclasses.replace(maps, features=features[:-1], goal=features[-1])


def check(folder: Path, reencode=None) -> tuple[int, np.ndarray]:
    """Decisions scored and the mean (hit, chance, regret) over those with two explored
    nodes or more on the navigable floor; ``reencode(maps, episode_id)`` gives the maps
    with other features."""
    rows = []
    for path in sorted(Path(folder, MAPS).glob("*.npz")):
        maps = EpisodeMaps.load(path)
        if reencode is not None:
            maps = reencode(maps, path.stem)
        for decision in range(maps.decisions):
            nodes = slice(maps.node_ptr[decision], maps.node_ptr[decision + 1])
            explored = maps.explored[nodes] & np.isfinite(maps.distance[nodes])
            if explored.sum() >= 2:
                features = maps.features[maps.feature_row[nodes][explored]]
                rows.append(likeness_pick(features, maps.goal, maps.distance[nodes][explored]))
    return len(rows), np.mean(rows, axis=0) if rows else np.full(3, np.nan)


def likeness_on_agent_maps(
    folder: Path,
    episodes: Optional[Path] = None,
    world: WorldConfig = WorldConfig(),
    encoder: EncoderConfig = EncoderConfig(),
) -> None:
    """Print how often the explored node most like the goal is a closest one, for the maps'
    own features or, with ``episodes``, for ``encoder``'s.

    Args:
        folder: an agent-map folder (`nrns data agent-maps --out`).
        episodes: the maps' episode file; given, views are rendered again and encoded with ``encoder``.
        world: the maps' world (checked against the folder's settings).
        encoder: the encoder to score (with ``episodes``).
    """
    reencode, which = None, "the maps' own features"
    if episodes is not None:
        settings = json.loads(Path(folder, SETTINGS).read_text())
        if hashlib.sha256(Path(episodes).read_bytes()).hexdigest() != settings["episodes_sha256"]:
            raise InputError(f"{episodes}: not the episodes of {folder / SETTINGS} (episodes_sha256 differs)")
        if world_settings(world) != settings["world"]:
            raise InputError(
                f"{folder / SETTINGS}: field 'world' is not the world given (pass the maps' world options)"
            )
        if world.noise.actuation or world.noise.sensor:
            raise InputError(f"{folder / SETTINGS}: world.noise is on; odometry is then not the pose to render again")
        from nrns.sim.embedded.world import EmbeddedSimulator

        by_id, sim, network = (
            {e.episode_id: e for e in load_episodes(episodes)},
            EmbeddedSimulator(world),
            inference_encoder(encoder),
        )
        reencode, which = (
            (lambda maps, episode_id: reencoded(maps, by_id[episode_id], sim, network)),
            encoder.description,
        )
    count, (hit, chance, regret) = check(folder, reencode)
    print(
        f"{count} decisions: the explored node most like the goal is a closest one {hit:.3f} of the time "
        f"(chance {chance:.3f}); regret {regret:.2f} m; {which}"
    )


likeness_on_agent_maps.positional = ("folder",)

if __name__ == "__main__":
    likeness_on_agent_maps(
        **parse_command("check_goal_likeness_on_agent_maps", likeness_on_agent_maps, sys.argv[1:]).kwargs
    )
