"""Issue 16, part 1 (files): every command that reads a run file, given a missing, empty,
truncated, non-HDF5, other-program HDF5, damaged file or a directory, stops with one
line naming the file — no traceback.  (In process, on a run file written by
`biofilm_jax.io` directly: no simulation, no JAX compile.)"""

import os
import sys

import numpy as np
import pytest

from biofilm_jax.config import config_to_dict, load_config
from biofilm_jax.io import RunWriter

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "benchmarks"))
import stress  # noqa: E402


def _frame(m, k):
    rng = np.random.default_rng(k)
    n = np.c_[rng.normal(size=(m, 2)), np.zeros(m)]
    return {"r": np.c_[rng.normal(size=(m, 2)) * 3, np.full(m, 0.77)], "n": n / np.linalg.norm(n, axis=1)[:, None],
            "l": rng.uniform(1, 2.5, m), "alpha": np.full(m, 3e-4), "id": np.arange(m), "parent": np.arange(m) - 1,
            "t_birth": np.zeros(m)}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("files")
    good = str(d / "good.h5")
    with RunWriter(good, config_to_dict(load_config(stress.SMALL))) as w:
        for k in range(4):
            w.write_frame(60.0 * k, _frame(1 + k, k), 0, k)
    return str(d), stress.damaged_files(str(d), good)


@pytest.mark.parametrize("command", sorted(stress.FILE_COMMANDS))
@pytest.mark.parametrize("kind", ["missing", "empty", "truncated0.5", "text", "other_hdf5", "directory",
                                  "dataset_gone", "bytes_flipped", "truncated0.9"])
def test_every_command_on_every_bad_file_says_one_line(files, command, kind):
    d, paths = files
    path = paths[kind]
    rc, out, err = stress.cli([command, path] + [a.format(tmp=d) for a in stress.FILE_COMMANDS[command]])
    assert stress.classify(rc, out, err, names=[path]) == "clean", (rc, err)
    assert "Traceback" not in err


def test_a_run_file_with_half_a_frame_reads_its_complete_frames(tmp_path):
    """A writer cut short mid-frame (rows appended, index not; index partly appended):
    readers see the complete frames; appending again (resume) drops the half frame."""
    import h5py

    from biofilm_jax.io import RunFile

    path = str(tmp_path / "half.h5")
    with RunWriter(path, {"mode": "quasi3d"}) as w:
        for k in range(3):
            w.write_frame(10.0 * k, _frame(2, k), 0, k)
    with h5py.File(path, "a") as f:                      # what a kill mid-write leaves
        for name in ("r", "l"):
            ds = f["cells"][name]
            ds.resize(ds.shape[0] + 5, axis=0)
        f["frames/offset"].resize(4, axis=0)
        f["frames/offset"][3] = 6
    rf = RunFile(path)
    assert rf.n_frames == 3
    np.testing.assert_array_equal(rf.frame(-1)["r"], _frame(2, 2)["r"])
    with RunWriter(path, mode="a") as w:
        w.truncate(3, 20.0)
        w.write_frame(30.0, _frame(4, 3), 0, 3)
    rf = RunFile(path)
    assert rf.n_frames == 4 and rf.offsets[-1] == 6
    np.testing.assert_array_equal(rf.frame(-1)["l"], _frame(4, 3)["l"])
    with h5py.File(path, "r") as f:
        assert all(f["cells"][n].shape[0] == 10 for n in f["cells"])


def test_a_checkpoint_swap_cut_short_leaves_a_checkpoint(tmp_path):
    import h5py

    from biofilm_jax.io import RunFile

    path = str(tmp_path / "ck.h5")
    with RunWriter(path, {"mode": "quasi3d"}) as w:
        w.write_frame(0.0, _frame(1, 0), 0, 0)
        w.write_checkpoint({"r": np.ones((2, 3))}, {"frame": 1, "t": 0.0})
        w.write_checkpoint({"r": np.full((2, 3), 2.0)}, {"frame": 1, "t": 5.0})
    with h5py.File(path, "a") as f:                       # killed between delete and rename
        f.move("checkpoint", "checkpoint_new")
    arrays, attrs = RunFile(path).checkpoint()
    assert attrs["t"] == 5.0 and np.all(arrays["r"] == 2.0)
    with RunWriter(path, mode="a") as w:                  # the next checkpoint replaces it
        w.write_checkpoint({"r": np.full((2, 3), 3.0)}, {"frame": 1, "t": 9.0})
    with h5py.File(path, "r") as f:
        assert set(f) == {"frames", "cells", "events", "checkpoint"}
    assert RunFile(path).checkpoint()[1]["t"] == 9.0


def test_resume_of_a_file_whose_config_is_not_a_run_config(tmp_path):
    path = str(tmp_path / "odd.h5")
    with RunWriter(path, {"mode": "quasi3d"}) as w:
        w.write_frame(0.0, _frame(1, 0), 0, 0)
    rc, out, err = stress.cli(["resume", path])
    assert stress.classify(rc, out, err, names=[path]) == "clean", err
