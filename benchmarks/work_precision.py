"""Work–precision of the time-stepping schemes (issue 11, item 3): a table, a figure.

Two studies, each resumable (runs already on disk are reused):

  trajectories  (a) one colony grown before the onset (default 3 h, float64, quasi-3D),
                by every scheme at several dt, against a tight float64 reference
                (`extrapolated` at dt = 0.0625 s): the RMS distance of the cells' centres
                (matched by id: growth is exact and divisions happen at the same times in
                every run, so the cells are the same) in units of R, and the largest
                ||n_z| − |n_z,ref||, against wall time (compile apart: each run twice, the
                second timed) and against force evaluations (per step: euler and
                semi_implicit 1, extrapolated 2, adaptive 2 per attempt).
  statistics    (b) whole default 10-h runs (`configs/default.toml`, float32) for each
                (scheme, dt) and ≥ 4 seeds, through the CLI in subprocesses: onset time,
                vertical fraction at 10 h, expansion speed, cells alive at 10 h and
                divisions (`analysis.sweep.member_row`), and the total-variation distance
                between the pooled P(|n_z|) of the surface cells at 10 h and the reference
                configuration's (the finest semi-implicit dt), with the seed spread (the
                same distance between seeds of the reference itself is the noise floor).
                Each mean's shift from the reference is given in the seed s.d. pooled over
                every configuration, and the cell counts and speed also paired by seed
                (the runs of one seed share founders and every id-keyed draw, so a
                systematic effect of the step shows through the seed spread).  The wall
                time of seed 0 is measured again with every program cached.

    python benchmarks/work_precision.py trajectories --out /tmp/wp            # ~10 min
    python benchmarks/work_precision.py statistics --out /tmp/wp --seeds 4    # ~2 h (adaptive: ~1.5 h of it)
    python benchmarks/work_precision.py report --out /tmp/wp --figure docs/work_precision.png

A measuring tool, not a test.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

#: (scheme, dt s) of the trajectory study; the reference is REF.
TRAJ = [("euler", 0.25), ("euler", 0.5), ("euler", 1.0),
        ("semi_implicit", 0.25), ("semi_implicit", 0.5), ("semi_implicit", 1.0), ("semi_implicit", 2.0),
        ("semi_implicit", 4.0), ("semi_implicit", 6.0), ("semi_implicit", 10.0), ("extrapolated", 0.5),
        ("extrapolated", 1.0), ("extrapolated", 2.0), ("extrapolated", 4.0), ("extrapolated", 8.0),
        ("adaptive:1e-3", 10.0), ("adaptive:1e-4", 10.0)]
REF = ("extrapolated", 0.0625)
#: (scheme, dt s) of the statistics study; the first (the finest semi-implicit dt) is the
#: reference.
STATS = [("semi_implicit", 0.5), ("semi_implicit", 1.0), ("semi_implicit", 2.0), ("semi_implicit", 4.0),
         ("semi_implicit", 6.0), ("semi_implicit", 10.0), ("extrapolated", 4.0), ("extrapolated", 8.0),
         ("euler", 0.5), ("adaptive:1e-3", 10.0)]
#: the order the statistics runs are made in (the most needed first: a cut-short study
#: still has whole seed sets of the default and its neighbours)
STATS_ORDER = [2, 6, 3, 1, 7, 8, 4, 5, 0, 9]
#: the statistics of a whole run (`analysis.sweep.member_row`; n_divisions = alive + removed
#: − 1: a division turns one cell into two, a removal takes one away)
STAT_KEYS = ("t_onset_h", "vertical_fraction", "speed_um_per_h", "n_alive", "n_divisions")
EVALS = {"euler": 1, "semi_implicit": 1, "extrapolated": 2}
NZ_BINS = np.linspace(0.0, 1.0, 21)


def _config(scheme: str, dt: float, t_end_h: float, dtype: str):
    from biofilm_jax.config import load_config

    name, _, tol = scheme.partition(":")
    sets = [f"run.t_end_h={t_end_h}", f'run.dtype="{dtype}"', "run.frame_interval_min=30",
            f'run.scheme="{name}"', f"run.dt_s={dt}"] + ([f"run.tol_R={tol}"] if tol else [])
    return load_config(os.path.join(ROOT, "configs", "default.toml"), sets)


def _one_trajectory(scheme, dt, t_end_h):
    """(cells dict, wall s of the second run, force evaluations) of one run."""
    from biofilm_jax.sim.run import simulate

    cfg = _config(scheme, dt, t_end_h, "float64")
    simulate(cfg, None, progress=False)  # compile
    t0 = time.perf_counter()
    res = simulate(cfg, None, progress=False)
    wall = time.perf_counter() - t0
    name = scheme.partition(":")[0]
    steps = int(round(cfg.run.t_end / cfg.run.dt))
    evals = 2 * int(res.summary["substeps"]) if name == "adaptive" else EVALS[name] * steps
    return res.cells, wall, evals


def trajectories(out: str, t_end_h: float) -> None:
    import jax

    jax.config.update("jax_enable_x64", True)
    path = os.path.join(out, "trajectories.json")
    rows = json.load(open(path)) if os.path.exists(path) else []
    done = {(r["scheme"], r["dt"]) for r in rows}
    ref_cells, ref_wall, ref_evals = _one_trajectory(*REF, t_end_h)
    R = 0.8
    for scheme, dt in TRAJ:
        if (scheme, dt) in done:
            continue
        try:
            cells, wall, evals = _one_trajectory(scheme, dt, t_end_h)
        except Exception as e:  # an unstable scheme at this dt: recorded, not fatal
            rows.append(dict(scheme=scheme, dt=dt, error=f"{type(e).__name__}: {e}"))
            print(f"{scheme:>14} dt={dt:g}: {rows[-1]['error']}", flush=True)
            continue
        common, ia, ib = np.intersect1d(cells["id"], ref_cells["id"], return_indices=True)
        d = np.linalg.norm(cells["r"][ia] - ref_cells["r"][ib], axis=1) / R
        dn = np.abs(np.abs(cells["n"][ia, 2]) - np.abs(ref_cells["n"][ib, 2]))
        rows.append(dict(scheme=scheme, dt=dt, wall_s=wall, force_evals=evals, cells=int(len(cells["id"])),
                         matched=int(len(common)), rms_dr_R=float(np.sqrt(np.mean(d ** 2))),
                         max_dnz=float(dn.max())))
        print(json.dumps(rows[-1]), flush=True)
        json.dump(rows, open(path, "w"), indent=1)
    json.dump(rows, open(path, "w"), indent=1)
    print(f"reference {REF}: {len(ref_cells['id'])} cells, wall {ref_wall:.1f} s, {ref_evals} force evaluations")


def _run_file(out, scheme, dt, seed):
    return os.path.join(out, "stats", f"{scheme.replace(':', '_')}_dt{dt:g}_s{seed}.h5")


def statistics(out: str, seeds: int, t_end_h: float, only=None) -> None:
    """The (b) runs not yet on disk; ``only``: a list of "scheme@dt" to run (default all)."""
    os.makedirs(os.path.join(out, "stats"), exist_ok=True)
    exe = os.path.join(os.path.dirname(sys.executable), "biofilm-jax")
    for scheme, dt in [STATS[k] for k in STATS_ORDER]:
        if only and f"{scheme}@{dt:g}" not in only:
            continue
        name, _, tol = scheme.partition(":")

        def cmd(path, seed):
            return [exe, "run", os.path.join(ROOT, "configs", "default.toml"), "--out", path, "--quiet",
                    "--set", f'run.scheme="{name}"', "--set", f"run.dt_s={dt}", "--set", f"run.seed={seed}",
                    "--set", f"run.t_end_h={t_end_h}"] + (["--set", f"run.tol_R={tol}"] if tol else [])

        for seed in range(seeds):
            f = _run_file(out, scheme, dt, seed)
            if os.path.exists(f + ".done"):
                continue
            rc, wall, msg = _timed_run(cmd(f, seed))
            with open(f + ".done", "w") as fh:
                json.dump(dict(rc=rc, wall_s=wall, error=msg), fh)
            print(f"{scheme:>14} dt={dt:g} seed={seed}: rc={rc} {wall:.0f} s {msg}", flush=True)
        # the cost to compare: seed 0 again, every program of it now in the compilation
        # cache (the first runs' wall times mix in whichever compiles earlier runs had not made)
        f = _run_file(out, scheme, dt, 0)
        if os.path.exists(f + ".done") and not os.path.exists(f + ".warm"):
            rc, wall, msg = _timed_run(cmd(f + ".again.h5", 0))
            if os.path.exists(f + ".again.h5"):
                os.remove(f + ".again.h5")
            with open(f + ".warm", "w") as fh:
                json.dump(dict(rc=rc, wall_s=wall, error=msg), fh)
            print(f"{scheme:>14} dt={dt:g} seed=0 again (warm cache): rc={rc} {wall:.1f} s", flush=True)


def _timed_run(cmd):
    """(exit status, wall s, last error line) of a CLI run in a subprocess."""
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    return p.returncode, wall, (p.stderr.strip().splitlines() or [""])[-1] if p.returncode else ""


def _nz_histogram(path):
    from biofilm_jax.io import RunFile
    from biofilm_jax.physics.surface import touches_surface

    rf = RunFile(path)
    c = rf.frame(rf.n_frames - 1)
    surf = touches_surface(c["r"], c["n"], c["l"], 0.8)
    h, _ = np.histogram(np.abs(c["n"][surf, 2]), NZ_BINS)
    return h.astype(float)


def _tv(h1, h2):
    """Total-variation distance ½ Σ |p − q| of two histograms (0 same, 1 disjoint)."""
    return 0.5 * float(np.abs(h1 / h1.sum() - h2 / h2.sum()).sum())


def stats_table(out: str, seeds: int):
    from biofilm_jax.analysis.sweep import member_row

    table = []
    hists = {}
    for scheme, dt in STATS:
        rows, hs, walls = [], [], []
        for seed in range(seeds):
            f = _run_file(out, scheme, dt, seed)
            if not os.path.exists(f + ".done"):
                continue
            info = json.load(open(f + ".done"))
            if info["rc"] != 0:
                rows.append(dict(failed=info["error"]))
                continue
            rows.append(member_row(f"{scheme}@{dt}", {}, seed, f))
            hs.append(_nz_histogram(f))
            walls.append(info["wall_s"])
        hists[(scheme, dt)] = hs
        ok = [r for r in rows if "failed" not in r]
        warm = _run_file(out, scheme, dt, 0) + ".warm"
        warm = json.load(open(warm)) if os.path.exists(warm) else {}
        entry = dict(scheme=scheme, dt=dt, runs=len(ok), failed=[r["failed"] for r in rows if "failed" in r],
                     wall_s=float(np.median(walls)) if walls else None,
                     warm_wall_s=warm.get("wall_s") if warm.get("rc") == 0 else None)
        for r in ok:
            r["n_divisions"] = r["n_alive"] + r["n_removed"] - 1
        for key in STAT_KEYS:
            xs = np.asarray([r[key] for r in ok if r[key] is not None], float)
            entry[key] = [float(xs.mean()), float(xs.std(ddof=1)) if len(xs) > 1 else None] if len(xs) else None
            entry[key + "_by_seed"] = {int(r["seed"]): r[key] for r in ok}
        table.append(entry)
    ref = hists[STATS[0]]
    base = table[0]
    # the seed-to-seed s.d. of each statistic, pooled over every configuration (a property
    # of the model; the s.d. of 4 seeds of one configuration is itself uncertain by ~40 %)
    spread = {key: float(np.sqrt(np.mean([e[key][1] ** 2 for e in table if e[key] and e[key][1]])))
              for key in STAT_KEYS if any(e[key] and e[key][1] for e in table)}
    base["pooled_seed_sd"] = spread
    for entry in table:
        # each mean's distance from the reference's, in the pooled seed s.d. ("within the
        # seed spread": |shift| < 1)
        entry["shift_in_sd"] = {key: (entry[key][0] - base[key][0]) / spread[key]
                                for key in spread if entry[key] and base[key]}
        # the same seeds with the reference, paired: the runs share their founders and
        # every id-keyed draw, so a systematic effect of the step shows through the
        # seed-to-seed spread (mean relative difference ± its standard error)
        # (the onset as a difference in hours, the others relative)
        entry["paired_rel"] = {}
        for key in ("t_onset_h", "n_alive", "n_divisions", "speed_um_per_h"):
            a, b = entry[key + "_by_seed"], base[key + "_by_seed"]
            d = np.asarray([(a[k] - b[k]) / (1.0 if key == "t_onset_h" else b[k])
                            for k in a if k in b and a[k] is not None and b[k]], float)
            if len(d) > 1:
                entry["paired_rel"][key] = [float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d)))]
    for entry in table:
        hs = hists[(entry["scheme"], entry["dt"])]
        if hs and ref:
            entry["tv_pooled_vs_ref"] = _tv(np.sum(hs, 0), np.sum(ref, 0))
    if len(ref) > 1:  # the noise floor: one seed of the reference against the others
        floor = [_tv(ref[k], np.sum([h for j, h in enumerate(ref) if j != k], 0)) for k in range(len(ref))]
        table[0]["tv_seed_vs_rest"] = [float(np.mean(floor)), float(np.std(floor, ddof=1))]
    return table


def report(out: str, seeds: int, figure: str | None) -> None:
    tpath = os.path.join(out, "trajectories.json")
    traj = json.load(open(tpath)) if os.path.exists(tpath) else []
    print("(a) trajectories before the onset, against", REF)
    print(f"{'scheme':>14} {'dt/s':>6} {'wall/s':>7} {'f-evals':>8} {'rms dr/R':>10} {'max d|nz|':>10}")
    for r in traj:
        if "error" in r:
            print(f"{r['scheme']:>14} {r['dt']:6g}  {r['error'][:80]}")
        else:
            print(f"{r['scheme']:>14} {r['dt']:6g} {r['wall_s']:7.2f} {r['force_evals']:8d} {r['rms_dr_R']:10.3g} "
                  f"{r['max_dnz']:10.3g}")
    table = stats_table(out, seeds) if os.path.isdir(os.path.join(out, "stats")) else []
    fmt = lambda v, f: "—" if v is None else (f"{v[0]:{f}} ± {v[1]:{f}}" if v[1] is not None else f"{v[0]:{f}}")  # noqa: E731
    print("\n(b) statistics of whole runs, mean ± seed s.d.; wall: the median first run of the seeds, "
          "warm: seed 0 again, every program cached")
    print(f"{'scheme':>14} {'dt/s':>5} {'runs':>4} {'wall/s':>6} {'warm/s':>6} {'onset/h':>12} {'vert. 10 h':>14} "
          f"{'speed um/h':>12} {'alive 10 h':>11} {'TV P(nz)':>8} {'max|shift|/sd':>13}")
    for e in table:
        warm = "—" if e.get("warm_wall_s") is None else f"{e['warm_wall_s']:.1f}"
        print(f"{e['scheme']:>14} {e['dt']:5g} {e['runs']:4d} {e['wall_s'] or 0:6.0f} {warm:>6} "
              f"{fmt(e['t_onset_h'], '.2f'):>12} {fmt(e['vertical_fraction'], '.3f'):>14} "
              f"{fmt(e['speed_um_per_h'], '.2f'):>12} {fmt(e['n_alive'], '.0f'):>11} "
              f"{e.get('tv_pooled_vs_ref', float('nan')):8.3f} "
              f"{max(map(abs, e['shift_in_sd'].values()), default=float('nan')):13.2f}  {e['failed'][:1]}")
    print(f"\npaired with the reference {STATS[0]} (same seeds): mean relative difference ± s.e.")
    print(f"{'scheme':>14} {'dt/s':>5} {'onset (h)':>16} {'alive at 10 h':>16} {'divisions':>16} {'speed':>16}")
    pct = lambda v: "—" if v is None else f"{100 * v[0]:+.1f} ± {100 * v[1]:.1f} %"  # noqa: E731
    for e in table[1:]:
        pr = e["paired_rel"]
        onset = "—" if pr.get("t_onset_h") is None else f"{pr['t_onset_h'][0]:+.2f} ± {pr['t_onset_h'][1]:.2f}"
        print(f"{e['scheme']:>14} {e['dt']:5g} {onset:>16} {pct(pr.get('n_alive')):>16} {pct(pr.get('n_divisions')):>16} "
              f"{pct(pr.get('speed_um_per_h')):>16}")
    if table and table[0].get("pooled_seed_sd"):
        print("pooled seed s.d.: " + ", ".join(f"{k} {v:.3g}" for k, v in table[0]["pooled_seed_sd"].items()))
    if table and "tv_seed_vs_rest" in table[0]:
        print(f"noise floor: TV of one reference seed against the other seeds: "
              f"{table[0]['tv_seed_vs_rest'][0]:.3f} ± {table[0]['tv_seed_vs_rest'][1]:.3f}")
    json.dump(dict(trajectories=traj, statistics=table), open(os.path.join(out, "work_precision.json"), "w"), indent=1)
    if figure:
        _figure(traj, table, figure)


SCHEME_MARKERS = (("euler", "s"), ("semi_implicit", "o"), ("extrapolated", "^"), ("adaptive", "D"))


def _figure(traj, table, path):
    """(a) error against wall time and force evaluations, where the trajectories are on
    disk; (b) each statistic's shift from the reference in pooled seed s.d., and the
    paired difference of the divisions, against dt."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    traj = [r for r in traj if "error" not in r]
    rows = 2 if traj and table else 1
    fig, axes = plt.subplots(rows, 2, figsize=(11, 4.2 * rows), squeeze=False)
    if traj:
        ax = axes[0]
        for name, mk in SCHEME_MARKERS:
            rs = sorted([r for r in traj if r["scheme"].startswith(name)], key=lambda r: r["dt"])
            if rs:
                for a, key in ((ax[0], "wall_s"), (ax[1], "force_evals")):
                    a.loglog([r[key] for r in rs], [r["rms_dr_R"] for r in rs], marker=mk, label=name)
        for a in ax:
            a.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax[0].set(xlabel="wall time (s)", ylabel="RMS position error / R", title="(a) before the onset vs reference")
        ax[1].set(xlabel="force evaluations", ylabel="RMS position error / R")
        ax[0].legend()
    if table:
        ax = axes[-1]
        labels = {"t_onset_h": "onset", "vertical_fraction": "vertical at 10 h", "speed_um_per_h": "speed",
                  "n_alive": "alive at 10 h", "n_divisions": "divisions"}
        for name, mk in SCHEME_MARKERS:
            es = sorted([e for e in table if e["scheme"].startswith(name) and e["runs"] > 1], key=lambda e: e["dt"])
            if not es:
                continue
            dts = [e["dt"] for e in es]
            worst = [max(map(abs, e["shift_in_sd"].values()), default=np.nan) for e in es]
            ax[0].semilogx(dts, worst, marker=mk, label=name)
            div = [e["paired_rel"].get("n_divisions") for e in es]
            ok = [k for k, b in enumerate(div) if b is not None]
            ax[1].errorbar([dts[k] for k in ok], [100 * div[k][0] for k in ok], yerr=[100 * div[k][1] for k in ok],
                           marker=mk, capsize=3, label=name)
        ax[0].axhline(1.0, color="k", lw=0.8, ls="--")
        ax[0].set(xlabel="dt (s)", ylabel="largest |shift| / pooled seed s.d.",
                  title="(b) whole runs: " + ", ".join(labels.values()) + " vs " + f"{table[0]['scheme']} {table[0]['dt']:g} s")
        ax[0].title.set_fontsize(8)
        ax[1].set_xscale("log")
        ax[1].axhline(0.0, color="k", lw=0.8)
        ax[1].set(xlabel="dt (s)", ylabel="divisions by 10 h, paired diff. (%)",
                  title="(b) same seeds as the reference: mean ± s.e.")
        ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print("wrote", path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", choices=["trajectories", "statistics", "report"])
    ap.add_argument("--out", default="/tmp/work_precision")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--t-end-h", type=float, default=None, help="default: 3 h (a), 10 h (b)")
    ap.add_argument("--figure", default=None)
    ap.add_argument("--only", default=None, help="statistics: comma-separated scheme@dt to run, e.g. euler@0.5")
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    if args.study == "trajectories":
        trajectories(args.out, args.t_end_h or 3.0)
    elif args.study == "statistics":
        statistics(args.out, args.seeds, args.t_end_h or 10.0, args.only.split(",") if args.only else None)
    else:
        report(args.out, args.seeds, args.figure)


if __name__ == "__main__":
    main()
