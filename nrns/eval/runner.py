"""The evaluation runner: an agent over an episode file, resumable, in worker processes.

Each finished episode is one JSON line in ``OUT/episodes.jsonl`` (metrics, settings, seed,
timings), flushed as it lands; a rerun skips the episodes already there, so a killed
evaluation resumes and ends with the same results. ``OUT/evaluation.json`` remembers what
changes results (world, agent, checkpoint and episode file checksums, step limit, seed): a
rerun with other settings is refused, never merged. Every input file (episodes,
checkpoints) is read before any worker starts. Every episode's randomness (noise, random
baselines) derives from the run seed and its id, so results do not depend on the worker
count. At the end ``results.md`` and ``results.csv`` give Success and SPL per path type x
difficulty in the layout of the paper's tables, with the settings above.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import sys
import time
import zlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Literal, Optional, Sequence, get_args

import numpy as np
from jsonargparse.typing import NonNegativeInt, PositiveInt

from nrns.agent.modules import GroundTruth
from nrns.agent.spec import AgentSpec
from nrns.data.shards import MANIFEST, sha256_file
from nrns.errors import RunFolderError
from nrns.eval.episodes import DIFFICULTIES, PATH_TYPES, Episode, load_episodes
from nrns.eval.metrics import EpisodeTrace, evaluate
from nrns.eval.stats import interval
from nrns.geometry import Pose2
from nrns.journal import Shard, read_journal, run_journaled
from nrns.models.checkpoints import file_version
from nrns.models.encoder_config import ONNX_RUNTIMES
from nrns.plots import plot_results
from nrns.runinfo import atomic_write_text, check_or_write_settings, check_settings
from nrns.sim.config import WorldConfig, world_settings
from nrns.sim.protocol import Action
from nrns.tracking import RUN_FILE, TrackingConfig, command_line, flatten, tracked

RESULTS = "episodes.jsonl"
SHARDS = "shards"
SETTINGS = "evaluation.json"


@dataclass
class EvalConfig:
    """What to evaluate on.

    Args:
        episodes: an episode file from `nrns eval episodes` (episodes.json.gz), the NRNS
            authors' test files (one, or their folder) or a Habitat PointNav/ImageNav file.
        max_steps: steps per episode (paper: 500).
        per_setting: evaluate only the first this many episodes of each setting; None: all.
        seed: run seed; each episode's seed derives from it and the episode id.
        lockstep: episodes of one scene run side by side, for agents that encode every new
            frame, with each round's new frames encoded in one batch (`run_lockstep`; the
            records are those of one at a time). It pays where most frames are new (BC w/
            ResNet + Metric Map: 1.30x; BC w/ ResNet + GRU, pressed against walls, 0.90x).
    """

    episodes: Path = Path("runs/episodes/apartment_test/episodes.json.gz")
    max_steps: PositiveInt = 500
    per_setting: Optional[PositiveInt] = None
    seed: NonNegativeInt = 0
    lockstep: PositiveInt = 1


def episode_seed(run_seed: int, episode_id: str) -> int:
    return zlib.crc32(f"{run_seed}:{episode_id}".encode())


RecordMode = Literal["all", "failures", "none"]
RECORD_MODES = get_args(RecordMode)
RECORDINGS = "recordings"


class EpisodeRun:
    """One episode, a step at a time: reset at the start pose, render the goal image, act
    until stop or ``max_steps`` (`run_episode` runs one to its end, `run_lockstep` several
    side by side). With ``record`` ``all`` (or ``failures``, for an episode that fails by
    the NRNS rule) it is also written to ``recordings/<episode_id>.rrd``, with ``settings``
    in its metadata. ``seconds`` counts the time spent on it alone."""

    def __init__(
        self,
        sim,
        spec: AgentSpec,
        world: WorldConfig,
        episode: Episode,
        seed: int,
        max_steps: int,
        record: RecordMode = "none",
        recordings: Path | None = None,
        settings: Sequence[str] = (),
    ):
        check_record(record, recordings)
        began = time.perf_counter()
        self.sim, self.episode, self.seed, self.max_steps, self.record = sim, episode, seed, max_steps, record
        self.observation = sim.reset(episode.scene_id, episode.start, seed=seed)
        goal_rgb, _ = sim.render(episode.goal)
        truth = GroundTruth(sim, episode.start, episode.goal) if spec.needs_truth else None
        self.agent = spec.make(world.camera, world.agent, truth=truth, seed=seed, max_steps=max_steps)
        self.agent.reset(goal_rgb)
        self.recorder = None
        if record != "none":
            from nrns.viz.episode import EpisodeRecorder, PendingRecording

            info = [
                f"scene: {episode.scene_id}",
                f"setting: {episode.path_type}, {episode.difficulty}",
                f"geodesic distance: {episode.geodesic_distance:.2f} m",
                f"start: {pose_text(episode.start)}",
                f"goal: {pose_text(episode.goal)}",
                f"seed: {seed}",
                *settings,
            ]
            path, navmap = Path(recordings) / f"{episode.episode_id}.rrd", sim.navigation_map()

            def make() -> EpisodeRecorder:
                return EpisodeRecorder(path, episode, navmap, goal_rgb, info)

            self.recorder = PendingRecording(make) if record == "failures" else make()
        self.positions, self.collisions, self.called_stop = [sim.true_pose.xy], 0, False
        self.done = max_steps == 0
        self.seconds = time.perf_counter() - began

    def advance(self) -> None:
        """One step: the agent acts on the observation, the simulator moves (or it stops)."""
        began = time.perf_counter()
        try:
            step = len(self.positions) - 1
            trace = self.agent.act(self.observation)
            if self.recorder is not None:
                self.recorder.step(step, self.observation, self.sim.true_pose, trace, self.collisions)
            if trace.action == Action.STOP:
                self.called_stop = self.done = True
                return
            self.observation = self.sim.step(trace.action)
            self.positions.append(self.sim.true_pose.xy)
            self.collisions += self.observation.collided
            self.done = step + 1 >= self.max_steps
        except BaseException:
            self.abandon()
            raise
        finally:
            self.seconds += time.perf_counter() - began

    def abandon(self) -> None:
        """Drop its recording (a run cut short records nothing)."""
        if self.recorder is not None:
            self.recorder.close(keep=False)

    def result(self) -> dict:
        """The episode's record (its recording written where ``record`` keeps it)."""
        began = time.perf_counter()
        episode, goal = self.episode, self.episode.goal.xy
        outcome = EpisodeTrace(
            np.array(self.positions),
            goal,
            episode.geodesic_distance,
            self.called_stop,
            self.collisions,
            lambda p: self.sim.geodesic_distance(p, goal),
            self.max_steps,
        )
        result = {
            "episode_id": episode.episode_id,
            "scene_id": episode.scene_id,
            "path_type": episode.path_type,
            "difficulty": episode.difficulty,
            "seed": self.seed,
            "metrics": {k: round(v, 6) for k, v in evaluate(outcome).items()},
            "seconds": round(self.seconds + time.perf_counter() - began, 3),
        }
        if self.recorder is not None:
            keep = self.record == "all" or result["metrics"]["success"] < 1.0
            self.recorder.finish(len(self.positions) - 1, self.sim.true_pose, self.collisions, result, keep)
        return result


