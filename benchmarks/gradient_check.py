"""Gradient of the ensemble-mean onset against finite differences (issue 13).

Prints, for the default config (float64, all pairs, `fit.gradients.Ensemble`):

1. the sign check of the single-cell threshold: ∂p_t/∂Σ0 (S36, corrected), ∂b3/∂Σ0
   (S40) and ∂δ0²/∂Σ0 (S13) by autodiff at ℓ0 and ℓ_div;
2. the per-seed pathwise tangent d f/d ln Σ0 of the soft vertical fraction against a
   central difference (step 2 %) of the same seed, at horizons 2.5–4 h (chaos);
3. the gradient-vs-FD table at several Σ0: central FD of the ensemble mean onset with
   several steps h, the smoothed (ES) estimator, the pathwise estimator;
4. the cost of a forward ensemble, a jvp ensemble and one smoothed gradient.

5. with ``--fit``, only the synthetic full-size fit instead: the target is the mean
   onset of seeds 100..100+K−1 at Σ0_true = ``--true-factor`` × default, fitted with
   seeds 0..K−1 from starts 0.5× and 2× Σ0_true (table: start, fitted Σ0, Σ0_true,
   iterations, wall time).

Usage: .venv/bin/python benchmarks/gradient_check.py [--seeds 32] [--factors 1,1.4,2] [--no-chaos]
       [--steps 0.1,0.2] [--sigma 0.2[,0.1,...]] [--curve 0.5,1,2] [--pathwise-seeds 4] [--json out.json]
       .venv/bin/python benchmarks/gradient_check.py --fit [--seeds 32] [--true-factor 2]
The slope of J on the scale sigma from a scan (the reference for the smoothed
estimator) is benchmarks/onset_scan.py.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import jax
import numpy as np

from biofilm_jax.config import load_config
from biofilm_jax.fit import estimators as est
from biofilm_jax.fit.gradients import Ensemble
from biofilm_jax.models.stability.closed import b3_S40, p_t_S36
from biofilm_jax.params import delta0_from_sigma0


def threshold_signs(p):
    rows = []
    for l in (float(p.l0), float(p.l_div)):
        R, E, S = float(p.R), float(p.E_surface), float(p.Sigma0)
        dp = float(jax.grad(lambda s: p_t_S36(l, R, E, s))(S)) * S
        db = float(jax.grad(lambda s: b3_S40(l, R, E, s))(S)) * S
        dd = float(jax.grad(lambda s: delta0_from_sigma0(s, R, E) ** 2)(S)) * S
        rows.append(dict(l=l, p_t=float(p_t_S36(l, R, E, S)), dp_t_dlnS=dp, db3_dlnS=db, ddelta0sq_dlnS=dd))
        print(f"  l = {l:.2f} um: p_t = {rows[-1]['p_t']:.4g} pN/um, dp_t/dlnS0 = {dp:+.4g}, "
              f"db3/dlnS0 = {db:+.4g} pN um, d(delta0^2)/dlnS0 = {dd:+.3g} um^2")
    return rows


def _warm(f):
    """(result, seconds) of f() run twice: the second, compiled, timed (block_until_ready)."""
    jax.block_until_ready(f())
    t0 = time.time()
    out = jax.block_until_ready(f())
    return out, time.time() - t0


def chaos_table(cfg, seeds, horizons_h, h=0.02):
    ens = Ensemble(cfg, seeds, horizon_s=max(horizons_h) * 3600, stop_at_onset=False, capacity=CAPACITY)
    th = ens.theta0
    out, t_fwd = _warm(lambda: ens.runs(th))
    (out, tan), t_jvp = _warm(lambda: ens.tangents(th))
    plus, minus = ens.runs(th + h), ens.runs(th - h)
    rows = []
    t = np.asarray(ens.t) / 3600
    for H in horizons_h:
        k = int(np.argmin(abs(t - H)))
        g = np.asarray(tan.soft)[:, k]
        fd = (np.asarray(plus.soft)[:, k] - np.asarray(minus.soft)[:, k]) / (2 * h)
        rows.append(dict(horizon_h=float(t[k]), tangent=g.tolist(), fd=fd.tolist(), fd_sd=float(np.std(fd, ddof=1))))
        print(f"  {t[k]:4.2f} h  tangent " + " ".join(f"{x:9.2e}" for x in g) + "   FD " + " ".join(f"{x:+6.2f}" for x in fd))
    return rows, t_fwd, t_jvp, ens


#: Horizons (h) of the per-seed tangent table.
CHAOS_H = (2.5, 3.0, 3.5, 4.0)
#: Cell slots of the last capacity phase (a 4.5-h colony holds ~200 cells).
CAPACITY = 256


def forward_curve(cfg, seeds, factors, horizon_h):
    """The ensemble-mean onset J and its seed spread at each factor x default Sigma0."""
    ens = Ensemble(cfg, seeds, horizon_s=horizon_h * 3600, capacity=CAPACITY)
    rows = []
    for fac in factors:
        out = ens.runs(ens.theta0 + math.log(fac))
        reached = np.asarray(out.reached) > 0.5
        t_k = np.asarray(out.t_on)[reached] / 3600
        if len(t_k) < 2:
            print(f"  {fac:4.2f}x  {len(t_k)} of {ens.size} seeds reach the onset within {horizon_h} h", flush=True)
            continue
        rows.append(dict(factor=fac, reached=int(reached.sum()), mean_h=float(t_k.mean()), sd_h=float(t_k.std(ddof=1)),
                         se_h=float(t_k.std(ddof=1) / math.sqrt(len(t_k))), per_member_h=t_k.tolist()))
        print(f"  {fac:4.2f}x  J = {t_k.mean():6.3f} +- {rows[-1]['se_h']:5.3f} h  (per-seed sd {rows[-1]['sd_h']:.3f} h; "
              f"{rows[-1]['reached']} of {ens.size} seeds reach it)",
              flush=True)
    return rows


def gradient_table(cfg, seeds, factors, steps, sigmas, horizon_h):
    ens = Ensemble(cfg, seeds, horizon_s=horizon_h * 3600, capacity=CAPACITY)
    rows = []
    t_es = None
    _, t_fwd = _warm(lambda: ens.onsets(ens.theta0))
    print(f"  (a forward ensemble of {ens.size} members to their onsets: {t_fwd:.1f} s compiled)", flush=True)
    for fac in factors:
        th = ens.theta0 + math.log(fac)
        ests = [est.finite_difference(ens, th, h) for h in steps]
        for sigma in sigmas:
            t0 = time.time()
            ests.append(est.smoothed(ens, th, sigma))
            t_es = time.time() - t0
        for e in ests:
            rows.append(dict(factor=fac, **e.to_dict()))
            print(f"  {fac:4.2f}x  {e.method:<18} J = {e.value / 3600:6.3f} +- {e.value_se / 3600:5.3f} h   "
                  f"dJ/dlnS0 = {e.grad / 3600:+7.3f} +- {e.grad_se / 3600:5.3f} h   ({e.n_runs} runs)", flush=True)
    return rows, dict(smoothed_s=t_es, forward_s=t_fwd)


def fit_table(cfg, K, true_factor, sigma, horizon_h):
    from biofilm_jax.fit import fit_onset

    target_ens = Ensemble(cfg, range(100, 100 + K), horizon_s=horizon_h * 3600, capacity=CAPACITY)
    s_true = float(cfg.params.Sigma0) * true_factor
    t0 = time.time()
    t_target = target_ens.onsets(math.log(s_true))
    target = float(t_target.mean())
    print(f"  target: {target / 3600:.3f} +- {t_target.std(ddof=1) / math.sqrt(K) / 3600:.3f} h at Sigma0_true = "
          f"{s_true:.5g} pN/um (seeds 100..{99 + K}, {time.time() - t0:.0f} s)", flush=True)
    ens = Ensemble(cfg, range(K), horizon_s=horizon_h * 3600, capacity=CAPACITY)
    rows = []
    for start in (0.5, 2.0):
        line = lambda r: print(f"    iter {r['iteration']:2d} Sigma0 {r['value']:.5g} onset {r['onset_h']:.3f} h "  # noqa: E731
                               f"slope {r['grad_h']:+.3f} +- {r['grad_se_h']:.3f} h  {r['time_s']:.0f} s", flush=True)
        res = fit_onset(ens, target, start=start * s_true, sigma=sigma, callback=line, strict=False)
        rows.append(dict(start=start * s_true, fitted=res.value, true=s_true, rel_err=res.value / s_true - 1,
                         rel_se=res.theta_se, iterations=res.iterations, wall_s=res.wall_s, converged=res.converged))
        print(f"  start {start * s_true:.5g}  fitted {res.value:.5g} (+-{100 * res.theta_se:.1f} %)  true {s_true:.5g}  "
              f"error {100 * (res.value / s_true - 1):+.1f} %  {res.iterations} iterations  {res.wall_s:.0f} s  "
              f"converged {res.converged}", flush=True)
    return dict(target_s=target, rows=rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="configs/default.toml")
    ap.add_argument("--seeds", type=int, default=32)
    ap.add_argument("--factors", default="1,1.4,2")
    ap.add_argument("--steps", default="0.1,0.2")
    ap.add_argument("--sigma", default="0.2", help="smoothing scale(s) in ln Sigma0 (comma-separated; the fit uses the first)")
    ap.add_argument("--curve", default="", help="factors of the forward curve J(Sigma0), e.g. 0.5,0.7,1,1.4,2,2.8,4")
    ap.add_argument("--horizon-h", type=float, default=4.5)
    ap.add_argument("--pathwise-seeds", type=int, default=4)
    ap.add_argument("--json")
    ap.add_argument("--fit", action="store_true")
    ap.add_argument("--no-chaos", action="store_true", help="skip parts 1, 2 and 4 (the gradient table only)")
    ap.add_argument("--true-factor", type=float, default=2.0)
    a = ap.parse_args(argv)
    cfg = load_config(a.config, ["run.dtype=float64"])
    if a.fit:
        print(f"5. synthetic fit, {a.seeds} seeds, Sigma0_true = {a.true_factor} x default:")
        out = fit_table(cfg, a.seeds, a.true_factor, float(a.sigma.split(",")[0]), a.horizon_h)
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(out, fh, indent=1)
        return
    signs = chaos = None
    if not a.no_chaos:
        print("1. single-cell threshold vs Sigma0 (corrected S36, S40, S13), per unit ln Sigma0:")
        signs = threshold_signs(cfg.params)
        print(f"2. per-seed pathwise tangent df/dlnS0 vs central FD (h = 0.02), seeds 0..{a.pathwise_seeds - 1}:")
        chaos, t_fwd, t_jvp, _ = chaos_table(cfg, range(a.pathwise_seeds), CHAOS_H)
    curve = None
    if a.curve:
        print(f"3a. forward curve, seeds 0..{a.seeds - 1}:")
        curve = forward_curve(cfg, range(a.seeds), [float(x) for x in a.curve.split(",")], a.horizon_h)
    print(f"3. ensemble-mean onset J and its slope, seeds 0..{a.seeds - 1}:")
    factors = [float(x) for x in a.factors.split(",")]
    steps = [float(x) for x in a.steps.split(",")]
    sigmas = [float(x) for x in a.sigma.split(",")]
    grads, t_es = gradient_table(cfg, range(a.seeds), factors, steps, sigmas, a.horizon_h)
    if a.no_chaos:
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(dict(curve=curve, gradients=grads, cost=t_es), fh, indent=1)
        return
    per_run_fwd = t_fwd / a.pathwise_seeds
    print(f"4. cost ({max(CHAOS_H):g}-h runs to the horizon, compiled, this machine): forward {per_run_fwd:.1f} s per member, jvp {t_jvp / a.pathwise_seeds:.1f} s "
          f"per member ({t_jvp / t_fwd:.2f}x), smoothed gradient (value included, to the onsets) "
          f"{t_es['smoothed_s']:.1f} s for {a.seeds} members ({t_es['smoothed_s'] / t_es['forward_s']:.2f}x their forward "
          "ensemble)")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(dict(signs=signs, chaos=chaos, curve=curve, gradients=grads, cost=dict(
                forward_s_per_member=per_run_fwd, jvp_over_forward=t_jvp / t_fwd,
                smoothed_over_forward=t_es['smoothed_s'] / t_es['forward_s'])), fh, indent=1)


if __name__ == "__main__":
    main()
