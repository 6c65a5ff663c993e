"""Per-frame arrays derived from a dataset's videos, computed once and cached beside the
dataset: encoder features (`FeatureStore`) and the BC baseline's metric maps (`MapStore`).

``DATASET/features/<encoder key>/<video_id>.npz`` holds ``features``, float32 (T, 512), and
``source_sha256``, the checksum of the shard they were computed from; the key names the
encoder checkpoint's hash (or its random seed) and the input resolution, so other weights
never read stale features. ``DATASET/maps/<map key>/<video_id>.npz`` holds ``maps``, uint8
(T, 2, size, size), the same way. Files are written atomically. A cache is rebuildable: a
rerun computes what is missing, and a cache that is damaged, or that was made from a shard
since replaced, is said and computed again. Training datasets read the rows they need in
place (`VideoCache.stored`), not whole files.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from nrns.data.npz import StoredArray, read_npz, scalar_text, stored_array, write_npz
from nrns.data.shards import MANIFEST, VideoDataset
from nrns.errors import ConfigError, FeatureError
from nrns.models.encoder import build_encoder, encode_frames
from nrns.models.encoder_config import FEATURE_DIM, EncoderConfig, encoder_key
from nrns.runinfo import atomic_write_text


def features_dir(dataset_root: Path, encoder: EncoderConfig) -> Path:
    return Path(dataset_root) / "features" / encoder_key(encoder)


class VideoCache:
    """Cached per-frame arrays of one dataset, one file per video: field `field` of rows
    `row_shape` and `dtype`, each file checked when read and computed again when unusable.
    Subclasses say how a video's array is made (`_maker`)."""

    field = ""
    description_file = ""
    dtype = np.float32
    error = FeatureError

    def __init__(self, dataset: VideoDataset, folder: Path):
        self.dataset = dataset
        self.folder = Path(folder)

    def row_shape(self) -> tuple[int, ...]:
        raise NotImplementedError

    def missing_message(self, path: Path) -> str:
        return f"{path}: {self.field} not computed"

    def _maker(self) -> Callable[[str], np.ndarray]:
        """A function from a video id to its array (models are loaded once per compute)."""
        raise NotImplementedError

    def _describe(self) -> dict:
        """What the cache was made with, written beside it."""
        raise NotImplementedError

    def path(self, video_id: str) -> Path:
        return self.folder / f"{video_id}.npz"

    def get(self, video_id: str) -> np.ndarray:
        """The (T, ...) array of a video, checked: readable, of the video's frame count and
        the cache's row shape and dtype, finite, and made from the shard the dataset holds now."""
        path = self.path(video_id)
        if not path.is_file():
            raise self.error(self.missing_message(path))
        arrays = read_npz(path, self.error)
        for name in (self.field, "source_sha256"):
            if name not in arrays:
                raise self.error(f"{path}: field {name} is missing")
        values = arrays[self.field]
        expected = (self.dataset.entry(video_id)["frames"], *self.row_shape())
        if values.shape != expected or values.dtype != self.dtype:
            found, wanted = f"{values.dtype} {values.shape}", f"{np.dtype(self.dtype)} {expected}"
            raise self.error(f"{path}: field {self.field} is {found}, expected {wanted}")
        if values.dtype.kind == "f" and not np.isfinite(values).all():
            raise self.error(f"{path}: field {self.field} is not finite")
        change = self.dataset.source_change(video_id, scalar_text(path, arrays, "source_sha256", self.error), path)
        if change is not None:
            raise self.error(f"{path}: {change}")
        return values

    def stored(self, video_id: str) -> StoredArray:
        """Where a video's array lies in its file, checked once as `get` checks it: rows are
        then read in place, by any process."""
        self.get(video_id)
        return stored_array(self.path(video_id), self.field, self.error)

    def stale(self) -> list[str]:
        """Videos whose cache is missing or unusable; each unusable one is said on stderr."""
        stale = []
        for video_id in self.dataset.video_ids:
            if not self.path(video_id).is_file():
                stale.append(video_id)
                continue
            try:
                self.get(video_id)
            except self.error as error:
                print(f"{error}; computing it again", file=sys.stderr)
                stale.append(video_id)
        return stale

    def compute(self, progress: bool = True, video_ids: Sequence[str] | None = None):
        """Make every video's array (of ``video_ids``, where given) whose cache is missing
        or unusable, one video at a time."""
        from tqdm import tqdm

        atomic_write_text(
            self.folder / f"{self.field}.json", json.dumps(self._describe(), indent=2, sort_keys=True) + "\n"
        )
        wanted = None if video_ids is None else set(video_ids)
        todo = [v for v in self.stale() if wanted is None or v in wanted]
        if not todo:
            return self
        make = self._maker()
        for video_id in tqdm(todo, desc=f"{self.field} -> {self.folder}", unit="video", disable=not progress):
            write_npz(
                self.path(video_id),
                {self.field: make(video_id), "source_sha256": np.array(self.dataset.entry(video_id)["sha256"])},
            )
        return self


