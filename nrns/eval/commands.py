"""`nrns eval ...` commands."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal, Optional

from jsonargparse import lazy_instance
from jsonargparse.typing import PositiveInt

from nrns.agent.behavior import BCAgentSpec, BCMapAgentSpec  # noqa: F401  (so that `--agent=BCAgentSpec` resolves)
from nrns.agent.nrns_agent import NRNSAgentSpec
from nrns.agent.spec import AgentSpec
from nrns.errors import ConfigError
from nrns.eval.episodes import EpisodeGenerationConfig
from nrns.eval.runner import EvalConfig, RecordMode, prepare_evaluation
from nrns.eval.sweep import TABLE3_ROWS, Oracles, SweepRow, prepare_sweep, with_stop_similarities
from nrns.models.encoder_config import EncoderConfig
from nrns.sim.config import WorldConfig
from nrns.tracking import TrackingConfig


def run(
    world: WorldConfig = WorldConfig(),
    agent: AgentSpec = lazy_instance(NRNSAgentSpec),
    evaluation: EvalConfig = EvalConfig(),
    out: Path = Path("runs/eval/nrns"),
    workers: Optional[PositiveInt] = None,
    record: RecordMode = "failures",
    tracking: TrackingConfig = TrackingConfig(),
    shard: Optional[str] = None,
) -> None:
    """Run an agent over an episode file (resumable: rerun to finish) and write
    OUT/episodes.jsonl, OUT/results.md, OUT/results.csv, OUT/results.png and
    OUT/recordings/<episode>.rrd.

    Args:
        world: the world (noise and sliding are stated above the results).
        agent: the agent (class_path NRNSAgentSpec, its modules learned, oracle or random,
            and their checkpoints; or BCAgentSpec).
        evaluation: episode file, step limit, episodes per setting, seed.
        out: run folder.
        workers: worker processes; None uses every core.
        record: which episodes become Rerun recordings (open with `rerun FILE.rrd`):
            all, failures (by the NRNS success rule) or none.
        tracking: the MLflow run (store, experiment, recordings attached).
        shard: ``K/N``: run only shard K of N (every N-th episode from the K-th on) into OUT,
            where the other shards run too (other machines, shared storage); the last to
            finish writes the tables (or `nrns eval merge OUT`).
    """
    from nrns.eval.runner import run_evaluation
    from nrns.journal import Shard

    part = Shard.parse(shard)
    run_evaluation(world, agent, evaluation, out, workers=workers, record=record, tracking=tracking, shard=part)
    if (Path(out) / "results.md").is_file():
        print((Path(out) / "results.md").read_text())


def _prepare_run(kwargs) -> None:
    from nrns.journal import Shard

    Shard.parse(kwargs["shard"])
    prepare_evaluation(kwargs["world"], kwargs["agent"], kwargs["evaluation"], kwargs["out"])


run.prepare = _prepare_run


def merge(path: Path = Path("runs/eval/nrns")) -> int:
    """Write the tables of an evaluation run in shards (`nrns eval run --shard K/N`) from
    the journals of its shards, once they hold every episode.

    Args:
        path: the evaluation's folder (its config.yaml names the episodes and the shards).
    """
    from nrns.config import parse_command
    from nrns.eval.runner import merge_shards, select_episodes
    from nrns.journal import Shard

    config = Path(path) / "config.yaml"
    if not config.is_file():
        raise ConfigError(f"{config}: missing; expected the folder of an nrns eval run")
    kwargs = parse_command("nrns eval run", run, ["--config", str(config)]).kwargs
    shard = Shard.parse(kwargs["shard"], f"{config}: shard")
    if shard is None:
        raise ConfigError(f"{config}: shard is null; the evaluation did not run in shards")
    episodes = select_episodes(kwargs["evaluation"])
    records = merge_shards(kwargs["world"], kwargs["agent"], kwargs["evaluation"], path, episodes, shard.count)
    if records is None:
        return 1
    print((Path(path) / "results.md").read_text())
    return 0


merge.positional = ("path",)


# The default grid as a config holds it (jsonargparse writes dataclass defaults only as dicts).
TABLE3 = [{k: v for k, v in dataclasses.asdict(row).items() if v is not None} for row in TABLE3_ROWS]


def sweep(
    world: WorldConfig = WorldConfig(),
    agent: NRNSAgentSpec = lazy_instance(NRNSAgentSpec),
    oracles: Oracles = lazy_instance(Oracles),
    rows: list[SweepRow] = TABLE3,
    evaluation: EvalConfig = EvalConfig(),
    out: Path = Path("runs/sweep/ablation"),
    workers: Optional[PositiveInt] = None,
    record: RecordMode = "failures",
    tracking: TrackingConfig = TrackingConfig(),
    shard: Optional[str] = None,
    stop_similarities: Optional[dict[str, float]] = None,
) -> None:
    """Evaluate a grid of agents (the paper's Table 3 by default) over all six settings
    and write one table, OUT/results.md and OUT/results.csv (resumable: rerun to finish).

    Args:
        world: the world (noise and sliding are stated above the results).
        agent: the base agent (its modules, checkpoints and settings) every row starts from.
        oracles: the ground-truth oracle of each module, for the rows that swap it in.
        rows: the grid; each row names the modules it swaps for oracles, or gives its own.
        evaluation: episode file, step limit, episodes per setting, seed.
        out: sweep folder; each row runs in OUT/<row name>/.
        workers: worker processes; None uses every core.
        record: which episodes become Rerun recordings, in OUT/<row name>/recordings/:
            all, failures or none.
        tracking: the MLflow runs: the sweep's, with one child per row.
        shard: ``K/N``: every row runs only shard K of N of its episodes (as `nrns eval
            run --shard`); the last shard to finish writes the tables.
        stop_similarities: per row name, the likeness its stop needs, replacing the row's
            ``approach.stop_similarity``: the rows' numbers were chosen for one encoder, and
            another needs its own (`nrns eval place-recognition`; docs/evaluation.md).
    """
    from nrns.eval.sweep import run_sweep
    from nrns.journal import Shard

    part = Shard.parse(shard)
    run_sweep(
        world,
        agent,
        with_stop_similarities(rows, stop_similarities or {}),
        evaluation,
        out,
        workers=workers,
        record=record,
        oracles=oracles,
        tracking=tracking,
        shard=part,
    )
    if (Path(out) / "results.md").is_file():
        print((Path(out) / "results.md").read_text())


def _prepare_sweep(kwargs) -> None:
    from nrns.journal import Shard

    Shard.parse(kwargs["shard"])
    rows = with_stop_similarities(kwargs["rows"], kwargs["stop_similarities"] or {})
    prepare_sweep(kwargs["world"], kwargs["agent"], rows, kwargs["evaluation"], kwargs["out"], kwargs["oracles"])


sweep.prepare = _prepare_sweep


def episodes(
    world: WorldConfig = WorldConfig(),
    episodes: EpisodeGenerationConfig = EpisodeGenerationConfig(),
    out: Path = Path("runs/episodes/apartment_test"),
) -> None:
    """Generate image-goal test episodes (straight/curved x easy/medium/hard) into
    OUT/episodes.json.gz, in the layout of Habitat episode datasets.

    Args:
        world: the world whose scenes the episodes are in.
        episodes: split, scenes, episodes per setting, seed.
        out: output folder.
    """
    from collections import Counter

    from nrns.eval.episodes import generate_episodes, save_episodes
    from nrns.sim import make_simulator

    sim = make_simulator(world)
    made = generate_episodes(sim, episodes)
    sim.close()
    save_episodes(Path(out) / "episodes.json.gz", made)
    counts = Counter(e.setting for e in made)
    print(f"{Path(out) / 'episodes.json.gz'}: {len(made)} episodes in {len({e.scene_id for e in made})} scenes")
    for (path_type, difficulty), count in sorted(counts.items()):
        print(f"  {path_type:>8} {difficulty:<6} {count}")


def export(
    episodes: Path,
    layout: Literal["nrns", "pointnav"],
    out: Path,
    scene_path: str = "gibson/{scene}.glb",
    height: float = 0.0,
) -> None:
    """Write episodes (a file or folder in any layout `nrns eval run` reads) in another code
    base's layout: the NRNS authors' six test files into the folder OUT, or one Habitat
    PointNav/ImageNav dataset file OUT.

    Args:
        episodes: the episodes to write.
        layout: ``nrns`` (``{straight,curved}_{easy,medium,hard}.json.gz``) or ``pointnav``.
        out: the NRNS folder, or the PointNav file (``.json.gz``).
        scene_path: each episode's ``scene_id`` in the files, ``{scene}`` standing for its id
            (Matterport3D: ``mp3d/{scene}/{scene}.glb``).
        height: Habitat's y of the positions written (nrns's episodes are planar).
    """
    from nrns.eval.episode_formats import save_nrns_episodes, save_pointnav_episodes
    from nrns.eval.episodes import load_episodes

    if "{scene}" not in scene_path:
        raise ConfigError(f"scene_path must contain {{scene}}, got {scene_path!r}")
    loaded = load_episodes(episodes)
    if layout == "nrns":
        for path in save_nrns_episodes(Path(out), loaded, scene_path, height):
            print(f"wrote {path}")
    else:
        save_pointnav_episodes(Path(out), loaded, scene_path, height)
        print(f"wrote {out}: {len(loaded)} episodes")


export.positional = ("episodes",)
export.output_folder = lambda kwargs: None  # files in other code's layouts, no run.json among them


def place_recognition(
    dataset: Path = Path("runs/data/apartment_videos_val"),
    encoder: EncoderConfig = EncoderConfig(),
    stride: PositiveInt = 3,
    stop_thresholds: tuple[float, ...] = (0.94, 0.95, 0.96, 0.97, 0.98),
    stop_far: tuple[float, float] = (1.5, 4.0),
    stop_far_heading_deg: float = 180.0,
) -> None:
    """Print same-place retrieval recall@1 on a dataset of held-out scenes, whether likeness
    follows distance among frames 1-8 m away (what G_D's goal needs), and how well likeness
    tells frames where a stop would succeed from those where it would fail (what the agent's
    `approach.stop_similarity` needs), for the given encoder and for a randomly initialised
    one at the same resolution.

    Args:
        dataset: dataset folder (generated videos: true poses say which frames show the same place).
        encoder: the encoder to evaluate (its checkpoint, seed and input size).
        stride: every stride-th frame is a query.
        stop_thresholds: likeness thresholds at which to print the share of stop-worthy
            pairs (within 1 m and 45 degrees) and of failing pairs at or above them.
        stop_far: the failing pairs' distance band (metres): 1.5-4 m by default; 1-2 m is where
            the agent's premature stops end.
        stop_far_heading_deg: the failing pairs' largest heading difference (180: any heading;
            45 with a 1-2 m band: facing the goal, just too far).
    """
    if stop_far[0] > stop_far[1] or stop_far[0] < 0:
        raise ConfigError(f"stop_far: expected a band (min, max) of metres with 0 <= min <= max, got {stop_far}")
    if not 0 < stop_far_heading_deg <= 180:
        raise ConfigError(f"stop_far_heading_deg: expected degrees in (0, 180], got {stop_far_heading_deg}")
    from nrns.data.shards import VideoDataset
    from nrns.eval.place_recognition import place_scores

    data = VideoDataset(dataset)
    random_init = EncoderConfig(
        checkpoint=None, seed=encoder.seed, input_height=encoder.input_height, input_width=encoder.input_width
    )
    facing = "at any heading" if stop_far_heading_deg >= 180 else f"within {stop_far_heading_deg:g} deg"
    for name, config in (("random init", random_init), ("this encoder", encoder)):
        scores = place_scores(data, config, stride, stop_far=stop_far, stop_far_heading_deg=stop_far_heading_deg)
        print(
            f"{name:>12}: recall@1 {scores.recall:.3f} over {scores.queries} queries; frames 1-8 m away: "
            f"likeness-nearness rank correlation {scores.far_correlation:.3f}, the most alike "
            f"{scores.far_alike_distance:.2f} m away (mean {scores.far_mean_distance:.2f} m), "
            f"{scores.far_queries} queries; encoder {config.description}"
        )
        shares = ", ".join("{:g}: {:.3f} / {:.4f}".format(t, *scores.stop_shares(t)) for t in sorted(stop_thresholds))
        print(
            f"{'':>12}  stop likeness: AUC {scores.stop_auc:.3f} of {len(scores.stop_near)} pairs within 1 m and "
            f"45 deg against {len(scores.stop_far)} pairs {stop_far[0]:g}-{stop_far[1]:g} m away {facing}; "
            f"at or above each threshold, near / far: {shares}"
        )
