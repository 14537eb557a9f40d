"""Command line of the softest modes of a frame, and of their ranks at reorientations.

``register(subparsers)`` adds

    biofilm-jax modes RUN.h5 [--frame K] [--dofs out|all] [--n-modes 4] [--n-iter 200]
                      [--top 10] [--plot F.png] [--json]
    biofilm-jax modes RUN.h5 --events [--lag-s 30] [--ref t_r|t_cross] [--nz-max 0.25]
                      [--max-frames N] [--dofs ...] [--plot F.png] [--json]

The first form prints the lowest eigenvalues (pN/μm) of the Hessian of the total
energy S16 of frame K (default the last), by Lanczos on Hessian–vector products
(`analysis.modes.softest_modes`), their residuals, and the cells with the largest
weight in them (index, id, weight, |n_z|, position μm).  The second finds the run's
reorientation events (`analysis.track_table`, `reorientation_events`; frames must be
≤ 30 s apart) and, for each, the rank of its cell in the softest modes of the frame
``--lag-s`` before t_r, against a random cell, the surface pressure and the tilt
(`event_mode_ranks`, `rank_summary`).  JAX (float64) is switched on inside the
handler; bad input stops with one line (`errors.ConfigError`, `RunFileError`).
"""

from __future__ import annotations

import json

from ..errors import ConfigError

__all__ = ["register", "cmd_modes"]


def _check(args, n_frames):
    if args.dofs not in ("out", "all"):
        raise ConfigError(f"--dofs {args.dofs!r} is not allowed: out (z and tilt) or all")
    for name in ("n_modes", "n_iter"):
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name.replace('_', '-')} {getattr(args, name)} is not allowed: must be ≥ 1")
    if args.frame is not None and not -n_frames <= args.frame < n_frames:
        raise ConfigError(f"--frame {args.frame} is not allowed: the run has {n_frames} frames "
                          f"(0..{n_frames - 1}, or negative from the end)")
    if args.lag_s < 0 or not args.nz_max > 0:
        raise ConfigError("--lag-s must be ≥ 0 s and --nz-max > 0")


def _one_frame(args, rf, params):
    import numpy as np

    from ..analysis.modes import softest_modes

    k = (args.frame if args.frame is not None else -1) % rf.n_frames
    fr = rf.frame(k)
    sm = softest_modes(fr, params, dofs=args.dofs, n_modes=args.n_modes, n_iter=args.n_iter)
    ids = np.asarray(fr.get("id", np.arange(len(fr["l"]))))
    order = np.argsort(-sm["weight"])[: args.top]
    idx = sm["index"][order]
    cells = [dict(index=int(i), id=int(ids[i]), weight=float(sm["weight"][j]),
                  nz=float(abs(np.asarray(fr["n"])[i, 2])), r=np.asarray(fr["r"])[i].tolist())
             for i, j in zip(idx, order)]
    out = dict(frame=int(k), t=float(fr["t"]), n_cells=int(len(fr["l"])), dofs=args.dofs,
               n_iter=int(sm["n_iter"]), eigenvalues=sm["eigenvalues"].tolist(),
               residuals=sm["residuals"].tolist(), top_cells=cells)
    if args.plot:
        from ..viz.modes import plot_frame_modes

        plot_frame_modes(fr, sm, args.plot, R=float(params.R))
    return out


def _print_frame(out):
    print(f"frame {out['frame']} (t = {out['t']:.0f} s, {out['n_cells']} cells), dofs "
          f"'{out['dofs']}', {out['n_iter']} Lanczos steps")
    print("lowest eigenvalues (pN/μm):  " + "  ".join(f"{v:.5g}" for v in out["eigenvalues"]))
    print("residuals (pN/μm):           " + "  ".join(f"{v:.1e}" for v in out["residuals"]))
    print(f"{'index':>6} {'id':>7} {'weight':>10} {'|n_z|':>7}  x, y, z (μm)")
    for c in out["top_cells"]:
        print(f"{c['index']:>6} {c['id']:>7} {c['weight']:>10.4g} {c['nz']:>7.3f}  "
              + ", ".join(f"{x:.2f}" for x in c["r"]))


