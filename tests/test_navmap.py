import numpy as np
import pytest

from nrns.sim.config import BuildingConfig
from nrns.sim.embedded.building import Building, Room, generate_building
from nrns.sim.embedded.rasterize import occupancy_grid
from nrns.sim.navmap import NavMap

CELL, RADIUS = 0.05, 0.18


def navmap_of(building):
    occupied, origin = occupancy_grid(building, CELL)
    return NavMap(occupied, origin, CELL, RADIUS)


def empty_room(width=8.0, depth=6.0):
    return Building("apartment", 0, 2.6, (Room("living_room", 0.0, 0.0, width, depth),), (), (), ())


def test_walls_inflated_by_agent_radius():
    navmap = navmap_of(empty_room())
    assert navmap.is_navigable(np.array([4.0, 3.0]))
    assert navmap.is_navigable(np.array([0.3, 3.0]))
    assert not navmap.is_navigable(np.array([0.1, 3.0]))
    assert not navmap.is_navigable(np.array([-0.2, 3.0]))


def test_geodesic_equals_euclidean_in_an_empty_room():
    navmap = navmap_of(empty_room())
    rng = np.random.default_rng(0)
    for _ in range(30):
        a, b = navmap.sample_point(rng), navmap.sample_point(rng)
        assert navmap.geodesic_distance(a, b) == pytest.approx(np.linalg.norm(a - b), abs=CELL)


@pytest.mark.parametrize("family", ["apartment", "home"])
def test_geodesic_at_least_euclidean_in_buildings(family):
    building = generate_building(BuildingConfig(family=family), 4, RADIUS)
    navmap = navmap_of(building)
    rng = np.random.default_rng(1)
    longer = 0
    for _ in range(40):
        a, b = navmap.sample_point(rng), navmap.sample_point(rng)
        assert navmap.is_navigable(a) and navmap.is_navigable(b)
        geodesic, euclidean = navmap.geodesic_distance(a, b), float(np.linalg.norm(a - b))
        assert np.isfinite(geodesic)
        assert geodesic >= euclidean - 0.02
        longer += geodesic > 1.2 * euclidean
    assert longer > 0, "some pairs should need to go around walls"


def test_geodesic_around_a_wall_has_the_known_length():
    # Two 4x4 rooms side by side, joined by a door at the top of the shared wall x=4.
    from nrns.sim.embedded.building import Door

    rooms = (Room("bedroom", 0, 0, 4, 4), Room("office", 4, 0, 8, 4))
    building = Building("apartment", 0, 2.6, rooms, (Door(0, 1, "x", 4.0, 3.0, 4.0, 2.1),), (), ())
    navmap = navmap_of(building)
    a, b = np.array([2.0, 1.0]), np.array([6.0, 1.0])
    # Around the door post at (4, 3), kept RADIUS away: via (4, 3 + ~RADIUS).
    corner = np.array([4.0, 3.0 + RADIUS + CELL])
    expected = np.linalg.norm(corner - a) + np.linalg.norm(b - corner)
    assert navmap.geodesic_distance(a, b) == pytest.approx(expected, rel=0.04)


def test_disconnected_points_are_infinitely_far_and_never_sampled():
    rooms = (Room("bedroom", 0, 0, 4, 4), Room("office", 4, 0, 8, 4))
    navmap = navmap_of(Building("apartment", 0, 2.6, rooms, (), (), ()))
    assert navmap.geodesic_distance(np.array([2.0, 2.0]), np.array([6.0, 2.0])) == float("inf")
    rng = np.random.default_rng(0)
    sides = {bool(navmap.sample_point(rng)[0] > 4.0) for _ in range(50)}
    assert len(sides) == 1


def test_segment_check_sees_furniture():
    from nrns.sim.embedded.building import Furniture, Part

    part = Part((3.0, 4.0), (2.0, 4.0), (0.0, 0.5), (1.0, 0.0, 0.0))
    table = Furniture("table", 0, (3.0, 2.0, 4.0, 4.0), 0.5, (part,))
    building = Building("apartment", 0, 2.6, (Room("kitchen", 0, 0, 8, 6),), (), (table,), ())
    navmap = navmap_of(building)
    assert not navmap.segment_is_free(np.array([1.0, 3.0]), np.array([6.0, 3.0]))
    assert navmap.segment_is_free(np.array([1.0, 1.0]), np.array([6.0, 1.0]))
    ends = np.array([[6.0, 3.0], [6.0, 1.0], [1.0, 5.0], [3.5, 3.0], [1.0, 1.0]])
    batched = navmap.segments_are_free(np.array([1.0, 1.0]), ends)
    assert (
        batched.tolist()
        == [navmap.segment_is_free(np.array([1.0, 1.0]), end) for end in ends]
        == [False, True, True, False, True]
    )


def test_fields_of_goals_in_one_cell_do_not_depend_on_which_came_first():
    navmap = navmap_of(empty_room())
    first, second = np.array([2.01, 2.01]), np.array([2.04, 2.04])  # one 5 cm cell
    assert (navmap.to_cell(first) == navmap.to_cell(second)).all()
    navmap.geodesic_field(first)
    fresh = navmap_of(empty_room()).geodesic_field(second)
    np.testing.assert_array_equal(navmap.geodesic_field(second), fresh)
