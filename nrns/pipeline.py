"""`nrns reproduce`: the whole study in one resumable command.

Each stage is the `nrns` command a user would run by hand (printed before it runs): passive
videos of train and val scenes, encoder pretraining, graphs, G_T, G_D and the BC baselines
(ResNet + GRU and ResNet + Metric Map, or those chosen), test episodes, a sweep (Table 3's,
with the last-mile and random-frontier rows, or Tables 1/2's), the BC evaluations, and the learned
agent of other studies on this study's episodes (Table 4: train on one world family, test on
another). ``OUT/stages.jsonl`` journals every finished stage with its command line; a rerun
skips those whose command line is the same, and a stage whose command changed runs again
(the folders it writes refuse settings other than their own, so nothing finished is
overwritten silently). At the end ``OUT/results.md`` and ``OUT/results.csv`` hold every row,
in the layout of `nrns sweep`'s.
"""

from __future__ import annotations

import json
import shlex
import time
from dataclasses import dataclass, field
from pathlib import Path

from nrns.errors import InputError, RunFolderError
from nrns.models.encoder_config import RUNTIMES
from nrns.tracking import TrackingConfig, command_line, config_params, tracked

CONF = Path(__file__).resolve().parent.parent / "conf"  # the repository's configs


def _conf(*parts: str) -> str:
    """A config file of the repository, relative to the working folder when inside it (so
    that a stage's command line, which says whether it is done, survives a moved clone)."""
    path = CONF.joinpath(*parts)
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


STAGES = "stages.jsonl"
ALL_SEEDS = "all_seeds"  # the tables over every episode seed of a study
SEED_FOLDER = "seed"  # OUT/seed<N>/: the episodes of seed N and their evaluations
MODULES = ("encoder", "target", "distance")  # the learned agent's trained networks
BC_MODELS = {"bc": "BC w/ ResNet + GRU", "bc_map": "BC w/ ResNet + Metric Map"}  # configs and table rows


@dataclass(frozen=True)
class StudyVideos:
    """Passive videos of the study.

    Args:
        family: the world family (``apartment``, like Gibson; ``home``, like Matterport3D).
        frame_height: camera rows (the paper: 480).
        frame_width: camera columns (the paper: 640).
        scenes: training scenes.
        videos_per_scene: videos per training scene.
        val_scenes: held-out validation scenes.
        val_videos_per_scene: videos per validation scene.
        noise: actuation and pose-sensor noise (conf/sim/noisy.yaml) in the videos and in
            every evaluation: the paper's "w/ noise".
    """

    family: str = "apartment"
    frame_height: int = 120
    frame_width: int = 160
    scenes: int = 20
    videos_per_scene: int = 10
    val_scenes: int = 5
    val_videos_per_scene: int = 8
    noise: bool = False

    def world_args(self) -> list[str]:
        """The world options of every stage: the family's config, noise, camera size."""
        noise = ["--config", _conf("sim", "noisy.yaml")] if self.noise else []
        size = ["--world.camera.height", str(self.frame_height), "--world.camera.width", str(self.frame_width)]
        return ["--config", _conf("sim", f"{self.family}.yaml"), *noise, *size]


@dataclass(frozen=True)
class EncoderFinetune:
    """FixRes: the pretrained encoder trained on at the size the agent runs it at, from the
    pretraining's last epoch (its weights and projection head; a fit of its own, whose best
    epoch is exported).

    Args:
        epochs: training epochs at this size.
        input_height: encoder input rows, the agent's, the graphs' and BC's.
        input_width: encoder input columns.
    """

    epochs: int = 1
    input_height: int = 96
    input_width: int = 128


