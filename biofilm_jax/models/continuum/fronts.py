"""Fronts: measuring a run's edge and interior, the closed forms, the travelling front.

* measurements of a run (S53, S57, S76–S77, S84, S86–S87): `front_position`,
  `interface_position`, `horizontal_count`, `measure_front`;
* closed forms: the phase of Supplementary Fig. 11a (`regime`), S66, S74 (corrected and
  as printed), S77, S86, S87, S90, the KPP limit and the exact isobaric front speed and
  width (S71 with S88–S89, derived in the package docstring);
* the steady travelling front solved directly with diffrax (S59–S64, S73, S88–S89),
  independent of the PDE code.
"""

from __future__ import annotations

import functools

import diffrax
import jax
import jax.numpy as jnp
import optimistix as optx

from .model import (
    ContinuumModel,
    ContinuumParams,
    ContinuumRun,
    ContinuumState,
    Grid,
    cell_centres,
    cell_metric,
)

# ----------------------------------------------------------------------------- measurements


def front_position(state: ContinuumState, params: ContinuumParams, grid: Grid,
                   geometry: str = "planar"):
    """Edge position s [length] to sub-cell precision; state fields shape (n_cells,).

    planar: s = Σ dx min(ρ̃/ρ̃0, 1) (the occupied length: behind the edge ρ̃ ≥ ρ̃0);
    radial: the area-equivalent radius s = √(2 Σ V_i min(ρ̃_i/ρ̃0, 1)).
    """
    f = jnp.clip((state.rho_h + params.xi * state.rho_v) / params.rho0, 0.0, 1.0)
    _, vol = cell_metric(grid, geometry, f.dtype)
    occ = jnp.sum(vol * f)
    return occ if geometry == "planar" else jnp.sqrt(2.0 * occ)


def interface_position(rho_v, params: ContinuumParams, grid: Grid):
    """Position z_c of the periphery/interior interface [length]; rho_v shape (n_cells,).

    Behind the interface ρ_v grows linearly from 0 (ρ_v' = −βκρ̃t/c*, from S57/S84), so
    z_c is the zero of a quadratic fitted to ρ_v on the 5 cells 2…6 behind the frontmost
    cell with ρ_v > 0 (sub-cell precision). NaN when there is no interior yet.
    """
    dtype = rho_v.dtype
    x = cell_centres(grid, dtype)
    n = grid.n_cells
    mask = rho_v > 1e-12 * params.rho_t
    has = jnp.any(mask)
    j = n - 1 - jnp.argmax(mask[::-1])
    idx = jnp.clip(j - 2 - jnp.arange(5), 0, n - 1)
    u = x[idx] - x[j]
    yv = rho_v[idx]
    A = jnp.stack([jnp.ones_like(u), u, u * u], axis=1)
    c0, c1, c2 = jnp.linalg.lstsq(A, yv)[0]
    r = -c0 / jnp.where(c1 != 0, c1, -1.0)
    for _ in range(4):                                  # Newton on the quadratic
        g = c0 + c1 * r + c2 * r * r
        gp = c1 + 2 * c2 * r
        r = r - g / jnp.where(gp != 0, gp, -1.0)
    return jnp.where(has & (j >= 7), x[j] + r, jnp.nan)


def horizontal_count(state: ContinuumState, grid: Grid, geometry: str = "planar"):
    """Number of horizontal cells ∫ρ_h (per unit width, or per radian for radial)."""
    _, vol = cell_metric(grid, geometry, state.rho_h.dtype)
    return jnp.sum(vol * state.rho_h)


def _linfit(x, y, w):
    """Weighted least-squares line y ≈ a + b x; returns (a, b). w: 0/1 weights."""
    w = w.astype(x.dtype)
    W = jnp.maximum(jnp.sum(w), 1e-300)
    mx, my = jnp.sum(w * x) / W, jnp.sum(w * y) / W
    sxx = jnp.sum(w * (x - mx) ** 2)
    b = jnp.sum(w * (x - mx) * (y - my)) / jnp.where(sxx > 0, sxx, jnp.nan)
    return my - b * mx, b


