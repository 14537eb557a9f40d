"""Command line for the analyses of a run (host side).

``register(subparsers)`` adds

* ``analyze RUN.h5 [--json] [--plots DIR] [--no-forces] [--fit-window-h T0,T1]
  [--dr UM] [--t-f-min T] [--seed N]`` — the observables of
  `biofilm_jax.analysis.analyze_run`: a summary on stdout (JSON with ``--json``)
  and, with ``--plots DIR``, every figure of `biofilm_jax.viz.analysis.FIGURES`
  as a PNG.

Argument parsing and printing only: the run file is checked by
`biofilm_jax.analysis.open_run` (`RunFileError`), the options here (`ConfigError`).
Exit codes: 0 ok; 2 for a missing or invalid run file or a bad option value; 1 when
writing the plots fails.  The analyses and matplotlib are imported only inside the
handler, so ``biofilm-jax --help`` stays fast.
"""

from __future__ import annotations

import json
import sys

from ..errors import ConfigError

__all__ = ["register", "cmd_analyze"]

_PROG = "biofilm-jax analyze"


def _error(msg: str, code: int) -> int:
    print(f"{_PROG}: error: {msg}", file=sys.stderr)
    return code


def _print_summary(s: dict) -> None:
    code = s["units"].get("system") == "code"
    h, hu, L, sp, spk = ((1.0, "t.u.", "l.u.", "l.u./t.u.", "speed_um_per_s") if code
                         else (3600.0, "h", "μm", "μm/h", "speed_um_per_h"))
    t = s["t"]
    print(f"analysis of {s['path']}  (units: "
          + ("code units (as in its config)" if code else "μm, s; speeds μm/h") + ")")
    print(f"  frames                 {len(t):8d}   (0 – {t[-1] / h:.2f} {hu}, every "
          f"{s['frame_interval_s'] or 0:g} {'t.u.' if code else 's'})")
    print(f"  cells alive / surface  {s['n_alive'][-1]:8d} / {s['n_surface'][-1]}")
    print(f"  removed / born         {s['n_removed'][-1]:8d} / {s['n_born'][-1]}")
    print(f"  vertical fraction      {100 * s['vertical_fraction'][-1]:8.1f} %  of surface cells (final)")
    to = s["t_onset"]
    print(f"  onset (≥ 5 % vertical) {'never' if to is None else f'{to / h:8.2f} {hu}'}")
    print(f"  edge radius            {s['radius'][-1]:8.2f} {L} (final)")
    e = s["expansion_speed"]
    w0, w1 = (e["window_s"] if code else e["window_h"])
    se = e["stderr_um_per_h"]
    se = "n/a" if se is None else f"{se / (3600.0 if code else 1.0):.3f}"
    print(f"  expansion speed        {e[spk]:8.3f} ± {se} {sp} "
          f"(fit {w0:.2f}–{w1:.2f} {hu}, {e['n_frames']} frames)")
    if "mean_surface_pressure_final" in s:
        print(f"  mean surface pressure  {s['mean_surface_pressure_final']:8.2f} "
              f"{'(code units)' if code else 'pN/μm'} (final)")
    print(f"  reorientation events   {s['n_reorientation_events']:8d}")
    if "mean_avalanche_size" in s:
        tf = s["t_f_s"]
        print(f"  mean avalanche size    {s['mean_avalanche_size']:8.3f}   (null model "
              f"{s['null_mean_avalanche_size']:.3f}; t_f = "
              + (f"{tf:.3g} t.u." if code else f"{tf / 60:.2f} min")
              + f"{'' if s['t_f_measured'] else ' (default: no excess correlation)'}, "
              f"ℓ_f = {s['l_f_um']:.2f} {L})")
    for w in s["warnings"]:
        print(f"  warning: {w}")


def _fit_window(text):
    """``--fit-window-h T0,T1`` (h) → (t0, t1) in s, or None; `ConfigError` if malformed."""
    if not text:
        return None
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise ConfigError(f"--fit-window-h must be T0,T1 in hours, got {text!r}") from None
    if not b > a:
        raise ConfigError(f"--fit-window-h: T1 must exceed T0, got {text!r}")
    return (a * 3600.0, b * 3600.0)


def _check_args(args):
    """The checked options: (fit window (s) or None, t_f (s) or None); `ConfigError`."""
    window = _fit_window(args.fit_window_h)
    if not args.dr > 0:
        raise ConfigError(f"--dr must be positive, got {args.dr}")
    if args.t_f_min is not None and not args.t_f_min > 0:
        raise ConfigError(f"--t-f-min must be positive, got {args.t_f_min}")
    return window, None if args.t_f_min is None else 60.0 * args.t_f_min


def cmd_analyze(args) -> int:
    """Handler of ``biofilm-jax analyze``; returns the exit code."""
    import warnings

    from ..analysis import analyze_run, open_run
    from ..io import live_snapshot

    window, t_f = _check_args(args)
    # a run still writing the file: its complete frames, from a copy taken between two writes
    with live_snapshot(args.run) as path:
        open_run(path)  # RunFileError, and ConfigError above: one line by cli.main
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")          # reported in the summary instead
            res = analyze_run(path, forces=not args.no_forces, fit_window=window, dr=args.dr,
                              t_f=t_f, seed=args.seed, progress=False)
        s = res.summary()
    s["path"] = args.run
    if args.json:
        print(json.dumps(s))
    else:
        _print_summary(s)
    if args.plots:
        try:
            from ..viz.analysis import plot_all

            written = plot_all(res, args.plots)
        except OSError as e:
            return _error(f"cannot write plots: {e}".splitlines()[0], 1)
        if not args.json:
            print(f"  {len(written)} figures written to {args.plots}/")
    if args.json:                                # the text summary already lists them
        for w in s["warnings"]:
            print(f"{_PROG}: warning: {w}", file=sys.stderr)
    return 0


def register(subparsers) -> None:
    """Add the ``analyze`` subcommand to an argparse subparsers object."""
    p = subparsers.add_parser(
        "analyze", help="observables of a run: P(n_z), densities, kymograph, speed, pressures, "
                        "reorientation events, avalanches",
        description="Analyses of a run file (Beroz et al. 2018, Supplementary Figs. 2, 5, 6, 8, 9, "
                    "10, 16). Units: μm, pN, s; expansion speed in μm/h.")
    p.add_argument("run", help="the run file (HDF5)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--plots", metavar="DIR", help="write every figure as a PNG into DIR")
    p.add_argument("--no-forces", action="store_true",
                   help="skip contact forces (no pressures, reorientation events or avalanches)")
    p.add_argument("--fit-window-h", metavar="T0,T1",
                   help="expansion-speed fit window in hours (default: the last half of the run)")
    p.add_argument("--dr", type=float, default=2.0, help="radial bin, μm (default 2)")
    p.add_argument("--t-f-min", type=float, default=None,
                   help="avalanche time cutoff t_f in minutes (default: measured)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the null models")
    p.set_defaults(func=cmd_analyze, error_prefix=_PROG)