@dataclass(frozen=True)
class StudyEncoder:
    """Self-supervised encoder pretraining.

    Args:
        epochs: training epochs.
        input_height: encoder input rows.
        input_width: encoder input columns.
        batch_size: pairs per batch.
        finetune: None: the pretrained encoder is the agent's, at its input size; or FixRes
            epochs at a larger size (pretraining in ``train/encoder_pretrain/``, the agent's
            encoder in ``train/encoder/`` either way).
        stop_similarities: per sweep row, the likeness with the goal image its stop needs
            with this encoder (`nrns sweep --stop_similarities`); None keeps the rows' own,
            chosen for the 48x64 encoder. The number belongs to the encoder: `nrns eval
            place-recognition` prints what share of near and far views each passes.
    """

    epochs: int = 5
    input_height: int = 48
    input_width: int = 64
    batch_size: int = 64
    finetune: EncoderFinetune | None = None
    stop_similarities: dict[str, float] | None = None

    @property
    def agent_size(self) -> tuple[int, int]:
        """The input rows and columns of the encoder the agent, graphs and BC run."""
        if self.finetune is None:
            return self.input_height, self.input_width
        return self.finetune.input_height, self.finetune.input_width


@dataclass(frozen=True)
class StudyTraining:
    """One network's training.

    Args:
        epochs: training epochs (the best by the module's metric is exported).
        samples_per_scene: training samples drawn per scene.
    """

    epochs: int = 10
    samples_per_scene: int = 1000


@dataclass(frozen=True)
class StudyBaselines(StudyTraining):
    """The BC baselines and their training, the same for each.

    Args:
        epochs: training epochs (the best by validation accuracy is exported).
        samples_per_scene: segments drawn per video.
        models: which baselines run: ``bc`` (BC w/ ResNet + GRU), ``bc_map`` (BC w/ ResNet +
            Metric Map).
    """

    epochs: int = 10
    samples_per_scene: int = 50
    models: tuple[str, ...] = tuple(BC_MODELS)

    def __post_init__(self) -> None:
        if not self.models or not set(self.models) <= set(BC_MODELS):
            raise ValueError(f"bc.models {list(self.models)}: expected one or more of {list(BC_MODELS)}")


@dataclass(frozen=True)
class StudyEpisodes:
    """Test episodes.

    Args:
        scenes: test scenes.
        per_setting: episodes per path type and difficulty.
        seed: another seed draws other starts and goals in the same scenes.
    """

    scenes: int = 50
    per_setting: int = 100
    seed: int = 0


@dataclass(frozen=True)
class StudyEvaluation:
    """The evaluation of every row.

    Args:
        max_steps: the episode step limit (the paper's 500).
        workers: worker processes; None uses every core.
        record: which episodes become Rerun recordings: all, failures or none.
        rows: the sweep's rows: None for Table 3's (conf/sweep/ablation.yaml), or a config
            under conf/sweep/ whose rows replace them (``table1``: Tables 1/2's learned agent
            and random frontier).
        transfer: folders of other studies whose learned agent (encoder, at the input size
            it was trained at last, G_T, G_D) also runs on this study's episodes, one row each
            (Table 4).
        encoder_runtime: what runs the agents' encoder (`AgentEncoderConfig.runtime`);
            ``onnx-int8`` calibrates on the train videos' frames.
    """

    max_steps: int = 500
    workers: int | None = None
    record: str = "failures"
    rows: str | None = None
    transfer: tuple[Path, ...] = ()
    encoder_runtime: str = "onnx"

    def __post_init__(self) -> None:
        if self.encoder_runtime not in RUNTIMES:
            raise ValueError(f"evaluation.encoder_runtime {self.encoder_runtime!r}: expected one of {list(RUNTIMES)}")
        if self.rows is not None and not (CONF / "sweep" / f"{self.rows}.yaml").is_file():
            names = sorted(p.stem for p in (CONF / "sweep").glob("*.yaml"))
            raise ValueError(f"evaluation.rows {self.rows!r} is not a config of conf/sweep/: expected one of {names}")
        names = [Path(other).name for other in self.transfer]
        if len(set(names)) < len(names):
            raise ValueError(f"evaluation.transfer {list(map(str, self.transfer))}: two studies of one folder name")


@dataclass
class Stage:
    """One `nrns` command of the study; ``needs`` are files from outside the study (another
    study's checkpoints): until they exist the stage waits, and the rest runs without it."""

    name: str
    argv: list[str] = field(default_factory=list)
    needs: tuple[Path, ...] = ()

    @property
    def command(self) -> str:
        return "nrns " + shlex.join(self.argv)


