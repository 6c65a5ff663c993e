"""`nrns reproduce` end to end at a toy scale: every stage runs, the tables hold every row,
and a rerun redoes nothing."""

import csv
import json
from pathlib import Path

import pytest
import yaml

from nrns.cli import main as cli
from nrns.models.checkpoints import read_checkpoint
from nrns.pipeline import (
    ALL_SEEDS,
    STAGES,
    EncoderFinetune,
    StudyBaselines,
    StudyEncoder,
    StudyEpisodes,
    StudyEvaluation,
    StudyTraining,
    StudyVideos,
    run_stages,
    study_journals,
    study_stages,
    write_study_tables,
)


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
    "--encoder.finetune.epochs=1",  # FixRes: one epoch more at the agent's size
    "--encoder.finetune.input_height=56",
    "--encoder.finetune.input_width=72",
    '--encoder.stop_similarities={"all learned": 0.97}',  # its own likeness for a row of table1's
    "--target.epochs=1",
    "--target.samples_per_scene=50",
    "--distance.epochs=1",
    "--distance.samples_per_scene=20",
    "--bc.epochs=1",
    "--bc.samples_per_scene=4",
    "--episodes.scenes=1",
    "--episodes.per_setting=1",
    "--evaluation.max_steps=12",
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
        f"--evaluation.transfer=[{tmp_path / 'other'}, {tmp_path / 'untrained'}]",
    ]
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "train").symlink_to(tmp_path / "train")  # another study, trained as this one is
    assert cli(["reproduce", *args]) == 0
    assert "[wait] nrns eval run" in capsys.readouterr().out, "a study not yet trained waits, the rest runs"
    journal = (tmp_path / STAGES).read_text().splitlines()
    assert len(journal) == 15
    table = list(csv.DictReader((tmp_path / "results.csv").open()))
    agents = {row["agent"] for row in table}
    bc = {"BC w/ ResNet + GRU", "BC w/ ResNet + Metric Map"}
    assert agents >= {"all learned", "random frontier", *bc} and "all oracle" not in agents, "Tables 1/2's rows"
    assert "all learned, modules of other" in agents, "a study's agent on this study's episodes (Table 4)"
    swept = yaml.safe_load((tmp_path / "seed0" / "sweep" / "config.yaml").read_text())
    assert swept["stop_similarities"] == {"all learned": 0.97}
    transfer = (tmp_path / "seed0" / "transfer" / "other" / "config.yaml").read_text()
    assert str(tmp_path / "other" / "train" / "distance" / "checkpoints" / "network.pt") in transfer
    other_encoder = yaml.safe_load(transfer)["agent"]["init_args"]["encoder"]
    assert (other_encoder["input_height"], other_encoder["input_width"]) == (56, 72), "the size it was trained at"
    assert (tmp_path / "seed0" / "results.md").read_text() == (tmp_path / "results.md").read_text()
    exported = json.loads((tmp_path / "train" / "target" / "checkpoints" / "network.json").read_text())
    assert exported["monitor"] == "val/selection", "G_T's epoch is chosen by AUC among those meeting the FPR"
    finetuned = read_checkpoint(tmp_path / "train" / "encoder" / "checkpoints" / "network.pt", "encoder")[0]
    assert finetuned["init_args"] == {"input_height": 56, "input_width": 72}, "the agent's encoder: FixRes's"
    assert list((tmp_path / "data" / "train" / "graphs").glob("*-56x72")), "graphs of the fine-tuned encoder"
    study, children = tracked_study(uri)
    assert {
        "train encoder_pretrain",
        "train encoder",
        "train target",
        "train distance",
        "train bc",
        "train bc_map",
        "sweep sweep",
    } <= children
    assert {"eval bc", "eval bc_map", "eval other"} <= children
    assert study.data.metrics["seconds/train target"] > 0
    assert cli(["reproduce", *args]) == 0
    assert tracked_study(uri)[1] == children, "the rerun continues the study's run and redoes no stage"
    printed = capsys.readouterr().out
    assert "[run]" not in printed and "[done] nrns sweep" in printed
    assert (tmp_path / STAGES).read_text().splitlines() == journal


