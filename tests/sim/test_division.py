"""Division on compacted mothers (`colony.divide_due`) and the daughters' contact-list entries
(`contacts.add_division_pairs`), each against a plain numpy statement of its rule.

The step works on at most K = `colony.division_batch(N)` dividing cells and writes at most
B = `contacts.division_pairs_batch` new list entries: these tests check that within those
batches the result is the rule, slot for slot and entry for entry, and that beyond them
nothing is lost (a due cell waits a step, counted; missed list entries raise the list's
overflow, so the host grows it and redoes the chunk).
"""

import dataclasses

import numpy as np
import jax
import jax.numpy as jnp

from biofilm_jax.params import default_params
from biofilm_jax.physics.growth import alpha_for_ids
from biofilm_jax.sim import colony
from biofilm_jax.sim.colony import StepOptions, division_batch, empty_events
from biofilm_jax.sim.contacts import add_division_pairs, division_pairs_batch, empty_contacts
from biofilm_jax.sim.state import make_state

P64 = default_params("quasi3d", dtype=jnp.float64)


def _cells(n_cells, capacity, long_every, rng):
    """n_cells lying cells at their rest height R − δ0 (S13) on a line 10 μm apart (no two
    touch), every ``long_every``-th at ℓ_div + 0.1 μm (due to divide), the others at ℓ0."""
    R, l0, l_div = float(P64.R), float(P64.l0), float(P64.l_div)
    r = np.stack([10.0 * np.arange(n_cells), np.zeros(n_cells), np.full(n_cells, R - float(P64.delta0))], -1)
    phi = rng.uniform(0, np.pi, n_cells)
    n = np.stack([np.cos(phi), np.sin(phi), np.zeros(n_cells)], -1)
    l = np.where(np.arange(n_cells) % long_every == 0, l_div + 0.1, l0)
    return make_state(r, n, l, float(P64.alpha_mean), capacity=capacity, dtype=jnp.float64)


def _reference_division(c, next_id, t, K):
    """The rule of `colony.divide_due` in numpy: the dividing live cells in slot order, the
    first min(K, free) of them divide, the k-th into its slot (daughter a, +n side) and the
    k-th free slot (daughter b), lengths ℓ_d = (ℓ − 2R)/2 at r ± (R + ℓ_d/2) n, ids
    next_id + 2k, next_id + 2k + 1."""
    R = float(P64.R)
    out = {k: np.array(getattr(c, k)) for k in ("r", "n", "l", "alive", "id", "parent", "t_birth")}
    alive, l = out["alive"].copy(), out["l"].copy()
    mothers = np.flatnonzero(alive & (l >= float(P64.l_div)))[:K]
    free = np.flatnonzero(~alive)
    for k, m in enumerate(mothers):
        b = free[k]
        ld = 0.5 * (l[m] - 2 * R)
        off = (R + 0.5 * ld) * out["n"][m]
        rm = out["r"][m].copy()
        out["r"][m], out["r"][b] = rm + off, rm - off
        out["n"][b] = out["n"][m]
        out["l"][m] = out["l"][b] = ld
        out["alive"][b] = True
        out["parent"][m] = out["parent"][b] = out["id"][m]
        out["id"][m], out["id"][b] = next_id + 2 * k, next_id + 2 * k + 1
        out["t_birth"][m] = out["t_birth"][b] = t
    return out, mothers, free[:len(mothers)]


