"""Plots, drawn with matplotlib's Agg canvas (no display, no global pyplot state):
evaluation results (Success and SPL per setting with their 95% intervals, for one
evaluation or for every row of a sweep) and training curves."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from nrns.eval.episodes import DIFFICULTIES, PATH_TYPES
from nrns.runinfo import atomic_write_bytes

PANELS = (("success", "Success (%)"), ("spl", "SPL (%)"))  # the NRNS rule, as the paper's tables


def plot_results(path: Path, tables: dict[str, dict]) -> None:
    """``path`` (PNG): a panel per metric and path type; per difficulty one bar per table
    (``tables``: label -> `nrns.eval.runner.summarise` output; a single unlabelled table
    draws no legend), the interval as its error bar."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 6.5), layout="constrained")
    axes = figure.subplots(len(PANELS), len(PATH_TYPES), sharey=True, squeeze=False)
    width = 0.8 / max(len(tables), 1)
    x = np.arange(len(DIFFICULTIES))
    for row, (metric, title) in enumerate(PANELS):
        for column, path_type in enumerate(PATH_TYPES):
            ax = axes[row][column]
            for number, (label, table) in enumerate(tables.items()):
                entries = [table.get((path_type, d)) for d in DIFFICULTIES]
                mean = np.array([100 * e[metric] if e else np.nan for e in entries])
                low = np.array([100 * e[f"{metric}_low"] if e else np.nan for e in entries])
                high = np.array([100 * e[f"{metric}_high"] if e else np.nan for e in entries])
                ax.bar(x + (number - (len(tables) - 1) / 2) * width, mean, width, label=label or None)
                ax.errorbar(
                    x + (number - (len(tables) - 1) / 2) * width,
                    mean,
                    yerr=[mean - low, high - mean],
                    fmt="none",
                    ecolor="black",
                    capsize=2,
                    linewidth=0.8,
                )
            counts = [
                sorted({t[(path_type, d)]["episodes"] for t in tables.values() if (path_type, d) in t})
                for d in DIFFICULTIES
            ]
            ax.set_xticks(x, [f"{d}\nn={'/'.join(map(str, n)) or 0}" for d, n in zip(DIFFICULTIES, counts)])
            ax.set_ylim(0, 105)
            ax.set_title(f"{path_type.capitalize()} paths: {title}")
            ax.grid(axis="y", alpha=0.3)
    if len(tables) > 1 or next(iter(tables), ""):
        figure.legend(*axes[0][0].get_legend_handles_labels(), loc="outside lower center", ncols=min(len(tables), 4))
    figure.suptitle("NRNS rule (within 1 m at the end); bars: 95% intervals (Wilson for Success, bootstrap for SPL)")
    _save(figure, path)


def plot_curves(path: Path, rows: list[dict[str, str]]) -> None:
    """``path`` (PNG): the losses (training by step, validation by epoch) and every other
    logged metric over the epochs (``rows``: the lines of Lightning CSV logs, oldest first)."""
    from matplotlib.figure import Figure

    names = sorted({k for row in rows for k, v in row.items() if v not in ("", None) and k not in ("epoch", "step")})
    others = [n for n in names if not n.endswith("/loss")]
    panels = ["loss", *others]
    columns = min(len(panels), 4)
    figure = Figure(figsize=(3.2 * columns, 2.6 * math.ceil(len(panels) / columns)), layout="constrained")
    axes = figure.subplots(math.ceil(len(panels) / columns), columns, squeeze=False).flatten()
    for ax, panel in zip(axes, panels):
        for name in [n for n in names if n.endswith("/loss")] if panel == "loss" else [panel]:
            by = "step" if name.startswith("train/") else "epoch"
            points = [(float(r[by]), float(r[name])) for r in rows if r.get(name) not in ("", None)]
            if points:
                ax.plot(*zip(*points), marker="." if by == "epoch" else None, label=name)
        ax.set_title(panel, fontsize=9)
        ax.set_xlabel("step (train) / epoch (val)" if panel == "loss" else "epoch", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        if panel == "loss":
            ax.legend(fontsize=7)
    for ax in axes[len(panels) :]:
        ax.set_visible(False)
    _save(figure, path)


def _save(figure, path: Path) -> None:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100, metadata={"Software": None})
    atomic_write_bytes(Path(path), buffer.getvalue())
