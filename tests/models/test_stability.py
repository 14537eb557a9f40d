"""Single-cell stability analysis (seed S27–S42) against independent oracles.

Oracles (none shares code with `biofilm_jax.models.stability`):
* five-point finite differences of the same energy functions (no autodiff);
* the antiderivative form of the surface integrals: for δ(s) = m − s t
  (m = R − z, t = sin θ > 0) over the contact set,
      full contact (m ≥ ℓt/2):  ∫δ^k ds = (d₁^{k+1} − d₂^{k+1}) / ((k+1) t),  L = ℓ,
      end lifted  (|m| < ℓt/2): ∫δ^k ds = d₁^{k+1} / ((k+1) t),             L = d₁/t,
  d₁,₂ = m ± ℓt/2, put into S8–S11 and differentiated with sympy (as in
  test_surface.py), with scipy root finders / maximisers;
* a sympy expansion of S9–S11 and of the piston contacts S28/S30 (module
  docstring of `stability` gives the same result by hand):
      b3 = Eℓ³/4 + 6Eℓδ0² − (2/3)(3π − 1)Σ0Rℓ,  ∂²E_s/∂z² = 3Eℓ,
      H_w = diag((ℓ + πc)/R, ℓ(ℓ² + 3πcℓ + 24Rc)/(12R)),  c = cap arc radius;
* dimensional analysis (a change of length unit) and limits (Σ0 → 0);
* the simulator's own dynamics (`sim.integrate.euler_step`) under the loads.

The command line (`biofilm-jax stability`) is tested in tests/cli/test_stability.py.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.models import stability as st
from biofilm_jax.params import default_params, delta0_from_sigma0, sigma0_from_delta0
from biofilm_jax.physics.energy import total_energy

PI = math.pi


def params_for(delta0_over_R=0.04, R=0.8, E_surface=None, mode="full3d"):
    p = default_params(mode, dtype=jnp.float64)
    E = float(p.E_surface) if E_surface is None else E_surface
    return p.replace(R=jnp.asarray(R), E_surface=jnp.asarray(E),
                     Sigma0=jnp.asarray(sigma0_from_delta0(delta0_over_R * R, R, E)))


def fd2(f, x0, h):
    """Five-point second derivative, error h⁴ f⁽⁶⁾/90."""
    return (-f(x0 + 2 * h) + 16 * f(x0 + h) - 30 * f(x0) + 16 * f(x0 - h) - f(x0 - 2 * h)) / (12 * h * h)


def fd_mixed(f, x0, y0, hx, hy):
    """Fourth-order mixed derivative ∂²f/∂x∂y (two-level Richardson of the 4-point rule)."""
    def c(h1, h2):
        return (f(x0 + h1, y0 + h2) - f(x0 + h1, y0 - h2) - f(x0 - h1, y0 + h2)
                + f(x0 - h1, y0 - h2)) / (4 * h1 * h2)
    return (4 * c(hx, hy) - c(2 * hx, 2 * hy)) / 3


# numerics shared by several tests: one compiled batch (threshold_table's chunks)
LENGTHS = [0.5, 1.0, 1.5, 2.0, 2.6]


@pytest.fixture(scope="module")
def table():
    return st.threshold_table(LENGTHS, params_for())


_num = jax.jit(lambda l, p: (st.piston_thresholds(l, p), st.b3(l, p)))


# ---------------------------------------------------------------------------
# rest state, energy, mobility
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("d, R, E", [(0.04, 0.8, None), (0.01, 0.5, 900.0), (0.1, 1.3, 120.0)])
def test_rest_state_is_S13_and_energy_is_the_simulators(d, R, E):
    """S13 is the exact minimiser of E ℓ m² − Σ0 R^{1/2} ℓ m^{1/2} (θ = 0):
    2Eℓm = Σ0R^{1/2}ℓ/(2m^{1/2}) ⇒ m^{3/2} = Σ0R^{1/2}/(4E) ⇔ S13."""
    p = params_for(d, R, E)
    z0 = float(st.rest_height(1.3, p))
    want = float(delta0_from_sigma0(p.Sigma0, p.R, p.E_surface))
    assert R - z0 == pytest.approx(want, rel=1e-12)
    assert want == pytest.approx(d * R, rel=1e-12)
    # the one-cell energy used here is the simulator's total energy
    r, n, l1 = st.cell_state(0.77, 0.02, 1.3)
    assert float(st.surface_energy_zt(0.77, 0.02, 1.3, p)) == pytest.approx(
        float(total_energy(r, n, l1, jnp.ones(1, bool), p)), rel=1e-14)


def test_mobility_is_S33_S34():
    """At θ = 0 the segment velocities of ż and θ̇ are vertical: only η0 acts,
    ∫η0 ds = η0ℓ and ∫η0 s² ds = η0ℓ³/12 (S15 → S33, S34)."""
    p = params_for()
    for l in (0.7, 2.0):
        m = np.asarray(st.mobility_zt(l, p))
        eta0 = float(p.eta0)
        np.testing.assert_allclose(m, [1 / (eta0 * l), 12 / (eta0 * l**3)], rtol=1e-12)


# ---------------------------------------------------------------------------
# piston model: Hessians vs finite differences, S35's decoupling, choices
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("l", [0.8, 1.0, 2.6])
@pytest.mark.parametrize("d", [0.01, 0.04])
def test_hessians_match_finite_differences(l, d):
    """p_t = H_s,θθ/H_w,θθ and b3 = H_s,θθ from jax.hessian agree with five-point
    differences of the same energy (evaluated, not differentiated) to 1e-6.
    Steps stay inside full contact (2h < θ_l), where E_s is analytic."""
    p = params_for(d)
    th, b = _num(l, p)
    z0 = float(th["z0"])
    R = float(p.R)
    delta0 = R - z0
    th_l = math.asin(2 * delta0 / l)
    es = jax.jit(lambda z, t: st.surface_energy_zt(z, t, l, p))
    w = jax.jit(lambda z, t: st.piston_work(*[a[0] for a in st.cell_state(z, t, l)[:2]], l, p,
                                            1.0, z0))
    E = lambda z, t: float(es(z, t))  # noqa: E731
    W = lambda z, t: float(w(z, t))  # noqa: E731
    ht, hz = th_l / 64, delta0 / 64  # error ~ (h/θ_l)⁴ from the √δ branch point at lift-off
    Hs_tt = fd2(lambda t: E(z0, t), 0.0, ht)
    Hs_zz = fd2(lambda z: E(z, 0.0), z0, hz)
    Hw_tt = fd2(lambda t: W(z0, t), 0.0, 0.05)
    Hw_zz = fd2(lambda z: W(z, 0.0), z0, 0.02)
    assert float(b) == pytest.approx(Hs_tt, rel=1e-6)
    assert float(th["H_s"][1, 1]) == pytest.approx(Hs_tt, rel=1e-6)
    assert float(th["H_s"][0, 0]) == pytest.approx(Hs_zz, rel=1e-6)
    assert float(th["p_t"]) == pytest.approx(Hs_tt / Hw_tt, rel=1e-6)
    assert float(th["p_z"]) == pytest.approx(Hs_zz / Hw_zz, rel=1e-6)
    # S35: the z–θ cross terms vanish (symmetry s → −s), here and by differences
    scale_s = math.sqrt(abs(Hs_tt * Hs_zz))
    scale_w = math.sqrt(Hw_tt * Hw_zz)
    assert abs(float(th["H_s"][0, 1])) < 1e-12 * scale_s
    assert abs(float(th["H_w"][0, 1])) < 1e-12 * scale_w
    assert abs(fd_mixed(E, z0, 0.0, hz, ht)) < 1e-7 * scale_s
    assert abs(fd_mixed(W, z0, 0.0, 0.02, 0.05)) < 1e-7 * scale_w


def test_stiffness_matrix_eigenvalues_cross_zero_at_thresholds():
    """D(p) of S35 = −M(H_s − pH_w): its tilt eigenvalue is −12/(η0ℓ³)·(b3 − pH_w,θθ),
    zero at p_t, negative below, positive above; the vertical one stays negative."""
    p = params_for()
    l = 1.5
    th, b = _num(l, p)
    pt = float(th["p_t"])
    eta0 = float(p.eta0)
    for f in (0.0, 0.5, 1.0, 1.5):
        lam = np.asarray(st.stiffness_eigenvalues(f * pt, l, p))
        tilt = -12 / (eta0 * l**3) * (float(b) - f * pt * float(th["H_w"][1, 1]))
        vert = -1 / (eta0 * l) * (float(th["H_s"][0, 0]) - f * pt * float(th["H_w"][0, 0]))
        np.testing.assert_allclose(np.sort([tilt, vert]), lam, rtol=1e-9, atol=1e-9 * abs(vert))
    D = np.asarray(st.stiffness_matrix(pt, l, p))
    assert abs(np.linalg.det(D)) < 1e-9 * abs(D[0, 0] * D[1, 1] + 1.0)


@pytest.mark.parametrize("l", [0.9, 2.2])
def test_piston_choices_that_must_not_matter(l):
    """The contact law (S28/S30 vs the exact distance to the finite segment) and the
    quadrature (8 vs 48 nodes: the Hessian integrands are polynomial in s and
    trigonometric in φ) change W_p only at O(θ³): identical thresholds."""
    p = params_for()
    ref = st.piston_thresholds(l, p)
    for kw in ({"contact": "segment"}, {"n_quad": 8}, {"n_quad": 48, "contact": "segment"}):
        alt = st.piston_thresholds(l, p, **kw)
        np.testing.assert_allclose(np.asarray(alt["H_w"]), np.asarray(ref["H_w"]), rtol=1e-12,
                                   atol=1e-14)
        assert float(alt["p_t"]) == pytest.approx(float(ref["p_t"]), rel=1e-12)
        assert float(alt["p_z"]) == pytest.approx(float(ref["p_z"]), rel=1e-12)
    # tilting the other way is the same (θ → −θ symmetry)
    z0 = float(ref["z0"])
    e = lambda t: float(st.piston_energy(z0, t, l, p, 10.0, z0))  # noqa: E731
    assert e(0.01) == pytest.approx(e(-0.01), rel=1e-13)


def test_perimeter_element_selects_S36_denominator():
    """With cap arc element c dφ, H_w,θθ = ℓ(ℓ² + 3πcℓ + 24Rc)/(12R) (sympy oracle below):
    c = R gives S36's ℓ² + 3πℓR + 24R²; the piston-centre circle c = 2R would give
    ℓ² + 6πℓR + 48R².  Both are computed; only c = R reproduces S36."""
    p = params_for()
    R = float(p.R)
    for l in (0.8, 2.0):
        for c in (R, 2 * R):
            h = st.piston_hessians(l, p, arc_radius=c)
            assert float(h["H_w"][1, 1]) == pytest.approx(
                l * (l * l + 3 * PI * c * l + 24 * R * c) / (12 * R), rel=1e-12)
            assert float(h["H_w"][0, 0]) == pytest.approx((l + PI * c) / R, rel=1e-12)


def test_in_plane_translation_of_rigid_pistons():
    """Translating the cell by ε along its axis makes the flank pistons of both caps
    advance by ε²cos²φ/(4R): W_p = pR∫dφ 2ε²cos²φ/(4R) = πpε²/4, ∂²E_cp/∂x² = −πp/2
    (the side pistons of S30 do not move).  Outside S35's (z, θ) plane."""
    p = params_for()
    l, pr = 1.5, 20.0
    z0 = float(st.rest_height(l, p))
    n = jnp.asarray([1.0, 0.0, 0.0])
    w = jax.jit(lambda x: st.piston_work(jnp.stack([x, 0.0 * x, z0 + 0.0 * x]), n, l, p, pr, z0))
    assert fd2(lambda x: float(w(x)), 0.0, 1e-3) == pytest.approx(PI * pr / 2, rel=1e-6)