def test_more_due_than_the_batch_divide_over_two_steps_and_none_is_lost():
    """200 due cells among 600 in 1,024 slots (K = 64): 64 divide per call, the others wait
    (counted) and divide in the next calls, 64 + 64 + 64 + 8; each call equals the numpy rule."""
    rng = np.random.default_rng(3)
    N = 1024
    K = division_batch(N)
    assert K == 64
    c = _cells(600, N, 3, rng)  # slots 0, 3, …, 597 are due: 200 cells
    key = jax.random.PRNGKey(7)
    ev = empty_events(512, jnp.float64)
    next_id, t = 600, 100.0
    total_new = 0
    for expect_new, expect_waiting in [(64, 136), (64, 72), (64, 8), (8, 0)]:
        ref, mothers, targets = _reference_division(c, next_id, t, K)
        cells, ev, n_new, status, target, ok, waiting = colony.divide_due(
            c, jnp.int32(next_id), jnp.float64(t), ev, P64, key, StepOptions())
        assert (int(n_new), int(waiting), int(status)) == (expect_new, expect_waiting, 0)
        for k in ("alive", "id", "parent"):
            np.testing.assert_array_equal(np.asarray(getattr(cells, k)), ref[k], err_msg=k)
        for k in ("r", "n", "l", "t_birth"):
            np.testing.assert_allclose(np.asarray(getattr(cells, k)), ref[k], rtol=0, atol=1e-12, err_msg=k)
        # growth rates: the id-keyed draw at both daughters' slots, untouched elsewhere
        ids = np.concatenate([ref["id"][mothers], ref["id"][targets]])
        slots = np.concatenate([mothers, targets])
        np.testing.assert_array_equal(np.asarray(cells.alpha)[slots],
                                      np.asarray(alpha_for_ids(key, jnp.asarray(ids), P64)))
        rest = np.setdiff1d(np.arange(N), slots)
        np.testing.assert_array_equal(np.asarray(cells.alpha)[rest], np.asarray(c.alpha)[rest])
        # the list-update inputs: mothers flagged, each pointing at its daughter b's slot
        np.testing.assert_array_equal(np.flatnonzero(np.asarray(ok)), mothers)
        np.testing.assert_array_equal(np.asarray(target)[mothers], targets)
        assert np.all(np.asarray(target)[np.setdiff1d(np.arange(N), mothers)] == N)
        # the events: one row per division, in rank order
        d = slice(total_new, total_new + expect_new)
        np.testing.assert_array_equal(np.asarray(ev.div_d1)[d], next_id + 2 * np.arange(expect_new))
        total_new += expect_new
        assert int(ev.n_div) == total_new
        next_id += 2 * expect_new
        c = cells
    assert int(c.alive.sum()) == 800 and len(np.unique(np.asarray(c.id)[np.asarray(c.alive)])) == 800


def test_too_few_free_slots_is_raised_not_dropped():
    """Three due cells and two free slots: two divide and Status.CELL_SLOTS is set (the host
    grows the capacity and redoes the chunk); no cell is lost."""
    from biofilm_jax.errors import Status

    c = _cells(6, 8, 2, np.random.default_rng(0))  # slots 0, 2, 4 due; slots 6, 7 free
    cells, ev, n_new, status, *_ = colony.divide_due(c, jnp.int32(6), jnp.float64(0.0), empty_events(64, jnp.float64),
                                                  P64, jax.random.PRNGKey(0), StepOptions())
    assert int(n_new) == 2 and int(status) & Status.CELL_SLOTS
    assert int(cells.alive.sum()) == 8


def _reference_pairs(pairs, count, divided, target, N):
    """The entries of `add_division_pairs` in numpy: for every listed (i, j), in list order,
    first every (t_i, j) with i divided, then every (i, t_j) with j divided, then every
    (t_i, t_j) with both, then (m, t_m) for each mother m in slot order; appended after
    ``count``."""
    i, j = pairs
    ok = (i < N) & (j < N)
    ic, jc = np.minimum(i, N - 1), np.minimum(j, N - 1)
    di, dj = ok & divided[ic], ok & divided[jc]
    new = ([(target[a], b) for a, b, f in zip(ic, jc, di) if f] + [(a, target[b]) for a, b, f in zip(ic, jc, dj) if f]
           + [(target[a], target[b]) for a, b, f in zip(ic, jc, di & dj) if f]
           + [(m, target[m]) for m in np.flatnonzero(divided)])
    out = pairs.copy()
    for k, (a, b) in enumerate(new):
        if count + k < out.shape[1]:
            out[:, count + k] = a, b
    return out, len(new)


