"""Ensembles of whole runs (biofilm_jax.fit.gradients): forward-mode tangents of the
production stepper against finite differences and S13, the capacity phases, errors.

Small honest runs: one founder, all pairs, dt = 5 s (semi-implicit; the cells rest,
so the step only sets the cost), a few tens of minutes of growth (before any tilt,
where pathwise tangents are valid).
"""

import math

import jax
import numpy as np
import pytest

from biofilm_jax.config import load_config
from biofilm_jax.fit import Ensemble, FitError
from biofilm_jax.fit.gradients import capacity_phases
from biofilm_jax.sim.run import run_dtype

CONFIG = "configs/default.toml"


@pytest.fixture(scope="module")
def cfg():
    run_dtype("float64")
    return load_config(CONFIG, ["run.dtype=float64", "run.dt_s=5"])


def test_height_tangent_is_the_rest_height_law_and_matches_finite_differences(cfg):
    """Before any tilt the cells rest horizontally at z = R − δ0 with δ0 ∝ Σ0^{2/3} (S13),
    so d⟨z⟩/d ln Σ0 = −(2/3) δ0 exactly (the founders start there and the colony, a few
    cells after 40 min and a division, stays there).  The jvp through the whole run (one
    seed; the batch axis is the same vmap as for many) must give it, and match a central difference of the
    same runs (h = 1e-4; the state is smooth in Σ0 here)."""
    ens = Ensemble(cfg, [0], horizon_s=40 * 60.0, frame_s=600.0)
    th = ens.theta0
    out, tan = ens.tangents(th)
    assert np.asarray(out.n_alive)[:, -1].max() >= 2  # a division happened
    delta0 = float(cfg.params.delta0)
    g = np.asarray(tan.height)
    np.testing.assert_allclose(g, -2.0 / 3.0 * delta0, rtol=1e-3)
    h = 1e-4
    fd = (np.asarray(ens.runs(th + h).height) - np.asarray(ens.runs(th - h).height)) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(np.asarray(out.height), float(cfg.params.R) - delta0, rtol=1e-3)
    # no cell is tilted: the soft fraction is the logistic floor σ(−10) and its tangent 0
    assert np.asarray(out.soft).max() < 1e-4 and np.abs(np.asarray(tan.soft)).max() < 1e-12


def test_capacity_phases_cover_the_horizon_and_follow_the_doubling_rule():
    """t_double = 2100 s, 1 founder, margin 1.6: capacity 32 serves until
    2100·log2(20) = 9076 s, 64 until 2100·log2(40) = 11176 s (frames of 120 s: 75 and
    93 frames), the last capacity to the end.  40 founders: 32 and 64 slots serve no
    time (log2(c/64) ≤ 0), 128 until 2100·log2(2) = 2100 s (17 frames)."""
    ph = capacity_phases(120, 120.0, 1, 2100.0, 128)
    assert ph == ((75, 32), (18, 64), (27, 128))
    assert capacity_phases(10, 120.0, 1, 2100.0, 128) == ((10, 32),)
    assert capacity_phases(50, 120.0, 40, 2100.0, 256) == ((17, 128), (33, 256))


def test_bad_param_and_overflow_are_clear_errors(cfg):
    with pytest.raises(FitError, match="not a fittable parameter.*Sigma0"):
        Ensemble(cfg, [0], param="Sigma")
    with pytest.raises(FitError, match="at least one seed"):
        Ensemble(cfg, [])
    with pytest.raises(FitError, match="dtype 'flaot64' is not one of"):
        Ensemble(cfg, [0], dtype="flaot64")  # a typo must not silently run in float32
    with pytest.raises(FitError, match="pairs 'all' is not one of"):
        Ensemble(cfg, [0], pairs="all")
    with pytest.raises(FitError, match="chunk must be >= 1"):
        Ensemble(cfg, [0], chunk=0)
    # 2 slots cannot hold the colony of 90 minutes (the founder's daughters divide at
    # about 70 min: 3–4 cells)
    ens = Ensemble(cfg, [0], horizon_s=90 * 60.0, frame_s=900.0, capacity=2)
    with pytest.raises(FitError, match="outgrew 2 cell slots: raise --capacity"):
        ens.runs(ens.theta0)


@pytest.mark.slow
def test_any_params_leaf_can_be_the_coordinate(cfg):
    """θ = ln E0: the tangent of the height at rest is 0 (S13 holds E_surface, not E0,
    and horizontal cells barely touch), and ln η1: 0 too (drag sets rates, not rest
    states) — while Σ0 is −(2/3)δ0 (above)."""
    for param in ("E0", "eta1"):
        ens = Ensemble(cfg, [0], param=param, horizon_s=20 * 60.0, frame_s=600.0)
        assert ens.theta0 == pytest.approx(math.log(float(getattr(cfg.params, param))))
        _, tan = ens.tangents(ens.theta0)
        assert np.abs(np.asarray(tan.height)).max() < 1e-3 * float(cfg.params.delta0)
