"""Cell–surface interaction: elastic repulsion S7–S9, adhesion S10–S11, and
the moments of the contact-area density a(s) that the surface drag of S15 needs.

Along the centre line r + s n (s ∈ [−ℓ/2, ℓ/2]) the penetration is linear in s,

    δ(s) = R − (z + s n_z)                                            (S7)

and with cos²θ = 1 − n_z², sin²θ = n_z² (θ = asin n_z):

    δ_i^{5/2} = ∫ [R^{-1/2} cos²θ δ² + (4/3) sin²θ δ^{3/2}] ds        (S9)
    E_el = E R^{1/2} δ_i^{5/2}                                        (S8)
    a(s) = R^{1/2} cos²θ δ^{1/2} + π R sin²θ Θ(δ)                     (S11)
    E_ad = −Σ0 ∫ a(s) ds                                              (S10)

(the integration limits printed as ±s/2 in S9 are ±ℓ/2).

Exact integration.  Every integral needed is ∫ δ(s)^k s^j ds over the part of
the segment where δ > 0, with k ∈ {0, ½, 3/2, 2} and j ∈ {0, 1, 2}.  On the
contact interval we change variable to w = √δ: since δ is linear in s, s is
quadratic in w and ds = (2w/|n_z|) dw, so the integrand becomes a
*polynomial* in w of degree 2k + 1 + 2j ≤ 7, integrated exactly (to
round-off) by 4-point Gauss–Legendre.  The 1/|n_z| of ds cancels
analytically against the length of the w-interval,
(w₁ − w₂)(w₁ + w₂) = δ₁ − δ₂ = |n_z| L_c, which we use to write the result
without any division by n_z (see `_contact_quadrature`): horizontal cells
(n_z → 0) are not a special case.

The Hertz limits (tests): a vertical cell (n_z = 1) with bottom penetration d
has E_el = (8/15) E R^{1/2} d^{5/2}, the sphere–plane law, and contact area
π R d; a horizontal one E_el = E ℓ δ², a cylinder–plane law linear in the
load per length (F = 2 E ℓ δ), contact area ℓ √(R δ).
"""

from __future__ import annotations

import functools
import math
import operator

import jax.numpy as jnp
import numpy as np

from .fusion import boundary
from .safe import safe_div, safe_sqrt

__all__ = [
    "contact_integrals",
    "surface_energy",
    "surface_energy_terms",
    "area_moments",
    "penetration_ends",
]

# 4-point Gauss–Legendre on [0, 1] (exact for polynomials of degree ≤ 7).
_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


def penetration_ends(z, n_z, l, R):
    """δ at the two ends s = −ℓ/2 and s = +ℓ/2 of the centre line (S7), μm.

    Shapes broadcast: z, n_z, l (N,) (z, l in μm), R μm; returns two (N,) arrays.
    """
    m = R - z
    half = 0.5 * l * n_z
    return m + half, m - half


