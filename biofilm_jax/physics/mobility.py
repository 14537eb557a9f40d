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

import jax
import jax.numpy as jnp

from .fusion import materialize
from .safe import safe_div, safe_sqrt
from .surface import area_moments

__all__ = ["friction_coefficients", "velocities", "advance_orientation", "friction_matrix",
           "tangent_basis", "cholesky_solve", "implicit_displacements",
           "implicit_solve"]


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
    # computed once (`fusion.materialize`): else XLA:CPU evaluates the area moments' quadrature
    # again in each of the stack's six in-plane entries (2.5× the time)
    inplane = materialize(amb + surf)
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
    inv = safe_div(1.0, det)
    num = jnp.sum(n * (k0 * G - k1 * F) * inv, axis=-1)
    den = jnp.sum(k0 * n * n * inv, axis=-1)
    lam = safe_div(-num, den)
    Gc = G + lam[..., None] * n
    rdot = (k2 * F - k1 * Gc) * inv
    ndot = (k0 * Gc - k1 * F) * inv
    return rdot, ndot


def advance_orientation(n, ndot, dt):
    """n(t + dt) along the great circle with initial velocity ṅ (exponential map).

    Keeps the constraint |n| = 1 of S17 for any step: n' = cos(|ṅ|dt) n +
    sin(|ṅ|dt) ṅ/|ṅ|, then renormalised against round-off; ṅ is first
    projected onto the tangent plane.  Shapes: n, ṅ (N, 3) (ṅ in 1/s), dt s;
    returns (N, 3) unit vectors.
    """
    ndot = ndot - jnp.sum(ndot * n, axis=-1, keepdims=True) * n
    speed2 = jnp.sum(ndot * ndot, axis=-1, keepdims=True)
    speed = safe_sqrt(speed2)
    phi = speed * dt
    # sin(φ)/φ · dt · ṅ, with jnp.sinc(x) = sin(πx)/(πx) smooth at 0
    out = jnp.cos(phi) * n + (dt * jnp.sinc(phi / jnp.pi)) * ndot
    return out / jnp.linalg.norm(out, axis=-1, keepdims=True)


def friction_matrix(K):
    """The 6×6 friction matrix of S15 in (ṙ, ṅ) from `friction_coefficients`, (N, 6, 6)."""
    N = K.shape[0]
    M = jnp.zeros((N, 6, 6), K.dtype)
    c = jnp.arange(3)
    M = M.at[:, c, c].set(K[:, :, 0])
    M = M.at[:, c, c + 3].set(K[:, :, 1])
    M = M.at[:, c + 3, c].set(K[:, :, 1])
    return M.at[:, c + 3, c + 3].set(K[:, :, 2])


def tangent_basis(n):
    """Two orthonormal vectors spanning the plane ⊥ n (the ṅ allowed by S17's
    constraint), n (N, 3) unit → (N, 3, 2), dimensionless."""
    ez = jnp.zeros_like(n).at[:, 2].set(1.0)
    ex = jnp.zeros_like(n).at[:, 0].set(1.0)
    ref = jnp.where((jnp.abs(n[:, 2]) < 0.9)[:, None], ez, ex)
    t1 = jnp.cross(ref, n)
    t1 = t1 / jnp.linalg.norm(t1, axis=-1, keepdims=True)
    t2 = jnp.cross(n, t1)
    return jnp.stack([t1, t2], -1)


def _cholesky_factor(A):
    """Unrolled Cholesky factor L (lists, L[i][j] for i ≥ j) of A[i][j] (i ≥ j), batched (N,)."""
    k = len(A)
    L = [[None] * k for _ in range(k)]
    for i in range(k):
        for j in range(i + 1):
            s = A[i][j]
            for m in range(j):
                s = s - L[i][m] * L[j][m]
            if i == j:
                L[i][i] = jnp.sqrt(s)
            else:
                L[i][j] = s / L[j][j]
    return L


def _cholesky_subst(L, b):
    """x with L Lᵀ x = b (forward then back substitution), lists of batched (N,) arrays."""
    k = len(b)
    y = [None] * k
    for i in range(k):
        s = b[i]
        for m in range(i):
            s = s - L[i][m] * y[m]
        y[i] = s / L[i][i]
    x = [None] * k
    for i in reversed(range(k)):
        s = y[i]
        for m in range(i + 1, k):
            s = s - L[m][i] * x[m]
        x[i] = s / L[i][i]
    return x


