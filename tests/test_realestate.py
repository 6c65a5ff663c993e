"""RealEstate10K import of a small hand-made clip with a known trajectory."""

import numpy as np
import pytest

from nrns.data.realestate import RealEstateImportConfig, import_realestate, planar_trajectory, read_camera_file
from nrns.data.shards import VideoDataset
from nrns.errors import InputError
from nrns.geometry import Pose2, relative_pose
from tests.helpers import UNITS_PER_METRE, known_trajectory, slam_rotation, world_to_camera, write_clip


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
    config = RealEstateImportConfig(
        cameras=tmp_path / "cameras", frames=tmp_path / "frames", height=30, width=40, scale=1.0 / UNITS_PER_METRE
    )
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
    with pytest.raises(InputError, match=r"broken.txt: line 4: expected 19 numbers"):
        read_camera_file(tmp_path / "cameras" / "broken.txt")
    (tmp_path / "cameras" / "broken.txt").unlink()
    next((tmp_path / "frames" / "a1b2c3").glob("1033333.png")).unlink()
    config = RealEstateImportConfig(cameras=tmp_path / "cameras", frames=tmp_path / "frames")
    with pytest.raises(InputError, match=r"a1b2c3: no frame named 1033333"):
        import_realestate(config, tmp_path / "out", workers=1, progress=False)


def test_cli_names_a_missing_folder(tmp_path, capsys):
    from nrns.cli import main

    status = main(
        [
            "data",
            "import-realestate",
            f"--source.cameras={tmp_path / 'nope'}",
            f"--source.frames={tmp_path}",
            f"--out={tmp_path / 'out'}",
        ]
    )
    assert status == 1
    assert "nope: camera folder does not exist" in capsys.readouterr().err
