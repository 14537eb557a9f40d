r"""Single-cell instabilities from the simulator's own energy (seed S27–S42).

Two models of the seed ("Supplementary Figures 3 and 4: Models for cell
instabilities") are built on `biofilm_jax.surface.surface_energy` (for one cell, the whole of
`biofilm_jax.energy.total_energy`) — the function the simulator integrates,
never a re-derivation — and the mobility of
`biofilm_jax.mobility.friction_coefficients`.  Units μm, pN, s; energies pN·μm,
pressures (forces per length of perimeter) pN/μm, torques pN·μm.

Generalized coordinates.  One cell of cylinder length ℓ, centre r = (0, 0, z),
orientation n = (cos θ, 0, sin θ).  Its rest state (no load) is θ = 0 and
z0 = R − δ0, with δ0 found by minimising the energy in z (`equilibrium_height`;
the tests check it equals S13).

Compression (piston) model, S27–S35
-----------------------------------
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
mode, p_z for the vertical one (`piston_thresholds`).

Choices where the seed is ambiguous (each justified; tests show which do not
matter):

* Piston directions.  S27 prints the angle of attack m̂ = (sin φ, 0, cos φ),
  a vector in the xz plane, while the text puts the pistons "around its perimeter
  in the xy plane" moving "in the xy plane".  We take m̂ = (sin φ, cos φ, 0),
  φ ∈ [0, π] (φ = π/2 the pole of the cap), u = ±m̂ for the ± cap and u = ±ŷ for
  the sides.  S27 also prints +(ℓ/2)n̂; with it |d_end| ≠ 2R at rest, so the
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

Peeling model, S38–S42
----------------------
A torque τ about −ŷ (it raises the +x end) acts on the cell.  b3 = ∂²E_s/∂θ² at
the rest state (centre fixed), θ0 = τ/b3 (S39–S40), and the linear threshold
τ_t = 2 b3 δ0/ℓ (S41: one end reaches the surface when (ℓ/2)θ = δ0).  The
non-linear thresholds are the largest torque with a stable equilibrium on the
branch that starts at θ = 0, i.e. the first maximum of the restoring torque
g(θ) = dE/dθ, with the centre fixed (`peel_threshold_fixed`, g = ∂E_s/∂θ at
z0) or free in z (`peel_threshold_free`, g = d/dθ min_z E_s).  Beyond it the
cell jumps: with the centre fixed to a far branch with one end off the surface
(the other end digs in), with the centre free it tips towards vertical.  At
lift-off the contact-length term πR sin²θ ∫Θ(δ) ds of S11 has a kink, so g can
jump there; the threshold is then the supremum (right limit) of g.

Closed forms S13, S36, S37, S40, S42 — findings
-----------------------------------------------
Expanding the simulator's E_s (S8–S12) to second order about the rest state
(full contact, δ(s) = m − s sin θ, m = R − z):

    E_s = E ℓ m² − Σ0 R^{1/2} ℓ m^{1/2}                                  (θ = 0)
    ∂²E_s/∂z² = 3Eℓ   at m = δ0 (S13 is the exact minimiser)
    b3 = Eℓ³/4 + 6Eℓδ0² − (2/3)(3π − 1) Σ0 R ℓ
       = (3Eℓ³ − 8(3π − 1)Σ0 R ℓ + 9·2^{1/3} R^{2/3} ℓ Σ0^{4/3} E^{−1/3})/12,

(the ℓ³/4 collects ℓ³/12 from ∫δ² and ℓ³/24 from the curvature of ∫δ^{1/2};
−2πΣ0Rℓ is the spherical contact area πR sin²θ ℓ gained by tilting,
+(2/3)Σ0Rℓ the sin²θ δ^{3/2} elastic term, 6Eℓδ0² the cos²θ weights).  The
pistons give H_w = diag((ℓ + πR)/R, ℓ³/(12R) + 2Rℓ + πℓ²/4), so

    p_t = R (3Eℓ² − 8(3π − 1)Σ0 R + 9·2^{1/3} R^{2/3} Σ0^{4/3} E^{−1/3})
          / (ℓ² + 3πℓR + 24R²),            p_z = 3EℓR/(ℓ + πR).

* S13 is exact.
* S40 as printed has Σ0 R^{−1} ℓ and R^{−2} ℓ Σ0^{4/3}E^{−1/3}: neither is an
  energy (they are pN/μm and pN·μm^{−5/3}).  The correct powers are Σ0 R ℓ and
  R^{2/3} ℓ Σ0^{4/3} E^{−1/3} (above).
* S36 as printed has −8(3π−1)Σ0 and 9·2^{1/3}R^{−1}Σ0^{4/3}E^{−1/3} in the
  numerator, which are not pN·μm like 3Eℓ²R; the correct terms are
  −8(3π−1)Σ0R² and 9·2^{1/3}R^{5/3}Σ0^{4/3}E^{−1/3}.  The denominator is right.
  Printed and correct forms coincide when R = 1 (lengths in units of R, as the
  authors' code used), which is presumably how the powers of R were lost.
* S37: b1 = (144 + 9π)/(25 + 3π)² is right (the slope at ℓ = R of the Σ0 → 0
  limit of S36), but b2 = 69R/(25 + 3π)² together with "b2 R" counts R twice
  (E R² is not a pressure): the tangent line is p_t ≈ E(b1ℓ − b2R) with the
  dimensionless b2 = 69/(25 + 3π)².
* S42, τ_t = δ0Eℓ²/2, is the correct small-penetration limit of 2b3δ0/ℓ, but the
  correction is large: τ_t/S42 = 1 − (8/3)(3π − 1)Σ0R/(Eℓ²) + 24δ0²/ℓ², i.e.
  1 − 22.5 (Σ0/ER)(R/ℓ)² + …: for the seed's parameters the linear τ_t is 44 %
  below S42 at ℓ = 1 μm (11 % at ℓ = 2 μm).
  With them b3 < 0 (the flat cell is unstable to tilting even without load)
  for ℓ below ≈ 0.66 μm.

Dynamic checks (`simulate_piston`, `simulate_torque`) run the simulator's own
overdamped rates (`biofilm_jax.integrate.rates`) with the piston forces
(∂W_p/∂r, ∂W_p/∂n) or the torque as applied loads, in a jitted ``lax.scan``.

Kinks.  Where an end of the centre line is exactly on the surface (δ = 0) the
simulator's E_s has a kink and, at exactly δ = 0, the gradient of
`surface.surface_energy` is neither one-sided derivative (the √δ node branch of
its quadrature is cut with a zero gradient); the functions here step off such
points (`_at_end_contact`) and treat the kink explicitly where an equilibrium
sits on it.
"""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ...physics.surface import surface_energy
from ...sim.integrate import rates
from ...physics.mobility import advance_orientation, friction_coefficients

