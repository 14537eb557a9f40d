r"""The continuum model's parameters measured from an agent-based run (the seed's
"Choice of parameters for the continuum model", Supplementary Figs. 12–13), and the
continuum model run with them.

Units: μm, pN, s (rates also in 1/h, speeds in μm/h where said).  Densities are the
continuum model's (`biofilm_jax.models.continuum`): *footprint fractions*, the area of
the surface covered by cell footprints (projections of the cells on the surface,
stadia of area a = 2Rℓ|n_xy| + πR²) per area of surface, as in Supplementary
Fig. 13a ("total footprint of cells … divided by the surface area").  So

    ρ̃ = ρ_h + ξ ρ_v  = (footprint of all surface cells)/area,
    ρ_h              = (footprint of horizontal cells)/area,
    ρ_v              = (number of vertical cells)·ā_h/area  (vertical cells counted in
                       horizontal footprints, so that ξρ_v is their footprint fraction),
    ξ                = ā_v/ā_h, mean vertical over mean horizontal footprint.

What is measured and how (each estimator is a plain function of arrays, tested on
synthetic data with a known answer in tests/analysis/test_continuum_fit.py):

* α (S46, S51): the footprint growth rate of the colony before verticalization,
  `exponential_rate` of Σa(t) over the frames before the onset (all cells horizontal,
  ρ̇_h = αρ_h integrated over the colony).
* β (S46–S47): the hazard of a horizontal cell of the mixed interior turning vertical,
  `hazard_rate` of the transitions between consecutive frames (by id, daughters
  through their parent), −ln(1 − q)/Δt.  In the non-isobaric regime Θ = 1 in the whole
  interior and the hazard is β; in the isobaric one it would be κβ (S86).
* λ, ρ̃0 (S49): `linear_pressure_fit` p = λ(ρ̃ − ρ̃0) of the co-moving, time-averaged
  pressure against the density in the horizontal periphery.
* ρ̃t, p_t (S50): density and mean horizontal-cell pressure in a 2-μm annulus centred
  at the peak of ρ_h (Supplementary Fig. 13b).
* η (S48, horizontal drag J_h = ρ_h v = −∇p/η): `darcy_drag`, least squares of −∂p/∂r
  against the horizontal footprint flux J_h measured by tracking cells between frames;
  beside it the drag implied by the agent model's own surface friction S15
  (η_S15 = Σk₀/Σa over the periphery; k₀ the in-plane friction of a cell).
* ξ: ā_v/ā_h in the mixed interior.

The surface pressure of a cell is the seed's (Supplementary Fig. 12b):
Σ_j |F_ij,xy| divided by the footprint perimeter (`analysis.forces.cell_contact_forces`).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from .forces import cell_contact_forces
from .frame import colony_centre, edge_radius, expansion_speed, frame_arrays, onset_time
from .frame import surface_cells, vertical_cells
from .run import open_run, params_from_config

__all__ = [
    "footprint_area", "exponential_rate", "hazard_rate", "linear_pressure_fit",
    "darcy_drag", "interior_decay", "comoving_profiles", "tracked_flux", "verticalization_counts",
    "RunMeasurement", "measure_run", "fit_parameters", "combine_fits",
    "SEED_CONTINUUM", "continuum_document",
]

_H = 3600.0

#: the seed's fitted values (ℓ0 = 1 μm; "Choice of parameters for the continuum
#: model"): α, β in 1/h, λ in pN/μm, η in Pa·s; ρ̃0, ρ̃t, ξ are not given numerically.
SEED_CONTINUUM = {"alpha_per_h": 1.4, "beta_per_h": 2.5, "lambda_pN_per_um": 360.0,
                  "eta_Pa_s": 1.0e5, "rho0": None, "rho_t": None, "xi": None}


# --------------------------------------------------------------------------------------
# estimators (plain functions of arrays)
# --------------------------------------------------------------------------------------
def footprint_area(n, l, R) -> np.ndarray:
    """Area of each cell's footprint (its projection on the surface, a stadium), μm²:
    2Rℓ|n_xy| + πR².  n: (M, 3), l: (M,) → (M,)."""
    n, l = np.asarray(n, float).reshape(-1, 3), np.asarray(l, float)
    return 2.0 * R * l * np.hypot(n[:, 0], n[:, 1]) + math.pi * R * R


def _ols(x, y, w=None):
    """Weighted least squares y = a + b x → (a, b, cov (2, 2)) with the residual
    variance estimated from the scatter (n − 2 degrees of freedom)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    w = np.ones_like(x) if w is None else np.asarray(w, float)
    A = np.stack([np.ones_like(x), x], 1) * np.sqrt(w)[:, None]
    coef, *_ = np.linalg.lstsq(A, y * np.sqrt(w), rcond=None)
    res = y * np.sqrt(w) - A @ coef
    dof = max(len(x) - 2, 1)
    cov = np.linalg.inv(A.T @ A) * (res @ res / dof)
    return float(coef[0]), float(coef[1]), cov


