"""Throughput of batched runs against the same runs one after another.

    python benchmarks/batch_throughput.py [--sizes 1,4,16] [--hours 4] [--dtype float32] [--repeats 1]

For each batch size B: the default config with seeds 0…B−1, run (a) as one batch
(`sim.sweep.simulate_batch`) and (b) one run at a time (`sim.run.simulate`), each first
once to compile (not timed) and then timed ``--repeats`` times (median, wall clock; the
runs end with host reads of the state, so the time includes every device sync).  Work is
counted in cell-steps: Σ over members and frames of the live cells × the steps of a
frame.  Prints cell-steps/s for both and their ratio (> 1: the batch is faster per member).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import numpy as np

from biofilm_jax.config import load_config
from biofilm_jax.io import RunFile
from biofilm_jax.sim.run import simulate
from biofilm_jax.sim.sweep import simulate_batch


def cell_steps(paths, steps_per_frame: int) -> int:
    return int(sum(np.sum(RunFile(p).counts[1:]) for p in paths) * steps_per_frame)


def timed(fn, repeats: int) -> float:
    fn()  # compile (and warm the caches)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,4,16")
    ap.add_argument("--hours", type=float, default=4.0)
    ap.add_argument("--dtype", default="float32")
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    print(f"default config, {args.hours:g} h, {args.dtype}; cell-steps/s (median of {args.repeats}, compile apart)")
    print(f"{'B':>4} {'cells/member':>13} {'batch':>12} {'one by one':>12} {'ratio':>7} {'batch s':>9} {'serial s':>9}")
    for B in [int(s) for s in args.sizes.split(",")]:
        cfgs = [load_config("configs/default.toml", [f"run.t_end_h={args.hours}", f"run.dtype=\"{args.dtype}\"",
                                                    f"run.seed={s}"]) for s in range(B)]
        with tempfile.TemporaryDirectory() as d:
            calls = iter(range(10**6))  # a fresh directory per call (an existing one would resume)
            t_batch = timed(lambda: simulate_batch(cfgs, f"{d}/batch{next(calls)}", progress=False), args.repeats)
            paths = [f"{d}/batch0/member {k}.h5" for k in range(B)]
            work = cell_steps(paths, int(round(cfgs[0].run.frame_interval / cfgs[0].run.dt)))
            cells = np.mean([RunFile(p).counts[-1] for p in paths])
            t_serial = timed(lambda: [simulate(c, f"{d}/one_{k}.h5", progress=False) for k, c in enumerate(cfgs)],
                             args.repeats)
        print(f"{B:>4} {cells:>13.0f} {work / t_batch:>12.3g} {work / t_serial:>12.3g} {t_serial / t_batch:>7.2f} "
              f"{t_batch:>9.1f} {t_serial:>9.1f}", flush=True)


if __name__ == "__main__":
    main()
