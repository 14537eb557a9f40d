"""Growth S1–S5 and division geometry."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.physics.energy import pair_overlap
from biofilm_jax.physics.growth import alpha_for_ids, daughter_positions, grow_length, time_to_length
from biofilm_jax.params import alpha_from_t_double, default_params, t_double_from_alpha

from conftest import rtol_for


def test_reaches_division_length_at_doubling_time(dtype):
    """Volume doubles-and-divides: from ℓ0 the cell must reach ℓ_div = 2ℓ0 + 2R exactly at
    t_double = ln((10R + 6ℓ0)/(4R + 3ℓ0))/α (S5), i.e. 35 min for the defaults."""
    p = default_params("full3d", dtype=dtype)
    assert float(p.t_double) == pytest.approx(35 * 60, rel=rtol_for(dtype))
    l = grow_length(p.l0, p.alpha_mean, p.t_double, p.R)
    assert l.dtype == dtype
    assert float(l) == pytest.approx(2 * 1.0 + 2 * 0.8, rel=rtol_for(dtype))
    # volume check (S1): V(ℓ_div) − 2 V(ℓ0) is the seed's "modest loss", (4/3)πR³
    V = lambda ll: 4 / 3 * math.pi * 0.8**3 + math.pi * 0.8**2 * ll  # noqa: E731
    assert V(3.6) / V(1.0) == pytest.approx(math.exp(float(p.alpha_mean) * 2100), rel=1e-5)


def test_exact_update_composes(dtype):
    """S4 is the exact flow of S3: n steps of dt equal one step of n·dt."""
    p = default_params("full3d", dtype=dtype)
    l = jnp.asarray(1.0, dtype)
    for _ in range(100):
        l = grow_length(l, p.alpha_mean, 12.0, p.R)
    assert float(l) == pytest.approx(float(grow_length(p.l0, p.alpha_mean, 1200.0, p.R)),
                                     rel=rtol_for(dtype) * 10)
    assert float(time_to_length(p.l0, p.l_div, p.alpha_mean, p.R)) == pytest.approx(
        float(p.t_double), rel=rtol_for(dtype))


def test_alpha_t_double_round_trip():
    a = alpha_from_t_double(2100.0, 0.8, 1.0)
    assert t_double_from_alpha(a, 0.8, 1.0) == pytest.approx(2100.0, rel=1e-14)


@pytest.mark.parametrize("n", [[1.0, 0, 0], [0.6, 0.0, 0.8], [0.0, 0.0, 1.0]])
def test_daughters_touch_but_do_not_overlap(n, dtype):
    """Daughters at r ± (R + ℓ0/2)n with length ℓ0: their centre lines end at r ± R n,
    2R apart along n, so the overlap 2R − d is exactly 0, and their outer caps
    reach r ± (ℓ0 + 2R)n, the mother's extent at ℓ_div = 2ℓ0 + 2R."""
    p = default_params("full3d", dtype=dtype)
    r = jnp.asarray([1.0, -2.0, 0.77], dtype)
    n = jnp.asarray(n, dtype)
    rp, rm = daughter_positions(r, n, p.l0, p.R)
    delta = pair_overlap(rp, n, p.l0, rm, n, p.l0, p.R)
    assert abs(float(delta)) <= 1e-12 if dtype == jnp.float64 else abs(float(delta)) <= 1e-6
    outer = rp + (p.l0 / 2 + p.R) * n
    mother_end = r + (p.l_div / 2 + p.R) * n
    assert np.allclose(np.asarray(outer), np.asarray(mother_end), atol=rtol_for(dtype))


def test_alpha_sampling_statistics():
    p = default_params("full3d", dtype=jnp.float64).replace(alpha_mean=jnp.float64(1.0),
                                                              alpha_sd=jnp.float64(0.2))
    a = alpha_for_ids(jax.random.PRNGKey(0), jnp.arange(200_000), p)
    assert float(a.mean()) == pytest.approx(1.0, abs=3 * 0.2 / math.sqrt(2e5) * 2)
    assert float(a.std()) == pytest.approx(0.2, rel=0.01)
    assert float(a.min()) > 0
