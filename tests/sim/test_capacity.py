"""The capacity buckets of a growing run (`capacity.capacity_at_least`, issue 11).

Every per-cell and per-pair term of the step runs over all slots, so the waste of a
capacity is its share of empty slots.  The buckets 1,024·2^k·{1, 1.25, 1.5, 1.75}
keep every capacity within 25 % of the next one; a growing run takes every other
one from 1,280 on (`capacity.grown_capacity`: two compiles per doubling); checked
here: the arithmetic of the rules, by hand.
"""

import pytest

from biofilm_jax.sim.capacity import CAPACITY_STEPS, capacity_at_least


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


def _colony(dtype, capacity):
    """40 packed horizontal cells of random length up to ℓ_div (many divide within minutes)
    and one detached cell (removed at the first step), in ``capacity`` slots."""
    import jax.numpy as jnp
    import numpy as np

    from biofilm_jax.config import parse_config
    from biofilm_jax.sim.colony import new_carry
    from biofilm_jax.sim.scenes import packed_colony
    from biofilm_jax.sim.state import make_state

    cfg = parse_config({"model": {"mode": "quasi3d"}, "run": {"dtype": "float32", "dt_s": 2.0}})
    p = cfg.params
    r, n, _ = packed_colony(40, p, seed=1)
    l = np.random.default_rng(5).uniform(float(p.l0), 0.999 * float(p.l_div), len(r))
    r[:, 0] *= 1.3
    r, n, l = np.r_[r, [[0.0, 0.0, 4.0]]], np.r_[n, [[1.0, 0.0, 0.0]]], np.r_[l, 1.0]
    state = make_state(r, n, l, float(p.alpha_mean), capacity=capacity, dtype=dtype)
    state = state.replace(alpha=jnp.where(state.alive, float(p.alpha_mean), 0.0))
    return cfg, new_carry(state, h=2.0, next_id=len(l))


def capacity_free_check():
    """The body of the test below (run in a process of its own, under XLA's defaults)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from biofilm_jax.sim.run import Run

    out = []
    for capacity, per_slot in [(128, 4), (1280, 4), (2560, 4), (128, 1)]:
        cfg, carry = _colony(jnp.float32, capacity)
        run = Run(cfg, jnp.float32, jax.random.PRNGKey(0))
        run.contacts_per_slot = per_slot
        run.regrid(carry)
        new = run.advance(carry, 300)
        alive = np.asarray(new.cells.alive)
        order = np.argsort(np.asarray(new.cells.id)[alive])
        out.append({k: np.asarray(getattr(new.cells, k))[alive][order] for k in ("id", "r", "n", "l", "alpha")})
        out[-1]["counts"] = (int(new.n_divisions), int(new.n_removed), run.contacts_per_slot)
    (a, *others) = out
    assert a["counts"][0] >= 10 and a["counts"][1] == 1
    assert out[3]["counts"][2] > 1  # the 1-per-slot list overflowed and was grown
    for b in others:
        assert a["counts"][:2] == b["counts"][:2]
        for k in ("id", "r", "n", "l", "alpha"):
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def full_list_check():
    """A packed disc of 420 cells (no division in 150 steps, re-prunes as its overlaps
    relax) in 512 and 2,560 slots, and in 4,096 and 5,120, where the contact terms run in
    blocks: the same live cells, bit for bit, in each pair, although its 1,174
    listed contacts fill more than half of the smaller list (2,048 entries) and less
    than an eighth of the larger (10,240).  Why half: jitted alone, outside the chunk,
    an elementwise pair term can come out one ulp apart at the last entries of each of
    XLA:CPU's parallel tasks, which split a 2-thread host's array at half its length
    (docs/performance.md, "fifteenth session"); the colony's 40 cells above never reach
    it.  The check can fail: under the suite's loop emitters on 2 threads, n came out one
    ulp apart in 4 of 419 cells (and passed on one thread, where no array is split)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from biofilm_jax.config import parse_config
    from biofilm_jax.sim.colony import new_carry
    from biofilm_jax.sim.run import Run
    from biofilm_jax.sim.scenes import packed_colony
    from biofilm_jax.sim.state import make_state

    cfg = parse_config({"model": {"mode": "quasi3d"}, "run": {"dtype": "float32", "dt_s": 2.0}})
    p = cfg.params
    r, n, l = packed_colony(420, p, seed=1)
    out = []
    for capacity in (512, 2560, 4096, 5120):
        state = make_state(r, n, l, float(p.alpha_mean), capacity=capacity, dtype=jnp.float32)
        run = Run(cfg, jnp.float32, jax.random.PRNGKey(0))
        carry = new_carry(state, h=2.0, next_id=len(l))
        run.regrid(carry)
        new = run.advance(carry, 150)
        used = int(np.sum(np.asarray(run.chunk(new, 1)[1].contacts.pairs[0]) < capacity))
        alive = np.asarray(new.cells.alive)
        order = np.argsort(np.asarray(new.cells.id)[alive])
        out.append((used, {k: np.asarray(getattr(new.cells, k))[alive][order] for k in ("id", "r", "n", "l")}))
    (used, a), (_, b), (_, c), (_, d) = out
    assert used > 0.5 * 4 * 512, used  # more than half of the smaller list is in use
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        # from 4,096 slots the contact terms run in blocks (`pair_sums.pair_blocks`): the
        # same among themselves; against the whole list, round-off apart in general
        np.testing.assert_array_equal(c[k], d[k], err_msg=k)


