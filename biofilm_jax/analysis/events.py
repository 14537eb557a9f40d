"""Reorientation events (Supplementary Figs. 5, 6): every cell of every frame in one
table, tracked by id; t_r is the time of the peak in-plane contact force before |n_z|
first exceeds 0.25.  Host-side numpy (contact forces from `.forces`).

Units: μm, pN, pN/μm, s.
"""

from __future__ import annotations

import warnings

import numpy as np

from .forces import cell_contact_forces
from .frame import frame_arrays, surface_cells

__all__ = [
    "REORIENT_NZ",
    "MAX_EVENT_FRAME_INTERVAL",
    "FrameIntervalWarning",
    "track_table",
    "check_frame_interval",
    "reorientation_events",
]

#: a reorientation event is the first time |n_z| exceeds this (Supplementary Fig. 5 text)
REORIENT_NZ = 0.25
#: largest frame interval (s) at which reorientation events are resolved (see
#: `check_frame_interval`; measured in docs/analysis.md)
MAX_EVENT_FRAME_INTERVAL = 30.0


class FrameIntervalWarning(UserWarning):
    """The run's frames are too far apart to resolve reorientation events."""


def track_table(frames, params, *, forces: bool = True, progress: bool = False) -> dict:
    """All cells of all frames as one table (rows = (frame, cell)), for tracking by id.

    Args:
      frames: sequence of frame dicts (r, n, l, id, t).
      params: `Params`; forces: compute the contact forces (else F and p are NaN).
    Returns:
      dict of (rows,) arrays: ``k`` frame index, ``t`` (s), ``id``, ``nz`` (|n_z|),
      ``r`` (rows, 3) μm, ``l`` μm, ``surface`` bool, ``F`` Σ|F_xy| pN, ``p`` pN/μm;
      and ``times`` (F,) s.
    """
    R = float(params.R)
    cols = {k: [] for k in ("k", "t", "id", "nz", "r", "l", "surface", "F", "p")}
    times = []
    it = frames
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(frames, desc="forces", unit="frame")
    for k, fr in enumerate(it):
        r, n, l = frame_arrays(fr)
        M = len(l)
        times.append(float(fr["t"]))
        if forces and M:
            cf = cell_contact_forces(fr, params)
            F, p = cf["f_inplane_sum"], cf["pressure"]
        else:
            F = p = np.full(M, np.nan)
        cols["k"].append(np.full(M, k))
        cols["t"].append(np.full(M, float(fr["t"])))
        cols["id"].append(np.asarray(fr.get("id", np.arange(M)), np.int64))
        cols["nz"].append(np.abs(n[:, 2]))
        cols["r"].append(r)
        cols["l"].append(l)
        cols["surface"].append(surface_cells(r, n, l, R))
        cols["F"].append(F)
        cols["p"].append(p)
    out = {}
    for key, v in cols.items():
        out[key] = np.concatenate(v) if v else np.zeros((0, 3) if key == "r" else 0)
    out["times"] = np.asarray(times)
    return out


def check_frame_interval(times, max_interval: float = MAX_EVENT_FRAME_INTERVAL, *, warn=True,
                         rerun_key: str = "run.frame_interval_min", rerun_scale: float = 60.0,
                         unit: str = "s"):
    """Warn (`FrameIntervalWarning`) when frames are too far apart for reorientation
    events.

    t_r is the frame of the force peak before |n_z| first exceeds 0.25; the force
    builds up over minutes and collapses within about a minute once the cell tips
    (Supplementary Fig. 5), and the facilitation time t_f of the avalanches is a few
    minutes (Supplementary Fig. 8).  Frames must resolve both: the interval must be
    ≤ ``max_interval`` (default 30 s).  Measured (docs/analysis.md) by subsampling a
    run with 10-s frames: at 30 s, 89 % of the events are found, t_r within 20 s and
    p_r within 4 % for 90 % of them, and t_f is unchanged; at 60 s only 71 % of the
    events are found (cells that tip within a frame of their birth are missed) and t_f
    comes out 50 % longer; at 5 min, 29 % and 3×.

    ``rerun_key``, ``rerun_scale``: the config key the message suggests and its unit in
    the times' units, ``unit`` the times' unit (code units: "run.frame_interval", 1, "t.u.").

    Returns:
      the warning message, or None if the largest interval is fine.
    """
    dt = np.diff(np.asarray(times, float))
    if not len(dt):
        return None
    worst = float(dt.max())
    if worst <= max_interval * (1 + 1e-9):
        return None
    msg = (f"frame interval {worst:g} {unit} is coarser than {max_interval:.3g} {unit}: reorientation "
           f"times t_r, pressures p_r and the avalanche analysis are resolved only to one "
           f"frame; rerun with e.g. --set {rerun_key}={max_interval / rerun_scale:g}")
    if warn:
        warnings.warn(msg, FrameIntervalWarning, stacklevel=2)
    return msg


