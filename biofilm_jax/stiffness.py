"""Per-cell stiffness blocks for the linearly implicit (block-Jacobi) step.

The stiff modes of the model are per cell: a cell's height and tilt on the
surface (relaxation time η0/(3E): 23 ms at η0 = 20 Pa·s), and in full 3D the
motion of a cell against its own contacts through the weak ambient drag.
The semi-implicit scheme of `integrate` solves, per cell,

    (M_i/dt + D_i) Δq_i = f_i,   with n_i·Δn_i = 0,

where M_i is the friction of S15 and D_i ≈ ∂²E/∂q_i² is a positive
semi-definite approximation of the *diagonal block* of the Hessian of S16:

* surface part: the exact 2×2 Hessian of E_s,i in (z, n_z) (E_s depends on n
  only through n_z), by ``jax.hessian`` of the simulator's own
  `surface.surface_energy`, clipped to its positive part;
* contacts: the Gauss–Newton term φ''(δ) ∇δ ∇δᵀ of each pair energy
  φ(δ) = E0 R^{1/2} δ^{5/2}, with ∇_{r_i}δ = −ê, ∇_{n_i}δ = −s_i ê (ê the unit
  separation, s_i the arc position of the closest point);
* the curvature of the constraint |n| = 1: +max(n·G, 0) on the tangent plane.

D only sets the stability of the step: the forces on the right-hand side are
the exact ``jax.grad`` forces, so the scheme is consistent (first order) for
any D; because D is PSD and contains each contact's full diagonal weight, the
contact network is treated like a graph Laplacian preconditioned by its
degree, which keeps the step stable far beyond the explicit limit.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .geometry import closest_parameters
from .surface import surface_energy

__all__ = ["surface_hessian_zn", "contact_gn_blocks", "psd_2x2"]


def _safe_sqrt(x):
    ok = x > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, x, 1.0)), 0.0)


def psd_2x2(a, b, c):
    """Positive part of the symmetric 2×2 [[a, b], [b, c]] (batched), as (a', b', c').

    Differentiable everywhere (safe square roots), also for a zero matrix."""
    tr = 0.5 * (a + c)
    disc = _safe_sqrt(0.25 * (a - c) ** 2 + b * b)
    l1, l2 = tr + disc, tr - disc  # l1 ≥ l2
    # eigenvector of l1: (b, l1 − a) or (l1 − c, b); pick the better conditioned
    v1x = jnp.where(a >= c, l1 - c, b)
    v1y = jnp.where(a >= c, b, l1 - a)
    nv = _safe_sqrt(v1x * v1x + v1y * v1y)
    ok = nv > 0
    v1x = jnp.where(ok, v1x / jnp.where(ok, nv, 1.0), 1.0)
    v1y = jnp.where(ok, v1y / jnp.where(ok, nv, 1.0), 0.0)
    v2x, v2y = -v1y, v1x
    l1p, l2p = jnp.maximum(l1, 0.0), jnp.maximum(l2, 0.0)
    return (l1p * v1x * v1x + l2p * v2x * v2x,
            l1p * v1x * v1y + l2p * v2x * v2y,
            l1p * v1y * v1y + l2p * v2y * v2y)


def surface_hessian_zn(r, n, l, params):
    """Hessian of E_s,i with respect to (z, n_z) per cell, PSD-clipped.

    Shapes: r, n (N, 3); l (N,).  Returns (h_zz, h_zn, h_nn), each (N,), in
    pN/μm, pN, pN·μm.
    """

    def e(zn, ri, ni, li):
        rr = ri.at[2].set(zn[0])[None]
        nn = ni.at[2].set(zn[1])[None]
        return surface_energy(rr, nn, li[None], params)[0]

    zn = jnp.stack([r[:, 2], n[:, 2]], -1)
    H = jax.vmap(jax.hessian(e))(zn, r, n, l)
    return psd_2x2(H[:, 0, 0], H[:, 0, 1], H[:, 1, 1])


def contact_gn_blocks(r, n, l, alive, params, pairs):
    """Σ_j φ''(δ_ij) u_i u_iᵀ per cell, u_i = (ê, s_i ê) (Gauss–Newton of S6).

    Args:
      r, n: (N, 3); l: (N,); alive: (N,); pairs: (2, M) as in `energy`.

    Returns:
      (N, 6, 6) PSD blocks in the coordinates (r, n), pN/μm etc.
    """
    N = r.shape[0]
    i, j = pairs[0], pairs[1]
    valid = (i < N) & (j < N) & (i != j)
    ic, jc = jnp.minimum(i, N - 1), jnp.minimum(j, N - 1)
    valid = valid & alive[ic] & alive[jc]

    def one(ri, ni, li, rj, nj, lj):
        sig, tau = closest_parameters(ri, ni, li, rj, nj, lj)
        si, sj = 0.5 * li * sig, 0.5 * lj * tau
        d = (ri + si * ni) - (rj + sj * nj)
        dist = jnp.sqrt(jnp.maximum(d @ d, 1e-30))
        e = d / dist
        delta = 2.0 * params.R - dist
        w = 3.75 * params.E0 * jnp.sqrt(params.R) * _safe_sqrt(delta)  # φ''(δ), 0 if apart
        ui = jnp.concatenate([e, si * e])
        uj = jnp.concatenate([e, sj * e])
        return w * jnp.outer(ui, ui), w * jnp.outer(uj, uj)

    Bi, Bj = jax.vmap(one)(r[ic], n[ic], l[ic], r[jc], n[jc], l[jc])
    m = valid[:, None, None]
    Bi, Bj = jnp.where(m, Bi, 0.0), jnp.where(m, Bj, 0.0)
    out = jnp.zeros((N, 6, 6), r.dtype)
    out = out.at[ic].add(Bi)
    return out.at[jc].add(Bj)
