"""Ranks of the kept entries of a mask: where a compaction puts each one.

Every compaction in the stepper (the jax-md pairs of a rebuild, `neighbors`; the contact
list of a prune and the pairs of new daughters, `contacts`) writes entry k of a bool mask
to slot "number of kept entries before k".  ``jnp.cumsum`` gives that, but XLA:CPU lowers
it as a reduce-window tree over all L entries, ~6 ns per entry (2.3 ms for the 368,640
candidates of a 1,280-slot rebuild); `exclusive_ranks` gets the same integers from 32-bit
words and their population counts, ~5× faster.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["exclusive_ranks"]


def exclusive_ranks(keep):
    """(rank, count) of a bool vector ``keep`` (L,): rank[k] = number of kept entries
    before k (int32, (L,); = cumsum(keep) − keep exactly), count = kept entries in all.

    The mask is packed into words of 32 bits; each word's population count, a prefix sum
    over the L/32 words and, within a word, the count of the set bits below give the
    rank.  Integer arithmetic throughout, so the result is exact (L < 2³¹).
    """
    L = keep.shape[0]
    bits = jnp.pad(keep, (0, (-L) % 32)).reshape(-1, 32).astype(jnp.uint32)
    b = jnp.arange(32, dtype=jnp.uint32)
    words = jnp.sum(bits << b, axis=1, dtype=jnp.uint32)  # distinct bits: the sum is the OR
    per_word = jax.lax.population_count(words).astype(jnp.int32)
    before = jnp.cumsum(per_word, dtype=jnp.int32) - per_word
    below = jax.lax.population_count(words[:, None] & ((jnp.uint32(1) << b) - jnp.uint32(1))).astype(jnp.int32)
    return (before[:, None] + below).reshape(-1)[:L], before[-1] + per_word[-1]
