"""How well a cue of the goal image tells which place of the agent's map is nearest the goal:
for every decision of an agent-map folder (`nrns data agent-maps`), the explored node the cue
ranks first (the encoder's likeness, cosine; or the count of keypoint matches with the goal
image) against the truly closest explored nodes.

    python tools/check_goal_likeness_on_agent_maps.py runs/data/agent_maps_val
    python tools/check_goal_likeness_on_agent_maps.py --config conf/sim/apartment.yaml \\
        --world.camera.height 120 --world.camera.width 160 --folder runs/data/agent_maps_val \\
        --episodes runs/episodes/apartment_val60_seed1/episodes.json.gz \\
        [--encoder.checkpoint runs/train/encoder_x/checkpoints/network.pt \\
         --encoder.input_height 48 --encoder.input_width 64 | --cue keypoints] \\
        [--distance runs/reproduce/cpu/train/distance/checkpoints/network.pt]

G_D can only use the goal image through such likeness; near chance here, no training of G_D
on these features can rank the frontier by the goal. With ``--episodes`` (the maps'
episodes, checked by checksum) each explored node's view and the goal image are rendered
again (the world must be the maps', noise off: odometry is then the true pose from the
start), for another encoder or for keypoints (``--last_mile.*``: SIFT or ORB, upscale,
ratio). With ``--distance``, G_D's own decision too: the frontier spot G_D ranks first,
and with ``G_D - w z(cue of the spot's parent view)`` for each ``--weights`` w (z within
the decision), against the truly closest spots.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from nrns.agent.last_mile import LastMile, LastMileConfig
from nrns.config import parse_command
from nrns.data.agent_maps import MAPS, SETTINGS, EpisodeMaps
from nrns.errors import InputError
from nrns.eval.episodes import Episode, load_episodes
from nrns.geometry import Pose2, compose
from nrns.models.encoder import encode_frames, inference_encoder
from nrns.models.encoder_config import EncoderConfig
from nrns.sim.config import WorldConfig, world_settings

CUES = ("encoder", "keypoints")


def pick(score: np.ndarray, distance: np.ndarray) -> tuple[float, float, float]:
    """(hit, chance, regret in metres) of picking the node of highest ``score``: hit when it
    is a truly closest one (nodes tied at the top share the pick); chance the share of
    closest nodes."""
    chosen = score >= score.max() - 1e-9
    closest = distance <= distance.min() + 1e-6
    return float(closest[chosen].mean()), float(closest.mean()), float(distance[chosen].mean() - distance.min())


def cosine(features: np.ndarray, goal: np.ndarray) -> np.ndarray:
    return features @ goal / (np.linalg.norm(features, axis=1) * np.linalg.norm(goal) + 1e-9)


def node_views(maps: EpisodeMaps, episode: Episode, sim) -> tuple[list[np.ndarray], np.ndarray]:
    """The view of each row of ``maps.features`` (rendered where the agent took it) and the
    goal image."""
    first_node = {row: node for node, row in reversed(list(enumerate(maps.feature_row))) if row >= 0}
    sim.reset(episode.scene_id, episode.start)
    views = [
        sim.render(compose(episode.start, Pose2(*map(float, maps.pose[first_node[row]]))))[0]
        for row in range(len(maps.features))
    ]
    return views, sim.render(episode.goal)[0]


def encoder_cue(views: list[np.ndarray], goal_view: np.ndarray, encoder) -> np.ndarray:
    """Each view's likeness to the goal image by ``encoder`` (a `ResNetEncoder`)."""
    with torch.inference_mode():
        features = encode_frames(encoder, np.stack([*views, goal_view])).numpy()
    return cosine(features[:-1], features[-1])


def keypoint_cue(views: list[np.ndarray], goal_view: np.ndarray, config: LastMileConfig, hfov_deg: float) -> np.ndarray:
    """Each view's count of keypoint matches with the goal image (the last mile's matching)."""
    matcher = LastMile(config, goal_view, hfov_deg)
    return np.array([len(matcher.matches(view)[0]) for view in views], dtype=float)


def parent_cue(maps: EpisodeMaps, decision: int, cue: np.ndarray) -> np.ndarray:
    """Per node of the decision: on an unexplored node, the highest cue among the explored
    nodes it is joined to (the views it was seen from); 0 elsewhere."""
    nodes = slice(maps.node_ptr[decision], maps.node_ptr[decision + 1])
    rows = maps.feature_row[nodes]
    out = np.zeros(len(rows))
    for a, b in maps.edges[maps.edge_ptr[decision] : maps.edge_ptr[decision + 1]]:
        for spot, parent in ((a, b), (b, a)):
            if rows[spot] < 0 <= rows[parent]:
                out[spot] = max(out[spot], cue[rows[parent]])
    return out


def gd_prediction(network, maps: EpisodeMaps, decision: int) -> np.ndarray:
    """G_D's metres per node of the decision's map, as the agent asked it."""
    from nrns.models.distance import label_to_distance

    sample = maps.sample(decision)
    with torch.inference_mode():
        label = network(
            torch.from_numpy(sample.x),
            torch.from_numpy(sample.edge_index),
            torch.from_numpy(sample.edge_attr),
            torch.as_tensor(sample.goal)[None],
            torch.zeros(len(sample.x), dtype=torch.long),
        )
    return label_to_distance(label, network.distance_cap).numpy()


