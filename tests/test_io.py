"""HDF5 run files (biofilm_jax.io): round trips, truncation, flushing, and every bad file
raising one typed, one-line `RunFileError` that names the path.

(Runs through the simulator — resume, interrupted runs — are tested in tests/sim.)
"""

import os
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from biofilm_jax.errors import BiofilmError, RunFileError
from biofilm_jax.io import FORMAT, RunFile, RunWriter

CONFIG = {"mode": "quasi3d", "params": {"R": 0.8, "E0": 296.0}, "run": {"dt": 0.5}}


def _cells(m, seed, float_dtype="float64"):
    rng = np.random.default_rng(seed)
    n = rng.normal(size=(m, 3))
    f = np.dtype(float_dtype)
    return {"r": rng.normal(size=(m, 3)).astype(f), "n": (n / np.linalg.norm(n, axis=1, keepdims=True)).astype(f),
            "l": rng.uniform(0, 2, m).astype(f), "alpha": rng.uniform(3e-4, 4e-4, m).astype(f),
            "id": np.arange(m) + 10 * seed, "parent": np.arange(m) - 1, "t_birth": rng.uniform(0, 60, m).astype(f)}


def _events(k):
    """Division and removal events, one each at t = 100 k + 50 s."""
    t = 100.0 * k + 50.0
    return ({"t": [t], "mother": [k], "d1": [2 * k + 1], "d2": [2 * k + 2]},
            {"t": [t], "id": [7 + k], "r": [[k, 1.0, 2.0]], "n": [[0.0, 0.0, 1.0]], "l": [1.5]})


def _write(path, n_frames, float_dtype="float64", counts=(3, 0, 5, 2, 4, 1)):
    frames = [_cells(counts[k], k, float_dtype) for k in range(n_frames)]
    with RunWriter(path, CONFIG, float_dtype=float_dtype) as w:
        for k, c in enumerate(frames):
            w.write_events(*_events(k))
            w.write_frame(100.0 * k, c, n_removed=k, n_divisions=2 * k)
            w.flush()
    return frames


def _assert_one_line_error(excinfo, path, match):
    e = excinfo.value
    assert isinstance(e, RunFileError) and isinstance(e, ValueError) and isinstance(e, BiofilmError)
    msg = str(e)
    assert "\n" not in msg and msg.startswith(str(path)), msg
    assert match in msg, msg


# -- round trips ---------------------------------------------------------------------------
@pytest.mark.parametrize("float_dtype", ["float32", "float64"])
def test_frames_round_trip_with_dtypes(tmp_path, float_dtype):
    path = tmp_path / "run.h5"
    frames = _write(path, 4, float_dtype)
    rf = RunFile(path)
    assert rf.config == CONFIG
    assert rf.n_frames == 4
    np.testing.assert_array_equal(rf.times, [0.0, 100.0, 200.0, 300.0])
    np.testing.assert_array_equal(rf.counts, [3, 0, 5, 2])
    np.testing.assert_array_equal(rf.offsets, [0, 3, 3, 8])
    np.testing.assert_array_equal(rf.n_removed, [0, 1, 2, 3])
    np.testing.assert_array_equal(rf.n_divisions, [0, 2, 4, 6])
    for k, want in enumerate(frames):
        for got in (rf.frame(k), rf.frame(k - 4)):      # negative counts from the end
            assert got["t"] == 100.0 * k and got["n_removed"] == k and got["n_divisions"] == 2 * k
            for name, a in want.items():
                assert got[name].dtype == (np.int64 if name in ("id", "parent") else np.dtype(float_dtype))
                assert got[name].shape == a.shape
                np.testing.assert_array_equal(got[name], a)
    with pytest.raises(IndexError, match="out of range"):
        rf.frame(4)
    with pytest.raises(IndexError):
        rf.frame(-5)


def test_events_round_trip(tmp_path):
    path = tmp_path / "run.h5"
    _write(path, 3)
    ev = RunFile(path).events()
    assert set(ev) == {"divisions", "removals"}
    d, r = ev["divisions"], ev["removals"]
    np.testing.assert_array_equal(d["t"], [50.0, 150.0, 250.0])
    np.testing.assert_array_equal(d["mother"], [0, 1, 2])
    np.testing.assert_array_equal(d["d1"], [1, 3, 5])
    np.testing.assert_array_equal(d["d2"], [2, 4, 6])
    assert d["mother"].dtype == np.int64 and d["t"].dtype == np.float64
    np.testing.assert_array_equal(r["id"], [7, 8, 9])
    np.testing.assert_array_equal(r["r"], [[0, 1, 2], [1, 1, 2], [2, 1, 2]])
    assert r["r"].shape == (3, 3) and r["n"].shape == (3, 3) and r["l"].shape == (3,)