__all__ = [
    # state and energy
    "cell_state",
    "surface_energy_zt",
    "equilibrium_height",
    "rest_height",
    # compression (piston) model, S27–S35
    "piston_work",
    "piston_energy",
    "piston_hessians",
    "mobility_zt",
    "stiffness_matrix",
    "stiffness_eigenvalues",
    "piston_thresholds",
    "branch_pressure",
    "tip_pressure",
    "branch_angle",
    # peeling model, S38–S42
    "b3",
    "tau_t_linear",
    "restoring_torque_fixed",
    "restoring_torque_free",
    "peel_threshold_fixed",
    "peel_threshold_free",
    "equilibrium_angle",
    # everything for one length
    "thresholds",
    # closed forms, as printed and corrected
    "delta0_S13",
    "b3_S40_printed",
    "b3_S40",
    "p_t_S36_printed",
    "p_t_S36",
    "p_z_closed",
    "p_t_S37_printed",
    "p_t_S37",
    "tau_t_S42",
    "tau_t_closed",
    "closed_forms",
    # dynamics in the simulator
    "simulate_piston",
    "simulate_torque",
]

_PI = math.pi


# --------------------------------------------------------------------------
# state and energy
# --------------------------------------------------------------------------
def cell_state(z, theta, l):
    """One cell at height z (μm), elevation θ (rad) in the xz plane, length ℓ (μm).

    Returns r (1, 3), n (1, 3) = (cos θ, 0, sin θ), l (1,), the arrays the
    simulator's functions take.
    """
    z, theta, l = jnp.asarray(z), jnp.asarray(theta), jnp.asarray(l)
    zero = jnp.zeros_like(z * theta)
    r = jnp.stack([zero, zero, z + zero])[None]
    n = jnp.stack([jnp.cos(theta) + zero, zero, jnp.sin(theta) + zero])[None]
    return r, n, jnp.reshape(l, (1,))


