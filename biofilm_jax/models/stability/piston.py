r"""Compression (piston) model of the seed, S27–S37, on the simulator's energy.

Rigid spheres of radius R ("pistons") surround the cell in the xy plane at the
height z0 of its rest midline, each touching it at rest (centre 2R from the
centre line) and free to move only along its rest line of approach u (outward
unit vector, in the xy plane).  As the cell moves, each piston advances by Δ so
that it stays in contact, and the pistons do the work (S31)

    W_p = p [ ∫_{−ℓ/2}^{ℓ/2} ds (Δ_side,+ + Δ_side,−) + R ∫_0^π dφ (Δ_end,+ + Δ_end,−) ],

with E_cp = E_s − W_p (S32).  The linear stability matrix is S35,
D = −M H(E_cp), M = diag(1/(η0ℓ), 12/(η0ℓ³)) (S33–S34; here taken from the
simulator's friction at rest, which equals it), and H the Hessian in (z, θ)
by ``jax.hessian``.  Because W_p is linear in p, H = H_s − p H_w, and the
thresholds are the generalized eigenvalues of (H_s, H_w): p_t for the rotational
mode, p_z for the vertical one (`piston_thresholds`).  Units μm, pN, s;
pressures (forces per length of perimeter) pN/μm.

Choices where the seed is ambiguous (each justified; tests show which do not
matter; the table is in docs/stability.md):

* Piston directions.  S27 prints the angle of attack m̂ = (sin φ, 0, cos φ),
  a vector in the xz plane, while the text puts the pistons "around its perimeter
  in the xy plane" moving "in the xy plane".  We take m̂ = (sin φ, cos φ, 0),
  φ ∈ [0, π] (φ = π/2 the pole of the cap), u = ±m̂ for the ± cap and u = ±ŷ for
  the sides (S29).  S27 also prints +(ℓ/2)n̂; with it |d_end| ≠ 2R at rest, so the
  vector from the cap centre r ± (ℓ/2)n̂ to the piston needs ∓(ℓ/2)n̂ (a sign
  typo).  With these, the closed form S36's denominator is reproduced exactly.
* Perimeter element.  S31 prints p∫dφ Δ_end, which is a force, not an energy
  (p is a force per length).  The missing length is the arc element of the
  cell's own outline on the cap, R dφ (the contact line of the pistons; the
  sides use ds of the same outline).  This gives S36's denominator
  ℓ² + 3πℓR + 24R²; the piston centres' circle, 2R dφ, would give
  ℓ² + 6πℓR + 48R² instead (``arc_radius``; tested both ways).
* Contact law.  ``contact="seed"`` uses S28 for caps (distance to the cap centre
  = 2R) and S30 for sides (distance to the infinite centre line = 2R);
  ``contact="segment"`` uses the exact sphere–spherocylinder contact (distance to
  the finite centre segment).  They differ only on sets of pistons of measure
  O(θ), by O(θ²), so the Hessians — and p_t, p_z — are identical (tested).
  Where a cap has moved out of a piston's reach (far beyond the linear regime)
  the "seed" law takes the piston to its closest approach.

Both modes decouple: ∂²E_cp/∂z∂θ = 0 (S35's statement; tested).

Beyond the linear threshold.  In the simulator's energy the tilt bifurcation at
p_t is supercritical: just above p_t the cell tilts to a finite angle θ(p) (its
raised end approaching the surface, where the adhesion stiffens like δ^{−1/2})
and stays there; it tips over only above the fold of that tilted branch,
p_tip ≈ 1.26–1.77 p_t for the seed's parameters and ℓ = 2.6–1 μm (`branch_pressure`,
`tip_pressure`, `branch_angle`; the dynamic tests confirm both thresholds).  Outside the
(z, θ) plane of S35 the rigid pistons are also (weakly) destabilising in-plane:
a translation ε along the axis makes the flank pistons of both caps advance by
ε² cos²φ/(4R), so ∂²E_cp/∂x² = −πp/2 (tested).  Its growth rate is set by the
surface drag η1 and is ~10⁻³ of the tilt mode's at p ≈ p_t; S35 ignores it, so
do we (the dynamic check starts on the symmetry axis).
"""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ...physics.mobility import friction_coefficients
from ...physics.safe import safe_div, safe_sqrt
from .cell import at_end_contact, cell_state, lift_angle, rest_height, surface_energy_zt
from .peeling import b3
from .search import bisect, first_maximum

