"""Figures of a sweep: each metric against the swept parameter, mean ± seed spread.

`plot_sweep(rows, key)` takes the rows of `analysis.sweep.sweep_rows` and the swept key's
short name (e.g. "l0_um") and returns a matplotlib Figure with one panel per metric of
`analysis.sweep.METRICS` (onset time, final vertical fraction, expansion speed): every
member as a dot, the mean over seeds as a line with ± one seed-to-seed s.d.
`plot_sweep_files` writes it (one PNG per swept key) into a folder.
"""

from __future__ import annotations

import os

import numpy as np

from ..analysis.sweep import METRICS, seed_statistics
from . import pyplot

__all__ = ["plot_sweep", "plot_sweep_files"]


def plot_sweep(rows: list, key: str, extra=None):
    """One panel per metric against ``key``; ``extra``: optional {metric: (x, y, label)}
    curves to draw beside the data (e.g. a single-cell threshold on a twin axis)."""
    plt = pyplot()
    stats = seed_statistics(rows, key)
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4.6 * len(METRICS), 3.8), squeeze=False)
    for ax, (metric, label) in zip(axes[0], METRICS):
        xs = [r[key] for r in rows if r[metric] is not None]
        ys = [r[metric] for r in rows if r[metric] is not None]
        ax.plot(xs, ys, "o", color="0.6", ms=4, label="members")
        s = stats[metric]
        ok = s["n"] > 0
        ax.errorbar(stats["value"][ok], s["mean"][ok], yerr=np.nan_to_num(s["sd"][ok]), color="C3", capsize=3,
                    marker="s", ms=4, label="mean ± seed s.d.")
        if extra and metric in extra:
            x, y, lab = extra[metric]
            twin = ax.twinx()
            twin.plot(x, y, "--", color="C0", label=lab)
            twin.set_ylabel(lab, color="C0")
        ax.set_xlabel(key)
        ax.set_ylabel(label)
        n_seeds = max([int(n) for n in s["n"]] or [0])
        ax.set_title(f"{label} (≤ {n_seeds} seeds per value)", fontsize=9)
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig


def plot_sweep_files(rows: list, keys, out_dir) -> list:
    """``sweep_<key>.png`` for each swept key, in ``out_dir``; returns the paths."""
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for key in keys:
        fig = plot_sweep(rows, key)
        path = os.path.join(out_dir, f"sweep_{key}.png")
        fig.savefig(path, dpi=110)
        pyplot().close(fig)
        paths.append(path)
    return paths
