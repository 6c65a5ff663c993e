"""Lightning DataModules: G_D and G_T samples from graph folders made by `nrns data graphs`,
positive frame pairs for self-supervised encoder pretraining, and action sequences for the
behaviour-cloning baseline.

Train and validation graphs come from different datasets (train and val scene splits), so
validation measures held-out scenes. Samples are drawn once per setup, per scene, uniformly
without replacement, from a seeded generator.
"""

from __future__ import annotations

import math
import os
from collections import defaultdict
from pathlib import Path
from typing import Optional

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from nrns.agent.metric_map import MetricMapConfig
from nrns.data.graphs import VideoGraph, graphs_by_scene
from nrns.data.npz import gather_rows, npz_layout, stored_array
from nrns.data.samples import (
    FRONTIERS,
    GOAL_FRAMES,
    GOALS,
    SightRule,
    along_video,
    distance_candidates,
    distance_sample,
    observed_nodes,
    other_member_frame,
    sample_per_scene,
    sight_pairs,
)
from nrns.errors import ConfigError, GraphError
from nrns.geometry import pairwise_polar, relative_poses
from nrns.models.encoder_config import EncoderConfig


class _DistanceSamples(Dataset):
    """G_D samples, each made when asked for (in the DataLoader's workers) from its graph
    file and the rows of its exemplar (and goal) frames in the feature cache: what is held
    is (graph, start, t, goal, goal frame or -1) per sample and where each file's arrays lie
    (`npz_layout`: a graph is read with one ``pread``)."""

    def __init__(
        self, folder: Path, per_scene: int, seed: int, frontier: str, node_features: str, goals: str, goal_frame: str
    ):
        from nrns.data.features import FeatureStore

        store = FeatureStore.of_graphs(folder) if (node_features, goal_frame) != ("mean", "node") else None
        rng, frame_rng = np.random.default_rng(seed), np.random.default_rng([seed, 1])  # the same samples either way
        self.frontier, self.node_features, self.goal_frame = frontier, node_features, goal_frame
        self.graphs, self.frames, chosen = [], [], []
        for scene, paths in sorted(graphs_by_scene(folder).items()):
            graphs = [VideoGraph.load(path) for path in paths]  # one scene's graphs at a time
            candidates = [(i, *cut) for i, graph in enumerate(graphs) for cut in distance_candidates(graph, goals)]
            for i, start, t, goal in sample_per_scene({scene: candidates}, per_scene, rng):
                if observed_nodes(graphs[i], start, t, frontier)[2].any():
                    frame = other_member_frame(graphs[i], goal, frame_rng) if goal_frame == "member" else -1
                    chosen.append((len(self.graphs) + i, start, t, goal, frame))
            self.graphs += [npz_layout(path, GraphError) for path in paths]
            if store is not None:
                self.frames += [store.stored(graph.video_id) for graph in graphs]
        self.items = np.array(chosen, dtype=np.int64).reshape(-1, 5)

    def __len__(self):
        return len(self.items)

    def __getitem__(self, index):
        """One sample as a PyG `Data`, as a batch of it holds it."""
        from torch_geometric.data import Data

        tensors = {name: torch.from_numpy(value) for name, value in vars(self._samples([index])[0]).items()}
        return Data(**tensors | {"goal": tensors["goal"][None]})

    def __getitems__(self, indices: list[int]):
        """A batch, already collated (`distance_batch`)."""
        return distance_batch(self._samples(indices))

    @staticmethod
    def _frames(graph: VideoGraph, exemplar: bool, goal_frame: int) -> np.ndarray:
        """The frames a sample reads from the feature cache: its explored nodes' exemplars
        (``exemplar``), then its goal frame (when one is drawn, >= 0)."""
        exemplars = graph.frame[graph.explored] if exemplar else np.zeros(0, dtype=np.int64)
        return np.append(exemplars, [goal_frame] if goal_frame >= 0 else []).astype(np.int64)

    def _samples(self, indices: list[int]) -> list:
        """The samples of ``indices``; the frame rows of all of them (exemplars, goal frames)
        read with one `gather_rows` (the DataLoader asks for a whole batch at a time)."""
        items = self.items[np.asarray(indices, dtype=np.int64)]
        graphs = [VideoGraph.reread(self.graphs[number]) for number in items[:, 0]]
        features, goals = [None] * len(graphs), [None] * len(graphs)
        if self.frames:
            exemplar = self.node_features == "exemplar"  # one frame per explored node, as the agent encodes
            frames = [self._frames(graph, exemplar, goal) for graph, goal in zip(graphs, items[:, 4])]
            counts = [len(frame) for frame in frames]
            rows = gather_rows(self.frames, np.repeat(items[:, 0], counts), np.concatenate(frames))
            rows = np.split(rows, np.cumsum(counts)[:-1])
            if exemplar:
                features = [graph.feature.copy() for graph in graphs]
                for feature, graph, row in zip(features, graphs, rows):
                    feature[graph.explored] = row[: graph.explored.sum()]
            if self.goal_frame == "member":
                goals = [row[-1] for row in rows]
        return [
            distance_sample(graph, t, goal, self.frontier, feature, start, goal_feature)
            for (_, start, t, goal, _), graph, feature, goal_feature in zip(items.tolist(), graphs, features, goals)
        ]