__all__ = ["piston_work", "piston_energy", "piston_hessians", "mobility_zt", "stiffness_matrix",
           "stiffness_eigenvalues", "piston_thresholds", "branch_pressure", "tip_pressure",
           "branch_angle"]

_PI = math.pi


def _gauss(n, a, b, dtype):
    x, w = np.polynomial.legendre.leggauss(n)
    x = jnp.asarray(x, dtype)
    w = jnp.asarray(w, dtype)
    return 0.5 * (b - a) * x + 0.5 * (b + a), 0.5 * (b - a) * w


def _pistons(l, R, z_p, n_quad, arc_radius):
    """The pistons of S27–S31, in four blocks of n_quad: sides +, −, caps +, −.

    Rest centres P0 (K, 3) (μm), approach directions u (K, 3) (outward, xy plane),
    quadrature weights (K,) (μm: ds, or arc_radius·dφ); K = 4 n_quad."""
    dtype = jnp.result_type(l, R, z_p)
    s, ws = _gauss(n_quad, -0.5 * l, 0.5 * l, dtype)
    phi, wphi = _gauss(n_quad, 0.0, _PI, dtype)
    one = jnp.ones_like(s)
    zero = jnp.zeros_like(s)
    P, U, W = [], [], []
    for sign in (1.0, -1.0):  # sides y = ±2R, u = ±ŷ
        u = jnp.stack([zero, sign * one, zero], -1)
        P.append(jnp.stack([s, sign * 2.0 * R * one, z_p * one], -1))
        U.append(u)
        W.append(ws)
    m = jnp.stack([jnp.sin(phi), jnp.cos(phi), jnp.zeros_like(phi)], -1)  # m̂, xy plane
    x = jnp.asarray([1.0, 0.0, 0.0], dtype)
    zhat = jnp.asarray([0.0, 0.0, 1.0], dtype)
    for sign in (1.0, -1.0):  # caps: centre ±(ℓ/2) x̂ ± 2R m̂, u = ±m̂
        P.append(sign * 0.5 * l * x + sign * 2.0 * R * m + z_p * zhat)
        U.append(sign * m)
        W.append(arc_radius * wphi)
    return jnp.concatenate(P), jnp.concatenate(U), jnp.concatenate(W)


def _entry(a, u, rho):
    """Smallest Δ with |a − Δu| = ρ (piston centre P0 − Δu, a = P0 − point).

    A Δ² − 2BΔ + C = 0 with A = |u|², B = a·u, C = |a|² − ρ²; the root nearer
    the rest state, written C/(B + √(B² − AC)) (no cancellation at Δ → 0).
    Returns (Δ, reachable) with Δ the closest approach B/A where unreachable.
    """
    A = jnp.sum(u * u, -1)
    B = jnp.sum(a * u, -1)
    C = jnp.sum(a * a, -1) - rho * rho
    disc = B * B - A * C
    ok = disc >= 0
    # safe (double-where) forms: no inf·0 in the derivative where the piston cannot reach
    den = B + safe_sqrt(disc, mask=ok)
    delta = safe_div(C, den, fill=jnp.inf)
    closest = safe_div(B, A, fill=B)  # A = 0 only for u ∥ n, where B/A is unused
    return jnp.where(ok, delta, closest), ok & (den > 0)


