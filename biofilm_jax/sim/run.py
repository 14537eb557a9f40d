"""Host driver of a colony run: chunks, capacity growth, neighbour lists, files.

`simulate` grows a colony from its founders to ``run.t_end`` in jitted chunks
of one frame interval each (`colony.run_chunk`).  Between chunks it

* checks every overflow flag — cell slots, event buffers, the neighbour
  list — and, if one is set, grows that buffer (capacity ×2) and *redoes*
  the chunk from its start state, so no cell and no event is ever dropped;
* checks the state for NaN/Inf and, if found, replays the chunk step by step
  to report the first bad step (time, cell id, quantity);
* writes the frame, the events and a checkpoint to the HDF5 run file, and
  flushes it.

Resuming (`resume`) restores the checkpoint — state, capacity, neighbour
grid — and continues; because each chunk rebuilds its neighbour list from
its start state and growth rates are keyed by cell id, a resumed run
reproduces the uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

__all__ = ["simulate", "resume", "RunResult", "initial_carry", "summarize_cells", "StepTooLargeError"]

#: Largest displacement (in units of R) any point of a cell may make in one step: an
#: unstable step grows geometrically and crosses it within a few steps, while the fast but
#: physical relaxation of a detached cell in full 3D (≈ 1 μm/s) stays below it.
MAX_MOVE = 2.0


#: jax-md's own skin (dr_threshold, μm).  The jax-md list is consulted only when the
#: contact list is re-pruned — by then a division has almost always moved a cell by
#: ~1 μm, so it is rebuilt anyway — and a small skin keeps its bins and rebuilds small.
JAXMD_SKIN = 0.05


class StepTooLargeError(FloatingPointError):
    """A cell moved more than MAX_MOVE·R in one step: dt is too large to be trusted."""


@dataclasses.dataclass
class RunResult:
    """What a run returns: the file, the final live cells and a summary."""

    path: str | None
    t: float
    cells: dict
    summary: dict
    wall_time: float


def _dtype(name):
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_numpy_dtype_promotion", "standard")
    if name == "float64":
        jax.config.update("jax_enable_x64", True)
        return jnp.float64
    return jnp.float32


def initial_carry(cfg, dtype, capacity: int, key):
    """Founders (config [init]) in a carry of the given capacity."""
    import jax
    import jax.numpy as jnp

    from .colony import SimCarry, empty_events
    from ..physics.growth import alpha_for_ids
    from .state import make_state

    p = cfg.params
    m = cfg.init.n_cells
    side = int(math.ceil(math.sqrt(m)))
    k = np.arange(m)
    xy = np.stack([k % side, k // side], 1).astype(float) * cfg.init.spacing
    xy -= xy.mean(0)
    phi = np.array(jax.random.uniform(jax.random.split(key)[1], (m,), minval=0, maxval=np.pi))
    phi[0] = 0.0
    n = np.stack([np.cos(phi), np.sin(phi), np.zeros(m)], 1)
    z = float(p.R) - float(p.delta0)
    r = np.c_[xy, np.full(m, z)]
    state = make_state(r, n, float(p.l0), 0.0, capacity=capacity, dtype=dtype)
    pd = p.astype(dtype)
    alpha = alpha_for_ids(key, state.id, pd)
    state = state.replace(alpha=jnp.where(state.alive, alpha, 0.0))
    return SimCarry(cells=state, t=jnp.asarray(0.0, dtype), next_id=jnp.int32(m),
                    n_removed=jnp.int32(0), n_divisions=jnp.int32(0),
                    slot_overflow=jnp.asarray(False), max_move=jnp.asarray(0.0, dtype),
                    events=empty_events(max(64, capacity), dtype), h=jnp.asarray(cfg.run.dt, dtype),
                    n_substeps=jnp.int32(0), n_failed=jnp.int32(0))


def _grow_capacity(carry, capacity):
    import jax.numpy as jnp

    c = carry.cells
    pad = capacity - c.capacity

    def p(x, fill):
        return jnp.concatenate([x, jnp.full((pad,) + x.shape[1:], fill, x.dtype)])

    n_pad = jnp.zeros((pad, 3), c.n.dtype).at[:, 0].set(1.0)
    cells = c.replace(r=p(c.r, 0.0), n=jnp.concatenate([c.n, n_pad]), l=p(c.l, 0.0),
                      alpha=p(c.alpha, 0.0), alive=p(c.alive, False), id=p(c.id, -1),
                      parent=p(c.parent, -1), t_birth=p(c.t_birth, 0.0))
    return dataclasses.replace(carry, cells=cells)


def summarize_cells(cells: dict, R: float) -> dict:
    """Counts of a frame's live cells: surface-touching, vertical fraction (n_z > 0.5)."""
    r, n, l = cells["r"], cells["n"], cells["l"]
    touching = r[:, 2] - 0.5 * l * np.abs(n[:, 2]) < R
    vertical = np.abs(n[:, 2]) > 0.5
    ns = int(touching.sum())
    return {"n_alive": int(len(l)), "n_surface": ns,
            "vertical_fraction": float((vertical & touching).sum() / ns) if ns else 0.0}


