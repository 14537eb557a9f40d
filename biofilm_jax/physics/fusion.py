"""Fusion boundaries: values that XLA:CPU must compute once, into memory.

XLA fuses an element-wise producer into each of its consumers, and when a producer
feeds several consumer fusions it is *duplicated* into every one of them.  That is
cheap for a short expression, but a long one — the (z, n_z) surface Hessian of
`stiffness.surface_forces_and_hessian`, ~1,100 operations per cell from automatic
differentiation through the quadrature of `surface` — was computed seven times over,
once in each fusion of `stiffness.psd_2x2` that reads it: twice the run time and
twice the compile time of computing it once.  ``jax.lax.optimization_barrier`` does
not help on XLA:CPU (it is expanded away before fusion).

`boundary` puts a reduction after each value: a sum over a new axis of two, the value
and a zero.  A reduction is where an XLA:CPU fusion ends, so the value is written
once and its consumers read it.  The sum is x + 0 = x exactly (for inf and NaN too;
a −0 becomes +0, and subnormals are flushed to zero as by every XLA:CPU operation),
and its derivative is the identity.  The program around it is the same arithmetic,
but XLA contracts multiply–adds into FMAs per fusion, so moving a fusion's edge
changes results by round-off (≈1e-15 relative in float64 on the surface Hessian).
If a later XLA learns to simplify the reduction away, results stay the same and only
the duplication comes back.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["boundary"]


def boundary(*xs):
    """Each array of ``xs`` (any shapes and dtype), computed once into memory: a tuple
    of arrays equal to the inputs (x + 0: exact, but for −0 and subnormals; see the
    module docstring)."""
    return tuple(jnp.sum(jnp.stack([x, jnp.zeros_like(x)], -1), -1) for x in xs)
