"""Same-place retrieval: how well an encoder's features recognise places in held-out scenes.

Each query frame (every ``stride``-th frame) is matched to its nearest neighbour by cosine
similarity among the frames of the *other* videos of its scene. The retrieval is right when
that frame was taken within ``max_distance`` metres and ``max_heading_deg`` degrees of the
query (true poses; the metric may use ground truth). Queries with no such frame in the
other videos are left out. Recall@1 is the share of right retrievals.

Recall@1 says nothing of what the agent's G_D needs: its explored views are metres from the
goal, none of them the goal's place. `far_likeness` asks whether likeness still follows
distance there: among the other videos' frames ``far`` metres away (1-8 m by default), the
rank correlation of likeness with nearness (0 when the features tell nothing), and how far
the most alike of them is against their mean.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from nrns.data.features import FeatureStore
from nrns.data.shards import VideoDataset
from nrns.models.encoder_config import EncoderConfig


def _unit_rows(features: np.ndarray) -> np.ndarray:
    return features / np.maximum(np.linalg.norm(features, axis=1, keepdims=True), 1e-8)


def _pair_distance(poses: np.ndarray) -> np.ndarray:
    """(N, N) metres between the frames' positions."""
    return np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=-1)


def retrieval_hits(
    features: np.ndarray, poses: np.ndarray, video: np.ndarray, stride: int, max_distance: float, max_heading_deg: float
) -> tuple[int, int]:
    """(right retrievals, queries) within one scene: features (N, D), true poses (N, 3) and
    the video each frame belongs to (N,)."""
    features, distance = _unit_rows(features), _pair_distance(poses)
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


def _ranks(values: np.ndarray) -> np.ndarray:
    return np.argsort(np.argsort(values)).astype(float)


def far_likeness(
    features: np.ndarray, poses: np.ndarray, video: np.ndarray, stride: int, far: tuple[float, float] = (1.0, 8.0)
) -> tuple[float, float, float, int]:
    """Sums over the queries of one scene (as `retrieval_hits`' inputs): (Spearman
    correlation of likeness with nearness, distance of the most alike frame, mean distance
    of the frames), and the number of queries, over the other videos' frames whose
    (Euclidean) distance from the query lies in ``far``."""
    features, distance = _unit_rows(features), _pair_distance(poses)
    candidates = (video[:, None] != video[None, :]) & (distance >= far[0]) & (distance <= far[1])
    correlation = alike = mean = 0.0
    queries = 0
    for q in range(0, len(features), stride):
        chosen = np.flatnonzero(candidates[q])
        if len(chosen) < 3:
            continue
        likeness, metres = features[chosen] @ features[q], distance[q, chosen]
        correlation += float(np.corrcoef(_ranks(likeness), _ranks(-metres))[0, 1])
        alike += float(metres[np.argmax(likeness)])
        mean += float(metres.mean())
        queries += 1
    return correlation, alike, mean, queries


@dataclass(frozen=True)
class PlaceScores:
    """An encoder's retrieval on held-out scenes: same-place recall@1 over ``queries``, and
    `far_likeness` (means over ``far_queries``)."""

    recall: float
    queries: int
    far_correlation: float
    far_alike_distance: float
    far_mean_distance: float
    far_queries: int


def place_scores(
    dataset: VideoDataset,
    encoder: EncoderConfig,
    stride: int = 3,
    max_distance: float = 1.0,
    max_heading_deg: float = 30.0,
) -> PlaceScores:
    """`PlaceScores` of ``encoder`` on ``dataset``, scene by scene."""
    store = FeatureStore(dataset, encoder).compute(progress=False)
    by_scene = defaultdict(list)
    for entry in dataset.entries:
        by_scene[entry["scene"]].append(entry["video_id"])
    hits = queries = 0
    far = np.zeros(4)
    for video_ids in by_scene.values():
        features = np.concatenate([store.get(v) for v in video_ids])
        poses = np.concatenate([dataset.motion(v)["true_pose"] for v in video_ids])
        video = np.concatenate([np.full(dataset.entry(v)["frames"], i) for i, v in enumerate(video_ids)])
        scene_hits, scene_queries = retrieval_hits(features, poses, video, stride, max_distance, max_heading_deg)
        hits, queries = hits + scene_hits, queries + scene_queries
        far += far_likeness(features, poses, video, stride)
    nan = float("nan")
    per_query = far[:3] / far[3] if far[3] else np.full(3, nan)
    return PlaceScores(hits / queries if queries else nan, queries, *map(float, per_query), int(far[3]))