class _Run:
    """State of one run on the host (buffers, grid, file)."""

    def __init__(self, cfg, dtype, key):
        from .colony import StepOptions

        self.cfg, self.dtype, self.key = cfg, dtype, key
        self.params = cfg.params.astype(dtype)
        self.opts = StepOptions(mode=cfg.mode, scheme=cfg.run.scheme, tol=float(cfg.run.tol),
                                max_substeps=int(cfg.run.max_substeps),
                                division_angle_sd=float(cfg.run.division_angle_sd))
        from .neighbors import contact_cutoff

        self.skin = float(cfg.run.skin)
        # centre distance at which two cells can come within 2R + skin (2% above ℓ_div:
        # a step may carry a cell slightly past it before it divides)
        self.cutoff = contact_cutoff(float(cfg.params.R), 1.02 * float(cfg.params.l_div)) + self.skin
        self.pairs_per_slot = 32    # jax-md list: ~24 per cell in a packed vertical core
        self.contacts_per_slot = 4  # contact list: ~3 per cell (pairs within 2R + skin)
        self.cell_capacity = 32     # cells per bin of jax-md's cell list (~18 in a vertical core)

    def regrid(self, carry):
        from .neighbors import NeighborGrid

        c = carry.cells
        alive = np.asarray(c.alive)
        xy = np.asarray(c.r)[alive, :2]
        centre = self.centre if hasattr(self, "centre") else None
        self.grid = NeighborGrid.build(xy, c.capacity, self.cutoff, JAXMD_SKIN, centre=centre)
        self.centre = self.grid.centre  # the colony's origin stays put for the whole run
        self.allocate(carry)

    def allocate(self, carry):
        """A jax-md list for the state; buffer sizes are fixed multiples of the capacity,
        so that a run compiles once per capacity (and per buffer growth)."""
        import jax.numpy as jnp

        c = carry.cells
        N = c.capacity
        nb = self.grid.allocate(c.r, c.alive, min_cell_capacity=self.cell_capacity)
        self.cell_capacity = max(self.cell_capacity, nb.cell_list_capacity or 0)
        target = self.pairs_per_slot * N
        occ = int(np.sum(np.asarray(nb.idx[0]) < N))
        while occ > 0.75 * target:
            self.pairs_per_slot *= 2
            target = self.pairs_per_slot * N
        nb = dataclasses.replace(nb, idx=_fit_pairs(nb.idx, target, N), max_occupancy=target)
        self.nbrs = nb
        self.origin = jnp.asarray(self.grid.origin, self.dtype)
        self.park = jnp.asarray(self.grid.park, self.dtype)

    def chunk(self, carry, n_steps):
        from .colony import run_chunk

        import jax.numpy as jnp

        return run_chunk(carry, self.nbrs, self.origin, self.park, jnp.asarray(self.skin, self.dtype),
                         self.params, jnp.asarray(self.cfg.run.dt, self.dtype), self.key, n_steps, self.opts,
                         self.contacts_per_slot * carry.cells.capacity)


