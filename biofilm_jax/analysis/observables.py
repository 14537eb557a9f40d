"""Observables of a run: the analyses behind the seed's figures (host-side numpy).

Every function takes plain numpy arrays (or a run file) and returns numpy arrays
or dicts of them; only the contact forces use JAX (``jax.grad`` of the library's
pair energy, S6).  Units: μm, pN, s (speeds are also given in μm/h, where said).

Conventions (the seed's, Supplementary Figs. 2, 10, 16):

* a cell is *surface-adhered* when its centre line touches the surface,
  r_z − (ℓ/2)|n_z| < R (the lowest point of the centre line is closer than R
  to z = 0), *detached* otherwise (same rule as `biofilm_jax.run.summarize_cells`);
* a cell is *vertical* when |n_z| > 0.5, *horizontal* otherwise (|n_z|, since
  n and −n are the same cell);
* the colony centre of a frame is the mean in-plane position of its surface cells;
* the edge radius R_B of a frame is the largest distance from the centre of any
  point of a surface cell's footprint (its projection on the surface, a stadium):
  max_i (max(|e_i± − c|) + R) with e_i± = r_i,xy ± (ℓ_i/2) n_i,xy;
* the footprint perimeter of a cell is 2ℓ|n_xy| + 2πR (μm); the *surface
  pressure* of a cell (Supplementary Figs. 10a, 12b) is the sum of the magnitudes
  of the in-plane contact forces on it, divided by that perimeter (pN/μm).

Per frame (Supplementary Fig. 2e–h, Fig. 1c,d, Supplementary Fig. 16b):
  `surface_cells`, `vertical_cells`, `frame_counts`, `pnz_histogram`,
  `radial_densities`, `edge_radius`, `core_radius`, `colony_centre`.
Over a run: `vertical_kymograph`, `onset_time`, `expansion_speed`.
Forces (Supplementary Figs. 10, 12, Supplementary Video 3):
  `contact_pairs`, `pair_contact_forces`, `cell_contact_forces`,
  `footprint_perimeter`, `pressure_radius_distribution`, `force_chains`.
Reorientation events (Supplementary Figs. 5, 6): `track_table`,
  `reorientation_events`, `check_frame_interval`.
Avalanches (Supplementary Figs. 8, 9): `pair_separations`,
  `null_pair_separations`, `joint_radial_distribution`, `facilitation_time`,
  `avalanches`, `null_avalanche_sizes`, `exponential_scale`, `avalanche_analysis`.
A whole run: `analyze_run` → `RunAnalysis` (its `.summary()` is the JSON of
``biofilm-jax analyze --json``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings

import numpy as np

__all__ = [
    "VERTICAL_NZ",
    "REORIENT_NZ",
    "ONSET_FRACTION",
    "MAX_EVENT_FRAME_INTERVAL",
    "N_NULL_COPIES",
    "FrameIntervalWarning",
    "surface_cells",
    "vertical_cells",
    "colony_centre",
    "frame_counts",
    "n_born",
    "pnz_histogram",
    "radial_densities",
    "edge_radius",
    "core_radius",
    "vertical_kymograph",
    "onset_time",
    "expansion_speed",
    "footprint_perimeter",
    "contact_pairs",
    "pair_contact_forces",
    "cell_contact_forces",
    "pressure_radius_distribution",
    "force_chains",
    "track_table",
    "reorientation_events",
    "check_frame_interval",
    "pair_separations",
    "null_pair_separations",
    "joint_radial_distribution",
    "facilitation_time",
    "avalanches",
    "null_avalanche_sizes",
    "exponential_scale",
    "avalanche_analysis",
    "RunAnalysis",
    "analyze_run",
    "params_from_config",
]

#: vertical cells: |n_z| above this (the seed's classification)
VERTICAL_NZ = 0.5
#: a reorientation event is the first time |n_z| exceeds this (Supplementary Fig. 5 text)
REORIENT_NZ = 0.25
#: verticalization onset: first frame with at least this fraction of surface cells vertical
ONSET_FRACTION = 0.05
#: largest frame interval (s) at which reorientation events are resolved (see
#: `check_frame_interval`; measured in docs/analysis.md)
MAX_EVENT_FRAME_INTERVAL = 30.0
#: randomly rotated copies in the null model (Supplementary Fig. 8 text)
N_NULL_COPIES = 10


class FrameIntervalWarning(UserWarning):
    """The run's frames are too far apart to resolve reorientation events."""


# --------------------------------------------------------------------------------------
# per frame: classification, counts, P(n_z), radial profiles, edge
# --------------------------------------------------------------------------------------
def _arrays(frame):
    r = np.asarray(frame["r"], dtype=float).reshape(-1, 3)
    n = np.asarray(frame["n"], dtype=float).reshape(-1, 3)
    l = np.asarray(frame["l"], dtype=float).reshape(-1)
    return r, n, l


def surface_cells(r, n, l, R) -> np.ndarray:
    """Surface-adhered cells: r_z − (ℓ/2)|n_z| < R.

    Args:
      r: (M, 3) centres (μm); n: (M, 3) unit orientations; l: (M,) cylinder lengths (μm);
      R: cell radius (μm).
    Returns:
      (M,) bool, True for cells whose centre line touches the surface.
    """
    r, n, l = np.asarray(r, float), np.asarray(n, float), np.asarray(l, float)
    return r[:, 2] - 0.5 * l * np.abs(n[:, 2]) < R


def vertical_cells(n) -> np.ndarray:
    """Vertical cells, |n_z| > 0.5 (Supplementary Figs. 10, 16). n: (M, 3) → (M,) bool."""
    return np.abs(np.asarray(n, float)[:, 2]) > VERTICAL_NZ


