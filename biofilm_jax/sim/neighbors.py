"""Neighbour lists for the colony, with jax-md's ``partition.neighbor_list``.

Pairs are found from the cells' in-plane centres (x, y): two cells can touch
only if their centre distance is below ℓ_i/2 + ℓ_j/2 + 2R ≤ ℓ_max + 2R, and
the in-plane distance is never larger than the 3D one, so a 2D list with
cutoff 2R + ℓ_max is a (slightly larger) superset of the contacts, also for
stacked cells in full 3D; the run uses 2R + ℓ_max + s, so that it holds every
pair the contact list (`contacts`, skin s) is pruned from.  The list is
jax-md's ``OrderedSparse`` format: an int array (2, M) of pairs i < j, padded
with the index N, which is what `energy.total_energy` takes as ``pairs``.

jax-md has no mask: empty slots are *parked* on a lattice of their own in a
band of the box beside the colony, spaced by more than the cutoff (so no
parked slot has a neighbour and no cell-list bin holds more than one of
them); they are also masked in the energy by ``alive``.  ``allocate`` is not
jit-able: the host allocates (`NeighborGrid.allocate`), the jitted stepper
calls ``update``, and the host checks ``did_buffer_overflow`` between chunks
and re-allocates.  The cell list wraps positions periodically, so a cell
that wanders outside the box is still found (the free-space metric filters
the candidates); the box is sized by the capacity around a centre fixed for
the whole run, and the host enlarges it when the colony outgrows it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["NeighborGrid", "contact_cutoff", "box_positions"]


_NEIGHBOR_FNS: dict = {}
_CELL_LIST_FNS: dict = {}


def _neighbor_fns(box: tuple, cutoff: float, skin: float, capacity_multiplier: float):
    """jax-md neighbour-list functions, one object per layout (so jit caches hit)."""
    key = (box, cutoff, skin, capacity_multiplier)
    if key not in _NEIGHBOR_FNS:
        from jax_md import partition, space  # lazy: importing jax_md takes seconds

        _NEIGHBOR_FNS[key] = partition.neighbor_list(
            space.free()[0], np.asarray(box), r_cutoff=cutoff, dr_threshold=skin,
            capacity_multiplier=capacity_multiplier,
            format=partition.NeighborListFormat.OrderedSparse)
    return _NEIGHBOR_FNS[key]


def box_positions(r, alive, origin, park):
    """(N, 2) positions fed to jax-md: live cells' in-plane centres shifted into the box by
    ``origin`` (2,), empty slots at their parking places ``park`` (N, 2).  Traceable."""
    import jax.numpy as jnp

    xy = r[:, :2] + jnp.asarray(origin, r.dtype)
    return jnp.where(alive[:, None], xy, jnp.asarray(park, r.dtype))


def contact_cutoff(R: float, l_max: float) -> float:
    """Largest centre distance at which two cells of length ≤ l_max can touch (μm)."""
    return 2.0 * R + l_max


@dataclasses.dataclass(frozen=True)
class NeighborGrid:
    """Host-side description of the neighbour list: box, parking lattice, jax-md fns.

    Attributes:
      cutoff: pair cutoff on in-plane centre distance (μm).
      skin: jax-md ``dr_threshold`` (μm); the list is rebuilt when a cell has
        moved more than skin/2 since the last build.
      origin: (2,) offset added to (x, y) so the colony sits in the box's
        colony region.
      box: (2,) box size (μm).
      park: (capacity, 2) parking positions of empty slots.
      fns: the jax-md ``NeighborListFns``.
    """

    cutoff: float
    skin: float
    origin: np.ndarray
    box: np.ndarray
    park: np.ndarray
    fns: object
    region: float  # half-width of the colony region around the centre (μm)
    centre: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))
    capacity_multiplier: float = 1.5  # jax-md's headroom on the fullest bin

    @staticmethod
    def build(xy_alive: np.ndarray, capacity: int, cutoff: float, skin: float,
              capacity_multiplier: float = 1.5, centre=None) -> "NeighborGrid":
        """Lay out the box for a capacity of slots and the current colony.

        The colony region is a square centred on ``centre`` (default: the
        colony's centroid) whose half-width is the larger of 1.6× the
        colony's extent and the radius a surface layer of ``capacity`` cells
        would cover (at 0.25 cells/μm²), plus two bins, rounded up to a power
        of two in bins — so the layout depends on the capacity, not on when
        it was built, and identical layouts share compiled code.  The parking
        band below the region holds one empty slot per bin.
        """
        xy_alive = np.asarray(xy_alive, float).reshape(-1, 2)
        if centre is None:
            centre = xy_alive.mean(0) if len(xy_alive) else np.zeros(2)
        centre = np.asarray(centre, float)
        extent = float(np.abs(xy_alive - centre).max()) if len(xy_alive) else 0.0
        bin_size = cutoff + skin
        need = max(1.6 * extent, 1.2 * math.sqrt(capacity / (0.25 * math.pi))) + 2.0 * bin_size
        half = bin_size * 2.0 ** math.ceil(math.log2(need / bin_size))
        width = 2.0 * half
        spacing = 1.05 * bin_size
        per_row = max(1, int(width // spacing))
        rows = int(math.ceil(capacity / per_row))
        band = rows * spacing + bin_size
        box = np.array([width, width + band])
        k = np.arange(capacity)
        park = np.stack([(k % per_row + 0.5) * spacing,
                         width + bin_size / 2 + (k // per_row + 0.5) * spacing], 1)
        origin = np.array([half, half]) - centre
        fns = _neighbor_fns(tuple(box.tolist()), cutoff, skin, capacity_multiplier)
        return NeighborGrid(cutoff=cutoff, skin=skin, origin=origin, box=box, park=park, fns=fns,
                            region=half, centre=centre, capacity_multiplier=capacity_multiplier)

    def to_arrays(self) -> dict:
        """The layout as arrays, for a checkpoint (see `restore`)."""
        return {"grid_origin": self.origin, "grid_box": self.box, "grid_park": self.park,
                "grid_region": np.asarray(self.region), "grid_centre": self.centre}

    @staticmethod
    def restore(arrays: dict, cutoff: float, skin: float, capacity_multiplier: float = 1.5) -> "NeighborGrid":
        """The layout saved by `to_arrays` (so a resumed run finds the same pairs, in order)."""
        box = np.asarray(arrays["grid_box"], float)
        return NeighborGrid(cutoff=cutoff, skin=skin, origin=np.asarray(arrays["grid_origin"]), box=box,
                            park=np.asarray(arrays["grid_park"]),
                            fns=_neighbor_fns(tuple(box.tolist()), cutoff, skin, capacity_multiplier),
                            region=float(arrays["grid_region"]), centre=np.asarray(arrays["grid_centre"]),
                            capacity_multiplier=capacity_multiplier)

    def positions(self, r, alive):
        """(capacity, 2) positions fed to jax-md: live cells in the box, empty slots parked.

        Traceable (used inside the jitted stepper)."""
        return box_positions(r, alive, self.origin, self.park)

    def allocate(self, r, alive, min_cell_capacity: int = 0):
        """A new jax-md neighbour list for the state (host side, not jit-able).

        The cell list holds at least ``min_cell_capacity`` cells per bin (a
        fixed, generous size spares the recompiles of a densifying colony).
        jax-md makes a new cell-list closure at every allocation; it is swapped
        for a cached, identical one so that the jitted stepper (for which the
        closure is static) is not recompiled for every new list.
        """
        pos = self.positions(r, alive)
        # jax-md sizes its bins as (1.5 ×) the fullest bin; top that up to the minimum
        # here, in one allocation (each one runs op by op, about a second)
        extra = max(0, min_cell_capacity - int(self.fullest_bin(pos) * self.capacity_multiplier))
        nb = self.fns.allocate(pos, extra_capacity=extra)
        if nb.cell_list_fn is not None:
            key = (tuple(self.box.tolist()), self.cutoff, self.skin, nb.cell_list_capacity)
            nb = dataclasses.replace(nb, cell_list_fn=_CELL_LIST_FNS.setdefault(key, nb.cell_list_fn))
        return nb

    def fullest_bin(self, pos) -> int:
        """Most positions in one bin of jax-md's cell list (its bins: box / ⌊box / (cutoff + skin)⌋)."""
        pos = np.asarray(pos, float)
        per_side = np.floor(self.box / (self.cutoff + self.skin)).astype(int)
        idx = np.mod(np.floor(pos / (self.box / per_side)).astype(int), per_side)
        return int(np.unique(idx[:, 0] * per_side[1] + idx[:, 1], return_counts=True)[1].max())

    @staticmethod
    def overflows(nbrs) -> tuple[bool, bool]:
        """(cell list overflowed, pair buffer overflowed) of a jax-md list (host side)."""
        from jax_md.partition import PartitionErrorCode as PEC

        code = int(nbrs.error.code)
        return bool(code & PEC.CELL_LIST_OVERFLOW), bool(code & PEC.NEIGHBOR_LIST_OVERFLOW)

    def outgrown(self, xy_alive: np.ndarray) -> bool:
        """True when live cells come within one bin of the colony region's edge."""
        if len(xy_alive) == 0:
            return False
        c = np.asarray(xy_alive) + self.origin
        margin = self.cutoff + self.skin
        return bool((c.min() < margin) or (c.max() > 2 * self.region - margin))
