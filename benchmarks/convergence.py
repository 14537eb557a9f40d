"""Work–precision of the time-stepping schemes on a short colony run.

For each scheme and step dt, run the same colony (same seed) to t_end and
compare with a reference run (semi-implicit, the smallest dt): the RMS
position difference of the cells present in both (matched by id, in units of
R), the difference in vertical fraction of surface cells, the cell count, and
the wall time (compile excluded: each configuration is run twice and the
second is timed).

    python benchmarks/convergence.py --mode quasi3d --t-end-h 3.5 --dts 0.25,0.5,1,2,4,8
"""

import argparse
import dataclasses
import time

import numpy as np

from biofilm_jax.config import load_config
from biofilm_jax.errors import NonFiniteStateError, StepTooLargeError
from biofilm_jax.sim.run import simulate


def run(cfg, scheme, dt, tol=1e-3):
    c = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, scheme=scheme, dt=dt, tol=tol))
    simulate(c, None, progress=False)  # compile
    t = time.perf_counter()
    res = simulate(c, None, progress=False)
    return res, time.perf_counter() - t


def compare(res, ref, R):
    a, b = res.cells, ref.cells
    common, ia, ib = np.intersect1d(a["id"], b["id"], return_indices=True)
    d = np.linalg.norm(a["r"][ia] - b["r"][ib], axis=1) / R
    dn = np.abs(np.abs(a["n"][ia, 2]) - np.abs(b["n"][ib, 2]))
    return len(common), float(np.sqrt(np.mean(d**2))) if len(d) else np.nan, float(dn.max()) if len(dn) else np.nan


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=None)
    ap.add_argument("--mode", default="quasi3d")
    ap.add_argument("--t-end-h", type=float, default=3.5)
    ap.add_argument("--dts", default="0.25,0.5,1,2,4,8")
    ap.add_argument("--schemes", default="semi_implicit,euler")
    ap.add_argument("--dtype", default="float64")
    ap.add_argument("--angle-sd", type=float, default=0.05)
    ap.add_argument("--adaptive", default="10:1e-3,10:3e-4", help="dt:tol pairs for the adaptive scheme")
    args = ap.parse_args()
    cfg = load_config(args.config, [f'model.mode="{args.mode}"', f"run.t_end_h={args.t_end_h}",
                                    f'run.dtype="{args.dtype}"', "run.frame_interval_min=30",
                                    f"run.division_angle_sd_rad={args.angle_sd}"])
    dts = [float(x) for x in args.dts.split(",")]
    R = float(cfg.params.R)
    ref, _ = run(cfg, "semi_implicit", min(dts) / 2)
    print(f"reference: semi_implicit dt = {min(dts) / 2:g} s: {ref.summary['n_alive']} cells, "
          f"vertical fraction {ref.summary['vertical_fraction']:.4f}")
    print(f"{'scheme':>14} {'dt/s':>6} {'cells':>6} {'matched':>7} {'rms dr/R':>10} {'max d|nz|':>9} "
          f"{'vert.frac':>9} {'wall/s':>7}")
    cases = [(s, dt, None) for s in args.schemes.split(",") for dt in dts]
    cases += [("adaptive", float(a.split(":")[0]), float(a.split(":")[1])) for a in args.adaptive.split(",") if a]
    for scheme, dt, tol in cases:
        if True:
            try:
                res, wall = run(cfg, scheme, dt, tol or 1e-3)
            except (NonFiniteStateError, StepTooLargeError) as e:
                print(f"{scheme:>14} {dt:6g}  failed: {str(e)[:70]}")
                continue
            m, rms, dnz = compare(res, ref, R)
            name = scheme if tol is None else f"adaptive {tol:g}"
            print(f"{name:>14} {dt:6g} {res.summary['n_alive']:6d} {m:7d} {rms:10.2e} {dnz:9.2e} "
                  f"{res.summary['vertical_fraction']:9.4f} {wall:7.2f}")


if __name__ == "__main__":
    main()
