"""Configuration files (TOML) → `Params`, with units checked at load time.

Every dimensional key carries its unit in its name (``R_um``, ``t_double_min``,
``eta1_Pa_s``, …); the loader converts once to μm, pN, s.  Bad input stops
with a `ConfigError` whose one-line message names the key, the value and the
allowed range.

Example (all keys optional; missing ones take the seed's defaults)::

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
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from typing import Any, Mapping

from .params import (
    FULL3D_ETA0,
    MODES,
    QUASI3D_ETA0_OVER_ETA1,
    Params,
    alpha_from_t_double,
    seed_defaults,
    delta0_from_sigma0,
    effective_modulus,
    sigma0_from_delta0,
)

__all__ = ["ConfigError", "ModelConfig", "RunConfig", "InitConfig", "load_config",
           "parse_config", "validate_params", "config_to_dict", "config_from_dict"]


class ConfigError(ValueError):
    """A configuration value is unknown, lacks a unit, or is out of range."""


# quantity → (dimension, canonical unit for messages)
_QUANTITIES = {
    "R": "length", "l0": "length", "delta0": "length",
    "E0": "stress", "Y": "stress", "E_surface": "stress",
    "Sigma0": "tension",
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

SCHEMES = ("semi_implicit", "euler", "adaptive")


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """The [run] section: how long, how finely, how reproducibly (s, μm).

    Attributes:
      t_end: simulated duration (s).
      dt: mechanics step (s).
      scheme: "semi_implicit" (block-Jacobi linearly implicit Euler, default)
        "euler" (explicit), or "adaptive" (error-controlled substeps of the
        semi-implicit step, tolerance ``tol``).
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


@dataclasses.dataclass(frozen=True)
class InitConfig:
    """The [init] section: the founder cells (μm).

    ``n_cells`` founders, horizontal at the rest height R − δ0, length ℓ0;
    one founder sits at the origin along x; more are placed on a square
    lattice of pitch ``spacing`` with random in-plane orientations.
    """

    n_cells: int = 1
    spacing: float = 4.0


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
    "scheme": ("scheme", None, SCHEMES), "dtype": ("dtype", None, ("float64", "float32")),
}
_INIT_KEYS = {"n_cells": ("n_cells", 1, "posint"), "spacing_um": ("spacing", 1.0, "pos")}


def _parse_table(table, keys, cls, where):
    vals = {}
    for key, value in table.items():
        if key not in keys:
            with_unit = [k for k in keys if k.startswith(key + "_")]
            if with_unit:
                raise ConfigError(f"{where}.{key} = {value!r} has no unit: write one of {', '.join(with_unit)}")
            raise ConfigError(f"{where}.{key}: unknown key; allowed keys: {', '.join(sorted(keys))}")
        field, factor, kind = keys[key]
        if isinstance(kind, tuple):
            if value not in kind:
                raise ConfigError(f"{where}.{key} = {value!r} is not allowed: must be one of {', '.join(kind)}")
            v = value
        elif kind in ("int", "posint", "nonnegint"):
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"{where}.{key} = {value!r} is not allowed: must be an integer")
            if kind == "posint" and value < 1 or kind == "nonnegint" and value < 0:
                raise ConfigError(f"{where}.{key} = {value!r} is not allowed: must be >= {1 if kind == 'posint' else 0}")
            v = value
        else:
            v = _number(where, key, value)
            if kind == "nonneg" and not v >= 0:
                raise ConfigError(f"{where}.{key} = {value!r} is not allowed: must be >= 0")
            if kind == "pos" and not v > 0:
                raise ConfigError(f"{where}.{key} = {value!r} is not allowed: must be > 0")
            v *= factor
        if field in vals:
            raise ConfigError(f"{where}.{key} = {value!r}: {field} is given twice")
        vals[field] = v
    return cls(**vals)


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """A resolved configuration: model mode, parameters, run and init sections."""

    mode: str
    params: Params
    run: RunConfig = RunConfig()
    init: InitConfig = InitConfig()
    source: str = "<defaults>"


def _split_unit(key: str):
    """('R', 'um') for 'R_um'; (key, None) for dimensionless or unknown keys."""
    if key in _DIMENSIONLESS:
        return key, None
    for q in sorted(_QUANTITIES, key=len, reverse=True):
        if key == q:
            return q, ""
        if key.startswith(q + "_"):
            return q, key[len(q) + 1:]
    return None, None