def colony_centre(r, mask=None) -> np.ndarray:
    """Colony centre (μm), shape (2,): mean in-plane position of the (masked) cells."""
    xy = np.asarray(r, float)[:, :2]
    if mask is not None:
        xy = xy[np.asarray(mask, bool)]
    return xy.mean(axis=0) if len(xy) else np.zeros(2)


def frame_counts(frame: dict, R: float) -> dict:
    """Counts of one frame (a `RunFile.frame` dict).

    Returns a dict: ``n_alive`` (cells in the frame), ``n_surface`` (surface-adhered),
    ``n_detached``, ``n_vertical`` (vertical surface cells), ``n_horizontal``
    (horizontal surface cells), ``vertical_fraction`` (n_vertical / n_surface, 0 when
    there are no surface cells).
    """
    r, n, l = _arrays(frame)
    s = surface_cells(r, n, l, R)
    v = vertical_cells(n) & s
    ns, nv = int(s.sum()), int(v.sum())
    return {"n_alive": len(l), "n_surface": ns, "n_detached": len(l) - ns,
            "n_vertical": nv, "n_horizontal": ns - nv,
            "vertical_fraction": nv / ns if ns else 0.0}


def n_born(n_founders: int, n_divisions) -> np.ndarray:
    """Cells ever born up to each frame: n_founders + 2 × n_divisions.

    Every division ends one cell (the mother) and gives two new ids (the daughters),
    so this counts every cell id that ever existed, founders included (mothers are
    counted once, as the daughters they were born as).  The live and removed cells
    satisfy n_alive + n_removed = n_founders + n_divisions; the difference
    n_born − (n_alive + n_removed) = n_divisions is the number of cells that ended
    by dividing.
    """
    return int(n_founders) + 2 * np.asarray(n_divisions, dtype=np.int64)


def pnz_histogram(n, mask=None, bins: int = 20):
    """P(n_z) of surface cells (Supplementary Fig. 2e–h): histogram of |n_z| on [0, 1].

    Args:
      n: (M, 3) orientations; mask: (M,) bool, the cells to count (surface cells).
      bins: number of equal bins on [0, 1].
    Returns:
      (density, counts, edges): density (bins,) normalised so that Σ density·Δ = 1
      (zeros if no cell), counts (bins,) int, edges (bins + 1,).
    """
    nz = np.abs(np.asarray(n, float)[:, 2])
    if mask is not None:
        nz = nz[np.asarray(mask, bool)]
    counts, edges = np.histogram(np.clip(nz, 0.0, 1.0), bins=bins, range=(0.0, 1.0))
    total = counts.sum()
    density = counts / (total * np.diff(edges)) if total else np.zeros(bins)
    return density, counts, edges


def radial_densities(r, n, l, R, *, centre=None, dr: float = 2.0, r_max=None,
                     surface_only: bool = True) -> dict:
    """Radial number densities ρ_h(r), ρ_v(r) about the colony centre (Fig. 1c,d).

    Cells are counted by the in-plane position of their centre in annuli
    [r_k, r_k + dr) and divided by the annulus area π(r_{k+1}² − r_k²).

    Args:
      r, n, l: frame arrays (M, 3), (M, 3), (M,); R: cell radius (μm).
      centre: (2,) colony centre (μm); default `colony_centre` of the surface cells.
      dr: bin width (μm). r_max: outer radius (μm); default the farthest counted cell.
      surface_only: count surface-adhered cells only (the seed's surface layer).
    Returns:
      dict with ``edges`` (K+1,) μm, ``r`` (K,) bin centres μm, ``rho_h``, ``rho_v``
      (K,) cells/μm², ``counts_h``, ``counts_v`` (K,), ``vertical_fraction`` (K,)
      (NaN in empty bins), ``centre`` (2,).
    """
    r, n, l = np.asarray(r, float), np.asarray(n, float), np.asarray(l, float)
    keep = surface_cells(r, n, l, R) if surface_only else np.ones(len(l), bool)
    c = colony_centre(r, keep) if centre is None else np.asarray(centre, float)
    rad = np.hypot(r[keep, 0] - c[0], r[keep, 1] - c[1])
    vert = vertical_cells(n[keep])
    if r_max is None:
        r_max = rad.max() + 1e-9 if len(rad) else dr
    nb = max(1, int(math.ceil(r_max / dr)))
    edges = dr * np.arange(nb + 1)
    ch = np.histogram(rad[~vert], bins=edges)[0]
    cv = np.histogram(rad[vert], bins=edges)[0]
    area = np.pi * (edges[1:] ** 2 - edges[:-1] ** 2)
    tot = ch + cv
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(tot > 0, cv / np.maximum(tot, 1), np.nan)
    return {"edges": edges, "r": 0.5 * (edges[1:] + edges[:-1]), "rho_h": ch / area,
            "rho_v": cv / area, "counts_h": ch, "counts_v": cv, "vertical_fraction": frac,
            "centre": c}


def edge_radius(r, n, l, R, *, centre=None, mask=None) -> float:
    """Edge radius R_B of a frame (μm): the farthest footprint point from the centre.

    R_B = max_i max(|e_i+ − c|, |e_i− − c|) + R, with the ends of the projected centre
    line e_i± = r_i,xy ± (ℓ_i/2) n_i,xy; exact for the stadium footprints.

    Args:
      r, n, l: frame arrays; R: cell radius (μm); centre: (2,) (default: the surface
      cells' centre); mask: cells to consider (default: surface cells).
    Returns:
      R_B in μm (0 for an empty frame).
    """
    r, n, l = np.asarray(r, float), np.asarray(n, float), np.asarray(l, float)
    m = surface_cells(r, n, l, R) if mask is None else np.asarray(mask, bool)
    if not m.any():
        return 0.0
    c = colony_centre(r, m) if centre is None else np.asarray(centre, float)
    xy, half = r[m, :2] - c, 0.5 * l[m, None] * n[m, :2]
    ends = np.maximum(np.linalg.norm(xy + half, axis=1), np.linalg.norm(xy - half, axis=1))
    return float(ends.max() + R)


