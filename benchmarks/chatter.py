"""Chatter of vertical neighbours: period-2 oscillations on consecutive *steps*.

A cell chatters when its motion reverses every step: with Δq_k = q_{k+1} − q_k
(q = its orientation n, or its centre r), a step k is *period-2* when
Δq_k · Δq_{k+1} < 0 and both |Δq| exceed a threshold (0.5° for n, 5 nm for r);
a cell is counted as chattering when at least half of its steps are period-2.
Its amplitude is half its median |Δq| (the ±θ it flips by).

Two measurements:

* ``late``: a few hundred steps from the last checkpoint of a run file (by default a
  fresh default run of ``configs/default.toml``, 10 h), one step per `Run.advance`,
  the cells followed by id; counts among the vertical surface cells (|n_z| > 0.5).
* ``pair``: two vertical cells standing side by side on the surface, overlapping,
  one tilted by a few degrees in the plane of the pair (the scene of
  `tests/physics/test_chatter.py`), stepped by the semi-implicit scheme.

Usage::

    .venv/bin/python benchmarks/chatter.py late [--file F.h5] [--steps 200] [--dt 2]
    .venv/bin/python benchmarks/chatter.py pair [--dt 2] [--steps 60]
    .venv/bin/python benchmarks/chatter.py --json ...   # one JSON line
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

import numpy as np

THRESH_N_RAD = math.radians(0.5)
THRESH_R_UM = 0.005


def period2(q, thresh):
    """Per cell: (fraction of its steps that are period-2, median |Δq|/2).

    q: (T, M, 3) a quantity of M cells at T consecutive steps."""
    dq = np.diff(q, axis=0)                      # (T-1, M, 3)
    mag = np.linalg.norm(dq, axis=-1)            # (T-1, M)
    rev = np.sum(dq[:-1] * dq[1:], -1) < 0       # (T-2, M)
    big = (mag[:-1] > thresh) & (mag[1:] > thresh)
    frac = np.mean(rev & big, axis=0)
    return frac, 0.5 * np.median(mag, axis=0)


def chatter_summary(r, n, vertical):
    """The statistics of a trajectory: r, n (T, M, 3); vertical (M,) bool (cells counted)."""
    fn, an = period2(n, THRESH_N_RAD)
    fr, ar = period2(r, THRESH_R_UM)
    ch = (fn >= 0.5) & vertical
    chr_ = (fr >= 0.5) & vertical
    nv = int(vertical.sum())
    return {
        "n_vertical": nv,
        "chatter_fraction_tilt": float(ch.sum() / max(nv, 1)),
        "chatter_fraction_centre": float(chr_.sum() / max(nv, 1)),
        "amplitude_tilt_deg_median": float(np.degrees(np.median(an[ch]))) if ch.any() else 0.0,
        "amplitude_tilt_deg_p90": float(np.degrees(np.percentile(an[ch], 90))) if ch.any() else 0.0,
        "amplitude_centre_um_median": float(np.median(ar[chr_])) if chr_.any() else 0.0,
        "period2_steps_fraction_tilt": float(np.mean(fn[vertical])) if nv else 0.0,
        "nz_median_chattering": float(np.median(np.abs(n[-1][ch, 2]))) if ch.any() else float("nan"),
    }


def follow(run, carry, n_steps):
    """(r, n) (T, M, 3) of the cells alive through n_steps single steps, by id, and the carry."""
    ids, rs, ns = [], [], []

    def grab(c):
        a = np.asarray(c.cells.alive)
        ids.append(np.asarray(c.cells.id)[a])
        rs.append(np.asarray(c.cells.r)[a])
        ns.append(np.asarray(c.cells.n)[a])

    grab(carry)
    for _ in range(n_steps):
        carry = run.advance(carry, 1)
        grab(carry)
    common = ids[0]
    for i in ids[1:]:
        common = np.intersect1d(common, i)
    def aligned(xs):
        return np.stack([x[np.argsort(i)][np.searchsorted(np.sort(i), common)] for i, x in zip(ids, xs)])

    return aligned(rs), aligned(ns), carry


def late(path=None, steps=200, dt=None, scheme=None, seed=0, dtype=None):
    """Chatter statistics over ``steps`` steps from the last checkpoint of ``path``
    (None: run ``configs/default.toml`` first, to a temporary file)."""
    import tempfile

    from biofilm_jax.config import config_from_dict, load_config
    from biofilm_jax.io import RunFile
    from biofilm_jax.sim.run import Run, simulate

    if path is None:
        path = tempfile.mktemp(suffix=".h5")
        simulate(load_config("configs/default.toml", overrides=[f"run.seed={seed}"]), path, progress=False)
    rf = RunFile(path)
    arrays, attrs = rf.checkpoint()
    cfg = config_from_dict(rf.config)
    run_over = {}
    if dt is not None:
        run_over["dt"] = float(dt)
    if scheme is not None:
        run_over["scheme"] = scheme
    if dtype is not None:
        run_over["dtype"] = dtype
    cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, t_end=1e9, **run_over))
    run = Run(cfg)
    carry = run.restore(arrays, attrs)
    carry = run.advance(carry, 10)  # settle onto the (possibly new) step first
    r, n, _ = follow(run, carry, steps)
    vert = np.abs(n[-1, :, 2]) > 0.5
    out = chatter_summary(r, n, vert)
    out.update(file=str(path), t_s=float(attrs["t"]), steps=steps, dt_s=float(cfg.run.dt), scheme=cfg.run.scheme,
               n_cells=int(r.shape[1]))
    return out


def pair_scene(tilt_deg=3.0, gap_um=1.55, l_um=2.0, dtype=None, params=None):
    """Two vertical cells on the surface, centres gap_um apart along x (overlap 2R − gap),
    cell 0 tilted by tilt_deg in the x–z plane (toward its neighbour's far side).
    Returns (cells, params)."""
    import jax.numpy as jnp

    from biofilm_jax.params import default_params
    from biofilm_jax.sim.state import make_state

    dtype = jnp.float32 if dtype is None else dtype
    p = default_params("quasi3d", dtype=dtype) if params is None else params
    R, d0 = float(p.R), float(p.delta0)
    z = R - d0 + 0.5 * l_um
    th = math.radians(tilt_deg)
    n = np.array([[math.sin(th), 0.0, math.cos(th)], [0.0, 0.0, 1.0]])
    r = np.array([[-0.5 * gap_um, 0.0, z], [0.5 * gap_um, 0.0, z]])
    return make_state(r, n, np.full(2, l_um), 0.0, dtype=dtype), p


def pair_trajectory(cells, p, dt, steps, scheme=None):
    """(r, n) (steps + 1, 2, 3) of a scene stepped by a scheme (default semi-implicit),
    all pairs, no growth."""
    import jax
    import jax.numpy as jnp

    from biofilm_jax.physics.energy import all_pairs
    from biofilm_jax.sim.contacts import DensePairs
    from biofilm_jax.sim.schemes import SemiImplicit

    scheme = SemiImplicit() if scheme is None else scheme
    ps = DensePairs(all_pairs(cells.capacity))
    dtj = jnp.asarray(dt, cells.r.dtype)

    @jax.jit
    def step(c):
        adv = scheme.advance(c, ps, p, dtj, dtj)
        return c.replace(r=adv.r, n=adv.n)

    rs, ns = [np.asarray(cells.r)], [np.asarray(cells.n)]
    for _ in range(steps):
        cells = step(cells)
        rs.append(np.asarray(cells.r))
        ns.append(np.asarray(cells.n))
    return np.stack(rs), np.stack(ns)


def pair(dt=2.0, steps=60, tilt_deg=3.0):
    cells, p = pair_scene(tilt_deg)
    r, n = pair_trajectory(cells, p, dt, steps)
    out = chatter_summary(r[steps // 2:], n[steps // 2:], np.ones(2, bool))
    out.update(dt_s=dt, steps=steps, tilt0_deg=tilt_deg,
               final_tilts_deg=[float(np.degrees(np.arccos(min(1.0, abs(z))))) for z in n[-1, :, 2]])
    return out


def use_kink_stiffness(on=True):
    """Make the stepper add (on, the default) or leave out the near-parallel kink term
    (`stiffness.contact_kink_sums`) of its contact blocks, whatever ``schemes.mechanics_forces``
    asks for — to measure the chatter without the fix (``on=False``)."""
    from biofilm_jax.physics import stiffness
    from biofilm_jax.sim import schemes

    def gn_sums(*args, kink=None, **kwargs):
        return stiffness.contact_gn_sums(*args, kink=on, **kwargs)

    schemes.contact_gn_sums = gn_sums


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["late", "pair"])
    ap.add_argument("--file")
    ap.add_argument("--steps", type=int)
    ap.add_argument("--dt", type=float)
    ap.add_argument("--scheme")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dtype", choices=["float32", "float64"])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--kink", choices=["on", "off"], help="force the kink stiffness on/off in the stepper")
    a = ap.parse_args(argv)
    if a.kink:
        use_kink_stiffness(a.kink == "on")
    if a.what == "late":
        out = late(a.file, a.steps or 200, a.dt, a.scheme, a.seed, a.dtype)
    else:
        out = pair(a.dt or 2.0, a.steps or 60)
    if a.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:32s} {v}")


if __name__ == "__main__":
    sys.exit(main())