def run_episode(
    sim,
    spec: AgentSpec,
    world: WorldConfig,
    episode: Episode,
    seed: int,
    max_steps: int,
    record: RecordMode = "none",
    recordings: Path | None = None,
    settings: Sequence[str] = (),
) -> dict:
    """One episode to its end (`EpisodeRun`, whose arguments it takes); returns its record."""
    run = EpisodeRun(sim, spec, world, episode, seed, max_steps, record, recordings, settings)
    while not run.done:
        run.advance()
    return run.result()


def run_lockstep(
    sims: Sequence,
    spec: AgentSpec,
    world: WorldConfig,
    episodes: Sequence[Episode],
    seeds: Sequence[int],
    max_steps: int,
    record: RecordMode = "none",
    recordings: Path | None = None,
    settings: Sequence[str] = (),
) -> list[dict]:
    """Episodes side by side, each on its own simulator (of one scene, `twin`s sharing its
    renderer), a step of each in turn, for agents that encode every new frame
    (`AgentSpec.encodes_every_frame`): each round's new frames are encoded in one batch,
    cheaper per frame the more there are (the weights are read once), and ONNX Runtime gives
    each frame the features it has alone, so every record is the one `run_episode` gives (its
    ``seconds`` share the batch's time by frame). Returns the records in episode order."""
    from nrns.models.encoder import encode_new_frames

    runs = []
    try:
        for sim, episode, seed in zip(sims, episodes, seeds):
            runs.append(EpisodeRun(sim, spec, world, episode, seed, max_steps, record, recordings, settings))
        while active := [run for run in runs if not run.done]:
            began = time.perf_counter()
            encoded = encode_new_frames([run.agent.features for run in active], [run.observation.rgb for run in active])
            share = (time.perf_counter() - began) / max(sum(encoded), 1)
            for run, new in zip(active, encoded):
                run.seconds += share * new
                run.advance()
        return [run.result() for run in runs]
    except BaseException:
        for run in runs:
            run.abandon()
        raise


