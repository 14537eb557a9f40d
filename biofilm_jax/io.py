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
import fcntl
import json
import os
import re
import shutil
import tempfile
import time

import h5py
import numpy as np

from .errors import RunFileError

__all__ = ["RunWriter", "RunFile", "FORMAT", "live_snapshot"]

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
        if mode == "r" and os.path.realpath(path) in _WRITING:  # our own writer holds the lock
            return h5py.File(path, mode, locking=False)
        return h5py.File(path, mode)
    except OSError as e:
        raise _open_error(path, e, creating=mode == "w") from None


#: Real paths of the run files this process is writing (their lock is ours: a reader in
#: the same process opens them without locking, as HDF5 itself would let it).
_WRITING: set = set()


def _lock_for_writing(path: str, create: bool) -> int:
    """A file descriptor of ``path`` holding an exclusive ``flock`` (the lock HDF5 takes),
    taken *before* HDF5 opens the file: a second writer — or a run started on the file of
    a run still going — is refused with a `RunFileError` instead of HDF5 truncating the
    file and only then failing to lock it (which destroyed the first run's file)."""
    try:
        fd = os.open(path, os.O_RDWR | (os.O_CREAT if create else 0), 0o644)
    except OSError as e:
        raise RunFileError(f"{path}: cannot {'create' if create else 'open'} the run file "
                           f"({e.strerror or type(e).__name__})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise RunFileError(f"{path}: locked by another process (a run still writing it, or a reader); "
                           "refusing to write it too") from None
    except OSError:  # a file system without flock (some network mounts): as HDF5 would, go on
        pass
    return fd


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
        except OSError as e:  # HDF5 found damage reading it (a bad signature, a checksum)
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            msg = re.sub(r"^(\[Errno \d+\] )?(Can't|Unable to) (synchronously )?", "", msg)
            raise RunFileError(f"{path}: damaged run file ({msg})") from None


_FRAME_INDEX = ("t", "offset", "count", "n_removed", "n_divisions")
_NEW_CHECKPOINT = "checkpoint_new"


def _complete_rows(cells) -> int:
    """Rows of /cells that every field holds (a write cut short may leave more in some)."""
    return min(cells[name].shape[0] for name in _CELL_FIELDS)