def core_radius(r_mid, vertical_fraction, threshold: float = 0.5) -> float:
    """Radius of the vertical core (μm): where the radial vertical fraction falls below
    ``threshold``, scanning inwards from the edge.

    The outermost bin with fraction ≥ threshold is found; the crossing is linearly
    interpolated between its centre and the next non-empty bin outwards.  0 when no
    bin reaches the threshold.

    Args:
      r_mid: (K,) bin centres (μm); vertical_fraction: (K,) (NaN for empty bins).
    """
    r_mid = np.asarray(r_mid, float)
    f = np.asarray(vertical_fraction, float)
    ok = np.isfinite(f)
    r_mid, f = r_mid[ok], f[ok]
    above = np.nonzero(f >= threshold)[0]
    if not len(above):
        return 0.0
    k = above[-1]
    if k == len(f) - 1:
        return float(r_mid[k])
    f0, f1 = f[k], f[k + 1]
    return float(r_mid[k] + (f0 - threshold) / (f0 - f1) * (r_mid[k + 1] - r_mid[k]))


# --------------------------------------------------------------------------------------
# over a run: kymograph, onset, expansion speed
# --------------------------------------------------------------------------------------
def vertical_kymograph(frames, R, *, dr: float = 2.0, r_max=None, centres=None):
    """Vertical fraction of surface cells vs radius and time (Supplementary Fig. 16b).

    Args:
      frames: sequence of frame dicts (r, n, l, t).
      R: cell radius (μm); dr: radial bin (μm); r_max: outer radius (μm, default the
        largest cell distance over all frames).
      centres: optional (F, 2) centres; default each frame's surface-cell centre.
    Returns:
      (t, edges, frac): t (F,) s; edges (K+1,) μm; frac (F, K) vertical fraction
      (NaN in bins without surface cells).
    """
    frames = list(frames)
    if centres is None:
        centres = [None] * len(frames)
    if r_max is None:
        r_max = dr
        for fr, c in zip(frames, centres):
            r, n, l = _arrays(fr)
            s = surface_cells(r, n, l, R)
            if s.any():
                cc = colony_centre(r, s) if c is None else np.asarray(c)
                r_max = max(r_max, np.hypot(*(r[s, :2] - cc).T).max() + 1e-9)
    profiles = [radial_densities(*_arrays(fr), R, centre=c, dr=dr, r_max=r_max)
                for fr, c in zip(frames, centres)]
    t = np.array([fr["t"] for fr in frames], float)
    edges = profiles[0]["edges"] if profiles else dr * np.arange(2)
    frac = np.array([p["vertical_fraction"] for p in profiles]) if profiles else np.zeros((0, 1))
    return t, edges, frac


def onset_time(t, vertical_fraction, threshold: float = ONSET_FRACTION):
    """Verticalization onset (s): first frame time with vertical fraction ≥ threshold.

    Args:
      t: (F,) frame times (s); vertical_fraction: (F,) fraction of surface cells vertical.
    Returns:
      the time in s, or None if the fraction never reaches the threshold.
    """
    f = np.asarray(vertical_fraction, float)
    k = np.nonzero(f >= threshold)[0]
    return float(np.asarray(t, float)[k[0]]) if len(k) else None


def expansion_speed(t, radius, window=None) -> dict:
    """Expansion speed of the colony edge: least-squares line R_B = a + c·t.

    The seed's continuum picture (S43 and after): R_B grows exponentially while the
    whole colony grows, then linearly once growth is confined to an annulus of fixed
    width; the speed c is the late-phase slope.

    Args:
      t: (F,) frame times (s); radius: (F,) edge radius R_B (μm).
      window: (t0, t1) in s, the fit window; default the last half of the run,
        [t_end/2, t_end] with t_end = t[-1] (with at least 2 frames).
    Returns:
      dict: ``speed_um_per_h``, ``speed_um_per_s``, ``intercept_um``, ``stderr_um_per_h``
      (standard error of the slope), ``window_s`` [t0, t1], ``window_h``, ``n_frames``.
    """
    t, radius = np.asarray(t, float), np.asarray(radius, float)
    if window is None:
        window = (0.5 * t[-1], t[-1])
    t0, t1 = float(window[0]), float(window[1])
    m = (t >= t0 - 1e-9) & (t <= t1 + 1e-9) & np.isfinite(radius)
    if m.sum() < 2:
        m = np.zeros_like(m)
        m[-2:] = True
    tt, rr = t[m], radius[m]
    A = np.stack([np.ones_like(tt), tt], axis=1)
    coef, *_ = np.linalg.lstsq(A, rr, rcond=None)
    n = len(tt)
    if n > 2:
        res = rr - A @ coef
        s2 = res @ res / (n - 2)
        se = math.sqrt(s2 / np.sum((tt - tt.mean()) ** 2))
    else:
        se = float("nan")
    return {"speed_um_per_h": float(coef[1] * 3600.0), "speed_um_per_s": float(coef[1]),
            "intercept_um": float(coef[0]), "stderr_um_per_h": se * 3600.0,
            "window_s": [float(tt[0]), float(tt[-1])],
            "window_h": [float(tt[0]) / 3600.0, float(tt[-1]) / 3600.0], "n_frames": int(n)}


