"""The episode layouts of other code, from small hand-written files: the NRNS authors' test
files and Habitat's PointNav/ImageNav datasets (`nrns.eval.episode_formats`)."""

import gzip
import json
import math

import pytest

from nrns.errors import EpisodeError
from nrns.eval.episode_formats import save_nrns_episodes, save_pointnav_episodes
from nrns.eval.episodes import Episode, load_episodes
from nrns.geometry import Pose2


def write(path, data):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(gzip.compress(json.dumps(data).encode()))


# One episode as the NRNS generator writes it (src/data_generation/.../generate_test_instances.py):
# facing -z at the start (our north), the goal 3 m east facing +x (our east), 0.2 m up the floor.
NRNS_RECORD = {
    "scene_id": "gibson/Cantwell.glb",
    "episode_id": "Cantwell_0",
    "start_position": [1.0, 0.2, -2.0],
    "start_rotation": [0.0, 0.0, 0.0, 1.0],
    "goals": [{"position": [4.0, 0.2, -2.0], "rotation": [0.0, -math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)]}],
    "length_shortest": 3.4,
}


def test_nrns_test_files_are_read_by_their_setting(tmp_path):
    write(tmp_path / "curved_medium.json.gz", {"episodes": [NRNS_RECORD]})
    (episode,) = load_episodes(tmp_path / "curved_medium.json.gz")
    assert (episode.scene_id, episode.episode_id, episode.setting) == ("Cantwell", "Cantwell_0", ("curved", "medium"))
    assert episode.start.as_array() == pytest.approx([1.0, 2.0, math.pi / 2])
    assert episode.goal.as_array() == pytest.approx([4.0, 2.0, 0.0], abs=1e-9)
    assert (episode.geodesic_distance, episode.euclidean_distance) == pytest.approx((3.4, 3.0))
    assert load_episodes(tmp_path) == [episode], "a folder of NRNS files reads those of the six it holds"
    write(tmp_path / "other" / "test_medium.json.gz", {"episodes": [NRNS_RECORD]})
    with pytest.raises(EpisodeError, match=r"test_medium.json.gz: an NRNS episode file is named by its setting"):
        load_episodes(tmp_path / "other" / "test_medium.json.gz")
    with pytest.raises(EpisodeError, match=r"holds none of the NRNS episode files"):
        load_episodes(tmp_path / "other")
    write(tmp_path / "bad" / "straight_easy.json.gz", {"episodes": [{**NRNS_RECORD, "start_position": [1.0, 2.0]}]})
    with pytest.raises(EpisodeError, match=r"straight_easy.json.gz: episode 0: field .*is not \[x, y, z\]"):
        load_episodes(tmp_path / "bad")


def test_pointnav_datasets_with_per_scene_content(tmp_path, capsys):
    record = {
        "episode_id": "7",
        "scene_id": "data/scene_datasets/gibson/Cantwell.glb",
        "start_position": [1.0, 0.2, -2.0],
        "start_rotation": [0.0, 0.0, 0.0, 1.0],
        "goals": [{"position": [1.0, 0.2, -4.0], "radius": 0.2}],
        "info": {"geodesic_distance": 2.0},
    }
    far = {**record, "episode_id": "8", "goals": [{"position": [21.0, 0.2, -2.0], "radius": 0.2}]}
    far["info"] = {"geodesic_distance": 20.0}
    write(tmp_path / "val" / "val.json.gz", {"episodes": []})
    write(tmp_path / "val" / "content" / "Cantwell.json.gz", {"episodes": [record, far]})
    (episode,) = load_episodes(tmp_path / "val" / "val.json.gz")
    assert "1 episodes outside the paper's 1.5-10 m" in capsys.readouterr().err
    assert episode.scene_id == "Cantwell"
    assert episode.goal.heading == pytest.approx(math.pi / 2), "no goal rotation: facing along start to goal"
    assert episode.setting == ("straight", "easy"), "the paper's rule labels a file without settings"


def test_written_layouts_read_back(tmp_path):
    episodes = [
        Episode(
            "a_0",
            "Cantwell",
            Pose2(1.0, 2.0, 0.3),
            Pose2(3.0, -1.0, -2.0),
            3.7,
            math.hypot(2.0, 3.0),
            "curved",
            "medium",
        ),
        Episode("a_1", "Cantwell", Pose2(0.0, 0.0, 1.0), Pose2(2.0, 0.0, 1.1), 2.0, 2.0, "straight", "easy"),
    ]
    written = save_nrns_episodes(tmp_path / "nrns", episodes, "gibson/{scene}.glb", height=0.1)
    assert sorted(p.name for p in written)[0] == "curved_easy.json.gz" and len(written) == 6
    raw = json.loads(gzip.decompress((tmp_path / "nrns" / "straight_easy.json.gz").read_bytes()))["episodes"][0]
    assert raw["scene_id"] == "gibson/Cantwell.glb" and raw["start_position"] == [0.0, 0.1, -0.0]
    assert sorted(load_episodes(tmp_path / "nrns"), key=lambda e: e.episode_id) == episodes
    save_pointnav_episodes(tmp_path / "pointnav.json.gz", episodes, "gibson/{scene}.glb")
    raw = json.loads(gzip.decompress((tmp_path / "pointnav.json.gz").read_bytes()))["episodes"][0]
    assert set(raw["goals"][0]) == {"position", "radius"}, "habitat-lab builds NavigationGoal(**goal)"
    assert load_episodes(tmp_path / "pointnav.json.gz") == episodes


def test_export_command_writes_the_other_layouts(tmp_path):
    from nrns.cli import main as cli

    write(tmp_path / "in" / "curved_medium.json.gz", {"episodes": [NRNS_RECORD]})
    out = tmp_path / "pointnav" / "test.json.gz"
    assert cli(["eval", "export", str(tmp_path / "in"), "--layout", "pointnav", "--out", str(out)]) == 0
    assert load_episodes(out) == load_episodes(tmp_path / "in")
    assert cli(["eval", "export", str(out), "--layout", "nrns", "--out", str(tmp_path / "back")]) == 0
    assert load_episodes(tmp_path / "back") == load_episodes(tmp_path / "in")
