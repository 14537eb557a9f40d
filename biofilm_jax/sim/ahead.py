"""Compiling the next capacity's chunk while the current one runs (host side).

A run's jitted chunk (`colony.run_chunk`) is compiled once per capacity of cell slots,
and XLA takes seconds for each (most of a short run's wall time from a cold cache).
The capacity a run grows to next is known in advance (`run.grown_capacity`), and so is
the rest of that program's signature (buffer sizes, the neighbour grid of that
capacity), so `CompileAhead` compiles it in a background thread (``jax.jit(...).lower(
...).compile()``, which releases the GIL) while the current capacity's chunks run on the
other core; when the run grows, the chunk at the new capacity calls that executable.
Only a program whose signature — the pytree structure with its static fields, every
leaf's shape and dtype, and the static arguments — equals the one predicted is used;
anything else (a layout the colony outgrew, a buffer grown in between) goes the usual
jit way.  The executable is the one jit would have built for the same signature, so
results are bit for bit those of a run without it (tested).

Opt-in (``BIOFILM_JAX_COMPILE_AHEAD=1``): on a machine whose cores are all busy the
extra thread only slows the run, the gain on an idle one is not yet measured, and a
run that ends while a compile is in flight waits for it (`CompileAhead.close`).
"""

from __future__ import annotations

import threading

import jax

__all__ = ["CompileAhead", "signature"]


def signature(args: tuple, static: dict):
    """What identifies a compiled program: the pytree of ``args`` (with its static
    fields), each leaf's abstract value (shape, dtype, weak type) and ``static``."""
    leaves, tree = jax.tree.flatten(args)
    return tree, tuple(jax.typeof(x) for x in leaves), tuple(sorted(static.items()))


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