def reorientation_events(table: dict, nz_threshold: float = REORIENT_NZ) -> dict:
    """Reorientation events: per cell, the force peak before |n_z| first exceeds 0.25.

    For each cell id that is seen with |n_z| ≤ threshold and later with |n_z| >
    threshold, t_r is the frame time of the largest Σ_j|F_ij,xy| among its frames
    before the first crossing (Supplementary Fig. 5: "the time of the peak force prior
    to the cell exceeding ... n_z > 0.25"); cells first seen above the threshold (born
    vertical) give no event.  Vectorised over the table (sorted by id, frame; group
    reductions with ``ufunc.reduceat``).  Ties take the earliest frame.

    Args:
      table: from `track_table` (needs k, t, id, nz, r, l, F, p).
    Returns:
      dict of (E,) arrays, sorted by t_r: ``id``, ``t_r`` (s), ``k_r`` frame index,
      ``r`` (E, 3) position at t_r (μm), ``l`` length at t_r (μm), ``F_r`` Σ|F_xy| at
      t_r (pN), ``p_r`` surface pressure at t_r (pN/μm, Supplementary Fig. 6),
      ``t_cross`` first frame time with |n_z| > threshold (s).
    """
    names = ("id", "t_r", "k_r", "r", "l", "F_r", "p_r", "t_cross")
    ids = np.asarray(table["id"])
    if not len(ids):
        return {k: np.zeros((0, 3) if k == "r" else 0) for k in names}
    order = np.lexsort((table["k"], ids))
    sid = ids[order]
    nz = np.asarray(table["nz"])[order]
    F = np.asarray(table["F"], float)[order]
    F = np.where(np.isfinite(F), F, -np.inf)
    start = np.r_[0, np.nonzero(np.diff(sid))[0] + 1]
    grp = np.repeat(np.arange(len(start)), np.diff(np.r_[start, len(sid)]))
    rows = np.arange(len(sid))
    big = len(sid) + 1
    first_above = np.minimum.reduceat(np.where(nz > nz_threshold, rows, big), start)
    has = (first_above < big) & (first_above > start)          # crossed, after a frame below
    before = rows < first_above[grp]
    Fm = np.where(before, F, -np.inf)
    fmax = np.maximum.reduceat(Fm, start)
    at_peak = before & (Fm == fmax[grp])
    peak = np.minimum.reduceat(np.where(at_peak, rows, big), start)
    g = np.nonzero(has & (peak < big))[0]
    pk, fa = order[peak[g]], order[first_above[g]]
    t = np.asarray(table["t"], float)
    ev = {"id": ids[pk], "t_r": t[pk], "k_r": np.asarray(table["k"])[pk],
          "r": np.asarray(table["r"], float)[pk], "l": np.asarray(table["l"], float)[pk],
          "F_r": np.asarray(table["F"], float)[pk], "p_r": np.asarray(table["p"], float)[pk],
          "t_cross": t[fa]}
    s = np.argsort(ev["t_r"], kind="stable")
    return {k: v[s] for k, v in ev.items()}
