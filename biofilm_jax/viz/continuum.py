"""Plots of the continuum two-fluid model (Supplementary Fig. 11): a run's profiles and
edge, the phase diagram with measured points, the Fig. 11b profiles, c* against ρ̃t.

Host side: matplotlib (Agg backend) is imported inside the functions; the numbers come
from `biofilm_jax.models.continuum`.
"""

from __future__ import annotations

import numpy as np

from . import pyplot

__all__ = ["plot_run", "plot_phase_diagram", "plot_profiles", "plot_speed_scan", "format_number"]


def format_number(v, nd=6) -> str:
    """``v`` to ``nd`` significant digits; "—" for None (a quantity a run does not have)."""
    return "—" if v is None else f"{v:.{nd}g}"


def plot_run(res: dict, path: str) -> None:
    """Final profiles ρ_h, ρ_v, ρ̃ vs x − s(t) and the edge trajectory s(t).

    ``res``: `run_continuum(cfg, keep_frames=True)`; writes a PNG to ``path``.
    """
    from ..models.continuum import cell_centres

    plt = pyplot()
    run, grid, meas = res["_run"]
    p = res["inputs"]
    fr = run.frames
    xs = cell_centres(grid, np.float64, xp=np) - float(meas["front_position"])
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
    ax[0].set_title(f"{res['regime']}: c* = {format_number(res['c_star'], 5)}")
    ax[1].plot(np.asarray(run.ts_dense), np.asarray(run.front), "k", label="edge s(t)")
    ax[1].plot(np.asarray(run.ts), np.asarray(meas["z_c"]), "r--", label="interface z_c(t)")
    ax[1].set_xlabel(f"t [{res['units']['time']}]")
    ax[1].set_ylabel(f"position [{res['units']['length']}]")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_phase_diagram(rows: list, path: str) -> None:
    """Supplementary Fig. 11a: regimes in the (α/β, ξ) plane with measured points.

    ``rows``: `phase_scan` rows; writes a PNG to ``path``.
    """
    plt = pyplot()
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


def _inset_vertical_transport(ax, r):
    """Inset: Δρ̃/ρ̃_vel of the vertical-transport variant (S91–S93) on −20 < x − s < 0."""
    ins = ax.inset_axes([0.55, 0.45, 0.4, 0.35])
    vel = np.interp(r["x"], r["x_vel"], r["rho_tot_vel"])
    ok = (r["x"] > -20) & (r["x"] < 0) & (vel > 0) & (r["rho_tot"] > 0)
    rel = (vel[ok] - r["rho_tot"][ok]) / vel[ok]
    ins.plot(r["x"][ok], rel, "k")
    ins.set_title("Δρ̃/ρ̃_vel", fontsize=7)
    ins.tick_params(labelsize=6)


def plot_profiles(path: str, runs=None) -> dict:
    """Supplementary Fig. 11b: ρ_h, ρ_v, ρ̃ vs shifted coordinate for β = 2.5α and 1.25α;
    inset: Δρ̃/ρ̃_vel with vertical transport (S91–S93). Returns the runs' c*.

    ``runs``: `fig11b_profiles()` (computed here when None); writes a PNG to ``path``.
    """
    if runs is None:
        from ..models.continuum import fig11b_profiles

        runs = fig11b_profiles()
    plt = pyplot()
    fig, axs = plt.subplots(1, 2, figsize=(11, 4))
    for ax, (name, r) in zip(axs, runs.items()):
        ax.plot(r["x"], r["rho_h"], "b", label="ρ_h")
        ax.plot(r["x"], r["rho_v"], "r", label="ρ_v")
        ax.plot(r["x"], r["rho_tot"], "k", label="ρ̃")
        ax.axhline(1.5, color="gray", ls="--")
        ax.set_xlim(-20, 1)
        ax.set_xlabel("shifted coordinate x − s(t)")
        ax.set_title(f"{name}: β = {r['beta']}α, c* = {r['c_star']:.4f}")
        ax.legend(loc="upper left", fontsize=8)
        if "rho_tot_vel" in r:
            _inset_vertical_transport(ax, r)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return {k: {kk: v for kk, v in r.items() if kk.startswith("c_star")} for k, r in runs.items()}


def plot_speed_scan(rows: list, path: str) -> None:
    """c* vs ρ̃t: PDE points, travelling front, exact isobaric form, S90, 2√(αλ/η).

    ``rows``: `speed_scan` rows; writes a PNG to ``path``. Switches JAX to float64 for
    the exact curve (S71 with S88–S89).
    """
    import jax

    from ..models import continuum as C

    plt = pyplot()
    jax.config.update("jax_enable_x64", True)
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
