"""Episode classification, generation and files; metrics on hand-made trajectories."""

import gzip
import json
import math

import numpy as np
import pytest

from nrns.errors import EpisodeError
from nrns.eval.episodes import (
    SETTINGS,
    Episode,
    EpisodeGenerationConfig,
    classify,
    generate_episodes,
    has_clearance,
    load_episodes,
    save_episodes,
)
from nrns.eval.metrics import EpisodeTrace, evaluate
from nrns.geometry import Pose2
from nrns.sim.config import WorldConfig


@pytest.mark.parametrize(
    "geodesic, euclidean, turn_deg, expected",
    [
        (2.0, 2.0, 10, ("straight", "easy")),
        (2.0, 2.0, 50, ("curved", "easy")),  # goal view turned by 45 degrees or more
        (4.0, 3.0, 0, ("curved", "medium")),  # 4 / 3 = 1.33 >= 1.2: around something
        (3.5, 3.0, -30, ("straight", "medium")),  # 1.17 < 1.2
        (7.0, 6.5, 0, ("straight", "hard")),
        (1.0, 1.0, 0, ("straight", None)),  # too short for any difficulty
        (12.0, 10.0, 0, ("curved", None)),
        (3.0, 3.0, 0, ("straight", "medium")),  # bounds: [1.5, 3), [3, 5), [5, 10)
    ],
)
def test_classification_of_hand_made_cases(geodesic, euclidean, turn_deg, expected):
    assert classify(geodesic, euclidean, math.radians(turn_deg)) == expected


def test_heading_difference_wraps():
    assert classify(2.0, 2.0, math.radians(350))[0] == "straight"


def test_episode_files_round_trip_in_habitat_layout(tmp_path):
    episode = Episode(
        "s_ep0000", "apartment_00900", Pose2(1.0, 2.0, 0.3), Pose2(3.0, -1.0, -2.0), 3.7, 3.6, "curved", "medium"
    )
    save_episodes(tmp_path / "e.json.gz", [episode])
    raw = json.loads(gzip.decompress((tmp_path / "e.json.gz").read_bytes()))["episodes"][0]
    assert set(raw) >= {
        "episode_id",
        "scene_id",
        "start_position",
        "start_rotation",
        "goals",
        "info",
        "path_type",
        "difficulty",
    }
    assert raw["start_position"] == [1.0, 0.0, -2.0] and raw["info"]["geodesic_distance"] == 3.7
    back = load_episodes(tmp_path / "e.json.gz")[0]
    assert back.start.as_array() == pytest.approx(episode.start.as_array())
    assert back.goal.as_array() == pytest.approx(episode.goal.as_array())
    save_episodes(tmp_path / "f.json.gz", [episode])
    assert (tmp_path / "e.json.gz").read_bytes() == (tmp_path / "f.json.gz").read_bytes()


def test_bad_episode_files_are_named(tmp_path):
    with pytest.raises(EpisodeError, match="nope.json.gz: episode file does not exist"):
        load_episodes(tmp_path / "nope.json.gz")
    (tmp_path / "bad.json.gz").write_bytes(gzip.compress(b'{"episodes": [{"episode_id": "x"}]}'))
    with pytest.raises(EpisodeError, match=r"bad.json.gz: episode 0: field .start_position. is missing"):
        load_episodes(tmp_path / "bad.json.gz")


def test_generation_fills_every_setting_with_true_labels(apartment_sim):
    config = EpisodeGenerationConfig(scenes=3, per_setting=3, seed=1)
    episodes = generate_episodes(apartment_sim, config)
    assert sorted({e.setting for e in episodes}) == sorted(SETTINGS)
    assert all(sum(e.setting == s for e in episodes) == 3 for s in SETTINGS)
    assert len({e.episode_id for e in episodes}) == len(episodes)
    for e in episodes[:6]:
        apartment_sim.load(e.scene_id)
        geodesic = apartment_sim.geodesic_distance(e.start.xy, e.goal.xy)
        assert geodesic == pytest.approx(e.geodesic_distance, abs=1e-5)
        assert classify(geodesic, np.linalg.norm(e.goal.xy - e.start.xy), e.goal.heading - e.start.heading) == e.setting
    assert generate_episodes(apartment_sim, config) == episodes
    for e in episodes:
        apartment_sim.load(e.scene_id)
        clearance = apartment_sim.navmap.field_value(apartment_sim.navmap.clearance, e.start.xy)
        assert clearance >= WorldConfig().agent.radius + config.min_clearance - 0.05


