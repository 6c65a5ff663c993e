"""G_D training throughput: graphs per second at batch sizes 1 and 32, in one run, on
synthetic graphs shaped like the agent's maps: 40 nodes, 70% explored in a chain (the walk),
30% unexplored (zero features) each hanging off an explored node, a few loop edges where
nodes merged; 16-d edge features, 512-d node features.
One step is a full optimisation step (forward, MSE on frontier nodes, backward, Adam),
through `DistanceModule.training_step`.

    python tools/bench_train.py [--nodes 40] [--rounds 7] [--seconds 1.5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from torch_geometric.data import Batch, Data

from nrns.models.distance import DistanceModule


def synthetic_graph(nodes: int, generator: torch.Generator) -> Data:
    explored = int(round(0.7 * nodes))
    frontier = torch.arange(nodes) >= explored
    x = torch.randn(nodes, 512, generator=generator)
    x[frontier] = 0.0
    chain = torch.stack([torch.arange(explored - 1), torch.arange(1, explored)])
    parents = torch.randint(0, explored, (nodes - explored,), generator=generator)
    hanging = torch.stack([parents, torch.arange(explored, nodes)])
    loops = torch.randint(0, explored, (2, nodes // 10), generator=generator)
    edges = torch.cat([chain, hanging, loops], dim=1)
    edge_index = torch.cat([edges, edges.flip(0)], dim=1)
    return Data(
        x=x,
        edge_index=edge_index,
        edge_attr=torch.randn(edge_index.shape[1], 16, generator=generator),
        goal=torch.randn(1, 512, generator=generator),
        frontier=frontier,
        distance=torch.rand(nodes, generator=generator) * 10,
    )


class Stepper:
    """Full optimisation steps of one module on pre-built batches of one size."""

    def __init__(self, module: DistanceModule, batch_size: int, nodes: int):
        generator = torch.Generator().manual_seed(batch_size)
        self.batch_size = batch_size
        self.batches = [
            Batch.from_data_list([synthetic_graph(nodes, generator) for _ in range(batch_size)]) for _ in range(8)
        ]
        self.module = module
        self.optimizer = module.configure_optimizers()
        self.steps = 0

    def step(self) -> None:
        self.optimizer.zero_grad()
        self.module.training_step(self.batches[self.steps % len(self.batches)], 0).backward()
        self.optimizer.step()
        self.steps += 1

    def graphs_per_second(self, seconds: float) -> float:
        steps, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            self.step()
            steps += 1
        return steps * self.batch_size / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--nodes", type=int, default=40)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--seconds", type=float, default=1.5, help="per batch size and round")
    args = parser.parse_args()
    torch.manual_seed(0)
    module = DistanceModule()
    module.train()
    module.log = lambda *a, **k: None  # no Trainer here: logging is a no-op
    steppers = {size: Stepper(module, size, args.nodes) for size in (1, 32)}
    for stepper in steppers.values():
        for _ in range(3):
            stepper.step()
    print(f"G_D training, {args.nodes}-node graphs (30% unexplored), torch threads {torch.get_num_threads()}")
    print("rounds alternate the two batch sizes so that machine noise hits both alike")
    rates = {1: [], 32: []}
    for round_ in range(args.rounds):
        for size, stepper in steppers.items():
            rates[size].append(stepper.graphs_per_second(args.seconds))
        print(
            f"  round {round_ + 1}: batch 1 {rates[1][-1]:7.1f} graphs/s, batch 32 {rates[32][-1]:7.1f} graphs/s, "
            f"ratio {rates[32][-1] / rates[1][-1]:.2f}x"
        )
    median = {size: statistics.median(values) for size, values in rates.items()}
    ratios = [b / a for a, b in zip(rates[1], rates[32])]
    print(
        f"  median: batch 1 {median[1]:.1f} graphs/s, batch 32 {median[32]:.1f} graphs/s, ratio "
        f"{statistics.median(ratios):.2f}x"
    )


if __name__ == "__main__":
    main()
