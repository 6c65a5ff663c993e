"""How well G_D's training labels of frontier spots follow the true geodesic distance, for
several `graph.label_radius` values: over a dataset's graphs, the share of pairs of spots of
one parent (more than 0.25 m apart in geodesic distance to the goal) that the labels order
as the geodesic does, their correlation with it, and the mean error. The geodesic comes
from the embedded world's navigation map (ground truth: a diagnostic, not training data).

    python tools/check_spot_labels.py runs/reproduce/cpu/data/val [--radii 0.5 1.5 3.0]
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np

from nrns.data.graphs import load_graphs, trajectory_labels
from nrns.data.shards import VideoDataset
from nrns.geometry import Pose2, compose
from nrns.sim.embedded.world import EmbeddedSimulator
from nrns.viz.video import dataset_world


def spot_labels(graph, odometry: np.ndarray, label_radius: float) -> np.ndarray:
    """The graph's label matrix rebuilt with another ``label_radius``."""
    members = [np.nonzero(graph.cluster_of_frame == k)[0] for k in np.nonzero(graph.explored)[0]]
    spots = [(Pose2.from_array(graph.pose[n]), int(graph.parent[n])) for n in np.nonzero(~graph.explored)[0]]
    return trajectory_labels(members, spots, odometry, label_radius)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("--graphs", type=Path, help="graph folder (default: the dataset's only one)")
    parser.add_argument("--radii", type=float, nargs="+", default=[0.5, 1.5, 3.0])
    args = parser.parse_args()
    folder = args.graphs or next((args.dataset / "graphs").iterdir())
    dataset = VideoDataset(args.dataset)
    world = dataset_world(args.dataset)
    if world is None:
        raise SystemExit(f"{args.dataset}: imported video has no world to take geodesic distances in")
    sim = EmbeddedSimulator(world)
    rules = {"stored": None, **{f"within {r} m": r for r in args.radii}}
    ordered = {name: [] for name in rules}
    pairs = {name: [] for name in rules}
    for graph in load_graphs(folder):
        motion = dataset.motion(graph.video_id)
        start = Pose2.from_array(motion["true_pose"][0])
        sim.load(graph.scene)
        labels = {
            name: graph.distance if r is None else spot_labels(graph, motion["odometry"], r)
            for name, r in rules.items()
        }
        spots = np.nonzero(~graph.explored)[0]
        for goal in np.nonzero(graph.explored)[0]:
            field = sim.navmap.geodesic_field(motion["true_pose"][graph.frame[goal], :2])
            truth = {
                n: sim.navmap.field_value(field, compose(start, Pose2.from_array(graph.pose[n])).xy) for n in spots
            }
            reachable = [n for n in spots if np.isfinite(truth[n])]
            for name in rules:
                pairs[name] += [(labels[name][n, goal], truth[n]) for n in reachable]
            for a, b in itertools.combinations(reachable, 2):
                if graph.parent[a] != graph.parent[b] or abs(truth[a] - truth[b]) <= 0.25:
                    continue
                for name in rules:
                    difference = labels[name][a, goal] - labels[name][b, goal]
                    ordered[name].append(0.5 if difference == 0 else float(difference * (truth[a] - truth[b]) > 0))
    print(f"{folder}: {len(ordered['stored'])} pairs of spots of one parent")
    print("| spot labels | pairs ordered as the geodesic | correlation with the geodesic | mean error |")
    print("|---|---|---|---|")
    for name in rules:
        label, truth = np.array(pairs[name]).T
        print(
            f"| {name} | {np.mean(ordered[name]):.3f} | {np.corrcoef(label, truth)[0, 1]:.3f} | "
            f"{np.abs(label - truth).mean():.2f} m |"
        )


if __name__ == "__main__":
    main()
