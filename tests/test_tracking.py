"""MLflow tracking, read back with the real `MlflowClient` from a SQLite store (a fit and its
resume: `tests/test_training.py`; a reproduction's stages: `tests/test_pipeline.py`)."""

from __future__ import annotations

from nrns.cli import main as cli
from nrns.tracking import RUN_FILE, TrackingConfig, flatten


def runs_of(uri: str):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    experiments = [e.experiment_id for e in client.search_experiments()]
    return client, client.search_runs(experiments, order_by=["attributes.start_time ASC"])


def artifacts(client, run_id: str, folder: str | None = None) -> set[str]:
    return {a.path for a in client.list_artifacts(run_id, folder)}


def test_a_config_flattens_to_dotted_params():
    assert flatten({"agent": {"init_args": {"travel_weight": 1.0, "rows": [1, 2]}}, "out": None}) == {
        "agent.init_args.travel_weight": "1.0",
        "agent.init_args.rows": "[1, 2]",
        "out": "None",
    }
    assert flatten({"stop_similarities": {"G_EA + G_T learned": 0.97}}) == {
        "stop_similarities.G_EA _ G_T learned": "0.97"
    }, "MLflow refuses '+' in a key"


def test_a_sweep_is_a_parent_run_with_a_child_per_row(tmp_path, apartment_sim):
    from nrns.agent.modules import RandomDistance
    from nrns.agent.nrns_agent import NRNSAgentSpec
    from nrns.eval.episodes import EpisodeGenerationConfig, generate_episodes, save_episodes
    from nrns.eval.runner import EvalConfig
    from nrns.eval.sweep import SweepRow, run_sweep
    from nrns.sim.config import WorldConfig

    episodes = tmp_path / "episodes.json.gz"
    save_episodes(episodes, generate_episodes(apartment_sim, EpisodeGenerationConfig(scenes=1, per_setting=1, seed=3)))
    rows = [
        SweepRow("all oracle", oracle=["explorable", "target", "distance"]),
        SweepRow("random frontier", oracle=["explorable", "target"], distance=RandomDistance()),
    ]
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    tracking = TrackingConfig(uri=uri, recordings=1)
    config = EvalConfig(episodes=episodes, max_steps=40)
    out = tmp_path / "sweep"
    run_sweep(
        WorldConfig(),
        NRNSAgentSpec(),
        rows,
        config,
        out,
        workers=1,
        progress=False,
        record="failures",
        tracking=tracking,
    )
    client, runs = runs_of(uri)
    parent = next(r for r in runs if r.info.run_name == "sweep sweep")
    children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent.info.run_id]
    assert sorted(r.info.run_name for r in children) == ["eval all_oracle", "eval random_frontier"]
    assert {"results.md", "results.csv", "results.png"} <= artifacts(client, parent.info.run_id)
    for child in children:
        metrics = child.data.metrics
        assert 0.0 <= metrics["success/straight_easy"] <= 1.0 and metrics["episodes/curved_hard"] == 1
        assert (
            metrics["success_low/straight_easy"]
            <= metrics["success/straight_easy"]
            <= metrics["success_high/straight_easy"]
        )
        assert child.data.tags["input.episodes"].startswith(f"{episodes} sha256:")
        assert child.data.params["world.agent.allow_sliding"] == "True"
        recorded = artifacts(client, child.info.run_id, "recordings")
        failures = child.data.metrics["success/all"] < 1.0
        assert len(recorded) == (1 if failures else 0), "the first failed episode's recording, at most one"
    # A rerun of the finished sweep resumes the same runs.
    run_sweep(WorldConfig(), NRNSAgentSpec(), rows, config, out, workers=1, progress=False, tracking=tracking)
    assert len(runs_of(uri)[1]) == 3
    assert (out / RUN_FILE).is_file() and (out / "all_oracle" / RUN_FILE).is_file()


def test_tracking_off_leaves_no_store(tmp_path, monkeypatch):
    store = tmp_path / "mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{store}")
    out = tmp_path / "episodes"
    assert cli(["eval", "episodes", "--episodes.scenes=1", "--episodes.per_setting=1", f"--out={out}"]) == 0, (
        "not a tracked command"
    )
    from nrns.tracking import tracked

    with tracked(TrackingConfig(enabled=False), tmp_path / "x", "x", "x") as run:
        assert run is None
        with tracked(TrackingConfig(), tmp_path / "y", "y", "y") as inner:
            assert inner is None, "a command inside one whose tracking is off is off too"
    assert not store.exists()