def surface_energy_zt(z, theta, l, params):
    """E_s(z, θ) of S12 (pN·μm): the simulator's `surface.surface_energy` of one cell.

    A single cell has no cell–cell term, so this equals `energy.total_energy` of
    the one-cell system (tested); calling the surface term directly keeps the
    compiled programs small.
    """
    r, n, l1 = cell_state(z, theta, l)
    return surface_energy(r, n, l1, params)[0]


def _at_end_contact(z, theta, l, R):
    """True where an end of the centre line lies exactly on the surface (δ = 0).

    There E_s has a kink (the contact length of S11) and, at exactly δ = 0, the
    gradient of `surface.surface_energy` is not either one-sided derivative (the
    quadrature's √δ branch drops a finite term); callers step off that point.
    """
    m = R - z
    half = 0.5 * l * jnp.sin(theta)
    return (m + half == 0) | (m - half == 0)


@partial(jax.jit, static_argnames=("n_iter",))
def equilibrium_height(theta, l, params, n_iter=60):
    """Height z*(θ) (μm) minimising E_s(z, θ) at fixed θ: the centre free in z.

    Bisection on ∂E_s/∂z between a deep state (deepest end 0.9 R in the surface,
    where repulsion wins) and a barely touching one (deepest end 10⁻¹² R in,
    where adhesion wins, for Σ0 > 0).  Bisection, not Newton, because E_s has a
    kink where an end leaves the surface (the contact-length term of S11) and
    the minimiser can sit on it.  Scalar θ, ℓ; vmap for batches.
    """
    R = params.R
    top = R + 0.5 * l * jnp.abs(jnp.sin(theta))  # deepest end exactly at z = 0
    lo = top - 0.9 * R
    hi = top - 1e-12 * R
    dEdz = jax.grad(surface_energy_zt, argnums=0)

    def body(_, b):
        lo, hi = b
        mid = 0.5 * (lo + hi)
        at = jnp.where(_at_end_contact(mid, theta, l, R), mid + 1e-12 * R, mid)
        up = dEdz(at, theta, l, params) < 0  # energy still falls upwards
        return jnp.where(up, mid, lo), jnp.where(up, hi, mid)

    lo, hi = jax.lax.fori_loop(0, n_iter, body, (lo, hi))
    return 0.5 * (lo + hi)


@jax.jit
def rest_height(l, params):
    """Rest height z0 = R − δ0 (μm) of a horizontal cell, from the energy (S13 test)."""
    return equilibrium_height(jnp.zeros_like(jnp.asarray(l)), l, params)


# --------------------------------------------------------------------------
# compression (piston) model, S27–S35
# --------------------------------------------------------------------------
def _gauss(n, a, b, dtype):
    x, w = np.polynomial.legendre.leggauss(n)
    x = jnp.asarray(x, dtype)
    w = jnp.asarray(w, dtype)
    return 0.5 * (b - a) * x + 0.5 * (b + a), 0.5 * (b - a) * w


def _pistons(l, R, z_p, n_quad, arc_radius):
    """Rest centres P0 (K, 3), approach directions u (K, 3) (outward, xy plane),
    quadrature weights (K,) (μm: ds, or arc_radius·dφ), kind (K,) 0 side, ±1 cap."""
    dtype = jnp.result_type(l, R, z_p)
    s, ws = _gauss(n_quad, -0.5 * l, 0.5 * l, dtype)
    phi, wphi = _gauss(n_quad, 0.0, _PI, dtype)
    one = jnp.ones_like(s)
    zero = jnp.zeros_like(s)
    P, U, W, K = [], [], [], []
    for sign in (1.0, -1.0):  # sides y = ±2R, u = ±ŷ
        u = jnp.stack([zero, sign * one, zero], -1)
        P.append(jnp.stack([s, sign * 2.0 * R * one, z_p * one], -1))
        U.append(u)
        W.append(ws)
        K.append(jnp.zeros(n_quad, jnp.int32))
    m = jnp.stack([jnp.sin(phi), jnp.cos(phi), jnp.zeros_like(phi)], -1)  # m̂, xy plane
    x = jnp.asarray([1.0, 0.0, 0.0], dtype)
    zhat = jnp.asarray([0.0, 0.0, 1.0], dtype)
    for sign in (1.0, -1.0):  # caps: centre ±(ℓ/2) x̂ ± 2R m̂, u = ±m̂
        P.append(sign * 0.5 * l * x + sign * 2.0 * R * m + z_p * zhat)
        U.append(sign * m)
        W.append(arc_radius * wphi)
        K.append(jnp.full(n_quad, int(sign), jnp.int32))
    return (jnp.concatenate(P), jnp.concatenate(U), jnp.concatenate(W),
            jnp.concatenate(K))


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
    # double where: no inf·0 in the derivative where the piston cannot reach
    den = B + jnp.where(ok, jnp.sqrt(jnp.where(ok, disc, 1.0)), 0.0)
    den_ok = den > 0
    delta = jnp.where(den_ok, C / jnp.where(den_ok, den, 1.0), jnp.inf)
    closest = B / jnp.where(A > 0, A, 1.0)
    return jnp.where(ok, delta, closest), ok & den_ok


