"""Command line of the single-cell stability analysis: parsing and printing only.

``register(subparsers)`` adds

    biofilm-jax stability [CONFIG] [--lengths 0.5,1.0,1.5,2.0,2.6] [--json]
                          [--plot FILE.png | --no-plot]

which prints, for each cylinder length ℓ (μm), the thresholds of
`biofilm_jax.models.stability` next to the seed's closed forms (μm, pN, s):

  l               cylinder length, μm
  p_t             piston pressure at which the tilt mode of S35 goes unstable, pN/μm
  p_t_S36         S36 as printed, pN/μm (not dimensionally consistent unless R = 1 μm)
  p_t_S36_corrected  S36 with the powers of R restored (equals p_t), pN/μm
  p_z             threshold of the vertical mode of S35, pN/μm
  p_tip           non-linear tip-over pressure (fold of the tilted branch), pN/μm
  b3              ∂²E_s/∂θ² at rest, pN·μm (S40; negative: the flat cell is unstable)
  tau_t           linear peeling threshold 2 b3 δ0/ℓ, pN·μm
  tau_t_S42       S42 as printed, δ0 E ℓ²/2, pN·μm
  tau_peel_fixed  largest torque held, centre fixed, pN·μm
  tau_peel_free   largest torque held, centre free in z, pN·μm

A threshold that is negative or absent (the flat state is already unstable, or
no maximum exists) is reported as such — ``null`` in JSON with a line in
``notes``, "unstable"/"none" in the table — never as a number.  Without
``--json`` a table is printed and a plot of p_t(ℓ) and τ(ℓ) (as Fig. 2a,b of the
paper) is written to ``stability_thresholds.png`` in the current directory
(``--plot FILE`` to choose the file, ``--no-plot`` to skip); with ``--json`` a
plot is written only when ``--plot`` is given.

The numbers come from `models.stability.threshold_table` / `stability_rows`, the
plot from `viz.stability.plot_thresholds`.  JAX (with float64) is switched on only
inside the handler; matplotlib is imported only inside the plot (Agg backend).
"""

from __future__ import annotations

import json
import math

from ..errors import ConfigError

__all__ = ["register", "cmd_stability", "parse_lengths", "DEFAULT_LENGTHS", "DEFAULT_PLOT"]

DEFAULT_LENGTHS = "0.5,1.0,1.5,2.0,2.6"
DEFAULT_PLOT = "stability_thresholds.png"

# (key, unit, header) of the table, in order
_COLUMNS = [
    ("l", "μm", "ℓ"),
    ("p_t", "pN/μm", "p_t"),
    ("p_t_S36", "pN/μm", "S36 print"),
    ("p_z", "pN/μm", "p_z"),
    ("p_tip", "pN/μm", "p_tip"),
    ("b3", "pN·μm", "b3"),
    ("tau_t", "pN·μm", "τ_t"),
    ("tau_t_S42", "pN·μm", "S42"),
    ("tau_peel_fixed", "pN·μm", "τ_peel fix"),
    ("tau_peel_free", "pN·μm", "τ_peel free"),
]


#: The longest cylinder a stability row is computed for (μm; the config's bound on ℓ0).
MAX_LENGTH = 1e3


def parse_lengths(text: str) -> list[float]:
    """'0.5,1.0,2' → [0.5, 1.0, 2.0] (μm); raises `ConfigError` with a one-line message."""
    items = [t.strip() for t in str(text).split(",")]
    if not items or any(t == "" for t in items):
        raise ConfigError(f"--lengths {text!r} is not allowed: give comma-separated "
                          "lengths in μm, e.g. 0.5,1.0,2.6")
    out = []
    for t in items:
        try:
            v = float(t)
        except ValueError:
            raise ConfigError(f"--lengths: {t!r} is not a number (lengths in μm, "
                              "e.g. 0.5,1.0,2.6)") from None
        if not (math.isfinite(v) and 0 < v <= MAX_LENGTH):
            raise ConfigError(f"--lengths: {t!r} is not allowed: lengths must be in "
                              f"(0, {MAX_LENGTH:g}] μm")  # 1e300: NaN thresholds before
        out.append(v)
    return out


