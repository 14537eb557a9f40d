"""The colony stepper: mechanics, growth and division inside one ``lax.scan``.

One step of length dt (s):

1. mechanics — overdamped motion under the total energy S16 (forces by
   ``jax.grad``) with the mobility of S15/S17, by the scheme of `StepOptions`
   (`schemes.Euler`, `schemes.SemiImplicit`, `schemes.Adaptive`);
2. quasi-3D only: cells whose centre line no longer touches the surface are
   removed (and logged);
3. growth — exact S4 over dt;
4. division of every cell with ℓ ≥ ℓ_div = 2ℓ0 + 2R into two daughters at
   r ± (R + ℓ_d/2) n of length ℓ_d = (ℓ − 2R)/2 (= ℓ0 at ℓ = ℓ_div; the
   generalisation keeps the seed's "same total cell length" when a step
   overshoots ℓ_div), placed into free slots found by compaction
   (`ranks.kept_indices`); each daughter gets a new id, its mother's id as
   parent, the birth time, and a growth rate drawn from N(⟨α⟩, sd²) keyed by its
   id (so results do not depend on the capacity or on how the run was chunked).
   At most `division_batch` cells divide in one step; one due beyond it waits a
   step (counted in ``SimCarry.n_deferred``; the batch grows with the capacity,
   so a run with a wait is the one place where the capacity would show).

Nothing is dropped: when there are fewer free slots than dividing cells, or
the event buffer, the neighbour list or the contact list overflows, a bit of the
carry's status word (`errors.Status`) is set and the host (`run.py`) grows that
buffer and redoes the chunk; non-finite states, steps that move a cell more than
`MAX_MOVE`·R and adaptive steps that miss their tolerance set their bits too, and
the host raises.  (A quasi-3D cell that leaves the surface in its step is removed,
whatever its speed: only the cells that stay count for the `MAX_MOVE` check — at
η0/η1 = 1e-7 a cell squeezed off the surface has only the ambient drag and may fly
microns in one step, which stopped such runs with "a cell moved … in one step".)

The same step serves two drivers: `run_chunk` (neighbour list, host loop,
any size) and `simulate_dense` (all pairs, fixed capacity, pure: jit-,
vmap- and grad-able — for sweeps and gradient fits of small colonies).
"""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import Status
from ..physics.energy import all_pairs
from ..physics.growth import alpha_for_ids, daughter_positions, grow_length, normal_by_id
from ..physics.surface import touches_surface
from .compiler import CHUNK_JIT_KWARGS
from .contacts import DensePairs, ListedPairs, PrunedPairs, empty_contacts
from .loops import any_member, repeated
from .ranks import kept_indices
from .schemes import Scheme, SemiImplicit, limit_step, scheme_named
from .state import CellState

__all__ = ["Events", "StepOptions", "SimCarry", "new_carry", "colony_step", "run_chunk", "run_chunk_nested", "chunk_steps", "simulate_dense", "empty_events", "detached", "chunk_status", "MAX_MOVE",
           "division_batch", "divide_due",
           "torque_noise_forces"]

#: Largest displacement (in units of R) any point of a cell may make in one step: an
#: unstable step grows geometrically and crosses it within a few steps, while the fast but
#: physical relaxation of a detached cell in full 3D (≈ 1 μm/s) stays below it.
MAX_MOVE = 2.0


