"""Pure relaxation (no growth): energy never increases; NaN/Inf stop the run clearly."""

import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.physics.energy import total_energy
from biofilm_jax.sim.integrate import NonFiniteStateError, relax
from biofilm_jax.params import default_params


def cluster(rng, dtype, n_cells=6):
    """Overlapping cells near the surface, horizontal and tilted."""
    r = np.c_[rng.uniform(-1.2, 1.2, (n_cells, 2)), rng.uniform(0.7, 0.95, n_cells)]
    n = np.c_[rng.normal(size=(n_cells, 2)), rng.uniform(0, 0.5, n_cells)]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    l = rng.uniform(0.8, 2.2, n_cells)
    return jnp.asarray(r, dtype), jnp.asarray(n, dtype), jnp.asarray(l, dtype), jnp.ones(n_cells, bool)


@pytest.mark.parametrize("mode", ["full3d", "quasi3d"])
def test_relaxation_never_raises_energy(rng, dtype, mode):
    """Overdamped gradient flow: dE/dt = −q̇ᵀ M q̇ ≤ 0 (M positive definite, S15), so
    with a step well below the fastest relaxation time the energy decreases at
    every step (up to round-off of the energy itself)."""
    p = default_params(mode, dtype=dtype)
    r, n, l, alive = cluster(rng, dtype)
    energies = [float(total_energy(r, n, l, alive, p))]
    dt = 2e-4 if mode == "full3d" else 2e-2
    relax(r, n, l, alive, p, t_end=400 * dt, dt=dt, chunk_steps=10,
          callback=lambda t, rr, nn: energies.append(float(total_energy(rr, nn, l, alive, p))))
    e = np.array(energies)
    eps = 1e-12 if dtype == jnp.float64 else 2e-6
    assert e[-1] < e[0]
    assert np.all(np.diff(e) <= eps * np.abs(e[:-1]).max())


def test_nan_stops_with_time_cell_and_quantity(dtype):
    p = default_params("full3d", dtype=dtype)
    r = jnp.asarray([[0, 0, 0.77], [3.0, 0, 0.77]], dtype)
    n = jnp.asarray([[1.0, 0, 0], [1.0, 0, 0]], dtype)
    l = jnp.asarray([1.0, 1.0], dtype)
    F = jnp.asarray([[0, 0, 0], [np.nan, 0, 0]], dtype)
    # the NaN enters at the first step; the chunk of 5 steps is replayed to say so
    with pytest.raises(NonFiniteStateError, match=r"non-finite r\[x\] = nan of cell 1 at t = 0.001 s"):
        relax(r, n, l, jnp.array([True, True]), p, t_end=0.01, dt=1e-3, F_ext=F, chunk_steps=5)
    bad = r.at[0, 2].set(np.inf)
    with pytest.raises(NonFiniteStateError, match=r"r\[z\] .* of cell 0 at t = 0 s"):
        relax(bad, n, l, jnp.array([True, True]), p, t_end=0.01, dt=1e-3)
