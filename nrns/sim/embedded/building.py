"""Procedural buildings: a pure description of rooms, doors, furniture and pictures.

A building is generated from (config, seed) alone, so the same seed always gives the same
building. Rooms are axis-aligned rectangles from a binary space partition of the footprint,
laid out on a 0.1 m grid; ``home`` buildings first cut a corridor spine through the
footprint. Doors connect adjacent rooms along a random spanning tree plus some loops.
Coordinates are in the world frame of `nrns.geometry` (metres, ``y`` north).
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Tuple

import numpy as np
from scipy import ndimage
from scipy.cluster.hierarchy import DisjointSet

from nrns.sim.config import BuildingConfig
from nrns.sim.embedded.catalog import ROOM_TYPES, FurnitureTemplate

GRID = 0.1  # layout unit in metres
MIN_ROOM_SIDE = 24  # grid units
DOOR_HEIGHT = 2.1
DOOR_MARGIN = 2  # grid units between a door and a room corner
DOOR_CLEARANCE = 0.9  # metres kept free of furniture in front of a door
PORTRAIT_DIR = "textures/portraits"

Rect = Tuple[int, int, int, int]  # x0, y0, x1, y1 in grid units


@dataclass(frozen=True)
class Room:
    kind: str
    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    @property
    def center(self) -> np.ndarray:
        return np.array([(self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2])


@dataclass(frozen=True)
class Door:
    """An opening between rooms ``a`` and ``b`` in the wall ``axis = line``.

    ``axis`` is ``x`` for a wall at constant x (extent along y) and ``y`` for a wall at
    constant y (extent along x); the opening spans ``[lo, hi]`` along the wall, from the
    floor to ``height``.
    """

    a: int
    b: int
    axis: str
    line: float
    lo: float
    hi: float
    height: float


@dataclass(frozen=True)
class Part:
    """A coloured box: world-frame ranges in x, y and z (height above the floor)."""

    x: Tuple[float, float]
    y: Tuple[float, float]
    z: Tuple[float, float]
    color: Tuple[float, float, float]


@dataclass(frozen=True)
class Furniture:
    name: str
    room: int
    footprint: Tuple[float, float, float, float]  # x0, y0, x1, y1
    height: float
    parts: Tuple[Part, ...]


@dataclass(frozen=True)
class Picture:
    """A framed picture on a wall: centre in world coordinates and the facing direction."""

    texture: str
    center: Tuple[float, float, float]
    facing: float
    width: float
    height: float


@dataclass(frozen=True)
class Building:
    family: str
    seed: int
    wall_height: float
    rooms: Tuple[Room, ...]
    doors: Tuple[Door, ...]
    furniture: Tuple[Furniture, ...]
    pictures: Tuple[Picture, ...]

    @property
    def scene_id(self) -> str:
        return scene_id(self.family, self.seed)

    @property
    def bounds(self) -> Tuple[float, float, float, float]:
        return (
            min(r.x0 for r in self.rooms),
            min(r.y0 for r in self.rooms),
            max(r.x1 for r in self.rooms),
            max(r.y1 for r in self.rooms),
        )


def scene_id(family: str, seed: int) -> str:
    return f"{family}_{seed:05d}"


def parse_scene_id(scene: str) -> tuple[str, int]:
    family, _, number = scene.rpartition("_")
    if family not in ("apartment", "home") or not number.isdigit():
        raise ValueError(f"scene id {scene!r} is not of the form apartment_NNNNN or home_NNNNN")
    return family, int(number)


def portrait_textures() -> list[str]:
    """Paths of miniworld's portrait images, sorted so that seeds pick them stably."""
    import importlib.util

    spec = importlib.util.find_spec("miniworld")
    folder = Path(spec.origin).parent / PORTRAIT_DIR
    return sorted(str(p) for p in folder.glob("*.png"))


# ----------------------------------------------------------------------------- layout


def _split(rng: np.random.Generator, rects: list[Rect], count: int) -> list[Rect]:
    """Binary space partition: split the largest splittable rectangle until ``count``."""
    rects = list(rects)
    while len(rects) < count:
        splittable = [r for r in rects if max(r[2] - r[0], r[3] - r[1]) >= 2 * MIN_ROOM_SIDE]
        if not splittable:
            break
        rect = max(splittable, key=lambda r: ((r[2] - r[0]) * (r[3] - r[1]), r))
        rects.remove(rect)
        x0, y0, x1, y1 = rect
        vertical = (x1 - x0) >= (y1 - y0)
        side = (x1 - x0) if vertical else (y1 - y0)
        lo = max(MIN_ROOM_SIDE, round(0.3 * side))
        hi = min(side - MIN_ROOM_SIDE, round(0.7 * side))
        cut = int(rng.integers(lo, hi + 1))
        if vertical:
            rects += [(x0, y0, x0 + cut, y1), (x0 + cut, y0, x1, y1)]
        else:
            rects += [(x0, y0, x1, y0 + cut), (x0, y0 + cut, x1, y1)]
    return rects


