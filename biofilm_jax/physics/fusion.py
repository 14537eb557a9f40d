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

Under XLA:CPU's default (fusion) emitters a consumer fusion may take the reduction in
too: the quadrature of `surface.area_moments`, behind a `boundary`, was computed again
for each of the six in-plane entries of a cell's (3, 3) friction (`mobility`), 0.13 ms of
1,280 cells' friction against 0.05.  `materialize` is the stronger boundary: a
scatter-add of the value into zeros at its own indices, which XLA:CPU never fuses
into a consumer.  It too is exact (0 + x) and its derivative the identity (a
scatter-add is linear); it costs a serial pass over the value's rows.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["boundary", "materialize"]


def boundary(*xs):
    """Each array of ``xs`` (any shapes and dtype), computed once into memory: a tuple
    of arrays equal to the inputs (x + 0: exact, but for −0 and subnormals; see the
    module docstring)."""
    return tuple(jnp.sum(jnp.stack([x, jnp.zeros_like(x)], -1), -1) for x in xs)


def materialize(x):
    """``x`` (shape (N, ...), any dtype) computed once into memory, even where a consumer
    fusion would take in a `boundary`: 0 + x row by row by a scatter-add (module
    docstring).  Exact but for −0 (→ +0)."""
    return jnp.zeros_like(x).at[jnp.arange(x.shape[0])].add(x)