def check_record(record: str, recordings: Path | None) -> None:
    if record not in RECORD_MODES:
        raise ValueError(f"record must be one of {', '.join(RECORD_MODES)}, got {record!r}")
    if record != "none" and recordings is None:
        raise ValueError(f"record {record!r} needs a recordings folder")


def pose_text(pose: Pose2) -> str:
    """A pose as people read it: metres and degrees."""
    return f"({pose.x:.2f}, {pose.y:.2f}) m, heading {math.degrees(pose.heading):.0f} deg"


_worker: dict = {}


def _init_worker(
    world: WorldConfig,
    spec: AgentSpec,
    config: EvalConfig,
    record: str = "none",
    out: Path | None = None,
    onnx_graphs: dict | None = None,
) -> None:
    """One simulator per worker; torch on one thread, since the evaluator runs one worker
    per core (several threads per worker spin against each other's cores); the encoder's
    ONNX graphs the evaluating process made when it checked the agent (`onnx_graphs`)."""
    from nrns.sim import make_simulator

    if spec.needs_features:
        import torch

        from nrns.models.encoder import adopt_onnx_graphs

        torch.set_num_threads(1)
        adopt_onnx_graphs(onnx_graphs or {})

    settings = settings_lines(world, spec, config)
    if _worker.get("sim") is not None:
        _worker["sim"].close()  # one simulator per process: habitat-sim allows no second
    _worker.update(
        sim=make_simulator(world),
        world=world,
        spec=spec,
        config=config,
        record=record,
        recordings=None if out is None else Path(out) / RECORDINGS,
        settings=settings,
    )


def _run(group: tuple[Episode, ...]) -> list[dict]:
    """The records of a group of episodes (`lockstep_groups`): side by side where it holds
    more than one."""
    w = _worker
    seeds = [episode_seed(w["config"].seed, episode.episode_id) for episode in group]
    rest = (w["config"].max_steps, w["record"], w["recordings"], w["settings"])
    if len(group) == 1:
        return [run_episode(w["sim"], w["spec"], w["world"], group[0], seeds[0], *rest)]
    sim = w["sim"]
    sim.load(group[0].scene_id)
    return run_lockstep([sim, *(sim.twin() for _ in group[1:])], w["spec"], w["world"], group, seeds, *rest)


def lockstep_groups(
    world: WorldConfig, spec: AgentSpec, episodes: Sequence[Episode], size: int
) -> list[tuple[Episode, ...]]:
    """The episodes in work items: up to ``size`` of a scene together (in their order) where
    the agent encodes every new frame on ONNX Runtime in the embedded world (whose
    simulators can `twin`), else one each."""
    together = world.habitat is None and spec.encodes_every_frame and spec.encoder.runtime in ONNX_RUNTIMES
    if size == 1 or not together:
        return [(episode,) for episode in episodes]
    by_scene: dict[str, list[Episode]] = {}
    for episode in episodes:
        by_scene.setdefault(episode.scene_id, []).append(episode)
    return [tuple(e[i : i + size]) for e in by_scene.values() for i in range(0, len(e), size)]