def _footprint(rng: np.random.Generator, area: float, aspect: float) -> tuple[int, int]:
    width = max(2 * MIN_ROOM_SIDE, round(math.sqrt(area * aspect) / GRID))
    height = max(MIN_ROOM_SIDE, round(area / (width * GRID) / GRID))
    return width, height


def _apartment_layout(rng, count: int, config: BuildingConfig) -> tuple[list[Rect], list[bool]]:
    area = count * rng.uniform(*config.room_area)
    width, height = _footprint(rng, area, rng.uniform(1.0, 1.6))
    rects = _split(rng, [(0, 0, width, height)], count)
    return rects, [False] * len(rects)


def _home_layout(rng, count: int, config: BuildingConfig) -> tuple[list[Rect], list[bool]]:
    corridor_width = int(rng.integers(12, 17))
    area = count * rng.uniform(*config.room_area)
    width, height = _footprint(rng, area, rng.uniform(1.3, 2.0))
    height = max(height, 2 * MIN_ROOM_SIDE + corridor_width)
    segments = max(1, min(count // 4, round(width * GRID / 7.0)))
    corridor_y0 = int(rng.integers(MIN_ROOM_SIDE, height - MIN_ROOM_SIDE - corridor_width + 1))
    corridor_y1 = corridor_y0 + corridor_width
    cuts = np.linspace(0, width, segments + 1).round().astype(int)
    corridors = [(int(a), corridor_y0, int(b), corridor_y1) for a, b in zip(cuts[:-1], cuts[1:])]
    rooms_left = count - segments
    below = (0, 0, width, corridor_y0)
    above = (0, corridor_y1, width, height)
    below_count = max(1, round(rooms_left * corridor_y0 / (height - corridor_width)))
    rects = _split(rng, [below], below_count) + _split(rng, [above], rooms_left - below_count)
    return corridors + rects, [True] * len(corridors) + [False] * len(rects)


def _shared_edge(a: Rect, b: Rect):
    """The wall two rectangles share: (axis, line, lo, hi) or None."""
    for axis, (a_lo, a_hi, b_lo, b_hi, a_s0, a_s1, b_s0, b_s1) in (
        ("x", (a[0], a[2], b[0], b[2], a[1], a[3], b[1], b[3])),
        ("y", (a[1], a[3], b[1], b[3], a[0], a[2], b[0], b[2])),
    ):
        if a_hi == b_lo or b_hi == a_lo:
            line = a_hi if a_hi == b_lo else a_lo
            lo, hi = max(a_s0, b_s0), min(a_s1, b_s1)
            if hi > lo:
                return axis, line, lo, hi
    return None


def _connect(rng, rects: list[Rect], corridor: list[bool], loop_probability: float) -> list[tuple]:
    """Doors: a random spanning tree over adjacent rooms (corridor links first), plus loops."""
    candidates = []
    for i in range(len(rects)):
        for j in range(i + 1, len(rects)):
            edge = _shared_edge(rects[i], rects[j])
            if edge is None:
                continue
            both_corridor = corridor[i] and corridor[j]
            if not both_corridor and edge[3] - edge[2] < 9 + 2 * DOOR_MARGIN:
                continue
            priority = 0.0 if both_corridor else (0.5 if corridor[i] or corridor[j] else 1.0)
            candidates.append((priority + rng.uniform(0.0, 0.5), i, j, edge, both_corridor))
    candidates.sort(key=lambda c: c[0])
    sets, doors = DisjointSet(range(len(rects))), []
    for _, i, j, edge, both_corridor in candidates:
        extra = corridor[i] or corridor[j]
        if sets.merge(i, j) or rng.uniform() < (0.8 if extra else loop_probability):
            doors.append((i, j, edge, both_corridor))
    if sets.n_subsets != 1:
        return []
    return doors


def _assign_types(rng, rects: list[Rect], corridor: list[bool], family: str) -> list[str]:
    area = [(r[2] - r[0]) * (r[3] - r[1]) for r in rects]
    rooms = [i for i in range(len(rects)) if not corridor[i]]
    rooms.sort(key=lambda i: (-area[i], i))
    kinds = ["corridor" if c else "" for c in corridor]
    by_size = list(rooms)
    kinds[by_size.pop(0)] = "living_room"
    bathrooms = 1 if family == "apartment" or len(rooms) < 8 else 1 + len(rooms) // 6
    for _ in range(min(bathrooms, len(by_size))):
        kinds[by_size.pop()] = "bathroom"
    if by_size:
        kinds[by_size.pop(int(rng.integers(len(by_size))))] = "kitchen"
    if by_size and len(rooms) >= 7:
        kinds[by_size.pop(int(rng.integers(len(by_size))))] = "dining_room"
    if by_size and (family == "home" or rng.uniform() < 0.4) and len(rooms) >= 4:
        kinds[by_size.pop(int(rng.integers(len(by_size))))] = "office"
    for i in by_size:
        kinds[i] = "bedroom"
    return kinds


# -------------------------------------------------------------------------- furniture


def _parts(template: FurnitureTemplate, box: tuple, height: float, wall_side: str, color) -> tuple[Part, ...]:
    """Boxes that make up one piece inside its footprint ``box``; ``wall_side`` is where its
    back is (``-x``, ``+x``, ``-y``, ``+y`` or ``none``)."""
    x0, y0, x1, y1 = box

    def part(bx0, by0, bx1, by1, z0, z1, shade=1.0):
        return Part((bx0, bx1), (by0, by1), (z0, z1), tuple(min(1.0, c * shade) for c in color))

    def back_strip(thickness):
        return {
            "-x": (x0, y0, x0 + thickness, y1),
            "+x": (x1 - thickness, y0, x1, y1),
            "-y": (x0, y0, x1, y0 + thickness),
            "+y": (x0, y1 - thickness, x1, y1),
        }.get(wall_side, (x0, y0, x1, y0 + thickness))

    if template.shape == "table":
        leg = 0.05
        top = part(x0, y0, x1, y1, height - 0.04, height)
        legs = [
            part(lx, ly, lx + leg, ly + leg, 0.0, height - 0.04, 0.8) for lx in (x0, x1 - leg) for ly in (y0, y1 - leg)
        ]
        return (top, *legs)
    if template.shape == "bed":
        frame = part(x0, y0, x1, y1, 0.0, 0.3, 0.6)
        mattress = part(x0, y0, x1, y1, 0.3, height, 1.0)
        head = part(*back_strip(0.08), 0.0, 1.05, 0.5)
        return frame, mattress, head
    if template.shape == "sofa":
        seat = part(x0, y0, x1, y1, 0.0, 0.45)
        back = part(*back_strip(0.25), 0.45, height, 0.8)
        return seat, back
    if template.shape == "shelf":
        carcass = part(x0, y0, x1, y1, 0.0, height, 0.7)
        shelves = tuple(part(x0, y0, x1, y1, z, z + 0.02, 1.2) for z in np.arange(0.4, height - 0.2, 0.4))
        return (carcass, *shelves)
    return (part(x0, y0, x1, y1, 0.0, height),)


def _door_zones(room_index: int, room: Room, doors: list[Door]) -> list[tuple]:
    """Rectangles inside a room, in front of each of its doors, kept free of furniture."""
    zones = []
    for door in doors:
        if room_index not in (door.a, door.b):
            continue
        if door.axis == "x":
            inward = 1.0 if abs(door.line - room.x0) < 1e-6 else -1.0
            xs = sorted((door.line, door.line + inward * DOOR_CLEARANCE))
            zones.append((xs[0], door.lo, xs[1], door.hi))
        else:
            inward = 1.0 if abs(door.line - room.y0) < 1e-6 else -1.0
            ys = sorted((door.line, door.line + inward * DOOR_CLEARANCE))
            zones.append((door.lo, ys[0], door.hi, ys[1]))
    return zones


def _overlaps(a: tuple, b: tuple, gap: float = 0.0) -> bool:
    return a[0] < b[2] + gap and b[0] < a[2] + gap and a[1] < b[3] + gap and b[1] < a[3] + gap


def _room_stays_connected(room: Room, boxes: list[tuple], anchors: list[np.ndarray], clearance: float) -> bool:
    """Whether every door anchor is in the main navigable region of the room, and that
    region keeps at least half of the room's navigable floor."""
    cell = 0.05
    cols = max(1, int(round((room.x1 - room.x0) / cell)))
    rows = max(1, int(round((room.y1 - room.y0) / cell)))
    free = np.ones((rows + 2, cols + 2), dtype=bool)
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    xs = room.x0 + (np.arange(cols) + 0.5) * cell
    ys = room.y0 + (np.arange(rows) + 0.5) * cell
    for x0, y0, x1, y1 in boxes:
        in_x = (xs > x0) & (xs < x1)
        in_y = (ys > y0) & (ys < y1)
        free[1:-1, 1:-1][np.ix_(in_y, in_x)] = False
    navigable = ndimage.distance_transform_edt(free) * cell > clearance
    empty = ndimage.distance_transform_edt(np.pad(np.ones((rows, cols), bool), 1)) * cell > clearance
    labels, count = ndimage.label(navigable)
    if count == 0:
        return False
    anchor_labels = set()
    for anchor in anchors:
        col = int(np.clip((anchor[0] - room.x0) / cell, 0, cols - 1)) + 1
        row = int(np.clip((anchor[1] - room.y0) / cell, 0, rows - 1)) + 1
        window = labels[max(0, row - 3) : row + 4, max(0, col - 3) : col + 4]
        values = window[window > 0]
        if values.size == 0:
            return False
        anchor_labels.add(int(np.bincount(values).argmax()))
    if len(anchor_labels) > 1:
        return False
    main = anchor_labels.pop() if anchor_labels else int(np.bincount(labels[labels > 0]).argmax())
    return (labels == main).sum() >= 0.5 * empty.sum()


def _door_anchors(zones: list[tuple]) -> list[np.ndarray]:
    return [np.array([(z[0] + z[2]) / 2, (z[1] + z[3]) / 2]) for z in zones]


def _furnish(rng, index: int, room: Room, doors: list[Door], clearance: float) -> list[Furniture]:
    zones = _door_zones(index, room, doors)
    anchors = _door_anchors(zones)
    placed: list[Furniture] = []
    for template in ROOM_TYPES[room.kind].furniture:
        for _ in range(int(rng.integers(template.count[0], template.count[1] + 1))):
            for _attempt in range(20):
                piece = _try_place(rng, index, room, template)
                if piece is None:
                    continue
                boxes = [f.footprint for f in placed]
                if any(_overlaps(piece.footprint, b, 0.1) for b in boxes):
                    continue
                if any(_overlaps(piece.footprint, z) for z in zones):
                    continue
                if not _room_stays_connected(room, boxes + [piece.footprint], anchors, clearance):
                    continue
                placed.append(piece)
                break
    return placed


def _try_place(rng, index: int, room: Room, template: FurnitureTemplate) -> Furniture | None:
    width = rng.uniform(*template.width)
    depth = rng.uniform(*template.depth)
    height = rng.uniform(*template.height)
    jitter = rng.uniform(0.9, 1.1, size=3)
    color = tuple(float(min(1.0, c * j)) for c, j in zip(template.color, jitter))
    gap = 0.02
    if template.placement == "wall":
        side = ["-x", "+x", "-y", "+y"][int(rng.integers(4))]
        along_x = side in ("-y", "+y")
        span = (room.x0, room.x1) if along_x else (room.y0, room.y1)
        if span[1] - span[0] < width + 2 * gap:
            return None
        start = rng.uniform(span[0] + gap, span[1] - gap - width)
        if side == "-x":
            box = (room.x0 + gap, start, room.x0 + gap + depth, start + width)
        elif side == "+x":
            box = (room.x1 - gap - depth, start, room.x1 - gap, start + width)
        elif side == "-y":
            box = (start, room.y0 + gap, start + width, room.y0 + gap + depth)
        else:
            box = (start, room.y1 - gap - depth, start + width, room.y1 - gap)
    else:
        side = "none"
        if rng.uniform() < 0.5:
            width, depth = depth, width
        margin = 0.6
        if room.x1 - room.x0 < width + 2 * margin or room.y1 - room.y0 < depth + 2 * margin:
            return None
        x = rng.uniform(room.x0 + margin, room.x1 - margin - width)
        y = rng.uniform(room.y0 + margin, room.y1 - margin - depth)
        box = (x, y, x + width, y + depth)
    if box[2] - box[0] <= 0 or box[3] - box[1] <= 0:
        return None
    box = tuple(float(v) for v in box)
    return Furniture(template.name, index, box, float(height), _parts(template, box, height, side, color))


# --------------------------------------------------------------------------- pictures


def _hang_pictures(
    rng, index: int, room: Room, doors: list[Door], furniture: list[Furniture], textures: list[str], count: int
) -> list[Picture]:
    pictures: list[Picture] = []
    for _ in range(count):
        for _attempt in range(10):
            side = ["-x", "+x", "-y", "+y"][int(rng.integers(4))]
            width = rng.uniform(0.5, 0.9)
            height = width * rng.uniform(0.7, 1.3)
            along_x = side in ("-y", "+y")
            span = (room.x0, room.x1) if along_x else (room.y0, room.y1)
            if span[1] - span[0] < width + 0.6:
                break
            middle = rng.uniform(span[0] + 0.3 + width / 2, span[1] - 0.3 - width / 2)
            z = rng.uniform(1.35, 1.7)
            line = {"-x": room.x0, "+x": room.x1, "-y": room.y0, "+y": room.y1}[side]
            extent = (middle - width / 2 - 0.1, middle + width / 2 + 0.1)
            axis = "y" if along_x else "x"
            if any(
                d.axis == axis and abs(d.line - line) < 1e-6 and d.lo < extent[1] and extent[0] < d.hi for d in doors
            ):
                continue
            near_wall = 0.02
            facing = {"-x": 0.0, "+x": math.pi, "-y": math.pi / 2, "+y": -math.pi / 2}[side]
            inward = {"-x": (near_wall, 0), "+x": (-near_wall, 0), "-y": (0, near_wall), "+y": (0, -near_wall)}[side]
            center = (line + inward[0], middle, z) if axis == "x" else (middle, line + inward[1], z)
            strip = (center[0] - 0.6, center[1] - 0.6, center[0] + 0.6, center[1] + 0.6)
            if any(f.height > z - height / 2 and _overlaps(f.footprint, strip) for f in furniture):
                continue
            if any(abs(p.center[0] - center[0]) + abs(p.center[1] - center[1]) < width + p.width for p in pictures):
                continue
            texture = textures[int(rng.integers(len(textures)))]
            pictures.append(Picture(texture, tuple(float(c) for c in center), facing, float(width), float(height)))
            break
    return pictures


# ------------------------------------------------------------------------------ build


def generate_building(config: BuildingConfig, seed: int, clearance: float) -> Building:
    """The building of ``seed`` in ``config.family``; ``clearance`` (the agent radius) keeps
    furniture from cutting rooms apart."""
    rng = np.random.default_rng([zlib.crc32(config.family.encode()), int(seed)])
    lo, hi = config.room_counts
    layout = _apartment_layout if config.family == "apartment" else _home_layout
    for _attempt in range(100):
        count = int(rng.integers(lo, hi + 1))
        rects, corridor = layout(rng, count, config)
        if len(rects) != count:
            continue
        links = _connect(rng, rects, corridor, config.loop_probability)
        if links:
            break
    else:
        raise RuntimeError(f"could not lay out a {config.family} with {lo}-{hi} rooms for seed {seed}")
    kinds = _assign_types(rng, rects, corridor, config.family)
    rooms = [Room(kind, r[0] * GRID, r[1] * GRID, r[2] * GRID, r[3] * GRID) for kind, r in zip(kinds, rects)]
    doors = []
    for i, j, (axis, line, lo_edge, hi_edge), both_corridor in links:
        if both_corridor:
            start, stop = lo_edge, hi_edge
        else:
            open_plan = {kinds[i], kinds[j]} in ({"living_room", "kitchen"}, {"living_room", "dining_room"})
            width = min(int(rng.integers(9, 12)), hi_edge - lo_edge - 2 * DOOR_MARGIN)
            if open_plan and rng.uniform() < 0.5:
                width = max(width, min(25, hi_edge - lo_edge - 2 * DOOR_MARGIN))
            start = int(rng.integers(lo_edge + DOOR_MARGIN, hi_edge - DOOR_MARGIN - width + 1))
            stop = start + width
        height = config.wall_height if both_corridor else DOOR_HEIGHT
        doors.append(Door(i, j, axis, line * GRID, start * GRID, stop * GRID, height))
    textures = portrait_textures()
    furniture: list[Furniture] = []
    pictures: list[Picture] = []
    for index, room in enumerate(rooms):
        pieces = _furnish(rng, index, room, doors, clearance)
        furniture += pieces
        count = int(rng.integers(0, config.max_pictures_per_room + 1))
        pictures += _hang_pictures(rng, index, room, doors, pieces, textures, count)
    return Building(
        config.family, int(seed), config.wall_height, tuple(rooms), tuple(doors), tuple(furniture), tuple(pictures)
    )
