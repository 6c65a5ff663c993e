"""Helpers the tests share: tiny hand-made data (videos, datasets, a room, a RealEstate10K
clip), the all-oracle agent, and `rerun rrd verify`."""

import math
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

from nrns.agent.modules import OracleDistance, OracleExplorableArea, OracleTarget
from nrns.agent.nrns_agent import NRNSAgentSpec
from nrns.data.shards import MANIFEST, Video, manifest_text, write_shard
from nrns.eval.episodes import Episode
from nrns.eval.runner import run_episode
from nrns.geometry import Pose2
from nrns.sim.config import WorldConfig
from nrns.sim.embedded.building import Building, Furniture, Part, Room

ROOT = Path(__file__).resolve().parent.parent
RERUN = Path(sys.executable).with_name("rerun")


def fast_fit_args(model: str, data_args: list[str], root: Path) -> list[str]:
    """`nrns train fit` of conf/train/MODEL.yaml for one batch on the CPU, into ``root``."""
    return [
        "train",
        "fit",
        "--config",
        str(ROOT / f"conf/train/{model}.yaml"),
        "--trainer.fast_dev_run=true",
        *data_args,
        f"--trainer.default_root_dir={root}",
        "--trainer.accelerator=cpu",
        "--trainer.enable_progress_bar=false",
    ]


def rerun_verify(paths: list[Path]) -> None:
    command = str(RERUN) if RERUN.exists() else shutil.which("rerun")
    assert command, "the rerun CLI (rerun-sdk) is not installed"
    result = subprocess.run([command, "rrd", "verify", *map(str, paths)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def all_oracle_agent(**settings) -> NRNSAgentSpec:
    """The NRNS agent with all three modules ground-truth oracles."""
    return NRNSAgentSpec(
        explorable=OracleExplorableArea(), target=OracleTarget(), distance=OracleDistance(), **settings
    )


def evaluate(spec, episodes: Path, out: Path, max_steps: int, record: str = "none", lockstep: int = 1) -> list[dict]:
    """`run_evaluation` of ``spec`` on an episode file in the default world, in this process."""
    from nrns.eval.runner import EvalConfig, run_evaluation
    from nrns.sim.config import WorldConfig

    return run_evaluation(
        WorldConfig(),
        spec,
        EvalConfig(episodes=episodes, max_steps=max_steps, lockstep=lockstep),
        out,
        workers=1,
        progress=False,
        record=record,
    )


def tiny_video(frames=5, depth=True, video_id="toy_v0000") -> Video:
    rng = np.random.default_rng(0)
    poses = np.stack([np.linspace(0, 1, frames), np.zeros(frames), np.zeros(frames)], axis=1)
    return Video(
        video_id=video_id,
        scene="toy",
        rgb=rng.integers(0, 256, size=(frames, 12, 16, 3), dtype=np.uint8),
        depth=rng.uniform(0.1, 9.0, size=(frames, 12, 16)).astype(np.float32) if depth else None,
        true_pose=poses,
        odometry=poses.copy(),
        action=np.array([1] * (frames - 1) + [0], dtype=np.int8),
        frame_index=np.arange(frames, dtype=np.int32),
    )


def make_dataset(root, videos):
    entries = []
    for video in videos:
        file = f"videos/{video.video_id}.npz"
        (root / "videos").mkdir(parents=True, exist_ok=True)
        entries.append({"file": file, **write_shard(root / file, video)})
    (root / MANIFEST).write_text(manifest_text(entries))
    return entries


def room_with_a_block():
    """An 8 x 6 m room with a 1.6 x 1.6 m block, 1 m high, in the middle."""
    block = Furniture(
        "block", 0, (3.2, 2.2, 4.8, 3.8), 1.0, (Part((3.2, 4.8), (2.2, 3.8), (0.0, 1.0), (0.6, 0.2, 0.2)),)
    )
    return Building("apartment", 0, 2.6, (Room("living_room", 0.0, 0.0, 8.0, 6.0),), (), (block,), ())


UNITS_PER_METRE = 2.5  # the SLAM scale of the hand-made clip


class RoomSim:
    """The shared simulator, resetting into a hand-made room whatever scene id it is given."""

    def __init__(self, sim, room):
        self._sim, self._room = sim, room

    def reset(self, scene, pose=None, seed=0):
        return self._sim.reset(self._room, pose, seed)

    def __getattr__(self, name):
        return getattr(self._sim, name)


def goal_ahead(apartment_sim, spec, max_steps: int = 200, metres: float = 3.0) -> dict:
    """The metrics of ``spec``'s episode in the room with a block, the goal ``metres`` ahead."""
    room = room_with_a_block()
    goal = Pose2(1.0 + metres, 1.0, 0.0)
    episode = Episode("room_ep0001", "room", Pose2(1.0, 1.0, 0.0), goal, metres, metres, "straight", "medium")
    apartment_sim.load(room)
    record = run_episode(RoomSim(apartment_sim, room), spec, WorldConfig(), episode, seed=0, max_steps=max_steps)
    return record["metrics"]


def known_trajectory(frames=12) -> np.ndarray:
    """A walk forward, a left turn while walking, and a few steps more: (x, y, heading)."""
    poses, pose = [], Pose2(3.0, -1.0, 0.4)
    for i in range(frames):
        poses.append(pose.as_array())
        turn = math.radians(20) if 4 <= i < 8 else 0.0
        pose = Pose2(pose.x + 0.3 * math.cos(pose.heading), pose.y + 0.3 * math.sin(pose.heading), pose.heading + turn)
    return np.array(poses)


def slam_rotation() -> np.ndarray:
    """An arbitrary rotation from our gravity-aligned frame to the SLAM world frame."""
    a, b = 0.7, -1.1
    rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, math.cos(b), -math.sin(b)], [0, math.sin(b), math.cos(b)]])
    return rx @ rz


