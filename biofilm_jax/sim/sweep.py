"""Host driver of a sweep: members from a grid of parameters × seeds, run as one batch.

`sweep_members` expands a base config, a grid of ``params.*`` values and a set of seeds
into `Member` s (one config each); `simulate_batch` runs them as one `batch.Batch` in
chunks of one frame interval, writing every member's frames, events and checkpoints to
its own, normal run file (``DIR/<name>.h5``: `analyze`, `render` and `resume` read it)
and a manifest ``DIR/sweep.json`` (the members, their files and states).  Run again on
the same directory, an interrupted sweep resumes from the members' checkpoints; members
left at different frames (a kill between two members' writes) catch up first, alone.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import time

import numpy as np

from ..errors import ConfigError, RunFileError
from . import checkpoint
from .batch import Batch
from .run import RunResult, new_writer, summarize_cells, write_chunk

__all__ = ["Member", "sweep_members", "parse_grid", "simulate_batch", "BatchResult", "MANIFEST"]

#: The manifest of a sweep directory.
MANIFEST = "sweep.json"


@dataclasses.dataclass
class Member:
    """One member of a sweep: a name, its swept values, seed, overrides and config."""

    name: str
    values: dict      # swept key (e.g. "params.l0_um") → value
    seed: int
    overrides: list   # the ``--set`` strings that make its config from the base
    cfg: object       # `config.ModelConfig`


def parse_grid(items) -> dict:
    """``["params.l0_um=0.5,1,2", ...]`` → {"params.l0_um": [0.5, 1.0, 2.0], ...}.

    Raises `ConfigError` naming the item: no ``=``, a key outside [params], a repeated
    key, an empty or non-numeric value."""
    grid = {}
    for item in items or ():
        key, sep, rhs = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--grid {item!r}: expected params.KEY=V1,V2,..., e.g. params.l0_um=0.5,1,2")
        if not key.startswith("params.") or key == "params.":
            raise ConfigError(f"--grid {key}: only [params] keys can be swept (a batch shares its run settings; "
                              "use --seeds for seeds)")
        if key in grid:
            raise ConfigError(f"--grid {key}: given twice")
        try:
            values = [float(v) for v in rhs.split(",")]
        except ValueError:
            raise ConfigError(f"--grid {key}={rhs}: values must be numbers separated by commas") from None
        grid[key] = values
    return grid


def _label(key: str, value) -> str:
    return f"{key.split('.', 1)[1]}={value:g}"


def sweep_members(config, grid: dict, seeds, base_overrides=()) -> list:
    """The members of a sweep: every combination of the grid's values × every seed.

    Args:
      config: path of the base TOML config (None: the seed's defaults).
      grid: {"params.KEY": [values]} (`parse_grid`); {} sweeps seeds only.
      seeds: a count K (seeds 0…K−1) or a list of seeds.
      base_overrides: ``section.key=value`` strings applied to every member first.
    Raises `ConfigError` naming the member's key and value if a config is invalid.
    """
    from ..config import load_config

    seeds = list(range(int(seeds))) if np.isscalar(seeds) else [int(s) for s in seeds]
    if not seeds:
        raise ConfigError("--seeds: at least one seed")
    keys = list(grid)
    members = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        for seed in seeds:
            overrides = list(base_overrides) + [f"{k}={v!r}" for k, v in zip(keys, combo)] + [f"run.seed={seed}"]
            try:
                cfg = load_config(config, overrides)
            except ConfigError as e:
                given = ", ".join(f"{k}={v:g}" for k, v in zip(keys, combo))
                raise ConfigError(f"--grid {given}: {e}") from None
            name = "_".join([_label(k, v) for k, v in zip(keys, combo)] + [f"seed={seed}"])
            members.append(Member(name=name, values=dict(zip(keys, combo)), seed=seed, overrides=overrides, cfg=cfg))
    return members


@dataclasses.dataclass
class BatchResult:
    """What a batch returns: one `run.RunResult` per member (None for a failed one), the
    failures (name → message), the member files and the wall time (s)."""

    members: list
    results: list
    failures: dict
    paths: list
    wall_time: float


class _Files:
    """The run files and the manifest of a sweep directory (None: keep nothing)."""

    def __init__(self, out, members, batch: Batch):
        import jax

        self.out, self.members, self.batch = out, members, batch
        self.paths = [os.path.join(out, f"{m.name}.h5") for m in members] if out else [None] * len(members)
        self.writers = [None] * len(members)
        self.writing = bool(out) and jax.process_index() == 0  # several hosts: the first one writes

    def manifest(self, state: list):
        if not self.writing:
            return
        doc = {"members": [{"name": m.name, "file": os.path.basename(p), "values": m.values, "seed": m.seed,
                            "overrides": m.overrides, "state": s} for m, p, s in zip(self.members, self.paths, state)]}
        tmp = os.path.join(self.out, MANIFEST + ".tmp")
        with open(tmp, "w") as f:
            json.dump(doc, f, indent=1)
        os.replace(tmp, os.path.join(self.out, MANIFEST))

    def resumable(self) -> bool:
        """True when the directory holds a manifest of the same members (else: a new sweep);
        a manifest of other members is an error (the files are not overwritten)."""
        path = os.path.join(self.out, MANIFEST) if self.out else None
        if not path or not os.path.exists(path):
            return False
        try:
            with open(path) as f:
                old = [(m["name"], m["overrides"]) for m in json.load(f)["members"]]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise RunFileError(f"{path}: not a sweep manifest ({e}); use another --out") from None
        if old != [(m.name, m.overrides) for m in self.members]:
            raise RunFileError(f"{self.out} holds another sweep ({len(old)} members); use another --out")
        from ..io import RunFile

        try:  # killed before every member wrote a checkpoint: nothing to resume, start afresh
            for p in self.paths:
                RunFile(p).checkpoint()
        except RunFileError:
            return False
        return True

    def start(self, carries):
        if not self.writing:
            return
        os.makedirs(self.out, exist_ok=True)
        for k, (m, c) in enumerate(zip(self.members, carries)):
            self.writers[k] = new_writer(self.paths[k], m.cfg, c)

    def restore(self):
        """(carries, frames done) of every member from its file's last checkpoint."""
        from ..io import RunFile, RunWriter

        cps, frames = [], []
        for k, path in enumerate(self.paths):
            arrays, attrs = RunFile(path).checkpoint()
            if self.writing:
                self.writers[k] = w = RunWriter(path, mode="a")
                w.truncate(int(attrs["frame"]), float(attrs["t"]))
            cps.append((arrays, attrs))
            frames.append(int(attrs["frame"]) - 1)
        return self.batch.restore(cps), frames

    def write(self, k, carry, cells, final: bool, frames_done: int):
        if self.writers[k]:
            every = self.batch.cfg.run.checkpoint_every
            write_chunk(self.writers[k], carry, cells, self.batch, final or frames_done % every == 0)

    def close(self, k=None):
        for j in range(len(self.writers)) if k is None else [k]:
            if self.writers[j]:
                self.writers[j].close()
                self.writers[j] = None


def simulate_batch(members: list, out=None, *, progress=True, stop_after_frames=None,
                   vector_width: int | None = None) -> BatchResult:
    """Run the members of a sweep (`sweep_members`) as one batch.

    Args:
      members: `Member` s, or plain `config.ModelConfig` s (named ``member k``); they may
        differ only in [params] and ``run.seed``.
      out: a directory for the members' run files and the manifest (None: in memory).
        If it holds this sweep's manifest, the sweep resumes from the members' checkpoints.
      progress: a tqdm bar (simulated time, members done/failed, cells alive).
      stop_after_frames: stop after this many chunks (tests, interruption).
      vector_width: members vmapped together on a device (`batch.default_vector_width`:
        1 on a CPU, all on an accelerator); the results agree to round-off.
    Returns:
      `BatchResult`.  A member that fails (NaN, step too large) is reported in
      ``failures`` (its file holds every frame before); the others run to the end.
    """
    wall0 = time.perf_counter()
    members = [m if isinstance(m, Member) else Member(f"member {k}", {}, m.run.seed, [], m)
               for k, m in enumerate(members)]
    batch = Batch([m.cfg for m in members], [m.name for m in members], vector_width)
    files = _Files(out, members, batch)
    if files.resumable():
        carries, frames = files.restore()
    else:
        carries, frames = batch.founders(), [0] * batch.size
        files.start(carries)
    bar = _Bar(batch, progress and files.writing or (progress and not out), min(frames))
    xy = {k: checkpoint.cells_dict(c.cells)["r"][:, :2] for k, c in enumerate(carries)}
    states = None
    try:
        chunks = 0
        while stop_after_frames is None or chunks < stop_after_frames:
            live = [k for k in range(batch.size) if k not in batch.failed and frames[k] < batch.n_frames]
            if not live:
                break
            first = min(frames[k] for k in live)
            active = [k for k in live if frames[k] == first]
            carries = batch.advance(carries, batch.steps_left(carries[active[0]]), active)
            done = {}
            for k in active:
                if k in batch.failed:
                    files.close(k)
                    continue
                frames[k] += 1
                done[k] = checkpoint.cells_dict(carries[k].cells)
                xy[k] = done[k]["r"][:, :2]
            if batch.outgrown(xy):
                batch.regrid(carries)  # before the checkpoints: they hold the grid the next chunk runs on
            for k, cells in done.items():
                files.write(k, carries[k], cells, frames[k] == batch.n_frames, frames[k])
            if _states(batch, frames) != states:  # (the frames themselves are in the files)
                states = _states(batch, frames)
                files.manifest(states)
            bar.show(frames, sum(len(v) for k, v in xy.items() if k not in batch.failed))
            chunks += 1
    finally:
        bar.close()
        files.close()
    return _batch_result(members, batch, carries, files, wall0)


def _states(batch: Batch, frames: list) -> list:
    return [f"failed: {batch.failed[k].error}" if k in batch.failed else
            "done" if frames[k] >= batch.n_frames else "running" for k in range(batch.size)]


def _batch_result(members, batch, carries, files, wall0) -> BatchResult:
    results = []
    R = [float(m.cfg.params.R) for m in members]
    for k, c in enumerate(carries):
        if k in batch.failed:
            results.append(None)
            continue
        cells = checkpoint.cells_dict(c.cells)
        s = summarize_cells(cells, R[k])
        s.update(t=float(c.t), n_removed=int(c.n_removed), n_divisions=int(c.n_divisions),
                 capacity=int(c.cells.capacity))
        results.append(RunResult(path=files.paths[k], t=float(c.t), cells=cells, summary=s, wall_time=0.0))
    wall = time.perf_counter() - wall0
    failures = {batch.names[k]: str(f.error) for k, f in batch.failed.items()}
    return BatchResult(members=members, results=results, failures=failures, paths=files.paths, wall_time=wall)


class _Bar:
    """The tqdm bar of a batch: simulated hours, members done and failed, cells alive."""

    def __init__(self, batch: Batch, enabled: bool, frames0: int):
        from tqdm.auto import tqdm

        self.batch, self.wall0 = batch, time.perf_counter()
        total = batch.cfg.run.t_end / 3600
        self.bar = tqdm(total=round(total, 4), unit="h", disable=not enabled, desc=f"sweep of {batch.size}",
                        bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} h sim [{elapsed}<{remaining}{postfix}]")
        self.bar.update(round(frames0 * batch.frame_dt / 3600, 4))

    def show(self, frames, cells: int):
        b = self.batch
        done = sum(f >= b.n_frames for f in frames)
        self.bar.set_postfix_str(f"{done}/{b.size} done, {len(b.failed)} failed, {cells} cells")
        t = min([f for k, f in enumerate(frames) if k not in b.failed] or [b.n_frames]) * b.frame_dt / 3600
        self.bar.update(min(self.bar.total, round(t, 4)) - self.bar.n)

    def close(self):
        self.bar.close()