# ---------------------------------------------------------------------------
# closed forms
# ---------------------------------------------------------------------------
def test_sympy_expansion_of_the_model_gives_the_corrected_forms():
    """Expand S9–S11 (full contact) and the piston contacts S28/S30 symbolically to
    second order about the rest state; the coefficients must equal the corrected
    S40/S36 and the jax.hessian numbers."""
    sp = pytest.importorskip("sympy")
    s, eps, T, Z, phi = sp.symbols("s epsilon T Z phi", real=True)
    R, l, E, S, d = sp.symbols("R ell E Sigma0 delta0", positive=True)
    m = d - eps * Z
    delta = m - s * sp.sin(eps * T)
    c2, s2 = sp.cos(eps * T) ** 2, sp.sin(eps * T) ** 2
    integrand = (E * sp.sqrt(R) * (c2 * delta**2 / sp.sqrt(R) + sp.Rational(4, 3) * s2
                                   * delta ** sp.Rational(3, 2))
                 - S * (sp.sqrt(R) * c2 * sp.sqrt(delta) + sp.pi * R * s2))
    ser = sp.expand(sp.series(integrand, eps, 0, 3).removeO())
    Es = sp.integrate(ser, (s, -l / 2, l / 2))
    e2 = sp.expand(sp.diff(Es, eps, 2).subs(eps, 0) / 2)
    b3_sym = 2 * e2.coeff(T, 2)
    Hzz_sym = 2 * e2.coeff(Z, 2)
    assert sp.simplify(e2.coeff(T, 1).coeff(Z, 1)) == 0  # S35: no z–θ term
    S13 = 4 * E * d ** sp.Rational(3, 2) / sp.sqrt(R)
    assert sp.simplify(Hzz_sym.subs(S, S13) - 3 * E * l) == 0
    corrected = E * l**3 / 4 + 6 * E * l * d**2 - sp.Rational(2, 3) * (3 * sp.pi - 1) * S * R * l
    assert sp.simplify((b3_sym - corrected).subs(S, S13)) == 0

    # pistons: Δ to second order from |d| = 2R (caps, S28) and S30 (sides)
    dl, a1, a2 = sp.symbols("Delta a1 a2")
    n = sp.Matrix([sp.cos(eps * T), 0, sp.sin(eps * T)])
    h = -eps * Z

    def advance(eq):
        e = sp.expand(sp.series(eq.subs(dl, eps * a1 + eps**2 * a2), eps, 0, 3).removeO())
        s1 = (sp.solve(e.coeff(eps, 1), a1) or [0])[0]
        return eps * s1 + eps**2 * sp.solve(e.coeff(eps, 2).subs(a1, s1), a2)[0]

    P = sp.Matrix([s, 2 * R - dl, h])
    side = advance(P.dot(P) - P.dot(n) ** 2 - 4 * R**2)
    mh = sp.Matrix([sp.sin(phi), sp.cos(phi), 0])
    Pp = sp.Matrix([l / 2, 0, h]) + (2 * R - dl) * mh - (l / 2) * n
    Pm = sp.Matrix([-l / 2, 0, h]) - (2 * R - dl) * mh + (l / 2) * n
    W = (2 * sp.integrate(side, (s, -l / 2, l / 2))
         + R * sp.integrate(advance(Pp.dot(Pp) - 4 * R**2) + advance(Pm.dot(Pm) - 4 * R**2),
                            (phi, 0, sp.pi)))
    w2 = sp.expand(sp.diff(W, eps, 2).subs(eps, 0) / 2)
    Hw_tt, Hw_zz = 2 * w2.coeff(T, 2), 2 * w2.coeff(Z, 2)
    assert sp.simplify(w2.coeff(T, 1).coeff(Z, 1)) == 0
    assert sp.simplify(Hw_tt - (l**3 + 3 * sp.pi * R * l**2 + 24 * R**2 * l) / (12 * R)) == 0
    assert sp.simplify(Hw_zz - (l + sp.pi * R) / R) == 0

    # numbers: sympy forms vs jax.hessian at a non-default point
    p = params_for(0.06, R=0.65, E_surface=410.0)
    vals = {R: 0.65, l: 1.7, E: 410.0, S: float(p.Sigma0), d: 0.06 * 0.65}
    th, b = _num(1.7, p)
    assert float(b) == pytest.approx(float(b3_sym.subs(vals)), rel=1e-10)
    assert float(th["p_t"]) == pytest.approx(float((b3_sym / Hw_tt).subs(vals)), rel=1e-10)
    assert float(th["p_z"]) == pytest.approx(float((3 * E * l / Hw_zz).subs(vals)), rel=1e-10)