def world_to_camera(pose: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    x, y, heading = pose
    forward = np.array([math.cos(heading), math.sin(heading), 0.0])
    right = np.array([math.sin(heading), -math.cos(heading), 0.0])
    down = np.array([0.0, 0.0, -1.0])
    camera_to_world = rotation @ np.stack([right, down, forward], axis=1)
    centre = UNITS_PER_METRE * rotation @ np.array([x, y, 1.4])
    r = camera_to_world.T
    return np.concatenate([r, (-r @ centre)[:, None]], axis=1)


def write_clip(root, clip="a1b2c3", frames=12, as_video=False):
    cameras, images = root / "cameras", root / "frames"
    cameras.mkdir(parents=True, exist_ok=True)
    images.mkdir(parents=True, exist_ok=True)
    trajectory = known_trajectory(frames)
    rotation = slam_rotation()
    stamps = [1_000_000 + 33_333 * i for i in range(frames)]
    lines = [f"https://www.youtube.com/watch?v={clip}"]
    for stamp, pose in zip(stamps, trajectory):
        pose_numbers = " ".join(f"{v:.12f}" for v in world_to_camera(pose, rotation).ravel())
        lines.append(f"{stamp} 0.5 0.9 0.5 0.5 0.0 0.0 {pose_numbers}")
    (cameras / f"{clip}.txt").write_text("\n".join(lines) + "\n")
    pictures = [np.full((90, 160, 3), (20 * i, 255 - 20 * i, 100), dtype=np.uint8) for i in range(frames)]
    if as_video:
        writer = cv2.VideoWriter(str(images / f"{clip}.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (160, 90))
        for picture in pictures:
            writer.write(picture[..., ::-1])
        writer.release()
    else:
        (images / clip).mkdir(exist_ok=True)
        for stamp, picture in zip(stamps, pictures):
            cv2.imwrite(str(images / clip / f"{stamp}.png"), picture[..., ::-1])
    return trajectory


def training_args(tiny_graphs, root) -> list[str]:
    """`nrns train fit` options for a short run on the tiny graphs into ``root``."""
    return [
        f"--data.init_args.train_graphs={tiny_graphs['train']}",
        f"--data.init_args.val_graphs={tiny_graphs['val']}",
        "--data.init_args.samples_per_scene=50",
        f"--trainer.default_root_dir={root}",
        "--trainer.accelerator=cpu",
        "--trainer.enable_progress_bar=false",
    ]