@jax.custom_jvp
def _cholesky_solve_lists(A, b):
    """Unrolled Cholesky solve; A[i][j] (i ≥ j, the lower triangle of a symmetric
    positive definite A) and b[i] are batched (N,) arrays.

    Its forward-mode derivative reuses the factor: ẋ = A⁻¹(ḃ − Ȧ x), Ȧ the symmetric
    matrix of the lower-triangle tangents (`_cholesky_solve_jvp`) — one more
    substitution instead of differentiating the factorisation (tests: equal to the
    autodiff tangent and to finite differences)."""
    return _cholesky_subst(_cholesky_factor(A), b)


@_cholesky_solve_lists.defjvp
def _cholesky_solve_jvp(primals, tangents):
    A, b = primals
    dA, db = tangents
    k = len(b)
    L = _cholesky_factor(A)
    x = _cholesky_subst(L, b)

    def sym(M, i, j):  # the symmetric matrix of the lower triangle
        return M[i][j] if i >= j else M[j][i]

    r = [db[i] - sum(sym(dA, i, j) * x[j] for j in range(k)) for i in range(k)]
    return x, _cholesky_subst(L, r)


def cholesky_solve(A, b):
    """Solve A x = b for a batch of small SPD matrices, unrolled (A (N,k,k), b (N,k)).

    For k = 5 this is 10–20× faster than batched ``jnp.linalg.solve`` on CPU.
    """
    k = A.shape[-1]
    x = _cholesky_solve_lists([[A[:, i, j] for j in range(k)] for i in range(k)],
                              [b[:, i] for i in range(k)])
    return jnp.stack(x, -1)


def implicit_solve(F, G, n, K, D, dt, alive):
    """`implicit_displacements` (S15, S17) with D given as an entry accessor (no 6×6 array).

    Args and returns as in `implicit_displacements`, except D.

    ``D(a, b)`` returns the (N,) entry (a, b) of the symmetric 6×6 stiffness
    block (e.g. `stiffness.packed_stiffness`).  With T = [t1 t2] spanning the plane ⊥ n, the tangent-space matrix
    is Bᵀ A6 B with B = diag(I₃, T), A6 = M/dt + D; writing its entries out
    (rather than batched 6×5 products, which XLA runs slowly on CPU) makes the
    whole step a few hundred fused element-wise operations per cell.
    """
    k = [K[..., 0], K[..., 1], K[..., 2]]  # (N, 3) each: k0, k1, k2 per component

    def A6(a, b):
        v = D(a, b)
        if a % 3 == b % 3:
            v = v + k[(a >= 3) + (b >= 3)][:, a % 3] / dt
        return v

    T = tangent_basis(n)
    t = [[T[:, c, m] for c in range(3)] for m in range(2)]  # t[m][c]
    A = [[None] * 5 for _ in range(5)]
    for a in range(3):
        for b in range(a + 1):
            A[a][b] = A6(a, b)
    for m in range(2):
        for a in range(3):
            A[3 + m][a] = sum(A6(3 + c, a) * t[m][c] for c in range(3))
        for q in range(m + 1):
            A[3 + m][3 + q] = sum(t[m][c] * A6(3 + c, 3 + d) * t[q][d] for c in range(3) for d in range(3))
    one, zero = jnp.ones_like(alive, n.dtype), jnp.zeros_like(alive, n.dtype)
    for a in range(5):
        for b in range(a + 1):
            A[a][b] = jnp.where(alive, A[a][b], one if a == b else zero)
    rhs = [F[:, 0], F[:, 1], F[:, 2]] + [sum(t[m][c] * G[:, c] for c in range(3)) for m in range(2)]
    rhs = [jnp.where(alive, v, 0.0) for v in rhs]
    y = _cholesky_solve_lists(A, rhs)
    dr = jnp.stack(y[:3], -1)
    dn = y[3][:, None] * T[:, :, 0] + y[4][:, None] * T[:, :, 1]
    return dr, dn


def implicit_displacements(F, G, n, K, D, dt, alive):
    """Displacements (Δr, Δn) of one linearly implicit step of S17, |n| = 1 constraint exact.

    Solves (M/dt + D) Δq = (F, G) + λ (0, n), n·Δn = 0, per cell, in the
    5-dimensional tangent space Δq = B y, B = [[I₃, 0], [0, T]] (T spans the
    plane ⊥ n), by an unrolled Cholesky factorisation.  With D = 0 this is
    exactly dt × `velocities` (the explicit Euler step).

    Args:
      F, G: (N, 3) generalized forces (pN, pN·μm); n: (N, 3);
      K: (N, 3, 3) friction moments; D: (N, 6, 6) PSD stiffness blocks
        (see `stiffness`); dt: step (s); alive: (N,) bool.

    Returns:
      (Δr, Δn), each (N, 3), zero for dead slots.
    """
    return implicit_solve(F, G, n, K, lambda a, b: D[:, a, b], dt, alive)
