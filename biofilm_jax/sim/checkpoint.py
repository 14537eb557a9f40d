"""Host-side snapshots of a run: frames, event tables, checkpoints and their restore.

A *frame* is the live cells as numpy arrays (`cells_dict`); the *events* of a chunk
are the division and removal tables drained from the carry's buffers
(`events_dicts`); a *checkpoint* is everything a run needs to continue bit for bit
(`checkpoint`/`restore`, beside each other so that one cannot change without the
other): every slot of the state, the counters, the adaptive substep, the neighbour
grid's layout and the buffer sizes (they fix the order of the pair sums).
"""

from __future__ import annotations

import numpy as np

from .colony import new_carry
from .state import CellState

__all__ = ["FRAME_FIELDS", "cells_dict", "events_dicts", "checkpoint", "restore", "BUFFER_SIZES"]

#: The per-cell fields of a frame (and of a checkpoint's state).
FRAME_FIELDS = ("r", "n", "l", "alpha", "id", "parent", "t_birth")

#: The buffer sizes of `run.Run` a checkpoint records.
BUFFER_SIZES = ("pairs_per_slot", "contacts_per_slot", "cell_capacity")


def cells_dict(cells) -> dict:
    """The live cells of a `CellState` as numpy arrays, field → (M, ...)."""
    alive = np.asarray(cells.alive)
    return {k: np.asarray(getattr(cells, k))[alive] for k in FRAME_FIELDS}


def events_dicts(ev) -> tuple[dict, dict]:
    """(divisions, removals) recorded in a chunk's `colony.Events` buffers, as numpy tables."""
    nd, nr = int(ev.n_div), int(ev.n_rem)
    div = {"t": np.asarray(ev.div_t)[:nd], "mother": np.asarray(ev.div_mother)[:nd],
           "d1": np.asarray(ev.div_d1)[:nd], "d2": np.asarray(ev.div_d2)[:nd]}
    rem = {"t": np.asarray(ev.rem_t)[:nr], "id": np.asarray(ev.rem_id)[:nr],
           "r": np.asarray(ev.rem_r)[:nr], "n": np.asarray(ev.rem_n)[:nr], "l": np.asarray(ev.rem_l)[:nr]}
    return div, rem


def checkpoint(carry, run) -> tuple[dict, dict]:
    """(arrays, attrs) that `restore` turns back into the same carry and buffer sizes."""
    c = carry.cells
    arrays = {k: np.asarray(getattr(c, k)) for k in FRAME_FIELDS + ("alive",)}
    arrays.update(run.grid.to_arrays())
    attrs = {"t": float(carry.t), "next_id": int(carry.next_id), "n_removed": int(carry.n_removed),
             "n_divisions": int(carry.n_divisions), "event_size": int(carry.events.div_t.shape[0]),
             "h": float(carry.h), "n_substeps": int(carry.n_substeps), "t0": float(carry.t0),
             "steps": int(carry.steps), "n_limited": int(carry.n_limited),
             "n_deferred": int(carry.n_deferred)}
    attrs.update({name: int(getattr(run, name)) for name in BUFFER_SIZES})
    return arrays, attrs


def restore(arrays: dict, attrs: dict, dtype, dt: float):
    """The `colony.SimCarry` of a checkpoint (floats in ``dtype``); dt (s) is the config's
    step, the adaptive substep of checkpoints that predate it."""
    import jax.numpy as jnp

    cells = CellState(**{k: jnp.asarray(arrays[k], dtype) if arrays[k].dtype.kind == "f" else jnp.asarray(arrays[k])
                         for k in FRAME_FIELDS + ("alive",)})
    return new_carry(cells, h=attrs.get("h", dt), t=attrs["t"], next_id=attrs["next_id"],
                     n_removed=attrs["n_removed"], n_divisions=attrs["n_divisions"],
                     n_substeps=attrs.get("n_substeps", 0), event_size=int(attrs["event_size"]),
                     t0=attrs.get("t0"), steps=int(attrs.get("steps", 0)),  # (older checkpoints: from t)
                     n_limited=int(attrs.get("n_limited", 0)), n_deferred=int(attrs.get("n_deferred", 0)))