def _advances(r, n, l, R, P0, U, kind, contact):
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
    P0, U, W, kind = _pistons(l, R, z_p, n_quad, arc)
    return p * jnp.sum(W * _advances(r, n, l, R, P0, U, kind, contact))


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
        z = jnp.where(_at_end_contact(z, theta, l, R), z + 1e-12 * R, z)
        return (grad_s(jnp.stack([z, theta])),
                _piston_w_grad(z, theta, l, params, z_p, contact, n_quad))

    def F(z):
        gs, gw = grads(z)
        return gs[0] - gs[1] / gw[1] * gw[0]

    top = R + 0.5 * l * jnp.abs(jnp.sin(theta))
    lo, hi = top - 0.9 * R, top - 1e-12 * R

    def body(_, b):
        lo, hi = b
        mid = 0.5 * (lo + hi)
        up = F(mid) < 0
        return jnp.where(up, mid, lo), jnp.where(up, hi, mid)

    lo, hi = jax.lax.fori_loop(0, n_iter, body, (lo, hi))
    z = 0.5 * (lo + hi)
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
    th_l = _lift_angle(l, params)
    pfun = lambda t: branch_pressure(t, l, params, contact, n_quad)[0]  # noqa: E731
    hi = span * th_l
    x, f, found = _first_maximum(pfun, hi / n_grid, hi, n_grid, n_rounds)
    ok = found & (b3(l, params) > 0)
    return jnp.where(ok, f, jnp.nan), jnp.where(ok, x, jnp.nan)


@partial(jax.jit, static_argnames=("n_iter",))
def branch_angle(p, l, params, theta_max, n_iter=60):
    """Tilt θ(p) (rad) of the stable tilted branch at pressure p_t < p < p_tip.

    Bisection for branch_pressure(θ) = p on (0, theta_max], theta_max = θ_tip.
    """
    def body(_, b):
        lo, hi = b
        mid = 0.5 * (lo + hi)
        below = branch_pressure(mid, l, params)[0] < p
        return jnp.where(below, mid, lo), jnp.where(below, hi, mid)

    lo, hi = jax.lax.fori_loop(0, n_iter, body, (jnp.zeros_like(theta_max), theta_max))
    return 0.5 * (lo + hi)


# --------------------------------------------------------------------------
# peeling model, S38–S42
# --------------------------------------------------------------------------
@jax.jit
def b3(l, params):
    """b3 = ∂²E_s/∂θ² at the rest state, centre fixed (S40), pN·μm."""
    l = jnp.asarray(l)
    z0 = rest_height(l, params)
    return jax.grad(jax.grad(surface_energy_zt, argnums=1), argnums=1)(
        z0, jnp.zeros_like(z0), l, params)


@jax.jit
def tau_t_linear(l, params):
    """Linear peeling threshold τ_t = 2 b3 δ0/ℓ (S39–S41), pN·μm."""
    l = jnp.asarray(l)
    delta0 = params.R - rest_height(l, params)
    return 2.0 * b3(l, params) * delta0 / l


def restoring_torque_fixed(theta, l, params, z0=None):
    """g(θ) = ∂E_s/∂θ at fixed centre height z0 (pN·μm): the torque that holds θ."""
    z0 = rest_height(l, params) if z0 is None else z0
    # exactly at lift-off g jumps; return its right limit there (see _at_end_contact)
    theta = jnp.where(_at_end_contact(z0, theta, l, params.R), theta * (1 + 1e-12), theta)
    return jax.grad(surface_energy_zt, argnums=1)(z0, theta, l, params)


