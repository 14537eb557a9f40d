"""A biofilm on a sphere (S95–S98) and on the flat surface (S45): closed forms and a
quadrature check. Lengths, rates and drag in any consistent units."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def sphere_cap_area(r, R):
    """S95: area of the geodesic cap of radius r on a sphere of radius R [length²]."""
    return 2.0 * jnp.pi * R ** 2 * (1.0 - jnp.cos(r / R))


def sphere_velocity(r, R, alpha):
    """Velocity at geodesic distance r of an incompressible biofilm growing at rate α.

    From dA(r)/dt = αA(r) (S95): v = αA/(dA/dr) = αA/(2πR sin(r/R)) = αR tan(r/(2R)),
    the corrected S96. [length/time]
    """
    return alpha * R * jnp.tan(r / (2.0 * R))


def sphere_velocity_S96_printed(r, R, alpha):
    """S96 exactly as printed, v = αA/(2π√(1 − R(1 − A/2πR²)²)) (dimensionally wrong)."""
    A = sphere_cap_area(r, R)
    return alpha * A / (2 * jnp.pi * jnp.sqrt(1 - R * (1 - A / (2 * jnp.pi * R ** 2)) ** 2 + 0j))


def sphere_pressure(r, R_B, R, alpha, eta):
    """S98: p(r) = 2ηαR²[ln cos(r/2R) − ln cos(R_B/2R)] on a sphere [force/length]."""
    return 2.0 * eta * alpha * R ** 2 * (jnp.log(jnp.cos(r / (2 * R)))
                                         - jnp.log(jnp.cos(R_B / (2 * R))))


def sphere_pressure_quadrature(r, R_B, R, alpha, eta, n: int = 64):
    """p(r) = ∫_r^{R_B} η v(s) ds (S97, p(R_B) = 0) with v = αA/A' from the cap area
    S95 (A' by jax.grad), by n-point Gauss–Legendre; independent of the closed form."""
    xg, wg = np.polynomial.legendre.leggauss(n)
    xg, wg = jnp.asarray(xg), jnp.asarray(wg)
    dA = jax.vmap(jax.grad(lambda s: sphere_cap_area(s, R)))
    s = 0.5 * (R_B - r) * xg + 0.5 * (R_B + r)
    v = alpha * sphere_cap_area(s, R) / dA(s)
    return eta * 0.5 * (R_B - r) * jnp.sum(wg * v)


def flat_pressure(r, R_B, alpha, eta):
    """S45: p = (αη/4)(R_B² − r²) on a flat surface [force/length]."""
    return 0.25 * alpha * eta * (R_B ** 2 - r ** 2)

