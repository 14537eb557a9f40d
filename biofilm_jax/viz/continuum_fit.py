"""Figure of `biofilm-jax continuum-fit`: the agent run's co-moving front profiles beside
the continuum model's, run with the parameters measured from it.

Host side: matplotlib (Agg) inside the function; the numbers come from
`biofilm_jax.analysis.continuum_fit`.
"""

from __future__ import annotations

import numpy as np

from . import pyplot

__all__ = ["plot_front_profiles"]


def plot_front_profiles(agent: list, model: dict | None, values: dict, path: str,
                        speeds: dict | None = None) -> None:
    """(a) ρ_h, ρ_v, ρ̃ against the distance to the edge, r − R_B: the agent runs' time
    averages over the fit window (solid, one line per run) and the continuum model's last
    frame against r − s (dashed); (b) the agent's mean surface pressure p(r − R_B) and the
    model's S49 pressure λ(ρ̃ − ρ̃0)₊ (pN/μm).

    Args: agent: profiles of `fit_parameters` (keys y, rho_h, rho_v, rho_tot, p);
    model: the ``profile`` of `run_fitted_continuum` or None; values: lam, rho0, rho_t;
    path: PNG file; speeds: {"agent": μm/h, "model": μm/h} for the title, or None.
    """
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for i, P in enumerate(agent):
        lab = (lambda s: s) if i == 0 else (lambda s: None)
        ax[0].plot(P["y"], P["rho_h"], "b-", lw=1.4, label=lab("ρ_h agent"))
        ax[0].plot(P["y"], P["rho_v"], "r-", lw=1.4, label=lab("ρ_v agent"))
        ax[0].plot(P["y"], P["rho_tot"], "k-", lw=1.4, label=lab("ρ̃ agent"))
        ax[1].plot(P["y"], P["p"], "k-", lw=1.4, label=lab("agent: Σ|F_xy|/perimeter"))
    lo = float(np.min(agent[0]["y"]))
    if model is not None:
        y = np.asarray(model["y"])
        m = (y >= lo) & (y <= 1.0)
        ax[0].plot(y[m], model["rho_h"][m], "b--", label="ρ_h continuum")
        ax[0].plot(y[m], model["rho_v"][m], "r--", label="ρ_v continuum")
        ax[0].plot(y[m], model["rho_tot"][m], "k--", label="ρ̃ continuum")
        pm = values["lam"] * np.maximum(model["rho_tot"][m] - values["rho0"], 0.0)
        ax[1].plot(y[m], pm, "k--", label="continuum: λ(ρ̃ − ρ̃0)₊ (S49)")
    ax[0].axhline(values["rho_t"], color="gray", ls=":", label="ρ̃t")
    ax[0].set_xlabel("r − R_B (μm)")
    ax[0].set_ylabel("footprint density (ρ_v in horizontal footprints)")
    ax[0].set_xlim(lo, 1.0)
    ax[0].legend(fontsize=7, ncol=2)
    ax[1].set_xlabel("r − R_B (μm)")
    ax[1].set_ylabel("surface pressure p (pN/μm)")
    ax[1].set_xlim(lo, 1.0)
    ax[1].legend(fontsize=7)
    if speeds:
        fig.suptitle(f"expansion speed: agent {speeds['agent']:.2f} μm/h, continuum "
                     f"{speeds['model']:.2f} μm/h", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
