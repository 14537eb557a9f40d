"""The plot of the single-cell stability thresholds (matplotlib, Agg; imported lazily).

`plot_thresholds` draws Fig. 2a,b of the paper from a `models.stability.threshold_table`
(the curve) and its `stability_rows` (the marked lengths): the piston thresholds
p_t (S35, next to S36 as printed and corrected and the S37 tangent), p_tip and p_z
against ℓ, and the peeling thresholds τ_t (S41, next to S42) and τ_peel against ℓ.
"""

from __future__ import annotations

import numpy as np

from . import pyplot

__all__ = ["plot_thresholds"]


def _positive(a):
    """a as floats, NaN where ≤ 0 (no threshold: not drawn)."""
    a = np.asarray(a, float)
    return np.where(a > 0, a, np.nan)


def plot_thresholds(curve: dict, rows: list[dict], path: str) -> None:
    """Two panels like Fig. 2a,b: pressures (pN/μm) vs ℓ and torques (pN·μm) vs ℓ (μm).

    Args:
      curve: a `threshold_table` (dict of arrays (L,), keys ``l``, ``p_t``, ``p_tip``,
        ``p_z``, ``tau_t``, ``tau_peel_fixed``, ``tau_peel_free``, ``cf_p_t_S36``,
        ``cf_p_t_S36_printed``, ``cf_p_t_S37``, ``cf_tau_t_S42``).
      rows: `stability_rows` of the lengths to mark (``l``, ``p_t``, ``tau_t``; None
        is not drawn).
      path: PNG file to write.
    """
    plt = pyplot()
    pos = _positive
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
