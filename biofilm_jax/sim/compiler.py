"""The XLA options the chunk programs compile with (`colony.run_chunk`,
`batch.run_chunk_batch`, through ``jax.jit(..., compiler_options=...)``).

``xla_cpu_experimental_ynn_fusion_type`` = "" (no YNN fusion; as ``XLA_FLAGS`` the
measured form was ``=-reduce``, which leaves none in these programs, and the
``compiler_options`` form takes no "-"): XLA:CPU (jaxlib 0.10.2) hands a
reduction of ≥ 1,536 rows to YNNPACK, which sums in another order than XLA's own loops
(an (N, 3) sum: ((a₀ + a₂) + a₁) against ((a₀ + a₁) + a₂) below), so without it the
capacity of a run's arrays — not part of the model — set its round-off from 1,536 slots
on.  With it every reduction stays in XLA's loops: the same bits in 128, 1,280, 1,536
and 2,560 slots (tests/sim/test_capacity.py), the default run's file unchanged, and the
step 10–20 % faster at 5,000–20,000 cells on a 2-core AVX-512 host (docs/performance.md,
fourteenth session).  The flag is experimental: it is passed only to the jaxlib versions
it was checked on (`KNOWN`), since XLA rejects an option it does not know.
"""

from __future__ import annotations

import jaxlib.version

__all__ = ["CHUNK_COMPILER_OPTIONS", "CHUNK_JIT_KWARGS", "KNOWN", "chunk_compiler_options"]

#: jaxlib versions [from, to) on which the option is known and was checked.
KNOWN = ((0, 10, 2), (0, 11, 0))


def chunk_compiler_options(version=None) -> dict:
    """The chunk's ``compiler_options`` for a jaxlib version (default: the installed one)."""
    v = tuple(int(x) for x in (version or jaxlib.version.__version_info__)[:3])
    if KNOWN[0] <= v < KNOWN[1]:
        return {"xla_cpu_experimental_ynn_fusion_type": ""}
    return {}


#: The options of the installed jaxlib (empty where the option is not known).
CHUNK_COMPILER_OPTIONS = chunk_compiler_options()
#: What the chunk's ``jax.jit`` takes: ``compiler_options`` only where there are options, so
#: that a JAX older than that argument still runs (with XLA's defaults).
CHUNK_JIT_KWARGS = {"compiler_options": CHUNK_COMPILER_OPTIONS} if CHUNK_COMPILER_OPTIONS else {}
