"""Passive video to topological graph, following the paper, from the video alone (its
frames, depth and odometry; never the true pose).

- Frames are clustered with affinity propagation on their visual features concatenated
  with their odometry; each cluster is an explored node with the mean feature of its frames
  and the pose and depth of its exemplar frame.
- Consecutive frames in different clusters connect those clusters; every edge carries the
  flattened 4x4 relative pose from its source node to its target node (16 numbers).
- Unexplored nodes: G_EA (`nrns.agent.explorable`, the agent's own code) on each node's
  depth frame; a free direction adds a node 1 m away, or only an edge when a node is already
  within ``merge_radius`` of that spot. Videos without depth (RealEstate10K) take those
  spots from their own trajectory instead: frames about 1 m from the node, within the
  camera's field of view. Such spots lie on the trajectory, so they merge into (and link)
  the explored nodes there; the frontier of their training sub-graphs is then the part of
  the trajectory not yet walked, as for every video.
- Labels: distance along the trajectory between every pair of nodes (metres, odometry path
  length). A node is attached to trajectory frames (its member frames; for an unexplored
  node, the frames within ``merge_radius`` of it, at their distance, or else its parent's
  frames one metre further), and the distance of two nodes is the shortest
  ``offset_a + offset_b + |s(frame_a) - s(frame_b)|`` over their attachments.
"""

from __future__ import annotations

import io
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nrns.agent.explorable import ExplorableAreaConfig, free_directions
from nrns.data.shards import Video
from nrns.geometry import Pose2, compose, relative_transform
from nrns.runinfo import atomic_write_bytes

FRONTIER_DISTANCE = 1.0
RETRY_DAMPINGS = (0.95, 0.98)  # where affinity propagation oscillates at the configured damping


@dataclass
class GraphConfig:
    """How videos become graphs.

    Args:
        feature_weight: scale of the L2-normalised visual features in the clustering space.
        position_weight: scale of the odometry position (per metre) in the clustering space.
        heading_weight: scale of the odometry heading's (cos, sin) in the clustering space.
        damping: affinity propagation damping; a video where it does not converge (it can
            oscillate between equally good exemplars) is clustered again with 0.95, then
            0.98.
        preference_quantile: affinity propagation preference as this quantile of the
            similarities (lower gives fewer, larger clusters).
        merge_radius: metres within which a frontier spot reuses an existing node.
        hfov_deg: camera field of view (for G_EA and for trajectory frontiers).
        sensor_height: camera height in metres (for G_EA).
    """

    feature_weight: float = 1.0
    position_weight: float = 1.0
    heading_weight: float = 0.5
    damping: float = 0.9
    preference_quantile: float = 0.5
    merge_radius: float = 0.5
    hfov_deg: float = 120.0
    sensor_height: float = 1.25


@dataclass
class VideoGraph:
    """A topological graph of one video. Explored nodes come first.

    ``first_frame[n]`` is the first frame at which the trajectory is in explored node ``n``
    (-1 for unexplored nodes); ``parent[n]`` is the explored node an unexplored node was
    added from (-1 for explored ones); ``frame[n]`` is an explored node's exemplar frame.
    """

    video_id: str
    scene: str
    pose: np.ndarray  # (N, 3)
    explored: np.ndarray  # (N,) bool
    feature: np.ndarray  # (N, 512) float32, zero for unexplored nodes
    edge_index: np.ndarray  # (2, E) int64, both directions
    edge_attr: np.ndarray  # (E, 16) float32
    distance: np.ndarray  # (N, N) float32 metres along the trajectory
    frame: np.ndarray  # (N,) int32
    first_frame: np.ndarray  # (N,) int32
    parent: np.ndarray  # (N,) int32
    cluster_of_frame: np.ndarray  # (T,) int32

    @property
    def nodes(self) -> int:
        return len(self.pose)

    def save(self, path: Path) -> None:
        buffer = io.BytesIO()
        np.savez(buffer, video_id=np.array(self.video_id), scene=np.array(self.scene), **{
            name: getattr(self, name)
            for name in ("pose", "explored", "feature", "edge_index", "edge_attr", "distance", "frame", "first_frame", "parent", "cluster_of_frame")
        })
        atomic_write_bytes(path, buffer.getvalue())

    @classmethod
    def load(cls, path: Path) -> "VideoGraph":
        with np.load(path, allow_pickle=False) as archive:
            fields = {name: archive[name] for name in archive.files}
        fields["video_id"], fields["scene"] = str(fields["video_id"]), str(fields["scene"])
        return cls(**fields)


# ------------------------------------------------------------------------- clustering


