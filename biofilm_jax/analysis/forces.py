"""Contact forces of a frame, surface pressures and force chains (Supplementary Figs.
5, 6, 10, 12, Supplementary Video 3).

The forces are ``jax.grad`` of the library's Hertz pair energy (S6,
`biofilm_jax.physics.energy.pair_energy`), vmapped over the contacting pairs that a
KD-tree finds; everything else is numpy.  Units: μm, pN, pN/μm.

The footprint perimeter of a cell is 2ℓ|n_xy| + 2πR (μm); the *surface pressure* of
a cell (Supplementary Figs. 10a, 12b) is the sum of the magnitudes of the in-plane
contact forces on it, divided by that perimeter (pN/μm).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .frame import frame_arrays

__all__ = [
    "footprint_perimeter",
    "contact_pairs",
    "pair_contact_forces",
    "cell_contact_forces",
    "pressure_radius_distribution",
    "force_chains",
]


def footprint_perimeter(n, l, R) -> np.ndarray:
    """Perimeter of each cell's footprint (projection on the surface, a stadium), μm:
    2ℓ|n_xy| + 2πR.  n: (M, 3), l: (M,) → (M,)."""
    n, l = np.asarray(n, float), np.asarray(l, float)
    return 2.0 * l * np.hypot(n[:, 0], n[:, 1]) + 2.0 * np.pi * R


def contact_pairs(r, l, R) -> np.ndarray:
    """Candidate contact pairs i < j, shape (2, P) int64.

    Two spherocylinders can touch only if their centres are closer than
    ℓ_i/2 + ℓ_j/2 + 2R ≤ ℓ_max + 2R, so a KD-tree (scipy.spatial.cKDTree) query of
    the centres with that radius returns every contact and, for rods of similar
    lengths, few non-contacts: O(M log M), against M(M−1)/2 for `energy.all_pairs`
    (10⁵–10⁶ pairs at the 1,000-cell end of a run, most of them far apart).
    """
    from scipy.spatial import cKDTree

    r, l = np.asarray(r, float), np.asarray(l, float)
    if len(l) < 2:
        return np.zeros((2, 0), np.int64)
    tree = cKDTree(r)
    p = tree.query_pairs(float(l.max() + 2.0 * R) + 1e-9, output_type="ndarray").astype(np.int64)
    p = p.reshape(-1, 2)[np.lexsort((p.reshape(-1, 2)[:, 1], p.reshape(-1, 2)[:, 0]))]
    return np.ascontiguousarray(p.T)


@functools.lru_cache(maxsize=None)
def _pair_force_fn():
    import jax

    from ..physics.energy import pair_energy

    def one(ri, ni, li, rj, nj, lj, params):
        e, (gi, gj) = jax.value_and_grad(pair_energy, argnums=(0, 3))(ri, ni, li, rj, nj, lj, params)
        return e, -gi, -gj

    return jax.jit(jax.vmap(one, in_axes=(0, 0, 0, 0, 0, 0, None)))


def pair_contact_forces(r, n, l, params, pairs) -> dict:
    """Contact force of each listed pair, by ``jax.grad`` of the Hertz pair energy (S6).

    F_i = −∂E_ij/∂r_i is the force on cell i from cell j (pN), F_j = −∂E_ij/∂r_j
    (= −F_i: the energy depends on r_i − r_j only).  vmapped over pairs; the pair
    count is padded to a power of two (with far-apart dummy pairs) so runs of
    different sizes reuse a few compiled shapes.  Computed in float64 when JAX's x64
    is enabled, else float32.

    Args:
      r, n, l: (M, 3), (M, 3), (M,) cell arrays (μm); params: `Params`;
      pairs: (2, P) int indices.
    Returns:
      dict: ``pairs`` (2, P), ``energy`` (P,) pN·μm, ``f_i`` (P, 3), ``f_j`` (P, 3) pN.
    """
    import jax
    import jax.numpy as jnp

    pairs = np.asarray(pairs, np.int64).reshape(2, -1)
    P = pairs.shape[1]
    dtype = np.float64 if jax.config.jax_enable_x64 else np.float32
    if P == 0:
        z = np.zeros((0, 3))
        return {"pairs": pairs, "energy": np.zeros(0), "f_i": z, "f_j": z}
    Ppad = max(256, 1 << int(math.ceil(math.log2(P))))
    r, n, l = np.asarray(r, float), np.asarray(n, float), np.asarray(l, float)
    i, j = pairs
    c = r.mean(axis=0)                       # centred: float32 keeps more digits of overlaps

    def pad(a, fill):
        out = np.empty((Ppad,) + a.shape[1:], dtype)
        out[:P] = a
        out[P:] = fill
        return out

    far = np.array([1e4, 0.0, 0.0])
    args = (pad(r[i] - c, 0.0), pad(n[i], np.array([1.0, 0, 0])), pad(l[i], 0.0),
            pad(r[j] - c, far), pad(n[j], np.array([1.0, 0, 0])), pad(l[j], 0.0))
    p = params.astype(jnp.dtype(dtype))
    e, fi, fj = _pair_force_fn()(*args, p)
    e, fi, fj = (np.asarray(x, float)[:P] for x in (e, fi, fj))
    return {"pairs": pairs, "energy": e, "f_i": fi, "f_j": fj}


def cell_contact_forces(frame: dict, params, pairs=None) -> dict:
    """Per-cell contact forces of one frame (Supplementary Figs. 5, 6, 10, 12).

    Args:
      frame: dict with r (M, 3), n (M, 3), l (M,) (μm).
      params: `Params` (R, E0 are used).
      pairs: optional (2, P) candidate pairs; default `contact_pairs` (KD-tree).
    Returns:
      dict:
        ``pairs`` (2, K) the pairs in contact (overlap > 0), ``f_pair`` (K, 3) force on
        the first cell of each pair (pN), ``f_pair_inplane`` (K,) |F_xy| (pN);
        ``f_net`` (M, 3) net contact force per cell (pN);
        ``f_inplane_sum`` (M,) Σ_j |F_ij,xy| (pN) — the "total contact force in the
        xy plane" of Supplementary Figs. 5, 6 (a sum of magnitudes: the vector sum
        nearly cancels for a cell squeezed from both sides);
        ``perimeter`` (M,) μm; ``pressure`` (M,) = f_inplane_sum / perimeter (pN/μm),
        the surface pressure p of Supplementary Figs. 10a and 12b.
    """
    r, n, l = frame_arrays(frame)
    R = float(params.R)
    M = len(l)
    if pairs is None:
        pairs = contact_pairs(r, l, R)
    pf = pair_contact_forces(r, n, l, params, pairs)
    touch = pf["energy"] > 0
    pr, fi, fj = pf["pairs"][:, touch], pf["f_i"][touch], pf["f_j"][touch]
    f_net = np.zeros((M, 3))
    np.add.at(f_net, pr[0], fi)
    np.add.at(f_net, pr[1], fj)
    mag_i = np.hypot(fi[:, 0], fi[:, 1])
    mag_j = np.hypot(fj[:, 0], fj[:, 1])
    f_sum = np.bincount(pr[0], mag_i, minlength=M) + np.bincount(pr[1], mag_j, minlength=M)
    per = footprint_perimeter(n, l, R)
    return {"pairs": pr, "f_pair": fi, "f_pair_inplane": mag_i, "f_net": f_net,
            "f_inplane_sum": f_sum, "perimeter": per, "pressure": f_sum / per}


def pressure_radius_distribution(radius, pressure, *, r_bins=20, p_bins=20, r_max=None,
                                 p_max=None) -> dict:
    """Joint distribution of surface pressure p and radial coordinate r
    (Supplementary Fig. 10a), with the mean ⟨p⟩(r).

    Args:
      radius: (M,) distances from the colony centre (μm); pressure: (M,) pN/μm
        (pool several frames by concatenating).
      r_bins, p_bins: bin counts; r_max, p_max: upper ends (default the maxima).
    Returns:
      dict: ``r_edges`` (Kr+1,) μm, ``p_edges`` (Kp+1,) pN/μm, ``fraction`` (Kr, Kp) cell
      fraction per bin (sums to 1), ``r`` (Kr,) bin centres, ``mean_p`` (Kr,) pN/μm
      (NaN in empty radial bins).
    """
    radius, pressure = np.asarray(radius, float), np.asarray(pressure, float)
    r_max = float(radius.max()) if r_max is None and len(radius) else (r_max or 1.0)
    p_max = float(pressure.max()) if p_max is None and len(pressure) else (p_max or 1.0)
    re = np.linspace(0.0, max(r_max, 1e-9) * (1 + 1e-9), r_bins + 1)
    pe = np.linspace(0.0, max(p_max, 1e-9) * (1 + 1e-9), p_bins + 1)
    H = np.histogram2d(radius, pressure, bins=(re, pe))[0]
    tot = H.sum()
    cnt = np.histogram(radius, bins=re)[0]
    sp = np.histogram(radius, bins=re, weights=pressure)[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p = np.where(cnt > 0, sp / np.maximum(cnt, 1), np.nan)
    return {"r_edges": re, "p_edges": pe, "fraction": H / tot if tot else H,
            "r": 0.5 * (re[1:] + re[:-1]), "mean_p": mean_p}


def force_chains(frame: dict, params, forces=None) -> dict:
    """Force chains (Supplementary Fig. 10b, Supplementary Video 3): one segment per
    contact, between the two cells' centres, weighted by the in-plane force.

    Args:
      frame: dict with r (M, 3) (μm) (and n, l when ``forces`` is None).
      params: `Params`, used only to compute the forces when ``forces`` is None.
      forces: a `cell_contact_forces` dict of this frame (default: computed).
    Returns dict: ``segments`` (K, 2, 2) xy of the two centres (μm), ``force`` (K,)
    in-plane magnitude |F_xy| (pN), ``pairs`` (2, K).
    """
    f = cell_contact_forces(frame, params) if forces is None else forces
    r = np.asarray(frame["r"], float)
    p = f["pairs"]
    seg = np.stack([r[p[0], :2], r[p[1], :2]], axis=1)
    return {"segments": seg, "force": f["f_pair_inplane"], "pairs": p}
