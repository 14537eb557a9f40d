"""Tests of the continuum-parameter estimators (biofilm_jax.analysis.continuum_fit) on
synthetic data with known parameters; the derivation of each expected number is in the
test's docstring.  The slow tests run them on a real default run."""

import math

import numpy as np
import pytest

from biofilm_jax.analysis import continuum_fit as CF
from biofilm_jax.analysis import synthetic as S

R = S.SEED_R


def test_exponential_rate_recovers_alpha(rng):
    """Footprint growth A(t) = A0 e^{αt} (ρ̇_h = αρ_h of S46 integrated over a colony
    with Θ = 0) with multiplicative noise e^{ε}, ε ~ N(0, σ²): ln A = ln A0 + αt + ε is a
    straight line, so least squares gives α without bias and with standard error
    σ/√Σ(t − t̄)² (the textbook OLS slope error)."""
    alpha, sigma = 1.2 / 3600.0, 0.03
    t = np.linspace(1800.0, 3 * 3600.0, 31)
    y = 7.0 * np.exp(alpha * t + sigma * rng.standard_normal(len(t)))
    f = CF.exponential_rate(t, y)
    se_expected = sigma / math.sqrt(np.sum((t - t.mean()) ** 2))
    assert abs(f["rate"] - alpha) < 3 * se_expected
    assert f["stderr"] == pytest.approx(se_expected, rel=0.35)      # estimated σ, 29 dof
    assert f["rate_per_h"] == pytest.approx(f["rate"] * 3600.0)
    exact = CF.exponential_rate(t, 7.0 * np.exp(alpha * t))         # no noise: exact
    assert exact["rate"] == pytest.approx(alpha, rel=1e-10)