def cluster_frames(features: np.ndarray, odometry: np.ndarray, config: GraphConfig) -> tuple[np.ndarray, np.ndarray]:
    """Affinity propagation over [features, odometry]: (cluster of each frame, exemplar
    frame of each cluster), clusters numbered by their first frame."""
    from sklearn.cluster import AffinityPropagation
    from sklearn.exceptions import ConvergenceWarning

    frames = len(odometry)
    if frames == 1:
        return np.zeros(1, dtype=np.int32), np.zeros(1, dtype=np.int32)
    norms = np.linalg.norm(features, axis=1, keepdims=True)
    visual = features / np.maximum(norms, 1e-8)
    space = np.concatenate(
        [
            config.feature_weight * visual,
            config.position_weight * odometry[:, :2],
            config.heading_weight * np.stack([np.cos(odometry[:, 2]), np.sin(odometry[:, 2])], axis=1),
        ],
        axis=1,
    )
    similarity = -((space[:, None, :] - space[None, :, :]) ** 2).sum(-1)
    preference = np.quantile(similarity[~np.eye(frames, dtype=bool)], config.preference_quantile)
    dampings = [config.damping] + [d for d in RETRY_DAMPINGS if d > config.damping]
    for damping in dampings:
        model = AffinityPropagation(affinity="precomputed", damping=damping, preference=preference, max_iter=2000, convergence_iter=50, random_state=0)
        with warnings.catch_warnings():
            warnings.simplefilter("error", ConvergenceWarning)
            try:
                labels = model.fit_predict(similarity)
                break
            except ConvergenceWarning:
                continue
    else:
        raise ValueError(f"affinity propagation did not converge on {frames} frames with damping {', '.join(map(str, dampings))}")
    exemplars = model.cluster_centers_indices_
    order = np.argsort([np.argmax(labels == k) for k in range(len(exemplars))], kind="stable")
    renumber = np.empty(len(order), dtype=np.int32)
    renumber[order] = np.arange(len(order))
    return renumber[labels].astype(np.int32), exemplars[order].astype(np.int32)


# ---------------------------------------------------------------------------- building


def _frontier_spots_from_depth(pose: Pose2, depth: np.ndarray, config: GraphConfig) -> list[Pose2]:
    angles = free_directions(depth, config.hfov_deg, config.sensor_height, ExplorableAreaConfig())
    return [compose(pose, Pose2(FRONTIER_DISTANCE * math.cos(a), FRONTIER_DISTANCE * math.sin(a), a)) for a in angles]


def _frontier_spots_from_trajectory(pose: Pose2, odometry: np.ndarray, config: GraphConfig) -> list[Pose2]:
    """Trajectory poses about 1 m from ``pose`` and inside its field of view, one per
    15-degree direction."""
    offsets = odometry[:, :2] - pose.xy
    distance = np.linalg.norm(offsets, axis=1)
    bearing = np.arctan2(offsets[:, 1], offsets[:, 0]) - pose.heading
    bearing = np.angle(np.exp(1j * bearing))
    near = (np.abs(distance - FRONTIER_DISTANCE) < 0.25) & (np.abs(bearing) <= math.radians(config.hfov_deg) / 2)
    spots, taken = [], set()
    for t in np.nonzero(near)[0]:
        sector = int(round(math.degrees(bearing[t]) / 15.0))
        if sector not in taken:
            taken.add(sector)
            spots.append(Pose2(*odometry[t, :2], pose.heading + bearing[t]))
    return spots


def _attachments(explored_members: list[np.ndarray], spots: list[tuple[Pose2, int]], odometry: np.ndarray, merge_radius: float):
    """Per node, (frames, offsets) where it touches the trajectory."""
    attach = [(members, np.zeros(len(members))) for members in explored_members]
    for spot, parent in spots:
        distance = np.linalg.norm(odometry[:, :2] - spot.xy, axis=1)
        near = np.nonzero(distance <= merge_radius)[0]
        if len(near):
            attach.append((near, distance[near]))
        else:
            frames, offsets = attach[parent]
            attach.append((frames, offsets + FRONTIER_DISTANCE))
    return attach


def _trajectory_distances(attach, odometry: np.ndarray) -> np.ndarray:
    steps = np.linalg.norm(np.diff(odometry[:, :2], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(steps)])
    count = len(attach)
    distance = np.zeros((count, count), dtype=np.float64)
    for a in range(count):
        fa, oa = attach[a]
        for b in range(a + 1, count):
            fb, ob = attach[b]
            d = (oa[:, None] + ob[None, :] + np.abs(s[fa][:, None] - s[fb][None, :])).min()
            distance[a, b] = distance[b, a] = d
    return distance.astype(np.float32)