def test_checkpoint_round_trip_and_replace(tmp_path):
    path = tmp_path / "run.h5"
    arrays = {"r": np.arange(12.0).reshape(4, 3), "alive": np.array([True, False, True, True]),
              "key": np.array([0, 42], np.uint32), "t": np.float32(1.5)}
    with RunWriter(path, CONFIG) as w:
        w.write_checkpoint({"r": np.zeros((2, 3))}, {"frame": 0, "t": 0.0})
        w.write_checkpoint(arrays, {"frame": 3, "t": 12.5, "scheme": "euler"})  # replaces
    got, attrs = RunFile(path).checkpoint()
    assert set(got) == set(arrays)
    for k, a in arrays.items():
        assert np.asarray(got[k]).dtype == np.asarray(a).dtype
        np.testing.assert_array_equal(got[k], a)
    assert attrs == {"frame": 3, "t": 12.5, "scheme": "euler"}
    assert RunFile(path).has_checkpoint


# -- truncation and appending (resume) -------------------------------------------------------
def test_truncate_drops_later_frames_rows_and_events(tmp_path):
    path = tmp_path / "run.h5"
    frames = _write(path, 5)
    with RunWriter(path, mode="a") as w:
        w.truncate(3, 200.0)                     # keep frames 0, 1, 2 and events at t ≤ 200 s
    rf = RunFile(path)
    assert rf.config == CONFIG                   # mode "a" keeps the attributes
    assert rf.n_frames == 3
    with h5py.File(path, "r") as f:
        assert f["cells/l"].shape[0] == 3 + 0 + 5  # rows of the kept frames only
    ev = rf.events()
    np.testing.assert_array_equal(ev["divisions"]["t"], [50.0, 150.0])
    np.testing.assert_array_equal(ev["removals"]["id"], [7, 8])
    # appending after the truncation continues the layout
    extra = _cells(2, 9)
    with RunWriter(path, mode="a") as w:
        w.write_frame(300.0, extra, 3, 6)
    rf = RunFile(path)
    assert rf.n_frames == 4 and rf.offsets[-1] == 8
    np.testing.assert_array_equal(rf.frame(-1)["r"], extra["r"])
    np.testing.assert_array_equal(rf.frame(2)["r"], frames[2]["r"])


def test_truncate_to_more_frames_than_written_keeps_them(tmp_path):
    path = tmp_path / "run.h5"
    _write(path, 2)
    with RunWriter(path, mode="a") as w:
        w.truncate(5, 1e9)
    rf = RunFile(path)
    assert rf.n_frames == 2 and len(rf.events()["divisions"]["t"]) == 2


# -- flushing ---------------------------------------------------------------------------------
def test_second_reader_sees_every_flushed_frame(tmp_path):
    path = tmp_path / "run.h5"
    w = RunWriter(path, CONFIG)
    try:
        for k in range(3):
            w.write_frame(10.0 * k, _cells(2, k), 0, k)
            w.flush()
            rf = RunFile(path)                   # a second reader, while the writer is open
            assert rf.n_frames == k + 1
            np.testing.assert_array_equal(rf.frame(k)["r"], _cells(2, k)["r"])
    finally:
        w.close()


_WRITER = textwrap.dedent("""
    import os, sys
    import numpy as np
    sys.path.insert(0, {tests!r})
    from test_io import CONFIG, _cells
    from biofilm_jax.io import RunWriter
    w = RunWriter({path!r}, CONFIG)
    for k in range(3):
        w.write_frame(10.0 * k, _cells(2, k), 0, k)
        w.flush()
    print("flushed", flush=True)
    sys.stdin.readline()
    os._exit(0)                                  # a crash: no close, no clean-up
""")


