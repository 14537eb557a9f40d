"""Overdamped mobility S14–S17 against an independent KKT solve and closed forms.

Oracle: the 6×6 friction matrix M of S15 is assembled by brute-force quadrature,
    M = ∫ [η0 B(s)ᵀB(s) + (η1 a(s)/R) B(s)ᵀ Π B(s)] ds,  B(s) = [I₃, s I₃],
Π = diag(1, 1, 0), with a(s) of S11 evaluated pointwise; then the constrained
equations M q̇ = f + λ (0, n), (0, n)·q̇ = 0 are solved as one 7×7 linear (KKT)
system with numpy.  Nothing of `biofilm_jax.physics.mobility` is reused.
"""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.sim.integrate import relax
from biofilm_jax.physics.mobility import advance_orientation, friction_coefficients, velocities
from biofilm_jax.params import default_params

from conftest import rtol_for

R = 0.8


def oracle_friction(z, n, l, eta0, eta1, m=400_000):
    s = (np.arange(m) + 0.5) / m * l - l / 2
    ds = l / m
    delta = R - (z + s * n[2])
    cos2, sin2 = 1 - n[2] ** 2, n[2] ** 2
    a = math.sqrt(R) * cos2 * np.sqrt(np.maximum(delta, 0)) + math.pi * R * sin2 * (delta > 0)
    Pi = np.diag([1.0, 1.0, 0.0])
    M = np.zeros((6, 6))
    for w, P in ((eta0 * np.ones_like(s), np.eye(3)), (eta1 * a / R, Pi)):
        m0, m1, m2 = (np.sum(w * s**j) * ds for j in range(3))
        M += np.block([[m0 * P, m1 * P], [m1 * P, m2 * P]])
    return M


def oracle_velocities(M, F, G, n):
    c = np.r_[np.zeros(3), n]
    K = np.zeros((7, 7))
    K[:6, :6], K[:6, 6], K[6, :6] = M, -c, c
    sol = np.linalg.solve(K, np.r_[F, G, 0.0])
    return sol[:3], sol[3:6]


CELLS = [  # (z, n, l)
    (R - 0.032, [1.0, 0.0, 0.0], 1.0),                     # horizontal at rest
    (R - 0.02, [0.6, 0.8, 0.0], 2.3),                      # horizontal, in-plane angle
    (R + 0.2, [np.cos(0.5), 0.0, np.sin(0.5)], 2.0),       # tilted, partial contact
    (R + 0.6, [0.0, np.sin(0.3), np.cos(0.3)], 1.5),       # nearly vertical
    (3.0, [0.0, 0.6, 0.8], 1.2),                           # detached: ambient drag only
]


@pytest.mark.parametrize("z,n,l", CELLS)
def test_velocities_match_kkt_oracle(z, n, l, dtype, rng):
    p = default_params("full3d", dtype=dtype)
    n = np.asarray(n) / np.linalg.norm(n)
    r = jnp.asarray([[0.3, -0.2, z]], dtype)
    nn = jnp.asarray([n], dtype)
    K = friction_coefficients(r, nn, jnp.asarray([l], dtype), p)
    M = oracle_friction(z, n, l, float(p.eta0), float(p.eta1))
    for _ in range(3):
        F, G = rng.normal(size=3) * 10, rng.normal(size=3) * 5
        v_r, v_n = velocities(jnp.asarray([F], dtype), jnp.asarray([G], dtype), nn, K)
        assert v_r.dtype == dtype
        w_r, w_n = oracle_velocities(M, F, G, n)
        scale = max(np.abs(w_r).max(), np.abs(w_n).max() * l)
        tol = 1e-5 if dtype == jnp.float64 else 1e-3  # quadrature error of the oracle
        assert np.allclose(np.asarray(v_r[0]), w_r, atol=tol * scale)
        assert np.allclose(np.asarray(v_n[0]) * l, w_n * l, atol=tol * scale)
        assert abs(float(jnp.dot(v_n[0], nn[0]))) < 1e-5 * np.abs(w_n).max()


def test_free_cell_under_constant_force(dtype):
    """A detached cell (only ambient drag) under a force F:
    P = ½η0∫|ṙ + sṅ|²ds = ½η0(ℓ|ṙ|² + ℓ³/12 |ṅ|²) (the cross term ∫s ds vanishes),
    so ṙ = F/(η0ℓ) and r(t) = r0 + tF/(η0ℓ); n does not turn."""
    p = default_params("full3d", dtype=dtype)
    l, t = 1.5, 0.2
    n0 = np.array([0.6, 0.0, 0.8])
    Fv = np.array([2.0, -1.0, 0.5])
    r0 = np.array([0.0, 0.0, 10.0])
    r, n = relax(jnp.asarray([r0], dtype), jnp.asarray([n0], dtype), jnp.asarray([l], dtype),
                 jnp.array([True]), p, t_end=t, dt=1e-3, F_ext=jnp.asarray([Fv], dtype))
    eta0 = float(p.eta0)
    assert np.allclose(np.asarray(r[0]), r0 + t * Fv / (eta0 * l), rtol=rtol_for(dtype), atol=1e-6)
    assert np.allclose(np.asarray(n[0]), n0, atol=10 * float(np.finfo(dtype).eps))