def restoring_torque_free(theta, l, params):
    """g(θ) = d/dθ min_z E_s(z, θ) (pN·μm): the torque that holds θ, centre free in z.

    Envelope theorem at the minimiser z*(θ) (`equilibrium_height`):
    g = ∂E_s/∂θ(z*, θ) where ∂E_s/∂z = 0.  Where z* sits on the lift-off kink
    z_k(θ) = R − (ℓ/2)|sin θ| (raised end exactly on the surface, a range of θ),
    min_z E_s = E_s(z_k(θ), θ) and g is its total derivative along the kink line,
    taken on the lifted side (z_k + 10⁻¹³R), where E_s is smooth up to the line.
    """
    R = params.R
    l = jnp.asarray(l)
    z = equilibrium_height(theta, l, params)
    z_k = R - 0.5 * l * jnp.abs(jnp.sin(theta))
    at_kink = jnp.abs(z - z_k) < 1e-10 * R
    z_s = jnp.where(_at_end_contact(z, theta, l, R), z + 1e-12 * R, z)
    g_smooth = jax.grad(surface_energy_zt, argnums=1)(z_s, theta, l, params)
    g_kink = jax.grad(lambda t: surface_energy_zt(
        R - 0.5 * l * jnp.abs(jnp.sin(t)) + 1e-13 * R, t, l, params))(theta)
    return jnp.where(at_kink, g_kink, g_smooth)


def _lift_angle(l, params):
    """θ_l = asin(2δ0/ℓ): an end of a cell pivoting about its fixed centre lifts off (S41)."""
    delta0 = params.R - rest_height(l, params)
    return jnp.arcsin(jnp.minimum(2.0 * delta0 / l, 1.0))


def _first_maximum(gfun, lo, hi, n_grid, n_rounds):
    """First local maximum of g on [lo, hi] by nested grids: (θ*, g*, found).

    Round 0 evaluates g (vmapped) on n_grid points and takes the first interior
    local maximum θ_k; each further round re-grids [θ_{k−1}, θ_{k+1}] (shrinking
    it by (n_grid − 1)/2) and takes the largest sample.  Works for a smooth
    maximum and for a supremum at an upward jump (approached from the right).
    One traced copy of g (small programs, fast compiles).  ``found`` is False
    when round 0 has no interior local maximum.
    """
    gv = jax.vmap(gfun)
    u = jnp.linspace(0.0, 1.0, n_grid)

    def body(i, st):
        a, b, found, bx, bf = st
        th = a + (b - a) * u
        g = gv(th)
        is_max = (g[1:-1] >= g[:-2]) & (g[1:-1] > g[2:])
        k_first = jnp.argmax(is_max) + 1
        k_best = jnp.clip(jnp.argmax(g), 1, n_grid - 2)
        first = i == 0
        k = jnp.where(first, k_first, k_best)
        found = jnp.where(first, jnp.any(is_max), found)
        return th[k - 1], th[k + 1], found, th[k], g[k]

    z = jnp.zeros_like(hi)
    st = jax.lax.fori_loop(0, n_rounds, body, (lo + z, hi + z, jnp.asarray(False), z, z))
    return st[3], st[4], st[2]


@partial(jax.jit, static_argnames=("n_grid", "n_rounds"))
def peel_threshold_fixed(l, params, n_grid=121, span=4.0, n_rounds=8):
    """Largest torque (pN·μm) a cell with a fixed centre holds before it peels.

    The first maximum of g(θ) = ∂E_s/∂θ(z0, θ) on (0, span·θ_l] (θ_l = asin 2δ0/ℓ),
    refined by nested grids (the supremum where g jumps at lift-off).
    Returns (τ_peel, θ_peel); NaN when the flat state is unstable (b3 ≤ 0) or no
    maximum exists in the range.
    """
    l = jnp.asarray(l)
    z0 = rest_height(l, params)
    th_l = _lift_angle(l, params)
    x, f, found = _first_maximum(lambda t: restoring_torque_fixed(t, l, params, z0),
                                 0.0, span * th_l, n_grid, n_rounds)
    ok = found & (b3(l, params) > 0)
    return jnp.where(ok, f, jnp.nan), jnp.where(ok, x, jnp.nan)


