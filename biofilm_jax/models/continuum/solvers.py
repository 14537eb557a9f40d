"""Time integration of the method-of-lines system (diffrax), its step and its checks.

`solve` is pure and jit-able; `simulate` is the host wrapper that picks the grid, the
fixed step (`stable_dt`) and the initial condition, then checks the run. Lengths and
times are in the parameters' units (ℓ = √(D/α) and 1/α for nondimensional ones).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

from ...errors import ContinuumError
from .fronts import front_position, horizontal_count
from .model import (
    ContinuumConfigError,
    ContinuumModel,
    ContinuumParams,
    ContinuumRun,
    ContinuumState,
    Grid,
    initial_state,
    make_grid,
    vector_field,
)

SOLVERS = ("heun", "euler", "tsit5")


@dataclasses.dataclass(frozen=True)
class Numerics:
    """Numerical settings, in the config's length/time units (converted once).

    The defaults are the nondimensional ones (ℓ = √(D/α) = 1, 1/α = 1): cell width dx,
    run length t_final, step fraction cfl of `stable_dt`, initial region of radius
    initial_radius at density initial_density·ρ̃0 (Supplementary Video 4), domain
    [0, length] (None: long enough for the KPP edge), n_frames saved frames, solver
    one of `SOLVERS`. `simulate` and the config parser scale them by ℓ, 1/α and ρ̃0.
    """

    dx: float = 0.05
    t_final: float = 40.0
    cfl: float = 0.9
    initial_radius: float = 1.0
    initial_density: float = 1.2
    length: float | None = None
    n_frames: int = 201
    solver: str = "heun"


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


@functools.partial(jax.jit, static_argnames=("model", "grid", "n_steps", "n_frames",
                                             "dense_per_frame", "solver", "rtol", "atol"))
def solve(params: ContinuumParams, state0: ContinuumState, t_final, *, model: ContinuumModel,
          grid: Grid, n_steps: int, n_frames: int, dense_per_frame: int = 10,
          solver: str = "heun", rtol: float = 1e-6, atol: float = 1e-9) -> ContinuumRun:
    """Integrate the method-of-lines system of S46–S47 (`vector_field`) from t = 0 to
    ``t_final`` (pure, jit-able); state0 fields shape (n_cells,).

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
    """Bound on ρ_h for the uniform-drag step limit: twice max(initial density, ρ̃t)."""
    return 2.0 * max(float(init_density), float(params.rho_t))


def simulate(params: ContinuumParams, model: ContinuumModel = ContinuumModel(), *,
             dx: float = Numerics.dx, t_final: float | None = None,
             length: float | None = None, cfl: float = Numerics.cfl,
             initial_radius: float | None = None, initial_density: float | None = None,
             n_frames: int = Numerics.n_frames, dense_per_frame: int = 10,
             solver: str = Numerics.solver, rtol: float = 1e-6, atol: float = 1e-9,
             check: bool = True):
    """Host wrapper: grid, step and initial condition chosen, then `solve`.

    Defaults (in units of ℓ = √(D/α), 1/α): t_final = 40/α, initial region of radius
    ℓ at density 1.2 ρ̃0 (Supplementary Video 4), domain long enough for an edge moving
    at 2.1√(αD) (the KPP bound). Returns (`ContinuumRun`, `Grid`). With ``check``,
    raises `ContinuumError` if the run is non-finite, went negative beyond what the model
    itself produces, or the edge reached the end of the domain.
    """
    alpha, D = float(params.alpha), float(params.lam) / float(params.eta)
    ell = math.sqrt(D / alpha)
    t_final = Numerics.t_final / alpha if t_final is None else float(t_final)
    r0 = Numerics.initial_radius * ell if initial_radius is None else float(initial_radius)
    dens = (Numerics.initial_density * float(params.rho0) if initial_density is None
            else float(initial_density))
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
    """Raise `ContinuumError` if frames (n_frames, n_cells) are non-finite, negative beyond
    what S51 itself gives, or reach the last 3 cells of the domain."""
    rh, rv = np.asarray(ys.rho_h), np.asarray(ys.rho_v)
    if not (np.all(np.isfinite(rh)) and np.all(np.isfinite(rv))):
        raise ContinuumError("continuum run is not finite: lower cfl or dx")
    scale = max(float(params.rho_t), float(np.max(rh)))
    if np.min(rv) < -1e-6 * scale or np.min(rh) < -1e-2 * scale:
        raise ContinuumError(f"continuum run went negative (min ρ_h = {np.min(rh):.3g}, "
                             f"min ρ_v = {np.min(rv):.3g}): lower cfl")
    # Small negative ρ_h deep in a non-isobaric interior is the S51 model itself (the
    # flux −∇p/η does not vanish with ρ_h); it is reported as ``min_rho_h``, not hidden.
    if np.max(rh[:, -3:] + rv[:, -3:]) > 0:
        raise ContinuumError("the edge reached the end of the domain: give a longer domain "
                             f"(now {grid.length:g}) or a shorter t_final")

