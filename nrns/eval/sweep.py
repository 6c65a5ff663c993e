"""Ablation sweeps: the evaluation runner once per row of a grid of agents, and one table.

Each row swaps modules (and checkpoints) of a base agent, as in the paper's Table 3 (all
oracle; G_EA learned; G_EA and G_T learned; all learned). A row runs into its own folder
``OUT/<row slug>/`` with the resumable runner, so a killed sweep resumes where it stopped
(finished rows and finished episodes are skipped). At the end ``OUT/results.md`` and
``OUT/results.csv`` hold Success and SPL of every row over the six settings.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Literal, Optional

from nrns.agent.nrns_agent import AgentSpec
from nrns.eval.episodes import PATH_TYPES
from nrns.eval.runner import SUCCESS_RULES, EvalConfig, RecordMode, csv_text, run_evaluation, summarise, table_head, table_row, world_lines
from nrns.runinfo import atomic_write_text
from nrns.sim.config import WorldConfig


@dataclass
class SweepRow:
    """One agent of the grid: the base agent with these modules swapped.

    Args:
        name: the row's label in the table.
        explorable: G_EA (``learned`` or ``oracle``); None keeps the base agent's.
        target: G_T (``learned`` or ``oracle``); None keeps the base agent's.
        distance: G_D (``learned``, ``oracle`` or ``random``); None keeps the base agent's.
        distance_checkpoint: G_D network.pt; None keeps the base agent's.
        target_checkpoint: G_T network.pt; None keeps the base agent's.
    """

    name: str
    explorable: Optional[Literal["learned", "oracle"]] = None
    target: Optional[Literal["learned", "oracle"]] = None
    distance: Optional[Literal["learned", "oracle", "random"]] = None
    distance_checkpoint: Optional[Path] = None
    target_checkpoint: Optional[Path] = None

    def apply(self, base: AgentSpec) -> AgentSpec:
        changes = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "name" and getattr(self, f.name) is not None}
        return replace(base, **changes)

    @property
    def slug(self) -> str:
        return re.sub(r"[^a-z0-9]+", "_", self.name.lower()).strip("_")


TABLE3_ROWS = [
    SweepRow("all oracle", explorable="oracle", target="oracle", distance="oracle"),
    SweepRow("G_EA learned", explorable="learned", target="oracle", distance="oracle"),
    SweepRow("G_EA + G_T learned", explorable="learned", target="learned", distance="oracle"),
    SweepRow("all learned", explorable="learned", target="learned", distance="learned"),
]


def run_sweep(world: WorldConfig, base: AgentSpec, rows: list[SweepRow], config: EvalConfig, out: Path, workers: int | None = None, progress: bool = True, record: RecordMode = "none") -> dict[str, list[dict]]:
    """Evaluate every row (resumable; recordings, per ``record``, in each row's folder),
    then write the sweep's tables; returns each row's per-episode records."""
    out = Path(out)
    slugs = [row.slug for row in rows]
    if len(set(slugs)) != len(slugs):
        raise ValueError(f"sweep rows need distinct names, got {[row.name for row in rows]}")
    agents = {row.name: row.apply(base) for row in rows}
    records = {row.name: run_evaluation(world, agents[row.name], config, out / row.slug, workers=workers, progress=progress, record=record) for row in rows}
    described = [f"{row.name}: {agents[row.name].label}; checkpoints {agents[row.name].checkpoints} (episodes in {out / row.slug})" for row in rows]
    write_sweep_tables(out, rows, records, world_lines(world, config) + described)
    return records


def write_sweep_tables(out: Path, rows: list[SweepRow], records: dict[str, list[dict]], settings: list[str]) -> None:
    tables = {row.name: summarise(records[row.name]) for row in rows}
    markdown = ["# Sweep results", "", *[f"- {line}" for line in settings]]
    for success, spl, rule in SUCCESS_RULES:
        for path_type in PATH_TYPES:
            markdown += ["", f"## {path_type.capitalize()} paths, Success and SPL (%), {rule}", "", *table_head("Agent")]
            markdown += [table_row(row.name, tables[row.name], path_type, success, spl) for row in rows]
    atomic_write_text(out / "results.md", "\n".join(markdown) + "\n")
    fields = ["agent", "path_type", "difficulty", "episodes", "success", "spl", "habitat_success", "habitat_spl"]
    table_rows = [{"agent": row.name, "path_type": p, "difficulty": d, **{k: round(entry[k], 6) for k in fields[3:]}} for row in rows for (p, d), entry in tables[row.name].items()]
    atomic_write_text(out / "results.csv", csv_text(fields, table_rows))
