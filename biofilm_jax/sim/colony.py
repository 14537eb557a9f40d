"""The colony stepper: mechanics, growth and division inside one ``lax.scan``.

One step of length dt (s):

1. mechanics — overdamped motion under the total energy S16 (forces by
   ``jax.grad``) with the mobility of S15/S17, by either
   * ``"euler"``: explicit Euler, Δq = dt·q̇ (stable only for dt below ~2×
     the fastest relaxation time, η0/(3E) per cell on the surface), or
   * ``"semi_implicit"``: block-Jacobi linearly implicit Euler,
     (M/dt + D) Δq = f with D the per-cell stiffness blocks of `stiffness`
     — the stiff per-cell modes (height, tilt, a cell against its own
     contacts) are implicit, so dt is set by accuracy, not by the fastest mode;
2. quasi-3D only: cells whose centre line no longer touches the surface are
   removed (and logged);
3. growth — exact S4 over dt;
4. division of every cell with ℓ ≥ ℓ_div = 2ℓ0 + 2R into two daughters at
   r ± (R + ℓ_d/2) n of length ℓ_d = (ℓ − 2R)/2 (= ℓ0 at ℓ = ℓ_div; the
   generalisation keeps the seed's "same total cell length" when a step
   overshoots ℓ_div), placed into free slots found by prefix sums; each
   daughter gets a new id, its mother's id as parent, the birth time, and a
   growth rate drawn from N(⟨α⟩, sd²) keyed by its id (so results do not
   depend on the capacity or on how the run was chunked).

Nothing is dropped: when there are fewer free slots than dividing cells, or
the event buffer or the neighbour list overflows, a flag is raised and the
host (`run.py`) grows the capacity and redoes the chunk.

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

from .contacts import DensePairs, ListedPairs, centre_line_move, empty_contacts
from ..physics.energy import all_pairs, contact_energy, pair_closest
from ..physics.growth import alpha_for_ids, daughter_positions, grow_length, normal_by_id
from ..physics.mobility import advance_orientation, friction_coefficients, implicit_solve, velocities
from .state import CellState
from ..physics.stiffness import contact_gn_sums, packed_stiffness, surface_forces_and_hessian

__all__ = ["Events", "StepOptions", "SimCarry", "mechanics_forces", "mechanics_step", "colony_step", "run_chunk",
           "simulate_dense", "empty_events", "detached"]


@dataclasses.dataclass(frozen=True)
class StepOptions:
    """Static choices of the stepper (hashable; a change recompiles)."""

    mode: str = "quasi3d"        # "quasi3d" removes detached cells, "full3d" keeps them
    scheme: str = "semi_implicit"  # or "euler", or "adaptive"
    tol: float = 1e-3              # "adaptive": local error tolerance, in units of R
    max_substeps: int = 1000       # "adaptive": substeps per step before giving up
    division_angle_sd: float = 0.0  # s.d. (rad) of a random in-plane turn of each daughter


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
    z = jnp.zeros((size,), dtype)
    zi = jnp.full((size,), -1, jnp.int32)
    return Events(div_t=z, div_mother=zi, div_d1=zi, div_d2=zi, rem_t=z, rem_id=zi,
                  rem_r=jnp.zeros((size, 3), dtype), rem_n=jnp.zeros((size, 3), dtype),
                  rem_l=z, n_div=jnp.int32(0), n_rem=jnp.int32(0))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SimCarry:
    """Everything that evolves: cells, clock and counters, event buffers."""

    cells: CellState
    t: Any            # simulated time, s
    next_id: Any      # int32: the id the next newborn cell gets
    n_removed: Any    # int32: cells removed so far (quasi-3D)
    n_divisions: Any  # int32: divisions so far
    slot_overflow: Any  # bool: a division found no free slot in this chunk
    max_move: Any     # largest single-step displacement of any cell in this chunk (μm)
    events: Events
    h: Any = None     # "adaptive": current substep (s)
    n_substeps: Any = None  # "adaptive": substeps taken (accepted + rejected) in this chunk
    n_failed: Any = None    # "adaptive": steps that hit max_substeps (accuracy not reached)


def detached(r, n, l, R):
    """True where the whole centre line is above z = R (no surface contact, S7)."""
    return r[:, 2] - 0.5 * l * jnp.abs(n[:, 2]) >= R


def mechanics_forces(cells: CellState, pairs, params, stiffness: bool = True):
    """Forces of S16 and (optionally) the stepper's stiffness terms, in one pass.

    The closest points of the listed pairs are found once (`energy.pair_closest`)
    and serve both the contact forces (``jax.grad`` of `energy.contact_energy`)
    and the Gauss–Newton blocks; the surface forces and their (z, n_z) Hessian
    come from one forward-over-reverse pass (`stiffness.surface_forces_and_hessian`).
    F, G equal `energy.generalized_forces` (tests).

    Returns (F, G, S, surface) with F, G (N, 3); S (N, 3, 6) packed contact
    blocks and surface = (h_zz, h_zn, h_nn), or None for both if not ``stiffness``.
    """
    r, n, l, alive = cells.r, cells.n, cells.l, cells.alive
    closest = pair_closest(r, n, l, alive, pairs)
    gr, gn = jax.grad(contact_energy, argnums=(0, 1))(r, n, l, alive, params, pairs, closest)
    Fz, Gz, hzz, hzn, hnn = surface_forces_and_hessian(r, n, l, params)
    F = (-gr).at[:, 2].add(jnp.where(alive, Fz, 0.0))
    G = (-gn).at[:, 2].add(jnp.where(alive, Gz, 0.0))
    if not stiffness:
        return F, G, None, None
    S = contact_gn_sums(r, n, l, alive, params, pairs, closest)
    return F, G, S, (hzz, hzn, hnn)


def _mechanics_terms(cells: CellState, pairs, params, scheme: str):
    """Everything a step of `scheme` needs from the state: forces, friction, stiffness."""
    if scheme not in ("euler", "semi_implicit"):
        raise ValueError(f"scheme = {scheme!r} is not allowed: must be 'semi_implicit' or 'euler'")
    F, G, S, surface = mechanics_forces(cells, pairs, params, stiffness=scheme == "semi_implicit")
    K = friction_coefficients(cells.r, cells.n, cells.l, params)
    kappa = jnp.maximum(jnp.sum(cells.n * G, -1), 0.0)  # curvature of |n| = 1
    return F, G, K, S, surface, kappa


def _displace(cells: CellState, terms, dt, scheme: str):
    """(r, n, move) after a step of dt from the state's `_mechanics_terms`."""
    r, n, l, alive = cells.r, cells.n, cells.l, cells.alive
    F, G, K, S, surface, kappa = terms
    if scheme == "euler":
        rdot, ndot = velocities(F, G, n, K)
        dr, dn = dt * rdot, dt * ndot
    else:
        dr, dn = implicit_solve(F, G, n, K, packed_stiffness(S, surface, kappa), dt, alive)
    live = alive[:, None]
    r = jnp.where(live, r + dr, r)
    n = jnp.where(live, advance_orientation(n, dn, 1.0), n)
    return r, n, jnp.where(alive, centre_line_move(dr, dn, l), 0.0)


