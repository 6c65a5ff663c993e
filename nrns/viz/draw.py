"""What recordings are made of: one explicit `RecordingStream` per file, written to a
temporary name and renamed when complete, and the conversions from our arrays (images,
grids, poses, graphs) to Rerun archetypes.

The world view is 3-D with ``z`` up (the floor at ``z = 0``), in metres of the world frame
(`nrns.geometry`), so maps, trajectories and graphs overlay exactly; it is seen from above.
"""

from __future__ import annotations

import math
import uuid
from pathlib import Path

import cv2
import numpy as np
import rerun as rr

from nrns.geometry import Pose2
from nrns.sim.navmap import NavMap

APPLICATION = "nrns"
JPEG_QUALITY = 85
DEPTH_METER = 1000.0  # depth is stored in millimetres
MARKER_HEIGHT = 0.05  # metres above the floor for points and lines, so the map stays under them

EXPLORED_COLOR = (70, 130, 230)
SUBGOAL_COLOR = (255, 60, 200)
FREE_COLOR = (40, 200, 90)
BLOCKED_COLOR = (220, 50, 40)
AGENT_COLOR = (250, 170, 20)
GOAL_COLOR = (230, 30, 30)


def open_recording(path: Path, name: str, blueprint) -> tuple[rr.RecordingStream, Path]:
    """A stream saving to ``path`` + ``.part`` (renamed by `close_recording`), so that an
    interrupted recording never looks complete. Its recording id is ``name`` plus a random
    suffix: the viewer merges recordings that share an id, and the same episode recorded in
    two runs (two sweep rows, before and after a change) must open side by side."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(path.name + ".part")
    stream = rr.RecordingStream(APPLICATION, recording_id=f"{name}-{uuid.uuid4().hex[:8]}")
    stream.save(part, default_blueprint=blueprint)
    stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    return stream, part


def close_recording(stream: rr.RecordingStream, part: Path, keep: bool = True) -> Path | None:
    """Flush and close the stream; the file lands under its final name when ``keep``, and
    is removed otherwise. Returns the final path, or None."""
    stream.flush()
    stream.disconnect()
    part = Path(part)
    if not keep:
        part.unlink(missing_ok=True)
        return None
    final = part.with_name(part.name.removesuffix(".part"))
    part.replace(final)
    return final


def jpeg_bytes(rgb: np.ndarray) -> bytes:
    bgr = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)  # half the time of a reversed-channel copy
    ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise ValueError(f"could not JPEG-encode an image of shape {rgb.shape}")
    return data.tobytes()


def jpeg(rgb: np.ndarray) -> rr.EncodedImage:
    return rr.EncodedImage(contents=jpeg_bytes(rgb), media_type="image/jpeg")


def depth_millimetres(depth: np.ndarray) -> np.ndarray:
    """Depth as uint16 millimetres (half the bytes of float32); unknown depth (inf, nan)
    is 0, which Rerun shows as no depth."""
    millimetres = np.multiply(depth, DEPTH_METER, dtype=np.float32)
    millimetres[~np.isfinite(millimetres)] = 0.0
    return np.clip(millimetres, 0, 65535, out=millimetres).astype(np.uint16)


def _depth_columns(values: list[np.ndarray]):
    formats = [rr.components.ImageFormat(width=v.shape[1], height=v.shape[0], channel_datatype="U16") for v in values]
    return rr.DepthImage.columns(buffer=[v.tobytes() for v in values], format=formats)


# The style of each per-step entity, logged once, statically, when it is first added.
STEP_STYLES = {
    "camera/rgb": lambda: rr.EncodedImage.from_fields(media_type="image/jpeg"),
    "camera/depth": lambda: rr.DepthImage.from_fields(meter=DEPTH_METER, colormap="turbo"),
    "world/agent": lambda: rr.Arrows3D.from_fields(colors=[AGENT_COLOR], radii=0.04),
    "world/path": lambda: rr.LineStrips3D.from_fields(colors=[AGENT_COLOR], radii=0.02),
    "world/estimate": lambda: rr.Points3D.from_fields(colors=[(255, 255, 255)], radii=0.06, labels=["pose estimate"]),
}

# How each per-step entity's values (one per step) become columns; metrics/* are scalars.
STEP_COLUMNS = {
    "camera/rgb": lambda values: rr.EncodedImage.columns(blob=values),
    "camera/depth": _depth_columns,
    "world/agent": lambda values: rr.Arrows3D.columns(origins=[v[0] for v in values], vectors=[v[1] for v in values]),
    "world/path": lambda values: rr.LineStrips3D.columns(strips=values),
    "world/estimate": lambda values: rr.Points3D.columns(positions=values),
    "metrics": lambda values: rr.Scalars.columns(scalars=np.asarray(values, dtype=float)),
}


class StepColumns:
    """The entities logged at every step, sent as columns: one `send_columns` call per
    entity and batch, where logging row by row costs about 0.1 ms of Python per entity and
    step."""

    def __init__(self, stream: rr.RecordingStream, timeline: str):
        self.stream, self.timeline = stream, timeline
        self.rows: dict[str, tuple[list, list]] = {}
        self.styled: set[str] = set()

    def add(self, entity: str, step: int, value) -> None:
        if entity not in self.styled:
            self.styled.add(entity)
            if entity in STEP_STYLES:
                self.stream.log(entity, STEP_STYLES[entity](), static=True)
        steps, values = self.rows.setdefault(entity, ([], []))
        steps.append(step)
        values.append(value)

    def send(self) -> None:
        """Send what was added since the last call."""
        for entity, (steps, values) in self.rows.items():
            columns = STEP_COLUMNS[entity if entity in STEP_COLUMNS else entity.split("/")[0]](values)
            self.stream.send_columns(entity, indexes=[rr.TimeColumn(self.timeline, sequence=steps)], columns=columns)
        self.rows = {}


def grid_map(cells: np.ndarray, origin: Pose2, cell_size: float) -> rr.GridMap:
    """A uint8 grid (``cells[row, col]``, rows along ``+y``, as `NavMap`) placed with its
    cell (0, 0) corner at ``origin``, turned by its heading. Rerun places the image's
    lower-left corner (its last row) there, so the rows go in reversed."""
    cells = np.ascontiguousarray(np.asarray(cells)[::-1], dtype=np.uint8)
    return rr.GridMap(
        data=cells.tobytes(),
        format=rr.components.ImageFormat(
            width=cells.shape[1], height=cells.shape[0], color_model="L", channel_datatype="U8"
        ),
        cell_size=cell_size,
        translation=[origin.x, origin.y, 0.0],
        rotation_axis_angle=rr.RotationAxisAngle(axis=[0.0, 0.0, 1.0], radians=origin.heading),
        colormap=rr.components.Colormap.RvizMap,
    )


def scene_map(navmap: NavMap) -> rr.GridMap:
    """The scene's free-space map: free 0, unreachable free space 50, obstacles 100 (the
    occupancy convention of ROS maps)."""
    cells = np.where(navmap.occupied, 100, np.where(navmap.reachable, 0, 50))
    return grid_map(cells, Pose2(navmap.origin[0], navmap.origin[1], 0.0), navmap.cell_size)


def floor_points(xy: np.ndarray) -> np.ndarray:
    """(N, 3) points just above the floor."""
    xy = np.asarray(xy, dtype=np.float32).reshape(-1, 2)
    return np.hstack([xy, np.full((len(xy), 1), MARKER_HEIGHT, dtype=np.float32)])


def heading_arrow(pose: Pose2, length: float = 0.4) -> tuple[np.ndarray, np.ndarray]:
    """Origin and vector (3-D) of an arrow showing a pose."""
    return floor_points(pose.xy)[0], np.array([length * math.cos(pose.heading), length * math.sin(pose.heading), 0.0])


def distance_colors(distances: np.ndarray, cap: float = 10.0) -> np.ndarray:
    """Near (green) to far (red) RGB per value; grey where the value is not finite."""
    distances = np.asarray(distances, dtype=float)
    t = np.clip(np.nan_to_num(distances, nan=cap, posinf=cap) / cap, 0.0, 1.0)[:, None]
    colors = (1 - t) * np.array(FREE_COLOR) + t * np.array(BLOCKED_COLOR)
    colors[~np.isfinite(distances)] = (150, 150, 150)
    return colors.astype(np.uint8)


def node_labels(count: int, distances: np.ndarray | None) -> list[str]:
    """Each node's index, with its distance in metres when given."""
    return [f"{i}" if distances is None else f"{i}: {distances[i]:.2f} m" for i in range(count)]


