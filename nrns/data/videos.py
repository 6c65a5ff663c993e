"""Passive video generation through the `Simulator` protocol, as in the paper: per video,
2-4 navigable points sampled uniformly, the shortest path between consecutive points
followed with the standard actions from a random start heading. The concatenated path is
not optimal overall.

Each video is a pure function of (config, scene, index), so datasets are byte-identical
across runs and worker counts; `nrns.data.builder` makes the folder resumable.
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Literal, Optional, Tuple

import numpy as np
from jsonargparse.typing import NonNegativeInt, PositiveInt

from nrns.data.builder import build_dataset
from nrns.data.shards import Video, write_shard
from nrns.geometry import Pose2
from nrns.journal import Shard
from nrns.sim.config import WorldConfig, world_settings
from nrns.sim.protocol import Action, Simulator

MIN_SEGMENT = 1.0  # metres of geodesic between consecutive points


@dataclass
class VideoGenerationConfig:
    """What videos to record.

    Args:
        split: scenes of this split of the world.
        scenes: use the first this many scenes of the split; None uses all.
        videos_per_scene: videos recorded in each scene.
        points: range of navigable points per video (the path visits them in order).
        max_segment_actions: cap on the actions between two points.
        look_around_turns: left turns at each of the video's points before walking on (24
            at 15 degrees a turn is a full circle; 0: none). The agent looks around where
            it stands; videos that do the same give G_D sub-graphs of several views of one
            place, as the agent's map has them.
        seed: dataset seed; each video's randomness derives from it, the scene and the index.
    """

    split: Literal["train", "val", "test"] = "train"
    scenes: Optional[PositiveInt] = None
    videos_per_scene: PositiveInt = 10
    points: Tuple[PositiveInt, PositiveInt] = (2, 4)
    max_segment_actions: PositiveInt = 500
    look_around_turns: NonNegativeInt = 0
    seed: NonNegativeInt = 0

    def __post_init__(self) -> None:
        if not 2 <= self.points[0] <= self.points[1]:
            raise ValueError(f"videos.points must be (min, max) with 2 <= min <= max, got {self.points}")


def video_seed(dataset_seed: int, scene: str, index: int) -> int:
    return zlib.crc32(f"{dataset_seed}:{scene}:{index}".encode())


def video_id(scene: str, index: int) -> str:
    return f"{scene}_v{index:04d}"


def shard_file(scene: str, index: int) -> str:
    return f"videos/{scene}/{video_id(scene, index)}.npz"


def _sample_points(sim: Simulator, rng: np.random.Generator, count: int) -> list[np.ndarray]:
    points = [sim.sample_navigable_point(rng)]
    while len(points) < count:
        candidate = sim.sample_navigable_point(rng)
        if math.isfinite(d := sim.geodesic_distance(points[-1], candidate)) and d >= MIN_SEGMENT:
            points.append(candidate)
    return points


def record_video(sim: Simulator, scene: str, index: int, config: VideoGenerationConfig) -> Video:
    """Walk one passive video in ``scene`` and return its frames."""
    rng = np.random.default_rng(video_seed(config.seed, scene, index))
    sim.load(scene)
    count = int(rng.integers(config.points[0], config.points[1] + 1))
    points = _sample_points(sim, rng, count)
    start = Pose2(*points[0], rng.uniform(-math.pi, math.pi))
    obs = sim.reset(scene, pose=start, seed=int(rng.integers(2**31)))
    rgb, depth, poses, odometry, actions = (
        [obs.rgb],
        [obs.depth],
        [sim.true_pose.as_array()],
        [obs.odometry.as_array()],
        [],
    )

    def take(action: Action) -> None:
        actions.append(int(action))
        obs = sim.step(action)
        rgb.append(obs.rgb)
        depth.append(obs.depth)
        poses.append(sim.true_pose.as_array())
        odometry.append(obs.odometry.as_array())

    def look_around() -> None:
        for _ in range(config.look_around_turns):
            take(Action.TURN_LEFT)

    for goal in points[1:]:
        look_around()
        for _ in range(config.max_segment_actions):
            action = sim.shortest_path_next_action(goal)
            if action == Action.STOP:
                break
            take(action)
    look_around()
    actions.append(int(Action.STOP))
    return Video(
        video_id=video_id(scene, index),
        scene=scene,
        rgb=np.stack(rgb),
        depth=np.stack(depth),
        true_pose=np.stack(poses),
        odometry=np.stack(odometry),
        action=np.array(actions, dtype=np.int8),
        frame_index=np.arange(len(rgb), dtype=np.int32),
    )


# ------------------------------------------------------------------ worker processes

_worker: dict = {}


def _init_worker(
    make_simulator: Callable[[WorldConfig], Simulator], world: WorldConfig, config: VideoGenerationConfig, root: str
) -> None:
    if "sim" in _worker:
        _worker["sim"].close()
    _worker.update(sim=make_simulator(world), config=config, root=Path(root))


def _make_video(vid: str) -> dict:
    scene, _, number = vid.rpartition("_v")
    index = int(number)
    video = record_video(_worker["sim"], scene, index, _worker["config"])
    path = _worker["root"] / shard_file(scene, index)
    path.parent.mkdir(parents=True, exist_ok=True)
    return {"file": shard_file(scene, index), **write_shard(path, video)}


def generation_settings(world: WorldConfig, config: VideoGenerationConfig) -> dict:
    """What a generated dataset's ``dataset.json`` remembers."""
    return {"world": world_settings(world), "videos": dataclasses.asdict(config)}


def generate_videos(
    world: WorldConfig,
    config: VideoGenerationConfig,
    out: Path,
    workers: int | None = None,
    make_simulator: Callable[[WorldConfig], Simulator] | None = None,
    progress: bool = True,
    shard: Shard | None = None,
) -> list[dict]:
    """Generate (or finish) the dataset in ``out`` (only ``shard``'s videos, where given:
    `build_dataset`); returns the manifest entries."""
    from nrns.sim import make_simulator as default_factory

    make_simulator = make_simulator or default_factory
    probe = make_simulator(world)
    scenes = list(probe.scene_ids(config.split))[: config.scenes]
    probe.close()
    planned = {video_id(s, i): shard_file(s, i) for s in scenes for i in range(config.videos_per_scene)}
    return build_dataset(
        Path(out),
        generation_settings(world, config),
        planned,
        _make_video,
        workers,
        initializer=_init_worker,
        initargs=(make_simulator, world, config, str(out)),
        progress=progress,
        shard=shard,
    )
