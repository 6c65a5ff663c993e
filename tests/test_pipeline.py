"""`nrns reproduce` end to end at a toy scale: every stage runs, the tables hold every row,
and a rerun redoes nothing."""

import csv
import json

from nrns.cli import main as cli
from nrns.pipeline import STAGES


def tracked_study(uri: str):
    """The study's MLflow run and the names of its children."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    runs = client.search_runs([e.experiment_id for e in client.search_experiments()])
    (study,) = [r for r in runs if r.info.run_name.startswith("reproduce")]
    children = {r.info.run_name for r in runs if r.data.tags.get("mlflow.parentRunId") == study.info.run_id}
    return study, children


TOY = [
    "--videos.frame_height=60",
    "--videos.frame_width=80",
    "--videos.scenes=1",
    "--videos.videos_per_scene=2",
    "--videos.val_scenes=1",
    "--videos.val_videos_per_scene=2",
    "--encoder.epochs=1",
    "--encoder.batch_size=8",
    "--target.epochs=1",
    "--target.samples_per_scene=50",
    "--distance.epochs=1",
    "--distance.samples_per_scene=20",
    "--bc.epochs=1",
    "--bc.samples_per_scene=4",
    "--episodes.scenes=1",
    "--episodes.per_setting=1",
    "--evaluation.max_steps=30",
    "--evaluation.workers=1",
    "--evaluation.record=none",
    "--evaluation.rows=table1",
]


def test_reproduce_runs_every_stage_once_and_writes_every_row(tmp_path, capsys):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    args = [
        *TOY,
        f"--out={tmp_path}",
        f"--tracking.uri={uri}",
        f"--evaluation.transfer=[{tmp_path}, {tmp_path / 'untrained'}]",
    ]
    assert cli(["reproduce", *args]) == 0
    assert "[wait] nrns eval run" in capsys.readouterr().out, "a study not yet trained waits, the rest runs"
    journal = (tmp_path / STAGES).read_text().splitlines()
    assert len(journal) == 14
    table = list(csv.DictReader((tmp_path / "results.csv").open()))
    agents = {row["agent"] for row in table}
    bc = {"BC w/ ResNet + GRU", "BC w/ ResNet + Metric Map"}
    assert agents >= {"all learned", "random frontier", *bc} and "all oracle" not in agents, "Tables 1/2's rows"
    assert f"all learned, modules of {tmp_path.name}" in agents, "a study's agent on this study's episodes (Table 4)"
    assert (tmp_path / "seed0" / "results.md").read_text() == (tmp_path / "results.md").read_text()
    exported = json.loads((tmp_path / "train" / "target" / "checkpoints" / "network.json").read_text())
    assert exported["monitor"] == "val/selection", "G_T's epoch is chosen by AUC among those meeting the FPR"
    study, children = tracked_study(uri)
    assert {"train encoder", "train target", "train distance", "train bc", "train bc_map", "sweep sweep"} <= children
    assert {"eval bc", "eval bc_map", f"eval {tmp_path.name}"} <= children
    assert study.data.metrics["seconds/train target"] > 0
    assert cli(["reproduce", *args]) == 0
    assert tracked_study(uri)[1] == children, "the rerun continues the study's run and redoes no stage"
    printed = capsys.readouterr().out
    assert "[run]" not in printed and "[done] nrns sweep" in printed
    assert (tmp_path / STAGES).read_text().splitlines() == journal