# --------------------------------------------------------------------------------------
# contact forces, surface pressure, force chains (JAX only here)
# --------------------------------------------------------------------------------------
def params_from_config(config: dict):
    """`Params` of a run's config (``RunFile.config``); missing keys take the seed's
    defaults for the run's mode (synthetic files may store only R)."""
    from ..params import Params, seed_defaults

    mode = config.get("mode", "quasi3d") if isinstance(config, dict) else "quasi3d"
    d = seed_defaults(mode if mode in ("quasi3d", "full3d") else "quasi3d")
    given = config.get("params", {}) if isinstance(config, dict) else {}
    for k in d:
        if k in given:
            d[k] = float(given[k])
    return Params(**d)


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
    r, n, l = _arrays(frame)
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

    Returns dict: ``segments`` (K, 2, 2) xy of the two centres (μm), ``force`` (K,)
    in-plane magnitude |F_xy| (pN), ``pairs`` (2, K).
    """
    f = cell_contact_forces(frame, params) if forces is None else forces
    r = np.asarray(frame["r"], float)
    p = f["pairs"]
    seg = np.stack([r[p[0], :2], r[p[1], :2]], axis=1)
    return {"segments": seg, "force": f["f_pair_inplane"], "pairs": p}


# --------------------------------------------------------------------------------------
# reorientation events (Supplementary Figs. 5, 6)
# --------------------------------------------------------------------------------------
def track_table(frames, params, *, forces: bool = True, progress: bool = False) -> dict:
    """All cells of all frames as one table (rows = (frame, cell)), for tracking by id.

    Args:
      frames: sequence of frame dicts (r, n, l, id, t).
      params: `Params`; forces: compute the contact forces (else F and p are NaN).
    Returns:
      dict of (rows,) arrays: ``k`` frame index, ``t`` (s), ``id``, ``nz`` (|n_z|),
      ``r`` (rows, 3) μm, ``l`` μm, ``surface`` bool, ``F`` Σ|F_xy| pN, ``p`` pN/μm;
      and ``times`` (F,) s.
    """
    R = float(params.R)
    cols = {k: [] for k in ("k", "t", "id", "nz", "r", "l", "surface", "F", "p")}
    times = []
    it = frames
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(frames, desc="forces", unit="frame")
    for k, fr in enumerate(it):
        r, n, l = _arrays(fr)
        M = len(l)
        times.append(float(fr["t"]))
        if forces and M:
            cf = cell_contact_forces(fr, params)
            F, p = cf["f_inplane_sum"], cf["pressure"]
        else:
            F = p = np.full(M, np.nan)
        cols["k"].append(np.full(M, k))
        cols["t"].append(np.full(M, float(fr["t"])))
        cols["id"].append(np.asarray(fr.get("id", np.arange(M)), np.int64))
        cols["nz"].append(np.abs(n[:, 2]))
        cols["r"].append(r)
        cols["l"].append(l)
        cols["surface"].append(surface_cells(r, n, l, R))
        cols["F"].append(F)
        cols["p"].append(p)
    out = {}
    for key, v in cols.items():
        out[key] = np.concatenate(v) if v else np.zeros((0, 3) if key == "r" else 0)
    out["times"] = np.asarray(times)
    return out


def check_frame_interval(times, max_interval: float = MAX_EVENT_FRAME_INTERVAL, *, warn=True):
    """Warn (`FrameIntervalWarning`) when frames are too far apart for reorientation
    events.

    t_r is the frame of the force peak before |n_z| first exceeds 0.25; the force
    builds up over minutes and collapses within about a minute once the cell tips
    (Supplementary Fig. 5), and the facilitation time t_f of the avalanches is a few
    minutes (Supplementary Fig. 8).  Frames must resolve both: the interval must be
    ≤ ``max_interval`` (default 30 s).  Measured (docs/analysis.md) by subsampling a
    run with 10-s frames: at 30 s, 89 % of the events are found, t_r within 20 s and
    p_r within 4 % for 90 % of them, and t_f is unchanged; at 60 s only 71 % of the
    events are found (cells that tip within a frame of their birth are missed) and t_f
    comes out 50 % longer; at 5 min, 29 % and 3×.

    Returns:
      the warning message, or None if the largest interval is fine.
    """
    dt = np.diff(np.asarray(times, float))
    if not len(dt):
        return None
    worst = float(dt.max())
    if worst <= max_interval * (1 + 1e-9):
        return None
    msg = (f"frame interval {worst:g} s is coarser than {max_interval:g} s: reorientation "
           f"times t_r, pressures p_r and the avalanche analysis are resolved only to one "
           f"frame; rerun with e.g. --set run.frame_interval_min={max_interval / 60:g}")
    if warn:
        warnings.warn(msg, FrameIntervalWarning, stacklevel=2)
    return msg


def reorientation_events(table: dict, nz_threshold: float = REORIENT_NZ) -> dict:
    """Reorientation events: per cell, the force peak before |n_z| first exceeds 0.25.

    For each cell id that is seen with |n_z| ≤ threshold and later with |n_z| >
    threshold, t_r is the frame time of the largest Σ_j|F_ij,xy| among its frames
    before the first crossing (Supplementary Fig. 5: "the time of the peak force prior
    to the cell exceeding ... n_z > 0.25"); cells first seen above the threshold (born
    vertical) give no event.  Vectorised over the table (sorted by id, frame; group
    reductions with ``ufunc.reduceat``).  Ties take the earliest frame.

    Args:
      table: from `track_table` (needs k, t, id, nz, r, l, F, p).
    Returns:
      dict of (E,) arrays, sorted by t_r: ``id``, ``t_r`` (s), ``k_r`` frame index,
      ``r`` (E, 3) position at t_r (μm), ``l`` length at t_r (μm), ``F_r`` Σ|F_xy| at
      t_r (pN), ``p_r`` surface pressure at t_r (pN/μm, Supplementary Fig. 6),
      ``t_cross`` first frame time with |n_z| > threshold (s).
    """
    names = ("id", "t_r", "k_r", "r", "l", "F_r", "p_r", "t_cross")
    ids = np.asarray(table["id"])
    if not len(ids):
        return {k: np.zeros((0, 3) if k == "r" else 0) for k in names}
    order = np.lexsort((table["k"], ids))
    sid = ids[order]
    nz = np.asarray(table["nz"])[order]
    F = np.asarray(table["F"], float)[order]
    F = np.where(np.isfinite(F), F, -np.inf)
    start = np.r_[0, np.nonzero(np.diff(sid))[0] + 1]
    grp = np.repeat(np.arange(len(start)), np.diff(np.r_[start, len(sid)]))
    rows = np.arange(len(sid))
    big = len(sid) + 1
    first_above = np.minimum.reduceat(np.where(nz > nz_threshold, rows, big), start)
    has = (first_above < big) & (first_above > start)          # crossed, after a frame below
    before = rows < first_above[grp]
    Fm = np.where(before, F, -np.inf)
    fmax = np.maximum.reduceat(Fm, start)
    at_peak = before & (Fm == fmax[grp])
    peak = np.minimum.reduceat(np.where(at_peak, rows, big), start)
    g = np.nonzero(has & (peak < big))[0]
    pk, fa = order[peak[g]], order[first_above[g]]
    t = np.asarray(table["t"], float)
    ev = {"id": ids[pk], "t_r": t[pk], "k_r": np.asarray(table["k"])[pk],
          "r": np.asarray(table["r"], float)[pk], "l": np.asarray(table["l"], float)[pk],
          "F_r": np.asarray(table["F"], float)[pk], "p_r": np.asarray(table["p"], float)[pk],
          "t_cross": t[fa]}
    s = np.argsort(ev["t_r"], kind="stable")
    return {k: v[s] for k, v in ev.items()}


# --------------------------------------------------------------------------------------
# avalanches (Supplementary Figs. 8, 9)
# --------------------------------------------------------------------------------------
def _rotate(xy, centre, angle):
    c, s = np.cos(angle), np.sin(angle)
    d = np.asarray(xy, float) - centre
    x = c * d[..., 0] - s * d[..., 1]
    y = s * d[..., 0] + c * d[..., 1]
    return np.stack([x, y], axis=-1) + centre


def pair_separations(xy, t):
    """In-plane distances Δr_ij = |r_i − r_j| (μm) and Δt_ij = |t_i − t_j| (s) of all
    event pairs i < j.  xy: (E, 2), t: (E,) → two (E(E−1)/2,) arrays."""
    from scipy.spatial.distance import pdist

    xy, t = np.asarray(xy, float)[:, :2], np.asarray(t, float)
    if len(t) < 2:
        return np.zeros(0), np.zeros(0)
    return pdist(xy), pdist(t[:, None])


def null_pair_separations(xy, t, centre, *, n_copies: int = N_NULL_COPIES, seed: int = 0):
    """Null model of Supplementary Fig. 8c,d: separations between the events and those
    of ``n_copies`` copies of the same colony rotated by random angles about its centre.

    Pairs (i, copy of j) with i ≠ j, for every copy (the same event with itself is
    left out, as in the observed pairs).  The rotation keeps each event's radius and
    time, so the null model keeps the radial structure and the growth of the annulus
    but not the angular correlations.

    Returns:
      (dr, dt): (n_copies·E(E−1),) arrays of μm and s.
    """
    from scipy.spatial.distance import cdist

    xy, t = np.asarray(xy, float)[:, :2], np.asarray(t, float)
    E = len(t)
    rng = np.random.default_rng(seed)
    off = ~np.eye(E, dtype=bool)
    dts = np.abs(t[:, None] - t[None, :])[off]
    drs, dtl = [], []
    for ang in rng.uniform(0.0, 2.0 * np.pi, n_copies):
        drs.append(cdist(xy, _rotate(xy, np.asarray(centre, float), ang))[off])
        dtl.append(dts)
    if not drs:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(drs), np.concatenate(dtl)


def joint_radial_distribution(dr, dt, r_edges, t_edges) -> np.ndarray:
    """P(Δr, Δt)/Δr (Supplementary Fig. 8): the normalised joint histogram of pair
    separations divided by the bin's Δr (centre).

    P is a probability density: counts / (number of pairs · bin area), in 1/(μm·s);
    dividing by Δr (μm) gives 1/(μm²·s), comparable between the data and the null model.

    Args:
      dr (P,) μm, dt (P,) s; r_edges (Kr+1,), t_edges (Kt+1,).
    Returns:
      (Kr, Kt) array.
    """
    r_edges, t_edges = np.asarray(r_edges, float), np.asarray(t_edges, float)
    H = np.histogram2d(np.asarray(dr), np.asarray(dt), bins=(r_edges, t_edges))[0]
    n = max(len(dr), 1)
    area = np.diff(r_edges)[:, None] * np.diff(t_edges)[None, :]
    rmid = 0.5 * (r_edges[1:] + r_edges[:-1])
    return H / (n * area) / rmid[:, None]


def facilitation_time(dr, dt, dr_null, dt_null, l_f, *, resolution: float = 0.0,
                      t_window: float = 3600.0) -> float:
    """Facilitation time t_f (s): the extent in Δt of the correlation peak of
    P(Δr, Δt)/Δr (Supplementary Figs. 8, 9 text), measured against the null model.

    For the pairs closer than ℓ_f, the cumulative excess over the null model (rescaled
    to the same number of pairs),

        C(T) = #{obs: Δt ≤ T} − w · #{null: Δt ≤ T},   w = pairs_obs / pairs_null,

    grows while the events are more correlated than the null model and levels off (or
    falls: after a burst, a region has fewer events than chance) once the peak has
    decayed.  t_f is the first lag T* at which C reaches (1 − 1/e) of its maximum —
    for an excess ∝ exp(−Δt/τ) that is τ, the decay time — plus half the time
    resolution (the frame interval), so that "Δt < t_f" includes the lag T* itself.
    Lags are the observed Δt values below ``t_window``.  No Δt bins: in the runs here
    the excess sits mostly at Δt = 0 (neighbours whose mutual force peaks in the same
    frame), and a binned decay gives about one bin, whatever the bin.

    Args:
      dr, dt: observed pair separations (μm, s); dr_null, dt_null: the null model's;
      l_f: the spatial cutoff, the division length (μm);
      resolution: the frame interval (s); t_window: largest lag considered (s).
    Returns:
      t_f in s; NaN when no lag has a positive cumulative excess.
    """
    dr, dt = np.asarray(dr, float), np.asarray(dt, float)
    drn, dtn = np.asarray(dr_null, float), np.asarray(dt_null, float)
    if not len(dr) or not len(drn):
        return float("nan")
    w = len(dr) / len(drn)
    o = np.sort(dt[(dr < l_f) & (dt < t_window)])
    nn = np.sort(dtn[(drn < l_f) & (dtn < t_window)])
    if not len(o):
        return float("nan")
    lags = np.unique(o)
    eps = 1e-6 * max(resolution, 1.0)
    C = np.searchsorted(o, lags + eps, side="right") - w * np.searchsorted(nn, lags + eps, side="right")
    cmax = C.max()
    if cmax <= 0:
        return float("nan")
    k = int(np.argmax(C >= (1.0 - 1.0 / math.e) * cmax))
    return float(lags[k] + 0.5 * resolution)


def avalanches(xy, t, l_f: float, t_f: float):
    """Cell avalanches (Supplementary Fig. 9): connected components of the graph that
    links events i, j with Δr_ij < ℓ_f and Δt_ij < t_f.

    Candidate links come from a KD-tree on (x, y, t·ℓ_f/t_f) with radius √2·ℓ_f (a
    superset of the cylinder Δr < ℓ_f, Δt < t_f), then filtered exactly;
    components by scipy.sparse.csgraph.

    Args:
      xy: (E, 2) event positions (μm); t: (E,) event times (s); l_f (μm), t_f (s).
    Returns:
      (labels, sizes): labels (E,) component of each event, sizes (C,) events per
      avalanche (one entry per avalanche, isolated events are avalanches of size 1).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    xy, t = np.asarray(xy, float)[:, :2], np.asarray(t, float)
    E = len(t)
    if E == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if not (t_f > 0 and l_f > 0):
        return np.arange(E), np.ones(E, np.int64)
    pts = np.column_stack([xy, t * (l_f / t_f)])
    p = cKDTree(pts).query_pairs(math.sqrt(2.0) * l_f, output_type="ndarray")
    if len(p):
        i, j = p[:, 0], p[:, 1]
        ok = (np.hypot(*(xy[i] - xy[j]).T) < l_f) & (np.abs(t[i] - t[j]) < t_f)
        i, j = i[ok], j[ok]
    else:
        i = j = np.zeros(0, np.int64)
    g = coo_matrix((np.ones(len(i)), (i, j)), shape=(E, E))
    _, labels = connected_components(g, directed=False)
    return labels, np.bincount(labels)


