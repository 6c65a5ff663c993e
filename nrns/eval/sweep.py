"""Ablation sweeps: the evaluation runner once per row of a grid of agents, and one table.

Each row swaps modules (and checkpoints) of a base agent, as in the paper's Table 3 (all
oracle; G_EA learned; G_EA and G_T learned; all learned). A row runs into its own folder
``OUT/<row slug>/`` with the resumable runner, so a killed sweep resumes where it stopped
(finished rows and finished episodes are skipped). At the end ``OUT/results.md`` and
``OUT/results.csv`` hold Success and SPL of every row over the six settings.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal, Optional

from jsonargparse.typing import PositiveFloat

from nrns.agent.last_mile import LastMileConfig
from nrns.agent.modules import (
    DistanceModule,
    ExplorableModule,
    OracleDistance,
    OracleExplorableArea,
    OracleTarget,
    TargetModule,
)
from nrns.agent.nrns_agent import MODULE_SLOTS, GoalApproach, NRNSAgentSpec
from nrns.errors import ConfigError
from nrns.eval.episodes import PATH_TYPES
from nrns.eval.runner import (
    INTERVAL_FIELDS,
    RATES,
    SETTINGS,
    SUCCESS_RULES,
    EvalConfig,
    RecordMode,
    check_evaluation,
    csv_text,
    merge_shards,
    run_evaluation,
    select_episodes,
    summarise,
    table_head,
    table_row,
    world_lines,
)
from nrns.journal import Shard
from nrns.plots import plot_results
from nrns.runinfo import atomic_write_text, check_or_write_settings
from nrns.sim.config import WorldConfig
from nrns.tracking import RUN_FILE, TrackingConfig, command_line, config_params, tracked

Slot = Literal["explorable", "target", "distance"]


class Oracles:
    """The ground-truth oracle a sweep row swaps in for each module it names.

    Args:
        explorable: G_EA's oracle.
        target: G_T's oracle.
        distance: G_D's oracle.
    """

    def __init__(
        self,
        explorable: Optional[ExplorableModule] = None,
        target: Optional[TargetModule] = None,
        distance: Optional[DistanceModule] = None,
    ):
        self.explorable = explorable if explorable is not None else OracleExplorableArea()
        self.target = target if target is not None else OracleTarget()
        self.distance = distance if distance is not None else OracleDistance()


@dataclass
class SweepRow:
    """One agent of the grid: the base agent with some modules swapped.

    Args:
        name: the row's label in the table.
        oracle: the modules replaced by the sweep's ground-truth oracles.
        explorable: a G_EA of this row's own (``class_path``); None keeps the base agent's
            (or its oracle, when named in ``oracle``).
        target: a G_T of this row's own; None as for ``explorable``.
        distance: a G_D of this row's own (``RandomDistance`` for the random-frontier
            baseline); None as for ``explorable``.
        last_mile: the keypoint last-mile module for this row (None keeps the base
            agent's).
        approach: how this row's agent closes in on the goal (None keeps the base
            agent's): the stop checks a learned G_T needs are extra steps for an oracle.
        retry_from: this row's ``agent.retry_from`` (None keeps the base agent's): trying
            a given-up sub-goal again from elsewhere pays where G_D is the oracle's.
    """

    name: str
    oracle: list[Slot] = field(default_factory=list)
    explorable: Optional[ExplorableModule] = None
    target: Optional[TargetModule] = None
    distance: Optional[DistanceModule] = None
    last_mile: Optional[LastMileConfig] = None
    approach: Optional[GoalApproach] = None
    retry_from: Optional[PositiveFloat] = None

    def apply(self, base: NRNSAgentSpec, oracles: Oracles, number: int) -> tuple[NRNSAgentSpec, dict[str, str]]:
        """The row's agent (row ``number`` of the sweep), and the config key each of its
        modules comes from (for errors)."""
        swapped = {slot: getattr(oracles, slot) for slot in self.oracle}
        own = {slot: getattr(self, slot) for slot in MODULE_SLOTS if getattr(self, slot) is not None}
        both = sorted(set(swapped) & set(own))
        if both:
            raise ConfigError(
                f"rows[{number}] ({self.name}): {', '.join(both)} is both in oracle and given a module of its own"
            )
        keys = {
            slot: "oracles." + slot if slot in swapped else f"rows[{number}].{slot}" if slot in own else "agent." + slot
            for slot in MODULE_SLOTS
        }
        settings = {
            key: getattr(self, key) for key in ("last_mile", "approach", "retry_from") if getattr(self, key) is not None
        }
        return base.with_settings(**swapped, **own, **settings), keys

    @property
    def slug(self) -> str:
        return re.sub(r"[^a-z0-9]+", "_", self.name.lower()).strip("_")


def with_stop_similarities(rows: list[SweepRow], thresholds: dict[str, float]) -> list[SweepRow]:
    """``rows`` with the likeness a stop needs replaced in those ``thresholds`` names: the
    number belongs to the encoder (`nrns eval place-recognition` prints what each passes),
    so another encoder needs its own in every row that checks likeness."""
    names = [row.name for row in rows]
    unknown = sorted(set(thresholds) - set(names))
    if unknown:
        raise ConfigError(f"stop_similarities names no row of the sweep: {unknown}; its rows are {names}")
    replaced = []
    for number, row in enumerate(rows):
        if row.name in thresholds:
            if row.approach is None or row.approach.stop_similarity is None:
                raise ConfigError(
                    f"stop_similarities gives rows[{number}] ({row.name}) a likeness, but its approach checks none"
                )
            row = replace(row, approach=replace(row.approach, stop_similarity=thresholds[row.name]))
        replaced.append(row)
    return replaced


TABLE3_ROWS = [
    SweepRow("all oracle", oracle=["explorable", "target", "distance"]),
    SweepRow("G_EA learned", oracle=["target", "distance"]),
    SweepRow("G_EA + G_T learned", oracle=["distance"]),
    SweepRow("all learned"),
]


def prepare_sweep(
    world: WorldConfig,
    base: NRNSAgentSpec,
    rows: list[SweepRow],
    config: EvalConfig,
    out: Path,
    oracles: Oracles | None = None,
) -> dict[str, NRNSAgentSpec]:
    """Every row's agent, after checking what every row reads and the settings of every
    row folder resumed (`check_evaluation`), before anything is written; then each row's
    folder remembers its settings."""
    slugs = [row.slug for row in rows]
    if len(set(slugs)) != len(slugs):
        raise ConfigError(f"sweep rows need distinct names, got {[row.name for row in rows]}")
    agents, settings = {}, {}
    for number, row in enumerate(rows):
        agents[row.name], keys = row.apply(base, oracles or Oracles(), number)
        settings[row.slug] = check_evaluation(world, agents[row.name], config, Path(out) / row.slug, keys)[1]
    for slug, recorded in settings.items():
        check_or_write_settings(Path(out) / slug / SETTINGS, recorded, "an evaluation")
    return agents


def run_sweep(
    world: WorldConfig,
    base: NRNSAgentSpec,
    rows: list[SweepRow],
    config: EvalConfig,
    out: Path,
    workers: int | None = None,
    progress: bool = True,
    record: RecordMode = "none",
    oracles: Oracles | None = None,
    tracking: TrackingConfig | None = None,
    shard: Shard | None = None,
) -> dict[str, list[dict]]:
    """Evaluate every row (resumable; recordings, per ``record``, in each row's folder),
    then write the sweep's tables; returns each row's per-episode records. With
    ``tracking``, the sweep is an MLflow run and each row a child run of it. With
    ``shard``, each row runs only that shard of its episodes (`run_evaluation`), and the
    sweep's tables wait for the last shard."""
    out = Path(out)
    agents = prepare_sweep(world, base, rows, config, out, oracles)
    params = config_params((out / "config.yaml").read_text()) if (out / "config.yaml").is_file() else {}
    name, run_file = f"sweep {out.name}", RUN_FILE
    if shard is not None:
        name, run_file = f"{name} shard {shard}", f"mlflow-shard-{shard.tag}.json"
    with tracked(tracking, out, name, command_line(out), params=params, run_file=run_file) as run:
        records = {
            row.name: run_evaluation(
                world,
                agents[row.name],
                config,
                out / row.slug,
                workers=workers,
                progress=progress,
                record=record,
                tracking=tracking,
                shard=shard,
            )
            for row in rows
        }
        if shard is not None:  # every row's shards, wherever they ran, or the tables wait
            episodes = select_episodes(config)
            merged = {
                r.name: merge_shards(world, agents[r.name], config, out / r.slug, episodes, shard.count) for r in rows
            }
            if any(m is None for m in merged.values()):
                return records
            records = merged
        _write_sweep(world, rows, agents, config, out, records)
        if run is not None:
            for name in ("config.yaml", "results.md", "results.csv", "results.png"):
                run.log_artifact(out / name)
    return records


def _write_sweep(world, rows, agents, config, out, records) -> None:
    """The sweep's tables, each row described by its agent and checkpoints."""
    described = [
        f"{row.name}: {agents[row.name].label}; checkpoints {agents[row.name].checkpoint_text} (episodes in "
        f"{out / row.slug})"
        for row in rows
    ]
    write_sweep_tables(out, rows, records, world_lines(world, config) + described)


def write_sweep_tables(out: Path, rows: list[SweepRow], records: dict[str, list[dict]], settings: list[str]) -> None:
    tables = {row.name: summarise(records[row.name]) for row in rows}
    markdown = ["# Sweep results", "", *[f"- {line}" for line in settings]]
    for success, spl, rule in SUCCESS_RULES:
        for path_type in PATH_TYPES:
            markdown += [
                "",
                f"## {path_type.capitalize()} paths, Success and SPL (%), {rule}",
                "",
                *table_head("Agent"),
            ]
            markdown += [table_row(row.name, tables[row.name], path_type, success, spl) for row in rows]
    atomic_write_text(out / "results.md", "\n".join(markdown) + "\n")
    plot_results(out / "results.png", tables)
    fields = ["agent", "path_type", "difficulty", "episodes", *RATES, *INTERVAL_FIELDS]
    table_rows = [
        {"agent": row.name, "path_type": p, "difficulty": d, **{k: round(entry[k], 6) for k in fields[3:]}}
        for row in rows
        for (p, d), entry in tables[row.name].items()
    ]
    atomic_write_text(out / "results.csv", csv_text(fields, table_rows))