def seed_stage(name: str, seed: int) -> str:
    """The name of a stage of episode seed ``seed``'s ("sweep seed1"): each seed's stages are
    journaled apart, so switching seeds and back redoes none of them."""
    return f"{name} {SEED_FOLDER}{seed}"


def _encoder_size(height: int, width: int) -> list[str]:
    """The encoder's input size as command-line options."""
    return ["--encoder.input_height", str(height), "--encoder.input_width", str(width)]


def _under(prefix: str, options: list[str]) -> list[str]:
    """Command-line options moved under ``prefix``: ``--encoder.x`` -> ``--agent.encoder.x``."""
    return [f"--{prefix}.{option[2:]}" if option.startswith("--") else option for option in options]


def study_stages(
    videos: StudyVideos,
    encoder: StudyEncoder,
    target: StudyTraining,
    distance: StudyTraining,
    bc: StudyBaselines | None,
    episodes: StudyEpisodes,
    evaluation: StudyEvaluation,
    out: Path,
    encoder_key: str,
) -> list[Stage]:
    """The study's commands, in order; ``encoder_key`` names the graph folder of the
    pretrained encoder (known once it is trained); ``bc`` None leaves out the BC baselines.
    Episodes and evaluations of episode seed N go to ``OUT/seed<N>/``."""
    out = Path(out)
    baselines = [model for model in BC_MODELS if bc is not None and model in bc.models]
    data, train, tested = out / "data", out / "train", out / f"{SEED_FOLDER}{episodes.seed}"
    family = videos.world_args()
    videos_config = _conf("data", "apartment_videos.yaml")
    size = _encoder_size(*encoder.agent_size)
    checkpoint = ["--encoder.checkpoint", str(train / "encoder" / "checkpoints" / "network.pt"), *size]
    graphs = {split: data / split / "graphs" / encoder_key for split in ("train", "val")}
    quiet = ["--trainer.enable_progress_bar", "false"]
    rows = ["--config", _conf("sweep", f"{evaluation.rows}.yaml")] if evaluation.rows else []
    likeness = ["--stop_similarities", json.dumps(encoder.stop_similarities)] if encoder.stop_similarities else []
    runtime = ["--encoder.runtime", evaluation.encoder_runtime]
    if evaluation.encoder_runtime == "onnx-int8":
        runtime += ["--encoder.calibration", str(data / "train")]
    runtime = _under("agent", runtime)

    def fit(model: str, settings: StudyTraining, data_args: list[str], folder: str = "", name: str = "") -> Stage:
        """`nrns train fit` of conf/train/<model>.yaml into ``train/<folder or model>``."""
        return Stage(
            name or f"train {model}",
            [
                "train",
                "fit",
                "--config",
                _conf("train", f"{model}.yaml"),
                *data_args,
                "--trainer.max_epochs",
                str(settings.epochs),
                "--trainer.default_root_dir",
                str(train / (folder or model)),
                *quiet,
            ],
        )

    def frame_pairs(input_height: int, input_width: int) -> list[str]:
        """The encoder's data and input size."""
        return [
            "--data.init_args.train_dataset",
            str(data / "train"),
            "--data.init_args.val_dataset",
            str(data / "val"),
            "--model.init_args.network.init_args.input_height",
            str(input_height),
            "--model.init_args.network.init_args.input_width",
            str(input_width),
            "--data.init_args.batch_size",
            str(encoder.batch_size),
        ]

    pretraining = frame_pairs(encoder.input_height, encoder.input_width)
    if encoder.finetune is None:
        encoder_stages = [fit("encoder", StudyTraining(encoder.epochs), pretraining)]
    else:
        pretrained = train / "encoder_pretrain" / "checkpoints" / "last.ckpt"
        encoder_stages = [
            fit("encoder", StudyTraining(encoder.epochs), pretraining, "encoder_pretrain", "pretrain encoder"),
            fit(
                "encoder",
                StudyTraining(encoder.finetune.epochs),
                [*frame_pairs(*encoder.agent_size), "--model.init_args.init_checkpoint", str(pretrained)],
            ),
        ]

    def behaviour_data(settings: StudyTraining) -> list[str]:
        return [
            "--data.init_args.train_dataset",
            str(data / "train"),
            "--data.init_args.val_dataset",
            str(data / "val"),
            "--data.init_args.sequences_per_video",
            str(settings.samples_per_scene),
            *_under("data.init_args", checkpoint),
        ]

    graph_data = [
        "--data.init_args.train_graphs",
        str(graphs["train"]),
        "--data.init_args.val_graphs",
        str(graphs["val"]),
    ]
    episode_file = tested / "episodes" / "episodes.json.gz"

    def agent_args(study: Path, encoder_size: list[str]) -> list[str]:
        """The learned agent of ``study``: its encoder (input size ``encoder_size``), G_T and G_D."""
        modules = [
            (f"--agent.{m}.checkpoint", str(study / "train" / m / "checkpoints" / "network.pt")) for m in MODULES
        ]
        return [*(part for pair in modules for part in pair), *_under("agent", encoder_size)]

    def trained_size(study: Path) -> list[str]:
        """The input size ``study``'s encoder was trained at last (its network.pt says),
        this study's until it exists (its stage waits for it)."""
        from nrns.models.checkpoints import read_checkpoint

        exported = study / "train" / "encoder" / "checkpoints" / "network.pt"
        description = read_checkpoint(exported, "evaluation.transfer")[0] if exported.is_file() else None
        if description is None:  # not yet trained, or a bare state dict that does not say
            return size
        return _encoder_size(description["init_args"]["input_height"], description["init_args"]["input_width"])

    run_args = [
        "--evaluation.episodes",
        str(episode_file),
        "--evaluation.max_steps",
        str(evaluation.max_steps),
        "--evaluation.per_setting",
        str(episodes.per_setting),
        "--record",
        evaluation.record,
        *(["--workers", str(evaluation.workers)] if evaluation.workers else []),
    ]
    return [
        Stage(
            "videos train",
            ["data", "videos", "--config", videos_config, *family, "--videos.scenes", str(videos.scenes)]
            + ["--videos.videos_per_scene", str(videos.videos_per_scene), "--out", str(data / "train")],
        ),
        Stage(
            "videos val",
            ["data", "videos", "--config", videos_config, *family, "--videos.split", "val"]
            + ["--videos.scenes", str(videos.val_scenes), "--videos.videos_per_scene", str(videos.val_videos_per_scene)]
            + ["--out", str(data / "val")],
        ),
        *encoder_stages,
        Stage("graphs train", ["data", "graphs", "--dataset", str(data / "train"), *checkpoint]),
        Stage("graphs val", ["data", "graphs", "--dataset", str(data / "val"), *checkpoint]),
        fit("target", target, [*graph_data, "--data.init_args.samples_per_scene", str(target.samples_per_scene)]),
        fit("distance", distance, [*graph_data, "--data.init_args.samples_per_scene", str(distance.samples_per_scene)]),
        *(fit(model, bc, behaviour_data(bc)) for model in baselines),
        Stage(
            seed_stage("episodes", episodes.seed),
            ["eval", "episodes", "--config", _conf("eval", "apartment_episodes.yaml"), *family]
            + ["--episodes.scenes", str(episodes.scenes), "--episodes.per_setting", str(episodes.per_setting)]
            + ["--episodes.seed", str(episodes.seed), "--out", str(tested / "episodes")],
        ),
        Stage(
            seed_stage("sweep", episodes.seed),
            [
                "sweep",
                "--config",
                _conf("sweep", "ablation.yaml"),
                *rows,
                *family,
                *likeness,
                *agent_args(out, size),
                *runtime,
                *run_args,
            ]
            + ["--out", str(tested / "sweep")],
        ),
        *(
            Stage(
                seed_stage(f"{model} evaluation", episodes.seed),
                ["eval", "run", "--config", _conf("eval", f"{model}.yaml"), *family]
                + ["--agent.checkpoint", str(train / model / "checkpoints" / "network.pt")]
                + _under("agent", checkpoint)
                + [*runtime, *run_args, "--out", str(tested / model)],
            )
            for model in baselines
        ),
        *(
            Stage(
                seed_stage(f"transfer {Path(other).name}", episodes.seed),
                [
                    "eval",
                    "run",
                    "--config",
                    _conf("eval", "nrns.yaml"),
                    *family,
                    *agent_args(Path(other), trained_size(Path(other))),
                ]
                + [*runtime, *run_args, "--out", str(tested / "transfer" / Path(other).name)],
                needs=tuple(Path(other) / "train" / m / "checkpoints" / "network.pt" for m in MODULES),
            )
            for other in evaluation.transfer
        ),
    ]


