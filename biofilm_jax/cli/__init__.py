"""Command line: ``biofilm-jax <command> ...`` (host side; imports JAX lazily)."""

from __future__ import annotations

import argparse
import json
import os
import sys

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


def _cmd_params(args) -> int:
    from ..config import load_config

    cfg = load_config(args.config)
    d = cfg.params.to_dict()
    d["mode"] = cfg.mode
    if args.json:
        print(json.dumps(d, indent=2))
        return 0
    print(f"parameters from {cfg.source} (mode: {cfg.mode}); units μm, pN, s")
    for key, unit, text in _PARAM_ROWS:
        print(f"  {key:<11} {d[key]:>14.6g}  {unit:<6} {text}")
    print(f"  {'t_double':<11} {d['t_double'] / 60:>14.6g}  {'min':<6} (same, in minutes)")
    return 0


def _print_summary(res, header):
    s = res.summary
    print(header)
    print(f"  simulated time     {s['t'] / 3600:10.3f} h")
    print(f"  cells alive        {s['n_alive']:10d}   (on the surface: {s['n_surface']})")
    print(f"  cells removed      {s['n_removed']:10d}   (quasi-3D: detached from the surface)")
    print(f"  divisions          {s['n_divisions']:10d}")
    print(f"  vertical fraction  {100 * s['vertical_fraction']:10.1f} %  of surface cells (|n_z| > 0.5)")
    print(f"  wall time          {s['wall_time_s']:10.1f} s")
    if res.path:
        print(f"  run file           {res.path}")


def _compilation_cache():
    """Persist compiled XLA programs between runs (a rerun skips most compile time)."""
    import jax

    path = os.environ.get("BIOFILM_JAX_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "biofilm_jax"))
    try:
        os.makedirs(path, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    except Exception:  # a read-only home: just compile
        pass


def _cmd_run(args) -> int:
    from ..config import load_config
    from ..sim.integrate import NonFiniteStateError
    from ..sim.run import StepTooLargeError, simulate

    overrides = list(args.set or [])
    if args.seed is not None:
        overrides.append(f"run.seed={args.seed}")
    cfg = load_config(args.config, overrides)
    out = args.out or (os.path.splitext(os.path.basename(args.config))[0] + ".h5")
    _compilation_cache()
    try:
        res = simulate(cfg, out, progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"\ninterrupted: {out} holds every frame up to the last one written; "
              f"continue with: biofilm-jax resume {out}", file=sys.stderr)
        return 130
    except (NonFiniteStateError, StepTooLargeError) as e:
        print(f"biofilm-jax: error: {e}; {out} holds every frame before", file=sys.stderr)
        return 1
    _print_summary(res, f"run {cfg.source} ({cfg.mode}, {cfg.run.scheme}, dt = {cfg.run.dt:g} s)")
    return 0


def _cmd_resume(args) -> int:
    from ..sim.integrate import NonFiniteStateError
    from ..sim.run import StepTooLargeError, resume

    if not os.path.exists(args.run):
        print(f"biofilm-jax: error: {args.run}: no such run file", file=sys.stderr)
        return 2
    _compilation_cache()
    try:
        res = resume(args.run, progress=not args.quiet,
                     t_end=None if args.t_end_h is None else args.t_end_h * 3600.0)
    except KeyboardInterrupt:
        print(f"\ninterrupted: continue with: biofilm-jax resume {args.run}", file=sys.stderr)
        return 130
    except (NonFiniteStateError, StepTooLargeError, ValueError) as e:
        print(f"biofilm-jax: error: {e}", file=sys.stderr)
        return 1
    _print_summary(res, f"resumed {args.run}")
    return 0


def _cmd_bench(args) -> int:
    from ..sim.bench import bench

    rows = bench(sizes=[int(x) for x in args.sizes.split(",")], dtypes=args.dtypes.split(","),
                 schemes=args.schemes.split(","), steps=args.steps, repeats=args.repeats, mode=args.mode)
    if args.json:
        print(json.dumps(rows, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="biofilm-jax",
        description="Differentiable JAX simulator of verticalizing bacterial biofilms "
        "(Beroz et al., Nature Physics 2018). Units: μm, pN, s.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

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
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_resume)

    p = sub.add_parser("bench", help="benchmark the colony step (ms/step, cell-steps/s)")
    p.add_argument("--sizes", default="100,1000,5000", help="colony sizes (cells)")
    p.add_argument("--dtypes", default="float32,float64")
    p.add_argument("--schemes", default="semi_implicit,euler")
    p.add_argument("--steps", type=int, default=20, help="steps per timed chunk")
    p.add_argument("--repeats", type=int, default=5, help="timed chunks (median reported)")
    p.add_argument("--mode", default="quasi3d", choices=["quasi3d", "full3d"])
    p.add_argument("--json", action="store_true", help="also print the rows as JSON")
    p.set_defaults(func=_cmd_bench)

    for name in ("stability", "continuum", "render", "analyze"):  # optional command groups
        try:
            mod = __import__(f"{__package__}.{name}", fromlist=["register"])
        except ImportError:
            continue
        mod.register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from ..config import ConfigError

    try:
        return int(args.func(args) or 0)
    except ConfigError as e:
        print(f"biofilm-jax: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
