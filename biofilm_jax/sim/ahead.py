"""Compiling the next capacity's chunk while the current one runs (host side).

A run's jitted chunk (`colony.run_chunk`) is compiled once per capacity of cell slots,
and XLA takes seconds for each (most of a short run's wall time from a cold cache).
The capacity a run grows to next is known in advance (`capacity.grown_capacity`), and so is
the rest of that program's signature (buffer sizes, the neighbour grid of that
capacity), so `CompileAhead` compiles it in a background thread (``jax.jit(...).lower(
...).compile()``, which releases the GIL) while the current capacity's chunks run on the
other core; when the run grows, the chunk at the new capacity calls that executable.
Only a program whose signature — the pytree structure with its static fields, every
leaf's shape and dtype, and the static arguments — equals the one predicted is used;
anything else (a layout the colony outgrew, a buffer grown in between) goes the usual
jit way.  The executable is the one jit would have built for the same signature, so
results are bit for bit those of a run without it (tested).

When to start is decided at each frame's end (`worth_compiling_ahead`, pure host
arithmetic): the colony's net growth rate (`net_growth_rate`: observed over the last 30
simulated minutes once it has 32 cells — removal included — ⟨α⟩ before) predicts when
it fills its slots; the compile starts only if that comes before t_end and the frames
after it would take longer (at the measured wall per frame, scaled to the new capacity)
than a compile does (the first chunk's wall minus a normal chunk's).  A speculative
compile that is never used costs a core for a compile's time, and a run that ends while
one is in flight waits for it (`CompileAhead.close`), so a filling predicted near the
end is not worth it.  On by default where the process may use ≥ 2 cores
(`os.sched_getaffinity`); ``BIOFILM_JAX_COMPILE_AHEAD=0`` or ``=1`` turns it off or on
whatever the cores (on, the rule above still decides when; the tests keep it off:
tests/conftest.py).  Measured in docs/performance.md
("fourteenth session"): the default run from a cold cache, off against on.
"""

from __future__ import annotations

import math
import os
import threading

import jax
import numpy as np

__all__ = ["CompileAhead", "Planner", "signature", "net_growth_rate", "worth_compiling_ahead", "enabled"]

#: Net growth is measured from this many live cells on (`net_growth_rate`) ...
MIN_CELLS = 32
#: ... over this much simulated time (s).
WINDOW = 1800.0


def enabled(environ=None, cores: int | None = None) -> bool:
    """Whether a run compiles ahead: ``BIOFILM_JAX_COMPILE_AHEAD`` = "0"/"1" if set, else
    whether the process may run on ≥ 2 cores (the compile needs one of its own)."""
    flag = (os.environ if environ is None else environ).get("BIOFILM_JAX_COMPILE_AHEAD", "")
    if flag in ("0", "1"):
        return flag == "1"
    if cores is None:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return cores >= 2


def net_growth_rate(history, alpha_mean: float, *, min_cells: int = MIN_CELLS, window: float = WINDOW) -> float:
    """The colony's net growth rate (1/s) from ``history``, [(t (s), live cells)] at frame
    ends, oldest first: ln(N₁/N₀)/(t₁ − t₀) from the last entry back to the latest one at
    least ``window`` older (or the oldest), divisions and removals together — or the mean
    growth rate ``alpha_mean`` (S1) while the colony has fewer than ``min_cells`` cells
    (a few cells grow in steps, and removal has not begun)."""
    t1, n1 = history[-1]
    if n1 < min_cells:
        return float(alpha_mean)
    older = [(t, n) for t, n in history[:-1] if t1 - t >= window]
    t0, n0 = older[-1] if older else (history[0] if len(history) > 1 else (t1, n1))
    if t1 <= t0 or n0 <= 0:
        return float(alpha_mean)
    return math.log(n1 / n0) / (t1 - t0)


def worth_compiling_ahead(*, t: float, t_end: float, n: int, capacity: int, next_capacity: int, rate: float,
                          frame_dt: float, frame_wall: float, compile_wall: float) -> bool:
    """Whether to compile the next capacity's chunk now: the colony of ``n`` cells at time
    ``t``, growing at ``rate`` (1/s, `net_growth_rate`), fills its ``capacity`` slots at
    t_hit = t + ln(capacity/n)/rate; yes if t_hit < ``t_end`` and the frames left after it,
    (t_end − t_hit)/``frame_dt`` of them at ``frame_wall`` × next_capacity/capacity seconds
    each (a step's cost goes with its slots), take longer than ``compile_wall`` seconds.
    A rate ≤ 0 never fills it."""
    if rate <= 0.0 or n <= 0:
        return False
    t_hit = t + max(0.0, math.log(capacity / n)) / rate
    if t_hit >= t_end:
        return False
    wall_after = (t_end - t_hit) / frame_dt * frame_wall * next_capacity / capacity
    return wall_after > compile_wall


