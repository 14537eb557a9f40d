"""The estimators and the fit on the simulator itself (the full-size numbers are
benchmarks/gradient_check.py, docs/fit.md).

Setting: 4 founders (a 2×2 lattice of pitch 3 μm), dt = 5 s, up to 3 h, capacity up to 192
slots — the onset comes at ~30–50 cells after ~1–2 h, and falls steeply with Σ0
(measured, 32 seeds: 1.98, 1.71, 1.41, 1.00 h at 1, 1.4, 2, 2.8 × default, per-seed
spread ≈ 0.17 h), so Σ0 is identifiable there. A run takes ~0.1 s; one compilation
(batches of 16 members) serves every test of the module.
"""

import math

import numpy as np
import pytest

from biofilm_jax.config import load_config
from biofilm_jax.fit import Ensemble, fit_onset, pathwise, smoothed
from biofilm_jax.sim.run import run_dtype

HORIZON = 3.0 * 3600  # the smoothing reaches 0.5x default from the 1x start: onsets up to ~2.6 h
CAP = 192


@pytest.fixture(scope="module")
def small():
    run_dtype("float64")
    return load_config("configs/default.toml", ["run.dtype=float64", "init.n_cells=4", "init.spacing_um=3.0",
                                                "run.dt_s=5"])


def test_smoothed_gradient_agrees_with_the_slope_of_a_scan_of_the_same_ensemble(small):
    """At 2× the default Σ0, 16 seeds: the smoothed (ES, σ = 0.2) slope and the
    Gaussian-weighted least-squares slope (estimators eq. 6) of a scan of the same
    ensemble mean over θ ± 0.4 in steps of 0.1 agree within 3 combined standard
    errors, and both are clearly negative (larger adhesion, earlier onset: the sign of
    ∂p_t/∂Σ0, S36).  The scan's own central differences with h = 0.2 and 0.3 agree
    with its LS slope and with the ES slope within 3 errors (the plateau)."""
    from biofilm_jax.fit.estimators import scan, scan_slopes

    ens = Ensemble(small, range(16), horizon_s=HORIZON, capacity=CAP)
    th = ens.theta0 + math.log(2.0)
    es = smoothed(ens, th, 0.2)
    # steps of 0.1, half weighted_slope's default σ/4 = 0.05 (measured: LS slope −3,972 ± 282
    # against −4,081 ± 253 s per unit θ with 0.05; ES −3,632 ± 1,490), at half the runs
    d = np.arange(-4, 5) * 0.1
    fd, ls_k = scan_slopes(d, scan(ens, th, d), 0.2)
    ls, ls_se = ls_k.mean(), ls_k.std(ddof=1) / 4
    assert abs(es.grad - ls) < 3 * math.hypot(es.grad_se, ls_se), (es.grad / 3600, ls / 3600)
    assert ls < -3 * ls_se and es.grad < -2 * es.grad_se and es.n_runs == 2 * 16
    for h in (0.2, 0.3):
        g = fd[h]
        assert abs(g.mean() - ls) < 3 * math.hypot(g.std(ddof=1) / 4, ls_se), h
        assert abs(g.mean() - es.grad) < 3 * math.hypot(g.std(ddof=1) / 4, es.grad_se), h  # ES against FD


def test_synthetic_fit_on_the_simulator_recovers_sigma0_true_from_both_starts(small):
    """Target: the mean smooth onset of seeds 100..131 (not used by the fit) at
    Σ0_true = 2 × default; fit with seeds 0..23 from 0.5× and 2× Σ0_true (the default and
    4× it).  The fit must converge, and land within 3√2 σ_θ of Σ0_true (σ_θ its own
    seed-spread uncertainty; √2: the target's ensemble error is as large) and within
    10 %."""
    s_true = 2.0 * float(small.params.Sigma0)
    target = float(Ensemble(small, range(100, 132), horizon_s=HORIZON, capacity=CAP).onsets(math.log(s_true)).mean())
    ens = Ensemble(small, range(24), horizon_s=HORIZON, capacity=CAP)
    for start in (0.5, 2.0):
        res = fit_onset(ens, target, start=start * s_true)
        assert res.converged and 0 < res.theta_se < 0.1
        assert abs(res.theta - math.log(s_true)) < 3 * math.sqrt(2) * res.theta_se, (start, res.value / s_true)
        assert abs(res.value / s_true - 1) < 0.1, (start, res.value / s_true)


@pytest.mark.slow
def test_pathwise_gradient_through_the_onset_is_useless(small):
    """The pathwise (jvp) slope of the same members at 2×: many orders of magnitude
    beyond the smoothed one (the tilting instability, docs/fit.md "Chaos")."""
    ens = Ensemble(small, range(4), horizon_s=HORIZON, capacity=CAP, chunk=4)
    th = ens.theta0 + math.log(2.0)
    es = smoothed(ens, th, 0.2)
    pw = pathwise(ens, th)
    assert abs(pw.grad) > 100 * (abs(es.grad) + 3 * es.grad_se) or not np.isfinite(pw.grad)
