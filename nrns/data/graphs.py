"""Passive video to topological graph, following the paper, from the video alone (its
frames, depth and odometry; never the true pose).

- Frames are clustered with affinity propagation on their visual features concatenated
  with their odometry; each cluster is an explored node with the mean feature of its frames
  and the pose and depth of its exemplar frame.
- Consecutive frames in different clusters connect those clusters; every edge carries the
  flattened 4x4 relative pose from its source node to its target node (16 numbers).
- Unexplored nodes: G_EA (`nrns.explorable`, the agent's own code) on each node's
  depth frame; a free direction adds a node 1 m away, or only an edge when a node is already
  within ``merge_radius`` of that spot. Videos without depth (RealEstate10K) take those
  spots from their own trajectory instead: frames about 1 m from the node, within the
  camera's field of view. Such spots lie on the trajectory, so they merge into (and link)
  the explored nodes there; the frontier of their training sub-graphs is then the part of
  the trajectory not yet walked, as for every video.
- Labels: distance along the trajectory between every pair of nodes (metres, odometry path
  length). A node is attached to trajectory frames (its member frames; for an unexplored
  node, its parent's frames one metre further and the frames within ``label_radius`` of
  it, at their distance), and the distance of two nodes is the shortest
  ``offset_a + offset_b + |s(frame_a) - s(frame_b)|`` over their attachments. So a spot
  pointing where the video goes later is nearer its goals than one pointing away.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

from nrns.data.npz import NpzLayout, read_npz, scalar_text, write_npz
from nrns.data.shards import MANIFEST, Video, VideoDataset
from nrns.errors import GraphError, ShardError
from nrns.explorable import FRONTIER_DISTANCE, ExplorableAreaConfig, free_directions, frontier_spot
from nrns.geometry import Pose2, relative_transforms
from nrns.journal import Shard
from nrns.runinfo import check_or_write_settings

RETRY_DAMPINGS = (0.95, 0.98)  # where affinity propagation oscillates at the configured damping


class ClusteringError(ValueError):
    """A video's frames cannot be clustered (affinity propagation never converged)."""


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
        label_radius: metres within which an unexplored node's label attaches it to the
            trajectory's frames. On the val graphs of the CPU study (516 pairs of spots of
            one parent; `tools/check_spot_labels.py`), labels order two spots as their
            geodesic distances to the goal do 92% of the time at 3 m, 91% at 1.5 m, 71% at
            0.5 m and with the earlier rule (the parent's frames one metre further unless a
            frame is within the merge radius). Straight lines that long can cross a wall;
            here they seldom mislead.
        hfov_deg: camera field of view (for G_EA and for trajectory frontiers).
        sensor_height: camera height in metres (for G_EA).
        explorable_area: G_EA's settings, as the agent's (`nrns.explorable`).
    """

    feature_weight: float = 1.0
    position_weight: float = 1.0
    heading_weight: float = 0.5
    damping: float = 0.9
    preference_quantile: float = 0.5
    merge_radius: float = 0.5
    label_radius: float = 3.0
    hfov_deg: float = 120.0
    sensor_height: float = 1.25
    explorable_area: ExplorableAreaConfig = field(default_factory=ExplorableAreaConfig)


@dataclass
class VideoGraph:
    """A topological graph of one video. Explored nodes come first.

    ``first_frame[n]`` is the first frame at which the trajectory is in explored node ``n``
    (-1 for unexplored nodes); ``parent[n]`` is the explored node an unexplored node was
    added from (-1 for explored ones); ``frame[n]`` is an explored node's exemplar frame;
    ``source_sha256`` is the checksum of the shard the graph was built from ("" for a
    graph not built from a dataset).
    """

    video_id: str
    scene: str
    pose: np.ndarray  # (N, 3) float64
    explored: np.ndarray  # (N,) bool
    feature: np.ndarray  # (N, 512) float32, zero for unexplored nodes
    edge_index: np.ndarray  # (2, E) int64, both directions
    edge_attr: np.ndarray  # (E, 16) float32
    distance: np.ndarray  # (N, N) float32 metres along the trajectory
    frame: np.ndarray  # (N,) int32
    first_frame: np.ndarray  # (N,) int32
    parent: np.ndarray  # (N,) int32
    cluster_of_frame: np.ndarray  # (T,) int32
    source_sha256: str = ""

    @property
    def nodes(self) -> int:
        return len(self.pose)

    def save(self, path: Path) -> None:
        arrays = {name: np.asarray(getattr(self, name)) for name in _GRAPH_FIELDS}
        write_npz(path, {**arrays, **{name: np.array(getattr(self, name)) for name in _GRAPH_TEXT}})

    @classmethod
    def load(cls, path: Path) -> "VideoGraph":
        """Read and check a graph file: every field present, of its dtype and shape, finite,
        node and frame indices in range; `GraphError` names the file and the field."""
        arrays = read_npz(path, GraphError)
        for name in (*_GRAPH_FIELDS, *_GRAPH_TEXT):
            if name not in arrays:
                raise GraphError(f"{path}: field {name} is missing")
        text = {name: scalar_text(path, arrays, name, GraphError) for name in _GRAPH_TEXT}
        _check_graph_arrays(path, arrays)
        return cls(**{name: arrays[name] for name in _GRAPH_FIELDS}, **text)

    @classmethod
    def reread(cls, layout: NpzLayout) -> "VideoGraph":
        """A graph file read again through its `npz_layout`, taken after `load` checked it:
        one ``pread``, each member checked against its CRC (so the bytes are those checked),
        the fields not checked again. What a streaming dataset does per item."""
        arrays = layout.read()
        return cls(
            **{name: arrays[name] for name in _GRAPH_FIELDS}, **{name: str(arrays[name]) for name in _GRAPH_TEXT}
        )


_GRAPH_TEXT = ("video_id", "scene", "source_sha256")
_GRAPH_FIELDS = {
    "pose": (np.float64, ("N", 3)),
    "explored": (np.bool_, ("N",)),
    "feature": (np.float32, ("N", None)),
    "edge_index": (np.int64, (2, "E")),
    "edge_attr": (np.float32, ("E", 16)),
    "distance": (np.float32, ("N", "N")),
    "frame": (np.int32, ("N",)),
    "first_frame": (np.int32, ("N",)),
    "parent": (np.int32, ("N",)),
    "cluster_of_frame": (np.int32, ("T",)),
}


def _check_graph_arrays(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Dtypes and shapes (N nodes, E edges, T frames), finiteness and index ranges."""
    first = {"N": ("pose", 0), "E": ("edge_index", 1), "T": ("cluster_of_frame", 0)}
    sizes = {d: arrays[name].shape[axis] if arrays[name].ndim > axis else -1 for d, (name, axis) in first.items()}
    for name, (dtype, dims) in _GRAPH_FIELDS.items():
        array = arrays[name]
        expected = tuple(
            array.shape[i] if d is None and i < array.ndim else sizes.get(d, d) for i, d in enumerate(dims)
        )
        if array.dtype != dtype or array.shape != expected:
            raise GraphError(
                f"{path}: field {name} is {array.dtype} {array.shape}, expected {np.dtype(dtype)} {expected}"
            )
        if array.dtype.kind == "f" and not np.isfinite(array).all():
            raise GraphError(f"{path}: field {name} is not finite")
    nodes, frames, clusters = sizes["N"], sizes["T"], int(arrays["explored"].sum())
    if not arrays["explored"][:clusters].all():
        raise GraphError(f"{path}: field explored: explored nodes must come first")
    ranges = {
        "edge_index": (0, nodes),
        "distance": (0.0, np.inf),
        "frame": (-1, frames),
        "first_frame": (-1, frames),
        "parent": (-1, clusters),
        "cluster_of_frame": (0, clusters),
    }
    for name, (low, high) in ranges.items():
        if ((arrays[name] < low) | (arrays[name] >= high)).any():
            raise GraphError(
                f"{path}: field {name} holds a value outside [{low}, {high}) ({nodes} nodes, {clusters} explored, "
                f"{frames} frames)"
            )


