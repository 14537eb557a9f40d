"""Runs on the host: one config (`run_continuum`), the phase diagram and the speed scan
of Supplementary Fig. 11, the Fig. 11b profiles. Host floats and numpy arrays out;
the config object is built by `biofilm_jax.config.parse_continuum_config`."""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

import numpy as np

from .fronts import (
    isobaric_front_speed,
    kpp_speed,
    measure_front,
    regime,
    kappa_S86,
    decay_rate_S87,
    speed_S90,
    travelling_front,
)
from .model import ContinuumModel, ContinuumParams, cell_centres, make_params
from .solvers import Numerics, simulate

#: β/α of the two panels of Supplementary Fig. 11b (α = 1, ξ = 0.5, ρ̃t = 1.5).
FIG11B_BETAS = {"isobaric": 2.5, "non-isobaric": 1.25}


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
        "c_star_s90": f(speed_S90(p)),
        "c_star_kpp": f(kpp_speed(p)),
        "c_interface": f(meas["c_interface"]),
        "periphery_width": f(meas["periphery_width"]),
        "periphery_width_front": f(tw["periphery_width"]),
        "interior_decay_rate": f(meas["interior_decay_rate"]),
        "interior_decay_rate_front": f(tw["interior_decay_rate"]),
        "interior_decay_rate_s87": f(decay_rate_S87(p, meas["c_star"])) if iso else None,
        "plateau": f(meas["plateau"]),
        "plateau_front": f(tw["plateau"]),
        "kappa": f(meas["kappa"]),
        "kappa_s86": f(kappa_S86(p)) if iso else None,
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
                     "c_star_s90": float(speed_S90(p)), "c_star_kpp": float(kpp_speed(p)),
                     "periphery_width": float(meas["periphery_width"]),
                     "periphery_width_front": float(tw["periphery_width"]),
                     "switch_width": float(p.switch_width)})
    return rows

def _profile(run, grid, meas, xi):
    """Last-frame profiles against the shifted coordinate x − s(t) (host arrays)."""
    x = cell_centres(grid, np.float64, xp=np) - float(meas["front_position"])
    rh, rv = np.asarray(run.frames.rho_h[-1]), np.asarray(run.frames.rho_v[-1])
    return x, rh, rv, rh + xi * rv


def fig11b_profiles(dx=0.05, t_final=40.0) -> dict:
    """The runs of Supplementary Fig. 11b (α = 1, λ/η = 1, ξ = 0.5, ρ̃t = 1.5, β/α from
    `FIG11B_BETAS`), host arrays on the shifted coordinate x − s(t).

    One entry per regime: ``x``, ``rho_h``, ``rho_v``, ``rho_tot`` (shape (n_cells,)),
    ``beta``, ``c_star``; the non-isobaric one also ``x_vel``, ``rho_tot_vel``,
    ``c_star_vel`` of the vertical-transport variant (S91–S93, total drag).
    """
    out = {}
    length = 1.0 + 0.95 * t_final + 10
    for name, b in FIG11B_BETAS.items():
        p = make_params(alpha=1.0, beta=b, xi=0.5, rho_t=1.5)
        run, grid = simulate(p, dx=dx, t_final=t_final, length=length)
        meas = measure_front(run, p, grid=grid)
        x, rh, rv, rt = _profile(run, grid, meas, 0.5)
        out[name] = {"x": x, "rho_h": rh, "rho_v": rv, "rho_tot": rt, "beta": b,
                     "c_star": float(meas["c_star"])}
        if name == "non-isobaric":  # inset: the vertical-transport variant (S91–S93)
            m2 = ContinuumModel(drag="total", vertical_transport=True)
            run2, _ = simulate(p, m2, dx=dx, t_final=t_final, length=length)
            meas2 = measure_front(run2, p, grid=grid)
            x2, _, _, rt2 = _profile(run2, grid, meas2, 0.5)
            out[name].update(x_vel=x2, rho_tot_vel=rt2, c_star_vel=float(meas2["c_star"]))
    return out
