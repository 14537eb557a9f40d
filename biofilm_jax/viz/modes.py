"""Plots of the compressed line (S18–S22, Supp. Fig. 3) and of a frame's softest modes
(matplotlib, Agg; imported lazily).  Units μm, pN, pN/μm.

  plot_line_study     F_c against M (every block, the hinge closed forms, the S18 rod),
                      mode number and participation ratio against M, critical modes
  plot_frame_modes    a frame seen from above, cells coloured by their weight in the
                      softest modes, and the lowest eigenvalues
  plot_rank_histograms  the events' percentiles in the softest modes, by pressure and
                      by tilt, against a random cell (uniform)
"""

from __future__ import annotations

import numpy as np

from . import pyplot

__all__ = ["plot_line_study", "plot_frame_modes", "plot_rank_histograms"]

_BLOCK_STYLE = {"zt": ("heights + tilts (z, θ)", "C0", "o"),
                "xzt": ("all in the xz plane", "C9", "+"),
                "t": ("translations forbidden (θ)", "C1", "s"),
                "z": ("rotations forbidden (z)", "C2", "^")}


def _rows(res, l, block):
    rows = [r for r in res[l]["rows"] if r["block"] == block and r["F_c"] is not None]
    return (np.array([r["M"] for r in rows]), np.array([r["F_c"] for r in rows]),
            np.array([r["mode_number"] for r in rows]), np.array([r["pr"] for r in rows]))


def plot_line_study(res: dict, path: str, l: str = "2.0") -> None:
    """Three panels from `benchmarks/modes_study.py line`'s result ``res``.

    (a) F_c (pN) against M for the blocks of `models.stability.line` at ℓ = ``l`` μm,
    the hinge closed forms and the S18 rod; (b) mode number/M and participation ratio
    against M; (c) the critical modes at M = 32 (θ and h fields).
    """
    plt = pyplot()
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.4))
    for block, (label, c, m) in _BLOCK_STYLE.items():
        M, F, k, pr = _rows(res, l, block)
        ax[0].plot(M, F, m + "-", color=c, label=label)
        ax[1].plot(M, k / M, m + "-", color=c, label=f"mode number/M, {block}")
        ax[1].plot(M, pr, m + ":", color=c, alpha=0.7)
    Ms = np.array(sorted(int(k) for k in res[l]["closed"]))
    cl = res[l]["closed"]
    ax[0].plot(Ms, [cl[str(M)]["continuum"] for M in Ms], "k--", lw=1, label="continuum λ2/c2 (S22)")
    eu = res["euler"]["rows"]
    ax[0].plot([r["M"] for r in eu], [r["F_c"] for r in eu], "kx-", label="Euler rod (S18), F_c ∝ 1/M²")
    ax[1].plot([r["M"] for r in eu], [r["mode_number"] / r["M"] for r in eu], "kx-", label="Euler rod")
    ax[0].set(xscale="log", yscale="log", xlabel="cells in the line M", ylabel="F_c (pN)",
              title=f"(a) critical end force, ℓ = {l} μm")
    ax[0].legend(fontsize=7)
    ax[1].set(xscale="log", xlabel="M", ylabel="mode number / M (solid), participation ratio (dotted)",
              title="(b) which mode goes first", ylim=(-0.02, 1.05))
    ax[1].legend(fontsize=7)
    for block, lab in (("zt", "z, θ"), ("z", "z only"), ("t", "θ only")):
        v = np.asarray(res["shapes_M32_l2"][block])
        i = np.arange(len(v))
        for f in range(v.shape[1]):
            name = lab.split(",")[f].strip() if block == "zt" else lab
            ax[2].plot(i, v[:, f] / np.abs(v).max(), ".-", lw=0.8, label=f"{block}: {name}")
    ax[2].set(xlabel="cell index", ylabel="critical mode (scaled)", title="(c) critical modes, M = 32")
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_frame_modes(frame: dict, modes: dict, path: str, R: float = 0.8, top: int = 10) -> None:
    """A frame from above, each cell (centre line ± ℓ/2, width ∝ R) coloured by log10 of
    its weight in the softest modes (`analysis.modes.softest_modes`), the ``top``
    heaviest outlined; beside it the lowest eigenvalues (pN/μm) and their residuals."""
    plt = pyplot()
    from matplotlib.collections import LineCollection

    r, n, l = (np.asarray(frame[k], float) for k in ("r", "n", "l"))
    w = np.full(len(l), 1e-16)
    w[modes["index"]] = np.maximum(modes["weight"], 1e-16)
    seg = np.stack([r[:, :2] - 0.5 * l[:, None] * n[:, :2], r[:, :2] + 0.5 * l[:, None] * n[:, :2]], 1)
    fig, ax = plt.subplots(1, 2, figsize=(12, 5.5), gridspec_kw={"width_ratios": [1.6, 1]})
    lw = 72 * 2 * R / max(np.ptp(r[:, 0]) + 2, 1) * 4
    lc = LineCollection(seg, array=np.log10(w), cmap="viridis", linewidths=lw, capstyle="round")
    lc.set_clim(-6, 0)
    ax[0].add_collection(lc)
    big = np.argsort(-w)[:top]
    ax[0].add_collection(LineCollection(seg[big], colors="red", linewidths=lw * 0.3))
    ax[0].set_aspect("equal")
    ax[0].autoscale()
    fig.colorbar(lc, ax=ax[0], label="log10 weight in the softest modes")
    ax[0].set(xlabel="x (μm)", ylabel="y (μm)",
              title=f"t = {float(frame.get('t', 0)) / 3600:.2f} h, {len(l)} cells, dofs '{modes['dofs']}'")
    k = np.arange(1, len(modes["eigenvalues"]) + 1)
    ax[1].plot(k, modes["eigenvalues"], "o-")
    ax[1].axhline(0, color="k", lw=0.5)
    ax[1].set(xlabel="mode", ylabel="eigenvalue (pN/μm)",
              title=f"lowest eigenvalues (max residual {np.max(modes['residuals']):.1e})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_rank_histograms(ranks: list[dict], labels: list[str], path: str) -> None:
    """Histograms (density) of the events' percentiles (`analysis.modes.event_mode_ranks`)
    for the softest modes, the pressure and the tilt, one panel per entry of ``ranks``;
    a random cell gives the flat density 1."""
    plt = pyplot()
    fig, ax = plt.subplots(1, len(ranks), figsize=(4.6 * len(ranks), 3.8), squeeze=False)
    bins = np.linspace(0, 1, 11)
    for a, rk, lab in zip(ax[0], ranks, labels):
        for key, c in (("modes", "C0"), ("pressure", "C1"), ("tilt", "C2")):
            pct = np.asarray(rk[f"pct_{key}"])
            a.hist(pct, bins=bins, density=True, histtype="step", color=c, lw=1.6,
                   label=f"{key} (median {np.median(pct):.2f})" if len(pct) else key)
        a.axhline(1.0, color="k", ls="--", lw=1, label="random cell")
        a.set(xlabel="percentile of the event's cell (0 = top)", ylabel="density",
              title=f"{lab}: {len(rk['id'])} events")
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
