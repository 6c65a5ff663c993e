"""Passive video generation: determinism, resume after a kill, noise, protocol-only use."""

import dataclasses
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from nrns.data.builder import JOURNAL
from nrns.data.shards import MANIFEST, VideoDataset
from nrns.data.videos import VideoGenerationConfig, generate_videos
from nrns.errors import RunFolderError
from nrns.geometry import Pose2, relative_pose
from nrns.sim.config import CameraConfig, NoiseConfig, WorldConfig
from nrns.sim.protocol import Simulator

WORLD = WorldConfig(camera=CameraConfig(height=60, width=80))
VIDEOS = VideoGenerationConfig(scenes=2, videos_per_scene=2, points=(2, 3), seed=3)


def folder_digest(root: Path) -> dict[str, str]:
    """Hash of every file a dataset consists of (shards, manifest, settings)."""
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.name not in ("config.yaml", "run.json"))
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    root = tmp_path_factory.mktemp("reference")
    generate_videos(WORLD, VIDEOS, root, workers=1, progress=False)
    return root


def test_same_config_same_bytes_with_any_worker_count(reference, tmp_path):
    generate_videos(WORLD, VIDEOS, tmp_path, workers=2, progress=False)
    assert folder_digest(tmp_path) == folder_digest(reference)
    assert not (tmp_path / JOURNAL).exists()


def test_videos_follow_the_paper_recipe(reference):
    dataset = VideoDataset(reference)
    assert len(dataset) == 4 and len({e["scene"] for e in dataset.entries}) == 2
    for video in dataset:
        assert video.rgb.shape[1:] == (60, 80, 3) and video.depth.shape[1:] == (60, 80)
        assert video.action[-1] == 0 and set(video.action[:-1]) <= {1, 2, 3}
        steps = np.diff(video.true_pose, axis=0)
        moved = np.linalg.norm(steps[:, :2], axis=1)
        forward = video.action[:-1] == 1
        assert np.all(moved[~forward] < 1e-9)
        assert np.all(moved[forward] <= 0.25 + 1e-9) and np.median(moved[forward]) == pytest.approx(0.25)
        start = Pose2.from_array(video.true_pose[0])
        expected = np.array([relative_pose(start, Pose2.from_array(p)).as_array() for p in video.true_pose])
        np.testing.assert_allclose(video.odometry[:, :2], expected[:, :2], atol=1e-9)
        heading_error = np.angle(np.exp(1j * (video.odometry[:, 2] - expected[:, 2])))
        np.testing.assert_allclose(heading_error, 0.0, atol=1e-9)
        assert video.metres_walked > 1.0


def test_resume_after_kill_equals_uninterrupted_run(reference, tmp_path):
    root = tmp_path / "killed"
    args = [
        sys.executable,
        "-m",
        "nrns.cli",
        "data",
        "videos",
        "--workers=1",
        f"--out={root}",
        "--world.camera.height=60",
        "--world.camera.width=80",
        "--videos.scenes=2",
        "--videos.videos_per_scene=2",
        "--videos.points=[2, 3]",
        "--videos.seed=3",
    ]
    process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    journal = root / JOURNAL
    while time.time() < deadline and process.poll() is None:
        if journal.exists() and journal.read_text().count("\n") >= 1:
            break
        time.sleep(0.02)
    assert process.poll() is None, "generator finished before it could be killed"
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    assert not (root / MANIFEST).exists()
    done_before = journal.read_text().count("\n")
    assert 1 <= done_before < 4
    # What a kill can leave besides: a half-written temporary shard and a cut journal line.
    (root / "videos" / "apartment_00001").mkdir(parents=True, exist_ok=True)
    (root / "videos" / "apartment_00001" / ".apartment_00001_v0001.npz.123.tmp").write_bytes(b"partial")
    with open(journal, "a") as handle:
        handle.write('{"video_id": "apartment_00001_v00')
    generate_videos(WORLD, VIDEOS, root, workers=1, progress=False)
    assert folder_digest(root) == folder_digest(reference)


