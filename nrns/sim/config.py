"""Configuration of a world: building family, camera, agent body, noise and scene splits.

These dataclasses are what `conf/sim/*.yaml` fill in; jsonargparse checks types and ranges and
names the offending key, and the ``__post_init__`` checks below cover what types cannot say.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Optional, Tuple

from jsonargparse.typing import (
    ClosedUnitInterval,
    NonNegativeFloat,
    NonNegativeInt,
    PositiveFloat,
    PositiveInt,
    restricted_number_type,
)

FieldOfView = restricted_number_type("FieldOfView", float, [(">", 0), ("<", 180)], join="and")

FAMILY_ROOM_COUNTS = {"apartment": (3, 8), "home": (8, 20)}


@dataclass
class BuildingConfig:
    """How procedural buildings are generated.

    Args:
        family: ``apartment`` (3-8 rooms, like Gibson) or ``home`` (8-20 rooms with
            corridors, like Matterport3D).
        min_rooms: fewest rooms, corridor segments included; None takes the family's.
        max_rooms: most rooms; None takes the family's.
        room_area: range of floor area per room in square metres.
        loop_probability: chance that a door is added between adjacent rooms beyond the
            spanning tree, which creates loops.
        wall_height: metres.
        max_pictures_per_room: pictures on the walls of each room, drawn from 0 to this.
    """

    family: Literal["apartment", "home"] = "apartment"
    min_rooms: Optional[PositiveInt] = None
    max_rooms: Optional[PositiveInt] = None
    room_area: Tuple[PositiveFloat, PositiveFloat] = (10.0, 18.0)
    loop_probability: ClosedUnitInterval = 0.25
    wall_height: PositiveFloat = 2.6
    max_pictures_per_room: NonNegativeInt = 2

    def __post_init__(self) -> None:
        lo, hi = self.room_counts
        if lo > hi:
            raise ValueError(f"building.min_rooms ({lo}) is larger than building.max_rooms ({hi})")
        if self.room_area[0] > self.room_area[1]:
            raise ValueError(f"building.room_area must be (min, max), got {self.room_area}")
        if self.wall_height < 2.2:
            raise ValueError(f"building.wall_height must be at least 2.2 m, got {self.wall_height}")

    @property
    def room_counts(self) -> Tuple[int, int]:
        default_lo, default_hi = FAMILY_ROOM_COUNTS[self.family]
        lo = self.min_rooms if self.min_rooms is not None else default_lo
        hi = self.max_rooms if self.max_rooms is not None else default_hi
        return lo, hi


@dataclass
class CameraConfig:
    """The agent's RGB-D camera.

    Args:
        height: image rows (paper: 480; fast CPU default: 120).
        width: image columns (paper: 640; fast CPU default: 160).
        hfov_deg: horizontal field of view in degrees.
        sensor_height: height of the camera above the floor in metres.
    """

    height: PositiveInt = 120
    width: PositiveInt = 160
    hfov_deg: FieldOfView = 120.0
    sensor_height: PositiveFloat = 1.25

    def __post_init__(self) -> None:
        if self.sensor_height >= 2.2:
            raise ValueError(f"camera.sensor_height must stay below the ceiling, got {self.sensor_height}")


@dataclass
class AgentConfig:
    """The agent's body and its discrete actions.

    Args:
        radius: metres; obstacles are inflated by it in the navigation map.
        forward_step: metres moved by ``forward``.
        turn_deg: degrees turned by ``turn_left`` and ``turn_right``.
        allow_sliding: on collision, slide along the obstacle instead of staying put.
    """

    radius: PositiveFloat = 0.18
    forward_step: PositiveFloat = 0.25
    turn_deg: PositiveFloat = 15.0
    allow_sliding: bool = True


@dataclass
class NoiseConfig:
    """Seeded actuation and pose-sensor noise, zero-mean Gaussian per step.

    The defaults approximate the magnitudes of the LoCoBot-derived models of Active Neural
    SLAM (a few centimetres and degrees per step); see docs/world.md.

    Args:
        actuation: perturb the executed motion of every action.
        sensor: perturb the odometry's measured motion of every step (drift accumulates).
        multiplier: scales every standard deviation below.
        forward_along_std: metres, along the heading, per ``forward``.
        forward_lateral_std: metres, across the heading, per ``forward``.
        forward_rotation_std_deg: degrees of heading change per ``forward``.
        turn_rotation_std_deg: degrees of extra heading change per turn.
        turn_translation_std: metres, each axis, per turn.
        sensor_translation_std: metres, each axis, per step, in the odometry.
        sensor_rotation_std_deg: degrees per step, in the odometry.
    """

    actuation: bool = False
    sensor: bool = False
    multiplier: NonNegativeFloat = 1.0
    forward_along_std: NonNegativeFloat = 0.025
    forward_lateral_std: NonNegativeFloat = 0.015
    forward_rotation_std_deg: NonNegativeFloat = 1.5
    turn_rotation_std_deg: NonNegativeFloat = 2.0
    turn_translation_std: NonNegativeFloat = 0.01
    sensor_translation_std: NonNegativeFloat = 0.01
    sensor_rotation_std_deg: NonNegativeFloat = 0.5


@dataclass
class SplitConfig:
    """Disjoint half-open ranges of building seeds for each split.

    Args:
        train: seeds ``[start, stop)`` of training scenes.
        val: seeds of validation scenes.
        test: seeds of test scenes.
    """

    train: Tuple[NonNegativeInt, NonNegativeInt] = (0, 800)
    val: Tuple[NonNegativeInt, NonNegativeInt] = (800, 900)
    test: Tuple[NonNegativeInt, NonNegativeInt] = (900, 1000)

    def __post_init__(self) -> None:
        ranges = {"train": self.train, "val": self.val, "test": self.test}
        for name, (start, stop) in ranges.items():
            if start >= stop:
                raise ValueError(f"splits.{name} must be [start, stop) with start < stop, got {(start, stop)}")
        names = list(ranges)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                (a0, a1), (b0, b1) = ranges[a], ranges[b]
                if a0 < b1 and b0 < a1:
                    raise ValueError(f"splits.{a} {ranges[a]} overlaps splits.{b} {ranges[b]}")

    def seeds(self, split: str) -> range:
        if split not in ("train", "val", "test"):
            raise ValueError(f"unknown split {split!r}; expected train, val or test")
        start, stop = getattr(self, split)
        return range(start, stop)


@dataclass
class HabitatConfig:
    """habitat-sim's scenes (Gibson, Matterport3D) in place of the embedded world; needs
    habitat-sim 0.3.x (README, "Habitat"). The world's camera, agent, noise and cell size
    apply as to the embedded world; its building and splits do not.

    Args:
        scene_root: the scene datasets' folder (habitat-lab's ``data/scene_datasets``).
        scene_path: a scene's file under ``scene_root``, ``{scene}`` standing for its id
            (Gibson ``gibson/{scene}.glb``, Matterport3D ``mp3d/{scene}/{scene}.glb``).
        scene_dataset_config: the dataset's ``*.scene_dataset_config.json`` under
            ``scene_root``; None uses habitat-sim's ``default``.
        scenes: the scene ids of each split: ``nrns:gibson`` or ``nrns:mp3d`` (the NRNS
            authors' lists, shipped with nrns), or a JSON or YAML file
            ``{train: [...], val: [...], test: [...]}``.
        floor_height: Habitat's y of the floor the agent moves on (poses here are planar);
            None takes the floor of the scene's largest navigable island.
        gpu_device_id: the CUDA device habitat-sim renders on.
    """

    scene_root: Path = Path("data/scene_datasets")
    scene_path: str = "gibson/{scene}.glb"
    scene_dataset_config: Optional[str] = None
    scenes: str = "nrns:gibson"
    floor_height: Optional[float] = None
    gpu_device_id: NonNegativeInt = 0

    def __post_init__(self) -> None:
        if "{scene}" not in self.scene_path:
            raise ValueError(f"habitat.scene_path must contain {{scene}}, got {self.scene_path!r}")


@dataclass
class WorldConfig:
    """Everything that defines the world: the embedded one, or Habitat's scenes.

    Args:
        building: procedural building generation.
        camera: the RGB-D camera.
        agent: body and actions.
        noise: actuation and pose-sensor noise.
        splits: train/val/test seed ranges.
        cell_size: metres per cell of the navigation map.
        habitat: habitat-sim scenes instead of procedural buildings (conf/sim/habitat_*.yaml).
    """

    building: BuildingConfig = field(default_factory=BuildingConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    splits: SplitConfig = field(default_factory=SplitConfig)
    cell_size: PositiveFloat = 0.05
    habitat: Optional[HabitatConfig] = None

    def __post_init__(self) -> None:
        if self.cell_size > self.agent.radius:
            raise ValueError(f"cell_size ({self.cell_size}) must not exceed agent.radius ({self.agent.radius})")


def world_settings(world: WorldConfig) -> dict:
    """The world as run folders remember it; without a ``habitat`` key for the embedded
    world, as before the Habitat backend, so that folders made then still resume."""
    from nrns.config import plain

    settings = plain(world)
    if world.habitat is None:
        del settings["habitat"]
    return settings
