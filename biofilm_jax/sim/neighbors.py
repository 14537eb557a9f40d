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
them); they are also masked in the energy by ``alive``.  jax-md's ``allocate`` is
not jit-able (its buffer sizes are static): the host sizes the buffers — a run
(`run.Run._allocate`) counts the pairs on the host (`NeighborGrid.count_pairs`) and
hands the chunk an empty list of those sizes (`NeighborGrid.empty_list`), which the
chunk builds at its first step; `NeighborGrid.allocate` builds one on the host — the
jitted stepper calls ``update``, and the host checks ``did_buffer_overflow`` between
chunks and re-sizes.  The cell list wraps positions periodically, so a cell
that wanders outside the box is still found (the free-space metric filters
the candidates); the box is sized by the capacity around a centre fixed for
the whole run, and the host enlarges it when the colony outgrows it.

The lists the runs use are rebuilt inside jit by our own update (`_update_fn`, the
pairs by `_listed_pairs`): jax-md's cell list, rebuild rule and error codes, and the
same pairs in the same order as jax-md's own update (tested against it), ~4× faster
and with a quarter of its temporary memory on XLA:CPU.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["NeighborGrid", "contact_cutoff", "box_positions"]


def jax_md_partition():
    """``jax_md.partition`` (and ``jax_md.space`` with it), imported lazily and alone.

    ``import jax_md`` runs its package ``__init__``, which imports every submodule —
    ``rigid_body`` alone evaluates JAX arrays at import and takes ~4 s, the whole package
    ~6 s on this machine — although the neighbour list needs only ``partition`` and
    ``space`` (0.03 s).  If jax_md is not imported yet, a package module without that
    ``__init__`` is registered first (its ``__path__`` is jax_md's, so every submodule
    still imports normally, and attribute access imports a submodule on first use: a
    later ``import jax_md; jax_md.energy`` works as usual).
    """
    import importlib
    import sys

    if "jax_md" not in sys.modules:
        import importlib.util
        import types

        spec = importlib.util.find_spec("jax_md")
        pkg = types.ModuleType("jax_md", "jax_md, its submodules imported on first use (biofilm_jax)")
        pkg.__path__ = list(spec.submodule_search_locations)
        pkg.__spec__, pkg.__file__ = spec, spec.origin
        pkg.__getattr__ = lambda name: importlib.import_module(f"jax_md.{name}")
        sys.modules["jax_md"] = pkg
    return importlib.import_module("jax_md.partition")


_NEIGHBOR_FNS: dict = {}
_CELL_LIST_FNS: dict = {}


def _neighbor_fns(box: tuple, cutoff: float, skin: float, capacity_multiplier: float):
    """jax-md neighbour-list functions, one object per layout (so jit caches hit)."""
    key = (box, cutoff, skin, capacity_multiplier)
    if key not in _NEIGHBOR_FNS:
        partition = jax_md_partition()
        _NEIGHBOR_FNS[key] = partition.neighbor_list(
            partition.space.free()[0], np.asarray(box), r_cutoff=cutoff, dr_threshold=skin,
            capacity_multiplier=capacity_multiplier,
            format=partition.NeighborListFormat.OrderedSparse)
    return _NEIGHBOR_FNS[key]


