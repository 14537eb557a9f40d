"""Figures of the analyses of a run (matplotlib, Agg; imported lazily by the CLI).

Each ``plot_*`` function takes a `biofilm_jax.analysis.RunAnalysis` (from
`analysis.analyze_run`) and returns a matplotlib Figure with axis units and a
caption; `plot_all` writes every figure as a PNG into a folder.

=========================  ===============================================  =============
function                   what                                             seed figure
=========================  ===============================================  =============
`plot_counts`              cells alive / on the surface / removed, vertical  Fig. 1
                           fraction vs time, onset
`plot_pnz`                 P(n_z) of surface cells, final frame              Supp. Fig. 2e–h
`plot_radial_densities`    ρ_h(r), ρ_v(r), final frame                       Fig. 1c,d
`plot_kymograph`           vertical fraction vs r and t, edge, core, onset   Supp. Fig. 16b
`plot_radius`              R_B(t), core radius, late-phase linear fit        Fig. 1, S43
`plot_pressure_radius`     joint distribution of p and r, ⟨p⟩(r)             Supp. Fig. 10a
`plot_force_chains`        contact-force lines over the final frame         Supp. Fig. 10b,
                                                                            Supp. Video 3
`plot_reorientation`       Σ|F_xy| and n_z around t_r for example cells      Supp. Fig. 5
`plot_reorientation_pressure`  p_r vs cell length ℓ                         Supp. Fig. 6
`plot_joint_distribution`  P(Δr, Δt)/Δr, events and null model              Supp. Fig. 8
`plot_avalanche_sizes`     avalanche size distribution vs null model         Supp. Fig. 9
=========================  ===============================================  =============
"""

from __future__ import annotations

import os

import numpy as np

from . import pyplot

from ..analysis import (
    N_NULL_COPIES,
    ONSET_FRACTION,
    REORIENT_NZ,
    VERTICAL_NZ,
    force_chains,
    pressure_radius_distribution,
)
from .render import COLORS

__all__ = [
    "plot_counts",
    "plot_pnz",
    "plot_radial_densities",
    "plot_kymograph",
    "plot_radius",
    "plot_pressure_radius",
    "plot_force_chains",
    "plot_reorientation",
    "plot_reorientation_pressure",
    "plot_joint_distribution",
    "plot_avalanche_sizes",
    "plot_all",
    "FIGURES",
]

_H = 3600.0
_BLUE, _RED = COLORS["horizontal"], COLORS["vertical"]
_ONSET = f"{100 * ONSET_FRACTION:g} %"          # "5 %"


def _fig(ncols=1, w=5.6, h=4.2, **kw):
    plt = pyplot()
    fig, ax = plt.subplots(1, ncols, figsize=(w * ncols, h), squeeze=False, **kw)
    return fig, ax[0]


def _caption(fig, text):
    fig.text(0.01, 0.005, text, fontsize=7.5, ha="left", va="bottom", wrap=True, color="0.25")
    fig.subplots_adjust(bottom=0.24)
    return fig


def _no_data(ax, text):
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4")


def plot_counts(a):
    """Cell counts and vertical fraction of surface cells vs time."""
    fig, (ax,) = _fig()
    th = a.t / _H
    ax.plot(th, a.n_alive, "k-", label="alive")
    ax.plot(th, a.n_surface, "-", color="0.5", label="on the surface")
    ax.plot(th, a.n_removed, "--", color="0.5", label="removed (detached)")
    ax.set_yscale("symlog", linthresh=10)
    ax.set_xlabel("t (h)")
    ax.set_ylabel("cells")
    ax2 = ax.twinx()
    ax2.plot(th, a.vertical_fraction, "-", color=_RED, label="vertical fraction")
    ax2.set_ylim(0, 1)
    ax2.set_ylabel("vertical fraction of surface cells", color=_RED)
    if a.t_onset is not None:
        ax.axvline(a.t_onset / _H, color="#e377c2", ls="--", lw=1, label=f"onset ({_ONSET} vertical)")
    ax.legend(loc="upper left", fontsize=8)
    return _caption(fig, "Cells alive, surface-adhered (r_z − ℓ|n_z|/2 < R) and removed vs time; red: "
                         f"fraction of surface cells with |n_z| > {VERTICAL_NZ:g}. Pink dashed: onset, the "
                         f"first frame with ≥ {_ONSET} vertical (t_onset = {_fmt_h(a.t_onset)}).")


