"""Encoder features of a dataset's frames, computed once and cached beside the dataset.

``DATASET/features/<encoder key>/<video_id>.npy`` holds float32 (T, 512) features; the key
names the encoder checkpoint's hash (or its random seed) and the input resolution, so other
weights never read stale features. Files are written atomically; a rerun computes only
what is missing.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from nrns.data.shards import VideoDataset
from nrns.models.encoder import FEATURE_DIM, EncoderConfig, build_encoder, encode_frames, encoder_key
from nrns.runinfo import atomic_write_bytes, atomic_write_text


def features_dir(dataset_root: Path, encoder: EncoderConfig) -> Path:
    return Path(dataset_root) / "features" / encoder_key(encoder)


def _save(path: Path, array: np.ndarray) -> None:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    atomic_write_bytes(path, buffer.getvalue())


class FeatureStore:
    """Cached per-frame features of one dataset under one encoder."""

    def __init__(self, dataset: VideoDataset, encoder: EncoderConfig):
        self.dataset = dataset
        self.folder = features_dir(dataset.root, encoder)
        self.encoder = encoder

    def path(self, video_id: str) -> Path:
        return self.folder / f"{video_id}.npy"

    def get(self, video_id: str) -> np.ndarray:
        path = self.path(video_id)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: features not computed; run compute() first")
        features = np.load(path, allow_pickle=False)
        frames = self.dataset.entry(video_id)["frames"]
        if features.shape != (frames, FEATURE_DIM) or features.dtype != np.float32:
            raise ValueError(f"{path}: features have {features.dtype} {features.shape}, expected float32 {(frames, FEATURE_DIM)}")
        return features

    def missing(self) -> list[str]:
        return [v for v in self.dataset.video_ids if not self.path(v).is_file()]

    def compute(self, progress: bool = True) -> "FeatureStore":
        """Encode every video that has no cached features yet."""
        import torch
        from tqdm import tqdm

        self.folder.mkdir(parents=True, exist_ok=True)
        description = {"encoder": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(self.encoder).items()}}
        atomic_write_text(self.folder / "encoder.json", json.dumps(description, indent=2, sort_keys=True) + "\n")
        todo = self.missing()
        if not todo:
            return self
        encoder = build_encoder(self.encoder)
        with torch.inference_mode():
            for video_id in tqdm(todo, desc=f"features -> {self.folder}", unit="video", disable=not progress):
                video = self.dataset.load(video_id)
                _save(self.path(video_id), encode_frames(encoder, video.rgb).numpy().astype(np.float32))
        return self
