"""HDF5 run files (host side: numpy + h5py, no JAX).

Layout of one run file::

    /                 attrs: format, version, config (JSON of the resolved config,
                      μm–pN–s), source, created
    /frames/t         (F,)   frame times, s
    /frames/offset    (F,)   first row of each frame in /cells/*
    /frames/count     (F,)   cells in the frame (the live cells)
    /frames/n_removed (F,)   cells removed so far (quasi-3D)
    /frames/n_divisions (F,) divisions so far
    /cells/r (M, 3), n (M, 3), l (M,), alpha (M,), id (M,), parent (M,), t_birth (M,)
                      rows of all frames, concatenated (frame k is rows
                      offset[k] : offset[k] + count[k])
    /events/divisions/{t, mother, d1, d2}     every division, in order
    /events/removals/{t, id, r, n, l}         every removal (quasi-3D)
    /checkpoint/...   the full simulator state at the last checkpoint

All datasets are chunked and resizable; the file is flushed after every frame,
so an interrupted run (Ctrl-C, kill) leaves a readable file holding every frame
up to the last flush.

Every failure to open or read a run file — missing, not HDF5, locked by the
process still writing it, an HDF5 file of another program, a dataset missing,
no frames, no checkpoint — raises `biofilm_jax.errors.RunFileError` (a
ValueError) with one line that starts with the path and says what is wrong.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import time

import h5py
import numpy as np

from .errors import RunFileError

__all__ = ["RunWriter", "RunFile", "FORMAT"]

FORMAT = "biofilm_jax.run/1"

_CELL_FIELDS = {"r": (3,), "n": (3,), "l": (), "alpha": (), "id": (), "parent": (), "t_birth": ()}
_INT_FIELDS = {"id", "parent", "mother", "d1", "d2", "count", "offset", "n_removed", "n_divisions"}


def _open_error(path: str, e: OSError, creating: bool) -> RunFileError:
    """The one-line `RunFileError` for h5py's failure to open (or create) ``path``."""
    if isinstance(e, FileNotFoundError) and not creating:
        return RunFileError(f"{path}: no such run file")
    msg = str(e).splitlines()[0] if str(e) else type(e).__name__
    if isinstance(e, BlockingIOError):
        why = "locked by another process, perhaps the run still writing it"
    elif "file signature not found" in msg:
        why = "not an HDF5 file"
    else:  # h5py's message, e.g. "[Errno 13] Unable to ... (... error message = 'Permission denied' ...)"
        m = re.search(r"error message = '([^']*)'", msg)
        why = m.group(1) if m else re.sub(r"^(\[Errno \d+\] )?Unable to synchronously (open|create) file ",
                                          "", msg)
    return RunFileError(f"{path}: cannot create the run file ({why})" if creating
                        else f"{path}: not a readable run file ({why})")


def _open_h5(path: str, mode: str) -> h5py.File:
    """h5py.File(path, mode); a failure to open it is a `RunFileError` naming the path.

    Modes "r" and "a" need an existing file ("a" must not create one: resuming a
    missing run is an error, not a new empty file); "w" creates or overwrites."""
    if mode in ("r", "a") and not os.path.isfile(path):
        raise RunFileError(f"{path}: no such run file")
    try:
        return h5py.File(path, mode)
    except OSError as e:
        raise _open_error(path, e, creating=mode == "w") from None


def _check_format(f: h5py.File, path: str) -> None:
    """`RunFileError` unless ``f`` is a biofilm_jax run file of this format."""
    fmt = f.attrs.get("format")
    if fmt != FORMAT:
        what = "no format attribute" if fmt is None else f"format {fmt!r}"
        raise RunFileError(f"{path}: not a biofilm_jax run file ({what}, expected {FORMAT!r})")


@contextlib.contextmanager
def _reading(path: str):
    """The run file open for reading; a group, dataset or attribute missing inside the
    block is a `RunFileError` naming it (a damaged file, or one written by something else)."""
    with _open_h5(path, "r") as f:
        try:
            yield f
        except KeyError as e:
            names = re.findall(r"'([^']+)'", str(e))
            what = f"no {names[-1]!r}" if names else str(e)
            raise RunFileError(f"{path}: not a readable run file ({what})") from None


def _resizable(group, name, shape_tail, dtype, chunk=4096):
    return group.create_dataset(name, shape=(0,) + shape_tail, maxshape=(None,) + shape_tail,
                                dtype=dtype, chunks=(chunk,) + shape_tail)


def _append(ds, values):
    values = np.asarray(values)
    n0 = ds.shape[0]
    ds.resize(n0 + len(values), axis=0)
    if len(values):
        ds[n0:] = values


