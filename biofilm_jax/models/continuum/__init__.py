r"""Continuum two-fluid model of verticalizing biofilms (seed Supplementary Note, S43–S98).

Horizontal and vertical cell densities ρ_h(x, t), ρ_v(x, t) (cells per close-packed
footprint, i.e. dimensionless area fractions, as in Supplementary Fig. 13a) on a
line (``geometry="planar"``, S46–S52) or a disc (``geometry="radial"``, S94):

    ρ̃  = ρ_h + ξ ρ_v                                   (total footprint density)
    p   = λ (ρ̃ − ρ̃0)₊                                  (S49; surface pressure, force/length)
    ∂t ρ_h + ∇·J_h = [α − β Θ(p − p_t)] ρ_h             (S46)
    ∂t ρ_v + ∇·J_v =      β Θ(p − p_t)  ρ_h             (S47; J_v = 0 unless vertical transport, S92)
    Θ(p − p_t) = Θ(ρ̃ − ρ̃t),  p_t = λ (ρ̃t − ρ̃0)         (S50)

The drag law (which density multiplies η)
-----------------------------------------
The seed writes the force balance three ways: S44/S97 ``−η v = ∇p`` (incompressible
sketch), S48 ``−η ρ̃_h v = ∇p`` and S93 ``−η ρ̃_tot v = ∇p`` (vertical transport). Every
derivation of the compressible model uses the horizontal-density reading of S48,
``−η ρ_h v = ∇p``, i.e. the horizontal flux is linear in the pressure gradient,

    J_h = ρ_h v = −∇p/η = −(λ/η) Θ(ρ̃ − ρ̃0) ∇ρ̃ :

S51 and S56 (diffusion ``(λ/η) Θ ∇²ρ̃`` with a constant coefficient), S62 (front speed
``−ρ_h c* = (λ/η) ∇ρ_h``), S69 (``−η ρ_h v_h = λ ∇ρ_h``), S59–S60 and hence the KPP limit
``c* → 2√(αλ/η)`` all need it. That is the default, ``drag="horizontal"``. The other
readings are options: ``drag="total"`` (S93: J_h = −(ρ_h/ρ̃) ∇p/η) and ``drag="uniform"``
(S44: J_h = −ρ_h ∇p/η, porous-medium-like). ``vertical_transport=True`` adds
J_v = ρ_v v (S91–S93); it needs ``drag`` "total" (S93, the default for it) or "uniform".
With "total" drag the footprint flux is J_h + ξ J_v = −∇p/η for both variants, so ρ̃
obeys the same S94 equation with or without vertical transport.

Numerics (method of lines, `simulate`)
--------------------------------------
Finite volumes on cells of width dx (planar: x ∈ [0, L], mirror symmetry at x = 0;
radial: r ∈ [0, L], cell volumes (r₊² − r₋²)/2, face areas r). Face fluxes use the
two-point pressure gradient (p_{i+1} − p_i)/dx, so the scheme is exactly conservative:
the only sources are growth and verticalization. The moving edge needs no special
treatment and none is faked: a cell ahead of the edge has p = 0, receives the flux of
its compressed neighbour and fills up (like an enthalpy method for a Stefan problem);
once it exceeds ρ̃0 it starts pushing its own neighbour. The edge position is
measured to sub-cell precision as the occupied length ``s = Σ dx min(ρ̃/ρ̃0, 1)``
(radial: the area-equivalent radius). Its speed converges at second order in dx to
the travelling-front value (docs/continuum.md, tests).

The verticalization switch Θ is discontinuous. In the isobaric regime the exact
(Filippov) solution *slides* on ρ̃ = ρ̃t with cells spending a fraction κ of the time
verticalizable (S80–S86). Two honest treatments are offered: the sharp switch with a
fixed-step SSP Runge–Kutta method (Heun; the chattering of the discrete solution
about ρ̃t has amplitude O(β ρ_h dt) and the sliding motion is reproduced to O(dt)),
and, optionally, a ramp of width ε in ρ̃ (``switch_width``) that makes the right-hand
side Lipschitz, the ε → 0 limit being the same sliding solution. The fixed step is
dt = cfl·dx²/(2 D m) (D = λ/η, m the mobility bound) rounded so that frames fall on
steps; refining dx refines dt ∝ dx² with it. Convergence in dx, dt and ε is shown in
the tests and in docs/continuum.md.

Travelling fronts (`travelling_front`, independent of the PDE code)
--------------------------------------------------------------------
The periphery obeys S59 with S61–S62 at the edge; in the co-moving coordinate
y = −(x − c t) ≥ 0 behind the edge we integrate, with diffrax (Tsit5, tight tolerances,
events with root finding), the flux form ρ_y = J/(D M), J_y = c ρ_y − α ρ (M = 1, or ρ
for the uniform drag) from ρ = ρ̃0, J = c ρ̃0 (S61, S62) and solve for c by bisection:

* isobaric (α < β(1 − ξ)): the interface has ρ = ρ̃t and zero flux (S88–S89, the
  interior carries no flux because ρ̃ ≡ ρ̃t there);
* non-isobaric (β(1 − ξ) < α < β, horizontal drag only): ρ = ρ̃t and flux continuity
  with the interior solution ρ_h = ρ̃t e^{γ₊ z} (S63–S64, S70, S73).

For the isobaric front S71 and S88–S89 give the closed form (derived here, not in the
seed; `isobaric_front_speed`): with κ' = √(4αD/c*² − 1),

    ln(ρ̃t/ρ̃0) = (π − 2 arctan κ')/κ',     width y_c = 2D(π − 2 arctan κ')/(c* κ'),

which is independent of β and ξ, tends to S90 for ρ̃t → ρ̃0 and to 2√(αD) for ρ̃t → ∞.

Where the seed's printed formulas are wrong (checked in tests/test_continuum.py)
--------------------------------------------------------------------------------
* S48 "ρ̃_h" / S93 "ρ̃_tot" / S44 "1": three drag laws; derivations use ρ_h (above).
* S72: the prefactor is e^{−q}, not e^{−κq} (it is S71 at x = x_t).
* S74: not a consequence of S72–S73. Eliminating the cosh between them gives (w, δ
  as defined there, x_t < 0 so w < 0)
  ρ̃t/ρ̃0 = e^{−w} δ sinh(√(w²−δ²))/√(w²−δ²) · [ξχδ/(4w) − w/δ
  + √((w/δ + ξχδ/(4w))² − (1 + χ(ξ − 1)))]⁻¹ — the printed form lacks the factor δ
  and the square root inside sinh, has −√ for +√, and a spurious δ multiplying
  1 + χ(ξ − 1) (`s74_corrected_rhs`, `s74_printed_rhs`).
* S77 lacks the factor ρ̃t: ρ_v = β ρ̃t (1 − e^{γ₊x})/(c* γ₊).
* S79: ξβ must read (λ/η)ξβ (as printed it adds 1/time to length²/time²).
* S84: the source is β κ ρ_h (as S57), not β κ ρ_v; with ρ_v S86 does not follow.
* S68–S69: "b₁ = 0" means q₂ = 0, and S69's γ₋ term has the wrong sign (no effect).
* S90 is only the leading order in ρ̃t − ρ̃0 of the exact isobaric speed above
  (both give c*²/(2αD) ≈ ρ̃t/ρ̃0 − 1); it is 3.2 % low at ρ̃t = 1.5 and tends to
  √(2αD), not 2√(αD), for ρ̃t → ∞ (the seed says so in words).
* S94 text: the 1D criterion "r ≫ ρ0 c*/γ" is not dimensionally a length; the
  curvature term D ∂r ρ̃ / r is small against c* ∂r ρ̃ when r ≫ γ/c* = λ/(η c*).
* S96: R is misplaced; from dA/dt = αA with A(r) (S95),
  v = αA/(2πR √(1 − (1 − A/(2πR²))²)) = αR tan(r/2R). S98 follows from this v and is
  correct; it reduces to S45 for R_B ≪ R.
* Dimensions of the fitted values: with ρ̃ dimensionless and p = λ·strain
  [pN/μm], ∇p has units pN/μm², so η in S48 must be a friction per area
  [pN·s/μm³]; η ≃ 10⁵ Pa·s is a 3D viscosity. The dimensional config therefore
  carries ``drag_length_um`` ℓ_η with η₂D = η/ℓ_η (D = λℓ_η/η); ℓ_η = 1 μm is what
  reading the seed's numbers in μm units silently does.

Units: the code is unit-agnostic. Nondimensional configs use α = 1, λ/η = 1 (length
unit √(D/α), time unit 1/α); the dimensional config is converted once to μm, pN, s.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
from typing import Any, Mapping, NamedTuple

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

__all__ = [
    "ContinuumConfigError",
    "ContinuumParams",
    "ContinuumModel",
    "Grid",
    "ContinuumState",
    "ContinuumRun",
    "Numerics",
    "ContinuumConfig",
    "DRAG_LAWS",
    "GEOMETRIES",
    "REGIMES",
    "make_params",
    "default_switch_width",
    "pressure",
    "verticalization_switch",
    "vector_field",
    "initial_state",
    "make_grid",
    "stable_dt",
    "solve",
    "simulate",
    "front_position",
    "interface_position",
    "horizontal_count",
    "measure_front",
    "regime",
    "travelling_front",
    "isobaric_front_speed",
    "isobaric_periphery_width",
    "s90_speed",
    "kpp_speed",
    "s86_kappa",
    "s87_decay_rate",
    "interior_exponent",
    "noniso_plateau",
    "s74_corrected_rhs",
    "s74_printed_rhs",
    "sphere_cap_area",
    "sphere_velocity",
    "sphere_velocity_s96_printed",
    "sphere_pressure",
    "sphere_pressure_quadrature",
    "flat_pressure",
    "load_config",
    "parse_config",
    "run_continuum",
    "classify_run",
    "phase_scan",
    "speed_scan",
]

DRAG_LAWS = ("horizontal", "total", "uniform")
GEOMETRIES = ("planar", "radial")
REGIMES = ("isobaric", "non-isobaric", "no steady front")
SOLVERS = ("heun", "euler", "tsit5")


class ContinuumConfigError(ValueError):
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


def _metric(grid: Grid, geometry: str, dtype):
    """Face areas (n+1,) and cell volumes (n,) per unit width (planar) or per radian/… (radial)."""
    xf = grid.dx * jnp.arange(grid.n_cells + 1, dtype=dtype)
    if geometry == "planar":
        return jnp.ones_like(xf), jnp.full((grid.n_cells,), grid.dx, dtype=dtype)
    return xf, 0.5 * (xf[1:] ** 2 - xf[:-1] ** 2)


def _safe_ratio(num, den):
    ok = den > 0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), 1.0)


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
        jh = _safe_ratio(rho_h[1:] + rho_h[:-1], den) * q
        jv = _safe_ratio(rho_v[1:] + rho_v[:-1], den) * q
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
    area, vol = _metric(grid, model.geometry, dtype)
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


def stable_dt(params: ContinuumParams, model: ContinuumModel, grid: Grid, cfl: float,
              density_bound: float) -> float:
    """Largest fixed step (host float) for the explicit schemes.

    dt = cfl·min(dx²/(2 D m), ε/((1 − ξ) β (ρ̃t + ε))): the first is the diffusion limit
    (m = 1 for the horizontal and total drags, whose ρ̃ diffuses with constant D; m =
    ``density_bound`` for the uniform drag, D ρ_h); the second the relaxation rate
    (1 − ξ)βρ_h/ε of the ramp, where ρ_h ≤ ρ̃ ≤ ρ̃t + ε inside the ramp.
    """
    D = float(params.lam) / float(params.eta)
    m = density_bound if model.drag == "uniform" else 1.0
    dt = cfl * grid.dx ** 2 / (2.0 * D * m)
    eps = float(params.switch_width)
    if eps > 0:
        rate = max(1.0 - float(params.xi), 1e-6) * float(params.beta) * (
            float(params.rho_t) + eps) / eps
        dt = min(dt, cfl / rate)
    return dt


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


@functools.partial(jax.jit, static_argnames=("model", "grid", "n_steps", "n_frames",
                                             "dense_per_frame", "solver", "rtol", "atol"))
def solve(params: ContinuumParams, state0: ContinuumState, t_final, *, model: ContinuumModel,
          grid: Grid, n_steps: int, n_frames: int, dense_per_frame: int = 10,
          solver: str = "heun", rtol: float = 1e-6, atol: float = 1e-9) -> ContinuumRun:
    """Integrate the method-of-lines system from t = 0 to ``t_final`` (pure, jit-able).

    Fixed steps dt = t_final/n_steps (``solver`` "heun" — SSP-RK2 — or "euler"; n_steps
    a multiple of (n_frames − 1)·dense_per_frame so saves fall on steps), or adaptive
    Tsit5 with a PID controller (``solver="tsit5"``; needs switch_width > 0).
    Returns a `ContinuumRun`.
    """
    dtype = state0.rho_h.dtype
    t_final = jnp.asarray(t_final, dtype)
    ts = jnp.linspace(0.0, 1.0, n_frames, dtype=dtype) * t_final
    n_dense = (n_frames - 1) * dense_per_frame + 1
    ts_dense = jnp.linspace(0.0, 1.0, n_dense, dtype=dtype) * t_final

    def scalars(t, y, args):
        p, m, g = args
        return front_position(y, p, g, m.geometry), horizontal_count(y, g, m.geometry)

    saveat = diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts),
                                  diffrax.SubSaveAt(ts=ts_dense, fn=scalars)])
    term = diffrax.ODETerm(vector_field)
    dt0 = t_final / n_steps
    if solver == "tsit5":
        method = diffrax.Tsit5()
        controller = diffrax.PIDController(rtol=rtol, atol=atol)
        max_steps = 50 * n_steps + 1000
    else:
        method = diffrax.Heun() if solver == "heun" else diffrax.Euler()
        controller = diffrax.ConstantStepSize()
        max_steps = n_steps + 16
    sol = diffrax.diffeqsolve(
        term, method, jnp.asarray(0.0, dtype), t_final, dt0, state0,
        args=(params, model, grid), saveat=saveat,
        stepsize_controller=controller, max_steps=max_steps,
    )
    frames, (front, n_h) = sol.ys
    return ContinuumRun(sol.ts[0], frames, sol.ts[1], front, n_h)


def _density_bound(params, init_density):
    return 2.0 * max(float(init_density), float(params.rho_t))


def simulate(params: ContinuumParams, model: ContinuumModel = ContinuumModel(), *,
             dx: float = 0.05, t_final: float | None = None, length: float | None = None,
             cfl: float = 0.9, initial_radius: float | None = None,
             initial_density: float | None = None, n_frames: int = 201,
             dense_per_frame: int = 10, solver: str = "heun", rtol: float = 1e-6,
             atol: float = 1e-9, check: bool = True):
    """Host wrapper: grid, step and initial condition chosen, then `solve`.

    Defaults (in units of ℓ = √(D/α), 1/α): t_final = 40/α, initial region of radius
    ℓ at density 1.2 ρ̃0 (Supplementary Video 4), domain long enough for an edge moving
    at 2.1√(αD) (the KPP bound). Returns (`ContinuumRun`, `Grid`). With ``check``,
    raises RuntimeError if the run is non-finite, went negative beyond what the model
    itself produces, or the edge reached the end of the domain.
    """
    alpha, D = float(params.alpha), float(params.lam) / float(params.eta)
    ell = math.sqrt(D / alpha)
    t_final = 40.0 / alpha if t_final is None else float(t_final)
    r0 = ell if initial_radius is None else float(initial_radius)
    dens = 1.2 * float(params.rho0) if initial_density is None else float(initial_density)
    if length is None:
        length = r0 + 2.1 * math.sqrt(alpha * D) * t_final + 10.0 * ell
    grid = make_grid(dx, length)
    if solver == "tsit5" and float(params.switch_width) <= 0:
        raise ContinuumConfigError(
            "solver = 'tsit5' with switch_width = 0: adaptive steps need a Lipschitz "
            "switch; set switch_width > 0 or use solver 'heun'")
    dt = stable_dt(params, model, grid, cfl, _density_bound(params, dens))
    per_save = max(1, int(math.ceil(t_final / ((n_frames - 1) * dense_per_frame) / dt)))
    n_steps = per_save * (n_frames - 1) * dense_per_frame
    state0 = initial_state(params, grid, r0, dens)
    run = solve(params, state0, t_final, model=model, grid=grid, n_steps=n_steps,
                n_frames=n_frames, dense_per_frame=dense_per_frame, solver=solver,
                rtol=rtol, atol=atol)
    if check:
        _check_run(run.frames, params, grid)
    return run, grid


def _check_run(ys: ContinuumState, params, grid):
    rh, rv = np.asarray(ys.rho_h), np.asarray(ys.rho_v)
    if not (np.all(np.isfinite(rh)) and np.all(np.isfinite(rv))):
        raise RuntimeError("continuum run is not finite: lower cfl or dx")
    scale = max(float(params.rho_t), float(np.max(rh)))
    if np.min(rv) < -1e-6 * scale or np.min(rh) < -1e-2 * scale:
        raise RuntimeError(f"continuum run went negative (min ρ_h = {np.min(rh):.3g}, "
                           f"min ρ_v = {np.min(rv):.3g}): lower cfl")
    # Small negative ρ_h deep in a non-isobaric interior is the S51 model itself (the
    # flux −∇p/η does not vanish with ρ_h); it is reported as ``min_rho_h``, not hidden.
    if np.max(rh[:, -3:] + rv[:, -3:]) > 0:
        raise RuntimeError("the edge reached the end of the domain: give a longer domain "
                           f"(now {grid.length:g}) or a shorter t_final")


# ----------------------------------------------------------------------------- measurements


def _cell_centres(grid: Grid, dtype):
    return (jnp.arange(grid.n_cells, dtype=dtype) + 0.5) * grid.dx


def front_position(state: ContinuumState, params: ContinuumParams, grid: Grid,
                   geometry: str = "planar"):
    """Edge position s [length] to sub-cell precision; state fields shape (n_cells,).

    planar: s = Σ dx min(ρ̃/ρ̃0, 1) (the occupied length: behind the edge ρ̃ ≥ ρ̃0);
    radial: the area-equivalent radius s = √(2 Σ V_i min(ρ̃_i/ρ̃0, 1)).
    """
    f = jnp.clip((state.rho_h + params.xi * state.rho_v) / params.rho0, 0.0, 1.0)
    _, vol = _metric(grid, geometry, f.dtype)
    occ = jnp.sum(vol * f)
    return occ if geometry == "planar" else jnp.sqrt(2.0 * occ)


def interface_position(rho_v, params: ContinuumParams, grid: Grid):
    """Position z_c of the periphery/interior interface [length]; rho_v shape (n_cells,).

    Behind the interface ρ_v grows linearly from 0 (ρ_v' = −βκρ̃t/c*, from S57/S84), so
    z_c is the zero of a quadratic fitted to ρ_v on the 5 cells 2…6 behind the frontmost
    cell with ρ_v > 0 (sub-cell precision). NaN when there is no interior yet.
    """
    dtype = rho_v.dtype
    x = _cell_centres(grid, dtype)
    n = grid.n_cells
    mask = rho_v > 1e-12 * params.rho_t
    has = jnp.any(mask)
    j = n - 1 - jnp.argmax(mask[::-1])
    idx = jnp.clip(j - 2 - jnp.arange(5), 0, n - 1)
    u = x[idx] - x[j]
    yv = rho_v[idx]
    A = jnp.stack([jnp.ones_like(u), u, u * u], axis=1)
    c0, c1, c2 = jnp.linalg.lstsq(A, yv)[0]
    r = -c0 / jnp.where(c1 != 0, c1, -1.0)
    for _ in range(4):                                  # Newton on the quadratic
        g = c0 + c1 * r + c2 * r * r
        gp = c1 + 2 * c2 * r
        r = r - g / jnp.where(gp != 0, gp, -1.0)
    return jnp.where(has & (j >= 7), x[j] + r, jnp.nan)


def horizontal_count(state: ContinuumState, grid: Grid, geometry: str = "planar"):
    """Number of horizontal cells ∫ρ_h (per unit width, or per radian for radial)."""
    _, vol = _metric(grid, geometry, state.rho_h.dtype)
    return jnp.sum(vol * state.rho_h)


def _linfit(x, y, w):
    """Weighted least-squares line y ≈ a + b x; returns (a, b). w: 0/1 weights."""
    w = w.astype(x.dtype)
    W = jnp.maximum(jnp.sum(w), 1e-300)
    mx, my = jnp.sum(w * x) / W, jnp.sum(w * y) / W
    sxx = jnp.sum(w * (x - mx) ** 2)
    b = jnp.sum(w * (x - mx) * (y - my)) / jnp.where(sxx > 0, sxx, jnp.nan)
    return my - b * mx, b


@functools.partial(jax.jit, static_argnames=("grid", "geometry"))
def measure_front(run: ContinuumRun, params: ContinuumParams, *, grid: Grid,
                  geometry: str = "planar"):
    """Long-time observables of a run (frames: arrays (n_frames, n_cells)).

    Returns a dict of scalars: ``c_star`` (slope of s(t) over the last quarter),
    ``c_interface`` (same for z_c), ``periphery_width`` s − z_c, ``interior_decay_rate``
    (slope of ln ρ_h in the interior, compare S87/S70), ``plateau`` (ρ̃ extrapolated to
    ρ_h → 0 along the interior: there ρ̃ − ρ̃_∞ ∝ ρ_h, S76–S77), ``kappa`` (mean fraction
    of the last quarter spent verticalizable, S86), ``horizontal_growth_rate``
    d ln N_h/dt over the last quarter (S53), plus the frame series ``s``, ``z_c``.
    The interior window: cells with ρ̃t e⁻³ ≤ ρ_h ≤ ρ̃t e^{−1/2} (the first e-foldings
    behind the interface, where the interior has reached its travelling form), x between
    s(t_final/2) and z_c − 6dx. κ uses the last frame interval, cells of the window
    that were already behind the interface at its start.
    """
    ts, frames = run.ts, run.frames
    dtype = frames.rho_h.dtype
    x = _cell_centres(grid, dtype)
    zc = jax.vmap(lambda rv: interface_position(rv, params, grid))(frames.rho_v)
    T = ts[-1]
    td, s_d, nh = run.ts_dense, run.front, run.n_h
    late_d = td >= 0.75 * T
    _, c_star = _linfit(td, s_d, late_d)
    _, growth = _linfit(td, jnp.log(jnp.maximum(nh, 1e-300)), late_d)
    late = ts >= 0.75 * T
    _, c_int = _linfit(ts, jnp.nan_to_num(zc), late & jnp.isfinite(zc))
    s = jnp.interp(ts, td, s_d)
    rh, rv = frames.rho_h[-1], frames.rho_v[-1]
    rtot = rh + params.xi * rv
    x_lo = jnp.interp(0.5 * T, td, s_d)
    # the first e-foldings of ρ_h behind the interface, where the interior is steady
    in_band = (rh >= params.rho_t * jnp.exp(-3.0)) & (rh <= params.rho_t * jnp.exp(-0.5))
    win = in_band & (x >= x_lo) & (x <= zc[-1] - 6 * grid.dx)
    _, decay = _linfit(x, jnp.log(jnp.where(win, rh, 1.0)), win)
    plateau, _ = _linfit(rh, rtot, win)
    # κ: time fraction verticalizable over the last frame interval, for cells that were
    # already inside the interior at its start
    dT = ts[-1] - ts[-2]
    wk = win & (x <= zc[-2] - 6 * grid.dx)
    kap = jnp.sum(jnp.where(wk, frames.k_time[-1] - frames.k_time[-2], 0.0)) / (
        dT * jnp.maximum(jnp.sum(wk), 1))
    kap = jnp.where(jnp.sum(wk) > 0, kap, jnp.nan)
    return {
        "c_star": c_star, "c_interface": c_int, "front_position": s[-1],
        "periphery_width": s[-1] - zc[-1], "interior_decay_rate": decay,
        "plateau": plateau, "kappa": kap, "horizontal_growth_rate": growth,
        "rho_tot_max": jnp.max(rtot), "n_window": jnp.sum(win),
        "min_rho_h": jnp.min(frames.rho_h),
        "s": s, "z_c": zc,
    }


# ----------------------------------------------------------------------------- closed forms


def regime(alpha, beta, xi) -> str:
    """Phase of Supplementary Fig. 11a (host floats): isobaric α < β(1 − ξ),
    non-isobaric β(1 − ξ) < α < β, no steady front α > β."""
    alpha, beta, xi = float(alpha), float(beta), float(xi)
    if alpha < beta * (1.0 - xi):
        return "isobaric"
    if alpha < beta:
        return "non-isobaric"
    return "no steady front"


def kpp_speed(params: ContinuumParams):
    """2√(αλ/η): the ρ̃t → ∞ limit of c* (S90 text) [length/time]."""
    return 2.0 * jnp.sqrt(params.alpha * params.D)


def s90_speed(params: ContinuumParams):
    """S90 as printed: c* ≃ √(2αλ/η) √(1 − ρ̃0/ρ̃t) [length/time]."""
    return jnp.sqrt(2.0 * params.alpha * params.D) * jnp.sqrt(1.0 - params.rho0 / params.rho_t)


def s86_kappa(params: ContinuumParams):
    """S86: κ = α/(β(1 − ξ)), fraction of time verticalizable in the isobaric interior."""
    return params.alpha / (params.beta * (1.0 - params.xi))


def s87_decay_rate(params: ContinuumParams, c):
    """S87: μ = αξ/(c*(1 − ξ)), spatial decay rate of ρ_h in the isobaric interior [1/length]."""
    return params.alpha * params.xi / (c * (1.0 - params.xi))


def interior_exponent(params: ContinuumParams, c):
    """S66: γ₊ (horizontal drag), decay rate of ρ_h^(I) = ρ̃t e^{γ₊z} [1/length]."""
    b = params.xi * params.beta / (2 * c) - c / (2 * params.D)
    return b + jnp.sqrt(b * b + (params.beta - params.alpha) / params.D)


def noniso_plateau(params: ContinuumParams, c):
    """ρ̃ far behind a non-isobaric front: ξ β ρ̃t/(c* γ₊) (S77 with its ρ̃t restored)."""
    return params.xi * params.beta * params.rho_t / (c * interior_exponent(params, c))


def _kappa_prime(ratio, dtype):
    """Solve ln ratio = (π − 2 arctan k)/k for k > 0 (monotone decreasing), by bisection."""
    target = jnp.log(ratio)
    f = lambda k: (jnp.pi - 2.0 * jnp.arctan(k)) / k - target  # noqa: E731
    lo, hi = jnp.asarray(-40.0, dtype), jnp.asarray(40.0, dtype)  # in log k

    def body(_, lh):
        lo, hi = lh
        mid = 0.5 * (lo + hi)
        pos = f(jnp.exp(mid)) > 0
        return jnp.where(pos, mid, lo), jnp.where(pos, hi, mid)

    lo, hi = jax.lax.fori_loop(0, 200, body, (lo, hi))
    return jnp.exp(0.5 * (lo + hi))


def isobaric_front_speed(params: ContinuumParams):
    """Exact isobaric front speed from S71 with S88–S89 (derived in the module docstring).

    ln(ρ̃t/ρ̃0) = (π − 2 arctan κ')/κ', κ' = √(4αD/c*² − 1) ⇒ c* = 2√(αD)/√(1 + κ'²).
    Independent of β and ξ. [length/time]
    """
    kp = _kappa_prime(params.rho_t / params.rho0, params.alpha.dtype)
    return 2.0 * jnp.sqrt(params.alpha * params.D) / jnp.sqrt(1.0 + kp * kp)


def isobaric_periphery_width(params: ContinuumParams):
    """Exact isobaric periphery width y_c = 2D(π − 2 arctan κ')/(c* κ') [length]."""
    kp = _kappa_prime(params.rho_t / params.rho0, params.alpha.dtype)
    c = 2.0 * jnp.sqrt(params.alpha * params.D) / jnp.sqrt(1.0 + kp * kp)
    return 2.0 * params.D * (jnp.pi - 2.0 * jnp.arctan(kp)) / (c * kp)


def _s74_terms(params, c, y_c):
    x_t = -y_c
    w = c * x_t / (2 * params.D)
    delta = jnp.sqrt(params.alpha * x_t ** 2 / params.D)
    chi = params.beta / params.alpha
    sq = jnp.sqrt(w * w - delta * delta + 0j)
    return w, delta, chi, sq


def s74_corrected_rhs(params: ContinuumParams, c, y_c):
    """Right side of S74 as derived from S72–S73 (module docstring); equals ρ̃t/ρ̃0
    at the non-isobaric travelling front (c*, periphery width y_c)."""
    w, d, chi, sq = _s74_terms(params, c, y_c)
    xi = params.xi
    br = xi * chi * d / (4 * w) - w / d + jnp.sqrt(
        (w / d + xi * chi * d / (4 * w)) ** 2 - (1 + chi * (xi - 1)))
    return jnp.real(jnp.exp(-w) * d * jnp.sinh(sq) / sq / br)


def s74_printed_rhs(params: ContinuumParams, c, y_c):
    """Right side of S74 exactly as printed (for documenting the discrepancy)."""
    w, d, chi, _ = _s74_terms(params, c, y_c)
    xi = params.xi
    m = w * w - d * d
    br = xi * chi * d / (4 * w) - w / d - jnp.sqrt(
        (w / d + xi * chi * d / (4 * w)) ** 2 - d * (1 + chi * (xi - 1)) + 0j)
    return jnp.real(jnp.exp(-w) * jnp.sinh(m) / jnp.sqrt(m + 0j) / br)


# ----------------------------------------------------------------------------- travelling fronts


def _periphery_shoot(c, params: ContinuumParams, uniform: bool, y_max, curvature=0.0):
    """Integrate the periphery (S59, S61–S62) from the edge, y = distance behind it.

    State (ρ, J) with ρ_y = J/(D M), J_y = c ρ_y + K J − αρ (M = 1, or ρ for the uniform
    drag; K = ``curvature`` = 1/R for a radial front frozen at radius R, from the
    (1/r)∂r(rJ) divergence of S94; 0 for the planar front).
    Stops at the first of: J = 0 (ρ maximal) or ρ = ρ̃t. Returns (y_stop, ρ, J,
    hit_max, hit_threshold).
    """
    D = params.D

    def vf(y, u, args):
        rho, J = u
        m = rho if uniform else 1.0
        rho_y = J / (D * m)
        return (rho_y, c * rho_y + curvature * J - params.alpha * rho)

    cond_max = lambda t, y, args, **kw: y[1]                       # noqa: E731
    cond_thr = lambda t, y, args, **kw: y[0] - params.rho_t        # noqa: E731
    event = diffrax.Event((cond_max, cond_thr), optx.Newton(rtol=1e-13, atol=1e-13),
                          direction=(False, True))
    u0 = (params.rho0 * jnp.ones_like(c), c * params.rho0)
    ell = jnp.sqrt(D / params.alpha)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vf), diffrax.Tsit5(), 0.0, y_max, 1e-3 * ell, u0,
        saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-14),
        event=event, max_steps=100000, throw=False,
    )
    m_max, m_thr = sol.event_mask
    return sol.ts[-1], sol.ys[0][-1], sol.ys[1][-1], m_max, m_thr


def _bisect(g, lo, hi, n=100):
    def body(_, lh):
        lo, hi = lh
        mid = 0.5 * (lo + hi)
        neg = g(mid) < 0
        return jnp.where(neg, mid, lo), jnp.where(neg, hi, mid)

    lo, hi = jax.lax.fori_loop(0, n, body, (lo, hi))
    return 0.5 * (lo + hi)


@functools.partial(jax.jit, static_argnames=("kind", "drag"))
def _travelling_front(params: ContinuumParams, kind: str, drag: str, curvature=0.0):
    uniform = drag == "uniform"
    dtype = params.alpha.dtype
    D = params.D
    ell = jnp.sqrt(D / params.alpha)
    c_kpp = 2.0 * jnp.sqrt(params.alpha * D * (params.rho_t if uniform else 1.0))
    y_max = 2000.0 * ell

    if kind == "isobaric":
        def g(c):
            _, rho, _, hit_max, _ = _periphery_shoot(c, params, uniform, y_max, curvature)
            # no maximum before y_max: the profile grows monotonically (c ≥ 2√(αD))
            return jnp.where(hit_max, rho - params.rho_t, jnp.inf)

        lo, hi = jnp.asarray(1e-6, dtype) * c_kpp, c_kpp * (1.0 + 1e-9)
        c = _bisect(g, lo, hi)
        y_c, rho, J, _, _ = _periphery_shoot(c, params, uniform, y_max, curvature)
        mu = s87_decay_rate(params, c)
        plateau = params.rho_t
        ok = jnp.abs(rho - params.rho_t) < 1e-6 * params.rho_t
    else:
        def g(c):
            _, _, J, _, hit_thr = _periphery_shoot(c, params, False, y_max)
            J_int = -D * params.rho_t * (interior_exponent(params, c)
                                         - params.xi * params.beta / c)   # S73
            return jnp.where(hit_thr, J, 0.0) - J_int

        lo, hi = jnp.asarray(1e-6, dtype) * c_kpp, 20.0 * c_kpp
        c = _bisect(g, lo, hi)
        y_c, rho, J, _, hit_thr = _periphery_shoot(c, params, False, y_max)
        mu = interior_exponent(params, c)
        plateau = noniso_plateau(params, c)
        ok = hit_thr & (jnp.abs(g(c)) < 1e-6 * c * params.rho_t)
    return {"c_star": jnp.where(ok, c, jnp.nan), "periphery_width": y_c,
            "interior_decay_rate": mu, "plateau": plateau}


def travelling_front(params: ContinuumParams, model: ContinuumModel = ContinuumModel(),
                     radius=None):
    """Steady travelling front solved directly (S59–S62 with S88–S89 or S63–S64, S73).

    ``radius``: for the isobaric regime, the quasi-static front of a disc of that radius
    (curvature term of S94 frozen at 1/R); None for the planar front.

    Returns a dict of scalars: ``c_star``, ``periphery_width`` y_c, ``interior_decay_rate``
    (S87 isobaric, γ₊ S66 non-isobaric), ``plateau`` (ρ̃t, or ξβρ̃t/(c*γ₊)), ``regime``.
    Values are NaN where no steady front exists (α ≥ β) or the variant is not covered:
    the non-isobaric interior is solved for the horizontal drag without vertical
    transport only (the isobaric interior carries no flux, so every drag law is covered).
    """
    reg = regime(params.alpha, params.beta, params.xi)
    nan = jnp.asarray(jnp.nan, params.alpha.dtype)
    out = {"c_star": nan, "periphery_width": nan, "interior_decay_rate": nan,
           "plateau": nan}
    curv = 0.0 if radius is None else 1.0 / jnp.asarray(radius, params.alpha.dtype)
    if reg == "isobaric":
        out = _travelling_front(params, "isobaric", model.drag, curv)
    elif (reg == "non-isobaric" and model.drag == "horizontal" and radius is None
          and not model.vertical_transport):
        out = _travelling_front(params, "non-isobaric", "horizontal")
    return dict(out, regime=reg)


# ----------------------------------------------------------------------------- sphere (S95–S98)


def sphere_cap_area(r, R):
    """S95: area of the geodesic cap of radius r on a sphere of radius R [length²]."""
    return 2.0 * jnp.pi * R ** 2 * (1.0 - jnp.cos(r / R))


def sphere_velocity(r, R, alpha):
    """Velocity at geodesic distance r of an incompressible biofilm growing at rate α.

    From dA(r)/dt = αA(r) (S95): v = αA/(dA/dr) = αA/(2πR sin(r/R)) = αR tan(r/(2R)),
    the corrected S96. [length/time]
    """
    return alpha * R * jnp.tan(r / (2.0 * R))


def sphere_velocity_s96_printed(r, R, alpha):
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


# ----------------------------------------------------------------------------- configs (host)


@dataclasses.dataclass(frozen=True)
class Numerics:
    """Numerical settings, in the config's length/time units (converted once)."""

    dx: float = 0.05
    t_final: float = 40.0
    cfl: float = 0.9
    initial_radius: float = 1.0
    initial_density: float = 1.2
    length: float | None = None
    n_frames: int = 201
    solver: str = "heun"


@dataclasses.dataclass(frozen=True)
class ContinuumConfig:
    """A loaded config: params (internal units), model, numerics, and output units.

    ``length_unit``/``time_unit`` name the internal units; ``speed_to_output`` converts
    a speed to ``speed_unit`` (μm/h for dimensional configs).
    """

    params: ContinuumParams
    model: ContinuumModel
    numerics: Numerics
    units: str
    inputs: dict
    source: str = "<dict>"
    length_unit: str = "ℓ"
    time_unit: str = "1/α"
    speed_unit: str = "ℓα"
    speed_to_output: float = 1.0


_ND_PHYS = {"alpha": (1.0, "rate"), "beta": (None, "rate"), "xi": (None, "ratio"),
            "lambda": (1.0, "modulus"), "eta": (1.0, "drag"), "rho0": (1.0, "density"),
            "rho_t": (None, "density")}
_DIM_PHYS = {"alpha_per_h": (None, "rate"), "beta_per_h": (None, "rate"),
             "xi": (None, "ratio"), "lambda_pN_per_um": (None, "modulus"),
             "eta_Pa_s": (None, "drag"), "drag_length_um": (1.0, "length"),
             "rho0": (1.0, "density"), "rho_t": (None, "density")}
_MODEL_KEYS = {"drag", "vertical_transport", "geometry", "units"}
_ND_NUM = {"dx", "t_final", "cfl", "initial_radius", "initial_density", "length",
           "n_frames", "solver", "switch_width"}
_DIM_NUM = {"dx_um", "t_final_h", "cfl", "initial_radius_um", "initial_density",
            "length_um", "n_frames", "solver", "switch_width"}


def _err(key, value, allowed):
    return ContinuumConfigError(f"continuum.{key} = {value!r}: {allowed}")


def _num(table, key, default, where, *, positive=True, allow_zero=False, integer=False):
    if key not in table:
        if default is None:
            raise ContinuumConfigError(f"continuum.{where}{key} is missing: a required number")
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _err(where + key, v, "must be a finite number")
    if integer and (int(v) != v):
        raise _err(where + key, v, "must be an integer")
    if positive and (v < 0 or (v == 0 and not allow_zero)):
        raise _err(where + key, v, "must be ≥ 0" if allow_zero else "must be > 0")
    return int(v) if integer else float(v)


def parse_config(doc: Mapping[str, Any], source: str = "<dict>") -> ContinuumConfig:
    """Validate a parsed TOML document (with a ``[continuum]`` table) → `ContinuumConfig`.

    Nondimensional keys: alpha, beta, xi, lambda, eta, rho0, rho_t (α = λ = η = 1 and
    ρ̃0 = 1 by default). Dimensional keys (``units = "dimensional"``): alpha_per_h,
    beta_per_h, lambda_pN_per_um, eta_Pa_s, drag_length_um (default 1), xi, rho0, rho_t;
    converted once to μm, pN, s. Model keys: drag, vertical_transport, geometry. A
    ``[continuum.numerics]`` table holds dx, t_final, cfl, initial_radius,
    initial_density, length, n_frames, solver, switch_width (dimensional: dx_um,
    t_final_h, initial_radius_um, length_um). Raises `ContinuumConfigError` (one line).
    """
    if "continuum" not in doc or not isinstance(doc["continuum"], Mapping):
        raise ContinuumConfigError("continuum: missing [continuum] table")
    extra = set(doc) - {"continuum"}
    if extra:
        raise ContinuumConfigError(f"{sorted(extra)[0]}: unknown top-level table "
                                   "(allowed: [continuum])")
    t = dict(doc["continuum"])
    num_t = t.pop("numerics", {})
    if not isinstance(num_t, Mapping):
        raise _err("numerics", num_t, "must be a table")
    units = t.get("units", "nondimensional")
    if units not in ("nondimensional", "dimensional"):
        raise _err("units", units, "must be 'nondimensional' or 'dimensional'")
    phys = _DIM_PHYS if units == "dimensional" else _ND_PHYS
    num_keys = _DIM_NUM if units == "dimensional" else _ND_NUM
    for k in t:
        if k not in phys and k not in _MODEL_KEYS:
            raise ContinuumConfigError(
                f"continuum.{k}: unknown key for units = '{units}' (allowed: "
                f"{', '.join(sorted(set(phys) | _MODEL_KEYS))})")
    for k in num_t:
        if k not in num_keys:
            raise ContinuumConfigError(
                f"continuum.numerics.{k}: unknown key (allowed: {', '.join(sorted(num_keys))})")
    vals = {k: _num(t, k, d, "") for k, (d, _) in phys.items()}
    if not vals["xi"] <= 1.0:
        raise _err("xi", vals["xi"], "must be in (0, 1] (vertical/horizontal footprint)")
    if not vals["rho_t"] > vals["rho0"]:
        raise _err("rho_t", vals["rho_t"], f"must be > rho0 = {vals['rho0']}")
    drag = t.get("drag", "total" if t.get("vertical_transport", False) else "horizontal")
    if drag not in DRAG_LAWS:
        raise _err("drag", drag, f"must be one of {', '.join(DRAG_LAWS)}")
    vt = t.get("vertical_transport", False)
    if not isinstance(vt, bool):
        raise _err("vertical_transport", vt, "must be true or false")
    geometry = t.get("geometry", "planar")
    if geometry not in GEOMETRIES:
        raise _err("geometry", geometry, f"must be one of {', '.join(GEOMETRIES)}")
    model = ContinuumModel(drag=drag, vertical_transport=vt, geometry=geometry)

    eps = _num(num_t, "switch_width", default_switch_width(vals["rho0"], vals["rho_t"]),
               "numerics.", allow_zero=True)
    cfl = _num(num_t, "cfl", 0.9, "numerics.")
    if cfl > 1.0:
        raise _err("numerics.cfl", cfl, "must be in (0, 1]")
    n_frames = _num(num_t, "n_frames", 201, "numerics.", integer=True)
    if n_frames < 9:
        raise _err("numerics.n_frames", n_frames, "must be ≥ 9")
    solver = num_t.get("solver", "heun")
    if solver not in SOLVERS:
        raise _err("numerics.solver", solver, f"must be one of {', '.join(SOLVERS)}")
    if solver == "tsit5" and eps <= 0:
        raise _err("numerics.solver", solver, "needs numerics.switch_width > 0 "
                   "(adaptive steps need a Lipschitz switch)")
    dens = _num(num_t, "initial_density", 1.2 * vals["rho0"], "numerics.")

    if units == "dimensional":
        h = 3600.0
        alpha = vals["alpha_per_h"] / h                  # 1/s
        beta = vals["beta_per_h"] / h
        lam = vals["lambda_pN_per_um"]                   # pN/μm
        eta = vals["eta_Pa_s"] / vals["drag_length_um"]  # pN·s/μm³ (1 Pa = 1 pN/μm²)
        D = lam / eta
        ell = math.sqrt(D / alpha)
        numerics = Numerics(
            dx=_num(num_t, "dx_um", 0.05 * ell, "numerics."),
            t_final=_num(num_t, "t_final_h", 40.0 / alpha / h, "numerics.") * h,
            cfl=cfl,
            initial_radius=_num(num_t, "initial_radius_um", ell, "numerics."),
            initial_density=dens,
            length=_num(num_t, "length_um", 0.0, "numerics.", allow_zero=True) or None,
            n_frames=n_frames, solver=solver)
        extra_units = dict(length_unit="μm", time_unit="s", speed_unit="μm/h",
                           speed_to_output=h)
    else:
        alpha, beta, lam, eta = vals["alpha"], vals["beta"], vals["lambda"], vals["eta"]
        numerics = Numerics(
            dx=_num(num_t, "dx", 0.05, "numerics."),
            t_final=_num(num_t, "t_final", 40.0 / alpha, "numerics."),
            cfl=cfl,
            initial_radius=_num(num_t, "initial_radius", 1.0, "numerics."),
            initial_density=dens,
            length=_num(num_t, "length", 0.0, "numerics.", allow_zero=True) or None,
            n_frames=n_frames, solver=solver)
        extra_units = {}
    if numerics.initial_radius < numerics.dx:
        raise _err("numerics.initial_radius", numerics.initial_radius,
                   f"must be ≥ dx = {numerics.dx}")
    params = make_params(alpha, beta, vals["xi"], lam, eta, vals["rho0"], vals["rho_t"], eps)
    inputs = dict(vals, units=units, drag=drag, vertical_transport=vt, geometry=geometry,
                  switch_width=eps)
    return ContinuumConfig(params=params, model=model, numerics=numerics, units=units,
                           inputs=inputs, source=source, **extra_units)


def load_config(path) -> ContinuumConfig:
    """Read a TOML file → `ContinuumConfig` (see `parse_config`)."""
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except FileNotFoundError:
        raise ContinuumConfigError(f"config file {str(path)!r}: not found") from None
    except tomllib.TOMLDecodeError as e:
        raise ContinuumConfigError(f"config file {str(path)!r}: invalid TOML ({e})") from None
    return parse_config(doc, source=str(path))


def run_continuum(cfg: ContinuumConfig, *, keep_frames: bool = False) -> dict:
    """Run the PDE and the travelling-front solver for a config; host floats out.

    Keys: c_star, c_star_front, c_star_isobaric_exact, c_star_s90, c_star_kpp,
    periphery_width(_front), interior_decay_rate(_front), interior_decay_rate_s87,
    plateau(_front), kappa, kappa_s86, horizontal_growth_rate, regime, units, inputs;
    speeds also in output units (``*_out``; μm/h for dimensional configs).
    """
    p, m, nm = cfg.params, cfg.model, cfg.numerics
    run, grid = simulate(p, m, dx=nm.dx, t_final=nm.t_final, length=nm.length, cfl=nm.cfl,
                            initial_radius=nm.initial_radius,
                            initial_density=nm.initial_density, n_frames=nm.n_frames,
                            solver=nm.solver)
    meas = measure_front(run, p, grid=grid, geometry=m.geometry)
    tw = travelling_front(p, m)
    reg = tw.pop("regime")
    f = lambda v: None if not np.isfinite(float(v)) else float(v)  # noqa: E731
    iso = regime(p.alpha, p.beta, p.xi) == "isobaric"
    out = {
        "regime": reg,
        "c_star": f(meas["c_star"]),
        "c_star_front": f(tw["c_star"]),
        "c_star_isobaric_exact": f(isobaric_front_speed(p)),
        "c_star_s90": f(s90_speed(p)),
        "c_star_kpp": f(kpp_speed(p)),
        "c_interface": f(meas["c_interface"]),
        "periphery_width": f(meas["periphery_width"]),
        "periphery_width_front": f(tw["periphery_width"]),
        "interior_decay_rate": f(meas["interior_decay_rate"]),
        "interior_decay_rate_front": f(tw["interior_decay_rate"]),
        "interior_decay_rate_s87": f(s87_decay_rate(p, meas["c_star"])) if iso else None,
        "plateau": f(meas["plateau"]),
        "plateau_front": f(tw["plateau"]),
        "kappa": f(meas["kappa"]),
        "kappa_s86": f(s86_kappa(p)) if iso else None,
        "horizontal_growth_rate": f(meas["horizontal_growth_rate"]),
        "min_rho_h": f(meas["min_rho_h"]),
        "alpha_minus_beta": float(p.alpha - p.beta),
        "front_position": f(meas["front_position"]),
        "units": {"length": cfg.length_unit, "time": cfg.time_unit,
                  "speed_out": cfg.speed_unit},
        "inputs": cfg.inputs,
        "numerics": dataclasses.asdict(nm),
        "source": cfg.source,
    }
    for k in ("c_star", "c_star_front", "c_star_isobaric_exact", "c_star_s90", "c_star_kpp"):
        out[k + "_out"] = None if out[k] is None else out[k] * cfg.speed_to_output
    if keep_frames:
        out["_run"] = (run, grid, meas)
    return out


# ----------------------------------------------------------------------------- scans (host)


def classify_run(meas: Mapping[str, Any], params: ContinuumParams) -> str:
    """Regime read off a measured run (not from the parameters), host side.

    "no steady front" if N_h still grows (d ln N_h/dt > 0.05α, S53); else "non-isobaric"
    if the interior plateau exceeds ρ̃t by more than 2 % of ρ̃t − ρ̃0 (the ramp itself
    lifts an isobaric plateau by κε ≤ ε = 0.2 % of it); else "isobaric".
    """
    g = float(meas["horizontal_growth_rate"])
    if g > 0.05 * float(params.alpha):
        return "no steady front"
    plateau = float(meas["plateau"])
    if np.isfinite(plateau) and plateau - float(params.rho_t) > 0.02 * float(
            params.rho_t - params.rho0):
        return "non-isobaric"
    return "isobaric"


def phase_scan(ratios=(0.3, 0.6, 0.9, 1.2), xis=(0.2, 0.5, 0.8), *, rho_t=1.5,
               dx=0.1, t_final=25.0) -> list[dict]:
    """Measured points for the phase diagram of Supplementary Fig. 11a (α = 1, λ/η = 1).

    For each α/β in ``ratios`` and ξ in ``xis`` runs the PDE and returns rows with the
    predicted regime (`regime`) and the measured one (`classify_run`).
    """
    rows = []
    for r in ratios:
        for xi in xis:
            p = make_params(alpha=1.0, beta=1.0 / r, xi=xi, rho_t=rho_t)
            run, grid = simulate(p, dx=dx, t_final=t_final)
            meas = measure_front(run, p, grid=grid)
            rows.append({"alpha_over_beta": float(r), "xi": float(xi),
                         "predicted": regime(p.alpha, p.beta, p.xi),
                         "measured": classify_run(meas, p),
                         "c_star": float(meas["c_star"]),
                         "plateau": float(meas["plateau"]),
                         "horizontal_growth_rate": float(meas["horizontal_growth_rate"])})
    return rows


def speed_scan(rho_ts=(1.05, 1.1, 1.2, 1.5, 2.0, 3.0, 5.0, 10.0), *, beta=2.5, xi=0.5,
               dx=0.05, t_final=40.0) -> list[dict]:
    """c* over ρ̃t (α = 1, λ/η = 1, ρ̃0 = 1): PDE, travelling front, exact isobaric
    closed form, S90 and the 2√(αλ/η) limit; one row per ρ̃t."""
    rows = []
    for rt in rho_ts:
        p = make_params(alpha=1.0, beta=beta, xi=xi, rho_t=rt)
        c_ex = float(isobaric_front_speed(p))
        length = 1.0 + 1.15 * c_ex * t_final + 12.0
        run, grid = simulate(p, dx=dx, t_final=t_final, length=length)
        meas = measure_front(run, p, grid=grid)
        tw = travelling_front(p)
        rows.append({"rho_t": float(rt), "c_star": float(meas["c_star"]),
                     "c_star_front": float(tw["c_star"]), "c_star_exact": c_ex,
                     "c_star_s90": float(s90_speed(p)), "c_star_kpp": float(kpp_speed(p)),
                     "periphery_width": float(meas["periphery_width"]),
                     "periphery_width_front": float(tw["periphery_width"]),
                     "switch_width": float(p.switch_width)})
    return rows
