"""Same-place retrieval: how well an encoder's features recognise places in held-out scenes.

Each query frame (every ``stride``-th frame) is matched to its nearest neighbour by cosine
similarity among the frames of the *other* videos of its scene. The retrieval is right when
that frame was taken within ``max_distance`` metres and ``max_heading_deg`` degrees of the
query (true poses; the metric may use ground truth). Queries with no such frame in the
other videos are left out. Recall@1 is the share of right retrievals.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from nrns.data.features import FeatureStore
from nrns.data.shards import VideoDataset
from nrns.models.encoder_config import EncoderConfig


def retrieval_hits(
    features: np.ndarray, poses: np.ndarray, video: np.ndarray, stride: int, max_distance: float, max_heading_deg: float
) -> tuple[int, int]:
    """(right retrievals, queries) within one scene: features (N, D), true poses (N, 3) and
    the video each frame belongs to (N,)."""
    features = features / np.maximum(np.linalg.norm(features, axis=1, keepdims=True), 1e-8)
    distance = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=-1)
    turn = np.abs(np.angle(np.exp(1j * (poses[:, None, 2] - poses[None, :, 2]))))
    same_place = (distance <= max_distance) & (turn <= math.radians(max_heading_deg))
    other_video = video[:, None] != video[None, :]
    similarity = np.where(other_video, features @ features.T, -np.inf)
    hits = queries = 0
    for q in range(0, len(features), stride):
        if (same_place[q] & other_video[q]).any():
            queries += 1
            hits += bool(same_place[q, int(np.argmax(similarity[q]))])
    return hits, queries


def recall_at_1(
    dataset: VideoDataset,
    encoder: EncoderConfig,
    stride: int = 3,
    max_distance: float = 1.0,
    max_heading_deg: float = 30.0,
) -> tuple[float, int]:
    """(recall@1, number of queries) of ``encoder`` on ``dataset``."""
    store = FeatureStore(dataset, encoder).compute(progress=False)
    by_scene = defaultdict(list)
    for entry in dataset.entries:
        by_scene[entry["scene"]].append(entry["video_id"])
    hits = queries = 0
    for video_ids in by_scene.values():
        features = np.concatenate([store.get(v) for v in video_ids])
        poses = np.concatenate([dataset.motion(v)["true_pose"] for v in video_ids])
        video = np.concatenate([np.full(dataset.entry(v)["frames"], i) for i, v in enumerate(video_ids)])
        scene_hits, scene_queries = retrieval_hits(features, poses, video, stride, max_distance, max_heading_deg)
        hits, queries = hits + scene_hits, queries + scene_queries
    return (hits / queries if queries else float("nan")), queries