class RunWriter:
    """Append frames, events and checkpoints to a run file.

    Args:
      path: file name; created (mode "w") or continued (mode "a", for resume).
      config: resolved config as a JSON-able dict (written as an attribute).
      float_dtype: dtype of the stored floats (the run's dtype).
    """

    def __init__(self, path, config: dict | None = None, mode: str = "w", float_dtype="float64"):
        self.path = str(path)
        self.f = _open_h5(self.path, mode)
        if mode == "w":
            self.f.attrs["format"] = FORMAT
            self.f.attrs["config"] = json.dumps(config or {})
            self.f.attrs["created"] = time.strftime("%Y-%m-%d %H:%M:%S")
            fr = self.f.create_group("frames")
            for name, dt in (("t", "f8"), ("offset", "i8"), ("count", "i8"),
                             ("n_removed", "i8"), ("n_divisions", "i8")):
                _resizable(fr, name, (), dt, chunk=256)
            cells = self.f.create_group("cells")
            for name, tail in _CELL_FIELDS.items():
                _resizable(cells, name, tail, "i8" if name in _INT_FIELDS else float_dtype)
            ev = self.f.create_group("events")
            d = ev.create_group("divisions")
            for name in ("t", "mother", "d1", "d2"):
                _resizable(d, name, (), "i8" if name in _INT_FIELDS else "f8", chunk=1024)
            rm = ev.create_group("removals")
            for name, tail in (("t", ()), ("id", ()), ("r", (3,)), ("n", (3,)), ("l", ())):
                _resizable(rm, name, tail, "i8" if name in _INT_FIELDS else "f8", chunk=1024)
        else:
            try:
                _check_format(self.f, self.path)
            except RunFileError:
                self.f.close()
                raise

    # -- appending ---------------------------------------------------------
    def write_frame(self, t, cells: dict, n_removed: int, n_divisions: int):
        """Append one frame; ``cells`` maps the /cells field names to arrays of live cells."""
        fr, c = self.f["frames"], self.f["cells"]
        count = len(cells["l"])
        _append(fr["t"], [t])
        _append(fr["offset"], [c["l"].shape[0]])
        _append(fr["count"], [count])
        _append(fr["n_removed"], [n_removed])
        _append(fr["n_divisions"], [n_divisions])
        for name in _CELL_FIELDS:
            _append(c[name], cells[name])

    def write_events(self, divisions: dict, removals: dict):
        """Append division and removal events (dicts of equal-length arrays)."""
        for group, data in (("divisions", divisions), ("removals", removals)):
            g = self.f["events"][group]
            for name, values in data.items():
                _append(g[name], values)

    def write_checkpoint(self, arrays: dict, attrs: dict):
        """Replace the checkpoint with these arrays and scalar attributes."""
        if "checkpoint" in self.f:
            del self.f["checkpoint"]
        g = self.f.create_group("checkpoint")
        for name, a in arrays.items():
            g.create_dataset(name, data=np.asarray(a))
        for k, v in attrs.items():
            g.attrs[k] = v

    def truncate(self, n_frames: int, t: float):
        """Drop frames beyond the first n_frames and events after time t (resume)."""
        fr, c = self.f["frames"], self.f["cells"]
        if fr["t"].shape[0] > n_frames:
            rows = int(fr["offset"][n_frames])
            for name in fr:
                fr[name].resize(n_frames, axis=0)
            for name in c:
                c[name].resize(rows, axis=0)
        for group in ("divisions", "removals"):
            g = self.f["events"][group]
            keep = int(np.sum(g["t"][:] <= t + 1e-9))
            for name in g:
                g[name].resize(keep, axis=0)

    def flush(self):
        self.f.flush()

    def close(self):
        if self.f:
            self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class RunFile:
    """Read a run file: ``RunFile(path).frame(k)`` → dict of arrays of frame k.

    Opening reads the config and the frame index; a file that cannot be read
    as a run file raises `RunFileError` (see the module docstring).  A run file
    with no frames opens (``n_frames == 0``); asking it for a frame raises.
    """

    def __init__(self, path):
        self.path = str(path)
        with _reading(self.path) as f:
            _check_format(f, self.path)
            try:
                self.config = json.loads(f.attrs["config"])
            except (TypeError, ValueError):
                raise RunFileError(f"{self.path}: not a readable run file (its config "
                                   "attribute is not JSON)") from None
            self.times = f["frames/t"][:]
            self.offsets = f["frames/offset"][:]
            self.counts = f["frames/count"][:]
            self.n_removed = f["frames/n_removed"][:]
            self.n_divisions = f["frames/n_divisions"][:]
            self.has_checkpoint = "checkpoint" in f

    @property
    def n_frames(self) -> int:
        return len(self.times)

    def frame(self, k: int) -> dict:
        """Frame k (negative counts from the end): t (s) and the live cells' fields.

        `RunFileError` when the file has no frames, IndexError for k out of range.
        """
        if self.n_frames == 0:
            raise RunFileError(f"{self.path}: has no frames")
        if not -self.n_frames <= k < self.n_frames:
            raise IndexError(f"frame {k} out of range: {self.path} has {self.n_frames} frames")
        k %= self.n_frames
        a, b = int(self.offsets[k]), int(self.offsets[k] + self.counts[k])
        with _reading(self.path) as f:
            out = {name: f["cells"][name][a:b] for name in _CELL_FIELDS}
        out["t"] = float(self.times[k])
        out["n_removed"] = int(self.n_removed[k])
        out["n_divisions"] = int(self.n_divisions[k])
        return out

    def events(self) -> dict:
        """{"divisions": {...}, "removals": {...}} arrays of every event."""
        with _reading(self.path) as f:
            return {g: {name: f["events"][g][name][:] for name in f["events"][g]}
                    for g in ("divisions", "removals")}

    def checkpoint(self) -> tuple[dict, dict]:
        """(arrays, attrs) of the last checkpoint."""
        with _reading(self.path) as f:
            if "checkpoint" not in f:
                raise RunFileError(f"{self.path}: has no checkpoint to resume from")
            g = f["checkpoint"]
            return {k: g[k][()] for k in g}, dict(g.attrs)
