"""The jax-md neighbour grid (sim.neighbors): every pair within the cutoff is listed
(against a brute-force all-pairs check), parked empty slots pair with nothing, a
too-small buffer is reported, a colony leaving its box is noticed, and a saved layout
restores to the same lists.

jax_md is imported only through `biofilm_jax.sim.neighbors` (importing it is slow);
the fixtures are module-scoped so that each layout is allocated once.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.io import RunFile, RunWriter
from biofilm_jax.sim.neighbors import NeighborGrid, box_positions, contact_cutoff

R, L_MAX, SKIN = 0.8, 2.6, 0.4
CUTOFF = contact_cutoff(R, L_MAX)                  # 2R + ℓ_max = 4.2 μm
CAP, N = 96, 60                                    # 60 live cells, 36 empty slots


def _listed(nbrs, cap=CAP):
    """The listed pairs (i, j) of a jax-md OrderedSparse list (padding index cap dropped)."""
    idx = np.asarray(nbrs.idx)
    assert idx.shape[0] == 2
    keep = (idx < cap).all(0)
    assert np.all(idx[:, ~keep] == cap)            # padding is exactly the index N
    pairs = [tuple(int(v) for v in p) for p in idx[:, keep].T]
    assert all(i < j for i, j in pairs)            # ordered: each unordered pair once
    assert len(set(pairs)) == len(pairs)
    return set(pairs)


def _brute(r, alive, radius):
    """Live pairs i < j with in-plane centre distance < radius (numpy, all pairs)."""
    xy = np.asarray(r)[:, :2]
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    ok = np.triu(d < radius, 1) & alive[:, None] & alive[None]
    return {(int(i), int(j)) for i, j in zip(*np.nonzero(ok))}


def _check_pairs(grid, nbrs, r, alive):
    """Every live pair within the cutoff is listed; nothing beyond cutoff + skin; no dead slot."""
    listed = _listed(nbrs)
    missing = _brute(r, alive, CUTOFF) - listed
    assert not missing, f"pairs within the cutoff not listed: {sorted(missing)[:5]}"
    assert listed <= _brute(r, alive, grid.cutoff + grid.skin)
    dead = set(np.nonzero(~alive)[0].tolist())
    assert not [p for p in listed if dead & set(p)]
    return listed


def _positions(grid, r, alive):
    return grid.positions(jnp.asarray(r), jnp.asarray(alive))


@pytest.fixture(scope="module")
def colony():
    """60 live cells on the surface scattered over ±8 μm, and 36 empty slots whose stale
    centres lie on top of live cells (parking must keep them away)."""
    rng = np.random.default_rng(7)
    r = np.zeros((CAP, 3))
    r[:N, :2] = rng.uniform(-8.0, 8.0, (N, 2)) + [50.0, -20.0]   # far from the origin
    r[:, 2] = R
    r[N:, :2] = r[:CAP - N, :2] + 0.01
    alive = np.arange(CAP) < N
    grid = NeighborGrid.build(r[alive, :2], CAP, CUTOFF, SKIN)
    return grid, r, alive, grid.allocate(jnp.asarray(r), jnp.asarray(alive))


def test_every_pair_within_the_cutoff_is_listed(colony):
    grid, r, alive, nbrs = colony
    assert grid.overflows(nbrs) == (False, False)
    listed = _check_pairs(grid, nbrs, r, alive)
    assert len(listed) > N                          # a real test: many pairs


def test_update_after_small_moves_keeps_every_pair(colony):
    grid, r, alive, nbrs = colony
    rng = np.random.default_rng(8)
    moved = r.copy()
    moved[:N, :2] += rng.uniform(-1.0, 1.0, (N, 2))    # past skin/2: jax-md rebuilds
    new = nbrs.update(_positions(grid, moved, alive))
    assert grid.overflows(new) == (False, False)
    _check_pairs(grid, new, moved, alive)
    tiny = r.copy()
    tiny[:N, :2] += 0.05                                # within skin/2: the list is reused
    _check_pairs(grid, nbrs.update(_positions(grid, tiny, alive)), tiny, alive)


def test_parked_empty_slots_produce_no_pairs(colony):
    grid, r, alive, nbrs = colony
    pos = np.asarray(_positions(grid, r, alive))
    np.testing.assert_array_equal(pos[~alive], grid.park[~alive])
    np.testing.assert_allclose(pos[alive], r[alive, :2] + grid.origin)
    np.testing.assert_array_equal(pos, np.asarray(box_positions(jnp.asarray(r), jnp.asarray(alive),
                                                                grid.origin, grid.park)))
    # parking places: in the box, more than the list radius apart, one per bin
    park = grid.park
    assert np.all((park >= 0) & (park <= grid.box))
    d = np.linalg.norm(park[:, None] - park[None], axis=-1) + np.eye(CAP) * 1e9
    assert d.min() > grid.cutoff + grid.skin
    # a colony of empty slots only: no pair at all, although their stale centres overlap
    none_alive = np.zeros(CAP, bool)
    empty = nbrs.update(_positions(grid, r, none_alive))
    assert _listed(empty) == set()


def test_cells_outside_the_box_are_still_found(colony):
    grid, r, alive, _ = colony
    nbrs = grid.allocate(jnp.asarray(r), jnp.asarray(alive), min_cell_capacity=8)
    out = r.copy()
    out[0, :2] = 1.7 * grid.box[0] - grid.origin[0], 3.0 - grid.origin[1]   # beyond the box
    out[1, :2] = out[0, :2] + [1.0, 0.5]
    new = nbrs.update(_positions(grid, out, alive))
    assert grid.overflows(new) == (False, False)
    assert (0, 1) in _check_pairs(grid, new, out, alive)    # and no wrapped-around partner
    assert grid.outgrown(out[alive, :2])


def test_overflows_reports_a_too_small_pair_buffer(colony):
    grid, r, alive, _ = colony
    # allocate for clusters of three cells (3 pairs each, at most 3 per bin) ...
    lattice = 3.0 * (grid.cutoff + grid.skin)
    k = np.arange(N // 3)
    centres = np.stack([k % 5, k // 5], 1) * lattice + [50.0, -20.0]
    sparse = r.copy()
    sparse[:N, :2] = np.repeat(centres, 3, 0) + np.tile([[0, 0], [0.3, 0], [0, 0.3]], (N // 3, 1))
    nbrs = grid.allocate(jnp.asarray(sparse), jnp.asarray(alive))
    assert grid.overflows(nbrs) == (False, False)
    assert len(_listed(nbrs)) == N                  # 20 clusters × 3 pairs
    # ... then pack them on a lattice just over half a bin: no bin holds more than 4
    # cells (the cell list keeps up), but each cell has ~8 neighbours (the pairs do not)
    h = 0.52 * (grid.cutoff + grid.skin)
    dense = r.copy()
    dense[:N, :2] = np.stack([np.arange(N) % 10, np.arange(N) // 10], 1) * h + [50.0, -20.0]
    assert len(_brute(dense, alive, CUTOFF)) > 2 * np.asarray(nbrs.idx).shape[1]
    over = nbrs.update(_positions(grid, dense, alive))
    assert grid.overflows(over) == (False, True)
    # a larger allocation holds them all
    again = grid.allocate(jnp.asarray(dense), jnp.asarray(alive))
    assert grid.overflows(again) == (False, False)
    _check_pairs(grid, again, dense, alive)


def test_overflows_reports_a_full_cell_list_bin(colony):
    grid, r, alive, nbrs = colony
    crowd = r.copy()
    crowd[:N, :2] = np.random.default_rng(9).uniform(-1.0, 1.0, (N, 2)) + [50.0, -20.0]
    cell_full, _ = grid.overflows(nbrs.update(_positions(grid, crowd, alive)))
    assert cell_full
    # allocated with room for the crowd (min_cell_capacity), every pair is found
    big = grid.allocate(jnp.asarray(r), jnp.asarray(alive), min_cell_capacity=CAP)
    new = big.update(_positions(grid, crowd, alive))
    assert grid.overflows(new) == (False, False)
    assert len(_check_pairs(grid, new, crowd, alive)) == N * (N - 1) // 2


def test_outgrown_when_cells_leave_the_region(colony):
    grid, r, alive, _ = colony
    xy = r[alive, :2]
    assert not grid.outgrown(xy)
    assert not grid.outgrown(np.zeros((0, 2)))      # no live cell: nothing to outgrow
    margin = grid.cutoff + grid.skin
    edge = 2 * grid.region - margin - grid.origin   # in colony coordinates
    for axis in (0, 1):
        inside, outside = xy.copy(), xy.copy()
        inside[0, axis] = edge[axis] - 0.01
        outside[0, axis] = edge[axis] + 0.01
        assert not grid.outgrown(inside)
        assert grid.outgrown(outside)
        low = xy.copy()
        low[0, axis] = margin - grid.origin[axis] - 0.01
        assert grid.outgrown(low)


def test_layout_depends_on_capacity_not_colony_extent(colony):
    grid, r, alive, _ = colony
    other = NeighborGrid.build(r[alive, :2][:10], CAP, CUTOFF, SKIN, centre=grid.centre)
    np.testing.assert_array_equal(other.box, grid.box)
    np.testing.assert_array_equal(other.park, grid.park)
    assert other.fns is grid.fns                    # one jax-md object per layout
    bigger = NeighborGrid.build(r[alive, :2], 8 * CAP, CUTOFF, SKIN)
    assert bigger.region >= grid.region and bigger.park.shape == (8 * CAP, 2)


def test_to_arrays_restore_round_trip(colony, tmp_path):
    grid, r, alive, nbrs = colony
    # through a run file's checkpoint, as a resumed run reads it
    path = tmp_path / "run.h5"
    with RunWriter(path, {}) as w:
        w.write_checkpoint(grid.to_arrays(), {"frame": 0})
    arrays, _ = RunFile(path).checkpoint()
    back = NeighborGrid.restore(arrays, CUTOFF, SKIN, grid.capacity_multiplier)
    for name in ("origin", "box", "park", "centre"):
        np.testing.assert_array_equal(getattr(back, name), getattr(grid, name))
    assert (back.region, back.cutoff, back.skin, back.capacity_multiplier) == (
        grid.region, grid.cutoff, grid.skin, grid.capacity_multiplier)
    assert back.fns is grid.fns
    again = back.allocate(jnp.asarray(r), jnp.asarray(alive))
    np.testing.assert_array_equal(np.asarray(again.idx), np.asarray(nbrs.idx))  # same pairs, in order


def test_jitted_allocation_equals_jax_mds_allocate(colony):
    """`NeighborGrid.allocate` with fixed sizes builds the list by one jitted update of an
    empty list; jax-md's own (op-by-op) ``allocate`` is the reference: the same cell-list
    capacity (1.5 × the fullest bin, topped up to the minimum) and the same pairs in the
    same order, and then the same updates."""
    grid, r, alive, _ = colony
    r, alive = jnp.asarray(r), jnp.asarray(alive)
    ref = grid.allocate(r, alive, min_cell_capacity=8)  # jax-md's allocate
    got = grid.allocate(r, alive, min_cell_capacity=8, max_occupancy=16 * CAP)
    assert got.cell_list_capacity == ref.cell_list_capacity
    assert got.max_occupancy == 16 * CAP and not any(NeighborGrid.overflows(got))
    m = int(np.sum(np.asarray(ref.idx[0]) < CAP))
    assert np.array_equal(np.asarray(got.idx)[:, :m], np.asarray(ref.idx)[:, :m])
    assert np.all(np.asarray(got.idx)[:, m:] == CAP)
    moved = np.asarray(r) + 0.3 * np.random.default_rng(1).standard_normal(r.shape) * np.array([1, 1, 0])
    pos = grid.positions(jnp.asarray(moved, r.dtype), alive)
    a, b = ref.update(pos), got.update(pos)
    k = int(np.sum(np.asarray(a.idx[0]) < CAP))
    assert np.array_equal(np.asarray(a.idx)[:, :k], np.asarray(b.idx)[:, :k])


def test_jax_md_imported_alone_still_imports_whole():
    """`neighbors.jax_md_partition` imports jax_md.partition without jax_md's package
    __init__ (seconds); a later ``import jax_md`` in the same process still reaches every
    submodule (fresh interpreter, so nothing else has imported jax_md)."""
    import subprocess
    import sys

    code = ("from biofilm_jax.sim.neighbors import jax_md_partition; p = jax_md_partition(); "
            "import jax_md; from jax_md import simulate; assert p is jax_md.partition; "
            "assert callable(jax_md.energy.soft_sphere) and callable(simulate.nve); print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


def test_kept_indices_is_numpys_nonzero():
    """`ranks.kept_indices` (population counts of 32-bit words, binary searches) against
    numpy's nonzero, unblocked and in blocks (sizes of 40,960 = 5 blocks of `OUTPUT_BLOCK`:
    with ~11,000 kept, the count ends inside the second block and the last three are
    filled unsearched; with ~74,000, every block is searched), for lengths that are and are not
    multiples of 32, empty and full masks, and buffers shorter and longer than the count."""
    import jax

    from biofilm_jax.sim.ranks import BLOCKED_FROM, OUTPUT_BLOCK, kept_indices

    assert 40_960 // OUTPUT_BLOCK == 5 and 40_960 % OUTPUT_BLOCK == 0  # the blocked cases below
    kept = jax.jit(kept_indices, static_argnums=(1, 2))
    rng = np.random.default_rng(3)
    for L, p, size in [(1, 1.0, 1), (31, 0.5, 40), (32, 1.0, 32), (33, 0.0, 5), (1000, 0.03, 20),
                       (368_640, 0.03, 40_960), (368_640, 0.2, 40_960), (4097, 0.9, 100)]:
        keep = rng.random(L) < p
        want = np.nonzero(keep)[0][:size]
        # by default (blocks from BLOCKED_FROM outputs on), and in blocks of OUTPUT_BLOCK
        for block in (None, OUTPUT_BLOCK):
            idx, count = kept(jnp.asarray(keep), size, block)
            np.testing.assert_array_equal(np.asarray(idx), np.concatenate([want, np.full(size - len(want), L)]))
            assert idx.dtype == jnp.int32 and int(count) == int(keep.sum())
    assert BLOCKED_FROM > 40_960  # so the default above searched every output


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_our_update_is_jax_mds_update(colony, dtype):
    """The lists the runs use (`NeighborGrid.empty_list`: `neighbors._update_fn`) are
    updated by our own rebuild (`_listed_pairs`); jax-md's ``update`` of the same layout is
    the reference, applied to the same list: the same pairs in the same order, the same
    reference positions, cell-list capacity and error codes — bit for bit — for a forced
    rebuild, moves below and above skin/2, a too-small pair buffer, a crowded bin, and
    under ``vmap`` (a batch's lists)."""
    import dataclasses

    import jax

    grid, r, alive, _ = colony
    rr, al = jnp.asarray(r, dtype), jnp.asarray(alive)
    ours = grid.allocate(rr, al, min_cell_capacity=8, max_occupancy=16 * CAP)
    reference = grid.fns.update
    assert ours.update_fn is not reference  # the runs' lists are rebuilt by ours
    ref_update = jax.jit(lambda x, nb: reference(x, nb))
    our_update = jax.jit(lambda x, nb: nb.update(x))

    def same(a, b):
        assert np.array_equal(np.asarray(a.idx), np.asarray(b.idx))
        assert np.array_equal(np.asarray(a.reference_position), np.asarray(b.reference_position))
        assert int(a.error.code) == int(b.error.code)
        assert a.cell_list_capacity == b.cell_list_capacity and a.max_occupancy == b.max_occupancy

    rng = np.random.default_rng(11)
    forced = dataclasses.replace(ours, reference_position=ours.reference_position + 1e6)
    pos = grid.positions(rr, al)
    same(our_update(pos, forced), ref_update(pos, forced))
    for scale in (0.01, 0.3, 3.0):  # below skin/2 (no rebuild), above it, far
        moved = pos + jnp.asarray(scale * rng.standard_normal(pos.shape), dtype)
        a, b = our_update(moved, ours), ref_update(moved, ours)
        same(a, b)
        if scale >= 0.3:
            assert not np.array_equal(np.asarray(a.reference_position), np.asarray(ours.reference_position))
    # a pair buffer too small: the same first entries and the overflow bit
    small = dataclasses.replace(forced, idx=forced.idx[:, :20], max_occupancy=20)
    a, b = our_update(pos, small), ref_update(pos, small)
    same(a, b)
    assert grid.overflows(a) == (False, True)
    # a crowded bin: the cell list overflows in both
    crowd = r.copy()
    crowd[:N, :2] = rng.uniform(-1.0, 1.0, (N, 2)) + [50.0, -20.0]
    cpos = grid.positions(jnp.asarray(crowd, dtype), al)
    a, b = our_update(cpos, forced), ref_update(cpos, forced)
    same(a, b)
    assert grid.overflows(a)[0]
    # vmapped over a batch of positions
    batch = jnp.stack([pos, pos + jnp.asarray(0.5 * rng.standard_normal(pos.shape), dtype)])
    a = jax.jit(jax.vmap(lambda x: forced.update(x)))(batch)
    b = jax.jit(jax.vmap(lambda x: reference(x, forced)))(batch)
    assert np.array_equal(np.asarray(a.idx), np.asarray(b.idx))
    assert np.array_equal(np.asarray(a.error.code), np.asarray(b.error.code))


def test_a_pair_buffer_longer_than_the_candidates_lists_every_pair(colony):
    """A list whose pair buffer holds more entries than there are candidates (96 slots ×
    9 bins × its bin capacity, 9 here: 7,776) keeps its length through our rebuild: every
    pair within the cutoff listed (the brute-force check), the rest padding, no overflow."""
    grid, r, alive, _ = colony
    rr, al = jnp.asarray(r), jnp.asarray(alive)
    big = grid.allocate(rr, al, min_cell_capacity=8, max_occupancy=10_000)
    assert CAP * 9 * big.cell_list_capacity < 10_000
    assert np.asarray(big.idx).shape == (2, 10_000) and grid.overflows(big) == (False, False)
    _check_pairs(grid, big, r, alive)
    moved = r.copy()
    moved[:N, :2] += np.random.default_rng(4).uniform(-1.0, 1.0, (N, 2))
    new = big.update(_positions(grid, moved, alive))
    assert np.asarray(new.idx).shape == (2, 10_000) and grid.overflows(new) == (False, False)
    _check_pairs(grid, new, moved, alive)


def test_host_positions_are_the_traced_ones_bit_for_bit(colony):
    """`NeighborGrid.positions` computes `box_positions` in numpy on the host (a float
    add and a select: exact IEEE operations); the jitted stepper computes it with jnp.
    The two must give the same bits, float32 and float64-input alike (the jax-md
    reference positions, and so every rebuild decision, come from both)."""
    import jax

    grid, r, alive, _ = colony
    rng = np.random.default_rng(3)
    for rr in (r + rng.normal(0, 1e-3, r.shape), (r + rng.normal(0, 1e-3, r.shape)).astype(np.float32)):
        host = np.asarray(grid.positions(rr, alive))
        traced = np.asarray(jax.jit(box_positions)(jnp.asarray(rr), jnp.asarray(alive), grid.origin, grid.park))
        assert host.dtype == traced.dtype
        np.testing.assert_array_equal(host, traced)


def test_count_pairs_is_the_number_a_build_lists(colony):
    """`NeighborGrid.count_pairs` (a KD-tree on the host) sizes the pair buffer of a run
    (`run.Run._allocate`); the reference is the number of pairs jax-md's own allocate
    lists for the same positions (here, away from any round-off tie at the radius), and
    for the moved colony, the brute-force count at cutoff + skin."""
    grid, r, alive, nbrs = colony
    pos = _positions(grid, r, alive)
    assert grid.count_pairs(pos) == len(_listed(nbrs)) > N
    moved = r + 0.4 * np.random.default_rng(5).standard_normal(r.shape) * np.array([1, 1, 0])
    assert grid.count_pairs(_positions(grid, moved, alive)) == len(_brute(moved, alive, grid.cutoff + grid.skin))
    assert grid.count_pairs(pos[:1]) == 0


def test_a_new_size_compiles_nothing_on_the_host():
    """What the host makes when a run grows — padded cells (`CellState.with_capacity`),
    event buffers (`colony.empty_events`), box positions and an empty jax-md list of new
    sizes — is made in numpy and transferred: no XLA program is compiled for it (eager
    jnp ops, and jnp.asarray of a numpy array, compile one per new shape: ~50 small
    compiles, ~4 s of a cold default run, before).  Checked by jax's compile log."""
    import logging

    import jax

    from biofilm_jax.sim.colony import empty_events
    from biofilm_jax.sim.state import make_state

    rng = np.random.default_rng(0)
    state = make_state(rng.uniform(0, 10, (5, 3)), [[1.0, 0, 0]] * 5, 1.0, 1e-4, capacity=7)
    grid = NeighborGrid.build(np.asarray(state.r)[:, :2], 131, CUTOFF, SKIN)
    compiled = []

    class Log(logging.Handler):
        def emit(self, record):
            if record.getMessage().startswith("Compiling"):
                compiled.append(record.getMessage()[:80])

    log = logging.getLogger("jax")
    handler = Log()
    log.addHandler(handler)
    try:
        with jax.log_compiles(True):
            grown = state.with_capacity(131)        # sizes no other test uses
            empty_events(133, np.float32)
            pos = grid.positions(grown.r, grown.alive)
            grid.empty_list(131, 7, 137, pos.dtype)
            made = list(compiled)
            jnp.zeros(139) + 1.0                    # control: an eager op of a new shape is logged
    finally:
        log.removeHandler(handler)
    assert made == []
    assert compiled, "the compile log caught nothing: the check above would pass vacuously"
    assert grown.capacity == 131 and not bool(np.asarray(grown.alive)[5:].any())


def test_host_padding_is_the_traced_padding():
    """`CellState.with_capacity` pads in numpy on the host and with jnp inside a trace
    (`fit.gradients` grows the capacity under jit): the same arrays, field by field."""
    import jax

    from biofilm_jax.sim.state import make_state

    rng = np.random.default_rng(1)
    state = make_state(rng.uniform(0, 10, (4, 3)), rng.normal(size=(4, 3)), 1.5, 2e-4, capacity=6)
    host = state.with_capacity(10)
    traced = jax.jit(lambda s: s.with_capacity(10))(state)
    for name in ("r", "n", "l", "alpha", "alive", "id", "parent", "t_birth"):
        a, b = np.asarray(getattr(host, name)), np.asarray(getattr(traced, name))
        assert a.dtype == b.dtype, name
        np.testing.assert_array_equal(a, b, err_msg=name)