def _advances(r, n, l, R, P0, U, contact):
    """Piston advances Δ (K,) (μm) for a cell (r (3,), n (3,), ℓ) — S28/S30.

    The pistons come in four blocks of equal size (`_pistons`): sides +, −, caps +, −.
    """
    a = P0 - r  # from the cell centre
    k = a.shape[0] // 4

    def line(a, U):  # S30: distance to the infinite centre line
        an = jnp.sum(a * n, -1, keepdims=True)
        un = jnp.sum(U * n, -1, keepdims=True)
        return _entry(a - an * n, U - un * n, 2.0 * R)[0]

    def cap(a, U, sign):  # S28: distance to the cap centre r ± (ℓ/2) n
        return _entry(a - sign * 0.5 * l * n, U, 2.0 * R)

    if contact == "seed":
        return jnp.concatenate([line(a[: 2 * k], U[: 2 * k]),
                                cap(a[2 * k: 3 * k], U[2 * k: 3 * k], 1.0)[0],
                                cap(a[3 * k:], U[3 * k:], -1.0)[0]])
    if contact == "segment":
        d_line = line(a, U)
        t = jnp.sum((a - d_line[:, None] * U) * n, -1)  # axial coordinate of the contact
        inside = jnp.abs(t) <= 0.5 * l
        cap_p, ok_p = cap(a, U, 1.0)
        cap_m, ok_m = cap(a, U, -1.0)
        cands = jnp.stack([jnp.where(inside, d_line, jnp.inf),
                           jnp.where(ok_p, cap_p, jnp.inf),
                           jnp.where(ok_m, cap_m, jnp.inf)])
        return jnp.min(cands, axis=0)
    raise ValueError(f"contact = {contact!r} is not allowed: must be 'seed' or 'segment'")


def piston_work(r, n, l, params, p, z_p, *, contact="seed", n_quad=32, arc_radius=None):
    """Work W_p (pN·μm) done by the pistons on a cell, S27–S31.

    Args:
      r: (3,) cell centre (μm); n: (3,) unit orientation; l: cylinder length (μm).
      params: `Params` (R).
      p: applied pressure, force per length of perimeter (pN/μm).
      z_p: height of the piston centres (μm), the rest midline R − δ0.
      contact: "seed" (S28 caps, S30 sides) or "segment" (exact spherocylinder).
      n_quad: Gauss–Legendre nodes per side and per cap (the Hessian's integrands
        are polynomials in s and trigonometric in φ: exact to round-off).
      arc_radius: radius of the cap's perimeter element (μm); default R (see module).

    The pistons' rest geometry is that of a cell along x̂ at (0, 0, z_p).
    """
    R = params.R
    arc = R if arc_radius is None else arc_radius
    P0, U, W = _pistons(l, R, z_p, n_quad, arc)
    return p * jnp.sum(W * _advances(r, n, l, R, P0, U, contact))


def piston_energy(z, theta, l, params, p, z_p, **kw):
    """E_cp = E_s − W_p of S32 (pN·μm) as a function of (z, θ); kw as `piston_work`."""
    r, n, _ = cell_state(z, theta, l)
    return surface_energy_zt(z, theta, l, params) - piston_work(r[0], n[0], l, params, p, z_p, **kw)


@partial(jax.jit, static_argnames=("contact", "n_quad"))
def piston_hessians(l, params, **kw):
    """Hessians at the rest state (z0, θ = 0) in the coordinates (z, θ), by ``jax.hessian``.

    Returns dict: ``z0`` (μm); ``H_s`` (2, 2) of E_s (pN/μm, pN, pN, pN·μm);
    ``H_w`` (2, 2) of W_p/p (μm, μm², μm², μm³), so H(E_cp) = H_s − p H_w.
    kw as `piston_work` (contact, n_quad, arc_radius).
    """
    l = jnp.asarray(l)
    z0 = rest_height(l, params)
    q0 = jnp.stack([z0, jnp.zeros_like(z0)])
    one = jnp.ones_like(z0)

    def es(q):
        return surface_energy_zt(q[0], q[1], l, params)

    def wp(q):
        r, n, _ = cell_state(q[0], q[1], l)
        return piston_work(r[0], n[0], l, params, one, z0, **kw)

    return {"z0": z0, "H_s": jax.hessian(es)(q0), "H_w": jax.hessian(wp)(q0)}


@jax.jit
def mobility_zt(l, params, z0=None):
    """Mobilities (1/(pN·s/μm), 1/(pN·s·μm)) of z and θ at rest, from the simulator.

    From `friction_coefficients` (S15): ż = F_z/k0_z, θ̇ = τ_θ/k2_z (k1_z = 0 at
    θ = 0).  Equal to S33–S34's 1/(η0ℓ) and 12/(η0ℓ³) (tested).  Shape (2,).
    """
    l = jnp.asarray(l)
    z0 = rest_height(l, params) if z0 is None else z0
    r, n, l1 = cell_state(z0, jnp.zeros_like(z0), l)
    K = friction_coefficients(r, n, l1, params)[0]
    return jnp.stack([1.0 / K[2, 0], 1.0 / K[2, 2]])


