"""Occupancy grid of a building, rasterised from the same description the renderer draws.

Walls are the rooms' outlines, two cells thick (one each side of the line) except where a
door opens them; furniture occupies the cells whose centres fall inside its footprint;
everything outside the rooms is occupied.
"""

from __future__ import annotations

import numpy as np

from nrns.sim.embedded.building import Building

MARGIN = 0.5  # metres of occupied border around the building


def occupancy_grid(building: Building, cell_size: float) -> tuple[np.ndarray, tuple[float, float]]:
    """Boolean grid (rows along y, columns along x) and its world origin."""
    x0, y0, x1, y1 = building.bounds
    origin = (x0 - MARGIN, y0 - MARGIN)
    cols = int(np.ceil((x1 - x0 + 2 * MARGIN) / cell_size))
    rows = int(np.ceil((y1 - y0 + 2 * MARGIN) / cell_size))
    xs = origin[0] + (np.arange(cols) + 0.5) * cell_size
    ys = origin[1] + (np.arange(rows) + 0.5) * cell_size
    occupied = np.ones((rows, cols), dtype=bool)

    def cells_in(box):
        bx0, by0, bx1, by1 = box
        return np.ix_((ys > by0) & (ys < by1), (xs > bx0) & (xs < bx1))

    for room in building.rooms:
        occupied[cells_in((room.x0, room.y0, room.x1, room.y1))] = False
    for room in building.rooms:
        for axis, line, lo, hi in (
            ("x", room.x0, room.y0, room.y1),
            ("x", room.x1, room.y0, room.y1),
            ("y", room.y0, room.x0, room.x1),
            ("y", room.y1, room.x0, room.x1),
        ):
            _draw_wall(occupied, origin, cell_size, xs, ys, axis, line, lo, hi)
    for door in building.doors:
        _open_door(occupied, origin, cell_size, xs, ys, door)
    for piece in building.furniture:
        occupied[cells_in(piece.footprint)] = True
    return occupied, origin


def _wall_cells(origin, cell_size, axis, line):
    """Indices of the two cell columns (or rows) on either side of a wall line."""
    index = int(round((line - origin[0 if axis == "x" else 1]) / cell_size))
    return slice(index - 1, index + 1)


def _draw_wall(occupied, origin, cell_size, xs, ys, axis, line, lo, hi):
    across = _wall_cells(origin, cell_size, axis, line)
    if axis == "x":
        occupied[(ys >= lo - cell_size) & (ys <= hi + cell_size), across] = True
    else:
        occupied[across, (xs >= lo - cell_size) & (xs <= hi + cell_size)] = True


def _open_door(occupied, origin, cell_size, xs, ys, door):
    across = _wall_cells(origin, cell_size, door.axis, door.line)
    if door.axis == "x":
        occupied[(ys > door.lo) & (ys < door.hi), across] = False
    else:
        occupied[across, (xs > door.lo) & (xs < door.hi)] = False
