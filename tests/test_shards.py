"""The shard format and its reader's errors."""

import json
import shutil

import numpy as np
import pytest

from nrns.data.shards import (
    MANIFEST,
    ShardError,
    VideoDataset,
    manifest_entry,
    manifest_text,
    read_shard,
    shard_arrays,
    write_npz,
    write_shard,
)
from tests.helpers import make_dataset, tiny_video


def test_round_trip_is_lossless_and_deterministic(tmp_path):
    video = tiny_video()
    write_shard(tmp_path / "a.npz", video)
    write_shard(tmp_path / "b.npz", video)
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    back = read_shard(tmp_path / "a.npz")
    np.testing.assert_array_equal(back.rgb, video.rgb)
    np.testing.assert_allclose(back.depth, video.depth, atol=0.0005 + 1e-6)
    np.testing.assert_array_equal(back.true_pose, video.true_pose)
    np.testing.assert_array_equal(back.action, video.action)
    assert back.metres_walked == pytest.approx(1.0)
    with np.load(tmp_path / "a.npz", allow_pickle=False) as archive:
        assert archive["depth_png"].dtype == np.uint8 and "rgb_png" in archive.files


def test_videos_without_depth(tmp_path):
    root = tmp_path / "ds"
    make_dataset(root, [tiny_video(depth=False)])
    dataset = VideoDataset(root)
    assert dataset.load("toy_v0000").depth is None
    assert dataset.entries[0]["has_depth"] is False


@pytest.fixture
def dataset_root(tmp_path):
    root = tmp_path / "ds"
    make_dataset(root, [tiny_video(video_id="toy_v0000"), tiny_video(video_id="toy_v0001", frames=7)])
    return root


def test_truncated_shard(dataset_root):
    path = dataset_root / "videos/toy_v0001.npz"
    path.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(ShardError, match=r"toy_v0001\.npz: truncated"):
        VideoDataset(dataset_root).load("toy_v0001")


def test_wrong_checksum(dataset_root):
    path = dataset_root / "videos/toy_v0000.npz"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ShardError, match=r"toy_v0000\.npz: checksum mismatch"):
        VideoDataset(dataset_root).load("toy_v0000")


def test_missing_shard(dataset_root):
    (dataset_root / "videos/toy_v0001.npz").unlink()
    with pytest.raises(ShardError, match=r"toy_v0001\.npz: shard file is missing"):
        VideoDataset(dataset_root).load("toy_v0001")


def test_nan_pose_names_the_field(dataset_root):
    video = tiny_video()
    video.true_pose[3, 1] = np.nan
    path = dataset_root / "videos/toy_v0000.npz"
    write_npz(path, shard_arrays(video))  # the writer does not validate: the reader must
    entries = VideoDataset(dataset_root).entries
    entries[0].update(manifest_entry(path, video))
    (dataset_root / MANIFEST).write_text(manifest_text(entries))
    with pytest.raises(ShardError, match=r"toy_v0000\.npz: field true_pose: pose of frame 3 is not finite"):
        VideoDataset(dataset_root).load("toy_v0000")


def test_non_monotonic_frame_index(tmp_path):
    video = tiny_video()
    video.frame_index[2] = 0
    write_npz(tmp_path / "v.npz", shard_arrays(video))
    with pytest.raises(ShardError, match="field frame_index is not strictly increasing"):
        read_shard(tmp_path / "v.npz")


def test_manifest_mismatch(dataset_root):
    lines = (dataset_root / MANIFEST).read_text().splitlines()
    entry = json.loads(lines[1])
    entry["frames"] = 8
    lines[1] = json.dumps(entry)
    (dataset_root / MANIFEST).write_text("\n".join(lines) + "\n")
    with pytest.raises(ShardError, match=r"toy_v0001\.npz: field frames is 7 in the shard but 8 in the manifest"):
        VideoDataset(dataset_root).load("toy_v0001")


def test_broken_manifest_and_folder(tmp_path, dataset_root):
    with pytest.raises(ShardError, match="dataset folder does not exist"):
        VideoDataset(tmp_path / "nowhere")
    (dataset_root / MANIFEST).write_text('{"video_id": "x"\n')
    with pytest.raises(ShardError, match=r"manifest.jsonl: line 1 is not valid JSON"):
        VideoDataset(dataset_root)
    (dataset_root / MANIFEST).write_text('{"video_id": "x"}\n')
    with pytest.raises(ShardError, match=r"line 1: field file is missing"):
        VideoDataset(dataset_root)


def test_info_flags_broken_shards(dataset_root, capsys):
    from nrns.cli import main

    assert main(["data", "info", str(dataset_root)]) == 0
    out = capsys.readouterr().out
    assert "videos    2" in out and "frames    12" in out and "broken    none" in out
    shutil.copy(dataset_root / "videos/toy_v0000.npz", dataset_root / "videos/toy_v0001.npz")
    assert main(["data", "info", str(dataset_root)]) == 1
    assert "toy_v0001" in capsys.readouterr().out


def test_motion_reads_poses_and_actions_without_images_and_checks_them_alike(tmp_path):
    make_dataset(tmp_path, [tiny_video(), tiny_video(frames=3, video_id="toy_v0001")])
    root = tmp_path
    dataset = VideoDataset(root)
    video_id = dataset.video_ids[0]
    video = dataset.load(video_id)
    motion = dataset.motion(video_id)
    for name in ("frame_index", "true_pose", "odometry", "action"):
        np.testing.assert_array_equal(motion[name], getattr(video, name))
    shard = root / dataset.entry(video_id)["file"]
    shard.write_bytes(shard.read_bytes()[:-100])
    with pytest.raises(ShardError, match="truncated"):
        dataset.motion(video_id)