class FeatureStore(VideoCache):
    """Cached per-frame features of one dataset under one encoder (`of_graphs`: the cache a
    graph folder was built from, read only)."""

    field = "features"
    description_file = "encoder.json"

    def __init__(self, dataset: VideoDataset, encoder: EncoderConfig | None, folder: Path | None = None):
        super().__init__(dataset, folder if folder is not None else features_dir(dataset.root, encoder))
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

    def row_shape(self) -> tuple[int, ...]:
        return (FEATURE_DIM,)

    def missing_message(self, path: Path) -> str:
        return f"{path}: features not computed; run `nrns data graphs --dataset {self.dataset.root}` (or compute())"

    def _describe(self) -> dict:
        return {"encoder": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(self.encoder).items()}}

    def compute(self, progress: bool = True, video_ids: Sequence[str] | None = None) -> "FeatureStore":
        if self.encoder is None:
            raise FeatureError(f"{self.folder}: features can only be read here, not computed (no encoder given)")
        return super().compute(progress, video_ids)

    def _maker(self) -> Callable[[str], np.ndarray]:
        import torch

        encoder = build_encoder(self.encoder)

        def make(video_id: str) -> np.ndarray:
            with torch.inference_mode():
                return encode_frames(encoder, self.dataset.load(video_id).rgb).numpy().astype(np.float32)

        return make


class MapStore(VideoCache):
    """Cached metric maps of every frame of one dataset (`nrns.agent.metric_map.video_maps`),
    for the BC baseline with a metric map; the key names the map's settings and the camera."""

    field = "maps"
    description_file = "metric_map.json"
    dtype = np.uint8

    def __init__(self, dataset: VideoDataset, config, camera):
        self.config, self.camera = config, camera
        settings = json.dumps(self._describe(), sort_keys=True)
        key = hashlib.sha256(settings.encode()).hexdigest()[:12]
        super().__init__(dataset, Path(dataset.root) / "maps" / key)

    def row_shape(self) -> tuple[int, ...]:
        from nrns.agent.metric_map import CHANNELS

        return (CHANNELS, self.config.size, self.config.size)

    def _describe(self) -> dict:
        return {
            "metric_map": dataclasses.asdict(self.config),
            "hfov_deg": self.camera.hfov_deg,
            "sensor_height": self.camera.sensor_height,
        }

    def _maker(self) -> Callable[[str], np.ndarray]:
        from nrns.agent.metric_map import video_maps

        def make(video_id: str) -> np.ndarray:
            video = self.dataset.load(video_id)
            if video.depth is None:
                raise ConfigError(f"{self.dataset.root}: video {video_id} has no depth for data.init_args.metric_map")
            return video_maps(self.config, video.depth, video.odometry, self.camera.hfov_deg, self.camera.sensor_height)

        return make