def _x64():
    import jax

    jax.config.update("jax_enable_x64", True)


def _fmt(key, v):
    if v is None:
        return "unstable" if key in ("p_t", "p_z", "tau_t", "p_t_S36") else "none"
    return f"{v:.5g}"


def _print_table(rows, cfg, params) -> None:
    d = params.to_dict()
    print(f"single-cell stability ({cfg.source}, mode {cfg.mode}): R = {d['R']:g} μm, "
          f"E_surface = {d['E_surface']:.6g} Pa, Σ0 = {d['Sigma0']:.6g} pN/μm, "
          f"δ0 = {d['delta0']:.6g} μm")
    print("pressures pN/μm, torques and b3 pN·μm; S36/S42 evaluated as printed "
          "(see docs/stability.md)")
    heads = [h for _, _, h in _COLUMNS]
    width = [max(11, len(h)) for h in heads]
    print("  ".join(f"{h:>{w}}" for h, w in zip(heads, width)))
    for row in rows:
        print("  ".join(f"{_fmt(k, row[k]):>{w}}" for (k, _, _), w in zip(_COLUMNS, width)))
    for row in rows:
        for n in row["notes"]:
            print(f"  note: {n}")


def cmd_stability(args) -> int:
    """Handler of ``biofilm-jax stability``; returns the exit code."""
    lengths = parse_lengths(args.lengths)  # errors: ConfigError, printed by cli.main
    from ..config import load_config

    cfg = load_config(args.config)
    _x64()
    import jax.numpy as jnp
    import numpy as np

    from ..models.stability import stability_rows, threshold_table
    from ..viz.stability import plot_thresholds

    params = cfg.params.astype(jnp.float64)
    plot = None if args.no_plot else (args.plot or (None if args.json else DEFAULT_PLOT))
    n = len(lengths)
    batch = list(lengths)
    if plot is not None:  # one batched (vmapped) evaluation for the rows and the curve
        batch += list(np.linspace(0.3, max(3.0, 1.05 * max(lengths)), 55))
    allc = threshold_table(batch, params)
    curve = {k: v[n:] for k, v in allc.items()}
    rows = stability_rows(lengths, params, computed=allc)
    if args.json:
        d = params.to_dict()
        print(json.dumps({
            "source": cfg.source,
            "mode": cfg.mode,
            "units": {"l": "um", "pressure": "pN/um", "torque": "pN*um", "b3": "pN*um"},
            "params": {k: d[k] for k in ("R", "E_surface", "Sigma0", "delta0")},
            "rows": rows,
        }, indent=2))
    else:
        _print_table(rows, cfg, params)
    if plot is not None:
        plot_thresholds(curve, rows, plot)
        if not args.json:
            print(f"plot written to {plot}")
    return 0


def register(subparsers) -> None:
    """Add the ``stability`` subcommand to an argparse subparsers object."""
    p = subparsers.add_parser(
        "stability",
        help="single-cell thresholds p_t (S36) and τ_t (S42) from the simulator's energy",
        description="Piston (S27–S37) and peeling (S38–S42) thresholds per cylinder length, "
        "from jax.hessian of the simulator's energy, next to the seed's closed forms. "
        "Units μm, pN.",
    )
    p.add_argument("config", nargs="?", default=None, help="TOML config (default: the seed's)")
    p.add_argument("--lengths", default=DEFAULT_LENGTHS,
                   help=f"comma-separated cylinder lengths in μm (default {DEFAULT_LENGTHS})")
    p.add_argument("--json", action="store_true", help="print JSON rows instead of a table")
    p.add_argument("--plot", default=None, metavar="FILE.png",
                   help=f"write the threshold plot here (default without --json: {DEFAULT_PLOT})")
    p.add_argument("--no-plot", action="store_true", help="do not write a plot")
    p.set_defaults(func=cmd_stability)