def _fmt_h(t):
    return "never" if t is None else f"{t / _H:.2f} h"


def plot_pnz(a):
    """P(n_z) of the final frame's surface cells (Supplementary Fig. 2e–h)."""
    density, counts, edges = a.pnz
    fig, (ax,) = _fig()
    mid = 0.5 * (edges[1:] + edges[:-1])
    ax.bar(mid, density, width=np.diff(edges), color=np.where(mid > VERTICAL_NZ, _RED, _BLUE),
           edgecolor="k", lw=0.4)
    ax.set_xlim(0, 1)
    ax.set_xlabel("|n_z|")
    ax.set_ylabel("P(n_z)")
    ax.set_yscale("log" if counts.sum() and (density > 0).sum() > 1 else "linear")
    return _caption(fig, f"Distribution of verticality |n_z| of surface-adhered cells at t = "
                         f"{a.t[-1] / _H:.2f} h ({int(counts.sum())} cells, 20 bins), cf. Supplementary "
                         f"Fig. 2e–h. Blue: horizontal (|n_z| ≤ {VERTICAL_NZ:g}), red: vertical.")


def plot_radial_densities(a):
    """ρ_h(r) and ρ_v(r) of the final frame (Fig. 1c,d of the paper)."""
    rd = a.radial
    fig, (ax,) = _fig()
    ax.step(rd["r"], rd["rho_h"], where="mid", color=_BLUE, label="horizontal ρ_h")
    ax.step(rd["r"], rd["rho_v"], where="mid", color=_RED, label="vertical ρ_v")
    ax.axvline(a.radius[-1], color="k", ls="--", lw=1, label="edge R_B")
    ax.set_xlabel("r (μm) from the colony centre")
    ax.set_ylabel("number density (cells/μm²)")
    ax.legend(fontsize=8)
    dr = rd["edges"][1] - rd["edges"][0]
    return _caption(fig, f"Radial number densities of horizontal and vertical surface cells at t = "
                         f"{a.t[-1] / _H:.2f} h: cell centres per annulus area, bins of {dr:g} μm about "
                         "the colony centre (cf. Fig. 1c,d).")


def plot_kymograph(a):
    """Vertical fraction vs radius and time (Supplementary Fig. 16b)."""
    t, edges, frac = a.kymograph
    fig, (ax,) = _fig(w=6.2)
    plt = pyplot()
    cmap = plt.get_cmap("coolwarm").with_extremes(bad="0.75")
    if len(t) > 1:
        te = np.r_[t, t[-1] + (t[-1] - t[-2])] / _H
    else:
        te = np.array([0.0, 1.0]) + (t[0] / _H if len(t) else 0.0)
    m = ax.pcolormesh(te, edges, np.ma.masked_invalid(frac.T), cmap=cmap, vmin=0, vmax=1,
                      shading="flat")
    fig.colorbar(m, ax=ax, label="vertical fraction")
    ax.plot(a.t / _H, a.radius, "k--", lw=1.2, label="edge R_B")
    ax.plot(a.t / _H, a.core, ":", color="w", lw=1.5, label="vertical core")
    if a.t_onset is not None:
        ax.axvline(a.t_onset / _H, color="#e377c2", ls="--", lw=1.5, label="onset")
    ax.set_xlabel("t (h)")
    ax.set_ylabel("r (μm)")
    ax.legend(fontsize=7, loc="upper left")
    return _caption(fig, f"Fraction of vertical (|n_z| > {VERTICAL_NZ:g}) surface cells vs radius and time, "
                         "averaged over the angle (grey: no cells), cf. Supplementary Fig. 16b. Black dashed: "
                         "edge R_B(t); white dotted: radius of the vertical core (fraction ≥ 0.5); pink: "
                         "onset of verticalization.")


