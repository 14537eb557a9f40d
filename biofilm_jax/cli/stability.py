"""Command line and plot for the single-cell stability analysis (host side).

``register(subparsers)`` adds

    biofilm-jax stability [CONFIG] [--lengths 0.5,1.0,1.5,2.0,2.6] [--json]
                          [--plot FILE.png | --no-plot]

which prints, for each cylinder length ℓ (μm), the thresholds of
`biofilm_jax.stability` next to the seed's closed forms (μm, pN, s):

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

JAX (with float64) is switched on only inside the handler; matplotlib is
imported only inside `plot_thresholds` (Agg backend).
"""

from __future__ import annotations

import functools
import json
import math
import sys

__all__ = ["register", "cmd_stability", "parse_lengths", "stability_rows", "plot_thresholds",
           "DEFAULT_LENGTHS", "DEFAULT_PLOT"]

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
# thresholds: a value ≤ 0 or NaN means "no threshold" (reported, not printed as a number)
_THRESHOLDS = ("p_t", "p_t_S36", "p_t_S36_corrected", "p_z", "p_tip", "tau_t",
               "tau_t_S42", "tau_peel_fixed", "tau_peel_free")


class _LengthsError(ValueError):
    pass


def parse_lengths(text: str) -> list[float]:
    """'0.5,1.0,2' → [0.5, 1.0, 2.0]; raises ValueError with a one-line message."""
    items = [t.strip() for t in str(text).split(",")]
    if not items or any(t == "" for t in items):
        raise _LengthsError(f"--lengths {text!r} is not allowed: give comma-separated "
                            "lengths in μm, e.g. 0.5,1.0,2.6")
    out = []
    for t in items:
        try:
            v = float(t)
        except ValueError:
            raise _LengthsError(f"--lengths: {t!r} is not a number (lengths in μm, "
                                "e.g. 0.5,1.0,2.6)") from None
        if not (math.isfinite(v) and v > 0):
            raise _LengthsError(f"--lengths: {t!r} is not allowed: lengths must be finite "
                                "and > 0 μm")
        out.append(v)
    return out


def _x64():
    import jax

    jax.config.update("jax_enable_x64", True)


_CHUNK = 8  # lengths per compiled batch: every call reuses one compiled program


@functools.lru_cache(maxsize=None)
def _batched_thresholds():
    import jax

    from ..models import stability as st

    return jax.jit(jax.vmap(st.thresholds, in_axes=(0, None)))


def _compute(lengths, params):
    """Numerics and closed forms for a list of lengths: dict of numpy arrays.

    The numerics run in vmapped batches of `_CHUNK` lengths (the last padded by
    repetition), so any number of lengths costs one compilation.
    """
    import jax.numpy as jnp
    import numpy as np

    from ..models import stability as st

    params = params.astype(jnp.float64)  # strong float64 leaves: one compiled program
    ls = np.asarray(lengths, np.float64)
    pad = (-len(ls)) % _CHUNK
    padded = np.concatenate([ls, np.full(pad, ls[-1])])
    f = _batched_thresholds()
    parts = [f(jnp.asarray(padded[i:i + _CHUNK]), params)
             for i in range(0, len(padded), _CHUNK)]
    out = {k: np.concatenate([np.asarray(p[k]) for p in parts])[: len(ls)] for k in parts[0]}
    cf = st.closed_forms(jnp.asarray(ls), params)
    out.update({f"cf_{k}": np.broadcast_to(np.asarray(v), ls.shape) for k, v in cf.items()})
    out["l"] = ls
    return out


def _threshold_value(key, v):
    """A threshold as a float, or None when it is ≤ 0 or NaN (no threshold)."""
    v = float(v)
    if math.isnan(v) or (key in _THRESHOLDS and v <= 0):
        return None
    return v