@functools.partial(jax.jit, static_argnames=("grid", "geometry"))
def measure_front(run: ContinuumRun, params: ContinuumParams, *, grid: Grid,
                  geometry: str = "planar"):
    """Long-time observables of a run (frames: arrays (n_frames, n_cells)).

    Returns a dict of scalars: ``c_star`` (slope of s(t) over the last quarter),
    ``c_interface`` (same for z_c), ``periphery_width`` s − z_c, ``interior_decay_rate``
    (slope of ln ρ_h in the interior, compare S87/S70), ``plateau`` (ρ̃ extrapolated to
    ρ_h → 0 along the interior: there ρ̃ − ρ̃_∞ ∝ ρ_h, S76–S77), ``kappa`` (mean fraction
    of the last quarter spent verticalizable, S86), ``horizontal_growth_rate``
    d ln N_h/dt over the last quarter (S53), plus the frame series ``s``, ``z_c``.
    The interior window: cells with ρ̃t e⁻³ ≤ ρ_h ≤ ρ̃t e^{−1/2} (the first e-foldings
    behind the interface, where the interior has reached its travelling form), x between
    s(t_final/2) and z_c − 6dx. κ uses the last frame interval, cells of the window
    that were already behind the interface at its start.
    """
    ts, frames = run.ts, run.frames
    dtype = frames.rho_h.dtype
    x = cell_centres(grid, dtype)
    zc = jax.vmap(lambda rv: interface_position(rv, params, grid))(frames.rho_v)
    T = ts[-1]
    td, s_d, nh = run.ts_dense, run.front, run.n_h
    late_d = td >= 0.75 * T
    _, c_star = _linfit(td, s_d, late_d)
    _, growth = _linfit(td, jnp.log(jnp.maximum(nh, 1e-300)), late_d)
    late = ts >= 0.75 * T
    _, c_int = _linfit(ts, jnp.nan_to_num(zc), late & jnp.isfinite(zc))
    s = jnp.interp(ts, td, s_d)
    rh, rv = frames.rho_h[-1], frames.rho_v[-1]
    rtot = rh + params.xi * rv
    x_lo = jnp.interp(0.5 * T, td, s_d)
    # the first e-foldings of ρ_h behind the interface, where the interior is steady
    in_band = (rh >= params.rho_t * jnp.exp(-3.0)) & (rh <= params.rho_t * jnp.exp(-0.5))
    win = in_band & (x >= x_lo) & (x <= zc[-1] - 6 * grid.dx)
    _, decay = _linfit(x, jnp.log(jnp.where(win, rh, 1.0)), win)
    plateau, _ = _linfit(rh, rtot, win)
    # κ: time fraction verticalizable over the last frame interval, for cells that were
    # already inside the interior at its start
    dT = ts[-1] - ts[-2]
    wk = win & (x <= zc[-2] - 6 * grid.dx)
    kap = jnp.sum(jnp.where(wk, frames.k_time[-1] - frames.k_time[-2], 0.0)) / (
        dT * jnp.maximum(jnp.sum(wk), 1))
    kap = jnp.where(jnp.sum(wk) > 0, kap, jnp.nan)
    return {
        "c_star": c_star, "c_interface": c_int, "front_position": s[-1],
        "periphery_width": s[-1] - zc[-1], "interior_decay_rate": decay,
        "plateau": plateau, "kappa": kap, "horizontal_growth_rate": growth,
        "rho_tot_max": jnp.max(rtot), "n_window": jnp.sum(win),
        "min_rho_h": jnp.min(frames.rho_h),
        "s": s, "z_c": zc,
    }


# ----------------------------------------------------------------------------- closed forms


def regime(alpha, beta, xi) -> str:
    """Phase of Supplementary Fig. 11a (host floats): isobaric α < β(1 − ξ),
    non-isobaric β(1 − ξ) < α < β, no steady front α > β."""
    alpha, beta, xi = float(alpha), float(beta), float(xi)
    if alpha < beta * (1.0 - xi):
        return "isobaric"
    if alpha < beta:
        return "non-isobaric"
    return "no steady front"


def kpp_speed(params: ContinuumParams):
    """2√(αλ/η): the ρ̃t → ∞ limit of c* (S90 text) [length/time]."""
    return 2.0 * jnp.sqrt(params.alpha * params.D)


def speed_S90(params: ContinuumParams):
    """S90 as printed: c* ≃ √(2αλ/η) √(1 − ρ̃0/ρ̃t) [length/time]."""
    return jnp.sqrt(2.0 * params.alpha * params.D) * jnp.sqrt(1.0 - params.rho0 / params.rho_t)


def kappa_S86(params: ContinuumParams):
    """S86: κ = α/(β(1 − ξ)), fraction of time verticalizable in the isobaric interior."""
    return params.alpha / (params.beta * (1.0 - params.xi))


def decay_rate_S87(params: ContinuumParams, c):
    """S87: μ = αξ/(c*(1 − ξ)), spatial decay rate of ρ_h in the isobaric interior [1/length]."""
    return params.alpha * params.xi / (c * (1.0 - params.xi))


def interior_exponent(params: ContinuumParams, c):
    """S66: γ₊ (horizontal drag), decay rate of ρ_h^(I) = ρ̃t e^{γ₊z} [1/length]."""
    b = params.xi * params.beta / (2 * c) - c / (2 * params.D)
    return b + jnp.sqrt(b * b + (params.beta - params.alpha) / params.D)