@partial(jax.jit, static_argnames=("n_grid", "n_rounds"))
def peel_threshold_free(l, params, n_grid=121, span=6.0, n_rounds=8):
    """Largest torque (pN·μm) the surface holds with the centre free in z.

    As `peel_threshold_fixed` with g(θ) = d/dθ min_z E_s (`restoring_torque_free`).
    The flat state's stiffness here is b3 − H_zθ²/H_zz = b3 (H_zθ = 0).
    """
    l = jnp.asarray(l)
    th_l = _lift_angle(l, params)
    x, f, found = _first_maximum(lambda t: restoring_torque_free(t, l, params),
                                 0.0, span * th_l, n_grid, n_rounds)
    ok = found & (b3(l, params) > 0)
    return jnp.where(ok, f, jnp.nan), jnp.where(ok, x, jnp.nan)


@partial(jax.jit, static_argnames=("free", "n_iter"))
def equilibrium_angle(tau, l, params, theta_max, free=False, n_iter=80):
    """Stable angle θ_eq (rad) under torque τ < threshold: g(θ_eq) = τ on [0, theta_max].

    Bisection on the rising branch of g (theta_max = the peel angle).
    """
    l = jnp.asarray(l)
    if free:
        g = lambda t: restoring_torque_free(t, l, params)  # noqa: E731
    else:
        z0 = rest_height(l, params)
        g = lambda t: restoring_torque_fixed(t, l, params, z0)  # noqa: E731

    def body(_, b):
        lo, hi = b
        mid = 0.5 * (lo + hi)
        below = g(mid) < tau
        return jnp.where(below, mid, lo), jnp.where(below, hi, mid)

    lo, hi = jax.lax.fori_loop(0, n_iter, body, (jnp.zeros_like(theta_max), theta_max))
    return 0.5 * (lo + hi)


# --------------------------------------------------------------------------
# everything for one length
# --------------------------------------------------------------------------
@partial(jax.jit, static_argnames=("contact", "n_quad"))
def thresholds(l, params, contact="seed", n_quad=32):
    """All numerical thresholds for one cylinder length ℓ (μm); vmap over ℓ.

    Returns dict of scalars: ``delta0`` (μm), ``p_t``, ``p_z`` (pN/μm; ≤ 0: unstable
    at p = 0), ``p_tip``, ``theta_tip`` (pN/μm, rad; the tilted branch's fold,
    NaN if absent), ``b3`` (pN·μm), ``tau_t`` = 2b3δ0/ℓ, ``tau_peel_fixed``,
    ``tau_peel_free`` (pN·μm; NaN: flat state unstable or no maximum),
    ``theta_peel_fixed``, ``theta_peel_free`` (rad), ``coupling_s``, ``coupling_w``
    (the z–θ Hessian entries, which vanish).
    """
    l = jnp.asarray(l)
    pt = piston_thresholds(l, params, contact=contact, n_quad=n_quad)
    delta0 = params.R - pt["z0"]
    b = pt["H_s"][1, 1]
    ptip, thtip = tip_pressure(l, params, contact)
    tf, thf = peel_threshold_fixed(l, params)
    tr, thr = peel_threshold_free(l, params)
    return {
        "delta0": delta0,
        "p_t": pt["p_t"],
        "p_z": pt["p_z"],
        "p_tip": ptip,
        "theta_tip": thtip,
        "b3": b,
        "tau_t": 2.0 * b * delta0 / l,
        "tau_peel_fixed": tf,
        "theta_peel_fixed": thf,
        "tau_peel_free": tr,
        "theta_peel_free": thr,
        "coupling_s": pt["coupling"][0],
        "coupling_w": pt["coupling"][1],
    }


# --------------------------------------------------------------------------
# closed forms (E is the cell–surface stiffness E_surface; see params)
# --------------------------------------------------------------------------
def delta0_S13(R, E, Sigma0):
    """S13: δ0 = R⁻¹ (R²Σ0/4E)^{2/3} (μm); exact for the simulator's energy."""
    return (R**2 * Sigma0 / (4.0 * E)) ** (2.0 / 3.0) / R


def b3_S40_printed(l, R, E, Sigma0):
    """S40 as printed (not dimensionally consistent unless R = 1)."""
    return (3.0 * E * l**3 - 8.0 * (3 * _PI - 1) * Sigma0 / R * l
            + 9.0 * 2 ** (1 / 3) * R**-2.0 * l * Sigma0 ** (4 / 3) * E ** (-1 / 3)) / 12.0


