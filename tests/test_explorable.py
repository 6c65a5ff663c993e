"""G_EA on hand-made depth images with known answers."""

import math

import numpy as np
import pytest

from nrns.explorable import ExplorableAreaConfig, back_project, free_directions

HFOV, SENSOR, H, W = 120.0, 1.25, 120, 160


def ray_cast(planes, far=30.0):
    """z-depth of a pinhole camera (at SENSOR height, looking along +x) in a world of
    axis-aligned planes: ('x', value) walls ahead, ('y', value) side walls, ('z', 0) floor."""
    focal = (W / 2) / math.tan(math.radians(HFOV) / 2)
    u = np.arange(W) + 0.5 - W / 2
    v = np.arange(H) + 0.5 - H / 2
    left = -u[None, :] / focal * np.ones((H, 1))
    up = -v[:, None] / focal * np.ones((1, W))
    depth = np.full((H, W), far)
    for axis, value in planes:
        with np.errstate(divide="ignore", invalid="ignore"):
            if axis == "x":
                t = np.full((H, W), value)
            elif axis == "y":
                t = value / left
            else:
                t = (value - SENSOR) / up
        t = np.where(np.isfinite(t) & (t > 0), t, np.inf)
        depth = np.minimum(depth, t)
    return depth.astype(np.float32)


def degrees(angles):
    return sorted(int(round(math.degrees(a))) for a in angles)


def test_back_projection_of_a_wall():
    points = back_project(np.full((H, W), 2.0, np.float32), HFOV, SENSOR)
    assert np.allclose(points[:, 0], 2.0)
    assert points[:, 1].max() == pytest.approx(2.0 * math.tan(math.radians(60)) * (W - 1) / W, rel=1e-3)
    assert points[:, 2].min() < 0 < SENSOR < points[:, 2].max()


def test_wall_two_metres_ahead_blocks_straight_ahead():
    free = degrees(free_directions(ray_cast([("x", 2.0), ("z", 0.0)]), HFOV, SENSOR))
    assert 0 not in free and 15 not in free and -15 not in free
    # The wall is 2 / cos(60) = 4 m away along the outermost rays: more than 3 m.
    assert 60 in free and -60 in free


def test_open_space_leaves_every_direction_free():
    free = degrees(free_directions(ray_cast([("z", 0.0)]), HFOV, SENSOR))
    assert free == [-60, -45, -30, -15, 0, 15, 30, 45, 60]


def test_open_corridor_is_free_ahead_only():
    corridor = ray_cast([("y", 0.6), ("y", -0.6), ("z", 0.0), ("x", 15.0)])
    free = degrees(free_directions(corridor, HFOV, SENSOR))
    assert free == [0]


def test_low_obstacle_blocks_but_overhang_does_not():
    config = ExplorableAreaConfig(fallback_distance=None)
    # A box 0.5 m high from 1.5 m ahead: seen on its face below eye level.
    face = ray_cast([("z", 0.0)])
    focal = (W / 2) / math.tan(math.radians(HFOV) / 2)
    v = np.arange(H) + 0.5 - H / 2
    height_at_box = SENSOR - v / focal * 1.5
    rows = (height_at_box > 0) & (height_at_box < 0.5)
    face[rows, :] = np.minimum(face[rows, :], 1.5)
    assert 0 not in degrees(free_directions(face, HFOV, SENSOR, config))
    # Something only above max_height (a lintel at 2 m) leaves the way free.
    lintel = ray_cast([("z", 0.0)])
    high = (SENSOR - v / focal * 1.5) > 2.0
    lintel[high, :] = np.minimum(lintel[high, :], 1.5)
    assert 0 in degrees(free_directions(lintel, HFOV, SENSOR, config))


def test_on_a_real_render(apartment_sim):
    from nrns.geometry import Pose2
    from nrns.sim.embedded.building import Building, Room

    room = Building("apartment", 0, 2.6, (Room("office", 0.0, 0.0, 8.0, 4.0),), (), (), ())
    facing_wall = apartment_sim.reset(room, Pose2(6.5, 2.0, 0.0)).depth
    along_room = apartment_sim.reset(room, Pose2(1.0, 2.0, 0.0)).depth
    papers = ExplorableAreaConfig(fallback_distance=None)  # 3 m of free space, nothing less
    assert 0 not in degrees(free_directions(facing_wall, HFOV, SENSOR, papers))
    assert 0 in degrees(free_directions(along_room, HFOV, SENSOR, papers))