def select_episodes(config: EvalConfig) -> list[Episode]:
    episodes = load_episodes(config.episodes)
    if config.per_setting is None:
        return episodes
    taken: dict[tuple, int] = {}
    chosen = []
    for episode in episodes:
        if taken.get(episode.setting, 0) < config.per_setting:
            taken[episode.setting] = taken.get(episode.setting, 0) + 1
            chosen.append(episode)
    return chosen


def parse_record(path: Path, number: int, line: str) -> dict:
    """One line of a results journal: an episode's record."""
    try:
        record = json.loads(line)
    except json.JSONDecodeError as error:
        raise RunFolderError(f"{path}: line {number} is not valid JSON ({error})") from error
    if (
        not isinstance(record, dict)
        or not isinstance(record.get("episode_id"), str)
        or not isinstance(record.get("metrics"), dict)
    ):
        raise RunFolderError(f"{path}: line {number} is not an episode record (episode_id and metrics)")
    return record


def finished_records(path: Path) -> dict[str, dict]:
    """Records of a results journal by episode id (`read_journal`: a last line cut short by
    a kill is dropped and its episode runs again; damage elsewhere is refused)."""
    return {record["episode_id"]: record for record in read_journal(path, parse_record)}


def evaluation_settings(world: WorldConfig, spec: AgentSpec, config: EvalConfig) -> dict:
    """What changes an evaluation's results, for ``OUT/evaluation.json``: the world, the
    agent's config (each checkpoint by its checksum, not its path, so moved files resume;
    the encoder only for agents that run it), the episode file's checksum, the step limit
    and the seed (not ``per_setting``: a resume may evaluate more of the same episodes); an
    int8 encoder's calibration folder by its manifest's checksum."""
    agent = spec.settings()
    if not spec.needs_features:
        agent["init_args"].pop("encoder", None)
    files = [path for path in spec.checkpoints().values() if path is not None]
    if spec.needs_features and spec.encoder.checkpoint is not None:
        files.append(spec.encoder.checkpoint)
    checksums = {str(path): f"sha256:{checksum(path)}" for path in files}
    if spec.needs_features and spec.encoder.calibration is not None:  # a dataset folder, by its manifest
        checksums[str(spec.encoder.calibration)] = f"sha256:{checksum(Path(spec.encoder.calibration) / MANIFEST)}"
    return {
        "world": world_settings(world),
        "agent": by_checksum(agent, checksums),
        "episodes_sha256": episodes_checksum(config.episodes),
        "max_steps": config.max_steps,
        "seed": config.seed,
    }


def checksum(path: Path) -> str:
    """The file's SHA-256, computed once per version of the file in this process: the CLI's
    check, the run's own and each sweep row's ask for the same checkpoints."""
    return _checksum(*file_version(path))


def episodes_checksum(path: Path) -> str:
    """The SHA-256 of an episode file, or of the files it reads its episodes from: a folder
    of NRNS test files, a PointNav split file with its ``content/`` folder."""
    from nrns.eval.episode_formats import episode_files

    files = episode_files(path)
    if files == [Path(path)]:
        return checksum(path)
    return hashlib.sha256("".join(f"{f.name} {checksum(f)}\n" for f in files).encode()).hexdigest()


@lru_cache(maxsize=256)
def _checksum(path: str, mtime_ns: int, size: int) -> str:
    return sha256_file(Path(path))


def by_checksum(settings, checksums: dict[str, str]):
    """``settings`` with every file path found in ``checksums`` replaced by its checksum."""
    if isinstance(settings, dict):
        return {k: by_checksum(v, checksums) for k, v in settings.items()}
    if isinstance(settings, list):
        return [by_checksum(v, checksums) for v in settings]
    return checksums.get(settings, settings) if isinstance(settings, str) else settings


