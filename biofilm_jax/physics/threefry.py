"""JAX's Threefry-2x32 random bits on the CPU lowered without a loop: the same bits, faster.

Every random draw of a run (growth rates at birth, the daughters' turn, the torque
noise; `growth.normal_by_id`) is ``jax.random`` with its default Threefry-2x32 (20
rounds; Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC 2011).  On
the CPU, JAX lowers each Threefry call to a ``while`` loop of 5 iterations of 4 rounds
("rolled"); on GPU and TPU it lowers the same 20 rounds written out ("unrolled").  The
colony's draws are small (one per dividing cell) and sit inside the step's division
branch: eight such loops per branch, each a handful of tiny kernels per iteration.
On XLA:CPU the loops cost more than the arithmetic — compiling them too: the default
run's chunk program compiled in 11.4–12.8 s unrolled against 14.5–15.5 s rolled, and
its steps took ~5 % less (benchmarks/profile_step.py; docs/performance.md).

`unroll_threefry_on_cpu` registers JAX's own unrolled lowering for the CPU.  Both
lowerings compute the same 32-bit integer arithmetic (additions mod 2³², rotations,
xors), so every bit drawn is the same; the tests check the specification's
known-answer vectors and a run against one under JAX's default lowering.  It is done
once, when `physics.growth` is imported, for the whole process (any ``jax.random``
call on the CPU); set ``BIOFILM_JAX_THREEFRY=rolled`` before the import to keep JAX's
default.  If a later JAX no longer has the private lowering it reuses, nothing is
changed (``unroll_threefry_on_cpu`` returns False).
"""

from __future__ import annotations

import os

__all__ = ["unroll_threefry_on_cpu", "ENV"]

#: Environment variable: "rolled" keeps JAX's CPU lowering of Threefry (a loop).
ENV = "BIOFILM_JAX_THREEFRY"

_done = None


def unroll_threefry_on_cpu() -> bool:
    """Lower ``threefry2x32`` on the CPU as on GPU/TPU (20 rounds, no loop); idempotent.

    Returns True if the unrolled lowering is registered, False if it was not (``ENV`` is
    "rolled", or this JAX lacks the lowering)."""
    global _done
    if _done is None:
        _done = False
        if os.environ.get(ENV, "").strip().lower() != "rolled":
            try:
                from jax._src.random import threefry2x32 as tf
                from jax.interpreters import mlir

                mlir.register_lowering(tf.threefry2x32_p, tf._threefry2x32_lowering_rule, platform="cpu")
                _done = True
            except (ImportError, AttributeError):
                pass
    return _done