def null_avalanche_sizes(xy, t, centre, l_f, t_f, *, n_copies: int = N_NULL_COPIES,
                         seed: int = 0) -> np.ndarray:
    """Avalanche sizes of the null model (Supplementary Fig. 9, black points).

    Rotating a whole copy rigidly would leave its avalanches unchanged, so here each
    event's angular position about the centre is randomised independently (the
    caption of Supplementary Fig. 8: "randomizing the angular positions of cells
    within the biofilm"), keeping its radius and time; ``n_copies`` realisations,
    pooled.

    Returns:
      (C,) sizes of all avalanches of all realisations.
    """
    xy, t = np.asarray(xy, float)[:, :2], np.asarray(t, float)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_copies):
        ang = rng.uniform(0.0, 2.0 * np.pi, len(t))
        out.append(avalanches(_rotate(xy, np.asarray(centre, float), ang), t, l_f, t_f)[1])
    return np.concatenate(out) if out else np.zeros(0, np.int64)


def exponential_scale(sizes) -> float:
    """Exponential scale N0 of an avalanche size distribution P(N) ∝ exp(−N/N0), N ≥ 1
    (the grey lines of Supplementary Fig. 9): the maximum-likelihood estimate for this
    geometric law, N0 = −1 / ln(1 − 1/⟨N⟩).  0 when every avalanche has size 1; NaN
    for no avalanches."""
    s = np.asarray(sizes, float)
    if not len(s):
        return float("nan")
    m = s.mean()
    if m <= 1.0:
        return 0.0
    return float(-1.0 / math.log(1.0 - 1.0 / m))


