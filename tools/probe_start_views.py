"""Does G_T tell which way the goal lies from an episode's start? The learned agent's easy
failures often see G_T's switch fire at its first view, and it drives where that view's
estimate places the goal (docs/results.md, eighteenth pass). This renders the four quarter
views of each episode's start, as the agent's first look around sees them, asks G_T on
each, and scores three ways of picking the view to drive from among those past the
threshold: the first (the agent's), the highest switch, the nearest estimate. A pick is
scored by whether its view faces the goal (within ``--facing_deg`` of its bearing) and by
how far from the goal its estimate lies.

    python tools/probe_start_views.py --config conf/sim/apartment.yaml \
        --world.camera.height 120 --world.camera.width 160 \
        --episodes runs/episodes/apartment_val300/episodes.json.gz \
        --target runs/reproduce/cpu/train/target/checkpoints/network.pt \
        --encoder.checkpoint runs/reproduce/cpu/train/encoder/checkpoints/network.pt \
        --encoder.input_height 48 --encoder.input_width 64 --difficulties '[easy, medium]'
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from nrns.agent.modules import LearnedTarget, ModuleContext
from nrns.config import parse_command
from nrns.eval.episodes import load_episodes
from nrns.geometry import Pose2, body_to_world, polar_to_body
from nrns.models.encoder import EpisodeFeatures
from nrns.models.encoder_config import EncoderConfig
from nrns.sim.config import WorldConfig
from nrns.sim.embedded.world import EmbeddedSimulator

PICKS = {
    "first past the threshold (the agent's)": lambda views: views[0],
    "highest switch": lambda views: max(views, key=lambda v: v["switch"]),
    "nearest estimate": lambda views: min(views, key=lambda v: v["distance"]),
}


def start_views(sim, features, g_t, episode, facing_deg: float) -> list[dict]:
    """G_T's answer on each quarter view of the start, with whether the view faces the goal
    and how far from it the estimate lies."""
    sim.reset(episode.scene_id, episode.start)
    goal_feature = features(sim.render(episode.goal)[0]).numpy()[0]
    views = []
    for quarter in range(4):
        pose = Pose2(episode.start.x, episode.start.y, episode.start.heading + quarter * math.pi / 2)
        estimate = g_t(features(sim.render(pose)[0]).numpy()[0], goal_feature, None)
        placed = body_to_world(pose, polar_to_body(estimate.distance, estimate.bearing))[0]
        bearing = math.atan2(episode.goal.y - pose.y, episode.goal.x - pose.x) - pose.heading
        views.append(
            {
                "switch": estimate.switch,
                "distance": estimate.distance,
                "error": float(np.linalg.norm(placed - episode.goal.xy)),
                "faces": abs(math.atan2(math.sin(bearing), math.cos(bearing))) <= math.radians(facing_deg),
            }
        )
    features.clear()
    return views


def probe(
    world: WorldConfig,
    episodes: Path,
    target: Path,
    encoder: EncoderConfig,
    difficulties: list[str] = ("easy",),
    switch_threshold: float = 0.5,
    facing_deg: float = 60.0,
) -> None:
    """Per path type, how often each pick faces the goal, and its estimate's error."""
    sim = EmbeddedSimulator(world)
    g_t = LearnedTarget(target).build(ModuleContext(world.camera))
    features = EpisodeFeatures(encoder)
    starts: dict[str, list[list[dict]]] = {}
    for episode in load_episodes(episodes):
        if episode.difficulty in difficulties:
            views = start_views(sim, features, g_t, episode, facing_deg)
            starts.setdefault(episode.path_type, []).append(views)
    print(
        "| path | starts | with a view past the threshold | pick | faces the goal "
        "| estimate within 1 m | median error (m) |"
    )
    print("|---|---|---|---|---|---|---|")
    for path, views in starts.items():
        fired = [[v for v in start if v["switch"] >= switch_threshold] for start in views]
        fired = [start for start in fired if start]
        everyone = [v for start in fired for v in start]
        print(
            f"| {path} | {len(views)} | {len(fired)} | any view past the threshold (chance) | "
            f"{np.mean([v['faces'] for v in everyone]):.2f} | {np.mean([v['error'] < 1.0 for v in everyone]):.2f} | "
            f"{np.median([v['error'] for v in everyone]):.2f} |"
        )
        for name, pick in PICKS.items():
            picked = [pick(start) for start in fired]
            errors = np.array([v["error"] for v in picked])
            print(
                f"| {path} | {len(views)} | {len(fired)} | {name} | {np.mean([v['faces'] for v in picked]):.2f} | "
                f"{np.mean(errors < 1.0):.2f} | {np.median(errors):.2f} |"
            )
    sim.close()


if __name__ == "__main__":
    probe(**parse_command("probe_start_views", probe, sys.argv[1:]).kwargs)