def _number(where, key, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}.{key} = {value!r} is not allowed: must be a number")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{where}.{key} = {value!r} is not allowed: must be finite")
    return v


def _parse_params(table: Mapping[str, Any], mode: str, where: str) -> Params:
    vals: dict[str, float] = {}
    given: dict[str, str] = {}  # quantity → key as written
    for key, value in table.items():
        q, unit = _split_unit(key)
        if q is None:
            allowed = sorted(
                [f"{q}_{u}" for q, d in _QUANTITIES.items() for u in list(_UNITS[d])[:1]]
                + list(_DIMENSIONLESS)
            )
            raise ConfigError(f"{where}.{key}: unknown key; allowed keys: {', '.join(allowed)}")
        v = _number(where, key, value)
        if unit == "":
            units = ", ".join(f"{q}_{u}" for u in _UNITS[_QUANTITIES[q]])
            raise ConfigError(f"{where}.{key} = {value!r} has no unit: write one of {units}")
        if unit is not None:
            table_u = _UNITS[_QUANTITIES[q]]
            if unit not in table_u:
                raise ConfigError(
                    f"{where}.{key} = {value!r}: unknown unit {unit!r} for {q}; "
                    f"allowed: {', '.join(table_u)}"
                )
            v *= table_u[unit]
        if q in given:
            raise ConfigError(f"{where}.{key} = {value!r}: {q} is already given as {given[q]}")
        given[q] = key
        vals[q] = v

    def exclusive(*names):
        present = [given[n] for n in names if n in given]
        if len(present) > 1:
            raise ConfigError(f"{where}: give only one of {', '.join(present)}")

    exclusive("E0", "Y")
    exclusive("E0", "nu")
    exclusive("Sigma0", "delta0", "delta0_over_R")
    exclusive("t_double", "alpha_mean")
    exclusive("alpha_sd", "alpha_sd_rel")
    exclusive("eta0", "eta0_over_eta1")

    def positive(q, v, unit):
        if not v > 0:
            raise ConfigError(f"{where}.{given.get(q, q)} = {v:g} is not allowed: must be > 0 {unit}")

    d = seed_defaults(mode)
    R = vals.get("R", d["R"])
    positive("R", R, "μm")
    l0 = vals.get("l0", d["l0"])
    positive("l0", l0, "μm")
    if "E0" in vals:
        E0 = vals["E0"]
        positive("E0", E0, "Pa")
    else:
        Y = vals.get("Y", 450.0)
        positive("Y", Y, "Pa")
        nu = vals.get("nu", 0.49)
        if not -1.0 < nu <= 0.5:
            raise ConfigError(f"{where}.nu = {nu:g} is not allowed: must be in (-1, 0.5]")
        E0 = effective_modulus(Y, nu)
    E_s = vals.get("E_surface", E0)
    positive("E_surface", E_s, "Pa")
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
    else:
        if "delta0" in vals:
            delta0, key = vals["delta0"], given["delta0"]
        elif "delta0_over_R" in vals:
            delta0, key = vals["delta0_over_R"] * R, "delta0_over_R"
        else:
            delta0, key = 0.04 * R, None
        if not 0 <= delta0 < R:
            shown = vals.get("delta0_over_R", delta0)
            rng = "[0, 1)" if key == "delta0_over_R" else f"[0, R) = [0, {R:g}) μm"
            raise ConfigError(f"{where}.{key} = {shown:g} is not allowed: must be in {rng}")
        Sigma0 = float(sigma0_from_delta0(delta0, R, E_s))
    if "alpha_mean" in vals:
        alpha = vals["alpha_mean"]
        positive("alpha_mean", alpha, "1/s")
    else:
        t_double = vals.get("t_double", 35.0 * 60.0)
        positive("t_double", t_double, "s")
        alpha = float(alpha_from_t_double(t_double, R, l0))
    if "alpha_sd" in vals:
        alpha_sd = vals["alpha_sd"]
    else:
        alpha_sd = vals.get("alpha_sd_rel", 0.2) * alpha
    if alpha_sd < 0:
        k = given.get("alpha_sd", "alpha_sd_rel")
        raise ConfigError(f"{where}.{k} = {table[k]!r} is not allowed: must be >= 0")
    eta1 = vals.get("eta1", d["eta1"])
    positive("eta1", eta1, "Pa·s")
    if "eta0" in vals:
        eta0 = vals["eta0"]
    elif "eta0_over_eta1" in vals:
        eta0 = vals["eta0_over_eta1"] * eta1
    else:
        eta0 = FULL3D_ETA0 if mode == "full3d" else QUASI3D_ETA0_OVER_ETA1 * eta1
    if not eta0 > 0:
        k = given.get("eta0", "eta0_over_eta1")
        raise ConfigError(f"{where}.{k} = {table[k]!r} is not allowed: must be > 0")
    p = Params(R=R, l0=l0, E0=E0, E_surface=E_s, Sigma0=Sigma0, eta0=eta0, eta1=eta1,
               alpha_mean=alpha, alpha_sd=alpha_sd)
    return p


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


