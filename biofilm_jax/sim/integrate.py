"""Overdamped time stepping of the mechanics (S17), and the non-finite guard.

`rates` evaluates (ṙ, ṅ) from the energy gradient (`energy`) and the
friction (`mobility`); `euler_step` advances positions linearly and
orientations on the unit sphere; `relax` runs many steps inside one
``lax.scan`` per chunk and checks the state for NaN/Inf between chunks, so a
blow-up stops with a message naming the time, the cell and the quantity
instead of silently filling the state with NaN.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import NonFiniteStateError
from ..physics.energy import generalized_forces
from ..physics.mobility import advance_orientation, friction_coefficients, velocities
from .loops import repeated

__all__ = ["rates", "euler_step", "relax", "NonFiniteStateError", "check_finite", "first_nonfinite"]


@jax.jit
def rates(r, n, l, alive, params, pairs=None, F_ext=None, G_ext=None):
    """Overdamped velocities of S17 for the total energy S16.

    Args:
      r, n: (N, 3); l: (N,); alive: (N,) bool; params: `Params`;
      pairs: optional (2, M) pair list (default all pairs);
      F_ext: optional (N, 3) applied forces (pN);
      G_ext: optional (N, 3) applied generalized forces on n (pN·μm); an
        applied torque T is G_ext = T × n.

    Returns:
      (ṙ, ṅ), (N, 3) each, zero for dead slots.
    """
    F, G = generalized_forces(r, n, l, alive, params, pairs)
    if F_ext is not None:
        F = F + F_ext
    if G_ext is not None:
        G = G + G_ext
    K = friction_coefficients(r, n, l, params)
    rdot, ndot = velocities(F, G, n, K)
    live = alive[:, None]
    return jnp.where(live, rdot, 0.0), jnp.where(live, ndot, 0.0)


def euler_step(r, n, l, alive, params, dt, pairs=None, F_ext=None, G_ext=None):
    """One explicit (forward Euler) step of length dt (s); |n| = 1 is kept exactly.

    Returns (r', n').
    """
    rdot, ndot = rates(r, n, l, alive, params, pairs, F_ext, G_ext)
    return r + dt * rdot, advance_orientation(n, ndot, dt)


@partial(jax.jit, static_argnames=("n_steps",))
def _relax_chunk(r, n, l, alive, params, dt, n_steps, pairs, F_ext, G_ext):
    step = lambda q: euler_step(*q[:2], l, alive, params, dt, pairs, F_ext, G_ext)  # noqa: E731
    return repeated(step, n_steps)((r, n))


def first_nonfinite(fields):
    """The first NaN/Inf of named per-cell arrays (host side), or None.

    Args:
      fields: name → array with cells on axis 0.
    Returns:
      (name, component, cells, value): the field, its component ("[x]" for (M, 3)
      arrays, "" for (M,)), the indices (into axis 0) of every cell with a NaN/Inf in
      that field, and the first bad value; None if all are finite.
    """
    for name, arr in fields.items():
        a = np.asarray(arr)
        bad = ~np.isfinite(a)
        if bad.any():
            per_cell = bad.reshape(a.shape[0], -1)
            cells = np.flatnonzero(per_cell.any(axis=1))
            comp = ""
            if a.ndim == 2:
                c = int(np.argwhere(per_cell[cells[0]])[0, 0])
                comp = "[" + "xyz"[c] + "]" if a.shape[1] == 3 else f"[{c}]"
            return name, comp, cells, a[cells[0]].reshape(-1)[per_cell[cells[0]]][0]
    return None


def check_finite(t, **fields):
    """Raise `NonFiniteStateError` if any array has a NaN/Inf (host side).

    Args:
      t: simulated time (s) of the state, for the message.
      fields: name → array with cells on axis 0 (e.g. r=..., n=...).
    """
    found = first_nonfinite(fields)
    if found is None:
        return
    name, comp, cells, value = found
    more = f" (and {len(cells) - 1} more: {', '.join(map(str, cells[1:6]))}{'…' if len(cells) > 6 else ''})"
    raise NonFiniteStateError(
        f"non-finite {name}{comp} = {value} of cell {int(cells[0])}"
        f"{more if len(cells) > 1 else ''} at t = {t:.6g} s: the step is probably too large "
        "for the stiffest mode, or cells overlap too much"
    )


_euler_step_jit = jax.jit(euler_step)


def relax(r, n, l, alive, params, t_end, dt, pairs=None, F_ext=None, G_ext=None,
          chunk_steps=1000, callback=None):
    """Overdamped relaxation without growth for a time t_end (s) at step dt (s).

    Runs jitted chunks of ``chunk_steps`` Euler steps; between chunks the
    state is checked (`check_finite`) and ``callback(t, r, n)`` is called if
    given.  Returns the final (r, n).

    Stability of the explicit step needs dt below ~2× the fastest
    relaxation time; for a cell on the surface that is the vertical mode,
    τ_z = η0 / (3 E0), E0 = Y/(2 − 2ν²) ≈ 296 Pa (22.5 ms at η0 = 20 Pa·s).
    """
    n_total = int(round(float(t_end) / float(dt)))
    if n_total < 0:
        raise ValueError(f"t_end = {t_end} is not allowed: must be >= 0 s")
    if not float(dt) > 0:
        raise ValueError(f"dt = {dt} is not allowed: must be > 0 s")
    dt = jnp.asarray(dt, dtype=r.dtype)
    done = 0
    check_finite(0.0, r=r, n=n)
    while done < n_total:
        k = min(chunk_steps, n_total - done)
        r1, n1 = _relax_chunk(r, n, l, alive, params, dt, k, pairs, F_ext, G_ext)
        if first_nonfinite({"r": r1, "n": n1}) is not None:
            # replay the chunk step by step to report the first bad step exactly
            for i in range(k):
                r, n = _euler_step_jit(r, n, l, alive, params, dt, pairs, F_ext, G_ext)
                check_finite((done + i + 1) * float(dt), r=r, n=n)
        r, n = r1, n1
        done += k
        t = done * float(dt)
        check_finite(t, r=r, n=n)
        if callback is not None:
            callback(t, r, n)
    return r, n