def transfer_row(other: Path) -> str:
    """The table's name of the learned agent of study ``other``."""
    return f"all learned, modules of {Path(other).name}"


def _parse_stage(path: Path, number: int, line: str) -> dict:
    try:
        record = json.loads(line)
    except json.JSONDecodeError as error:
        raise RunFolderError(f"{path}: line {number} is not JSON ({error.msg})") from error
    if not isinstance(record, dict) or not isinstance(record.get("stage"), str):
        raise RunFolderError(f"{path}: line {number} is not a stage record")
    return record


def run_stages(stages: list[Stage], journal: Path, run) -> list[dict]:
    """Run every stage not journaled with its command line (``run(argv)`` returns an exit
    status); stop at the first that fails. Returns the journal's records."""
    from nrns.journal import read_journal, run_journaled

    done = {r["stage"]: r for r in read_journal(journal, _parse_stage)}
    pending = [s for s in stages if done.get(s.name, {}).get("command") != s.command]
    for stage in stages:
        if stage not in pending:
            print(f"[done] {stage.command}", flush=True)

    def waits(stage: Stage) -> bool:
        missing = [str(path) for path in stage.needs if not path.is_file()]
        if missing:
            print(f"[wait] {stage.command}: needs {', '.join(missing)}; rerun once they exist", flush=True)
        return bool(missing)

    def work(stage: Stage) -> dict:
        print(f"[run] {stage.command}", flush=True)
        start = time.time()
        status = run(stage.argv)
        if status:
            raise StageError(
                f"{journal.parent}: stage '{stage.name}' failed with exit status {status}: {stage.command}"
            )
        return {"stage": stage.name, "command": stage.command, "seconds": round(time.time() - start, 1)}

    for stage in pending:
        if not waits(stage):
            run_journaled(journal, [stage], work, workers=1)
    return read_journal(journal, _parse_stage)


