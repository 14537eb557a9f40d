"""Where a chunk's time goes, kernel by kernel, attributed to the source that made each kernel.

    python benchmarks/trace_chunk.py [SCENE.npz | N] [--dtype float32] [--scheme semi_implicit]
                                     [--steps 150] [--dt-s 2] [--by function|line|kernel] [--top 30]

`profile_step.py` times each piece of a step jitted alone; at 1,000 cells that is mostly
dispatch, and the pieces fuse otherwise inside the chunk.  This tool times the chunk as a
run compiles it: one chunk of ``--steps`` steps under ``jax.profiler`` (XLA:CPU records one
event per thunk: a fused kernel, a scatter, a copy, a loop), and each kernel is attributed,
through the stack-frame table of the chunk's optimized HLO (dumped with ``--xla_dump_to``), to
the innermost frame of this package that made it (``--by function``: file and function;
``--by line``: file and line; ``--by kernel``: the kernel's name).

The profiler adds to each event's duration, which matters for a small kernel at 1,000
cells.  So the table also gives an *adjusted* time: each event's duration less a fixed
overhead c per event, with c = (traced time of all kernels − untraced wall time of the
chunk) / (kernels), measured on the same chunk (the median of ``--repeats`` untraced runs),
or, where the kernels' traced time is below the untraced wall time, c = 0 and the rest is
shown as the runtime's time between kernels.  The adjusted column adds up to the chunk's
wall time; it assumes every event costs the profiler the same and that kernels do not
overlap in time (XLA:CPU runs a chunk's thunks one after another, except a few split over
threads).  Read it for proportions, not to the microsecond.  Copies and other instructions
without a source frame (a loop's plumbing) are one line per opcode.
A measuring tool, not a test.
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import os
import re
import shutil
import sys
import tempfile
import time

import numpy as np

# instructions whose events contain other events (loops, conditionals, calls)
CONTAINERS = ("while", "conditional", "call")


def hlo_frames(text: str):
    """(instructions, frames) from an optimized HLO module's text: instruction name →
    (opcode, stack frame id or None), and frame id → (file, function, line, parent id) from
    its FileNames … StackFrames tables.  Frame ids start at 1; a frame's printed
    parent_frame_id is its parent's id + 1, so a root frame's is 1 (parent 0: none), as
    `tests/sim/test_trace_chunk.py` checks on a compiled call chain."""
    tables = {k: {} for k in ("FileNames", "FunctionNames", "FileLocations", "StackFrames")}
    table = None
    instructions = {}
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
        m = re.match(r"\s+(?:ROOT )?%([\w.\-]+) = ", line)
        if m:
            frame = re.search(r"stack_frame_id=(\d+)", line)
            instructions[m.group(1)] = (_opcode(line[m.end():]), int(frame.group(1)) if frame else None)
    files = {k: v.strip('"') for k, v in tables["FileNames"].items()}
    funcs = {k: v.strip('"') for k, v in tables["FunctionNames"].items()}
    frames = {}
    for k, v in tables["StackFrames"].items():
        loc = dict(re.findall(r"(\w+)=(\d+)", v))
        fl = dict(re.findall(r"(\w+)=(\d+)", tables["FileLocations"][int(loc["file_location_id"])]))
        frames[k] = (files[int(fl["file_name_id"])], funcs[int(fl["function_name_id"])], int(fl["line"]),
                     int(loc["parent_frame_id"]) - 1)
    return instructions, frames


def _opcode(rest: str) -> str:
    """The opcode of an HLO instruction from the text after its "= ": a type (a tuple type
    in parentheses, or one word), then the opcode up to its operands' parenthesis."""
    i = 0
    if rest.startswith("("):
        depth = 0
        for i, ch in enumerate(rest):
            depth += (ch == "(") - (ch == ")")
            if depth == 0:
                break
        i += 1
    else:
        i = rest.index(" ")
    m = re.match(r"\s*([\w\-]+)\(", rest[i:])
    return m.group(1) if m else ""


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
    ap.add_argument("--dt-s", type=float, help="step (s); default the config's 2 s (Euler needs <= 0.5 s)")
    ap.add_argument("--warmup", type=int, default=100, help="untimed steps first, to relax the cells")
    ap.add_argument("--repeats", type=int, default=5, help="untraced chunks timed for the overhead estimate")
    ap.add_argument("--by", default="function", choices=["function", "line", "kernel"])
    ap.add_argument("--top", type=int, default=30)
    args = ap.parse_args(argv)

    if "jax" in sys.modules:
        sys.exit("trace_chunk: run it as a script (it sets XLA_FLAGS before JAX is imported)")
    work = tempfile.mkdtemp(prefix="trace_chunk_")
    try:
        _trace(args, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)  # the HLO dumps: thousands of files


