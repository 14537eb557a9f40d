"""Where a chunk's time goes, kernel by kernel, attributed to the source that made each kernel.

    python benchmarks/trace_chunk.py [SCENE.npz | N] [--dtype float32] [--scheme semi_implicit]
                                     [--steps 150] [--by function|line|kernel] [--top 30]

`profile_step.py` times each piece of a step jitted alone; at 1,000 cells that is mostly
dispatch, and the pieces fuse otherwise inside the chunk.  This tool times the chunk as a
run compiles it: one chunk of ``--steps`` steps under ``jax.profiler`` (XLA:CPU records one
event per thunk: a fused kernel, a scatter, a copy, a loop), and each kernel is attributed,
through the stack-frame table of the chunk's optimized HLO (dumped with ``--xla_dump_to``), to
the innermost frame of this package that made it (``--by function``: file and function;
``--by line``: file and line; ``--by kernel``: the kernel's name).

The profiler costs about a microsecond per event, which is most of a small kernel's time at
1,000 cells.  So the table also gives an *adjusted* time, each event's duration less a fixed
overhead c per event, with c = (traced time of all kernels − untimed wall time of the chunk) /
(events), measured on the same chunk (the median of ``--repeats`` untraced runs).  The
adjusted column adds up to the chunk's wall time; it assumes every event costs the profiler
the same, and that the kernels do not overlap in time (XLA:CPU runs a chunk's thunks one
after another, except a few split over threads).  Read it for proportions, not to the
microsecond.  A measuring tool, not a test.
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import os
import re
import sys
import tempfile
import time

import numpy as np

# events that contain other events (loops, conditionals, calls) or are the runtime's own
CONTAINERS = ("ThunkExecutor", "$", "while", "cond", "call", "PjitFunction", "end: ")


def hlo_frames(text: str):
    """(kernel name → stack frame id, frame id → (file, function, line, parent id)) from an
    optimized HLO module's text (its FileNames … StackFrames tables: ids from 1, a frame's
    printed parent_frame_id is the parent's id + 1, 1 for a root)."""
    tables = {k: {} for k in ("FileNames", "FunctionNames", "FileLocations", "StackFrames")}
    table = None
    kernels = {}
    for line in text.splitlines():
        if line in tables:
            table = line
            continue
        if table is not None:
            m = re.match(r"^(\d+) (.*)$", line)
            if m:
                tables[table][int(m.group(1))] = m.group(2)
                continue
            table = None
        m = re.match(r"\s+(?:ROOT )?%([\w.\-]+) = .*stack_frame_id=(\d+)", line)
        if m:
            kernels[m.group(1)] = int(m.group(2))
    files = {k: v.strip('"') for k, v in tables["FileNames"].items()}
    funcs = {k: v.strip('"') for k, v in tables["FunctionNames"].items()}
    frames = {}
    for k, v in tables["StackFrames"].items():
        loc = dict(re.findall(r"(\w+)=(\d+)", v))
        fl = dict(re.findall(r"(\w+)=(\d+)", tables["FileLocations"][int(loc["file_location_id"])]))
        frames[k] = (files[int(fl["file_name_id"])], funcs[int(fl["function_name_id"])], int(fl["line"]),
                     int(loc["parent_frame_id"]) - 1)
    return kernels, frames


def source_of(frame_id: int, frames, by: str, package: str = "biofilm_jax"):
    """The innermost frame of ``package`` on the stack of ``frame_id``, as a label."""
    while frame_id in frames:
        path, func, line, parent = frames[frame_id]
        if f"/{package}/" in path:
            rel = path[path.rindex(f"/{package}/") + len(package) + 2:]
            return f"{rel}:{line}" if by == "line" else f"{rel} {func}"
        if parent == frame_id:
            break
        frame_id = parent
    return "(outside the package)"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default="1000")
    ap.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    ap.add_argument("--scheme", default="semi_implicit")
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--warmup", type=int, default=100, help="untimed steps first, to relax the cells")
    ap.add_argument("--repeats", type=int, default=5, help="untraced chunks timed for the overhead estimate")
    ap.add_argument("--by", default="function", choices=["function", "line", "kernel"])
    ap.add_argument("--top", type=int, default=30)
    args = ap.parse_args(argv)

    work = tempfile.mkdtemp(prefix="trace_chunk_")
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --xla_dump_to={work}/hlo").strip()
    import jax

    sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
    from profile_step import relaxed_run

    cfg, run, carry, m, cap = relaxed_run(args.scene, args.dtype, args.scheme, args.warmup)

    def chunk():
        return jax.block_until_ready(run.chunk(carry, args.steps))

    chunk()
    walls = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        chunk()
        walls.append(time.perf_counter() - t0)
    wall_us = 1e6 * float(np.median(walls)) / args.steps
    jax.profiler.start_trace(f"{work}/trace", create_perfetto_trace=True)
    chunk()
    jax.profiler.stop_trace()

    events = [e for e in json.load(gzip.open(glob.glob(f"{work}/trace/**/*.trace.json.gz", recursive=True)[0]))
              ["traceEvents"] if e.get("ph") == "X" and not e["name"].startswith(CONTAINERS)]
    modules = sorted(glob.glob(f"{work}/hlo/*jit_chunk_steps.cpu_after_optimizations.txt"), key=os.path.getsize)
    kernels, frames = hlo_frames(open(modules[-1]).read())
    total = collections.Counter()
    calls = collections.Counter()
    for e in events:
        if args.by == "kernel":
            label = re.sub(r"\.\d+$", "", e["name"])
        else:
            label = source_of(kernels[e["name"]], frames, args.by) if e["name"] in kernels else "(not in the chunk)"
        total[label] += e["dur"]
        calls[label] += 1
    n_steps, n_events = args.steps, len(events)
    traced = sum(total.values()) / n_steps
    c = max((traced - wall_us) / (n_events / n_steps), 0.0)
    print(f"{m} cells, capacity {cap}, {args.dtype}, {args.scheme}, {args.steps}-step chunk: "
          f"{wall_us:.0f} us per step untraced (median of {args.repeats}), {traced:.0f} traced; "
          f"{n_events / n_steps:.0f} kernels per step, overhead c = {c:.2f} us each")
    print(f"{'traced us':>10} {'calls':>7} {'adjusted':>9} {'share':>6}  per step, by {args.by}")
    adjusted = {k: max(v / n_steps - c * calls[k] / n_steps, 0.0) for k, v in total.items()}
    norm = sum(adjusted.values()) or 1.0
    for label, _ in sorted(adjusted.items(), key=lambda kv: -kv[1])[:args.top]:
        print(f"{total[label] / n_steps:10.1f} {calls[label] / n_steps:7.1f} {adjusted[label]:9.1f} "
              f"{100 * adjusted[label] / norm:5.1f}%  {label}")


if __name__ == "__main__":
    main()