class StageError(InputError):
    """A stage's command failed; the stages before it stay done."""


def study_journals(stages: list[Stage], seed: int) -> dict[str, Path]:
    """Each table row's results journal, relative to a seed folder (``OUT/seed<N>/``): the
    sweep's rows, the BC baselines and the other studies' agents (Table 4), in that order;
    ``stages`` are those of episode seed ``seed``."""
    from nrns.config import parse_command
    from nrns.eval.commands import sweep
    from nrns.eval.runner import RESULTS

    sweep_argv = next(stage.argv for stage in stages if stage.name == seed_stage("sweep", seed))
    rows = parse_command("nrns sweep", sweep, sweep_argv[1:]).kwargs["rows"]
    journals = {row.name: Path("sweep") / row.slug / RESULTS for row in rows}
    names = {stage.name for stage in stages}
    evaluated = {model: seed_stage(f"{model} evaluation", seed) in names for model in BC_MODELS}
    journals |= {row: Path(model) / RESULTS for model, row in BC_MODELS.items() if evaluated[model]}
    for stage in (stage for stage in stages if stage.name.startswith("transfer ")):
        folder = Path(stage.argv[stage.argv.index("--out") + 1])  # named as the other study
        journals[transfer_row(folder)] = Path("transfer") / folder.name / RESULTS
    return journals