def _trace(args, work: str):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --xla_dump_to={work}/hlo").strip()
    import jax

    # a program loaded from a persistent compilation cache is not compiled, so not dumped
    jax.config.update("jax_enable_compilation_cache", False)

    sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
    from profile_step import relaxed_run

    cfg, run, carry, m, cap = relaxed_run(args.scene, args.dtype, args.scheme, args.warmup, args.dt_s)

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
              ["traceEvents"] if e.get("ph") == "X"]
    # the chunk's module: of the chunk programs compiled, the one that names the most events
    names = collections.Counter(e["name"] for e in events)
    parsed = [hlo_frames(open(f).read()) for f in glob.glob(f"{work}/hlo/*jit_chunk_steps.cpu_after_optimizations.txt")]
    if not parsed:
        sys.exit("trace_chunk: no chunk program was compiled in this process, so none was dumped")
    instructions, frames = max(parsed, key=lambda p: sum(v for k, v in names.items() if k in p[0]))
    # a kernel: an event named after one of its instructions that is not a loop, conditional or
    # call (those contain the kernels of their bodies); the runtime's own events are left out
    events = [e for e in events if e["name"] in instructions and instructions[e["name"]][0] not in CONTAINERS]
    total = collections.Counter()
    calls = collections.Counter()
    for e in events:
        opcode, frame = instructions[e["name"]]
        if args.by == "kernel":
            label = re.sub(r"\.\d+$", "", e["name"])
        elif frame is None:
            label = f"(no source frame: {opcode})"
        else:
            label = source_of(frame, frames, args.by)
        total[label] += e["dur"]
        calls[label] += 1
    n_steps, n_events = args.steps, len(events)
    if not n_events:
        sys.exit("trace_chunk: the profile holds no kernel of the chunk's program")
    traced = sum(total.values()) / n_steps
    c = max((traced - wall_us) / (n_events / n_steps), 0.0)
    print(f"{m} cells, capacity {cap}, {args.dtype}, {args.scheme}, dt {float(cfg.run.dt):g} s, {args.steps}-step chunk: "
          f"{wall_us:.0f} us per step untraced (median of {args.repeats}), {traced:.0f} traced; "
          f"{n_events / n_steps:.0f} kernels per step, overhead c = {c:.2f} us each")
    print(f"{'traced us':>10} {'calls':>7} {'adjusted':>9} {'share':>6}  per step, by {args.by}")
    adjusted = {k: max(v / n_steps - c * calls[k] / n_steps, 0.0) for k, v in total.items()}
    if traced < wall_us:  # the rest of the wall time: the runtime's work between the kernels
        adjusted["(between kernels: the runtime)"] = wall_us - traced
    norm = sum(adjusted.values()) or 1.0
    for label, _ in sorted(adjusted.items(), key=lambda kv: -kv[1])[:args.top]:
        print(f"{total[label] / n_steps:10.1f} {calls[label] / n_steps:7.1f} {adjusted[label]:9.1f} "
              f"{100 * adjusted[label] / norm:5.1f}%  {label}")


if __name__ == "__main__":
    main()