def test_the_capacity_grid_and_list_sizes_are_not_part_of_the_run():
    """A chunk of 300 steps (≥ 10 divisions, a removal, re-prunes) in 128, 1,280 and 2,560
    slots — different grids, boxes and jax-md bins — and with a contact list of 1 entry per
    slot, which overflows and is grown and the chunk redone: the same live cells, bit for
    bit.  The pair sums run in `contacts.canonical_order`, a division whose pairs do not fit
    compacts the list or overflows it, never forces a prune (issue 11), and no reduction is
    handed to YNNPACK, whose order differs from XLA's loops from 1,536 rows on
    (`compiler.CHUNK_COMPILER_OPTIONS`; without it 2,560 slots differ from 128 in one ulp).

    Under XLA's defaults, what a user's run compiles with, in a process of its own: under
    the suite's loop emitters (conftest.TEST_XLA_FLAGS) an AVX-512 host gave n one ulp
    apart in 2 of 41 cells after one step between 128 and 1,280 slots.  They split each
    loop between the threads at points set by the array's length, and an entry at the end
    of a thread's share can come out one ulp apart: on one thread (``taskset -c 0``) the
    same check passes under them too (fifteenth session).  Then the same for a
    colony whose contacts fill more than half the smaller list (`full_list_check`)."""
    import os
    import subprocess
    import sys

    here = os.path.dirname(os.path.abspath(__file__))
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}  # XLA's defaults
    script = (f"import sys; sys.path.insert(0, {here!r}); import test_capacity; "
              "test_capacity.capacity_free_check(); test_capacity.full_list_check()")
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]


def test_growth_skips_the_1024_bucket_and_every_other_one_above():
    """`capacity.grown_capacity`, a function of the capacity alone: ×4 (a run) or ×2 (a
    batch) below 1,024 slots (at least 64), but a growth that would land on 1,024 goes on to 1,280 (a
    colony passing 1,024 cells needs 1,280 soon after: one compile fewer); from 1,024 on,
    the bucket ≥ 1.25 × capacity: 1,280 → 1,600 → 1,792 (1.75 · 1,024), 1,536 → 1,920 →
    2,048, 1,792 → 2,240 → 2,560, 2,560 → 3,200 → 3,584, 3,584 → 4,480 → 5,120."""
    from biofilm_jax.sim.capacity import grown_capacity

    assert [grown_capacity(c, 4) for c in (64, 256, 1280, 1536, 1792, 2560, 3584)] == \
        [256, 1280, 1792, 2048, 2560, 3584, 5120]
    assert [grown_capacity(c, 2) for c in (64, 128, 256, 512)] == [128, 256, 512, 1280]
    caps = [1280]
    while caps[-1] < 131_072:
        caps.append(grown_capacity(caps[-1]))
    assert all(1.25 <= b / a <= 1.5 for a, b in zip(caps, caps[1:]))  # ×1.25–1.43: 2 compiles per doubling
    assert len(caps) - 1 == 14                                          # 1,280 → 163,840 slots
    assert grown_capacity(4) == grown_capacity(8) == 64 and grown_capacity(32) == 128  # a config's small start