def exponential_rate(t, y) -> dict:
    """Rate of exponential growth y = y0 e^{rt}: least squares of ln y against t.

    Args: t (F,) s; y (F,) > 0 (any unit).
    Returns dict: ``rate`` (1/s), ``stderr`` (1/s, standard error of the slope),
    ``rate_per_h``, ``stderr_per_h``, ``n``.
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    ok = np.isfinite(y) & (y > 0)
    if ok.sum() < 3:
        return {"rate": math.nan, "stderr": math.nan, "rate_per_h": math.nan,
                "stderr_per_h": math.nan, "n": int(ok.sum())}
    _, b, cov = _ols(t[ok], np.log(y[ok]))
    se = math.sqrt(cov[1, 1])
    return {"rate": b, "stderr": se, "rate_per_h": b * _H, "stderr_per_h": se * _H,
            "n": int(ok.sum())}


def hazard_rate(n_at_risk, n_events, dt) -> dict:
    """Rate β of a Poisson (memoryless) transition observed at frames Δt apart.

    Of N cells at risk at a frame, q = events/N have made the transition by the next
    one; with a constant hazard β, q = 1 − e^{−βΔt}, so β = −ln(1 − q)/Δt.  The
    binomial standard error √(q(1 − q)/N) of q gives that of β by the delta method,
    dβ/dq = 1/((1 − q)Δt).

    Args: n_at_risk, n_events: totals over frame pairs (floats allowed: a cell whose
    daughters are half vertical counts ½); dt: frame interval (s).
    Returns dict: ``rate`` (1/s), ``stderr``, ``rate_per_h``, ``stderr_per_h``, ``q``,
    ``n_at_risk``, ``n_events``.
    """
    N, k = float(np.sum(n_at_risk)), float(np.sum(n_events))
    q = k / N if N > 0 else math.nan
    if not 0.0 <= q < 1.0:
        rate = se = math.nan
    else:
        rate = -math.log1p(-q) / dt
        se = math.sqrt(q * (1.0 - q) / N) / ((1.0 - q) * dt)
    return {"rate": rate, "stderr": se, "rate_per_h": rate * _H, "stderr_per_h": se * _H,
            "q": q, "n_at_risk": N, "n_events": k}


def linear_pressure_fit(rho, p, weights=None) -> dict:
    """S49 p = λ(ρ̃ − ρ̃0) fitted to (density, pressure) points by weighted least squares.

    p = a + bρ̃ gives λ = b and ρ̃0 = −a/b; the standard error of ρ̃0 follows from the
    covariance of (a, b) by the delta method, ∇ρ̃0 = (−1/b, a/b²).

    Args: rho (K,) footprint fractions; p (K,) pN/μm; weights (K,) (default 1).
    Returns dict: ``lam`` (pN/μm), ``lam_se``, ``rho0``, ``rho0_se``, ``n``.
    """
    n = int(len(np.asarray(rho)))
    if n < 3:  # a line through two points has no error estimate (a small colony)
        return {"lam": math.nan, "lam_se": math.nan, "rho0": math.nan, "rho0_se": math.nan,
                "n": n}
    a, b, cov = _ols(rho, p, weights)
    g = np.array([-1.0 / b, a / b**2])
    return {"lam": b, "lam_se": math.sqrt(max(cov[1, 1], 0.0)), "rho0": -a / b,
            "rho0_se": math.sqrt(max(float(g @ cov @ g), 0.0)), "n": n}


def darcy_drag(grad_p, flux, weights=None) -> dict:
    """η of the horizontal drag law (S48 as the model reads it, J_h = −∇p/η):
    least squares through the origin of −∂p/∂r = η J_h.

    η = Σ w g J / Σ w J² with g = −∂p/∂r; standard error from the residual scatter.

    Args: grad_p (K,) ∂p/∂r (pN/μm²); flux (K,) J_h = ρ_h v (μm/s); weights (K,).
    Returns dict: ``eta`` (pN·s/μm³ = Pa·s per μm of ℓ_η), ``eta_se``, ``n``.
    """
    g, j = -np.asarray(grad_p, float), np.asarray(flux, float)
    w = np.ones_like(j) if weights is None else np.asarray(weights, float)
    sjj = float(np.sum(w * j * j))
    eta = float(np.sum(w * g * j)) / sjj
    res = g - eta * j
    dof = max(len(j) - 1, 1)
    s2 = float(np.sum(w * res * res)) / dof
    return {"eta": eta, "eta_se": math.sqrt(s2 / sjj), "n": int(len(j))}


def interior_decay(y, rho_h, rho_t) -> dict:
    """Decay rate μ of ρ_h behind the front, ρ_h ∝ e^{μy} (y = r − R_B < 0): the slope of
    ln ρ_h over ρ̃t e⁻³ ≤ ρ_h ≤ ρ̃t e^{−1/2} behind the peak (the window of
    `models.continuum.measure_front`).

    In a front moving steadily at c with no horizontal flux in the interior (J_h ≈ 0,
    measured), S46 in the co-moving frame reads −cρ_h' = (α − β)ρ_h, so
    β = α + μc: the seed's route to β (through S87's decay constant).
    Returns dict: ``mu`` (1/μm), ``n`` (bins used).
    """
    y, rho_h = np.asarray(y, float), np.asarray(rho_h, float)
    kp = int(np.nanargmax(rho_h))
    m = (np.arange(len(y)) < kp) & (rho_h >= rho_t * math.exp(-3.0)) \
        & (rho_h <= rho_t * math.exp(-0.5))
    if m.sum() < 3:
        return {"mu": math.nan, "n": int(m.sum())}
    _, b, _ = _ols(y[m], np.log(rho_h[m]))
    return {"mu": b, "n": int(m.sum())}


# --------------------------------------------------------------------------------------
# one frame, one pair of frames
# --------------------------------------------------------------------------------------
def comoving_profiles(frame, R, edges, *, pressure=None, friction=None) -> dict:
    """Footprint sums per annulus of one frame, in the co-moving coordinate y = r − R_B.

    Args:
      frame: frame dict (r, n, l); R: cell radius (μm); edges: (K+1,) bin edges in y
        (μm, ≤ 0); pressure: (M,) per-cell surface pressure (pN/μm) or None;
        friction: (M,) per-cell in-plane friction k₀ (pN·s/μm, S15) or None.
    Returns dict of (K,) arrays: ``area`` (annulus area, μm²), ``a_h``, ``a_v``
    (footprint sums, μm²), ``n_h``, ``n_v`` (counts), ``p_sum_h``, ``p_sum`` (sums of
    pressure over horizontal / all cells), ``k_sum`` (Σk₀); and ``R_B``, ``centre``.
    """
    r, n, l = frame_arrays(frame)
    s = surface_cells(r, n, l, R)
    c = colony_centre(r, s)
    rb = edge_radius(r, n, l, R, centre=c, mask=s)
    y = np.hypot(r[:, 0] - c[0], r[:, 1] - c[1]) - rb
    vert = vertical_cells(n)
    a = footprint_area(n, l, R)
    k = np.digitize(y, edges) - 1
    ok = s & (k >= 0) & (k < len(edges) - 1)
    K = len(edges) - 1
    rin, rout = np.maximum(rb + edges[:-1], 0.0), np.maximum(rb + edges[1:], 0.0)

    def tot(mask, wts=None):
        m = ok & mask
        return np.bincount(k[m], None if wts is None else wts[m], minlength=K)[:K]

    h, v, one = ~vert, vert, np.ones(len(l), bool)
    p = np.zeros(len(l)) if pressure is None else np.asarray(pressure, float)
    f = np.zeros(len(l)) if friction is None else np.asarray(friction, float)
    return {"area": math.pi * (rout**2 - rin**2), "a_h": tot(h, a), "a_v": tot(v, a),
            "n_h": tot(h), "n_v": tot(v), "p_sum_h": tot(h, p), "p_sum": tot(one, p),
            "k_sum": tot(one, f), "R_B": rb, "centre": c}


def tracked_flux(fa, fb, R, edges) -> dict:
    """Radial footprint flux of horizontal cells between two frames, per annulus in y.

    Cells with the same id in both frames move by Δr (radial distance from frame a's
    colony centre) in Δt = t_b − t_a; a cell that divided is paired with the mean of
    its daughters (their parent field).  Each horizontal surface cell of frame a
    contributes a_i v_i at its midpoint radius; J_h = Σ a_i v_i / annulus area (μm/s).

    Returns dict of (K,): ``j_h`` (μm/s), ``n`` (tracked cells per bin).
    """
    ra, na, la = frame_arrays(fa)
    rb_, _, _ = frame_arrays(fb)
    sa = surface_cells(ra, na, la, R)
    c = colony_centre(ra, sa)
    R_B = edge_radius(ra, na, la, R, centre=c, mask=sa)
    dt = float(fb["t"]) - float(fa["t"])
    ida, idb, parb = (np.asarray(fa["id"]), np.asarray(fb["id"]), np.asarray(fb["parent"]))
    pos_b = {int(i): rb_[j, :2] for j, i in enumerate(idb)}
    sums, cnt = {}, {}
    for j, p in enumerate(parb):
        sums[int(p)] = sums.get(int(p), 0.0) + rb_[j, :2]
        cnt[int(p)] = cnt.get(int(p), 0) + 1
    use = sa & ~vertical_cells(na)
    ends = np.full((len(ida), 2), np.nan)
    for j in np.nonzero(use)[0]:
        i = int(ida[j])
        if i in pos_b:
            ends[j] = pos_b[i]
        elif cnt.get(i, 0) == 2:
            ends[j] = sums[i] / 2.0
    ok = np.isfinite(ends[:, 0])
    r0 = np.hypot(*(ra[:, :2] - c).T)
    r1 = np.hypot(*(ends - c).T)
    v = (r1 - r0) / dt
    y = 0.5 * (r0 + r1) - R_B
    k = np.digitize(y, edges) - 1
    ok &= (k >= 0) & (k < len(edges) - 1)
    K = len(edges) - 1
    a = footprint_area(na, la, R)
    rin, rout = np.maximum(R_B + edges[:-1], 0.0), np.maximum(R_B + edges[1:], 0.0)
    area = math.pi * (rout**2 - rin**2)
    flux = np.bincount(k[ok], (a * v)[ok], minlength=K)[:K]
    with np.errstate(invalid="ignore", divide="ignore"):
        return {"j_h": np.where(area > 0, flux / area, np.nan),
                "n": np.bincount(k[ok], minlength=K)[:K]}


def verticalization_counts(fa, fb, R, y_max) -> tuple[float, float]:
    """(horizontal cells at risk, transitions) between frames a and b.

    At risk: horizontal surface cells of frame a with y = r − R_B < ``y_max`` (μm, the
    mixed interior) whose id, or two daughters, are alive in frame b.  A transition
    counts 1 if the cell is vertical in b, or the fraction of its daughters that are
    vertical.  Cells that vanished (removed) are not at risk.
    """
    ra, na, la = frame_arrays(fa)
    _, nb, _ = frame_arrays(fb)
    sa = surface_cells(ra, na, la, R)
    c = colony_centre(ra, sa)
    y = np.hypot(*(ra[:, :2] - c).T) - edge_radius(ra, na, la, R, centre=c, mask=sa)
    risk = sa & ~vertical_cells(na) & (y < y_max)
    vb = vertical_cells(nb).astype(float)
    by_id = dict(zip(np.asarray(fb["id"]).tolist(), vb.tolist()))
    kids: dict = {}
    for p, v in zip(np.asarray(fb["parent"]).tolist(), vb.tolist()):
        kids.setdefault(p, []).append(v)
    at, ev = 0.0, 0.0
    for i in np.asarray(fa["id"])[risk].tolist():
        if i in by_id:
            at, ev = at + 1.0, ev + by_id[i]
        elif len(kids.get(i, ())) == 2:
            at, ev = at + 1.0, ev + float(np.mean(kids[i]))
    return at, ev


# --------------------------------------------------------------------------------------
# a whole run
# --------------------------------------------------------------------------------------
@dataclasses.dataclass
class RunMeasurement:
    """What `measure_run` reads off a run file (numpy; μm, pN, s).

    Attributes:
      path, R (μm), dt_frame (s), t (F,) s, footprint (F,) Σa of surface cells (μm²),
      n_surface (F,), vertical_fraction (F,), radius (F,) R_B (μm), alpha_cells (F,)
      mean per-cell growth rate of the surface cells (1/s, S2), window (t0, t1) s;
      edges (K+1,) co-moving bin edges y = r − R_B (μm); sums: dict of (F_w, K) arrays
      of `comoving_profiles` over the window frames; j_h (F_w − 1, K) tracked fluxes
      (μm/s); pairs: the window's frame pairs as (frame a, frame b) dicts.
    """

    path: str
    R: float
    dt_frame: float
    t: np.ndarray
    footprint: np.ndarray
    n_surface: np.ndarray
    vertical_fraction: np.ndarray
    radius: np.ndarray
    alpha_cells: np.ndarray
    window: tuple
    edges: np.ndarray
    sums: dict
    j_h: np.ndarray
    pairs: list


@functools.lru_cache(maxsize=None)
def _friction_fn():
    import jax

    from ..physics.mobility import friction_coefficients

    return jax.jit(lambda r, n, l, params: friction_coefficients(r, n, l, params)[:, 0, 0])


def _frame_friction(frame, params) -> np.ndarray:
    """In-plane friction coefficient k₀ of each cell (pN·s/μm), S15
    (`physics.mobility.friction_coefficients`, component x, moment 0); the cells are
    padded to a power of two (dummies high above the surface) so few shapes compile."""
    r, n, l = frame_arrays(frame)
    M = len(l)
    Mp = max(64, 1 << int(math.ceil(math.log2(max(M, 1)))))
    rp, np_, lp = np.zeros((Mp, 3)), np.tile([1.0, 0.0, 0.0], (Mp, 1)), np.ones(Mp)
    rp[:, 2] = 1e3
    rp[:M], np_[:M], lp[:M] = r, n, l
    return np.asarray(_friction_fn()(rp, np_, lp, params))[:M]


def measure_run(path, *, window_h=None, dr: float = 1.0, depth: float = 30.0,
                min_frames: int = 12) -> RunMeasurement:
    """Read a run file and measure per-frame totals and, over the late window,
    co-moving profiles with pressures (S6 forces) and frictions (S15), tracked fluxes.

    Args:
      path: run file; window_h: (t0, t1) in h, default the last half of the run;
      dr: co-moving bin width (μm); depth: profiles cover y ∈ [−depth, 0] (μm);
      min_frames: fewer frames is a `RunFileError`.
    """
    from ..errors import RunFileError

    rf = open_run(path)
    if rf.n_frames < min_frames:
        raise RunFileError(f"{path}: has {rf.n_frames} frames; continuum-fit needs at "
                           f"least {min_frames} (from the start of growth to a steady front)")
    params = params_from_config(rf.config)
    R = float(params.R)
    t = np.asarray(rf.times, float)
    w0, w1 = (0.5 * t[-1], t[-1]) if window_h is None else (window_h[0] * _H, window_h[1] * _H)
    edges = -dr * np.arange(int(math.ceil(depth / dr)), -1, -1, dtype=float)
    tot = {k: [] for k in ("footprint", "n_surface", "vertical_fraction", "radius", "alpha")}
    sums, frames = [], []
    for k in range(rf.n_frames):
        fr = rf.frame(k)
        r, n, l = frame_arrays(fr)
        s = surface_cells(r, n, l, R)
        tot["footprint"].append(float(footprint_area(n[s], l[s], R).sum()))
        tot["n_surface"].append(int(s.sum()))
        tot["vertical_fraction"].append(float(vertical_cells(n[s]).mean()) if s.any() else 0.0)
        tot["radius"].append(edge_radius(r, n, l, R, mask=s))
        tot["alpha"].append(float(np.mean(np.asarray(fr["alpha"])[s])) if s.any() else math.nan)
        if w0 - 1e-6 <= t[k] <= w1 + 1e-6 and s.sum() >= 2:
            p = cell_contact_forces(fr, params)["pressure"]
            sums.append(comoving_profiles(fr, R, edges, pressure=p,
                                          friction=_frame_friction(fr, params)))
            frames.append(fr)
    if len(frames) < 3:
        raise RunFileError(f"{path}: only {len(frames)} frames in the fit window "
                           f"{w0 / _H:.2f}–{w1 / _H:.2f} h; at least 3 are needed")
    pairs = list(zip(frames[:-1], frames[1:]))
    j_h = np.array([tracked_flux(a, b, R, edges)["j_h"] for a, b in pairs])
    keys = ("area", "a_h", "a_v", "n_h", "n_v", "p_sum_h", "p_sum", "k_sum")
    return RunMeasurement(
        path=str(path), R=R, dt_frame=float(np.median(np.diff(t))), t=t,
        footprint=np.array(tot["footprint"]), n_surface=np.array(tot["n_surface"]),
        vertical_fraction=np.array(tot["vertical_fraction"]),
        radius=np.array(tot["radius"]), alpha_cells=np.array(tot["alpha"]),
        window=(float(frames[0]["t"]), float(frames[-1]["t"])), edges=edges,
        sums={k: np.array([s[k] for s in sums], float) for k in keys}, j_h=j_h, pairs=pairs)


# --------------------------------------------------------------------------------------
# from the measurements to the parameters
# --------------------------------------------------------------------------------------
def _profiles(sums, j_h, y) -> dict:
    """Frame-summed co-moving profiles (K,): ρ_h, ρ̃, ρ_v (in horizontal footprints),
    p (all cells), p_h, J_h (pair mean), cell counts, ā_h, ā_v of each bin."""
    S = {k: np.asarray(v).sum(0) for k, v in sums.items()}
    with np.errstate(invalid="ignore", divide="ignore"):
        area = np.where(S["area"] > 0, S["area"], np.nan)
        n = S["n_h"] + S["n_v"]
        a_h_mean = S["a_h"].sum() / max(S["n_h"].sum(), 1)
        return {"y": y, "rho_h": S["a_h"] / area, "rho_tot": (S["a_h"] + S["a_v"]) / area,
                "rho_v": S["n_v"] * a_h_mean / area, "p": S["p_sum"] / np.maximum(n, 1),
                "p_h": S["p_sum_h"] / np.maximum(S["n_h"], 1), "n": n, "sums": S,
                "j_h": np.nanmean(j_h, 0) if len(j_h) else np.full(len(y), np.nan),
                "a_h_mean": a_h_mean}


def _profile_estimates(sums, j_h, y, *, min_cells=20) -> dict:
    """λ, ρ̃0 (S49), ρ̃t, p_t (S50), η (S48), η_S15, ξ from frame-summed profiles.

    ρ̃t, p_t: a 2-μm annulus centred on the peak of ρ_h (the peak bin and half of each
    neighbour, for 1-μm bins).  λ, ρ̃0: weighted line p(ρ̃) over the bins behind the
    peak (y ≤ y_peak; the ragged edge ahead of it has gaps, not a lower compression).
    η: −∂p/∂r = ηJ_h over the horizontal phase (ρ_h ≥ ρ̃/2) with J_h > 0.
    """
    P = _profiles(sums, j_h, y)
    S, n = P["sums"], P["n"]
    ok = n >= min_cells
    rh = np.where(ok, P["rho_h"], -np.inf)
    kp = int(np.argmax(rh))
    w = np.zeros(len(y))
    w[kp] = 1.0
    w[max(kp - 1, 0)] += 0.5
    w[min(kp + 1, len(y) - 1)] += 0.5
    rho_t = float(np.sum(w * (S["a_h"] + S["a_v"])) / np.sum(w * S["area"]))
    p_t = float(np.sum(w * S["p_sum_h"]) / max(np.sum(w * S["n_h"]), 1))
    behind = ok & (y <= y[kp] + 1e-9)
    lin = linear_pressure_fit(P["rho_tot"][behind], P["p"][behind], n[behind])
    horiz = ok & (P["rho_h"] >= 0.5 * P["rho_tot"])
    hb = horiz & behind
    lin_h = (linear_pressure_fit(P["rho_tot"][hb], P["p"][hb], n[hb]) if hb.sum() >= 3
             else {"lam": math.nan, "rho0": math.nan})
    g = np.gradient(P["p"], y)
    dm = horiz & np.isfinite(P["j_h"]) & (P["j_h"] > 0) & np.isfinite(g)
    eta = darcy_drag(g[dm], P["j_h"][dm], n[dm]) if dm.sum() >= 2 else {"eta": math.nan}
    eta_s15 = float(S["k_sum"][dm].sum() / (S["a_h"] + S["a_v"])[dm].sum()) if dm.any() \
        else math.nan
    inner = ok & (y < y[kp] - 1.0)
    a_v = S["a_v"][inner].sum() / max(S["n_v"][inner].sum(), 1)
    a_h = S["a_h"][inner].sum() / max(S["n_h"][inner].sum(), 1)
    return {"lam": lin["lam"], "rho0": lin["rho0"], "lam_horizontal": lin_h["lam"],
            "rho0_horizontal": lin_h["rho0"], "rho_t": rho_t, "p_t": p_t,
            "eta": eta["eta"], "eta_s15": eta_s15, "xi": float(a_v / a_h),
            "y_peak": float(y[kp]), "rho_int": float(np.nanmean(P["rho_tot"][inner])),
            "p_int": float(np.nanmean(P["p"][inner])), "profiles": P,
            "mu": interior_decay(y, np.where(ok, P["rho_h"], np.nan), rho_t)["mu"],
            "n_lam": int(behind.sum()), "n_eta": int(dm.sum())}


_BOOT_KEYS = ("lam", "rho0", "lam_horizontal", "rho0_horizontal", "rho_t", "p_t", "eta",
              "eta_s15", "xi", "y_peak", "rho_int", "p_int", "mu")


def fit_parameters(m: RunMeasurement, *, n_boot: int = 200, seed: int = 0) -> dict:
    """The continuum parameters of one run, each with its standard error.

    α: `exponential_rate` of the colony footprint over the frames before the onset
    (vertical fraction < 5 %) with ≥ 8 surface cells; β: `hazard_rate` of the
    horizontal cells of the interior (y < y_peak − 1 μm) over the window's frame pairs;
    the profile parameters (`_profile_estimates`) with a bootstrap over the window's
    frames (``n_boot`` resamples): the frame-to-frame scatter, not counting noise only.

    Returns dict: value and ``<key>_se`` for alpha, beta (1/s), lam (pN/μm), rho0,
    rho_t, p_t (pN/μm), eta, eta_s15 (pN·s/μm³), xi; the expansion speed (μm/h);
    ``profiles`` (the co-moving profiles); ``alpha_cells`` (mean per-cell S2 rate).
    """
    y = 0.5 * (m.edges[1:] + m.edges[:-1])
    pre = (m.vertical_fraction < 0.05) & (m.n_surface >= 8)
    a = exponential_rate(m.t[pre], m.footprint[pre])
    est = _profile_estimates(m.sums, m.j_h, y)
    rng = np.random.default_rng(seed)
    F = len(m.sums["area"])
    boot = {k: [] for k in _BOOT_KEYS}
    for _ in range(n_boot):
        idx = rng.integers(0, F, F)
        e = _profile_estimates({k: v[idx] for k, v in m.sums.items()},
                               m.j_h[np.minimum(idx, len(m.j_h) - 1)], y)
        for k in _BOOT_KEYS:
            boot[k].append(e[k])
    counts = [verticalization_counts(fa, fb, m.R, est["y_peak"] - 1.0) for fa, fb in m.pairs]
    b = hazard_rate([c[0] for c in counts], [c[1] for c in counts], m.dt_frame)
    w = (m.t >= m.window[0] - 1e-6) & (m.t <= m.window[1] + 1e-6)
    speed = expansion_speed(m.t, m.radius, window=m.window)
    out = {"alpha": a["rate"], "alpha_se": a["stderr"], "alpha_n_frames": a["n"],
           "alpha_window_h": [float(m.t[pre][0] / _H), float(m.t[pre][-1] / _H)]
           if pre.any() else None,
           "alpha_cells": float(np.nanmean(m.alpha_cells[pre])) if pre.any() else math.nan,
           "beta": b["rate"], "beta_se": b["stderr"], "beta_q": b["q"],
           "beta_n_at_risk": b["n_at_risk"], "beta_n_events": b["n_events"],
           "speed_um_per_h": speed["speed_um_per_h"],
           "speed_se_um_per_h": speed["stderr_um_per_h"],
           "radius_final_um": float(m.radius[w][-1]), "window_h": [m.window[0] / _H,
                                                                  m.window[1] / _H],
           "n_window_frames": int(F), "dt_frame_s": m.dt_frame, "path": m.path,
           "profiles": est["profiles"], "n_lam": est["n_lam"], "n_eta": est["n_eta"]}
    for k in _BOOT_KEYS:
        out[k] = float(est[k])
        out[k + "_se"] = float(np.nanstd(boot[k], ddof=1))
    c = speed["speed_um_per_s"]
    out["beta_decay"] = a["rate"] + out["mu"] * c
    out["beta_decay_se"] = math.hypot(a["stderr"], out["mu_se"] * c)
    return out


def combine_fits(fits) -> dict:
    """Mean and seed spread (sample standard deviation over runs) of each parameter.

    Returns {key: {"mean", "sd", "n", "values"}} for the scalar keys of `fit_parameters`.
    """
    keys = ["alpha", "alpha_cells", "beta", "beta_decay", "speed_um_per_h", "radius_final_um", *_BOOT_KEYS]
    out = {}
    for k in keys:
        v = np.array([f[k] for f in fits], float)
        out[k] = {"mean": float(np.nanmean(v)),
                  "sd": float(np.nanstd(v, ddof=1)) if len(v) > 1 else math.nan,
                  "n": len(v), "values": v.tolist()}
    return out


# --------------------------------------------------------------------------------------
# the continuum model with the measured parameters
# --------------------------------------------------------------------------------------
def continuum_document(values: dict, *, geometry: str = "radial", t_final_h: float = 10.0,
                       length_um: float | None = None, drag: str = "horizontal") -> dict:
    """A dimensional continuum config (the TOML document of `biofilm-jax continuum`,
    `config.parse_continuum_config`) from measured values.

    Args:
      values: alpha, beta (1/s), lam (pN/μm), eta (pN·s/μm³, the friction per area of
        S48; written as eta_Pa_s with drag_length_um = 1), rho0, rho_t, xi.
      geometry: "radial" (a disc, S94, like the colony) or "planar"; t_final_h: run length;
      drag: the model's drag law, "horizontal" (J_h = −∇p/η, the S48 reading) or "total"
        (S93, J_h = −(ρ_h/ρ̃)∇p/η: cells move at one velocity v = −∇p/(ηρ̃)).
    Numerics: dx = ℓ/20 with ℓ = √(λ/(ηα)), initial disc of radius ℓ at ρ_h = 1.2ρ̃0, domain
    ``length_um`` (default 1.6·(2√(αλ/η))·t + 10ℓ, beyond the fastest possible edge).
    """
    alpha, lam, eta = float(values["alpha"]), float(values["lam"]), float(values["eta"])
    ell = math.sqrt(lam / eta / alpha)
    t_s = t_final_h * _H
    if length_um is None:
        length_um = 1.6 * 2.0 * math.sqrt(alpha * lam / eta) * t_s + 10.0 * ell
    return {"continuum": {
        "units": "dimensional", "alpha_per_h": alpha * _H,
        "beta_per_h": float(values["beta"]) * _H, "xi": float(values["xi"]),
        "lambda_pN_per_um": lam, "eta_Pa_s": eta, "drag_length_um": 1.0,
        "rho0": float(values["rho0"]), "rho_t": float(values["rho_t"]),
        "drag": drag, "vertical_transport": False, "geometry": geometry,
        "numerics": {"dx_um": ell / 20.0, "t_final_h": float(t_final_h), "cfl": 0.9,
                     "initial_radius_um": ell, "initial_density": 1.2 * float(values["rho0"]),
                     "length_um": float(length_um)}}}


def run_fitted_continuum(values: dict, **kw) -> dict:
    """Run the continuum model (`models.continuum.run_continuum`) on
    `continuum_document` ``(values, **kw)``; host floats and arrays out.

    Returns dict: ``result`` (the `run_continuum` dict: c_star_out in μm/h, regime, …),
    ``document`` (the config), ``profile`` {r − s (μm), rho_h, rho_v, rho_tot} of the
    last frame on the co-moving coordinate, with s the model's edge.
    """
    from ..config import parse_continuum_config
    from ..models import continuum as C

    doc = continuum_document(values, **kw)
    cfg = parse_continuum_config(doc, source="continuum-fit")
    res = C.run_continuum(cfg, keep_frames=True)
    run, grid, meas = res.pop("_run")
    x = C.cell_centres(grid, np.float64, xp=np) - float(meas["front_position"])
    rh, rv = np.asarray(run.frames.rho_h[-1]), np.asarray(run.frames.rho_v[-1])
    xi = float(values["xi"])
    return {"result": res, "document": doc,
            "profile": {"y": x, "rho_h": rh, "rho_v": rv, "rho_tot": rh + xi * rv}}