def _contact_quadrature(z, n_z, l, R):
    """Nodes and weights for ∫_{δ>0} f(δ(s), s) ds  ≈  Σ_q W_q f(w_q², s_q).

    Exact when f(w², s(w)) · w is a polynomial in w of degree ≤ 7.

    Derivation.  Let δ₁ ≥ δ₂ be δ at the two ends (end 1 deeper), and
    s_e = ±ℓ/2 the position of end 1.  The contact interval runs from end 1
    over a length L_c = ℓ (all in contact, δ₂ ≥ 0) or L_c = ℓ δ₁/(δ₁ − δ₂)
    (partial contact); along it δ falls linearly from δ₁ to δ₂⁺ = max(δ₂, 0).
    With w = √δ ∈ [w₂, w₁], the distance from end 1 is
        u(w) = L_c (δ₁ − w²)/(δ₁ − δ₂⁺) = L_c (1 − x)(w₁ + w)/(w₁ + w₂),
    where w = w₂ + (w₁ − w₂) x, x ∈ [0, 1]; and
        ds = |du/dw| dw = L_c 2w/((w₁ − w₂)(w₁ + w₂)) dw
           = L_c 2w/(w₁ + w₂) dx.
    So W_q = L_c · 2 w_q/(w₁ + w₂) · ω_q, no division by n_z anywhere.

    Returns:
      w: 4 arrays (…) of √δ at the nodes (μm^{1/2}), s: 4 arrays (…) of positions (μm),
      W: 4 arrays (…) of weights (μm) — one per node, as lists of arrays of the input
      shape (not (…, 4) arrays, whose sums over the minor axis are slow on XLA:CPU:
      `vec`) — L_c: (…) contact length (μm), and the contact interval [s_a, s_b]
      (…) each, s_a ≤ s_b.
    """
    d_minus, d_plus = penetration_ends(z, n_z, l, R)
    deeper_is_minus = d_minus >= d_plus
    d1 = jnp.where(deeper_is_minus, d_minus, d_plus)
    d2 = jnp.where(deeper_is_minus, d_plus, d_minus)
    s_e = jnp.where(deeper_is_minus, -0.5 * l, 0.5 * l)
    direction = jnp.where(deeper_is_minus, 1.0, -1.0)  # from end 1 inward

    touching = d1 > 0
    full = d2 > 0  # an end exactly at δ = 0 takes the partial branch (keeps ∂L_c/∂δ₂)
    d1_safe = jnp.where(touching, d1, 1.0)
    # partial contact: δ₁ − δ₂ > δ₁ > 0, so this division is safe.
    frac = safe_div(d1_safe, d1_safe - d2, ~full, fill=1.0)
    L_c = jnp.where(touching, l * frac, 0.0)

    w1 = jnp.sqrt(d1_safe)
    w2 = safe_sqrt(d2, full)
    wsum = w1 + w2
    w, s, W = [], [], []
    for x, om in zip(_GL_X.tolist(), _GL_W.tolist()):
        wq = w2 + (w1 - w2) * x
        u = L_c * (1.0 - x) * (w1 + wq) / wsum
        w.append(wq)
        s.append(s_e + direction * u)
        W.append(jnp.where(touching, L_c * 2.0 * wq / wsum * om, 0.0))
    s_far = s_e + direction * L_c
    s_a = jnp.minimum(s_e, s_far)
    s_b = jnp.maximum(s_e, s_far)
    return w, s, W, L_c, (s_a, s_b)


def contact_integrals(z, n_z, l, R):
    """The integrals of S9–S11 over the contact interval, exactly.

    Args:
      z: centre heights, shape (N,) (or scalar), μm.
      n_z: vertical component of the orientation, same shape.
      l: cylinder lengths, same shape, μm.
      R: cell radius, μm.

    Returns:
      dict of arrays of the same shape: ``I2`` = ∫δ² ds (μm³),
      ``I32`` = ∫δ^{3/2} ds (μm^{5/2}), ``I12`` = ∫δ^{1/2} ds (μm^{3/2}),
      ``I0`` = ∫Θ(δ) ds (μm, the contact length).
    """
    w, _, W, L_c, _ = _contact_quadrature(z, n_z, l, R)
    delta = [wq * wq for wq in w]
    return {
        "I2": _nodes_sum(Wq * dq * dq for Wq, dq in zip(W, delta)),
        "I32": _nodes_sum(Wq * dq * wq for Wq, dq, wq in zip(W, delta, w)),
        "I12": _nodes_sum(Wq * wq for Wq, wq in zip(W, w)),
        "I0": L_c,
    }


def _nodes_sum(terms):
    """Σ over the quadrature nodes, left to right (the order of a sum over a (…, 4) axis)."""
    terms = list(terms)
    out = terms[0]
    for t in terms[1:]:
        out = out + t
    return out


