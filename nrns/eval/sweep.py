"""Ablation sweeps: the evaluation runner once per row of a grid of agents, and one table.

Each row swaps modules (and checkpoints) of a base agent, as in the paper's Table 3 (all
oracle; G_EA learned; G_EA and G_T learned; all learned). A row runs into its own folder
``OUT/<row slug>/`` with the resumable runner, so a killed sweep resumes where it stopped
(finished rows and finished episodes are skipped). At the end ``OUT/results.md`` and
``OUT/results.csv`` hold Success and SPL of every row over the six settings.
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal, Optional

from nrns.agent.nrns_agent import AgentSpec
from nrns.eval.episodes import DIFFICULTIES, PATH_TYPES
from nrns.eval.runner import EvalConfig, run_evaluation, settings_lines, summarise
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
        changes = {k: getattr(self, k) for k in ("explorable", "target", "distance", "distance_checkpoint", "target_checkpoint") if getattr(self, k) is not None}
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


def run_sweep(world: WorldConfig, base: AgentSpec, rows: list[SweepRow], config: EvalConfig, out: Path, workers: int | None = None, progress: bool = True) -> dict[str, list[dict]]:
    """Evaluate every row (resumable), then write the sweep's tables; returns each row's
    per-episode records."""
    out = Path(out)
    slugs = [row.slug for row in rows]
    if len(set(slugs)) != len(slugs):
        raise ValueError(f"sweep rows need distinct names, got {[row.name for row in rows]}")
    agents = {row.name: row.apply(base) for row in rows}
    records = {row.name: run_evaluation(world, agents[row.name], config, out / row.slug, workers=workers, progress=progress) for row in rows}
    settings = [line for line in settings_lines(world, base, config) if not line.startswith(("agent:", "checkpoints:"))]
    described = [f"{row.name}: {agents[row.name].label}; checkpoints G_D {agents[row.name].distance_checkpoint if agents[row.name].distance == 'learned' else '-'}, G_T {agents[row.name].target_checkpoint if agents[row.name].target == 'learned' else '-'} (episodes in {out / row.slug})" for row in rows]
    write_sweep_tables(out, rows, records, settings + described)
    return records


def write_sweep_tables(out: Path, rows: list[SweepRow], records: dict[str, list[dict]], settings: list[str]) -> None:
    tables = {row.name: summarise(records[row.name]) for row in rows}
    header = "| Agent | " + " | ".join(f"{d.capitalize()} Succ | {d.capitalize()} SPL" for d in DIFFICULTIES) + " |"
    rule = "|---|" + "---|---|" * len(DIFFICULTIES)
    markdown = ["# Sweep results", "", *[f"- {line}" for line in settings]]
    for success, spl, rule_name in (("success", "spl", "NRNS rule: within 1 m at the end"), ("habitat_success", "habitat_spl", "Habitat rule: stop called within 1 m")):
        for path_type in PATH_TYPES:
            markdown += ["", f"## {path_type.capitalize()} paths, Success and SPL (%), {rule_name}", "", header, rule]
            for row in rows:
                cells = []
                for difficulty in DIFFICULTIES:
                    entry = tables[row.name].get((path_type, difficulty))
                    cells.append(f"{100 * entry[success]:.2f} | {100 * entry[spl]:.2f}" if entry else "- | -")
                markdown.append(f"| {row.name} | " + " | ".join(cells) + " |")
    atomic_write_text(out / "results.md", "\n".join(markdown) + "\n")
    buffer = io.StringIO()
    fields = ["agent", "path_type", "difficulty", "episodes", "success", "spl", "habitat_success", "habitat_spl"]
    writer = csv.DictWriter(buffer, fieldnames=fields)
    writer.writeheader()
    for row in rows:
        for (path_type, difficulty), entry in tables[row.name].items():
            writer.writerow({"agent": row.name, "path_type": path_type, "difficulty": difficulty, **{k: round(entry[k], 6) for k in fields[3:]}})
    atomic_write_text(out / "results.csv", buffer.getvalue())