CF_CASES = [(l, d, R, E) for l in (0.7, 1.0, 1.6, 2.3, 3.0) for d in (0.01, 0.04, 0.1)
            for (R, E) in ((0.8, None), (0.55, 700.0))]


def test_corrected_closed_forms_match_numerics():
    """Corrected S36, S40, p_z and τ_t = 2b3δ0/ℓ equal the Hessian numbers to 1e-6
    for ℓ ∈ [0.7, 3] μm, δ0/R ∈ [0.01, 0.1], two (R, E_surface).  The scale of
    each comparison is the sum of the magnitudes of the closed form's terms (b3
    changes sign near ℓ ≈ 1.1 μm at δ0/R = 0.1)."""
    worst = 0.0
    for l, d, R, E in CF_CASES:
        p = params_for(d, R, E)
        th, b = _num(l, p)
        Rv, Ev, S = float(p.R), float(p.E_surface), float(p.Sigma0)
        terms = (3 * Ev * l**3 + 8 * (3 * PI - 1) * S * Rv * l
                 + 9 * 2 ** (1 / 3) * Rv ** (2 / 3) * l * S ** (4 / 3) * Ev ** (-1 / 3)) / 12
        den = l * l + 3 * PI * l * Rv + 24 * Rv**2
        for num, cf, scale in [
            (float(b), float(st.b3_S40(l, Rv, Ev, S)), terms),
            (float(th["p_t"]), float(st.p_t_S36(l, Rv, Ev, S)), 12 * Rv * terms / (l * den)),
            (float(th["p_z"]), float(st.p_z_closed(l, Rv, Ev)), float(st.p_z_closed(l, Rv, Ev))),
            (2 * float(b) * (Rv - float(th["z0"])) / l, float(st.tau_t_closed(l, Rv, Ev, S)),
             2 * terms * d * Rv / l),
        ]:
            err = abs(num - cf) / scale
            worst = max(worst, err)
            assert err < 1e-6, (l, d, R, E, num, cf)
    assert worst < 1e-6


