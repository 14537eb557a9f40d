"""The numbers of docs/modes.md: the compressed line (S18–S22) and the colony-frame modes.

    .venv/bin/python benchmarks/modes_study.py line [--out DIR]
    .venv/bin/python benchmarks/modes_study.py colony RUN.h5 [--out DIR] [--max-frames 150]

``line`` writes line.json (F_c, mode number, participation ratio against M for every
block, the hinge closed forms, the S18 rod) and the figure docs/modes_line.png;
``colony`` finds the run's reorientation events (`analysis.track_table`,
`reorientation_events`) and writes ranks_*.json for the settings below (dofs, lag,
reference time, candidate |n_z| cut) and the figure docs/modes_ranks.png.
Units μm, pN, s.
"""

import argparse
import json
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

MS = (1, 2, 4, 8, 16, 32, 64)
SETTINGS = [("out", 30.0, "t_r", 0.25), ("out", 30.0, "t_r", 0.05), ("out", 30.0, "t_cross", 0.25),
            ("all", 30.0, "t_r", 0.25), ("out", 300.0, "t_cross", 0.05)]


def line(out):
    from biofilm_jax.models.stability import line as L
    from biofilm_jax.params import default_params
    from biofilm_jax.viz.modes import plot_line_study

    p = default_params("quasi3d", dtype=jnp.float64)
    res = {}
    for l in (1.0, 2.0, 3.0):
        t0 = time.time()
        rows = L.line_scan(MS, l, p, L.LINE_BLOCKS if l == 2.0 else ("zt", "t", "z"))
        closed = {M: L.closed_thresholds(M, l, p) for M in MS}
        res[str(l)] = dict(rows=rows, closed={str(k): v for k, v in closed.items()},
                           wall_s=time.time() - t0)
        print(f"l = {l}: {time.time() - t0:.1f} s")
    rows2 = res["2.0"]["rows"]
    F8 = next(r["F_c"] for r in rows2 if r["M"] == 8 and r["block"] == "zt")
    a = 2.0 + 1.6
    kappa = F8 / L.euler_closed(8, 1.0, a)  # the rod of 8 cells buckles at the line's F_c
    res["euler"] = dict(kappa=kappa, a=a, rows=[dict(M=M, **L.euler_critical_force(M, kappa, a),
                                                   closed=L.euler_closed(M, kappa, a)) for M in MS])
    shapes = {b: L.critical_force(32, 2.0, p, b)["mode"].tolist() for b in ("zt", "z", "t")}
    res["shapes_M32_l2"] = shapes
    (out / "line.json").write_text(json.dumps(res, indent=1))
    plot_line_study(res, "docs/modes_line.png")


def colony(out, path, max_frames):
    from biofilm_jax.analysis import modes as Mo
    from biofilm_jax.analysis.events import reorientation_events, track_table
    from biofilm_jax.analysis.run import open_run, params_from_config

    rf = open_run(path)
    params = params_from_config(rf.config).astype(jnp.float64)
    frames = [rf.frame(k) for k in range(rf.n_frames)]
    t0 = time.time()
    ev = reorientation_events(track_table(frames, params))
    print(f"{len(ev['id'])} events ({time.time() - t0:.0f} s)", flush=True)
    for dofs, lag, ref, nzm in SETTINGS:
        t0 = time.time()
        rk = Mo.event_mode_ranks(frames, ev, params, lag_s=lag, dofs=dofs, ref=ref, nz_max=nzm,
                                 n_iter=150, max_frames=max_frames)
        s = Mo.rank_summary(rk)
        s.update(dofs=dofs, lag_s=lag, ref=ref, nz_max=nzm, skipped=rk["skipped"],
                 wall_s=time.time() - t0, n_events_run=int(len(ev["id"])))
        name = f"ranks_{dofs}_{int(lag)}_{ref}_{nzm}"
        (out / f"{name}.json").write_text(json.dumps(s, indent=1))
        np.savez(out / f"{name}.npz", **{k: v for k, v in rk.items() if isinstance(v, np.ndarray)})
        print(name, json.dumps(s), flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=("line", "colony"))
    ap.add_argument("run", nargs="?")
    ap.add_argument("--out", default="/tmp/modes/study")
    ap.add_argument("--max-frames", type=int, default=150)
    a = ap.parse_args()
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    line(out) if a.what == "line" else colony(out, a.run, a.max_frames)


if __name__ == "__main__":
    main()