def b3_S40(l, R, E, Sigma0):
    """S40 corrected: b3 = (3Eℓ³ − 8(3π−1)Σ0Rℓ + 9·2^{1/3}R^{2/3}ℓΣ0^{4/3}E^{−1/3})/12, pN·μm.

    Equivalently Eℓ³/4 + 6Eℓδ0² − (2/3)(3π−1)Σ0Rℓ (module docstring).
    """
    return (3.0 * E * l**3 - 8.0 * (3 * _PI - 1) * Sigma0 * R * l
            + 9.0 * 2 ** (1 / 3) * R ** (2 / 3) * l * Sigma0 ** (4 / 3) * E ** (-1 / 3)) / 12.0


def _s36_den(l, R):
    return l**2 + 3 * _PI * l * R + 24.0 * R**2


def p_t_S36_printed(l, R, E, Sigma0):
    """S36 as printed (not dimensionally consistent unless R = 1)."""
    return (3.0 * E * l**2 * R - 8.0 * (3 * _PI - 1) * Sigma0
            + 9.0 * 2 ** (1 / 3) / R * Sigma0 ** (4 / 3) * E ** (-1 / 3)) / _s36_den(l, R)


def p_t_S36(l, R, E, Sigma0):
    """S36 corrected (pN/μm): (3Eℓ²R − 8(3π−1)Σ0R² + 9·2^{1/3}R^{5/3}Σ0^{4/3}E^{−1/3})
    / (ℓ² + 3πℓR + 24R²) = 12R b3/(ℓ(ℓ² + 3πℓR + 24R²))."""
    return (3.0 * E * l**2 * R - 8.0 * (3 * _PI - 1) * Sigma0 * R**2
            + 9.0 * 2 ** (1 / 3) * R ** (5 / 3) * Sigma0 ** (4 / 3) * E ** (-1 / 3)) / _s36_den(l, R)


def p_z_closed(l, R, E):
    """Threshold of the vertical mode, p_z = 3EℓR/(ℓ + πR) (pN/μm): 3Eℓ / H_w,zz."""
    return 3.0 * E * l * R / (l + _PI * R)


_B1 = (144 + 9 * _PI) / (25 + 3 * _PI) ** 2
_B2 = 69 / (25 + 3 * _PI) ** 2


def p_t_S37_printed(l, R, E):
    """S37 as printed: E(b1ℓ − b2R) with b2 = 69R/(25+3π)² (R counted twice)."""
    return E * (_B1 * l - (_B2 * R) * R)


def p_t_S37(l, R, E):
    """S37 corrected: p_t ≈ E(b1ℓ − b2R), b1 = (144+9π)/(25+3π)², b2 = 69/(25+3π)²
    (pN/μm): the tangent at ℓ = R of S36 in the limit Σ0 → 0."""
    return E * (_B1 * l - _B2 * R)


def tau_t_S42(l, R, E, Sigma0):
    """S42 as printed, τ_t = δ0Eℓ²/2 (pN·μm), δ0 from S13: the Σ0 → 0 limit of 2b3δ0/ℓ."""
    return delta0_S13(R, E, Sigma0) * E * l**2 / 2.0


def tau_t_closed(l, R, E, Sigma0):
    """τ_t = 2 b3 δ0/ℓ with the corrected S40 and S13 (pN·μm)."""
    return 2.0 * b3_S40(l, R, E, Sigma0) * delta0_S13(R, E, Sigma0) / l


def closed_forms(l, params):
    """All closed forms at length ℓ for `params` (E = E_surface), dict of arrays."""
    R, E, S = params.R, params.E_surface, params.Sigma0
    return {
        "delta0_S13": delta0_S13(R, E, S),
        "p_t_S36_printed": p_t_S36_printed(l, R, E, S),
        "p_t_S36": p_t_S36(l, R, E, S),
        "p_z": p_z_closed(l, R, E),
        "p_t_S37_printed": p_t_S37_printed(l, R, E),
        "p_t_S37": p_t_S37(l, R, E),
        "b3_S40_printed": b3_S40_printed(l, R, E, S),
        "b3_S40": b3_S40(l, R, E, S),
        "tau_t_S42": tau_t_S42(l, R, E, S),
        "tau_t": tau_t_closed(l, R, E, S),
    }