@dataclasses.dataclass(frozen=True)
class StepOptions:
    """Static choices of the stepper (hashable; a change recompiles).

    Attributes:
      mode: "quasi3d" removes detached cells, "full3d" keeps them.
      scheme: a `schemes.Scheme` (or its name: "semi_implicit", "euler", "adaptive").
      division_angle_sd: s.d. (rad) of a random in-plane turn of each daughter.
      torque_noise: amplitude of a random generalized force on each live cell's n,
        uniform in ±torque_noise per component, redrawn every step and keyed by the
        step number and the cell id (`torque_noise_forces`); 0 skips it at trace time.
      batch_axis: the name of the vmapped axis of a batch of colonies (`batch`), over
        which the step's skip conditions are ORed (`loops.any_member`); None: one colony.
      max_step: per-cell trust region of a step, in units of R (`schemes.limit_step`):
        a cell whose step would move a point farther takes that fraction of it;
        0 (default): no limit (and no code for it in the step).  Counted in
        `SimCarry.n_limited`.
    """

    mode: str = "quasi3d"
    scheme: Scheme = SemiImplicit()
    division_angle_sd: float = 0.0
    batch_axis: str | None = None
    torque_noise: float = 0.0
    max_step: float = 0.0

    def __post_init__(self):
        if isinstance(self.scheme, str):
            object.__setattr__(self, "scheme", scheme_named(self.scheme))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Events:
    """Fixed-size event buffers filled during a chunk (drained by the host).

    Division k: time div_t[k] (s), mother id div_mother[k], daughters
    div_d1[k], div_d2[k].  Removal k (quasi-3D): time rem_t[k], cell rem_id[k]
    with its last r, n, ℓ.  n_div, n_rem count the events (may exceed the
    buffer size: then the chunk is redone with a larger buffer).
    """

    div_t: Any
    div_mother: Any
    div_d1: Any
    div_d2: Any
    rem_t: Any
    rem_id: Any
    rem_r: Any
    rem_n: Any
    rem_l: Any
    n_div: Any
    n_rem: Any


def empty_events(size: int, dtype) -> Events:
    """Event buffers of ``size`` entries, empty (host side: made in numpy and transferred,
    so that a new size compiles nothing)."""
    dtype = jax.dtypes.canonicalize_dtype(dtype)  # float64 is float32 without x64, as in jnp.zeros
    z = jax.device_put(np.zeros((size,), dtype))
    zi = jax.device_put(np.full((size,), -1, np.int32))
    z3 = jax.device_put(np.zeros((size, 3), dtype))
    return Events(div_t=z, div_mother=zi, div_d1=zi, div_d2=zi, rem_t=z, rem_id=zi,
                  rem_r=z3, rem_n=z3, rem_l=z, n_div=jnp.int32(0), n_rem=jnp.int32(0))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SimCarry:
    """Everything that evolves: cells, clock and counters, event buffers, status."""

    cells: CellState
    t: Any            # simulated time, s: t0 + steps·dt (not a running sum: no drift of the clock)
    t0: Any           # the time the step count starts from (0, or a checkpoint's t)
    steps: Any        # int32: steps since t0
    next_id: Any      # int32: the id the next newborn cell gets
    n_removed: Any    # int32: cells removed so far (quasi-3D)
    n_divisions: Any  # int32: divisions so far
    status: Any       # int32 `errors.Status` bits raised in this chunk (0: all well)
    max_move: Any     # largest single-step displacement of any cell in this chunk (μm)
    events: Events
    h: Any            # "adaptive": current substep (s)
    n_substeps: Any   # "adaptive": substeps taken (accepted + rejected)
    n_limited: Any    # int32: cell-steps shortened by the trust region (`StepOptions.max_step`)
    n_deferred: Any   # int32: cell-steps a due division waited (more due than `division_batch`)


def new_carry(cells: CellState, *, h, t=0.0, next_id=None, n_removed=0, n_divisions=0, n_substeps=0,
              event_size: int | None = None, t0=None, steps=0, n_limited=0, n_deferred=0) -> SimCarry:
    """A carry for ``cells`` with empty event buffers (default size: the capacity, at
    least 64) and a clear status; ``next_id`` defaults to one past the largest id; the
    clock counts ``steps`` from ``t0`` (default: from t)."""
    dtype = cells.r.dtype
    if next_id is None:
        next_id = int(jnp.max(cells.id)) + 1
    size = max(64, cells.capacity) if event_size is None else int(event_size)
    return SimCarry(cells=cells, t=jnp.asarray(t, dtype), t0=jnp.asarray(t if t0 is None else t0, dtype),
                    steps=jnp.int32(steps), next_id=jnp.int32(next_id),
                    n_removed=jnp.int32(n_removed), n_divisions=jnp.int32(n_divisions),
                    status=jnp.int32(0), max_move=jnp.asarray(0.0, dtype), events=empty_events(size, dtype),
                    h=jnp.asarray(h, dtype), n_substeps=jnp.int32(n_substeps), n_limited=jnp.int32(n_limited),
                    n_deferred=jnp.int32(n_deferred))