def default_stages(out, videos=StudyVideos(), evaluation=StudyEvaluation(), bc=StudyBaselines(), seed=0):
    """The study's stages with the default training settings (the encoder's key "k")."""
    parts = (StudyEncoder(), StudyTraining(), StudyTraining(), bc, StudyEpisodes(seed=seed), evaluation)
    return study_stages(videos, *parts, out=out, encoder_key="k")


def test_switching_episode_seeds_and_back_redoes_no_stage(tmp_path):
    ran: list[str] = []

    def run(argv: list[str]) -> int:
        ran.append(" ".join(argv[:2]))
        return 0

    for seed in (0, 1):
        run_stages(default_stages(tmp_path, seed=seed), tmp_path / STAGES, run)
    assert ran.count("eval episodes") == 2 and ran.count("data videos") == 2, "the shared stages once, each seed's once"
    ran.clear()
    journaled = run_stages(default_stages(tmp_path, seed=0), tmp_path / STAGES, run)
    assert ran == [], "seed 0's episodes and sweep are journaled apart from seed 1's"
    assert {"episodes seed0", "sweep seed1", "bc evaluation seed1"} <= {r["stage"] for r in journaled}


def test_study_commands_of_the_other_tables(tmp_path):
    def commands(videos: StudyVideos, evaluation: StudyEvaluation, bc=StudyBaselines()) -> dict[str, str]:
        return {s.name: s.command for s in default_stages(tmp_path, videos, evaluation, bc)}

    table3 = commands(StudyVideos(), StudyEvaluation())
    assert "conf/sweep/ablation.yaml" in table3["sweep seed0"] and "table1" not in table3["sweep seed0"]
    tested = ("episodes seed0", "sweep seed0", "bc evaluation seed0")
    assert all("conf/sim/apartment.yaml" in table3[s] for s in ("videos train", *tested))
    noisy_home = commands(StudyVideos(family="home", noise=True), StudyEvaluation(rows="table1"))
    for stage in ("videos train", "videos val", *tested, "bc_map evaluation seed0"):
        assert "conf/sim/home.yaml --config conf/sim/noisy.yaml" in noisy_home[stage], stage
    assert "conf/sweep/ablation.yaml --config conf/sweep/table1.yaml" in noisy_home["sweep seed0"]
    without_bc = commands(StudyVideos(noise=True), StudyEvaluation(rows="table1"), bc=None)
    assert not [s for s in without_bc if "bc" in s], "bc: null trains and runs no BC baseline"
    baselines = {"train bc", "train bc_map", "bc evaluation seed0", "bc_map evaluation seed0"}
    assert set(noisy_home) - set(without_bc) == baselines
    gru_only = commands(StudyVideos(), StudyEvaluation(), bc=StudyBaselines(models=("bc",)))
    assert set(table3) - set(gru_only) == {"train bc_map", "bc_map evaluation seed0"}, "bc.models: the baselines chosen"
    with pytest.raises(ValueError, match=r"bc.models \['bc', 'gru'\]: expected one or more of \['bc', 'bc_map'\]"):
        StudyBaselines(models=("bc", "gru"))
    with pytest.raises(ValueError, match=r"evaluation.rows 'tabel1' is not a config of conf/sweep/"):
        StudyEvaluation(rows="tabel1")
    int8 = commands(StudyVideos(), StudyEvaluation(encoder_runtime="onnx-int8"))
    calibrated = f"--agent.encoder.runtime onnx-int8 --agent.encoder.calibration {tmp_path}/data/train"
    assert all(calibrated in int8[s] for s in ("sweep seed0", "bc evaluation seed0")), "every agent on the int8 trunk"
    assert "--agent.encoder.runtime onnx " in table3["sweep seed0"] and "calibration" not in table3["sweep seed0"]
    with pytest.raises(ValueError, match=r"evaluation.encoder_runtime 'int8': expected one of"):
        StudyEvaluation(encoder_runtime="int8")