def test_hazard_rate_recovers_beta_and_needs_the_discrete_correction(rng):
    """N horizontal cells verticalize with constant hazard β (S47: ρ̇_v = βρ_h where Θ = 1);
    observed at frames Δt apart, a cell survives a frame with probability e^{−βΔt}, so the
    fraction q that turned is Binomial(N, 1 − e^{−βΔt}) and −ln(1 − q)/Δt estimates β.
    The naive q/Δt = (1 − e^{−βΔt})/Δt is biased low by βΔt/2 to first order: at
    βΔt = 0.25, 12 %, many standard errors for 40,000 cells."""
    beta, dt, N = 3.0 / 3600.0, 300.0, 40_000
    turned = rng.random(N) < 1.0 - math.exp(-beta * dt)
    f = CF.hazard_rate([N / 2, N / 2], [turned[: N // 2].sum(), turned[N // 2:].sum()], dt)
    assert abs(f["rate"] - beta) < 3 * f["stderr"]
    q = 1.0 - math.exp(-beta * dt)
    se = math.sqrt(q * (1 - q) / N) / ((1 - q) * dt)                 # delta method
    assert f["stderr"] == pytest.approx(se, rel=0.02)
    assert abs(f["q"] / dt - beta) > 10 * f["stderr"]


def test_linear_pressure_fit_recovers_lambda_and_rho0(rng):
    """S49: p = λ(ρ̃ − ρ̃0) for ρ̃ > ρ̃0.  Points on that line with Gaussian noise in p give,
    by least squares p = a + bρ̃, λ = b and ρ̃0 = −a/b; without noise both exactly.  The
    standard errors are calibrated: over 400 noisy data sets the z-scores (λ̂ − λ)/se and
    (ρ̃0̂ − ρ̃0)/se have unit spread (a t distribution with 23 dof: sd 1.04) and mean 0."""
    lam, rho0 = 120.0, 0.85
    rho = np.linspace(0.95, 1.12, 25)
    z = []
    for _ in range(400):
        f = CF.linear_pressure_fit(rho, lam * (rho - rho0) + rng.standard_normal(len(rho)))
        z.append([(f["lam"] - lam) / f["lam_se"], (f["rho0"] - rho0) / f["rho0_se"]])
    z = np.array(z)
    assert np.all(np.abs(z.mean(0)) < 0.2) and np.all(np.abs(z.std(0) - 1.04) < 0.12)
    g = CF.linear_pressure_fit(rho, lam * (rho - rho0), np.arange(1, 26))
    assert g["lam"] == pytest.approx(lam, rel=1e-10) and g["rho0"] == pytest.approx(rho0)


def test_darcy_drag_recovers_eta_from_the_s45_profile(rng):
    """The incompressible disc of S43–S45 with the horizontal drag law: every cell moves
    at v = αr/2 and ρ_h is uniform, so J_h = ρ_h αr/2; −η ρ_h v = ∂p/∂r (S48) integrates
    to p = (αηρ_h/4)(R_B² − r²) (S45 with ρ_h).  Central differences of that quadratic
    are exact in the interior, so −∂p/∂r = ηJ_h recovers η to round-off; with noise in
    the gradient, within three standard errors."""
    alpha, eta, rho_h, RB = 1.2 / 3600.0, 1.1e4, 0.95, 30.0
    r = np.linspace(2.0, 28.0, 27)
    p = alpha * eta * rho_h / 4.0 * (RB**2 - r**2)
    g = np.gradient(p, r)[1:-1]
    j = (rho_h * alpha * r / 2.0)[1:-1]
    assert CF.darcy_drag(g, j)["eta"] == pytest.approx(eta, rel=1e-10)
    noisy = g * (1.0 + 0.05 * rng.standard_normal(len(g)))
    f = CF.darcy_drag(noisy, j)
    assert abs(f["eta"] - eta) < 3 * f["eta_se"] and f["eta_se"] < 0.05 * eta


def test_footprint_and_comoving_profiles_of_rings():
    """Footprints are stadia 2Rℓ|n_xy| + πR² (a vertical cell: the disc πR²).  A ring of
    12 horizontal tangential cells (ℓ = 1) at radius 6 and 20 vertical ones at 3, about
    the origin: R_B = √(6² + (ℓ/2)²) + R (the tangential cells' ends), and the two rings
    land in the co-moving bins of y = r − R_B that hold them, with those footprint sums
    and the given per-cell pressures."""
    rh, nh, lh = S.ring((0, 0), 6.0, 12, vertical=False)
    rv, nv, lv = S.ring((0, 0), 3.0, 20)
    fr = S.cells(np.vstack([rh, rv]), np.vstack([nh, nv]), np.r_[lh, lv])
    a = CF.footprint_area(fr["n"], fr["l"], R)
    assert a[:12] == pytest.approx(np.full(12, 2 * R * 1.0 + math.pi * R**2))
    assert a[12:] == pytest.approx(np.full(20, math.pi * R**2))
    edges = -np.arange(12.0, -0.5, -1.0)
    pr = np.r_[np.full(12, 5.0), np.full(20, 30.0)]
    P = CF.comoving_profiles(fr, R, edges, pressure=pr, friction=np.ones(32))
    RB = math.hypot(6.0, 0.5) + R
    assert P["R_B"] == pytest.approx(RB)
    kh = int(np.digitize(6.0 - RB, edges) - 1)
    kv = int(np.digitize(3.0 - RB, edges) - 1)
    assert P["n_h"][kh] == 12 and P["n_v"][kv] == 20 and P["n_h"].sum() == 12
    assert P["a_h"][kh] == pytest.approx(12 * a[0]) and P["a_v"][kv] == pytest.approx(20 * a[-1])
    assert P["p_sum_h"][kh] == pytest.approx(60.0) and P["p_sum"][kv] == pytest.approx(600.0)
    ri, ro = RB + edges[kh], RB + edges[kh + 1]
    assert P["area"][kh] == pytest.approx(math.pi * (ro**2 - ri**2))
    assert P["k_sum"].sum() == pytest.approx(32.0)


def test_tracked_flux_of_a_ring_moving_outwards():
    """12 horizontal cells on a ring of radius r0 that moves out by vΔt between frames
    (same ids), plus a fixed outer ring of vertical cells that sets R_B: every cell's
    radial velocity is v, so the bin holding the midpoint radius r0 + vΔt/2 has
    J_h = 12·a_h·v/(annulus area) and every other bin 0.  A cell that divided is
    followed through the mean of its two daughters (parent field)."""
    dt, v, r0 = 300.0, 3.0 / 3600.0, 5.0
    out_r, out_n, out_l = S.ring((0, 0), 10.0, 40)

    def frame(rad, t, split=False):
        rh, nh, lh = S.ring((0, 0), rad, 12, vertical=False)
        fr = S.cells(np.vstack([rh, out_r]), np.vstack([nh, out_n]), np.r_[lh, out_l])
        fr["id"], fr["t"] = np.arange(52), t
        if split:                                   # cell 0 divided into ids 100, 101
            d = np.array([[0.0, 0.3, 0.0], [0.0, -0.3, 0.0]])
            keep = np.arange(1, 52)
            fr = {k: (fr[k][keep] if k != "t" else t) for k in fr}
            for k, val in (("r", fr_r0 + d), ("n", np.tile(nh[0], (2, 1))), ("l", [0.5, 0.5]),
                           ("alpha", [1e-4] * 2), ("id", [100, 101]), ("parent", [0, 0]),
                           ("t_birth", [t] * 2)):
                fr[k] = np.concatenate([fr[k], np.asarray(val, fr[k].dtype)])
        return fr

    fa = frame(r0, 0.0)
    rb1, _, _ = S.ring((0, 0), r0 + v * dt, 12, vertical=False)
    fr_r0 = rb1[0]
    fb = frame(r0 + v * dt, dt, split=True)
    edges = -np.arange(12.0, -0.5, -1.0)
    P = CF.comoving_profiles(fa, R, edges)
    f = CF.tracked_flux(fa, fb, R, edges)
    RB = 10.0 + R
    k = int(np.digitize(r0 + v * dt / 2 - RB, edges) - 1)
    a_h = 2 * R * 1.0 + math.pi * R**2
    assert f["n"][k] == 12 and f["n"].sum() == 12
    assert f["j_h"][k] == pytest.approx(12 * a_h * v / P["area"][k], rel=1e-6)
    others = np.delete(f["j_h"], k)
    assert np.all(others[np.isfinite(others)] == 0.0)


def test_verticalization_counts_by_id_and_through_daughters():
    """Frame a: 6 horizontal surface cells near the centre (ids 0–5), 40 vertical ones on
    an outer ring (ids 10–49).  Frame b: cells 0 and 1 vertical, 2 and 3 still horizontal,
    cell 4 divided into one vertical and one horizontal daughter (counts ½), cell 5 gone
    (removed: not at risk).  So 5 at risk and 2.5 transitions; with y_max below the inner
    cells none is at risk."""
    xy = [[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [2.0, 0, 0], [-2.0, 0, 0]]
    hz = np.array(xy) + [0, 0, R - 0.05]
    rv, nv, lv = S.ring((0, 0), 10.0, 40)
    fa = S.cells(np.vstack([hz, rv]), np.vstack([np.tile([1.0, 0, 0], (6, 1)), nv]),
                 np.r_[[1.0] * 6, lv], ids=np.r_[0:6, 10:50])
    up = np.array([0, 0, 1.0])
    nb = np.vstack([up, up, [1.0, 0, 0], [1.0, 0, 0], up, [1.0, 0, 0], nv])
    rb = np.vstack([hz[:4], hz[4], hz[4], rv])
    fb = S.cells(rb, nb, np.r_[[1.0] * 6, lv], ids=np.r_[0:4, 60, 61, 10:50])
    fb["parent"] = np.r_[[-1] * 4, 4, 4, [-1] * 40]
    assert CF.verticalization_counts(fa, fb, R, y_max=0.0) == (5.0, 2.5)
    assert CF.verticalization_counts(fa, fb, R, y_max=-10.0) == (0.0, 0.0)


def test_continuum_document_parses_with_the_measured_units():
    """The fitted values go into a dimensional config that `parse_continuum_config`
    accepts: α, β in 1/h (×3600 of the 1/s values), λ in pN/μm, η (friction per area,
    pN·s/μm³) as eta_Pa_s with drag_length_um = 1, so the model's D = λ/η equals the
    measured λ/η, and dx = ℓ/20 with ℓ = √(λ/(ηα))."""
    from biofilm_jax.config import parse_continuum_config

    v = {"alpha": 1.15 / 3600, "beta": 1.6 / 3600, "lam": 83.0, "eta": 1.1e4, "rho0": 0.7,
         "rho_t": 0.97, "xi": 0.41}
    doc = CF.continuum_document(v, geometry="radial", t_final_h=10.0)
    cfg = parse_continuum_config(doc)
    assert float(cfg.params.lam / cfg.params.eta) == pytest.approx(83.0 / 1.1e4, rel=1e-12)
    assert float(cfg.params.alpha) == pytest.approx(1.15 / 3600, rel=1e-12)
    assert cfg.model.geometry == "radial" and float(cfg.params.xi) == pytest.approx(0.41)
    ell = math.sqrt(83.0 / 1.1e4 / (1.15 / 3600))
    assert cfg.numerics.dx == pytest.approx(ell / 20)


@pytest.mark.slow
def test_fitted_continuum_reproduces_the_isobaric_closed_form():
    """Nondimensional Fig. 11b values in dimensional clothes (α = 1/h, λ = η = 1, so
    D = 1 μm²/s and ℓ = 60 μm): the exact isobaric speed (docs/continuum.md) is
    0.8439037 ℓα = 50.634 μm/h, which the planar PDE run of `run_fitted_continuum`
    reproduces within 1 % and its travelling front to 10⁻⁶."""
    v = {"alpha": 1 / 3600, "beta": 2.5 / 3600, "lam": 1.0, "eta": 1.0, "rho0": 1.0,
         "rho_t": 1.5, "xi": 0.5}
    c = CF.run_fitted_continuum(v, geometry="planar", t_final_h=30.0)
    exact = 0.8439037 * 60.0
    assert c["result"]["c_star_front_out"] == pytest.approx(exact, rel=1e-6)
    assert c["result"]["c_star_out"] == pytest.approx(exact, rel=1e-2)


@pytest.fixture(scope="module")
def default_fit(tmp_path_factory):
    from biofilm_jax.cli import main as cli_main

    path = tmp_path_factory.mktemp("cfit") / "default.h5"
    assert cli_main(["run", "configs/default.toml", "--out", str(path), "--quiet"]) == 0
    return CF.fit_parameters(CF.measure_run(path), n_boot=50), path


@pytest.mark.slow
def test_default_run_alpha_matches_the_division_rate(default_fit):
    """Before the onset every surface cell is horizontal and grows; the number of cells
    ever born, founders + 2·divisions, grows at the same population rate as their
    footprint (a stable size distribution), so the footprint α and the exponential rate
    of the division count over the same window agree (within 5 %), and both are
    below the per-cell volume rate of S2 (mothers hold more volume than two newborns)."""
    from biofilm_jax.analysis import open_run

    fit, path = default_fit
    rf = open_run(path)
    t0, t1 = (x * 3600 for x in fit["alpha_window_h"])
    m = (rf.times >= t0 - 1) & (rf.times <= t1 + 1)
    born = CF.exponential_rate(rf.times[m], 1 + 2 * rf.n_divisions[m])
    assert fit["alpha"] == pytest.approx(born["rate"], rel=0.05)
    assert fit["alpha"] < fit["alpha_cells"]


@pytest.mark.slow
def test_default_run_parameters_are_consistent(default_fit):
    """On the default run: S50 p_t = λ(ρ̃t − ρ̃0) holds within the errors (2.5 σ, the
    three measured independently), the Darcy η is within a factor 3 of the drag the
    agent model's own surface friction S15 implies (Σk₀/Σa), and the run is in the
    non-isobaric regime β(1 − ξ) < α < β in which the interior hazard is β itself."""
    fit, _ = default_fit
    pred = fit["lam"] * (fit["rho_t"] - fit["rho0"])
    err = math.hypot(fit["p_t_se"], pred * math.hypot(fit["lam_se"] / fit["lam"],
                     math.hypot(fit["rho_t_se"], fit["rho0_se"]) / (fit["rho_t"] - fit["rho0"])))
    assert abs(pred - fit["p_t"]) < 2.5 * err
    assert 1 / 3 < fit["eta"] / fit["eta_s15"] < 3
    assert fit["beta"] * (1 - fit["xi"]) < fit["alpha"] < fit["beta"]


def test_interior_decay_recovers_mu_and_beta():
    """A steady front at speed c with J_h = 0 behind the peak: −cρ_h' = (α − β)ρ_h
    (S46 co-moving) gives ρ_h = ρ_peak e^{μ(y − y_p)} with μ = (β − α)/c; the slope of
    ln ρ_h over the window returns μ exactly, hence β = α + μc.  Bins ahead of the peak
    (the edge, rising the other way) must be ignored."""
    alpha, beta, c = 1.15, 2.4, 3.5                          # 1/h, 1/h, μm/h
    mu = (beta - alpha) / c
    y = np.arange(-29.5, 0.0, 1.0)
    rho_h = np.where(y <= -4.5, 0.95 * np.exp(mu * (y + 4.5)), 0.95 * (-y / 4.5))
    f = CF.interior_decay(y, rho_h, rho_t=0.97)
    assert f["n"] >= 4 and f["mu"] == pytest.approx(mu, rel=1e-10)
    assert alpha + f["mu"] * c == pytest.approx(beta, rel=1e-10)
