"""Loops of pure step functions, composed once (after jax-cfd's ``repeated`` / ``trajectory``).

Every time loop in the package is one of these two: `repeated` runs a step n times
and keeps only the end; `trajectory` runs ``n_outer`` blocks of ``n_inner`` steps and
keeps an observation after each block (the inner steps are discarded, so memory is
O(n_outer), not O(n_inner · n_outer)).  Both are ``lax.scan``: they trace the step once,
are jit-, vmap- and (forward- and reverse-mode) differentiable.
"""

from __future__ import annotations

from typing import Callable

import jax

__all__ = ["repeated", "trajectory", "any_member"]


def any_member(flag, axis: str | None):
    """A step's skip condition (a bool scalar, e.g. "some cell divides") in a batch.

    Under ``jax.vmap`` a ``lax.cond`` whose predicate differs between members becomes a
    ``select`` that runs *both* branches for every member, every step; ORed over the
    members of the vmapped ``axis`` (``lax.psum``, an unbatched value) it stays a real
    branch, taken for the whole batch when any member needs it (both branches give the
    same result for a member that does not, so only round-off changes).  ``axis=None``
    (a single run): ``flag`` itself.
    """
    if axis is None:
        return flag
    import jax.numpy as jnp

    return jax.lax.psum(jnp.asarray(flag, jnp.int32), axis) > 0


def repeated(step: Callable, n_steps: int) -> Callable:
    """``carry -> step(step(...step(carry)))`` (n_steps times, one ``lax.scan``)."""

    def run(carry):
        def body(c, _):
            return step(c), None

        carry, _ = jax.lax.scan(body, carry, None, length=n_steps)
        return carry

    return run


def trajectory(step: Callable, n_inner: int, n_outer: int, observe: Callable = lambda c: c) -> Callable:
    """``carry -> (carry_end, observations)``: n_outer blocks of n_inner steps, and
    ``observe(carry)`` after each block (stacked along a new leading axis of length n_outer)."""
    block = repeated(step, n_inner)

    def run(carry):
        def body(c, _):
            c = block(c)
            return c, observe(c)

        return jax.lax.scan(body, carry, None, length=n_outer)

    return run
