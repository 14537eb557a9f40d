"""Tests of the continuum two-fluid model (seed Supplementary Note, S43–S98).

Every reference number is derived independently of the code under test:

* the travelling front of the isobaric regime in closed form. S71 is the periphery
  solution of S59 with S61–S62. With κ' = √(4αD/c² − 1) and y = distance behind the
  edge, ρ/ρ̃0 = e^{ay}[cos(aκ'y) + sin(aκ'y)/κ'], a = c/2D. S88 (zero slope) gives
  tan(aκ'y_c) = −2κ'/(1 − κ'²), i.e. aκ'y_c = π − 2 arctan κ', and there
  cos θ + sin θ/κ' = 1, so ρ̃t/ρ̃0 = exp[(π − 2 arctan κ')/κ'];
* the Filippov sliding interior, S83–S87 (S84 with its ρ_h restored);
* the limits of the closed form (S90 for ρ̃t → ρ̃0, 2√(αD) for ρ̃t → ∞);
* the cap-area derivation of the sphere velocity (S95) and the flat pressure S45;
* the conservation law d(N_h + N_v)/dt = α N_h (S46 + S47 integrated, no flux out).

The PDE (method of lines), the shooting solver and the closed forms are three
separate code paths; the tests compare them with each other and with the seed.
The continuum configs are tested in tests/test_config.py, the commands in
tests/cli/test_continuum.py.
"""

import cmath
import math

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

from biofilm_jax.models import continuum as C  # noqa: E402

T_ISO = 30.0


def _measure(p, model=C.ContinuumModel(), **kw):
    run, grid = C.simulate(p, model, **kw)
    meas = C.measure_front(run, p, grid=grid, geometry=model.geometry)
    return run, grid, {k: (float(v) if np.ndim(v) == 0 else np.asarray(v))
                       for k, v in meas.items()}


@pytest.fixture(scope="module")
def iso_params():
    return C.make_params(beta=2.5)           # Fig. 11b left: ρ̃t = 1.5, β = 2.5α, ξ = 0.5


@pytest.fixture(scope="module")
def noniso_params():
    return C.make_params(beta=1.25)          # Fig. 11b right


@pytest.fixture(scope="module")
def iso_front(iso_params):
    return C.travelling_front(iso_params)


@pytest.fixture(scope="module")
def noniso_front(noniso_params):
    return C.travelling_front(noniso_params)


@pytest.fixture(scope="module")
def iso_run(iso_params):
    return _measure(iso_params, dx=0.05, t_final=T_ISO, length=30.0)


@pytest.fixture(scope="module")
def noniso_run(noniso_params):
    return _measure(noniso_params, dx=0.05, t_final=40.0, length=40.0)


@pytest.fixture(scope="module")
def sharp_runs():
    """Sharp Heaviside (ε = 0), fixed Heun steps at cfl 0.3, dx = 0.1 and 0.05."""
    p = C.make_params(beta=2.5, switch_width=0.0)
    return p, {dx: _measure(p, dx=dx, t_final=T_ISO, length=30.0, cfl=0.3)
               for dx in (0.1, 0.05)}


# ----------------------------------------------------------------------------- fronts


def test_shooting_matches_exact_isobaric_front(iso_params, iso_front):
    """Shooting (diffrax, S59 + S61–S62 + S88–S89) = closed form from S71 (docstring)."""
    c = float(iso_front["c_star"])
    assert iso_front["regime"] == "isobaric"
    # closed form solved here independently with numpy bisection
    lo, hi = 1e-9, 50.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if (math.pi - 2 * math.atan(mid)) / mid > math.log(1.5):
            lo = mid
        else:
            hi = mid
    kp = 0.5 * (lo + hi)
    c_exact = 2.0 / math.sqrt(1 + kp * kp)
    y_exact = 2.0 * (math.pi - 2 * math.atan(kp)) / (c_exact * kp)
    assert c == pytest.approx(c_exact, rel=1e-9)
    assert float(iso_front["periphery_width"]) == pytest.approx(y_exact, rel=1e-7)
    assert float(C.isobaric_front_speed(iso_params)) == pytest.approx(c_exact, rel=1e-12)
    # the isobaric front speed is universal: independent of β and ξ
    for b, xi in [(5.0, 0.3), (3.0, 0.6)]:
        tw = C.travelling_front(C.make_params(beta=b, xi=xi))
        assert float(tw["c_star"]) == pytest.approx(c_exact, rel=1e-9)