def test_division_pairs_follow_the_rule_and_a_missed_batch_overflows():
    """A random list of 300 pairs over 200 slots, 30 mothers: the new entries equal the
    numpy rule entry for entry (B = 256 holds them); with 150 mothers they do not fit in B
    and the list raises ``overflow`` (the host grows it and redoes the chunk) and goes stale.  (The pairs
    are random, so a pair may be listed twice: the rule holds entry by entry all the same.)"""
    rng = np.random.default_rng(11)
    N, P = 256, 2048
    assert division_pairs_batch(P) == 256
    c = _cells(200, N, 1, rng)
    for n_mothers, stale in [(30, False), (150, True)]:
        cl = empty_contacts(N, P, jnp.float64)
        count = 300
        listed = np.full((2, P), N, np.int32)
        a = rng.integers(0, 200, count)
        b = (a + rng.integers(1, 200, count)) % 200
        listed[:, :count] = np.sort(np.stack([a, b]), 0)
        listed[:, 7] = N  # a dropped entry inside the used range
        cl = dataclasses.replace(cl, pairs=jnp.asarray(listed), count=jnp.int32(count), stale=jnp.asarray(False))
        mothers = np.sort(rng.choice(200, n_mothers, replace=False))
        divided = np.zeros(N, bool)
        divided[mothers] = True
        target = np.full(N, N, np.int32)
        target[mothers] = 200 + np.arange(n_mothers) % (N - 200)  # daughter b's slot (any free one)
        out = add_division_pairs(cl, jnp.asarray(divided), jnp.asarray(target), (c.r, c.n, c.l), c)
        ref, n_new = _reference_pairs(listed, count, divided, target, N)
        assert bool(out.stale) == bool(out.overflow) == stale
        assert stale == (n_new > 256)
        if not stale:
            np.testing.assert_array_equal(np.asarray(out.pairs), ref)
            assert int(out.count) == count + n_new
        else:  # the list in use is untouched, and what was written is among the rule's entries
            got = np.asarray(out.pairs)
            np.testing.assert_array_equal(got[:, :count], listed[:, :count])
            written = {tuple(e) for e in got[:, count:].T if e[0] < N}
            assert written and written <= {tuple(e) for e in ref[:, count:count + n_new].T}


def test_a_step_counts_the_divisions_that_wait():
    """Through `colony.colony_step` (all pairs, `simulate_dense`): 100 due cells in 256
    slots (K = 64) give 64 divisions and 36 waits in the first step, the other 36 divisions
    in the second; the carry counts them (``n_divisions``, ``n_deferred``)."""
    from biofilm_jax.sim.colony import new_carry, simulate_dense

    c = _cells(100, 256, 1, np.random.default_rng(2))
    carry = new_carry(c, h=2.0, next_id=100)
    opts, key = StepOptions(), jax.random.PRNGKey(0)
    one = simulate_dense(carry, P64, jnp.float64(2.0), key, 1, opts)
    assert (int(one.n_divisions), int(one.n_deferred), int(one.status)) == (64, 36, 0)
    two = simulate_dense(carry, P64, jnp.float64(2.0), key, 2, opts)
    assert (int(two.n_divisions), int(two.n_deferred), int(two.status)) == (100, 36, 0)
    assert int(two.cells.alive.sum()) == 200


def test_division_pairs_that_do_not_fit_compact_the_list_first():
    """A list whose entries in use reach its end, with dropped entries (index N) among them:
    the new entries go after the list *compacted* (its live entries in their order, so the
    same pair sums) — the numpy rule applied to the compacted list, entry for entry.  When
    they do not fit even then, the list overflows (the host grows it and redoes the chunk)."""
    rng = np.random.default_rng(3)
    N, P = 256, 320
    c = _cells(200, N, 1, rng)
    for n_dropped, fits in [(120, True), (10, False)]:
        listed = np.full((2, P), N, np.int32)
        a = rng.integers(0, 200, P)
        b = (a + rng.integers(1, 200, P)) % 200
        listed[:] = np.sort(np.stack([a, b]), 0)
        listed[:, rng.choice(P, n_dropped, replace=False)] = N
        cl = dataclasses.replace(empty_contacts(N, P, jnp.float64), pairs=jnp.asarray(listed), count=jnp.int32(P),
                                 stale=jnp.asarray(False))
        mothers = np.sort(rng.choice(200, 12, replace=False))
        divided = np.zeros(N, bool)
        divided[mothers] = True
        target = np.full(N, N, np.int32)
        target[mothers] = 200 + np.arange(12)
        out = add_division_pairs(cl, jnp.asarray(divided), jnp.asarray(target), (c.r, c.n, c.l), c)
        live = listed[:, listed[0] < N]
        squeezed = np.full((2, P), N, np.int32)
        squeezed[:, :live.shape[1]] = live
        ref, n_new = _reference_pairs(squeezed, live.shape[1], divided, target, N)
        assert fits == (live.shape[1] + n_new <= P)
        assert bool(out.overflow) == bool(out.stale) == (not fits)
        if fits:
            np.testing.assert_array_equal(np.asarray(out.pairs), ref)
            assert int(out.count) == live.shape[1] + n_new
