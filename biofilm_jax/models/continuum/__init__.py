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

Where the seed's printed formulas are wrong (checked in tests/models/test_continuum.py)
---------------------------------------------------------------------------------------
* S48 "ρ̃_h" / S93 "ρ̃_tot" / S44 "1": three drag laws; derivations use ρ_h (above).
* S72: the prefactor is e^{−q}, not e^{−κq} (it is S71 at x = x_t).
* S74: not a consequence of S72–S73. Eliminating the cosh between them gives (w, δ
  as defined there, x_t < 0 so w < 0)
  ρ̃t/ρ̃0 = e^{−w} δ sinh(√(w²−δ²))/√(w²−δ²) · [ξχδ/(4w) − w/δ
  + √((w/δ + ξχδ/(4w))² − (1 + χ(ξ − 1)))]⁻¹ — the printed form lacks the factor δ
  and the square root inside sinh, has −√ for +√, and a spurious δ multiplying
  1 + χ(ξ − 1) (`rhs_S74`, `rhs_S74_printed`).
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
unit √(D/α), time unit 1/α); the dimensional config is converted once to μm, pN, s
by `biofilm_jax.config.parse_continuum_config` (this package reads no files).

Modules
-------
model    parameters, grid, state, pressure S49, switch S50, vector field S46–S52, S91–S94
solvers  `stable_dt`, `solve` (diffrax), `simulate` (host wrapper and run checks)
fronts   front measurement, closed forms (S66, S74, S77, S86–S90), travelling fronts
sphere   S95–S98 and the flat S45
scans    `run_continuum` (one config), `classify_run`, `phase_scan`, `speed_scan`,
         `fig11b_profiles` (Supplementary Fig. 11)
"""

from __future__ import annotations

from .fronts import (
    front_position,
    horizontal_count,
    interface_position,
    interior_exponent,
    isobaric_front_speed,
    isobaric_periphery_width,
    kpp_speed,
    measure_front,
    noniso_plateau,
    regime,
    rhs_S74,
    rhs_S74_printed,
    kappa_S86,
    decay_rate_S87,
    speed_S90,
    travelling_front,
)
from .model import (
    DRAG_LAWS,
    GEOMETRIES,
    REGIMES,
    ContinuumConfigError,
    ContinuumModel,
    ContinuumParams,
    ContinuumRun,
    ContinuumState,
    Grid,
    cell_centres,
    cell_metric,
    default_switch_width,
    initial_state,
    make_grid,
    make_params,
    pressure,
    verticalization_switch,
    vector_field,
)
from .scans import (
    FIG11B_BETAS,
    ContinuumConfig,
    classify_run,
    fig11b_profiles,
    phase_scan,
    run_continuum,
    speed_scan,
)
from .solvers import SOLVERS, Numerics, simulate, solve, stable_dt
from .sphere import (
    flat_pressure,
    sphere_cap_area,
    sphere_pressure,
    sphere_pressure_quadrature,
    sphere_velocity,
    sphere_velocity_S96_printed,
)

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
    "SOLVERS",
    "FIG11B_BETAS",
    "make_params",
    "default_switch_width",
    "pressure",
    "verticalization_switch",
    "vector_field",
    "initial_state",
    "make_grid",
    "cell_metric",
    "cell_centres",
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
    "speed_S90",
    "kpp_speed",
    "kappa_S86",
    "decay_rate_S87",
    "interior_exponent",
    "noniso_plateau",
    "rhs_S74",
    "rhs_S74_printed",
    "sphere_cap_area",
    "sphere_velocity",
    "sphere_velocity_S96_printed",
    "sphere_pressure",
    "sphere_pressure_quadrature",
    "flat_pressure",
    "run_continuum",
    "classify_run",
    "phase_scan",
    "speed_scan",
    "fig11b_profiles",
]
