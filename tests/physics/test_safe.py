"""NaN-safe operations (physics.safe): plain values away from the singular point,
finite gradients (the documented zero) at it, finite differences where smooth."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.physics.safe import safe_div, safe_mask, safe_norm, safe_sqrt, safe_unit


def _fd(f, x, h):
    """Central finite difference of a scalar function of a scalar."""
    return (f(x + h) - f(x - h)) / (2 * h)


def test_values_equal_plain_ops_away_from_singular_point(dtype, rng):
    x = jnp.asarray(rng.uniform(0.1, 10.0, 50), dtype)
    y = jnp.asarray(rng.uniform(0.1, 10.0, 50), dtype)
    v = jnp.asarray(rng.normal(size=(50, 3)), dtype)
    for got, want in ((safe_sqrt(x), jnp.sqrt(x)), (safe_div(y, x), y / x),
                      (safe_norm(v), jnp.sqrt(jnp.sum(v * v, -1))),
                      (safe_unit(v), v / jnp.sqrt(jnp.sum(v * v, -1))[:, None])):
        assert got.dtype == dtype
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))  # bit for bit


def test_placeholders_at_and_past_the_singular_point(dtype):
    z = jnp.asarray([0.0, -1e-30, -2.0], dtype)
    np.testing.assert_array_equal(np.asarray(safe_sqrt(z)), 0.0)
    np.testing.assert_array_equal(np.asarray(safe_div(jnp.ones_like(z), z)), 0.0)
    np.testing.assert_array_equal(np.asarray(safe_div(1.0, z, fill=jnp.inf)), np.inf)
    np.testing.assert_array_equal(np.asarray(safe_norm(jnp.zeros((2, 3), dtype))), 0.0)
    np.testing.assert_array_equal(np.asarray(safe_unit(jnp.zeros((2, 3), dtype))), 0.0)
    # an explicit mask overrides the natural domain
    x = jnp.asarray([4.0, 9.0], dtype)
    np.testing.assert_array_equal(np.asarray(safe_sqrt(x, jnp.array([True, False]))), [2.0, 0.0])
    np.testing.assert_array_equal(np.asarray(safe_div(x, x, jnp.array([False, True]), fill=7.0)),
                                  [7.0, 1.0])


def test_plain_ops_have_nan_gradients_that_safe_ops_avoid():
    # the reason for the module: the single `where` leaks inf·0 = NaN
    naive = jax.grad(lambda x: jnp.where(x > 0, jnp.sqrt(x), 0.0))(0.0)
    assert np.isnan(naive)
    assert jax.grad(safe_sqrt)(0.0) == 0.0


@pytest.mark.parametrize("x0", [0.0, -3.0])
def test_gradients_at_singular_point_are_zero(x0):
    assert jax.grad(safe_sqrt)(x0) == 0.0
    g_num, g_den = jax.grad(safe_div, argnums=(0, 1))(2.0, x0)
    assert (g_num, g_den) == (0.0, 0.0)
    g = jax.grad(safe_norm)(jnp.zeros(3))
    np.testing.assert_array_equal(np.asarray(g), 0.0)
    J = jax.jacobian(safe_unit)(jnp.zeros(3))
    assert np.all(np.isfinite(np.asarray(J)))
    np.testing.assert_array_equal(np.asarray(J), np.eye(3))  # v/1 at v = 0
    # second derivatives finite too (Hessians of the energy go through these)
    assert jax.grad(jax.grad(safe_sqrt))(x0) == 0.0
    assert np.all(np.asarray(jax.hessian(safe_norm)(jnp.zeros(3))) == 0.0)


def test_gradients_match_finite_differences_where_smooth(rng):
    h = 1e-6
    for x in rng.uniform(0.2, 5.0, 5):
        g = float(jax.grad(safe_sqrt)(x))
        assert g == pytest.approx(float(_fd(safe_sqrt, x, h)), rel=1e-7)
        assert g == pytest.approx(0.5 / np.sqrt(x), rel=1e-12)
        gd = float(jax.grad(safe_div, argnums=1)(1.7, x))
        assert gd == pytest.approx(float(_fd(lambda d: safe_div(1.7, d), x, h)), rel=1e-7)
    for v in rng.normal(size=(5, 3)):
        v = jnp.asarray(v)
        g = np.asarray(jax.grad(safe_norm)(v))
        fd = [_fd(lambda t: safe_norm(v.at[k].set(t)), float(v[k]), h) for k in range(3)]
        np.testing.assert_allclose(g, fd, rtol=1e-7)
        np.testing.assert_allclose(g, np.asarray(v) / np.linalg.norm(v), rtol=1e-12)
        J = np.asarray(jax.jacobian(safe_unit)(v))
        Jfd = np.stack([(np.asarray(safe_unit(v.at[k].add(h))) - np.asarray(safe_unit(v.at[k].add(-h))))
                        / (2 * h) for k in range(3)], -1)
        np.testing.assert_allclose(J, Jfd, rtol=1e-6, atol=1e-9)


def test_safe_mask_general_form():
    x = jnp.asarray([-1.0, 0.0, 0.25])
    f = lambda t: safe_mask(t > 0, lambda u: u ** 1.5, t, placeholder=-9.0)  # noqa: E731
    np.testing.assert_array_equal(np.asarray(f(x)), [-9.0, -9.0, 0.125])
    g = jax.vmap(jax.grad(f))(x)
    np.testing.assert_allclose(np.asarray(g), [0.0, 0.0, 1.5 * 0.5])


def test_under_jit_and_vmap(dtype, rng):
    x = jnp.asarray(np.concatenate([[0.0], rng.uniform(0.1, 2.0, 7)]), dtype)
    g = jax.jit(jax.vmap(jax.grad(safe_sqrt)))(x)
    assert g.dtype == dtype
    assert np.all(np.isfinite(np.asarray(g)))
    assert g[0] == 0.0
