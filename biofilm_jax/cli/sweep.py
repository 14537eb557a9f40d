"""``biofilm-jax sweep CONFIG --grid params.KEY=V1,V2,... --seeds K``: a batch of colonies.

Every combination of the ``--grid`` values × every seed is one member; the members run
as one compiled batch (`biofilm_jax.sim.sweep.simulate_batch`), each into its own run file
``OUT/<name>.h5`` (which ``analyze``, ``render``, ``view`` and ``resume`` read), with a
manifest ``OUT/sweep.json``.  Then a table — one row per member: swept values, seed,
cells alive/removed, onset, final vertical fraction, expansion speed — printed, and
written as ``OUT/sweep.csv`` and ``OUT/sweep_table.json``; ``--plots DIR`` draws each
metric against each swept key (mean ± seed spread).  Run the same command again to
resume an interrupted sweep.
"""

from __future__ import annotations

import json
import os
import sys

from ..errors import ConfigError
from ._common import compilation_cache

__all__ = ["register"]


def _print_table(rows, keys):
    cols = [k.split(".", 1)[1] for k in keys]
    head = "".join(f"{c:>10}" for c in cols) + f"{'seed':>6}{'alive':>7}{'removed':>8}{'onset h':>9}" \
        f"{'vert %':>8}{'μm/h':>7}  state"
    print(head)
    fmt = lambda x, spec: "—" if x is None else format(x, spec)  # noqa: E731
    for r in rows:
        vert = None if r["vertical_fraction"] is None else 100 * r["vertical_fraction"]
        print("".join(f"{r[c]:>10g}" for c in cols) + f"{r['seed']:>6}{fmt(r['n_alive'], 'd'):>7}"
              f"{fmt(r['n_removed'], 'd'):>8}{fmt(r['t_onset_h'], '.2f'):>9}{fmt(vert, '.1f'):>8}"
              f"{fmt(r['speed_um_per_h'], '.2f'):>7}  {r['state']}")


def _distributed(args) -> None:
    """``jax.distributed.initialize`` for a sweep over several hosts (before any JAX work)."""
    given = [args.coordinator is not None, args.num_processes is not None, args.process_id is not None]
    if not any(given):
        return
    if not all(given):
        raise ConfigError("--coordinator, --num-processes and --process-id go together (several hosts)")
    if not 0 <= args.process_id < args.num_processes:
        raise ConfigError(f"--process-id {args.process_id}: must be in [0, {args.num_processes})")
    import jax

    jax.distributed.initialize(coordinator_address=args.coordinator, num_processes=args.num_processes,
                               process_id=args.process_id)


def _process_index() -> int:
    import jax

    return jax.process_index()


def _cmd_sweep(args) -> int:
    from ..sim.sweep import parse_grid, sweep_members

    _distributed(args)
    grid = parse_grid(args.grid)
    members = sweep_members(args.config, grid, args.seeds if args.seeds is not None else 1, args.set or [])
    out = args.out or (os.path.splitext(os.path.basename(args.config or "default"))[0] + "_sweep")
    compilation_cache()
    from ..analysis.sweep import sweep_rows, write_csv
    from ..sim.sweep import simulate_batch

    try:
        res = simulate_batch(members, out, progress=not args.quiet, vector_width=args.vector_width)
    except KeyboardInterrupt:
        print(f"\ninterrupted: {out} holds every member's frames up to the last chunk written; "
              f"run the same command again to resume", file=sys.stderr)
        return 130
    if _process_index() != 0:
        return 1 if res.failures else 0
    rows = sweep_rows(res)
    write_csv(rows, os.path.join(out, "sweep.csv"))
    with open(os.path.join(out, "sweep_table.json"), "w") as f:
        json.dump(rows, f, indent=1)
    if args.plots:
        from ..viz.sweep import plot_sweep_files

        plot_sweep_files(rows, [k.split(".", 1)[1] for k in grid], args.plots)
    if args.json:
        print(json.dumps({"rows": rows, "wall_time_s": res.wall_time, "failures": res.failures}, indent=1))
    else:
        print(f"sweep of {len(members)} members ({members[0].cfg.mode}, {members[0].cfg.run.t_end / 3600:g} h) "
              f"in {res.wall_time:.1f} s; files in {out}/")
        _print_table(rows, list(grid))
    return 1 if res.failures else 0


def register(sub) -> None:
    p = sub.add_parser("sweep", help="a batch of colonies over parameters x seeds, in one compiled program")
    p.add_argument("config", nargs="?", default=None, help="base TOML config (default: the seed's)")
    p.add_argument("--grid", action="append", metavar="params.KEY=V1,V2,...",
                   help="swept [params] key and its values, e.g. params.l0_um=0.5,1,2 (repeatable: every "
                        "combination)")
    p.add_argument("--seeds", type=int, help="seeds 0..K-1 for every combination (default 1)")
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a base config value for every member, e.g. --set run.t_end_h=4")
    p.add_argument("--out", help="directory of the member run files (default: CONFIG's name + _sweep)")
    p.add_argument("--plots", metavar="DIR", help="write the metrics against each swept key as PNGs")
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    p.add_argument("--vector-width", type=int, metavar="K",
                   help="members vmapped together on a device (default: 1 on a CPU, all on a GPU)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    g = p.add_argument_group("several hosts (jax.distributed; the same command on every host, "
                             "a directory every host sees)")
    g.add_argument("--coordinator", metavar="HOST:PORT", help="address of process 0")
    g.add_argument("--num-processes", type=int, metavar="N", help="number of processes (hosts)")
    g.add_argument("--process-id", type=int, metavar="I", help="this process, 0..N-1 (0 writes the files)")
    p.set_defaults(func=_cmd_sweep, error_prefix="biofilm-jax sweep")