def check_evaluation(
    world: WorldConfig, spec: AgentSpec, config: EvalConfig, out: Path, module_keys: dict[str, str] | None = None
) -> tuple[list[Episode], dict]:
    """Read everything an evaluation reads (the episode file, every checkpoint, the results
    journal of a folder resumed) and refuse a folder that holds another evaluation, writing
    nothing; returns the episodes to evaluate and the settings to remember. ``module_keys``
    names the config key of each module, where not ``agent.<module>``."""
    episodes = select_episodes(config)
    spec.check("agent", module_keys or {})
    finished_records(Path(out) / RESULTS)
    settings = evaluation_settings(world, spec, config)
    check_settings(Path(out) / SETTINGS, settings, "an evaluation")
    return episodes, settings


def prepare_evaluation(
    world: WorldConfig, spec: AgentSpec, config: EvalConfig, out: Path, module_keys: dict[str, str] | None = None
) -> list[Episode]:
    """`check_evaluation`, then remember the evaluation's settings in its folder."""
    episodes, settings = check_evaluation(world, spec, config, out, module_keys)
    check_or_write_settings(Path(out) / SETTINGS, settings, "an evaluation")
    return episodes


def run_evaluation(
    world: WorldConfig,
    spec: AgentSpec,
    config: EvalConfig,
    out: Path,
    workers: int | None = None,
    progress: bool = True,
    record: RecordMode = "none",
    tracking: TrackingConfig | None = None,
    shard: Shard | None = None,
) -> list[dict]:
    """Evaluate ``spec`` on the episodes of ``config`` into ``out`` (see the module), with
    `run_episode`'s ``record`` mode for recordings in ``out/recordings/``; recordings left
    unfinished by a kill are removed (their episodes run again). With ``tracking``, an
    MLflow run (`nrns.tracking`) holds its settings, metrics and results. With ``shard``,
    only that shard's episodes run; the last shard to finish writes the tables (returns
    every episode's records then, its own before)."""
    out = Path(out)
    check_record(record, out / RECORDINGS)
    episodes = prepare_evaluation(world, spec, config, out)
    params = {**flatten(evaluation_settings(world, spec, config)), "per_setting": str(config.per_setting)}
    inputs = {"episodes": config.episodes, **{key: path for key, path in spec.checkpoints().items()}}
    if spec.needs_features:
        inputs["encoder"] = spec.encoder.checkpoint
    mine, journal, name = episodes, out / RESULTS, f"eval {out.name}"
    if shard is not None:
        mine, journal, name = shard.of(episodes), shard_journal(out, shard), f"{name} shard {shard}"
    run_file = RUN_FILE if shard is None else f"mlflow-shard-{shard.tag}.json"
    with tracked(tracking, out, name, command_line(out), params=params, inputs=inputs, run_file=run_file) as run:
        records = _evaluate(world, spec, config, out, mine, journal, workers, progress, record)
        if shard is None:
            write_tables(out, records, settings_lines(world, spec, config))
        else:
            records = merge_shards(world, spec, config, out, episodes, shard.count) or records
        if run is not None:
            log_evaluation(run, out, records, tracking.recordings)
    return records


def shard_journal(out: Path, shard: Shard) -> Path:
    """``OUT/shards/episodes-K-of-N.jsonl``: the journal of one shard of an evaluation."""
    (Path(out) / SHARDS).mkdir(parents=True, exist_ok=True)
    return Path(out) / SHARDS / f"episodes-{shard.tag}.jsonl"