def _frame_index(f) -> dict:
    """The frame index of an open run file, cut to its complete frames: as many as every
    index dataset holds, and only those whose rows are all stored (a writer killed
    mid-frame leaves a longer /cells or a partial index: those are dropped)."""
    fr = f["frames"]
    n = min(fr[name].shape[0] for name in _FRAME_INDEX)
    index = {name: fr[name][:n] for name in _FRAME_INDEX}
    end = index["offset"] + index["count"]
    ok = (end <= _complete_rows(f["cells"])) & (index["offset"] >= 0) & (index["count"] >= 0)
    n = int(np.argmin(ok)) if not ok.all() else n
    return {name: a[:n] for name, a in index.items()}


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
        self.f, self._lock = None, None
        if mode in ("r", "a") and not os.path.isfile(self.path):
            raise RunFileError(f"{self.path}: no such run file")
        self._lock = _lock_for_writing(self.path, create=mode == "w")
        try:
            self.f = h5py.File(self.path, mode, locking=False)  # the lock is ours (above)
        except OSError as e:
            os.close(self._lock)
            raise _open_error(self.path, e, creating=mode == "w") from None
        self._real = os.path.realpath(self.path)
        _WRITING.add(self._real)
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
            self.f.flush()  # the config on disk at once: a kill before frame 0 leaves a file resume can restart
        else:
            try:
                _check_format(self.f, self.path)
            except RunFileError:
                self.close()
                raise

    # -- appending ---------------------------------------------------------
    def write_frame(self, t, cells: dict, n_removed: int, n_divisions: int):
        """Append one frame; ``cells`` maps the /cells field names to arrays of live cells.

        The rows go first and the index last (``t`` the very last), so that a write cut
        short (a kill, a full disk) leaves at most rows no frame points to."""
        fr, c = self.f["frames"], self.f["cells"]
        count = len(cells["l"])
        n = min(fr[name].shape[0] for name in _FRAME_INDEX)
        offset = int(fr["offset"][n - 1] + fr["count"][n - 1]) if n else 0
        for name in _CELL_FIELDS:
            c[name].resize(offset, axis=0)
            _append(c[name], cells[name])
        for name, value in (("offset", offset), ("count", count), ("n_removed", n_removed),
                            ("n_divisions", n_divisions), ("t", t)):
            fr[name].resize(n, axis=0)
            _append(fr[name], [value])

    def write_events(self, divisions: dict, removals: dict):
        """Append division and removal events (dicts of equal-length arrays)."""
        for group, data in (("divisions", divisions), ("removals", removals)):
            g = self.f["events"][group]
            for name, values in data.items():
                _append(g[name], values)

    def write_checkpoint(self, arrays: dict, attrs: dict):
        """Replace the checkpoint with these arrays and scalar attributes.

        The new one is written beside the old one (``checkpoint_new``) and only then
        takes its name, so a write cut short leaves one complete checkpoint
        (`RunFile.checkpoint` reads ``checkpoint_new`` when ``checkpoint`` is gone)."""
        if _NEW_CHECKPOINT in self.f:
            if "checkpoint" not in self.f:  # a swap cut short: the new one is the complete one
                self.f.move(_NEW_CHECKPOINT, "checkpoint")
            else:
                del self.f[_NEW_CHECKPOINT]
        g = self.f.create_group(_NEW_CHECKPOINT)
        for name, a in arrays.items():
            g.create_dataset(name, data=np.asarray(a))
        for k, v in attrs.items():
            g.attrs[k] = v
        if "checkpoint" in self.f:
            del self.f["checkpoint"]
        self.f.move(_NEW_CHECKPOINT, "checkpoint")

    def truncate(self, n_frames: int, t: float):
        """Drop frames beyond the first n_frames, rows no kept frame points to, and events
        after time t (resume; also what a write cut short left half done)."""
        fr, c = self.f["frames"], self.f["cells"]
        n = min([n_frames] + [fr[name].shape[0] for name in _FRAME_INDEX])
        rows = int(fr["offset"][n - 1] + fr["count"][n - 1]) if n else 0
        if rows > min(c[name].shape[0] for name in _CELL_FIELDS):
            raise RunFileError(f"{self.path}: damaged run file (frame {n - 1} points past the stored cells)")
        for name in _FRAME_INDEX:
            fr[name].resize(n, axis=0)
        for name in _CELL_FIELDS:
            c[name].resize(rows, axis=0)
        for group in ("divisions", "removals"):
            g = self.f["events"][group]
            length = min(g[name].shape[0] for name in g)
            keep = int(np.sum(g["t"][:length] <= t + 1e-9))
            for name in g:
                g[name].resize(keep, axis=0)

    def flush(self):
        self.f.flush()

    #: Bytes kept free beyond twice a write's own size (HDF5's metadata, the final flush).
    SPACE_MARGIN = 256 * 1024

    def ensure_space(self, nbytes: int, t: float) -> None:
        """`RunFileError` unless the disk (and the process's file-size limit) leave room for
        a write of about ``nbytes``: checked before HDF5 writes anything, because HDF5 left
        with a failed write cannot even close its file cleanly (one crashed at exit)."""
        need = 2 * int(nbytes) + self.SPACE_MARGIN
        try:
            st = os.statvfs(self.path)
            free = st.f_bavail * st.f_frsize
            size = os.fstat(self._lock).st_size if self._lock is not None else os.path.getsize(self.path)
        except OSError:
            return
        import resource

        soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
        room = min(free, soft - size if soft != resource.RLIM_INFINITY else free)
        if room < need:
            what = "the disk has" if room == free else "the file-size limit leaves"
            raise RunFileError(f"{self.path}: no room to write the frame at t = {t:g} ({what} {max(room, 0)} bytes, "
                               f"{need} needed); the file holds every frame before it")

    def close(self):
        """Close the file (a failure to flush it — a full disk — is an OSError) and drop
        the lock."""
        try:
            if self.f:
                f, self.f = self.f, None
                f.close()
        finally:
            if self._lock is not None:
                _WRITING.discard(getattr(self, "_real", None))
                os.close(self._lock)
                self._lock = None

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
            index = _frame_index(f)
            self.times, self.offsets, self.counts = index["t"], index["offset"], index["count"]
            self.n_removed, self.n_divisions = index["n_removed"], index["n_divisions"]
            self.has_checkpoint = "checkpoint" in f or _NEW_CHECKPOINT in f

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
            out = {}
            for g in ("divisions", "removals"):
                n = min(f["events"][g][name].shape[0] for name in f["events"][g])  # complete rows
                out[g] = {name: f["events"][g][name][:n] for name in f["events"][g]}
            return out

    def checkpoint(self) -> tuple[dict, dict]:
        """(arrays, attrs) of the last checkpoint."""
        with _reading(self.path) as f:
            name = "checkpoint" if "checkpoint" in f else _NEW_CHECKPOINT  # a swap cut short
            if name not in f:
                raise RunFileError(f"{self.path}: has no checkpoint to resume from")
            g = f[name]
            return {k: g[k][()] for k in g}, dict(g.attrs)


def _locked(path: str) -> bool:
    """True when another process holds the run file's write lock (a run writing it)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        return False
    except BlockingIOError:
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


@contextlib.contextmanager
def live_snapshot(path, tries: int = 20):
    """``path`` itself, or — while a run is still writing it (its lock is held) — the path
    of a private copy holding every frame complete when it was taken.

    The copy is taken between two of the writer's flushes: one that does not open as a
    run file, or whose last frame cannot be read, is taken again (up to ``tries`` times,
    0.1 s apart).  The copy is removed when the block ends.
    """
    path = str(path)
    if not _locked(path):
        yield path
        return
    tmpdir = tempfile.mkdtemp(prefix="biofilm_jax_live_")
    try:
        copy = os.path.join(tmpdir, os.path.basename(path))
        for attempt in range(tries):
            shutil.copyfile(path, copy)
            try:
                rf = RunFile(copy)
                if rf.n_frames:
                    rf.frame(-1)
                break
            except (RunFileError, OSError, ValueError):
                if attempt == tries - 1:
                    raise RunFileError(f"{path}: a run is writing it and no copy of it taken "
                                       "between two of its writes could be read; try again") from None
                time.sleep(0.1)
        yield copy
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
