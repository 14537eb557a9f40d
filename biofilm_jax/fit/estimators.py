"""Estimators of the gradient of the ensemble-mean onset (issue 13, Build 3).

The objective is the ensemble mean of the smooth onset (`onset.smooth_onset`) over a
fixed set of K seeds (common random numbers),

    J(θ) = (1/K) Σ_k t_k(θ),   θ = ln P,                                   (3)

in s.  Tilting is an instability: a member's t_k(θ) is continuous but varies on
scales of θ far below any useful step (round-off changes it by minutes), so dJ/dθ in
the strict sense is not useful and every estimator below targets the slope of J on
a finite scale.  Each returns an `Estimate` (value and slope with standard errors
from the seed spread, per-member slopes, runs used).

* `pathwise` — the mean over members of the forward-mode tangent dt_k/dθ
  (``jax.jvp`` through the whole run; the implicit-function formula of `onset`).
  Through the onset the tangent grows like exp(λt) and is useless (measured:
  |dt_k/dθ| ~ 1e30–1e86 s at the default Σ0; docs/fit.md).
* `smoothed` — the gradient of the Gaussian-smoothed objective
  J_σ(θ) = E_ε J(θ + σε), ε ~ N(0, 1), by antithetic evolution strategies with
  common random numbers: member k gets M fixed draws ε_km and

      ĝ = Σ_km ε_km [t_k(θ + σε_km) − t_k(θ − σε_km)] / (2σ Σ_km ε_km²),       (4)

  self-normalised: the textbook form divides by KM instead of Σ ε², which is unbiased
  only on average over the draws (E[ε²] = 1) — for the *fixed* draws of a fit it
  scales the slope by the sample mean of ε², 0.66 for the 32 draws of `draws(32)`
  (measured: every slope 34 % low against the scan's, docs/fit.md).  (4) is the
  least-squares slope of the antithetic differences on ε: exact for a J linear on the
  scale σ whatever the draws.  The mean of the pair averages is the matching estimate
  of J_σ(θ).  Cost: 2KM runs, value included.
* `finite_difference` — central differences of J with step h on the same members,
  (J(θ+h) − J(θ−h))/2h, standard error from the paired per-member differences (2K
  runs per step h).  Where J has structure on the scale h (it does at 1.4× the
  default Σ0, docs/fit.md) this is the slope of J on the scale h, not of J_σ;
* `weighted_slope` — the reference for `smoothed`: a scan of J on a grid θ + d,
  |d| ≤ 2σ in steps of σ/4 (the same members), and the Gaussian-weighted
  least-squares slope

      ĝ_LS = Σ_d w_d (d − d̄) J(θ+d) / Σ_d w_d (d − d̄)²,   w_d = exp(−d²/2σ²),     (6)

  the slope of J on the scale σ (for a quadratic J it is J'(θ) = dJ_σ/dθ exactly),
  every member's slope linear in its onsets, so the error is their spread.  The same
  scan gives the central differences for every h on the grid (`scan_slopes`): the
  plateau check.  Why not a finite difference of J_σ with the Gaussian average done by
  quadrature: J has sharp structure common to every seed (docs/fit.md), which a few
  quadrature nodes do not average — that difference had no plateau (+0.63 ± 0.16 at
  h = 0.05 against −0.63 ± 0.07 at h = 0.1 at the default Σ0).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .gradients import Ensemble

__all__ = ["Estimate", "pathwise", "smoothed", "finite_difference", "weighted_slope", "scan", "scan_slopes", "draws"]


@dataclasses.dataclass
class Estimate:
    """An estimate at θ: value J (s) and slope dJ/dθ (s per unit ln P), their
    standard errors over the members (K), the per-member slopes (K,), runs used."""

    method: str
    theta: float
    value: float
    value_se: float
    grad: float
    grad_se: float
    per_member: np.ndarray
    member_values: np.ndarray
    n_runs: int

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["per_member"] = [float(x) for x in self.per_member]
        d["member_values"] = [float(x) for x in self.member_values]
        return d


def _se(x) -> float:
    x = np.asarray(x, float)
    return float(np.std(x, ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan")


def draws(n_members: int, n_draws: int = 1, seed: int = 0) -> np.ndarray:
    """The fixed N(0, 1) draws ε_km of (4), (K, M): common to every θ of a fit."""
    return np.random.default_rng(seed).standard_normal((n_members, n_draws))


def pathwise(ens: Ensemble, theta: float) -> Estimate:
    """Mean forward-mode tangent dt_k/dθ (1 jvp run per member)."""
    out, tan = ens.tangents(theta)
    ens.require_reached(out, theta, None)
    t_k, g_k = np.asarray(out.t_on), np.asarray(tan.t_on)
    return Estimate("pathwise", float(theta), float(t_k.mean()), _se(t_k), float(g_k.mean()), _se(g_k),
                    g_k, t_k, ens.size)


def smoothed(ens: Ensemble, theta: float, sigma: float = 0.1, eps=None) -> Estimate:
    """Antithetic ES (4) with smoothing scale σ (in ln P) and draws ε (K, M) (`draws`)."""
    eps = draws(ens.size, 1) if eps is None else np.asarray(eps, float).reshape(ens.size, -1)
    K, M = eps.shape
    members = np.repeat(np.arange(K), M)
    e = eps.reshape(-1)
    thetas = np.concatenate([theta + sigma * e, theta - sigma * e])
    t_on = ens.onsets(thetas, np.concatenate([members, members])).reshape(2, K, M)
    g_k = (e.reshape(K, M) * (t_on[0] - t_on[1]) / (2 * sigma)).mean(1) / np.mean(e * e)  # (4), per member
    v_k = (0.5 * (t_on[0] + t_on[1])).mean(1)
    return Estimate(f"smoothed(s={sigma:g})", float(theta), float(v_k.mean()), _se(v_k), float(g_k.mean()), _se(g_k),
                    g_k, v_k, 2 * K * M)


def finite_difference(ens: Ensemble, theta: float, h: float) -> Estimate:
    """Central difference of (3) with step h (in ln P) on all members (2K runs)."""
    K = ens.size
    members = np.concatenate([np.arange(K), np.arange(K)])
    t_on = ens.onsets(np.concatenate([np.full(K, theta + h), np.full(K, theta - h)]), members).reshape(2, K)
    g_k = (t_on[0] - t_on[1]) / (2 * h)
    v_k = 0.5 * (t_on[0] + t_on[1])
    return Estimate(f"fd(h={h:g})", float(theta), float(v_k.mean()), _se(v_k), float(g_k.mean()), _se(g_k),
                    g_k, v_k, 2 * K)



def scan(ens: Ensemble, theta: float, offsets) -> np.ndarray:
    """Onsets (P, K) s of every member at θ + d for the P offsets d (P·K runs)."""
    d = np.asarray(offsets, float)
    K = ens.size
    return ens.onsets(np.repeat(theta + d, K), np.tile(np.arange(K), len(d))).reshape(len(d), K)


def scan_slopes(offsets, t, sigma: float):
    """Per-member slopes from a `scan` t (P, K) at symmetric offsets d (P,): the central
    differences {h: (K,)} for every h = d > 0 with −d also scanned, and the
    Gaussian-weighted least-squares slope (6) with weights exp(−d²/2σ²), (K,)."""
    d = np.asarray(offsets, float)
    fd = {}
    for i in range(len(d)):
        j = int(np.argmin(abs(d + d[i])))
        if d[i] > 1e-12 and abs(d[j] + d[i]) < 1e-9:
            fd[round(float(d[i]), 6)] = (t[i] - t[j]) / (2 * d[i])
    w = np.exp(-0.5 * (d / sigma) ** 2)
    x = d - np.sum(w * d) / np.sum(w)
    return fd, np.einsum("p,pk->k", w * x, t) / np.sum(w * x * x)


def weighted_slope(ens: Ensemble, theta: float, sigma: float, span: float | None = None,
                   step: float | None = None) -> Estimate:
    """The Gaussian-weighted LS slope (6) of the ensemble mean from a scan of θ ± ``span``
    (default 2σ) in steps of ``step`` (default σ/4): the reference for `smoothed` at
    the same σ ((2·span/step + 1)·K runs)."""
    span = 2 * sigma if span is None else span
    step = sigma / 4 if step is None else step
    n = int(round(span / step))
    d = np.arange(-n, n + 1) * step
    t = scan(ens, theta, d)
    _, g_k = scan_slopes(d, t, sigma)
    v_k = t[n]
    return Estimate(f"scan-ls(s={sigma:g})", float(theta), float(v_k.mean()), _se(v_k), float(g_k.mean()),
                    _se(g_k), g_k, v_k, t.size)