def write_study_tables(out: Path, stages: list[Stage], episodes: StudyEpisodes) -> None:
    """``OUT/results.md`` and ``OUT/results.csv`` (and the same in ``OUT/seed<N>/``): every
    row whose evaluation has begun (an other study's agent waits for its training), from
    their per-episode records. Once more than one episode seed has been run,
    ``OUT/all_seeds/`` holds the same tables over the episodes of every seed."""
    from nrns.eval.runner import finished_records
    from nrns.eval.sweep import SweepRow, write_sweep_tables

    out = Path(out)
    journals = study_journals(stages, episodes.seed)
    settings = [f"{stage.name}: `{stage.command}`" for stage in stages]

    def write(folders: list[Path], tables: list[Path], lines: list[str]) -> None:
        names = [name for name, journal in journals.items() if any((f / journal).is_file() for f in folders)]
        records = {name: [r for f in folders for r in finished_records(f / journals[name]).values()] for name in names}
        for table in tables:
            write_sweep_tables(table, [SweepRow(name) for name in names], records, lines)

    tested = out / f"{SEED_FOLDER}{episodes.seed}"
    write([tested], [tested, out], settings)
    numbered = [(f.name[len(SEED_FOLDER) :], f) for f in out.glob(f"{SEED_FOLDER}*") if f.is_dir()]
    seeds = [f for _, f in sorted((int(n), f) for n, f in numbered if n.isdigit())]
    if len(seeds) > 1:
        pooled = f"episodes of every seed run, pooled: {', '.join(f.name for f in seeds)}"
        (out / ALL_SEEDS).mkdir(exist_ok=True)
        write(seeds, [out / ALL_SEEDS], [pooled, *settings])


def reproduce(
    videos: StudyVideos = StudyVideos(),
    encoder: StudyEncoder = StudyEncoder(),
    target: StudyTraining = StudyTraining(epochs=30, samples_per_scene=10000),
    distance: StudyTraining = StudyTraining(epochs=10, samples_per_scene=1000),
    bc: StudyBaselines | None = StudyBaselines(),
    episodes: StudyEpisodes = StudyEpisodes(),
    evaluation: StudyEvaluation = StudyEvaluation(),
    out: Path = Path("runs/reproduce"),
    tracking: TrackingConfig = TrackingConfig(),
) -> None:
    """Run the whole study (videos, encoder, graphs, G_T, G_D, the BC baselines, episodes,
    the sweep, the BC evaluations, other studies' agents) and write OUT/results.md and
    OUT/results.csv (resumable: rerun to finish; finished stages are not redone).

    Args:
        videos: passive videos of train and val scenes.
        encoder: the encoder's pretraining.
        target: G_T's training (samples: pairs per scene).
        distance: G_D's training (samples: sub-graphs per scene).
        bc: the BC baselines and their training; null leaves them out (a "w/ noise"
            study, whose tables have only NRNS).
        episodes: test episodes (another seed: other starts and goals, in OUT/seed<N>/).
        evaluation: step limit, workers and recordings of every evaluation.
        out: the study's folder.
        tracking: the MLflow runs: the study's, with the runs of its training and
            evaluation stages as children, and each stage's seconds as its metrics.
    """
    from nrns.cli import main
    from nrns.models.encoder_config import EncoderConfig, encoder_key

    out = Path(out)
    parts = (videos, encoder, target, distance, bc, episodes, evaluation, out)
    params = config_params((out / "config.yaml").read_text()) if (out / "config.yaml").is_file() else {}
    with tracked(tracking, out, f"reproduce {out.name}", command_line(out), params=params) as run:
        first = study_stages(*parts, encoder_key="")
        trains_encoder = [stage.name for stage in first].index("train encoder")
        run_stages(first[: trains_encoder + 1], out / STAGES, main)  # the encoder's weights name the graphs
        height, width = encoder.agent_size
        trained = EncoderConfig(
            checkpoint=out / "train" / "encoder" / "checkpoints" / "network.pt", input_height=height, input_width=width
        )
        stages = study_stages(*parts, encoder_key=encoder_key(trained))
        done = run_stages(stages, out / STAGES, main)
        write_study_tables(out, stages, episodes)
        if run is not None:
            run.log_metrics({f"seconds/{r['stage']}": r["seconds"] for r in done})
            for name in ("config.yaml", "results.md", "results.csv", "results.png"):
                run.log_artifact(out / name)
    print((out / "results.md").read_text())


reproduce.output_folder = lambda kwargs: kwargs["out"]