def avalanche_analysis(events: dict, centre, l_f: float, *, t_f=None, dr_bin: float = None,
                       dt_bin: float = None, r_max: float = None, t_max: float = None,
                       resolution: float = 0.0, n_copies: int = N_NULL_COPIES, seed: int = 0) -> dict:
    """Supplementary Figs. 8–9 for a set of reorientation events.

    Args:
      events: from `reorientation_events` (uses ``r`` and ``t_r``).
      centre: (2,) colony centre (μm), the rotation axis of the null model.
      l_f: spatial link cutoff, the division length ℓ_div (μm).
      t_f: temporal cutoff (s); default measured by `facilitation_time`; when that is
        NaN (no excess correlation), one Δt bin is used and ``t_f_measured`` is False.
      resolution: time resolution of the events (s), the frame interval (default 0:
        continuous times).
      dr_bin, dt_bin: bins of the joint distribution (default ℓ_f/2 and the smallest
        spacing of the events' distinct times — the frame interval —, at least 10 s);
        r_max, t_max: extents (default 8 ℓ_f and 40 Δt bins, at least 2 h).
    Returns:
      dict: ``r_edges``, ``t_edges``, ``P`` and ``P_null`` (Kr, Kt) P(Δr,Δt)/Δr,
      ``t_f`` (s), ``t_f_measured`` bool, ``l_f``, ``sizes`` (C,), ``null_sizes``,
      ``mean_size``, ``null_mean_size``, ``scale`` and ``null_scale`` (N0),
      ``labels`` (E,), ``n_events``.
    """
    xy = np.asarray(events["r"], float)[:, :2]
    t = np.asarray(events["t_r"], float)
    E = len(t)
    if dt_bin is None:
        ut = np.unique(t)
        dt_bin = max(10.0, float(np.min(np.diff(ut)))) if len(ut) > 1 else 60.0
    dr_bin = 0.5 * l_f if dr_bin is None else dr_bin
    r_max = 8.0 * l_f if r_max is None else r_max
    t_max = max(40 * dt_bin, 7200.0) if t_max is None else t_max
    r_edges = np.arange(0.0, r_max + 0.5 * dr_bin, dr_bin)
    t_edges = np.arange(0.0, t_max + 0.5 * dt_bin, dt_bin)
    dr, dt = pair_separations(xy, t)
    drn, dtn = null_pair_separations(xy, t, centre, n_copies=n_copies, seed=seed)
    P = joint_radial_distribution(dr, dt, r_edges, t_edges)
    Pn = joint_radial_distribution(drn, dtn, r_edges, t_edges)
    measured = t_f is None
    if t_f is None:
        t_f = facilitation_time(dr, dt, drn, dtn, l_f, resolution=resolution)
        if not np.isfinite(t_f):
            t_f, measured = float(dt_bin), False
    labels, sizes = avalanches(xy, t, l_f, t_f)
    nsz = null_avalanche_sizes(xy, t, centre, l_f, t_f, n_copies=n_copies, seed=seed + 1)
    return {"r_edges": r_edges, "t_edges": t_edges, "P": P, "P_null": Pn,
            "t_f": float(t_f), "t_f_measured": bool(measured), "l_f": float(l_f),
            "sizes": sizes, "null_sizes": nsz, "labels": labels, "n_events": E,
            "mean_size": float(sizes.mean()) if len(sizes) else float("nan"),
            "null_mean_size": float(nsz.mean()) if len(nsz) else float("nan"),
            "scale": exponential_scale(sizes), "null_scale": exponential_scale(nsz)}


