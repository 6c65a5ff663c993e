import math

import numpy as np
import pytest

from nrns.geometry import (
    Pose2,
    body_to_world,
    compose,
    horizontal_to_vertical_fov,
    pose_to_matrix,
    relative_pose,
    relative_transform,
    wrap_angle,
)


def test_wrap_angle_range():
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-0.5) == pytest.approx(-0.5)
    assert wrap_angle(2 * math.pi + 0.25) == pytest.approx(0.25)


def test_pose_matrix_pins_the_world_frame():
    # Heading pi/2 faces north (+y); the body's forward axis maps to world +y.
    pose = Pose2(1.0, 2.0, math.pi / 2)
    matrix = pose_to_matrix(pose)
    forward_in_world = matrix @ np.array([1.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(forward_in_world[:3], [1.0, 3.0, 0.0], atol=1e-12)
    left_in_world = matrix @ np.array([0.0, 1.0, 0.0, 1.0])
    np.testing.assert_allclose(left_in_world[:3], [0.0, 2.0, 0.0], atol=1e-12)
    assert math.atan2(matrix[1, 0], matrix[0, 0]) == pytest.approx(pose.heading)


def test_compose_and_relative_are_inverse():
    rng = np.random.default_rng(0)
    for _ in range(100):
        a = Pose2(*rng.uniform(-5, 5, 2), rng.uniform(-4, 4))
        b = Pose2(*rng.uniform(-5, 5, 2), rng.uniform(-4, 4))
        back = compose(a, relative_pose(a, b))
        assert back.as_array() == pytest.approx(b.as_array(), abs=1e-9)
        np.testing.assert_allclose(
            relative_transform(a, b), np.linalg.inv(pose_to_matrix(a)) @ pose_to_matrix(b), atol=1e-9
        )


def relative_points(pose, points):
    """World points in ``pose``'s body frame, through 4x4 transforms (the inverse of body_to_world)."""
    homogeneous = np.column_stack([points, np.zeros(len(points)), np.ones(len(points))])
    return (np.linalg.inv(pose_to_matrix(pose)) @ homogeneous.T).T[:, :2]


def test_body_world_points_round_trip():
    pose = Pose2(2.0, -1.0, 0.7)
    points = np.array([[1.0, 0.0], [0.0, 2.0], [-3.0, 1.5]])
    np.testing.assert_allclose(relative_points(pose, body_to_world(pose, points)), points, atol=1e-12)
    np.testing.assert_allclose(body_to_world(pose, [[1.0, 0.0]])[0], [2.0 + math.cos(0.7), -1.0 + math.sin(0.7)])


def test_vertical_fov_of_the_paper_camera():
    # 120 degrees horizontal on a 4:3 image.
    assert horizontal_to_vertical_fov(120.0, 480, 640) == pytest.approx(104.82, abs=0.01)
    assert horizontal_to_vertical_fov(90.0, 100, 100) == pytest.approx(90.0)


def test_habitat_frame_conversions():
    from nrns.geometry import (
        from_habitat_position,
        habitat_rotation_to_heading,
        heading_to_habitat_rotation,
        to_habitat_position,
    )

    # Facing +y (north) is Habitat's identity rotation, which faces -z.
    assert heading_to_habitat_rotation(math.pi / 2) == pytest.approx([0.0, 0.0, 0.0, 1.0])
    assert to_habitat_position(1.0, 2.0, 0.5) == [1.0, 0.5, -2.0]
    np.testing.assert_allclose(from_habitat_position([1.0, 0.5, -2.0]), [1.0, 2.0])
    for heading in np.linspace(-3.1, 3.1, 13):
        assert habitat_rotation_to_heading(heading_to_habitat_rotation(heading)) == pytest.approx(heading, abs=1e-9)
    # A quaternion turning 90 degrees left (about +y) from identity faces -x in Habitat: west.
    q = [0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)]
    assert abs(habitat_rotation_to_heading(q)) == pytest.approx(math.pi)


def test_habitat_topdown_view_to_our_grid():
    from nrns.geometry import habitat_topdown_to_grid, to_habitat_position
    from nrns.sim.navmap import grid_cells

    # A 3 x 4 top-down view at 0.5 m from bounds (x, z) = (1, -2), each cell tested at its
    # corner: one free cell at row 0 and column 3, tested at (x, z) = (2.5, -2).
    view = np.zeros((3, 4), dtype=bool)
    view[0, 3] = True
    grid, origin = habitat_topdown_to_grid(view, (1.0, 0.0, -2.0), 0.5)
    assert origin == (0.75, 0.75) and grid.shape == (3, 4)
    tested = np.array([2.5, 2.0])  # our (x, y) of that point: Habitat z = -2
    assert to_habitat_position(*tested)[2] == -2.0
    ((row, col),) = grid_cells(tested[None], origin, 0.5)
    assert grid[row, col] and grid.sum() == 1
    centre = np.array([origin[0] + (col + 0.5) * 0.5, origin[1] + (row + 0.5) * 0.5])
    np.testing.assert_allclose(centre, tested)
