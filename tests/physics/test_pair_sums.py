"""`pair_sums.contact_terms` must give the contact forces of ``jax.grad`` and the stiffness sums.

Derivation: `contact_terms` differentiates the same pair energy (`energy.pair_energy_cols`)
with respect to the gathered columns and writes out the chain rule through the gather:
∂E/∂r_k = Σ_{entries e with i_e = k} ∂E/∂r_i,e + Σ_{e with j_e = k} ∂E/∂r_j,e, which is
what the transpose of the two gathers (two scatter-adds) computes inside ``jax.grad``
of `energy.contact_energy`.  Its stiffness part is `stiffness.contact_gn_sums` split
into its per-entry terms and the same scatter-adds.  The sums run in the same order,
so the two agree to round-off (a few ulp where XLA contracts a multiply–add into an FMA
in one fusion and not in the other; `physics.fusion`), whatever the pairs hold:
padding (index N), a dead cell, a cell whose state is NaN (its pairs are dropped).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.params import default_params
from biofilm_jax.physics.energy import all_pairs, contact_energy
from biofilm_jax.physics.pair_sums import contact_terms
from biofilm_jax.physics.stiffness import contact_gn_sums


def cluster(dtype, m=14, seed=5):
    rng = np.random.default_rng(seed)
    p = default_params("quasi3d", dtype=dtype)
    R = float(p.R)
    r = np.c_[rng.uniform(-2.0, 2.0, (m, 2)), R - 0.03 + rng.uniform(-0.02, 0.4, m)]
    th, tilt = rng.uniform(0, np.pi, m), rng.uniform(0, 1.2, m)
    n = np.c_[np.cos(th) * np.cos(tilt), np.sin(th) * np.cos(tilt), np.sin(tilt)]
    n[3] = n[4] * [1, 1, -1] / np.linalg.norm(n[4])  # a near-parallel neighbour or two
    r[3, :2] = r[4, :2] + [0.3, 0.2]
    l = rng.uniform(0.8, 3.0, m)
    alive = np.ones(m, bool)
    alive[7] = False  # a dead slot
    r[9] = np.nan  # a failed cell: its pairs are dropped
    pairs = np.asarray(all_pairs(m))
    pairs = np.concatenate([pairs[:, rng.permutation(pairs.shape[1])], np.full((2, 9), m)], 1)  # padding
    pairs[:, ::5] = pairs[::-1, ::5]  # either order of a pair
    return tuple(jnp.asarray(a, dtype) for a in (r, n, l)) + (jnp.asarray(alive),), p, jnp.asarray(pairs)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_contact_terms_equal_grad_of_contact_energy_and_the_stiffness_sums(dtype):
    if dtype == jnp.float64 and not jax.config.jax_enable_x64:
        pytest.skip("float64 needs x64")
    (r, n, l, alive), p, pairs = cluster(dtype)
    gr0, gn0 = jax.jit(jax.grad(contact_energy, argnums=(0, 1)))(r, n, l, alive, p, pairs)
    tol = 1e-12 if dtype == jnp.float64 else 2e-6
    for kink in (True, False):
        S0 = jax.jit(contact_gn_sums, static_argnames="kink")(r, n, l, alive, p, pairs, kink=kink)
        gr, gn, S = jax.jit(contact_terms, static_argnames="kink")(r, n, l, alive, p, pairs, kink=kink)
        assert float(jnp.max(jnp.abs(gr0))) > 1.0 and float(jnp.max(jnp.abs(S0))) > 1.0  # contacts
        for a, b in ((gr, gr0), (gn, gn0), (S, S0)):
            assert np.all(np.isfinite(np.asarray(a)))
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=tol * float(jnp.max(jnp.abs(b))))
    gr, gn, S = jax.jit(contact_terms, static_argnames="stiffness")(r, n, l, alive, p, pairs, stiffness=False)
    assert S is None
    np.testing.assert_allclose(np.asarray(gr), np.asarray(gr0), rtol=0, atol=tol * float(jnp.max(jnp.abs(gr0))))
    # the failed cell's slot and the dead slot get no contact force
    assert np.all(np.asarray(gr)[[7, 9]] == 0) and np.all(np.asarray(gn)[[7, 9]] == 0)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_contact_terms_in_blocks_equal_the_whole_list(dtype):
    """A long list (`pair_sums.PAIR_BLOCKS_MIN` entries: 8 blocks of `PAIR_BLOCK`) with the
    cluster's pairs spread over blocks 0, 3 and 5 and padding elsewhere, as a contact list
    holds them: in blocks (the padding blocks skipped) the forces, the stiffness sums and
    their derivative along a displacement (``jax.jvp``, the fit's forward mode) equal
    those of the whole list.  Each cell's terms are summed in the same order, so they
    agree to round-off (here bit for bit or a few ulp where XLA fuses a loop's last
    entries otherwise: docs/performance.md, "fifteenth session")."""
    from biofilm_jax.physics.pair_sums import PAIR_BLOCK, PAIR_BLOCKS_MIN, pair_blocks

    if dtype == jnp.float64 and not jax.config.jax_enable_x64:
        pytest.skip("float64 needs x64")
    (r, n, l, alive), p, pairs = cluster(dtype)
    m, P = r.shape[0], PAIR_BLOCKS_MIN
    assert pair_blocks(P) == P // PAIR_BLOCK == 8 and pair_blocks(P - 8) == 0 and pair_blocks(5120) == 0
    long = np.full((2, P), m, np.int32)
    k = pairs.shape[1] // 3
    for blk, part in zip((0, 3, 5), (pairs[:, :k], pairs[:, k:2 * k], pairs[:, 2 * k:])):
        long[:, blk * PAIR_BLOCK: blk * PAIR_BLOCK + part.shape[1]] = part
    long = jnp.asarray(long)
    tol = 1e-12 if dtype == jnp.float64 else 2e-6
    dr = jnp.asarray(np.random.default_rng(2).normal(size=r.shape), dtype)

    def terms(blocks, stiffness=True):
        def f(r):
            gr, gn, S = contact_terms(r, n, l, alive, p, long, stiffness=stiffness, blocks=blocks)
            return (gr, gn) + ((S,) if stiffness else ())
        return jax.jit(lambda r: jax.jvp(f, (r,), (dr,)))(r)

    # S's tangent holds dφ''/dδ ∝ δ^(-1/2) of barely touching pairs, which magnifies the
    # ulps of δ: under the suite's loop emitters, float32, 10 of its 252 entries came out
    # up to 2.25 apart, 6.7e-6 of its largest (334,294); the rest agreed bit for bit
    tol_dS = 10 * tol
    for stiffness in (True, False):
        (v0, t0), (v1, t1) = terms(0, stiffness), terms(None, stiffness)
        assert len(v1) == (3 if stiffness else 2)
        tols = [tol] * len(v1) + [tol, tol] + ([tol_dS] if stiffness else [])
        for a, b, t in zip(v1 + t1, v0 + t0, tols):
            b = np.asarray(b)
            assert np.all(np.isfinite(np.asarray(a))) and float(np.max(np.abs(b))) > 0
            np.testing.assert_allclose(np.asarray(a), b, rtol=0, atol=t * float(np.max(np.abs(b))))