def graph_arrays(
    poses: list[Pose2] | np.ndarray, features: np.ndarray, explored: np.ndarray, edges: set[tuple[int, int]]
) -> dict[str, np.ndarray]:
    """What G_D reads of a graph, from the agent's map and from a video alike: ``x``
    (explored nodes' features, zeros on unexplored ones), ``edge_index`` (every undirected
    edge ``(a, b)``, ``a < b``, in both directions: all ``a -> b`` in sorted order, then
    their reverses) and ``edge_attr`` (each edge's flattened 4x4 pose of its target in its
    source's frame). ``poses``: the nodes' poses, or their (N, 3) array."""
    x = np.where(np.asarray(explored)[:, None], features, 0.0).astype(np.float32)
    pairs = sorted(edges) + sorted((b, a) for a, b in edges)
    edge_index = np.array(pairs, dtype=np.int64).reshape(-1, 2).T.copy()
    if not isinstance(poses, np.ndarray):
        poses = np.array([[p.x, p.y, p.heading] for p in poses])
    poses = poses.reshape(-1, 3)
    edge_attr = relative_transforms(poses[edge_index[0]], poses[edge_index[1]]).reshape(-1, 16).astype(np.float32)
    return {"x": x, "edge_index": edge_index, "edge_attr": edge_attr}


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
        model = AffinityPropagation(
            affinity="precomputed",
            damping=damping,
            preference=preference,
            max_iter=2000,
            convergence_iter=50,
            random_state=0,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("error", ConvergenceWarning)
            try:
                labels = model.fit_predict(similarity)
                break
            except ConvergenceWarning:
                continue
    else:
        raise ClusteringError(
            f"affinity propagation did not converge on {frames} frames with damping {', '.join(map(str, dampings))}"
        )
    exemplars = model.cluster_centers_indices_
    order = np.argsort([np.argmax(labels == k) for k in range(len(exemplars))], kind="stable")
    renumber = np.empty(len(order), dtype=np.int32)
    renumber[order] = np.arange(len(order))
    return renumber[labels].astype(np.int32), exemplars[order].astype(np.int32)


# ---------------------------------------------------------------------------- building


def _frontier_spots_from_depth(pose: Pose2, depth: np.ndarray, config: GraphConfig) -> list[Pose2]:
    angles = free_directions(depth, config.hfov_deg, config.sensor_height, config.explorable_area)
    return [frontier_spot(pose, a) for a in angles]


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


def _attachments(
    explored_members: list[np.ndarray], spots: list[tuple[Pose2, int]], odometry: np.ndarray, label_radius: float
):
    """Per node, (frames, offsets) where it touches the trajectory."""
    attach = [(members, np.zeros(len(members))) for members in explored_members]
    for spot, parent in spots:
        distance = np.linalg.norm(odometry[:, :2] - spot.xy, axis=1)
        near = np.nonzero(distance <= label_radius)[0]
        frames, offsets = attach[parent]
        attach.append((np.concatenate([frames, near]), np.concatenate([offsets + FRONTIER_DISTANCE, distance[near]])))
    return attach


def trajectory_labels(
    explored_members: list[np.ndarray], spots: list[tuple[Pose2, int]], odometry: np.ndarray, label_radius: float
) -> np.ndarray:
    """(N, N) label distances between the explored nodes (their member frames) and the
    unexplored ``spots`` (pose, parent node), in that order (see the module)."""
    return _trajectory_distances(_attachments(explored_members, spots, odometry, label_radius), odometry)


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
    arrays = graph_arrays(all_poses, feature, explored, edges)
    distance = trajectory_labels(members, spots, odometry, config.label_radius)
    return VideoGraph(
        video_id=video.video_id,
        scene=video.scene,
        pose=np.array([p.as_array() for p in all_poses]),
        explored=explored,
        feature=arrays["x"],
        edge_index=arrays["edge_index"],
        edge_attr=arrays["edge_attr"],
        distance=distance,
        frame=np.array(list(exemplars) + [-1] * len(spots), dtype=np.int32),
        first_frame=np.array([m[0] for m in members] + [-1] * len(spots), dtype=np.int32),
        parent=np.array([-1] * clusters + [p for _, p in spots], dtype=np.int32),
        cluster_of_frame=labels,
    )


# ------------------------------------------------------------------------ a dataset


def graphs_dir(dataset_root: Path, encoder_key: str) -> Path:
    return Path(dataset_root) / "graphs" / encoder_key


def check_graph_settings(dataset_root: Path, encoder, config: GraphConfig) -> None:
    """``graphs.json`` records the graph settings of a graph folder; other ones are refused."""
    from nrns.models.encoder_config import encoder_key

    check_or_write_settings(
        graphs_dir(dataset_root, encoder_key(encoder)) / "graphs.json", {"graph": dataclasses.asdict(config)}, "graphs"
    )


def _graph_problem(path: Path, dataset: VideoDataset, video_id: str) -> str | None:
    """Why the graph file of ``video_id`` cannot be used as it is (None when it can)."""
    if not path.is_file():
        return "missing"
    try:
        graph = VideoGraph.load(path)
    except GraphError as error:
        return str(error)
    return dataset.source_change(video_id, graph.source_sha256, path)


def build_graphs(
    dataset_root: Path, encoder, config: GraphConfig, progress: bool = True, shard: Shard | None = None
) -> Path:
    """Graphs of every video of a dataset (of ``shard``'s videos, where given), from cached
    features (computed when missing), into ``DATASET/graphs/<encoder key>/``. On a rerun,
    sound graphs of unchanged shards are kept; a damaged graph, or one made from a shard
    since replaced, is said and built again."""
    from tqdm import tqdm

    from nrns.data.builder import remove_temporaries
    from nrns.data.features import FeatureStore
    from nrns.models.encoder_config import encoder_key

    dataset = VideoDataset(dataset_root)
    video_ids = dataset.video_ids if shard is None else shard.of(dataset.video_ids)
    store = FeatureStore(dataset, encoder).compute(progress=progress, video_ids=video_ids)
    folder = graphs_dir(dataset_root, encoder_key(encoder))
    check_graph_settings(dataset_root, encoder, config)
    remove_temporaries(folder, None if shard is None else [folder / f"{v}.npz" for v in video_ids])
    todo = []
    for video_id in video_ids:
        path = folder / f"{video_id}.npz"
        problem = _graph_problem(path, dataset, video_id)
        if problem is not None and problem != "missing":
            print(f"{path}: {problem}; building it again", file=sys.stderr)
        if problem is not None:
            todo.append(video_id)
    for video_id in tqdm(todo, desc=f"graphs -> {folder}", unit="video", disable=not progress):
        entry = dataset.entry(video_id)
        video, features = dataset.load(video_id), store.get(video_id)
        try:
            graph = build_graph(video, features, config)
        except ClusteringError as error:
            raise ShardError(f"{dataset.root / entry['file']}: no graph for video {video_id}: {error}") from error
        dataclasses.replace(graph, source_sha256=entry["sha256"]).save(folder / f"{video_id}.npz")
    return folder


def iter_graphs(folder: Path) -> Iterator[tuple[Path, VideoGraph]]:
    """Every graph file of a graph folder and its graph, one at a time, each checked
    (`VideoGraph.load`). When the folder is a dataset's (``DATASET/graphs/<key>/``), every
    video of the dataset must have its graph, named by its video id and made from the shard
    the dataset holds now."""
    folder = Path(folder)
    paths = sorted(folder.glob("*.npz"))
    if not paths:
        raise GraphError(f"{folder}: no graphs (*.npz); run `nrns data graphs` first")
    root = folder.parent.parent
    dataset = VideoDataset(root) if (root / MANIFEST).is_file() else None
    if dataset is not None:
        listed = set(dataset.video_ids)
        missing = sorted(listed - {p.stem for p in paths})
        if missing:
            raise GraphError(
                f"{folder}: {len(missing)} videos of {root} have no graph ({', '.join(missing[:3])}...); run "
                f"`nrns data graphs --dataset {root}` to finish"
            )
    for path in paths:
        graph = VideoGraph.load(path)
        if dataset is not None:
            if graph.video_id not in listed:
                problem = "its video is not in the dataset"
            elif graph.video_id != path.stem:
                problem = f"holds the graph of video {graph.video_id}, not of the video its name says"
            else:
                problem = dataset.source_change(graph.video_id, graph.source_sha256, path)
            if problem is not None:
                raise GraphError(f"{path}: {problem}; run `nrns data graphs --dataset {root}` to rebuild it")
        yield path, graph


def load_graphs(folder: Path) -> list[VideoGraph]:
    """Every graph of a graph folder, checked as `iter_graphs` checks them."""
    return [graph for _, graph in iter_graphs(folder)]


def graphs_by_scene(folder: Path) -> dict[str, list[Path]]:
    """The graph files of a folder by scene, in file order, each checked once
    (`iter_graphs`): training datasets then read one scene's graphs at a time."""
    by_scene: dict[str, list[Path]] = {}
    for path, graph in iter_graphs(folder):
        by_scene.setdefault(graph.scene, []).append(path)
    return by_scene
