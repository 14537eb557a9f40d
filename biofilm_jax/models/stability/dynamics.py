r"""Dynamic checks of the thresholds in the simulator's own overdamped dynamics (S17).

One cell starts at (z0, θ0) and is stepped by the simulator's explicit step
(`sim.integrate.euler_step`: the rates of S17 for the energy S16, |n| = 1 kept)
with the piston forces (∂W_p/∂r, ∂W_p/∂n of S31) or a torque (S38) as applied
loads, in one jitted `sim.loops.trajectory` (blocks of ``save_every`` steps, one
saved row per block).  The state is frozen once n_z ≥ ``nz_stop`` (the cell has
tipped over: the loads are only meant near the flat state).  Units μm, pN, s.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from ...sim.integrate import euler_step, rates
from ...sim.loops import trajectory
from .cell import cell_state, rest_height
from .piston import piston_work

__all__ = ["simulate_piston", "simulate_torque"]


def _run(step, r, n, dt, n_steps, save_every, nz_stop):
    """Run ``step(r, n) -> (r, n)`` n_steps times (dt, s); a row every save_every steps.

    r, n: (1, 3).  Returns (n_steps // save_every, 4): columns t (s), θ = asin n_z
    (rad), z (μm), x (μm) of the cell after each block.
    """
    def frozen_step(carry):
        r, n = carry
        r2, n2 = step(r, n)
        stop = n[0, 2] >= nz_stop
        return jnp.where(stop, r, r2), jnp.where(stop, n, n2)

    def observe(carry):
        r, n = carry
        return jnp.stack([jnp.arcsin(jnp.clip(n[0, 2], -1.0, 1.0)), r[0, 2], r[0, 0]])

    _, out = trajectory(frozen_step, save_every, n_steps // save_every, observe)((r, n))
    t = dt * save_every * jnp.arange(1, out.shape[0] + 1, dtype=out.dtype)
    return jnp.concatenate([t[:, None], out], axis=1)


@partial(jax.jit, static_argnames=("n_steps", "save_every", "contact", "n_quad"))
def simulate_piston(p, l, params, theta0, dt, n_steps, save_every=10, nz_stop=0.5,
                    contact="seed", n_quad=32):
    """A single cell under the piston forces (S27–S31), in the simulator's dynamics (S17).

    Starts at (z0, θ0) (θ0 rad); each explicit step (dt, s) is `euler_step` with the
    applied loads F_ext = ∂W_p/∂r (pN) and G_ext = ∂W_p/∂n (pN·μm) (the pistons'
    generalized forces; G's radial part is taken by S17's multiplier).  p in pN/μm,
    ℓ in μm (scalars).

    Returns (n_steps // save_every, 4): columns t (s), θ (rad), z (μm), x (μm).
    """
    l = jnp.asarray(l)
    z0 = rest_height(l, params)
    r, n, l1 = cell_state(z0, theta0, l)
    alive = jnp.ones((1,), bool)
    dW = jax.grad(lambda r_, n_: piston_work(r_, n_, l, params, p, z0, contact=contact,
                                             n_quad=n_quad), argnums=(0, 1))

    def step(r, n):
        F, G = dW(r[0], n[0])
        return euler_step(r, n, l1, alive, params, dt, F_ext=F[None], G_ext=G[None])

    return _run(step, r, n, dt, n_steps, save_every, nz_stop)


@partial(jax.jit, static_argnames=("n_steps", "save_every", "pinned"))
def simulate_torque(tau, l, params, theta0, dt, n_steps, save_every=10, pinned=False,
                    nz_stop=0.5):
    """A single cell under a torque τ (pN·μm) about −ŷ (S38), in the simulator's dynamics.

    The applied torque T = −τŷ enters `euler_step` as G_ext = T × n.  With
    ``pinned`` the centre is held fixed by the force F_ext that makes ṙ = 0
    (`rates` are affine in F_ext: solved from its 3×3 Jacobian each step; the
    centre is then kept, not stepped, so it stays exactly at z0); otherwise the
    cell moves freely (in z and in the plane, where the energy is flat).
    Starts at (z0, θ0); dt in s, ℓ in μm.  Returns (n_steps // save_every, 4):
    t (s), θ (rad), z (μm), x (μm).
    """
    l = jnp.asarray(l)
    z0 = rest_height(l, params)
    r, n, l1 = cell_state(z0, theta0, l)
    alive = jnp.ones((1,), bool)
    T = jnp.stack([jnp.zeros_like(tau), -tau, jnp.zeros_like(tau)])

    def pinning_force(r, n, G):
        def rdot(F):
            return rates(r, n, l1, alive, params, F_ext=F[None], G_ext=G)[0][0]

        zero = jnp.zeros(3, r.dtype)
        return -jnp.linalg.solve(jax.jacfwd(rdot)(zero), rdot(zero))

    def step(r, n):
        G = jnp.cross(T, n[0])[None]
        F = pinning_force(r, n, G) if pinned else jnp.zeros(3, r.dtype)
        r_new, n_new = euler_step(r, n, l1, alive, params, dt, F_ext=F[None], G_ext=G)
        return (r if pinned else r_new), n_new

    return _run(step, r, n, dt, n_steps, save_every, nz_stop)
