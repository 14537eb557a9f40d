"""Total energy S16: Hertz contacts S6, Newton's third law, autodiff vs finite differences.

Hertz law for a contact of overlap δ = 2R − d (S6): E = E0 R^{1/2} δ^{5/2}, and the
force magnitude |∂E/∂d| = (5/2) E0 R^{1/2} δ^{3/2}, along the line joining the
closest points (for parallel cells: joining the middles of the overlapping
stretches).  Each configuration below is built so that d is known by hand.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.physics.energy import generalized_forces, pair_energies, total_energy, torques
from biofilm_jax.params import default_params

from conftest import rtol_for

R = 0.8
HIGH = 5.0  # centre height far above the surface: pair terms only
X, Y, Z = np.eye(3)


def hertz(delta, E0):
    return E0 * math.sqrt(R) * delta**2.5, 2.5 * E0 * math.sqrt(R) * delta**1.5


def two_cells(ri, ni, li, rj, nj, lj, dtype):
    r = jnp.asarray([ri, rj], dtype)
    n = jnp.asarray([ni, nj], dtype)
    l = jnp.asarray([li, lj], dtype)
    return r, n, l, jnp.array([True, True])


d = 1.4  # centre-line distance in all Hertz cases: δ = 0.2 μm
HERTZ_CASES = {
    # crossed: i along x at the origin, j along y, d above it (closest points (0.3,0,·))
    "crossed": ([0, 0, HIGH], X, 1.0, [0.3, 0.2, HIGH + d], Y, 1.2, Z),
    # parallel side by side, partial overlap along x, separated by d in y
    "parallel": ([0, 0, HIGH], X, 2.0, [0.7, d, HIGH], X, 1.5, Y),
    "antiparallel": ([0, 0, HIGH], X, 2.0, [0.7, d, HIGH], -X, 1.5, Y),
    # end to end, collinear: gap d between the segment ends
    "end_to_end": ([0, 0, HIGH], X, 1.0, [0.5 + d + 0.75, 0, HIGH], X, 1.5, X),
    # end of j against the side of i (T shape)
    "t_shape": ([0, 0, HIGH], X, 2.0, [0.2, d + 0.6, HIGH], Y, 1.2, Y),
}


@pytest.mark.parametrize("case", sorted(HERTZ_CASES))
def test_two_cell_hertz(case, dtype):
    ri, ni, li, rj, nj, lj, direction = HERTZ_CASES[case]
    p = default_params("full3d", dtype=dtype)
    r, n, l, alive = two_cells(ri, ni, li, rj, nj, lj, dtype)
    E = total_energy(r, n, l, alive, p)
    assert E.dtype == dtype
    E_want, F_want = hertz(2 * R - d, float(p.E0))
    rt = rtol_for(dtype)
    assert float(E) == pytest.approx(E_want, rel=rt)
    F, G = generalized_forces(r, n, l, alive, p)
    # force on i points from j to i, along the known contact direction
    assert np.allclose(np.asarray(F[0]), -F_want * direction, rtol=rt, atol=rt * F_want)
    assert np.allclose(np.asarray(F[0] + F[1]), 0.0, atol=rt * F_want)


def test_parallel_torque_acts_at_middle_of_overlap(dtype):
    """Parallel, partial overlap x ∈ [−0.05, 1.0] on cell i (length 2 at the origin;
    j of length 1.5 centred at x = 0.7): the contact point is the middle,
    x = 0.475, so the torque on i is (0.475 x̂) × F_i."""
    ri, ni, li, rj, nj, lj, _ = HERTZ_CASES["parallel"]
    p = default_params("full3d", dtype=dtype)
    r, n, l, alive = two_cells(ri, ni, li, rj, nj, lj, dtype)
    F, G = generalized_forces(r, n, l, alive, p)
    tau = torques(n, G)
    want = np.cross(0.475 * X, np.asarray(F[0]))
    rt = rtol_for(dtype)
    assert np.allclose(np.asarray(tau[0]), want, rtol=rt, atol=rt * np.abs(want).max())


def random_cluster(rng, n_cells, dtype, near_surface=True):
    r = np.c_[rng.uniform(-1.5, 1.5, (n_cells, 2)),
              rng.uniform(0.55, 1.2, n_cells) if near_surface else HIGH + rng.uniform(-1, 1, n_cells)]
    n = rng.normal(size=(n_cells, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    l = rng.uniform(0.5, 2.5, n_cells)
    return (jnp.asarray(r, dtype), jnp.asarray(n, dtype), jnp.asarray(l, dtype),
            jnp.ones(n_cells, bool))


def test_newton_third_law_isolated_cluster(rng, dtype):
    """Pair energy is invariant under rigid translations and rotations of the whole
    cluster, so (away from the surface) Σ F_i = 0 and Σ (r_i × F_i + n_i × G_i) = 0."""
    p = default_params("full3d", dtype=dtype)
    for _ in range(3):
        r, n, l, alive = random_cluster(rng, 8, dtype, near_surface=False)
        F, G = generalized_forces(r, n, l, alive, p)
        scale = float(jnp.abs(F).max())
        assert scale > 0  # the cluster does overlap
        assert np.allclose(np.asarray(F.sum(0)), 0, atol=rtol_for(dtype) * scale * 10)
        L = jnp.cross(r, F) + torques(n, G)
        assert np.allclose(np.asarray(L.sum(0)), 0, atol=rtol_for(dtype) * scale * 50)


def fd_gradient(f, x, h=1e-6):
    x = np.asarray(x, float)
    g = np.zeros_like(x)
    for idx in np.ndindex(x.shape):
        e = np.zeros_like(x)
        e[idx] = h
        g[idx] = (f(x + e) - f(x - e)) / (2 * h)
    return g


def check_fd(r, n, l, alive, p):
    f_r = lambda rr: float(total_energy(jnp.asarray(rr), n, l, alive, p))  # noqa: E731
    f_n = lambda nn: float(total_energy(r, jnp.asarray(nn), l, alive, p))  # noqa: E731
    gr, gn = jax.grad(total_energy, argnums=(0, 1))(r, n, l, alive, p)
    for g, fd in ((gr, fd_gradient(f_r, r)), (gn, fd_gradient(f_n, n))):
        scale = max(1.0, np.abs(fd).max())
        assert np.allclose(np.asarray(g), fd, rtol=1e-6, atol=1e-6 * scale)
    gl = jax.grad(total_energy, argnums=2)(r, n, l, alive, p)
    f_l = lambda ll: float(total_energy(r, n, jnp.asarray(ll), alive, p))  # noqa: E731
    fd = fd_gradient(f_l, l)
    assert np.allclose(np.asarray(gl), fd, rtol=1e-6, atol=1e-6 * max(1.0, np.abs(fd).max()))


def test_gradients_match_finite_differences_random(rng):
    p = default_params("full3d", dtype=jnp.float64)
    for _ in range(4):
        check_fd(*random_cluster(rng, 6, jnp.float64), p)


DEGENERATE = {
    # (r_i, n_i, l_i, r_j, n_j, l_j) near the surface, overlapping
    "parallel": ([0, 0, 0.77], X, 2.0, [0.7, 1.3, 0.77], X, 1.5),
    "antiparallel": ([0, 0, 0.77], X, 2.0, [0.7, 1.3, 0.77], -X, 1.5),
    "end_to_end": ([0, 0, 0.77], X, 1.0, [2.3, 0, 0.77], X, 1.5),
    "touching_exactly": ([0, 0, 0.77], X, 1.0, [0, 1.6, 0.77], X, 1.0),
    "identical": ([0, 0, 0.77], X, 1.0, [0, 0, 0.77], X, 1.0),
    "zero_length": ([0, 0, 0.77], X, 0.0, [0.5, 1.0, 0.8], Y, 0.0),
    "point_on_side": ([0, 0, 0.77], X, 2.0, [0.3, 1.2, 0.77], Y, 0.0),
    "vertical_on_horizontal": ([0, 0, 0.77], X, 2.0, [0.2, 1.0, 1.5], Z, 1.5),
}


@pytest.mark.parametrize("case", sorted(DEGENERATE))
def test_gradients_match_finite_differences_degenerate(case):
    """Also at exactly parallel cells: the central difference of the min-distance
    is the mean of the two one-sided slopes, i.e. the midpoint rule of the seed."""
    p = default_params("full3d", dtype=jnp.float64)
    ri, ni, li, rj, nj, lj = DEGENERATE[case]
    check_fd(*two_cells(ri, ni, li, rj, nj, lj, jnp.float64), p)


def test_crossing_coplanar_cells_are_pushed_apart(dtype):
    """Two horizontal cells at the same height crossing at their centres: d = 0,
    no direction exists; the library pushes them apart along n_i × n_j (here ±z),
    with equal and opposite finite forces, instead of returning NaN or 0."""
    p = default_params("full3d", dtype=dtype)
    r, n, l, alive = two_cells([0, 0, 0.77], X, 1.0, [0, 0, 0.77], Y, 1.0, dtype)
    E = total_energy(r, n, l, alive, p)
    pairs = jnp.array([[0], [1]])
    F = -jax.grad(lambda rr: jnp.sum(pair_energies(rr, n, l, alive, p, pairs)))(r)
    assert np.isfinite(float(E)) and np.all(np.isfinite(np.asarray(F)))
    assert abs(float(F[0, 2])) > 1.0  # non-zero, along ±z = n_i × n_j
    assert float(F[0, 2]) == pytest.approx(-float(F[1, 2]), rel=rtol_for(dtype))
    assert np.allclose(np.asarray(F[:, :2]), 0, atol=1e-6)


def test_no_nan_anywhere(dtype, rng):
    """Value and gradient finite for random clusters and every degenerate pair."""
    p = default_params("full3d", dtype=dtype)
    configs = [random_cluster(rng, 7, dtype) for _ in range(3)]
    configs += [two_cells(*DEGENERATE[c], dtype) for c in DEGENERATE]
    configs.append(two_cells([0, 0, 0.77], X, 1.0, [0, 0, 0.77], Y, 1.0, dtype))
    for r, n, l, alive in configs:
        E = total_energy(r, n, l, alive, p)
        gr, gn, gl = jax.grad(total_energy, argnums=(0, 1, 2))(r, n, l, alive, p)
        for a in (E, gr, gn, gl):
            assert a.dtype == dtype
            assert np.all(np.isfinite(np.asarray(a)))


def test_dead_and_padded_pairs_are_masked(dtype):
    p = default_params("full3d", dtype=dtype)
    r, n, l, _ = two_cells([0, 0, HIGH], X, 1.0, [0.1, 0.5, HIGH], Y, 1.0, dtype)
    assert float(total_energy(r, n, l, jnp.array([True, False]), p)) == 0.0
    pairs = jnp.array([[0, 2, 0], [1, 0, 2]])  # one real pair, two padded with index N = 2
    e = pair_energies(r, n, l, jnp.array([True, True]), p, pairs)
    assert float(e[0]) > 0 and float(e[1]) == 0.0 and float(e[2]) == 0.0
