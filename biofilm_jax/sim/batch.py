"""Batches of colonies in one compiled chunk: the colony step vmapped over members.

A *member* is one colony run with its own `Params` (any leaf: ℓ0, Σ0, η1, E0, ...) and
its own seed.  A batch of B members runs as one program whose leading axis is the batch:

* `run_chunk_batch` is `colony.run_chunk` under ``jax.vmap`` (axis `BATCH_AXIS`), and the
  members are spread over every device present by ``jax.shard_map`` (mesh axis
  `DEVICE_AXIS`): one program for any device count, the batch padded with idle members
  (no live cell) to a multiple of it.  The step's skip conditions — re-prune the contact
  list, remove detached cells, divide — are ORed over the members of a device
  (`loops.any_member`), so they stay branches instead of becoming selects that run both
  sides for everyone;
* `Batch` is the host side: a `run.Run` of several members sharing every buffer size — one
  cell capacity, event-buffer size, jax-md pair buffer, cell-list bin size and contact-list
  size — grown (and the chunk redone, for all) when any member overflows, so that nothing
  is dropped; one neighbour grid (box and parking lattice) laid out over the union of the
  colonies; one jax-md list per member at the common size (sized on the host, `run.Run._allocate`),
  updated inside the vmapped scan; each member's contact list its own.  A member that
  fails (a NaN, a step too large) is recorded in `Batch.failed` with the error a single
  run would raise, and sits out the rest of the batch as an idle member: it does not spoil
  the others.

Member k follows the same equations as the single run (`run.simulate`) with its config;
the two agree to round-off, not bit for bit: the batch re-prunes when any member needs it
and its capacity and grid are the batch's, which changes the order of the pair sums.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import ConfigError, SimulationError, Status
from . import checkpoint
from .colony import empty_events, run_chunk, run_chunk_nested
from .compiler import CHUNK_JIT_KWARGS
from .neighbors import NeighborGrid
from .run import JAXMD_SKIN, Run, initial_carry, run_dtype

__all__ = ["Batch", "MemberFailure", "run_chunk_batch", "default_vector_width", "stack", "member", "BATCH_AXIS",
           "DEVICE_AXIS"]

#: The vmapped axis of the members on one device (the step's ``StepOptions.batch_axis``).
BATCH_AXIS = "member"
#: The mesh axis the members are sharded over.
DEVICE_AXIS = "devices"


def stack(trees: list):
    """Pytrees of the same structure stacked along a new leading (batch) axis."""
    return jax.tree.map(lambda *x: jnp.stack(x), *trees)


def member(tree, k):
    """Member k (an int, or an index array) of a stacked pytree.

    A leaf sharded over several devices is read on the host (numpy) and indexed there:
    indexing it on the devices is a program of its own on every device, with an
    all-reduce, one per leaf and member after every chunk, and these were the only
    collectives of a sharded batch. XLA:CPU aborts the process when a participant is 40 s
    late to a rendezvous: the 4-device test of `tests/sim/test_batch.py` was killed so,
    twice, on a loaded host. Read on the host, a batch on one process holds no collective
    (one over several processes gathers its results with ``process_allgather``)."""
    def take(x):
        if not (isinstance(x, jax.Array) and len(x.sharding.device_set) > 1):
            return x[k]
        if np.ndim(k) == 0:  # only the shard that holds member k
            for shard in x.addressable_shards:
                rows = shard.index[0] if shard.index else slice(None)
                start, stop, _ = rows.indices(x.shape[0])
                if start <= k < stop:
                    return np.asarray(shard.data)[k - start]
        return np.asarray(x)[k]

    return jax.tree.map(take, tree)


def device_mesh():
    """The one-axis mesh of every device of every process (`DEVICE_AXIS`)."""
    return jax.sharding.Mesh(np.array(jax.devices()), (DEVICE_AXIS,))


def _on_mesh(tree, split: bool):
    """Host arrays of the whole batch — the same on every process — as global arrays on the
    mesh, split along the batch axis or replicated: in a multi-process run (several
    hosts, ``jax.distributed``) each process supplies the shards of its own devices."""
    spec = jax.sharding.PartitionSpec(DEVICE_AXIS) if split else jax.sharding.PartitionSpec()
    sharding = jax.sharding.NamedSharding(device_mesh(), spec)
    return jax.tree.map(lambda x: jax.make_array_from_callback(
        np.shape(x), sharding, lambda idx, x=np.asarray(x): x[idx]), tree)


def default_vector_width(per_device: int) -> int:
    """Members vmapped together on one device: all of them on an accelerator; one at a time
    on a CPU, where a vector of members buys nothing (each op already spans the cells) and
    costs every member the branches any of them takes (re-prune, divide, remove)."""
    return 1 if jax.default_backend() == "cpu" else per_device


@partial(jax.jit, static_argnames=("n_steps", "opts", "contact_size", "width"), **CHUNK_JIT_KWARGS)
def run_chunk_batch(carry, nbrs, origin, park, skin, params, dt, keys, n_steps: int, opts, contact_size: int,
                    width: int = 1):
    """`colony.run_chunk` for every member of a batch, in one program.

    ``carry``, ``nbrs``, ``params`` and ``keys`` have a leading batch axis B (a multiple
    of the device count); ``origin`` (2,), ``park`` (N, 2), ``skin`` and ``dt`` are shared.
    The batch axis is split over ``jax.devices()`` (``shard_map``); on each device the
    members run in groups of ``width`` (which divides the members per device), one group
    after another (``lax.map``), the members of a group vmapped with ``opts.batch_axis`` =
    `BATCH_AXIS` (width 1: no vmap, each member's branches its own).  Returns (carry, ps),
    stacked.
    """
    def on_device(c, nb, p, k, origin, park, skin, dt):
        def one(args, opts=opts):
            return run_chunk_nested(*args[:2], origin, park, skin, args[2], dt, args[3], n_steps, opts, contact_size)

        members = (c, nb, p, k)
        if width == 1:
            return jax.lax.map(one, members)
        grouped = jax.tree.map(lambda x: x.reshape((-1, width) + x.shape[1:]), members)
        vector = partial(one, opts=dataclasses.replace(opts, batch_axis=BATCH_AXIS))
        out = jax.lax.map(lambda g: jax.vmap(vector, axis_name=BATCH_AXIS)(g), grouped)
        return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), out)

    split, shared = jax.sharding.PartitionSpec(DEVICE_AXIS), jax.sharding.PartitionSpec()
    return jax.shard_map(on_device, mesh=device_mesh(), in_specs=(split,) * 4 + (shared,) * 4, out_specs=split,
                         check_vma=False)(carry, nbrs, params, keys, origin, park, skin, dt)


@dataclasses.dataclass
class MemberFailure:
    """A member that stopped: its index, name, the start time (s) of the chunk that
    failed, and the error a single run would have raised."""

    index: int
    name: str
    t: float
    error: SimulationError

    def __str__(self):
        return f"{self.name}: {self.error}"


def check_compatible(cfgs: list) -> None:
    """Raise `ConfigError` unless the configs differ only in [params] and ``run.seed``
    (a batch shares its mode, step, scheme, frames, end time, dtype and founders)."""
    if not cfgs:
        raise ConfigError("a batch needs at least one member")
    first = cfgs[0]
    for k, c in enumerate(cfgs[1:], start=1):
        if c.mode != first.mode:
            raise ConfigError(f"member {k}: model.mode = {c.mode!r} differs from member 0's {first.mode!r}")
        for f in dataclasses.fields(first.run):
            if f.name != "seed" and getattr(c.run, f.name) != getattr(first.run, f.name):
                raise ConfigError(f"member {k}: run.{f.name} = {getattr(c.run, f.name)!r} differs from member 0's "
                                  f"{getattr(first.run, f.name)!r} (a batch shares its run settings)")
        if c.init != first.init:
            raise ConfigError(f"member {k}: [init] differs from member 0's (a batch shares its founders)")
        for f in dataclasses.fields(first.params):  # the stacked parameters need one pytree structure
            if (getattr(c.params, f.name) is None) != (getattr(first.params, f.name) is None):
                given = k if getattr(first.params, f.name) is None else 0
                raise ConfigError(f"params.{f.name} is given for member {given} only: in a batch an optional "
                                  "parameter is given for every member or for none")


class Batch(Run):
    """A batch of colony runs on the host (module docstring).

    ``Batch(cfgs, names, vector_width)`` (members vmapped together per device; default
    `default_vector_width`); ``founders()`` or ``restore(checkpoints)`` give the members'
    carries (a list), ``advance(carries, k, active)`` the carries k steps later.  The
    settings shared by all (dt, frames, scheme, buffer sizes, grid) are the `Run`
    attributes of ``self``; ``members[k]`` is member k's own `Run` (its config, key,
    params), used to replay and report a failure.
    """

    #: ×2, not ×4: the shared capacity follows the largest member, and every member pays
    #: for its empty slots (4 members × 6 h: 0.82 → see docs/sweeps.md); the extra
    #: compiles are shared by all members.
    small_growth = 2

    def __init__(self, cfgs: list, names: list | None = None, vector_width: int | None = None):
        check_compatible(cfgs)
        dtype = run_dtype(cfgs[0].run.dtype)
        super().__init__(cfgs[0], dtype=dtype)
        self.members = [Run(c, dtype=dtype) for c in cfgs]
        self.names = list(names) if names is not None else [f"member {k}" for k in range(len(cfgs))]
        self.cutoff = max(m.cutoff for m in self.members)
        n_dev = len(jax.devices())
        per_device = int(math.ceil(len(cfgs) / n_dev))
        vw = default_vector_width(per_device) if vector_width is None else min(int(vector_width), per_device)
        if vw < 1:
            raise ConfigError(f"vector width {vector_width}: must be at least 1 (members vmapped together)")
        self.vector_width = vw
        self.width = n_dev * vw * int(math.ceil(per_device / vw))  # members + idle padding
        padding = [self.members[0]] * (self.width - len(cfgs))
        self.params = stack([m.params for m in self.members + padding])
        self.keys = stack([m.key for m in self.members + padding])
        self.failed: dict[int, MemberFailure] = {}

    @property
    def size(self) -> int:
        return len(self.members)

    # --- the first carries ------------------------------------------------------
    def founders(self) -> list:
        """Every member's founders at the largest initial capacity, with a common grid."""
        cap = max(m.founder_capacity() for m in self.members)
        carries = [initial_carry(m.cfg, self.dtype, cap, m.key) for m in self.members]
        self.regrid(carries)
        return carries

    def restore(self, checkpoints: list) -> list:
        """The members' carries from their checkpoints [(arrays, attrs)], at a common
        capacity, event size and buffer sizes (the largest); the grid of member 0's
        checkpoint if every member saved the same one (as a batch does), else a new one."""
        carries = [checkpoint.restore(a, at, self.dtype, self.dt) for a, at in checkpoints]
        cap = max(c.cells.capacity for c in carries)
        size = max(c.events.div_t.shape[0] for c in carries)
        carries = [dataclasses.replace(c, cells=c.cells.with_capacity(cap), events=empty_events(size, self.dtype))
                   for c in carries]
        for name in checkpoint.BUFFER_SIZES:
            setattr(self, name, max(int(at.get(name, getattr(self, name))) for _, at in checkpoints))
        grids = [NeighborGrid.restore(a, self.cutoff, JAXMD_SKIN) for a, _ in checkpoints]
        same = all(np.array_equal(g.box, grids[0].box) and np.array_equal(g.origin, grids[0].origin)
                   and g.park.shape[0] == cap for g in grids)
        self.centre = grids[0].centre
        if same:
            self.grid = grids[0]
            self.allocate(carries)
        else:
            self.regrid(carries)
        return carries

    # --- neighbour lists ---------------------------------------------------------
    @staticmethod
    def _carries(starts: list):
        return starts

    def regrid(self, carries: list):
        """A new grid for the capacity, laid out over the union of the live members' colonies."""
        xy = [np.asarray(c.cells.r)[np.asarray(c.cells.alive), :2]
              for k, c in enumerate(carries) if k not in self.failed]
        xy = np.concatenate(xy) if xy else np.zeros((0, 2))
        xy = xy[np.all(np.isfinite(xy), axis=1)]  # (a member about to fail may hold a NaN)
        self.grid = NeighborGrid.build(xy, carries[0].cells.capacity, self.cutoff, JAXMD_SKIN, centre=self.centre)
        self.centre = self.grid.centre
        self.allocate(carries)

    def allocate(self, carries: list):
        """One jax-md list per member (idle members included) at common sizes, stacked."""
        cells = [c.cells for c in self._padded(carries)]
        self._allocate([self.grid.positions(c.r, c.alive) for c in cells], cells[0].capacity, members=len(cells))

    def outgrown(self, xy: dict) -> bool:
        """True when a live member's colony nears the edge of the grid's region; ``xy``:
        member → its live cells' (M, 2) in-plane centres (μm)."""
        return any(self.grid.outgrown(v) for k, v in xy.items() if k not in self.failed)

    # --- chunks --------------------------------------------------------------------
    def _padded(self, carries: list, active=None) -> list:
        """The batch's input: each member's carry, idle (no live cell) where not active or
        failed, and idle copies of member 0 up to the batch width."""
        idle = lambda c: dataclasses.replace(c, cells=c.cells.replace(alive=jnp.zeros_like(c.cells.alive)))  # noqa: E731
        out = [c if (active is None or k in active) and k not in self.failed else idle(c)
               for k, c in enumerate(carries)]
        return out + [idle(carries[0])] * (self.width - len(carries))

    def chunk(self, carry, n_steps: int):
        """(carry, ps), stacked, after n_steps steps of every member (no checks).

        With several processes (``jax.distributed``), every process holds the whole
        batch on its host and the devices of all of them share the work; the result is
        gathered back to every host (`_on_mesh`, ``process_allgather``)."""
        split = (carry, self.nbrs, self.params, self.keys)
        shared = (self.origin, self.park, jnp.asarray(self.skin, self.dtype), jnp.asarray(self.dt, self.dtype))
        size = self.contacts_per_slot * carry.cells.r.shape[1]
        if self.width == 1:  # one member on one device: the single run's program, no batch overhead
            c, nb, p, k = member(split, 0)
            out = run_chunk(c, nb, *shared[:3], p, shared[3], k, n_steps, self.opts, size)
            self._called((c, nb, p, k, shared), dict(n_steps=n_steps, size=size))
            return jax.tree.map(lambda x: x[None], out)
        many = jax.process_count() > 1
        if many:
            split, shared = _on_mesh(split, True), _on_mesh(shared, False)
        c, nb, p, k = split
        origin, park, skin, dt = shared
        out = run_chunk_batch(c, nb, origin, park, skin, p, dt, k, n_steps, self.opts, size, self.vector_width)
        self._called((c, nb, p, k, shared), dict(n_steps=n_steps, size=size, width=self.vector_width, batch=True))
        if many:
            from jax.experimental import multihost_utils

            out = jax.tree.map(jnp.asarray, multihost_utils.process_allgather(out, tiled=True))
        return out

    def drop_programs(self) -> None:
        """`Run.drop_programs` for the batch's programs (`run_chunk_batch`, and `run_chunk`
        of a one-member batch)."""
        run_chunk_batch.clear_cache()
        super().drop_programs()

    def advance(self, carries: list, n_steps: int, active=None) -> list:
        """The members' carries n_steps later (``active``: the indices that advance,
        default all that have not failed; the others are returned unchanged, but for
        their buffer sizes).

        Every shared buffer is grown as needed — when any active member overflows — and
        the chunk redone for all.  An active member that fails is recorded in
        `failed` (and keeps its start carry); the others go on.
        """
        active = [k for k in (range(self.size) if active is None else active) if k not in self.failed]
        starts = [self.chunk_start(c) for c in carries]
        while True:
            new, ps = self.chunk(stack(self._padded(starts, active)), n_steps)
            status = np.asarray(new.status)
            watch = [k for k in active if not status[k] & Status.NON_FINITE]
            bits = Status(int(np.bitwise_or.reduce(status[watch] & int(Status.BUFFERS)))) if watch else Status(0)
            if not bits:
                break
            starts = self.grow_buffers(starts, [member(new.events, k) for k in watch],
                                       member(ps.nbrs, np.asarray(watch)), bits)
        self.nbrs = ps.nbrs
        out = starts  # (the members that sit out keep their state, at the grown buffer sizes)
        for k in active:
            after = member(new, k)
            try:
                self._check_member(k, starts[k], after, n_steps)
            except SimulationError as e:
                self.failed[k] = MemberFailure(k, self.names[k], float(starts[k].t), e)
                continue
            out[k] = after
        return out

    def _check_member(self, k: int, start, new, n_steps: int):
        """Member k's `Run.check` (a NaN is replayed alone on the batch's grid to name it)."""
        m = self.members[k]
        if Status(int(new.status)) & Status.NON_FINITE:
            m.grid, m.centre = self.grid, self.centre
            for name in checkpoint.BUFFER_SIZES:
                setattr(m, name, getattr(self, name))
            m.allocate(start)
        m.check(start, new, n_steps)
