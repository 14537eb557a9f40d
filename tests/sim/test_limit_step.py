"""The per-cell trust region of a step (`schemes.limit_step`, ``run.max_step_R``), float64.

Derivations (from the definition, not from the code under test):

* A cell whose step moves a point of its centre line by m > c (m = |Δr| + (ℓ/2)|Δn|,
  `contacts.centre_line_move`) takes s = c/m of the step: r' − r = s Δr exactly, so the
  direction of Δr is kept and |r' − r| = s |Δr|; n' = p/|p| with p = n + sΔn, Δn = n1 − n
  and n1 the scheme's unit orientation.  Bound on |n' − n|: |p/|p| − n|² − |p − n|²/|p|²
  = (|p| − 1)(|p| + 1 − 2 p·n)/|p|², which is ≤ 0 since |p| ≤ 1 (p lies on the chord
  from n to n1) and p·n ≤ |p|; so |n' − n| ≤ s|Δn|/|p|, and |p| ≥ cos(θ/2) (the chord's
  distance from the origin), θ the angle between n and n1.  Hence the new move lies in
  [s|Δr|, c / cos(θ/2)].
* Every other cell is untouched: bit for bit the scheme's r, n and move.
* At η0/η1 = 1e-7 the lifted cell of docs/coupled.md (its (z, n_z) surface Hessian
  indefinite, clipped, so its step is explicit in that mode with amplification > 10³ —
  `tests/sim/test_coupled.py` shows the unlimited step moves it > 2 R) takes steps of
  at most c / cos(θ/2) each with the limit (θ its turn in that step), and the run's
  status stays clear.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.config import ConfigError, load_config
from biofilm_jax.params import default_params
from biofilm_jax.sim.colony import StepOptions, new_carry, simulate_dense
from biofilm_jax.sim.contacts import centre_line_move
from biofilm_jax.sim.schemes import Advance, limit_step
from biofilm_jax.sim.state import make_state

jax.config.update("jax_enable_x64", True)

R, Z_REST = 0.8, 0.8 - 0.04 * 0.8


def test_limit_step_scales_only_the_cells_that_move_too_far():
    r = np.array([[0.0, 0.0, 0.8], [5.0, 0.0, 0.8], [9.0, 0.0, 0.8], [0.0, 0.0, 0.0]])
    n = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]])
    l = np.array([2.0, 2.0, 3.0, 2.0])
    cells = make_state(r, n, l, 0.0, capacity=4, dtype=jnp.float64)
    cells = cells.replace(alive=jnp.array([True, True, True, False]))
    dr = jnp.array([[3.0, 1.0, 0.5], [0.01, 0.02, 0.0], [0.0, 0.0, 0.0], [50.0, 0, 0]])
    dn = jnp.array([[0.0, 0.6, 0.8], [0.0, 0.0, 0.01], [0.0, 0.2, 0.0], [0, 0, 0]])  # ⟂ n
    n1 = cells.n + dn
    n1 = n1 / jnp.linalg.norm(n1, axis=-1, keepdims=True)
    adv = Advance(cells.r + dr, n1, None, centre_line_move(dr, n1 - cells.n, cells.l), jnp.float64(2.0),
                  jnp.int32(1), jnp.asarray(False))
    cap = 0.4
    out, k = limit_step(cells, adv, cap)
    assert int(k) == 1  # cell 0 only: cell 2's move is 0.5·3·|Δn'| ≈ 0.29 < cap, slot 3 is dead
    m0 = float(adv.move[0])
    s = cap / m0
    np.testing.assert_allclose(np.asarray(out.r[0] - cells.r[0]), s * np.asarray(dr[0]), rtol=1e-12)
    theta = float(jnp.arccos(jnp.dot(n1[0], cells.n[0])))
    assert s * float(jnp.linalg.norm(dr[0])) <= float(out.move[0]) <= cap / np.cos(theta / 2) * (1 + 1e-12)
    np.testing.assert_allclose(float(jnp.linalg.norm(out.n[0])), 1.0, rtol=1e-14)
    for i in (1, 2, 3):  # the others: the scheme's values, bit for bit
        np.testing.assert_array_equal(np.asarray(out.r[i]), np.asarray(adv.r[i]))
        np.testing.assert_array_equal(np.asarray(out.n[i]), np.asarray(adv.n[i]))
        assert float(out.move[i]) == float(adv.move[i])


def test_the_lifted_cell_at_a_tiny_eta0_takes_bounded_steps():
    p = default_params("quasi3d", dtype=jnp.float64)
    p = p.replace(eta0=1e-7 * p.eta1)
    r = np.array([[0, 0, 0.78], [0.3, 1.35, Z_REST]])
    n = np.array([[1, 0, -0.04], [1, 0, 0]])
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    cells = make_state(r, n, np.array([1.065, 2.0]), 0.0, capacity=4, dtype=jnp.float64)  # α = 0: no growth
    c = 0.5
    step = jax.jit(lambda carry: simulate_dense(carry, p, jnp.float64(2.0), jax.random.PRNGKey(0), 1,
                                                StepOptions(mode="quasi3d", scheme="semi_implicit", max_step=c)))
    carry = new_carry(cells, h=2.0)
    for _ in range(10):  # one step at a time, to bound each step's move by its own turn θ
        out = step(carry)
        cos_half = np.cos(0.5 * np.arccos(np.clip(np.sum(np.asarray(out.cells.n) * np.asarray(carry.cells.n), -1), -1, 1)))
        assert int(out.status) == 0  # no TOO_FAR, nothing non-finite
        assert float(out.max_move) <= c * float(p.R) / float(np.min(cos_half)) * (1 + 1e-9)
        carry = dataclasses.replace(out, max_move=jnp.zeros_like(out.max_move))
    assert int(out.n_limited) >= 1
    assert np.all(np.isfinite(np.asarray(out.cells.r))) and np.all(np.isfinite(np.asarray(out.cells.n)))


@pytest.mark.parametrize("value, words", [("-0.1", "must be"), ("1.5", "<= 1"), ("nan", "finite")])
def test_max_step_out_of_range_is_one_line_naming_it(value, words):
    with pytest.raises(ConfigError) as e:
        load_config("configs/default.toml", [f"run.max_step_R={value}"])
    msg = str(e.value)
    assert "max_step_R" in msg and words in msg and "\n" not in msg, msg


def test_max_step_reaches_the_step_options():
    from biofilm_jax.sim.run import Run

    run = Run(load_config("configs/small.toml", ["run.max_step_R=0.5"]))
    assert run.opts.max_step == 0.5
    assert Run(load_config("configs/small.toml")).opts.max_step == 0.0