def distance_batch(samples: list):
    """G_D samples as one PyG `Batch`, their graphs side by side: each sample's edges shifted
    by the nodes before it, ``batch`` and ``ptr`` saying whose each node is, ``goal`` one
    row per sample. What `Batch.from_data_list` makes of their `Data`, without making them."""
    from torch_geometric.data import Batch

    nodes = np.array([len(sample.x) for sample in samples], dtype=np.int64)
    ptr = np.concatenate([[0], np.cumsum(nodes)])
    joined = {
        name: torch.from_numpy(np.concatenate([getattr(sample, name) for sample in samples]))
        for name in ("x", "edge_attr", "frontier", "spot", "distance")
    }
    edges = np.concatenate([sample.edge_index + first for sample, first in zip(samples, ptr)], axis=1)
    return Batch(
        **joined,
        edge_index=torch.from_numpy(edges),
        goal=torch.from_numpy(np.stack([sample.goal for sample in samples])),
        batch=torch.from_numpy(np.repeat(np.arange(len(samples)), nodes)),
        ptr=torch.from_numpy(ptr),
    )


def as_collated(batch):
    """The collate function of a dataset whose ``__getitems__`` gives whole batches."""
    return batch


def default_workers() -> int:
    """DataLoader workers when none are given: one per core beyond the two that training's
    own threads keep busy, at most four. With no spare core a worker costs more than it
    reads (measured on 2 cores: G_T 1985 samples/s with one worker against 2980 without;
    docs/results.md), so items are then read in the training process."""
    return min(4, max(0, len(os.sched_getaffinity(0)) - 2))


class _SplitData(L.LightningDataModule):
    """Datasets per split, made when a stage first needs them: ``fit`` uses train and val,
    ``validate`` val, ``test`` and ``predict`` their own split. Subclasses say where each
    split comes from (`_sources`) and how a dataset is made from it (`_make`)."""

    empty_message = "no {name} sample could be made from it"
    drop_last = False
    min_workers = 0  # workers by default even without a spare core (`_workers`)
    collate = None  # the DataLoader's collate_fn (None: torch's default)

    def __init__(self):
        super().__init__()
        self.datasets: dict[str, Dataset] = {}

    def _sources(self) -> dict[str, tuple[Path, int]]:
        """(folder, sampling seed) of the train, val, test and predict splits."""
        raise NotImplementedError

    def _make(self, folder: Path, seed: int) -> Dataset:
        raise NotImplementedError

    def _loader(self, dataset: Dataset, shuffle: bool):
        return DataLoader(
            dataset,
            batch_size=self.hparams.batch_size,
            shuffle=shuffle,
            drop_last=self.drop_last,
            collate_fn=self.collate,
            **self._workers(),
        )

    def _workers(self) -> dict:
        """DataLoader worker settings: ``num_workers`` (None: `default_workers`, at least
        `min_workers`), kept alive across epochs."""
        workers = self.hparams.num_workers
        if workers is None:
            workers = max(self.min_workers, default_workers())
        return {"num_workers": workers, "persistent_workers": workers > 0}

    def setup(self, stage: str) -> None:
        wanted = {"fit": ("train", "val"), "validate": ("val",), "test": ("test",), "predict": ("predict",)}[stage]
        sources = self._sources()
        for split in wanted:
            if split not in self.datasets:
                folder, seed = sources[split]
                dataset = self._make(Path(folder), seed)
                if len(dataset) == 0:
                    raise ValueError(f"{folder}: " + self.empty_message.format(name=type(self).__name__))
                self.datasets[split] = dataset

    def train_dataloader(self):
        return self._loader(self.datasets["train"], True)

    def val_dataloader(self):
        return self._loader(self.datasets["val"], False)

    def test_dataloader(self):
        return self._loader(self.datasets["test"], False)

    def predict_dataloader(self):
        return self._loader(self.datasets["predict"], False)


