"""RealEstate10K import of a small hand-made clip with a known trajectory."""

import math

import cv2
import numpy as np
import pytest

from nrns.data.realestate import RealEstateImportConfig, import_realestate, planar_trajectory, read_camera_file
from nrns.data.shards import VideoDataset
from nrns.geometry import Pose2, relative_pose

UNITS_PER_METRE = 2.5  # the SLAM scale of the hand-made clip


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


def expected_relative(trajectory):
    start = Pose2.from_array(trajectory[0])
    return np.array([relative_pose(start, Pose2.from_array(p)).as_array() for p in trajectory])


def test_planar_trajectory_recovers_the_known_walk():
    trajectory = known_trajectory()
    matrices = np.stack([world_to_camera(p, slam_rotation()) for p in trajectory])
    recovered = planar_trajectory(matrices, scale=1.0 / UNITS_PER_METRE)
    np.testing.assert_allclose(recovered, expected_relative(trajectory), atol=1e-9)


@pytest.mark.parametrize("as_video", [False, True])
def test_import_of_a_hand_made_clip(tmp_path, as_video):
    trajectory = write_clip(tmp_path, as_video=as_video)
    config = RealEstateImportConfig(cameras=tmp_path / "cameras", frames=tmp_path / "frames", height=30, width=40, scale=1.0 / UNITS_PER_METRE)
    entries = import_realestate(config, tmp_path / "out", workers=1, progress=False)
    assert [e["video_id"] for e in entries] == ["re10k_a1b2c3"]
    video = VideoDataset(tmp_path / "out").load("re10k_a1b2c3")
    assert video.depth is None and entries[0]["has_depth"] is False
    assert video.rgb.shape == (12, 30, 40, 3)
    assert np.all(video.action == -1)
    expected = expected_relative(trajectory)
    np.testing.assert_allclose(video.true_pose, expected, atol=1e-6)
    np.testing.assert_allclose(video.odometry, expected, atol=1e-6)
    assert video.metres_walked == pytest.approx(0.3 * 11, rel=1e-6)
    # Frames are matched to their timestamps: frame i is the i-th picture (colour ramps).
    greens = video.rgb[:, 15, 20, 1].astype(int)
    assert np.all(np.diff(greens) < 0)


def test_bad_camera_files_and_missing_frames_are_named(tmp_path):
    write_clip(tmp_path)
    camera = tmp_path / "cameras" / "a1b2c3.txt"
    lines = camera.read_text().splitlines()
    (tmp_path / "cameras" / "broken.txt").write_text("\n".join(lines[:3] + [lines[3].rsplit(" ", 1)[0]]) + "\n")
    with pytest.raises(ValueError, match=r"broken.txt: line 4: expected 19 numbers"):
        read_camera_file(tmp_path / "cameras" / "broken.txt")
    (tmp_path / "cameras" / "broken.txt").unlink()
    next((tmp_path / "frames" / "a1b2c3").glob("1033333.png")).unlink()
    config = RealEstateImportConfig(cameras=tmp_path / "cameras", frames=tmp_path / "frames")
    with pytest.raises(ValueError, match=r"a1b2c3: no frame named 1033333"):
        import_realestate(config, tmp_path / "out", workers=1, progress=False)


def test_cli_names_a_missing_folder(tmp_path, capsys):
    from nrns.cli import main

    status = main(["data", "import-realestate", f"--source.cameras={tmp_path / 'nope'}", f"--source.frames={tmp_path}", f"--out={tmp_path / 'out'}"])
    assert status == 1
    assert "nope: camera folder does not exist" in capsys.readouterr().err
