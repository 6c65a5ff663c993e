"""G_D, the distance network: a graph attention network over the topological map that
predicts each frontier node's distance to the goal.

Two GAT layers (PyG `GATConv`, attention dropout 0.6) with edge features (the 16-number
relative pose of each edge), node dimension 512; every node also attends to itself through
a self-loop whose edge feature is the identity transform (a node's pose relative to itself).
Image features (of explored nodes and of the goal) are first standardised per dimension with
running statistics learnt in training (a BatchNorm without affine terms, saved with the
network): frozen ResNet features share a large common component (random-init ones have a
cosine similarity near 0.99 between any two frames), which would otherwise drown the
differences G_D needs. Unexplored nodes' features stay zero.
With `conv: transformer` the two layers are PyG `TransformerConv`s instead: their messages
carry the edge's pose as well, where a GAT's edge features only weigh its messages (two
frontier spots of one parent in different directions differ there by one attention weight).
ReLU follows each layer. Each node's output is concatenated with the goal's feature and fed
to an MLP 1024-256-1 with ReLU and a sigmoid. The output is the label
``1 - min(d, D) / D`` (D = the network's `distance_cap` metres, saved with it);
`label_to_distance` inverts it, and both training and inference use these two functions only.
Unexplored nodes carry zero features in training and at inference alike.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import torch
from torch import nn
from torch.nn import functional as F
from torch_geometric.nn import GATConv, TransformerConv
from torch_geometric.utils import add_self_loops, scatter

from nrns.errors import CheckpointError
from nrns.models.staged import StagedModule

EDGE_DIM = 16
IDENTITY_EDGE = torch.eye(4).flatten()


GRAPH_LAYERS = {
    "gat": lambda d_in, d_out, dropout: GATConv(d_in, d_out, edge_dim=EDGE_DIM, dropout=dropout, add_self_loops=False),
    "transformer": lambda d_in, d_out, dropout: TransformerConv(d_in, d_out, edge_dim=EDGE_DIM, dropout=dropout),
}


def distance_to_label(distance: torch.Tensor, cap: float) -> torch.Tensor:
    return 1.0 - distance.clamp(min=0.0, max=cap) / cap


def label_to_distance(label: torch.Tensor, cap: float) -> torch.Tensor:
    return (1.0 - label.clamp(0.0, 1.0)) * cap


def per_node(per_graph: torch.Tensor, batch: torch.Tensor) -> torch.Tensor:
    """Each node's row of ``per_graph`` (``batch``: each node's graph). `index_select`, not
    ``per_graph[batch]``: the backward of the indexing sums a graph's node gradients in an
    order that varies from run to run on more than one CPU thread, so G_D's training with the
    same data and seed would not give the same weights."""
    return per_graph.index_select(0, batch)


class DistanceNetwork(nn.Module):
    """GAT x2 (edge_dim 16, ReLU) -> concat goal feature -> MLP -> sigmoid, one value per
    node: the label of its distance to the goal, capped at ``distance_cap`` metres (paper:
    30 steps of 0.25 m).

    Args:
        conv: ``gat`` (the paper's graph layers) or ``transformer`` (messages that carry
            the edge's relative pose).
        observed_flag: give every node one more input, 1 for an explored node and 0 for
            an unexplored one (whose zero features, once explored nodes are standardised,
            look like an average explored node).
        goal_similarity: give every node one more input, the cosine similarity of its
            features to the goal's (0 for an unexplored node), so that the graph layers,
            which otherwise never see the goal, carry where the goal looks alike to the
            frontier.
        goal_product: give every node its standardised features times the goal's as well
            (zero for an unexplored node), as G_T joins its two views: the graph layers then
            carry, dimension by dimension, which explored nodes look like the goal toward
            the frontier, where the goal otherwise joins once, linearly, after them.
    """

    def __init__(
        self,
        feature_dim: int = 512,
        hidden_dim: int = 512,
        dropout: float = 0.6,
        distance_cap: float = 7.5,
        conv: str = "gat",
        observed_flag: bool = False,
        goal_similarity: bool = False,
        goal_product: bool = False,
    ):
        super().__init__()
        if conv not in GRAPH_LAYERS:
            raise ValueError(f"DistanceNetwork conv: expected one of {sorted(GRAPH_LAYERS)}, got {conv!r}")
        self.init_args = {
            "feature_dim": feature_dim,
            "hidden_dim": hidden_dim,
            "dropout": dropout,
            "distance_cap": distance_cap,
            "conv": conv,
            "observed_flag": observed_flag,
            "goal_similarity": goal_similarity,
            "goal_product": goal_product,
        }
        self.observed_flag = observed_flag
        self.goal_similarity = goal_similarity
        self.goal_product = goal_product
        self.distance_cap = distance_cap
        layer = GRAPH_LAYERS[conv]
        inputs = feature_dim * (1 + int(goal_product)) + int(observed_flag) + int(goal_similarity)
        self.gat1 = layer(inputs, hidden_dim, dropout)
        self.gat2 = layer(hidden_dim, hidden_dim, dropout)
        self.hidden_dim = hidden_dim
        self.standardize = nn.BatchNorm1d(feature_dim, affine=False)
        self.joint = nn.Linear(hidden_dim + feature_dim, 256)
        self.out = nn.Linear(256, 1)

    def forward(self, x, edge_index, edge_attr, goal, batch, nodes=None):
        """Predicted label of every node, or of ``nodes`` (an index or mask) only: the MLP
        runs on those alone. The first MLP layer acts on [node output, goal feature]; its
        goal half is applied once per graph, not once per node."""
        similarity = F.cosine_similarity(x, per_node(goal, batch), dim=1)[:, None] if self.goal_similarity else None
        x, goal = self._standardize(x, goal)
        if self.goal_product:  # zero rows (unexplored nodes) stay zero
            x = torch.cat([x, x[:, : goal.shape[1]] * per_node(goal, batch)], dim=1)
        if similarity is not None:
            x = torch.cat([x, similarity], dim=1)
        edge_index, edge_attr = add_self_loops(
            edge_index, edge_attr, fill_value=IDENTITY_EDGE.to(edge_attr), num_nodes=x.shape[0]
        )
        h = F.relu(self.gat1(x, edge_index, edge_attr))
        h = F.relu(self.gat2(h, edge_index, edge_attr))
        if nodes is not None:
            h, batch = h[nodes], batch[nodes]
        weight_node, weight_goal = self.joint.weight[:, : self.hidden_dim], self.joint.weight[:, self.hidden_dim :]
        joint = F.linear(h, weight_node, self.joint.bias) + per_node(F.linear(goal, weight_goal), batch)
        return torch.sigmoid(self.out(F.relu(joint))).squeeze(1)

    def _standardize(self, x, goal):
        """Standardise the features of observed nodes (non-zero rows) and of the goals;
        with ``observed_flag``, append the column saying which nodes are observed."""
        observed = x.abs().amax(dim=1) > 0
        rows = x[observed]
        nodes, goal = self.standardize(torch.cat([rows, goal])).split([len(rows), len(goal)])
        out = torch.zeros_like(x)
        out[observed] = nodes
        if self.observed_flag:
            out = torch.cat([out, observed.to(out.dtype)[:, None]], dim=1)
        return out, goal


def frontier_ranking(
    predicted: torch.Tensor, true: torch.Tensor, frontier: torch.Tensor, batch: torch.Tensor, graphs: int
):
    """Per graph: is the frontier node with the lowest predicted distance a truly closest
    one? Nodes tied for the lowest prediction share the pick (the expected score of breaking
    the tie at random), so a constant prediction scores chance. Returns (hits, chance):
    chance is the share of truly-closest nodes among the frontier."""
    inf = torch.tensor(float("inf"), device=predicted.device)
    pred = torch.where(frontier, predicted, inf)
    truth = torch.where(frontier, true, inf)
    best_pred = scatter(pred, batch, dim=0, dim_size=graphs, reduce="min")
    best_true = scatter(truth, batch, dim=0, dim_size=graphs, reduce="min")
    closest = frontier & (truth <= best_true[batch] + 1e-6)
    picked = frontier & (pred <= best_pred[batch])

    def per_graph(mask):
        return scatter(mask.float(), batch, dim=0, dim_size=graphs, reduce="sum")

    hits = per_graph(picked & closest) / per_graph(picked)
    chance = per_graph(closest) / per_graph(frontier)
    return hits, chance


def spot_ranking(predicted: torch.Tensor, batch):
    """`frontier_ranking` over each graph's G_EA spots alone (the frontier an agent has) of
    ``batch`` (a PyG batch of `DistanceData` samples), ``predicted`` its nodes' distances.
    Returns (hits, chance, with_spots): the last says which graphs have a spot at all."""
    spots = batch.frontier & batch.spot
    hits, chance = frontier_ranking(predicted, batch.distance, spots, batch.batch, batch.num_graphs)
    with_spots = scatter(spots.float(), batch.batch, dim=0, dim_size=batch.num_graphs, reduce="sum") > 0
    return hits, chance, with_spots


def listwise_loss(predicted: torch.Tensor, true: torch.Tensor, batch: torch.Tensor, graphs: int, temperature: float):
    """ListNet's cross-entropy between each graph's frontier softmax over -predicted / T and
    the one over -true / T (distances in metres; ``batch``: each node's graph), averaged over
    graphs: low when the nodes are ordered as the truth orders them, whatever their offset.
    The agent picks the frontier's lowest prediction; MSE spends as much on nodes far away
    (29% of labels sit at the cap) as on the few that decide the pick."""

    def log_softmax(logits):
        top = per_node(scatter(logits, batch, dim=0, dim_size=graphs, reduce="max"), batch)
        total = per_node(scatter((logits - top).exp(), batch, dim=0, dim_size=graphs, reduce="sum"), batch)
        return logits - top - total.log()

    target = log_softmax(-true / temperature).exp()
    per_graph = scatter(-target * log_softmax(-predicted / temperature), batch, dim=0, dim_size=graphs, reduce="sum")
    present = scatter(torch.ones_like(true), batch, dim=0, dim_size=graphs, reduce="sum") > 0
    return per_graph[present].mean()


def start_from(network: DistanceNetwork, checkpoint: Path, key: str) -> None:
    """Copy the weights of ``checkpoint`` (a G_D network.pt, given by config key ``key``)
    into ``network``, refusing one trained with other network arguments."""
    from nrns.models.checkpoints import load_network

    trained = load_network(DistanceNetwork, checkpoint, key)
    differ = {k: (v, network.init_args[k]) for k, v in trained.init_args.items() if network.init_args[k] != v}
    if differ:
        found = ", ".join(f"{k} {a!r} (configured {b!r})" for k, (a, b) in sorted(differ.items()))
        raise CheckpointError(f"{checkpoint}: trained with other network arguments: {found} ({key})")
    network.load_state_dict(trained.state_dict())


class DistanceModule(StagedModule):
    """Trains a `DistanceNetwork`: MSE on frontier nodes only, Adam; with ``rank_weight``,
    plus a listwise ranking term over each graph's frontier (`listwise_loss`).

    Args:
        network: the plain network (default: the paper's).
        lr: Adam learning rate.
        weight_decay: Adam weight decay.
        rank_weight: weight of the listwise ranking term (0: MSE alone, the paper's).
        rank_temperature: metres of distance that make a factor e in the ranking term's
            softmax.
        init_from: network.pt of a trained G_D whose weights start the training (to
            fine-tune a G_D trained on videos on the agent's own maps); it must have been
            trained with the same network arguments.
    """

    monitor = ("val/rank_acc", "max")

    def __init__(
        self,
        network: DistanceNetwork | None = None,
        lr: float = 1e-4,
        weight_decay: float = 0.0,
        rank_weight: float = 0.0,
        rank_temperature: float = 0.5,
        init_from: Optional[Path] = None,
    ):
        super().__init__()
        self.save_hyperparameters(ignore=["network"])
        self.network = network if network is not None else DistanceNetwork()
        if init_from is not None:
            start_from(self.network, init_from, "model.init_args.init_from")
        self.lr = lr
        self.weight_decay = weight_decay
        self.rank_weight = rank_weight
        self.rank_temperature = rank_temperature

    @property
    def distance_cap(self) -> float:
        """The cap of the labels: the network's own (saved with it)."""
        return self.network.distance_cap

    def forward(self, batch, nodes=None):
        return self.network(batch.x, batch.edge_index, batch.edge_attr, batch.goal, batch.batch, nodes)

    def _step(self, batch, stage: str):
        size = batch.num_graphs
        label = self(batch, batch.frontier) if stage == "train" else self(batch)
        frontier_label = label if stage == "train" else label[batch.frontier]
        true = batch.distance[batch.frontier].clamp(max=self.distance_cap)
        loss = F.mse_loss(frontier_label, distance_to_label(true, self.distance_cap))
        if self.rank_weight:
            ranking = listwise_loss(
                label_to_distance(frontier_label, self.distance_cap),
                true,
                batch.batch[batch.frontier],
                size,
                self.rank_temperature,
            )
            self.log(f"{stage}/rank_loss", ranking, batch_size=size, sync_dist=stage != "train")
            loss = loss + self.rank_weight * ranking
        self.log(f"{stage}/loss", loss, batch_size=size, prog_bar=stage == "train", sync_dist=stage != "train")
        if stage != "train":
            predicted = label_to_distance(label, self.distance_cap)
            hits, chance = frontier_ranking(predicted, batch.distance, batch.frontier, batch.batch, size)
            self.log(f"{stage}/rank_acc", hits.mean(), batch_size=size, prog_bar=True, sync_dist=True)
            self.log(f"{stage}/rank_chance", chance.mean(), batch_size=size, sync_dist=True)
            hits, chance, with_spots = spot_ranking(predicted, batch)
            if with_spots.any():  # the frontier an agent has: G_EA's spots only
                count = int(with_spots.sum())
                self.log(f"{stage}/rank_acc_spots", hits[with_spots].mean(), batch_size=count, sync_dist=True)
                self.log(f"{stage}/rank_chance_spots", chance[with_spots].mean(), batch_size=count, sync_dist=True)
                # The same with each graph given the one before's goal: what G_D ranks without
                # looking at the goal (the shape of the walk alone).
                other = self.network(batch.x, batch.edge_index, batch.edge_attr, batch.goal.roll(1, 0), batch.batch)
                hits, _, _ = spot_ranking(label_to_distance(other, self.distance_cap), batch)
                self.log(
                    f"{stage}/rank_acc_spots_other_goal", hits[with_spots].mean(), batch_size=count, sync_dist=True
                )
            error = (predicted - batch.distance.clamp(max=self.distance_cap)).abs()[batch.frontier].mean()
            self.log(f"{stage}/distance_error_m", error, batch_size=size, sync_dist=True)
        return loss

    def predict_step(self, batch, batch_idx):
        """Predicted distance (metres) of every node, split per graph."""
        predicted = label_to_distance(self(batch), self.distance_cap)
        return list(predicted.split(torch.bincount(batch.batch, minlength=batch.num_graphs).tolist()))
