"""Where the colony step's time goes: each piece of one step jitted alone, on one scene.

    python benchmarks/profile_step.py [SCENE.npz | N] [--dtype float32] [--scheme S] [--dt-s DT] [--repeats 20]

SCENE.npz: arrays r, n, l (μm), e.g. from ../shared/perf/make_scene.py; N: a packed disc
of about N cells (`scenes.packed_colony`).  Prints the median ms of each piece (compile
apart, ``block_until_ready``; ``--clock cpu``: CPU time of all threads) and of the whole step inside a 20-step chunk.  A measuring
tool, not a test.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np


CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
CLOCK = time.perf_counter


def timed(f, *args, repeats=20):
    import jax

    out = f(*args)
    jax.block_until_ready(out)
    times = []
    for _ in range(repeats):
        t0 = CLOCK()
        jax.block_until_ready(f(*args))
        times.append(CLOCK() - t0)
    return 1e3 * float(np.median(times)), out


def relaxed_run(scene: str, dtype_name: str, scheme: str, warmup: int, dt_s: float | None = None):
    """(cfg, run, carry, m, capacity): a `Run` of the default config on a scene (an .npz of
    r, n, l, or the size of a packed disc), at the capacity a run holding its m cells would
    have, after ``warmup`` untimed steps that relax the scene's initial overlaps (as the
    ceiling does); ``dt_s``: the step (s), default the config's (2 s; explicit Euler needs
    ≤ 0.5 s on a packed scene).  Shared by the measuring tools in this folder."""
    import jax

    from biofilm_jax.config import parse_config
    from biofilm_jax.sim import colony
    from biofilm_jax.sim.capacity import capacity_at_least
    from biofilm_jax.sim.run import Run, run_dtype
    from biofilm_jax.sim.scenes import load_scene, packed_colony
    from biofilm_jax.sim.state import make_state

    dtype = run_dtype(dtype_name)
    cfg = parse_config({"run": {"dtype": dtype_name, "scheme": scheme, **({"dt_s": dt_s} if dt_s else {})}})
    r, n, l = load_scene(scene) if scene.endswith(".npz") else packed_colony(int(scene), cfg.params)
    m = len(l)
    cap = capacity_at_least(1.25 * m)
    cells = make_state(r, n, l, float(cfg.params.alpha_mean), capacity=cap, dtype=dtype)
    carry = colony.new_carry(cells, h=cfg.run.dt, next_id=m, event_size=cap)
    run = Run(cfg, dtype, jax.random.PRNGKey(0))
    run.regrid(carry)
    return cfg, run, run.advance(carry, warmup), m, cap


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default="1000")
    ap.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    ap.add_argument("--scheme", default="semi_implicit")
    ap.add_argument("--dt-s", type=float, help="step (s); default the config's 2 s (Euler needs <= 0.5 s)")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=100, help="untimed steps first, to relax the cells")
    ap.add_argument("--clock", default="wall", choices=sorted(CLOCKS),
                    help="wall time, or the process's CPU time (all threads; less sensitive to other load)")
    args = ap.parse_args(argv)
    global CLOCK
    CLOCK = CLOCKS[args.clock]

    import jax
    import jax.numpy as jnp

    sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
    from biofilm_jax.physics.energy import contact_energy, pair_closest
    from biofilm_jax.physics.mobility import friction_coefficients
    from biofilm_jax.physics.pair_sums import contact_terms
    from biofilm_jax.physics.stiffness import contact_gn_sums, surface_forces_and_hessian
    from biofilm_jax.sim import colony, schemes
    from biofilm_jax.sim.run import run_dtype

    dtype = run_dtype(args.dtype)
    cfg, run, carry, m, cap = relaxed_run(args.scene, args.dtype, args.scheme, args.warmup, args.dt_s)
    cells = carry.cells
    p, dt = run.params, jnp.asarray(cfg.run.dt, dtype)
    new, ps = run.chunk(carry, 1)
    ps0 = ps
    pairs = ps.contacts.pairs
    rows = []

    def piece(name, f, *a):
        ms, out = timed(jax.jit(f), *a, repeats=args.repeats)
        rows.append((name, ms))
        return out

    stale = dataclasses.replace(ps0, contacts=dataclasses.replace(ps0.contacts, stale=jnp.asarray(True)))
    piece("refresh (re-prune: jax-md update + prune)", lambda c, s: s.refresh(c, p)[1], cells, stale)
    piece("refresh (no prune needed)", lambda c, s: s.refresh(c, p)[1], new.cells, ps0)  # the list's own state
    closest = piece("closest points of the contact pairs", lambda c: pair_closest(c.r, c.n, c.l, c.alive, pairs),
                    cells)
    piece("contact forces (grad of contact energy)", lambda c: jax.grad(contact_energy, argnums=(0, 1))(
        c.r, c.n, c.l, c.alive, p, pairs, closest), cells)
    piece("surface forces + (z, n_z) Hessian", lambda c: surface_forces_and_hessian(c.r, c.n, c.l, p), cells)
    piece("Gauss-Newton contact blocks", lambda c: contact_gn_sums(c.r, c.n, c.l, c.alive, p, pairs, closest),
          cells)
    piece("contact terms: forces + blocks + kink, one gather (pair_sums)",
          lambda c: contact_terms(c.r, c.n, c.l, c.alive, p, pairs), cells)
    piece("friction coefficients (S15)", lambda c: friction_coefficients(c.r, c.n, c.l, p), cells)
    piece("mechanics_forces (all of the above, fused)", lambda c: schemes.mechanics_forces(c, pairs, p), cells)
    scheme = schemes.scheme_named(args.scheme)
    piece(f"{args.scheme} displace (forces + solve)", lambda c: scheme.displace(c, pairs, p, dt), cells)
    piece("colony_step (whole step)", lambda cr, s: colony.colony_step(cr, s, p, dt, run.key, run.opts), carry, ps0)
    ms150, _ = timed(lambda cr: run.chunk(cr, 150), carry, repeats=max(3, args.repeats // 4))
    rows.append(("run_chunk of 150 steps (one default frame), per step", ms150 / 150))

    print(f"{m} cells, capacity {cap}, {args.dtype}, {args.scheme}, contact pairs "
          f"{int(np.sum(np.asarray(pairs[0]) < cap))}, jax-md pairs {int(np.sum(np.asarray(ps0.nbrs.idx[0]) < cap))}")
    for name, ms in rows:
        print(f"  {ms:8.3f} ms  {name}")


if __name__ == "__main__":
    main()
