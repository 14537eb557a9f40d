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

      ĝ = (1/KM) Σ_km ε_km [t_k(θ + σε_km) − t_k(θ − σε_km)] / (2σ),          (4)

  unbiased for dJ_σ/dθ (E[ε²] = 1 for a J linear on the scale σ); the mean of the
  pair averages is the matching estimate of J_σ(θ).  Cost: 2KM runs, value included.
* `finite_difference` — the reference: central differences of J with step h on the
  same members, (J(θ+h) − J(θ−h))/2h, standard error from the paired per-member
  differences (2K runs per step h).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .gradients import Ensemble

__all__ = ["Estimate", "pathwise", "smoothed", "finite_difference", "draws"]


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
    g_k = (e.reshape(K, M) * (t_on[0] - t_on[1]) / (2 * sigma)).mean(1)
    v_k = (0.5 * (t_on[0] + t_on[1])).mean(1)
    return Estimate("smoothed", float(theta), float(v_k.mean()), _se(v_k), float(g_k.mean()), _se(g_k),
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
