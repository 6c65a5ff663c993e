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

`stop_likeness` asks what the agent's likeness check (`approach.stop_similarity`) must tell
apart: the query's likeness to the other videos' frames where a stop would succeed (within
1 m and 45 degrees) against those where it would fail (1.5-4 m away, any heading, by default).
Its AUC, and the share of each side above a threshold, say which `stop_similarity` a new
encoder needs without an agent run. The failing side can be narrowed to the band where the
agent's premature stops happen (say 1-2 m and within 45 degrees: facing the goal, just too far).
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
import torch
from torchmetrics.functional.classification import binary_auroc

from nrns.data.features import FeatureStore
from nrns.data.shards import VideoDataset
from nrns.models.encoder_config import EncoderConfig


def _unit_rows(features: np.ndarray) -> np.ndarray:
    return features / np.maximum(np.linalg.norm(features, axis=1, keepdims=True), 1e-8)


def _pair_distance(poses: np.ndarray) -> np.ndarray:
    """(N, N) metres between the frames' positions."""
    return np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=-1)


def _pair_turn(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """(len(first), len(second)) radians between the poses' headings, 0 to pi."""
    return np.abs(np.angle(np.exp(1j * (first[:, None, 2] - second[None, :, 2]))))


def _ranks(values: np.ndarray) -> np.ndarray:
    return np.argsort(np.argsort(values)).astype(float)


def retrieval_hits(
    features: np.ndarray, poses: np.ndarray, video: np.ndarray, stride: int, max_distance: float, max_heading_deg: float
) -> tuple[int, int]:
    """(right retrievals, queries) within one scene: features (N, D), true poses (N, 3) and
    the video each frame belongs to (N,)."""
    features, distance = _unit_rows(features), _pair_distance(poses)
    turn = _pair_turn(poses, poses)
    same_place = (distance <= max_distance) & (turn <= math.radians(max_heading_deg))
    other_video = video[:, None] != video[None, :]
    similarity = np.where(other_video, features @ features.T, -np.inf)
    hits = queries = 0
    for q in range(0, len(features), stride):
        if (same_place[q] & other_video[q]).any():
            queries += 1
            hits += bool(same_place[q, int(np.argmax(similarity[q]))])
    return hits, queries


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


def stop_likeness(
    features: np.ndarray,
    poses: np.ndarray,
    video: np.ndarray,
    stride: int,
    near: tuple[float, float] = (1.0, 45.0),
    far: tuple[float, float] = (1.5, 4.0),
    far_heading_deg: float = 180.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Within one scene (as `retrieval_hits`' inputs): the likeness of each query to the other
    videos' frames within ``near`` (metres, degrees) of it, and to those whose distance lies
    in ``far`` (metres) with headings at most ``far_heading_deg`` apart."""
    features, distance = _unit_rows(features), _pair_distance(poses)
    queries = np.arange(0, len(features), stride)
    likeness, distance = features[queries] @ features.T, distance[queries]
    turn = _pair_turn(poses[queries], poses)
    other_video = video[queries, None] != video[None, :]
    is_near = other_video & (distance <= near[0]) & (turn <= math.radians(near[1]))
    is_far = other_video & (distance >= far[0]) & (distance <= far[1]) & (turn <= math.radians(far_heading_deg))
    return likeness[is_near], likeness[is_far]


def separation_auc(near: np.ndarray, far: np.ndarray) -> float:
    """The chance that a near pair is more alike than a far one (ties count half)."""
    if not len(near) or not len(far):
        return float("nan")
    likeness = torch.as_tensor(np.concatenate([near, far]))
    is_near = torch.cat([torch.ones(len(near), dtype=torch.long), torch.zeros(len(far), dtype=torch.long)])
    return float(binary_auroc(likeness, is_near))


@dataclass(frozen=True)
class PlaceScores:
    """An encoder's retrieval on held-out scenes: same-place recall@1 over ``queries``, and
    `far_likeness` (means over ``far_queries``), and `stop_likeness`' two sides over the
    dataset (``stop_near``, ``stop_far``)."""

    recall: float
    queries: int
    far_correlation: float
    far_alike_distance: float
    far_mean_distance: float
    far_queries: int
    stop_near: np.ndarray
    stop_far: np.ndarray

    @property
    def stop_auc(self) -> float:
        return separation_auc(self.stop_near, self.stop_far)

    def stop_shares(self, threshold: float) -> tuple[float, float]:
        """(share of near pairs, share of far pairs) at least ``threshold`` alike."""
        return float(np.mean(self.stop_near >= threshold)), float(np.mean(self.stop_far >= threshold))


def place_scores(
    dataset: VideoDataset,
    encoder: EncoderConfig,
    stride: int = 3,
    max_distance: float = 1.0,
    max_heading_deg: float = 30.0,
    stop_far: tuple[float, float] = (1.5, 4.0),
    stop_far_heading_deg: float = 180.0,
) -> PlaceScores:
    """`PlaceScores` of ``encoder`` on ``dataset``, scene by scene; ``stop_far`` and
    ``stop_far_heading_deg`` are `stop_likeness`' failing side."""
    store = FeatureStore(dataset, encoder).compute(progress=False)
    by_scene = defaultdict(list)
    for entry in dataset.entries:
        by_scene[entry["scene"]].append(entry["video_id"])
    hits = queries = 0
    far = np.zeros(4)
    near_parts, far_parts = [], []
    for video_ids in by_scene.values():
        features = np.concatenate([store.get(v) for v in video_ids])
        poses = np.concatenate([dataset.motion(v)["true_pose"] for v in video_ids])
        video = np.concatenate([np.full(dataset.entry(v)["frames"], i) for i, v in enumerate(video_ids)])
        scene_hits, scene_queries = retrieval_hits(features, poses, video, stride, max_distance, max_heading_deg)
        hits, queries = hits + scene_hits, queries + scene_queries
        far += far_likeness(features, poses, video, stride)
        scene_near, scene_far = stop_likeness(
            features, poses, video, stride, far=stop_far, far_heading_deg=stop_far_heading_deg
        )
        near_parts.append(scene_near)
        far_parts.append(scene_far)
    nan = float("nan")
    per_query = far[:3] / far[3] if far[3] else np.full(3, nan)
    return PlaceScores(
        hits / queries if queries else nan,
        queries,
        *map(float, per_query),
        int(far[3]),
        np.concatenate(near_parts) if near_parts else np.zeros(0),
        np.concatenate(far_parts) if far_parts else np.zeros(0),
    )
