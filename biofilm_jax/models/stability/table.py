"""All thresholds for one length, for a batch of lengths, and as report rows.

`thresholds` gathers the piston (S27–S37) and peeling (S38–S42) numbers for one
cylinder length; `threshold_table` evaluates it vmapped over any number of lengths
(one compiled program) next to the closed forms; `stability_rows` turns a table
into one dict per length, with ``None`` wherever there is no threshold (what
``biofilm-jax stability`` prints).  Units μm, pN; pressures pN/μm, torques pN·μm.
"""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from .closed import closed_forms
from .peeling import peel_threshold_fixed, peel_threshold_free
from .piston import piston_thresholds, tip_pressure

__all__ = ["thresholds", "threshold_table", "stability_rows", "THRESHOLD_KEYS", "ROW_KEYS"]

#: Row keys that are thresholds: a value ≤ 0 or NaN means "no threshold" (None in a row).
THRESHOLD_KEYS = ("p_t", "p_t_S36", "p_t_S36_corrected", "p_z", "p_tip", "tau_t",
                  "tau_t_S42", "tau_peel_fixed", "tau_peel_free")
#: The keys of a `stability_rows` row, in order.
ROW_KEYS = ("l", "p_t", "p_t_S36", "p_t_S36_corrected", "p_z", "p_tip", "b3", "b3_S40",
            "tau_t", "tau_t_S42", "tau_peel_fixed", "tau_peel_free", "flat_stable", "notes")

_CHUNK = 8  # lengths per compiled batch: every call reuses one compiled program


@partial(jax.jit, static_argnames=("contact", "n_quad"))
def thresholds(l, params, contact="seed", n_quad=32):
    """All numerical thresholds for one cylinder length ℓ (μm, scalar); vmap over ℓ.

    Returns dict of scalars: ``delta0`` (μm), ``p_t``, ``p_z`` (pN/μm; ≤ 0: unstable
    at p = 0; S35), ``p_tip``, ``theta_tip`` (pN/μm, rad; the tilted branch's fold,
    NaN if absent), ``b3`` (pN·μm, S40), ``tau_t`` = 2b3δ0/ℓ (S41), ``tau_peel_fixed``,
    ``tau_peel_free`` (pN·μm; NaN: flat state unstable or no maximum),
    ``theta_peel_fixed``, ``theta_peel_free`` (rad), ``coupling_s``, ``coupling_w``
    (the z–θ Hessian entries, which vanish).
    """
    l = jnp.asarray(l)
    pt = piston_thresholds(l, params, contact=contact, n_quad=n_quad)
    delta0 = params.R - pt["z0"]
    b = pt["H_s"][1, 1]
    ptip, thtip = tip_pressure(l, params, contact)
    tf, thf = peel_threshold_fixed(l, params)
    tr, thr = peel_threshold_free(l, params)
    return {
        "delta0": delta0,
        "p_t": pt["p_t"],
        "p_z": pt["p_z"],
        "p_tip": ptip,
        "theta_tip": thtip,
        "b3": b,
        "tau_t": 2.0 * b * delta0 / l,
        "tau_peel_fixed": tf,
        "theta_peel_fixed": thf,
        "tau_peel_free": tr,
        "theta_peel_free": thr,
        "coupling_s": pt["coupling"][0],
        "coupling_w": pt["coupling"][1],
    }


_batched_thresholds = jax.jit(jax.vmap(thresholds, in_axes=(0, None)))


def threshold_table(lengths, params) -> dict:
    """Numerics and closed forms for a list of lengths ℓ (μm): dict of numpy arrays (L,).

    The keys of `thresholds`, the closed forms of `closed_forms` prefixed ``cf_``,
    and ``l``.  Computed in float64 (needs ``jax_enable_x64``), in vmapped batches of
    8 lengths (the last padded by repetition), so any number of lengths costs one
    compilation.
    """
    params = params.astype(jnp.float64)  # strong float64 leaves: one compiled program
    ls = np.asarray(lengths, np.float64)
    pad = (-len(ls)) % _CHUNK
    padded = np.concatenate([ls, np.full(pad, ls[-1])])
    parts = [_batched_thresholds(jnp.asarray(padded[i:i + _CHUNK]), params)
             for i in range(0, len(padded), _CHUNK)]
    out = {k: np.concatenate([np.asarray(p[k]) for p in parts])[: len(ls)] for k in parts[0]}
    cf = closed_forms(jnp.asarray(ls), params)
    out.update({f"cf_{k}": np.broadcast_to(np.asarray(v), ls.shape) for k, v in cf.items()})
    out["l"] = ls
    return out


def _threshold_value(key, v):
    """A threshold as a float, or None when it is ≤ 0 or NaN (no threshold)."""
    v = float(v)
    if math.isnan(v) or (key in THRESHOLD_KEYS and v <= 0):
        return None
    return v


def _row(c, i):
    """Row i of table ``c`` (see `stability_rows`)."""
    l = c["l"][i]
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
    notes: list[str] = []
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
    return {k: row[k] for k in ROW_KEYS}


def stability_rows(lengths, params, computed=None) -> list[dict]:
    """One dict per length ℓ (μm), keys `ROW_KEYS` (None: no threshold), in order.

    ``l`` (μm); ``p_t`` (S35 tilt mode), ``p_t_S36`` (as printed),
    ``p_t_S36_corrected``, ``p_z``, ``p_tip`` (pN/μm); ``b3``, ``b3_S40`` (as
    printed), ``tau_t``, ``tau_t_S42`` (as printed), ``tau_peel_fixed``,
    ``tau_peel_free`` (pN·μm); ``flat_stable`` (b3 > 0); ``notes`` (one line per
    length without a threshold).  ``computed``: a `threshold_table` whose first
    entries are ``lengths`` (to reuse a batch that also holds a plot's curve).
    """
    c = threshold_table(lengths, params) if computed is None else computed
    return [_row(c, i) for i in range(len(c["l"][: len(lengths)]))]