class _GraphFolderData(_SplitData):
    """Splits read from graph folders; ``test`` and ``predict`` use the test folder (or val)."""

    empty_message = "no {name} sample could be made from these graphs"

    def _sources(self) -> dict[str, tuple[Path, int]]:
        h = self.hparams
        test = (h.test_graphs or h.val_graphs, h.seed + 2)
        return {"train": (h.train_graphs, h.seed), "val": (h.val_graphs, h.seed + 1), "test": test, "predict": test}


class _DatasetFolderData(_SplitData):
    """Splits read from video dataset folders; ``test`` and ``predict`` reuse val."""

    def _sources(self) -> dict[str, tuple[Path, int]]:
        h = self.hparams
        val = (h.val_dataset, h.seed + 1)
        return {"train": (h.train_dataset, h.seed), "val": val, "test": val, "predict": val}


NODE_FEATURES = ("mean", "exemplar")


class DistanceData(_GraphFolderData):
    """G_D samples: observed sub-graphs with their frontier and a goal.

    Args:
        train_graphs: graph folder of the training dataset.
        val_graphs: graph folder of a dataset of held-out scenes.
        test_graphs: graph folder for ``test``; None reuses ``val_graphs``.
        samples_per_scene: samples drawn per scene (paper: about 1k).
        frontier: ``spots``, G_EA's unexplored nodes only (the agent's frontier), or
            ``all``, with the explored nodes next to the visited ones not yet visited.
        node_features: ``mean``, each explored node's cluster mean, or ``exemplar``, its
            exemplar frame's feature (one frame, as the agent has).
        goals: ``any``, the walk from the video's start and any other explored node as the
            goal (the authors'), or ``unseen``, a stretch of the walk and a goal outside it,
            before or after (`nrns.data.samples.distance_candidates`).
        goal_frame: ``node``, the goal image's feature is the goal node's own (as its nodes
            are: with ``any`` goals, half of them equal a node's feature in the sub-graph), or
            ``member``, another frame of the goal node's cluster than its exemplar, as an
            agent's goal image is near a view it has, never one of them.
        batch_size: graphs per batch.
        num_workers: DataLoader workers, which read and decode the items; None: `default_workers`.
        seed: seed of the sampling.
    """

    def __init__(
        self,
        train_graphs: Path = Path("runs/data/apartment_videos/graphs/random-0-96x128"),
        val_graphs: Path = Path("runs/data/apartment_videos_val/graphs/random-0-96x128"),
        test_graphs: Optional[Path] = None,
        samples_per_scene: int = 1000,
        frontier: str = "spots",
        node_features: str = "exemplar",
        goals: str = "any",
        goal_frame: str = "node",
        batch_size: int = 32,
        num_workers: Optional[int] = None,
        seed: int = 0,
    ):
        super().__init__()
        _check_choice("frontier", frontier, FRONTIERS)
        _check_choice("node_features", node_features, NODE_FEATURES)
        _check_choice("goals", goals, GOALS)
        _check_choice("goal_frame", goal_frame, GOAL_FRAMES)
        self.save_hyperparameters()

    def _make(self, folder: Path, seed: int) -> Dataset:
        h = self.hparams
        return _DistanceSamples(folder, h.samples_per_scene, seed, h.frontier, h.node_features, h.goals, h.goal_frame)

    collate = staticmethod(as_collated)


