"""The total energy E({r_i, n_i}) of S16, and forces and torques by ``jax.grad``.

    E = Σ_i (E_el,i + E_ad,i) + Σ_{pairs} E_cell-cell,ij                (S16)
    E_cell-cell,ij = E0 R^{1/2} δ_ij^{5/2},  δ_ij = 2R − d_ij,  δ_ij > 0  (S6)

with d_ij the distance between the two centre-line segments (`geometry`)
and E_el, E_ad the cell–surface terms S8–S11 (`surface`).

Pair counting.  S16 prints Σ_{i≠j}; S17 takes the force on cell i from the
energy E_i of cell i, which contains each contact of i once.  The force
−∂E_i/∂q_i equals −∂E/∂q_i only if E counts each unordered pair once, so
that is what E does here (and what the Hertz law E0 R^{1/2} δ^{5/2} for a
single contact means).  Summing over ordered pairs would double every
cell–cell force.

Degenerate contacts.  When two centre lines intersect (d = 0: e.g. two
horizontal cells at the same height, crossing) the distance has no
gradient direction.  For |Δ| below √ε·R the separation vector is shifted by
√ε·R along the common normal n_i × n_j (antisymmetric in i ↔ j, so Newton's
third law holds), or, for collinear segments, along r_i − r_j; for exactly
identical segments no direction exists and that pair's force is zero (by
symmetry), but finite.  Away from d ≈ 0 nothing is changed.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from .geometry import closest_parameters_cols, closest_separation_cols
from .safe import safe_sqrt
from .vec import cols, cross, dot, stack, sub
from .surface import surface_energy

__all__ = [
    "pair_overlap",
    "pair_overlap_cols",
    "pair_energy",
    "pair_energy_cols",
    "gather_pairs",
    "gather_pair_cols",
    "prepared_rows",
    "gather_prepared",
    "row_args",
    "closest_cols",
    "masked_energies_cols",
    "all_pairs",
    "pair_energies",
    "pair_closest",
    "contact_energy",
    "total_energy",
    "generalized_forces",
    "torques",
]


def pair_overlap(r_i, n_i, l_i, r_j, n_j, l_j, R, closest=None):
    """Overlap δ_ij = 2R − d_ij of two cells (μm); negative when apart (S6).

    Shapes: r, n (..., 3), l (...) — one pair or a batch element-wise; ``closest``
    optional precomputed closest-point parameters (see
    `geometry.segment_distance_vector`).  The rule is `pair_overlap_cols`.
    """
    return pair_overlap_cols(cols(r_i), cols(n_i), l_i, cols(r_j), cols(n_j), l_j, R, closest)


def pair_overlap_cols(r_i, n_i, l_i, r_j, n_j, l_j, R, closest=None):
    """`pair_overlap` on triples of columns (`vec`), with the degenerate-contact shift
    of the module docstring; returns δ (...) μm."""
    delta_vec, _, _ = closest_separation_cols(r_i, n_i, l_i, r_j, n_j, l_j, closest)
    tiny = jnp.sqrt(jnp.finfo(jnp.result_type(delta_vec[0])).eps) * R
    degenerate = dot(delta_vec, delta_vec) < tiny * tiny
    normal = cross(n_i, n_j)
    nn = dot(normal, normal)
    has_normal = nn > tiny * tiny
    centres = sub(r_i, r_j)
    n_norm = jnp.where(nn > 0, jnp.sqrt(nn), 1.0)  # `safe.safe_unit`, on columns
    cc = dot(centres, centres)
    c_norm = jnp.where(cc > 0, jnp.sqrt(cc), 1.0)
    fallback = tuple(jax.lax.stop_gradient(jnp.where(has_normal, a / n_norm, b / c_norm))
                     for a, b in zip(normal, centres))
    delta_vec = tuple(jnp.where(degenerate, d + tiny * f, d) for d, f in zip(delta_vec, fallback))
    return 2.0 * R - safe_sqrt(dot(delta_vec, delta_vec))


def pair_energy(r_i, n_i, l_i, r_j, n_j, l_j, params, closest=None):
    """Hertz contact energy E0 R^{1/2} δ^{5/2} of one pair (S6), pN·μm; 0 when apart.
    With ``params.Sigma0_cc`` given, minus the adhesion Sigma0_cc·πRδ of the contact.

    Shapes: r, n (..., 3), l (...) (μm; one pair, or a batch element-wise); params:
    `Params` (R, E0); ``closest`` optional (σ*, τ*) as in `pair_overlap`.  Returns (...).
    The rule is `pair_energy_cols`.
    """
    return pair_energy_cols(cols(r_i), cols(n_i), l_i, cols(r_j), cols(n_j), l_j, params, closest)


def pair_energy_cols(r_i, n_i, l_i, r_j, n_j, l_j, params, closest=None):
    """`pair_energy` on triples of columns (`vec`): the one implementation of S6."""
    delta = pair_overlap_cols(r_i, n_i, l_i, r_j, n_j, l_j, params.R, closest)
    d = jnp.where(delta > 0, delta, 0.0)
    e = params.E0 * jnp.sqrt(params.R) * d * d * jnp.sqrt(d)
    if params.Sigma0_cc is None:
        return e
    # cell–cell adhesion (the authors' A_0): −Σ_cc × the Hertz contact area πRδ
    return e - params.Sigma0_cc * math.pi * params.R * d


def all_pairs(n_cells: int):
    """Index pairs i < j of all cells, int (2, n(n−1)/2): the pair sum of S16 in full
    (O(N²), for small systems and tests; runs use a neighbour list)."""
    i, j = jnp.triu_indices(n_cells, k=1)
    return jnp.stack([i, j])


def gather_pairs(r, n, l, alive, pairs):
    """Gather the two cells of each listed pair, with the pair mask.

    An index ≥ N (jax-md's padding) or a dead cell masks the pair.  A cell
    whose state went NaN/Inf must not contaminate its neighbours (so the
    run's error names the right cell): its pairs are dropped and safe values
    fed instead.

    Args:
      r, n: (N, 3) centres (μm) and orientations; l: (N,) lengths (μm);
      alive: (N,) bool; pairs: (2, M) int.

    Returns:
      (valid (M,) bool, (i, j) each (M,) int clamped to [0, N), and
      (r_i, n_i, l_i, r_j, n_j, l_j) with shapes (M, 3), (M, 3), (M,), ...).
    """
    valid, ij, (ri, ni, li, rj, nj, lj) = gather_pair_cols(r, n, l, alive, pairs)
    return valid, ij, (stack(ri), stack(ni), li, stack(rj), stack(nj), lj)


def gather_pair_cols(r, n, l, alive, pairs):
    """`gather_pairs` with the vectors as triples of (M,) columns (`vec`): the state
    packed as (N, 6) rows [r, n], one row gather per end (one row scatter each in
    ``jax.grad``), then sliced into columns (`prepared_rows`, `gather_prepared`)."""
    valid, ij, (a, b), (la, lb) = gather_prepared(prepared_rows(r, n, l, alive), pairs)
    return valid, ij, row_args(a, la, b, lb)


def prepared_rows(r, n, l, alive):
    """The per-cell part of `gather_pair_cols`: (rows, l, ok, finite) with rows (N, 6) =
    [r, n] (safe values in non-finite rows), l (N,) (0 where not finite), ok (N,) bool =
    alive and finite, finite (N,) bool."""
    rows = jnp.concatenate([r, n], -1)
    finite = jnp.all(jnp.isfinite(rows), -1) & jnp.isfinite(l)
    ok = alive & finite
    rows = jnp.where(finite[:, None], rows, jnp.asarray([0.0, 0.0, 0.0, 1.0, 1.0, 1.0], r.dtype))
    l = jnp.where(finite, l, 0.0)
    return rows, l, ok, finite


def gather_prepared(prep, pairs):
    """The per-pair part of `gather_pair_cols`, from `prepared_rows`: (valid (M,), (i, j)
    clamped to [0, N), (a, b) the two ends' (M, 6) rows, (l_i, l_j) (M,))."""
    rows, l, ok, _ = prep
    N = rows.shape[0]
    i, j = pairs[0], pairs[1]
    valid = (i < N) & (j < N) & (i != j)
    ic = jnp.minimum(i, N - 1)
    jc = jnp.minimum(j, N - 1)
    valid = valid & ok[ic] & ok[jc]
    return valid, (ic, jc), (rows[ic], rows[jc]), (l[ic], l[jc])


def row_args(a, la, b, lb):
    """(r_i, n_i, l_i, r_j, n_j, l_j) as triples of columns, from the ends' (M, 6) rows."""
    return ((a[:, 0], a[:, 1], a[:, 2]), (a[:, 3], a[:, 4], a[:, 5]), la,
            (b[:, 0], b[:, 1], b[:, 2]), (b[:, 3], b[:, 4], b[:, 5]), lb)


def pair_closest(r, n, l, alive, pairs):
    """Closest-point parameters (σ*, τ*) of the listed pairs (for d_ij of S6), each (M,),
    dimensionless, no gradient.  Args as in `gather_pairs`.

    Computed once, they serve the energy (`pair_energies` with ``closest``)
    and the stiffness blocks (`stiffness.contact_gn_sums`) of the same step.
    """
    _, _, args = gather_pair_cols(r, n, l, alive, pairs)
    return closest_cols(args)


def closest_cols(args):
    """`pair_closest` on gathered columns ``args`` (`row_args`): (σ*, τ*) each (M,), with
    the gradient stopped — the one place of that rule."""
    return jax.lax.stop_gradient(closest_parameters_cols(*args))


def masked_energies_cols(valid, args, params, closest=None):
    """`pair_energy_cols` of gathered columns ``args`` (`row_args`), 0 where not
    ``valid`` (M,) — the one place of the pair mask of `pair_energies`."""
    return jnp.where(valid, pair_energy_cols(*args, params, closest), 0.0)


def pair_energies(r, n, l, alive, params, pairs, closest=None):
    """Energies of the listed pairs (S6), shape (M,); masked pairs give 0.

    Args:
      r, n: (N, 3); l: (N,); alive: (N,) bool.
      pairs: (2, M) int, each unordered pair once; an index ≥ N (jax-md's
        padding) or a dead cell masks the pair.
      closest: optional (σ*, τ*) from `pair_closest` (same r, n, l, pairs).
    """
    valid, _, args = gather_pair_cols(r, n, l, alive, pairs)
    return masked_energies_cols(valid, args, params, closest)


def contact_energy(r, n, l, alive, params, pairs, closest=None):
    """Sum of the cell–cell energies S6 of the listed pairs, pN·μm (see `pair_energies`)."""
    return jnp.sum(pair_energies(r, n, l, alive, params, pairs, closest))


@jax.jit
def total_energy(r, n, l, alive, params, pairs=None):
    """Total energy of S16 (pN·μm): surface terms of live cells + pair contacts.

    Args:
      r: (N, 3) centres (μm); n: (N, 3) unit orientations;
      l: (N,) cylinder lengths (μm); alive: (N,) bool mask;
      params: `Params`;
      pairs: optional (2, M) int array of unordered pairs (neighbour list);
        default: all i < j (O(N²), for small systems and tests).

    Returns:
      scalar energy, pN·μm.
    """
    if pairs is None:
        pairs = all_pairs(r.shape[0])
    e_surface = jnp.where(alive, surface_energy(r, n, l, params), 0.0)
    return jnp.sum(e_surface) + jnp.sum(pair_energies(r, n, l, alive, params, pairs))


@jax.jit
def generalized_forces(r, n, l, alive, params, pairs=None):
    """F = −∂E/∂r (pN) and G = −∂E/∂n (pN·μm) of S16, each (N, 3), by ``jax.grad``.

    The right-hand side of S17; arguments as in `total_energy`.

    G is the unconstrained gradient with respect to the 3-vector n; its
    component along n is taken up by the Lagrange multiplier of S17 (see
    `mobility.velocities`); the physical torque is n × G (`torques`).
    """
    gr, gn = jax.grad(total_energy, argnums=(0, 1))(r, n, l, alive, params, pairs)
    return -gr, -gn


def torques(n, G):
    """Torque about each cell centre, τ = n × G (pN·μm), shape (N, 3)."""
    return jnp.cross(n, G)
