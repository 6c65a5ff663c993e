"""The episode layouts of other code: the NRNS authors' six test files, and Habitat's
PointNav/ImageNav datasets.

- **NRNS** (``data/topo_nav/{gibson,mp3d}/image_nav_episodes/``, read by the authors'
  ``src/image_nav/run.py``): one gzipped JSON file per setting, named
  ``{straight,curved}_{easy,medium,hard}.json.gz``, whose ``episodes`` hold ``scene_id``
  (``gibson/<scan>.glb``), ``episode_id``, ``start_position``, ``start_rotation``,
  ``goals[0].position``/``rotation`` and ``length_shortest`` (the geodesic distance). The
  setting is known only from the file's name.
- **PointNav/ImageNav** (habitat-lab's ``PointNavDatasetV1``; ImageNav reads the same files):
  ``episodes`` with ``goals[0].position``/``radius`` and ``info.geodesic_distance``; a split
  file with no episodes keeps them per scene in ``content/<scene>.json.gz`` beside it.
  habitat-lab builds ``NavigationEpisode(**record)`` and ``NavigationGoal(**goal)``, so what
  nrns adds (the setting, the goal's rotation) goes under ``info``. A file without a goal
  rotation gets the heading of the straight line from start to goal, and its setting from
  the paper's rule (`classify`); episodes outside the paper's 1.5-10 m are left out, and
  their number printed.

Positions are in Habitat's frame (y up); a scene id is the scan's name (``Allensville``), its
path in the file comes from a template (``gibson/{scene}.glb``). Episodes are planar here:
heights read are dropped, and written as ``height`` (the floor the scene is used on).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Callable

import numpy as np

from nrns.errors import EpisodeError
from nrns.eval.episodes import (
    DIFFICULTIES,
    PATH_TYPES,
    SETTINGS,
    Episode,
    classify,
    read_episode_records,
    save_json_gz,
)
from nrns.geometry import (
    Pose2,
    from_habitat_position,
    habitat_rotation_to_heading,
    heading_to_habitat_rotation,
    to_habitat_position,
)

NRNS_FILE = "{path_type}_{difficulty}.json.gz"


def scene_name(scene_id: str) -> str:
    """The scan's name of a scene path: ``mp3d/17DRP5sb8fy/17DRP5sb8fy.glb`` -> ``17DRP5sb8fy``
    (as the NRNS code names scenes)."""
    return Path(str(scene_id)).name.split(".")[0]


def _checked(where: str, build: Callable[[], Episode | None]) -> Episode | None:
    try:
        return build()
    except (KeyError, IndexError, TypeError, ValueError, OverflowError) as error:
        raise EpisodeError(f"{where}: field {error} is missing or malformed") from error


def _planar(position) -> np.ndarray:
    if len(position) != 3:
        raise ValueError(f"position {position!r} is not [x, y, z]")
    return from_habitat_position(position)


def nrns_episode(record: dict, path_type: str, difficulty: str, where: str) -> Episode:
    """An episode of an NRNS test file of that setting."""

    def build() -> Episode:
        start, goal = _planar(record["start_position"]), _planar(record["goals"][0]["position"])
        return Episode(
            episode_id=str(record["episode_id"]),
            scene_id=scene_name(record["scene_id"]),
            start=Pose2(start[0], start[1], habitat_rotation_to_heading(record["start_rotation"])),
            goal=Pose2(goal[0], goal[1], habitat_rotation_to_heading(record["goals"][0]["rotation"])),
            geodesic_distance=float(record["length_shortest"]),
            euclidean_distance=float(np.linalg.norm(goal - start)),
            path_type=path_type,
            difficulty=difficulty,
        )

    return _checked(where, build)


def pointnav_episode(record: dict, where: str) -> Episode | None:
    """An episode of a Habitat PointNav/ImageNav dataset; None outside the paper's settings."""

    def build() -> Episode | None:
        start, goal = _planar(record["start_position"]), _planar(record["goals"][0]["position"])
        info = record["info"]
        start_heading = habitat_rotation_to_heading(record["start_rotation"])
        rotation = record["goals"][0].get("rotation", info.get("goal_rotation"))
        goal_heading = math.atan2(*(goal - start)[::-1]) if rotation is None else habitat_rotation_to_heading(rotation)
        geodesic = float(info["geodesic_distance"])
        euclidean = float(np.linalg.norm(goal - start))
        path_type, difficulty = classify(geodesic, euclidean, goal_heading - start_heading)
        if info.get("difficulty", difficulty) is None:
            return None
        return Episode(
            episode_id=str(record["episode_id"]),
            scene_id=scene_name(record["scene_id"]),
            start=Pose2(start[0], start[1], start_heading),
            goal=Pose2(goal[0], goal[1], goal_heading),
            geodesic_distance=geodesic,
            euclidean_distance=euclidean,
            path_type=str(info.get("path_type", path_type)),
            difficulty=str(info.get("difficulty", difficulty)),
        )

    return _checked(where, build)