def test_printed_S36_S40_fail_dimensional_analysis_and_hold_for_R_1():
    """Change the length unit by λ (R, ℓ → λR, λℓ; E → E/λ²; Σ0 → Σ0/λ): a pressure
    must scale as 1/λ, an energy (pN·μm) as λ.  The corrected forms do; the printed
    ones do not.  With R = 1 (the authors' unit) printed = corrected = numerics."""
    R, l, E, S = 0.8, 1.3, 296.0, 7.6
    lam = 1000.0  # μm → nm
    for f, power in ((st.p_t_S36, -1), (st.b3_S40, 1)):
        assert f(lam * l, lam * R, E / lam**2, S / lam) == pytest.approx(lam**power * f(l, R, E, S),
                                                                        rel=1e-10)
    for f, power in ((st.p_t_S36_printed, -1), (st.b3_S40_printed, 1)):
        assert f(lam * l, lam * R, E / lam**2, S / lam) != pytest.approx(
            lam**power * f(l, R, E, S), rel=1e-2)
    # R = 1 μm: printed and corrected coincide, and match the numerics
    p = params_for(0.04, R=1.0)
    th, b = _num(l, p)
    Ev, Sv = float(p.E_surface), float(p.Sigma0)
    assert st.p_t_S36_printed(l, 1.0, Ev, Sv) == pytest.approx(float(th["p_t"]), rel=1e-10)
    assert st.b3_S40_printed(l, 1.0, Ev, Sv) == pytest.approx(float(b), rel=1e-10)


