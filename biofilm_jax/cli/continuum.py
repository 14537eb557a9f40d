"""Command line and plots for the continuum two-fluid model (host side).

``register(subparsers)`` adds

* ``continuum CONFIG [--json] [--plot FILE.png]`` — run the PDE and the travelling-front
  solver for a config (`biofilm_jax.continuum.run_continuum`), print the measurements;
* ``continuum-phase [--plot FILE.png] [--profiles FILE.png] [--speed-scan FILE.png]
  [--json]`` — the phase diagram of Supplementary Fig. 11a with measured points, the
  density profiles of Fig. 11b (with the vertical-transport inset), and c* against ρ̃t.

JAX (and float64) is switched on only inside the handlers; matplotlib is imported only
inside the plotting functions (Agg backend), so ``biofilm-jax --help`` stays fast.
"""

from __future__ import annotations

import json
import sys

__all__ = ["register", "cmd_continuum", "cmd_continuum_phase", "plot_run",
           "plot_phase_diagram", "plot_profiles", "plot_speed_scan"]

_FIG11B = {"isobaric": 2.5, "non-isobaric": 1.25}  # β/α of Supplementary Fig. 11b


def _x64():
    import jax

    jax.config.update("jax_enable_x64", True)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fmt(v, nd=6):
    return "—" if v is None else f"{v:.{nd}g}"


def _print_result(res: dict) -> None:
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


def plot_run(res: dict, path: str) -> None:
    """Final profiles ρ_h, ρ_v, ρ̃ vs x − s(t) and the edge trajectory s(t)."""
    import numpy as np

    plt = _pyplot()
    run, grid, meas = res["_run"]
    p = res["inputs"]
    fr = run.frames
    x = (np.arange(grid.n_cells) + 0.5) * grid.dx
    xs = x - float(meas["front_position"])
    rh, rv = np.asarray(fr.rho_h[-1]), np.asarray(fr.rho_v[-1])
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(xs, rh, "b", label="ρ_h")
    ax[0].plot(xs, rv, "r", label="ρ_v")
    ax[0].plot(xs, rh + p["xi"] * rv, "k", label="ρ̃")
    ax[0].axhline(p["rho_t"], color="gray", ls="--", label="ρ̃t")
    ax[0].set_xlim(max(xs[0], -25 * float(np.sqrt(res["c_star"] or 1.0))), 2)
    ax[0].set_xlabel(f"x − s(t) [{res['units']['length']}]")
    ax[0].set_ylabel("density")
    ax[0].legend()
    ax[0].set_title(f"{res['regime']}: c* = {_fmt(res['c_star'], 5)}")
    ax[1].plot(np.asarray(run.ts_dense), np.asarray(run.front), "k", label="edge s(t)")
    ax[1].plot(np.asarray(run.ts), np.asarray(meas["z_c"]), "r--", label="interface z_c(t)")
    ax[1].set_xlabel(f"t [{res['units']['time']}]")
    ax[1].set_ylabel(f"position [{res['units']['length']}]")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_phase_diagram(rows: list, path: str) -> None:
    """Supplementary Fig. 11a: regimes in the (α/β, ξ) plane with measured points."""
    import numpy as np

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.5))
    xi = np.linspace(0, 1, 101)
    ax.fill_betweenx(xi, 0, 1 - xi, color="#cfe3ff", label="isobaric  α < β(1−ξ)")
    ax.fill_betweenx(xi, 1 - xi, 1, color="#ffe7c2", label="non-isobaric  β(1−ξ) < α < β")
    ax.fill_betweenx(xi, 1, 1.5, color="#f3c9c9", label="no steady front  α > β")
    ax.plot(1 - xi, xi, "k-", lw=1)
    ax.axvline(1, color="k", lw=1)
    marks = {"isobaric": ("o", "tab:blue"), "non-isobaric": ("s", "tab:orange"),
             "no steady front": ("^", "tab:red")}
    seen = set()
    for r in rows:
        m, c = marks[r["measured"]]
        lab = f"measured: {r['measured']}" if r["measured"] not in seen else None
        seen.add(r["measured"])
        ax.plot(r["alpha_over_beta"], r["xi"], m, color=c, mec="k", ms=8, label=lab)
    ax.set_xlim(0, 1.5)
    ax.set_ylim(0, 1)
    ax.set_xlabel("α/β")
    ax.set_ylabel("ξ")
    ax.set_title("Continuum model phases (Suppl. Fig. 11a)")
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fig11b_runs(dx=0.05, t_final=40.0):
    import numpy as np

    from ..models import continuum as C

    out = {}
    for name, b in _FIG11B.items():
        p = C.make_params(alpha=1.0, beta=b, xi=0.5, rho_t=1.5)
        run, grid = C.simulate(p, dx=dx, t_final=t_final, length=1.0 + 0.95 * t_final + 10)
        meas = C.measure_front(run, p, grid=grid)
        x = (np.arange(grid.n_cells) + 0.5) * grid.dx - float(meas["front_position"])
        rh, rv = np.asarray(run.frames.rho_h[-1]), np.asarray(run.frames.rho_v[-1])
        out[name] = {"x": x, "rho_h": rh, "rho_v": rv, "rho_tot": rh + 0.5 * rv,
                     "c_star": float(meas["c_star"])}
        if name == "non-isobaric":  # inset: the vertical-transport variant (S91–S93)
            m2 = C.ContinuumModel(drag="total", vertical_transport=True)
            run2, _ = C.simulate(p, m2, dx=dx, t_final=t_final,
                                 length=1.0 + 0.95 * t_final + 10)
            meas2 = C.measure_front(run2, p, grid=grid)
            x2 = (np.arange(grid.n_cells) + 0.5) * grid.dx - float(meas2["front_position"])
            rt2 = np.asarray(run2.frames.rho_h[-1] + 0.5 * run2.frames.rho_v[-1])
            out[name]["x_vel"], out[name]["rho_tot_vel"] = x2, rt2
            out[name]["c_star_vel"] = float(meas2["c_star"])
    return out