def plot_radius(a):
    """Edge radius R_B(t), core radius, and the late-phase linear fit."""
    fig, (ax,) = _fig()
    th = a.t / _H
    ax.plot(th, a.radius, "k.-", ms=3, label="edge R_B")
    ax.plot(th, a.core, ".-", color=_RED, ms=3, label="vertical core")
    s = a.speed
    w0, w1 = s["window_s"]
    tt = np.linspace(w0, w1, 20)
    ax.plot(tt / _H, s["intercept_um"] + s["speed_um_per_s"] * tt, "-", color="#2ca02c", lw=2,
            alpha=0.7, label=f"fit: {s['speed_um_per_h']:.2f} μm/h")
    ax.axvspan(w0 / _H, w1 / _H, color="#2ca02c", alpha=0.08)
    ax.set_xlabel("t (h)")
    ax.set_ylabel("radius (μm)")
    ax.legend(fontsize=8)
    return _caption(fig, f"Colony edge radius R_B (farthest footprint point of a surface cell) and "
                         f"radius of the vertical core vs time. Green: least-squares line over "
                         f"{w0 / _H:.2f}–{w1 / _H:.2f} h, expansion speed {s['speed_um_per_h']:.2f} ± "
                         f"{s['stderr_um_per_h']:.2f} μm/h.")


def plot_pressure_radius(a):
    """Joint distribution of surface pressure and radius, final frame (Supp. Fig. 10a)."""
    fig, (ax,) = _fig(w=6.2)
    f = a.final_forces
    if f is None or not len(f["pressure"]):
        _no_data(ax, "no forces computed")
        return _caption(fig, "Surface pressure vs radius: forces were not computed.")
    r = np.hypot(*(np.asarray(a.final_frame["r"], float)[:, :2] - a.centres[-1]).T)
    d = pressure_radius_distribution(r, f["pressure"], r_bins=16, p_bins=16)
    m = ax.pcolormesh(d["r_edges"], d["p_edges"], np.ma.masked_equal(d["fraction"].T, 0),
                      cmap="viridis", shading="flat")
    fig.colorbar(m, ax=ax, label="cell fraction")
    ax.plot(d["r"], d["mean_p"], "w--", lw=1.5, label=r"$\langle p\rangle(r)$")
    ax.set_xlabel("r (μm)")
    ax.set_ylabel("surface pressure p (pN/μm)")
    ax.legend(fontsize=8)
    return _caption(fig, f"Joint distribution of surface pressure p (sum of |in-plane contact forces| "
                         f"/ footprint perimeter 2ℓ|n_xy| + 2πR) and radius r at t = {a.t[-1] / _H:.2f} h, "
                         "cf. Supplementary Fig. 10a; white dashed: mean pressure vs r.")


def plot_force_chains(a):
    """Contact-force lines over the final frame (Supp. Fig. 10b, Supp. Video 3)."""
    from matplotlib.collections import LineCollection

    from .render import render_frame

    plt = pyplot()
    fig = plt.figure(figsize=(6.4, 7.0))
    ax = fig.add_axes([0.02, 0.1, 0.96, 0.84])
    render_frame(a.final_frame, a.R, ax=ax, title=f"t = {a.t[-1] / _H:.2f} h")
    f = a.final_forces
    fmax = 0.0
    if f is not None and len(f["f_pair_inplane"]):
        chains = force_chains(a.final_frame, None, forces=f)
        F = chains["force"]
        fmax = float(F.max())
        lc = LineCollection(chains["segments"], linewidths=0.2 + 3.0 * F / max(fmax, 1e-12),
                            colors="#ffd92f", zorder=6)
        ax.add_collection(lc)
    fig.text(0.01, 0.005, "Surface layer (blue: horizontal, red: vertical) with the cell–cell contact "
                          "forces as yellow lines between the centres of contacting cells, width ∝ "
                          f"in-plane force (widest: {fmax:.0f} pN), cf. Supplementary Fig. 10b and "
                          "Supplementary Video 3.", fontsize=7.5, wrap=True, color="0.25")
    return fig