def test_clearance_check_rejects_spots_wedged_against_a_wall(apartment_sim):
    from tests.helpers import room_with_a_block

    apartment_sim.load(room_with_a_block())
    radius = WorldConfig().agent.radius
    assert has_clearance(apartment_sim, np.array([1.5, 3.0]), 0.1)
    assert apartment_sim.is_navigable(np.array([radius + 0.03, 3.0]))
    assert not has_clearance(apartment_sim, np.array([radius + 0.03, 3.0]), 0.1)  # 3 cm from touching the wall
    assert has_clearance(apartment_sim, np.array([radius + 0.03, 3.0]), 0.0)


def trace(path, goal, stop=True, collisions=0, shortest=None, max_steps=500):
    path, goal = np.array(path, float), np.array(goal, float)
    return EpisodeTrace(
        positions=path,
        goal=goal,
        shortest_path=shortest if shortest is not None else float(np.linalg.norm(goal - path[0])),
        called_stop=stop,
        collisions=collisions,
        geodesic_to_goal=lambda p: float(np.linalg.norm(goal - p)),
        max_steps=max_steps,
    )


def test_success_counts_within_the_episode_step_limit():
    path = [[0, 0], [0.5, 0], [1.0, 0], [1.5, 0]]
    assert evaluate(trace(path, [2, 0], max_steps=3))["success"] == 1.0
    assert evaluate(trace(path, [2, 0], max_steps=2))["success"] == 0.0
    assert evaluate(trace(path, [2, 0], max_steps=2))["habitat_success"] == 0.0


def test_spl_with_a_known_path():
    # Shortest 4 m straight; the agent walks 3 m right, 3 m up... a 6 m detour ending 1 m... no:
    # it walks (0,0) -> (0,3) -> (4,3) -> (4,0.5): 3 + 4 + 2.5 = 9.5 m, ending 0.5 m from (4, 0).
    metrics = evaluate(trace([[0, 0], [0, 3], [4, 3], [4, 0.5]], [4, 0], stop=True, collisions=2))
    assert metrics["path_length"] == pytest.approx(9.5)
    assert metrics["success"] == 1.0 and metrics["habitat_success"] == 1.0
    assert metrics["spl"] == pytest.approx(4.0 / 9.5)
    assert metrics["habitat_spl"] == pytest.approx(4.0 / 9.5)
    assert metrics["distance_to_goal"] == pytest.approx(0.5) and metrics["collisions"] == 2 and metrics["steps"] == 3


def test_success_rules_differ_on_stop_and_on_distance():
    no_stop = evaluate(trace([[0, 0], [2, 0], [3.2, 0]], [4, 0], stop=False))
    assert no_stop["success"] == 1.0 and no_stop["habitat_success"] == 0.0
    assert no_stop["spl"] == pytest.approx(1.0) and no_stop["habitat_spl"] == 0.0
    far = evaluate(trace([[0, 0], [2.5, 0]], [4, 0], stop=True))
    assert far["success"] == 0.0 and far["habitat_success"] == 0.0 and far["spl"] == 0.0
    too_long = evaluate(trace([[0, 0]] * 501 + [[4, 0]], [4, 0]))
    assert too_long["steps"] == 501 and too_long["success"] == 0.0


def test_eval_episodes_command(tmp_path, capsys):
    from nrns.cli import main

    assert main(["eval", "episodes", "--episodes.scenes=2", "--episodes.per_setting=1", f"--out={tmp_path}"]) == 0
    assert len(load_episodes(tmp_path / "episodes.json.gz")) == 6
    assert "straight easy" in " ".join(capsys.readouterr().out.split())
