r"""One cell on the surface: its state, its energy E_s (S12) and its rest state (S13).

Generalized coordinates.  One cell of cylinder length ℓ (μm), centre
r = (0, 0, z), orientation n = (cos θ, 0, sin θ).  Its rest state (no load) is
θ = 0 and z0 = R − δ0, with δ0 found by minimising the energy in z
(`equilibrium_height`; the tests check it equals S13, `params.delta0_from_sigma0`).

The energy is the simulator's `physics.surface.surface_energy` (for one cell the
whole of `physics.energy.total_energy`), never a re-derivation.

Kinks.  Where an end of the centre line is exactly on the surface (δ = 0) E_s has
a kink (the contact-length term of S11) and, at exactly δ = 0, the gradient of
`surface_energy` is neither one-sided derivative (the √δ node branch of its
quadrature is cut with a zero gradient); the functions of this package step off
such points (`at_end_contact`) and treat the kink explicitly where an
equilibrium sits on it.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from ...physics.surface import surface_energy
from .search import bisect

__all__ = ["cell_state", "surface_energy_zt", "at_end_contact", "equilibrium_height",
           "rest_height", "lift_angle"]


def cell_state(z, theta, l):
    """One cell at height z (μm), elevation θ (rad) in the xz plane, length ℓ (μm).

    Returns r (1, 3), n (1, 3) = (cos θ, 0, sin θ), l (1,), the arrays the
    simulator's functions take.
    """
    z, theta, l = jnp.asarray(z), jnp.asarray(theta), jnp.asarray(l)
    zero = jnp.zeros_like(z * theta)
    r = jnp.stack([zero, zero, z + zero])[None]
    n = jnp.stack([jnp.cos(theta) + zero, zero, jnp.sin(theta) + zero])[None]
    return r, n, jnp.reshape(l, (1,))


def surface_energy_zt(z, theta, l, params):
    """E_s(z, θ) of S12 (pN·μm): the simulator's `surface.surface_energy` of one cell.

    Scalars z (μm), θ (rad), ℓ (μm).  A single cell has no cell–cell term, so this
    equals `energy.total_energy` of the one-cell system (tested); calling the
    surface term directly keeps the compiled programs small.
    """
    r, n, l1 = cell_state(z, theta, l)
    return surface_energy(r, n, l1, params)[0]


def at_end_contact(z, theta, l, R):
    """True where an end of the centre line lies exactly on the surface (δ = 0).

    There E_s has a kink (the contact length of S11) and, at exactly δ = 0, the
    gradient of `surface.surface_energy` is not either one-sided derivative (the
    quadrature's √δ branch drops a finite term); callers step off that point.
    Scalars or broadcastable arrays z, ℓ, R (μm), θ (rad); returns bool.
    """
    m = R - z
    half = 0.5 * l * jnp.sin(theta)
    return (m + half == 0) | (m - half == 0)


@partial(jax.jit, static_argnames=("n_iter",))
def equilibrium_height(theta, l, params, n_iter=60):
    """Height z*(θ) (μm) minimising E_s(z, θ) (S12) at fixed θ: the centre free in z.

    Bisection on ∂E_s/∂z between a deep state (deepest end 0.9 R in the surface,
    where repulsion wins) and a barely touching one (deepest end 10⁻¹² R in,
    where adhesion wins, for Σ0 > 0).  Bisection, not Newton, because E_s has a
    kink where an end leaves the surface (the contact-length term of S11) and
    the minimiser can sit on it.  Scalar θ (rad), ℓ (μm); vmap for batches.
    """
    R = params.R
    top = R + 0.5 * l * jnp.abs(jnp.sin(theta))  # deepest end exactly at z = 0
    dEdz = jax.grad(surface_energy_zt, argnums=0)

    def energy_falls_upwards(z):
        at = jnp.where(at_end_contact(z, theta, l, R), z + 1e-12 * R, z)
        return dEdz(at, theta, l, params) < 0

    return bisect(energy_falls_upwards, top - 0.9 * R, top - 1e-12 * R, n_iter)


@jax.jit
def rest_height(l, params):
    """Rest height z0 = R − δ0 (μm) of a horizontal cell of length ℓ (μm), from the energy.

    Equal to S13's δ0 (`params.delta0_from_sigma0`) to round-off (tested).
    """
    return equilibrium_height(jnp.zeros_like(jnp.asarray(l)), l, params)


def lift_angle(l, params):
    """θ_l = asin(2δ0/ℓ) (rad): an end of a cell pivoting about its fixed centre lifts off (S41).

    δ0 from the energy (`rest_height`); ℓ in μm, scalar or array.
    """
    delta0 = params.R - rest_height(l, params)
    return jnp.arcsin(jnp.minimum(2.0 * delta0 / l, 1.0))