def stability_rows(lengths, params, computed=None) -> list[dict]:
    """One dict per length with the keys of the module docstring (None: no threshold).

    ``computed``: the output of one batched evaluation whose first entries are
    ``lengths`` (to reuse a batch that also holds the plot's curve).
    """
    c = _compute(lengths, params) if computed is None else computed
    rows = []
    for i, l in enumerate(c["l"][: len(lengths)]):
        notes: list[str] = []
        raw = {
            "p_t": c["p_t"][i],
            "p_t_S36": c["cf_p_t_S36_printed"][i],
            "p_t_S36_corrected": c["cf_p_t_S36"][i],
            "p_z": c["p_z"][i],
            "p_tip": c["p_tip"][i],
            "tau_t": c["tau_t"][i],
            "tau_t_S42": c["cf_tau_t_S42"][i],
            "tau_peel_fixed": c["tau_peel_fixed"][i],
            "tau_peel_free": c["tau_peel_free"][i],
        }
        row = {"l": float(l)}
        for k, v in raw.items():
            row[k] = _threshold_value(k, v)
        none = [f"{k} = {float(v):.6g}" if not math.isnan(float(v)) else f"{k} absent"
                for k, v in raw.items() if row[k] is None]
        if not c["b3"][i] > 0:
            notes.append(f"l = {float(l):g} μm: the flat state is unstable without load "
                         f"(b3 = {float(c['b3'][i]):.6g} pN·μm < 0); no threshold: "
                         + ", ".join(none))
        elif none:
            notes.append(f"l = {float(l):g} μm: no threshold: " + ", ".join(none))
        row["b3"] = float(c["b3"][i])
        row["b3_S40"] = float(c["cf_b3_S40_printed"][i])
        row["flat_stable"] = bool(c["b3"][i] > 0)
        row["notes"] = notes
        # keep the documented key order
        order = ["l", "p_t", "p_t_S36", "p_t_S36_corrected", "p_z", "p_tip", "b3", "b3_S40",
                 "tau_t", "tau_t_S42", "tau_peel_fixed", "tau_peel_free", "flat_stable", "notes"]
        rows.append({k: row[k] for k in order})
    return rows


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


def plot_thresholds(curve: dict, rows: list[dict], path: str) -> None:
    """Two panels like Fig. 2a,b: pressures vs ℓ and torques vs ℓ (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    def pos(a):
        a = np.asarray(a, float)
        return np.where(a > 0, a, np.nan)

    l = curve["l"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4.2))
    ax1.plot(l, pos(curve["p_t"]), "k-", lw=2, label="p_t (Hessian of E_cp)")
    ax1.plot(l, pos(curve["cf_p_t_S36"]), "y--", lw=1, label="S36 corrected")
    ax1.plot(l, pos(curve["cf_p_t_S36_printed"]), "r:", lw=1.5, label="S36 as printed")
    ax1.plot(l, pos(curve["cf_p_t_S37"]), "c-.", lw=1, label="S37 (corrected b2) tangent")
    ax1.plot(l, pos(curve["p_tip"]), "b-", lw=1.2, label="p_tip (tip-over, non-linear)")
    ax1.plot(l, pos(curve["p_z"]), color="0.6", lw=1, label="p_z (vertical mode)")
    rl = [r["l"] for r in rows]
    ax1.plot(rl, [np.nan if r["p_t"] is None else r["p_t"] for r in rows], "ko")
    ax1.set_xlabel("cylinder length ℓ (μm)")
    ax1.set_ylabel("threshold pressure (pN/μm)")
    ax1.set_title("compression (piston) instability")
    ax1.legend(fontsize=7)
    ax2.plot(l, pos(curve["tau_t"]), "k-", lw=2, label="τ_t = 2 b3 δ0/ℓ (linear)")
    ax2.plot(l, pos(curve["cf_tau_t_S42"]), "r:", lw=1.5, label="S42 δ0Eℓ²/2")
    ax2.plot(l, pos(curve["tau_peel_fixed"]), "g-", lw=1.2, label="τ_peel, centre fixed")
    ax2.plot(l, pos(curve["tau_peel_free"]), "m-", lw=1.2, label="τ_peel, centre free in z")
    ax2.plot(rl, [np.nan if r["tau_t"] is None else r["tau_t"] for r in rows], "ko")
    ax2.set_xlabel("cylinder length ℓ (μm)")
    ax2.set_ylabel("threshold torque (pN·μm)")
    ax2.set_title("peeling instability")
    ax2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def cmd_stability(args) -> int:
    """Handler of ``biofilm-jax stability``; returns the exit code."""
    try:
        lengths = parse_lengths(args.lengths)
    except _LengthsError as e:
        print(f"biofilm-jax: error: {e}", file=sys.stderr)
        return 2
    from ..config import ConfigError, load_config

    try:
        cfg = load_config(args.config)
    except ConfigError as e:
        print(f"biofilm-jax: error: {e}", file=sys.stderr)
        return 2
    _x64()
    import jax.numpy as jnp
    import numpy as np

    params = cfg.params.astype(jnp.float64)
    plot = None if args.no_plot else (args.plot or (None if args.json else DEFAULT_PLOT))
    n = len(lengths)
    batch = list(lengths)
    if plot is not None:  # one batched (vmapped) evaluation for the rows and the curve
        batch += list(np.linspace(0.3, max(3.0, 1.05 * max(lengths)), 55))
    allc = _compute(batch, params)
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