def test_printed_forms_error_at_seed_parameters(table):
    """Record how far the printed S36/S40 are from the numerics for the seed's
    parameters (R = 0.8 μm): the Σ0 terms are off by R^{-2} and R^{-8/3}."""
    p = params_for()
    R, E, S = float(p.R), float(p.E_surface), float(p.Sigma0)
    i = LENGTHS.index(1.0)
    pt, b = table["p_t"][i], table["b3"][i]
    err36 = st.p_t_S36_printed(1.0, R, E, S) / pt - 1
    err40 = st.b3_S40_printed(1.0, R, E, S) / b - 1
    # the printed minus corrected difference, term by term (derived from the forms)
    d40 = (-8 * (3 * PI - 1) * S * (1 / R - R)
           + 9 * 2 ** (1 / 3) * (R**-2.0 - R ** (2 / 3)) * S ** (4 / 3) * E ** (-1 / 3)) / 12
    assert st.b3_S40_printed(1.0, R, E, S) - b == pytest.approx(d40, rel=1e-8)
    assert err36 == pytest.approx(-0.4231, abs=2e-4)  # S36 as printed: 42 % low at ℓ = 1 μm
    assert err40 == pytest.approx(-0.4231, abs=2e-4)  # same factor: S36 = 12R·S40/(ℓ·den)