def build_graph(video: Video, features: np.ndarray, config: GraphConfig = GraphConfig()) -> VideoGraph:
    """The topological graph of one video (features: (T, 512) of its frames)."""
    odometry = video.odometry
    labels, exemplars = cluster_frames(features, odometry, config)
    clusters = len(exemplars)
    members = [np.nonzero(labels == k)[0] for k in range(clusters)]
    poses = [Pose2.from_array(odometry[e]) for e in exemplars]
    edges: set[tuple[int, int]] = set()
    for a, b in zip(labels[:-1], labels[1:]):
        if a != b:
            edges.add((int(min(a, b)), int(max(a, b))))

    spots: list[tuple[Pose2, int]] = []
    for node in range(clusters):
        if video.depth is not None:
            candidates = _frontier_spots_from_depth(poses[node], video.depth[exemplars[node]], config)
        else:
            candidates = _frontier_spots_from_trajectory(poses[node], odometry, config)
        for spot in candidates:
            positions = np.array([p.xy for p in poses] + [s.xy for s, _ in spots])
            distance = np.linalg.norm(positions - spot.xy, axis=1)
            distance[node] = np.inf
            nearest = int(np.argmin(distance))
            if distance[nearest] <= config.merge_radius:
                edges.add((min(node, nearest), max(node, nearest)))
                continue
            spots.append((spot, node))
            edges.add((node, clusters + len(spots) - 1))

    all_poses = poses + [s for s, _ in spots]
    count = len(all_poses)
    explored = np.arange(count) < clusters
    feature = np.zeros((count, features.shape[1]), dtype=np.float32)
    for k in range(clusters):
        feature[k] = features[members[k]].mean(axis=0)
    edge_list = sorted(edges) + sorted((b, a) for a, b in edges)
    edge_index = np.array(edge_list, dtype=np.int64).T.reshape(2, -1)
    edge_attr = np.array([relative_transform(all_poses[a], all_poses[b]).ravel() for a, b in edge_list], dtype=np.float32).reshape(-1, 16)
    distance = _trajectory_distances(_attachments(members, spots, odometry, config.merge_radius), odometry)
    return VideoGraph(
        video_id=video.video_id,
        scene=video.scene,
        pose=np.array([p.as_array() for p in all_poses]),
        explored=explored,
        feature=feature,
        edge_index=edge_index,
        edge_attr=edge_attr,
        distance=distance,
        frame=np.array(list(exemplars) + [-1] * len(spots), dtype=np.int32),
        first_frame=np.array([m[0] for m in members] + [-1] * len(spots), dtype=np.int32),
        parent=np.array([-1] * clusters + [p for _, p in spots], dtype=np.int32),
        cluster_of_frame=labels,
    )


# ------------------------------------------------------------------------ a dataset


def graphs_dir(dataset_root: Path, encoder_key: str) -> Path:
    return Path(dataset_root) / "graphs" / encoder_key


def build_graphs(dataset_root: Path, encoder, config: GraphConfig, progress: bool = True) -> Path:
    """Graphs of every video of a dataset, from cached features (computed when missing),
    into ``DATASET/graphs/<encoder key>/``; finished graphs are kept on a rerun."""
    import dataclasses
    import json

    from tqdm import tqdm

    from nrns.data.builder import remove_temporaries
    from nrns.data.features import FeatureStore
    from nrns.data.shards import VideoDataset
    from nrns.models.encoder import encoder_key
    from nrns.runinfo import atomic_write_text

    dataset = VideoDataset(dataset_root)
    store = FeatureStore(dataset, encoder).compute(progress=progress)
    folder = graphs_dir(dataset_root, encoder_key(encoder))
    folder.mkdir(parents=True, exist_ok=True)
    settings = json.dumps({"graph": dataclasses.asdict(config)}, indent=2, sort_keys=True) + "\n"
    info = folder / "graphs.json"
    if info.exists() and info.read_text() != settings:
        raise ValueError(f"{info}: these graphs were built with other settings; remove the folder or use the same graph config")
    atomic_write_text(info, settings)
    remove_temporaries(folder)
    todo = [v for v in dataset.video_ids if not (folder / f"{v}.npz").is_file()]
    for video_id in tqdm(todo, desc=f"graphs -> {folder}", unit="video", disable=not progress):
        try:
            graph = build_graph(dataset.load(video_id), store.get(video_id), config)
        except ValueError as error:
            raise ValueError(f"{dataset.root / dataset.entry(video_id)['file']}: no graph for video {video_id}: {error}") from error
        graph.save(folder / f"{video_id}.npz")
    return folder


def load_graphs(folder: Path) -> list[VideoGraph]:
    folder = Path(folder)
    paths = sorted(folder.glob("*.npz"))
    if not paths:
        raise FileNotFoundError(f"{folder}: no graphs (*.npz); run `nrns data graphs` first")
    return [VideoGraph.load(p) for p in paths]
