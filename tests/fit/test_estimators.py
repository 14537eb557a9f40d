"""The estimators and the fit loop on an objective whose slope is known in closed form.

`ToyEnsemble` stands in for `fit.Ensemble` (same interface: size, param, theta0,
horizon_s, onsets(thetas, members)): member k's onset is

    t_k(θ) = a_k + b (θ − θ*) + c (θ − θ*)² + η sin(ω θ + φ_k)      (s),

a smooth trend plus a rough member-specific part — a caricature of the chaotic
onset (continuous, but varying on a scale 1/ω far below any useful step).  The
Gaussian-smoothed ensemble objective has the slope

    dJ_σ/dθ = b + 2c (θ − θ*) + η ω e^{−ω²σ²/2} (1/K) Σ_k cos(ω θ + φ_k),

whose last term vanishes for ωσ ≫ 1 (here ωσ = 200); that is the independent
number the estimators are checked against.
"""

import math

import numpy as np
import pytest

from biofilm_jax.fit import FitError, fit_onset, finite_difference, smoothed
from biofilm_jax.fit.estimators import draws

HOUR = 3600.0


class ToyEnsemble:
    param = "Sigma0"
    horizon_s = 10 * HOUR

    def __init__(self, K, seed, b=-1.0 * HOUR, c=0.2 * HOUR, eta=0.05 * HOUR, omega=2000.0, theta_star=0.0):
        rng = np.random.default_rng(seed)
        self.a = 3 * HOUR + 0.1 * HOUR * rng.standard_normal(K)
        self.phi = rng.uniform(0, 2 * np.pi, K)
        self.b, self.c, self.eta, self.omega, self.theta_star = b, c, eta, omega, theta_star
        self.size, self.theta0, self.calls = K, 0.0, 0

    def onsets(self, thetas, members=None):
        self.calls += 1
        th = np.asarray(thetas, float).reshape(-1)
        m = np.arange(self.size) if members is None else np.asarray(members).reshape(-1)
        th = np.broadcast_to(th, m.shape)
        x = th - self.theta_star
        return self.a[m] + self.b * x + self.c * x**2 + self.eta * np.sin(self.omega * th + self.phi[m])

    def slope(self, theta):
        return self.b + 2 * self.c * (theta - self.theta_star)


@pytest.mark.parametrize("theta", [-0.5, 0.0, 0.4])
def test_smoothed_gradient_matches_the_closed_form_slope_within_its_error(theta):
    """Antithetic ES (eq. 4) with σ = 0.1, K = 64 members × M = 4 draws: within 3 of its
    own standard errors of the closed-form slope, and that error is small enough (below
    10 % of |slope|) that a factor-of-two mistake would fail."""
    ens = ToyEnsemble(64, seed=1)
    e = smoothed(ens, theta, 0.1, draws(64, 4))
    exact = ens.slope(theta)
    assert e.n_runs == 2 * 64 * 4
    assert e.grad_se < 0.1 * abs(exact)
    assert abs(e.grad - exact) < 3 * e.grad_se
    # the pair averages estimate J_σ(θ) = mean(a) + b x + c (x² + σ²) (the sine averages out)
    x = theta - ens.theta_star
    assert abs(e.value - (ens.a.mean() + ens.b * x + ens.c * (x**2 + 0.01))) < 3 * e.value_se


def test_finite_differences_need_a_step_beyond_the_rough_scale():
    """Central differences of the same ensemble: with h ≫ 1/ω they agree with the
    smoothed slope (to O(c·0) — exact for the quadratic trend — plus the rough part
    η/h); with h ≪ 1/ω they measure the rough part, η ω ~ 100 h per unit θ here,
    so the per-member slopes spread as η ω/√2 (the standard deviation of η ω cos over
    uniform phases) and their mean is useless: its error is many times the slope."""
    ens = ToyEnsemble(64, seed=2)
    coarse = finite_difference(ens, 0.2, 0.2)
    assert abs(coarse.grad - ens.slope(0.2)) < 3 * coarse.grad_se + 1e-9
    fine = finite_difference(ens, 0.2, 1e-6)
    assert np.std(fine.per_member) == pytest.approx(ens.eta * ens.omega / math.sqrt(2), rel=0.3)
    assert fine.grad_se > 5 * abs(ens.slope(0.2))