def merge_shards(
    world: WorldConfig, spec: AgentSpec, config: EvalConfig, out: Path, episodes: list[Episode], count: int
) -> list[dict] | None:
    """Where the ``count`` shards' journals hold every episode: ``OUT/episodes.jsonl`` (in
    episode order) and the tables, as an unsharded run writes them; returns the records.
    None (and a line saying what is missing) before the last shard finishes."""
    found = {}
    for index in range(1, count + 1):
        found.update(finished_records(shard_journal(out, Shard(index, count))))
    missing = [e.episode_id for e in episodes if e.episode_id not in found]
    if missing:
        print(f"{out}: {len(episodes) - len(missing)} of {len(episodes)} episodes finished over {count} shards; "
              "the tables follow the last shard (or nrns eval merge)", file=sys.stderr)  # fmt: skip
        return None
    records = [found[e.episode_id] for e in episodes]
    atomic_write_text(Path(out) / RESULTS, "".join(json.dumps(r, sort_keys=True) + "\n" for r in records))
    write_tables(out, records, settings_lines(world, spec, config))
    return records


def _evaluate(world, spec, config, out, episodes, journal, workers, progress, record) -> list[dict]:
    """The episodes not finished before in ``journal``, journaled as they finish."""
    from tqdm import tqdm

    from nrns.models.encoder import onnx_graphs

    for unfinished in (out / RECORDINGS).glob("*.rrd.part"):
        unfinished.unlink()
    wanted = {e.episode_id for e in episodes}
    finished_before = finished_records(journal)
    atomic_write_text(
        journal, "".join(json.dumps(finished_before[k], sort_keys=True) + "\n" for k in sorted(finished_before))
    )
    done = {k: v for k, v in finished_before.items() if k in wanted}
    pending = [e for e in episodes if e.episode_id not in done]
    if done and pending and record != "none" and progress:
        print(f"{out}: {len(done)} episodes finished before are not recorded again", file=sys.stderr)
    bar = tqdm(total=len(episodes), initial=len(done), unit="episode", disable=not progress, desc=f"eval -> {out}")

    def finished(record: dict) -> None:
        done[record["episode_id"]] = record
        bar.update(1)
        bar.set_postfix(success=f"{np.mean([r['metrics']['success'] for r in done.values()]):.2f}")

    groups = lockstep_groups(world, spec, pending, config.lockstep)
    initargs = (world, spec, config, record, out, onnx_graphs())
    run_journaled(journal, groups, _run, workers, _init_worker, initargs, finished, True)
    bar.close()
    return [done[e.episode_id] for e in episodes]


def evaluation_metrics(records: list[dict]) -> dict[str, float]:
    """Success and SPL under both rules, with their intervals, per setting
    (``success/straight_easy``) and over all episodes (``success/all``)."""
    metrics = {}
    for (path_type, difficulty), entry in summarise(records).items():
        for field in (*RATES, *INTERVAL_FIELDS, "episodes"):
            metrics[f"{field}/{path_type}_{difficulty}"] = entry[field]
    for metric in RATES:
        metrics[f"{metric}/all"] = float(np.mean([r["metrics"][metric] for r in records])) if records else 0.0
    return metrics


def log_evaluation(run, out: Path, records: list[dict], recordings: int) -> None:
    """An evaluation's metrics, its config and tables, and the recordings of its first
    ``recordings`` failed episodes (NRNS rule), into its MLflow run."""
    run.log_metrics(evaluation_metrics(records))
    for name in ("config.yaml", "results.md", "results.csv", "results.png"):
        run.log_artifact(out / name)
    failed = [r["episode_id"] for r in records if r["metrics"]["success"] < 1.0]
    for episode_id in failed[:recordings]:
        run.log_artifact(out / RECORDINGS / f"{episode_id}.rrd", "recordings")


def settings_lines(world: WorldConfig, spec: AgentSpec, config: EvalConfig) -> list[str]:
    return [f"agent: {spec.label}", f"checkpoints: {spec.checkpoint_text}", *world_lines(world, config)]


def world_lines(world: WorldConfig, config: EvalConfig) -> list[str]:
    """The settings every agent of a run shares: world, noise, sliding, episodes."""
    noise = world.noise
    return [
        f"world: {world.building.family}, {world.camera.height}x{world.camera.width}, actuation noise "
        f"{'on' if noise.actuation else 'off'}, sensor noise {'on' if noise.sensor else 'off'}, sliding "
        f"{'on' if world.agent.allow_sliding else 'off'}",
        f"episodes: {config.episodes}, max {config.max_steps} steps, seed {config.seed}",
    ]