# --------------------------------------------------------------------------------------
# a whole run
# --------------------------------------------------------------------------------------
@dataclasses.dataclass
class RunAnalysis:
    """Everything `analyze_run` computes for one run (numpy arrays; μm, pN, s).

    Attributes:
      path, config, R (μm), l_div (μm), n_founders.
      t (F,) s; n_alive, n_removed, n_divisions, n_born, n_surface, n_vertical (F,);
      vertical_fraction (F,) of surface cells; radius (F,) edge R_B (μm);
      core (F,) vertical-core radius (μm); centres (F, 2) μm.
      t_onset (s or None); speed: `expansion_speed` dict.
      pnz: (density, counts, edges) of the final frame; radial: `radial_densities`
      of the final frame; kymograph: (t, edges, frac).
      final_forces: `cell_contact_forces` of the final frame (or None).
      table: `track_table`; events: `reorientation_events`; aval: `avalanche_analysis`
      (None without events); frame_warning: message or None; frame_interval (s).
    """

    path: str
    config: dict
    R: float
    l_div: float
    n_founders: int
    t: np.ndarray
    n_alive: np.ndarray
    n_removed: np.ndarray
    n_divisions: np.ndarray
    n_born: np.ndarray
    n_surface: np.ndarray
    n_vertical: np.ndarray
    vertical_fraction: np.ndarray
    radius: np.ndarray
    core: np.ndarray
    centres: np.ndarray
    t_onset: float | None
    speed: dict
    pnz: tuple
    radial: dict
    kymograph: tuple
    final_frame: dict
    final_forces: dict | None
    table: dict
    events: dict
    aval: dict | None
    frame_interval: float
    frame_warning: str | None

    def summary(self) -> dict:
        """The JSON summary of ``biofilm-jax analyze --json`` (plain Python types)."""
        def lst(a, f=float):
            return [f(x) for x in np.asarray(a).tolist()]

        density, counts, edges = self.pnz
        ev = self.events
        out = {
            "path": self.path,
            "units": {"length": "um", "time": "s", "force": "pN", "pressure": "pN/um",
                      "expansion_speed": "um/h"},
            "t": lst(self.t),
            "n_alive": lst(self.n_alive, int),
            "n_removed": lst(self.n_removed, int),
            "n_divisions": lst(self.n_divisions, int),
            "n_born": lst(self.n_born, int),
            "n_surface": lst(self.n_surface, int),
            "n_vertical": lst(self.n_vertical, int),
            "vertical_fraction": lst(self.vertical_fraction),
            "t_onset": self.t_onset,
            "radius": lst(self.radius),
            "core_radius": lst(self.core),
            "expansion_speed": self.speed,
            "pnz_hist": {"edges": lst(edges), "counts": lst(counts, int), "density": lst(density),
                         "t": float(self.t[-1])},
            "frame_interval_s": self.frame_interval,
            "frame_interval_ok": self.frame_warning is None,
            "n_reorientation_events": int(len(ev["t_r"])),
            "mean_reorientation_pressure": (float(np.nanmean(ev["p_r"])) if len(ev["p_r"])
                                            and np.isfinite(ev["p_r"]).any() else None),
            "warnings": [self.frame_warning] if self.frame_warning else [],
        }
        if self.final_forces is not None:
            p = self.final_forces["pressure"]
            out["mean_surface_pressure_final"] = float(p.mean()) if len(p) else None
        if self.aval is not None and self.aval["n_events"]:
            a = self.aval
            out.update(mean_avalanche_size=a["mean_size"], null_mean_avalanche_size=a["null_mean_size"],
                       avalanche_scale=a["scale"], null_avalanche_scale=a["null_scale"],
                       n_avalanches=int(len(a["sizes"])), t_f_s=a["t_f"],
                       t_f_measured=a["t_f_measured"], l_f_um=a["l_f"])
        return _finite_or_none(out)


