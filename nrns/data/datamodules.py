"""Lightning DataModules: G_D and G_T samples from graph folders made by `nrns data graphs`,
positive frame pairs for self-supervised encoder pretraining, and action sequences for the
behaviour-cloning baseline.

Train and validation graphs come from different datasets (train and val scene splits), so
validation measures held-out scenes. Samples are drawn once per setup, per scene, uniformly
without replacement, from a seeded generator.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Optional

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from nrns.data.graphs import VideoGraph, load_graphs
from nrns.data.samples import distance_candidates, distance_sample, sample_per_scene, target_pairs
from nrns.models.encoder import FEATURE_DIM, EncoderConfig


class _DistanceSamples(Dataset):
    def __init__(self, graphs: list[VideoGraph], per_scene: int, seed: int):
        from torch_geometric.data import Data

        by_scene: dict[str, list] = defaultdict(list)
        for index, graph in enumerate(graphs):
            by_scene[graph.scene] += [(index, t, goal) for t, goal in distance_candidates(graph)]
        chosen = sample_per_scene(by_scene, per_scene, np.random.default_rng(seed))
        self.items = []
        for index, t, goal in chosen:
            sample = distance_sample(graphs[index], t, goal)
            if sample is None:
                continue
            self.items.append(
                Data(
                    x=torch.from_numpy(sample.x),
                    edge_index=torch.from_numpy(sample.edge_index),
                    edge_attr=torch.from_numpy(sample.edge_attr),
                    goal=torch.from_numpy(sample.goal)[None],
                    frontier=torch.from_numpy(sample.frontier),
                    distance=torch.from_numpy(sample.distance),
                )
            )

    def __len__(self):
        return len(self.items)

    def __getitem__(self, index):
        return self.items[index]


class _SplitData(L.LightningDataModule):
    """Datasets per split, made when a stage first needs them: ``fit`` uses train and val,
    ``validate`` val, ``test`` and ``predict`` their own split. Subclasses say where each
    split comes from (`_sources`) and how a dataset is made from it (`_make`)."""

    empty_message = "no {name} sample could be made from it"
    drop_last = False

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
            num_workers=self.hparams.num_workers,
        )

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


class DistanceData(_GraphFolderData):
    """G_D samples: observed sub-graphs with their frontier and a goal.

    Args:
        train_graphs: graph folder of the training dataset.
        val_graphs: graph folder of a dataset of held-out scenes.
        test_graphs: graph folder for ``test``; None reuses ``val_graphs``.
        samples_per_scene: samples drawn per scene (paper: about 1k).
        batch_size: graphs per batch.
        num_workers: DataLoader workers.
        seed: seed of the sampling.
    """

    def __init__(
        self,
        train_graphs: Path = Path("runs/data/apartment_videos/graphs/random-0-96x128"),
        val_graphs: Path = Path("runs/data/apartment_videos_val/graphs/random-0-96x128"),
        test_graphs: Optional[Path] = None,
        samples_per_scene: int = 1000,
        batch_size: int = 32,
        num_workers: int = 0,
        seed: int = 0,
    ):
        super().__init__()
        self.save_hyperparameters()

    def _make(self, folder: Path, seed: int) -> Dataset:
        return _DistanceSamples(load_graphs(folder), self.hparams.samples_per_scene, seed)

    def _loader(self, dataset: Dataset, shuffle: bool):
        from torch_geometric.loader import DataLoader as GraphLoader

        return GraphLoader(
            dataset, batch_size=self.hparams.batch_size, shuffle=shuffle, num_workers=self.hparams.num_workers
        )


def _balanced(pairs: list, count: int, rng: np.random.Generator) -> list:
    """As many goals in sight as out of sight, ``count`` in all at most, without replacement."""
    positives = [p for p in pairs if p.switch > 0.5]
    negatives = [p for p in pairs if p.switch <= 0.5]
    keep = min(len(positives), len(negatives), count // 2)

    def pick(items):
        return [items[i] for i in sorted(rng.choice(len(items), size=keep, replace=False))]

    return pick(positives) + pick(negatives)


class _TargetPairs(Dataset):
    def __init__(self, graphs: list[VideoGraph], per_scene: int, seed: int, positive_distance: float):
        by_scene: dict[str, list] = defaultdict(list)
        for graph in graphs:
            by_scene[graph.scene] += target_pairs(graph, positive_distance)
        rng = np.random.default_rng(seed)
        pairs = [pair for scene in sorted(by_scene) for pair in _balanced(by_scene[scene], per_scene, rng)]
        self.current = torch.tensor(
            np.stack([p.current for p in pairs]) if pairs else np.zeros((0, FEATURE_DIM)), dtype=torch.float32
        )
        self.goal = torch.tensor(
            np.stack([p.goal for p in pairs]) if pairs else np.zeros((0, FEATURE_DIM)), dtype=torch.float32
        )
        self.switch = torch.tensor([p.switch for p in pairs], dtype=torch.float32)
        self.distance = torch.tensor([p.distance for p in pairs], dtype=torch.float32)
        self.bearing = torch.tensor([p.bearing for p in pairs], dtype=torch.float32)

    def __len__(self):
        return len(self.switch)

    def __getitem__(self, index):
        return {
            "current": self.current[index],
            "goal": self.goal[index],
            "switch": self.switch[index],
            "distance": self.distance[index],
            "bearing": self.bearing[index],
        }


class TargetData(_GraphFolderData):
    """G_T pairs of node features, balanced between goals in sight and out of sight.

    Args:
        train_graphs: graph folder of the training dataset.
        val_graphs: graph folder of a dataset of held-out scenes.
        test_graphs: graph folder for ``test``; None reuses ``val_graphs``.
        samples_per_scene: pairs drawn per scene.
        positive_distance: metres within which a goal in the field of view is in sight.
        batch_size: pairs per batch.
        num_workers: DataLoader workers.
        seed: seed of the sampling.
    """

    def __init__(
        self,
        train_graphs: Path = Path("runs/data/apartment_videos/graphs/random-0-96x128"),
        val_graphs: Path = Path("runs/data/apartment_videos_val/graphs/random-0-96x128"),
        test_graphs: Optional[Path] = None,
        samples_per_scene: int = 1000,
        positive_distance: float = 2.0,
        batch_size: int = 256,
        num_workers: int = 0,
        seed: int = 0,
    ):
        super().__init__()
        self.save_hyperparameters()

    def _make(self, folder: Path, seed: int) -> Dataset:
        return _TargetPairs(load_graphs(folder), self.hparams.samples_per_scene, seed, self.hparams.positive_distance)


def pose_positive_pairs(
    odometry: np.ndarray, max_distance: float, max_heading_deg: float, min_gap: int = 2
) -> np.ndarray:
    """(P, 2) frame index pairs of one video that are close in pose but at least
    ``min_gap`` frames apart (so that a pair is more than two copies of one view)."""
    xy, heading = odometry[:, :2], odometry[:, 2]
    distance = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    turn = np.abs(np.angle(np.exp(1j * (heading[:, None] - heading[None]))))
    frames = np.arange(len(odometry))
    gap = np.abs(frames[:, None] - frames[None])
    close = (distance <= max_distance) & (turn <= math.radians(max_heading_deg)) & (gap >= min_gap)
    return np.argwhere(np.triu(close))


class _FramePairs(Dataset):
    def __init__(self, root: Path, pairs_per_video: int, max_distance: float, max_heading_deg: float, seed: int):
        from nrns.data.shards import VideoDataset

        dataset = VideoDataset(root)
        rng = np.random.default_rng(seed)
        self.frames, self.pairs = [], []
        offset = 0
        for video in dataset:
            pairs = pose_positive_pairs(video.odometry, max_distance, max_heading_deg)
            if len(pairs):
                picks = pairs[rng.choice(len(pairs), size=min(pairs_per_video, len(pairs)), replace=False)]
                self.pairs.append(picks + offset)
            self.frames.append(torch.from_numpy(video.rgb))
            offset += video.frames
        self.frames = torch.cat(self.frames)
        self.pairs = torch.from_numpy(np.concatenate(self.pairs)) if self.pairs else torch.zeros(0, 2, dtype=torch.long)

    def __len__(self):
        return len(self.pairs)

    def __getitem__(self, index):
        a, b = self.pairs[index]
        return self.frames[a], self.frames[b]


class FramePairData(_DatasetFolderData):
    """Positive frame pairs from passive videos (frames held in memory as uint8).

    Args:
        train_dataset: dataset folder of training scenes.
        val_dataset: dataset folder of held-out scenes.
        pairs_per_video: positive pairs drawn per video.
        max_distance: metres between the two frames of a positive pair.
        max_heading_deg: degrees between their headings.
        batch_size: pairs per batch (the other pairs are the negatives).
        num_workers: DataLoader workers.
        seed: seed of the pair sampling.
    """

    empty_message = "no two frames of a video are close enough in pose to make a positive pair"
    drop_last = True

    def __init__(
        self,
        train_dataset: Path = Path("runs/data/apartment_videos"),
        val_dataset: Path = Path("runs/data/apartment_videos_val"),
        pairs_per_video: int = 20,
        max_distance: float = 0.5,
        max_heading_deg: float = 20.0,
        batch_size: int = 64,
        num_workers: int = 0,
        seed: int = 0,
    ):
        super().__init__()
        self.save_hyperparameters()

    def _make(self, folder: Path, seed: int) -> Dataset:
        h = self.hparams
        return _FramePairs(folder, h.pairs_per_video, h.max_distance, h.max_heading_deg, seed)


class _ActionSequences(Dataset):
    """Segments of passive videos with known actions: features of frames ``start..end``,
    the goal (frame ``end``'s feature), the video's actions, and STOP at ``end``."""

    def __init__(self, root: Path, encoder, sequences_per_video: int, max_length: int, seed: int):
        from nrns.data.features import FeatureStore
        from nrns.data.shards import VideoDataset

        dataset = VideoDataset(root)
        store = FeatureStore(dataset, encoder).compute(progress=False)
        rng = np.random.default_rng(seed)
        self.max_length = max_length
        self.features, self.actions, self.segments = [], [], []
        for video_id in dataset.video_ids:
            actions = dataset.motion(video_id)["action"]
            if len(actions) < 2 or (actions < 0).any():
                continue  # no actions recorded (real-world video): nothing to clone
            index = len(self.features)
            self.features.append(torch.from_numpy(store.get(video_id)))
            self.actions.append(torch.from_numpy(actions.astype(np.int64)))
            for _ in range(sequences_per_video):
                end = int(rng.integers(1, len(actions)))
                start = max(0, end - int(rng.integers(1, max_length)))
                self.segments.append((index, start, end))

    def __len__(self):
        return len(self.segments)

    def __getitem__(self, index):
        video, start, end = self.segments[index]
        length = end - start + 1
        current = torch.zeros(self.max_length, self.features[video].shape[1])
        current[:length] = self.features[video][start : end + 1]
        action = torch.zeros(self.max_length, dtype=torch.long)
        action[: length - 1] = self.actions[video][start:end]
        mask = torch.zeros(self.max_length, dtype=torch.bool)
        mask[:length] = True
        return {"current": current, "goal": self.features[video][end], "action": action, "mask": mask}


class BehaviorData(_DatasetFolderData):
    """Action sequences from passive videos for the behaviour-cloning baseline (frame
    features cached per dataset and encoder, as graph building does).

    Args:
        train_dataset: dataset folder of training scenes.
        val_dataset: dataset folder of held-out scenes.
        encoder: the frozen image encoder.
        sequences_per_video: segments drawn per video.
        max_length: frames per segment at most (the last one is the goal).
        batch_size: segments per batch.
        num_workers: DataLoader workers.
        seed: seed of the segment sampling.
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
        num_workers: int = 0,
        seed: int = 0,
    ):
        super().__init__()
        self.save_hyperparameters()
        self.encoder = encoder  # hparams hold it as a plain dict

    def _make(self, folder: Path, seed: int) -> Dataset:
        h = self.hparams
        return _ActionSequences(folder, self.encoder, h.sequences_per_video, h.max_length, seed)