def _listed_pairs(cl, position, cutoff_sq, max_occupancy: int):
    """The (2, max_occupancy) ``OrderedSparse`` pairs of the cell list ``cl``, and their count.

    The same pairs in the same order as jax-md's cell-list update (its
    ``cell_list_candidate_fn``, then ``prune_cell_list_sparse`` cut to ``max_occupancy``):
    for each position i in turn (the sender, row 1), the occupants j < i of its 3×3 bins
    in jax-md's bin and slot order (the receivers, row 0) whose squared in-plane distance
    is below ``cutoff_sq``; padding N.  Written on the (N, 9 × bin capacity) candidate
    table with the two coordinates as separate columns: jax-md gathers (N, 9c, 2) rows of
    its position buffer and reduces over their minor axis, which XLA:CPU runs several
    times slower.  The listed pairs are then gathered (`ranks.kept_indices`), not
    scattered from a ``cumsum`` over every candidate: 1,280 slots, 32 per bin, 368,640
    candidates: jax-md's rebuild 10–12 ms and 9.1 KB of temporaries per slot, this one
    ~3 ms and 2.0 KB per slot.
    """
    import jax.numpy as jnp

    from .ranks import kept_indices

    partition = jax_md_partition()
    N, dim = position.shape
    ids = cl.id_buffer
    per_bin = ids.shape[dim]
    bins = ids.shape[:dim]
    shifts = partition._neighboring_cells_arr(dim)
    around = jnp.mod(cl.particle_cell_id[:, None, :] + shifts[None], jnp.array(bins[::-1], jnp.int32))
    hash_mult = np.cumprod((1,) + tuple(bins[::-1][:-1])).astype(np.int32)  # jax-md's bin hash
    flat = jnp.sum(around * jnp.asarray(hash_mult), axis=2).reshape(-1)
    recv = ids.reshape((-1, per_bin))[flat].reshape(N, 3**dim * per_bin)
    rc = jnp.minimum(recv, N - 1)
    d2 = 0.0
    for k in range(dim):
        dk = position[:, k:k + 1] - position[:, k][rc]
        d2 = d2 + dk * dk
    send = jnp.arange(N, dtype=jnp.int32)[:, None]
    keep = ((recv < N) & (d2 < cutoff_sq) & (recv < send)).reshape(-1)
    f, count = kept_indices(keep, max_occupancy)  # the flat candidate index of each listed pair
    found = f < keep.shape[0]
    f = jnp.minimum(f, keep.shape[0] - 1)
    idx = jnp.stack([jnp.where(found, recv.reshape(-1)[f], N), jnp.where(found, f // recv.shape[1], N)])
    return idx.astype(jnp.int32), count


def _update_fn(box: tuple, cutoff: float, skin: float, capacity_multiplier: float):
    """jax-md's ``NeighborListFns.update`` for the lists of this layout (2D, free space,
    cell list, ``OrderedSparse``), with the pairs found by `_listed_pairs`: the same list,
    the same error codes, the same rebuild rule (some position moved more than skin/2
    since the last build).  One function object per layout, like `_neighbor_fns`: it is a
    static field of the list, so a new object would recompile every program taking one."""
    key = (box, cutoff, skin, capacity_multiplier)
    if key in _UPDATE_FNS:
        return _UPDATE_FNS[key]
    import jax
    import jax.numpy as jnp

    PEC = jax_md_partition().PartitionErrorCode
    reference = _neighbor_fns(*key).update
    # jax-md's own constants (`partition.neighbor_list`), in the same arithmetic
    r_cut, dr = jax.lax.stop_gradient(cutoff), jax.lax.stop_gradient(skin)
    cutoff_sq = (r_cut + dr) ** 2
    threshold_sq = (dr / jnp.float32(2)) ** 2

    def update(position, nbrs, **kwargs):
        if kwargs or nbrs.cell_list_fn is None:
            return reference(position, nbrs, **kwargs)  # not this layout's case: jax-md itself

        def rebuild(position_and_error):
            position, err = position_and_error
            cl = nbrs.cell_list_fn.update(position, nbrs.cell_list_capacity)
            err = err.update(PEC.CELL_LIST_OVERFLOW, cl.did_buffer_overflow)
            idx, occupancy = _listed_pairs(cl, position, cutoff_sq, nbrs.max_occupancy)
            return dataclasses.replace(nbrs, idx=idx, reference_position=position,
                                       error=err.update(PEC.NEIGHBOR_LIST_OVERFLOW, occupancy > nbrs.max_occupancy),
                                       cell_list_capacity=cl.cell_capacity)

        moved = jnp.sum((position - nbrs.reference_position) ** 2, axis=-1) > threshold_sq
        return jax.lax.cond(jnp.any(moved), rebuild, lambda _: nbrs, (position, nbrs.error))

    _UPDATE_FNS[key] = update
    return update


_UPDATE_FNS: dict = {}


def jax_dtype(dtype):
    """The dtype a jax array of ``dtype`` has (float64 is float32 without x64)."""
    import jax

    return jax.dtypes.canonicalize_dtype(dtype)


def box_positions(r, alive, origin, park, xp=None):
    """(N, 2) positions fed to jax-md: live cells' in-plane centres shifted into the box by
    ``origin`` (2,), empty slots at their parking places ``park`` (N, 2).  Traceable;
    ``xp=numpy`` computes the same numbers on the host (one float add and a select, both
    exact in IEEE arithmetic, so the bits are those of the traced version)."""
    if xp is None:
        import jax.numpy as xp

    xy = r[:, :2] + xp.asarray(origin, r.dtype)
    return xp.where(alive[:, None], xy, xp.asarray(park, r.dtype))


def _build(empty, pos):
    """``empty.update(pos)``, jitted: a full build at the list's fixed sizes."""
    global _BUILD
    if _BUILD is None:
        import jax

        _BUILD = jax.jit(lambda nb, x: nb.update(x))
    return _BUILD(empty, pos)


_BUILD = None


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
        """(capacity, 2) positions fed to jax-md: live cells in the box, empty slots parked
        (`box_positions`, computed on the host and transferred: no program compiled)."""
        import jax

        r = np.asarray(r)
        r = r.astype(jax_dtype(r.dtype), copy=False)
        return jax.device_put(box_positions(r, np.asarray(alive), self.origin, self.park, xp=np))

    def cell_capacity(self, pos, min_cell_capacity: int = 0) -> int:
        """Cells per bin of a list for ``pos`` (`positions`): ``max(min_cell_capacity,
        int(1.5 × fullest bin))`` (jax-md's own rule, topped up to a minimum)."""
        return max(int(min_cell_capacity), int(self.fullest_bin(pos) * self.capacity_multiplier))

    def count_pairs(self, pos) -> int:
        """Pairs of ``pos`` (`positions`) closer than cutoff + skin: what a build lists,
        counted on the host (a KD-tree, float64).  For sizing the pair buffer only: a pair
        within round-off of that distance may count differently from the float32 build."""
        from scipy.spatial import cKDTree

        pos = np.asarray(pos, float)
        pos = pos[np.all(np.isfinite(pos), axis=1)]
        if len(pos) < 2:
            return 0
        tree = cKDTree(pos)
        return int(tree.count_neighbors(tree, self.cutoff + self.skin) - len(pos)) // 2

    def allocate(self, r, alive, min_cell_capacity: int = 0, max_occupancy: int | None = None):
        """A jax-md neighbour list for the state, with fixed buffer sizes (host side).

        The cell list holds ``max(min_cell_capacity, int(1.5 × fullest bin))`` cells per
        bin (jax-md's own rule, topped up to a fixed, generous minimum that spares the
        recompiles of a densifying colony) and the pair list ``max_occupancy`` pairs
        (default: jax-md's estimate, 1.5 × the pairs found).

        With ``max_occupancy`` given, the list is built by one jitted update of an empty
        list of those sizes (`_build`), not by jax-md's ``allocate``, which runs op by op
        and compiles each of its ~100 primitives anew for every capacity (seconds per
        regrid).  Both give the same pairs in the same order; check ``did_buffer_overflow``.
        jax-md's cell-list closure is cached per layout so that the jitted stepper (for
        which it is static) is not recompiled for every new list.
        """
        pos = self.positions(r, alive)
        estimate = self.cell_capacity(pos)  # jax-md's own cell capacity
        cap = max(int(min_cell_capacity), estimate)
        if max_occupancy is None:
            nb = self.fns.allocate(pos, extra_capacity=cap - estimate)
            return dataclasses.replace(nb, cell_list_fn=self._cell_list_fn(nb.cell_list_fn))
        return _build(self.empty_list(pos.shape[0], cap, int(max_occupancy), pos.dtype), pos)

    def _cell_list_fn(self, made=None):
        """jax-md's cell-list functions of this layout, one object per layout."""
        key = (tuple(self.box.tolist()), self.cutoff, self.skin, self.capacity_multiplier)
        if key not in _CELL_LIST_FNS:
            partition = jax_md_partition()
            _CELL_LIST_FNS[key] = made or partition.cell_list(np.asarray(self.box), self.cutoff + self.skin,
                                                               self.capacity_multiplier)
        return _CELL_LIST_FNS[key]

    def empty_list(self, n: int, cell_capacity: int, max_occupancy: int, dtype):
        """A jax-md ``NeighborList`` of n positions with the given buffer sizes and no pairs,
        marked for a rebuild (its reference positions are infinitely far)."""
        import jax
        import jax.numpy as jnp

        partition = jax_md_partition()
        assert np.all(self.cutoff + self.skin < self.box / 3.0)  # jax-md then uses a cell list
        # made in numpy and transferred: eager jnp.full would compile a program per new size
        idx = jax.device_put(np.full((2, max_occupancy), n, np.int32))
        reference = jax.device_put(np.full((n, 2), np.inf, jax_dtype(dtype)))
        return partition.NeighborList(
            idx, reference,
            partition.PartitionError(jnp.zeros((), jnp.uint8)), cell_capacity, max_occupancy,
            partition.NeighborListFormat.OrderedSparse, self.cutoff + self.skin, self._cell_list_fn(),
            _update_fn(tuple(self.box.tolist()), self.cutoff, self.skin, self.capacity_multiplier))

    def fullest_bin(self, pos) -> int:
        """Most positions in one bin of jax-md's cell list (its bins: box / ⌊box / (cutoff + skin)⌋)."""
        pos = np.asarray(pos, float)
        pos = pos[np.all(np.isfinite(pos), axis=1)]
        if len(pos) == 0:
            return 0
        per_side = np.floor(self.box / (self.cutoff + self.skin)).astype(int)
        idx = np.mod(np.floor(pos / (self.box / per_side)).astype(int), per_side)
        return int(np.unique(idx[:, 0] * per_side[1] + idx[:, 1], return_counts=True)[1].max())

    @staticmethod
    def overflows(nbrs) -> tuple[bool, bool]:
        """(cell list overflowed, pair buffer overflowed) of a jax-md list (host side);
        of any member, for the stacked lists of a batch."""
        PEC = jax_md_partition().PartitionErrorCode

        code = int(np.bitwise_or.reduce(np.asarray(nbrs.error.code, np.int64).ravel()))
        return bool(code & PEC.CELL_LIST_OVERFLOW), bool(code & PEC.NEIGHBOR_LIST_OVERFLOW)

    def outgrown(self, xy_alive: np.ndarray) -> bool:
        """True when live cells come within one bin of the colony region's edge."""
        if len(xy_alive) == 0:
            return False
        c = np.asarray(xy_alive) + self.origin
        margin = self.cutoff + self.skin
        return bool((c.min() < margin) or (c.max() > 2 * self.region - margin))
