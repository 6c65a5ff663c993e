"""What G_D's rank accuracy on G_EA spots means in metres, and whether G_Ds trained apart
make other errors. On the held-out sub-graphs of `DistanceData` (the samples its
validation draws), prints each G_D's rank accuracy, that of the mean of their predicted
distances, the gap between the two truly closest spots of each sample, and the rank
accuracy of the true distances plus Gaussian noise of each ``--sigmas`` (metres): the
independent error per spot that a rank accuracy stands for. Each rank accuracy comes with
its 95% interval, and each G_D after the first with its paired difference from the first on
the same samples (a sample's spots are those of one video, so the videos are the clusters
of the intervals).

    python tools/check_distance_ranking.py --val-graphs runs/reproduce/cpu/data/val/graphs/KEY \\
        --checkpoints runs/reproduce/cpu/train/distance/checkpoints/network.pt OTHER.pt
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from nrns.data.datamodules import DistanceData
from nrns.eval.stats import clustered_interval
from nrns.models.checkpoints import load_network
from nrns.models.distance import DistanceNetwork, label_to_distance, spot_ranking


def spot_hits(batches: list, predicted: list[torch.Tensor]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per sample of the batches in turn: whether its lowest predicted G_EA spot is a truly
    closest one (`spot_ranking`, ties shared), the chance of a random pick, and whether it
    has a spot at all; ``predicted`` the distances of each batch's nodes."""
    hits, chances, present = [], [], []
    for batch, distance in zip(batches, predicted):
        hit, chance, with_spots = spot_ranking(distance, batch)
        hits.append(hit)
        chances.append(chance)
        present.append(with_spots)
    return torch.cat(hits).numpy(), torch.cat(chances).numpy(), torch.cat(present).numpy()


def spot_rank_accuracy(batches: list, predicted: list[torch.Tensor]) -> float:
    """Share of samples with a G_EA spot whose lowest predicted spot is a truly closest one."""
    hits, _, present = spot_hits(batches, predicted)
    return float(hits[present].mean())


def closest_gaps(batches: list) -> np.ndarray:
    """Per sample with two spots or more: metres between its two truly closest spots."""
    gaps = []
    for batch in batches:
        spots = batch.frontier & batch.spot
        for graph in range(batch.num_graphs):
            distances = np.sort(batch.distance[spots & (batch.batch == graph)].numpy())
            if len(distances) >= 2:
                gaps.append(distances[1] - distances[0])
    return np.array(gaps)


def noisy_truth(batches: list, sigma: float, seed: int = 0) -> list[torch.Tensor]:
    """The true distances plus independent Gaussian noise of ``sigma`` metres per node."""
    generator = torch.Generator().manual_seed(seed)
    return [batch.distance + sigma * torch.randn(batch.distance.shape, generator=generator) for batch in batches]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--val-graphs", type=Path, required=True, help="graph folder of held-out scenes")
    parser.add_argument("--checkpoints", type=Path, nargs="+", required=True, help="G_D network.pt files")
    parser.add_argument("--samples-per-scene", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0, help="DistanceData's seed (its validation draws seed + 1)")
    parser.add_argument("--sigmas", type=float, nargs="+", default=[0.1, 0.25, 0.5, 0.75, 1.0, 1.5])
    args = parser.parse_args()
    torch.set_num_threads(1)
    data = DistanceData(
        train_graphs=args.val_graphs,
        val_graphs=args.val_graphs,
        samples_per_scene=args.samples_per_scene,
        seed=args.seed,
        num_workers=0,
    )
    data.setup("validate")
    batches = list(data.val_dataloader())
    videos = data.datasets["val"].items[:, 0]  # the graph file of each sample, in the loader's order
    networks = [load_network(DistanceNetwork, path, "--checkpoints") for path in args.checkpoints]
    predicted = []
    with torch.inference_mode():
        for network in networks:
            labels = [network(b.x, b.edge_index, b.edge_attr, b.goal, b.batch) for b in batches]
            predicted.append([label_to_distance(label, network.distance_cap) for label in labels])
    samples = sum(batch.num_graphs for batch in batches)
    print(f"{samples} held-out samples of {args.val_graphs}")
    hits = [spot_hits(batches, distances) for distances in predicted]
    _, chance, present = hits[0]
    clusters = videos[present]
    videos_seen = len(np.unique(clusters))
    print(f"{int(present.sum())} with a G_EA spot, from {videos_seen} videos; chance {chance[present].mean():.3f}")
    for path, (hit, _, _) in zip(args.checkpoints, hits):
        accuracy, half = clustered_interval(hit[present], clusters)
        print(f"rank accuracy {accuracy:.3f} +- {half:.3f}  {path}")
    for path, (hit, _, _) in zip(args.checkpoints[1:], hits[1:]):
        difference, half = clustered_interval(hit[present] - hits[0][0][present], clusters)
        print(f"paired difference {difference:+.3f} +- {half:.3f}  {path} against {args.checkpoints[0]}")
    if len(networks) > 1:
        mean = [torch.stack([distances[b] for distances in predicted]).mean(0) for b in range(len(batches))]
        print(f"rank accuracy {spot_rank_accuracy(batches, mean):.3f}  the mean of their predicted distances")
    gaps = closest_gaps(batches)
    quantiles = ", ".join(f"{q:.2f}" for q in np.quantile(gaps, [0.1, 0.25, 0.5, 0.75, 0.9]))
    print(f"{len(gaps)} samples with two spots or more; gap between the two closest, 10/25/50/75/90%: {quantiles} m")
    for sigma in args.sigmas:
        accuracy = np.mean([spot_rank_accuracy(batches, noisy_truth(batches, sigma, seed)) for seed in range(5)])
        print(f"rank accuracy {accuracy:.3f}  truth + N(0, {sigma} m), five draws")


if __name__ == "__main__":
    main()