def _events(args, rf, params):
    import numpy as np

    from ..analysis.events import (MAX_EVENT_FRAME_INTERVAL, check_frame_interval,
                                   reorientation_events, track_table)
    from ..analysis.modes import event_mode_ranks, rank_summary

    times = np.asarray(rf.times, float)
    msg = check_frame_interval(times, MAX_EVENT_FRAME_INTERVAL, warn=False)
    if msg:
        raise ConfigError(msg)
    frames = [rf.frame(k) for k in range(rf.n_frames)]
    ev = reorientation_events(track_table(frames, params))
    rk = event_mode_ranks(frames, ev, params, lag_s=args.lag_s, dofs=args.dofs, ref=args.ref,
                          nz_max=args.nz_max, n_modes=args.n_modes, n_iter=args.n_iter,
                          max_frames=args.max_frames)
    s = rank_summary(rk)
    s.update(n_events_run=int(len(ev["id"])), skipped=rk["skipped"], dofs=args.dofs,
             lag_s=args.lag_s, ref=args.ref, nz_max=args.nz_max)
    if args.plot:
        from ..viz.modes import plot_rank_histograms

        plot_rank_histograms([rk], [f"{args.dofs}, {args.lag_s:g} s before {args.ref}"], args.plot)
    return s


def _print_events(s):
    print(f"{s['n_events_run']} reorientation events, {s['n_events']} ranked in {s['n_frames']} "
          f"frames ({args_line(s)}); skipped: {s['skipped']}")
    print(f"{'ranking':>9} {'mean pct':>9} {'median':>7} {'z':>7} {'top 10 %':>9} {'p':>9}   (random: 0.5, 0.5, 0, 0.1)")
    for key in ("mode1", "modes", "pressure", "tilt"):
        r = s[key]
        if r is None:
            continue
        print(f"{key:>9} {r['mean_pct']:>9.3f} {r['median_pct']:>7.3f} {r['z']:>7.2f} "
              f"{r['frac_top']:>9.3f} {r['p_top']:>9.2g}")


def args_line(s):
    return f"dofs {s['dofs']}, {s['lag_s']:g} s before {s['ref']}, |n_z| ≤ {s['nz_max']:g}"


def cmd_modes(args) -> int:
    """Handler of ``biofilm-jax modes``; returns the exit code."""
    from ..analysis.run import open_run, params_from_config

    rf = open_run(args.run)  # RunFileError: printed by cli.main
    _check(args, rf.n_frames)
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    params = params_from_config(rf.config).astype(jnp.float64)
    if args.events:
        s = _events(args, rf, params)
        print(json.dumps(s, indent=1)) if args.json else _print_events(s)
    else:
        out = _one_frame(args, rf, params)
        print(json.dumps(out, indent=1)) if args.json else _print_frame(out)
    if args.plot and not args.json:
        print(f"plot written to {args.plot}")
    return 0


def register(subparsers) -> None:
    """Add the ``modes`` subcommand to an argparse subparsers object."""
    p = subparsers.add_parser(
        "modes",
        help="softest modes of a frame's Hessian (Lanczos on HVPs) and their ranks at reorientations",
        description="Lowest eigenpairs of the Hessian of the total energy S16 of one frame, by "
        "Lanczos on Hessian-vector products; with --events, the rank of each reorienting cell "
        "in them shortly before t_r, against a random cell. Units μm, pN, s.",
    )
    p.add_argument("run", help="run file (biofilm-jax run)")
    p.add_argument("--frame", type=int, default=None, help="frame index (default: the last)")
    p.add_argument("--dofs", default="out", help="out (z and tilt, default) or all (5 per cell)")
    p.add_argument("--n-modes", type=int, default=4, help="softest modes kept (default 4)")
    p.add_argument("--n-iter", type=int, default=200, help="Lanczos steps (default 200)")
    p.add_argument("--top", type=int, default=10, help="cells listed (default 10)")
    p.add_argument("--events", action="store_true", help="rank the reorientation events' cells")
    p.add_argument("--lag-s", type=float, default=30.0, help="frame this long before t_ref (s)")
    p.add_argument("--ref", choices=("t_r", "t_cross"), default="t_r",
                   help="t_r (force peak, default) or t_cross (|n_z| first > 0.25)")
    p.add_argument("--nz-max", type=float, default=0.25, help="candidates: |n_z| ≤ this")
    p.add_argument("--max-frames", type=int, default=None, help="at most this many frames")
    p.add_argument("--plot", default=None, metavar="F.png", help="write a figure")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_modes)
