"""3-vectors as triples of arrays (x, y, z): the per-pair and per-cell math on columns.

The pair terms of the step work on M listed pairs.  Written on (M, 3) arrays (or as
vmapped (3,)-vector code), every dot product becomes a batched ``dot_general`` or a
reduction over the minor axis, and every broadcast a (M, 3) temporary; on XLA:CPU each
is a kernel of its own that the element-wise work around it cannot fuse into, and
their transposes in ``jax.grad`` cost as much again.  The same arithmetic on three
(M,) columns fuses into a few loops: the contact forces, the Gauss–Newton blocks and
the kink terms ran 2–4× faster (benchmarks/profile_step.py, docs/performance.md).

A *triple* is a tuple of three arrays of one shape (or of scalars); `cols` and `stack`
convert from and to (..., 3) arrays.  Sums are taken left to right, x + y + z, as
XLA sums the 3 elements of a minor axis.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["cols", "stack", "dot", "cross", "add", "sub", "scale", "norm"]


def cols(u):
    """(..., 3) array → triple of (...) arrays."""
    return u[..., 0], u[..., 1], u[..., 2]


def stack(u):
    """Triple of (...) arrays → (..., 3) array."""
    return jnp.stack(u, -1)


def dot(u, v):
    """u·v of two triples → (...)."""
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def cross(u, v):
    """u × v of two triples → triple."""
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def add(u, v):
    """u + v → triple."""
    return tuple(a + b for a, b in zip(u, v))


def sub(u, v):
    """u − v → triple."""
    return tuple(a - b for a, b in zip(u, v))


def scale(s, u):
    """s u (s an array of the triple's shape, or a scalar) → triple."""
    return tuple(s * a for a in u)


def norm(u):
    """|u| of a triple (no special care at 0: see `safe.safe_norm`)."""
    return jnp.sqrt(dot(u, u))