def _pick_events(a, k):
    """The k events whose cells have the longest traces (most frames)."""
    ev = a.events
    if not len(ev["t_r"]):
        return np.zeros(0, int)
    ids, cnt = np.unique(a.table["id"], return_counts=True)
    n = cnt[np.searchsorted(ids, ev["id"])]
    return np.sort(np.argsort(-n, kind="stable")[:k])


def plot_reorientation(a, n_cells: int = 4):
    """Σ|F_xy| and |n_z| vs time since t_r for a few reorienting cells (Supp. Fig. 5)."""
    sel = _pick_events(a, n_cells)
    fig, axes = _fig(ncols=max(1, len(sel)), w=3.2, h=3.4)
    if not len(sel):
        _no_data(axes[0], "no reorientation events")
        return _caption(fig, f"No reorientation events (no cell crossed |n_z| = {REORIENT_NZ:g} after a "
                             "frame below).")
    tab, ev = a.table, a.events
    for ax, e in zip(axes, sel):
        m = tab["id"] == ev["id"][e]
        o = np.argsort(tab["t"][m])
        tt = (tab["t"][m][o] - ev["t_r"][e]) / 60.0
        ax.plot(tt, tab["F"][m][o], "-", color="#2ca02c")
        ax.set_xlabel("t − t_r (min)")
        ax.set_ylabel("Σ|F_xy| (pN)", color="#2ca02c")
        ax.axvline(0, color="r", ls="--", lw=1)
        ax2 = ax.twinx()
        ax2.plot(tt, tab["nz"][m][o], "-", color="#9467bd")
        ax2.axhline(REORIENT_NZ, color="#9467bd", ls=":", lw=0.8)
        ax2.set_ylim(0, 1)
        ax2.set_ylabel("|n_z|", color="#9467bd")
        ax.set_title(f"cell {int(ev['id'][e])}", fontsize=8)
    fig.tight_layout()
    return _caption(fig, "Total in-plane contact force Σ_j|F_ij,xy| (green) and verticality |n_z| "
                         "(purple) of example cells vs time since t_r, the peak force before |n_z| first "
                         f"exceeds {REORIENT_NZ:g} (red dashed), cf. Supplementary Fig. 5. Frame interval "
                         f"{a.frame_interval:g} s.")


def plot_reorientation_pressure(a):
    """Reorientation pressure p_r vs cell length (Supp. Fig. 6)."""
    fig, (ax,) = _fig()
    ev = a.events
    if not len(ev["t_r"]):
        _no_data(ax, "no reorientation events")
    else:
        ax.plot(ev["l"], ev["p_r"], "o", ms=3, alpha=0.6, color="k")
        edges = np.linspace(ev["l"].min(), ev["l"].max() + 1e-9, 8)
        idx = np.digitize(ev["l"], edges) - 1
        cnt = np.bincount(idx, minlength=len(edges))[:len(edges) - 1]
        s = np.bincount(idx, ev["p_r"], minlength=len(edges))[:len(edges) - 1]
        ok = cnt > 0
        ax.plot(0.5 * (edges[1:] + edges[:-1])[ok], s[ok] / cnt[ok], "--", color="#e377c2",
                lw=1.5, label=r"$\langle p_r\rangle(\ell)$")
        ax.legend(fontsize=8)
    ax.set_xlabel("cell cylinder length ℓ at t_r (μm)")
    ax.set_ylabel("reorientation pressure p_r (pN/μm)")
    return _caption(fig, f"Surface pressure p_r at the reorientation time t_r vs cell length, "
                         f"{len(ev['t_r'])} events, cf. Supplementary Fig. 6; dashed: mean in length bins.")