def plot_profiles(path: str, runs=None) -> dict:
    """Supplementary Fig. 11b: ρ_h, ρ_v, ρ̃ vs shifted coordinate for β = 2.5α and 1.25α;
    inset: Δρ̃/ρ̃_vel with vertical transport (S91–S93). Returns the runs' c*."""
    import numpy as np

    plt = _pyplot()
    runs = runs or _fig11b_runs()
    fig, axs = plt.subplots(1, 2, figsize=(11, 4))
    for ax, (name, r) in zip(axs, runs.items()):
        ax.plot(r["x"], r["rho_h"], "b", label="ρ_h")
        ax.plot(r["x"], r["rho_v"], "r", label="ρ_v")
        ax.plot(r["x"], r["rho_tot"], "k", label="ρ̃")
        ax.axhline(1.5, color="gray", ls="--")
        ax.set_xlim(-20, 1)
        ax.set_xlabel("shifted coordinate x − s(t)")
        ax.set_title(f"{name}: β = {_FIG11B[name]}α, c* = {r['c_star']:.4f}")
        ax.legend(loc="upper left", fontsize=8)
        if "rho_tot_vel" in r:
            ins = ax.inset_axes([0.55, 0.45, 0.4, 0.35])
            vel = np.interp(r["x"], r["x_vel"], r["rho_tot_vel"])
            ok = (r["x"] > -20) & (r["x"] < 0) & (vel > 0) & (r["rho_tot"] > 0)
            rel = (vel[ok] - r["rho_tot"][ok]) / vel[ok]
            ins.plot(r["x"][ok], rel, "k")
            ins.set_title("Δρ̃/ρ̃_vel", fontsize=7)
            ins.tick_params(labelsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return {k: {kk: v for kk, v in r.items() if kk.startswith("c_star")} for k, r in runs.items()}


def plot_speed_scan(rows: list, path: str) -> None:
    """c* vs ρ̃t: PDE points, travelling front, exact isobaric form, S90, 2√(αλ/η)."""
    import numpy as np

    from ..models import continuum as C

    plt = _pyplot()
    _x64()
    rt = np.geomspace(1.01, 12, 200)
    exact = [float(C.isobaric_front_speed(C.make_params(rho_t=v))) for v in rt]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(rt, exact, "k-", label="exact isobaric (S71 + S88–S89)")
    ax.plot(rt, np.sqrt(2 * (1 - 1 / rt)), "g--", label="S90 as printed")
    ax.axhline(2.0, color="gray", ls=":", label="2√(αλ/η)")
    ax.plot([r["rho_t"] for r in rows], [r["c_star"] for r in rows], "o", mfc="none",
            mec="tab:red", ms=8, label="PDE (method of lines)")
    ax.plot([r["rho_t"] for r in rows], [r["c_star_front"] for r in rows], "x",
            color="tab:blue", label="travelling-front shooting")
    ax.set_xscale("log")
    ax.set_xlabel("ρ̃t/ρ̃0")
    ax.set_ylabel("c* [√(αλ/η)]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _clean(res: dict) -> dict:
    return {k: v for k, v in res.items() if not k.startswith("_")}


def cmd_continuum(args) -> int:
    """Handler of ``biofilm-jax continuum CONFIG [--json] [--plot FILE.png]``."""
    _x64()
    from ..models import continuum as C

    try:
        cfg = C.load_config(args.config)
        res = C.run_continuum(cfg, keep_frames=bool(args.plot))
    except C.ContinuumConfigError as e:
        print(f"biofilm-jax continuum: error: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:
        print(f"biofilm-jax continuum: run failed: {e}", file=sys.stderr)
        return 1
    if args.plot:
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

    out: dict = {}
    rows = C.phase_scan(dx=args.dx, t_final=args.t_final)
    out["phase_points"] = rows
    if args.plot:
        plot_phase_diagram(rows, args.plot)
    if args.profiles:
        out["profiles"] = plot_profiles(args.profiles)
    if args.speed_scan:
        out["speed_scan"] = C.speed_scan()
        plot_speed_scan(out["speed_scan"], args.speed_scan)
    if args.json:
        print(json.dumps(out, indent=2, ensure_ascii=False))
        return 0
    print("phase points (α = 1, λ/η = 1, ρ̃0 = 1, ρ̃t = 1.5):")
    print(f"  {'α/β':>5} {'ξ':>5} {'predicted':>16} {'measured':>16} {'c*':>9} "
          f"{'plateau':>9} {'dlnN_h/dt':>10}")
    for r in rows:
        print(f"  {r['alpha_over_beta']:>5.2f} {r['xi']:>5.2f} {r['predicted']:>16} "
              f"{r['measured']:>16} {r['c_star']:>9.4f} {r['plateau']:>9.4f} "
              f"{r['horizontal_growth_rate']:>10.4f}")
    if "speed_scan" in out:
        print("c* vs ρ̃t (β = 2.5α, ξ = 0.5):")
        print(f"  {'ρ̃t':>6} {'PDE':>10} {'front':>10} {'exact':>10} {'S90':>10}")
        for r in out["speed_scan"]:
            print(f"  {r['rho_t']:>6.2f} {r['c_star']:>10.6f} {r['c_star_front']:>10.6f} "
                  f"{r['c_star_exact']:>10.6f} {r['c_star_s90']:>10.6f}")
    for k in ("plot", "profiles", "speed_scan"):
        if getattr(args, k):
            print(f"  {k} written to {getattr(args, k)}")
    return 0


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
    p.set_defaults(func=cmd_continuum)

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
