"""``biofilm-jax params | run | resume``: the model's parameters and colony runs."""

from __future__ import annotations

import json
import os
import sys

from ..errors import ConfigError, SimulationError
from ._common import compilation_cache

# (key, unit, description) for the human-readable parameter table
_PARAM_ROWS = [
    ("R", "μm", "cell radius"),
    ("l0", "μm", "newborn cylinder length ℓ0"),
    ("l_div", "μm", "division length 2ℓ0 + 2R"),
    ("E0", "Pa", "cell–cell stiffness (S6)"),
    ("E_surface", "Pa", "cell–surface stiffness (S8)"),
    ("Sigma0", "pN/μm", "adhesion energy density Σ0 (S10)"),
    ("delta0", "μm", "rest penetration δ0 (S13)"),
    ("alpha_mean", "1/s", "mean growth rate ⟨α⟩"),
    ("alpha_sd", "1/s", "s.d. of α"),
    ("t_double", "s", "doubling time (S5)"),
    ("eta0", "Pa·s", "ambient viscosity η0 (S15)"),
    ("eta1", "Pa·s", "surface drag coefficient η1 (S15)"),
]
# the optional constants (shown when a config gives them)
_OPTIONAL_ROWS = [
    ("E_surface_sph", "Pa", "stiffness of the spherical term of S9 (E_2)"),
    ("Sigma0_sph", "pN/μm", "adhesion of the spherical term of S11 (A_2)"),
    ("Sigma0_cc", "pN/μm", "cell–cell adhesion (A_0)"),
]


def _cmd_params(args) -> int:
    from ..config import load_config

    cfg = load_config(args.config)
    d = cfg.params.to_dict()
    d["mode"] = cfg.mode
    if args.json:
        print(json.dumps(d, indent=2))
        return 0
    code = cfg.units == "code"
    print(f"parameters from {cfg.source} (mode: {cfg.mode}); units "
          + ("code (dimensionless, as written)" if code else "μm, pN, s"))
    w = 13 if any(k in d for k, _, _ in _OPTIONAL_ROWS) else 11
    for key, unit, text in _PARAM_ROWS + _OPTIONAL_ROWS:
        if key in d:
            print(f"  {key:<{w}} {d[key]:>14.6g}  {'' if code else unit:<6} {text}")
    if not code:
        print(f"  {'t_double':<{w}} {d['t_double'] / 60:>14.6g}  {'min':<6} (same, in minutes)")
    return 0


def _print_summary(res, header, units="si"):
    from ..config import time_unit

    s, u = res.summary, time_unit(units)
    print(header)
    print(f"  simulated time     {s['t'] / u.time_scale:10.3f} {u.time}")
    print(f"  cells alive        {s['n_alive']:10d}   (on the surface: {s['n_surface']})")
    print(f"  cells removed      {s['n_removed']:10d}   (quasi-3D: detached from the surface)")
    print(f"  divisions          {s['n_divisions']:10d}")
    print(f"  vertical fraction  {100 * s['vertical_fraction']:10.1f} %  of surface cells (|n_z| > 0.5)")
    if "limited_cell_steps" in s:
        print(f"  limited steps      {s['limited_cell_steps']:10d}   cell-steps shortened by run.max_step_R")
    print(f"  wall time          {s['wall_time_s']:10.1f} s")
    if res.path:
        print(f"  run file           {res.path}")


def _session(start, out: str, header, units="si") -> int:
    """Run ``start()`` (a simulate or resume) with the progress bar; Ctrl-C and a failed
    step end with one line saying what the run file holds and how to go on."""
    compilation_cache()
    try:
        res = start()
    except KeyboardInterrupt:
        print(f"\ninterrupted: {out} holds every frame up to the last one written; "
              f"continue with: biofilm-jax resume {out}", file=sys.stderr)
        return 130
    except SimulationError as e:
        print(f"biofilm-jax: error: {e}; {out} holds every frame before", file=sys.stderr)
        return 1
    _print_summary(res, header(res), units() if callable(units) else units)
    return 0


def _cmd_run(args) -> int:
    from ..config import load_config
    from ..sim.run import simulate

    overrides = list(args.set or [])
    if args.seed is not None:
        overrides.append(f"run.seed={args.seed}")
    cfg = load_config(args.config, overrides)
    out = args.out or (os.path.splitext(os.path.basename(args.config))[0] + ".h5")
    dt = f"{cfg.run.dt:g} s" if cfg.units == "si" else f"{cfg.run.dt:g} (code units)"
    return _session(lambda: simulate(cfg, out, progress=not args.quiet), out,
                    lambda res: f"run {cfg.source} ({cfg.mode}, {cfg.run.scheme}, dt = {dt})", cfg.units)


def _cmd_resume(args) -> int:
    from ..io import RunFile
    from ..sim.run import resume

    rf = RunFile(args.run)  # a missing or unreadable file: one line (errors.RunFileError) before any JAX work
    code = isinstance(rf.config, dict) and rf.config.get("units") == "code"
    if args.t_end is not None and not code:
        raise ConfigError(f"--t-end is for code-units runs; {args.run} is in SI units: use --t-end-h")
    if args.t_end_h is not None and code:
        raise ConfigError(f"--t-end-h: {args.run} is in code units: use --t-end (its own time unit)")
    t_end = args.t_end if code else (None if args.t_end_h is None else args.t_end_h * 3600.0)
    return _session(lambda: resume(args.run, progress=not args.quiet, t_end=t_end), args.run,
                    lambda res: f"resumed {args.run}", lambda: RunFile(args.run).config.get("units", "si"))


def register(sub) -> None:
    p = sub.add_parser("params", help="print the resolved model parameters")
    p.add_argument("config", nargs="?", default=None, help="TOML config (default: the seed's)")
    p.add_argument("--json", action="store_true", help="print JSON (μm, pN, s)")
    p.set_defaults(func=_cmd_params)

    p = sub.add_parser("run", help="grow a colony; writes an HDF5 run file")
    p.add_argument("config", help="TOML config, e.g. configs/default.toml")
    p.add_argument("--out", help="run file (default: CONFIG's name with .h5)")
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a config value, e.g. --set run.t_end_h=2 (repeatable)")
    p.add_argument("--seed", type=int, help="random seed (same as --set run.seed=N)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("resume", help="continue an interrupted run from its last checkpoint")
    p.add_argument("run", help="the run file")
    p.add_argument("--t-end-h", type=float, help="new end time (h); default: the config's")
    p.add_argument("--t-end", type=float, help="new end time of a code-units run, in its own time unit")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_resume)