def check(folder: Path, cue_of, network=None, weights: tuple[float, ...] = ()) -> dict:
    """Scores over the folder's decisions: ``explored``, (decisions, mean hit, chance,
    regret) of the cue's pick among explored nodes on the floor (two or more); with a G_D
    ``network``, ``frontier``: (decisions, chance) and per weight (hit, regret) among the
    frontier spots on the floor (two or more). ``cue_of(maps, episode_id)`` gives the cue per
    row of ``maps.features``."""
    explored_rows, frontier_rows = [], []
    for path in sorted(Path(folder, MAPS).glob("*.npz")):
        maps = EpisodeMaps.load(path)
        cue = cue_of(maps, path.stem)
        for decision in range(maps.decisions):
            nodes = slice(maps.node_ptr[decision], maps.node_ptr[decision + 1])
            distance, on_floor = maps.distance[nodes], np.isfinite(maps.distance[nodes])
            explored = maps.explored[nodes] & on_floor
            if explored.sum() >= 2:
                explored_rows.append(pick(cue[maps.feature_row[nodes][explored]], distance[explored]))
            spots = ~maps.explored[nodes] & on_floor
            if network is not None and spots.sum() >= 2:
                predicted = gd_prediction(network, maps, decision)[spots]
                parent = parent_cue(maps, decision, cue)[spots]
                z = (parent - parent.mean()) / (parent.std() + 1e-6)
                row = [pick(-(predicted - w * z), distance[spots]) for w in weights]
                frontier_rows.append([row[0][1], *(value for hit, _, regret in row for value in (hit, regret))])
    result = {"explored": (len(explored_rows), *np.mean(explored_rows, axis=0))} if explored_rows else {}
    if frontier_rows:
        means = np.mean(frontier_rows, axis=0)
        result["frontier"] = (len(frontier_rows), means[0], dict(zip(weights, zip(means[1::2], means[2::2]))))
    return result


def likeness_on_agent_maps(
    folder: Path,
    episodes: Optional[Path] = None,
    world: WorldConfig = WorldConfig(),
    cue: str = "encoder",
    encoder: EncoderConfig = EncoderConfig(),
    last_mile: LastMileConfig = LastMileConfig(),
    distance: Optional[Path] = None,
    weights: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0),
) -> None:
    """Print how often the explored node the cue ranks first is a closest one (for the
    maps' own features, or with ``episodes`` for ``encoder`` or keypoints), and with
    ``distance`` how often G_D's frontier pick is, with and without the cue.

    Args:
        folder: an agent-map folder (`nrns data agent-maps --out`).
        episodes: the maps' episode file; given, views are rendered again.
        world: the maps' world (checked against the folder's settings).
        cue: ``encoder`` (likeness) or ``keypoints`` (matches; needs ``episodes``).
        encoder: the encoder of the ``encoder`` cue (with ``episodes``).
        last_mile: the keypoint matching of the ``keypoints`` cue.
        distance: a G_D network.pt whose frontier picks are scored.
        weights: weights of the cue of a spot's parent view beside G_D (0: G_D alone).
    """
    if cue not in CUES:
        raise InputError(f"cue is {cue!r}, expected one of {', '.join(CUES)}")
    if episodes is None:
        if cue != "encoder":
            raise InputError("cue keypoints renders the views again: give --episodes (the maps' episode file)")
        cue_of, which = (lambda maps, _: cosine(maps.features, maps.goal)), "the maps' own features"
    else:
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

        by_id, sim = {e.episode_id: e for e in load_episodes(episodes)}, EmbeddedSimulator(world)
        if cue == "encoder":
            network = inference_encoder(encoder)
            cue_of = lambda maps, episode_id: encoder_cue(*node_views(maps, by_id[episode_id], sim), network)  # noqa: E731
            which = encoder.description
        else:
            hfov = world.camera.hfov_deg
            cue_of = lambda maps, episode_id: keypoint_cue(*node_views(maps, by_id[episode_id], sim), last_mile, hfov)  # noqa: E731
            which = f"{last_mile.keypoints} matches (upscale {last_mile.upscale}, ratio {last_mile.ratio})"
    g_d = None
    if distance is not None:
        from nrns.agent.modules import LearnedDistance

        g_d = LearnedDistance(Path(distance)).network()
    result = check(folder, cue_of, g_d, tuple(weights))
    if "explored" in result:
        count, hit, chance, regret = result["explored"]
        print(
            f"{count} decisions: the explored node the cue ranks first is a closest one {hit:.3f} of the time "
            f"(chance {chance:.3f}); regret {regret:.2f} m; cue: {which}"
        )
    if "frontier" in result:
        count, chance, by_weight = result["frontier"]
        print(f"{count} decisions, G_D {distance}: frontier spot ranked first is a closest one (chance {chance:.3f})")
        for w, (hit, regret) in by_weight.items():
            print(f"  G_D - {w} z(cue of its parent view): {hit:.3f}, regret {regret:.2f} m")


likeness_on_agent_maps.positional = ("folder",)

if __name__ == "__main__":
    likeness_on_agent_maps(
        **parse_command("check_goal_likeness_on_agent_maps", likeness_on_agent_maps, sys.argv[1:]).kwargs
    )