class _AgentMapSamples(Dataset):
    """G_D samples from the agent's maps (`nrns.data.agent_maps`): (episode file, decision)
    per sample, the episodes taken in turn, each file read when a batch asks for it."""

    def __init__(self, folder: Path, per_episode: int | None, seed: int):
        from nrns.data.agent_maps import MAPS, EpisodeMaps

        paths = sorted((folder / MAPS).glob("*.npz"))
        if not paths:
            raise GraphError(f"{folder}: no agent maps in {folder / MAPS} (make them with `nrns data agent-maps`)")
        rng = np.random.default_rng(seed)
        chosen, self.layouts = [], []
        for number, path in enumerate(paths):
            maps = EpisodeMaps.load(path)
            self.layouts.append(npz_layout(path, GraphError))
            usable = [d for d in range(maps.decisions) if maps.frontier(d).any()]
            if per_episode is not None and len(usable) > per_episode:
                usable = sorted(rng.choice(usable, per_episode, replace=False).tolist())
            chosen += [(number, d) for d in usable]
        items = np.array(chosen, dtype=np.int64).reshape(-1, 2)
        # Episode by episode in turn (every first decision, then every second, ...), so that
        # neighbours in an unshuffled (val) batch have other goals: validation's "another
        # graph's goal" is its neighbour's.
        self.items = items[np.lexsort((items[:, 0], items[:, 1]))]

    def __len__(self):
        return len(self.items)

    def __getitems__(self, indices: list[int]):
        """A batch, already collated (`distance_batch`); each file read once."""
        from nrns.data.agent_maps import EpisodeMaps

        items = self.items[np.asarray(indices, dtype=np.int64)]
        files = {number: EpisodeMaps.reread(self.layouts[number]) for number in set(items[:, 0].tolist())}
        return distance_batch([files[number].sample(decision) for number, decision in items.tolist()])


class AgentMapData(_SplitData):
    """G_D samples from the maps an agent builds (`nrns data agent-maps`): every decision's
    map, its frontier the unexplored nodes (G_EA's spots) on the navigable floor, labelled
    with true geodesic distances.

    Args:
        train_maps: agent-map folder of episodes in training scenes.
        val_maps: agent-map folder of episodes in held-out scenes.
        test_maps: agent-map folder for ``test``; None reuses ``val_maps``.
        decisions_per_episode: decisions drawn per episode (seeded); None: all of them.
        batch_size: graphs per batch.
        num_workers: DataLoader workers; None: `default_workers`.
        seed: seed of the sampling.
    """

    empty_message = "no decision with a frontier in these maps"
    collate = staticmethod(as_collated)

    def __init__(
        self,
        train_maps: Path = Path("runs/data/agent_maps_train"),
        val_maps: Path = Path("runs/data/agent_maps_val"),
        test_maps: Optional[Path] = None,
        decisions_per_episode: Optional[int] = None,
        batch_size: int = 32,
        num_workers: Optional[int] = None,
        seed: int = 0,
    ):
        super().__init__()
        if decisions_per_episode is not None and decisions_per_episode < 1:
            raise ConfigError(f"data.init_args.decisions_per_episode is {decisions_per_episode}, expected at least 1")
        self.save_hyperparameters()

    def _sources(self) -> dict[str, tuple[Path, int]]:
        h = self.hparams
        test = (h.test_maps or h.val_maps, h.seed + 2)
        return {"train": (h.train_maps, h.seed), "val": (h.val_maps, h.seed + 1), "test": test, "predict": test}

    def _make(self, folder: Path, seed: int) -> Dataset:
        return _AgentMapSamples(folder, self.hparams.decisions_per_episode, seed)


def _check_choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ConfigError(f"data.init_args.{name} is {value!r}, expected one of {', '.join(choices)}")


def _balanced(switch: np.ndarray, count: int, rng: np.random.Generator, positive_fraction: float) -> np.ndarray:
    """Indices of goals in sight and out of sight in the ratio ``positive_fraction``,
    ``count`` in all at most, drawn without replacement."""
    positives, negatives = np.nonzero(switch > 0.5)[0], np.nonzero(switch <= 0.5)[0]
    total = min(count, len(positives) / positive_fraction, len(negatives) / (1 - positive_fraction))
    sizes = (int(total * positive_fraction), int(total * (1 - positive_fraction)))
    return np.sort(
        np.concatenate([rng.choice(items, size=n, replace=False) for items, n in zip((positives, negatives), sizes)])
    )


TARGET_VIEWS = ("frames", "nodes")


def _target_views(folder: Path, paths: list[Path], views: str, stride: int):
    """Per graph file: where the features of the views G_T pairs are made of lie (a
    `StoredArray` and each view's row in it), their planar poses and metres along the video
    between them: every ``stride``-th frame (its own feature and odometry), or the explored
    nodes (cluster means and poses)."""
    if views == "nodes":
        for path in paths:
            graph = VideoGraph.load(path)
            explored = np.nonzero(graph.explored)[0]
            pose, along = graph.pose[explored], graph.distance[np.ix_(explored, explored)]
            yield stored_array(path, "feature", GraphError), explored, pose, along
        return
    from nrns.data.features import FeatureStore

    store = FeatureStore.of_graphs(folder)
    for path in paths:  # a dataset's graph files are named by video id (`iter_graphs`)
        odometry = store.dataset.motion(path.stem)["odometry"]
        frames = np.arange(0, len(odometry), stride)
        yield store.stored(path.stem), frames, odometry[frames], along_video(odometry, frames)


