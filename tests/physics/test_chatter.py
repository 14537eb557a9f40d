"""The near-parallel kink of the contact S6 and its secant stiffness (`stiffness.contact_kink_sums`).

Scene: two vertical cells of length ℓ standing side by side at the same height,
centres a gap g apart along x (overlap δ0 = 2R − g), cell 0 tilted by a small
scissor angle x in the x–z plane.  Closed form: the distance between the centre
lines is g − (ℓ/2)|x| + O(x²) (the closest point is the end where the lines
converge), so the pair energy is φ(δ0 + (ℓ/2)|x|) and its derivative jumps at
x = 0 by 2 φ'(δ) ℓ/2 = φ'(δ) ℓ (δ = δ0 + ℓ|x|/2), with φ'(δ) = (5/2) E0 R^{1/2} δ^{3/2} —
whatever the step dt, the Gauss–Newton blocks (φ'' ∇δ∇δᵀ) do not see it.

* the kink term along x times |x| equals that jump: D_xx·|x| = E'(+x) − E'(−x),
  the latter by central finite differences of the simulator's own `pair_energy`,
  and the closed form φ'(δ) ℓ;
* a differential torque T below the holding torque φ'ℓ/2 in continuous time
  leaves the pair parallel (sliding mode); at dt = 2 s the semi-implicit step
  without the kink term flips x every step by ±0.5° or more (period-2 chatter),
  with it x stays below 0.05° (the floor of |h|, `KINK_FLOOR_R`·R/ℓ ≈ 0.02°);
* a torque above it (T = 200 pN·μm) opens the pair steadily, with or without the term;
* D is bounded, so as dt → 0 the step is dt × the explicit velocities (consistency).
"""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.params import default_params
from biofilm_jax.physics import pair_sums, stiffness
from biofilm_jax.physics.energy import all_pairs, pair_energy
from biofilm_jax.physics.mobility import friction_coefficients, implicit_solve, velocities
from biofilm_jax.sim import schemes
from biofilm_jax.sim.contacts import DensePairs
from biofilm_jax.sim.state import make_state

GAP, L = 1.35, 2.0


@pytest.fixture(autouse=True)
def x64():
    prev = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    yield
    jax.config.update("jax_enable_x64", prev)


def scene(x_rad):
    p = default_params("quasi3d", dtype=jnp.float64)
    z = float(p.R) - float(p.delta0) + 0.5 * L
    n = np.array([[math.sin(x_rad), 0.0, math.cos(x_rad)], [0.0, 0.0, 1.0]])
    r = np.array([[-0.5 * GAP, 0.0, z], [0.5 * GAP, 0.0, z]])
    return make_state(r, n, np.full(2, L), 0.0, dtype=jnp.float64), p


def energy_of_tilt(x, p, cells):
    n0 = jnp.array([jnp.sin(x), 0.0, jnp.cos(x)])
    return pair_energy(cells.r[0], n0, cells.l[0], cells.r[1], cells.n[1], cells.l[1], p)