def test_a_crashed_writer_leaves_every_flushed_frame(tmp_path):
    path = str(tmp_path / "run.h5")
    code = _WRITER.format(tests=os.path.dirname(__file__), path=path)
    p = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                         text=True)
    try:
        assert p.stdout.readline().strip() == "flushed"
        if os.environ.get("HDF5_USE_FILE_LOCKING", "").upper() != "FALSE":
            # the writer holds HDF5's lock: a typed error, not a BlockingIOError
            with pytest.raises(RunFileError) as ei:
                RunFile(path)
            _assert_one_line_error(ei, path, "locked by another process")
        p.stdin.write("\n")
        p.stdin.flush()
        assert p.wait(timeout=60) == 0
    finally:
        if p.poll() is None:
            p.kill()
    rf = RunFile(path)
    assert rf.n_frames == 3
    np.testing.assert_array_equal(rf.frame(2)["l"], _cells(2, 2)["l"])


# -- bad files ---------------------------------------------------------------------------------
def test_missing_file(tmp_path):
    path = tmp_path / "missing.h5"
    with pytest.raises(RunFileError) as ei:
        RunFile(path)
    _assert_one_line_error(ei, path, "no such run file")
    with pytest.raises(RunFileError) as ei:      # resuming a missing run creates nothing
        RunWriter(path, mode="a")
    _assert_one_line_error(ei, path, "no such run file")
    assert not path.exists()
    with pytest.raises(RunFileError) as ei:      # a directory is no run file either
        RunFile(tmp_path)
    _assert_one_line_error(ei, tmp_path, "no such run file")


def test_file_that_is_not_hdf5(tmp_path):
    path = tmp_path / "notes.h5"
    path.write_text("not an HDF5 file\n")
    for open_it in (RunFile, lambda p: RunWriter(p, mode="a")):
        with pytest.raises(RunFileError) as ei:
            open_it(path)
        _assert_one_line_error(ei, path, "not a readable run file (not an HDF5 file)")
    assert path.read_text() == "not an HDF5 file\n"


def test_hdf5_file_of_another_program(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("x", data=np.arange(3))
        f.attrs["format"] = "someone-else/2"
    for open_it in (RunFile, lambda p: RunWriter(p, mode="a")):
        with pytest.raises(RunFileError) as ei:
            open_it(path)
        _assert_one_line_error(ei, path, "not a biofilm_jax run file")
        assert "someone-else/2" in str(ei.value)
    with h5py.File(path, "a") as f:              # the writer closed it again: not held open
        assert list(f) == ["x"]
        del f.attrs["format"]
    with pytest.raises(RunFileError, match="not a biofilm_jax run file"):
        RunFile(path)


def test_damaged_run_file(tmp_path):
    path = tmp_path / "damaged.h5"
    _write(path, 2)
    with h5py.File(path, "a") as f:
        del f["frames/count"]
    with pytest.raises(RunFileError) as ei:
        RunFile(path)
    _assert_one_line_error(ei, path, "not a readable run file (no 'count')")
    _write(path, 2)
    with h5py.File(path, "a") as f:
        f.attrs["config"] = "{not json"
    with pytest.raises(RunFileError) as ei:
        RunFile(path)
    _assert_one_line_error(ei, path, "config attribute is not JSON")


def test_run_file_without_frames(tmp_path):
    path = tmp_path / "empty.h5"
    RunWriter(path, CONFIG).close()
    rf = RunFile(path)                           # opens: a run may not have written one yet
    assert rf.n_frames == 0 and rf.config == CONFIG
    for k in (0, -1):
        with pytest.raises(RunFileError) as ei:
            rf.frame(k)
        _assert_one_line_error(ei, path, "has no frames")
    assert rf.events()["divisions"]["t"].shape == (0,)


def test_run_file_without_checkpoint(tmp_path):
    path = tmp_path / "run.h5"
    _write(path, 1)
    rf = RunFile(path)
    assert not rf.has_checkpoint
    with pytest.raises(RunFileError) as ei:
        rf.checkpoint()
    _assert_one_line_error(ei, path, "has no checkpoint to resume from")


def test_run_file_deleted_after_opening(tmp_path):
    path = tmp_path / "run.h5"
    _write(path, 1)
    rf = RunFile(path)
    path.unlink()
    for read in (lambda: rf.frame(0), rf.events, rf.checkpoint):
        with pytest.raises(RunFileError) as ei:
            read()
        _assert_one_line_error(ei, path, "no such run file")


def test_cannot_create_run_file(tmp_path):
    path = tmp_path / "no" / "such" / "dir" / "run.h5"
    with pytest.raises(RunFileError) as ei:
        RunWriter(path, CONFIG)
    _assert_one_line_error(ei, path, "cannot create the run file")


def test_format_attribute(tmp_path):
    path = tmp_path / "run.h5"
    RunWriter(path, CONFIG).close()
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == FORMAT
