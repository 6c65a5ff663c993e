"""Pictures of a building for a person to look at: a top-down map (rooms by type, doors,
furniture, walls, the navigable free space, the viewpoints) and a strip of RGB and depth
views rendered from those viewpoints."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from nrns.geometry import Pose2
from nrns.runinfo import atomic_write_bytes
from nrns.sim.embedded.building import Building
from nrns.sim.embedded.catalog import ROOM_TYPES
from nrns.sim.embedded.world import EmbeddedSimulator
from nrns.sim.navmap import NavMap

PIXELS_PER_CELL = 3
OUTSIDE = (60, 60, 60)
WALL = (20, 20, 20)
FURNITURE = (120, 80, 50)
DOOR = (40, 170, 40)
VIEW = (200, 30, 30)
DEPTH_RANGE = 8.0


def _cell_centers(navmap: NavMap) -> np.ndarray:
    """World (x, y) of every cell centre, shaped (rows, cols, 2)."""
    return navmap.cell_center(np.argwhere(np.ones(navmap.shape, bool))).reshape(*navmap.shape, 2)


def _inside(centers: np.ndarray, box: tuple) -> np.ndarray:
    x0, y0, x1, y1 = box
    return (centers[..., 0] > x0) & (centers[..., 0] < x1) & (centers[..., 1] > y0) & (centers[..., 1] < y1)


def viewpoints(building: Building, navmap: NavMap, count: int) -> list[tuple[Pose2, str]]:
    """One pose per room, largest rooms first: the most open spot of the room, looking at
    the farthest of its doors (or along the room when it has none)."""
    order = sorted(range(len(building.rooms)), key=lambda i: -building.rooms[i].area)
    centers = _cell_centers(navmap)
    poses = []
    for index in order[:count]:
        room = building.rooms[index]
        candidates = _inside(centers, (room.x0, room.y0, room.x1, room.y1)) & navmap.reachable
        if not candidates.any():
            continue
        clearance = np.where(candidates, navmap.clearance, -1.0)
        spot = centers[np.unravel_index(np.argmax(clearance), clearance.shape)]
        doors = [d for d in building.doors if index in (d.a, d.b)]
        if doors:
            mids = [
                np.array([d.line, (d.lo + d.hi) / 2]) if d.axis == "x" else np.array([(d.lo + d.hi) / 2, d.line])
                for d in doors
            ]
            target = max(mids, key=lambda m: float(np.linalg.norm(m - spot)))
        else:
            long_x = room.x1 - room.x0 >= room.y1 - room.y0
            target = spot + (np.array([1.0, 0.0]) if long_x else np.array([0.0, 1.0]))
        heading = math.atan2(target[1] - spot[1], target[0] - spot[0])
        poses.append((Pose2(spot[0], spot[1], heading), room.kind))
    return poses


def top_down_map(building: Building, navmap: NavMap, views: list[tuple[Pose2, str]]) -> np.ndarray:
    """RGB image, north up: room floors coloured by type (lighter where navigable), walls,
    furniture, doors and numbered viewpoint arrows."""
    rows, cols = navmap.shape
    image = np.zeros((rows, cols, 3), dtype=np.uint8)
    image[:] = OUTSIDE
    centers = _cell_centers(navmap)
    for room in building.rooms:
        inside = _inside(centers, (room.x0, room.y0, room.x1, room.y1))
        color = np.array(ROOM_TYPES[room.kind].top_view_color)
        image[inside] = (0.6 * color).astype(np.uint8)
        image[inside & navmap.reachable] = color
    furniture = np.zeros(navmap.shape, bool)
    for piece in building.furniture:
        furniture |= _inside(centers, piece.footprint)
    image[navmap.occupied & ~furniture] = WALL
    image[furniture] = FURNITURE
    image = np.repeat(np.repeat(image, PIXELS_PER_CELL, axis=0), PIXELS_PER_CELL, axis=1)
    image = np.ascontiguousarray(image[::-1])

    def pixel(x: float, y: float) -> tuple[int, int]:
        col = (x - navmap.origin[0]) / navmap.cell_size * PIXELS_PER_CELL
        row = (y - navmap.origin[1]) / navmap.cell_size * PIXELS_PER_CELL
        return int(round(col)), int(round(rows * PIXELS_PER_CELL - row))

    for door in building.doors:
        if door.axis == "x":
            a, b = pixel(door.line, door.lo), pixel(door.line, door.hi)
        else:
            a, b = pixel(door.lo, door.line), pixel(door.hi, door.line)
        cv2.line(image, a, b, DOOR, 3)
    for room in building.rooms:
        label = room.kind.replace("_", " ")
        (w, h), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1)
        cx, cy = pixel(*room.center)
        cv2.putText(image, label, (cx - w // 2, cy + h // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for number, (pose, _) in enumerate(views, start=1):
        start = pixel(pose.x, pose.y)
        tip = pixel(pose.x + 0.8 * math.cos(pose.heading), pose.y + 0.8 * math.sin(pose.heading))
        cv2.arrowedLine(image, start, tip, VIEW, 2, tipLength=0.3)
        cv2.putText(
            image, str(number), (start[0] + 4, start[1] - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.5, VIEW, 1, cv2.LINE_AA
        )
    return image


def depth_to_color(depth: np.ndarray) -> np.ndarray:
    scaled = (np.clip(depth / DEPTH_RANGE, 0.0, 1.0) * 255).astype(np.uint8)
    return cv2.applyColorMap(scaled, cv2.COLORMAP_VIRIDIS)[..., ::-1]


def view_strip(sim: EmbeddedSimulator, views: list[tuple[Pose2, str]]) -> np.ndarray:
    """RGB views on top, depth (viridis, 0-8 m) below, one column per viewpoint."""
    columns = []
    for number, (pose, kind) in enumerate(views, start=1):
        rgb, depth = sim.render(pose)
        column = np.concatenate([rgb, depth_to_color(depth)], axis=0)
        label = np.full((18, column.shape[1], 3), 255, dtype=np.uint8)
        cv2.putText(
            label,
            f"{number}: {kind.replace('_', ' ')}",
            (3, 13),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
        columns.append(np.concatenate([column, label], axis=0))
    return np.concatenate(columns, axis=1)


def write_png(path: Path, rgb: np.ndarray) -> None:
    ok, png = cv2.imencode(".png", rgb[..., ::-1])
    if not ok:
        raise OSError(f"could not encode {path} as PNG")
    atomic_write_bytes(path, png.tobytes())


def write_preview(sim: EmbeddedSimulator, scene: str, out: Path, count: int) -> list[Path]:
    building = sim.load(scene)
    views = viewpoints(building, sim.navmap, count)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "topdown.png", out / "views.png"]
    write_png(paths[0], top_down_map(building, sim.navmap, views))
    write_png(paths[1], view_strip(sim, views))
    return paths
