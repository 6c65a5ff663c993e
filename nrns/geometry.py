"""Poses and transforms: the one place where frames are defined.

World frame: right-handed, metres, ``x`` east, ``y`` north, ``z`` up; the floor is ``z = 0``.
A planar pose ``(x, y, heading)`` has its heading in radians, counter-clockwise from ``+x``,
wrapped to ``(-pi, pi]``. The body frame of a pose has ``+x`` forward and ``+y`` to the left.
Full transforms are 4x4 homogeneous matrices mapping body coordinates to world coordinates.
Every function here is pure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def wrap_angle(angle: float) -> float:
    """Wrap an angle in radians to ``(-pi, pi]``."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


@dataclass(frozen=True)
class Pose2:
    """Planar pose in the world frame: position in metres, heading in radians."""

    x: float
    y: float
    heading: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", float(self.x))
        object.__setattr__(self, "y", float(self.y))
        object.__setattr__(self, "heading", wrap_angle(float(self.heading)))

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.heading])

    @classmethod
    def from_array(cls, values) -> "Pose2":
        x, y, heading = (float(v) for v in values)
        return cls(x, y, heading)


def pose_to_matrix(pose: Pose2) -> np.ndarray:
    """4x4 body-to-world transform of a planar pose (rotation about ``z``)."""
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    matrix = np.eye(4)
    matrix[:2, :2] = [[c, -s], [s, c]]
    matrix[0, 3] = pose.x
    matrix[1, 3] = pose.y
    return matrix


def compose(pose: Pose2, delta: Pose2) -> Pose2:
    """The pose reached by applying ``delta`` (expressed in ``pose``'s body frame)."""
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    return Pose2(
        pose.x + c * delta.x - s * delta.y,
        pose.y + s * delta.x + c * delta.y,
        pose.heading + delta.heading,
    )


def relative_pose(origin: Pose2, target: Pose2) -> Pose2:
    """``target`` expressed in the body frame of ``origin``: ``compose(origin, result) == target``."""
    dx, dy = target.x - origin.x, target.y - origin.y
    c, s = math.cos(origin.heading), math.sin(origin.heading)
    return Pose2(c * dx + s * dy, -s * dx + c * dy, target.heading - origin.heading)


def relative_transform(origin: Pose2, target: Pose2) -> np.ndarray:
    """4x4 transform of ``target`` in ``origin``'s body frame (the edge feature of a graph)."""
    return relative_transforms(origin.as_array()[None], target.as_array()[None])[0]


def relative_poses(origins: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Each target pose in its origin's body frame, for many pairs at once: planar poses
    (n, 3) each, (n, 3) of ahead, left and turn (radians, not wrapped)."""
    origins, targets = np.asarray(origins, dtype=np.float64), np.asarray(targets, dtype=np.float64)
    dx, dy = targets[:, 0] - origins[:, 0], targets[:, 1] - origins[:, 1]
    c, s = np.cos(origins[:, 2]), np.sin(origins[:, 2])
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, targets[:, 2] - origins[:, 2]])


def relative_transforms(origins: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """The 4x4 transform of each target pose in its origin's body frame, for many pairs at
    once: planar poses (n, 3) each, (n, 4, 4)."""
    ahead, left, turn = relative_poses(origins, targets).T
    matrices = np.tile(np.eye(4), (len(ahead), 1, 1))
    matrices[:, 0, 0], matrices[:, 0, 1] = np.cos(turn), -np.sin(turn)
    matrices[:, 1, 0], matrices[:, 1, 1] = np.sin(turn), np.cos(turn)
    matrices[:, 0, 3], matrices[:, 1, 3] = ahead, left
    return matrices


def pairwise_polar(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For planar poses (n, 3), each (n, n) with [a, b] about pose b seen from pose a: the
    distance to b's position, its bearing in a's body frame, and the absolute difference of
    the two headings (radians, in [0, pi])."""
    poses = np.asarray(poses, dtype=np.float64)
    delta = poses[None, :, :2] - poses[:, None, :2]
    cos, sin = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    ahead, left = cos * delta[..., 0] + sin * delta[..., 1], -sin * delta[..., 0] + cos * delta[..., 1]
    turn = np.abs(np.angle(np.exp(1j * (poses[None, :, 2] - poses[:, None, 2]))))
    return np.hypot(ahead, left), np.arctan2(left, ahead), turn


def body_to_world(pose: Pose2, points: np.ndarray) -> np.ndarray:
    """Points (N, 2) in the body frame of ``pose``, expressed in the world frame."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    return points @ np.array([[c, s], [-s, c]]) + pose.xy


def world_to_body(pose: Pose2, points: np.ndarray) -> np.ndarray:
    """Points (N, 2) of the world frame, expressed in the body frame of ``pose`` (the
    inverse of `body_to_world`)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    return (points - pose.xy) @ np.array([[c, -s], [s, c]])


def polar_to_body(rho: float, phi: float) -> np.ndarray:
    """Body-frame point at distance ``rho`` and bearing ``phi`` (left positive)."""
    return np.array([rho * math.cos(phi), rho * math.sin(phi)])


def horizontal_to_vertical_fov(hfov_deg: float, height: int, width: int) -> float:
    """Vertical field of view (degrees) of a pinhole camera with square pixels."""
    half = math.radians(hfov_deg) / 2.0
    return math.degrees(2.0 * math.atan(math.tan(half) * height / width))


# Habitat's frame: metres, y up, the agent facing -z at the identity rotation; quaternions
# are (x, y, z, w). Ours maps to it as x -> x, y -> -z, z -> y.


def to_habitat_position(x: float, y: float, height: float = 0.0) -> list[float]:
    return [float(x), float(height), float(-y)]


def from_habitat_position(position) -> np.ndarray:
    """Planar (x, y) of a Habitat position [x, up, z]."""
    return np.array([float(position[0]), -float(position[2])])


def heading_to_habitat_rotation(heading: float) -> list[float]:
    """Quaternion (x, y, z, w) about Habitat's up axis that faces our ``heading``."""
    angle = heading - math.pi / 2
    return [0.0, math.sin(angle / 2), 0.0, math.cos(angle / 2)]


def habitat_rotation_to_heading(rotation) -> float:
    """Our heading of a Habitat quaternion (x, y, z, w), from its forward (-z) axis."""
    x, y, z, w = (float(v) for v in rotation)
    forward_x = -2.0 * (x * z + w * y)
    forward_z = -(1.0 - 2.0 * (x * x + y * y))
    return wrap_angle(math.atan2(-forward_z, forward_x))


def habitat_topdown_to_grid(
    navigable: np.ndarray, lower_bound, meters_per_pixel: float
) -> tuple[np.ndarray, tuple[float, float]]:
    """Our navigable grid and its origin (`nrns.sim.navmap`'s convention: rows along +y)
    from habitat-sim's ``pathfinder.get_topdown_view``, whose rows run along +z and columns
    along +x from the navmesh bounds' minimum, each cell tested at its corner
    ``(min_x + col * mpp, min_z + row * mpp)`` (habitat-sim ``src/esp/nav/PathFinder.cpp``,
    ``getTopDownView``). Our y is Habitat's -z, so the rows flip; the origin puts each tested
    point at the centre of its cell."""
    navigable = np.asarray(navigable, dtype=bool)
    half = meters_per_pixel / 2.0
    top_z = float(lower_bound[2]) + (navigable.shape[0] - 1) * meters_per_pixel + half
    return np.flipud(navigable).copy(), (float(lower_bound[0]) - half, -top_z)
