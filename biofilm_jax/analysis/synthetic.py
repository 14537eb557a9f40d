"""Synthetic frames and run files with known answers: the data of the analysis, render
and command-line tests, and a way to check an analysis by hand.

A frame is a dict as `biofilm_jax.io.RunFile.frame` returns it: ``r`` (M, 3) centres
(μm), ``n`` (M, 3) unit orientations, ``l`` (M,) cylinder lengths (μm), ``alpha``
(M,) growth rates (1/s), ``id``, ``parent`` (M,) int, ``t_birth`` (M,) s, and
optionally ``t`` (s).  R is the seed's cell radius, 0.8 μm, unless given.
"""

from __future__ import annotations

import math

import numpy as np

from ..io import RunWriter
from ..params import seed_defaults

__all__ = ["SEED_R", "cells", "write_run", "ring", "expanding_frames", "planted_event_frames", "lineage_frames",
           "two_cells"]

#: the seed's cell radius (μm), the R of every builder here unless given
SEED_R = seed_defaults("quasi3d")["R"]
_H = 3600.0


def cells(r, n, l, ids=None) -> dict:
    """A frame dict of M cells: r (M, 3) μm, n (M, 3) (normalised here), l (M,) μm;
    ids (M,) int (default 0..M−1); α = 1e-4 1/s, no parents, born at t = 0."""
    r, n, l = np.asarray(r, float).reshape(-1, 3), np.asarray(n, float).reshape(-1, 3), np.asarray(l, float)
    m = len(l)
    return {"r": r, "n": n / np.linalg.norm(n, axis=1, keepdims=True), "l": l,
            "alpha": np.full(m, 1e-4), "id": np.arange(m) if ids is None else np.asarray(ids),
            "parent": -np.ones(m, int), "t_birth": np.zeros(m)}


def write_run(path, frames, times=None, config=None, n_div=None) -> str:
    """Write frames (dicts of `cells`) as a run file; returns the path.

    Args:
      times: (F,) frame times (s), default 600 s apart from 0.
      config: the stored config, default quasi-3D with R = 0.8 μm and one founder
        (`biofilm_jax.analysis.params_from_config` fills in the seed's other values).
      n_div: (F,) cumulative divisions per frame, default the frame index.
    """
    cfg = config if config is not None else {"mode": "quasi3d", "params": {"R": SEED_R},
                                             "init": {"n_cells": 1}}
    times = 600.0 * np.arange(len(frames)) if times is None else times
    w = RunWriter(str(path), cfg, mode="w")
    for k, (t, c) in enumerate(zip(times, frames)):
        w.write_frame(float(t), c, 0, k if n_div is None else n_div[k])
    w.close()
    return str(path)


def ring(centre, radius, count, z=None, vertical=True, l=1.0, R=SEED_R):
    """``count`` cells evenly on a circle of ``radius`` (μm) about ``centre`` (2,) μm,
    touching the surface (0.05 μm deep): vertical, or horizontal and tangential.
    Returns (r (count, 3), n (count, 3), l (count,))."""
    ang = 2 * np.pi * np.arange(count) / count
    xy = np.asarray(centre) + radius * np.stack([np.cos(ang), np.sin(ang)], 1)
    if vertical:
        zz = R - 0.05 + 0.5 * l if z is None else z
        n = np.tile([0.0, 0.0, 1.0], (count, 1))
    else:
        zz = R - 0.05 if z is None else z
        n = np.stack([-np.sin(ang), np.cos(ang), 0 * ang], 1)     # tangential
    return np.column_stack([xy, np.full(count, zz)]), n, np.full(count, l)


def expanding_frames(v_um_per_h, times, r0=3.0, R=SEED_R):
    """A disc of cells whose edge R_B is r0 + v t exactly (μm, t in s, v in μm/h):
    40 vertical cells on the rim (footprint radius R, so centres at R_B − R) and 12
    horizontal ones at half that radius; vertical fraction 40/52 in every frame."""
    frames = []
    for t in times:
        rb = r0 + v_um_per_h * t / _H
        rv, nv, lv = ring((0.0, 0.0), rb - R, 40, R=R)
        ri, ni, li = ring((0.0, 0.0), 0.5 * (rb - R), 12, vertical=False, R=R)
        frames.append(cells(np.vstack([rv, ri]), np.vstack([nv, ni]), np.r_[lv, li]))
    return frames


def planted_event_frames(dt=30.0, R=SEED_R):
    """One planted reorientation event (Supplementary Fig. 5), frames ``dt`` s apart.

    Cell A (id 10) is squeezed end-on by cell B (id 11): their overlap δ(k) peaks at
    frame 4, A's |n_z| first exceeds 0.25 at frame 7.  C (id 12) is vertical from birth
    (frame 2), D (id 13) stays flat: neither reorients.

    Returns (frames, times (10,) s, deltas (10,) μm, l μm).
    """
    l = 2.0
    deltas = [0.0, 0.02, 0.05, 0.08, 0.12, 0.09, 0.05, 0.03, 0.02, 0.0]
    nzA = [0, 0, 0, 0, 0, 0.1, 0.2, 0.3, 0.8, 0.95]
    frames = []
    for k, (d, nz) in enumerate(zip(deltas, nzA)):
        xB = l + 2 * R - d if d > 0 else l + 2 * R + 0.5
        r = [[0.0, 0.0, R - 0.03], [xB, 0.0, R - 0.03], [30.0, 0, 1.75], [-30.0, 0, R - 0.03]]
        nA = [math.sqrt(1 - nz**2), 0.0, nz]
        n = [nA, [1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]]
        ids = [10, 11, 12, 13]
        if k < 2:                                   # C not born yet
            r, n, ids = r[:2] + r[3:], n[:2] + n[3:], [10, 11, 13]
        frames.append(dict(cells(r, n, [l] * len(ids), ids), t=dt * k))
    return frames, dt * np.arange(len(frames)), deltas, l


def two_cells(shift=0.0, R=SEED_R) -> dict:
    """A horizontal cell (along x) at x = shift and a vertical cell at x = 4 + shift (μm),
    both 0.1 μm into the surface, ℓ = 2 μm."""
    return cells([[shift, 0.0, R - 0.1], [4.0 + shift, 0.0, R - 0.1 + 1.0]],
                 [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], [2.0, 2.0])


def lineage_frames() -> list:
    """Three frames of 4 horizontal, 32 (20 vertical) and 52 (40 vertical) cells, with
    ids, parents (each frame's cells children of the previous frame's) and birth times
    (s) — for the viewer and the export."""
    f0 = cells(*ring((0, 0), 2.0, 4, vertical=False))
    rv, nv, lv = ring((0, 0), 3.0, 20)
    rh, nh, lh = ring((0, 0), 6.0, 12, vertical=False)
    f1 = cells(np.vstack([rv, rh]), np.vstack([nv, nh]), np.r_[lv, lh], ids=np.arange(10, 42))
    f1["parent"] = np.arange(32) % 4
    f1["t_birth"] = np.linspace(100.0, 500.0, 32)
    f2 = expanding_frames(1.0, [0.0])[0]
    f2["id"] = np.arange(100, 152)
    f2["parent"] = 10 + np.arange(52) % 32
    f2["t_birth"] = np.full(52, 900.0)
    return [f0, f1, f2]