def test_kink_stiffness_times_tilt_is_the_jump_of_the_torque():
    x0, eta = 1e-3, 1e-6
    cells, p = scene(x0)
    e = functools.partial(energy_of_tilt, p=p, cells=cells)
    dE = lambda x: (e(x + eta) - e(x - eta)) / (2 * eta)  # noqa: E731
    jump_fd = float(dE(x0) - dE(-x0))
    R, E0 = float(p.R), float(p.E0)
    delta = 2 * R - GAP + 0.5 * L * x0  # the overlap at ±x0
    jump_closed = 2.5 * E0 * math.sqrt(R) * delta ** 1.5 * L
    np.testing.assert_allclose(jump_fd, jump_closed, rtol=2e-3)
    S2 = np.asarray(stiffness.contact_kink_sums(cells.r, cells.n, cells.l, cells.alive, p, all_pairs(2)))
    u = np.array([math.cos(x0), 0.0, -math.sin(x0)])  # ∂n_0/∂x
    D = stiffness._sym3(jnp.asarray(S2))[0]
    np.testing.assert_allclose(float(u @ np.asarray(D) @ u) * x0, jump_fd, rtol=5e-3)
    # the Gauss–Newton blocks alone miss it by orders of magnitude
    S = np.asarray(stiffness.contact_gn_sums(cells.r, cells.n, cells.l, cells.alive, p, all_pairs(2)))
    assert float(u @ np.asarray(stiffness._sym3(jnp.asarray(S[:, 2]))[0]) @ u) * x0 < 0.05 * jump_fd
    # crossing cells (90°) get none
    c2 = cells.replace(n=jnp.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    assert np.all(np.asarray(stiffness.contact_kink_sums(c2.r, c2.n, c2.l, c2.alive, p, all_pairs(2))) == 0)


@functools.lru_cache(maxsize=None)
def _stepper(kink):
    """A jitted semi-implicit step of the pair, with (kink) or without the kink term."""
    cells, p = scene(0.0)
    ps = DensePairs(all_pairs(2))
    scheme = schemes.SemiImplicit()

    def step(c, noise, dt):
        orig = schemes.contact_terms
        schemes.contact_terms = functools.partial(pair_sums.contact_terms, kink=kink)
        try:  # (read while tracing)
            a = scheme.advance(c, ps, p, dt, dt, noise)
        finally:
            schemes.contact_terms = orig
        return c.replace(r=a.r, n=a.n)

    return jax.jit(step)


def scissor_run(kink, torque, steps=40, dt=2.0):
    """Scissor angle x (degrees) of the pair over semi-implicit steps, a differential
    generalized force ±torque (pN·μm) on the tilts."""
    cells, _ = scene(math.radians(0.5))
    noise = jnp.array([[torque, 0.0, 0.0], [-torque, 0.0, 0.0]])
    step = _stepper(kink)
    xs = []
    for _ in range(steps):
        xs.append(math.degrees(math.asin(float(cells.n[0, 0])) - math.asin(float(cells.n[1, 0]))))
        cells = step(cells, noise, dt)
    return np.array(xs)


@pytest.mark.slow
def test_pair_chatters_without_the_kink_term_and_not_with_it():
    # holding torque φ'(δ0) ℓ/2 ≈ 80 pN·μm at δ0 = 0.25 μm: T = 30 is held in continuous time
    before = scissor_run(False, 30.0)[20:]
    d = np.diff(before)
    assert np.mean(d[:-1] * d[1:] < 0) > 0.8 and np.median(np.abs(before)) > 0.5  # period 2, ±0.5° or more
    after = scissor_run(True, 30.0)[20:]
    assert np.max(np.abs(after)) < 0.05
    # T = 200 is not: the pair opens steadily, with or without the term
    for kink in (False, True):
        x = scissor_run(kink, 200.0, steps=15)
        assert x[-1] > 3.0 and np.all(np.diff(x[3:]) > 0)


def test_kink_term_keeps_the_step_consistent_as_dt_goes_to_zero():
    cells, p = scene(math.radians(0.5))
    pairs = all_pairs(2)
    dt = 1e-7

    @jax.jit
    def step(cells):
        F, G, S, surface = schemes.mechanics_forces(cells, pairs, p)
        S = S.at[:, 2].add(stiffness.contact_kink_sums(cells.r, cells.n, cells.l, cells.alive, p, pairs))
        K = friction_coefficients(cells.r, cells.n, cells.l, p)
        kappa = jnp.maximum(jnp.sum(cells.n * G, -1), 0.0)
        dr, dn = implicit_solve(F, G, cells.n, K, stiffness.packed_stiffness(S, surface, kappa), dt, cells.alive)
        return dr, dn, velocities(F, G, cells.n, K), jnp.max(S[:, 2])

    dr, dn, (rdot, ndot), s2max = step(cells)
    assert float(s2max) > 1e4  # the kink term is on, and large
    np.testing.assert_allclose(np.asarray(dn) / dt, np.asarray(ndot), rtol=1e-2, atol=1e-3 * float(jnp.abs(ndot).max()))
    np.testing.assert_allclose(np.asarray(dr) / dt, np.asarray(rdot), rtol=1e-2, atol=1e-3 * float(jnp.abs(rdot).max()))


def test_kink_blocks_do_not_depend_on_the_order_of_a_pair(x64):
    """The blocks are a function of the unordered pair: listing (j, i) instead of (i, j)
    (a contact list lists a daughter's pairs as (new slot, old slot)) gives the same
    packed sums to round-off.  Three cells at different lengths and small tilts, so the
    overlapping stretch found on one cell's axis differs from the other's."""
    p = default_params("quasi3d", dtype=jnp.float64)
    r = np.array([[0.0, 0.0, 0.77], [0.3, 1.55, 0.77], [-0.6, -1.52, 0.77]])
    phi = np.array([0.01, 0.035, -0.02])
    n = np.stack([np.cos(phi), np.sin(phi), np.array([0.002, -0.001, 0.003])], 1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    cells = make_state(r, n, np.array([2.33, 1.03, 1.6]), float(p.alpha_mean), capacity=4, dtype=jnp.float64)
    pairs = jnp.asarray([[0, 0, 1], [1, 2, 2]], jnp.int32)
    a = stiffness.contact_kink_sums(cells.r, cells.n, cells.l, cells.alive, p, pairs)
    b = stiffness.contact_kink_sums(cells.r, cells.n, cells.l, cells.alive, p, pairs[::-1])
    assert float(jnp.max(jnp.abs(a))) > 0  # the pairs do have a kink term
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-9)
