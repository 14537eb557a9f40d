"""The compressed line of cells (seed S18–S22, Supp. Fig. 3) against independent oracles.

Oracles, none computed by `biofilm_jax.models.stability.line`:
* finite differences of the gradient of the line's energy (the Hessian);
* Hertz's law S6 for one end-to-end contact, F = (5/2)E0R^{1/2}δ^{3/2} (the overlap),
  and S13 (the rest height), both closed forms;
* the single-cell limit: one cell between the pistons loses (ℓ/2)(1 − cos θ) of
  extent at each end, U_p = F(ℓ cos θ + 2R), so ∂²(E_s + U_p)/∂θ² = b3 − Fℓ and
  F_c = b3/ℓ, with b3 the corrected S40 closed form (docs/stability.md);
* the hinge model, derived here by hand.  Facing ends of cells i and i+1 sit at
  P = r_i + (ℓ/2)n_i, Q = r_{i+1} − (ℓ/2)n_{i+1}; to second order in (h, θ) (x fixed)
  Q − P = (D + (ℓ/4)(θ_i² + θ_{i+1}²), w_i), w_i = h_{i+1} − h_i − (ℓ/2)(θ_i + θ_{i+1}),
  so d = |Q − P| = D + (ℓ/4)(θ_i² + θ_{i+1}²) + w_i²/(2D), and since the contact
  carries F (−V'(D) = F) and d − D is already second order, the contact adds
  −F[(ℓ/4)(θ_i² + θ_{i+1}²) + w_i²/(2D)]; the pistons add −(ℓ/4)Fθ² to each end cell;
  the surface adds (3Eℓ h² + b3 θ²)/2 per cell (S12–S13, S40).  In the scaled tilt
  u = (ℓ/2)θ this is the matrix `hinge` below; its F_c solved with D(F) from S6;
* its two limits in closed form: translations forbidden, K_θθ = (b3 − Fℓ)I −
  (Fℓ²/4D)SᵀS with SᵀS (the sum operator) of largest eigenvalue 2 + 2cos(π/M) ⇒
  F_c = b3/(ℓ + (ℓ²/D)cos²(π/2M)) (→ S22's λ2/c2 as M → ∞); rotations forbidden,
  K_hh = 3EℓI − (F/D)DᵀD (Neumann difference operator, largest eigenvalue
  2 + 2cos(π/M), alternating eigenvector) ⇒ F_c = 3EℓD/(4cos²(π/2M)), mode number M;
* the lattice S18 rod: Dirichlet Laplacian of eigenvalues 4sin²(πk/2(M+1)) ⇒
  F_c = (4κ/a²)sin²(π/2(M+1)).
"""

import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

from biofilm_jax.models import stability as st
from biofilm_jax.models.stability import line as L
from biofilm_jax.params import default_params

ELL = 2.0


@pytest.fixture(scope="module")
def p():
    return default_params("quasi3d", dtype=jnp.float64)


def consts(p, l=ELL):
    R, E, E0, S0 = (float(x) for x in (p.R, p.E_surface, p.E0, p.Sigma0))
    return dict(R=R, E=E, E0=E0, b3=float(st.b3_S40(l, R, E, S0)), kz=3.0 * E * l)


def hertz_D(F, c):
    return 2 * c["R"] - (2 * F / (5 * c["E0"] * math.sqrt(c["R"]))) ** (2 / 3)


def hinge(M, F, c, l=ELL, fields="zt"):
    """The hinge model's Hessian in (h, u = (ℓ/2)θ), cell-major (module docstring)."""
    D = hertz_D(F, c)
    K = np.zeros((2 * M, 2 * M))
    s = 2.0 / l  # θ = s u
    for i in range(M):
        K[2 * i, 2 * i] += c["kz"]
        K[2 * i + 1, 2 * i + 1] += (c["b3"] - F * l) * s * s
    for i in range(M - 1):  # w_i = h_{i+1} − h_i − (ℓ/2) s (u_i + u_{i+1}) = Δh − (u_i + u_{i+1})
        g = np.zeros(2 * M)
        g[2 * (i + 1)], g[2 * i] = 1.0, -1.0
        g[2 * i + 1] -= 1.0
        g[2 * (i + 1) + 1] -= 1.0
        K -= (F / D) * np.outer(g, g)
    # E = ½ vᵀKv: every cell has two ends (contacts or pistons), each −(ℓ/4)Fθ², hence the
    # −Fℓ on the θθ diagonal above; each contact's −F w²/(2D) gives −(F/D) g gᵀ
    keep = [2 * i + "zt".index(f) for i in range(M) for f in fields]
    return K[np.ix_(keep, keep)]


