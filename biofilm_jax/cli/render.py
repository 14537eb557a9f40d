"""Command line for pictures and movies of a run (host side).

``register(subparsers)`` adds

* ``render RUN.h5 [--frame N] [--out FILE.png] [--movie FILE.mp4] [--fps N]
  [--views top,perspective]`` — a picture of one frame (`biofilm_jax.viz.render.render_run`)
  and/or a movie of every frame (`biofilm_jax.viz.render.render_movie`).

Argument parsing and printing only: the run file is checked by
`biofilm_jax.analysis.open_run` (`RunFileError`), the options here (`ConfigError`).

Exit codes: 0 ok; 2 for a missing or invalid run file, a frame out of range or a bad
option value; 1 when writing fails (e.g. imageio-ffmpeg missing for ``--movie``).
matplotlib is imported only inside the handler, so ``biofilm-jax --help`` stays fast.
"""

from __future__ import annotations

import os
import sys

from ..errors import ConfigError

__all__ = ["register", "cmd_render"]

_PROG = "biofilm-jax render"


def _error(msg: str, code: int) -> int:
    print(f"{_PROG}: error: {msg}", file=sys.stderr)
    return code


def _views(text):
    """``--views top,perspective`` → a tuple of view names, or None; `ConfigError`."""
    from ..viz.render import VIEWS

    if text is None:
        return None
    vs = [v.strip() for v in text.split(",") if v.strip()]
    if not vs or [v for v in vs if v not in VIEWS]:
        raise ConfigError(f"--views must be top, perspective or top,perspective; got {text!r}")
    return tuple(vs)


def _check_args(args, rf):
    """The checked options against the run file: (views or None, frame index k)."""
    views = _views(args.views)
    if args.fps <= 0:
        raise ConfigError(f"--fps must be positive, got {args.fps}")
    k = args.frame
    if not -rf.n_frames <= k < rf.n_frames:
        raise ConfigError(f"frame {k} out of range: {args.run} has {rf.n_frames} frames "
                          f"(0..{rf.n_frames - 1}, or negative from the end)")
    return views, k


def _render_code_units(rf, k, out, views, when):
    """`render.render_frame` of frame k of a code-units run, titled in its time unit."""
    from ..analysis import params_from_config
    from ..physics.surface import is_vertical
    from ..viz import render

    fr = rf.frame(k)
    nv = int(is_vertical(fr["n"]).sum()) if len(fr["n"]) else 0
    fig = render.render_frame(fr, float(params_from_config(rf.config).R), out, views=views,
                              title=f"{when}, N = {len(fr['l'])} cells ({nv} vertical)")
    render.pyplot().close(fig)


def cmd_render(args) -> int:
    """Handler of ``biofilm-jax render``; returns the exit code."""
    from ..analysis import open_run
    from ..viz import render

    path = args.run
    rf = open_run(path)  # RunFileError, and ConfigError below: one line by cli.main
    views, k = _check_args(args, rf)
    picture = args.out is not None or args.movie is None
    code = isinstance(rf.config, dict) and rf.config.get("units") == "code"
    when = f"t = {rf.times[k]:.2f} t.u." if code else f"t = {rf.times[k] / 3600.0:.2f} h"
    try:
        if picture:
            out = args.out or f"{os.path.splitext(path)[0]}_frame{k % rf.n_frames}.png"
            if code:  # the title in the run's own time unit (code units), not hours
                _render_code_units(rf, k, out, views or ("top", "perspective"), when)
            else:
                render.render_run(path, k, out, views=views or ("top", "perspective"))
            print(f"frame {k % rf.n_frames} ({when}) written to {out}")
        if args.movie:
            n = render.render_movie(path, args.movie, fps=args.fps, views=views or ("top",),
                                    progress=not args.quiet)
            print(f"movie of {n} frames ({args.fps:g} fps) written to {args.movie}")
    except RuntimeError as e:
        return _error(str(e).splitlines()[0], 1)
    except OSError as e:
        return _error(f"cannot write: {e}".splitlines()[0], 1)
    return 0


def register(subparsers) -> None:
    """Add the ``render`` subcommand to an argparse subparsers object
    (``func`` = `cmd_render`, returning the exit code)."""
    p = subparsers.add_parser(
        "render", help="picture of a frame (PNG) and/or movie (mp4) of a run file",
        description="Draw the cells of a run as spherocylinders: horizontal (|n_z| <= 0.5) "
        "blue, vertical (|n_z| > 0.5) red, the surface brown, with a scale bar "
        "(as in Supplementary Video 2). Without --movie a PNG of one frame is written; "
        "with --movie the mp4 (and the PNG too if --out is given).")
    p.add_argument("run", metavar="RUN.h5", help="run file written by biofilm-jax run")
    p.add_argument("--frame", type=int, default=-1,
                   help="frame index for the picture (negative counts from the end; default -1)")
    p.add_argument("--out", metavar="FILE.png",
                   help="picture file (default: RUN_frame{N}.png next to the run file)")
    p.add_argument("--movie", metavar="FILE.mp4",
                   help="also write a movie of every frame (needs imageio-ffmpeg)")
    p.add_argument("--fps", type=float, default=10.0, help="movie frames per second (default 10)")
    p.add_argument("--views", metavar="top,perspective",
                   help="views to draw, comma-separated (default: top,perspective for the "
                   "picture, top for the movie)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_render, error_prefix=_PROG)
