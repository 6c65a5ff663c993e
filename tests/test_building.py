from collections import Counter

import pytest

from nrns.sim.config import BuildingConfig
from nrns.sim.embedded.building import _shared_edge, generate_building, parse_scene_id, scene_id
from nrns.sim.embedded.catalog import ROOM_TYPES

RADIUS = 0.18


def connected(building) -> bool:
    reached, frontier = {0}, [0]
    while frontier:
        room = frontier.pop()
        for door in building.doors:
            for a, b in ((door.a, door.b), (door.b, door.a)):
                if a == room and b not in reached:
                    reached.add(b)
                    frontier.append(b)
    return len(reached) == len(building.rooms)


def test_same_seed_same_building_and_different_seeds_differ():
    config = BuildingConfig()
    assert generate_building(config, 11, RADIUS) == generate_building(config, 11, RADIUS)
    layouts = {tuple((r.x0, r.y0, r.x1, r.y1) for r in generate_building(config, s, RADIUS).rooms) for s in range(8)}
    assert len(layouts) == 8


@pytest.mark.parametrize("family, low, high", [("apartment", 3, 8), ("home", 8, 20)])
def test_families_room_counts_types_and_doors(family, low, high):
    config = BuildingConfig(family=family)
    counts, kinds = [], Counter()
    for seed in range(12):
        building = generate_building(config, seed, RADIUS)
        counts.append(len(building.rooms))
        kinds.update(r.kind for r in building.rooms)
        assert connected(building), f"{family} {seed}: rooms not all connected by doors"
        for door in building.doors:
            edge = _shared_edge(
                *[
                    tuple(round(v / 0.1) for v in (r.x0, r.y0, r.x1, r.y1))
                    for r in (building.rooms[door.a], building.rooms[door.b])
                ]
            )
            assert edge is not None and edge[0] == door.axis
            assert edge[2] * 0.1 - 1e-9 <= door.lo < door.hi <= edge[3] * 0.1 + 1e-9
        assert all(r.kind in ROOM_TYPES for r in building.rooms)
        for i, a in enumerate(building.rooms):
            for b in building.rooms[i + 1 :]:
                overlap_x = min(a.x1, b.x1) - max(a.x0, b.x0)
                overlap_y = min(a.y1, b.y1) - max(a.y0, b.y0)
                assert overlap_x <= 1e-9 or overlap_y <= 1e-9, "rooms overlap"
        living = [r for r in building.rooms if r.kind == "living_room"]
        assert len(living) == 1
    assert min(counts) >= low and max(counts) <= high
    assert len(set(counts)) > 2
    assert kinds["bathroom"] and kinds["kitchen"] and kinds["bedroom"]
    if family == "home":
        assert kinds["corridor"] >= 12
    else:
        assert kinds["corridor"] == 0


def test_loops_appear_beyond_the_spanning_tree():
    buildings = [generate_building(BuildingConfig(family="home"), s, RADIUS) for s in range(6)]
    assert any(len(b.doors) > len(b.rooms) - 1 for b in buildings)
    none = [generate_building(BuildingConfig(loop_probability=0.0), s, RADIUS) for s in range(6)]
    assert all(len(b.doors) == len(b.rooms) - 1 for b in none)


def test_furniture_pictures_and_room_cues():
    building = generate_building(BuildingConfig(family="home"), 2, RADIUS)
    heights = [f.height for f in building.furniture]
    assert min(heights) < 0.7 and max(heights) > 1.7, "furniture should span below and above eye level"
    assert any(h < 1.25 for h in heights)
    assert len(building.pictures) > 3
    for piece in building.furniture:
        room = building.rooms[piece.room]
        x0, y0, x1, y1 = piece.footprint
        assert room.x0 <= x0 < x1 <= room.x1 and room.y0 <= y0 < y1 <= room.y1
        assert piece.name in {t.name for t in ROOM_TYPES[room.kind].furniture}
    surfaces = {ROOM_TYPES[k].surfaces for k in ROOM_TYPES}
    assert len(surfaces) == len(ROOM_TYPES), "each room type has its own surfaces"


def test_scene_ids_round_trip():
    assert parse_scene_id(scene_id("home", 42)) == ("home", 42)
    with pytest.raises(ValueError, match="scene id"):
        parse_scene_id("castle_00001")