def test_constant_torque_spins_at_predicted_rate(dtype):
    """Same free cell; torque T = τ ẑ with G = T × n re-evaluated each step (a
    torque that follows the cell): n(t) = (cos ωt, sin ωt, 0), ω = 12τ/(η0ℓ³)."""
    from biofilm_jax.sim.integrate import rates

    p = default_params("full3d", dtype=dtype)
    l, tau, dt, steps = 1.5, 3.0, 1e-3, 300
    r = jnp.asarray([[0.0, 0.0, 10.0]], dtype)
    n = jnp.asarray([[1.0, 0.0, 0.0]], dtype)
    alive = jnp.array([True])
    T = jnp.asarray([[0.0, 0.0, tau]], dtype)
    for _ in range(steps):
        rdot, ndot = rates(r, n, jnp.asarray([l], dtype), alive, p, None, None, jnp.cross(T, n))
        r, n = r + dt * rdot, advance_orientation(n, ndot, dt)
    omega = 12 * tau / (float(p.eta0) * l**3)
    phi = omega * dt * steps
    assert np.allclose(np.asarray(n[0]), [np.cos(phi), np.sin(phi), 0.0], atol=rtol_for(dtype) * 10)
    assert float(jnp.linalg.norm(n[0])) == pytest.approx(1.0, abs=10 * float(np.finfo(dtype).eps))


def test_surface_cell_under_force_moves_at_friction_velocity(dtype):
    """A horizontal cell at rest on the surface (δ = δ0: no net surface force) pulled
    in-plane by F: the in-plane friction is η0ℓ + (η1/R)∫a ds with a = √(Rδ0) (S11),
    so v = F/(η0ℓ + η1 ℓ √(δ0/R)), exactly, while z stays at R − δ0."""
    p = default_params("full3d", dtype=dtype)
    l, t, F = 1.0, 60.0, 50.0
    z0 = R - float(p.delta0)
    r, n = relax(jnp.asarray([[0.0, 0.0, z0]], dtype), jnp.asarray([[1.0, 0, 0]], dtype),
                 jnp.asarray([l], dtype), jnp.array([True]), p, t_end=t, dt=0.01,
                 F_ext=jnp.asarray([[F, 0.0, 0.0]], dtype))
    v = F / (float(p.eta0) * l + float(p.eta1) * l * math.sqrt(float(p.delta0) / R))
    assert float(r[0, 0]) == pytest.approx(v * t, rel=rtol_for(dtype, loose=True))
    assert float(r[0, 2]) == pytest.approx(z0, abs=1e-6 if dtype == jnp.float64 else 1e-5)


def test_exponential_map_keeps_unit_norm(dtype, rng):
    n = rng.normal(size=(50, 3))
    n = jnp.asarray(n / np.linalg.norm(n, axis=1, keepdims=True), dtype)
    ndot = jnp.asarray(rng.normal(size=(50, 3)) * 100, dtype)
    for _ in range(100):
        n = advance_orientation(n, ndot, 0.05)
    assert np.allclose(np.asarray(jnp.linalg.norm(n, axis=1)), 1.0, atol=10 * float(np.finfo(dtype).eps))


def test_cholesky_solve_tangent_reuses_the_factor_and_equals_autodiff_and_fd():
    """The custom forward-mode rule of the unrolled solve (`mobility.cholesky_solve`,
    the same rule as the semi-implicit step's), ẋ = A⁻¹(ḃ − Ȧx) with Ȧ the symmetric
    matrix of the lower-triangle tangents, equals the tangent of ``jnp.linalg.solve``
    (autodiff of an independent LU solve, to round-off) and a central difference (to
    O(h²)), for a batch of random SPD 5×5 systems and random tangents of A and b."""
    import jax
    import jax.numpy as jnp
    from biofilm_jax.physics.mobility import cholesky_solve

    jax.config.update("jax_enable_x64", True)
    rng = np.random.default_rng(3)
    N, k = 7, 5
    Q = rng.standard_normal((N, k, k))
    A = np.einsum("nij,nkj->nik", Q, Q) + k * np.eye(k)
    b = rng.standard_normal((N, k))
    dQ = rng.standard_normal((N, k, k))
    dA = dQ + dQ.transpose(0, 2, 1)
    db = rng.standard_normal((N, k))

    def solve(f, s):
        return f(jnp.asarray(A + s * dA), jnp.asarray(b + s * db))

    custom = jax.jvp(lambda s: solve(cholesky_solve, s), (0.0,), (1.0,))
    lu = jax.jvp(lambda s: solve(lambda A_, b_: jnp.linalg.solve(A_, b_[..., None])[..., 0], s), (0.0,), (1.0,))
    np.testing.assert_allclose(np.asarray(custom[0]), np.asarray(lu[0]), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.asarray(custom[1]), np.asarray(lu[1]), rtol=1e-10, atol=1e-12)
    h = 1e-5
    fd = (np.asarray(solve(cholesky_solve, h)) - np.asarray(solve(cholesky_solve, -h))) / (2 * h)
    np.testing.assert_allclose(np.asarray(custom[1]), fd, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", A, np.asarray(custom[0])), b, rtol=1e-10, atol=1e-12)