def noniso_plateau(params: ContinuumParams, c):
    """ρ̃ far behind a non-isobaric front: ξ β ρ̃t/(c* γ₊) (S77 with its ρ̃t restored)."""
    return params.xi * params.beta * params.rho_t / (c * interior_exponent(params, c))


def _kappa_prime(ratio, dtype):
    """Solve ln ratio = (π − 2 arctan k)/k for k > 0 (monotone decreasing), by bisection
    in ln k on [−40, 40]."""
    target = jnp.log(ratio)
    f = lambda k: (jnp.pi - 2.0 * jnp.arctan(k)) / k - target  # noqa: E731
    lo, hi = jnp.asarray(-40.0, dtype), jnp.asarray(40.0, dtype)
    return jnp.exp(_bisect(lambda log_k: -f(jnp.exp(log_k)), lo, hi, n=200))


def _isobaric_front(params: ContinuumParams):
    """(c*, κ') of the exact isobaric front (S71 with S88–S89)."""
    kp = _kappa_prime(params.rho_t / params.rho0, params.alpha.dtype)
    return 2.0 * jnp.sqrt(params.alpha * params.D) / jnp.sqrt(1.0 + kp * kp), kp


def isobaric_front_speed(params: ContinuumParams):
    """Exact isobaric front speed from S71 with S88–S89 (derived in the package docstring).

    ln(ρ̃t/ρ̃0) = (π − 2 arctan κ')/κ', κ' = √(4αD/c*² − 1) ⇒ c* = 2√(αD)/√(1 + κ'²).
    Independent of β and ξ. [length/time]
    """
    return _isobaric_front(params)[0]


def isobaric_periphery_width(params: ContinuumParams):
    """Exact isobaric periphery width y_c = 2D(π − 2 arctan κ')/(c* κ') [length]."""
    c, kp = _isobaric_front(params)
    return 2.0 * params.D * (jnp.pi - 2.0 * jnp.arctan(kp)) / (c * kp)


def _terms_S74(params, c, y_c):
    """S74's w = c x_t/(2D), δ = √(α x_t²/D), χ = β/α and √(w² − δ²) (x_t = −y_c)."""
    x_t = -y_c
    w = c * x_t / (2 * params.D)
    delta = jnp.sqrt(params.alpha * x_t ** 2 / params.D)
    chi = params.beta / params.alpha
    sq = jnp.sqrt(w * w - delta * delta + 0j)
    return w, delta, chi, sq


def rhs_S74(params: ContinuumParams, c, y_c):
    """Right side of S74 as derived from S72–S73 (package docstring); equals ρ̃t/ρ̃0
    at the non-isobaric travelling front (c*, periphery width y_c)."""
    w, d, chi, sq = _terms_S74(params, c, y_c)
    xi = params.xi
    br = xi * chi * d / (4 * w) - w / d + jnp.sqrt(
        (w / d + xi * chi * d / (4 * w)) ** 2 - (1 + chi * (xi - 1)))
    return jnp.real(jnp.exp(-w) * d * jnp.sinh(sq) / sq / br)


def rhs_S74_printed(params: ContinuumParams, c, y_c):
    """Right side of S74 exactly as printed (for documenting the discrepancy)."""
    w, d, chi, _ = _terms_S74(params, c, y_c)
    xi = params.xi
    m = w * w - d * d
    br = xi * chi * d / (4 * w) - w / d - jnp.sqrt(
        (w / d + xi * chi * d / (4 * w)) ** 2 - d * (1 + chi * (xi - 1)) + 0j)
    return jnp.real(jnp.exp(-w) * jnp.sinh(m) / jnp.sqrt(m + 0j) / br)


# ----------------------------------------------------------------------------- travelling fronts


def _periphery_shoot(c, params: ContinuumParams, uniform: bool, y_max, curvature=0.0):
    """Integrate the periphery (S59, S61–S62) from the edge, y = distance behind it.

    State (ρ, J) with ρ_y = J/(D M), J_y = c ρ_y + K J − αρ (M = 1, or ρ for the uniform
    drag; K = ``curvature`` = 1/R for a radial front frozen at radius R, from the
    (1/r)∂r(rJ) divergence of S94; 0 for the planar front).
    Stops at the first of: J = 0 (ρ maximal) or ρ = ρ̃t. Returns (y_stop, ρ, J,
    hit_max, hit_threshold).
    """
    D = params.D

    def vf(y, u, args):
        rho, J = u
        m = rho if uniform else 1.0
        rho_y = J / (D * m)
        return (rho_y, c * rho_y + curvature * J - params.alpha * rho)

    cond_max = lambda t, y, args, **kw: y[1]                       # noqa: E731
    cond_thr = lambda t, y, args, **kw: y[0] - params.rho_t        # noqa: E731
    event = diffrax.Event((cond_max, cond_thr), optx.Newton(rtol=1e-13, atol=1e-13),
                          direction=(False, True))
    u0 = (params.rho0 * jnp.ones_like(c), c * params.rho0)
    ell = jnp.sqrt(D / params.alpha)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vf), diffrax.Tsit5(), 0.0, y_max, 1e-3 * ell, u0,
        saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-14),
        event=event, max_steps=100000, throw=False,
    )
    m_max, m_thr = sol.event_mask
    return sol.ts[-1], sol.ys[0][-1], sol.ys[1][-1], m_max, m_thr


