"""The table of a sweep: one row per member, and the mean ± seed spread per swept value.

A row holds the member's swept values and seed, cells alive and removed at the end, the
verticalization onset (`frame.onset_time`: first frame with ≥ 5 % of surface cells
vertical), the final vertical fraction and the expansion speed of the edge
(`frame.expansion_speed`, last half of the run) — read from the member's run file by
`run.analyze_run` (without forces).  Host side.  Units: h for times, μm/h for speeds.
"""

from __future__ import annotations

import csv
import math
import os

import numpy as np

from .run import analyze_run

__all__ = ["member_row", "sweep_rows", "seed_statistics", "write_csv", "METRICS"]

#: The per-member observables of a sweep: (row key, label with unit).
METRICS = (("t_onset_h", "onset time (h)"), ("vertical_fraction", "vertical fraction at the end"),
           ("speed_um_per_h", "expansion speed (μm/h)"))


def member_row(name: str, values: dict, seed: int, path, state: str = "done") -> dict:
    """One member's row (None for what its file cannot tell; no file: only the names)."""
    row = {"name": name, **{k.split(".", 1)[-1]: v for k, v in values.items()}, "seed": seed, "state": state}
    row.update({"t_end_h": None, "n_alive": None, "n_removed": None, "t_onset_h": None,
                "vertical_fraction": None, "speed_um_per_h": None})
    if path and os.path.exists(path):
        a = analyze_run(path, forces=False, warn=False)
        row.update(t_end_h=float(a.t[-1]) / 3600, n_alive=int(a.n_alive[-1]), n_removed=int(a.n_removed[-1]),
                   t_onset_h=None if a.t_onset is None else a.t_onset / 3600,
                   vertical_fraction=float(a.vertical_fraction[-1]),
                   speed_um_per_h=float(a.speed["speed_um_per_h"]) if len(a.t) > 2 else None)
        row["file"] = str(path)
    return row


def sweep_rows(result) -> list:
    """The rows of a `sim.sweep.BatchResult` (failed members marked in ``state``)."""
    rows = []
    for m, path in zip(result.members, result.paths):
        state = f"failed: {result.failures[m.name]}" if m.name in result.failures else "done"
        rows.append(member_row(m.name, m.values, m.seed, path, state))
    return rows


def seed_statistics(rows: list, key: str) -> dict:
    """Per value of the swept ``key`` (short name, e.g. "l0_um"): for each metric, the mean,
    the seed-to-seed standard deviation (ddof = 1; nan for one seed) and the count of
    members that have it (an onset is missing where the fraction never reached 5 %)."""
    values = sorted({r[key] for r in rows})
    out = {"value": np.asarray(values, float)}
    for metric, _ in METRICS:
        mean, sd, count = [], [], []
        for v in values:
            xs = np.asarray([r[metric] for r in rows if r[key] == v and r[metric] is not None], float)
            mean.append(xs.mean() if len(xs) else math.nan)
            sd.append(xs.std(ddof=1) if len(xs) > 1 else math.nan)
            count.append(len(xs))
        out[metric] = {"mean": np.asarray(mean), "sd": np.asarray(sd), "n": np.asarray(count)}
    return out


def write_csv(rows: list, path) -> None:
    """The rows as CSV (a column per key of any row; empty where missing)."""
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: "" if r.get(k) is None else r.get(k) for k in keys})
