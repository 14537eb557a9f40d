"""The capacity buckets of a growing run (`run.capacity_at_least`, issue 11).

Every per-cell and per-pair term of the step runs over all slots, so the waste of a
capacity is its share of empty slots.  The buckets 1,024·2^k·{1, 1.25, 1.5, 1.75}
keep every capacity within 25 % of the next one, at four compiles per doubling;
checked here: the arithmetic of the rule, by hand.
"""

from biofilm_jax.sim.run import CAPACITY_STEPS, capacity_at_least


def test_buckets_by_hand():
    # below 1,024: ×4 from 64 (64, 256, 1,024); then 1,024 × (1.25, 1.5, 1.75, 2), 2,048 × (1.25, …)
    assert [capacity_at_least(n) for n in (0, 64, 65, 256, 257, 1024)] == [64, 64, 256, 256, 1024, 1024]
    assert [capacity_at_least(n) for n in (1025, 1280, 1281, 1537, 1793, 2049, 2561, 3585)] == \
        [1280, 1280, 1536, 1792, 2048, 2560, 3072, 4096]
    assert capacity_at_least(100_000 * 1.25) == 131_072   # 2^17: 125,000 > 1.75 × 2^16 = 114,688


def test_buckets_are_increasing_and_at_most_125_percent_apart():
    caps = sorted({capacity_at_least(n) for n in range(1024, 70_000, 7)})
    ratios = [b / a for a, b in zip(caps, caps[1:])]
    assert all(r > 1 for r in ratios)
    # consecutive buckets differ by 1.25, 1.2, 1.1667, 1.1429 (= 1.25/1, 1.5/1.25, 1.75/1.5, 2/1.75)
    assert max(ratios) <= 1.25 + 1e-12
    assert len(CAPACITY_STEPS) == 4  # four compiles per doubling at most