# --------------------------------------------------------------------------
# dynamics in the simulator
# --------------------------------------------------------------------------
def _run(step, r, n, n_steps, save_every, nz_stop):
    """Scan `step` n_steps times; save (θ, z, x) every save_every steps.

    The state is frozen once n_z ≥ nz_stop (the cell has tipped over: the loads
    are only meant near the flat state).
    """
    def inner(carry, _):
        r, n = carry
        r2, n2 = step(r, n)
        stop = n[0, 2] >= nz_stop
        return (jnp.where(stop, r, r2), jnp.where(stop, n, n2)), None

    def outer(carry, _):
        carry, _ = jax.lax.scan(inner, carry, None, length=save_every)
        r, n = carry
        return carry, jnp.stack([jnp.arcsin(jnp.clip(n[0, 2], -1.0, 1.0)), r[0, 2], r[0, 0]])

    _, out = jax.lax.scan(outer, (r, n), None, length=n_steps // save_every)
    return out


@partial(jax.jit, static_argnames=("n_steps", "save_every", "contact", "n_quad"))
def simulate_piston(p, l, params, theta0, dt, n_steps, save_every=10, nz_stop=0.5,
                    contact="seed", n_quad=32):
    """A single cell under the piston forces, in the simulator's overdamped dynamics.

    Starts at (z0, θ0); each explicit step (dt, s) uses `integrate.rates` with the
    applied loads F_ext = ∂W_p/∂r (pN) and G_ext = ∂W_p/∂n (pN·μm) (the pistons'
    generalized forces; G's radial part is taken by S17's multiplier), then
    `advance_orientation`.  p in pN/μm.

    Returns (n_steps // save_every, 4): columns t (s), θ (rad), z (μm), x (μm).
    """
    l = jnp.asarray(l)
    z0 = rest_height(l, params)
    r, n, l1 = cell_state(z0, theta0, l)
    alive = jnp.ones((1,), bool)
    dW = jax.grad(lambda r_, n_: piston_work(r_, n_, l, params, p, z0, contact=contact,
                                             n_quad=n_quad), argnums=(0, 1))

    def step(r, n):
        F, G = dW(r[0], n[0])
        rd, nd = rates(r, n, l1, alive, params, F_ext=F[None], G_ext=G[None])
        return r + dt * rd, advance_orientation(n, nd, dt)

    out = _run(step, r, n, n_steps, save_every, nz_stop)
    t = dt * save_every * jnp.arange(1, out.shape[0] + 1, dtype=out.dtype)
    return jnp.concatenate([t[:, None], out], axis=1)


@partial(jax.jit, static_argnames=("n_steps", "save_every", "pinned"))
def simulate_torque(tau, l, params, theta0, dt, n_steps, save_every=10, pinned=False,
                    nz_stop=0.5):
    """A single cell under a torque τ (pN·μm) about −ŷ, in the simulator's dynamics.

    The applied torque T = −τŷ enters `integrate.rates` as G_ext = T × n.  With
    ``pinned`` the centre is held fixed by the force F_ext that makes ṙ = 0
    (rates are affine in F_ext: solved from its 3×3 Jacobian each step); otherwise
    the cell moves freely (in z and in the plane, where the energy is flat).
    Starts at (z0, θ0).  Returns (n_steps // save_every, 4): t, θ, z, x.
    """
    l = jnp.asarray(l)
    z0 = rest_height(l, params)
    r, n, l1 = cell_state(z0, theta0, l)
    alive = jnp.ones((1,), bool)
    T = jnp.stack([jnp.zeros_like(tau), -tau, jnp.zeros_like(tau)])

    def rdot_of(F, r, n, G):
        return rates(r, n, l1, alive, params, F_ext=F[None], G_ext=G)

    def step(r, n):
        G = jnp.cross(T, n[0])[None]
        zero = jnp.zeros(3, r.dtype)
        if pinned:
            rd0 = rdot_of(zero, r, n, G)[0][0]
            J = jax.jacfwd(lambda F: rdot_of(F, r, n, G)[0][0])(zero)
            F = -jnp.linalg.solve(J, rd0)
        else:
            F = zero
        rd, nd = rdot_of(F, r, n, G)
        r_new = r if pinned else r + dt * rd
        return r_new, advance_orientation(n, nd, dt)

    out = _run(step, r, n, n_steps, save_every, nz_stop)
    t = dt * save_every * jnp.arange(1, out.shape[0] + 1, dtype=out.dtype)
    return jnp.concatenate([t[:, None], out], axis=1)