@pytest.mark.parametrize("start_factor", [0.5, 2.0])
def test_fit_recovers_theta_true_from_both_starts(start_factor):
    """Target: the mean onset at θ_true = ln 1.3 of an *independent* toy ensemble (other
    a_k, other phases; same trend).  The fit (16 members) must recover θ_true within
    3 of the combined uncertainty √2 σ_θ (σ_θ = SE(J)/|ĝ|, the fit's own; the target's
    ensemble, of the same size, has the same) and within 10 %."""
    theta_true = math.log(1.3)
    target = float(ToyEnsemble(16, seed=99).onsets(theta_true).mean())
    ens = ToyEnsemble(16, seed=3)
    res = fit_onset(ens, target, start=1.3 * start_factor, sigma=0.1, n_draws=2)
    assert res.converged and res.iterations <= 15
    assert res.theta_se > 0
    assert abs(res.theta - theta_true) < 3 * math.sqrt(2) * res.theta_se
    assert abs(res.value / 1.3 - 1) < 0.1
    assert [h["iteration"] for h in res.history] == list(range(res.iterations))


def test_unreachable_target_and_bad_numbers_are_clear_errors():
    ens = ToyEnsemble(8, seed=4)
    with pytest.raises(FitError, match="unreachable within the horizon"):
        fit_onset(ens, 12 * HOUR)
    with pytest.raises(FitError, match="must be a positive"):
        fit_onset(ens, -1.0)
    with pytest.raises(FitError, match="outside the bounds"):
        fit_onset(ens, 3 * HOUR, start=1e3)
    # 9 h is inside the horizon but beyond any onset the trend reaches: no convergence
    with pytest.raises(FitError, match="unreachable"):
        fit_onset(ens, 9 * HOUR, max_iter=6)



def test_weighted_scan_slope_is_the_closed_form_slope_and_its_differences_plateau():
    """Eq. (6) on the toy: for the quadratic trend the Gaussian-weighted LS slope over a
    symmetric grid is J'(θ) = b + 2c(θ − θ*) exactly (the even part of d drops out of
    Σ w (d − d̄) d² on a symmetric grid), so with the rough part off it is exact to
    round-off, and with it on (η = 0.05 h, ω = 2000: slope amplitude ηω ≫ b per member)
    it is within 3 of its own error of the closed form; the central differences of the
    same scan with h ≥ 0.1 are within 3 errors of it too (the plateau)."""
    from biofilm_jax.fit import weighted_slope
    from biofilm_jax.fit.estimators import scan, scan_slopes

    smooth = ToyEnsemble(8, seed=7, eta=0.0)
    e = weighted_slope(smooth, 0.3, 0.2)
    assert e.n_runs == 17 * 8 and e.grad == pytest.approx(smooth.slope(0.3), rel=1e-9)
    ens = ToyEnsemble(64, seed=8)
    e = weighted_slope(ens, 0.3, 0.2)
    assert abs(e.grad - ens.slope(0.3)) < 3 * e.grad_se and e.grad_se < 0.1 * abs(ens.slope(0.3))
    d = np.arange(-8, 9) * 0.05
    fd, _ = scan_slopes(d, scan(ens, 0.3, d), 0.2)
    assert sorted(fd) == pytest.approx([0.05 * k for k in range(1, 9)])
    for h, g in fd.items():
        if h >= 0.1:
            exact = ens.b + 2 * ens.c * (0.3 - ens.theta_star)
            assert abs(g.mean() - exact) < 3 * g.std(ddof=1) / 8 + 1e-9, h


def test_smoothed_slope_is_exact_for_a_linear_objective_whatever_the_fixed_draws():
    """Eq. (4) is self-normalised (divided by Σ ε², not by KM): for J linear in θ the
    antithetic differences are exactly 2σε·b, so the estimate is b for any fixed draws —
    the textbook 1/KM form would give b times the draws' sample mean of ε², 0.66 for
    the 32 default draws (the 34 % low slopes measured on the simulator)."""
    ens = ToyEnsemble(32, seed=5, c=0.0, eta=0.0)
    eps = draws(32, 1)
    assert abs(np.mean(eps**2) - 1) > 0.3  # the draws are far from their expectation
    e = smoothed(ens, 0.2, 0.2, eps)
    assert e.grad == pytest.approx(ens.b, rel=1e-9)