def nrns_file_setting(path: Path) -> tuple[str, str]:
    """The setting an NRNS test file's name gives; `EpisodeError` for any other name."""
    stem = Path(path).name.removesuffix(".json.gz")
    path_type, _, difficulty = stem.partition("_")
    if path_type not in PATH_TYPES or difficulty not in DIFFICULTIES:
        names = ", ".join(NRNS_FILE.format(path_type=p, difficulty=d) for p, d in SETTINGS)
        raise EpisodeError(f"{path}: an NRNS episode file is named by its setting: one of {names}")
    return path_type, difficulty


def _goal(episode: Episode, height: float) -> dict:
    return {"position": to_habitat_position(episode.goal.x, episode.goal.y, height)}


def _start(episode: Episode, scene_path: str, height: float) -> dict:
    return {
        "episode_id": episode.episode_id,
        "scene_id": scene_path.format(scene=episode.scene_id),
        "start_position": to_habitat_position(episode.start.x, episode.start.y, height),
        "start_rotation": heading_to_habitat_rotation(episode.start.heading),
    }


def save_nrns_episodes(folder: Path, episodes: list[Episode], scene_path: str, height: float = 0.0) -> list[Path]:
    """The six NRNS test files (every setting, empty ones included) in ``folder``."""
    written = []
    for path_type, difficulty in SETTINGS:
        records = [
            {
                **_start(e, scene_path, height),
                "goals": [{**_goal(e, height), "rotation": heading_to_habitat_rotation(e.goal.heading)}],
                "length_shortest": e.geodesic_distance,
            }
            for e in episodes
            if e.setting == (path_type, difficulty)
        ]
        path = Path(folder) / NRNS_FILE.format(path_type=path_type, difficulty=difficulty)
        save_json_gz(path, {"episodes": records})
        written.append(path)
    return written


def save_pointnav_episodes(
    path: Path, episodes: list[Episode], scene_path: str, height: float = 0.0, success_distance: float = 1.0
) -> None:
    """One Habitat PointNav/ImageNav dataset file (goal radius: ``success_distance``)."""
    records = [
        {
            **_start(e, scene_path, height),
            "goals": [{**_goal(e, height), "radius": success_distance}],
            "info": {
                "geodesic_distance": e.geodesic_distance,
                "euclidean_distance": e.euclidean_distance,
                "path_type": e.path_type,
                "difficulty": e.difficulty,
                "goal_rotation": heading_to_habitat_rotation(e.goal.heading),
            },
            "shortest_paths": None,
        }
        for e in episodes
    ]
    save_json_gz(Path(path), {"episodes": records})


def episode_files(path: Path) -> list[Path]:
    """The files the episodes of ``path`` are read from: a folder's NRNS test files (those of
    its six that exist, in the settings' order), or the file, with the ``content/`` files of a
    PointNav split file that has no episodes of its own."""
    path = Path(path)
    if path.is_dir():
        files = [path / NRNS_FILE.format(path_type=p, difficulty=d) for p, d in SETTINGS]
        if not any(f.is_file() for f in files):
            names = ", ".join(f.name for f in files)
            raise EpisodeError(f"{path}: folder holds none of the NRNS episode files ({names})")
        return [f for f in files if f.is_file()]
    content = path.parent / "content"
    if content.is_dir() and path.is_file() and not read_episode_records(path):
        return sorted(content.glob("*.json.gz"))
    return [path]


def _episodes_of_file(path: Path) -> tuple[list[Episode], int]:
    """The file's episodes, and how many PointNav ones lie outside the paper's settings."""
    episodes, outside = [], 0
    for i, record in enumerate(read_episode_records(path)):
        where = f"{path}: episode {i}"
        if not isinstance(record, dict):
            raise EpisodeError(f"{where}: not an episode record (a JSON object)")
        if "length_shortest" in record:
            episodes.append(nrns_episode(record, *nrns_file_setting(path), where).checked(where))
        elif "path_type" in record:
            episodes.append(Episode.from_habitat(record, where))
        elif (episode := pointnav_episode(record, where)) is None:
            outside += 1
        else:
            episodes.append(episode.checked(where))
    return episodes, outside


def read_any_layout(path: Path) -> list[Episode]:
    """The episodes of an episode file in any layout above, or of a folder of NRNS test files."""
    episodes, outside = [], 0
    for file in episode_files(path):
        read, left_out = _episodes_of_file(file)
        episodes += read
        outside += left_out
    if outside:
        print(f"{path}: {outside} episodes outside the paper's 1.5-10 m geodesic distances left out", file=sys.stderr)
    return episodes