_PAIR_LABELS = ("switch", "distance", "bearing", "in_view")


class _TargetPairs(Dataset):
    """G_T pairs; the two views' features are read from their files when an item is asked
    for: what is held is the labels, the file and the two rows of each pair."""

    def __init__(
        self,
        folder: Path,
        per_scene: int,
        seed: int,
        views: str,
        stride: int,
        rule: SightRule,
        positive_fraction: float,
    ):
        rng = np.random.default_rng(seed)
        self.sources, columns = [], defaultdict(list)
        for _, paths in sorted(graphs_by_scene(folder).items()):  # one scene's pairs at a time
            videos = list(_target_views(folder, paths, views, stride))
            pairs = [sight_pairs(poses, along, rule) for _, _, poses, along in videos]
            merged = {
                "source": np.concatenate([np.full(len(p.switch), len(self.sources) + i) for i, p in enumerate(pairs)]),
                "current": np.concatenate([rows[p.current] for (_, rows, _, _), p in zip(videos, pairs)]),
                "goal": np.concatenate([rows[p.goal] for (_, rows, _, _), p in zip(videos, pairs)]),
                **{name: np.concatenate([getattr(p, name) for p in pairs]) for name in _PAIR_LABELS},
            }
            chosen = _balanced(merged["switch"], per_scene, rng, positive_fraction)
            for name, values in merged.items():
                columns[name].append(values[chosen])
            self.sources += [source for source, _, _, _ in videos]
        self.index = {name: np.concatenate(values) for name, values in columns.items()}

    def __len__(self):
        return len(self.index.get("switch", ()))

    def __getitem__(self, index):
        return {name: values[0] for name, values in self.__getitems__([index]).items()}

    def __getitems__(self, indices: list[int]) -> dict[str, torch.Tensor]:
        """A batch, already collated (the DataLoader asks for a whole batch at a time and
        `as_collated` passes it on), its views read with `gather_rows`."""
        indices = np.asarray(indices)
        sources = np.repeat(self.index["source"][indices], 2)
        rows = np.stack([self.index["current"][indices], self.index["goal"][indices]], axis=1)
        views = torch.from_numpy(gather_rows(self.sources, sources, rows).reshape(len(indices), 2, -1))
        labels = {name: torch.from_numpy(np.ascontiguousarray(self.index[name][indices])) for name in _PAIR_LABELS}
        return {"current": views[:, 0], "goal": views[:, 1], **labels}


class TargetData(_GraphFolderData):
    """G_T pairs of views of one video, ``positive_fraction`` of them with the goal in sight:
    single frames (``views: frames``, every ``frame_stride``-th, with the features the
    graphs were built from: what the agent gives G_T) or explored graph nodes (``views:
    nodes``, cluster means). Labels follow ``sight`` (`nrns.data.samples.SightRule`).

    Args:
        train_graphs: graph folder of the training dataset.
        val_graphs: graph folder of a dataset of held-out scenes.
        test_graphs: graph folder for ``test``; None reuses ``val_graphs``.
        samples_per_scene: pairs drawn per scene.
        views: ``frames`` or ``nodes``.
        frame_stride: with ``views: frames``, frames apart of the views used.
        sight: when the goal counts as in sight.
        positive_fraction: share of pairs with the goal in sight (the agent asks G_T far
            more often out of sight than in: fewer positives, fewer false alarms).
        batch_size: pairs per batch.
        num_workers: DataLoader workers, which read and decode the items; None: `default_workers`.
        seed: seed of the sampling.
    """

    collate = staticmethod(as_collated)

    def __init__(
        self,
        train_graphs: Path = Path("runs/data/apartment_videos/graphs/random-0-96x128"),
        val_graphs: Path = Path("runs/data/apartment_videos_val/graphs/random-0-96x128"),
        test_graphs: Optional[Path] = None,
        samples_per_scene: int = 1000,
        views: str = "frames",
        frame_stride: int = 3,
        sight: SightRule = SightRule(),
        positive_fraction: float = 0.25,
        batch_size: int = 256,
        num_workers: Optional[int] = None,
        seed: int = 0,
    ):
        super().__init__()
        _check_choice("views", views, TARGET_VIEWS)
        if not 0.0 < positive_fraction < 1.0:
            raise ConfigError(f"data.init_args.positive_fraction is {positive_fraction}, expected between 0 and 1")
        if frame_stride < 1:
            raise ConfigError(f"data.init_args.frame_stride is {frame_stride}, expected at least 1")
        self.save_hyperparameters()
        self.sight = sight  # hparams hold it as a plain dict

    def _make(self, folder: Path, seed: int) -> Dataset:
        h = self.hparams
        return _TargetPairs(folder, h.samples_per_scene, seed, h.views, h.frame_stride, self.sight, h.positive_fraction)