def detached(r, n, l, R):
    """True where the whole centre line is above z = R (no surface contact, S7): the
    negation of `surface.touches_surface`, the quasi-3D removal rule."""
    return ~touches_surface(r, n, l, R)


def _turn_about_z(n, angle):
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.stack([c * n[:, 0] - s * n[:, 1], s * n[:, 0] + c * n[:, 1], n[:, 2]], -1)


def _scatter(arr, idx, val):
    return arr.at[idx].set(val, mode="drop")


def _record(ev: Events, slot, **values) -> Events:
    """Write per-cell values into the event buffers at ``slot`` (E = beyond the buffer: dropped)."""
    return dataclasses.replace(ev, **{k: _scatter(getattr(ev, k), slot, v) for k, v in values.items()})


def _remove_detached(cells: CellState, r, n, t, ev: Events, R):
    """Quasi-3D removal: live cells whose centre line left the surface (`detached`) are
    logged in the event buffers and their slots freed.  Returns (alive, ev, n_gone)."""
    N, E = cells.capacity, ev.div_t.shape[0]
    gone = cells.alive & detached(r, n, cells.l, R)
    rank = jnp.cumsum(gone, dtype=jnp.int32) - 1
    slot = jnp.where(gone, ev.n_rem + rank, E)
    ev = _record(ev, slot, rem_t=jnp.broadcast_to(t, (N,)), rem_id=cells.id, rem_r=r, rem_n=n, rem_l=cells.l)
    n_gone = jnp.sum(gone, dtype=jnp.int32)
    return cells.alive & ~gone, dataclasses.replace(ev, n_rem=ev.n_rem + n_gone), n_gone