def test_closed_form_limits_and_s90():
    """S90 is the leading order for ρ̃t → ρ̃0; c* → 2√(αλ/η) for ρ̃t → ∞ (seed's text).

    Expanding the closed form for large κ': (π − 2 arctan κ')/κ' = 2/κ'² + O(κ'⁻⁴), so
    ln(ρ̃t/ρ̃0) ≈ c²/(2αD): c ≈ √(2αD)√(ρ̃t/ρ̃0 − 1) ≈ S90 to first order in ρ̃t − ρ̃0.
    """
    for d in (1e-4, 1e-3):
        p = C.make_params(rho_t=1.0 + d)
        assert float(C.isobaric_front_speed(p)) / float(C.speed_S90(p)) == pytest.approx(
            1.0, abs=2 * d)
    p = C.make_params(rho_t=1.5)
    assert float(C.speed_S90(p)) / float(C.isobaric_front_speed(p)) == pytest.approx(
        0.9675, abs=5e-4)                    # S90 is 3.2 % low at the Fig. 11b threshold
    cs = [float(C.isobaric_front_speed(C.make_params(rho_t=r))) for r in (2, 10, 1e3, 1e12)]
    assert all(a < b < 2.0 for a, b in zip(cs, cs[1:]))
    assert cs[-1] == pytest.approx(2.0, rel=1e-2)


def test_noniso_front_satisfies_corrected_s74_not_printed(noniso_params, noniso_front):
    """The non-isobaric front (S72 + S73) satisfies the corrected S74, not the printed one."""
    c, y = noniso_front["c_star"], noniso_front["periphery_width"]
    assert noniso_front["regime"] == "non-isobaric"
    assert float(C.rhs_S74(noniso_params, c, y)) == pytest.approx(1.5, rel=1e-9)
    assert abs(float(C.rhs_S74_printed(noniso_params, c, y)) - 1.5) > 0.5
    # S72 with the e^{−q} prefactor (S71 at x = x_t) holds; the printed e^{−κq} does not
    cc, D = float(c), 1.0
    q = -cc * float(y) / (2 * D)
    kap = np.sqrt(complex(1 - 4 / cc ** 2))
    good = (np.exp(-q) * (np.cosh(kap * q) - np.sinh(kap * q) / kap)).real
    bad = (np.exp(-kap * q) * (np.cosh(kap * q) - np.sinh(kap * q) / kap)).real
    assert good == pytest.approx(1.5, rel=1e-9) and abs(bad - 1.5) > 0.1
    # S79 as printed (ξβ without λ/η) differs from γ₊ − ξβ/c once λ/η ≠ 1
    p2 = C.make_params(beta=1.25, lam=3.0)
    g = float(C.interior_exponent(p2, 1.3)) - 0.5 * 1.25 / 1.3
    a, b, xi, lam = 1.0, 1.25, 0.5, 3.0
    s79 = (-(xi * b + 1.3 ** 2) + cmath.sqrt((xi * b + 1.3 ** 2) ** 2
                                              - 4 * lam * 1.3 ** 2 * (a + xi * b - b))) / (2 * 1.3 * lam)
    s79_fixed = (-(lam * xi * b + 1.3 ** 2) + math.sqrt(
        (lam * xi * b + 1.3 ** 2) ** 2 - 4 * lam * 1.3 ** 2 * (a + xi * b - b))) / (2 * 1.3 * lam)
    assert g == pytest.approx(s79_fixed, rel=1e-12) and abs(g - s79) > 1e-2