def pose_positive_pairs(
    odometry: np.ndarray, max_distance: float, max_heading_deg: float, min_gap: int = 2
) -> np.ndarray:
    """(P, 2) frame index pairs of one video that are close in pose but at least
    ``min_gap`` frames apart (so that a pair is more than two copies of one view)."""
    distance, _, turn = pairwise_polar(odometry)
    frames = np.arange(len(odometry))
    gap = np.abs(frames[:, None] - frames[None])
    close = (distance <= max_distance) & (turn <= math.radians(max_heading_deg)) & (gap >= min_gap)
    return np.argwhere(np.triu(close))


def pose_partners(odometry: np.ndarray, firsts: np.ndarray, pose_range: float, rng: np.random.Generator) -> np.ndarray:
    """For each frame index in ``firsts``, another frame of the video whose odometry position
    is within ``pose_range`` metres of it, whatever its heading, drawn at random (the frame
    itself where no other is that near)."""
    partners = np.empty(len(firsts), dtype=np.int64)
    for i, first in enumerate(firsts):
        near = np.flatnonzero(np.linalg.norm(odometry[:, :2] - odometry[first, :2], axis=1) <= pose_range)
        near = near[near != first]
        partners[i] = rng.choice(near) if len(near) else first
    return partners


class _FramePairs(Dataset):
    """Positive frame pairs; each item also gives where its first frame was: (video number,
    odometry x, y, heading), so that the loss can tell which other pairs of a batch are
    truly elsewhere. With a ``pose_range``, each item also gives a third frame of the video
    within that many metres of the first and its pose in the first's body frame (ahead,
    left, turn), for `ContrastivePretraining`'s relative-pose term. Frames are read from the
    shards when an item is asked for (in the DataLoader's workers): what is held is the
    pairs and where each video's frames lie."""

    def __init__(
        self,
        root: Path,
        pairs_per_video: int,
        max_distance: float,
        max_heading_deg: float,
        seed: int,
        pose_range: float,
    ):
        from nrns.data.shards import VideoDataset

        dataset = VideoDataset(root)
        rng = np.random.default_rng(seed)
        self.videos, pairs, places, relative, self.scenes = [], [], [], [], []
        for number, video_id in enumerate(dataset.video_ids):
            motion, frames = dataset.stored(video_id)
            odometry = motion["odometry"]
            candidates = pose_positive_pairs(odometry, max_distance, max_heading_deg)
            if len(candidates):
                picks = candidates[
                    rng.choice(len(candidates), size=min(pairs_per_video, len(candidates)), replace=False)
                ]
                thirds = pose_partners(odometry, picks[:, 0], pose_range, rng) if pose_range else picks[:, 0]
                pairs.append(np.column_stack([np.full(len(picks), len(self.videos)), picks, thirds]))
                places.append(np.column_stack([np.full(len(picks), number), odometry[picks[:, 0]]]))
                if pose_range:
                    relative.append(relative_poses(odometry[picks[:, 0]], odometry[thirds]))
                self.scenes += [dataset.entry(video_id)["scene"]] * len(picks)
                self.videos.append(frames)
        self.pose_range = pose_range
        self.pairs = np.concatenate(pairs) if pairs else np.zeros((0, 4), dtype=np.int64)
        self.places = torch.from_numpy(np.concatenate(places)).float() if places else torch.zeros(0, 4)
        self.relative = torch.from_numpy(np.concatenate(relative)).float() if relative else torch.zeros(0, 3)

    def __len__(self):
        return len(self.pairs)

    def __getitem__(self, index):
        video, a, b, c = self.pairs[index]
        frames = self.videos[video]
        item = torch.from_numpy(frames.frame(a)), torch.from_numpy(frames.frame(b)), self.places[index]
        if self.pose_range:
            return *item, torch.from_numpy(frames.frame(c)), self.relative[index]
        return item


