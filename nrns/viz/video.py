"""Data recordings: one passive video with its topological graph, on timeline ``frame``,
so a person can check the training data.

Entity paths:

- ``camera/rgb`` (JPEG) and ``camera/depth`` (metric, when the video has depth) per frame;
- ``world/map`` (static, for videos of the embedded world): the scene's free-space map;
- ``world/trajectory`` (static): the true path; ``world/frames`` (static): every frame's
  position, coloured by its cluster (``class_ids``) and labelled with frame and cluster;
- ``world/graph/{explored,unexplored,edges}`` (static): the video's graph, every node
  labelled with its label distance (metres along the trajectory) to the node of the last
  frame, unexplored nodes coloured by it; ``world/graph/current``: the current frame's node;
- ``world/agent`` per frame: the camera's true pose; ``metrics/cluster`` per frame (with a
  graph: a video's clusters are its explored nodes);
- ``video/info`` (static): dataset, video, scene, graph folder and counts.

The graph is in the video's odometry frame; it is placed in the world through the first
frame's true pose.
"""

from __future__ import annotations

import json
from pathlib import Path

import rerun as rr

from nrns.data.graphs import VideoGraph
from nrns.data.shards import Video
from nrns.errors import ShardError
from nrns.geometry import Pose2, body_to_world
from nrns.sim.navmap import NavMap
from nrns.viz import draw
from nrns.viz.blueprints import video_blueprint


def dataset_world(root: Path):
    """The `WorldConfig` a generated dataset was recorded in (from its dataset.json), or
    None for imported video (RealEstate10K) that has no world."""
    from jsonargparse import ArgumentParser

    from nrns.data.builder import DATASET_INFO
    from nrns.sim.config import WorldConfig

    path = Path(root) / DATASET_INFO
    try:
        settings = json.loads(path.read_text()).get("settings", {}) if path.is_file() else {}
    except (ValueError, AttributeError) as error:  # bad JSON or UTF-8, or not an object
        raise ShardError(f"{path}: not the dataset's settings ({error})") from error
    if "world" not in settings:
        return None
    parser = ArgumentParser()
    parser.add_argument("--world", type=WorldConfig)
    try:
        return parser.instantiate(parser.parse_object({"world": settings["world"]})).world
    except Exception as error:  # jsonargparse reports any mismatch in its own error types
        raise ShardError(f"{path}: settings.world is not a world config ({error})") from error


def record_video(video: Video, graph: VideoGraph | None, navmap: NavMap | None, info: list[str], out: Path) -> Path:
    """Write ``video`` (and ``graph``, when built) to the recording ``out``."""
    start = Pose2.from_array(video.true_pose[0])
    positions = video.true_pose[:, :2]
    corners = navmap.corners if navmap is not None else (positions.min(axis=0) - 1.0, positions.max(axis=0) + 1.0)
    stream, part = draw.open_recording(out, video.video_id, video_blueprint(*corners))
    if navmap is not None:
        stream.log("world/map", draw.scene_map(navmap), static=True)
    clusters = graph.cluster_of_frame if graph is not None else None
    stream.log(
        "world/trajectory",
        rr.LineStrips3D([draw.floor_points(positions)], colors=draw.AGENT_COLOR, radii=0.015),
        static=True,
    )
    labels = [f"frame {t}" + ("" if clusters is None else f": cluster {clusters[t]}") for t in range(video.frames)]
    stream.log(
        "world/frames",
        rr.Points3D(draw.floor_points(positions), class_ids=clusters, radii=0.03, labels=labels),
        static=True,
    )
    if graph is not None:
        node_positions = body_to_world(start, graph.pose[:, :2])
        goal = int(graph.cluster_of_frame[-1])
        edges = {(int(a), int(b)) for a, b in graph.edge_index.T if a < b}
        draw.log_graph(
            stream, "world/graph", node_positions, graph.explored, edges, graph.distance[:, goal], static=True
        )
        info = [
            *info,
            f"graph: {int(graph.explored.sum())} explored nodes (clusters), {int((~graph.explored).sum())} "
            f"unexplored, {len(edges)} edges; labels: metres along the trajectory to node {goal} (the last "
            "frame's)",
        ]
    else:
        info = [*info, "graph: none built yet (`nrns data graphs`)"]
    stream.log("video/info", draw.markdown(f"Video {video.video_id}", info), static=True)
    columns = draw.StepColumns(stream, "frame")
    for t in range(video.frames):
        stream.set_time("frame", sequence=t)
        columns.add("camera/rgb", t, draw.jpeg_bytes(video.rgb[t]))
        if video.depth is not None:
            columns.add("camera/depth", t, draw.depth_millimetres(video.depth[t]))
        columns.add("world/agent", t, draw.heading_arrow(Pose2.from_array(video.true_pose[t])))
        if clusters is not None:
            columns.add("metrics/cluster", t, float(clusters[t]))
            if t == 0 or clusters[t] != clusters[t - 1]:
                node = int(clusters[t])
                draw.highlight(stream, "world/graph/current", node_positions[node], f"node {node} (frames from {t})")
    columns.send()
    return draw.close_recording(stream, part)