def division_batch(capacity: int) -> int:
    """The most cells that divide in one step at this capacity: max(64, capacity/64), at most
    the capacity.  The division branch works on this many compacted mothers, not on every
    slot.  A colony of N cells has about N·ln2·dt/τ_d due per step (τ_d the doubling time:
    0.7 at 1,000 cells and dt = 2 s, 130 at 10⁵ cells and dt = 4 s), 25–50× below the batch
    at every size.  A cell due beyond it waits a step (`divide_due`); the waits are counted
    (``SimCarry.n_deferred``, a run's summary), and no run of the repository's configs has
    had one."""
    return min(capacity, max(64, capacity // 64))


def divide_due(before: CellState, next_id, t, ev: Events, params, key, opts: StepOptions):
    """Division of every live cell with ℓ ≥ ℓ_div (S1–S5; module docstring) into free slots.

    ``before`` holds the moved, grown cells (alive after removal).  Daughter ``a`` keeps
    the mother's slot, daughter ``b`` takes the rank-th free slot (ranks by slot order
    over the dividing mask); a cell finding no free slot does not divide and raises
    ``Status.CELL_SLOTS`` (the host grows the capacity and redoes the chunk).

    The work is done on the mothers compacted into K = `division_batch` entries (their
    slots by `ranks.kept_indices`, gathers), so its cost, and that of the id-keyed draws,
    goes with K, not with the N slots: at 1,000 cells about one cell in 1,500 divides in a
    step of 2 s.  Mothers beyond the first K (by slot) are *deferred*: they stay as they
    are, still longer than ℓ_div, and divide at the next step (S4's overshoot is then
    shared by the daughters, ℓ_d = (ℓ − 2R)/2); they are counted, not lost.
    Returns (cells, ev, n_new, status bits, target slots (N,), divided (N,) bool,
    n_deferred).
    """
    c, N, E = before, before.capacity, ev.div_t.shape[0]
    K = division_batch(N)
    alive = c.alive
    dividing = alive & (c.l >= params.l_div)
    mothers, n_dividing = kept_indices(dividing, K)   # (K,) slots in slot order, N beyond the last
    free, n_free = kept_indices(~alive, K)             # (K,) the first K free slots
    k = jnp.arange(K, dtype=jnp.int32)
    ok_k = (k < n_dividing) & (k < n_free)             # k is the mother's rank
    status = jnp.where(jnp.minimum(n_dividing, K) > n_free, jnp.int32(Status.CELL_SLOTS), jnp.int32(0))
    n_deferred = jnp.maximum(n_dividing - K, 0)
    m = jnp.where(ok_k, mothers, N)                    # N: dropped by the scatters below
    tgt = jnp.where(ok_k, free, N)
    g = jnp.minimum(m, N - 1)
    r, n, l = c.r[g], c.n[g], c.l[g]
    l_d = 0.5 * (l - 2.0 * params.R)
    r_plus, r_minus = daughter_positions(r, n, l_d, params.R)
    id_a = next_id + 2 * k
    id_b = id_a + 1
    n_new = jnp.sum(ok_k, dtype=jnp.int32)
    alpha_a = alpha_for_ids(key, jnp.where(ok_k, id_a, 0), params)
    alpha_b = alpha_for_ids(key, jnp.where(ok_k, id_b, 0), params)
    n_a, n_b = n, n
    if opts.division_angle_sd > 0:
        key_turn = jax.random.fold_in(key, 2**31 - 1)
        turn = lambda v, ids: _turn_about_z(  # noqa: E731
            v, opts.division_angle_sd * normal_by_id(key_turn, jnp.where(ok_k, ids, 0), n.dtype))
        n_a, n_b = turn(n, id_a), turn(n, id_b)

    def both(x, at_mother, at_target):
        return _scatter(_scatter(x, m, at_mother), tgt, at_target)

    tk = jnp.broadcast_to(t, (K,))
    mother_id = c.id[g]
    cells = CellState(
        r=both(c.r, r_plus, r_minus), n=both(c.n, n_a, n_b), l=both(c.l, l_d, l_d),
        alpha=both(c.alpha, alpha_a, alpha_b), alive=_scatter(alive, tgt, jnp.ones((K,), bool)),
        id=both(c.id, id_a, id_b), parent=both(c.parent, mother_id, mother_id),
        t_birth=both(c.t_birth, tk, tk))
    slot = jnp.where(ok_k, ev.n_div + k, E)
    ev = _record(ev, slot, div_t=tk, div_mother=mother_id, div_d1=id_a, div_d2=id_b)
    ok = _scatter(jnp.zeros((N,), bool), m, jnp.ones((K,), bool))
    target = _scatter(jnp.full((N,), N, jnp.int32), m, tgt)
    return (cells, dataclasses.replace(ev, n_div=ev.n_div + n_new), n_new, status, target, ok,
            n_deferred.astype(jnp.int32))


def torque_noise_forces(key, t, dt, cells: CellState, amplitude):
    """(N, 3) uniform noise in ±amplitude on G for the step starting at t: keyed by the
    step number round(t/dt) and each cell's id (so independent of capacity, chunking and
    slot order); 0 in empty slots."""
    step = jnp.round(t / dt).astype(jnp.int32)
    k = jax.random.fold_in(jax.random.fold_in(key, 2**31 - 2), step)
    draw = jax.vmap(lambda i: jax.random.uniform(jax.random.fold_in(k, i), (3,), cells.r.dtype, -1.0, 1.0))
    return jnp.where(cells.alive[:, None], amplitude * draw(cells.id), 0.0)


def colony_step(carry: SimCarry, ps, params, dt, key, opts: StepOptions):
    """One full step: mechanics (the scheme's ``advance``), removal (quasi-3D), growth
    (exact S4), division.

    ``ps`` supplies the pairs (`contacts.DensePairs` or `contacts.ListedPairs`)
    and is kept up to date with every motion, removal and division.
    Returns (carry, ps).
    """
    c = carry.cells
    if opts.torque_noise > 0:
        noise = torque_noise_forces(key, carry.t, dt, c, opts.torque_noise)
        adv = opts.scheme.advance(c, ps, params, dt, carry.h, noise)
    else:
        adv = opts.scheme.advance(c, ps, params, dt, carry.h)
    n_limited = carry.n_limited
    if opts.max_step > 0:
        adv, k = limit_step(c, adv, opts.max_step * params.R)
        n_limited = n_limited + k
    r, n, ps = adv.r, adv.n, adv.ps
    # the clock as t0 + k·dt, not t + dt: a float32 running sum drifts (at dt = 1e-3 s it ran
    # 2 % slow from t = 512 s and stopped at 32,768 s, where dt is below half an ulp)
    steps = carry.steps + 1
    t = carry.t0 + steps.astype(carry.t.dtype) * dt
    ev = carry.events
    status = carry.status | jnp.where(adv.failed, jnp.int32(Status.SUBSTEPS), jnp.int32(0))
    alive, n_removed = c.alive, carry.n_removed
    if opts.mode == "quasi3d":
        def remove(ev, ps):
            alive, ev, n_gone = _remove_detached(c, r, n, t, ev, params.R)
            return alive, ev, ps.dropped(alive), n_gone

        def no_removal(ev, ps):  # nothing left the surface: the lists hold live cells only
            return c.alive, ev, ps, jnp.int32(0)

        any_gone = any_member(jnp.any(c.alive & detached(r, n, c.l, params.R)), opts.batch_axis)
        alive, ev, ps, n_gone = jax.lax.cond(any_gone, remove, no_removal, ev, ps)
        n_removed = n_removed + n_gone
    l = jnp.where(alive, grow_length(c.l, c.alpha, dt, params.R), c.l)
    grown = c.replace(r=r, n=n, l=l, alive=alive)

    def divide(ev, ps):
        cells, ev, n_new, bits, target, ok, waiting = divide_due(grown, carry.next_id, t, ev, params, key, opts)
        return cells, ev, ps.divided(ok, target, (r, n, l), cells), n_new, bits, waiting

    def no_division(ev, ps):  # what `divide` gives when no cell divides, without its cost
        return grown, ev, ps, jnp.int32(0), jnp.int32(0), jnp.int32(0)

    # most steps divide no cell: skip the slot search, the id-keyed draws and the pair update
    any_dividing = any_member(jnp.any(alive & (l >= params.l_div)), opts.batch_axis)
    cells, ev, ps, n_new, div_status, waiting = jax.lax.cond(any_dividing, divide, no_division, ev, ps)
    return SimCarry(cells=cells, t=t, t0=carry.t0, steps=steps, next_id=carry.next_id + 2 * n_new, n_removed=n_removed,
                    n_divisions=carry.n_divisions + n_new, status=status | div_status,
                    max_move=jnp.maximum(carry.max_move, jnp.max(jnp.where(alive, adv.move, 0.0))), events=ev, h=adv.h,
                    n_substeps=carry.n_substeps + adv.n_attempts, n_limited=n_limited,
                    n_deferred=carry.n_deferred + waiting), ps


def chunk_status(carry: SimCarry, ps, R) -> SimCarry:
    """The carry with every end-of-chunk check ORed into its status word (`errors.Status`):
    event buffers too small, neighbour or contact list overflowed (`ListedPairs` only),
    NaN/Inf in a live cell, a step that moved a cell more than `MAX_MOVE`·R."""
    c, ev = carry.cells, carry.events
    E = ev.div_t.shape[0]
    bits = [(jnp.maximum(ev.n_div, ev.n_rem) > E, Status.EVENT_BUFFER),
            (carry.max_move > MAX_MOVE * R, Status.TOO_FAR)]
    if isinstance(ps, ListedPairs):
        bits += [(ps.nbrs.did_buffer_overflow != 0, Status.NEIGHBOR_LIST), (ps.contacts.overflow, Status.CONTACT_LIST)]
    elif isinstance(ps, PrunedPairs):
        bits.append((ps.contacts.overflow, Status.CONTACT_LIST))
    live = c.alive[:, None]
    finite = (jnp.all(jnp.where(live, jnp.isfinite(c.r), True)) & jnp.all(jnp.where(live, jnp.isfinite(c.n), True))
              & jnp.all(jnp.where(c.alive, jnp.isfinite(c.l), True)))
    bits.append((~finite, Status.NON_FINITE))
    status = carry.status
    for flag, bit in bits:
        status = status | jnp.where(flag, jnp.int32(bit), jnp.int32(0))
    return dataclasses.replace(carry, status=status)


def chunk_steps(carry: SimCarry, nbrs, origin, park, skin, params, dt, key, n_steps: int,
              opts: StepOptions, contact_size: int):
    """n_steps colony steps with a jax-md neighbour list and a contact list.

    The contact list (`contacts`, ``contact_size`` entries) is pruned from the
    jax-md list at the first step — which also rebuilds the jax-md list, so a
    chunk's result is a function of its start state alone and checkpoints
    resume bit for bit — and again whenever a cell's motion since the last
    prune could bring an unlisted pair into contact.

    Returns (carry, ps) with ps a `contacts.ListedPairs`; the host reads
    ``carry.status`` (`chunk_status`) once.
    """
    N = carry.cells.capacity
    ps = ListedPairs(nbrs=nbrs, contacts=empty_contacts(N, contact_size, carry.cells.r.dtype),
                     origin=origin, park=park, skin=skin, batch_axis=opts.batch_axis)
    ps = dataclasses.replace(ps, nbrs=dataclasses.replace(
        nbrs, reference_position=ps.positions(carry.cells) + 1e6))  # force a rebuild
    step = lambda state: colony_step(*state, params, dt, key, opts)  # noqa: E731
    carry, ps = repeated(step, n_steps)((carry, ps))
    return chunk_status(carry, ps, params.R), ps


_CHUNK_STATIC = ("n_steps", "opts", "contact_size")
#: `chunk_steps` jitted with the chunk's XLA options (`compiler.CHUNK_COMPILER_OPTIONS`):
#: what a run calls.
run_chunk = jax.jit(chunk_steps, static_argnames=_CHUNK_STATIC, **CHUNK_JIT_KWARGS)
#: The same, for a call inside another jit (`batch.run_chunk_batch`, which carries the
#: options itself: JAX takes them on the top-level jit only).
run_chunk_nested = jax.jit(chunk_steps, static_argnames=_CHUNK_STATIC)


def simulate_dense(carry: SimCarry, params, dt, key, n_steps: int, opts: StepOptions):
    """n_steps colony steps with all pairs at a fixed capacity (pure, traceable).

    For small colonies: ``jax.jit``, ``jax.vmap`` (e.g. over a batch of
    parameters) and ``jax.grad`` (through the mechanics; divisions are
    discrete events) all apply.  Check ``carry.status`` afterwards
    (`errors.Status`; e.g. ``CELL_SLOTS`` if a division found no free slot).
    """
    ps = DensePairs(all_pairs(carry.cells.capacity))
    step = lambda c: colony_step(c, ps, params, dt, key, opts)[0]  # noqa: E731
    return chunk_status(repeated(step, n_steps)(carry), ps, params.R)
