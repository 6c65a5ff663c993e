"""Rerun recordings of episodes and of passive videos: read back with
`rerun.chunk.RrdReader` (through `nrns.viz.readback`) and checked with `rerun rrd verify`."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nrns.cli import main as cli
from nrns.eval.episodes import EpisodeGenerationConfig, generate_episodes, save_episodes
from nrns.viz.readback import blueprint_views, latest_at, recording_rows
from tests.helpers import ROOT, all_oracle_agent, evaluate, rerun_verify

ORACLES = all_oracle_agent()


@pytest.fixture(scope="module")
def two_episodes(tmp_path_factory, apartment_sim):
    path = tmp_path_factory.mktemp("episodes") / "episodes.json.gz"
    episodes = generate_episodes(apartment_sim, EpisodeGenerationConfig(scenes=1, per_setting=1, seed=7))
    save_episodes(path, [e for e in episodes if e.difficulty == "easy"][:2])
    return path


def temporal(rows: dict, entity: str, timeline: str = "step") -> list[dict]:
    """The rows of ``entity`` on the timeline (its static style row left out)."""
    return [r for r in rows[entity] if r[timeline] is not None]


def text_of(rows: dict, entity: str) -> str:
    return latest_at(rows, entity, 0)["TextDocument:text"][0]


def test_episode_recording_holds_every_step_and_explains_itself(two_episodes, tmp_path):
    out = tmp_path / "eval"
    records = evaluate(ORACLES, two_episodes, out, 200, record="all")
    paths = sorted((out / "recordings").glob("*.rrd"))
    assert [p.stem for p in paths] == sorted(r["episode_id"] for r in records)
    assert not list((out / "recordings").glob("*.part"))
    rerun_verify(paths)

    record = next(r for r in records if r["metrics"]["habitat_success"] == 1.0)  # called stop
    steps = int(record["metrics"]["steps"])
    rows = recording_rows(out / "recordings" / f"{record['episode_id']}.rrd")
    expected = {
        "/camera/rgb",
        "/camera/depth",
        "/goal/rgb",
        "/world/map",
        "/world/goal",
        "/world/agent",
        "/world/path",
        "/world/estimate",
        "/world/graph/explored",
        "/world/graph/unexplored",
        "/world/graph/edges",
        "/world/graph/subgoal",
        "/world/gea",
        "/world/local/map",
        "/world/local/path",
        "/metrics/geodesic_to_goal",
        "/metrics/collisions",
        "/metrics/switch",
        "/metrics/predicted_distance",
        "/log",
        "/episode/info",
        "/episode/result",
    }
    assert expected <= set(rows)
    # One observation per action the agent chose, the last one STOP; one pose per position.
    for entity in ("/camera/rgb", "/camera/depth", "/world/estimate"):
        assert [r["step"] for r in temporal(rows, entity)] == list(range(steps + 1))
    for entity in ("/world/agent", "/world/path", "/metrics/geodesic_to_goal", "/metrics/collisions"):
        assert len(temporal(rows, entity)) == steps + 1
    assert rows["/camera/rgb"][0]["EncodedImage:media_type"] == ["image/jpeg"]
    assert rows["/camera/depth"][0]["DepthImage:meter"] == [1000.0]
    assert temporal(rows, "/camera/depth")[0]["DepthImage:format"][0]["channel_datatype"] is not None
    assert len(latest_at(rows, "/world/path", steps)["LineStrips3D:strips"][0]) == steps + 1
    geodesic = [r["Scalars:scalars"][0] for r in temporal(rows, "/metrics/geodesic_to_goal")]
    assert (
        geodesic[0] == pytest.approx(record_geodesic(two_episodes, record["episode_id"]), abs=0.3)
        and geodesic[-1] <= 1.0
    )
    # The graph at every expansion, as batches, with G_D's distances on unexplored nodes.
    expansions = len(rows["/metrics/switch"])
    assert expansions >= 1
    for entity in ("/world/graph/explored", "/world/graph/unexplored", "/world/graph/edges", "/world/gea"):
        assert len(rows[entity]) == expansions
    assert len(rows["/world/gea"][0]["LineStrips3D:strips"]) == 9
    unexplored = next(r for r in rows["/world/graph/unexplored"] if r.get("Points3D:positions"))
    assert all(label.endswith(" m") for label in unexplored["Points3D:labels"])
    assert len(rows["/log"]) >= expansions
    assert "stop" in rows["/log"][-1]["TextLog:text"][0]
    # Static metadata: the episode, its settings and checkpoints, and the final metrics.
    for entity in ("/episode/info", "/episode/result", "/goal/rgb", "/world/map"):
        assert all(r["step"] is None for r in rows[entity])
    info = text_of(rows, "/episode/info")
    assert record["episode_id"] in info and record["scene_id"] in info
    assert "G_EA oracle, G_T oracle, G_D oracle" in info and "checkpoints:" in info and "actuation noise off" in info
    result = text_of(rows, "/episode/result")
    assert f"success: {record['metrics']['success']:.4g}" in result and f"spl: {record['metrics']['spl']:.4g}" in result


def record_geodesic(episode_file: Path, episode_id: str) -> float:
    from nrns.eval.episodes import load_episodes

    return next(e.geodesic_distance for e in load_episodes(episode_file) if e.episode_id == episode_id)


def test_failures_mode_keeps_only_failed_episodes(two_episodes, tmp_path):
    kept = evaluate(ORACLES, two_episodes, tmp_path / "ok", 200, record="failures")
    assert all(r["metrics"]["success"] == 1.0 for r in kept)
    assert not list((tmp_path / "ok" / "recordings").glob("*"))
    failed = evaluate(ORACLES, two_episodes, tmp_path / "short", 3, record="failures")
    assert all(r["metrics"]["success"] == 0.0 for r in failed)
    paths = sorted((tmp_path / "short" / "recordings").glob("*"))
    assert [p.name for p in paths] == sorted(f"{r['episode_id']}.rrd" for r in failed)
    rows = recording_rows(paths[0])
    assert (
        len(temporal(rows, "/camera/rgb")) == 3 and len(temporal(rows, "/world/agent")) == 4
    )  # no STOP: the last position logged at the end
    rerun_verify(paths)
    evaluate(ORACLES, two_episodes, tmp_path / "none", 3, record="none")
    assert not (tmp_path / "none" / "recordings").exists()


def test_a_failure_held_to_the_end_is_recorded_as_one_recorded_live(two_episodes, tmp_path, monkeypatch):
    """``failures`` holds the steps until the episode ends (a success costs no recording);
    the recording it makes then is the one ``all`` makes step by step, and so is the one
    made once the frames held pass the limit and the recording goes on live."""
    from nrns.viz.episode import PendingRecording

    def recorded(name: str, record: str) -> dict:
        records = evaluate(ORACLES, two_episodes, tmp_path / name, 12, record=record)
        assert all(r["metrics"]["success"] == 0.0 for r in records)
        rows = recording_rows(tmp_path / name / "recordings" / f"{records[0]['episode_id']}.rrd")
        timed = ("/episode/result", "/__properties")  # the episode's seconds, the recording's start time
        return {entity: rows[entity] for entity in rows if entity not in timed}

    live = recorded("all", "all")
    assert len(temporal(live, "/camera/rgb")) == 12 and len(live["/metrics/switch"]) >= 1
    assert recorded("held", "failures") == live
    monkeypatch.setattr(PendingRecording, "hold_bytes", 0)
    assert recorded("over_the_limit", "failures") == live


def test_inspect_records_a_video_with_its_graph(tiny_graphs, tmp_path, capsys):
    import json

    from nrns.data.graphs import VideoGraph

    dataset = tiny_graphs["train"].parent.parent
    entry = json.loads((dataset / "manifest.jsonl").read_text().splitlines()[0])
    out = tmp_path / "video.rrd"
    assert cli(["data", "inspect", str(dataset), f"--video={entry['video_id']}", f"--out={out}"]) == 0
    assert "graph of" in capsys.readouterr().out
    rerun_verify([out])
    rows = recording_rows(out, timeline="frame")
    graph = VideoGraph.load(tiny_graphs["train"] / f"{entry['video_id']}.npz")
    for entity in ("/camera/rgb", "/camera/depth", "/world/agent", "/metrics/cluster"):
        assert [r["frame"] for r in temporal(rows, entity, "frame")] == list(range(entry["frames"]))
    assert [r["Scalars:scalars"][0] for r in temporal(rows, "/metrics/cluster", "frame")] == [
        float(c) for c in graph.cluster_of_frame
    ]
    assert "/world/path" not in rows and "/world/estimate" not in rows
    for entity in (
        "/world/map",
        "/world/trajectory",
        "/world/frames",
        "/world/graph/explored",
        "/world/graph/unexplored",
        "/world/graph/edges",
        "/video/info",
    ):
        assert len(rows[entity]) == 1 and rows[entity][0]["frame"] is None, entity
    assert len(rows["/world/graph/explored"][0]["Points3D:positions"]) == int(graph.explored.sum())
    assert len(rows["/world/graph/unexplored"][0]["Points3D:positions"]) == int((~graph.explored).sum())
    assert len(rows["/world/graph/edges"][0]["LineStrips3D:strips"]) == graph.edge_index.shape[1] // 2
    assert rows["/world/frames"][0]["Points3D:class_ids"] == [int(c) for c in graph.cluster_of_frame]
    assert {(kind, origin) for kind, origin, _ in blueprint_views(out)} == {
        ("2D", "camera/rgb"),
        ("2D", "camera/depth"),
        ("3D", "world"),
        ("TextDocument", "video"),
        ("TimeSeries", "metrics"),
    }
    info = latest_at(rows, "/video/info", 0, "frame")["TextDocument:text"][0]
    assert (
        entry["video_id"] in info and entry["scene"] in info and f"{int(graph.explored.sum())} explored nodes" in info
    )


def test_inspect_names_what_is_wrong(tiny_graphs, tmp_path, capsys):
    dataset = tiny_graphs["train"].parent.parent
    assert cli(["data", "inspect", str(dataset), "--video=nope", f"--out={tmp_path / 'x.rrd'}"]) == 1
    assert "manifest.jsonl: no video 'nope'" in capsys.readouterr().err
    assert cli(["data", "inspect", str(dataset), "--video=nope", f"--out={tmp_path / 'x.png'}"]) == 1
    assert "must end in .rrd" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_render_tool_draws_a_recording(two_episodes, tmp_path):
    evaluate(ORACLES, two_episodes, tmp_path / "eval", 30, record="all")
    recording = sorted((tmp_path / "eval" / "recordings").glob("*.rrd"))[0]
    rerun_verify(sorted((tmp_path / "eval" / "recordings").glob("*.rrd")))
    out = tmp_path / "view.png"
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "tools" / "render_recording.py"),
            str(recording),
            "--out",
            str(out),
            "--step",
            "10",
        ],
        check=True,
        capture_output=True,
    )
    from PIL import Image

    image = Image.open(out)
    assert image.size[0] > 1000 and len(np.unique(np.asarray(image.convert("L")))) > 50


def test_inspect_of_imported_video_without_depth_or_world(tmp_path, capsys):
    from nrns.data.realestate import RealEstateImportConfig, import_realestate
    from tests.helpers import UNITS_PER_METRE, write_clip

    write_clip(tmp_path)
    config = RealEstateImportConfig(
        cameras=tmp_path / "cameras", frames=tmp_path / "frames", height=30, width=40, scale=1.0 / UNITS_PER_METRE
    )
    import_realestate(config, tmp_path / "re10k", workers=1, progress=False)
    out = tmp_path / "clip.rrd"
    assert cli(["data", "inspect", str(tmp_path / "re10k"), "--video=re10k_a1b2c3", f"--out={out}"]) == 0
    assert "no graph" in capsys.readouterr().out
    rerun_verify([out])
    rows = recording_rows(out, timeline="frame")
    assert len(temporal(rows, "/camera/rgb", "frame")) == 12
    assert "/camera/depth" not in rows and "/world/map" not in rows and "/world/graph/explored" not in rows
    assert "graph: none built yet" in latest_at(rows, "/video/info", 0, "frame")["TextDocument:text"][0]


def test_recordings_carry_their_blueprint(two_episodes, tmp_path):
    from rerun.chunk import RrdReader

    evaluate(ORACLES, two_episodes, tmp_path, 5, record="all")
    for path in (tmp_path / "recordings").glob("*.rrd"):
        reader = RrdReader(path)
        [store] = reader.recordings()
        assert store.recording_id.startswith(f"{path.stem}-")
        assert len(reader.blueprints()) == 1
        assert {(kind, origin) for kind, origin, _ in blueprint_views(path)} == {
            ("2D", "camera/rgb"),
            ("2D", "camera/depth"),
            ("2D", "goal/rgb"),
            ("3D", "world"),
            ("TimeSeries", "metrics"),
            ("TextLog", "log"),
            ("TextDocument", "episode"),
        }
    ids = [RrdReader(p).recordings()[0].recording_id for p in (tmp_path / "recordings").glob("*.rrd")]
    evaluate(ORACLES, two_episodes, tmp_path / "again", 5, record="all")
    rerun_verify(sorted(tmp_path.glob("**/*.rrd")))
    again = [RrdReader(p).recordings()[0].recording_id for p in (tmp_path / "again" / "recordings").glob("*.rrd")]
    assert not set(ids) & set(again), "two runs of an episode open side by side, not merged"


def test_grid_maps_put_navmap_row_zero_at_their_origin():
    from nrns.geometry import Pose2
    from nrns.viz.draw import grid_map

    cells = np.zeros((3, 4), dtype=np.uint8)
    cells[0, 1] = 100  # NavMap row 0: the row at the origin's y
    logged = grid_map(cells, Pose2(2.0, 5.0, 0.0), 0.5)
    image = np.array(logged.data.as_arrow_array().to_pylist()[0], dtype=np.uint8).reshape(3, 4)
    assert image[-1, 1] == 100 and image.sum() == 100  # Rerun: the last image row is at the lower-left corner


def test_an_episode_that_raises_leaves_no_recording(two_episodes, tmp_path, monkeypatch):
    from nrns.agent.nrns_agent import NRNSAgentSpec

    real = NRNSAgentSpec.make

    class Failing:
        def __init__(self, agent):
            self.agent, self.calls = agent, 0

        def reset(self, goal_image):
            self.agent.reset(goal_image)

        def act(self, observation):
            self.calls += 1
            if self.calls == 4:
                raise RuntimeError("agent broke")
            return self.agent.act(observation)

    monkeypatch.setattr(NRNSAgentSpec, "make", lambda *args, **kwargs: Failing(real(*args, **kwargs)))
    with pytest.raises(RuntimeError, match="agent broke"):
        evaluate(ORACLES, two_episodes, tmp_path, 50, record="all")
    assert not list((tmp_path / "recordings").iterdir())