def test_S37_is_the_tangent_of_the_small_penetration_limit():
    """Σ0 → 0: p_t → 3ERℓ²/(ℓ² + 3πRℓ + 24R²), whose value at ℓ = R is 3ER/(25+3π) and
    slope E(144+9π)/(25+3π)² = E b1; the tangent is E(b1ℓ − b2R) with b2 = 69/(25+3π)².
    The printed b2 = 69R/(25+3π)² times R is off by the factor R."""
    R = 0.8
    p = params_for(1e-6, R=R)
    E = float(p.E_surface)
    f = lambda l: float(_num(l, p)[0]["p_t"])  # noqa: E731
    h = 1e-4
    value, slope = f(R), (f(R + h) - f(R - h)) / (2 * h)
    b1 = (144 + 9 * PI) / (25 + 3 * PI) ** 2
    assert value == pytest.approx(3 * E * R / (25 + 3 * PI), rel=1e-6)
    assert slope == pytest.approx(E * b1, rel=1e-6)
    assert float(st.p_t_S37(R, R, E)) == pytest.approx(value, rel=1e-6)
    for l in (0.7, 1.0):  # the tangent line itself
        assert float(st.p_t_S37(l, R, E)) == pytest.approx(value + slope * (l - R), rel=1e-6)
    printed_err = float(st.p_t_S37_printed(R, R, E)) - value
    assert printed_err == pytest.approx(E * 69 * R * (1 - R) / (25 + 3 * PI) ** 2, rel=1e-5)


@pytest.mark.parametrize("d", [0.01, 0.04, 0.1])
def test_S42_is_the_small_penetration_limit(d):
    """2b3δ0/ℓ ÷ (δ0Eℓ²/2) = 4b3/(Eℓ³) = 1 − (8/3)(3π−1)Σ0R/(Eℓ²) + 24δ0²/ℓ² (from b3);
    → 1 as δ0 → 0."""
    p = params_for(d)
    R, E, S = float(p.R), float(p.E_surface), float(p.Sigma0)
    for l in (0.9, 2.0):
        th, b = _num(l, p)
        delta0 = R - float(th["z0"])
        tau = 2 * float(b) * delta0 / l
        ratio = tau / float(st.tau_t_S42(l, R, E, S))
        assert ratio == pytest.approx(1 - 8 / 3 * (3 * PI - 1) * S * R / (E * l * l)
                                      + 24 * delta0**2 / l**2, rel=1e-6, abs=1e-9)
    p = params_for(1e-7)
    b = float(_num(1.5, p)[1])
    assert 2 * b * float(p.delta0) / 1.5 == pytest.approx(
        float(st.tau_t_S42(1.5, p.R, p.E_surface, p.Sigma0)), rel=1e-6)


def test_short_cells_are_unstable_flat_and_reported_so(table):
    """b3 = 0 at ℓ_c² = (8/3)(3π−1)Σ0R/E − 24δ0² (from the corrected S40): ≈ 0.66 μm for
    the seed's parameters; below it no threshold is a number."""
    p = params_for()
    R, E, S, d = float(p.R), float(p.E_surface), float(p.Sigma0), float(p.delta0)
    lc = math.sqrt(8 / 3 * (3 * PI - 1) * S * R / E - 24 * d * d)
    assert 0.6 < lc < 0.7
    assert float(_num(0.99 * lc, p)[1]) < 0 < float(_num(1.01 * lc, p)[1])
    i = LENGTHS.index(0.5)
    assert table["b3"][i] < 0 and table["p_t"][i] < 0
    assert np.isnan(table["tau_peel_fixed"][i]) and np.isnan(table["tau_peel_free"][i])
    assert np.isnan(table["p_tip"][i])


