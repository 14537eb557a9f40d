"""NaN-safe elementary operations: the one place for the double ``where``.

``jnp.where(ok, sqrt(x), 0)`` has the right value at x = 0 but a NaN
gradient: the derivative of the branch not taken, 0.5/√0 = inf, is
multiplied by the zero cotangent the ``where`` sends it, and inf·0 = NaN.
The cure (jax-md's ``safe_mask``) is to mask *before* the operation too, so
that the singular branch is never evaluated at its singular point:

    where(mask, f(where(mask, x, safe_x)), placeholder)

Convention, for every function here: where the mask is False the value is
the placeholder (a constant) and the gradient with respect to every input is
exactly 0; where it is True value and gradient are those of the plain
operation, bit for bit.  The default masks are the natural domains
(x > 0 for a square root, den > 0 for a division), so an argument at the
singular point (or past it, through round-off) gives the placeholder.

All functions are elementwise on arrays of any shape (``safe_norm`` and
``safe_unit`` reduce over the last axis), keep the input dtype, and work
under ``jit``, ``vmap`` and ``grad``.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["safe_mask", "safe_sqrt", "safe_div", "safe_norm", "safe_unit"]


def safe_mask(mask, fn, operand, placeholder=0.0, safe_operand=1.0):
    """``fn(operand)`` where ``mask``, ``placeholder`` elsewhere, with finite gradients.

    ``fn`` is evaluated at ``safe_operand`` (not at ``operand``) where the mask is
    False, so its singular point never enters the derivative; there the value
    is ``placeholder`` and the gradient 0.

    Args:
      mask: bool array, broadcastable against ``operand``.
      fn: elementwise function, regular at ``safe_operand``.
      operand: array, any shape and unit.
      placeholder: value (or array) where the mask is False.
      safe_operand: stand-in argument of ``fn`` where the mask is False.

    Returns:
      array of ``fn(operand)``'s shape and dtype.
    """
    return jnp.where(mask, fn(jnp.where(mask, operand, safe_operand)), placeholder)


def safe_sqrt(x, mask=None):
    """√x where ``mask`` (default x > 0), 0 elsewhere; gradient 0 there (not inf or NaN).

    Shapes: x any, mask broadcastable; returns x's shape and dtype (unit: √ of x's).
    """
    if mask is None:
        mask = x > 0
    return safe_mask(mask, jnp.sqrt, x)


def safe_div(num, den, mask=None, fill=0.0):
    """num/den where ``mask`` (default den > 0), ``fill`` elsewhere; gradient 0 there.

    Shapes: num, den (and mask) broadcast together; units num's over den's.
    """
    if mask is None:
        mask = den > 0
    return safe_mask(mask, lambda d: num / d, den, fill)


def safe_norm(v):
    """Euclidean norm over the last axis, |v|; 0 with zero gradient at v = 0.

    Shapes: v (..., k) → (...); v's unit.  Away from 0 it equals
    ``sqrt(sum(v * v, -1))`` bit for bit; its gradient there is v/|v|.
    """
    return safe_sqrt(jnp.sum(v * v, axis=-1))


def safe_unit(v):
    """v/|v| over the last axis; v itself (the zero vector) where |v| = 0.

    Shapes: v (..., k) → (..., k), dimensionless.  The gradient is finite at
    v = 0 (there the map is the identity, v/1).
    """
    nv = safe_norm(v)
    return v / jnp.where(nv > 0, nv, 1.0)[..., None]
