r"""Peeling model of the seed, S38–S42, on the simulator's energy.

A torque τ (pN·μm) about −ŷ (it raises the +x end) acts on the cell.
b3 = ∂²E_s/∂θ² at the rest state (centre fixed), θ0 = τ/b3 (S39–S40), and the
linear threshold τ_t = 2 b3 δ0/ℓ (S41: one end reaches the surface when
(ℓ/2)θ = δ0).  The non-linear thresholds are the largest torque with a stable
equilibrium on the branch that starts at θ = 0, i.e. the first maximum of the
restoring torque g(θ) = dE/dθ, with the centre fixed (`peel_threshold_fixed`,
g = ∂E_s/∂θ at z0) or free in z (`peel_threshold_free`, g = d/dθ min_z E_s).
Beyond it the cell jumps: with the centre fixed to a far branch with one end off
the surface (the other end digs in), with the centre free it tips towards
vertical.  At lift-off the contact-length term πR sin²θ ∫Θ(δ) ds of S11 has a
kink, so g can jump there; the threshold is then the supremum (right limit) of g.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from .cell import at_end_contact, equilibrium_height, lift_angle, rest_height, surface_energy_zt
from .search import bisect, first_maximum

__all__ = ["b3", "tau_t_linear", "restoring_torque_fixed", "restoring_torque_free",
           "peel_threshold_fixed", "peel_threshold_free", "equilibrium_angle"]


@jax.jit
def b3(l, params):
    """b3 = ∂²E_s/∂θ² at the rest state, centre fixed (S40), pN·μm; ℓ (μm) scalar."""
    l = jnp.asarray(l)
    z0 = rest_height(l, params)
    return jax.grad(jax.grad(surface_energy_zt, argnums=1), argnums=1)(
        z0, jnp.zeros_like(z0), l, params)


@jax.jit
def tau_t_linear(l, params):
    """Linear peeling threshold τ_t = 2 b3 δ0/ℓ (S39–S41), pN·μm; ℓ (μm) scalar."""
    l = jnp.asarray(l)
    delta0 = params.R - rest_height(l, params)
    return 2.0 * b3(l, params) * delta0 / l


def restoring_torque_fixed(theta, l, params, z0=None):
    """g(θ) = ∂E_s/∂θ at fixed centre height z0 (μm) (pN·μm): the torque that holds θ (S39).

    Scalars θ (rad), ℓ (μm); z0 defaults to the rest height.
    """
    z0 = rest_height(l, params) if z0 is None else z0
    # exactly at lift-off g jumps; return its right limit there (see cell.at_end_contact)
    theta = jnp.where(at_end_contact(z0, theta, l, params.R), theta * (1 + 1e-12), theta)
    return jax.grad(surface_energy_zt, argnums=1)(z0, theta, l, params)


def restoring_torque_free(theta, l, params):
    """g(θ) = d/dθ min_z E_s(z, θ) (pN·μm): the torque that holds θ, centre free in z (S39).

    Envelope theorem at the minimiser z*(θ) (`equilibrium_height`):
    g = ∂E_s/∂θ(z*, θ) where ∂E_s/∂z = 0.  Where z* sits on the lift-off kink
    z_k(θ) = R − (ℓ/2)|sin θ| (raised end exactly on the surface, a range of θ),
    min_z E_s = E_s(z_k(θ), θ) and g is its total derivative along the kink line,
    taken on the lifted side (z_k + 10⁻¹³R), where E_s is smooth up to the line.
    Scalars θ (rad), ℓ (μm).
    """
    R = params.R
    l = jnp.asarray(l)
    z = equilibrium_height(theta, l, params)
    z_k = R - 0.5 * l * jnp.abs(jnp.sin(theta))
    at_kink = jnp.abs(z - z_k) < 1e-10 * R
    z_s = jnp.where(at_end_contact(z, theta, l, R), z + 1e-12 * R, z)
    g_smooth = jax.grad(surface_energy_zt, argnums=1)(z_s, theta, l, params)
    g_kink = jax.grad(lambda t: surface_energy_zt(
        R - 0.5 * l * jnp.abs(jnp.sin(t)) + 1e-13 * R, t, l, params))(theta)
    return jnp.where(at_kink, g_kink, g_smooth)


def _peel_threshold(g, l, params, span, n_grid, n_rounds):
    """(τ_peel, θ_peel): the first maximum of g on (0, span·θ_l]; NaN if b3 ≤ 0 or none."""
    th_l = lift_angle(l, params)
    x, f, found = first_maximum(g, 0.0, span * th_l, n_grid, n_rounds)
    ok = found & (b3(l, params) > 0)
    return jnp.where(ok, f, jnp.nan), jnp.where(ok, x, jnp.nan)


@partial(jax.jit, static_argnames=("n_grid", "n_rounds"))
def peel_threshold_fixed(l, params, n_grid=121, span=4.0, n_rounds=8):
    """Largest torque (pN·μm) a cell with a fixed centre holds before it peels (S38–S41).

    The first maximum of g(θ) = ∂E_s/∂θ(z0, θ) on (0, span·θ_l] (θ_l = asin 2δ0/ℓ),
    refined by nested grids (the supremum where g jumps at lift-off).  ℓ (μm) scalar.
    Returns (τ_peel, θ_peel) (pN·μm, rad); NaN when the flat state is unstable
    (b3 ≤ 0) or no maximum exists in the range.
    """
    l = jnp.asarray(l)
    z0 = rest_height(l, params)
    return _peel_threshold(lambda t: restoring_torque_fixed(t, l, params, z0), l, params,
                           span, n_grid, n_rounds)


@partial(jax.jit, static_argnames=("n_grid", "n_rounds"))
def peel_threshold_free(l, params, n_grid=121, span=6.0, n_rounds=8):
    """Largest torque (pN·μm) the surface holds with the centre free in z (S38–S41).

    As `peel_threshold_fixed` with g(θ) = d/dθ min_z E_s (`restoring_torque_free`).
    The flat state's stiffness here is b3 − H_zθ²/H_zz = b3 (H_zθ = 0).
    """
    l = jnp.asarray(l)
    return _peel_threshold(lambda t: restoring_torque_free(t, l, params), l, params,
                           span, n_grid, n_rounds)


@partial(jax.jit, static_argnames=("free", "n_iter"))
def equilibrium_angle(tau, l, params, theta_max, free=False, n_iter=80):
    """Stable angle θ_eq (rad) under torque τ (pN·μm) below threshold: g(θ_eq) = τ (S39).

    Bisection on the rising branch of g on [0, theta_max] (theta_max = the peel
    angle, rad); ``free``: the centre free in z (else fixed at z0).  Scalars.
    """
    l = jnp.asarray(l)
    if free:
        g = lambda t: restoring_torque_free(t, l, params)  # noqa: E731
    else:
        z0 = rest_height(l, params)
        g = lambda t: restoring_torque_fixed(t, l, params, z0)  # noqa: E731
    return bisect(lambda t: g(t) < tau, jnp.zeros_like(theta_max), theta_max, n_iter)
