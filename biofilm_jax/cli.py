"""Command line: ``biofilm-jax <command> ...`` (host side; imports JAX lazily)."""

from __future__ import annotations

import argparse
import json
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
    from .config import load_config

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

    try:  # continuum model commands, if that module is present
        from . import continuum_cli
    except ImportError:
        continuum_cli = None
    if continuum_cli is not None:
        continuum_cli.register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from .config import ConfigError

    try:
        return int(args.func(args) or 0)
    except ConfigError as e:
        print(f"biofilm-jax: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