@partial(jax.jit, static_argnames=("contact", "n_quad"))
def stiffness_matrix(p, l, params, **kw):
    """The stiffness matrix D of S35 at pressure p (pN/μm), shape (2, 2), 1/s.

    D = −M H(E_cp), M = diag(mobility_zt), rows/columns (z, θ).
    """
    h = piston_hessians(l, params, **kw)
    M = mobility_zt(l, params, h["z0"])
    return -M[:, None] * (h["H_s"] - p * h["H_w"])


@partial(jax.jit, static_argnames=("contact", "n_quad"))
def stiffness_eigenvalues(p, l, params, **kw):
    """Eigenvalues (2,) of S35's D at pressure p (1/s), ascending; > 0 is unstable.

    D = −M H with M > 0 diagonal is similar to −M^{1/2} H M^{1/2}: real eigenvalues.
    """
    h = piston_hessians(l, params, **kw)
    m = jnp.sqrt(mobility_zt(l, params, h["z0"]))
    S = m[:, None] * (h["H_s"] - p * h["H_w"]) * m[None, :]
    return jnp.sort(-jnp.linalg.eigvalsh(0.5 * (S + S.T)))


@partial(jax.jit, static_argnames=("contact", "n_quad"))
def piston_thresholds(l, params, **kw):
    """Pressures (pN/μm) at which each mode of S35 becomes unstable.

    The generalized eigenvalues p_i of H_s v = p H_w v (H_w is positive
    definite), via the Cholesky factor of H_w.  The rotational mode is the
    eigenvector with the larger end displacement (ℓ/2)|v_θ| vs |v_z|.

    Returns dict: ``p_t`` (rotation; S36), ``p_z`` (vertical), ``p_first`` (the
    smaller), ``coupling`` = H_s,zθ and H_w,zθ (should vanish, S35), and the
    Hessians.  A p ≤ 0 means that mode is unstable already at p = 0.
    """
    h = piston_hessians(l, params, **kw)
    Hs, Hw = h["H_s"], h["H_w"]
    L = jnp.linalg.cholesky(0.5 * (Hw + Hw.T))
    Li = jnp.linalg.inv(L)
    A = Li @ Hs @ Li.T
    vals, vecs = jnp.linalg.eigh(0.5 * (A + A.T))
    v = Li.T @ vecs  # columns: modes in (z, θ)
    rot = 0.5 * jnp.asarray(l) * jnp.abs(v[1]) > jnp.abs(v[0])
    i_rot = jnp.argmax(rot)
    p_t = vals[i_rot]
    p_z = vals[1 - i_rot]
    return {
        "p_t": p_t,
        "p_z": p_z,
        "p_first": jnp.min(vals),
        "coupling": jnp.stack([Hs[0, 1], Hw[0, 1]]),
        **h,
    }


def _piston_w_grad(z, theta, l, params, z_p, contact, n_quad):
    """∂(W_p/p)/∂(z, θ) (μm, μm²) at (z, θ) for pistons at height z_p."""
    def w(q):
        r, n, _ = cell_state(q[0], q[1], l)
        return piston_work(r[0], n[0], l, params, jnp.ones_like(z), z_p, contact=contact,
                           n_quad=n_quad)
    return jax.grad(w)(jnp.stack([z, theta]))