SUCCESS_RULES = (
    ("success", "spl", "NRNS rule: within 1 m at the end, no stop needed"),
    ("habitat_success", "habitat_spl", "Habitat rule: stop called within 1 m (geodesic)"),
)
RATES = tuple(metric for rule in SUCCESS_RULES for metric in rule[:2])  # the metrics with intervals
INTERVAL_FIELDS = tuple(f"{metric}_{end}" for metric in RATES for end in ("low", "high"))


def summarise(records: list[dict]) -> dict[tuple[str, str], dict[str, float]]:
    """Per (path type, difficulty): the episodes, every metric's mean, and the 95% interval
    of each success rate and SPL (``<metric>_low``, ``<metric>_high``, `nrns.eval.stats`)."""
    table = {}
    for path_type in PATH_TYPES:
        for difficulty in DIFFICULTIES:
            rows = [r["metrics"] for r in records if r["path_type"] == path_type and r["difficulty"] == difficulty]
            if rows:
                entry = {"episodes": len(rows), **{k: float(np.mean([m[k] for m in rows])) for k in rows[0]}}
                for metric in RATES:
                    entry[f"{metric}_low"], entry[f"{metric}_high"] = interval(metric, [m[metric] for m in rows])
                table[(path_type, difficulty)] = entry
    return table


def table_head(first_column: str) -> list[str]:
    """Header and rule of a paper-layout table: per difficulty the episodes, Success and
    SPL."""
    columns = [f"{d.capitalize()} {c}" for d in DIFFICULTIES for c in ("n", "Succ", "SPL")]
    return ["| " + " | ".join([first_column, *columns]) + " |", "|---|" + "---|" * len(columns)]


def percent_cell(entry: dict, metric: str) -> str:
    """``45.0 [35.6, 54.8]``: a mean (%) and its 95% interval."""
    return f"{100 * entry[metric]:.1f} [{100 * entry[f'{metric}_low']:.1f}, {100 * entry[f'{metric}_high']:.1f}]"


def table_row(label: str, table: dict, path_type: str, success: str, spl: str) -> str:
    """One row: episodes, Success and SPL (%, with intervals) of ``table`` (from
    `summarise`) for each difficulty."""
    cells = []
    for difficulty in DIFFICULTIES:
        entry = table.get((path_type, difficulty))
        cells.append(
            f"{entry['episodes']} | {percent_cell(entry, success)} | {percent_cell(entry, spl)}"
            if entry
            else "- | - | -"
        )
    return f"| {label} | " + " | ".join(cells) + " |"


def csv_text(fields: list[str], rows: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fields)
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def write_tables(out: Path, records: list[dict], settings: list[str]) -> None:
    table = summarise(records)
    counts = ", ".join(f"{p}/{d} {e['episodes']}" for (p, d), e in table.items())
    markdown = ["# Results", "", *[f"- {line}" for line in settings], f"- episodes per setting: {counts}", ""]
    for success, spl, rule in SUCCESS_RULES:
        markdown += [
            f"## Success and SPL (%), {rule}",
            "",
            *table_head("Path"),
            *[table_row(p.capitalize(), table, p, success, spl) for p in PATH_TYPES],
            "",
        ]
    atomic_write_text(out / "results.md", "\n".join(markdown))
    plot_results(out / "results.png", {"": table})
    fields = [
        "path_type",
        "difficulty",
        "episodes",
        "success",
        "spl",
        "habitat_success",
        "habitat_spl",
        "distance_to_goal",
        "steps",
        "collisions",
        *INTERVAL_FIELDS,
    ]
    rows = [
        {"path_type": p, "difficulty": d, **{k: round(entry[k], 6) for k in fields[2:]}}
        for (p, d), entry in table.items()
    ]
    atomic_write_text(out / "results.csv", csv_text(fields, rows))
