"""How well each stop cue tells "at the goal" from "a metre or two from it", on views
around val goals: G_T's estimate (switch and distance), the encoder's likeness to the goal
image, and the last mile's fix (keypoints, or the dense alignment). The agent's failed
stops are mostly 1-2.5 m from the goal, beside it or past it (docs/results.md, ninth
pass); this measures the cues there without running an agent.

Around each episode's goal, views are drawn at ``--samples`` navigable spots up to
``--radius`` metres away (uniform in distance), each turned up to ``--turn_deg`` from the
goal camera's heading. For each stop rule, the share of views it would stop at, per band of
the true (Euclidean) distance: a good rule stops within 0.75 m and not beyond 1 m. The last
mile (keypoints, or ``--last_mile.dense ...``) is asked where the agent would ask it
(``min_switch``, ``within``). ``--scan_similarity S`` adds the stop of ``approach.scan``:
the views all around the spot, one body turn apart, are rendered, and it stops where one is
at least S alike the goal image.

    python tools/probe_stops.py --config conf/sim/apartment.yaml \
        --episodes runs/episodes/apartment_val/episodes.json.gz \
        --target runs/reproduce/cpu/train/target/checkpoints/network.pt \
        --encoder.checkpoint runs/reproduce/cpu/train/encoder/checkpoints/network.pt \
        --encoder.input_height 48 --encoder.input_width 64 [--last_mile.min_inliers 6 ...]
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Optional

import numpy as np

from nrns.agent.last_mile import LastMile, LastMileConfig
from nrns.agent.modules import LearnedTarget, ModuleContext
from nrns.agent.nrns_agent import GoalApproach, cosine_similarity
from nrns.config import parse_command
from nrns.eval.episodes import load_episodes
from nrns.geometry import Pose2
from nrns.models.encoder import encode_frame
from nrns.models.encoder_config import EncoderConfig
from nrns.sim.config import AgentConfig, WorldConfig
from nrns.sim.embedded.world import EmbeddedSimulator

BANDS = ((0.0, 0.5), (0.5, 0.75), (0.75, 1.0), (1.0, 1.5), (1.5, 2.0), (2.0, 3.0), (3.0, 4.0))
STOP_DISTANCE = GoalApproach().stop_distance


def views_around(sim: EmbeddedSimulator, goal: Pose2, count: int, radius: float, turn_deg: float, rng):
    """``count`` navigable poses up to ``radius`` from ``goal``, turned up to ``turn_deg``
    from its heading (uniform in distance, so near views are not rare)."""
    poses, tries = [], 0
    while len(poses) < count and tries < 50 * count:
        tries += 1
        distance, angle = rng.uniform(0.0, radius), rng.uniform(-math.pi, math.pi)
        xy = goal.xy + distance * np.array([math.cos(angle), math.sin(angle)])
        if sim.is_navigable(xy):
            poses.append(
                Pose2(float(xy[0]), float(xy[1]), goal.heading + math.radians(rng.uniform(-turn_deg, turn_deg)))
            )
    return poses


def likeness_all_around(
    sim, encoder: EncoderConfig, pose: Pose2, body: AgentConfig, goal_feature, likeness: float
) -> float:
    """The highest likeness to the goal image of the views at ``pose``'s spot, one body
    turn apart all around: what a scan there would see (``likeness``: that of the view at
    ``pose`` itself, already encoded)."""
    turns = int(round(360.0 / body.turn_deg))
    best = likeness
    for k in range(1, turns):
        rgb, _ = sim.render(Pose2(pose.x, pose.y, pose.heading + math.radians(k * body.turn_deg)))
        best = max(best, cosine_similarity(encode_frame(encoder, rgb).numpy()[0], goal_feature))
    return best


def probe(
    world: WorldConfig,
    episodes: Path,
    target: Path,
    encoder: EncoderConfig,
    last_mile: LastMileConfig = LastMileConfig(),
    samples: int = 12,
    radius: float = 3.0,
    turn_deg: float = 60.0,
    switch_threshold: float = 0.5,
    stop_similarity: float = 0.915,
    scan_similarity: Optional[float] = None,
    seed: int = 0,
) -> None:
    """Stop rates of each rule per band of the true distance."""
    sim = EmbeddedSimulator(world)
    g_t = LearnedTarget(target).build(ModuleContext(world.camera, None, seed))
    rng = np.random.default_rng(seed)
    rows, goals = [], load_episodes(episodes)
    for episode in goals:
        sim.reset(episode.scene_id, episode.start)
        goal_rgb, _ = sim.render(episode.goal)
        goal_feature = encode_frame(encoder, goal_rgb).numpy()[0]
        fixer = LastMile(last_mile, goal_rgb, world.camera.hfov_deg)
        for pose in views_around(sim, episode.goal, samples, radius, turn_deg, rng):
            rgb, depth = sim.render(pose)
            feature = encode_frame(encoder, rgb).numpy()[0]
            estimate = g_t(feature, goal_feature, None)
            fix = fixer.fix(rgb, depth) if last_mile.asked(estimate.switch, estimate.distance) else None
            likeness = cosine_similarity(feature, goal_feature)
            rows.append(
                (
                    float(np.linalg.norm(pose.xy - episode.goal.xy)),
                    estimate.switch,
                    estimate.distance,
                    likeness,
                    math.nan if fix is None else fix.distance,
                    math.nan
                    if scan_similarity is None
                    else likeness_all_around(sim, encoder, pose, world.agent, goal_feature, likeness),
                )
            )
    true, switch, g_t_distance, likeness, fix_distance, scan_likeness = np.array(rows).T
    g_t_near = (switch >= switch_threshold) & (g_t_distance <= STOP_DISTANCE)
    alike = likeness >= stop_similarity
    has_fix = np.isfinite(fix_distance)
    fix_near = has_fix & (fix_distance <= STOP_DISTANCE)
    rules = {
        "G_T near": g_t_near,
        "G_T near, view alike (the agent's)": g_t_near & alike,
        "fix found (where the agent would ask)": has_fix,
        "fix near": fix_near,
        "the agent's with the last mile": np.where(has_fix, fix_near, g_t_near & alike),
        "G_T near, alike, no fix farther": g_t_near & alike & ~(has_fix & ~fix_near),
    }
    if scan_similarity is not None:
        rules[f"a view {scan_similarity} alike all around (scan)"] = scan_likeness >= scan_similarity
        rules["G_T near, then the scan (the agent's with scan)"] = g_t_near & (scan_likeness >= scan_similarity)
    bands = [(true >= low) & (true < high) for low, high in BANDS]
    print(f"{len(true)} views around {len(goals)} goals; share stopping at, per true distance (m)")
    print("| rule | " + " | ".join(f"{low}-{high} ({band.sum()})" for (low, high), band in zip(BANDS, bands)) + " |")
    print("|---|" + "---|" * len(BANDS))
    for name, stops in rules.items():
        print(f"| {name} | " + " | ".join(f"{stops[band].mean():.2f}" for band in bands) + " |")

    def band_medians(name: str, values: np.ndarray, where: np.ndarray) -> None:
        medians = [f"{np.median(values[band & where]):.2f}" if (band & where).any() else "-" for band in bands]
        print(f"| {name} | " + " | ".join(medians) + " |")

    band_medians("G_T's median distance where it fires (m)", g_t_distance, switch >= switch_threshold)
    band_medians("fix's median error (m)", np.abs(fix_distance - true), has_fix)
    sim.close()


if __name__ == "__main__":
    probe(**parse_command("probe_stops", probe, sys.argv[1:]).kwargs)
