"""Host driver of a colony run: chunks, capacity growth, neighbour lists, files.

`simulate` grows a colony from its founders to ``run.t_end`` in jitted chunks
of one frame interval each (`colony.run_chunk`), as a short loop over the named
steps of a `Run`:

* `Run.advance` — run the chunk and read its status word (`errors.Status`) once; if a
  buffer overflowed — cell slots, event buffers, the neighbour list, the contact list —
  grow that buffer and *redo* the chunk from its start state, so no cell and no event
  is ever dropped;
* `Run.check` — raise on a failure bit: NaN/Inf (the chunk is replayed step by step to
  name the first bad step, the quantity and the cell id), a cell moved more than
  `colony.MAX_MOVE`·R in one step, an adaptive step that missed its tolerance;
* `write_chunk` — the frame, the events and (every ``checkpoint_every`` frames) a checkpoint
  (`checkpoint`) to the HDF5 run file, flushed.

Resuming (`resume`) restores the checkpoint — state, capacity, neighbour
grid — and continues; because each chunk rebuilds its neighbour list from
its start state and growth rates are keyed by cell id, a resumed run
reproduces the uninterrupted one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import re
import signal
import threading
import time

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import NonFiniteStateError, RunFileError, Status, StepTooLargeError
from ..physics.growth import alpha_for_ids
from ..physics.surface import is_vertical, touches_surface
from . import checkpoint
from .ahead import CompileAhead, Planner, enabled, signature
from .capacity import grown_capacity
from .colony import MAX_MOVE, StepOptions, empty_events, new_carry, run_chunk
from .hostmem import release_free_memory
from .integrate import first_nonfinite
from .neighbors import NeighborGrid, contact_cutoff
from .schemes import Adaptive, scheme_named
from .state import make_state

__all__ = ["simulate", "resume", "Run", "RunResult", "initial_carry", "summarize_cells", "StepTooLargeError",
           "NonFiniteStateError", "run_dtype"]

#: jax-md's own skin (dr_threshold, μm).  The jax-md list is consulted only when the
#: contact list is re-pruned — by then a division has almost always moved a cell by
#: ~1 μm, so it is rebuilt anyway — and a small skin keeps its bins and rebuilds small.
JAXMD_SKIN = 0.05


@dataclasses.dataclass
class RunResult:
    """What a run returns: the file, the final live cells and a summary."""

    path: str | None
    t: float
    cells: dict
    summary: dict
    wall_time: float


def run_dtype(name: str):
    """The JAX float dtype of a config's ``run.dtype`` (enables x64 for "float64")."""
    jax.config.update("jax_numpy_dtype_promotion", "standard")
    if name == "float64":
        jax.config.update("jax_enable_x64", True)
        return jnp.float64
    return jnp.float32


