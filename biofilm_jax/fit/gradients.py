"""Ensembles of whole runs, their onsets and forward-mode gradients (issue 13, Build 2).

An `Ensemble` is a fixed set of seeds (common random numbers: the same founders,
growth rates and division tree for every parameter value, so the ensemble mean is a
deterministic function of the parameter) of one config, run with the production
stepper (`sim.colony.colony_step`) on a contact list pruned from all pairs
(`contacts.PrunedPairs`; or every pair, `contacts.DensePairs`) from t = 0 to a horizon,
with a soft and a hard vertical fraction (`onset`) recorded every frame.

The fitted coordinate is θ = ln P for one `Params` leaf P (``param``: "Sigma0",
"E0", "eta1", "l0", ...); every other leaf keeps the config's value.  At Σ0 the
founders start at the rest height R − δ0(Σ0) of S13, so the initial state follows
the parameter.

Cost.  The colony doubles every ~35 min, so most steps hold few cells: a run goes
through phases of growing capacity (`capacity_phases`, 32 → 64 → ... slots), each a
scan of frames; a member that outgrows a phase's capacity raises `FitError`
(``--capacity`` sets the last).  The pair sum runs over the contacts (≈ 3 per cell), not
the c(c−1)/2 pairs: 7× faster than all pairs at 128 slots (docs/fit.md).  The batch
axis (`MEMBER_AXIS`) is one ``jax.vmap`` over (θ, founders, key), with the step's skip
conditions (prune, remove, divide) ORed over it so they stay branches; once every
member has crossed the onset the remaining frames are skipped (``stop_at_onset``).

Discrete events.  Divisions do not depend on Σ0, E0 or η1 (lengths grow by S4 at
rates keyed by cell id), so the division tree is common to all members of a seed;
they do depend on ℓ0 (ℓ_div = 2ℓ0 + 2R): a pathwise derivative in ℓ0 misses the
jumps.  Quasi-3D removals (a cell whose centre line leaves the surface) are discrete
in every parameter: the pathwise tangent carries no contribution from a removal
happening earlier or later; the smoothed estimators (`estimators`) see it.

Forward mode (`tangents`, ``jax.jvp``) needs no stored trajectory: memory is the
state and its tangent, independent of the horizon.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import BiofilmError, Status
from ..physics.energy import all_pairs
from ..physics.surface import touches_surface
from ..analysis.frame import ONSET_FRACTION
from ..sim.batch import default_vector_width
from ..sim.colony import StepOptions, chunk_status, colony_step
from ..sim.contacts import DensePairs, PrunedPairs
from ..sim.loops import any_member, repeated
from ..sim.run import initial_carry, run_dtype
from .onset import hard_vertical_fraction, smooth_onset, soft_vertical_fraction

__all__ = ["FitError", "Ensemble", "EnsembleRuns", "capacity_phases", "FITTABLE"]

#: Params leaves a fit may change (ln of the value is the coordinate).
FITTABLE = ("Sigma0", "E0", "E_surface", "eta0", "eta1", "l0", "alpha_mean", "alpha_sd")
#: The vmapped axis of the members (the step's ``StepOptions.batch_axis``).
MEMBER_AXIS = "member"
#: Status bits that end a run (the event buffers are logs the fit does not read).
_FATAL = int(Status.CELL_SLOTS | Status.NON_FINITE | Status.TOO_FAR | Status.SUBSTEPS)


class FitError(BiofilmError, ValueError):
    """A fit cannot be done as asked: unknown parameter, unreachable target, a member
    that outgrew its capacity or never reached the onset within the horizon."""


def capacity_phases(n_frames: int, frame_s: float, n_founders: int, t_double_s: float,
                    capacity: int, first: int = 32, margin: float = 1.6):
    """Phases ((frames, slots), ...) covering ``n_frames`` frames: a capacity c serves
    while t < t_double·log2(c/(margin·n_founders)) (a colony growing at the mean rate
    holds c/margin cells then), doubling from ``first`` up to ``capacity`` (the last)."""
    phases, done, c = [], 0, min(first, capacity)
    while done < n_frames:
        if c >= capacity:
            phases.append((n_frames - done, capacity))
            break
        t_until = t_double_s * math.log2(c / (margin * n_founders))
        k = min(n_frames - done, max(0, int(t_until // frame_s) - done))
        if k > 0:
            phases.append((k, c))
            done += k
        c = min(2 * c, capacity)
    return tuple(phases)


@dataclasses.dataclass(frozen=True)
class _Spec:
    """Static description of a member run (hashable: a change recompiles)."""

    param: str
    opts: StepOptions
    steps_per_frame: int
    phases: tuple
    pairs: str = "pruned"
    contacts_per_slot: int = 4
    stop_at_onset: bool = True
    group: int = 0


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class EnsembleRuns:
    """Per-frame records of a batch of B runs (F frames at times ``t``, s).

    soft, hard: (B, F) soft (1) and hard vertical fractions; n_alive: (B, F);
    height: (B, F) mean height z of the surface cells' centres (μm);
    status: (B, phases) `errors.Status` bits of each phase (as floats);
    t_on: (B,) smooth onset (s); reached: (B,) whether f reached the level.
    """

    soft: jax.Array
    hard: jax.Array
    n_alive: jax.Array
    height: jax.Array
    status: jax.Array
    t_on: jax.Array
    reached: jax.Array


def _observe(R):
    def observe(carry):
        c = carry.cells
        w = (c.alive & touches_surface(c.r, c.n, c.l, R)).astype(c.r.dtype)
        height = jnp.sum(w * c.r[:, 2]) / jnp.maximum(jnp.sum(w), 1.0)
        return (soft_vertical_fraction(c.r, c.n, c.l, c.alive, R), hard_vertical_fraction(c.r, c.n, c.l, c.alive, R),
                jnp.sum(c.alive).astype(c.r.dtype), height)
    return observe


def _pairs(spec: _Spec, cap: int, skin, dtype):
    if spec.pairs == "dense":
        return DensePairs(all_pairs(cap))
    return PrunedPairs.empty(cap, spec.contacts_per_slot * cap, skin, dtype, batch_axis=MEMBER_AXIS)


def _member(theta, carry, key, params, dt, skin, t, spec: _Spec):
    """One run at θ = ln P (P = ``spec.param``) through the capacity phases.

    With ``spec.stop_at_onset`` the frames after every member of the batch has crossed
    the onset level (soft and hard fractions both) are skipped (a branch ORed over the
    vmapped members, `loops.any_member`): their records hold NaN."""
    p = params.replace(**{spec.param: jnp.exp(theta)})
    cells = carry.cells
    z = jnp.where(cells.alive, p.R - p.delta0, cells.r[:, 2])  # founders at rest (S13)
    carry = dataclasses.replace(carry, cells=cells.replace(r=cells.r.at[:, 2].set(z)))
    observe = _observe(p.R)
    nan = jnp.full((), jnp.nan, t.dtype)
    done = jnp.asarray(False)
    records, status = [], []
    for n_frames, cap in spec.phases:
        carry = dataclasses.replace(carry, cells=carry.cells.with_capacity(cap), status=jnp.int32(0))
        ps = _pairs(spec, cap, skin, t.dtype)
        step = lambda state: colony_step(*state, p, dt, key, spec.opts)  # noqa: E731
        block = repeated(step, spec.steps_per_frame)

        def frame(state, _, block=block):
            c, ps, done = state

            def go(c_ps):
                c, ps = block(c_ps)
                return (c, ps), observe(c)

            def stay(c_ps):
                return c_ps, (nan, nan, nan, nan)

            if spec.stop_at_onset:
                (c, ps), rec = jax.lax.cond(any_member(~done, MEMBER_AXIS), go, stay, (c, ps))
                done = done | ((rec[0] >= ONSET_FRACTION) & (rec[1] >= ONSET_FRACTION))
            else:
                (c, ps), rec = go((c, ps))
            return (c, ps, done), rec

        (carry, ps, done), rec = jax.lax.scan(frame, (carry, ps, done), None, length=n_frames)
        status.append(chunk_status(carry, ps, p.R).status.astype(t.dtype))
        records.append(rec)
    soft, hard, n_alive, height = (jnp.concatenate(parts) for parts in zip(*records))
    t_on, reached = smooth_onset(t, soft)
    return EnsembleRuns(soft=soft, hard=hard, n_alive=n_alive, height=height, status=jnp.stack(status),
                        t_on=t_on, reached=reached.astype(t.dtype))


@partial(jax.jit, static_argnames=("spec",))
def _batch(thetas, carries, keys, params, dt, skin, t, spec):
    """B members as groups of ``spec.group`` vmapped members run one group after another
    (``lax.map``): a group's skip conditions and its stop at the onset are its own.
    ``group`` 0: `sim.batch.default_vector_width` (one member at a time on a CPU — 3.2×
    faster per member than 64 vmapped here, docs/fit.md — all of them on an accelerator)."""
    one = lambda args: jax.vmap(_member, in_axes=(0, 0, 0, None, None, None, None, None),  # noqa: E731
                                axis_name=MEMBER_AXIS)(*args, params, dt, skin, t, spec)
    B = thetas.shape[0]
    g = spec.group or default_vector_width(B)
    g = g if B % g == 0 else B
    grouped = jax.tree.map(lambda x: x.reshape((B // g, g) + x.shape[1:]), (thetas, carries, keys))
    out = jax.lax.map(one, grouped)
    return jax.tree.map(lambda x: x.reshape((B,) + x.shape[2:]), out)


@partial(jax.jit, static_argnames=("spec",))
def _batch_jvp(thetas, carries, keys, params, dt, skin, t, spec):
    f = lambda th: _batch(th, carries, keys, params, dt, skin, t, spec)  # noqa: E731
    return jax.jvp(f, (thetas,), (jnp.ones_like(thetas),))


class Ensemble:
    """A fixed ensemble of seeds of one config for gradients and fits of one parameter.

    Args:
      cfg: a `config.ModelConfig` (mode, params, run.dt, run.scheme, init founders).
      seeds: the members' seeds (ints); members are addressed by index into it.
      param: the `Params` leaf fitted (one of `FITTABLE`); θ = ln of its value.
      horizon_s: simulated time of every run (s).
      frame_s: interval of the recorded fractions (s; a multiple of run.dt).
      capacity: cell slots of the last phase (128 serves to ~4 h).
      pairs: "pruned" (a contact list pruned from all pairs, `contacts.PrunedPairs`; grown
        and the batch redone when it overflows) or "dense" (every pair, `DensePairs`).
      stop_at_onset: skip the frames after every member of a batch has crossed the onset
        level (their records are NaN); False records every frame to the horizon.
      dtype: "float64" (default) or "float32".
      group: members vmapped together (0: `sim.batch.default_vector_width`).
      chunk: members per compiled call (batches are run in slices of this size, so one
        compilation serves every batch size).
    """

    def __init__(self, cfg, seeds, param: str = "Sigma0", horizon_s: float = 4 * 3600.0,
                 frame_s: float = 120.0, capacity: int = 128, pairs: str = "pruned",
                 stop_at_onset: bool = True, dtype: str = "float64", group: int = 0, chunk: int = 16):
        if param not in FITTABLE:
            raise FitError(f"--param {param!r} is not a fittable parameter: choose one of {', '.join(FITTABLE)}")
        seeds = [int(s) for s in seeds]
        if not seeds:
            raise FitError("an ensemble needs at least one seed")
        self.cfg, self.seeds, self.param = cfg, seeds, param
        if pairs not in ("pruned", "dense"):
            raise FitError(f"pairs {pairs!r} is not one of 'pruned', 'dense'")
        if dtype not in ("float64", "float32"):
            raise FitError(f"dtype {dtype!r} is not one of 'float64', 'float32'")
        self.dtype = run_dtype(dtype)
        self.params = cfg.params.astype(self.dtype)
        self.dt = float(cfg.run.dt)
        spf = max(1, int(round(frame_s / self.dt)))
        self.frame_s = spf * self.dt
        n_frames = int(math.ceil(horizon_s / self.frame_s - 1e-9))
        if n_frames < 2:
            raise FitError(f"horizon {horizon_s} s holds fewer than two frames of {self.frame_s} s")
        self.t = jnp.arange(1, n_frames + 1, dtype=self.dtype) * self.frame_s
        phases = capacity_phases(n_frames, self.frame_s, cfg.init.n_cells, float(self.params.t_double), capacity)
        opts = StepOptions(mode=cfg.mode, scheme=cfg.run.scheme, division_angle_sd=float(cfg.run.division_angle_sd),
                           batch_axis=MEMBER_AXIS, max_step=float(cfg.run.max_step))
        self.spec = _Spec(param=param, opts=opts, steps_per_frame=spf, phases=phases, pairs=pairs,
                          stop_at_onset=bool(stop_at_onset), group=int(group))
        self.skin = jnp.asarray(float(cfg.run.skin), self.dtype)
        if int(chunk) < 1 or int(group) < 0:
            raise FitError(f"chunk must be >= 1 and group >= 0, got chunk {chunk}, group {group}")
        if group and chunk % group:
            raise FitError(f"chunk {chunk} is not a multiple of group {group}")
        self.chunk = int(chunk)
        first = phases[0][1]
        keys = [jax.random.PRNGKey(s) for s in seeds]
        carries = [initial_carry(cfg, self.dtype, first, k) for k in keys]
        self.carries = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *carries)
        self.keys = jnp.stack(keys)
        self.theta0 = math.log(float(getattr(cfg.params, param)))

    @property
    def size(self) -> int:
        return len(self.seeds)

    @property
    def horizon_s(self) -> float:
        return float(self.t[-1])

    def _members(self, thetas, members):
        thetas = jnp.asarray(thetas, self.dtype).reshape(-1)
        members = np.arange(self.size) if members is None else np.asarray(members, int).reshape(-1)
        if members.shape != thetas.shape:
            thetas = jnp.broadcast_to(thetas, members.shape)
        take = lambda a: a[members]  # noqa: E731
        return thetas, jax.tree_util.tree_map(take, self.carries), take(self.keys), members

    def runs(self, thetas, members=None) -> EnsembleRuns:
        """Runs at θ = ln P (scalar or (B,)) of members (indices, (B,); default all).
        Raises `FitError` if a member outgrew its capacity or failed."""
        th, carries, keys, members = self._members(thetas, members)
        return self._run(_batch, th, carries, keys, members)

    def tangents(self, thetas, members=None):
        """(runs, d runs/dθ) by forward mode (``jax.jvp``), each member in its own θ."""
        th, carries, keys, members = self._members(thetas, members)
        return self._run(_batch_jvp, th, carries, keys, members)

    def _run(self, program, th, carries, keys, members):
        """``program`` on the batch in slices of ``self.chunk`` members (the last padded with
        copies of its first member, then dropped): one compiled shape serves every batch
        size from ``chunk`` up (a smaller batch runs as it is), and members are
        independent (`_batch`), so slicing changes nothing.  A contact
        list that overflowed is doubled and the batch redone (nothing is dropped); other
        failures raise `FitError` (`_check`)."""
        B = th.shape[0]
        C = min(self.chunk, B)  # a batch smaller than a slice is not padded

        def sliced(a, i, n):
            x = a[i:i + n]
            return jnp.concatenate([x, jnp.repeat(x[:1], C - n, axis=0)]) if n < C else x

        while True:
            parts = []
            for i in range(0, B, C):
                n = min(C, B - i)
                args = jax.tree.map(lambda a: sliced(a, i, n), (th, carries, keys))
                res = program(*args, self.params, self.dt, self.skin, self.t, self.spec)
                parts.append(jax.tree.map(lambda a, n=n: a[:n], res))
            res = jax.tree.map(lambda *a: jnp.concatenate(a), *parts)
            out = res[0] if isinstance(res, tuple) else res
            status = np.asarray(out.status).astype(np.int64)
            if self.spec.pairs == "pruned" and np.any(status & int(Status.CONTACT_LIST)):
                self.spec = dataclasses.replace(self.spec, contacts_per_slot=2 * self.spec.contacts_per_slot)
                continue
            self._check(out, members, th)
            return res

    def onsets(self, thetas, members=None, require=True):
        """Smooth onsets (s), (B,) numpy; raises `FitError` if one is not reached."""
        out = self.runs(thetas, members)
        t_on = np.asarray(out.t_on)
        if require:
            self.require_reached(out, thetas, members)
        return t_on

    def require_reached(self, out, thetas, members):
        missed = np.nonzero(np.asarray(out.reached) < 0.5)[0]
        if len(missed):
            th = np.broadcast_to(np.asarray(thetas, float).reshape(-1), np.asarray(out.t_on).shape)
            b = missed[0]
            raise FitError(f"no verticalization onset within the horizon of {self.horizon_s / 3600:.2f} h "
                           f"(seed {self._seed(members, b)}, {self.param} = {math.exp(th[b]):.4g}): "
                           "the target is unreachable at these values, or raise the horizon")

    def _seed(self, members, b):
        members = np.arange(self.size) if members is None else np.asarray(members).reshape(-1)
        return self.seeds[int(members[b])]

    def _check(self, out, members, thetas):
        status = np.asarray(out.status).astype(np.int64)
        bad = np.argwhere(status & _FATAL)
        if len(bad):
            b, j = bad[0]
            cap = self.spec.phases[j][1]
            bits = Status(int(status[b, j]) & _FATAL)
            hint = (f"the colony outgrew {cap} cell slots: raise --capacity" if bits & Status.CELL_SLOTS
                    else "the run failed: reduce run.dt_s")
            raise FitError(f"seed {self.seeds[int(members[b])]} at {self.param} = {math.exp(float(thetas[b])):.4g}: "
                           f"{bits!r} in phase {j}; {hint}")
