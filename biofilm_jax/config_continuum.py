"""The continuum model's config (``[continuum]``, ``[continuum.numerics]``) → a
`biofilm_jax.models.continuum.ContinuumConfig`; re-exported by `biofilm_jax.config`,
whose generic checks (numbers, choices, one-line `ConfigError`) it uses."""

from __future__ import annotations

import contextlib
import math
from typing import Any, Mapping

from .config import (
    _CONTINUUM_WORDING,
    _HOUR,
    ConfigError,
    _bad,
    _choice,
    _first_unknown,
    _get_number,
    read_toml,
)

__all__ = ["load_continuum_config", "parse_continuum_config"]


# ----------------------------------------------------------------------------- [continuum]

# [continuum] physical keys → default (None: required); nondimensional or with units
_CONT_ND_PHYS = {"alpha": 1.0, "beta": None, "xi": None, "lambda": 1.0, "eta": 1.0,
                 "rho0": 1.0, "rho_t": None}
_CONT_DIM_PHYS = {"alpha_per_h": None, "beta_per_h": None, "xi": None,
                  "lambda_pN_per_um": None, "eta_Pa_s": None, "drag_length_um": 1.0,
                  "rho0": 1.0, "rho_t": None}
_CONT_MODEL_KEYS = {"drag", "vertical_transport", "geometry", "units"}
_CONT_ND_NUM = {"dx", "t_final", "cfl", "initial_radius", "initial_density", "length",
                "n_frames", "solver", "switch_width"}
_CONT_DIM_NUM = {"dx_um", "t_final_h", "cfl", "initial_radius_um", "initial_density",
                 "length_um", "n_frames", "solver", "switch_width"}
_CONT = "continuum"
_CONT_NUM = "continuum.numerics"


@contextlib.contextmanager
def _continuum_errors():
    """Raise the generic checks' `ConfigError` as the continuum's `ContinuumConfigError`
    (a subclass of it)."""
    from .models.continuum import ContinuumConfigError

    try:
        yield
    except ContinuumConfigError:
        raise
    except ConfigError as e:
        raise ContinuumConfigError(str(e)) from None


def _continuum_tables(doc: Mapping[str, Any]):
    """(the [continuum] table without numerics, the [continuum.numerics] table, units);
    unknown tables and keys are rejected here."""
    if "continuum" not in doc or not isinstance(doc["continuum"], Mapping):
        raise ConfigError("continuum: missing [continuum] table")
    extra = _first_unknown(sorted(doc), {"continuum"})
    if extra is not None:
        raise ConfigError(f"{extra}: unknown top-level table (allowed: [continuum])")
    t = dict(doc["continuum"])
    num_t = t.pop("numerics", {})
    if not isinstance(num_t, Mapping):
        raise _bad(_CONT, "numerics", num_t, "must be a table", _CONTINUUM_WORDING)
    units = t.get("units", "nondimensional")
    if units not in ("nondimensional", "dimensional"):
        raise _bad(_CONT, "units", units, "must be 'nondimensional' or 'dimensional'",
                   _CONTINUUM_WORDING)
    dim = units == "dimensional"
    allowed = set(_CONT_DIM_PHYS if dim else _CONT_ND_PHYS) | _CONT_MODEL_KEYS
    k = _first_unknown(t, allowed)
    if k is not None:
        raise ConfigError(f"continuum.{k}: unknown key for units = '{units}' (allowed: "
                          f"{', '.join(sorted(allowed))})")
    num_keys = _CONT_DIM_NUM if dim else _CONT_ND_NUM
    k = _first_unknown(num_t, num_keys)
    if k is not None:
        raise ConfigError(
            f"continuum.numerics.{k}: unknown key (allowed: {', '.join(sorted(num_keys))})")
    return t, num_t, units


def _continuum_physics(t, dim: bool) -> dict:
    """The physical numbers as written (each > 0; ξ ≤ 1, ρ̃t > ρ̃0)."""
    phys = _CONT_DIM_PHYS if dim else _CONT_ND_PHYS
    vals = {k: _get_number(t, k, d, _CONT, lower="positive", wording=_CONTINUUM_WORDING)
            for k, d in phys.items()}
    if not vals["xi"] <= 1.0:
        raise _bad(_CONT, "xi", vals["xi"], "must be in (0, 1] (vertical/horizontal footprint)",
                   _CONTINUUM_WORDING)
    if not vals["rho_t"] > vals["rho0"]:
        raise _bad(_CONT, "rho_t", vals["rho_t"], f"must be > rho0 = {vals['rho0']}",
                   _CONTINUUM_WORDING)
    return vals


def _continuum_model(t, C):
    """drag (default "total" with vertical transport, else "horizontal"), vertical
    transport, geometry → `ContinuumModel`."""
    vt = t.get("vertical_transport", False)
    drag = _choice(_CONT, "drag", t.get("drag", "total" if vt else "horizontal"), C.DRAG_LAWS,
                   _CONTINUUM_WORDING)
    if not isinstance(vt, bool):
        raise _bad(_CONT, "vertical_transport", vt, "must be true or false", _CONTINUUM_WORDING)
    geometry = _choice(_CONT, "geometry", t.get("geometry", "planar"), C.GEOMETRIES,
                       _CONTINUUM_WORDING)
    return C.ContinuumModel(drag=drag, vertical_transport=vt, geometry=geometry)