def _bisect(g, lo, hi, n=100):
    """Root of g (g < 0 below it, ≥ 0 above) in [lo, hi] by n bisection steps (jit-able)."""

    def body(_, lh):
        lo, hi = lh
        mid = 0.5 * (lo + hi)
        neg = g(mid) < 0
        return jnp.where(neg, mid, lo), jnp.where(neg, hi, mid)

    lo, hi = jax.lax.fori_loop(0, n, body, (lo, hi))
    return 0.5 * (lo + hi)


@functools.partial(jax.jit, static_argnames=("kind", "drag"))
def _travelling_front(params: ContinuumParams, kind: str, drag: str, curvature=0.0):
    uniform = drag == "uniform"
    dtype = params.alpha.dtype
    D = params.D
    ell = jnp.sqrt(D / params.alpha)
    c_kpp = 2.0 * jnp.sqrt(params.alpha * D * (params.rho_t if uniform else 1.0))
    y_max = 2000.0 * ell

    if kind == "isobaric":
        def g(c):
            _, rho, _, hit_max, _ = _periphery_shoot(c, params, uniform, y_max, curvature)
            # no maximum before y_max: the profile grows monotonically (c ≥ 2√(αD))
            return jnp.where(hit_max, rho - params.rho_t, jnp.inf)

        lo, hi = jnp.asarray(1e-6, dtype) * c_kpp, c_kpp * (1.0 + 1e-9)
        c = _bisect(g, lo, hi)
        y_c, rho, J, _, _ = _periphery_shoot(c, params, uniform, y_max, curvature)
        mu = decay_rate_S87(params, c)
        plateau = params.rho_t
        ok = jnp.abs(rho - params.rho_t) < 1e-6 * params.rho_t
    else:
        def g(c):
            _, _, J, _, hit_thr = _periphery_shoot(c, params, False, y_max)
            J_int = -D * params.rho_t * (interior_exponent(params, c)
                                         - params.xi * params.beta / c)   # S73
            return jnp.where(hit_thr, J, 0.0) - J_int

        lo, hi = jnp.asarray(1e-6, dtype) * c_kpp, 20.0 * c_kpp
        c = _bisect(g, lo, hi)
        y_c, rho, J, _, hit_thr = _periphery_shoot(c, params, False, y_max)
        mu = interior_exponent(params, c)
        plateau = noniso_plateau(params, c)
        ok = hit_thr & (jnp.abs(g(c)) < 1e-6 * c * params.rho_t)
    return {"c_star": jnp.where(ok, c, jnp.nan), "periphery_width": y_c,
            "interior_decay_rate": mu, "plateau": plateau}


def travelling_front(params: ContinuumParams, model: ContinuumModel = ContinuumModel(),
                     radius=None):
    """Steady travelling front solved directly (S59–S62 with S88–S89 or S63–S64, S73).

    ``radius``: for the isobaric regime, the quasi-static front of a disc of that radius
    (curvature term of S94 frozen at 1/R); None for the planar front.

    Returns a dict of scalars: ``c_star``, ``periphery_width`` y_c, ``interior_decay_rate``
    (S87 isobaric, γ₊ S66 non-isobaric), ``plateau`` (ρ̃t, or ξβρ̃t/(c*γ₊)), ``regime``.
    Values are NaN where no steady front exists (α ≥ β) or the variant is not covered:
    the non-isobaric interior is solved for the horizontal drag without vertical
    transport only (the isobaric interior carries no flux, so every drag law is covered).
    """
    reg = regime(params.alpha, params.beta, params.xi)
    nan = jnp.asarray(jnp.nan, params.alpha.dtype)
    out = {"c_star": nan, "periphery_width": nan, "interior_decay_rate": nan,
           "plateau": nan}
    curv = 0.0 if radius is None else 1.0 / jnp.asarray(radius, params.alpha.dtype)
    if reg == "isobaric":
        out = _travelling_front(params, "isobaric", model.drag, curv)
    elif (reg == "non-isobaric" and model.drag == "horizontal" and radius is None
          and not model.vertical_transport):
        out = _travelling_front(params, "non-isobaric", "horizontal")
    return dict(out, regime=reg)