# ----------------------------------------------------------------------------- the PDE


def test_pde_cstar_matches_travelling_front(iso_run, noniso_run, iso_front, noniso_front):
    """PDE's long-time c* vs the directly solved travelling front: 1e-3 relative."""
    assert iso_run[2]["c_star"] == pytest.approx(float(iso_front["c_star"]), rel=1e-3)
    assert noniso_run[2]["c_star"] == pytest.approx(float(noniso_front["c_star"]), rel=1e-3)
    # the periphery/interior interface moves with the edge
    assert iso_run[2]["c_interface"] == pytest.approx(iso_run[2]["c_star"], rel=1e-3)
    assert iso_run[2]["periphery_width"] == pytest.approx(
        float(iso_front["periphery_width"]), rel=5e-3)
    assert noniso_run[2]["periphery_width"] == pytest.approx(
        float(noniso_front["periphery_width"]), rel=5e-3)


def test_grid_convergence_of_cstar(sharp_runs, iso_front):
    """Sharp switch: c* converges at second order in dx (dt ∝ dx²) to the front value.

    Observed order log2(e(0.1)/e(0.05)) ∈ [1.5, 2.5]; Richardson extrapolation
    c(0.05) + (c(0.05) − c(0.1))/3 agrees with the front to 1e-4.
    """
    _, runs = sharp_runs
    c_ref = float(iso_front["c_star"])
    c1, c2 = runs[0.1][2]["c_star"], runs[0.05][2]["c_star"]
    e1, e2 = abs(c1 - c_ref), abs(c2 - c_ref)
    assert 1.5 < math.log2(e1 / e2) < 2.5
    assert c2 + (c2 - c1) / 3 == pytest.approx(c_ref, rel=1e-4)


@pytest.mark.slow
def test_grid_convergence_of_cstar_fine(sharp_runs, iso_front):
    """Slow version: adds dx = 0.025; both successive orders in [1.5, 2.5]."""
    p, runs = sharp_runs
    c3 = _measure(p, dx=0.025, t_final=T_ISO, length=30.0, cfl=0.3)[2]["c_star"]
    c_ref = float(iso_front["c_star"])
    e = [abs(runs[0.1][2]["c_star"] - c_ref), abs(runs[0.05][2]["c_star"] - c_ref),
         abs(c3 - c_ref)]
    assert 1.5 < math.log2(e[0] / e[1]) < 2.5 and 1.5 < math.log2(e[1] / e[2]) < 2.5
    assert e[2] < 5e-4 * c_ref


def test_step_and_switch_width_convergence(iso_params, iso_front):
    """Step refinement at fixed dx changes c* far less than the grid error; the ramp's
    O(ε) shift of c* is linear in ε and vanishes with it (ε → 0 is the sharp limit)."""
    c_ref = float(iso_front["c_star"])
    c_a = _measure(iso_params, dx=0.1, t_final=T_ISO, length=30.0, cfl=0.9)[2]["c_star"]
    c_b = _measure(iso_params, dx=0.1, t_final=T_ISO, length=30.0, cfl=0.45)[2]["c_star"]
    assert abs(c_a - c_b) < 1e-5 * c_ref
    # ε = 4e-3, 2e-3 (dt limited by the ramp) against the sharp switch on the same grid
    cs = {}
    for eps in (4e-3, 2e-3):
        p = C.make_params(beta=2.5, switch_width=eps)
        cs[eps] = _measure(p, dx=0.1, t_final=T_ISO, length=30.0)[2]["c_star"]
    p0 = C.make_params(beta=2.5, switch_width=0.0)
    c0 = _measure(p0, dx=0.1, t_final=T_ISO, length=30.0, cfl=0.3)[2]["c_star"]
    r = (cs[4e-3] - c0) / (cs[2e-3] - c0)
    assert 1.7 < r < 2.3 and cs[4e-3] > cs[2e-3] > c0


