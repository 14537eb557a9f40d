"""Closest points between two cell centre-line segments (seed, text before S6).

A cell's centre line is the segment r + s n, s ∈ [−ℓ/2, ℓ/2].  We write
s = σ ℓ/2 with σ ∈ [−1, 1], so that the box constraint on σ depends on
nothing: the minimal distance d(r_i, n_i, ℓ_i, r_j, n_j, ℓ_j) is then a
min over a fixed set, and by the envelope theorem its gradient with respect
to *every* argument (ℓ included) is the partial gradient at the optimum
(σ*, τ*) held fixed.  `closest_parameters` therefore returns σ*, τ* under
``stop_gradient``: identical gradients, and no differentiation through the
clamping logic (faster, and no spurious NaN from it).

Parallel and anti-parallel segments: the minimum is attained on a whole
stretch; following the seed, the contact acts along the line joining the
centres of the overlapping stretches, i.e. σ* is the midpoint of the
overlap of segment j's projection onto segment i.  Zero-length segments
(points) and identical segments are handled without division by zero.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .safe import safe_div
from .vec import add, cols, dot, scale, stack, sub

__all__ = ["closest_parameters", "closest_parameters_cols", "closest_separation", "closest_separation_cols",
           "segment_distance_vector", "parallel_tolerance", "overlap_end_parameters", "overlap_end_parameters_cols"]


def parallel_tolerance(dtype) -> float:
    """sin² of the angle below which two segments are treated as parallel.

    The generic closest-point formula divides by det = |a|²|b|² sin²(angle),
    whose rounding error is ~ε |a|²|b|²; below ~100 ε the generic result is
    noise, so the parallel rule (midpoint of the overlap) takes over.
    Returns a dimensionless Python float (≈ 2.2e-14 in float64, 1.2e-5 in float32).
    """
    return float(100.0 * jnp.finfo(dtype).eps)


def closest_parameters(r_i, n_i, l_i, r_j, n_j, l_j):
    """Parameters σ*, τ* ∈ [−1, 1] of the closest points of two segments (for d_ij of S6).

    The closest points are r_i + σ* (ℓ_i/2) n_i and r_j + τ* (ℓ_j/2) n_j.  Batched
    over any leading axes (the math runs on columns, `closest_parameters_cols`).

    Args:
      r_i, r_j: centres, shape (..., 3), μm.
      n_i, n_j: orientations, shape (..., 3) (unit vectors).
      l_i, l_j: cylinder lengths, shape (...), μm (may be 0).

    Returns:
      (σ*, τ*), dimensionless, shape (...), without gradient (see module docstring).
    """
    return closest_parameters_cols(cols(r_i), cols(n_i), l_i, cols(r_j), cols(n_j), l_j)


def closest_parameters_cols(r_i, n_i, l_i, r_j, n_j, l_j):
    """`closest_parameters` on triples of columns (`vec`): r, n triples of (...) arrays,
    l (...) arrays; returns (σ*, τ*), each (...), without gradient."""
    a = scale(0.5 * l_i, n_i)
    b = scale(0.5 * l_j, n_j)
    d0 = sub(r_i, r_j)
    A = dot(a, a)
    B = dot(a, b)
    C = dot(b, b)
    D = dot(a, d0)
    F = dot(b, d0)
    det = A * C - B * B
    tol = parallel_tolerance(jnp.result_type(d0[0]))
    generic = det > tol * A * C

    # Generic case: stationary point of |d0 + σa − τb|² (lines), then clamp.
    sigma_line = safe_div(B * F - C * D, det, generic)  # generic implies det > 0
    # Parallel case: projection of segment j onto i's axis spans
    # σ ∈ [(−D − |B|)/A, (−D + |B|)/A]; take the midpoint of its overlap
    # with [−1, 1] (clamped, so disjoint segments give the nearest end).
    lo = jnp.maximum(-1.0, safe_div(-D - jnp.abs(B), A))
    hi = jnp.minimum(1.0, safe_div(-D + jnp.abs(B), A))
    sigma_par = 0.5 * (lo + hi)
    sigma = jnp.clip(jnp.where(generic, sigma_line, sigma_par), -1.0, 1.0)
    sigma = jnp.where(A > 0, sigma, 0.0)
    # Best τ for this σ, clamped; then best σ for that τ, clamped
    # (the standard two-pass segment–segment algorithm).
    tau = jnp.clip(safe_div(B * sigma + F, C), -1.0, 1.0)
    sigma = jnp.where(A > 0, jnp.clip(safe_div(B * tau - D, A), -1.0, 1.0), 0.0)
    return jax.lax.stop_gradient(sigma), jax.lax.stop_gradient(tau)


def closest_separation(r_i, n_i, l_i, r_j, n_j, l_j, closest=None):
    """Separation of the closest points of two segments, with their arc positions.

    The separation Δ = (r_i + s_i n_i) − (r_j + s_j n_j), with s_i = σ* ℓ_i/2,
    s_j = τ* ℓ_j/2 the arc positions (μm from the centre) of the closest points; the
    distance of S6 is its norm.  Batched over any leading axes; the closest-point
    parameters carry no gradient (envelope theorem, module docstring).  The rule
    itself is `closest_separation_cols`.

    Args:
      r_i, r_j: centres, (..., 3), μm.  n_i, n_j: unit orientations, (..., 3).
      l_i, l_j: cylinder lengths, (...), μm.
      closest: optional (σ*, τ*), each (...), e.g. from `closest_parameters`
        or `energy.pair_closest`; computed when omitted.

    Returns:
      (Δ (..., 3) μm, s_i (...) μm, s_j (...) μm).
    """
    d, s_i, s_j = closest_separation_cols(cols(r_i), cols(n_i), l_i, cols(r_j), cols(n_j), l_j, closest)
    return stack(d), s_i, s_j


def closest_separation_cols(r_i, n_i, l_i, r_j, n_j, l_j, closest=None):
    """The one implementation of the closest-point separation, on triples of columns
    (`vec`): returns (Δ triple (μm), s_i, s_j (μm)), as `closest_separation`."""
    if closest is None:
        closest = closest_parameters_cols(r_i, n_i, l_i, r_j, n_j, l_j)
    sigma, tau = jax.lax.stop_gradient(closest)
    s_i = 0.5 * l_i * sigma
    s_j = 0.5 * l_j * tau
    return sub(add(r_i, scale(s_i, n_i)), add(r_j, scale(s_j, n_j))), s_i, s_j


def segment_distance_vector(r_i, n_i, l_i, r_j, n_j, l_j, closest=None):
    """Vector from the closest point on segment j to that on segment i (μm).

    Its norm is the centre-line distance d_ij of S6 (overlap δ_ij = 2R − d_ij).
    Differentiable in all arguments; the closest-point parameters carry no
    gradient (envelope theorem, module docstring), so they may be passed in
    precomputed as ``closest = (σ*, τ*)`` (the stepper computes them once per
    step for the forces and the stiffness blocks).

    Shapes: r, n (3,), l scalar; returns (3,) (batched: `closest_separation`).
    """
    return closest_separation(r_i, n_i, l_i, r_j, n_j, l_j, closest)[0]


def overlap_end_parameters(r_i, n_i, l_i, r_j, n_j, l_j):
    """Parameters (σ_lo, τ_lo, σ_hi, τ_hi) of the two *ends* of the overlapping stretch.

    The stretch is that of the parallel rule above: σ ∈ [lo, hi], the projection
    (−D ± |B|)/A of segment j onto segment i's axis clipped to [−1, 1]; at each end
    τ is the best one for that σ, clipped.  For near-parallel segments the closest
    point is one of these two ends (or, for a twist, between them), and it jumps
    from one to the other as the pair passes through parallel (the kink of S6 that
    `stiffness.contact_kink_sums` handles).  Disjoint projections give lo = hi.
    Batched like `closest_parameters` (the rule: `overlap_end_parameters_cols`); no gradient.
    """
    return overlap_end_parameters_cols(cols(r_i), cols(n_i), l_i, cols(r_j), cols(n_j), l_j)


def overlap_end_parameters_cols(r_i, n_i, l_i, r_j, n_j, l_j):
    """`overlap_end_parameters` on triples of columns (`vec`)."""
    a = scale(0.5 * l_i, n_i)
    b = scale(0.5 * l_j, n_j)
    d0 = sub(r_i, r_j)
    A, B, C, D, F = dot(a, a), dot(a, b), dot(b, b), dot(a, d0), dot(b, d0)
    lo = jnp.clip(jnp.maximum(-1.0, safe_div(-D - jnp.abs(B), A)), -1.0, 1.0)
    hi = jnp.clip(jnp.minimum(1.0, safe_div(-D + jnp.abs(B), A)), -1.0, 1.0)
    hi = jnp.maximum(hi, lo)
    tau_lo = jnp.clip(safe_div(B * lo + F, C), -1.0, 1.0)
    tau_hi = jnp.clip(safe_div(B * hi + F, C), -1.0, 1.0)
    return tuple(jax.lax.stop_gradient(x) for x in (lo, tau_lo, hi, tau_hi))
