"""Per-frame observables and their time series (host-side numpy): surface and vertical
cells, counts, P(n_z), radial densities, edge and core radius, the vertical-fraction
kymograph, the onset time and the expansion speed.

Units: μm, s (speeds also in μm/h, where said).  Conventions (the seed's,
Supplementary Figs. 2, 10, 16):

* a cell is *surface-adhered* when its centre line touches the surface,
  r_z − (ℓ/2)|n_z| < R (`biofilm_jax.physics.surface.touches_surface`, the one
  surface-contact rule, also the quasi-3D removal test); *detached* otherwise;
* a cell is *vertical* when |n_z| > 0.5 (`biofilm_jax.physics.surface.is_vertical`,
  ``VERTICAL_NZ``), *horizontal* otherwise (|n_z|: n and −n are the same cell);
* the colony centre of a frame is the mean in-plane position of its surface cells;
* the edge radius R_B of a frame is the largest distance from the centre of any
  point of a surface cell's footprint (its projection on the surface, a stadium):
  max_i (max(|e_i± − c|) + R) with e_i± = r_i,xy ± (ℓ_i/2) n_i,xy.

Per frame (Supplementary Fig. 2e–h, Fig. 1c,d, Supplementary Fig. 16b):
  `surface_cells`, `vertical_cells`, `frame_counts`, `pnz_histogram`,
  `radial_densities`, `edge_radius`, `core_radius`, `colony_centre`.
Over a run: `vertical_kymograph`, `onset_time`, `expansion_speed`.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from ..physics.surface import VERTICAL_NZ, is_vertical, touches_surface

__all__ = [
    "VERTICAL_NZ",
    "ONSET_FRACTION",
    "frame_arrays",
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
]

#: verticalization onset: first frame with at least this fraction of surface cells vertical
ONSET_FRACTION = 0.05


# --------------------------------------------------------------------------------------
# per frame: classification, counts, P(n_z), radial profiles, edge
# --------------------------------------------------------------------------------------
def frame_arrays(frame):
    """The cell arrays of a frame dict (a `RunFile.frame`): r (M, 3) centres (μm),
    n (M, 3) unit orientations, l (M,) cylinder lengths (μm), as float64 numpy.

    Raises `ConfigError` when their lengths disagree.
    """
    r = np.asarray(frame["r"], dtype=float).reshape(-1, 3)
    n = np.asarray(frame["n"], dtype=float).reshape(-1, 3)
    l = np.asarray(frame["l"], dtype=float).reshape(-1)
    if not (len(r) == len(n) == len(l)):
        raise ConfigError(f"frame arrays disagree: r {r.shape}, n {n.shape}, l {l.shape}")
    return r, n, l


def surface_cells(r, n, l, R) -> np.ndarray:
    """Surface-adhered cells: r_z − (ℓ/2)|n_z| < R, i.e. δ > 0 at the lower end (S7).

    Args:
      r: (M, 3) centres (μm); n: (M, 3) unit orientations; l: (M,) cylinder lengths (μm);
      R: cell radius (μm).
    Returns:
      (M,) bool, True for cells whose centre line touches the surface.
    """
    r, n, l = np.asarray(r, float), np.asarray(n, float), np.asarray(l, float)
    return np.asarray(touches_surface(r, n, l, R))


def vertical_cells(n) -> np.ndarray:
    """Vertical cells, |n_z| > 0.5 (Supplementary Figs. 10, 16). n: (M, 3) → (M,) bool."""
    return np.asarray(is_vertical(np.asarray(n, float)))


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
    r, n, l = frame_arrays(frame)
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
            r, n, l = frame_arrays(fr)
            s = surface_cells(r, n, l, R)
            if s.any():
                cc = colony_centre(r, s) if c is None else np.asarray(c)
                r_max = max(r_max, np.hypot(*(r[s, :2] - cc).T).max() + 1e-9)
    profiles = [radial_densities(*frame_arrays(fr), R, centre=c, dr=dr, r_max=r_max)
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