def test_isobaric_plateau_s86_s87(iso_run, sharp_runs, iso_params):
    """Isobaric interior: ρ̃ = ρ̃t (sliding), κ = α/(β(1−ξ)) (S86), decay μ = αξ/(c*(1−ξ)) (S87).

    With the ramp the plateau sits at ρ̃t + κε (H = κ on the ramp): checked to 10 % of
    κε. With the sharp switch it is ρ̃t up to the O(dt) chattering band.
    """
    m = iso_run[2]
    eps = float(iso_params.switch_width)
    kappa = float(C.kappa_S86(iso_params))
    assert m["plateau"] - 1.5 == pytest.approx(kappa * eps, rel=0.1)
    assert m["kappa"] == pytest.approx(kappa, rel=1e-3)
    assert m["interior_decay_rate"] == pytest.approx(
        float(C.decay_rate_S87(iso_params, m["c_star"])), rel=2e-3)
    ms = sharp_runs[1][0.05][2]
    assert ms["plateau"] == pytest.approx(1.5, abs=2e-4)
    assert ms["kappa"] == pytest.approx(kappa, rel=2e-3)
    assert ms["interior_decay_rate"] == pytest.approx(
        float(C.decay_rate_S87(iso_params, ms["c_star"])), rel=3e-3)


def test_noniso_interior(noniso_run, noniso_front, noniso_params):
    """Non-isobaric interior: ρ_h ∝ e^{γ₊z} (S66, S70), plateau ξβρ̃t/(c*γ₊) > ρ̃t."""
    m = noniso_run[2]
    assert m["interior_decay_rate"] == pytest.approx(
        float(noniso_front["interior_decay_rate"]), rel=2e-2)
    assert m["plateau"] == pytest.approx(float(noniso_front["plateau"]), rel=1e-2)
    assert m["plateau"] > 1.5 + 0.5 and m["kappa"] == pytest.approx(1.0, abs=1e-6)
    assert C.classify_run(m, noniso_params) == "non-isobaric"


def test_cell_number_conservation(iso_run, iso_params):
    """S46 + S47 integrated: d(N_h + N_v)/dt = α N_h (transport only moves cells)."""
    run, grid, _ = iso_run
    dx = grid.dx
    n_tot = lambda k: dx * float(np.sum(run.frames.rho_h[k] + run.frames.rho_v[k]))  # noqa: E731
    td, nh = np.asarray(run.ts_dense), np.asarray(run.n_h)
    grown = float(iso_params.alpha) * np.trapezoid(nh, td)
    assert n_tot(-1) - n_tot(0) == pytest.approx(grown, rel=1e-5)


def test_no_steady_front_when_alpha_exceeds_beta():
    """α > β: N_h grows at α − β at long times (S53) and the density keeps rising."""
    p = C.make_params(alpha=1.0, beta=0.5, xi=0.5)
    run, grid, m = _measure(p, dx=0.1, t_final=20.0)
    assert C.regime(p.alpha, p.beta, p.xi) == "no steady front"
    assert np.isnan(float(C.travelling_front(p)["c_star"]))
    assert m["horizontal_growth_rate"] == pytest.approx(0.5, rel=2e-2)
    assert m["rho_tot_max"] > 1e3
    assert C.classify_run(m, p) == "no steady front"


def test_vertical_transport_irrelevant_in_isobaric_regime(iso_front):
    """S91–S93 (drag ρ̃ v): in the isobaric regime the interior does not move, so c* is
    the same travelling-front value (seed, 'The effect of vertical cell transport')."""
    p = C.make_params(beta=2.5)
    model = C.ContinuumModel(drag="total", vertical_transport=True)
    m = _measure(p, model, dx=0.1, t_final=T_ISO, length=30.0)[2]
    assert m["c_star"] == pytest.approx(float(iso_front["c_star"]), rel=1e-3)
    assert m["kappa"] == pytest.approx(float(C.kappa_S86(p)), rel=2e-3)


