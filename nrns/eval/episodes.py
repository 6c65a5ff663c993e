"""Image-goal episodes: a start pose and a goal pose (whose view is the goal image) in a test
scene, labelled as in the paper.

- ``straight`` when geodesic / Euclidean distance < 1.2 and the start and goal headings
  differ by less than 45 degrees; ``curved`` otherwise.
- ``easy`` (1.5-3 m), ``medium`` (3-5 m), ``hard`` (5-10 m) by geodesic distance.

Files are gzipped JSON in the layout of Habitat episode datasets (an ``episodes`` list with
``episode_id``, ``scene_id``, ``start_position``, ``start_rotation``, ``goals``, ``info`` with
``geodesic_distance``), in Habitat's frame (y up, quaternions x, y, z, w), plus our
``path_type`` and ``difficulty``.
"""

from __future__ import annotations

import gzip
import io
import json
import math
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Optional

import numpy as np
from jsonargparse.typing import NonNegativeFloat, NonNegativeInt, PositiveInt

from nrns.errors import ConfigError, EpisodeError
from nrns.geometry import (
    Pose2,
    from_habitat_position,
    habitat_rotation_to_heading,
    heading_to_habitat_rotation,
    to_habitat_position,
    wrap_angle,
)
from nrns.runinfo import atomic_write_bytes
from nrns.sim.protocol import Simulator

PATH_TYPES = ("straight", "curved")
DIFFICULTIES = {"easy": (1.5, 3.0), "medium": (3.0, 5.0), "hard": (5.0, 10.0)}
SETTINGS = tuple((p, d) for p in PATH_TYPES for d in DIFFICULTIES)
STRAIGHT_RATIO = 1.2
STRAIGHT_HEADING_DEG = 45.0


def classify(geodesic: float, euclidean: float, heading_difference: float) -> tuple[str, Optional[str]]:
    """(path type, difficulty); difficulty is None outside 1.5-10 m."""
    straight = (
        euclidean > 0
        and geodesic / euclidean < STRAIGHT_RATIO
        and abs(wrap_angle(heading_difference)) < math.radians(STRAIGHT_HEADING_DEG)
    )
    difficulty = next((name for name, (lo, hi) in DIFFICULTIES.items() if lo <= geodesic < hi), None)
    return ("straight" if straight else "curved"), difficulty


@dataclass(frozen=True)
class Episode:
    episode_id: str
    scene_id: str
    start: Pose2
    goal: Pose2
    geodesic_distance: float
    euclidean_distance: float
    path_type: str
    difficulty: str

    @property
    def setting(self) -> tuple[str, str]:
        return self.path_type, self.difficulty

    def to_habitat(self) -> dict:
        return {
            "episode_id": self.episode_id,
            "scene_id": self.scene_id,
            "start_position": to_habitat_position(self.start.x, self.start.y),
            "start_rotation": heading_to_habitat_rotation(self.start.heading),
            "goals": [
                {
                    "position": to_habitat_position(self.goal.x, self.goal.y),
                    "rotation": heading_to_habitat_rotation(self.goal.heading),
                }
            ],
            "info": {"geodesic_distance": self.geodesic_distance, "euclidean_distance": self.euclidean_distance},
            "path_type": self.path_type,
            "difficulty": self.difficulty,
        }

    @classmethod
    def from_habitat(cls, record: dict, where: str) -> "Episode":
        """An episode from its Habitat layout; `EpisodeError` names ``where`` and the field."""
        try:
            start_xy = from_habitat_position(record["start_position"])
            goal = record["goals"][0]
            goal_xy = from_habitat_position(goal["position"])
            episode = cls(
                episode_id=str(record["episode_id"]),
                scene_id=str(record["scene_id"]),
                start=Pose2(start_xy[0], start_xy[1], habitat_rotation_to_heading(record["start_rotation"])),
                goal=Pose2(goal_xy[0], goal_xy[1], habitat_rotation_to_heading(goal["rotation"])),
                geodesic_distance=float(record["info"]["geodesic_distance"]),
                euclidean_distance=float(record["info"].get("euclidean_distance", np.linalg.norm(goal_xy - start_xy))),
                path_type=str(record["path_type"]),
                difficulty=str(record["difficulty"]),
            )
        except (KeyError, IndexError, TypeError, ValueError, OverflowError) as error:
            raise EpisodeError(
                f"{where}: field {error} is missing or malformed (expected the Habitat episode layout)"
            ) from error
        return episode.checked(where)

    def checked(self, where: str) -> "Episode":
        """This episode, or `EpisodeError` naming ``where`` and a field that is not finite or
        a setting that is not the paper's."""
        numbers = {
            "start": self.start.as_array(),
            "goal": self.goal.as_array(),
            "geodesic_distance": self.geodesic_distance,
            "euclidean_distance": self.euclidean_distance,
        }
        for name, value in numbers.items():
            if not np.isfinite(value).all():
                raise EpisodeError(f"{where}: field {name} is not finite")
        if self.path_type not in PATH_TYPES or self.difficulty not in DIFFICULTIES:
            raise EpisodeError(
                f"{where}: path_type {self.path_type!r} / difficulty {self.difficulty!r} not one of "
                f"{PATH_TYPES} / {tuple(DIFFICULTIES)}"
            )
        return self


def save_json_gz(path: Path, data: dict) -> None:
    """Deterministic gzipped JSON (no timestamp in the gzip header), written atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    with gzip.GzipFile(fileobj=buffer, mode="wb", mtime=0) as handle:
        handle.write(json.dumps(data, indent=1, sort_keys=True).encode())
    atomic_write_bytes(path, buffer.getvalue())


def save_episodes(path: Path, episodes: list[Episode]) -> None:
    """nrns's own episode file (the Habitat layout with the setting beside each episode)."""
    save_json_gz(path, {"episodes": [e.to_habitat() for e in episodes]})


