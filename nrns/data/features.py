"""Encoder features of a dataset's frames, computed once and cached beside the dataset.

``DATASET/features/<encoder key>/<video_id>.npz`` holds ``features``, float32 (T, 512), and
``source_sha256``, the checksum of the shard they were computed from; the key names the
encoder checkpoint's hash (or its random seed) and the input resolution, so other weights
never read stale features. Files are written atomically. A cache is rebuildable: a rerun
computes what is missing, and a cache that is damaged, or that was made from a shard since
replaced, is said and computed again.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from nrns.data.npz import read_npz, scalar_text, write_npz
from nrns.data.shards import MANIFEST, VideoDataset
from nrns.errors import FeatureError
from nrns.models.encoder import FEATURE_DIM, EncoderConfig, build_encoder, encode_frames, encoder_key
from nrns.runinfo import atomic_write_text


def features_dir(dataset_root: Path, encoder: EncoderConfig) -> Path:
    return Path(dataset_root) / "features" / encoder_key(encoder)


class FeatureStore:
    """Cached per-frame features of one dataset under one encoder (`of_graphs`: the cache a
    graph folder was built from, read only)."""

    def __init__(self, dataset: VideoDataset, encoder: EncoderConfig | None, folder: Path | None = None):
        self.dataset = dataset
        self.folder = Path(folder) if folder is not None else features_dir(dataset.root, encoder)
        self.encoder = encoder

    @classmethod
    def of_graphs(cls, graph_folder: Path) -> "FeatureStore":
        """The features a dataset's graph folder (``DATASET/graphs/<key>/``) was built from,
        ``DATASET/features/<key>/``."""
        graph_folder = Path(graph_folder)
        root = graph_folder.parent.parent
        if not (root / MANIFEST).is_file():
            raise FeatureError(
                f"{graph_folder}: not the graph folder of a dataset (DATASET/graphs/<key>/), so its frames' "
                "features cannot be found"
            )
        return cls(VideoDataset(root), None, root / "features" / graph_folder.name)

    def path(self, video_id: str) -> Path:
        return self.folder / f"{video_id}.npz"

    def get(self, video_id: str) -> np.ndarray:
        """The (T, 512) features of a video, checked: readable, of the video's frame count,
        finite, and made from the shard the dataset holds now."""
        path = self.path(video_id)
        if not path.is_file():
            raise FeatureError(
                f"{path}: features not computed; run `nrns data graphs --dataset {self.dataset.root}` (or compute())"
            )
        arrays = read_npz(path, FeatureError)
        for name in ("features", "source_sha256"):
            if name not in arrays:
                raise FeatureError(f"{path}: field {name} is missing")
        features = arrays["features"]
        frames = self.dataset.entry(video_id)["frames"]
        if features.shape != (frames, FEATURE_DIM) or features.dtype != np.float32:
            raise FeatureError(
                f"{path}: field features is {features.dtype} {features.shape}, expected float32 {(frames, FEATURE_DIM)}"
            )
        if not np.isfinite(features).all():
            raise FeatureError(f"{path}: field features is not finite")
        change = self.dataset.source_change(video_id, scalar_text(path, arrays, "source_sha256", FeatureError), path)
        if change is not None:
            raise FeatureError(f"{path}: {change}")
        return features

    def stale(self) -> list[str]:
        """Videos whose cache is missing or unusable; each unusable one is said on stderr."""
        stale = []
        for video_id in self.dataset.video_ids:
            if not self.path(video_id).is_file():
                stale.append(video_id)
                continue
            try:
                self.get(video_id)
            except FeatureError as error:
                print(f"{error}; computing it again", file=sys.stderr)
                stale.append(video_id)
        return stale

    def compute(self, progress: bool = True, video_ids: Sequence[str] | None = None) -> "FeatureStore":
        """Encode every video (of ``video_ids``, where given) whose cache is missing or
        unusable."""
        if self.encoder is None:
            raise FeatureError(f"{self.folder}: features can only be read here, not computed (no encoder given)")
        import torch
        from tqdm import tqdm

        description = {"encoder": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(self.encoder).items()}}
        atomic_write_text(self.folder / "encoder.json", json.dumps(description, indent=2, sort_keys=True) + "\n")
        wanted = None if video_ids is None else set(video_ids)
        todo = [v for v in self.stale() if wanted is None or v in wanted]
        if not todo:
            return self
        encoder = build_encoder(self.encoder)
        with torch.inference_mode():
            for video_id in tqdm(todo, desc=f"features -> {self.folder}", unit="video", disable=not progress):
                features = encode_frames(encoder, self.dataset.load(video_id).rgb).numpy().astype(np.float32)
                write_npz(
                    self.path(video_id),
                    {"features": features, "source_sha256": np.array(self.dataset.entry(video_id)["sha256"])},
                )
        return self
