"""Compaction of a mask: the entry of each slot of a shorter buffer.

A compaction writes the kept entries of a bool mask, in order, into a shorter buffer.
``jnp.cumsum`` gives each entry's slot (the stepper still uses it over the N slots, for
removals, where it is cheap), but XLA:CPU lowers it as a reduce-window tree over all L
entries, 6–16 ns per entry (2.3–6 ms for the 368,640 candidates of a 1,280-slot rebuild,
by machine load), and a scatter of every entry to its slot costs as much again.
`kept_indices` packs the mask into 32-bit words and uses their population counts, in
exact integer arithmetic, to give each slot's entry — what ``jnp.nonzero(keep, size=…)``
gives — by gathers with O(size + L/32) memory: the pairs of a jax-md list rebuild
(`neighbors`, where L is 9 × 32 candidates per slot), the contact list of a prune, the
mothers and free slots of a division (`colony`) and the daughters' list entries
(`contacts`).  (An ``exclusive_ranks`` for a scatter, each entry's slot, was used by the
prune and the division pairs until both gathered: 40 % off a re-prune at 20,000 cells.)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["kept_indices", "OUTPUT_BLOCK", "BLOCKED_FROM"]

#: Outputs per block of `kept_indices` (for a ``size`` that is a multiple of it): blocks
#: past the count are filled, not searched.
OUTPUT_BLOCK = 8192
#: The smallest ``size`` computed in blocks by default: below it the searches cost less than
#: the loop's compile (the default run, whose lists stay below it, compiled ~5 s slower in
#: all with blocks from 8,192 on).
BLOCKED_FROM = 65536


def _words(keep):
    """The bool vector ``keep`` (L,) as 32-bit words (⌈L/32⌉,), bit b of word w = keep[32w + b],
    with each word's population count and the exclusive prefix sum of those counts."""
    L = keep.shape[0]
    bits = jnp.pad(keep, (0, (-L) % 32)).reshape(-1, 32).astype(jnp.uint32)
    words = jnp.sum(bits << jnp.arange(32, dtype=jnp.uint32), axis=1, dtype=jnp.uint32)  # distinct bits: the sum is the OR
    per_word = jax.lax.population_count(words).astype(jnp.int32)
    return words, per_word, jnp.cumsum(per_word, dtype=jnp.int32) - per_word


def _below(words, b):
    """Set bits of ``words`` below bit position ``b`` (0–31), int32, elementwise."""
    return jax.lax.population_count(words & ((jnp.uint32(1) << b) - jnp.uint32(1))).astype(jnp.int32)


def kept_indices(keep, size: int, block: int | None = None):
    """(indices, count): the positions of the first ``size`` kept entries of the bool vector
    ``keep`` (L,), in order, as int32 (size,) filled with L beyond the last one — what
    ``jnp.nonzero(keep, size=size, fill_value=L)[0]`` gives — and how many are kept in all.

    By gathers, not a scatter: output k finds the block of 32 words holding the (k+1)-th
    kept entry by a binary search over the blocks' prefix counts (L/1,024 of them, small
    enough to stay in cache), the word within the block by counting the block's 32 prefix
    counts ≤ k, and the bit by a binary search over the word's population counts below
    each bit.  Memory O(size + L/32): no array of length L but ``keep`` itself, which XLA
    fuses into the packing when it is computed elementwise, and the (size, 32) comparison
    of each output's block is fused into its count (a 1,280-slot rebuild, 32 outputs per
    slot: 2.0 KB of temporaries per slot by `memory_analysis`, less than that comparison
    alone would take, against 6.8 KB for a scatter of ranks from a prefix count).

    A ``size`` of at least `BLOCKED_FROM` and a multiple of `OUTPUT_BLOCK` (or of ``block``,
    if given: blocks of that many outputs whatever the size) is computed in blocks of
    outputs, and a block that starts past the count is filled with L without its searches
    (``lax.cond``): the buffers this serves hold several times their count.  The integers
    are the same either way.
    """
    L = keep.shape[0]
    words, per_word, before = _words(keep)
    W = words.shape[0]
    inclusive = before + per_word
    blocks = jnp.pad(inclusive, (0, (-W) % 32), mode="edge").reshape(-1, 32)  # each block's inclusive counts
    count = inclusive[-1]

    def outputs(k):
        blk = jnp.searchsorted(blocks[:, -1], k, side="right").astype(jnp.int32)  # first block with more than k
        found = blk < blocks.shape[0]
        blk = jnp.minimum(blk, blocks.shape[0] - 1)
        w = jnp.minimum(32 * blk + jnp.sum(blocks[blk] <= k[:, None], axis=1, dtype=jnp.int32), W - 1)
        r, word = k - before[w], words[w]
        bit = jnp.zeros_like(k)
        for step in (16, 8, 4, 2, 1):  # the largest b with at most r set bits below it: the (r+1)-th set bit
            up = bit + step
            bit = jnp.where(_below(word, up.astype(jnp.uint32)) <= r, up, bit)
        return jnp.where(found, 32 * w + bit, L)

    B = block if block is not None else (OUTPUT_BLOCK if size >= BLOCKED_FROM else size)
    nb = size // B if size > B and size % B == 0 else 1
    if nb == 1:
        return outputs(jnp.arange(size, dtype=jnp.int32)), count
    # buffers are sized for the densest case: outputs past the count are L, found without a search
    fill = jnp.full((B,), L, jnp.int32)
    starts = jnp.arange(nb, dtype=jnp.int32) * B
    out = jax.lax.map(lambda k0: jax.lax.cond(
        k0 < count, lambda k0: outputs(k0 + jnp.arange(B, dtype=jnp.int32)), lambda k0: fill, k0), starts)
    return out.reshape(-1), count
