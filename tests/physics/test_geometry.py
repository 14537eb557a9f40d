"""Closest points of two centre-line segments.

Oracle: the minimum of the convex quadratic f(σ, τ) = |d0 + σa − τb|² over the
box [−1, 1]² is attained either at the interior stationary point or on one of
the four edges; on an edge f is a 1D convex quadratic minimised in closed form
and clamped.  Taking the smallest candidate is an independent exact algorithm
(different from the two-pass clamp in `geometry`).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.physics.geometry import closest_parameters, closest_separation, segment_distance_vector


def oracle_distance(ri, ni, li, rj, nj, lj):
    a, b, d0 = 0.5 * li * ni, 0.5 * lj * nj, ri - rj
    f = lambda s, t: np.linalg.norm(d0 + s * a - t * b)  # noqa: E731
    cands = []
    A, B, C = a @ a, a @ b, b @ b
    det = A * C - B * B
    if det > 1e-14 * max(A * C, 1e-300):
        s = (B * (b @ d0) - C * (a @ d0)) / det
        t = (A * (b @ d0) - B * (a @ d0)) / det
        if abs(s) <= 1 and abs(t) <= 1:
            cands.append(f(s, t))
    for s in (-1.0, 1.0):  # edges σ = ±1: minimise over τ
        t = np.clip((b @ (d0 + s * a)) / C, -1, 1) if C > 0 else 0.0
        cands.append(f(s, t))
    for t in (-1.0, 1.0):
        s = np.clip(-(a @ (d0 - t * b)) / A, -1, 1) if A > 0 else 0.0
        cands.append(f(s, t))
    return min(cands)


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def test_random_pairs_match_oracle(rng):
    for _ in range(300):
        ri, rj = rng.normal(size=3), rng.normal(size=3)
        ni, nj = unit(rng.normal(size=3)), unit(rng.normal(size=3))
        li, lj = rng.uniform(0, 3, size=2)
        d = np.linalg.norm(np.asarray(segment_distance_vector(ri, ni, li, rj, nj, lj)))
        assert d == pytest.approx(oracle_distance(ri, ni, li, rj, nj, lj), rel=1e-10, abs=1e-12)


def test_parallel_contact_at_middle_of_overlap():
    """Parallel cells side by side, j shifted by 0.6 along x: the overlap of the two
    stretches is x ∈ [0.6 − 0.75, 0.5] = [−0.15, 0.5]; the seed's rule puts the
    contact at its middle, x = 0.175, on both cells."""
    ri, ni, li = np.zeros(3), np.array([1.0, 0, 0]), 1.0
    rj, lj = np.array([0.6, 1.5, 0.0]), 1.5
    for nj in (np.array([1.0, 0, 0]), np.array([-1.0, 0, 0])):  # parallel and anti-parallel
        s, t = closest_parameters(ri, ni, li, rj, nj, lj)
        assert float(s) * li / 2 == pytest.approx(0.175)
        assert float(ri[0] + s * li / 2 * ni[0]) == pytest.approx(float(rj[0] + t * lj / 2 * nj[0]))
        d = segment_distance_vector(ri, ni, li, rj, nj, lj)
        assert np.allclose(np.asarray(d), [0.0, -1.5, 0.0])


def test_parallel_disjoint_gives_nearest_ends():
    ri, ni = np.zeros(3), np.array([1.0, 0, 0])
    rj = np.array([3.0, 0.5, 0.0])  # j spans x ∈ [2.5, 3.5]; i spans [−0.5, 0.5]
    d = np.asarray(segment_distance_vector(ri, ni, 1.0, rj, ni, 1.0))
    assert np.allclose(d, [0.5 - 2.5, -0.5, 0.0])


def test_degenerate_segments():
    x, y = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    # zero-length segments: point–point and point–segment
    d = segment_distance_vector(np.zeros(3), x, 0.0, np.array([0.3, 0.4, 0.0]), y, 0.0)
    assert np.linalg.norm(np.asarray(d)) == pytest.approx(0.5)
    d = segment_distance_vector(np.array([0.2, 0.7, 0.0]), y, 0.0, np.zeros(3), x, 2.0)
    assert np.allclose(np.asarray(d), [0.0, 0.7, 0.0])
    # identical segments: distance 0
    d = segment_distance_vector(np.zeros(3), x, 1.0, np.zeros(3), x, 1.0)
    assert np.linalg.norm(np.asarray(d)) == 0.0
    # touching ends (collinear, ends meet)
    d = segment_distance_vector(np.zeros(3), x, 1.0, np.array([1.0, 0, 0]), x, 1.0)
    assert np.linalg.norm(np.asarray(d)) == pytest.approx(0.0, abs=1e-15)
    # ends meeting at an angle
    d = segment_distance_vector(np.zeros(3), x, 1.0, np.array([0.5, 0.5, 0]), y, 1.0)
    assert np.linalg.norm(np.asarray(d)) == pytest.approx(0.0, abs=1e-15)


def test_closest_parameters_carry_no_gradient():
    f = lambda r: jnp.sum(jnp.stack(closest_parameters(r, jnp.array([1.0, 0, 0]), 1.0,  # noqa: E731
                                                        jnp.zeros(3), jnp.array([0, 1.0, 0]), 1.0)))
    assert np.all(np.asarray(jax.grad(f)(jnp.array([0.1, 0.2, 0.3]))) == 0.0)


def test_closest_separation_batched_equals_per_pair(rng):
    """The batched separation (used by the stiffness blocks and the contact list) is the
    per-pair `segment_distance_vector`, bit for bit, and its arc positions are σ*ℓ_i/2, τ*ℓ_j/2."""
    M = 64
    ri, rj = rng.normal(size=(M, 3)), rng.normal(size=(M, 3))
    ni = rng.normal(size=(M, 3)); ni /= np.linalg.norm(ni, axis=1, keepdims=True)
    nj = rng.normal(size=(M, 3)); nj /= np.linalg.norm(nj, axis=1, keepdims=True)
    nj[:8] = ni[:8]  # parallel
    li, lj = rng.uniform(0, 3, M), rng.uniform(0, 3, M)
    li[8] = 0.0
    args = (ri, ni, li, rj, nj, lj)
    d, si, sj = closest_separation(*args)
    assert d.shape == (M, 3) and si.shape == sj.shape == (M,)
    np.testing.assert_array_equal(np.asarray(d), np.asarray(jax.vmap(segment_distance_vector)(*args)))
    sig, tau = jax.vmap(closest_parameters)(*args)
    np.testing.assert_array_equal(np.asarray(si), np.asarray(0.5 * li * sig))
    np.testing.assert_array_equal(np.asarray(sj), np.asarray(0.5 * lj * tau))
    # the closest parameters may be passed in (computed once per step)
    d2, _, _ = closest_separation(*args, closest=(sig, tau))
    np.testing.assert_array_equal(np.asarray(d2), np.asarray(d))
    for k in range(M):
        assert np.linalg.norm(np.asarray(d[k])) == pytest.approx(
            oracle_distance(ri[k], ni[k], li[k], rj[k], nj[k], lj[k]), rel=1e-10, abs=1e-12)
