"""Fit one parameter to a measured verticalization onset (issue 13, Build 4).

Loss: L(θ) = ((J_σ(θ) − T)/1 h)², with J_σ the smoothed ensemble-mean onset
(`estimators.smoothed`, eq. 4: value and slope from the same 2KM runs, the draws ε
fixed for the whole fit) and T the target onset (s); θ = ln P.  Optimiser: optax
Adam (β1 = 0.5: little momentum, the slope is noisy; β2 = 0.9: the step scale
follows the recent gradients — with the default 0.999 the large clipped gradient of
a far start kept the steps at ~1/5 of the rate near the root, and a fit from 2× did
not converge in 15 iterations) on θ, the gradient
dL/dθ = 2 (J_σ − T) ĝ / (1 h)² clipped to norm ``clip``, the learning rate decaying
by ``decay`` per iteration (Adam's steps have size ~lr whatever the residual, so a
decaying rate is what lets the iterate settle).  θ is kept inside ``bounds``
(factors of the config's value).

Stops when |J_σ − T| is within max(``tol_s``, the standard error of J_σ over the
seeds): further steps would chase seed noise.  The fitted value's statistical
uncertainty is the delta-method one, σ_θ = SE(J_σ)/|ĝ| (the seed spread of the
onset turned into θ through the slope); relative uncertainty of P ≈ σ_θ.

Raises `FitError` for a target outside (0, horizon), when the iterate sits on a
bound with the residual keeping its sign (the target is unreachable there), and when
``max_iter`` iterations do not converge (the message gives the last onset).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable

import numpy as np
import optax

from .estimators import draws, smoothed
from .gradients import Ensemble, FitError

__all__ = ["FitResult", "fit_onset", "check_target"]

HOUR = 3600.0


@dataclasses.dataclass
class FitResult:
    """A fit's outcome: the parameter's name, fitted value (and θ = ln value), their
    uncertainty σ_θ (relative, from the seed spread), target (s), convergence,
    iterations, wall time (s) and one record per iteration (`history`)."""

    param: str
    value: float
    theta: float
    theta_se: float
    target_s: float
    converged: bool
    iterations: int
    wall_s: float
    history: list

    @property
    def value_interval(self):
        """value·exp(∓σ_θ): the 1σ interval of the fitted value."""
        return self.value * math.exp(-self.theta_se), self.value * math.exp(self.theta_se)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["value_interval"] = list(self.value_interval)
        return d


def check_target(ens: Ensemble, target_s: float):
    """A clear `FitError` unless 0 < target < the ensemble's horizon."""
    if not (isinstance(target_s, (int, float)) and math.isfinite(target_s)) or target_s <= 0:
        raise FitError(f"target onset {target_s!r} s is not allowed: must be a positive number of hours")
    if target_s >= ens.horizon_s:
        raise FitError(f"target onset {target_s / HOUR:.3g} h is unreachable within the horizon of "
                       f"{ens.horizon_s / HOUR:.3g} h: raise the horizon")


def _record(k, theta, e, target_s, loss, wall):
    return dict(iteration=k, theta=float(theta), value=math.exp(theta), onset_h=e.value / HOUR,
                onset_se_h=e.value_se / HOUR, grad_h=e.grad / HOUR, grad_se_h=e.grad_se / HOUR,
                target_h=target_s / HOUR, loss=loss, time_s=wall)


def fit_onset(ens: Ensemble, target_s: float, start: float | None = None, *, sigma: float = 0.2,
              n_draws: int = 1, learning_rate: float = 0.15, decay: float = 0.93, clip: float = 1.0,
              max_iter: int = 25, tol_s: float = 60.0, bounds=(0.1, 10.0),
              callback: Callable | None = None, strict: bool = True) -> FitResult:
    """Fit ``ens.param`` so that the smoothed ensemble-mean onset equals ``target_s`` (s).

    Args:
      ens: the `Ensemble` (seeds, horizon, parameter).
      start: starting value of the parameter (its units; default the config's).
      sigma, n_draws: smoothing scale (in ln P) and draws per member of eq. (4).
      learning_rate, decay, clip: Adam's initial rate (in ln P), its decay per
        iteration, the gradient clip.
      max_iter: at most this many gradient evaluations; tol_s: residual tolerance (s).
      bounds: (lo, hi) factors of the config's value the iterate stays within.
      callback: called with each iteration's record (dict) — the CLI's progress line.
      strict: raise `FitError` when ``max_iter`` iterations do not converge (else
        return the result with ``converged`` False).
    """
    check_target(ens, target_s)
    lo, hi = ens.theta0 + math.log(bounds[0]), ens.theta0 + math.log(bounds[1])
    theta = ens.theta0 if start is None else math.log(float(start))
    if not lo <= theta <= hi:
        raise FitError(f"start {math.exp(theta):.4g} is outside the bounds {bounds} x the config's {ens.param}")
    eps = draws(ens.size, n_draws)
    opt = optax.chain(optax.clip_by_global_norm(clip),
                      optax.adam(optax.exponential_decay(learning_rate, 1, decay), b1=0.5, b2=0.9))
    state = opt.init(np.float64(theta))
    history, t_start, on_bound, converged = [], time.time(), 0, False
    for k in range(max_iter):
        t0 = time.time()
        e = smoothed(ens, theta, sigma, eps)
        resid = e.value - target_s
        loss = (resid / HOUR) ** 2
        history.append(_record(k, theta, e, target_s, loss, time.time() - t0))
        if callback is not None:
            callback(history[-1])
        if abs(resid) <= max(tol_s, e.value_se):
            converged = True
            break
        on_bound = on_bound + 1 if theta in (lo, hi) else 0
        if on_bound >= 2:
            raise FitError(f"target onset {target_s / HOUR:.3g} h is unreachable: at {ens.param} = "
                           f"{math.exp(theta):.4g} (a bound) the onset is {e.value / HOUR:.3g} h")
        grad = np.float64(2.0 * resid * e.grad / HOUR**2)
        updates, state = opt.update(grad, state)
        theta = float(np.clip(theta + float(updates), lo, hi))
    last = history[-1]
    if strict and not converged:
        raise FitError(f"no convergence in {max_iter} iterations: onset {last['onset_h']:.3f} h against the target "
                       f"{target_s / HOUR:.3f} h at {ens.param} = {last['value']:.4g}; the target may be "
                       "unreachable, or raise --max-iter")
    theta_se = last["onset_se_h"] / max(abs(last["grad_h"]), 1e-12)
    return FitResult(param=ens.param, value=math.exp(last["theta"]), theta=last["theta"], theta_se=theta_se,
                     target_s=float(target_s), converged=converged, iterations=len(history),
                     wall_s=time.time() - t_start, history=history)
