"""``biofilm-jax bench``: speed of the colony step (not a test; prints figures).

For colonies of about 100, 1,000 and 5,000 surface cells (a packed disc of
horizontal cells of random length and slightly random orientation, as in a
growing colony), for each dtype and scheme: compile time (first call, alone),
then the median of ``repeats`` timed chunks of ``steps`` steps (with
``block_until_ready``), reported as ms per step, cell-steps per second and
wall time per simulated minute at the config's dt; also the jax-md pairs, the
listed contacts (`contacts`) and the prunes in the last chunk, and the peak resident
memory of the process after the row (host memory, not a GPU's) in two forms: KB/cell,
the peak above the process before the first row divided by the row's cells (fixed costs
included: the compiler's ~360 MB working memory, the scene), and ΔKB/cell, the peak's
growth from the previous, smaller size of the same dtype and scheme divided by the
growth in cells — what one more cell costs.  The peak is a high-water mark, so ΔKB/cell
means something only where the previous row set its own peak (sizes in increasing
order, the first dtype and scheme).
"""

from __future__ import annotations

import resource
import sys
import time

import numpy as np

__all__ = ["bench", "time_step"]


def time_step(run, carry, steps: int, repeats: int, warmup: int = 0) -> dict:
    """Compile time and median wall time per step of ``run.chunk(carry, steps)``.

    First ``warmup`` steps are run untimed (`run.Run.advance`, buffers grown as needed),
    so that the timed chunks start from a relaxed state, not from a scene's initial
    overlaps (which re-prune the contact list nearly every step).  The first timed call
    (compile + one chunk) is timed alone; then ``repeats`` chunks from the same state,
    each with ``block_until_ready``.  Returns a row: ms_per_step (median), min/max,
    compile_s (the first call less one median chunk), pairs (jax-md), contacts
    (listed), prunes (per chunk), capacity.
    """
    import jax

    if warmup:
        carry = run.advance(carry, warmup)
    cap = carry.cells.capacity
    t0 = time.perf_counter()
    c1, _ = run.chunk(carry, steps)
    jax.block_until_ready(c1.cells.r)
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        c1, ps = run.chunk(carry, steps)
        jax.block_until_ready(c1.cells.r)
        times.append(time.perf_counter() - t0)
    per_step = float(np.median(times)) / steps
    return dict(ms_per_step=1e3 * per_step, ms_min=1e3 * min(times) / steps, ms_max=1e3 * max(times) / steps,
                compile_s=first - per_step * steps, capacity=cap, pairs=int(np.sum(np.asarray(ps.nbrs.idx[0]) < cap)),
                contacts=int(np.sum(np.asarray(ps.contacts.pairs[0]) < cap)), prunes=int(ps.contacts.n_prunes))


HEADER = (f"{'cells':>6} {'dtype':>8} {'scheme':>14} {'compile/s':>9} {'ms/step':>8} "
          f"{'cell-steps/s':>12} {'s per sim-min':>13} {'pairs':>8} {'contacts':>8} {'prunes':>6} {'dt/s':>6} {'peak MB':>8} {'KB/cell':>7} {'ΔKB/cell':>8}")