def parse_config(data: Mapping[str, Any], source: str = "<dict>") -> ModelConfig:
    """Resolve a configuration given as a nested dict (e.g. parsed TOML)."""
    known = {"model", "params", "run", "init"}
    for sec, val in data.items():
        if sec not in known:
            raise ConfigError(f"{source}: unknown section [{sec}]; allowed: {', '.join(sorted(known))}")
        if not isinstance(val, Mapping):
            raise ConfigError(f"{source}: {sec} = {val!r} must be a table [{sec}]")
    model = dict(data.get("model", {}))
    mode = model.pop("mode", "quasi3d")
    if mode not in MODES:
        raise ConfigError(f"model.mode = {mode!r} is not allowed: must be one of {', '.join(MODES)}")
    if model:
        k = next(iter(model))
        raise ConfigError(f"model.{k}: unknown key; allowed keys: mode")
    params = _parse_params(data.get("params", {}), mode, "params")
    run = _parse_table(data.get("run", {}), _RUN_KEYS, RunConfig, "run")
    if run.frame_interval < run.dt:
        raise ConfigError(f"run.frame_interval = {run.frame_interval:g} s is not allowed: must be >= run.dt = {run.dt:g} s")
    init = _parse_table(data.get("init", {}), _INIT_KEYS, InitConfig, "init")
    return ModelConfig(mode=mode, params=params, run=run, init=init, source=source)


def config_to_dict(cfg: ModelConfig) -> dict:
    """A resolved config as a plain dict (canonical units μm, pN, s), for files and JSON."""
    return {"mode": cfg.mode, "params": cfg.params.to_dict(),
            "run": dataclasses.asdict(cfg.run), "init": dataclasses.asdict(cfg.init),
            "source": cfg.source}


def config_from_dict(d: dict) -> ModelConfig:
    """Inverse of `config_to_dict` (e.g. the config stored in a run file)."""
    names = [f.name for f in dataclasses.fields(Params)]
    return ModelConfig(mode=d["mode"], params=Params(**{k: d["params"][k] for k in names}),
                       run=RunConfig(**d["run"]), init=InitConfig(**d["init"]),
                       source=d.get("source", "<run file>"))


def apply_overrides(data: dict, overrides) -> dict:
    """Apply ``section.key=value`` strings (TOML values) to a raw config dict."""
    out = {k: dict(v) for k, v in data.items()}
    for item in overrides or ():
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise ConfigError(f"--set {item!r}: expected section.key=value, e.g. run.t_end_h=2")
        lhs, rhs = item.split("=", 1)
        sec, key = lhs.strip().split(".", 1)
        try:
            value = tomllib.loads(f"v = {rhs.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = rhs.strip()  # bare strings: scheme=euler
        out.setdefault(sec, {})[key] = value
    return out


def read_toml(path) -> dict:
    """The raw dict of a TOML file, with a one-line `ConfigError` on failure."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None


def load_config(path: str | os.PathLike | None = None, overrides=None) -> ModelConfig:
    """Load a TOML configuration file (None: the seed's defaults, quasi-3D).

    ``overrides``: optional list of ``section.key=value`` strings (``--set``).
    """
    data = {} if path is None else read_toml(path)
    return parse_config(apply_overrides(data, overrides), "<defaults>" if path is None else str(path))
