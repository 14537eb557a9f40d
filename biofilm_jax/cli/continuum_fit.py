"""``biofilm-jax continuum-fit RUN.h5 [RUN.h5 ...]``: measure the continuum model's
parameters from agent-based runs (`biofilm_jax.analysis.continuum_fit`), run the
continuum model with them, print the table against the seed's values, and optionally
write the front-profile figure (`biofilm_jax.viz.continuum_fit`) and the fitted config.

Argument parsing and printing only; registered by `biofilm_jax.cli.continuum.register`.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np

__all__ = ["add_parser", "cmd_continuum_fit", "ROWS"]

_H = 3600.0

#: (key, label, scale to display units, display unit, seed's value, how it is measured)
ROWS = [
    ("alpha", "α", _H, "1/h", 1.4, "S46/S51: footprint growth rate before onset"),
    ("beta", "β", _H, "1/h", 2.5, "S46-S47: hazard h→v in the mixed interior"),
    ("beta_decay", "β (decay)", _H, "1/h", 2.5, "S46, S87 route: α + μc, ρ_h ∝ e^{μ(r−R_B)}"),
    ("lam", "λ", 1.0, "pN/μm", 360.0, "S49: slope of p(ρ̃) behind the ρ_h peak"),
    ("rho0", "ρ̃0", 1.0, "", None, "S49: ρ̃ where that line has p = 0"),
    ("rho_t", "ρ̃t", 1.0, "", None, "S50 / Fig. 13b: ρ̃ in 2 μm at the ρ_h peak"),
    ("p_t", "p_t", 1.0, "pN/μm", None, "S50: mean p of horizontal cells there"),
    ("eta", "η", 1.0, "pN·s/μm³", 1.0e5, "S48: −∂p/∂r = η J_h (tracked cells)"),
    ("eta_s15", "η (S15)", 1.0, "pN·s/μm³", None, "Σk₀/Σa: the agent's own friction"),
    ("xi", "ξ", 1.0, "", None, "ā_v/ā_h in the mixed interior"),
]


def add_parser(subparsers):
    """The ``continuum-fit`` subparser (handler `cmd_continuum_fit`)."""
    p = subparsers.add_parser(
        "continuum-fit", help="continuum parameters measured from agent runs, and the "
        "continuum model run with them (Suppl. Figs. 12-13)",
        description="Measure α, β, λ, ρ̃0, ρ̃t, η, ξ of the continuum model from agent-based "
        "run files (several runs: mean and seed spread), run `continuum` with them and "
        "compare its c* and front profiles with the runs' expansion speed and profiles.")
    p.add_argument("runs", nargs="+", metavar="RUN.h5", help="agent-based run file(s)")
    p.add_argument("--plot", metavar="FILE.png", help="front profiles, agent vs continuum")
    p.add_argument("--toml", metavar="FILE.toml", help="write the fitted continuum config")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--window-h", metavar="T0,T1", dest="window_h",
                   help="fit window of the profiles, hours (default: last half of the run)")
    p.add_argument("--geometry", choices=("radial", "planar"), default="radial",
                   help="continuum geometry (default radial, a disc like the colony)")
    p.add_argument("--drag", choices=("horizontal", "total"), default="horizontal",
                   help="continuum drag law: horizontal (S48 reading, default) or total (S93)")
    p.add_argument("--beta", choices=("hazard", "decay"), default="hazard",
                   help="β for the continuum: the measured hazard (default) or the "
                   "interior-decay estimate (the seed's S87 route)")
    p.add_argument("--no-continuum", action="store_true", dest="no_continuum",
                   help="measure only; do not run the continuum model")
    p.add_argument("--n-boot", type=int, default=200, dest="n_boot",
                   help="bootstrap resamples for the profile parameters' errors")
    p.set_defaults(func=cmd_continuum_fit, error_prefix="biofilm-jax continuum-fit")
    return p


def _window(text):
    from ..errors import ConfigError

    if text is None:
        return None
    try:
        t0, t1 = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--window-h {text!r}: expected T0,T1 in hours, e.g. 5,10") from None
    if not 0 <= t0 < t1:
        raise ConfigError(f"--window-h {text!r}: needs 0 ≤ T0 < T1")
    return t0, t1


def _values(comb, beta="hazard") -> dict:
    """The continuum's inputs: the mean over runs of each parameter (β: the hazard, or
    with ``beta="decay"`` the interior-decay estimate)."""
    out = {k: comb[k]["mean"] for k in ("alpha", "beta", "lam", "rho0", "rho_t", "eta", "xi")}
    if beta == "decay":
        out["beta"] = comb["beta_decay"]["mean"]
    return out


def _fmt(v, nd=4):
    return "—" if v is None or not np.isfinite(v) else f"{v:.{nd}g}"


def _print_table(fits, comb) -> None:
    n = len(fits)
    print(f"continuum parameters from {n} agent run(s) (fit window "
          f"{fits[0]['window_h'][0]:.2f}–{fits[0]['window_h'][1]:.2f} h)")
    print(f"  {'':<9} {'ours':>10} {'± fit se':>10} {'± seed sd':>10} {'seed':>8} {'unit':<9} how")
    for key, lab, sc, unit, seed, how in ROWS:
        se = float(np.nanmean([f[key + "_se"] for f in fits])) * sc
        sd = comb[key]["sd"] * sc
        print(f"  {lab:<9} {_fmt(comb[key]['mean'] * sc):>10} {_fmt(se, 2):>10} "
              f"{_fmt(sd, 2):>10} {_fmt(seed):>8} {unit:<9} {how}")
    a = comb["alpha_cells"]["mean"] * _H
    print(f"  (mean per-cell volume rate α_i of S2 before onset: {a:.3f} 1/h)")


def _print_continuum(c, comb) -> None:
    r = c["result"]
    sp = comb["speed_um_per_h"]
    d = c["document"]["continuum"]
    print(f"continuum model ({d['geometry']}, drag {d['drag']}, β = {d['beta_per_h']:.3f} 1/h, "
          f"regime "
          f"{r['regime']}): c* = {_fmt(r['c_star_out'])} μm/h (PDE, last quarter); "
          f"travelling front (planar) {_fmt(r['c_star_front_out'])} μm/h")
    sd = "" if not np.isfinite(sp["sd"]) else f" ± {sp['sd']:.2f} (seed sd)"
    print(f"agent run(s): expansion speed {sp['mean']:.3f}{sd} μm/h")


def _toml(doc) -> str:
    def val(v):
        return json.dumps(v) if isinstance(v, (str, bool)) else repr(float(v))

    c = dict(doc["continuum"])
    num = c.pop("numerics")
    lines = ["# written by biofilm-jax continuum-fit", "[continuum]"]
    lines += [f"{k} = {val(v).lower() if isinstance(v, bool) else val(v)}" for k, v in c.items()]
    lines += ["", "[continuum.numerics]"] + [f"{k} = {val(v)}" for k, v in num.items()]
    return "\n".join(lines) + "\n"


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items() if k not in ("sums",)}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [None if not np.isfinite(v) else float(v) for v in x.ravel()]
    if isinstance(x, (float, np.floating)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    return x


def cmd_continuum_fit(args) -> int:
    """Handler of ``biofilm-jax continuum-fit RUN.h5 [...]``."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from ..analysis import continuum_fit as CF

    window = _window(args.window_h)
    fits = [CF.fit_parameters(CF.measure_run(p, window_h=window), n_boot=args.n_boot)
            for p in args.runs]
    comb = CF.combine_fits(fits)
    values = _values(comb, args.beta)
    cont = None
    bad = [k for k, v in values.items() if not np.isfinite(v)]
    if bad and not args.no_continuum:
        from ..errors import ConfigError

        raise ConfigError(f"could not measure {', '.join(bad)} from {len(fits)} run(s) "
                          "(too small a colony?); use --no-continuum or a longer run")
    if not args.no_continuum:
        t_h = float(max(f["window_h"][1] for f in fits))
        try:
            cont = CF.run_fitted_continuum(values, geometry=args.geometry, t_final_h=t_h,
                                           drag=args.drag)
        except RuntimeError as e:
            print(f"biofilm-jax continuum-fit: continuum run failed: {e}", file=sys.stderr)
            return 1
    if args.toml and cont is not None:
        with open(args.toml, "w") as fh:
            fh.write(_toml(cont["document"]))
    if args.plot:
        from ..viz.continuum_fit import plot_front_profiles

        speeds = None if cont is None else {"agent": comb["speed_um_per_h"]["mean"],
                                            "model": cont["result"]["c_star_out"]}
        plot_front_profiles([f["profiles"] for f in fits],
                            None if cont is None else cont["profile"], values, args.plot,
                            speeds)
    if args.json:
        out = {"runs": fits, "combined": comb, "inputs": values,
               "continuum": None if cont is None else {"result": cont["result"],
                                                       "document": cont["document"]}}
        print(json.dumps(_jsonable(out), indent=1, ensure_ascii=False))
        return 0
    _print_table(fits, comb)
    if cont is not None:
        _print_continuum(cont, comb)
    for k in ("plot", "toml"):
        if getattr(args, k):
            print(f"  {k} written to {getattr(args, k)}")
    return 0