def log_graph(
    stream: rr.RecordingStream,
    path: str,
    positions: np.ndarray,
    explored: np.ndarray,
    edges,
    distances: np.ndarray | None = None,
    static: bool = False,
) -> None:
    """A topological graph as three batches: explored nodes, unexplored nodes and all edges
    as line strips. Nodes are labelled with their index and with ``distances`` (metres per
    node) when given, which also colours the unexplored ones; only those labels show by
    default (the others on hover)."""
    positions = floor_points(positions)
    explored = np.asarray(explored, dtype=bool)
    labels = node_labels(len(positions), distances)
    index = np.arange(len(positions))
    stream.log(
        f"{path}/explored",
        rr.Points3D(
            positions[explored],
            colors=EXPLORED_COLOR,
            radii=0.1,
            labels=[labels[i] for i in index[explored]],
            show_labels=False,
        ),
        static=static,
    )
    unexplored = index[~explored]
    colors = distance_colors(distances[unexplored]) if distances is not None else (200, 200, 200)
    stream.log(
        f"{path}/unexplored",
        rr.Points3D(
            positions[unexplored],
            colors=colors,
            radii=0.08,
            labels=[labels[i] for i in unexplored],
            show_labels=distances is not None,
        ),
        static=static,
    )
    pairs = np.array(sorted(edges), dtype=int).reshape(-1, 2)
    stream.log(f"{path}/edges", rr.LineStrips3D(positions[pairs], colors=(120, 120, 160), radii=0.015), static=static)


def highlight(stream: rr.RecordingStream, path: str, position: np.ndarray | None, label: str = "") -> None:
    """One node drawn large (the chosen sub-goal, the current frame's node); cleared when
    ``position`` is None."""
    if position is None:
        stream.log(path, rr.Clear(recursive=False))
    else:
        stream.log(
            path,
            rr.Points3D(floor_points(position), colors=SUBGOAL_COLOR, radii=0.16, labels=[label], show_labels=True),
        )


def markdown(title: str, lines: list[str]) -> rr.TextDocument:
    return rr.TextDocument("\n".join([f"# {title}", "", *[f"- {line}" for line in lines]]), media_type="text/markdown")
