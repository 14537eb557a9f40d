"""The coupled linearly implicit Euler step (`sim.coupled.Coupled`), float64.

Each test checks the scheme against a number derived independently here: the block
solve of `SemiImplicit`, a dense Gauss–Newton Hessian built from ``jax.jacfwd`` of the
pair overlaps, a dense solve of the constrained linear system, a fine-dt reference.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.errors import Status
from biofilm_jax.params import default_params
from biofilm_jax.physics.energy import all_pairs, gather_pairs, pair_closest, pair_overlap
from biofilm_jax.physics.mobility import friction_coefficients, friction_matrix, tangent_basis
from biofilm_jax.physics.stiffness import contact_gn_blocks, packed_stiffness
from biofilm_jax.physics.surface import surface_energy
from biofilm_jax.sim.colony import StepOptions, new_carry, simulate_dense
from biofilm_jax.sim.coupled import Coupled, coupled_solve, coupling_product, pair_coupling
from biofilm_jax.sim.schemes import SemiImplicit, mechanics_forces
from biofilm_jax.sim.state import make_state

jax.config.update("jax_enable_x64", True)

R, Z_REST = 0.8, 0.8 - 0.04 * 0.8  # μm: the seed's R and the rest height R − δ0


def low_eta0(ratio=1e-7):
    p = default_params("quasi3d", dtype=jnp.float64)
    return p.replace(eta0=p.eta1 * ratio)


def cells_of(r, n, l):
    return make_state(np.asarray(r, float), np.asarray(n, float), np.asarray(l, float), 0.0, dtype=np.float64)


def cluster(rng, n_cells=5):
    """Overlapping cells near the surface, horizontal and tilted (several contacts)."""
    r = np.c_[rng.uniform(-1.0, 1.0, (n_cells, 2)), rng.uniform(0.75, 1.2, n_cells)]
    n = np.c_[rng.normal(size=(n_cells, 2)), rng.uniform(-0.4, 0.6, n_cells)]
    return cells_of(r, n / np.linalg.norm(n, axis=1, keepdims=True), rng.uniform(1.0, 2.2, n_cells))


def dense_gn_hessian(cells, params):
    """Σ_pairs φ''(δ) ∇δ ∇δᵀ, (6N, 6N) in the coordinates (r_1, n_1, r_2, n_2, …): ∇δ by
    ``jax.jacfwd`` of the pair overlaps (closest points held fixed), φ''(δ) of the Hertz law
    φ = E0 R^{1/2} δ^{5/2} (S6) in closed form, (15/4) E0 R^{1/2} δ^{1/2} for δ > 0."""
    r, n, l, alive = cells.r, cells.n, cells.l, cells.alive
    pairs = all_pairs(r.shape[0])
    closest = pair_closest(r, n, l, alive, pairs)

    def deltas(r, n):
        _, _, args = gather_pairs(r, n, l, alive, pairs)
        return jax.vmap(lambda *a: pair_overlap(*a[:6], params.R, a[6:]))(*args, *closest)

    delta = deltas(r, n)
    Jr, Jn = jax.jacfwd(deltas, argnums=(0, 1))(r, n)  # (M, N, 3) each
    J = jnp.concatenate([Jr, Jn], -1).reshape(delta.shape[0], -1)
    w = jnp.where(delta > 0, 3.75 * params.E0 * jnp.sqrt(params.R) * jnp.sqrt(jnp.maximum(delta, 0.0)), 0.0)
    return J.T @ (w[:, None] * J)


def block_diag(blocks):
    N, k = blocks.shape[0], blocks.shape[1]
    out = jnp.zeros((N * k, N * k), blocks.dtype)
    for i in range(N):
        out = out.at[i * k:(i + 1) * k, i * k:(i + 1) * k].set(blocks[i])
    return out


def terms(cells, params):
    """F, G, K and the per-cell stiffness accessor D of `SemiImplicit` (public pieces)."""
    pairs = all_pairs(cells.capacity)
    F, G, S, surface = mechanics_forces(cells, pairs, params)
    K = friction_coefficients(cells.r, cells.n, cells.l, params)
    D = packed_stiffness(S, surface, jnp.maximum(jnp.sum(cells.n * G, -1), 0.0))
    return pairs, F, G, K, D


def test_isolated_cells_step_exactly_as_semi_implicit():
    """No contact: K is block-diagonal and equal to SemiImplicit's blocks, so the first CG
    iterate P⁻¹f (SemiImplicit's step) already solves the system — bit for bit the same
    (r, n), zero iterations; at the quasi-3D default η0 and at η0/η1 = 1e-7."""
    c = cells_of([[0, 0, 0.78], [8, 0, 0.9], [0, 8, 1.2]], [[1, 0, -0.04], [0.6, 0.8, 0.1], [0.3, 0, 0.95]],
                 [1.0, 2.0, 1.5])
    pairs = all_pairs(3)
    for params in (default_params("quasi3d", dtype=jnp.float64), low_eta0()):
        r1, n1, _ = jax.jit(lambda c, p: SemiImplicit().displace(c, pairs, p, 2.0))(c, params)
        r2, n2, _, k, ok = jax.jit(lambda c, p: Coupled().step(c, pairs, p, 2.0))(c, params)
        np.testing.assert_array_equal(np.asarray(r2), np.asarray(r1))
        np.testing.assert_array_equal(np.asarray(n2), np.asarray(n1))
        assert int(k) == 0 and bool(ok)


@pytest.mark.slow  # compiles the coupled colony step; the suite's time budget (run with -m slow)
def test_isolated_founder_through_the_colony_step_as_semi_implicit():
    """The same through `colony.simulate_dense` (growth included), 60 steps of 2 s."""
    c = make_state([[0, 0, Z_REST + 0.01]], [[1, 0, 0.02]], [1.2], 1e-4, capacity=2, dtype=np.float64)
    params, key = low_eta0(), jax.random.PRNGKey(0)
    out = [simulate_dense(new_carry(c, h=2.0), params, 2.0, key, 60, StepOptions(scheme=s))
           for s in (SemiImplicit(), Coupled())]
    np.testing.assert_array_equal(np.asarray(out[1].cells.r), np.asarray(out[0].cells.r))
    np.testing.assert_array_equal(np.asarray(out[1].cells.n), np.asarray(out[0].cells.n))
    assert int(out[1].status) == 0


def test_matrix_free_product_equals_dense_gauss_newton_hessian(rng):
    """Blocks (`stiffness.contact_gn_blocks`) + `coupling_product` = H_GN v, with H_GN the
    dense Jᵀ diag(φ'') J of `dense_gn_hessian`; and `coupling_product` alone is its
    off-diagonal part."""
    params = default_params("quasi3d", dtype=jnp.float64)
    c = cluster(rng)
    H = dense_gn_hessian(c, params)
    N = c.capacity
    assert int(jnp.sum(jnp.abs(H) > 0)) > 36 * N  # several contacts: off-diagonal blocks exist
    blocks = contact_gn_blocks(c.r, c.n, c.l, c.alive, params, all_pairs(N))
    offdiag = H - block_diag(blocks)
    coupling = pair_coupling(c, all_pairs(N), params)
    for _ in range(3):
        vr, vn = jnp.asarray(rng.normal(size=(N, 3))), jnp.asarray(rng.normal(size=(N, 3)))
        v = jnp.concatenate([vr, vn], -1).reshape(-1)
        cr, cn = coupling_product(coupling, vr, vn)
        off = jnp.concatenate([cr, cn], -1).reshape(-1)
        full = jnp.einsum("nab,nb->na", blocks, jnp.concatenate([vr, vn], -1)).reshape(-1) + off
        scale = float(jnp.max(jnp.abs(H @ v)))
        np.testing.assert_allclose(np.asarray(off), np.asarray(offdiag @ v), atol=1e-10 * scale)
        np.testing.assert_allclose(np.asarray(full), np.asarray(H @ v), atol=1e-10 * scale)


def test_cg_solution_satisfies_the_constrained_system(rng):
    """Dense oracle: Â = Bᵀ(blockdiag(M_i/dt + D_i) + offdiag(H_GN))B, B = diag(I₃, T_i)
    (T_i spanning the plane ⊥ n_i), b̂ = Bᵀ(F, G).  CG stops when ‖b̂ − Â y‖_{P̂⁻¹} ≤ tol ‖b̂‖_{P̂⁻¹}
    (P̂ the 5×5 diagonal blocks of Â): that holds for its answer, computed densely here; with
    a tight tol it is the dense solve; and the coupling matters (it differs from block Jacobi)."""
    params, dt = low_eta0(), 2.0
    c = cluster(rng, 6)
    pairs, F, G, K, D = terms(c, params)
    N = c.capacity
    D6 = jnp.stack([jnp.stack([D(a, b) for b in range(6)], -1) for a in range(6)], -2)
    H = dense_gn_hessian(c, params)
    A6 = block_diag(friction_matrix(K) / dt + D6) + H - block_diag(contact_gn_blocks(c.r, c.n, c.l, c.alive,
                                                                                      params, pairs))
    T = tangent_basis(c.n)
    Bi = jnp.zeros((N, 6, 5)).at[:, :3, :3].set(jnp.eye(3)).at[:, 3:, 3:].set(T)
    B = block_diag_rect(Bi)
    A = B.T @ A6 @ B
    b = B.T @ jnp.concatenate([F, G], -1).reshape(-1)
    P = block_diag(jnp.stack([A[5 * i:5 * i + 5, 5 * i:5 * i + 5] for i in range(N)]))
    y_dense = jnp.linalg.solve(A, b)
    y_jacobi = jnp.linalg.solve(P, b)
    coupling = pair_coupling(c, pairs, params)

    solve = jax.jit(lambda tol: coupled_solve(F, G, c, K, D, coupling, dt, tol, 200))

    def y_of(tol):
        dr, dn, k, ok = solve(tol)
        assert bool(ok) and int(k) > 0
        np.testing.assert_allclose(np.asarray(jnp.sum(dn * c.n, -1)), 0.0, atol=1e-14)  # n·Δn = 0
        return B.T @ jnp.concatenate([dr, dn], -1).reshape(-1)

    def pnorm(v):
        return float(jnp.sqrt(v @ jnp.linalg.solve(P, v)))

    y = y_of(1e-6)
    assert pnorm(b - A @ y) <= 1e-6 * pnorm(b) * (1 + 1e-6)
    y = y_of(1e-13)
    np.testing.assert_allclose(np.asarray(y), np.asarray(y_dense), atol=1e-9 * float(jnp.max(jnp.abs(y_dense))))
    assert float(jnp.max(jnp.abs(y_jacobi - y_dense))) > 1e-3 * float(jnp.max(jnp.abs(y_dense)))


def block_diag_rect(blocks):
    N, a, b = blocks.shape
    out = jnp.zeros((N * a, N * b), blocks.dtype)
    for i in range(N):
        out = out.at[i * a:(i + 1) * a, i * b:(i + 1) * b].set(blocks[i])
    return out


_MARCHES = {}


def march(c, scheme, params, dt, n_steps):
    """(cells, largest single-step move μm) after n_steps of the scheme on all pairs; one
    compile per scheme and capacity (dt and n_steps are traced)."""
    key = (scheme, c.capacity)
    if key not in _MARCHES:
        pairs = all_pairs(c.capacity)

        @jax.jit
        def run(c, params, dt, n_steps):
            def body(_, st):
                c, big, ok = st
                r, n, move, _, conv = scheme.step(c, pairs, params, dt)
                return c.replace(r=r, n=n), jnp.maximum(big, jnp.max(move)), ok & conv
            return jax.lax.fori_loop(0, n_steps, body, (c, jnp.zeros((), c.r.dtype), jnp.asarray(True)))
        _MARCHES[key] = run
    c, big, ok = _MARCHES[key](c, params, jnp.asarray(dt, c.r.dtype), jnp.int32(n_steps))
    assert bool(ok)
    return c, float(big)


#: Cell A, near-horizontal with one end lifted (n_z = −0.04, 0.012 μm above rest: the cell
#: of the η0/η1 = 1e-7 run's failing step, docs/coupled.md), against a flat neighbour B.
LIFTED = ([[0, 0, 0.78], [0.3, 1.35, Z_REST]], [[1, 0, -0.04], [1, 0, 0]], [1.065, 2.0])


@pytest.mark.slow  # compiles the coupled colony step; the suite's time budget (run with -m slow)
def test_lifted_cell_the_failure_is_the_clipped_surface_mode_not_the_coupling():
    """η0/η1 = 1e-7, dt = 2 s.  Cell A's surface Hessian in (z, n_z) (S8–S11, by
    ``jax.hessian`` here) has a negative eigenvalue λ₋; `SemiImplicit` clips it to 0, so that
    mode is explicit, with amplification ≥ 1 + dt|λ₋|/m, m ≤ η0ℓ³/12 + η0ℓ (S15's vertical
    moments of (z, n_z)) — over 10³ here.  So SemiImplicit and `Coupled()` (the same per-cell
    terms) move a cell more than MAX_MOVE = 2R in a step; with |λ₋| kept in D
    (``surface="abs"``) the step is bounded, and matches a fine-dt reference."""
    params, dt = low_eta0(), 2.0
    c = cells_of(*LIFTED)

    def e_zn(zn):
        return surface_energy(c.r.at[0, 2].set(zn[0]), c.n.at[0, 2].set(zn[1]), c.l, params)[0]

    lam_min = float(jnp.linalg.eigvalsh(jax.hessian(e_zn)(jnp.stack([c.r[0, 2], c.n[0, 2]])))[0])
    l = float(c.l[0])
    m = float(params.eta0) * (l + l ** 3 / 12)
    assert 1 + dt * abs(lam_min) / m > 1e3 and lam_min < 0
    _, big = march(c, Coupled(), params, dt, 10)  # = SemiImplicit's step up to the (small) coupling
    assert big > 2 * R
    coarse, big = march(c, Coupled(surface="abs"), params, dt, 10)
    assert big < 0.1
    ref, _ = march(c, Coupled(surface="abs"), params, dt / 64, 640)
    assert float(jnp.max(jnp.abs(coarse.r - ref.r))) < 0.02  # μm, after 20 s


@pytest.mark.slow  # compiles the coupled colony step; the suite's time budget (run with -m slow)
def test_first_order_convergence_of_two_pushed_cells():
    """Two flat cells pushed together side by side (overlap 0.25 μm), η0/η1 = 1e-7: the
    error at t = 8 s against dt = 1/64 s falls as dt¹ (fitted slope of log error against
    log dt, dt = 2, 1, 0.5, 0.25 s, with the reference's own error subtracted as e ∝ dt)."""
    params = low_eta0()
    c = cells_of([[0, 0, Z_REST], [0.2, 1.35, Z_REST]], [[1, 0, 0], [1, 0.1, 0]], [2.0, 2.0])
    ref, _ = march(c, Coupled(cg_tol=1e-12), params, 1 / 64, 8 * 64)
    dts = np.array([2.0, 1.0, 0.5, 0.25])
    errs = []
    for dt in dts:
        out, big = march(c, Coupled(cg_tol=1e-12), params, dt, int(round(8 / dt)))
        errs.append(float(jnp.max(jnp.abs(out.r - ref.r))))
    slope = np.polyfit(np.log(dts - 1 / 64), np.log(errs), 1)[0]
    assert 0.8 < slope < 1.3, (errs, slope)


def test_unconverged_cg_is_a_failed_step_and_a_status_bit(rng):
    """max_iter = 1 on a coupled cluster cannot reach tol = 1e-12: ``failed``, and the
    colony step raises Status.SUBSTEPS (the host's StepTooLargeError)."""
    params = low_eta0()
    c = cluster(rng, 6)
    *_, k, ok = jax.jit(lambda c: Coupled(cg_tol=1e-12, max_iter=1).step(c, all_pairs(6), params, 2.0))(c)
    assert not bool(ok) and int(k) == 1
    out = simulate_dense(new_carry(c, h=2.0), params, 2.0, jax.random.PRNGKey(0), 1,
                         StepOptions(scheme=Coupled(cg_tol=1e-12, max_iter=1)))
    assert int(out.status) & Status.SUBSTEPS


@pytest.mark.slow  # compiles the coupled colony step; the suite's time budget (run with -m slow)
def test_jvp_through_the_solve(rng):
    """Forward mode through the while loop: d(Δr)/dt by jvp equals the central difference."""
    params = low_eta0()
    c = cluster(rng, 4)
    pairs = all_pairs(4)

    @jax.jit
    def f(dt):
        return Coupled(cg_tol=1e-13, max_iter=200).step(c, pairs, params, dt)[0]

    _, tangent = jax.jit(lambda dt: jax.jvp(f, (dt,), (1.0,)))(2.0)
    fd = (f(2.0 + 1e-5) - f(2.0 - 1e-5)) / 2e-5
    np.testing.assert_allclose(np.asarray(tangent), np.asarray(fd), atol=1e-5 * float(jnp.max(jnp.abs(fd))) + 1e-12)