# ---------------------------------------------------------------------------
# non-linear peeling thresholds against the antiderivative oracle
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def oracle():
    """E_s(m, θ) of S8–S12 from the antiderivatives (see module docstring), with its
    derivatives, as numpy functions of (m, θ) for both contact branches."""
    sp = pytest.importorskip("sympy")
    m, th = sp.symbols("m theta", real=True)
    R, l, E, S = sp.symbols("R ell E Sigma0", positive=True)
    t = sp.sin(th)
    c2 = 1 - t**2
    d1, d2 = m + l * t / 2, m - l * t / 2

    def energy(full):
        def I(k):
            k = sp.nsimplify(k)
            return ((d1 ** (k + 1) - d2 ** (k + 1)) if full else d1 ** (k + 1)) / ((k + 1) * t)
        L = l if full else d1 / t
        return (E * sp.sqrt(R) * (c2 * I(2) / sp.sqrt(R) + sp.Rational(4, 3) * t**2 * I(1.5))
                - S * (sp.sqrt(R) * c2 * I(0.5) + sp.pi * R * t**2 * L))

    out = {}
    for name, full in (("full", True), ("part", False)):
        e = energy(full)
        args = (m, th, R, l, E, S)
        out[name] = {
            "E": sp.lambdify(args, e, "math"),
            "Em": sp.lambdify(args, sp.diff(e, m), "math"),
            "Et": sp.lambdify(args, sp.diff(e, th), "math"),
            # total derivative along the kink m = ℓ sin θ/2 (raised end on the surface)
            "Ek": sp.lambdify(args, sp.diff(e.subs(m, l * t / 2), th), "math"),
        }
    return out


@pytest.mark.parametrize("l", [1.0, 2.0])
def test_peel_thresholds_match_independent_oracle(table, oracle, l):
    """Centre fixed: g(θ) = ∂E_s/∂θ at m = δ0 rises on the full-contact branch and
    jumps at lift-off θ_l (by πRΣ0δ0 cos θ_l: the contact length ℓ → d₁/t); the
    threshold is sup g.  Centre free: g = d/dθ min_m E_s, by the envelope theorem on
    a smooth branch or the total derivative along the kink m = ℓ sin θ/2.  Both
    maximised with scipy on the antiderivative energy."""
    from scipy.optimize import brentq, minimize_scalar

    p = params_for()
    a = (float(p.R), l, float(p.E_surface), float(p.Sigma0))
    d0 = float(p.delta0)
    th_l = math.asin(2 * d0 / l)
    F, P = oracle["full"], oracle["part"]
    # fixed centre
    left = F["Et"](d0, th_l, *a)
    right = P["Et"](d0, th_l, *a)
    assert right - left == pytest.approx(PI * a[0] * a[3] * d0 * math.cos(th_l), rel=1e-6)
    res = minimize_scalar(lambda t: -P["Et"](d0, t, *a), bounds=(th_l, 2 * th_l),
                          method="bounded", options={"xatol": 1e-14})
    sup_fixed = max(right, -res.fun)
    grid = np.linspace(1e-3, 1 - 1e-9, 200) * th_l
    assert max(F["Et"](d0, t, *a) for t in grid) < sup_fixed
    i = LENGTHS.index(l)
    assert table["tau_peel_fixed"][i] == pytest.approx(sup_fixed, rel=1e-6)

    # free centre
    def g_free(t):
        k = l * math.sin(t) / 2
        if F["Em"](k, t, *a) < 0:  # full-branch minimum at m > k
            m = brentq(lambda m: F["Em"](m, t, *a), k, 0.9 * a[0], xtol=1e-15)
            return F["Et"](m, t, *a)
        if P["Em"](k, t, *a) > 0:  # end-lifted minimum at m < k
            m = brentq(lambda m: P["Em"](m, t, *a), -k + 1e-15, k, xtol=1e-15)
            return P["Et"](m, t, *a)
        return F["Ek"](k, t, *a)  # sits on the kink

    grid = np.linspace(0.02, 4, 400) * th_l
    vals = np.array([g_free(t) for t in grid])
    k = int(np.argmax((vals[1:-1] >= vals[:-2]) & (vals[1:-1] > vals[2:]))) + 1
    res = minimize_scalar(lambda t: -g_free(t), bounds=(grid[k - 1], grid[k + 1]),
                          method="bounded", options={"xatol": 1e-13})
    assert table["tau_peel_free"][i] == pytest.approx(-res.fun, rel=1e-6)
    assert table["theta_peel_free"][i] == pytest.approx(res.x, rel=1e-4)


