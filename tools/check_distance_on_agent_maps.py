"""G_D's rank accuracy on the agent's own maps: while an agent runs episodes (driven by its
own G_D), every G_D decision is scored for each G_D checkpoint given, against the true
geodesic distances of the map's unexplored nodes (ground truth: a diagnostic, not training
data). Validation on video sub-graphs ranks frontiers the agent never builds; this ranks
the ones it does.

    python tools/check_distance_on_agent_maps.py --config conf/eval/nrns.yaml \
        --evaluation.episodes runs/episodes/apartment_val/episodes.json.gz --evaluation.per_setting 10 \
        [the overrides of nrns eval run] --score '[A/network.pt, B/network.pt]' --out runs/check/NAME.json

Per checkpoint (the driver as "driver"): decisions scored, hits (its lowest-predicted node
among the unexplored is a truly closest one; ties share the pick, as in training's
`val/rank_acc`), chance (the share of truly closest nodes), and regret (metres: the true
distance of its pick less the closest's).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import torch
from jsonargparse import lazy_instance

from nrns.agent.modules import DistanceModule, LearnedDistance, OracleDistance
from nrns.agent.nrns_agent import NRNSAgentSpec
from nrns.config import parse_command
from nrns.eval.runner import EvalConfig, episode_seed, run_episode, select_episodes
from nrns.models.distance import frontier_ranking
from nrns.sim import make_simulator
from nrns.sim.config import WorldConfig

DRIVER = "driver"


class ScoredDistance(DistanceModule):
    """The driver's G_D, with every call scored for it and for each scorer."""

    kind = "learned"
    needs_truth = True
    needs_features = True

    def __init__(self, driver: DistanceModule, scorers: dict[str, DistanceModule], scores: dict[str, list]):
        self.driver, self.scorers, self.scores = driver, scorers, scores

    def build(self, context):
        drive = self.driver.build(context)
        truth = OracleDistance().build(context)
        scorers = {name: module.build(context) for name, module in self.scorers.items()}

        def distance(topomap, goal_feature) -> np.ndarray:
            predicted = drive(topomap, goal_feature)
            true = truth(topomap, goal_feature)
            frontier = ~topomap.explored & np.isfinite(true)
            if frontier.sum() >= 2:
                for name, scorer in {DRIVER: lambda *_: predicted, **scorers}.items():
                    self.scores[name].append(score(scorer(topomap, goal_feature), true, frontier))
            return predicted

        return distance


def score(predicted: np.ndarray, true: np.ndarray, frontier: np.ndarray) -> tuple[float, float, float]:
    """(hit, chance, regret in metres) of one decision."""
    tensors = [torch.as_tensor(a) for a in (predicted, np.where(frontier, true, 0.0), frontier)]
    hits, chance = frontier_ranking(*tensors, torch.zeros(len(true), dtype=torch.long), 1)
    picked = frontier & (predicted <= predicted[frontier].min())
    regret = float(true[picked].mean() - true[frontier].min())
    return float(hits[0]), float(chance[0]), regret


def check(
    world: WorldConfig = WorldConfig(),
    agent: NRNSAgentSpec = lazy_instance(NRNSAgentSpec),
    evaluation: EvalConfig = EvalConfig(),
    score: tuple[Path, ...] = (),
    out: Path = Path("runs/check/distance_on_agent_maps.json"),
) -> None:
    """Args:
    world: the world.
    agent: the agent driving (its G_D chooses the sub-goals).
    evaluation: episode file, step limit, episodes per setting, seed.
    score: G_D checkpoints (network.pt) scored beside the driver.
    out: JSON of the summary.
    """
    torch.set_num_threads(1)
    scorers = {str(path): LearnedDistance(path) for path in score}
    scores = {name: [] for name in [DRIVER, *scorers]}
    spec = agent.with_settings(distance=ScoredDistance(agent.distance, scorers, scores))
    sim = make_simulator(world)
    successes = []
    for episode in select_episodes(evaluation):
        seed = episode_seed(evaluation.seed, episode.episode_id)
        successes.append(run_episode(sim, spec, world, episode, seed, evaluation.max_steps)["metrics"]["success"])
    summary = {
        "episodes": len(successes),
        "success": float(np.mean(successes)),
        "checkpoints": {
            name: dict(
                zip(["hits", "chance", "regret_m"], np.mean(rows, axis=0).round(4).tolist()), decisions=len(rows)
            )
            for name, rows in scores.items()
        },
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(summary, indent=2) + "\n")
    print(f"{summary['episodes']} episodes, success {summary['success']:.3f} (driver: {agent.distance.kind} G_D)")
    print("| G_D | decisions | rank accuracy | chance | regret (m) |\n|---|---|---|---|---|")
    for name, row in summary["checkpoints"].items():
        print(f"| {name} | {row['decisions']} | {row['hits']:.3f} | {row['chance']:.3f} | {row['regret_m']:.2f} |")


def main() -> None:
    parsed = parse_command("check_distance_on_agent_maps", check, sys.argv[1:])
    check(**parsed.kwargs)


if __name__ == "__main__":
    main()