def test_a_room_without_three_free_metres_falls_back_to_shorter_free_directions():
    room = ray_cast([("x", 2.0), ("y", 1.2), ("y", -1.2), ("z", 0.0)])  # 2 m deep, 2.4 m wide: nothing free for 3 m
    papers = ExplorableAreaConfig(fallback_distance=None)
    assert degrees(free_directions(room, HFOV, SENSOR, papers)) == []
    assert 0 in degrees(free_directions(room, HFOV, SENSOR))  # the default falls back to 1.5 m
    open_space = ray_cast([("z", 0.0)])
    assert (
        free_directions(open_space, HFOV, SENSOR, papers).tolist() == free_directions(open_space, HFOV, SENSOR).tolist()
    )


def wall_with_a_door(distance: float, door: tuple[float, float], far: float = 15.0) -> np.ndarray:
    """z-depth of a wall ``distance`` ahead with a doorway from ``door[0]`` to ``door[1]``
    metres to the left (open floor beyond it, up to a wall ``far`` ahead)."""
    focal = (W / 2) / math.tan(math.radians(HFOV) / 2)
    left = -(np.arange(W) + 0.5 - W / 2) / focal * distance  # where each column meets the wall
    depth = np.where((left > door[0]) & (left < door[1]), far, distance) * np.ones((H, 1))
    return np.minimum(depth, ray_cast([("z", 0.0)])).astype(np.float32)


@pytest.mark.parametrize("clearance, found", [(ExplorableAreaConfig().clearance, True), (0.18, False)])
def test_a_doorway_between_the_rays_is_found(clearance, found):
    """A doorway 0.8 m wide (the agent is 0.36 m) 2 m ahead, between the straight-ahead ray
    and the one 15 degrees left: a corridor of the agent's radius drawn along each ray
    misses it (the wall's back-projected points fill whole cells), the default's narrower
    one does not (docs/results.md, eighteenth pass)."""
    depth = wall_with_a_door(2.0, (-0.08, 0.72))
    free = degrees(free_directions(depth, HFOV, SENSOR, ExplorableAreaConfig(clearance=clearance)))
    assert (0 in free or 15 in free) == found


@pytest.mark.parametrize("rays, found", [(1, []), (5, [3, 9])])
def test_a_narrow_doorway_between_the_directions_is_found_by_rays_over_their_sectors(rays, found):
    """A doorway 0.45 m wide 2 m ahead, centred 7.5 degrees left: the straight-ahead ray and
    the one 15 degrees left both pass within the clearance of its frame; of the rays 3
    degrees apart over each direction's sector the 3-degree one (straight ahead's) and the
    9-degree one (15 degrees left's) pass through, and each direction's node goes along its
    free ray nearest it."""
    depth = wall_with_a_door(2.0, (0.04, 0.49))
    config = ExplorableAreaConfig(fallback_distance=None, sector_rays=rays)
    free = degrees(free_directions(depth, HFOV, SENSOR, config))
    assert [b for b in free if -10 < b < 25] == found


@pytest.mark.parametrize("rays, found", [(1, []), (5, [6])])
def test_the_oracle_finds_a_corridor_between_its_directions(rays, found):
    """The world's floor is a strip 0.08 m wide (for the agent's centre) along 6 degrees
    left: no direction's spot a metre out is on it; of the rays 3 degrees apart over the
    sectors only the 6-degree one's is."""
    from nrns.agent.modules import GroundTruth, ModuleContext, OracleExplorableArea
    from nrns.geometry import Pose2
    from nrns.sim.config import CameraConfig
    from nrns.sim.protocol import Observation

    along = np.array([math.cos(math.radians(6)), math.sin(math.radians(6))])

    class Strip:
        true_pose = Pose2(0.0, 0.0, 0.0)

        def is_navigable(self, xy):
            return abs(float(np.cross(along, np.asarray(xy)))) <= 0.04

        def geodesic_distance(self, a, b):
            return float(np.linalg.norm(np.asarray(a) - np.asarray(b)))

    origin = Pose2(0.0, 0.0, 0.0)
    oracle = OracleExplorableArea(sector_rays=rays).build(
        ModuleContext(CameraConfig(), GroundTruth(Strip(), origin, origin))
    )
    seen = Observation(np.zeros((H, W, 3), np.uint8), np.full((H, W), 5.0, np.float32), origin, False)
    assert degrees(oracle(seen)) == found


def test_sector_rays_must_be_odd():
    from nrns.errors import ConfigError

    with pytest.raises(ConfigError, match="explorable_area.sector_rays is 4, expected an odd number"):
        ExplorableAreaConfig(sector_rays=4)
