"""Navigation map: an occupancy grid inflated by the agent radius, with geodesic fields.

Grid convention: ``grid[row, col]`` covers world ``x`` in ``[x0 + col*cell, x0 + (col+1)*cell)``
and ``y`` in ``[y0 + row*cell, y0 + (row+1)*cell)``. A cell is navigable when its centre is
more than the agent radius from the centre of every occupied cell. Only the largest
4-connected navigable region is "reachable"; points are sampled there. Geodesic distances
come from the fast-marching method (scikit-fmm) over navigable cells.
"""

from __future__ import annotations

from collections import OrderedDict
from functools import cached_property

import numpy as np
import skfmm
from scipy import ndimage

_FIELD_CACHE_SIZE = 32
_SOURCE_RADIUS_CELLS = 1.0
_PLANNING_MARGIN = 0.3  # metres of extra clearance below which planning slows down


def grid_cells(points: np.ndarray, origin, cell_size: float) -> np.ndarray:
    """Integer (row, col) of points (N, 2) in a grid with this origin and cell size (the
    convention above); may lie outside the grid."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    cols = np.floor((points[:, 0] - origin[0]) / cell_size).astype(int)
    rows = np.floor((points[:, 1] - origin[1]) / cell_size).astype(int)
    return np.stack([rows, cols], axis=1)


class NavMap:
    def __init__(self, occupied: np.ndarray, origin: tuple[float, float], cell_size: float, agent_radius: float):
        occupied = np.asarray(occupied, dtype=bool)
        if occupied.ndim != 2:
            raise ValueError(f"occupancy grid must be 2-D, got shape {occupied.shape}")
        self.occupied = occupied
        self.origin = (float(origin[0]), float(origin[1]))
        self.cell_size = float(cell_size)
        self.agent_radius = float(agent_radius)
        self.clearance = ndimage.distance_transform_edt(~occupied) * self.cell_size
        self.navigable = self.clearance > self.agent_radius
        self.labels, count = ndimage.label(self.navigable)  # 4-connected navigable regions, 0 elsewhere
        if count == 0:
            raise ValueError("the navigation map has no navigable cell")
        sizes = np.bincount(self.labels.ravel())[1:]
        self.reachable = self.labels == (1 + int(np.argmax(sizes)))
        self._fields: OrderedDict[tuple[str, float, float], np.ndarray] = OrderedDict()

    @cached_property
    def _reachable_cells(self) -> np.ndarray:
        return np.argwhere(self.reachable)

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    @property
    def corners(self) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of the grid's low corner (``origin``) and of its high corner."""
        low = np.array(self.origin)
        return low, low + np.array(self.shape[::-1]) * self.cell_size

    def to_cell(self, points: np.ndarray) -> np.ndarray:
        """Integer (row, col) of world points (N, 2); may lie outside the grid."""
        return grid_cells(points, self.origin, self.cell_size)

    def cell_center(self, cells: np.ndarray) -> np.ndarray:
        """World (x, y) of cell centres given (N, 2) integer (row, col)."""
        cells = np.asarray(cells).reshape(-1, 2)
        x = self.origin[0] + (cells[:, 1] + 0.5) * self.cell_size
        y = self.origin[1] + (cells[:, 0] + 0.5) * self.cell_size
        return np.stack([x, y], axis=1)

    def _lookup(self, grid: np.ndarray, points: np.ndarray) -> np.ndarray:
        """``grid``'s value at each point (N, 2); zero (False) outside the grid."""
        cells = self.to_cell(points)
        rows, cols = cells[:, 0], cells[:, 1]
        inside = (rows >= 0) & (rows < grid.shape[0]) & (cols >= 0) & (cols < grid.shape[1])
        result = np.zeros(len(cells), dtype=grid.dtype)
        result[inside] = grid[rows[inside], cols[inside]]
        return result

    def region_at(self, point: np.ndarray) -> int:
        """Label of the navigable region holding ``point`` (see ``labels``); 0 for none."""
        return int(self._lookup(self.labels, point)[0])

    def navigable_at(self, points: np.ndarray) -> np.ndarray:
        """Boolean per point (N, 2): can the agent's centre stand there."""
        return self._lookup(self.navigable, points)

    def is_navigable(self, point: np.ndarray) -> bool:
        return bool(self.navigable_at(point)[0])

    def segment_is_free(self, start: np.ndarray, end: np.ndarray) -> bool:
        """Whether every point of the straight segment is navigable (sampled at half a cell)."""
        return bool(self.segments_are_free(start, np.asarray(end, dtype=float).reshape(1, 2))[0])

    def segments_are_free(self, start: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Per end point (N, 2): whether the segment from ``start`` is free, each sampled
        at half a cell, all in one lookup."""
        start = np.asarray(start, dtype=float).reshape(2)
        ends = np.asarray(ends, dtype=float).reshape(-1, 2)
        lengths = np.linalg.norm(ends - start, axis=1)
        counts = np.maximum(2, np.ceil(lengths / (0.5 * self.cell_size)).astype(int) + 1)
        segment = np.repeat(np.arange(len(ends)), counts)
        first = np.repeat(np.cumsum(counts) - counts, counts)
        t = ((np.arange(counts.sum()) - first) / (counts[segment] - 1))[:, None]
        free = self.navigable_at(start + t * (ends[segment] - start))
        return np.logical_and.reduceat(free, np.cumsum(counts) - counts) if len(ends) else np.zeros(0, dtype=bool)

    def sample_point(self, rng: np.random.Generator) -> np.ndarray:
        """A point uniform over the reachable region."""
        cell = self._reachable_cells[rng.integers(len(self._reachable_cells))]
        corner = np.array([self.origin[0] + cell[1] * self.cell_size, self.origin[1] + cell[0] * self.cell_size])
        return corner + rng.uniform(0.0, self.cell_size, size=2)

    def geodesic_field(self, goal: np.ndarray) -> np.ndarray:
        """Geodesic distance (metres) from every cell centre to ``goal``; NaN where unreachable."""
        return self._cached_field("geodesic", goal)

    def planning_field(self, goal: np.ndarray) -> np.ndarray:
        """Travel time to ``goal`` where motion slows near obstacles, so that paths that
        descend it keep to the middle of doors and passages."""
        return self._cached_field("planning", goal)

    def _cached_field(self, kind: str, goal: np.ndarray) -> np.ndarray:
        goal = np.asarray(goal, dtype=float).reshape(2)
        if not self.is_navigable(goal):
            raise ValueError(f"goal {goal.tolist()} is not navigable")
        # Keyed by the exact goal: a field depends on where in its cell the goal lies, so a
        # cell key would hand one goal the field of another and make results depend on
        # what was asked before.
        key = (kind, float(goal[0]), float(goal[1]))
        if key in self._fields:
            self._fields.move_to_end(key)
            return self._fields[key]
        field = self._fast_marching(goal, kind == "planning")
        self._fields[key] = field
        if len(self._fields) > _FIELD_CACHE_SIZE:
            self._fields.popitem(last=False)
        return field

    def _fast_marching(self, goal: np.ndarray, slow_near_obstacles: bool) -> np.ndarray:
        # The zero level set is a small circle around the goal, given as exact signed
        # distances near it so that fast marching starts sub-cell accurate.
        radius = _SOURCE_RADIUS_CELLS * self.cell_size
        rows, cols = np.indices(self.shape)
        x = self.origin[0] + (cols + 0.5) * self.cell_size
        y = self.origin[1] + (rows + 0.5) * self.cell_size
        distance = np.hypot(x - goal[0], y - goal[1])
        phi = np.where(distance < 3.0 * radius, distance - radius, 1.0)
        phi = np.ma.MaskedArray(phi, mask=~self.navigable)
        try:
            if slow_near_obstacles:
                speed = np.clip((self.clearance - self.agent_radius) / _PLANNING_MARGIN, 0.05, 1.0)
                travelled = skfmm.travel_time(phi, speed, dx=self.cell_size, order=1)
            else:
                travelled = skfmm.distance(phi, dx=self.cell_size, order=2)
        except ValueError:
            # No free cell borders the goal's own (an isolated navigable cell): only the
            # goal itself is reachable.
            travelled = np.ma.MaskedArray(np.full(self.shape, np.nan), mask=True)
        field = np.ma.filled(travelled.astype(float), np.nan) + radius
        field[~self.navigable] = np.nan
        return np.where(phi.data < 0, distance, field)

    def field_value(self, field: np.ndarray, point: np.ndarray) -> float:
        """Bilinear interpolation of a field at a point over the valid neighbouring cells."""
        point = np.asarray(point, dtype=float).reshape(2)
        fx = (point[0] - self.origin[0]) / self.cell_size - 0.5
        fy = (point[1] - self.origin[1]) / self.cell_size - 0.5
        c0, r0 = int(np.floor(fx)), int(np.floor(fy))
        tx, ty = fx - c0, fy - r0
        total, weight = 0.0, 0.0
        for dr, dc, w in ((0, 0, (1 - ty) * (1 - tx)), (0, 1, (1 - ty) * tx), (1, 0, ty * (1 - tx)), (1, 1, ty * tx)):
            r, c = r0 + dr, c0 + dc
            if 0 <= r < self.shape[0] and 0 <= c < self.shape[1] and np.isfinite(field[r, c]) and w > 0:
                total += w * field[r, c]
                weight += w
        if weight == 0.0:
            row, col = self.to_cell(point)[0]
            inside = 0 <= row < self.shape[0] and 0 <= col < self.shape[1]
            value = field[row, col] if inside else np.nan
            return float(value) if np.isfinite(value) else float("inf")
        return total / weight

    def geodesic_distance(self, a: np.ndarray, b: np.ndarray) -> float:
        """Shortest navigable path length from ``a`` to ``b``; ``inf`` when unreachable."""
        if not (self.is_navigable(a) and self.is_navigable(b)):
            return float("inf")
        return self.field_value(self.geodesic_field(b), a)
