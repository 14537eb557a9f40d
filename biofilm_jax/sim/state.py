"""Cell state: fixed-capacity arrays with an alive mask (a frozen pytree).

All fields have leading dimension N (the capacity); a slot is a cell only
where ``alive`` is True.  Units: μm, s, 1/s.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["CellState", "make_state", "EMPTY_SLOT"]

#: What an empty slot holds, field by field: zeros, a valid unit orientation (so no NaN can
#: start there), not alive, no id, no parent.
EMPTY_SLOT = {"r": 0.0, "n": (1.0, 0.0, 0.0), "l": 0.0, "alpha": 0.0, "alive": False, "id": -1,
              "parent": -1, "t_birth": 0.0}


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CellState:
    """State of N cell slots.

    Attributes:
      r: (N, 3) centres, μm (the surface is z = 0).
      n: (N, 3) unit orientations.
      l: (N,) cylinder lengths, μm.
      alpha: (N,) growth rates, 1/s.
      alive: (N,) bool.
      id: (N,) int, unique cell id (−1 in empty slots).
      parent: (N,) int, id of the mother (−1 for founders).
      t_birth: (N,) birth times, s.
    """

    r: Any
    n: Any
    l: Any
    alpha: Any
    alive: Any
    id: Any
    parent: Any
    t_birth: Any

    @property
    def capacity(self) -> int:
        return self.r.shape[0]

    def replace(self, **changes) -> "CellState":
        return dataclasses.replace(self, **changes)

    def with_capacity(self, capacity: int) -> "CellState":
        """The same cells in ``capacity`` ≥ N slots, the new ones empty (`EMPTY_SLOT`)."""
        pad = int(capacity) - self.capacity
        if pad < 0:
            raise ValueError(f"capacity = {capacity} is not allowed: must be >= {self.capacity} slots")

        def padded(name):
            # inside a trace (`fit.gradients`) with jnp; on the host in numpy, transferred
            # with device_put — eager jnp ops, and jnp.asarray of a numpy array too,
            # compile a program per new shape
            x = getattr(self, name)
            xp = jnp if isinstance(x, jax.core.Tracer) else np
            out = xp.concatenate([xp.asarray(x), xp.full((pad,) + x.shape[1:], xp.asarray(EMPTY_SLOT[name], x.dtype))])
            return out if xp is jnp else jax.device_put(out)

        return CellState(**{f.name: padded(f.name) for f in dataclasses.fields(self)})


def make_state(r, n, l, alpha, capacity: int | None = None, dtype=None) -> CellState:
    """Founder cells in a state of the given capacity (host-side constructor).

    Args:
      r: (M, 3) centres (μm); n: (M, 3) orientations (normalised here);
      l: (M,) lengths (μm); alpha: (M,) growth rates (1/s) or a scalar.
      capacity: number of slots N ≥ M (default M).
      dtype: floating dtype (default: float64 if x64 is enabled, else float32).

    Raises:
      ValueError naming the field when shapes disagree or values are not finite.
    """
    if dtype is None:
        dtype = np.float64 if jax.config.jax_enable_x64 else np.float32
    r = np.atleast_2d(np.asarray(r, dtype=np.float64))
    n = np.atleast_2d(np.asarray(n, dtype=np.float64))
    M = r.shape[0]
    l = np.broadcast_to(np.asarray(l, dtype=np.float64), (M,))
    alpha = np.broadcast_to(np.asarray(alpha, dtype=np.float64), (M,))
    for name, arr, shape in (("r", r, (M, 3)), ("n", n, (M, 3))):
        if arr.shape != shape:
            raise ValueError(f"{name} has shape {arr.shape}, expected {shape}")
    for name, arr in (("r", r), ("n", n), ("l", l), ("alpha", alpha)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains non-finite values")
    norm = np.linalg.norm(n, axis=1)
    if np.any(norm == 0):
        raise ValueError("n contains a zero vector: orientations must be non-zero")
    if np.any(l < 0):
        raise ValueError(f"l = {l.min()} is not allowed: cylinder lengths must be >= 0 μm")
    capacity = M if capacity is None else int(capacity)
    if capacity < M:
        raise ValueError(f"capacity = {capacity} is not allowed: must be >= {M} cells")
    founders = CellState(
        r=jnp.asarray(r, dtype=dtype), n=jnp.asarray(n / norm[:, None], dtype=dtype),
        l=jnp.asarray(l, dtype=dtype), alpha=jnp.asarray(alpha, dtype=dtype),
        alive=jnp.ones(M, bool), id=jnp.arange(M, dtype=jnp.int32),
        parent=jnp.full(M, -1, jnp.int32), t_birth=jnp.zeros(M, dtype=dtype))
    return founders.with_capacity(capacity)
