"""The verticalization onset, hard and smooth (issue 13, Build 1).

Hard onset (`analysis.frame.onset_time`, reused): the first frame at which at least
`ONSET_FRACTION` (5 %) of the surface cells are vertical (|n_z| > 0.5,
`physics.surface.is_vertical`).  It is a step function of every parameter.

Smooth onset (used by the fit):

* soft vertical fraction of the surface cells, per frame,

      f(t) = Σ_i w_i σ((|n_z,i| − 0.5)/s) / Σ_i w_i,                       (1)

  w_i = 1 for a live cell touching the surface (`touches_surface`, S7; in quasi-3D
  every live cell at the end of a step), σ the logistic function and s =
  `SOFT_WIDTH` = 0.05 (so σ goes from 0.12 to 0.88 for |n_z| from 0.4 to 0.6);
* onset = the first time f crosses the level c = `ONSET_FRACTION`, located between
  the two frames that bracket the crossing by linear interpolation,

      t_on = t_{k−1} + Δt (c − f_{k−1}) / (f_k − f_{k−1}),   f_{k−1} < c ≤ f_k.   (2)

  Its derivative with respect to a parameter θ is the implicit-function formula
  dt_on/dθ = −(∂f/∂θ)/(∂f/∂t) with ∂f/∂t the slope of (2) and ∂f/∂θ interpolated
  between the two frames; autodiff of (2) gives exactly that.  The bracketing frame
  index k is discrete: t_on is continuous in θ as long as the first crossing stays in
  the same interval, and continuous across a change of interval too (the two
  interpolants meet at the frame), except where f touches c without crossing.

Units: t in s; f dimensionless.  Shapes: n (N, 3), alive (N,), f and t (F,).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..analysis.frame import ONSET_FRACTION, onset_time
from ..physics.surface import VERTICAL_NZ, touches_surface

__all__ = ["SOFT_WIDTH", "ONSET_FRACTION", "soft_vertical_fraction", "hard_vertical_fraction",
           "smooth_onset", "hard_onset"]

#: Width s of the logistic step in |n_z| of the soft vertical fraction (1).
SOFT_WIDTH = 0.05


def _surface_weights(r, n, l, alive, R):
    return (alive & touches_surface(r, n, l, R)).astype(r.dtype)


def soft_vertical_fraction(r, n, l, alive, R, width: float = SOFT_WIDTH):
    """Soft vertical fraction (1) of the surface cells of one state (0 if none touch).

    r, n: (N, 3); l, alive: (N,); R μm; width: s of (1).  Returns a scalar.
    """
    w = _surface_weights(r, n, l, alive, R)
    s = jax.nn.sigmoid((jnp.abs(n[:, 2]) - VERTICAL_NZ) / width)
    return jnp.sum(w * s) / jnp.maximum(jnp.sum(w), 1.0)


def hard_vertical_fraction(r, n, l, alive, R):
    """Fraction of surface cells with |n_z| > 0.5 (`is_vertical`), the hard rule."""
    w = _surface_weights(r, n, l, alive, R)
    v = (jnp.abs(n[:, 2]) > VERTICAL_NZ).astype(r.dtype)
    return jnp.sum(w * v) / jnp.maximum(jnp.sum(w), 1.0)


def smooth_onset(t, f, level: float = ONSET_FRACTION):
    """Time (s) at which f first crosses ``level``, by the interpolation (2).

    t: (F,) increasing frame times (s); f: (F,) fractions.  Returns (t_on, reached):
    t_on is t[0] if f[0] ≥ level already, and t[-1] when f never reaches the level
    (``reached`` False: the caller must not use it, e.g. raise).  Traceable, and
    differentiable in f (the implicit-function formula of the module docstring).
    """
    above = f >= level
    reached = jnp.any(above)
    k = jnp.argmax(above)
    km = jnp.maximum(k - 1, 0)
    df = f[k] - f[km]
    frac = jnp.where(k > 0, (level - f[km]) / jnp.where(k > 0, df, 1.0), 0.0)
    t_on = t[km] + frac * (t[k] - t[km])
    return jnp.where(reached, t_on, t[-1]), reached


def hard_onset(t, hard_fraction, level: float = ONSET_FRACTION):
    """The hard onset (s, or None): `analysis.frame.onset_time` of the hard fractions."""
    return onset_time(np.asarray(t), np.asarray(hard_fraction), level)