def test_a_growth_from_drop_programs_from_clears_the_chunk_programs(monkeypatch):
    """`Run.grow_buffers` calls `Run.drop_programs` at a growth to `drop_programs_from`
    slots or more, and only then: a growth 8 → 64 slots under the default threshold (2,048)
    keeps jit's 8-slot chunk program; with the threshold at 16, the next growth (64 → 256)
    leaves no chunk program in jit's cache."""
    from biofilm_jax.config import load_config
    from biofilm_jax.errors import Status
    from biofilm_jax.sim.colony import run_chunk
    from biofilm_jax.sim.run import Run

    run = Run(load_config("configs/small.toml", ["run.capacity=8"]))
    start = run.chunk_start(run.founders())
    new, ps = run.chunk(start, 1)   # compiles (or finds) the 8-slot program
    assert run_chunk._cache_size() >= 1
    grown = run.grow_buffers([start], [new.events], ps.nbrs, Status.CELL_SLOTS)[0]
    assert grown.cells.capacity == 64 and run_chunk._cache_size() >= 1
    monkeypatch.setattr(Run, "drop_programs_from", 16)
    grown = run.grow_buffers([grown], [new.events], ps.nbrs, Status.CELL_SLOTS)[0]
    assert grown.cells.capacity == 256 and run_chunk._cache_size() == 0


@pytest.mark.slow
def test_a_growth_from_drop_programs_from_forgets_the_smaller_programs(monkeypatch):
    """`Run.drop_programs`: a run that grows its capacity from 8 slots (to 64) with
    `drop_programs_from` set to 16 drops jit's chunk programs at each growth, so that only
    the last capacity's program is held at the end (each held program is ~60–85 MB of resident memory on XLA:CPU), and
    its cells are bit for bit those of the same run that keeps every program (the program
    of a signature is the same whether compiled once or twice)."""
    import numpy as np

    from biofilm_jax.config import load_config
    from biofilm_jax.sim import run as run_module
    from biofilm_jax.sim.colony import run_chunk

    cfg = load_config("configs/small.toml", ["run.t_end_h=2.5", "run.capacity=8"])
    drops = []
    original = run_module.Run.drop_programs

    def spy(self):
        drops.append(self)
        original(self)

    monkeypatch.setattr(run_module.Run, "drop_programs", spy)
    kept = run_module.simulate(cfg, None, progress=False)
    assert kept.summary["capacity"] >= 32 and drops == []   # default threshold: nothing dropped
    monkeypatch.setattr(run_module.Run, "drop_programs_from", 16)
    dropped = run_module.simulate(cfg, None, progress=False)
    assert dropped.summary["capacity"] == kept.summary["capacity"] and len(drops) >= 1
    assert run_chunk._cache_size() == 1                      # the last capacity's program alone
    for k in ("r", "n", "l", "id", "parent", "t_birth"):
        np.testing.assert_array_equal(dropped.cells[k], kept.cells[k])


def test_the_chunk_options_go_to_the_jaxlib_versions_they_were_checked_on():
    """`compiler.chunk_compiler_options`: the YNN option for jaxlib 0.10.2 up to 0.11,
    nothing for others (XLA rejects an option it does not know), and `colony.run_chunk`
    compiles with the installed version's."""
    from biofilm_jax.sim.colony import run_chunk
    from biofilm_jax.sim.compiler import CHUNK_COMPILER_OPTIONS, CHUNK_JIT_KWARGS, chunk_compiler_options

    opt = {"xla_cpu_experimental_ynn_fusion_type": ""}
    assert chunk_compiler_options((0, 10, 2)) == opt == chunk_compiler_options((0, 10, 9))
    assert chunk_compiler_options((0, 10, 1)) == {} == chunk_compiler_options((0, 11, 0))
    assert chunk_compiler_options() == CHUNK_COMPILER_OPTIONS
    assert dict(run_chunk._jit_info.compiler_options_kvs) == CHUNK_COMPILER_OPTIONS  # (jax's jit internals)
    assert CHUNK_JIT_KWARGS == ({"compiler_options": CHUNK_COMPILER_OPTIONS} if CHUNK_COMPILER_OPTIONS else {})