@partial(jax.jit, static_argnames=("contact", "n_quad", "n_iter"))
def branch_pressure(theta, l, params, contact="seed", n_quad=8, n_iter=56):
    """The tilted equilibrium branch of the piston model: (p, z) holding angle θ > 0.

    Solves ∂E_cp/∂z = ∂E_cp/∂θ = 0 for the pressure p (pN/μm) and height z (μm):
    p = (∂E_s/∂θ)/(∂w/∂θ), w = W_p/p, and z by bisection on
    F(z) = ∂E_s/∂z − p(z) ∂w/∂z (bracket as `equilibrium_height`).

    Where the raised end lies exactly on the surface, E_s has a convex kink
    (the contact length of S11) and the bisection converges to it (F changes
    sign across it).  There the equilibrium condition is p∇w ∈ the segment
    between the one-sided gradients ∇E_s⁻ (full contact) and ∇E_s⁺ (end lifted):
    p∇w = (1 − λ)∇E_s⁻ + λ∇E_s⁺, a 2×2 linear system for (λ, p) whose
    λ ∈ [0, 1] is exactly the sign change of F.  As θ → 0, p → p_t.
    """
    R = params.R
    l = jnp.asarray(l)
    z_p = rest_height(l, params)
    grad_s = jax.grad(lambda q: surface_energy_zt(q[0], q[1], l, params))

    def grads(z):
        z = jnp.where(at_end_contact(z, theta, l, R), z + 1e-12 * R, z)
        return (grad_s(jnp.stack([z, theta])),
                _piston_w_grad(z, theta, l, params, z_p, contact, n_quad))

    def F(z):
        gs, gw = grads(z)
        return gs[0] - gs[1] / gw[1] * gw[0]

    top = R + 0.5 * l * jnp.abs(jnp.sin(theta))
    z = bisect(lambda z: F(z) < 0, top - 0.9 * R, top - 1e-12 * R, n_iter)
    gs, gw = grads(z)
    p_smooth = gs[1] / gw[1]
    # the raised end's kink z_k: one-sided gradients just below (full contact,
    # error ~ √(δ) ~ 1e-8 relative) and just above (end lifted, smooth)
    z_k = R - 0.5 * l * jnp.abs(jnp.sin(theta))
    at_kink = jnp.abs(z - z_k) < 1e-10 * R
    g1 = grad_s(jnp.stack([z_k - 1e-15 * R, theta]))
    g2 = grad_s(jnp.stack([z_k + 1e-15 * R, theta]))
    wk = _piston_w_grad(z_k, theta, l, params, z_p, contact, n_quad)
    A = jnp.stack([jnp.stack([g2[0] - g1[0], -wk[0]]), jnp.stack([g2[1] - g1[1], -wk[1]])])
    lam_p = jnp.linalg.solve(A, -g1)
    return jnp.where(at_kink, lam_p[1], p_smooth), jnp.where(at_kink, z_k, z)


@partial(jax.jit, static_argnames=("contact", "n_quad", "n_grid", "n_rounds"))
def tip_pressure(l, params, contact="seed", n_quad=8, n_grid=61, span=4.0, n_rounds=7):
    """Non-linear tip-over pressure p_tip (pN/μm): the fold of the tilted branch.

    Above p_t (S36) the flat state is unstable, but in the simulator's energy the
    bifurcation is supercritical: the cell tilts to a finite θ(p) (its raised end
    near the surface) and stays.  It tips over only above the largest p on that
    branch, found as the first maximum of `branch_pressure` on (0, span·θ_l]
    (the grid starts one step off θ = 0, where p is 0/0).
    Returns (p_tip, θ_tip); NaN when the flat state is unstable at p = 0 or no
    maximum is found.
    """
    l = jnp.asarray(l)
    th_l = lift_angle(l, params)
    pfun = lambda t: branch_pressure(t, l, params, contact, n_quad)[0]  # noqa: E731
    hi = span * th_l
    x, f, found = first_maximum(pfun, hi / n_grid, hi, n_grid, n_rounds)
    ok = found & (b3(l, params) > 0)
    return jnp.where(ok, f, jnp.nan), jnp.where(ok, x, jnp.nan)


@partial(jax.jit, static_argnames=("n_iter",))
def branch_angle(p, l, params, theta_max, n_iter=60):
    """Tilt θ(p) (rad) of the stable tilted branch at pressure p_t < p < p_tip (pN/μm).

    Bisection for branch_pressure(θ) = p on (0, theta_max], theta_max = θ_tip (rad);
    scalars.
    """
    return bisect(lambda t: branch_pressure(t, l, params)[0] < p,
                  jnp.zeros_like(theta_max), theta_max, n_iter)