def test_shards_in_separate_processes_make_the_unsharded_dataset(reference, tmp_path):
    from nrns.data.graphs import GraphConfig, build_graphs
    from nrns.journal import Shard
    from nrns.models.encoder_config import EncoderConfig

    root = tmp_path / "sharded"
    args = [sys.executable, "-m", "nrns.cli", "data", "videos", "--workers=1", f"--out={root}",
            "--world.camera.height=60", "--world.camera.width=80", "--videos.scenes=2", "--videos.videos_per_scene=2",
            "--videos.points=[2, 3]", "--videos.seed=3"]  # fmt: skip
    first = subprocess.run([*args, "--shard=2/2"], capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    assert not (root / MANIFEST).exists() and "the manifest follows the last shard" in first.stderr
    assert subprocess.run([*args, "--shard=1/2"], stderr=subprocess.DEVNULL).returncode == 0
    assert folder_digest(root) == folder_digest(reference), "shards, manifest and settings byte for byte"
    # Graphs by shard: the same graph files as one run over every video.
    encoder = EncoderConfig(input_height=48, input_width=64)
    for k in (1, 2):
        build_graphs(root, encoder, GraphConfig(), progress=False, shard=Shard(k, 2))
    import shutil

    unsharded = shutil.copytree(reference, tmp_path / "unsharded")
    whole = build_graphs(unsharded, encoder, GraphConfig(), progress=False)
    assert folder_digest(root / whole.relative_to(unsharded)) == folder_digest(whole)


def test_finished_videos_are_not_redone(reference, tmp_path):
    import shutil

    root = tmp_path / "copy"
    shutil.copytree(reference, root)
    before = {p: p.stat().st_mtime_ns for p in root.rglob("*.npz")}
    generate_videos(WORLD, VIDEOS, root, workers=1, progress=False)
    assert {p: p.stat().st_mtime_ns for p in root.rglob("*.npz")} == before


def test_other_settings_in_the_same_folder_are_refused(reference):
    other = VideoGenerationConfig(scenes=2, videos_per_scene=2, points=(2, 3), seed=4)
    with pytest.raises(RunFolderError, match=r"dataset.json: .*settings.videos.seed differs"):
        generate_videos(WORLD, other, reference, workers=1, progress=False)


class ProtocolOnly:
    """Exposes nothing of a simulator but the `Simulator` protocol."""

    def __init__(self, sim):
        self._sim = sim
        for name in (
            "scene_ids",
            "load",
            "reset",
            "step",
            "geodesic_distance",
            "is_navigable",
            "navigation_map",
            "sample_navigable_point",
            "shortest_path_next_action",
            "render",
            "close",
        ):
            setattr(self, name, getattr(sim, name))

    @property
    def true_pose(self):
        return self._sim.true_pose


def protocol_only(world):
    from nrns.sim import make_simulator

    return ProtocolOnly(make_simulator(world))


def test_generation_uses_the_simulator_protocol_only(reference, tmp_path):
    sim = protocol_only(WORLD)
    sim.reset(sim.scene_ids("train")[0])
    assert isinstance(sim, Simulator)
    generate_videos(WORLD, VIDEOS, tmp_path, workers=1, make_simulator=protocol_only, progress=False)
    assert folder_digest(tmp_path) == folder_digest(reference)


def test_noise_switch(tmp_path):
    noisy = WorldConfig(camera=CameraConfig(height=60, width=80), noise=NoiseConfig(actuation=True, sensor=True))
    config = VideoGenerationConfig(scenes=1, videos_per_scene=1, points=(2, 2), seed=3)
    generate_videos(noisy, config, tmp_path, workers=1, progress=False)
    video = next(iter(VideoDataset(tmp_path)))
    start = Pose2.from_array(video.true_pose[0])
    truth = np.array([relative_pose(start, Pose2.from_array(p)).as_array() for p in video.true_pose])
    drift = np.linalg.norm(video.odometry[:, :2] - truth[:, :2], axis=1)
    assert drift[-1] > 0.01, "with sensor noise the odometry drifts from the truth"
    forward = video.action[:-1] == 1
    moved = np.linalg.norm(np.diff(video.true_pose[:, :2], axis=0), axis=1)[forward]
    assert moved.std() > 0.005, "with actuation noise forward steps vary in length"
    settings = json.loads((tmp_path / "dataset.json").read_text())["settings"]
    assert settings["world"]["noise"]["actuation"] and settings["world"]["noise"]["sensor"]


def test_videos_can_look_around_at_every_point(apartment_sim):
    from nrns.data.videos import record_video

    scene = apartment_sim.scene_ids("train")[0]
    config = VideoGenerationConfig(points=(3, 3), seed=3)
    plain = record_video(apartment_sim, scene, 0, config)
    circling = record_video(apartment_sim, scene, 0, dataclasses.replace(config, look_around_turns=24))
    assert len(circling.action) == len(plain.action) + 3 * 24
    circles = np.nonzero(np.convolve(circling.action == 2, np.ones(24), mode="valid") == 24)[0]
    assert circles[0] == 0 and len(circles) >= 3, "a full circle at the start and at each later point"
    for start in (circles[0], circles[-1]):
        before, after = circling.true_pose[start], circling.true_pose[start + 24]
        np.testing.assert_allclose(after[:2], before[:2], atol=1e-9)
        assert abs(np.angle(np.exp(1j * (after[2] - before[2])))) < 1e-6
    np.testing.assert_allclose(circling.true_pose[-1], plain.true_pose[-1], atol=1e-6)