def initial_carry(cfg, dtype, capacity: int, key):
    """Founders (config [init]) in a carry of the given capacity: ``init.n_cells`` cells on
    a square lattice of pitch ``init.spacing`` at rest height R − δ0 (S13), horizontal,
    the first along x and the others at random in-plane angles; cylinder length
    ``init.founder_length`` (None: ℓ0)."""
    p = cfg.params
    m = cfg.init.n_cells
    side = int(math.ceil(math.sqrt(m)))
    k = np.arange(m)
    xy = np.stack([k % side, k // side], 1).astype(float) * cfg.init.spacing
    xy -= xy.mean(0)
    phi = np.array(jax.random.uniform(jax.random.split(key)[1], (m,), minval=0, maxval=np.pi))
    phi[0] = 0.0
    n = np.stack([np.cos(phi), np.sin(phi), np.zeros(m)], 1)
    z = float(p.R) - float(p.delta0)
    r = np.c_[xy, np.full(m, z)]
    l_found = getattr(cfg.init, "founder_length", None)
    state = make_state(r, n, float(p.l0 if l_found is None else l_found), 0.0, capacity=capacity, dtype=dtype)
    alpha = alpha_for_ids(key, state.id, p.astype(dtype))
    state = state.replace(alpha=jnp.where(state.alive, alpha, 0.0))
    return new_carry(state, h=cfg.run.dt, next_id=m)


def summarize_cells(cells: dict, R: float) -> dict:
    """Counts of a frame's live cells: alive, on the surface (`surface.touches_surface`),
    and the vertical fraction of the surface cells (`surface.is_vertical`)."""
    touching = touches_surface(cells["r"], cells["n"], cells["l"], R)
    ns = int(touching.sum())
    vertical = is_vertical(cells["n"]) & touching
    return {"n_alive": int(len(cells["l"])), "n_surface": ns,
            "vertical_fraction": float(vertical.sum() / ns) if ns else 0.0}


class Run:
    """One colony run on the host: its config, the step's static options, the buffer
    sizes, the neighbour grid and the current jax-md list.

    ``Run(cfg)`` is the public constructor (the driver, ``bench`` and the tests use it);
    ``founders()`` or ``restore(arrays, attrs)`` give the first carry, ``advance(carry,
    k)`` the carry k steps later, with every buffer grown as needed.
    """

    #: Capacity growth factor below 1,024 slots (`grown_capacity`; 1,024 itself is skipped).
    small_growth = 4
    #: From this many cell slots on, growing a buffer drops the chunk programs compiled
    #: before it (`drop_programs`).
    drop_programs_from = 2048

    def __init__(self, cfg, dtype=None, key=None):
        self.cfg = cfg
        self.dtype = run_dtype(cfg.run.dtype) if dtype is None else dtype
        self.key = jax.random.PRNGKey(cfg.run.seed) if key is None else key
        self.params = cfg.params.astype(self.dtype)
        scheme = scheme_named(cfg.run.scheme, tol=float(cfg.run.tol), max_substeps=int(cfg.run.max_substeps))
        self.opts = StepOptions(mode=cfg.mode, scheme=scheme, division_angle_sd=float(cfg.run.division_angle_sd),
                                torque_noise=float(getattr(cfg.run, "torque_noise", 0.0)),
                                max_step=float(cfg.run.max_step))
        self.dt = float(cfg.run.dt)
        self.steps_per_frame = max(1, int(round(cfg.run.frame_interval / self.dt)))
        self.frame_dt = self.steps_per_frame * self.dt
        self.n_frames = int(math.ceil(cfg.run.t_end / self.frame_dt - 1e-9))
        self.skin = float(cfg.run.skin)
        # centre distance at which two cells can come within 2R + skin (2% above ℓ_div:
        # a step may carry a cell slightly past it before it divides)
        self.cutoff = contact_cutoff(float(cfg.params.R), 1.02 * float(cfg.params.l_div)) + self.skin
        self.pairs_per_slot = 32    # jax-md list: ~24 per cell in a packed vertical core
        self.contacts_per_slot = 4  # contact list: ~3 per cell (pairs within 2R + skin)
        self.cell_capacity = 32     # cells per bin of jax-md's cell list (~18 in a vertical core)
        self.grid = None            # `neighbors.NeighborGrid`, built by `regrid`
        self.centre = None          # the colony's origin, fixed for the whole run
        self.nbrs = self.origin = self.park = None  # the jax-md list and its layout (device)
        # the next capacity's chunk compiled in the background (`compile_ahead`): on where
        # there are ≥ 2 cores, or as BIOFILM_JAX_COMPILE_AHEAD=0/1 says (`ahead.enabled`)
        self.ahead = CompileAhead() if enabled() else None
        self.planner = Planner()  # frames' cells and walls: when to compile ahead (`frame_done`)
        self.euler_dt_max = None    # explicit Euler's stability bound 2/λ (s), computed when first needed (`check`)
        self._programs = set()      # signatures of the chunk programs called so far (`_called`)
        self.n_prunes = 0           # re-prunes of the contact list in the last chunk (`advance`)

    # --- the first carry -------------------------------------------------------
    def founder_capacity(self) -> int:
        """The initial capacity: ``run.capacity``, or the power of two ≥ 2 × founders (≥ 64)."""
        m = self.cfg.init.n_cells
        return self.cfg.run.capacity or max(64, 1 << int(math.ceil(math.log2(2 * m))))

    def founders(self):
        """The carry of the config's founders, at the initial capacity, with a grid."""
        carry = initial_carry(self.cfg, self.dtype, self.founder_capacity(), self.key)
        self.regrid(carry)
        return carry

    def restore(self, arrays: dict, attrs: dict):
        """The carry, buffer sizes and grid of a checkpoint (`checkpoint.checkpoint`)."""
        carry = checkpoint.restore(arrays, attrs, self.dtype, self.dt)
        for name in checkpoint.BUFFER_SIZES:
            if name in attrs:
                setattr(self, name, int(attrs[name]))
        self.grid = NeighborGrid.restore(arrays, self.cutoff, JAXMD_SKIN)
        self.centre = self.grid.centre
        self.allocate(carry)
        return carry

    # --- neighbour lists ---------------------------------------------------------
    def regrid(self, carry):
        """A new grid (box, parking lattice) for the carry's capacity and extent."""
        c = carry.cells
        xy = np.asarray(c.r)[np.asarray(c.alive), :2]
        self.grid = NeighborGrid.build(xy, c.capacity, self.cutoff, JAXMD_SKIN, centre=self.centre)
        self.centre = self.grid.centre
        self.allocate(carry)

    def allocate(self, carry):
        """A jax-md list sized for the state; buffer sizes are fixed multiples of the
        capacity, so that a run compiles once per capacity (and per buffer growth)."""
        c = carry.cells
        self._allocate([self.grid.positions(c.r, c.alive)], c.capacity)

    def _allocate(self, positions: list, N: int, members: int | None = None):
        """An empty jax-md list (`NeighborGrid.empty_list`) for N slots, sized for the
        positions of each list (one, or a batch's ``members``, stacked): ``pairs_per_slot``
        doubled until the buffer holds 4/3 of the pairs of every list
        (`NeighborGrid.count_pairs`), the cell list jax-md's rule on the fullest bin.  It
        holds no pairs: a chunk rebuilds its list at its first step (`colony.run_chunk`),
        so building it here too would only compile one more program per capacity."""
        pairs = max(self.grid.count_pairs(p) for p in positions)
        while pairs > 0.75 * self.pairs_per_slot * N:
            self.pairs_per_slot *= 2
        self.cell_capacity = max(self.grid.cell_capacity(p, self.cell_capacity) for p in positions)
        nb = self.grid.empty_list(N, self.cell_capacity, self.pairs_per_slot * N, self.dtype)
        if members is not None:  # one list per member, stacked (leading batch axis)
            nb = jax.tree.map(lambda x: jax.device_put(np.broadcast_to(np.asarray(x), (members,) + x.shape)), nb)
        self.nbrs = nb
        self.origin = jnp.asarray(self.grid.origin, self.dtype)
        self.park = jnp.asarray(self.grid.park, self.dtype)

    # --- chunks --------------------------------------------------------------------
    def _chunk_call(self, carry, nbrs, origin, park, n_steps: int):
        """The (arguments, static arguments) of `colony.run_chunk` for this run."""
        args = (carry, nbrs, origin, park, jnp.asarray(self.skin, self.dtype), self.params,
                jnp.asarray(self.dt, self.dtype), self.key)
        return args, dict(n_steps=n_steps, opts=self.opts, contact_size=self.contacts_per_slot * carry.cells.capacity)

    def chunk(self, carry, n_steps: int):
        """(carry, pairs) after n_steps steps at the current buffer sizes (no checks); by
        the executable `compile_ahead` made for this signature, if there is one."""
        args, static = self._chunk_call(carry, self.nbrs, self.origin, self.park, n_steps)
        compiled = self.ahead.get(args, static) if self.ahead is not None and self.ahead.started else None
        out = compiled(*args) if compiled is not None else run_chunk(*args, **static)
        self._called(args, static)
        return out

    def _called(self, args, static: dict) -> None:
        """After a chunk call: the first call of a program compiled it, so hand the memory
        the compiler freed back to the system (`hostmem`; ~360 MB per compile on XLA:CPU)."""
        sig = signature(args, static)
        if sig not in self._programs:
            self._programs.add(sig)
            release_free_memory()

    def frame_done(self, carry, n_alive: int, wall: float) -> None:
        """After each frame: record its live cells and wall time (s), and start compiling
        the next capacity's chunk if `ahead.Planner.decide` says so (while no compile is
        in flight and none was started for these buffer sizes)."""
        t, cap = float(carry.t), carry.cells.capacity
        self.planner.record(t, n_alive, cap, wall)
        if self.ahead is None or self.ahead.running() or self.steps_left(carry) <= 0:
            return
        nxt = grown_capacity(cap, self.small_growth)
        key = (nxt, self.pairs_per_slot, self.cell_capacity, self.contacts_per_slot, carry.events.div_t.shape[0])
        if self.planner.decide(t=t, t_end=float(self.cfg.run.t_end), capacity=cap, next_capacity=nxt,
                               alpha_mean=float(self.cfg.params.alpha_mean), frame_dt=self.frame_dt, key=key):
            self.compile_ahead(carry, nxt)

    def compile_ahead(self, carry, cap: int) -> None:
        """Start compiling, in the background (`ahead.CompileAhead`), the chunk at ``cap``
        slots with the buffer sizes and grid it will have then (nothing if that program
        is compiled or compiling already)."""
        c = carry.cells
        nxt = dataclasses.replace(self.chunk_start(carry), cells=c.with_capacity(cap),
                                  events=empty_events(max(carry.events.div_t.shape[0], cap), self.dtype))
        grid = NeighborGrid.build(np.asarray(c.r)[np.asarray(c.alive), :2], cap, self.cutoff, JAXMD_SKIN,
                                  centre=self.centre)
        nbrs = grid.empty_list(cap, self.cell_capacity, self.pairs_per_slot * cap, self.dtype)
        self.ahead.start(run_chunk, *self._chunk_call(nxt, nbrs, jnp.asarray(grid.origin, self.dtype),
                                                      jnp.asarray(grid.park, self.dtype), self.steps_per_frame))

    def frame_cells(self, carry) -> dict:
        """The live cells after a chunk (`checkpoint.cells_dict`), with a new grid laid out
        first if the colony outgrew its grid — so that a checkpoint of this frame, written
        after, holds the grid the next chunk runs on (the grid fixes the order of the pair
        sums; a resumed run rebuilds its lists from it)."""
        cells = checkpoint.cells_dict(carry.cells)
        if self.grid.outgrown(cells["r"][:, :2]):
            self.regrid(carry)
        return cells

    def steps_left(self, carry) -> int:
        """Steps of the next chunk: one frame interval, or what is left of t_end."""
        return min(self.steps_per_frame, int(round((self.cfg.run.t_end - float(carry.t)) / self.dt)))

    def advance(self, carry, n_steps: int):
        """The carry n_steps later, every buffer grown as needed (nothing dropped), the
        failures raised (`check`).  Keeps the jax-md list for the next chunk."""
        return self.finish(self.launch(carry, n_steps))

    def launch(self, carry, n_steps: int):
        """Start the chunk of `advance` and return without waiting for it (jax dispatches
        it asynchronously: the host is free until `finish`)."""
        start = self.chunk_start(carry)
        return start, n_steps, self.chunk(start, n_steps)

    def finish(self, launched):
        """`advance`'s carry from what `launch` started: waits for the chunk, grows the
        buffers it overflowed and redoes it, raises its failures."""
        start, n_steps, (new, ps) = launched
        while True:
            status = Status(int(new.status))
            if status & Status.NON_FINITE or not status & Status.BUFFERS:
                break  # (a blown-up state is reported, not given bigger buffers)
            start = self._grow(start, new, ps, status)
            new, ps = self.chunk(start, n_steps)
        self.check(start, new, n_steps)
        self.nbrs = ps.nbrs
        self.n_prunes = ps.contacts.n_prunes  # (device scalar: re-prunes in the chunk, for benchmarks)
        return new

    def chunk_start(self, carry):
        """The carry with a clear status word, max_move and event buffers: a chunk's start."""
        return dataclasses.replace(carry, status=jnp.zeros_like(carry.status), max_move=jnp.zeros_like(carry.max_move),
                                   events=empty_events(carry.events.div_t.shape[0], self.dtype))

    @staticmethod
    def _carries(starts: list):
        """What `regrid` and `allocate` take: the one carry of a run (a batch: the list)."""
        return starts[0]

    def _grow(self, start, new, ps, status):
        """The chunk's start state with the first overflowed buffer grown, to be redone."""
        return self.grow_buffers([start], [new.events], ps.nbrs, status)[0]

    def grow_buffers(self, starts: list, events: list, nbrs, status) -> list:
        """The start states of a chunk with the first overflowed buffer grown (in the order
        cell slots, event buffers, neighbour list, contact list) — for one run or the
        members of a batch (`batch.Batch`), which share every buffer size.

        ``events``: the chunk's `colony.Events` (of the members that overflowed);
        ``nbrs``: its jax-md list(s).  Regrids/re-allocates through ``self``.
        """
        E = starts[0].events.div_t.shape[0]
        if status & Status.CELL_SLOTS:
            cap = grown_capacity(starts[0].cells.capacity, self.small_growth)
            starts = [dataclasses.replace(s, cells=s.cells.with_capacity(cap), events=empty_events(max(E, cap), self.dtype))
                      for s in starts]
            self.regrid(self._carries(starts))
        elif status & Status.EVENT_BUFFER:
            size = 2 * max([E] + [max(int(ev.n_div), int(ev.n_rem)) for ev in events])
            starts = [dataclasses.replace(s, events=empty_events(size, self.dtype)) for s in starts]
        elif status & Status.NEIGHBOR_LIST:
            cells_over, pairs_over = NeighborGrid.overflows(nbrs)
            if cells_over:
                self.cell_capacity = int(1.5 * self.cell_capacity)
            if pairs_over:
                self.pairs_per_slot *= 2
            self.allocate(self._carries(starts))
        else:  # Status.CONTACT_LIST: ×1.5 (4, 6, 9, …): the pair terms run over every entry
            self.contacts_per_slot = math.ceil(1.5 * self.contacts_per_slot)
        if starts[0].cells.capacity >= self.drop_programs_from:
            self.drop_programs()
        return starts

    def drop_programs(self) -> None:
        """Forget the chunk programs compiled so far in this process (jit's cache of
        `colony.run_chunk`) and hand their memory back (`hostmem`): ~60–85 MB each on
        XLA:CPU, and a growth never calls a smaller buffer's program again.  Called by
        `grow_buffers` from `drop_programs_from` slots on (a growth of minutes; below, the
        programs serve the next run in the process); a run that needs a dropped one gets it
        from the persistent cache or compiles it again (docs/performance.md, tenth session)."""
        run_chunk.clear_cache()
        self._programs.clear()
        release_free_memory()

    def check(self, start, new, n_steps: int):
        """Raise the typed error of the chunk's first failure bit, if any."""
        status = Status(int(new.status))
        t0, t1, dt = float(start.t), float(start.t) + n_steps * self.dt, self.dt
        code = getattr(self.cfg, "units", "si") == "code"
        s_, dt_key = ("", "run.dt") if code else (" s", "run.dt_s")  # code units: no unit
        if status & Status.NON_FINITE:
            self.locate_blowup(start, n_steps)
        if status & Status.SUBSTEPS:
            s = self.opts.scheme
            raise StepTooLargeError(
                f"the adaptive scheme could not reach tol = {s.tol:g} R within {s.max_substeps} substeps of "
                f"a step of dt = {dt:g}{s_} between t = {t0:g}{s_} and {t1:g}{s_}: reduce {dt_key}, raise "
                "run.max_substeps or loosen run.tol_R")
        if status & Status.TOO_FAR:
            raise StepTooLargeError(
                f"a cell moved {float(new.max_move):.3g}{' l.u.' if code else ' μm'} in one step of dt = "
                f"{dt:g}{s_} between t = {t0:g}{s_} and {t1:g}{s_} (more than {MAX_MOVE:g} R): the step is "
                f"too large for the mechanics (or the cells overlap too much); reduce {dt_key}")
        if self.opts.scheme.name == "euler":
            # Explicit Euler on the stiff (z, n_z) mode of a cell resting on the surface is stable only
            # for dt < 2/λ, λ the largest eigenvalue of K⁻¹H (vertical friction K, surface Hessian H;
            # = 3E/η0 for a flat cell: docs/stress.md).  Above it the mode oscillates with period 2
            # and grows until the cell leaves the surface: quasi-3D would take it for a detachment
            # and remove it, full 3D would keep it floating.  Raised only when a cell left the
            # surface (removed, or off it at the chunk's end), with the bound of the rest state.
            c, n_rem = new.cells, int(new.events.n_rem)
            off = np.asarray(c.alive) & ~touches_surface(np.asarray(c.r), np.asarray(c.n), np.asarray(c.l),
                                                         float(self.params.R))
            dt_max = self.euler_dt_max
            if dt_max is None and (n_rem or off.any()):
                from ..physics.mobility import friction_coefficients
                from ..physics.stiffness import surface_forces_and_hessian

                p = self.params
                l = jnp.asarray([float(p.l0), float(p.l_div)], self.dtype)
                r = jnp.zeros((2, 3), self.dtype).at[:, 2].set(p.R - p.delta0)
                n = jnp.zeros((2, 3), self.dtype).at[:, 0].set(1.0)
                _, _, hzz, hzn, hnn = (np.asarray(h, float) for h in surface_forces_and_hessian(r, n, l, p))
                k = np.asarray(friction_coefficients(r, n, l, p), float)[:, 2]  # (z, n_z) moments k0, k1, k2
                lam = max(np.linalg.eigvals(np.linalg.solve([[k[i, 0], k[i, 1]], [k[i, 1], k[i, 2]]],
                                                             [[hzz[i], hzn[i]], [hzn[i], hnn[i]]])).real.max()
                          for i in range(2))
                dt_max = self.euler_dt_max = 2.0 / lam if lam > 0 else math.inf
            if (n_rem or off.any()) and dt >= dt_max:
                ev = new.events
                who = (f"cell id {int(ev.rem_id[0])} was thrown off the surface at t = {float(ev.rem_t[0]):.6g}{s_}"
                       if n_rem else f"cell id {int(np.asarray(c.id)[off][0])} was off the surface at t = {t1:g}{s_}, "
                       "thrown up")
                raise StepTooLargeError(
                    f"explicit Euler is unstable at dt = {dt:g}{s_}: {who} by the growing oscillation of its "
                    f"height and tilt (Euler needs dt < {dt_max:.4g}{s_}, 2/λ of a cell resting on the surface); "
                    f"reduce {dt_key} below {dt_max:.4g}{s_} or use run.scheme = \"semi_implicit\"")

    def locate_blowup(self, start, n_steps: int):
        """Replay a chunk one step at a time; raise `NonFiniteStateError` at the first
        non-finite state, naming the time, the quantity and the cell by its id."""
        carry = start
        for i in range(n_steps):
            new, _ = self.chunk(carry, 1)
            alive = np.asarray(carry.cells.alive)
            found = first_nonfinite({k: np.asarray(getattr(new.cells, k))[alive] for k in ("r", "n", "l")})
            if found is not None:
                name, comp, cells, value = found
                ids = np.asarray(carry.cells.id)[alive][cells]
                raise NonFiniteStateError(
                    f"non-finite {name}{comp} = {value} of cell id {int(ids[0])}"
                    f"{f' (and {len(ids) - 1} more)' if len(ids) > 1 else ''} at "
                    f"t = {float(start.t) + (i + 1) * self.dt:.6g} s: the step is probably too large for the "
                    "stiffest mode, or cells overlap too much")
            carry = new
        raise NonFiniteStateError(f"non-finite state in the chunk starting at t = {float(start.t):g} s")


class _Progress:
    """The tqdm bar of a run: simulated hours, cells, removed, vertical fraction, speed."""

    def __init__(self, cfg, t_frame: float, t_start: float, enabled: bool):
        """t_frame: time (s) of the first frame of this session, where the bar starts;
        t_start: simulated time (s) of the start state, for the speed."""
        from tqdm.auto import tqdm

        from ..config import time_unit

        self.units = u = time_unit(getattr(cfg, "units", "si"))
        self.R, self.t_start, self.wall0 = float(cfg.params.R), t_start, time.perf_counter()
        self.bar = tqdm(total=round(cfg.run.t_end / u.time_scale, 4), unit=u.time, disable=not enabled,
                        desc="biofilm",
                        bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} " + u.time
                        + " sim [{elapsed}<{remaining}{postfix}]")
        self.bar.update(round(t_frame / u.time_scale, 4))

    def show(self, carry, cells):
        s = summarize_cells(cells, self.R)
        t = float(carry.t)
        si = self.units.time == "h"
        speed = (t - self.t_start) / (60.0 if si else 1.0) / max(1e-9, time.perf_counter() - self.wall0)
        self.bar.set_postfix_str(f"{s['n_alive']} cells, {int(carry.n_removed)} removed, "
                                 f"vertical {100 * s['vertical_fraction']:.0f}%, "
                                 + (f"{speed:.1f} sim-min/s" if si else f"{speed:.3g} sim-t.u./s"))
        self.bar.update(min(self.bar.total, round(t / self.units.time_scale, 4)) - self.bar.n)  # no drift

    def close(self):
        self.bar.close()


def new_writer(out, cfg, carry):
    """A fresh run file holding the config and frame 0 (None when ``out`` is None)."""
    if not out:
        return None
    from ..config import config_to_dict
    from ..io import RunWriter

    writer = RunWriter(out, config_to_dict(cfg), mode="w", float_dtype=cfg.run.dtype)
    try:
        cells = checkpoint.cells_dict(carry.cells)
        with one_write(writer, 0.0, sum(a.nbytes for a in cells.values())):
            writer.write_frame(0.0, cells, 0, 0)
            writer.flush()
    except BaseException:
        close_writer(writer, failing=True)
        raise
    return writer


#: Signals held while a frame or checkpoint is written, then delivered (`one_write`).
HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _why(e: OSError) -> str:
    """The reason of an OSError of h5py's, in a few words ('No space left on device')."""
    msg = str(e).splitlines()[0] if str(e) else type(e).__name__
    m = re.search(r"error message = '([^']*)'", msg)
    return m.group(1) if m else (e.strerror or msg)


def _write_failure(writer, t: float, e: OSError) -> RunFileError:
    """The one-line error of a failed write (a full disk, a file-size limit, I/O)."""
    return RunFileError(f"{writer.path}: cannot write the frame at t = {t:g} s ({_why(e)}); "
                        "the file holds every frame before it")


@contextlib.contextmanager
def one_write(writer, t: float, nbytes: int = 0):
    """One write (of about ``nbytes``) to the run file that a Ctrl-C or SIGTERM does not
    cut in half: those signals are held until it ends, then delivered (Ctrl-C:
    KeyboardInterrupt); no room for it on the disk (`io.RunWriter.ensure_space`, checked
    first) or a failed write is one `RunFileError` naming the file, the time and why."""
    writer.ensure_space(nbytes, t)
    held = []
    main = threading.current_thread() is threading.main_thread()
    old = {sig: signal.signal(sig, lambda s, _f: held.append(s)) for sig in HELD_SIGNALS} if main else {}
    try:
        yield
    except (OSError, RuntimeError) as e:  # h5py raises a failed flush as a RuntimeError
        raise _write_failure(writer, t, e) from None
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    for sig in dict.fromkeys(held):
        signal.raise_signal(sig)


def close_writer(writer, failing: bool):
    """Close the run file; a failure to flush it (a full disk) is a `RunFileError`, unless
    the run is already ``failing`` (then its own error is the one reported)."""
    try:
        writer.close()
    except (OSError, RuntimeError) as e:
        if not failing:
            raise RunFileError(f"{writer.path}: cannot close the run file ({_why(e)})") from None


def write_chunk(writer, carry, cells, run, with_checkpoint: bool):
    """The chunk's events and its last frame (and a checkpoint) into the run file, flushed
    (as `one_write`: not cut in half by Ctrl-C; a failed write is a `RunFileError`)."""
    div, rem = checkpoint.events_dicts(carry.events)
    arrays, attrs = checkpoint.checkpoint(carry, run) if with_checkpoint else ({}, {})
    nbytes = sum(np.asarray(a).nbytes for d in (cells, arrays, div, rem) for a in d.values())
    with one_write(writer, float(carry.t), nbytes):
        writer.write_events(div, rem)
        writer.write_frame(float(carry.t), cells, int(carry.n_removed), int(carry.n_divisions))
        if with_checkpoint:
            attrs["frame"] = writer.f["frames/t"].shape[0]
            writer.write_checkpoint(arrays, attrs)
        writer.flush()


def _result(out, carry, cells, run, wall0) -> RunResult:
    summary = summarize_cells(cells, float(run.cfg.params.R))
    summary.update(t=float(carry.t), n_removed=int(carry.n_removed), n_divisions=int(carry.n_divisions),
                   capacity=int(carry.cells.capacity))
    if isinstance(run.opts.scheme, Adaptive):
        summary["substeps"] = int(carry.n_substeps)
    if run.opts.max_step > 0:
        summary["limited_cell_steps"] = int(carry.n_limited)
    if int(carry.n_deferred):  # divisions that waited a step (`colony.division_batch`)
        summary["deferred_division_steps"] = int(carry.n_deferred)
    summary["wall_time_s"] = wall = time.perf_counter() - wall0
    return RunResult(path=str(out) if out else None, t=float(carry.t), cells=cells, summary=summary,
                     wall_time=wall)


def simulate(cfg, out=None, *, progress=True, resume_from=None, stop_after_frames=None):
    """Run a colony per the config; write frames to ``out`` (HDF5) if given.

    Args:
      cfg: a `config.ModelConfig` (see `config.load_config`).
      out: path of the run file (None: keep only the final state in memory).
      progress: show a tqdm progress bar (simulated time, cells, speed).
      resume_from: internal, used by `resume`: (arrays, attrs, frame, writer).
      stop_after_frames: stop after this many new frames (tests, interruption).

    Returns:
      `RunResult` with the final live cells (numpy) and a summary.

    Raises:
      `errors.NonFiniteStateError` naming time, cell and quantity if the state blows
      up, `errors.StepTooLargeError` if a step is too large (the file keeps every
      frame before).
    """
    wall0 = time.perf_counter()
    run = Run(cfg)
    if resume_from is None:
        carry, frame0 = run.founders(), 0
        writer = new_writer(out, cfg, carry)
    else:
        arrays, attrs, frame0, writer = resume_from
        carry = run.restore(arrays, attrs)
    cells = checkpoint.cells_dict(carry.cells)
    bar = _Progress(cfg, frame0 * run.frame_dt, float(carry.t), progress)
    failing = True

    def emit():  # the pending frame (and checkpoint) into the file, and the progress bar
        nonlocal pending
        if pending is None:
            return
        (carry, cells, frame), pending = pending, None
        if writer:
            every = cfg.run.checkpoint_every
            write_chunk(writer, carry, cells, run, (frame + 1 - frame0) % every == 0 or frame + 1 == run.n_frames)
        bar.show(carry, cells)

    # Each frame is written while the device runs the next chunk (`Run.launch`, then
    # `Run.finish`): the same frames in the same order, the host's writing off the step's
    # critical path.  The pending frame is written before anything else can stop the run
    # (a failed chunk, Ctrl-C during a compile), so no frame is lost.
    pending = None
    frame_wall0 = time.perf_counter()
    try:
        for written, frame in enumerate(range(frame0, run.n_frames), start=1):
            k = run.steps_left(carry)
            if k <= 0:
                break
            try:
                launched = run.launch(carry, k)
            finally:
                emit()
            carry = run.finish(launched)
            cells = run.frame_cells(carry)  # (regridded first if outgrown: the checkpoint holds the new grid)
            now = time.perf_counter()
            run.frame_done(carry, len(cells["l"]), now - frame_wall0)  # (may start a compile ahead)
            frame_wall0 = now
            pending = (carry, cells, frame)
            if stop_after_frames is not None and written >= stop_after_frames:
                break
        emit()
        failing = False
    finally:
        bar.close()
        if run.ahead is not None:
            run.ahead.close()  # no compile thread left running at exit
        if writer:
            close_writer(writer, failing)
    return _result(out, carry, cells, run, wall0)


def resume(path, *, progress=True, t_end=None):
    """Continue an interrupted run from its last checkpoint (same file); a run killed
    before its first checkpoint is started again from its stored config (a run is
    deterministic, so this is the same run).

    Args:
      path: the run file.
      t_end: optional new end time (s); default the config's.
    """
    from ..config import config_from_dict
    from ..io import RunFile, RunWriter

    rf = RunFile(path)
    try:
        cfg = config_from_dict(rf.config)
    except (KeyError, TypeError, ValueError) as e:
        raise RunFileError(f"{path}: its stored config is not a run's config ({type(e).__name__}: {e})") from None
    if t_end is not None:
        cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, t_end=float(t_end)))
    if not rf.has_checkpoint:  # killed before its first checkpoint: start it again (the same run)
        return simulate(cfg, path, progress=progress)
    arrays, attrs = rf.checkpoint()
    writer = RunWriter(path, mode="a")
    frame = int(attrs["frame"])
    writer.truncate(frame, float(attrs["t"]))
    return simulate(cfg, path, progress=progress, resume_from=(arrays, attrs, frame - 1, writer))
