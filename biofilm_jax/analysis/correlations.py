"""Correlations of reorientation events and their avalanches (Supplementary Figs. 8, 9):
pair separations (Δr, Δt), their joint radial distribution P(Δr, Δt)/Δr against the
null model of randomly rotated copies, the facilitation time t_f, and the connected
components of events closer than ℓ_f and t_f with their size distribution (the
avalanches).  Host-side numpy/scipy.

Units: μm, s.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "N_NULL_COPIES",
    "pair_separations",
    "null_pair_separations",
    "joint_radial_distribution",
    "facilitation_time",
    "avalanches",
    "null_avalanche_sizes",
    "exponential_scale",
    "avalanche_analysis",
]

#: randomly rotated copies in the null model (Supplementary Fig. 8 text)
N_NULL_COPIES = 10


def _rotate(xy, centre, angle):
    """In-plane positions rotated by ``angle`` (rad) about ``centre``: the null model's
    move.  xy: (..., 2) μm; centre: (2,) μm; angle: scalar or broadcastable to xy[..., 0]
    → (..., 2) μm."""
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
                       resolution: float = 0.0, n_copies: int = N_NULL_COPIES, seed: int = 0,
                       time_scale: float = 1.0) -> dict:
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
      time_scale: the run's time unit per second of the seed's time scales above
        (10 s, 60 s, 2 h, the 1-h lag window of `facilitation_time`): 1 for runs in s;
        a code-units run passes its doubling time over the seed's (35 min).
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
        dt_bin = max(10.0 * time_scale, float(np.min(np.diff(ut)))) if len(ut) > 1 else 60.0 * time_scale
    dr_bin = 0.5 * l_f if dr_bin is None else dr_bin
    r_max = 8.0 * l_f if r_max is None else r_max
    t_max = max(40 * dt_bin, 7200.0 * time_scale) if t_max is None else t_max
    r_edges = np.arange(0.0, r_max + 0.5 * dr_bin, dr_bin)
    t_edges = np.arange(0.0, t_max + 0.5 * dt_bin, dt_bin)
    dr, dt = pair_separations(xy, t)
    drn, dtn = null_pair_separations(xy, t, centre, n_copies=n_copies, seed=seed)
    P = joint_radial_distribution(dr, dt, r_edges, t_edges)
    Pn = joint_radial_distribution(drn, dtn, r_edges, t_edges)
    measured = t_f is None
    if t_f is None:
        t_f = facilitation_time(dr, dt, drn, dtn, l_f, resolution=resolution, t_window=3600.0 * time_scale)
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
