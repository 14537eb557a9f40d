"""Softest modes of a frame (`analysis.modes`) against independent oracles.

* The energy in coordinates written out in this file (centre shifts and the
  retraction n → (n + (a e_up + b e_side)/(ℓ/2))/|…|), its gradient by ``jax.grad``
  (exact: the envelope theorem) and its ``jax.hessian``, not the module's products.
  The dense matrix of the module's "ad" products equals that ``jax.hessian``; the
  "fd" products equal central differences of the oracle's gradient; and the Lanczos
  eigenvalues equal ``numpy.linalg.eigh`` of the module's own dense matrix.
* Two crossing cells (perpendicular, one above the other, closest points interior):
  the distance of two skew lines, d = |(r_j − r_i)·(n_i × n_j)|/|n_i × n_j|, does
  not change when the top cell slides along x, so the true ∂²E/∂x_j² = 0, while the
  autodiff Hessian of the simulator's energy (closest points under stop_gradient)
  gives V'(d)/d = −2.5 E0 R^{1/2} δ^{3/2}/d ("ad" is not the Hessian there).
* Ritz residual bound: for a Ritz pair (θ, y) with |Hy − θy| = ρ some eigenvalue lies
  within ρ of θ, so a converged Ritz value must match an eigenvalue to ρ.
* One flat cell at rest: its out-of-plane Hessian is diag(∂²E_s/∂z², b3 (2/ℓ)²) with
  ∂²E_s/∂z² = 3Eℓ and b3 the corrected S40 closed form (docs/stability.md), the tilt
  in units of the end displacement a = (ℓ/2)θ.
* A planted event: a cell shorter than ℓ_c (b3 < 0, docs/stability.md) is unstable to
  tilting on its own, the only negative direction of a frame of isolated cells, so the
  softest mode sits on it and its event ranks first.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.analysis import modes as Mo
from biofilm_jax.analysis.synthetic import cells
from biofilm_jax.models import stability as st
from biofilm_jax.params import default_params
from biofilm_jax.physics.energy import total_energy


@pytest.fixture(scope="module")
def p():
    return default_params("quasi3d", dtype=jnp.float64)


def packed_frame(R=0.8, seed=3):
    """12 cells in a compressed 4 × 3 block (overlaps ≈ 0.1 μm), a few tilted or turned."""
    rng = np.random.default_rng(seed)
    r, n, l = [], [], []
    for i in range(4):
        for j in range(3):
            th = 0.05 * rng.standard_normal()
            ph = 0.1 * rng.standard_normal()
            r.append([i * 3.3 + 0.1 * rng.standard_normal(), j * 1.5, R - 0.03 + 0.3 * abs(th)])
            n.append([np.cos(th) * np.cos(ph), np.cos(th) * np.sin(ph), np.sin(th)])
            l.append(1.6 + 0.4 * rng.random())
    return dict(cells(r, n, l, list(range(100, 112))), t=0.0)


def oracle_hessian(frame, params, dofs):
    """Dense Hessian of E(u) (coordinates of the module docstring, written out here)."""
    r0 = jnp.asarray(frame["r"], float)
    n0 = jnp.asarray(frame["n"], float)
    l = jnp.asarray(frame["l"], float)
    N = len(l)
    z = jnp.asarray([0.0, 0.0, 1.0])
    up = z - n0[:, 2:3] * n0
    up = up / jnp.linalg.norm(up, axis=1, keepdims=True)
    side = jnp.cross(n0, up)
    cols = {"all": [0, 1, 2, 3, 4], "out": [2, 3]}[dofs]

    def E(w):
        u = jnp.zeros((N, 5)).at[:, cols].set(w.reshape(N, len(cols)))
        n = n0 + (u[:, 3:4] * up + u[:, 4:5] * side) / (0.5 * l[:, None])
        n = n / jnp.linalg.norm(n, axis=1, keepdims=True)
        return total_energy(r0 + u[:, :3], n, l, jnp.ones(N, bool), params)

    w0 = jnp.zeros(N * len(cols))
    return np.asarray(jax.hessian(E)(w0)), jax.grad(E), w0


def project(H, N, d, dofs):
    """Restrict H to the complement of the x, y translations (for "all")."""
    if dofs != "all":
        return H
    Z = np.zeros((2, N, d))
    Z[0, :, 0] = Z[1, :, 1] = 1 / np.sqrt(N)
    Z = Z.reshape(2, -1)
    Q, _ = np.linalg.qr(np.concatenate([Z.T, np.eye(N * d)], 1))
    Q = Q[:, 2:N * d]
    return Q.T @ H @ Q


def test_lanczos_matches_dense_eigh(p):
    """Lanczos (32 steps ≥ the 24 live dofs: exact) gives the low end of numpy eigh of the
    dense matrix of the same products, on a 12-cell compressed block."""
    prob = Mo.frame_problem(packed_frame(), p, "out")
    w = np.linalg.eigvalsh(Mo.dense_hessian(prob, p))
    out = Mo.lanczos_lowest(prob, p, n_modes=4, n_iter=32)
    assert np.allclose(out["eigenvalues"], w[:4], rtol=1e-8, atol=1e-8 * np.abs(w).max())
    assert out["n_iter"] == 24 and np.all(out["residuals"] < 1e-8 * np.abs(w).max())


@pytest.mark.slow
@pytest.mark.parametrize("dofs", ["out", "all"])
def test_lanczos_and_dense_against_jax_hessian(p, dofs):
    """Lanczos run to the full dimension gives the oracle's spectrum (low end); the
    module's dense Hessian from HVPs equals the oracle's matrix; the translations are
    exact zero modes of the unprojected oracle (E is invariant under them)."""
    fr = packed_frame()
    N, d = 12, len(Mo.MODE_DOFS[dofs])
    H, _, _ = oracle_hessian(fr, p, dofs)
    if dofs == "all":
        t = np.zeros((N, d))
        t[:, 0] = 1.0
        assert np.abs(H @ t.reshape(-1)).max() < 1e-9 * np.abs(H).max()
    Hp = project(H, N, d, dofs)
    w = np.linalg.eigvalsh(Hp)
    prob = Mo.frame_problem(fr, p, dofs)
    out = Mo.lanczos_lowest(prob, p, n_modes=4, n_iter=32 if dofs == "out" else 64, method="ad")
    assert np.allclose(out["eigenvalues"], w[:4], rtol=1e-8, atol=1e-8 * np.abs(w).max())
    if dofs == "out":
        assert np.allclose(Mo.dense_hessian(prob, p, "ad"), H, rtol=1e-9, atol=1e-9 * np.abs(H).max())


@pytest.mark.slow
def test_hvp_against_finite_differences(p):
    """"fd" products = (∇E(εv) − ∇E(−εv))/2ε of the oracle's gradient at another step
    (ε = 1e-7 μm against the module's 1e-6 μm per max|v|): both O(ε²) accurate."""
    fr = packed_frame()
    _, grad, w0 = oracle_hessian(fr, p, "out")
    prob = Mo.frame_problem(fr, p, "out")
    C = prob["mask"].shape[0]
    v = np.zeros((C, 2))
    v[:12] = np.random.default_rng(0).standard_normal((12, 2))
    Hv = Mo.hessian_vector_product(prob, p, v, "fd")[:12].reshape(-1)
    eps = 1e-7
    fd = (np.asarray(grad(w0 + eps * v[:12].reshape(-1))) - np.asarray(grad(w0 - eps * v[:12].reshape(-1)))) / (2 * eps)
    assert np.allclose(Hv, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def test_crossing_cells_fd_is_the_hessian_and_ad_is_not(p):
    """Two perpendicular cells, the top one 1.5 μm above (δ = 2R − 1.5 = 0.1 μm): sliding
    the top one along x leaves E unchanged, so H_xx = 0 ("fd"); "ad" gives V'(d)/d."""
    z0 = float(p.R - p.delta0)
    d = 1.5
    fr = dict(cells([[0.0, 0.0, z0], [0.0, 0.0, z0 + d]], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                    [3.0, 3.0]), t=0.0)
    prob = Mo.frame_problem(fr, p, "all")
    C = prob["mask"].shape[0]
    v = np.zeros((C, 5))
    v[1, 0] = 1.0  # top cell along x (the x translation of the pair is projected: half of it)
    R, E0 = float(p.R), float(p.E0)
    delta = 2 * R - d
    stiff = 2.5 * E0 * np.sqrt(R) * delta**1.5 / d
    fd = Mo.hessian_vector_product(prob, p, v, "fd")
    ad = Mo.hessian_vector_product(prob, p, v, "ad")
    # the x rows (the top cell's x couples to the bottom cell's tilt, truly: not tested)
    assert np.abs(fd[:2, 0]).max() < 1e-6 * stiff
    # ad: H_jj = V'(d)/d = −stiff, H_ij = +stiff; v minus its projection is (−½, ½)
    assert ad[1, 0] == pytest.approx(-stiff, rel=1e-6)


@pytest.mark.slow
def test_truncated_lanczos_obeys_the_residual_bound(p):
    """With fewer steps than dofs, each returned Ritz value lies within its residual of
    an eigenvalue of the dense matrix (and the softest is converged to 1e-6 relative)."""
    fr = packed_frame()
    prob = Mo.frame_problem(fr, p, "all")
    w = np.linalg.eigvalsh(project(Mo.dense_hessian(prob, p, "ad"), 12, 5, "all"))
    out = Mo.lanczos_lowest(prob, p, n_modes=3, n_iter=40, method="ad")
    for lam, res in zip(out["eigenvalues"], out["residuals"]):
        assert np.min(np.abs(w - lam)) <= res * (1 + 1e-6) + 1e-9 * np.abs(w).max()
    assert out["eigenvalues"][0] == pytest.approx(w[0], rel=1e-6)


def test_one_flat_cell_at_rest(p):
    """Out-of-plane eigenvalues of one cell at z0 = R − δ0: 3Eℓ and b3(2/ℓ)² (S13, S40)."""
    l = 2.0
    z0 = float(p.R - p.delta0)
    fr = dict(cells([[0.0, 0.0, z0]], [[1.0, 0.0, 0.0]], [l], [7]), t=0.0)
    out = Mo.softest_modes(fr, p, dofs="out", n_modes=2, n_iter=32)
    R, E, S0 = (float(x) for x in (p.R, p.E_surface, p.Sigma0))
    expect = sorted([3 * E * l, float(st.b3_S40(l, R, E, S0)) * (2 / l) ** 2])
    assert np.allclose(out["eigenvalues"], expect, rtol=1e-6)


def test_planted_event_ranks_first(p):
    """Eight isolated flat cells at rest, one of them shorter than ℓ_c (b3 < 0): the softest
    mode is its tilt, so its event (t_r = 30 s; frame 0 is 30 s before) has rank 1."""
    z0 = float(p.R - p.delta0)
    ls = [2.0] * 8
    ls[5] = 0.4
    R, E, S0 = (float(x) for x in (p.R, p.E_surface, p.Sigma0))
    assert float(st.b3_S40(0.4, R, E, S0)) < 0 < float(st.b3_S40(2.0, R, E, S0))
    r = [[6.0 * i, 0.0, z0] for i in range(8)]
    n = [[1.0, 0.0, 0.0]] * 8
    frames = [dict(cells(r, n, ls, list(range(20, 28))), t=t) for t in (0.0, 30.0)]
    events = {"id": np.array([25]), "t_r": np.array([30.0]), "t_cross": np.array([60.0])}
    rk = Mo.event_mode_ranks(frames, events, p, lag_s=30.0, dofs="out", n_modes=1, n_iter=32)
    assert rk["k"].tolist() == [0] and rk["rank_mode1"].tolist() == [1.0]
    assert rk["lam"][0, 0] < 0 and rk["n_cand"].tolist() == [8]
    s = Mo.rank_summary(rk)
    assert s["mode1"]["frac_top"] == 1.0 and s["mode1"]["mean_pct"] == pytest.approx(0.5 / 8)


def test_rank_summary_of_random_ranks_is_null():
    """Uniform percentiles: mean ½ within 3σ = 3/√(12E), top-10 % fraction ≈ 0.1."""
    rng = np.random.default_rng(5)
    E = 4000
    pct = rng.random(E)
    rk = {"id": np.arange(E), "k": np.zeros(E)}
    for key in Mo.RANKINGS:
        rk[f"pct_{key}"] = pct
    s = Mo.rank_summary(rk)
    assert abs(s["modes"]["z"]) < 3 and abs(s["modes"]["frac_top"] - 0.1) < 0.02
    assert s["modes"]["p_top"] > 0.01
