"""The colony clock in float32 (found by the stress suite, issue 16).

A running sum t ← t + dt in float32 drifts: the spacing of float32 numbers at t is
2^(⌊log2 t⌋ − 23), so at t = 40,000 s (2^15 ≤ t < 2^16) it is 2^-8 ≈ 0.0039 s, and a
step of 1e-3 s — less than half of it — rounds back to t: the clock stopped there, and
at t = 600 s (spacing 2^-14) each step was rounded to a multiple of 6.1e-5 s (1,000
steps advanced it 0.9766 s).  The clock is now t0 + k·dt, one rounding per step, so
after k steps it is within one spacing of t0 + k·dt.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.config import parse_config
from biofilm_jax.sim.colony import StepOptions, new_carry, simulate_dense
from biofilm_jax.sim.state import make_state


@pytest.mark.parametrize("t0", [600.0, 40_000.0])
def test_float32_clock_advances_k_dt(t0):
    cfg = parse_config({"run": {"dtype": "float32", "dt_s": 1e-3}})
    p = cfg.params.astype(jnp.float32)
    cells = make_state(np.array([[0.0, 0.0, 0.768]]), np.array([[1.0, 0.0, 0.0]]), np.array([2.0]), 0.0,
                       capacity=4, dtype=jnp.float32)
    k, dt = 1000, 1e-3
    run = jax.jit(lambda c: simulate_dense(c, p, jnp.float32(dt), jax.random.PRNGKey(0), k, StepOptions()))
    out = run(new_carry(cells, h=dt, t=t0))
    spacing = float(np.spacing(np.float32(t0 + k * dt)))
    assert abs(float(out.t) - (t0 + k * dt)) <= spacing
    assert int(out.steps) == k