def signature(args: tuple, static: dict):
    """What identifies a compiled program: the pytree of ``args`` (with its static
    fields), each leaf's abstract value (shape, dtype, weak type) and ``static``."""
    leaves, tree = jax.tree.flatten(args)
    return tree, tuple(jax.typeof(x) for x in leaves), tuple(sorted(static.items()))


class Planner:
    """What a run records at each frame's end for `worth_compiling_ahead`: (t, live
    cells) over the last two `WINDOW`s and the wall time of every frame by capacity (the
    first frame at a capacity includes its compile)."""

    def __init__(self):
        self.history = []   # (t (s), live cells), oldest first
        self.walls = {}     # capacity → wall times (s) of its frames
        self.key = None     # what the last compile ahead was started for (`decide`)

    def record(self, t: float, n_alive: int, capacity: int, wall: float) -> None:
        self.history = [(t0, n0) for t0, n0 in self.history if t - t0 <= 2 * WINDOW] + [(t, n_alive)]
        self.walls.setdefault(capacity, []).append(wall)

    def decide(self, *, t: float, t_end: float, capacity: int, next_capacity: int, alpha_mean: float,
               frame_dt: float, key) -> bool:
        """`worth_compiling_ahead` on what was recorded, once two frames at ``capacity``
        are (a compile's wall: the first frame at a capacity less a normal one, the largest
        seen); False if a compile was started for this ``key`` (capacity, buffer sizes)."""
        walls = self.walls.get(capacity, [])
        if len(walls) < 2 or key == self.key:
            return False
        compile_wall = max(max(0.0, w[0] - float(np.median(w[1:]))) for w in self.walls.values() if len(w) > 1)
        rate = net_growth_rate(self.history, alpha_mean)
        if not worth_compiling_ahead(t=t, t_end=t_end, n=self.history[-1][1], capacity=capacity,
                                     next_capacity=next_capacity, rate=rate, frame_dt=frame_dt,
                                     frame_wall=float(np.median(walls[1:])), compile_wall=compile_wall):
            return False
        self.key = key
        return True


class CompileAhead:
    """At most one background compile at a time, and the executables it made.

    ``start(fn, args, static)`` begins compiling ``fn`` (a ``jax.jit``-ed function) for
    these arguments in a daemon thread; ``get(args, static)`` returns the executable for
    that signature — waiting for its compile to finish if it is the one running — or
    None.  A failed compile is dropped (the caller then compiles the usual way).
    """

    def __init__(self):
        self._job = None    # (signature, thread, result box) of the compile in flight
        self._ready = {}    # signature → compiled executable
        self.started = self.used = 0

    def start(self, fn, args: tuple, static: dict) -> None:
        sig = signature(args, static)
        if sig in self._ready or (self._job is not None and self._job[0] == sig):
            return
        box = {}

        def work():
            try:
                box["compiled"] = fn.lower(*args, **static).compile()
            except Exception as e:  # noqa: BLE001 — the caller compiles the usual way
                box["error"] = e

        thread = threading.Thread(target=work, name="biofilm-jax-compile-ahead", daemon=True)
        thread.start()
        self._job = (sig, thread, box)
        self.started += 1

    def get(self, args: tuple, static: dict):
        sig = signature(args, static)
        if self._job is not None and self._job[0] == sig:
            _, thread, box = self._job
            thread.join()
            self._job = None
            if "compiled" in box:
                self._ready = {sig: box["compiled"]}  # keep the current capacity's only
        compiled = self._ready.get(sig)
        if compiled is not None:
            self.used += 1
        return compiled

    def running(self) -> bool:
        """True while a compile is in flight."""
        return self._job is not None and self._job[1].is_alive()

    def close(self) -> None:
        """Wait for the compile in flight, if any, and drop it: a thread still inside XLA
        when the interpreter exits aborts the process ("exception not rethrown")."""
        if self._job is not None:
            self._job[1].join()
            self._job = None
        self._ready = {}