def mechanics_step(cells: CellState, pairs, params, dt, scheme: str):
    """Positions and orientations after one mechanics step (see module docstring).

    Returns (r, n, move) with move (N,) the largest displacement of any point
    of each cell (μm; 0 for empty slots).
    """
    return _displace(cells, _mechanics_terms(cells, pairs, params, scheme), dt, scheme)


def _adaptive_mechanics(cells: CellState, ps, params, dt, h, opts: StepOptions):
    """Mechanics over dt by error-controlled substeps (step doubling, Richardson).

    Each attempt of size h takes one semi-implicit step of h and two of h/2;
    their difference estimates the local error of the (first-order) half-step
    result, err = max over cells of |Δr| + (ℓ/2)|Δn|, in units of R.  If
    err ≤ tol the attempt is accepted with the extrapolated, second-order
    value 2·q_{h/2} − q_h; the next h is 0.9 h √(tol/err) (the error of the
    extrapolation is not what is controlled, so this is conservative), capped
    at 2h and at what is left of dt.  The authors of the seed used RKF45 with
    an absolute tolerance of 1e-4 R, held to the explicit stability limit;
    here the stiff per-cell modes are implicit, so h follows the accuracy.
    The pair list ``ps`` is refreshed (re-pruned if needed) before every attempt.

    Returns (r, n, ps, move (N,) summed over accepted substeps, h_next,
    n_attempts, failed).
    """
    R = params.R
    tol = opts.tol
    c0 = cells

    def cond(st):
        r, n, ps, t_done, h, k, move = st
        return (t_done < dt * (1 - 1e-9)) & (k < opts.max_substeps)

    def body(st):
        r, n, ps, t_done, h, k, move = st
        h = jnp.minimum(h, dt - t_done)
        c = c0.replace(r=r, n=n)
        ps, pairs = ps.refresh(c, params)
        terms = _mechanics_terms(c, pairs, params, "semi_implicit")  # shared by h and h/2
        r1, n1, _ = _displace(c, terms, h, "semi_implicit")
        rh, nh, _ = _displace(c, terms, 0.5 * h, "semi_implicit")
        r2, n2, _ = mechanics_step(c.replace(r=rh, n=nh), pairs, params, 0.5 * h, "semi_implicit")
        err_cell = centre_line_move(r2 - r1, n2 - n1, c0.l)
        err = jnp.max(jnp.where(c0.alive, err_cell, 0.0)) / R
        ok = err <= tol
        r_new = 2.0 * r2 - r1
        n_new = 2.0 * n2 - n1
        n_new = n_new / jnp.linalg.norm(n_new, axis=-1, keepdims=True)
        step_move = jnp.where(ok & c0.alive, centre_line_move(r_new - r, n_new - n, c0.l), 0.0)
        factor = jnp.clip(0.9 * jnp.sqrt(tol / jnp.maximum(err, 1e-30)), 0.2, 2.0)
        r = jnp.where(ok, r_new, r)
        n = jnp.where(ok, n_new, n)
        t_done = jnp.where(ok, t_done + h, t_done)
        return r, n, ps, t_done, h * factor, k + 1, move + step_move

    zero = jnp.zeros((), c0.r.dtype)
    r, n, ps, t_done, h, k, move = jax.lax.while_loop(
        cond, body, (c0.r, c0.n, ps, zero, jnp.minimum(h, dt), jnp.int32(0), jnp.zeros_like(c0.l)))
    return r, n, ps, move, h, k, t_done < dt * (1 - 1e-9)


