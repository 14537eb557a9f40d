"""The coupled linearly implicit Euler step: all live cells' (Δr, Δn) in one solve.

`schemes.SemiImplicit` solves, per cell i, (M_i/dt + D_i) Δq_i = f_i (block Jacobi): the
coupling between the cells of a contact, the off-diagonal blocks −φ''(δ) u_i u_jᵀ of the
Gauss–Newton Hessian of S6, is explicit.  Its amplification on a coupled contact mode is
1 − λ, λ an eigenvalue of (M/dt + D)⁻¹ L (L the contact Laplacian, D holding its degree),
with λ ≤ 2: marginal as M/dt → 0.  At η0/η1 = 1e-7 the vertical friction of a surface cell
(η0ℓ of S15; the drag η1 acts in-plane only) is 10⁷ × smaller than its in-plane one, so a
period-2 mode of a cell pushing its neighbour up sits at that edge and a smaller dt does
not help (docs/stress.md, finding 1).  `Coupled` takes the coupling into the implicit part:

    (M/dt + K) Δq = f,   n_i·Δn_i = 0 for every cell,                      (S15–S17)

with f = (F, G) the exact ``jax.grad`` forces of S16 and

    K = Σ_pairs φ''(δ) a aᵀ + ⊕_i (surface_i + κ_i + kink_i),   a = (−u_i; +u_j),

u = (ê, s ê) (ê the unit separation of the closest points, s the arc position; the
gradient of δ = 2R − d of S6 is −u_i on cell i and +u_j on cell j), φ''(δ) =
(15/4) E0 R^{1/2} δ^{1/2}.  The per-cell terms are `SemiImplicit`'s D: the PSD-clipped
(z, n_z) surface Hessian of S8–S11, the |n| = 1 curvature κ = max(n·G, 0) and the
near-parallel kink term (`stiffness.contact_kink_sums`); K's diagonal blocks are exactly D,
so with no contacts the two schemes coincide.  K is PSD (a sum of PSD terms), M is positive
definite on the constrained space, so the system is SPD there: on every PSD part of the
Hessian the step is unconditionally stable (amplification 1/(1 + k dt/m)), coupled or not.

The solve is matrix-free preconditioned conjugate gradients (`coupled_solve`): K v is a
gather of v at the pair ends and a scatter-add back (`coupling_product` + the per-cell
blocks), no N×N matrix; the preconditioner is `SemiImplicit`'s per-cell solve
(`mobility.implicit_solve`, i.e. P⁻¹ = B (Bᵀ(M/dt + D)B)⁻¹ Bᵀ with B = diag(I₃, T_i), T_i
spanning the plane ⊥ n_i).  The iterates stay in the constrained space (x, p are images of
P⁻¹), where the operator Bᵀ(M/dt + K)B is SPD; the normal parts of the residual's n-rows
are never used (P⁻¹ projects them out).  The first iterate is P⁻¹f, `SemiImplicit`'s step.
Convergence: the preconditioned residual ‖r‖_{P⁻¹} ≤ tol · ‖f‖_{P⁻¹} (tol ≥ 1e3·eps) (unit-free: forces
pN and generalized forces pN·μm are weighted by the mobility), within ``max_iter``
iterations, else the step is reported ``failed`` (the colony step's ``Status.SUBSTEPS``).

What it does not cure (docs/coupled.md).  The η0/η1 = 1e-7 run's failing steps were not a
coupled contact mode but a single cell's: a near-horizontal cell with one end lifted (or a
standing cell on its pole) has an indefinite (z, n_z) surface Hessian (the adhesion S10 of a
contact patch that ends inside the cell), `stiffness` clips the negative eigenvalue λ₋ to 0,
and that mode, with the vertical friction η0ℓ → 0, is explicit with amplification
1 + dt|λ₋|/m ~ 10⁵.  ``surface="abs"`` keeps |λ₋| in D instead (|H|, "saddle-free"; the
forces stay exact, so consistency is unchanged): it bounds those steps, but the run still
stops near 3.7 h (docs/coupled.md).  The default ``surface="clip"`` is `SemiImplicit`'s D.

Differentiation: the loop is a ``jax.lax.while_loop``, so forward mode (``jvp``, through
the iterations) and ``vmap`` work; reverse mode does not (use a fixed iteration count
for that — not provided).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import jax
import jax.numpy as jnp

from ..physics.energy import pair_closest
from ..physics.mobility import friction_matrix, implicit_solve
from ..physics.stiffness import contact_gn_weights, packed_stiffness, psd_2x2, surface_forces_and_raw_hessian
from .schemes import Advance, Scheme, _moved, _terms

__all__ = ["Coupled", "pair_coupling", "coupling_product", "block_matrices", "coupled_solve"]


def pair_coupling(cells, pairs, params):
    """Per pair of S6: ends (i, j) (M,), φ''(δ) = (15/4) E0 R^{1/2} δ^{1/2} (M,) pN/μm (0 if
    masked or apart), unit separation ê (M, 3), arc positions s_i, s_j (M,) μm, at the closest
    points of `energy.pair_closest`: the Gauss–Newton data of `stiffness.contact_gn_sums`,
    whose diagonal blocks Σ φ'' u_i u_iᵀ they reproduce (tests)."""
    r, n, l, alive = cells.r, cells.n, cells.l, cells.alive
    ic, jc, w, e, si, sj = contact_gn_weights(r, n, l, alive, params, pairs, pair_closest(r, n, l, alive, pairs))
    return ic, jc, w, jnp.stack(e, -1), si, sj  # the weights of the diagonal blocks, ê as (M, 3)


def surface_hessian_abs(cells, params):
    """|H| of the (z, n_z) Hessian H of each cell's surface energy (S8–S11): its eigenvalues
    replaced by their absolute values (|H| = PSD(H) + PSD(−H), `stiffness.psd_2x2`), as
    (h_zz, h_zn, h_nn), each (N,).  `stiffness.surface_forces_and_hessian` clips the
    negative eigenvalue to 0 instead, which leaves a concave surface mode explicit."""
    r, n, l = cells.r, cells.n, cells.l

    _, _, hzz, hzn, hnn = surface_forces_and_raw_hessian(r, n, l, params)
    plus, minus = psd_2x2(hzz, hzn, hnn), psd_2x2(-hzz, -hzn, -hnn)
    return tuple(jnp.where(cells.alive, a + b, 0.0) for a, b in zip(plus, minus))


def coupling_product(coupling, vr, vn):
    """The off-diagonal blocks of the Gauss–Newton contact Hessian times v, matrix-free.

    Each pair contributes −φ''(δ) u_i u_jᵀ v_j to cell i and −φ''(δ) u_j u_iᵀ v_i to cell j,
    u = (ê, s ê).  Args: ``coupling`` from `pair_coupling`; vr, vn (N, 3) (μm, 1).
    Returns (out_r (N, 3) pN, out_n (N, 3) pN·μm).
    """
    ic, jc, w, e, si, sj = coupling
    ai = jnp.sum(e * (vr[ic] + si[:, None] * vn[ic]), -1)  # u_i · v_i, μm
    aj = jnp.sum(e * (vr[jc] + sj[:, None] * vn[jc]), -1)
    fi, fj = -(w * aj)[:, None] * e, -(w * ai)[:, None] * e  # pN
    out_r = jnp.zeros_like(vr).at[ic].add(fi).at[jc].add(fj)
    out_n = jnp.zeros_like(vn).at[ic].add(si[:, None] * fi).at[jc].add(sj[:, None] * fj)
    return out_r, out_n


def block_matrices(K, D, dt):
    """Per-cell (M_i/dt + D_i) as (N, 6, 6) in (r, n): K (N, 3, 3) of
    `mobility.friction_coefficients`, D an entry accessor (`stiffness.packed_stiffness`)."""
    D6 = jnp.stack([jnp.stack([D(a, b) for b in range(6)], -1) for a in range(6)], -2)
    return friction_matrix(K) / dt + D6


def coupled_solve(F, G, cells, K, D, coupling, dt, tol, max_iter):
    """Preconditioned CG on (M/dt + K) Δq = (F, G), n·Δn = 0 (module docstring).

    Args:
      F, G: (N, 3) forces (pN) and generalized forces (pN·μm); cells: `CellState`;
      K: (N, 3, 3) friction moments; D: per-cell stiffness accessor; coupling: from
      `pair_coupling`; dt: s; tol: relative tolerance of the preconditioned residual;
      max_iter: int, CG iterations allowed.  The tolerance is floored at 1e3·eps of the
      dtype (1.2e-4 in float32, 2.2e-13 in float64), where CG's residual stagnates.

    Returns:
      (Δr, Δn, iterations int32, converged bool); Δn ⊥ n, zero in dead slots.
    """
    n, alive = cells.n, cells.alive
    live = alive[:, None]
    A6 = block_matrices(K, D, dt)

    def apply(v):
        vr, vn = v
        cr, cn = coupling_product(coupling, vr, vn)
        out = jnp.einsum("nab,nb->na", A6, jnp.concatenate([vr, vn], -1))
        return (jnp.where(live, out[:, :3] + cr, 0.0), jnp.where(live, out[:, 3:] + cn, 0.0))

    def precond(res):
        return implicit_solve(res[0], res[1], n, K, D, dt, alive)

    def dot(a, b):
        return jnp.sum(a[0] * b[0]) + jnp.sum(a[1] * b[1])

    def axpy(alpha, x, y):  # alpha·x + y
        return (alpha * x[0] + y[0], alpha * x[1] + y[1])

    b = (jnp.where(live, F, 0.0), jnp.where(live, G, 0.0))
    x = precond(b)  # SemiImplicit's step
    scale = jnp.maximum(dot(b, x), jnp.finfo(F.dtype).tiny)  # ‖f‖²_{P⁻¹}
    res = axpy(-1.0, apply(x), b)
    z = precond(res)
    rz = dot(res, z)
    # the recursive residual of CG stagnates near eps·cond: a tolerance below 1e3·eps (1.2e-4
    # in float32) would spend max_iter iterations and then report a failure
    tol = jnp.maximum(tol, 1e3 * jnp.finfo(F.dtype).eps)
    goal = tol * tol * scale

    def cond(st):
        x, res, z, p, rz, k = st
        return (rz > goal) & (k < max_iter)

    def body(st):
        x, res, z, p, rz, k = st
        Ap = apply(p)
        pAp = dot(p, Ap)
        alpha = jnp.where(pAp > 0, rz / jnp.where(pAp > 0, pAp, 1.0), 0.0)
        x = axpy(alpha, p, x)
        res = axpy(-alpha, Ap, res)
        z = precond(res)
        rz_new = dot(res, z)
        beta = jnp.where(rz > 0, rz_new / jnp.where(rz > 0, rz, 1.0), 0.0)
        return x, res, z, axpy(beta, p, z), rz_new, k + 1

    x, res, z, p, rz, k = jax.lax.while_loop(cond, body, (x, res, z, z, rz, jnp.int32(0)))
    return x[0], x[1], k, rz <= goal


@dataclasses.dataclass(frozen=True)
class Coupled(Scheme):
    """Coupled linearly implicit Euler, (M/dt + K) Δq = f over all live cells; first order.

    K: the coupled Gauss–Newton Hessian of the contacts (S6) plus `SemiImplicit`'s per-cell
    surface, curvature and kink terms; solved by `coupled_solve` (CG preconditioned by
    `SemiImplicit`'s block solve, which is also its first iterate).

    Attributes:
      surface: "clip" (`SemiImplicit`'s PSD-clipped surface Hessian) or "abs" (|H|, one
        more forward-over-reverse pass of the surface energy; module docstring).
      cg_tol: relative tolerance of the preconditioned residual (named apart from the
        config's ``run.tol``, which is `Adaptive`'s error tolerance in units of R).
      max_iter: CG iterations per step before the step is reported ``failed``.

    ``advance`` returns the step's CG iterations as ``n_attempts`` (so a run's summary
    "substeps" is its total iteration count).
    """

    cg_tol: float = 1e-6
    max_iter: int = 50
    surface: str = "clip"
    name: ClassVar[str] = "coupled"
    order: ClassVar[int] = 1

    # read by run.py's present Status.SUBSTEPS message (written for `Adaptive`); not fields,
    # so that the config's run.tol / run.max_substeps are not passed in by `scheme_named`
    tol = property(lambda self: self.cg_tol)
    max_substeps = property(lambda self: self.max_iter)

    def advance(self, cells, ps, params, dt, h, noise=None) -> Advance:
        ps, pairs = ps.refresh(cells, params)
        r, n, move, k, ok = self.step(cells, pairs, params, dt, noise)
        return Advance(r, n, ps, move, h, k, ~ok)

    def displace(self, cells, pairs, params, dt, noise=None):
        return self.step(cells, pairs, params, dt, noise)[:3]

    def step(self, cells, pairs, params, dt, noise=None):
        """(r, n, move, CG iterations, converged) after one step of dt on the given pairs."""
        t = _terms(cells, pairs, params, stiffness=True, noise=noise)
        surface = t.surface if self.surface == "clip" else surface_hessian_abs(cells, params)
        D = packed_stiffness(t.S, surface, t.kappa)
        dr, dn, k, ok = coupled_solve(t.F, t.G, cells, t.K, D, pair_coupling(cells, pairs, params), dt,
                                      self.cg_tol, self.max_iter)
        return (*_moved(cells, dr, dn), k, ok)