def _continuum_rates(vals, dim: bool):
    """(α, β, λ, η) in the internal units: as written (nondimensional), or 1/s, pN/μm and
    η₂D = η/ℓ_η in pN·s/μm³ (1 Pa = 1 pN/μm²)."""
    if not dim:
        return vals["alpha"], vals["beta"], vals["lambda"], vals["eta"]
    return (vals["alpha_per_h"] / _HOUR, vals["beta_per_h"] / _HOUR, vals["lambda_pN_per_um"],
            vals["eta_Pa_s"] / vals["drag_length_um"])


def _continuum_numerics(num_t, vals, eps, dim: bool, alpha, ell, C):
    """[continuum.numerics] → `Numerics` in internal units (dimensional keys in μm and h;
    defaults from `Numerics`, scaled by ℓ = √(D/α), 1/α and ρ̃0)."""
    N, w, wd = C.Numerics, _CONT_NUM, _CONTINUUM_WORDING
    cfl = _get_number(num_t, "cfl", N.cfl, w, lower="positive", wording=wd)
    if cfl > 1.0:
        raise _bad(w, "cfl", cfl, "must be in (0, 1]", wd)
    n_frames = int(_get_number(num_t, "n_frames", N.n_frames, w, lower="positive", whole=True,
                               wording=wd))
    if n_frames < 9:
        raise _bad(w, "n_frames", n_frames, "must be ≥ 9", wd)
    solver = _choice(w, "solver", num_t.get("solver", N.solver), C.SOLVERS, wd)
    if solver == "tsit5" and eps <= 0:
        raise _bad(w, "solver", solver, "needs numerics.switch_width > 0 "
                   "(adaptive steps need a Lipschitz switch)", wd)
    dens = _get_number(num_t, "initial_density", N.initial_density * vals["rho0"], w,
                       lower="positive", wording=wd)
    um, h, hour, ell = ("_um", "_h", _HOUR, ell) if dim else ("", "", 1.0, 1.0)
    numerics = N(
        dx=_get_number(num_t, "dx" + um, N.dx * ell, w, lower="positive", wording=wd),
        t_final=_get_number(num_t, "t_final" + h, N.t_final / alpha / hour, w,
                            lower="positive", wording=wd) * hour,
        cfl=cfl,
        initial_radius=_get_number(num_t, "initial_radius" + um, N.initial_radius * ell, w,
                                   lower="positive", wording=wd),
        initial_density=dens,
        length=_get_number(num_t, "length" + um, 0.0, w, lower="nonnegative",
                           wording=wd) or None,
        n_frames=n_frames, solver=solver)
    if numerics.initial_radius < numerics.dx:
        raise _bad(w, "initial_radius", numerics.initial_radius, f"must be ≥ dx = {numerics.dx}",
                   wd)
    return numerics


def parse_continuum_config(doc: Mapping[str, Any], source: str = "<dict>"):
    """Validate a parsed TOML document (with a ``[continuum]`` table) →
    `biofilm_jax.models.continuum.ContinuumConfig`.

    Nondimensional keys: alpha, beta, xi, lambda, eta, rho0, rho_t (α = λ = η = 1 and
    ρ̃0 = 1 by default). Dimensional keys (``units = "dimensional"``): alpha_per_h,
    beta_per_h, lambda_pN_per_um, eta_Pa_s, drag_length_um (default 1), xi, rho0, rho_t;
    converted once to μm, pN, s. Model keys: drag, vertical_transport, geometry. A
    ``[continuum.numerics]`` table holds dx, t_final, cfl, initial_radius,
    initial_density, length, n_frames, solver, switch_width (dimensional: dx_um,
    t_final_h, initial_radius_um, length_um). Raises `ContinuumConfigError` (one line).
    """
    from .models import continuum as C  # here, so that `import biofilm_jax` skips diffrax

    with _continuum_errors():
        t, num_t, units = _continuum_tables(doc)
        dim = units == "dimensional"
        vals = _continuum_physics(t, dim)
        model = _continuum_model(t, C)
        eps = _get_number(num_t, "switch_width", C.default_switch_width(vals["rho0"], vals["rho_t"]),
                          _CONT_NUM, lower="nonnegative", wording=_CONTINUUM_WORDING)
        alpha, beta, lam, eta = _continuum_rates(vals, dim)
        ell = math.sqrt(lam / eta / alpha)
        numerics = _continuum_numerics(num_t, vals, eps, dim, alpha, ell, C)
    params = C.make_params(alpha, beta, vals["xi"], lam, eta, vals["rho0"], vals["rho_t"], eps)
    inputs = dict(vals, units=units, drag=model.drag,
                  vertical_transport=model.vertical_transport, geometry=model.geometry,
                  switch_width=eps)
    out_units = (dict(length_unit="μm", time_unit="s", speed_unit="μm/h", speed_to_output=_HOUR)
                 if dim else {})
    return C.ContinuumConfig(params=params, model=model, numerics=numerics, units=units,
                             inputs=inputs, source=source, **out_units)


def load_continuum_config(path):
    """Read a TOML file → `biofilm_jax.models.continuum.ContinuumConfig` (see
    `parse_continuum_config`); a missing or invalid file is a `ContinuumConfigError`."""
    with _continuum_errors():
        doc = read_toml(path, _CONTINUUM_WORDING)
    return parse_continuum_config(doc, source=str(path))
