"""The ensemble-mean onset J(ln Σ0) on a fine grid, and the slopes it gives (issue 13).

For each factor F (× default Σ0): J at θ_F + d, d = −D..D in steps of ``--step``, on the
same seeds (common random numbers), float64, each run to its onset.  From one scan:

* central differences (J(θ+h) − J(θ−h))/2h for every h = step, 2·step, …, D — the
  plateau check;
* the Gaussian-weighted least-squares slope with weights exp(−d²/2σ²) (eq. 6 of
  `fit.estimators`) — the slope of J on the scale σ (exact for a quadratic J), the
  reference for the smoothed (ES) estimator with the same σ;
* the ES estimate itself (`fit.estimators.smoothed`, σ) on the same members.

Every slope's standard error comes from the spread of the per-member slopes (each is
linear in that member's onsets).

Usage: .venv/bin/python benchmarks/onset_scan.py [--factors 1,1.4,2] [--seeds 32] [--span 0.4]
       [--step 0.05] [--sigma 0.2] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from biofilm_jax.config import load_config
from biofilm_jax.fit import Ensemble, smoothed
from biofilm_jax.fit.estimators import scan, scan_slopes

HOUR = 3600.0


def mean_se(x):
    return float(np.mean(x)), float(np.std(x, ddof=1) / math.sqrt(len(x)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="configs/default.toml")
    ap.add_argument("--factors", default="1,1.4,2")
    ap.add_argument("--seeds", type=int, default=32)
    ap.add_argument("--span", type=float, default=0.4)
    ap.add_argument("--step", type=float, default=0.05)
    ap.add_argument("--sigma", type=float, default=0.2)
    ap.add_argument("--horizon-h", type=float, default=4.5)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    cfg = load_config(a.config, ["run.dtype=float64"])
    ens = Ensemble(cfg, range(a.seeds), horizon_s=a.horizon_h * HOUR, capacity=256)
    K = ens.size
    n = int(round(a.span / a.step))
    d = np.arange(-n, n + 1) * a.step
    out = []
    for fac in (float(x) for x in a.factors.split(",")):
        t0 = time.time()
        th = ens.theta0 + math.log(fac)
        t = scan(ens, th, d) / HOUR
        fd, ls = scan_slopes(d, t, a.sigma)
        es = smoothed(ens, th, a.sigma)
        rows = dict(factor=fac, d=d.tolist(), J=t.mean(1).tolist(), J_se=(t.std(1, ddof=1) / math.sqrt(K)).tolist(),
                    fd={str(h): mean_se(g) for h, g in fd.items()}, ls=mean_se(ls),
                    es=(es.grad / HOUR, es.grad_se / HOUR), es_value=(es.value / HOUR, es.value_se / HOUR),
                    runs=len(d) * K + es.n_runs, wall_s=time.time() - t0)
        out.append(rows)
        print(f"{fac:g} x default Sigma0 ({rows['runs']} runs, {rows['wall_s']:.0f} s):")
        print("  J(d): " + " ".join(f"{x:.3f}" for x in rows["J"]))
        for h, (g, se) in rows["fd"].items():
            print(f"  central difference h = {float(h):.2f}: {g:+.3f} +- {se:.3f} h per unit ln Sigma0")
        print(f"  Gaussian-weighted LS slope (sigma = {a.sigma:g}): {rows['ls'][0]:+.3f} +- {rows['ls'][1]:.3f}")
        print(f"  smoothed (ES) estimate      (sigma = {a.sigma:g}): {rows['es'][0]:+.3f} +- {rows['es'][1]:.3f}",
              flush=True)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
