"""Exponential growth S1–S5 and the division geometry of the seed.

Volume V = (4/3)πR³ + πR²ℓ (S1) grows as dV/dt = αV (S2), so
dℓ/dt = α(ℓ + 4R/3) (S3) and, exactly over any interval Δt,

    ℓ(t + Δt) = (ℓ(t) + 4R/3) e^{αΔt} − 4R/3                        (S4)

A cell divides at ℓ_div = 2ℓ0 + 2R into two daughters of length ℓ0 at
r ± (R + ℓ0/2) n with the same orientation; their centre lines then lie
exactly 2R apart (touching, no overlap), and together with their caps
they occupy the mother's extent r ± (ℓ0 + 2R) n.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["grow_length", "time_to_length", "daughter_positions", "normal_by_id", "alpha_for_ids"]


def grow_length(l, alpha, dt, R):
    """Cylinder length after growing for dt at rate α, exact S4 (μm).

    Shapes broadcast: l (N,) μm, α (N,) 1/s, dt s, R μm.
    """
    c = 4.0 * R / 3.0
    return (l + c) * jnp.exp(alpha * dt) - c


def time_to_length(l_from, l_to, alpha, R):
    """Time (s) for a cell at rate α to grow from l_from to l_to (inverse of S4).

    Shapes broadcast: lengths μm, α 1/s, R μm.  With l_from = ℓ0 and
    l_to = 2ℓ0 + 2R this is the doubling time of S5.
    """
    c = 4.0 * R / 3.0
    return jnp.log((l_to + c) / (l_from + c)) / alpha


def daughter_positions(r, n, l0, R):
    """Centres of the two daughters, r ± (R + ℓ0/2) n (seed, after S4).

    Shapes: r, n (..., 3); ℓ0 a scalar or (...,) per cell, R scalar (μm);
    returns (r_plus, r_minus).
    """
    off = jnp.expand_dims(R + 0.5 * l0, -1) * n
    return r + off, r - off


def normal_by_id(key, ids, dtype):
    """One standard normal per id, a deterministic function of (key, id).

    Shapes: key a PRNG key, ids (N,) int → (N,) of ``dtype``.

    Keying draws by cell id (not by slot or step) makes a run independent of
    its capacity and of how it was chunked or resumed."""
    return jax.vmap(lambda i: jax.random.normal(jax.random.fold_in(key, i), (), dtype))(ids)


def alpha_for_ids(key, ids, params):
    """Growth rates drawn at birth from N(⟨α⟩, sd²), keyed by cell id (1/s).

    ⟨α⟩ comes from the doubling time through S5, sd = 0.2⟨α⟩ (seed, "Choice
    of parameters"), both in ``params`` (1/s).  Shapes: ids (N,) int → (N,).

    The Gaussian is floored at 10⁻³⟨α⟩ (a 5σ event at the default
    sd = 0.2⟨α⟩) so that no cell shrinks or freezes.
    """
    z = normal_by_id(key, ids, jnp.result_type(params.alpha_mean))
    a = params.alpha_mean + params.alpha_sd * z
    return jnp.maximum(a, 1e-3 * params.alpha_mean)
