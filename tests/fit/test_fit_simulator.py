"""The estimators and the fit on the simulator itself (slow: a few hundred runs of a
small colony; the full-size numbers are benchmarks/gradient_check.py, docs/fit.md).

Setting: 4 founders (a 2×2 lattice of pitch 3 μm), dt = 5 s, 2.4 h, all pairs up to
96 slots — the onset comes at ~30–50 cells after ~1.5–2.2 h.
"""

import math

import numpy as np
import pytest

from biofilm_jax.config import load_config
from biofilm_jax.fit import Ensemble, finite_difference, fit_onset, pathwise, smoothed
from biofilm_jax.sim.run import run_dtype

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def small():
    run_dtype("float64")
    cfg = load_config("configs/default.toml", ["run.dtype=float64", "init.n_cells=4", "init.spacing_um=3.0",
                                               "run.dt_s=5"])
    return cfg


def test_smoothed_gradient_agrees_with_finite_differences_of_the_same_ensemble(small):
    """At 2× the default Σ0, 8 seeds: the smoothed (ES, σ = 0.15) slope and central
    differences of the same ensemble mean with h = 0.15 and 0.3 agree within 3 of
    their combined standard errors; the pathwise (jvp) slope of the same members does
    not (it is many orders of magnitude off: the tilting instability)."""
    ens = Ensemble(small, range(8), horizon_s=2.4 * 3600, capacity=96)
    th = ens.theta0 + math.log(2.0)
    es = smoothed(ens, th, 0.15)
    for h in (0.15, 0.3):
        fd = finite_difference(ens, th, h)
        assert abs(es.grad - fd.grad) < 3 * math.hypot(es.grad_se, fd.grad_se), (h, es.grad, fd.grad)
    pw = pathwise(ens, th)
    assert abs(pw.grad) > 100 * (abs(es.grad) + 3 * es.grad_se) or not np.isfinite(pw.grad)


def test_synthetic_fit_on_the_simulator_recovers_sigma0_true_from_both_starts(small):
    """Target: smoothed mean onset of seeds 100..107 at Σ0_true = 2 × default; fit with
    seeds 0..7 from 0.5× and 2× Σ0_true (the default and 4× it): within 3√2 σ_θ (fit and target ensembles of
    equal size) and within 10 %."""
    s_true = 2.0 * float(small.params.Sigma0)
    target = smoothed(Ensemble(small, range(100, 108), horizon_s=2.4 * 3600, capacity=96),
                      math.log(s_true), 0.15).value
    ens = Ensemble(small, range(8), horizon_s=2.4 * 3600, capacity=96)
    for start in (0.5, 2.0):
        res = fit_onset(ens, target, start=start * s_true, sigma=0.15)
        assert abs(res.theta - math.log(s_true)) < 3 * math.sqrt(2) * res.theta_se
        assert abs(res.value / s_true - 1) < 0.1