def bench(sizes=(100, 1000, 5000), dtypes=("float32", "float64"), schemes=("semi_implicit", "euler"),
          steps=150, repeats=5, mode="quasi3d", dt=None, scene=None, warmup=100, out=print):
    """Time the colony step; print one row per (size, dtype, scheme). Returns the rows.

    The cells are a packed disc of about each of ``sizes`` cells (`scenes.packed_colony`),
    or, with ``scene`` = (r, n, l) (`scenes.load_scene`), exactly those cells (sizes
    ignored).  They start at the capacity bucket ≥ 1.25 × M (`capacity.capacity_at_least`), in the config's
    default parameters of ``mode`` (growth and division included, as in a run).
    ``warmup`` untimed steps relax the cells first; a timed chunk of ``steps`` steps
    is one frame of the default run (150 steps of 2 s), which starts, as in a run, with
    a rebuild of the jax-md list and a prune of the contact list.  Where the scheme is
    unstable at the config's dt on these cells (explicit Euler at 2 s), dt is halved
    until it is not; the row's ``dt`` says which it ran at.
    """
    import jax

    rows = []
    out(f"device: {jax.devices()[0].platform} ({jax.devices()[0].device_kind}), {len(jax.devices())} device(s)")
    out(HEADER)
    base = peak_rss_mb()
    for dtype_name in dtypes:
        if dtype_name == "float64":
            jax.config.update("jax_enable_x64", True)
        for scheme in schemes:
            for n_cells in ([None] if scene is not None else sizes):
                row = _bench_row(n_cells, scene, dtype_name, scheme, mode, dt, steps, repeats, warmup)
                peak = peak_rss_mb()
                prev = rows[-1] if rows and (rows[-1]["dtype"], rows[-1]["scheme"]) == (dtype_name, scheme) else None
                row.update(peak_rss_mb=peak, rss_base_mb=base, kb_per_cell=1e3 * (peak - base) / row["cells"],
                           kb_per_added_cell=(1e3 * (peak - prev["peak_rss_mb"]) / (row["cells"] - prev["cells"])
                                              if prev is not None and row["cells"] > prev["cells"] else None))
                rows.append(row)
                marginal = row["kb_per_added_cell"]
                out(f"{row['cells']:6d} {dtype_name:>8} {scheme:>14} {row['compile_s']:9.2f} {row['ms_per_step']:8.3f} "
                    f"{row['cell_steps_per_s']:12.3g} {row['s_per_sim_min']:13.3f} {row['pairs']:8d} "
                    f"{row['contacts']:8d} {row['prunes']:6d} {row['dt']:6.3g} {row['peak_rss_mb']:8.0f} {row['kb_per_cell']:7.1f} "
                    f"{'—' if marginal is None else f'{marginal:.1f}':>8}")
    return rows


def peak_rss_mb() -> float:
    """The process's peak resident memory so far (MB; host memory, not a GPU's)."""
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / 1024.0 if sys.platform != "darwin" else kb / 2**20


def _bench_row(n_cells, scene, dtype_name, scheme, mode, dt, steps, repeats, warmup, halvings=8):
    """One row of `bench`; at a dt the scheme cannot take on these cells (a step too large
    or a non-finite state in the warm-up or the timed chunks), dt is halved (at most
    ``halvings`` times) and the row reports the dt it ran at."""
    import jax
    import jax.numpy as jnp

    from ..config import parse_config
    from ..errors import SimulationError
    from .colony import new_carry
    from .capacity import capacity_at_least
    from .run import Run
    from .scenes import packed_colony
    from .state import make_state

    dtype = jnp.float64 if dtype_name == "float64" else jnp.float32
    for attempt in range(halvings + 1):
        cfg = parse_config({"model": {"mode": mode},
                            "run": {"scheme": scheme, "dtype": dtype_name, **({"dt_s": dt} if dt else {})}})
        dt = float(cfg.run.dt)
        r, n, l = scene if scene is not None else packed_colony(n_cells, cfg.params)
        m = len(l)
        cap = capacity_at_least(1.25 * m)  # the capacity a run holding m cells would have
        state = make_state(r, n, l, float(cfg.params.alpha_mean), capacity=cap, dtype=dtype)
        carry = new_carry(state, h=cfg.run.dt, next_id=m, event_size=cap)
        run = Run(cfg, dtype, jax.random.PRNGKey(0))
        run.regrid(carry)
        try:
            row = dict(cells=m, dtype=dtype_name, scheme=scheme, **time_step(run, carry, steps, repeats, warmup))
            break
        except SimulationError:
            if attempt == halvings:
                raise
            dt = 0.5 * dt
    row.update(cell_steps_per_s=m / (1e-3 * row["ms_per_step"]),
               s_per_sim_min=1e-3 * row["ms_per_step"] * 60.0 / dt, dt=dt)
    return row