def plot_joint_distribution(a):
    """P(Δr, Δt)/Δr of event pairs and of the null model (Supp. Fig. 8)."""
    fig, axes = _fig(ncols=2, w=4.6)
    av = a.aval
    if av is None:
        for ax in axes:
            _no_data(ax, "no reorientation events")
        return _caption(fig, "Joint radial distribution: no reorientation events.")
    both = np.concatenate([av["P"].ravel(), av["P_null"].ravel()])
    vmax = float(np.nanpercentile(both, 99.5)) if both.size else 1.0
    vmax = vmax if vmax > 0 else 1.0
    for ax, P, name in zip(axes, (av["P"], av["P_null"]), ("events", "null model")):
        m = ax.pcolormesh(av["t_edges"] / 60.0, av["r_edges"], P, cmap="magma", vmin=0, vmax=vmax,
                          shading="flat")
        ax.set_xlabel("Δt (min)")
        ax.set_ylabel("Δr (μm)")
        ax.set_title(name, fontsize=9)
        ax.axhline(av["l_f"], color="c", ls=":", lw=1)
        ax.axvline(av["t_f"] / 60.0, color="c", ls=":", lw=1)
    fig.colorbar(m, ax=list(axes), label="P(Δr, Δt)/Δr (1/(μm²·s))")
    return _caption(fig, f"Joint radial distribution P(Δr, Δt)/Δr of the in-plane distances and time "
                         f"differences of pairs of reorientation events ({av['n_events']} events), and of "
                         f"the null model ({N_NULL_COPIES} randomly rotated copies), cf. Supplementary Fig. 8. "
                         f"Cyan: "
                         f"ℓ_f = {av['l_f']:.2f} μm and t_f = {av['t_f'] / 60:.1f} min"
                         f"{'' if av['t_f_measured'] else ' (not measured: no excess)'}.")


def plot_avalanche_sizes(a):
    """Avalanche size distribution vs the null model (Supp. Fig. 9)."""
    fig, (ax,) = _fig()
    av = a.aval
    if av is None:
        _no_data(ax, "no reorientation events")
        return _caption(fig, "Avalanche sizes: no reorientation events.")
    for sizes, color, name, scale in ((av["sizes"], _RED, "events", av["scale"]),
                                      (av["null_sizes"], "k", "null model", av["null_scale"])):
        if not len(sizes):
            continue
        N = np.arange(1, sizes.max() + 1)
        P = np.bincount(sizes, minlength=sizes.max() + 1)[1:] / len(sizes)
        ok = P > 0
        ax.plot(N[ok], P[ok], "o", color=color, ms=4,
                label=rf"{name}: $\langle N\rangle$ = {sizes.mean():.2f}, $N_0$ = {scale:.2f}")
        if scale and np.isfinite(scale) and scale > 0:
            q = np.exp(-1.0 / scale)
            ax.plot(N, (1 - q) * q ** (N - 1), "--", color=color, alpha=0.4, lw=1)
    ax.set_yscale("log")
    ax.set_xlabel("avalanche size N (cells)")
    ax.set_ylabel("P(N)")
    ax.legend(fontsize=8)
    return _caption(fig, f"Distribution of avalanche sizes: connected groups of reorientation events "
                         f"with Δr < ℓ_f = {av['l_f']:.2f} μm and Δt < t_f = {av['t_f'] / 60:.1f} min "
                         "(red), and of the null model with randomised angular positions (black); "
                         "dashed: exponential laws with the fitted scales N0, cf. Supplementary Fig. 9.")


#: file name → plotting function, in the order `plot_all` writes them
FIGURES = {
    "counts.png": plot_counts,
    "pnz.png": plot_pnz,
    "radial_densities.png": plot_radial_densities,
    "kymograph.png": plot_kymograph,
    "radius.png": plot_radius,
    "pressure_radius.png": plot_pressure_radius,
    "force_chains.png": plot_force_chains,
    "reorientation.png": plot_reorientation,
    "reorientation_pressure.png": plot_reorientation_pressure,
    "joint_distribution.png": plot_joint_distribution,
    "avalanche_sizes.png": plot_avalanche_sizes,
}


def plot_all(a, outdir, dpi: int = 120) -> list:
    """Write every figure of `FIGURES` as a PNG into ``outdir`` (created); returns paths."""
    plt = pyplot()
    os.makedirs(outdir, exist_ok=True)
    out = []
    for name, fn in FIGURES.items():
        fig = fn(a)
        path = os.path.join(outdir, name)
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        out.append(path)
    return out
