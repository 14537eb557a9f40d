"""`fusion.boundary` must be the identity, bit for bit, on values and gradients.

Derivation: the boundary is sum((x, 0)) = x + 0, which IEEE-754 rounds to x exactly
for every normal x and for ±inf and NaN (a −0 becomes +0; subnormals are flushed to
zero by XLA:CPU in this as in every other operation); its derivative is
d(x + 0)/dx = 1.  So the surface forces and Hessian with the boundary must equal
`psd_2x2` applied to the raw Hessian without it — to round-off, not bit for bit,
because XLA contracts multiply–adds into FMAs per fusion and the boundary moves a
fusion's edge (measured 1.7e-14 relative in float64).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.params import default_params
from biofilm_jax.physics.fusion import boundary
from biofilm_jax.physics.stiffness import (
    psd_2x2,
    surface_forces_and_hessian,
    surface_forces_and_raw_hessian,
)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_boundary_is_bitwise_identity_with_identity_derivative(dtype):
    rng = np.random.default_rng(0)
    x = jnp.asarray(
        np.concatenate([rng.normal(size=50) * 10.0 ** rng.integers(-30, 30, 50),
                        [np.inf, -np.inf, 0.0]]), dtype)
    (y,) = boundary(x)
    assert y.dtype == x.dtype and y.shape == x.shape
    np.testing.assert_array_equal(np.asarray(y), np.asarray(x))
    (nan_out,) = boundary(jnp.asarray([jnp.nan], dtype))
    assert np.isnan(np.asarray(nan_out)).all()
    f = lambda v: jnp.sum(jnp.sin(boundary(v * v)[0]))
    g = lambda v: jnp.sum(jnp.sin(v * v))
    xs = jnp.asarray(rng.normal(size=20), dtype)
    np.testing.assert_array_equal(np.asarray(jax.grad(f)(xs)), np.asarray(jax.grad(g)(xs)))


def test_surface_hessian_with_boundary_equals_psd_of_raw_to_round_off():
    p = default_params()
    # dtype follows the suite (float64 when x64 is on)
    rng = np.random.default_rng(1)
    N = 64
    r = np.c_[rng.uniform(-5, 5, (N, 2)), rng.uniform(0.7, 1.2, N) * p.R]
    n = rng.normal(size=(N, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    l = rng.uniform(1.0, 4.0, N)
    args = tuple(jnp.asarray(a) for a in (r, n, l))
    with_b = jax.jit(surface_forces_and_hessian)(*args, p)
    Fz, Gz, hzz, hzn, hnn = jax.jit(surface_forces_and_raw_hessian)(*args, p)
    without = (Fz, Gz) + tuple(jax.jit(psd_2x2)(hzz, hzn, hnn))
    rtol = 1e-12 if p.R.dtype == jnp.float64 else 1e-5
    for a, b in zip(with_b, without):
        scale = float(jnp.max(jnp.abs(b)))
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=rtol * scale)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_materialize_is_bitwise_identity_with_identity_derivative(dtype):
    # materialize is 0 + x per row (a scatter-add into zeros at its own indices): the
    # same IEEE argument as for the boundary, and a linear map with derivative 1
    from biofilm_jax.physics.fusion import materialize

    rng = np.random.default_rng(2)
    x = jnp.asarray(np.c_[rng.normal(size=(40, 3)) * 10.0 ** rng.integers(-30, 30, (40, 3))], dtype)
    x = x.at[0].set(jnp.asarray([np.inf, -np.inf, np.nan], dtype))
    y = jax.jit(materialize)(x)
    assert y.dtype == x.dtype and y.shape == x.shape
    np.testing.assert_array_equal(np.asarray(y), np.asarray(x))
    f = lambda v: jnp.sum(jnp.sin(materialize(v * v)))
    g = lambda v: jnp.sum(jnp.sin(v * v))
    xs = jnp.asarray(rng.normal(size=(20, 3)), dtype)
    np.testing.assert_array_equal(np.asarray(jax.grad(f)(xs)), np.asarray(jax.grad(g)(xs)))
