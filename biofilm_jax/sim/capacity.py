"""The capacity buckets of a run's cell slots (host side): which capacity a run starts
at, and which it grows to when a division finds no free slot (`run.Run.grow_buffers`).

Each capacity is one compile of the chunk (`colony.run_chunk`), and every per-cell and
per-pair term runs over all slots, dead ones included: the buckets trade compiles
against empty slots.  Tested in tests/sim/test_capacity.py.
"""

from __future__ import annotations

__all__ = ["CAPACITY_STEPS", "capacity_at_least", "grown_capacity"]

#: Relative steps of the cell capacity within each doubling from 1,024 slots up (`capacity_at_least`).
CAPACITY_STEPS = (1.0, 1.25, 1.5, 1.75)


def capacity_at_least(n: float) -> int:
    """The smallest capacity bucket ≥ n: 64, 256, 1,024 (×4 while small: each new
    capacity costs a compile), then 1,024·2^k × `CAPACITY_STEPS` (1,280, 1,536, 1,792,
    2,048, 2,560, …).

    Every per-cell and per-pair term of the step runs over all slots, dead ones
    included, so the step's cost is that of its capacity: with ×2 growth a colony ran
    in 50–100 % full arrays, with these buckets in 80–100 %, at the price of up to
    four compiles per doubling instead of one (a growing run takes every other bucket from
    1,280 on: `grown_capacity`).  The capacity is not part of the run
    (`contacts.canonical_order`, `compiler.CHUNK_COMPILER_OPTIONS`;
    tests/sim/test_capacity.py) among the capacities below 4,096, and among those from
    4,096 on; across 4,096, where the contact terms start running in blocks
    (`physics.pair_sums.pair_blocks`), it may change a run at round-off.
    """
    cap = 64
    while cap < n and cap < 1024:
        cap *= 4
    if cap >= n:
        return cap
    base = 1024
    while True:
        for f in CAPACITY_STEPS:
            if base * f >= n:
                return int(base * f)
        base *= 2


def grown_capacity(capacity: int, small_factor: int = 4) -> int:
    """The capacity after ``capacity``, for a colony that filled it: ×``small_factor``
    below 1,024 slots (at least 64), from 1,024 on the bucket ≥ 1.25 × capacity (`capacity_at_least`:
    1,280 → 1,792 → 2,560 → 3,584 → 5,120 …, ~×1.4, two compiles per doubling).

    A function of the capacity alone, so that the next program is known in advance
    (`ahead`), and so that a run's capacities depend on nothing but the run: where an
    XLA:CPU version sums in another order at another size (YNNPACK's reductions from
    1,536 rows in jaxlib 0.10.2, which `compiler` turns off where it can), the capacity
    sets a run's round-off (docs/performance.md, fourteenth session).  (Until the
    fourteenth session it was the next bucket and at least 1.25 × the live cells at the
    start of the chunk that overflowed: up to four compiles per doubling.)

    A growth that would land on 1,024 slots goes on to 1,280: a colony that outgrows 256
    (or 512) slots and then passes 1,024 cells would need 1,280 within a quarter of a
    doubling, so the 1,024-slot program would cost a compile (~9 s cold, ~2.5 s warm on
    a 2-core machine) for a short stay; one that stops below 1,024 cells pays 25 % more
    per step instead.  (The default 10-h run: 256 → 1,280 slots, two programs instead of
    three, the same cells bit for bit.)"""
    cap = max(64, small_factor * capacity) if capacity < 1024 else capacity_at_least(1.25 * capacity)
    return capacity_at_least(1025) if cap == 1024 else cap
