"""The smooth and hard onsets (biofilm_jax.fit.onset)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.analysis.frame import onset_time
from biofilm_jax.fit import hard_onset, hard_vertical_fraction, smooth_onset, soft_vertical_fraction


def test_smooth_onset_interpolates_the_crossing_and_its_derivative_is_the_implicit_function_formula():
    """f(t) = a (t − t0)² for t > t0 (a = 4e-7 s⁻², t0 = 100 s: a rising curve sampled at frames 0, 60, ..., 600 s)
    crosses c = 0.05 between two frames; (2) gives the chord's crossing
    t_{k−1} + Δt (c − f_{k−1})/(f_k − f_{k−1}), computed here by hand.  Its derivative
    in a shift of the curve, f(t) + u·g(t), is the implicit-function formula
    −(g_{k−1} + x (g_k − g_{k−1}))/((f_k − f_{k−1})/Δt) with x the interpolation
    fraction; jax.grad of (2) must equal it, and a central difference of (2)."""
    t = jnp.arange(11.0) * 60.0
    f = jnp.where(t > 100.0, 4e-7 * (t - 100.0) ** 2, 0.0)
    g = jnp.linspace(0.0, 1.0, 11) * 1e-3
    t_on, reached = smooth_onset(t, f, 0.05)
    k = int(np.argmax(np.asarray(f) >= 0.05))
    fk, fm = float(f[k]), float(f[k - 1])
    x = (0.05 - fm) / (fk - fm)
    assert bool(reached) and float(t_on) == pytest.approx(float(t[k - 1]) + 60.0 * x, rel=1e-14)
    ift = -(float(g[k - 1]) + x * float(g[k] - g[k - 1])) / ((fk - fm) / 60.0)
    d = jax.grad(lambda u: smooth_onset(t, f + u * g, 0.05)[0])(0.0)
    assert float(d) == pytest.approx(ift, rel=1e-10)
    h = 1e-3
    fd = (float(smooth_onset(t, f + h * g, 0.05)[0]) - float(smooth_onset(t, f - h * g, 0.05)[0])) / (2 * h)
    assert float(d) == pytest.approx(fd, rel=1e-6)


def test_smooth_onset_edge_cases():
    t = jnp.array([60.0, 120.0, 180.0])
    t_on, reached = smooth_onset(t, jnp.array([0.0, 0.01, 0.02]))
    assert not bool(reached) and float(t_on) == 180.0  # never reached: flagged
    t_on, reached = smooth_onset(t, jnp.array([0.2, 0.3, 0.4]))
    assert bool(reached) and float(t_on) == 60.0  # already above at the first frame


def test_soft_fraction_tends_to_the_hard_one_and_hard_onset_is_the_analysis_rule():
    """Surface cells (z < R) with |n_z| on both sides of 0.5, plus one detached cell
    (z = 5 μm, ignored by both): σ((|n_z| − 0.5)/s) → the step as s → 0, so the soft
    fraction tends to the hard one (2 of 4); at s = 0.05 it is the mean of the logistic
    values, computed by hand.  The hard onset is `analysis.frame.onset_time`."""
    R = 0.8
    nz = np.array([0.0, 0.3, 0.7, 0.95, 0.99])
    n = np.stack([np.sqrt(1 - nz**2), np.zeros(5), nz], 1)
    r = np.array([[0, 0, 0.76], [3, 0, 0.7], [6, 0, 0.7], [9, 0, 0.7], [0, 9, 5.0]])
    l = np.ones(5)
    alive = np.ones(5, bool)
    args = (jnp.asarray(r), jnp.asarray(n), jnp.asarray(l), jnp.asarray(alive), R)
    assert float(hard_vertical_fraction(*args)) == 0.5
    assert float(soft_vertical_fraction(*args, width=1e-4)) == pytest.approx(0.5, abs=1e-12)
    by_hand = np.mean(1 / (1 + np.exp(-(nz[:4] - 0.5) / 0.05)))
    assert float(soft_vertical_fraction(*args)) == pytest.approx(by_hand, rel=1e-12)
    tt, ff = np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.06, 0.2])
    assert hard_onset(tt, ff) == onset_time(tt, ff) == 2.0
