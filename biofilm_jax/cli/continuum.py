"""Command line of the continuum two-fluid model: argument parsing and printing.

``register(subparsers)`` adds

* ``continuum CONFIG [--json] [--plot FILE.png]`` — run the PDE and the travelling-front
  solver for a config (`biofilm_jax.models.continuum.run_continuum`), print the
  measurements;
* ``continuum-phase [--plot FILE.png] [--profiles FILE.png] [--speed-scan FILE.png]
  [--json]`` — the phase diagram of Supplementary Fig. 11a with measured points, the
  density profiles of Fig. 11b (with the vertical-transport inset), and c* against ρ̃t.

* ``continuum-fit RUN.h5 [...]`` — the continuum parameters measured from agent runs
  and the model run with them (`biofilm_jax.cli.continuum_fit`).

The config is read by `biofilm_jax.config.load_continuum_config`, the numbers come from
`biofilm_jax.models.continuum`, the plots from `biofilm_jax.viz.continuum`. JAX (and
float64) is switched on only inside the handlers, matplotlib only inside the plots, so
``biofilm-jax --help`` stays fast.
"""

from __future__ import annotations

import json
import sys

__all__ = ["register", "cmd_continuum", "cmd_continuum_phase"]


def _x64():
    import jax

    jax.config.update("jax_enable_x64", True)


def _print_result(res: dict) -> None:
    """The measurements of `run_continuum` as a table (speeds also in μm/h if dimensional)."""
    from ..viz.continuum import format_number as _fmt

    u = res["units"]
    print(f"continuum model ({res['source']}): regime {res['regime']}; "
          f"lengths in {u['length']}, times in {u['time']}")
    rows = [
        ("c* (PDE, last quarter)", res["c_star"], res["c_star_out"]),
        ("c* (travelling front)", res["c_star_front"], res["c_star_front_out"]),
        ("c* exact isobaric", res["c_star_isobaric_exact"], res["c_star_isobaric_exact_out"]),
        ("c* S90 as printed", res["c_star_s90"], res["c_star_s90_out"]),
        ("2√(αλ/η) limit", res["c_star_kpp"], res["c_star_kpp_out"]),
    ]
    for name, v, vo in rows:
        extra = f"   = {_fmt(vo)} {u['speed_out']}" if u["speed_out"] == "μm/h" else ""
        print(f"  {name:<26} {_fmt(v):>12}{extra}")
    for name, a, b in [
        ("periphery width", res["periphery_width"], res["periphery_width_front"]),
        ("interior decay rate of ρ_h", res["interior_decay_rate"],
         res["interior_decay_rate_front"]),
        ("interior plateau of ρ̃", res["plateau"], res["plateau_front"]),
        ("κ (time verticalizable)", res["kappa"], res["kappa_s86"]),
    ]:
        print(f"  {name:<26} {_fmt(a):>12}   (front/closed form: {_fmt(b)})")
    print(f"  {'d ln N_h/dt':<26} {_fmt(res['horizontal_growth_rate']):>12}   "
          f"(α − β = {_fmt(res['alpha_minus_beta'])})")
    if res["min_rho_h"] is not None and res["min_rho_h"] < -1e-9:
        print(f"  note: min ρ_h = {res['min_rho_h']:.3g} (S51's flux −∇p/η does not vanish "
              "with ρ_h; see docs/continuum.md)")


def _clean(res: dict) -> dict:
    """``res`` without its private entries (the kept frames), for JSON."""
    return {k: v for k, v in res.items() if not k.startswith("_")}


def cmd_continuum(args) -> int:
    """Handler of ``biofilm-jax continuum CONFIG [--json] [--plot FILE.png]``."""
    _x64()
    from ..config import load_continuum_config
    from ..models import continuum as C

    cfg = load_continuum_config(args.config)  # ConfigError: one line by cli.main
    try:
        res = C.run_continuum(cfg, keep_frames=bool(args.plot))
    except RuntimeError as e:  # ContinuumError, or the solver's own (e.g. diffrax max_steps)
        print(f"biofilm-jax continuum: run failed: {e}", file=sys.stderr)
        return 1
    if args.plot:
        from ..viz.continuum import plot_run

        plot_run(res, args.plot)
    if args.json:
        print(json.dumps(_clean(res), indent=2, ensure_ascii=False))
    else:
        _print_result(res)
        if args.plot:
            print(f"  plot written to {args.plot}")
    return 0


