"""Command line for the interactive viewer and the ParaView export (host side).

``register(subparsers)`` adds

* ``view RUN.h5 [--out run.html] [--every K] [--color nz|pressure|age|lineage]
  [--no-pressure]`` — one self-contained HTML file with the colony in 3D
  (`biofilm_jax.viz.viewer.write_viewer`);
* ``export RUN.h5 --vtk DIR [--every K] [--capsules] [--no-pressure]`` — one .vtp per
  frame and a .pvd time series for ParaView (`biofilm_jax.viz.vtk_export.export_vtk`).

Argument parsing and printing only.  A missing or invalid run file (`RunFileError`), a
bad ``--color`` or ``--every`` (`ConfigError`) are one line from `biofilm_jax.cli.main`,
exit status 2; a failure to write (or the vtk package missing) is one line, exit 1.
"""

from __future__ import annotations

import sys

__all__ = ["register", "cmd_view", "cmd_export"]


def _fail(prog: str, msg: str) -> int:
    print(f"{prog}: error: {str(msg).splitlines()[0]}", file=sys.stderr)
    return 1


def cmd_view(args) -> int:
    """Handler of ``biofilm-jax view``; returns the exit code."""
    from ..viz import viewer

    try:
        info = viewer.write_viewer(args.run, args.out, every=args.every, color=args.color,
                                   pressure=not args.no_pressure)
    except OSError as e:
        return _fail(args.error_prefix, f"cannot write: {e}")
    print(f"viewer of {info['n_frames']} frames (up to {info['max_cells']} cells), "
          f"{info['bytes'] / 1e6:.1f} MB, written to {info['out']}")
    return 0


def cmd_export(args) -> int:
    """Handler of ``biofilm-jax export``; returns the exit code."""
    from ..viz import vtk_export

    try:
        info = vtk_export.export_vtk(args.run, args.vtk, every=args.every,
                                     capsules=args.capsules, pressure=not args.no_pressure)
    except vtk_export.VTKMissing as e:
        return _fail(args.error_prefix, e)
    except OSError as e:
        return _fail(args.error_prefix, f"cannot write: {e}")
    print(f"{len(info['frames'])} frames written to {args.vtk}: open {info['pvd']} in ParaView"
          + (f" (capsules: {info['capsules_pvd']})" if info["capsules_pvd"] else ""))
    return 0


def _every(p):
    p.add_argument("--every", type=int, default=1, metavar="K",
                   help="keep every K-th frame, and the last (default 1: all)")
    p.add_argument("--no-pressure", action="store_true",
                   help="skip the per-cell surface pressures (contact forces, JAX on the CPU)")


def register(subparsers) -> None:
    """Add the ``view`` and ``export`` subcommands to an argparse subparsers object
    (``func`` = `cmd_view` / `cmd_export`, returning the exit code)."""
    p = subparsers.add_parser(
        "view", help="interactive 3D viewer of a run in one self-contained HTML file",
        description="Write one HTML file (three.js inlined, no network needed) showing the "
        "cells as spherocylinders on the surface: orbit/zoom/pan, a time slider and play "
        "button, colour by n_z (vertical red, horizontal blue), surface pressure, age or "
        "lineage, a legend, and a click on a cell for its id, parent, birth, n_z, length.")
    p.add_argument("run", metavar="RUN.h5", help="run file written by biofilm-jax run")
    p.add_argument("--out", metavar="FILE.html",
                   help="the HTML file (default: RUN.html next to the run file)")
    p.add_argument("--color", default="nz", metavar="nz|pressure|age|lineage",
                   help="initial colouring (default nz; all four are in the page's selector)")
    _every(p)
    p.set_defaults(func=cmd_view, error_prefix="biofilm-jax view")

    e = subparsers.add_parser(
        "export", help="VTK files (.vtp per frame + .pvd time series) for ParaView",
        description="Write one VTK PolyData file per frame (a point per cell with its "
        "orientation, length, radius, n_z, id, parent, birth time, age and surface pressure) "
        "and a .pvd time series; ParaView's Glyph filter draws the cells, or use --capsules "
        "for tessellated spherocylinders.")
    e.add_argument("run", metavar="RUN.h5", help="run file written by biofilm-jax run")
    e.add_argument("--vtk", metavar="DIR", required=True, help="output folder (created)")
    e.add_argument("--capsules", action="store_true",
                   help="also write each cell as a tessellated spherocylinder (RUN_capsules.pvd)")
    _every(e)
    e.set_defaults(func=cmd_export, error_prefix="biofilm-jax export")