def hinge_Fc(M, c, fields="zt"):
    lam = lambda F: np.linalg.eigvalsh(hinge(M, F, c, fields=fields))[0]  # noqa: E731
    hi = 50.0
    while lam(hi) > 0:
        hi *= 1.5
    return brentq(lam, 1e-3, hi, rtol=1e-13), np.linalg.eigh(hinge(M, brentq(lam, 1e-3, hi, rtol=1e-13) * (1 + 1e-9), c, fields=fields))[1][:, 0]


def test_equilibrium_is_stationary_with_hertz_overlap(p):
    """At the built equilibrium |∇E| vanishes, the overlap is Hertz's S6 and z = R − δ0 (S13)."""
    F, M = 60.0, 4
    q = L.line_equilibrium(M, ELL, p, F)
    _, res = L.line_hessian(q, ELL, p, F, M)
    assert res < 1e-9
    c = consts(p)
    a = np.diff(np.asarray(q)[:M, 0])
    assert np.allclose(ELL + 2 * c["R"] - a, 2 * c["R"] - hertz_D(F, c), rtol=1e-9)
    assert np.allclose(np.asarray(q)[:M, 2], c["R"] - float(p.delta0), rtol=1e-9)


def test_hessian_against_finite_differences_of_the_gradient(p):
    """H = ∂(∇E)/∂q: central differences of jax.grad of the energy, step 1e-5 μm (error ~h²)."""
    F, M = 80.0, 3
    q = L.line_equilibrium(M, ELL, p, F) + 1e-3 * jnp.asarray(np.random.default_rng(1).standard_normal((8, 5)))
    H, _ = L.line_hessian(q, ELL, p, F, M)
    h = 1e-5
    fd = np.zeros((5 * M, 5 * M))
    for k in range(5 * M):
        e = jnp.zeros_like(q).at[k // 5, k % 5].set(h)
        gp, _ = L.line_derivatives(q + e, ELL, p, F, M)
        gm, _ = L.line_derivatives(q - e, ELL, p, F, M)
        fd[:, k] = (gp - gm).reshape(-1) / (2 * h)
    assert np.allclose(H, fd, rtol=1e-5, atol=1e-5 * np.abs(H).max())


def test_blocks_decouple_by_symmetry(p):
    """x ↔ (z, θ): d depends on w² only (w = 0 at rest) and E_s not on x; (y, φ) ↔ (z, θ):
    the mirror y → −y.  So those mixed blocks of H vanish (to round-off)."""
    M = 4
    q = L.line_equilibrium(M, ELL, p, 90.0)
    H, _ = L.line_hessian(q, ELL, p, 90.0, M)
    idx = lambda f: [5 * i + L.LINE_FIELDS.index(c) for i in range(M) for c in f]  # noqa: E731
    scale = np.abs(H).max()
    assert np.abs(H[np.ix_(idx("x"), idx("zt"))]).max() < 1e-9 * scale
    assert np.abs(H[np.ix_(idx("yp"), idx("xzt"))]).max() < 1e-9 * scale


def test_single_cell_limit_is_b3_over_l(p):
    """M = 1: F_c = b3/ℓ (module docstring), b3 from the corrected S40 closed form."""
    c = consts(p)
    out = L.critical_force(1, ELL, p, "zt")
    assert out["F_c"] == pytest.approx(c["b3"] / ELL, rel=1e-6)
    assert L.critical_force(1, ELL, p, "z")["F_c"] is None  # no contact: nothing pushes h


@pytest.mark.parametrize("M", [2, 5, 8])
def test_critical_force_and_mode_against_the_hinge_model(p, M):
    """F_c of (z, θ), of θ only and of z only against the hand-derived hinge model; the
    critical modes agree too (up to sign)."""
    c = consts(p)
    for block, fields in (("zt", "zt"), ("t", "t"), ("z", "z")):
        out = L.critical_force(M, ELL, p, block)
        Fc, v = hinge_Fc(M, c, fields)
        assert out["F_c"] == pytest.approx(Fc, rel=1e-6), block
        mine = np.asarray(out["mode"]).reshape(-1)
        assert abs(mine @ v) / np.linalg.norm(mine) == pytest.approx(1.0, abs=1e-5), block


def test_translations_forbidden_limit(p):
    """θ only: F_c = b3/(ℓ + (ℓ²/D)cos²(π/2M)), the longest mode (mode number 1, a half
    sine: participation ratio 2/3 exactly for M ≥ 3); → λ2/c2 of S22 (continuum)."""
    c = consts(p)
    for M in (3, 8):
        cc = math.cos(math.pi / (2 * M)) ** 2
        Fc = brentq(lambda F: F - c["b3"] / (ELL + ELL**2 * cc / hertz_D(F, c)), 1.0, 300.0, rtol=1e-14)
        out = L.critical_force(M, ELL, p, "t")
        assert out["F_c"] == pytest.approx(Fc, rel=1e-7)
        assert L.mode_number(out["mode"], "t")[0] == 1
        assert L.participation_ratio(out["mode"]) == pytest.approx(2 / 3, rel=1e-6)
    cont = brentq(lambda F: F - c["b3"] / (ELL + ELL**2 / hertz_D(F, c)), 1.0, 300.0, rtol=1e-14)
    assert L.closed_thresholds(8, ELL, p)["continuum"] == pytest.approx(cont, rel=1e-9)
    assert cont < out["F_c"] < c["b3"] / ELL


def test_rotations_forbidden_limit_is_the_highest_mode(p):
    """z only: F_c = 3EℓD/(4cos²(π/2M)) and the critical mode alternates (mode number M)."""
    c = consts(p)
    M = 6
    cc = math.cos(math.pi / (2 * M)) ** 2
    Fc = brentq(lambda F: F - c["kz"] * hertz_D(F, c) / (4 * cc), 1.0, 1000.0, rtol=1e-14)
    out = L.critical_force(M, ELL, p, "z")
    assert out["F_c"] == pytest.approx(Fc, rel=1e-7)
    assert L.mode_number(out["mode"], "z") == (M, "z")


def test_in_plane_block_unstable_at_any_load(p):
    """(y, φ) has no surface term (E_s depends on z and n_z only), so it is the hinge model
    with kz = b3 = 0: −F(...) ≤ 0 with a negative eigenvalue for every F > 0 ⇒ F_c = 0."""
    M, F = 4, 5.0
    q = L.line_equilibrium(M, ELL, p, F)
    H, _ = L.line_hessian(q, ELL, p, F, M)
    c = dict(consts(p), kz=0.0, b3=0.0)
    ref = hinge(M, F, c)  # (h, u) ↔ (y, u_φ): the same geometry turned into the plane
    lam, _ = L.block_lowest(H, M, "yp")
    # y translation projected out of the block; the hinge matrix has it as a zero mode
    w = np.linalg.eigvalsh(ref)
    assert lam == pytest.approx(w[0], rel=1e-6) and lam < 0
    assert L.critical_force(M, ELL, p, "yp")["F_c"] == 0.0


def test_euler_rod_closed_form():
    """The lattice S18 rod: F_c = (4κ/a²)sin²(π/2(M+1)) → κπ²/L², mode number 1."""
    for M in (4, 16):
        out = L.euler_critical_force(M, 3.0, 1.5)
        assert out["F_c"] == pytest.approx(4 * 3.0 / 1.5**2 * math.sin(math.pi / (2 * (M + 1))) ** 2, rel=1e-9)
        assert out["mode_number"] == 1
    assert L.euler_closed(400, 3.0, 1.5) * (401 * 1.5) ** 2 / 3.0 == pytest.approx(math.pi**2, rel=1e-4)


def test_participation_ratio_and_mode_number_on_known_vectors():
    """One cell: PR = 1/M; uniform: 1; sin(π(i+½)/M): Σsin² = M/2, Σsin⁴ = 3M/8 ⇒ 2/3;
    (−1)^i: mode number M; a half sine: 1."""
    M = 10
    one = np.zeros((M, 2))
    one[3, 1] = 1.0
    assert L.participation_ratio(one) == pytest.approx(1 / M)
    assert L.participation_ratio(np.ones((M, 1))) == pytest.approx(1.0)
    s = np.sin(np.pi * (np.arange(M) + 0.5) / M)[:, None]
    assert L.participation_ratio(s) == pytest.approx(2 / 3)
    assert L.mode_number(s, "t") == (1, "t")
    assert L.mode_number(((-1.0) ** np.arange(M))[:, None], "z") == (M, "z")