def _fit_pairs(idx, size, N):
    """Pad (with N) or cut a (2, M) pair list to exactly `size` columns."""
    import jax.numpy as jnp

    M = idx.shape[1]
    if M >= size:
        return idx[:, :size]
    return jnp.concatenate([idx, jnp.full((2, size - M), N, idx.dtype)], axis=1)


def _finite(cells, alive):
    return all(np.all(np.isfinite(np.asarray(a)[alive])) for a in (cells.r, cells.n, cells.l))


def _locate_blowup(run, carry0, n_steps, t0):
    """Replay a chunk one step at a time; raise at the first non-finite state,
    naming the time, the quantity and the cell by its id."""
    from .integrate import NonFiniteStateError, _first_nonfinite

    carry = carry0
    for i in range(n_steps):
        new, _ = run.chunk(carry, 1)
        alive = np.asarray(carry.cells.alive)
        found = _first_nonfinite({k: np.asarray(getattr(new.cells, k))[alive] for k in ("r", "n", "l")})
        if found is not None:
            name, comp, cells, value = found
            ids = np.asarray(carry.cells.id)[alive][cells]
            raise NonFiniteStateError(
                f"non-finite {name}{comp} = {value} of cell id {int(ids[0])}"
                f"{f' (and {len(ids) - 1} more)' if len(ids) > 1 else ''} at "
                f"t = {t0 + (i + 1) * run.cfg.run.dt:.6g} s: the step is probably too large for the "
                "stiffest mode, or cells overlap too much")
        carry = new
    raise NonFiniteStateError(f"non-finite state in the chunk starting at t = {t0:g} s")


def _cells_dict(cells):
    alive = np.asarray(cells.alive)
    return {k: np.asarray(getattr(cells, k))[alive] for k in
            ("r", "n", "l", "alpha", "id", "parent", "t_birth")}


def _events_dicts(ev):
    nd, nr = int(ev.n_div), int(ev.n_rem)
    div = {"t": np.asarray(ev.div_t)[:nd], "mother": np.asarray(ev.div_mother)[:nd],
           "d1": np.asarray(ev.div_d1)[:nd], "d2": np.asarray(ev.div_d2)[:nd]}
    rem = {"t": np.asarray(ev.rem_t)[:nr], "id": np.asarray(ev.rem_id)[:nr],
           "r": np.asarray(ev.rem_r)[:nr], "n": np.asarray(ev.rem_n)[:nr], "l": np.asarray(ev.rem_l)[:nr]}
    return div, rem


def _checkpoint_arrays(carry, run):
    c = carry.cells
    arrays = {k: np.asarray(getattr(c, k)) for k in ("r", "n", "l", "alpha", "alive", "id", "parent", "t_birth")}
    arrays.update(run.grid.to_arrays())
    attrs = {"t": float(carry.t), "next_id": int(carry.next_id), "n_removed": int(carry.n_removed),
             "n_divisions": int(carry.n_divisions), "event_size": int(carry.events.div_t.shape[0]),
             "h": float(carry.h), "n_substeps": int(carry.n_substeps),
             # buffer sizes: they fix the order of the pair sums, so a resumed run
             # must use the same ones to reproduce the uninterrupted run bit for bit
             "pairs_per_slot": run.pairs_per_slot, "contacts_per_slot": run.contacts_per_slot,
             "cell_capacity": run.cell_capacity}
    return arrays, attrs


