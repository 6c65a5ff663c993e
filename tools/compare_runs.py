"""Success (%) of several evaluation folders side by side, per path type and difficulty,
with the episodes and the Wilson 95% interval of each cell (NRNS rule, or Habitat's with
--habitat): the table an ablation in docs/results.md quotes. Each folder after the first is
also paired with it over the episodes both ran: won / lost (episodes only one of the two
succeeds in) and the two-sided sign test's p.

    python tools/compare_runs.py runs/eval_val/a runs/eval_val/b [--habitat]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from nrns.eval.episodes import DIFFICULTIES, PATH_TYPES
from nrns.eval.stats import sign_test, wilson_interval


def cell(records: list[dict], metric: str) -> str:
    if not records:
        return "-"
    wins = sum(r["metrics"][metric] for r in records)
    low, high = wilson_interval(wins, len(records))
    return f"{100 * wins / len(records):.0f} [{100 * low:.0f}, {100 * high:.0f}] n={len(records)}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=Path)
    parser.add_argument("--habitat", action="store_true", help="the Habitat rule: stop called within 1 m")
    args = parser.parse_args()
    metric = "habitat_success" if args.habitat else "success"
    settings = [(p, d) for p in PATH_TYPES for d in DIFFICULTIES]
    print("| Run | " + " | ".join(f"{p[0].upper()} {d}" for p, d in settings) + " | mean | won / lost, p |")
    print("|---|" + "---|" * (len(settings) + 2))
    first = None
    for folder in args.folders:
        records = [json.loads(line) for line in (folder / "episodes.jsonl").read_text().splitlines() if line]
        cells = [cell([r for r in records if (r["path_type"], r["difficulty"]) == s], metric) for s in settings]
        mean = 100 * sum(r["metrics"][metric] for r in records) / max(len(records), 1)
        outcome = {r["episode_id"]: r["metrics"][metric] for r in records}
        paired = ""
        if first is None:
            first = outcome
        else:
            common = outcome.keys() & first.keys()
            won = sum(outcome[e] > first[e] for e in common)
            lost = sum(outcome[e] < first[e] for e in common)
            paired = f"{won} / {lost}, {sign_test(won, lost):.2g}"
        print(f"| {folder.name} | " + " | ".join(cells) + f" | {mean:.1f} | {paired} |")


if __name__ == "__main__":
    main()