class SceneBatches(torch.utils.data.Sampler):
    """Batches of pairs from one scene each (every scene's pairs shuffled and cut into full
    batches, the batches shuffled, anew each epoch): the other pairs of a batch are other
    places of the same scene, hard negatives, not frames of another scene. A scene with
    fewer pairs than a batch gives none. One process only (not sharded for DDP)."""

    def __init__(self, scenes: list[str], batch_size: int, seed: int):
        self.by_scene = defaultdict(list)
        for index, scene in enumerate(scenes):
            self.by_scene[scene].append(index)
        self.batch_size, self.seed, self.epoch = batch_size, seed, 0

    def set_epoch(self, epoch: int) -> None:
        """Lightning calls this before each epoch, a resumed run too."""
        self.epoch = epoch

    def _batches(self, rng: np.random.Generator) -> list[list[int]]:
        batches = []
        for scene in sorted(self.by_scene):
            order = rng.permutation(self.by_scene[scene])
            batches += [
                order[i : i + self.batch_size].tolist()
                for i in range(0, len(order) - self.batch_size + 1, self.batch_size)
            ]
        return [batches[i] for i in rng.permutation(len(batches))]

    def __iter__(self):
        return iter(self._batches(np.random.default_rng((self.seed, self.epoch))))

    def __len__(self):
        return sum(len(items) // self.batch_size for items in self.by_scene.values())


BATCHES = ("scene", "mixed")


class FramePairData(_DatasetFolderData):
    """Positive frame pairs from passive videos (frames read from the shards as needed).

    Args:
        train_dataset: dataset folder of training scenes.
        val_dataset: dataset folder of held-out scenes.
        pairs_per_video: positive pairs drawn per video.
        max_distance: metres between the two frames of a positive pair.
        max_heading_deg: degrees between their headings.
        batches: ``scene``, training batches drawn within one scene (`SceneBatches`), or
            ``mixed``, across scenes (easy negatives: which scene a frame is from tells
            them apart); validation batches are mixed.
        pose_range: metres (0: off): each pair also brings a third frame of its video
            within this distance of its first, any way it faces, with its pose in the
            first's frame, for the model's relative-pose term (``pose_weight``).
        batch_size: pairs per batch (the other pairs are the negatives).
        num_workers: DataLoader workers, which read and decode the items; None: `default_workers`.
        seed: seed of the pair sampling.
    """

    empty_message = "no two frames of a video are close enough in pose to make a positive pair"
    drop_last = True
    min_workers = 1  # PNG decoding: one worker beside training pays even on 2 cores (+9% there)

    def __init__(
        self,
        train_dataset: Path = Path("runs/data/apartment_videos"),
        val_dataset: Path = Path("runs/data/apartment_videos_val"),
        pairs_per_video: int = 20,
        max_distance: float = 0.5,
        max_heading_deg: float = 20.0,
        batches: str = "mixed",
        pose_range: float = 0.0,
        batch_size: int = 64,
        num_workers: Optional[int] = None,
        seed: int = 0,
    ):
        super().__init__()
        _check_choice("batches", batches, BATCHES)
        if pose_range < 0:
            raise ConfigError(f"data.init_args.pose_range is {pose_range}, expected metres at or above 0 (0: off)")
        self.save_hyperparameters()

    def _make(self, folder: Path, seed: int) -> Dataset:
        h = self.hparams
        return _FramePairs(folder, h.pairs_per_video, h.max_distance, h.max_heading_deg, seed, h.pose_range)

    def train_dataloader(self):
        h = self.hparams
        if h.batches == "mixed":
            return super().train_dataloader()
        if self.trainer is not None and self.trainer.world_size > 1:
            raise ConfigError(
                "data.init_args.batches: scene trains on one process; use batches: mixed with several processes"
            )
        sampler = SceneBatches(self.datasets["train"].scenes, h.batch_size, h.seed)
        return DataLoader(self.datasets["train"], batch_sampler=sampler, **self._workers())


class _ActionSequences(Dataset):
    """Segments of passive videos with known actions: features of frames ``start..end``,
    the goal (frame ``end``'s feature), the video's actions, and STOP at ``end``; with a
    ``metric_map``, each frame's map too (cached, `nrns.data.features.MapStore`). Features
    and maps are read from their caches when an item is asked for; what is held is the
    segments, the actions and where the caches lie."""

    def __init__(self, root: Path, encoder, sequences_per_video: int, max_length: int, seed: int, metric_map=None):
        from nrns.data.features import FeatureStore, MapStore
        from nrns.data.shards import VideoDataset

        dataset = VideoDataset(root)
        store = FeatureStore(dataset, encoder).compute(progress=False)
        actions = {}
        for video_id in dataset.video_ids:
            action = dataset.motion(video_id)["action"]
            if len(action) >= 2 and (action >= 0).all():  # else no actions recorded (real-world video)
                actions[video_id] = action
        maps = None
        if metric_map is not None:
            maps = MapStore(dataset, metric_map, _map_camera(root)).compute(progress=False, video_ids=list(actions))
        rng = np.random.default_rng(seed)
        self.max_length = max_length
        self.features, self.actions, self.maps, segments = [], [], [], []
        for video_id, action in actions.items():
            index = len(self.features)
            self.features.append(store.stored(video_id))
            self.actions.append(action)
            if maps is not None:
                self.maps.append(maps.stored(video_id))
            for _ in range(sequences_per_video):
                end = int(rng.integers(1, len(action)))
                start = max(0, end - int(rng.integers(1, max_length)))
                segments.append((index, start, end))
        self.segments = np.array(segments, dtype=np.int64).reshape(-1, 3)

    def __len__(self):
        return len(self.segments)

    def __getitem__(self, index):
        video, start, end = (int(v) for v in self.segments[index])
        length = end - start + 1
        features = torch.from_numpy(self.features[video].read(start, end + 1).copy())
        current = torch.zeros(self.max_length, features.shape[1])
        current[:length] = features
        action = torch.zeros(self.max_length, dtype=torch.long)
        action[: length - 1] = torch.from_numpy(self.actions[video][start:end].astype(np.int64))
        mask = torch.zeros(self.max_length, dtype=torch.bool)
        mask[:length] = True
        item = {"current": current, "goal": features[-1], "action": action, "mask": mask}
        if self.maps:
            maps = torch.from_numpy(self.maps[video].read(start, end + 1).copy())
            item["map"] = torch.zeros((self.max_length, *maps.shape[1:]), dtype=torch.uint8)
            item["map"][:length] = maps
        return item


def _map_camera(root: Path):
    """The camera a generated dataset was recorded with; metric maps need its depth."""
    from nrns.viz.video import dataset_world

    world = dataset_world(root)
    if world is None:
        raise ConfigError(f"{root}: data.init_args.metric_map needs depth and a camera; this dataset has none")
    return world.camera


class BehaviorData(_DatasetFolderData):
    """Action sequences from passive videos for the behaviour-cloning baseline (frame
    features cached per dataset and encoder, as graph building does, and metric maps per
    dataset and map settings).

    Args:
        train_dataset: dataset folder of training scenes.
        val_dataset: dataset folder of held-out scenes.
        encoder: the frozen image encoder.
        sequences_per_video: segments drawn per video.
        max_length: frames per segment at most (the last one is the goal).
        batch_size: segments per batch.
        num_workers: DataLoader workers, which read and decode the items; None: `default_workers`.
        seed: seed of the segment sampling.
        metric_map: the metric map of each frame, for BC w/ ResNet + Metric Map (the
            network's own); None for BC w/ ResNet + GRU.
    """

    empty_message = "no video with recorded actions to clone"

    def __init__(
        self,
        train_dataset: Path = Path("runs/data/apartment_videos"),
        val_dataset: Path = Path("runs/data/apartment_videos_val"),
        encoder: EncoderConfig = EncoderConfig(),
        sequences_per_video: int = 50,
        max_length: int = 40,
        batch_size: int = 32,
        num_workers: Optional[int] = None,
        seed: int = 0,
        metric_map: Optional[MetricMapConfig] = None,
    ):
        super().__init__()
        self.save_hyperparameters()
        self.encoder = encoder  # hparams hold it as a plain dict
        self.metric_map = MetricMapConfig(**metric_map) if isinstance(metric_map, dict) else metric_map

    def _make(self, folder: Path, seed: int) -> Dataset:
        h = self.hparams
        return _ActionSequences(folder, self.encoder, h.sequences_per_video, h.max_length, seed, self.metric_map)