def test_fixres_pretrains_at_one_size_and_runs_everything_after_at_the_other(tmp_path):
    encoder = StudyEncoder(5, 48, 64, finetune=EncoderFinetune(1, 96, 128), stop_similarities={"all learned": 0.97})
    parts = (encoder, StudyTraining(), StudyTraining(), StudyBaselines(models=("bc",)), StudyEpisodes())
    stages = study_stages(StudyVideos(), *parts, StudyEvaluation(), out=tmp_path, encoder_key="k")
    names = [stage.name for stage in stages]
    assert names.index("pretrain encoder") + 1 == names.index("train encoder") < names.index("graphs train")
    commands = {stage.name: stage.command for stage in stages}
    pretrain, finetune = commands["pretrain encoder"], commands["train encoder"]
    assert f"--trainer.default_root_dir {tmp_path}/train/encoder_pretrain " in pretrain
    assert "init_args.input_height 48 " in pretrain and "--trainer.max_epochs 5 " in pretrain
    start = f"--model.init_args.init_checkpoint {tmp_path}/train/encoder_pretrain/checkpoints/last.ckpt"
    assert start in finetune and "--ckpt_path" not in finetune, "a fit of its own from those weights, no resume"
    assert "init_args.input_height 96 " in finetune and "--trainer.max_epochs 1 " in finetune
    assert f"--trainer.default_root_dir {tmp_path}/train/encoder " in finetune, "the agent's encoder where it always is"
    for name in ("graphs train", "graphs val", "train bc", "sweep seed0", "bc evaluation seed0"):
        assert f"{tmp_path}/train/encoder/checkpoints/network.pt" in commands[name], name
        assert "input_height 96 " in commands[name] and "input_width 128" in commands[name], name
        assert "input_height 48" not in commands[name], name
    assert """--stop_similarities '{"all learned": 0.97}'""" in commands["sweep seed0"], "the encoder's own likeness"


def test_study_tables_pool_the_episode_seeds_run(tmp_path):
    from nrns.eval.runner import RESULTS

    def stages(seed: int):
        return default_stages(tmp_path, bc=StudyBaselines(models=("bc",)), seed=seed)

    def journal(seed: int, path, successes: list[int]) -> None:
        metrics = {"success": 0.0, "spl": 0.0, "habitat_success": 0.0, "habitat_spl": 0.0, "steps": 9.0}
        lines = [
            json.dumps(
                {"episode_id": f"scene_ep{i:04d}", "path_type": "straight", "difficulty": "easy"}
                | {"metrics": metrics | {"success": float(s), "spl": 0.5 * s}}
            )
            for i, s in enumerate(successes)
        ]
        (tmp_path / f"seed{seed}" / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / f"seed{seed}" / path).write_text("\n".join(lines) + "\n")

    journals = study_journals(stages(0), 0)
    assert list(journals)[-1] == "BC w/ ResNet + GRU" and journals["all learned"] == Path("sweep/all_learned") / RESULTS
    for path in journals.values():
        journal(0, path, [1, 1])
    write_study_tables(tmp_path, stages(0), StudyEpisodes(seed=0))
    assert not (tmp_path / ALL_SEEDS).exists(), "one seed: nothing to pool"
    for path in journals.values():
        journal(1, path, [0, 0, 1])  # the same episode ids as seed 0's: other episodes all the same
    write_study_tables(tmp_path, stages(1), StudyEpisodes(seed=1))

    def cell(folder, agent: str) -> tuple[str, str]:
        rows = csv.DictReader((folder / "results.csv").open())
        (row,) = [r for r in rows if r["agent"] == agent and (r["path_type"], r["difficulty"]) == ("straight", "easy")]
        return row["episodes"], row["success"]

    assert cell(tmp_path, "all learned") == ("3", "0.333333"), "OUT/results.csv: the seed just run"
    assert cell(tmp_path / "seed0", "all learned") == ("2", "1.0")
    assert cell(tmp_path / ALL_SEEDS, "all learned") == ("5", "0.6"), "every seed's episodes, pooled"
    assert cell(tmp_path / ALL_SEEDS, "BC w/ ResNet + GRU") == ("5", "0.6")
    assert "pooled: seed0, seed1" in (tmp_path / ALL_SEEDS / "results.md").read_text()