def simulate(cfg, out=None, *, progress=True, resume_from=None, stop_after_frames=None):
    """Run a colony per the config; write frames to ``out`` (HDF5) if given.

    Args:
      cfg: a `config.ModelConfig` (see `config.load_config`).
      out: path of the run file (None: keep only the final state in memory).
      progress: show a tqdm progress bar (simulated time, cells, speed).
      resume_from: internal, used by `resume`.
      stop_after_frames: stop after this many new frames (tests, interruption).

    Returns:
      `RunResult` with the final live cells (numpy) and a summary.

    Raises:
      integrate.NonFiniteStateError naming time, cell and quantity if the
      state blows up (the file keeps every frame before).
    """
    import jax
    import jax.numpy as jnp
    from tqdm.auto import tqdm

    from ..config import config_to_dict
    from ..io import RunWriter
    from .colony import SimCarry, empty_events
    from .neighbors import NeighborGrid
    from .state import CellState

    wall0 = time.perf_counter()
    dtype = _dtype(cfg.run.dtype)
    key = jax.random.PRNGKey(cfg.run.seed)
    run = _Run(cfg, dtype, key)
    R = float(cfg.params.R)
    dt = cfg.run.dt
    steps_per_frame = max(1, int(round(cfg.run.frame_interval / dt)))
    frame_dt = steps_per_frame * dt
    n_frames = int(math.ceil(cfg.run.t_end / frame_dt - 1e-9))

    if resume_from is None:
        m = cfg.init.n_cells
        capacity = cfg.run.capacity or max(64, 1 << int(math.ceil(math.log2(2 * m))))
        carry = initial_carry(cfg, dtype, capacity, key)
        run.regrid(carry)
        frame0 = 0
        writer = RunWriter(out, config_to_dict(cfg), mode="w", float_dtype=cfg.run.dtype) if out else None
        if writer:
            writer.write_frame(0.0, _cells_dict(carry.cells), 0, 0)
            writer.flush()
    else:
        arrays, attrs, frame0, writer = resume_from
        cells = CellState(**{k: jnp.asarray(arrays[k], dtype) if arrays[k].dtype.kind == "f"
                             else jnp.asarray(arrays[k]) for k in
                             ("r", "n", "l", "alpha", "alive", "id", "parent", "t_birth")})
        carry = SimCarry(cells=cells, t=jnp.asarray(attrs["t"], dtype), next_id=jnp.int32(attrs["next_id"]),
                         n_removed=jnp.int32(attrs["n_removed"]), n_divisions=jnp.int32(attrs["n_divisions"]),
                         slot_overflow=jnp.asarray(False), max_move=jnp.asarray(0.0, dtype),
                         events=empty_events(int(attrs["event_size"]), dtype),
                         h=jnp.asarray(attrs.get("h", cfg.run.dt), dtype),
                         n_substeps=jnp.int32(attrs.get("n_substeps", 0)), n_failed=jnp.int32(0))
        for name in ("pairs_per_slot", "contacts_per_slot", "cell_capacity"):
            if name in attrs:
                setattr(run, name, int(attrs[name]))
        run.grid = NeighborGrid.restore(arrays, run.cutoff, JAXMD_SKIN)
        run.centre = run.grid.centre
        run.allocate(carry)

    bar = tqdm(total=round(cfg.run.t_end / 3600, 4), unit="h", disable=not progress,
               desc="biofilm", bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} h sim [{elapsed}<{remaining}{postfix}]")
    bar.update(round(frame0 * frame_dt / 3600, 4))
    last_cells = None
    t_start = float(carry.t)
    try:
        written = 0
        for frame in range(frame0, n_frames):
            t0 = float(carry.t)
            k = min(steps_per_frame, int(round((cfg.run.t_end - t0) / dt)))
            if k <= 0:
                break
            start = dataclasses.replace(carry, slot_overflow=jnp.asarray(False),
                                        max_move=jnp.zeros_like(carry.max_move),
                                        events=empty_events(carry.events.div_t.shape[0], dtype))
            while True:
                new, ps = run.chunk(start, k)
                overflow, nd, nr, nb_over, cl_over = jax.device_get(
                    (new.slot_overflow, new.events.n_div, new.events.n_rem, ps.nbrs.did_buffer_overflow,
                     ps.contacts.overflow))
                E = start.events.div_t.shape[0]
                if overflow:
                    # ×4 while small (each new capacity costs a compile), ×2 from 1,024 slots
                    grow = lambda c: 4 * c if c < 1024 else 2 * c  # noqa: E731
                    cap = grow(start.cells.capacity)
                    while cap < int(np.sum(np.asarray(start.cells.alive))) * 2:
                        cap = grow(cap)
                    start = _grow_capacity(start, cap)
                    start = dataclasses.replace(start, events=empty_events(max(E, cap), dtype))
                    run.regrid(start)
                    continue
                if nd > E or nr > E:
                    start = dataclasses.replace(start, events=empty_events(2 * max(nd, nr, E), dtype))
                    continue
                if nb_over:
                    cells_over, pairs_over = NeighborGrid.overflows(ps.nbrs)
                    if cells_over:
                        run.cell_capacity = int(1.5 * run.cell_capacity)
                    if pairs_over:
                        run.pairs_per_slot *= 2
                    run.allocate(start)
                    continue
                if cl_over:
                    run.contacts_per_slot *= 2
                    continue
                break
            if not _finite(new.cells, np.asarray(new.cells.alive)):
                _locate_blowup(run, start, k, t0)
            if new.n_failed is not None and int(new.n_failed) > int(start.n_failed):
                raise StepTooLargeError(
                    f"the adaptive scheme could not reach tol = {cfg.run.tol:g} R within "
                    f"{run.opts.max_substeps} substeps of a step of dt = {dt:g} s between t = {t0:g} s "
                    f"and {t0 + k * dt:g} s: reduce run.dt_s or loosen run.tol_R")
            if float(new.max_move) > MAX_MOVE * R:
                raise StepTooLargeError(
                    f"a cell moved {float(new.max_move):.3g} μm in one step of dt = {dt:g} s between "
                    f"t = {t0:g} s and {t0 + k * dt:g} s (more than {MAX_MOVE:g} R): the step is too large "
                    "for the mechanics (or the cells overlap too much); reduce run.dt_s")
            carry, run.nbrs = new, ps.nbrs
            cells = _cells_dict(carry.cells)
            last_cells = cells
            if writer:
                div, rem = _events_dicts(carry.events)
                writer.write_events(div, rem)
                writer.write_frame(float(carry.t), cells, int(carry.n_removed), int(carry.n_divisions))
                if (frame + 1 - frame0) % cfg.run.checkpoint_every == 0 or frame + 1 == n_frames:
                    arrays, attrs = _checkpoint_arrays(carry, run)
                    attrs["frame"] = writer.f["frames/t"].shape[0]
                    writer.write_checkpoint(arrays, attrs)
                writer.flush()
            if run.grid.outgrown(cells["r"][:, :2]):
                run.regrid(carry)
            s = summarize_cells(cells, R)
            speed = (float(carry.t) - t_start) / 60.0 / max(1e-9, time.perf_counter() - wall0)
            bar.set_postfix_str(f"{s['n_alive']} cells, {int(carry.n_removed)} removed, "
                                f"vertical {100 * s['vertical_fraction']:.0f}%, {speed:.1f} sim-min/s")
            bar.update(min(bar.total, round(float(carry.t) / 3600, 4)) - bar.n)  # no drift of rounding
            written += 1
            if stop_after_frames is not None and written >= stop_after_frames:
                break
    finally:
        bar.close()
        if writer:
            writer.close()
    if last_cells is None:
        last_cells = _cells_dict(carry.cells)
    summary = summarize_cells(last_cells, R)
    summary.update(t=float(carry.t), n_removed=int(carry.n_removed), n_divisions=int(carry.n_divisions),
                   capacity=int(carry.cells.capacity))
    if cfg.run.scheme == "adaptive":
        summary.update(substeps=int(carry.n_substeps), failed_steps=int(carry.n_failed))
    wall = time.perf_counter() - wall0
    summary["wall_time_s"] = wall
    return RunResult(path=str(out) if out else None, t=float(carry.t), cells=last_cells,
                     summary=summary, wall_time=wall)


def resume(path, *, progress=True, t_end=None):
    """Continue an interrupted run from its last checkpoint (same file).

    Args:
      path: the run file.
      t_end: optional new end time (s); default the config's.
    """
    from ..config import config_from_dict
    from ..io import RunFile, RunWriter

    rf = RunFile(path)
    arrays, attrs = rf.checkpoint()
    cfg = config_from_dict(rf.config)
    if t_end is not None:
        cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, t_end=float(t_end)))
    writer = RunWriter(path, mode="a")
    frame = int(attrs["frame"])
    writer.truncate(frame, float(attrs["t"]))
    return simulate(cfg, path, progress=progress, resume_from=(arrays, attrs, frame - 1, writer))
