"""Overdamped mobility from the dissipation function S15 with |n| = 1 (S17).

With v(s) = ṙ + s ṅ (S14), the dissipation of cell i,

    P = ½ ∫ [η0 |v|² + (η1 a(s)/R) |v − (v·ẑ)ẑ|²] ds,                 (S15)

is a quadratic form in (ṙ, ṅ) fixed by the moments
    m_j = η0 ∫ s^j ds + (η1/R) ∫ a(s) s^j ds   (in-plane components x, y),
    m_j = η0 ∫ s^j ds                           (vertical component z),
j = 0, 1, 2, with ∫ s^j ds = ℓ, 0, ℓ³/12 and the area moments from
`surface.area_moments`.  Because the drag is diagonal in Cartesian
components, the 6×6 friction matrix is three 2×2 blocks
    [[k0_c, k1_c], [k1_c, k2_c]] acting on (ṙ_c, ṅ_c),  c = x, y, z.

S17 with the Lagrange multiplier λ of |n|² = 1 reads, per component,
    k0_c ṙ_c + k1_c ṅ_c = F_c,
    k1_c ṙ_c + k2_c ṅ_c = G_c + λ n_c,      Σ_c n_c ṅ_c = 0,
with F = −∂E/∂r, G = −∂E/∂n.  Inverting each 2×2 block (det_c = k0 k2 − k1² > 0)
and imposing the constraint gives λ in closed form:
    λ = −Σ_c n_c (k0_c G_c − k1_c F_c)/det_c  /  Σ_c k0_c n_c²/det_c.
No linear solve, exact, vmappable.  The orientation is advanced on the unit
sphere by the exponential map (`advance_orientation`), so |n| = 1 holds to
round-off for any step.
"""

from __future__ import annotations

import jax.numpy as jnp

from .surface import area_moments

__all__ = ["friction_coefficients", "velocities", "advance_orientation"]


def friction_coefficients(r, n, l, params):
    """Per-cell, per-component friction moments k_j (S15).

    Args:
      r, n: (N, 3); l: (N,) (μm); params: `Params` (R, eta0, eta1).

    Returns:
      (N, 3, 3) array K with K[i, c, j] = k_j of component c (x, y, z) of
      cell i: units pN·s/μm (j = 0), pN·s (j = 1), pN·s·μm (j = 2).
    """
    amb = jnp.stack(
        [params.eta0 * l, jnp.zeros_like(l), params.eta0 * l**3 / 12.0], axis=-1
    )  # (N, 3) over j
    surf = (params.eta1 / params.R) * area_moments(r, n, l, params.R)  # (N, 3)
    inplane = amb + surf
    return jnp.stack([inplane, inplane, amb], axis=-2)  # (N, c, j)


def velocities(F, G, n, K):
    """Overdamped velocities (ṙ, ṅ) of S17 with the constraint n·ṅ = 0.

    Args:
      F: (N, 3) forces −∂E/∂r plus applied forces (pN).
      G: (N, 3) generalized forces −∂E/∂n plus applied ones (pN·μm); an
        applied torque T enters as G = T × n.
      n: (N, 3) unit orientations.
      K: (N, 3, 3) from `friction_coefficients`.

    Returns:
      ṙ (μm/s) and ṅ (1/s), each (N, 3); ṅ ⊥ n.  Cells with a singular
      friction (e.g. empty slots of length 0) get zero velocity.
    """
    k0, k1, k2 = K[..., 0], K[..., 1], K[..., 2]
    det = k0 * k2 - k1 * k1
    ok = det > 0
    inv = jnp.where(ok, 1.0 / jnp.where(ok, det, 1.0), 0.0)
    num = jnp.sum(n * (k0 * G - k1 * F) * inv, axis=-1)
    den = jnp.sum(k0 * n * n * inv, axis=-1)
    lam = jnp.where(den > 0, -num / jnp.where(den > 0, den, 1.0), 0.0)
    Gc = G + lam[..., None] * n
    rdot = (k2 * F - k1 * Gc) * inv
    ndot = (k0 * Gc - k1 * F) * inv
    return rdot, ndot


def advance_orientation(n, ndot, dt):
    """n(t + dt) along the great circle with initial velocity ṅ (exponential map).

    n' = cos(|ṅ|dt) n + sin(|ṅ|dt) ṅ/|ṅ|, then renormalised against
    round-off; ṅ is first projected onto the tangent plane.  Shapes (N, 3).
    """
    ndot = ndot - jnp.sum(ndot * n, axis=-1, keepdims=True) * n
    speed2 = jnp.sum(ndot * ndot, axis=-1, keepdims=True)
    ok = speed2 > 0
    speed = jnp.where(ok, jnp.sqrt(jnp.where(ok, speed2, 1.0)), 0.0)
    phi = speed * dt
    # sin(φ)/φ · dt · ṅ, with jnp.sinc(x) = sin(πx)/(πx) smooth at 0
    out = jnp.cos(phi) * n + (dt * jnp.sinc(phi / jnp.pi)) * ndot
    return out / jnp.linalg.norm(out, axis=-1, keepdims=True)
