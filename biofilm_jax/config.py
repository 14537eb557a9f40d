"""Configuration files (TOML) → `Params` or a continuum config, units checked at load time.

The one TOML/units parser of the package: every section of every config is read
here (the model's ``[model]``, ``[params]``, ``[run]``, ``[init]``, and the
continuum model's ``[continuum]``); the numerical code only takes numbers.
Every dimensional key carries its unit in its name (``R_um``, ``t_double_min``,
``eta1_Pa_s``, ``alpha_per_h``, …); the loader converts once to μm, pN, s.  Bad
input stops with a `ConfigError` whose one-line message names the key, the value
and the allowed range.

Example (all keys optional; missing ones take the seed's defaults, `biofilm_jax.params`)::

    [model]
    mode = "quasi3d"          # or "full3d"

    [params]
    R_um = 0.8
    l0_um = 1.0
    Y_Pa = 450.0              # with nu, gives E0 = Y/(2 − 2ν²); or give E0_Pa
    nu = 0.49
    delta0_over_R = 0.04      # or delta0_um, or Sigma0_pN_per_um
    t_double_min = 35.0       # or alpha_mean_per_h, …
    alpha_sd_rel = 0.2        # s.d. of α relative to ⟨α⟩
    eta1_Pa_s = 2e5
    eta0_Pa_s = 2000.0        # default: 20 (full3d) or 1e-2·η1 (quasi3d)

The continuum config (`load_continuum_config`) is described at `parse_continuum_config`.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import tomllib
from typing import Any, Mapping, NamedTuple

from .errors import ConfigError
from .params import (
    MODES,
    OPTIONAL,
    SEED_ALPHA_SD_REL,
    SEED_DELTA0_OVER_R,
    SEED_NU,
    SEED_T_DOUBLE,
    SEED_Y,
    Params,
    alpha_from_t_double,
    default_eta0,
    delta0_from_sigma0,
    effective_modulus,
    seed_defaults,
    sigma0_from_delta0,
)

__all__ = ["ConfigError", "UNIT_SYSTEMS", "time_unit", "DisplayUnits", "ModelConfig", "RunConfig", "InitConfig", "load_config",
           "parse_config", "validate_params", "config_to_dict", "config_from_dict",
           "apply_overrides", "read_toml", "load_continuum_config", "parse_continuum_config"]


# ----------------------------------------------------------------------------- units

# quantity → (dimension, canonical unit for messages)
_QUANTITIES = {
    "R": "length", "l0": "length", "delta0": "length",
    "E0": "stress", "Y": "stress", "E_surface": "stress", "E_surface_sph": "stress",
    "Sigma0": "tension", "Sigma0_sph": "tension", "Sigma0_cc": "tension",
    "t_double": "time",
    "alpha_mean": "rate", "alpha_sd": "rate",
    "eta0": "viscosity", "eta1": "viscosity",
}
_UNITS = {
    "length": {"um": 1.0, "nm": 1e-3, "mm": 1e3},
    "stress": {"Pa": 1.0, "kPa": 1e3, "pN_per_um2": 1.0},
    "tension": {"pN_per_um": 1.0, "mN_per_m": 1e3, "N_per_m": 1e6},
    "time": {"s": 1.0, "min": 60.0, "h": 3600.0},
    "rate": {"per_s": 1.0, "per_min": 1.0 / 60.0, "per_h": 1.0 / 3600.0},
    "viscosity": {"Pa_s": 1.0, "mPa_s": 1e-3},
}
_DIMENSIONLESS = {"nu", "delta0_over_R", "alpha_sd_rel", "eta0_over_eta1"}
_HOUR = _UNITS["time"]["h"]  # s
#: [model] units: "si" (every dimensional key names its unit, converted to μm, pN, s) or
#: "code" (dimensionless code units, e.g. R = E0 = ⟨α⟩ = 1: keys carry no unit, values
#: are used as written; every parameter and t_end, dt, frame_interval must be given).
UNIT_SYSTEMS = ("si", "code")
_CODE = '([model] units = "code")'



class DisplayUnits(NamedTuple):
    """How times and lengths of a run are printed: ``t / time_scale`` in ``time``,
    lengths in ``length`` (SI: h and μm; code units: the code's own units)."""

    time: str
    time_scale: float
    length: str
    speed: str


def time_unit(units: str | None = "si") -> DisplayUnits:
    """The `DisplayUnits` of a unit system ("si" or "code"; a run file's config "units",
    None meaning "si")."""
    if units == "code":
        return DisplayUnits("t.u.", 1.0, "l.u.", "l.u./t.u.")
    return DisplayUnits("h", _HOUR, "μm", "μm/h")


def _split_unit(key: str, code: bool = False):
    """('R', 'um') for 'R_um'; (key, None) for dimensionless or unknown keys.  In code
    units a quantity is written bare ('R' → ('R', None)) and a unit is an error."""
    if key in _DIMENSIONLESS:
        return key, None
    if code:
        if key in _QUANTITIES:
            return key, None
        q = next((q for q in sorted(_QUANTITIES, key=len, reverse=True) if key.startswith(q + "_")), None)
        if q is not None:
            raise ConfigError(f"params.{key}: code units {_CODE} take no unit: write {q}")
    for q in sorted(_QUANTITIES, key=len, reverse=True):
        if key == q:
            return q, ""
        if key.startswith(q + "_"):
            return q, key[len(q) + 1:]
    return None, None


# ----------------------------------------------------------------------------- generic checks


class _Wording(NamedTuple):
    """How one family of sections words its errors (as they always have: tests pin them).

    A bad value reads ``{where}.{key} = {value!r}{not_allowed}{rule}``; ``rules`` names
    the generic rules (number, finite, integer, positive, nonnegative).
    """

    not_allowed: str
    rules: Mapping[str, str]
    no_file: str    # "{path}"
    bad_toml: str   # "{path}", "{error}"


_MODEL_WORDING = _Wording(
    " is not allowed: ",
    {"number": "must be a number", "finite": "must be finite", "integer": "must be an integer",
     "positive": "must be > 0", "nonnegative": "must be >= 0"},
    "{path}: no such config file", "{path}: not valid TOML: {error}")
_CONTINUUM_WORDING = _Wording(
    ": ",
    {"number": "must be a finite number", "finite": "must be a finite number",
     "integer": "must be an integer", "positive": "must be > 0", "nonnegative": "must be ≥ 0"},
    "config file {path!r}: not found", "config file {path!r}: invalid TOML ({error})")


def _bad(where, key, value, rule, wording=_MODEL_WORDING) -> ConfigError:
    """The one-line error for ``where.key = value`` breaking ``rule`` (text)."""
    return ConfigError(f"{where}.{key} = {value!r}{wording.not_allowed}{rule}")


def _number(where, key, value, *, lower=None, whole=False, wording=_MODEL_WORDING) -> float:
    """``value`` as a finite float (bools are not numbers), whole-valued if ``whole``,
    > 0 if ``lower="positive"``, ≥ 0 if ``lower="nonnegative"``; else a `ConfigError`."""
    rules = wording.rules
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _bad(where, key, value, rules["number"], wording)
    v = float(value)
    if not math.isfinite(v):
        raise _bad(where, key, value, rules["finite"], wording)
    if whole and int(v) != v:
        raise _bad(where, key, value, rules["integer"], wording)
    if lower == "positive" and not v > 0 or lower == "nonnegative" and not v >= 0:
        raise _bad(where, key, value, rules[lower], wording)
    return v


def _get_number(table, key, default, where, **checks) -> float:
    """``table[key]`` checked by `_number` (``checks``), or ``default`` when absent
    (None: the key is required)."""
    if key not in table:
        if default is None:
            raise ConfigError(f"{where}.{key} is missing: a required number")
        return default
    return _number(where, key, table[key], **checks)


def _choice(where, key, value, allowed, wording=_MODEL_WORDING):
    """``value`` if it is one of ``allowed`` (strings), else a `ConfigError`."""
    if value not in allowed:
        raise _bad(where, key, value, f"must be one of {', '.join(allowed)}", wording)
    return value


def _first_unknown(keys, allowed):
    """The first of ``keys`` not in ``allowed``, or None."""
    return next((k for k in keys if k not in allowed), None)


def read_toml(path, wording: _Wording = _MODEL_WORDING) -> dict:
    """The raw dict of a TOML file, with a one-line `ConfigError` on failure."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(wording.no_file.format(path=str(path))) from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(wording.bad_toml.format(path=str(path), error=e)) from None


# ----------------------------------------------------------------------------- [run], [init]

SCHEMES = ("semi_implicit", "euler", "extrapolated", "adaptive")


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """The [run] section: how long, how finely, how reproducibly (s, μm).

    Attributes:
      t_end: simulated duration (s).
      dt: mechanics step (s).
      scheme: "semi_implicit" (block-Jacobi linearly implicit Euler, default)
        "euler" (explicit), "extrapolated" (two semi-implicit half steps and one
        full step, Richardson-extrapolated: second order at a fixed dt), or
        "adaptive" (error-controlled substeps of the semi-implicit step, tolerance
        ``tol``).
      frame_interval: time between saved frames (s); also the chunk length.
      checkpoint_every: frames between checkpoints.
      seed: random seed (growth rates at birth).
      dtype: "float64" or "float32".
      capacity: initial number of cell slots (0: automatic, grows as needed).
      skin: contact-list skin s (μm): pairs closer than 2R + s are evaluated, re-pruned
        when a cell may have moved s/2 (see `contacts`); speed only, not results.
      tol: "adaptive" scheme: local error tolerance per substep, in units of R.
      max_substeps: "adaptive" scheme: substeps allowed per step before the
        run stops (a tip-over can need substeps of ~0.01 s).
      division_angle_sd: s.d. (rad) of a random in-plane turn given to each
        daughter at birth.  0 is the seed's literal rule (daughters keep n
        exactly); but then a colony grown from one cell is a perfectly
        straight chain that can only relieve its compression by standing up,
        and it verticalizes at ~4 cells, unlike the seed's flat early
        colonies.  The default 0.05 rad (3°) breaks that symmetry.
      torque_noise: amplitude (pN·μm) of a random generalized force on each cell's
        orientation, uniform in ±torque_noise per component of G = −∂E/∂n, redrawn
        every step (keyed by step and cell id); the authors' code uses 5e-9 (code
        units) with division_angle_sd = 0 to break the symmetry of a straight
        chain.  0 (default): no noise (and no code for it in the step).
      max_step: a per-cell trust region of the step, in units of R (``max_step_R``): a
        cell whose step would move a point of its centre line farther takes that
        fraction of the step (`schemes.limit_step`); the run reports how many
        cell-steps were limited.  For extreme parameters whose fast events a step
        cannot resolve (η0/η1 = 1e-7: docs/stress.md); 0 (default): off.  Must be
        below the step-size guard (`colony.MAX_MOVE` = 2 R).
    """

    t_end: float = 10 * 3600.0
    dt: float = 2.0
    scheme: str = "semi_implicit"
    frame_interval: float = 300.0
    checkpoint_every: int = 1
    seed: int = 0
    dtype: str = "float64"
    capacity: int = 0
    skin: float = 1.0
    division_angle_sd: float = 0.05
    tol: float = 1e-3
    max_substeps: int = 1000
    torque_noise: float = 0.0
    max_step: float = 0.0


@dataclasses.dataclass(frozen=True)
class InitConfig:
    """The [init] section: the founder cells (μm).

    ``n_cells`` founders, horizontal at the rest height R − δ0, length ℓ0;
    one founder sits at the origin along x; more are placed on a square
    lattice of pitch ``spacing`` with random in-plane orientations.  ``founder_length``:
    the founders' cylinder length (μm); None (default) is ℓ0 (the authors' code: 2R).
    """

    n_cells: int = 1
    spacing: float = 4.0
    founder_length: float | None = None


_RUN_KEYS = {  # key → (field, factor, kind)
    "t_end_s": ("t_end", 1.0, "pos"), "t_end_min": ("t_end", 60.0, "pos"), "t_end_h": ("t_end", 3600.0, "pos"),
    "dt_s": ("dt", 1.0, "pos"), "dt_min": ("dt", 60.0, "pos"),
    "frame_interval_s": ("frame_interval", 1.0, "pos"), "frame_interval_min": ("frame_interval", 60.0, "pos"),
    "checkpoint_every": ("checkpoint_every", 1, "posint"),
    "seed": ("seed", 1, "int"), "capacity": ("capacity", 1, "nonnegint"),
    "skin_um": ("skin", 1.0, "pos"),
    "division_angle_sd_rad": ("division_angle_sd", 1.0, "nonneg"),
    "tol_R": ("tol", 1.0, "pos"),
    "max_substeps": ("max_substeps", 1, "posint"),
    "torque_noise_pN_um": ("torque_noise", 1.0, "nonneg"),
    "max_step_R": ("max_step", 1.0, "nonneg"),
    "scheme": ("scheme", None, SCHEMES), "dtype": ("dtype", None, ("float64", "float32")),
}
_INIT_KEYS = {"n_cells": ("n_cells", 1, "posint"), "spacing_um": ("spacing", 1.0, "pos"),
              "founder_length_um": ("founder_length", 1.0, "pos")}


def _code_keys(keys):
    """A [run]/[init] key table for code units: every unit suffix dropped (``t_end_h`` →
    ``t_end``, factor 1); unitless keys kept."""
    out = {}
    for key, (field, factor, kind) in keys.items():
        bare = next((key[: -len(u) - 1] for u in ("s", "min", "h", "um", "pN_um") if key.endswith("_" + u)
                     and key[: -len(u) - 1] == field), key)
        out.setdefault(bare, (field, 1 if isinstance(factor, int) else (None if factor is None else 1.0), kind))
    return out


_RUN_KEYS_CODE, _INIT_KEYS_CODE = _code_keys(_RUN_KEYS), _code_keys(_INIT_KEYS)
#: [run] keys a code-units config must give (the SI defaults mean nothing there)
_RUN_REQUIRED_CODE = ("t_end", "dt", "frame_interval")
_REAL_KINDS = {"pos": "positive", "nonneg": "nonnegative"}


#: Upper bounds of [run]/[init] values (in the canonical unit: s, μm), beyond which a run
#: cannot be held in memory or finish: field → bound (integers: inclusive).
_TABLE_MAX = {"seed": 2**31 - 1, "capacity": 2**24, "n_cells": 100_000, "max_substeps": 10**7,
              "checkpoint_every": 10**9, "spacing": 1e4, "founder_length": 1e3, "skin": 1e2,
              "max_step": 1.0}  # max_step: in R, below the step-size guard colony.MAX_MOVE = 2 R
#: Steps a run may take (t_end / dt) and a frame may hold (frame_interval / dt).
MAX_STEPS, MAX_STEPS_PER_FRAME = 10**10, 10**7


def _table_value(where, key, value, factor, kind, field=None):
    """One [run]/[init] value: a choice (tuple kind), an integer (TOML int), or a number
    with its range, times ``factor`` (to s, μm); at most `_TABLE_MAX` [field]."""
    if isinstance(kind, tuple):
        return _choice(where, key, value, kind)
    top = _TABLE_MAX.get(field)
    if kind in ("int", "posint", "nonnegint"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise _bad(where, key, value, "must be an integer")
        low = {"posint": 1, "nonnegint": 0}.get(kind, -2**31)
        if value < low or top is not None and value > top:
            raise _bad(where, key, value, f"must be an integer in [{low}, {top}]" if top is not None
                       else f"must be >= {low}")
        return value
    v = _number(where, key, value, lower=_REAL_KINDS[kind]) * factor
    if not math.isfinite(v) or top is not None and v > top:
        bound = f"<= {top / factor:g}" if top is not None else f"< {sys.float_info.max / factor:.3g}"
        raise _bad(where, key, value, f"must be {bound}")
    return v


def _parse_table(table, keys, cls, where, code=False):
    """A [run]/[init] table → ``cls``; ``keys``: key → (field, factor, kind)."""
    vals = {}
    for key, value in table.items():
        if code and key not in keys and key.rsplit("_", 1)[0] in keys:
            raise ConfigError(f"{where}.{key} = {value!r}: code units {_CODE} take no unit: "
                              f"write {key.rsplit('_', 1)[0]}")
        if key not in keys:
            with_unit = [k for k in keys if k.startswith(key + "_")]
            if with_unit:
                raise ConfigError(f"{where}.{key} = {value!r} has no unit: write one of {', '.join(with_unit)}")
            raise ConfigError(f"{where}.{key}: unknown key; allowed keys: {', '.join(sorted(keys))}")
        field, factor, kind = keys[key]
        v = _table_value(where, key, value, factor, kind, field)
        if field in vals:
            raise ConfigError(f"{where}.{key} = {value!r}: {field} is given twice")
        vals[field] = v
    return cls(**vals)


# ----------------------------------------------------------------------------- [params]


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """A resolved configuration: model mode, parameters, run and init sections."""

    mode: str
    params: Params
    run: RunConfig = RunConfig()
    init: InitConfig = InitConfig()
    source: str = "<defaults>"
    units: str = "si"  # "si": μm, pN, s; "code": dimensionless (`UNIT_SYSTEMS`)


# groups of keys that each give the same parameter (at most one of each group)
_EXCLUSIVE = (("E0", "Y"), ("E0", "nu"), ("Sigma0", "delta0", "delta0_over_R"),
              ("t_double", "alpha_mean"), ("alpha_sd", "alpha_sd_rel"),
              ("eta0", "eta0_over_eta1"))


def _unit_factor(where, key, value, q, unit) -> float:
    """Factor from ``unit`` (as written in ``key``) to the canonical unit of quantity q."""
    if unit == "":
        units = ", ".join(f"{q}_{u}" for u in _UNITS[_QUANTITIES[q]])
        raise ConfigError(f"{where}.{key} = {value!r} has no unit: write one of {units}")
    table_u = _UNITS[_QUANTITIES[q]]
    if unit not in table_u:
        raise ConfigError(
            f"{where}.{key} = {value!r}: unknown unit {unit!r} for {q}; "
            f"allowed: {', '.join(table_u)}"
        )
    return table_u[unit]


def _read_quantities(table: Mapping[str, Any], where: str, code: bool = False):
    """[params] keys → (values in μm, pN, s by quantity, the key as written by quantity)."""
    vals: dict[str, float] = {}
    given: dict[str, str] = {}
    for key, value in table.items():
        q, unit = _split_unit(key, code)
        if q is None:
            allowed = sorted(
                (list(_QUANTITIES) if code else
                 [f"{q}_{u}" for q, d in _QUANTITIES.items() for u in list(_UNITS[d])[:1]])
                + list(_DIMENSIONLESS)
            )
            raise ConfigError(f"{where}.{key}: unknown key; allowed keys: {', '.join(allowed)}")
        v = _number(where, key, value)
        if unit is not None:
            v *= _unit_factor(where, key, value, q, unit)
        if q in given:
            raise ConfigError(f"{where}.{key} = {value!r}: {q} is already given as {given[q]}")
        given[q] = key
        vals[q] = v
    for names in _EXCLUSIVE:
        present = [given[n] for n in names if n in given]
        if len(present) > 1:
            raise ConfigError(f"{where}: give only one of {', '.join(present)}")
    return vals, given


def _positive(where, given, q, v, unit):
    """A resolved quantity must be > 0 (the message names the key as written)."""
    if not v > 0:
        raise ConfigError(f"{where}.{given.get(q, q)} = {v:g} is not allowed: must be > 0 {unit}")


def _moduli(vals, given, where):
    """(E0, E_surface) in Pa: E0 given, or Y/(2 − 2ν²) (seed's Y, ν by default); E_surface
    defaults to E0."""
    if "E0" in vals:
        E0 = vals["E0"]
        _positive(where, given, "E0", E0, "Pa")
    else:
        Y = vals.get("Y", SEED_Y)
        _positive(where, given, "Y", Y, "Pa")
        nu = vals.get("nu", SEED_NU)
        if not -1.0 < nu <= 0.5:
            raise ConfigError(f"{where}.nu = {nu:g} is not allowed: must be in (-1, 0.5]")
        E0 = effective_modulus(Y, nu)
    E_s = vals.get("E_surface", E0)
    _positive(where, given, "E_surface", E_s, "Pa")
    return E0, E_s


def _adhesion(vals, given, where, R, E_s) -> float:
    """Σ0 in pN/μm: given, or from δ0 (μm, or δ0/R; seed's δ0/R by default) through S13."""
    if "Sigma0" in vals:
        Sigma0 = vals["Sigma0"]
        if Sigma0 < 0:
            raise ConfigError(f"{where}.{given['Sigma0']} = {Sigma0:g} is not allowed: must be >= 0 pN/μm")
        delta0 = float(delta0_from_sigma0(Sigma0, R, E_s))
        if not delta0 < R:
            raise ConfigError(
                f"{where}.{given['Sigma0']} = {Sigma0:g} is not allowed: it gives δ0 = {delta0:g} μm "
                f">= R = {R:g} μm; must be < {float(sigma0_from_delta0(R, R, E_s)):g} pN/μm"
            )
        return Sigma0
    if "delta0" in vals:
        delta0, key = vals["delta0"], given["delta0"]
    elif "delta0_over_R" in vals:
        delta0, key = vals["delta0_over_R"] * R, "delta0_over_R"
    else:
        delta0, key = SEED_DELTA0_OVER_R * R, None
    if not 0 <= delta0 < R:
        shown = vals.get("delta0_over_R", delta0)
        rng = "[0, 1)" if key == "delta0_over_R" else f"[0, R) = [0, {R:g}) μm"
        raise ConfigError(f"{where}.{key} = {shown:g} is not allowed: must be in {rng}")
    return float(sigma0_from_delta0(delta0, R, E_s))


def _growth(vals, given, table, where, R, l0):
    """(⟨α⟩, s.d. of α) in 1/s: ⟨α⟩ given or from t_double through S5 (seed's 35 min by
    default); s.d. given or relative to ⟨α⟩ (seed's 0.2 by default)."""
    if "alpha_mean" in vals:
        alpha = vals["alpha_mean"]
        _positive(where, given, "alpha_mean", alpha, "1/s")
    else:
        t_double = vals.get("t_double", SEED_T_DOUBLE)
        _positive(where, given, "t_double", t_double, "s")
        alpha = float(alpha_from_t_double(t_double, R, l0))
    if "alpha_sd" in vals:
        alpha_sd = vals["alpha_sd"]
    else:
        alpha_sd = vals.get("alpha_sd_rel", SEED_ALPHA_SD_REL) * alpha
    if alpha_sd < 0:
        k = given.get("alpha_sd", "alpha_sd_rel")
        raise ConfigError(f"{where}.{k} = {table[k]!r} is not allowed: must be >= 0")
    return alpha, alpha_sd


def _viscosities(vals, given, table, where, mode, eta1_default):
    """(η0, η1) in Pa·s: η0 given, relative to η1, or the mode's default (`default_eta0`)."""
    eta1 = vals.get("eta1", eta1_default)
    _positive(where, given, "eta1", eta1, "Pa·s")
    if "eta0" in vals:
        eta0 = vals["eta0"]
    elif "eta0_over_eta1" in vals:
        eta0 = vals["eta0_over_eta1"] * eta1
    else:
        eta0 = default_eta0(mode, eta1)
    if not eta0 > 0:
        k = given.get("eta0", "eta0_over_eta1")
        raise ConfigError(f"{where}.{k} = {table[k]!r} is not allowed: must be > 0")
    return eta0, eta1


#: code units: each parameter must be given, as one of these keys
_REQUIRED_CODE = (("R",), ("l0",), ("E0", "Y"), ("Sigma0", "delta0", "delta0_over_R"),
                  ("t_double", "alpha_mean"), ("eta1",), ("eta0", "eta0_over_eta1"))


def _optional_constants(vals, given, where) -> dict:
    """The optional constants (`params.OPTIONAL`) given: E_surface_sph > 0, Σ's ≥ 0."""
    out = {}
    for q in OPTIONAL:
        if q in vals:
            if not (vals[q] > 0 if q == "E_surface_sph" else vals[q] >= 0):
                raise ConfigError(f"{where}.{given[q]} = {vals[q]:g} is not allowed: must be "
                                  f"{'> 0' if q == 'E_surface_sph' else '>= 0'}")
            out[q] = vals[q]
    return out


def _parse_params(table: Mapping[str, Any], mode: str, where: str, code: bool = False) -> Params:
    """The [params] table → `Params` (μm, pN, s; or code units, as written); keys a table
    leaves out take the seed's values (`biofilm_jax.params`) — in code units they are
    required (`_REQUIRED_CODE`)."""
    vals, given = _read_quantities(table, where, code)
    if code:
        for names in _REQUIRED_CODE:
            if not any(n in vals for n in names):
                raise ConfigError(f"{where}.{names[0]} is missing: code units {_CODE} need every "
                                  f"parameter (one of {', '.join(names)})")
    d = seed_defaults(mode)
    R = vals.get("R", d["R"])
    _positive(where, given, "R", R, "μm")
    l0 = vals.get("l0", d["l0"])
    _positive(where, given, "l0", l0, "μm")
    for q, v in (("R", R), ("l0", l0)):
        if not LENGTH_RANGE[0] <= v <= LENGTH_RANGE[1]:
            raise ConfigError(f"{where}.{given.get(q, q)} = {table.get(given.get(q), v)!r} is not allowed: "
                              f"must be in [{LENGTH_RANGE[0]:g}, {LENGTH_RANGE[1]:g}] μm")
    try:
        E0, E_s = _moduli(vals, given, where)
        Sigma0 = _adhesion(vals, given, where, R, E_s)
        alpha, alpha_sd = _growth(vals, given, table, where, R, l0)
        eta0, eta1 = _viscosities(vals, given, table, where, mode, d["eta1"])
        p = Params(R=R, l0=l0, E0=E0, E_surface=E_s, Sigma0=Sigma0, eta0=eta0, eta1=eta1,
                   alpha_mean=alpha, alpha_sd=alpha_sd, **_optional_constants(vals, given, where))
        bad = next((k for k, v in p.to_dict().items() if not math.isfinite(v)), None)
    except (OverflowError, ZeroDivisionError):
        bad = "a derived parameter"
    if bad is not None:
        keys = ", ".join(f"{where}.{k} = {table[k]!r}" for k in table) or "the defaults"
        raise ConfigError(f"{keys}: not allowed together: {bad} is not a finite number "
                          "(a value too large or too small)")
    return p


#: Cell radius R and newborn length ℓ0 a config may give (μm; code units: as written):
#: beyond them the neighbour grid cannot be held in memory or the geometry underflows.
LENGTH_RANGE = (1e-3, 1e3)


def validate_params(p: Params) -> None:
    """Check a `Params` built in Python; raise `ConfigError` naming the field."""
    d = p.to_dict()
    for k in ("R", "l0", "E0", "E_surface", "eta0", "eta1", "alpha_mean"):
        if not (math.isfinite(d[k]) and d[k] > 0):
            raise ConfigError(f"params.{k} = {d[k]:g} is not allowed: must be > 0")
    for k in ("Sigma0", "alpha_sd"):
        if not (math.isfinite(d[k]) and d[k] >= 0):
            raise ConfigError(f"params.{k} = {d[k]:g} is not allowed: must be >= 0")
    if not d["delta0"] < d["R"]:
        raise ConfigError(
            f"params.Sigma0 = {d['Sigma0']:g} is not allowed: gives δ0 = {d['delta0']:g} μm >= R = {d['R']:g} μm"
        )


# ----------------------------------------------------------------------------- model configs


def parse_config(data: Mapping[str, Any], source: str = "<dict>") -> ModelConfig:
    """Resolve a configuration given as a nested dict (e.g. parsed TOML)."""
    known = {"model", "params", "run", "init"}
    for sec, val in data.items():
        if sec not in known:
            raise ConfigError(f"{source}: unknown section [{sec}]; allowed: {', '.join(sorted(known))}")
        if not isinstance(val, Mapping):
            raise ConfigError(f"{source}: {sec} = {val!r} must be a table [{sec}]")
    model = dict(data.get("model", {}))
    mode = _choice("model", "mode", model.pop("mode", "quasi3d"), MODES)
    units = _choice("model", "units", model.pop("units", "si"), UNIT_SYSTEMS)
    if model:
        raise ConfigError(f"model.{next(iter(model))}: unknown key; allowed keys: mode, units")
    code = units == "code"
    params = _parse_params(data.get("params", {}), mode, "params", code)
    run_t = data.get("run", {})
    if code:
        missing = next((k for k in _RUN_REQUIRED_CODE if k not in run_t and not any(
            u.startswith(k + "_") for u in run_t)), None)
        if missing:
            raise ConfigError(f"run.{missing} is missing: code units {_CODE} need run.{', run.'.join(_RUN_REQUIRED_CODE)}")
    run = _parse_table(run_t, _RUN_KEYS_CODE if code else _RUN_KEYS, RunConfig, "run", code)
    if run.frame_interval < run.dt:
        u = "" if code else " s"
        raise ConfigError(f"run.frame_interval = {run.frame_interval:g}{u} is not allowed: must be >= run.dt = {run.dt:g}{u}")
    _check_steps(run, code)
    init = _parse_table(data.get("init", {}), _INIT_KEYS_CODE if code else _INIT_KEYS, InitConfig, "init", code)
    return ModelConfig(mode=mode, params=params, run=run, init=init, source=source, units=units)


def _check_steps(run: RunConfig, code: bool) -> None:
    """A run of at most `MAX_STEPS` steps, `MAX_STEPS_PER_FRAME` a frame (else it cannot end)."""
    u = "" if code else " s"
    if run.frame_interval / run.dt > MAX_STEPS_PER_FRAME:
        raise ConfigError(f"run.dt = {run.dt:g}{u} is not allowed with run.frame_interval = "
                          f"{run.frame_interval:g}{u}: a frame may hold at most {MAX_STEPS_PER_FRAME:g} steps "
                          f"(dt >= {run.frame_interval / MAX_STEPS_PER_FRAME:g}{u})")
    if run.t_end / run.dt > MAX_STEPS:
        raise ConfigError(f"run.dt = {run.dt:g}{u} is not allowed with run.t_end = {run.t_end:g}{u}: a run "
                          f"may take at most {MAX_STEPS:g} steps (dt >= {run.t_end / MAX_STEPS:g}{u})")


def config_to_dict(cfg: ModelConfig) -> dict:
    """A resolved config as a plain dict (canonical units μm, pN, s), for files and JSON."""
    d = {"mode": cfg.mode, "params": cfg.params.to_dict(),
         "run": dataclasses.asdict(cfg.run), "init": dataclasses.asdict(cfg.init),
         "source": cfg.source}
    if cfg.units != "si":
        d["units"] = cfg.units
    return d


def config_from_dict(d: dict) -> ModelConfig:
    """Inverse of `config_to_dict` (e.g. the config stored in a run file)."""
    names = [f.name for f in dataclasses.fields(Params)]
    params = Params(**{k: d["params"][k] for k in names if k in d["params"]})
    return ModelConfig(mode=d["mode"], params=params, run=RunConfig(**d["run"]), init=InitConfig(**d["init"]),
                       source=d.get("source", "<run file>"), units=d.get("units", "si"))


def apply_overrides(data: dict, overrides) -> dict:
    """Apply ``section.key=value`` strings (TOML values) to a raw config dict."""
    out = {k: dict(v) if isinstance(v, Mapping) else v for k, v in data.items()}  # parse_config names a non-table
    for item in overrides or ():
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise ConfigError(f"--set {item!r}: expected section.key=value, e.g. run.t_end_h=2")
        lhs, rhs = item.split("=", 1)
        sec, key = lhs.strip().split(".", 1)
        if not isinstance(out.get(sec, {}), Mapping):
            raise ConfigError(f"--set {item!r}: {sec} = {out[sec]!r} in the config must be a table [{sec}]")
        try:
            value = tomllib.loads(f"v = {rhs.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = rhs.strip()  # bare strings: scheme=euler
        out.setdefault(sec, {})[key] = value
    return out


def load_config(path: str | os.PathLike | None = None, overrides=None) -> ModelConfig:
    """Load a TOML configuration file (None: the seed's defaults, quasi-3D).

    ``overrides``: optional list of ``section.key=value`` strings (``--set``).
    """
    data = {} if path is None else read_toml(path)
    return parse_config(apply_overrides(data, overrides), "<defaults>" if path is None else str(path))


# the continuum model's [continuum] config lives in its own module (re-exported here)
from .config_continuum import load_continuum_config, parse_continuum_config  # noqa: E402