# ---------------------------------------------------------------------------
# dynamic checks in the simulator (full 3D, η0 = 20 Pa·s: dt = 2e-4 s ≪ η0/(3E))
# ---------------------------------------------------------------------------
DT = 2e-4


def _piston_run(pr, l, p, t_end, theta0=1e-3):
    return np.asarray(st.simulate_piston(pr, l, p, theta0, DT, int(round(t_end / DT)),
                                         save_every=50))


def check_piston_dynamics(l, p, thr):
    """0.9/1.1 × p_t: the tilt decays/grows at S35's rate; above p_t the cell settles
    on the tilted branch (the bifurcation is supercritical in this energy);
    0.9/1.1 × p_tip: stays tilted at the static branch angle / tips over."""
    pt, ptip, th_tip = thr["p_t"], thr["p_tip"], thr["theta_tip"]
    for f in (0.9, 1.1):
        out = _piston_run(f * pt, l, p, 8.0, theta0=1e-4)
        lam = float(np.max(np.asarray(st.stiffness_eigenvalues(f * pt, l, p))))
        t, th = out[:, 0], out[:, 1]
        # linear regime: θ ≪ θ_l (the branch bends at O((θ/θ_l)²)); after the fast z mode
        early = (t > 0.05) & (np.abs(th) < 5e-4) & (np.abs(th) > 1e-7)
        rate = np.polyfit(t[early], np.log(np.abs(th[early])), 1)[0]
        assert rate == pytest.approx(lam, rel=0.01)
        if f < 1:
            assert abs(th[-1]) < 1e-5  # flat
        else:
            want = float(st.branch_angle(f * pt, l, p, th_tip))
            assert th[-1] == pytest.approx(want, rel=1e-3)  # tilted, not tipped
            assert math.sin(th[-1]) < 0.25
    for f, tipped in ((0.9, False), (1.1, True)):
        out = _piston_run(f * ptip, l, p, 6.0)
        nz = np.sin(out[:, 1])
        if tipped:
            assert nz.max() >= 0.5
        else:
            assert nz.max() < 0.25
            want = float(st.branch_angle(f * ptip, l, p, th_tip))
            assert out[-1, 1] == pytest.approx(want, rel=1e-3)


def check_torque_dynamics(l, p, thr):
    """0.9/1.1 × τ_peel: with the centre free the cell settles at the static angle /
    tips over (n_z ≥ 0.5); with the centre pinned it settles below lift-off / peels
    one end (jumps past 2θ_l to the far branch)."""
    th_l = math.asin(2 * float(p.delta0) / l)
    for pinned, key in ((False, "tau_peel_free"), (True, "tau_peel_fixed")):
        tau = thr[key]
        th_peel = thr[key.replace("tau", "theta")]
        for f in (0.9, 1.1):
            out = np.asarray(st.simulate_torque(f * tau, l, p, 0.0, DT, 15000, save_every=50,
                                                pinned=pinned))
            th = out[:, 1]
            if f < 1:
                want = float(st.equilibrium_angle(f * tau, l, p, th_peel, free=not pinned))
                assert th[-1] == pytest.approx(want, rel=1e-3)
                assert th.max() < th_peel * (1 + 1e-6)
            elif pinned:
                assert th[-1] > 2 * th_l and math.sin(th.max()) < 0.5
            else:
                assert math.sin(th.max()) >= 0.5
        if pinned:
            assert np.allclose(out[:, 2], float(st.rest_height(l, p)), atol=1e-12)


def _thr(table, l):
    i = LENGTHS.index(l)
    return {k: float(v[i]) for k, v in table.items() if np.ndim(v) == 1}


def test_dynamics_piston_threshold(table):
    check_piston_dynamics(2.0, params_for(), _thr(table, 2.0))


def test_dynamics_torque_threshold(table):
    check_torque_dynamics(2.0, params_for(), _thr(table, 2.0))


@pytest.mark.slow
@pytest.mark.parametrize("l", [1.0, 2.6])
def test_dynamics_other_lengths(table, l):
    check_piston_dynamics(l, params_for(), _thr(table, l))
    check_torque_dynamics(l, params_for(), _thr(table, l))
