"""Room types of the embedded world: their surfaces and their furniture.

Each type has its own wall, floor and ceiling textures (names of miniworld's textures) and
its own furniture, so that what a room looks like says what kind of room it is.
Furniture sizes are (width along the wall, depth, height) ranges in metres; most pieces are
below the 1.25 m eye level, a few (wardrobes, fridges, shelves) are taller.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Tuple

Range = Tuple[float, float]


@dataclass(frozen=True)
class Surfaces:
    wall: str
    floor: str
    ceiling: str


@dataclass(frozen=True)
class FurnitureTemplate:
    """A kind of furniture piece.

    ``shape`` selects how the piece is built from boxes: ``block`` (one box), ``table``
    (a top on four legs), ``bed`` (frame, mattress, headboard), ``sofa`` (seat and back),
    ``shelf`` (a carcass with shelves). ``placement`` is ``wall`` (its back against a wall)
    or ``center`` (free-standing).
    """

    name: str
    shape: Literal["block", "table", "bed", "sofa", "shelf"]
    placement: Literal["wall", "center"]
    width: Range
    depth: Range
    height: Range
    color: Tuple[float, float, float]
    count: Tuple[int, int] = (1, 1)


@dataclass(frozen=True)
class RoomType:
    name: str
    surfaces: Surfaces
    furniture: Tuple[FurnitureTemplate, ...]
    top_view_color: Tuple[int, int, int]


def _piece(name, shape, placement, width, depth, height, color, count=(1, 1)):
    return FurnitureTemplate(name, shape, placement, width, depth, height, color, count)


ROOM_TYPES = {
    room.name: room
    for room in (
        RoomType(
            "living_room",
            Surfaces("stucco", "wood_planks", "ceiling_tile_noborder"),
            (
                _piece("sofa", "sofa", "wall", (1.8, 2.4), (0.85, 0.95), (0.8, 0.9), (0.55, 0.2, 0.2)),
                _piece("coffee_table", "table", "center", (0.9, 1.2), (0.5, 0.7), (0.4, 0.5), (0.45, 0.3, 0.15)),
                _piece("tv_stand", "block", "wall", (1.2, 1.8), (0.4, 0.5), (0.5, 0.6), (0.15, 0.15, 0.15)),
                _piece("armchair", "sofa", "wall", (0.8, 0.9), (0.8, 0.9), (0.8, 0.9), (0.25, 0.35, 0.6), (0, 2)),
            ),
            (230, 180, 120),
        ),
        RoomType(
            "kitchen",
            Surfaces("white", "floor_tiles_bw", "ceiling_tiles"),
            (
                _piece("counter", "block", "wall", (1.8, 3.0), (0.6, 0.65), (0.88, 0.92), (0.85, 0.85, 0.8)),
                _piece("fridge", "block", "wall", (0.7, 0.8), (0.65, 0.7), (1.75, 1.9), (0.95, 0.95, 0.95)),
                _piece(
                    "kitchen_table", "table", "center", (1.0, 1.4), (0.7, 0.9), (0.72, 0.78), (0.6, 0.45, 0.3), (0, 1)
                ),
            ),
            (240, 240, 160),
        ),
        RoomType(
            "dining_room",
            Surfaces("wood", "marble", "ceiling_tile_noborder"),
            (
                _piece("dining_table", "table", "center", (1.6, 2.2), (0.9, 1.0), (0.72, 0.78), (0.35, 0.2, 0.1)),
                _piece("sideboard", "block", "wall", (1.2, 1.8), (0.45, 0.5), (0.8, 0.9), (0.4, 0.25, 0.15)),
                _piece("chair", "block", "wall", (0.45, 0.5), (0.45, 0.5), (0.85, 0.95), (0.3, 0.2, 0.1), (0, 2)),
            ),
            (200, 160, 200),
        ),
        RoomType(
            "bedroom",
            Surfaces("drywall", "wood", "ceiling_tile_noborder"),
            (
                _piece("bed", "bed", "wall", (1.4, 1.8), (1.95, 2.1), (0.5, 0.6), (0.9, 0.9, 0.95)),
                _piece("wardrobe", "block", "wall", (1.0, 1.6), (0.55, 0.62), (1.9, 2.1), (0.5, 0.35, 0.25)),
                _piece("nightstand", "block", "wall", (0.4, 0.5), (0.35, 0.45), (0.5, 0.6), (0.5, 0.35, 0.25), (0, 2)),
                _piece("desk", "table", "wall", (1.0, 1.3), (0.55, 0.65), (0.72, 0.76), (0.7, 0.7, 0.7), (0, 1)),
            ),
            (160, 200, 240),
        ),
        RoomType(
            "bathroom",
            Surfaces("marble", "concrete_tiles", "white"),
            (
                _piece("bathtub", "block", "wall", (1.5, 1.7), (0.7, 0.8), (0.55, 0.62), (0.97, 0.97, 1.0)),
                _piece("sink", "block", "wall", (0.55, 0.9), (0.45, 0.55), (0.85, 0.9), (0.9, 0.9, 0.92)),
                _piece("toilet", "block", "wall", (0.4, 0.45), (0.6, 0.7), (0.42, 0.48), (1.0, 1.0, 1.0)),
            ),
            (150, 230, 220),
        ),
        RoomType(
            "office",
            Surfaces("brick_wall", "cardboard", "ceiling_tiles"),
            (
                _piece("office_desk", "table", "wall", (1.2, 1.6), (0.6, 0.75), (0.72, 0.76), (0.3, 0.3, 0.32)),
                _piece("bookshelf", "shelf", "wall", (0.8, 1.2), (0.3, 0.38), (1.8, 2.0), (0.55, 0.4, 0.25), (1, 2)),
                _piece(
                    "filing_cabinet", "block", "wall", (0.45, 0.5), (0.55, 0.62), (1.0, 1.3), (0.45, 0.5, 0.55), (0, 1)
                ),
            ),
            (190, 220, 160),
        ),
        RoomType(
            "corridor",
            Surfaces("concrete", "concrete_tiles", "ceiling_tiles"),
            (_piece("console", "block", "wall", (0.7, 1.0), (0.3, 0.35), (0.8, 0.9), (0.3, 0.25, 0.2), (0, 1)),),
            (210, 210, 210),
        ),
    )
}