def _turn_about_z(n, angle):
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.stack([c * n[:, 0] - s * n[:, 1], s * n[:, 0] + c * n[:, 1], n[:, 2]], -1)


def _scatter(arr, idx, val):
    return arr.at[idx].set(val, mode="drop")


def _record(ev: Events, slot, **values) -> Events:
    """Write per-cell values into the event buffers at ``slot`` (E = beyond the buffer: dropped)."""
    return dataclasses.replace(ev, **{k: _scatter(getattr(ev, k), slot, v) for k, v in values.items()})


def colony_step(carry: SimCarry, ps, params, dt, key, opts: StepOptions):
    """One full step: mechanics, removal (quasi-3D), growth, division.

    ``ps`` supplies the pairs (`contacts.DensePairs` or `contacts.ListedPairs`)
    and is kept up to date with every motion, removal and division.
    Returns (carry, ps).
    """
    c = carry.cells
    N = c.capacity
    if opts.scheme == "adaptive":
        r, n, ps, move, h, k, failed = _adaptive_mechanics(c, ps, params, dt, carry.h, opts)
        extra = dict(h=h, n_substeps=carry.n_substeps + k, n_failed=carry.n_failed + failed.astype(jnp.int32))
    else:
        ps, pairs = ps.refresh(c, params)
        r, n, move = mechanics_step(c, pairs, params, dt, opts.scheme)
        extra = dict(h=carry.h, n_substeps=carry.n_substeps, n_failed=carry.n_failed)
    alive = c.alive
    t = carry.t + dt
    ev = carry.events
    E = ev.div_t.shape[0]

    # --- removal of detached cells (quasi-3D) ---
    n_removed = carry.n_removed
    if opts.mode == "quasi3d":
        gone = alive & detached(r, n, c.l, params.R)
        rank = jnp.cumsum(gone, dtype=jnp.int32) - 1
        slot = jnp.where(gone, ev.n_rem + rank, E)
        ev = _record(ev, slot, rem_t=jnp.broadcast_to(t, (N,)), rem_id=c.id, rem_r=r, rem_n=n, rem_l=c.l)
        ev = dataclasses.replace(ev, n_rem=ev.n_rem + jnp.sum(gone, dtype=jnp.int32))
        alive = alive & ~gone
        n_removed = n_removed + jnp.sum(gone, dtype=jnp.int32)

    ps = ps.dropped(alive)

    # --- growth, exact S4 ---
    l = jnp.where(alive, grow_length(c.l, c.alpha, dt, params.R), c.l)

    # --- division into free slots ---
    dividing = alive & (l >= params.l_div)
    rank = jnp.cumsum(dividing, dtype=jnp.int32) - 1
    free_slots = jnp.nonzero(~alive, size=N, fill_value=N)[0]
    n_free = jnp.sum(~alive, dtype=jnp.int32)
    ok = dividing & (rank < n_free)
    overflow = carry.slot_overflow | jnp.any(dividing & ~ok)
    target = jnp.where(ok, free_slots[jnp.clip(rank, 0, N - 1)], N)
    l_d = 0.5 * (l - 2.0 * params.R)
    r_plus, r_minus = daughter_positions(r, n, l_d, params.R)
    id_a = carry.next_id + 2 * rank
    id_b = id_a + 1
    n_new = jnp.sum(ok, dtype=jnp.int32)
    alpha_a = alpha_for_ids(key, jnp.where(ok, id_a, 0), params)
    alpha_b = alpha_for_ids(key, jnp.where(ok, id_b, 0), params)

    okc = ok[:, None]
    r_new = jnp.where(okc, r_plus, r)
    r_new = _scatter(r_new, target, r_minus)
    n_a, n_b = n, n
    if opts.division_angle_sd > 0:
        key_turn = jax.random.fold_in(key, 2**31 - 1)
        turn = lambda v, ids: _turn_about_z(  # noqa: E731
            v, opts.division_angle_sd * normal_by_id(key_turn, jnp.where(ok, ids, 0), n.dtype))
        n_a, n_b = turn(n, id_a), turn(n, id_b)
    n_new_arr = _scatter(jnp.where(okc, n_a, n), target, n_b)
    l_new = _scatter(jnp.where(ok, l_d, l), target, l_d)
    alpha = _scatter(jnp.where(ok, alpha_a, c.alpha), target, alpha_b)
    ids = _scatter(jnp.where(ok, id_a, c.id), target, id_b)
    parent = _scatter(jnp.where(ok, c.id, c.parent), target, c.id)
    t_birth = _scatter(jnp.where(ok, t, c.t_birth), target, jnp.broadcast_to(t, (N,)))
    alive_new = _scatter(alive, target, jnp.ones((N,), bool))

    slot = jnp.where(ok, ev.n_div + rank, E)
    ev = _record(ev, slot, div_t=jnp.broadcast_to(t, (N,)), div_mother=c.id, div_d1=id_a, div_d2=id_b)
    ev = dataclasses.replace(ev, n_div=ev.n_div + n_new)
    cells = CellState(r=r_new, n=n_new_arr, l=l_new, alpha=alpha, alive=alive_new, id=ids,
                      parent=parent, t_birth=t_birth)
    ps = ps.divided(ok, target, (r, n, l), cells)
    return SimCarry(cells=cells, t=t, next_id=carry.next_id + 2 * n_new, n_removed=n_removed,
                    n_divisions=carry.n_divisions + n_new, slot_overflow=overflow,
                    max_move=jnp.maximum(carry.max_move, jnp.max(move)), events=ev, **extra), ps


