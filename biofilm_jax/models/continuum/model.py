r"""The two-fluid model itself: parameters, grid, state and the method-of-lines right-hand side.

S46–S52 on a line, S91–S93 (vertical transport) and S94 (a disc) by the same
finite-volume divergence. Densities are dimensionless footprint fractions; lengths,
times and forces are in whatever units the parameters carry (see the package
docstring for the drag laws and the numerics).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ...errors import ConfigError
from ...physics.safe import safe_div

DRAG_LAWS = ("horizontal", "total", "uniform")
GEOMETRIES = ("planar", "radial")
REGIMES = ("isobaric", "non-isobaric", "no steady front")


class ContinuumConfigError(ConfigError):
    """A continuum config key is unknown, missing, or out of its allowed range."""


# ----------------------------------------------------------------------------- pytrees


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=["alpha", "beta", "xi", "lam", "eta", "rho0", "rho_t", "switch_width"],
    meta_fields=[],
)
@dataclasses.dataclass(frozen=True)
class ContinuumParams:
    """Physical constants of S46–S52, all scalar array leaves (grad/vmap reach them).

    alpha: growth rate α [1/time];  beta: verticalization rate β [1/time];
    xi: footprint ratio ξ (vertical/horizontal) [–];  lam: modulus λ [force/length];
    eta: drag coefficient η (friction per area) [force·time/length³];
    rho0: close-packing density ρ̃0 [–];  rho_t: threshold density ρ̃t > ρ̃0 [–];
    switch_width: ramp width ε ≥ 0 of Θ in ρ̃ (0: the sharp Heaviside) [–].
    """

    alpha: jax.Array
    beta: jax.Array
    xi: jax.Array
    lam: jax.Array
    eta: jax.Array
    rho0: jax.Array
    rho_t: jax.Array
    switch_width: jax.Array

    @property
    def D(self):
        """λ/η, the coefficient of ∇²ρ̃ in S51 [length²/time]."""
        return self.lam / self.eta


def default_switch_width(rho0, rho_t) -> float:
    """Default ramp width ε = 2·10⁻³ (ρ̃t − ρ̃0) of the switch (1e-3 for Fig. 11b)."""
    return 2e-3 * (float(rho_t) - float(rho0))


def make_params(alpha=1.0, beta=2.5, xi=0.5, lam=1.0, eta=1.0, rho0=1.0, rho_t=1.5,
                switch_width=None, dtype=None) -> ContinuumParams:
    """Build `ContinuumParams` from numbers (defaults: Supplementary Fig. 11b, left).

    ``switch_width=None`` takes `default_switch_width`; 0 is the sharp Heaviside.
    """
    dtype = dtype or (jnp.float64 if jax.config.jax_enable_x64 else jnp.float32)
    if switch_width is None:
        switch_width = default_switch_width(rho0, rho_t)
    f = lambda v: jnp.asarray(v, dtype=dtype)  # noqa: E731
    return ContinuumParams(f(alpha), f(beta), f(xi), f(lam), f(eta), f(rho0), f(rho_t),
                           f(switch_width))


@dataclasses.dataclass(frozen=True)
class ContinuumModel:
    """Static model choices: drag law, vertical transport (S91–S93), geometry (S94)."""

    drag: str = "horizontal"
    vertical_transport: bool = False
    geometry: str = "planar"

    def __post_init__(self):
        if self.drag not in DRAG_LAWS:
            raise ContinuumConfigError(f"drag = {self.drag!r}: must be one of {DRAG_LAWS}")
        if self.geometry not in GEOMETRIES:
            raise ContinuumConfigError(
                f"geometry = {self.geometry!r}: must be one of {GEOMETRIES}")
        if self.vertical_transport and self.drag == "horizontal":
            raise ContinuumConfigError(
                "vertical_transport = true with drag = 'horizontal': the S48 reading "
                "−ηρ_h v = ∇p gives v → ∞ where ρ_h → 0; use drag = 'total' (S93) or 'uniform'")


@dataclasses.dataclass(frozen=True)
class Grid:
    """Uniform finite-volume grid: ``n_cells`` cells of width ``dx`` on [0, n_cells·dx]."""

    n_cells: int
    dx: float

    @property
    def length(self) -> float:
        return self.n_cells * self.dx


def make_grid(dx: float, length: float) -> Grid:
    """A `Grid` with cells of width dx covering at least [0, length]."""
    return Grid(int(math.ceil(length / dx - 1e-9)), float(dx))


class ContinuumState(NamedTuple):
    """State on the grid; every field has shape (n_cells,).

    rho_h, rho_v: cell averages of ρ_h, ρ_v [–]; k_time: ∫Θ dt, the time each cell has
    spent in the verticalizable state [time] (gives κ, S86).
    """

    rho_h: jax.Array
    rho_v: jax.Array
    k_time: jax.Array


# ----------------------------------------------------------------------------- the model


def pressure(rho_tot, params: ContinuumParams):
    """S49: p = λ (ρ̃ − ρ̃0)₊ [force/length]; any shape."""
    return params.lam * jnp.maximum(rho_tot - params.rho0, 0.0)


def verticalization_switch(rho_tot, params: ContinuumParams):
    """Θ(p − p_t) = Θ(ρ̃ − ρ̃t) (S46, S50), or its ramp of width ε = switch_width.

    ε = 0: sharp Heaviside (0 at ρ̃ = ρ̃t, as the strict inequality p > p_t).
    ε > 0: clip((ρ̃ − ρ̃t)/ε, 0, 1), Lipschitz; both give the same sliding limit.
    """
    eps = params.switch_width
    sharp = jnp.where(rho_tot > params.rho_t, 1.0, 0.0).astype(rho_tot.dtype)
    safe_eps = jnp.where(eps > 0, eps, 1.0)
    ramp = jnp.clip((rho_tot - params.rho_t) / safe_eps, 0.0, 1.0)
    return jnp.where(eps > 0, ramp, sharp)


def cell_metric(grid: Grid, geometry: str, dtype):
    """Face areas, shape (n_cells + 1,), and cell volumes, shape (n_cells,), per unit
    width (planar) or per radian (radial, S94: face area r, volume (r₊² − r₋²)/2)."""
    xf = grid.dx * jnp.arange(grid.n_cells + 1, dtype=dtype)
    if geometry == "planar":
        return jnp.ones_like(xf), jnp.full((grid.n_cells,), grid.dx, dtype=dtype)
    return xf, 0.5 * (xf[1:] ** 2 - xf[:-1] ** 2)


def _face_fluxes(state: ContinuumState, params: ContinuumParams, model: ContinuumModel,
                 dx: float):
    """Fluxes (J_h, J_v) at the n − 1 interior faces, from −∇p/η (S48, S93 or S44)."""
    rho_h, rho_v = state.rho_h, state.rho_v
    rho_tot = rho_h + params.xi * rho_v
    p = pressure(rho_tot, params)
    q = -(p[1:] - p[:-1]) / (dx * params.eta)        # −∇p/η at faces
    if model.drag == "horizontal":                      # ρ_h v = q
        jh, jv = q, jnp.zeros_like(q)
    elif model.drag == "total":                         # ρ̃ v = q
        den = rho_tot[1:] + rho_tot[:-1]
        jh = safe_div(rho_h[1:] + rho_h[:-1], den, fill=1.0) * q
        jv = safe_div(rho_v[1:] + rho_v[:-1], den, fill=1.0) * q
        jv = jnp.where(den > 0, jv, 0.0)
    else:                                               # v = q, donor-cell densities
        up = q > 0
        jh = jnp.where(up, rho_h[:-1], rho_h[1:]) * q
        jv = jnp.where(up, rho_v[:-1], rho_v[1:]) * q
    if not model.vertical_transport:
        jv = jnp.zeros_like(q)
    return jh, jv


def vector_field(t, state: ContinuumState, args) -> ContinuumState:
    """Method-of-lines right-hand side of S46–S47 (S91–S92, S94) on the grid.

    ``args = (params, model, grid)``; returns d(state)/dt, each field shape (n_cells,).
    """
    params, model, grid = args
    dtype = state.rho_h.dtype
    area, vol = cell_metric(grid, model.geometry, dtype)
    jh, jv = _face_fluxes(state, params, model, grid.dx)
    zero = jnp.zeros((1,), dtype)
    div = lambda j: (area[1:] * jnp.concatenate([j, zero])  # noqa: E731
                     - area[:-1] * jnp.concatenate([zero, j])) / vol
    rho_tot = state.rho_h + params.xi * state.rho_v
    theta = verticalization_switch(rho_tot, params)
    vert = params.beta * theta * state.rho_h
    return ContinuumState(
        rho_h=-div(jh) + params.alpha * state.rho_h - vert,
        rho_v=-div(jv) + vert,
        k_time=theta,
    )


def initial_state(params: ContinuumParams, grid: Grid, radius, density) -> ContinuumState:
    """A small localized region of horizontal cells (Supplementary Video 4).

    ρ_h = ``density`` on [0, radius] (cell averages; the edge cell partly filled so the
    initial edge lies exactly at ``radius``), ρ_v = 0. Shapes (n_cells,).
    """
    dtype = params.alpha.dtype
    xf = grid.dx * jnp.arange(grid.n_cells + 1, dtype=dtype)
    frac = jnp.clip((radius - xf[:-1]) / grid.dx, 0.0, 1.0)
    rho_h = density * frac
    z = jnp.zeros_like(rho_h)
    return ContinuumState(rho_h.astype(dtype), z, z)


class ContinuumRun(NamedTuple):
    """Output of `solve`/`simulate`.

    ts (n_frames,), frames: `ContinuumState` of arrays (n_frames, n_cells);
    ts_dense (n_dense,), front (n_dense,): edge position s(t) (`front_position`),
    n_h (n_dense,): horizontal count N_h(t) (`horizontal_count`), sampled densely
    (``dense_per_frame`` per frame interval) so that c* is not aliased by the
    cell-crossing ripple of s(t) (period dx/c*, amplitude ≈ dx/10).
    """

    ts: jax.Array
    frames: ContinuumState
    ts_dense: jax.Array
    front: jax.Array
    n_h: jax.Array



def cell_centres(grid: Grid, dtype, xp=jnp):
    """Cell-centre coordinates (i + ½)·dx, shape (n_cells,) [length]; ``xp=np`` on the host."""
    return (xp.arange(grid.n_cells, dtype=dtype) + 0.5) * grid.dx
