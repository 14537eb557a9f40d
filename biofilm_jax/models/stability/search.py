"""The two one-dimensional searches of the stability models, written once.

`bisect` finds where a predicate changes from True to False (equilibrium heights,
branch angles, equilibrium angles, the tilted branch's height); `first_maximum`
finds the first local maximum of a function by nested grids (peel and tip-over
thresholds).  Both are a ``lax.fori_loop`` of fixed length: jit- and vmap-able,
with one traced copy of the function (small programs, fast compiles).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["bisect", "first_maximum"]


def bisect(below_root, lo, hi, n_iter):
    """Midpoint of [lo, hi] after n_iter halvings towards where ``below_root`` turns False.

    ``below_root(x)`` is True on the lo side of the point sought and False on the
    hi side (e.g. ``g(x) < target`` on a rising branch); each step keeps the half
    in which it changes.  Works also where the function behind the predicate jumps
    (a kink of E_s): the result is then the jump.  lo, hi: scalars (any unit) or
    arrays of one shape; n_iter: static int.  Returns 0.5 (lo + hi) at the end.
    """

    def body(_, b):
        lo, hi = b
        mid = 0.5 * (lo + hi)
        below = below_root(mid)
        return jnp.where(below, mid, lo), jnp.where(below, hi, mid)

    lo, hi = jax.lax.fori_loop(0, n_iter, body, (lo, hi))
    return 0.5 * (lo + hi)


def first_maximum(gfun, lo, hi, n_grid, n_rounds):
    """First local maximum of g on [lo, hi] by nested grids: (x*, g*, found).

    Round 0 evaluates g (vmapped) on n_grid points and takes the first interior
    local maximum x_k; each further round re-grids [x_{k−1}, x_{k+1}] (shrinking
    it by (n_grid − 1)/2) and takes the largest sample.  Works for a smooth
    maximum and for a supremum at an upward jump (approached from the right).
    Scalars lo, hi (x's unit); ``found`` is False when round 0 has no interior
    local maximum.
    """
    gv = jax.vmap(gfun)
    u = jnp.linspace(0.0, 1.0, n_grid)

    def body(i, st):
        a, b, found, bx, bf = st
        th = a + (b - a) * u
        g = gv(th)
        is_max = (g[1:-1] >= g[:-2]) & (g[1:-1] > g[2:])
        k_first = jnp.argmax(is_max) + 1
        k_best = jnp.clip(jnp.argmax(g), 1, n_grid - 2)
        first = i == 0
        k = jnp.where(first, k_first, k_best)
        found = jnp.where(first, jnp.any(is_max), found)
        return th[k - 1], th[k + 1], found, th[k], g[k]

    z = jnp.zeros_like(hi)
    st = jax.lax.fori_loop(0, n_rounds, body, (lo + z, hi + z, jnp.asarray(False), z, z))
    return st[3], st[4], st[2]
