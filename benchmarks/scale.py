"""A colony grown from its founders to a target size: how the cost scales with N (issue 11.5).

    python benchmarks/scale.py [--target 10000] [--config configs/default.toml] [--dtype float32]
                               [--set KEY=VALUE ...] [--json FILE] [--checkpoint FILE.npz [--resume]]

Drives `sim.run.Run` chunk by chunk (one frame of 150 steps at a time, as `simulate`
does, without a file) until the colony holds ``--target`` surface cells (or ``--t-max-h``),
and prints for every frame: simulated time, live and surface cells, capacity, wall time
and CPU time (all threads) of the chunk, cell-steps per second (live cells × steps /
wall), the chunk's re-prunes of the contact list, and the peak resident memory so far.
At the end: the capacity changes and buffer growths (each one a compile), the total wall
time, and a table of cost against N — wall per step binned by N (wall, and CPU time: the
figure to read when other work shared the machine; and re-prunes per 100 steps), with
the exponent of a power-law fit (1 = linear).  A measuring tool, not a test.

A long growth (10^5 cells: hours) can be cut off: ``--checkpoint F.npz`` writes the
run's checkpoint (`sim.checkpoint`, the state a run continues from bit for bit), the
rows and the wall time so far every ``--checkpoint-every`` seconds of wall time (and at
the end), each write atomic; ``--resume`` continues from it, and the totals then count
the wall time of every part.  ``--json`` is rewritten after every frame.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import sys
import time

import numpy as np


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", type=int, default=10_000, help="surface cells to grow to")
    ap.add_argument("--t-max-h", type=float, default=60.0, help="stop at this simulated time regardless (h)")
    ap.add_argument("--config", default="configs/default.toml")
    ap.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", help="write the per-frame rows here (after every frame)")
    ap.add_argument("--checkpoint", help="save the run here (.npz) every --checkpoint-every s of wall time")
    ap.add_argument("--checkpoint-every", type=float, default=600.0, metavar="S")
    ap.add_argument("--resume", action="store_true", help="continue from --checkpoint")
    args = ap.parse_args(argv)
    if args.resume and not (args.checkpoint and os.path.exists(args.checkpoint)):
        ap.error(f"--resume needs an existing --checkpoint file (got {args.checkpoint!r})")

    sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    from biofilm_jax.config import load_config
    from biofilm_jax.sim.run import Run, summarize_cells
    from biofilm_jax.sim import checkpoint

    cfg = load_config(args.config, [f'run.dtype="{args.dtype}"', f"run.t_end_h={args.t_max_h}"] + args.set)
    run = Run(cfg)
    R = float(cfg.params.R)
    rows, events, wall_before = [], [], 0.0
    if args.resume:
        with np.load(args.checkpoint) as z:
            saved = json.loads(str(z["_scale"]))
            carry = run.restore({k: z[k] for k in z.files if k != "_scale"}, saved["attrs"])
        rows, events, wall_before = saved["rows"], [tuple(e) for e in saved["events"]], saved["wall_s"]
        print(f"resumed at t = {float(carry.t) / 3600:.2f} h after {wall_before:.0f} s of earlier wall time", flush=True)
    else:
        carry = run.founders()

    def save(wall_s):
        if args.json:
            with open(args.json + ".tmp", "w") as fh:
                json.dump(dict(rows=rows, events=events, wall_s=wall_s), fh)
            os.replace(args.json + ".tmp", args.json)

    def save_checkpoint(wall_s):
        arrays, attrs = checkpoint.checkpoint(carry, run)
        meta = json.dumps(dict(attrs=attrs, rows=rows, events=events, wall_s=wall_s))
        tmp = args.checkpoint + ".tmp.npz"
        np.savez_compressed(tmp, _scale=np.array(meta), **arrays)  # (~3× smaller: empty slots, the rows)
        os.replace(tmp, args.checkpoint)

    wall0 = time.perf_counter() - wall_before
    compiles = True  # the first chunk of a process compiles its program (a resumed one too)
    last_save = time.perf_counter()
    base_mb = peak_rss_mb()
    print(f"{'t/h':>6} {'alive':>7} {'surface':>7} {'capacity':>8} {'chunk s':>8} {'cpu s':>7} {'ms/step':>8} "
          f"{'cell-steps/s':>12} {'prunes':>6} {'peak MB':>8}", flush=True)
    while float(carry.t) < cfg.run.t_end - 1e-9:
        k = run.steps_left(carry)
        cap, sizes = carry.cells.capacity, (run.pairs_per_slot, run.contacts_per_slot, run.cell_capacity)
        t0, c0 = time.perf_counter(), time.process_time()
        carry = run.advance(carry, k)
        jax.block_until_ready(carry.cells.r)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if carry.cells.capacity != cap:
            events.append((float(carry.t) / 3600, f"capacity {cap} -> {carry.cells.capacity}"))
        new_sizes = (run.pairs_per_slot, run.contacts_per_slot, run.cell_capacity)
        if new_sizes != sizes:
            events.append((float(carry.t) / 3600, f"buffers (pairs/slot, contacts/slot, cell bin) {sizes} -> {new_sizes}"))
        s = summarize_cells(run.frame_cells(carry), R)  # (regridded if outgrown, as `simulate` does)
        row = dict(t_h=float(carry.t) / 3600, alive=s["n_alive"], surface=s["n_surface"],
                   capacity=int(carry.cells.capacity), wall_s=wall, cpu_s=cpu, ms_per_step=1e3 * wall / k,
                   cell_steps_per_s=s["n_alive"] * k / wall, steps=k, prunes=int(run.n_prunes), peak_mb=peak_rss_mb(),
                   recompiled=compiles or carry.cells.capacity != cap or new_sizes != sizes)
        compiles = False
        rows.append(row)
        print(f"{row['t_h']:6.2f} {row['alive']:7d} {row['surface']:7d} {row['capacity']:8d} {wall:8.2f} {cpu:7.2f} "
              f"{row['ms_per_step']:8.2f} {row['cell_steps_per_s']:12.3g} {row['prunes']:6d} {row['peak_mb']:8.0f}"
              + ("  (recompiled)" if row["recompiled"] else ""), flush=True)
        save(time.perf_counter() - wall0)
        if args.checkpoint and time.perf_counter() - last_save > args.checkpoint_every:
            save_checkpoint(time.perf_counter() - wall0)
            last_save = time.perf_counter()
        if s["n_surface"] >= args.target:
            break
    total = time.perf_counter() - wall0
    if args.checkpoint:
        save_checkpoint(total)
    print(f"\nwall {total:.0f} s to t = {rows[-1]['t_h']:.2f} h, {rows[-1]['alive']} cells "
          f"({rows[-1]['surface']} on the surface), peak RSS {peak_rss_mb():.0f} MB "
          f"({1e3 * (peak_rss_mb() - base_mb) / max(1, rows[-1]['alive']):.1f} KB per live cell above the start)")
    print(f"{len(events)} recompiles:")
    for t, what in events:
        print(f"  t = {t:5.2f} h: {what}")
    steady = [r for r in rows if not r["recompiled"] and r["alive"] >= 50]
    if len(steady) >= 4:
        N = np.array([r["alive"] for r in steady], float)
        ms = np.array([r["ms_per_step"] for r in steady])
        # CPU time of the process per step (all threads): what a chunk costs whatever else runs
        cpu_ms = np.array([r["cpu_s"] * r["ms_per_step"] / r["wall_s"] if "cpu_s" in r else np.nan
                           for r in steady])
        # re-prunes of the contact list per 100 steps (a prune costs about one step's work)
        prunes = np.array([100 * r["prunes"] / r["steps"] if "prunes" in r else np.nan for r in steady])
        slope, icpt = np.polyfit(np.log(N), np.log(ms), 1)
        big = N >= 0.1 * N.max()
        slope_big = np.polyfit(np.log(N[big]), np.log(ms[big]), 1)[0] if big.sum() >= 3 else math.nan
        print(f"\ncost against N (frames without a recompile): ms/step ∝ N^{slope:.2f} over all, "
              f"N^{slope_big:.2f} over N ≥ {0.1 * N.max():.0f}")
        edges = np.unique(np.geomspace(N.min(), N.max() + 1, 8).astype(int))
        print(f"{'N range':>15} {'frames':>6} {'ms/step':>8} {'μs per cell-step':>16} {'CPU μs per cell-step':>20}"
              f" {'prunes/100 steps':>16}")
        for lo, hi in zip(edges[:-1], edges[1:]):
            sel = (N >= lo) & (N < hi)
            if sel.any():
                print(f"{lo:7d}-{hi:<7d} {sel.sum():6d} {np.median(ms[sel]):8.2f} {1e3 * np.median(ms[sel] / N[sel]):16.2f}"
                      f" {1e3 * np.nanmedian(cpu_ms[sel] / N[sel]) if np.isfinite(cpu_ms[sel]).any() else np.nan:20.2f}"
                      f" {np.nanmedian(prunes[sel]) if np.isfinite(prunes[sel]).any() else np.nan:16.1f}")
    save(total)


if __name__ == "__main__":
    main()