def test_radial_front_approaches_planar(iso_params, iso_front):
    """2D radial (S94): c*(R) → the 1D c* as R grows, as c1D − c(R) ≈ K/R, and matches the
    quasi-static front with the curvature term D J/R frozen (independent shooting)."""
    model = C.ContinuumModel(geometry="radial")
    run, grid = C.simulate(iso_params, model, dx=0.1, t_final=50.0, length=46.0)
    td, s = np.asarray(run.ts_dense), np.asarray(run.front)
    c1 = float(iso_front["c_star"])
    dev = {}
    for R in (5.0, 10.0, 20.0, 40.0):
        i = np.searchsorted(s, R)
        w = slice(i - 100, i + 100)
        c_R = np.polyfit(td[w], s[w], 1)[0]
        c_qs = float(C.travelling_front(iso_params, model, radius=R)["c_star"])
        dev[R] = c1 - c_R
        assert abs(c_R - c_qs) < 0.12 * (c1 - c_qs)
    assert dev[5.0] > dev[10.0] > dev[20.0] > dev[40.0] > 0
    assert dev[40.0] * 40 == pytest.approx(dev[10.0] * 10, rel=0.1)


# ----------------------------------------------------------------------------- sphere


def test_sphere_pressure():
    """S98 equals ∫ηv with v from the cap area (S95, dA/dt = αA); p(0) → S45 for R_B ≪ R;
    S96 as printed is not that velocity (it is not even real for R = 3)."""
    for R, RB, r in [(1.5, 2.0, 0.3), (10.0, 4.0, 1.0), (3.0, 1.0, 0.0)]:
        assert float(C.sphere_pressure(r, RB, R, 1.3, 0.7)) == pytest.approx(
            float(C.sphere_pressure_quadrature(r, RB, R, 1.3, 0.7)), rel=1e-12)
    for RB_over_R in (1e-1, 1e-2, 1e-3):
        R = 50.0
        RB = RB_over_R * R
        ratio = float(C.sphere_pressure(0.0, RB, R, 1.0, 1.0)) / float(
            C.flat_pressure(0.0, RB, 1.0, 1.0))
        # ln cos u = −u²/2 − u⁴/12 − …: ratio = 1 + (R_B/2R)²/6·… ≥ 1, → 1 as R_B/R → 0
        assert 1.0 <= ratio < 1.0 + RB_over_R ** 2 / 10
    assert float(C.sphere_pressure(0.0, 2.0, 1.5, 1, 1)) > float(C.flat_pressure(0.0, 2.0, 1, 1))
    v_ok = float(C.sphere_velocity(1.0, 3.0, 1.0))
    v_s96 = complex(C.sphere_velocity_S96_printed(1.0, 3.0, 1.0))
    assert abs(v_s96 - v_ok) > 0.1
    assert float(C.sphere_velocity(1e-4, 3.0, 1.0)) == pytest.approx(0.5e-4, rel=1e-8)


# ----------------------------------------------------------------------------- failures


def test_run_failures_are_typed_errors():
    """A run that cannot be trusted raises `ContinuumError` (still a RuntimeError); a bad
    choice of solver is a `ContinuumConfigError` (a `ConfigError`)."""
    from biofilm_jax.errors import BiofilmError, ConfigError, ContinuumError

    p = C.make_params(beta=2.5)
    with pytest.raises(ContinuumError, match="the edge reached the end of the domain") as e:
        C.simulate(p, dx=0.2, t_final=10.0, length=4.0)
    assert isinstance(e.value, RuntimeError) and isinstance(e.value, BiofilmError)
    with pytest.raises(C.ContinuumConfigError, match="solver = 'tsit5' with switch_width = 0"):
        C.simulate(C.make_params(beta=2.5, switch_width=0.0), solver="tsit5")
    assert issubclass(C.ContinuumConfigError, ConfigError)
    with pytest.raises(C.ContinuumConfigError, match="vertical_transport = true with drag"):
        C.ContinuumModel(drag="horizontal", vertical_transport=True)