def _finite_or_none(x):
    if isinstance(x, dict):
        return {k: _finite_or_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite_or_none(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def analyze_run(path, *, forces: bool = True, fit_window=None, dr: float = 2.0,
                t_f=None, seed: int = 0, stride: int = 1, progress: bool = False,
                warn: bool = True) -> RunAnalysis:
    """All observables of a run file (the analyses of ``biofilm-jax analyze``).

    Args:
      path: run file (`biofilm_jax.io.RunFile`).
      forces: compute contact forces every frame (needed for pressures, reorientation
        events and avalanches; JAX, ~0.1 s per 1,000-cell frame on a CPU).
      fit_window: (t0, t1) s of the expansion-speed fit (default the last half).
      dr: radial bin (μm) of densities and the kymograph.
      t_f: avalanche time cutoff (s); default measured (`facilitation_time`).
      seed: random seed of the null models.
      stride: use every ``stride``-th frame only (and the last), e.g. to see what a
        coarser frame interval would give.
      warn: emit `FrameIntervalWarning` for coarse frames.
    Returns:
      `RunAnalysis`.
    """
    from ..io import RunFile

    rf = RunFile(path)
    if rf.n_frames == 0:
        raise ValueError(f"{path}: has no frames")
    params = params_from_config(rf.config)
    R, l_div = float(params.R), float(params.l_div)
    n_founders = int(rf.config.get("init", {}).get("n_cells", 1)) if isinstance(rf.config, dict) else 1
    ks = np.arange(0, rf.n_frames, max(1, int(stride)))
    if ks[-1] != rf.n_frames - 1:
        ks = np.r_[ks, rf.n_frames - 1]
    frames = [rf.frame(int(k)) for k in ks]
    t = np.asarray(rf.times, float)[ks]
    counts = [frame_counts(fr, R) for fr in frames]
    n_surface = np.array([c["n_surface"] for c in counts])
    n_vertical = np.array([c["n_vertical"] for c in counts])
    vf = np.array([c["vertical_fraction"] for c in counts])
    centres, radius, core = [], [], []
    for fr in frames:
        r, n, l = _arrays(fr)
        s = surface_cells(r, n, l, R)
        c = colony_centre(r, s)
        centres.append(c)
        radius.append(edge_radius(r, n, l, R, centre=c, mask=s))
        rd = radial_densities(r, n, l, R, centre=c, dr=dr)
        core.append(core_radius(rd["r"], rd["vertical_fraction"]))
    centres = np.array(centres)
    radius = np.array(radius)
    kymo = vertical_kymograph(frames, R, dr=dr, centres=centres)
    fin = frames[-1]
    rfin, nfin, lfin = _arrays(fin)
    sfin = surface_cells(rfin, nfin, lfin, R)
    pnz = pnz_histogram(nfin, sfin)
    radial = radial_densities(rfin, nfin, lfin, R, centre=centres[-1], dr=dr)
    table = track_table(frames, params, forces=forces, progress=progress)
    final_forces = cell_contact_forces(fin, params) if forces and len(lfin) else None
    frame_interval = float(np.median(np.diff(t))) if len(t) > 1 else float("nan")
    msg = check_frame_interval(t, warn=warn) if forces else None
    events = reorientation_events(table)
    aval = None
    if forces and len(events["t_r"]):
        aval = avalanche_analysis(events, centres[-1], l_div, t_f=t_f, seed=seed,
                                  dt_bin=max(10.0, frame_interval), resolution=frame_interval)
    return RunAnalysis(
        path=str(path), config=rf.config, R=R, l_div=l_div, n_founders=n_founders, t=t,
        n_alive=np.asarray(rf.counts)[ks], n_removed=np.asarray(rf.n_removed)[ks],
        n_divisions=np.asarray(rf.n_divisions)[ks],
        n_born=n_born(n_founders, np.asarray(rf.n_divisions)[ks]),
        n_surface=n_surface, n_vertical=n_vertical, vertical_fraction=vf, radius=radius,
        core=np.array(core), centres=centres, t_onset=onset_time(t, vf),
        speed=expansion_speed(t, radius, fit_window), pnz=pnz, radial=radial, kymograph=kymo,
        final_frame=fin, final_forces=final_forces, table=table, events=events, aval=aval,
        frame_interval=frame_interval, frame_warning=msg)