@partial(jax.jit, static_argnames=("n_steps", "opts", "contact_size"))
def run_chunk(carry: SimCarry, nbrs, origin, park, skin, params, dt, key, n_steps: int,
              opts: StepOptions, contact_size: int):
    """n_steps colony steps with a jax-md neighbour list and a contact list.

    The contact list (`contacts`, ``contact_size`` entries) is pruned from the
    jax-md list at the first step — which also rebuilds the jax-md list, so a
    chunk's result is a function of its start state alone and checkpoints
    resume bit for bit — and again whenever a cell's motion since the last
    prune could bring an unlisted pair into contact.

    Returns (carry, ps) with ps a `contacts.ListedPairs`; the host checks
    ``carry.slot_overflow``, the ``carry.events`` counts,
    ``ps.nbrs.did_buffer_overflow`` and ``ps.contacts.overflow``.
    """
    N = carry.cells.capacity
    ps = ListedPairs(nbrs=nbrs, contacts=empty_contacts(N, contact_size, carry.cells.r.dtype),
                     origin=origin, park=park, skin=skin)
    ps = dataclasses.replace(ps, nbrs=dataclasses.replace(
        nbrs, reference_position=ps.positions(carry.cells) + 1e6))  # force a rebuild

    def body(state, _):
        return colony_step(*state, params, dt, key, opts), None

    (carry, ps), _ = jax.lax.scan(body, (carry, ps), None, length=n_steps)
    return carry, ps


def simulate_dense(carry: SimCarry, params, dt, key, n_steps: int, opts: StepOptions):
    """n_steps colony steps with all pairs at a fixed capacity (pure, traceable).

    For small colonies: ``jax.jit``, ``jax.vmap`` (e.g. over a batch of
    parameters) and ``jax.grad`` (through the mechanics; divisions are
    discrete events) all apply.  Check ``carry.slot_overflow`` afterwards.
    """
    ps = DensePairs(all_pairs(carry.cells.capacity))

    def body(carry, _):
        return colony_step(carry, ps, params, dt, key, opts)[0], None

    carry, _ = jax.lax.scan(body, carry, None, length=n_steps)
    return carry
