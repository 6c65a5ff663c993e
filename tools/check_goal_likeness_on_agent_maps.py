"""How well the encoder's features tell which place of the agent's map is nearest the goal:
for every decision of an agent-map folder (`nrns data agent-maps`), the explored node whose
feature is most like the goal's (cosine) against the truly closest explored nodes.

    python tools/check_goal_likeness_on_agent_maps.py runs/data/agent_maps_val

G_D can only use the goal image through such likeness; near chance here, no training of G_D
on these features can rank the frontier by the goal.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from nrns.data.agent_maps import MAPS, EpisodeMaps


def likeness_pick(features: np.ndarray, goal: np.ndarray, distance: np.ndarray) -> tuple[float, float, float]:
    """(hit, chance, regret in metres) of picking the explored node most like the goal:
    hit when it is a truly closest one; chance the share of closest nodes."""
    similarity = features @ goal / (np.linalg.norm(features, axis=1) * np.linalg.norm(goal) + 1e-9)
    pick = int(np.argmax(similarity))
    closest = distance <= distance.min() + 1e-6
    return float(closest[pick]), float(closest.mean()), float(distance[pick] - distance.min())


def check(folder: Path) -> tuple[int, np.ndarray]:
    """Decisions scored and the mean (hit, chance, regret) over those with two explored
    nodes or more on the navigable floor."""
    rows = []
    for path in sorted(Path(folder, MAPS).glob("*.npz")):
        maps = EpisodeMaps.load(path)
        for decision in range(maps.decisions):
            nodes = slice(maps.node_ptr[decision], maps.node_ptr[decision + 1])
            explored = maps.explored[nodes] & np.isfinite(maps.distance[nodes])
            if explored.sum() >= 2:
                features = maps.features[maps.feature_row[nodes][explored]]
                rows.append(likeness_pick(features, maps.goal, maps.distance[nodes][explored]))
    return len(rows), np.mean(rows, axis=0) if rows else np.full(3, np.nan)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path, help="an agent-map folder (nrns data agent-maps --out)")
    count, (hit, chance, regret) = check(parser.parse_args().folder)
    print(
        f"{count} decisions: the explored node most like the goal is a closest one {hit:.3f} of the time "
        f"(chance {chance:.3f}); regret {regret:.2f} m"
    )


if __name__ == "__main__":
    main()