def read_episode_records(path: Path) -> list:
    """The ``episodes`` list of a gzipped JSON episode file; `EpisodeError` names the file."""
    path = Path(path)
    if not path.is_file():
        raise EpisodeError(f"{path}: episode file does not exist")
    try:
        data = json.loads(gzip.decompress(path.read_bytes()))
    except (OSError, EOFError, zlib.error, ValueError) as error:  # ValueError: bad JSON, bad UTF-8
        raise EpisodeError(f"{path}: not a gzipped JSON episode file ({error})") from error
    if not isinstance(data, dict) or not isinstance(data.get("episodes"), list):
        raise EpisodeError(f"{path}: field episodes is missing (expected {{'episodes': [...]}})")
    return data["episodes"]


def load_episodes(path: Path) -> list[Episode]:
    """Every episode of a file or folder in a layout nrns reads (its own; the NRNS authors'
    test files, one file or their folder; a Habitat PointNav/ImageNav dataset), checked;
    `EpisodeError` names the file, episode and field."""
    from nrns.eval.episode_formats import read_any_layout

    path = Path(path)
    episodes = read_any_layout(path)
    seen = set()
    for i, episode in enumerate(episodes):
        if episode.episode_id in seen:
            raise EpisodeError(f"{path}: episode {i}: episode_id {episode.episode_id!r} appears twice")
        seen.add(episode.episode_id)
    return episodes


@dataclass
class EpisodeGenerationConfig:
    """Which episodes to make.

    Args:
        split: scenes of this split of the world (test scenes for evaluation).
        scenes: use the first this many scenes of the split; None uses all.
        per_setting: episodes for each of the six path type x difficulty settings
            (paper: about 1000).
        attempts_per_episode: candidate pairs tried per wanted episode before giving up.
        min_clearance: metres of free floor that start and goal keep beyond the agent's
            radius all around, so that no episode starts or ends wedged in a gap the agent
            barely fits (there it cannot turn round, and no view shows the way out).
        seed: seed of the sampling.
    """

    split: Literal["train", "val", "test"] = "test"
    scenes: Optional[PositiveInt] = None
    per_setting: PositiveInt = 100
    attempts_per_episode: PositiveInt = 2000
    min_clearance: NonNegativeFloat = 0.1
    seed: NonNegativeInt = 0


def has_clearance(sim: Simulator, point: np.ndarray, margin: float) -> bool:
    """Whether the agent could stand ``margin`` metres away from ``point`` in each of 8
    directions (so ``point`` is at least about the agent radius plus ``margin`` from every
    obstacle)."""
    angles = np.arange(8) * (math.pi / 4)
    ring = np.asarray(point, dtype=float) + margin * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return all(sim.is_navigable(p) for p in ring)


def generate_episodes(sim: Simulator, config: EpisodeGenerationConfig) -> list[Episode]:
    """``per_setting`` episodes in each setting, spread over the scenes: a first pass takes
    an even share from every scene, a second lets scenes that can make more (large ones, for
    hard episodes) fill what the others could not."""
    scenes = list(sim.scene_ids(config.split))[: config.scenes]
    share = math.ceil(config.per_setting / len(scenes))
    counts = {setting: 0 for setting in SETTINGS}
    episodes: list[Episode] = []
    for round_, cap in enumerate((share, config.per_setting)):
        for scene in scenes:
            if all(counts[s] >= config.per_setting for s in SETTINGS):
                break
            sim.load(scene)
            rng = np.random.default_rng([config.seed, round_, zlib.crc32(scene.encode())])
            taken = {
                setting: sum(e.scene_id == scene and e.setting == setting for e in episodes) for setting in SETTINGS
            }
            wanted = sum(max(0, min(cap - taken[s], config.per_setting - counts[s])) for s in SETTINGS)
            for _ in range(config.attempts_per_episode * wanted):
                if all(taken[s] >= cap or counts[s] >= config.per_setting for s in SETTINGS):
                    break
                start = Pose2(*sim.sample_navigable_point(rng), rng.uniform(-math.pi, math.pi))
                goal = Pose2(*sim.sample_navigable_point(rng), rng.uniform(-math.pi, math.pi))
                if not (
                    has_clearance(sim, start.xy, config.min_clearance)
                    and has_clearance(sim, goal.xy, config.min_clearance)
                ):
                    continue
                geodesic = sim.geodesic_distance(start.xy, goal.xy)
                if not math.isfinite(geodesic):
                    continue
                euclidean = float(np.linalg.norm(goal.xy - start.xy))
                setting = classify(geodesic, euclidean, goal.heading - start.heading)
                if setting[1] is None or taken[setting] >= cap or counts[setting] >= config.per_setting:
                    continue
                taken[setting] += 1
                counts[setting] += 1
                number = sum(e.scene_id == scene for e in episodes)
                episodes.append(
                    Episode(
                        f"{scene}_ep{number:04d}", scene, start, goal, round(geodesic, 6), round(euclidean, 6), *setting
                    )
                )
    missing = {f"{p}/{d}": config.per_setting - n for (p, d), n in counts.items() if n < config.per_setting}
    if missing:
        raise ConfigError(
            f"not enough episodes in {len(scenes)} {config.split} scenes: missing {missing}; use more scenes "
            "(episodes.scenes) or fewer per setting"
        )
    return episodes