def cmd_continuum_phase(args) -> int:
    """Handler of ``biofilm-jax continuum-phase [--plot F] [--profiles F] [--speed-scan F]``."""
    _x64()
    from ..models import continuum as C
    from ..viz import continuum as plots

    out: dict = {}
    rows = C.phase_scan(dx=args.dx, t_final=args.t_final)
    out["phase_points"] = rows
    if args.plot:
        plots.plot_phase_diagram(rows, args.plot)
    if args.profiles:
        out["profiles"] = plots.plot_profiles(args.profiles, C.fig11b_profiles())
    if args.speed_scan:
        out["speed_scan"] = C.speed_scan()
        plots.plot_speed_scan(out["speed_scan"], args.speed_scan)
    if args.json:
        print(json.dumps(out, indent=2, ensure_ascii=False))
        return 0
    _print_phase(rows, out.get("speed_scan"))
    for k in ("plot", "profiles", "speed_scan"):
        if getattr(args, k):
            print(f"  {k} written to {getattr(args, k)}")
    return 0


def _print_phase(rows: list, speed_rows: list | None) -> None:
    """The phase points (and the c*-vs-ρ̃t rows, if any) as tables."""
    print("phase points (α = 1, λ/η = 1, ρ̃0 = 1, ρ̃t = 1.5):")
    print(f"  {'α/β':>5} {'ξ':>5} {'predicted':>16} {'measured':>16} {'c*':>9} "
          f"{'plateau':>9} {'dlnN_h/dt':>10}")
    for r in rows:
        print(f"  {r['alpha_over_beta']:>5.2f} {r['xi']:>5.2f} {r['predicted']:>16} "
              f"{r['measured']:>16} {r['c_star']:>9.4f} {r['plateau']:>9.4f} "
              f"{r['horizontal_growth_rate']:>10.4f}")
    if speed_rows is not None:
        print("c* vs ρ̃t (β = 2.5α, ξ = 0.5):")
        print(f"  {'ρ̃t':>6} {'PDE':>10} {'front':>10} {'exact':>10} {'S90':>10}")
        for r in speed_rows:
            print(f"  {r['rho_t']:>6.2f} {r['c_star']:>10.6f} {r['c_star_front']:>10.6f} "
                  f"{r['c_star_exact']:>10.6f} {r['c_star_s90']:>10.6f}")


def register(subparsers) -> None:
    """Add the ``continuum`` and ``continuum-phase`` subcommands to an argparse
    subparsers object (each with ``func`` = handler returning the exit code)."""
    p = subparsers.add_parser(
        "continuum", help="continuum two-fluid model (S46–S98): front speed, profiles",
        description="Run the continuum two-fluid model of the seed's Supplementary Note "
        "for a TOML config: PDE front speed c*, periphery width, interior decay rate, "
        "plateau, κ, and the travelling-front solution.")
    p.add_argument("config", help="TOML config, e.g. configs/continuum_isobaric.toml")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="write profiles and s(t) to FILE.png")
    p.set_defaults(func=cmd_continuum, error_prefix="biofilm-jax continuum")

    q = subparsers.add_parser(
        "continuum-phase", help="phase diagram of the continuum model (Suppl. Fig. 11)",
        description="Measured phase points of the continuum model (Supplementary Fig. 11a); "
        "optionally the Fig. 11b profiles and the c*-vs-ρ̃t scan.")
    q.add_argument("--plot", metavar="FILE.png", help="phase diagram (Fig. 11a) with points")
    q.add_argument("--profiles", metavar="FILE.png", help="density profiles (Fig. 11b)")
    q.add_argument("--speed-scan", metavar="FILE.png", dest="speed_scan",
                   help="c* vs ρ̃t against S90 and the exact isobaric speed")
    q.add_argument("--json", action="store_true", help="print the results as JSON")
    q.add_argument("--dx", type=float, default=0.1, help="cell width of the phase runs")
    q.add_argument("--t-final", type=float, default=25.0, dest="t_final",
                   help="run length of the phase runs (units of 1/α)")
    q.set_defaults(func=cmd_continuum_phase)

    from .continuum_fit import add_parser as _add_fit_parser

    _add_fit_parser(subparsers)  # continuum-fit RUN.h5 ...: parameters from agent runs