def surface_energy_terms(r, n, l, params):
    """Elastic (S8) and adhesive (S10) cell–surface energies per cell, pN·μm.

    Args:
      r: (N, 3) centres (μm); n: (N, 3) unit orientations; l: (N,) lengths (μm).
      params: `Params` (uses R, E_surface, Sigma0, and E_surface_sph, Sigma0_sph for
        the spherical terms when given: the authors' E_2, A_2).

    Returns:
      (E_el, E_ad), each (N,).
    """
    R = params.R
    n_z = n[..., 2]
    sin2 = n_z * n_z
    cos2 = 1.0 - sin2
    I = contact_integrals(r[..., 2], n_z, l, R)
    sqrtR = jnp.sqrt(R)
    if params.E_surface_sph is None and params.Sigma0_sph is None:
        # δ_i^{5/2} of S9
        d52 = cos2 * I["I2"] / sqrtR + (4.0 / 3.0) * sin2 * I["I32"]
        E_el = params.E_surface * sqrtR * d52
        area = sqrtR * cos2 * I["I12"] + math.pi * R * sin2 * I["I0"]
        E_ad = -params.Sigma0 * area
        return E_el, E_ad
    # separate constants of the cylindrical and spherical terms (the authors' code):
    # E_el = E_1 cos²θ ∫δ² + E_2 R^{1/2} (4/3) sin²θ ∫δ^{3/2},
    # E_ad = −A_1 R^{1/2} cos²θ ∫δ^{1/2} − A_2 πR sin²θ ∫Θ(δ)
    E_sph = params.E_surface if params.E_surface_sph is None else params.E_surface_sph
    S_sph = params.Sigma0 if params.Sigma0_sph is None else params.Sigma0_sph
    E_el = params.E_surface * cos2 * I["I2"] + E_sph * sqrtR * (4.0 / 3.0) * sin2 * I["I32"]
    E_ad = -(params.Sigma0 * sqrtR * cos2 * I["I12"] + S_sph * math.pi * R * sin2 * I["I0"])
    return E_el, E_ad


def surface_energy(r, n, l, params):
    """Total cell–surface energy E_s,i = E_el,i + E_ad,i of each cell (S12), pN·μm.

    Shapes: r, n (N, 3); l (N,); returns (N,).
    """
    E_el, E_ad = surface_energy_terms(r, n, l, params)
    return E_el + E_ad


def area_moments(r, n, l, R):
    """Moments ∫ a(s) s^j ds, j = 0, 1, 2, of the contact-area density S11.

    These weight the surface drag in the dissipation S15.

    Args:
      r: (N, 3) centres (μm); n: (N, 3) orientations; l: (N,) lengths (μm).
      R: radius (μm).

    Returns:
      (N, 3) array: columns μm², μm³, μm⁴.
    """
    n_z = n[..., 2]
    sin2 = n_z * n_z
    cos2 = 1.0 - sin2
    w, s, W, _, (s_a, s_b) = _contact_quadrature(r[..., 2], n_z, l, R)
    # summed node by node, in node order, then ended by a fusion boundary (`fusion.boundary`):
    # without one XLA:CPU fused the whole quadrature into the loop of every element of the
    # (N, 3, 3) friction (`mobility`), 2.5× slower.  (A jnp.sum over a (…, 4) node axis was
    # that boundary before, but XLA:CPU sums such a minor axis in an order that depends on
    # the array's length: from 1,024 cells on, a cell's friction came out 1 ulp apart, so
    # the capacity was part of the run.)
    cyl = boundary(*(functools.reduce(operator.add, [W[k] * w[k] * s[k]**j for k in range(len(w))])
                     for j in range(3)))
    # Θ term: ∫_{s_a}^{s_b} s^j ds, closed form.
    sph = [(s_b ** (j + 1) - s_a ** (j + 1)) / (j + 1) for j in range(3)]
    return jnp.stack(
        [jnp.sqrt(R) * cos2 * c + math.pi * R * sin2 * p for c, p in zip(cyl, sph)],
        axis=-1,
    )


#: A cell is *vertical* when |n_z| exceeds this (the seed's convention, Supplementary
#: Figs. 2, 10, 16); horizontal otherwise.  The one definition every count uses.
VERTICAL_NZ = 0.5


def touches_surface(r, n, l, R):
    """True where the centre line reaches below z = R, i.e. the lowest end has δ > 0 (S7):
    r_z − (ℓ/2)|n_z| < R.  The one surface-contact test: quasi-3D removal is its negation,
    "surface cells" of every analysis are where it holds.

    Works on numpy and JAX arrays alike.  r, n: (..., 3); l: (...); R: μm → (...) bool.
    """
    return r[..., 2] - 0.5 * l * abs(n[..., 2]) < R


def is_vertical(n):
    """|n_z| > VERTICAL_NZ (numpy or JAX).  n: (..., 3) → (...) bool."""
    return abs(n[..., 2]) > VERTICAL_NZ
