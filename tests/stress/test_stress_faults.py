"""Issue 16, part 3: a second writer, Ctrl-C during a write, a full disk, a reader of a
run still being written — and (slow) runs killed at random moments, then resumed.

The fast tests drive `biofilm_jax.io` and `sim.run.one_write` directly (no compile); the
slow ones run ``biofilm-jax run`` itself (benchmarks/stress.py runs 50 such kills)."""

import os
import random
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from biofilm_jax.errors import RunFileError
from biofilm_jax.io import RunFile, RunWriter, live_snapshot

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "benchmarks"))
import stress  # noqa: E402

HERE = os.path.dirname(__file__)
_CELLS = "import numpy as np\ncells = lambda m: {k: np.ones((m, 3)) if k in ('r', 'n') else np.arange(m) for k in ('r', 'n', 'l', 'alpha', 'id', 'parent', 't_birth')}\n"  # noqa: E501


def _cells(m):
    ns = {}
    exec(_CELLS, ns)
    return ns["cells"](m)


_HOLDER = textwrap.dedent("""
    import sys
    from biofilm_jax.io import RunWriter
    w = RunWriter({path!r}, {{"mode": "quasi3d"}})
    for k in range(3):
        w.write_frame(10.0 * k, cells(k + 1), 0, k)
        w.flush()
    print("writing", flush=True)
    sys.stdin.readline()
    w.close()
""")


@pytest.fixture
def holder(tmp_path):
    """A process writing run.h5 (three frames flushed), waiting for a line on stdin."""
    path = str(tmp_path / "run.h5")
    p = subprocess.Popen([sys.executable, "-c", _CELLS + _HOLDER.format(path=path)], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "writing"
    yield path, p
    if p.poll() is None:
        p.kill()
        p.wait()


def test_a_second_writer_is_refused_and_the_first_file_survives(holder):
    path, p = holder
    for mode in ("w", "a"):
        with pytest.raises(RunFileError, match="locked by another process") as ei:
            RunWriter(path, {"mode": "quasi3d"}, mode=mode)
        assert "\n" not in str(ei.value)
    p.stdin.write("\n")
    p.stdin.flush()
    assert p.wait(timeout=60) == 0
    rf = RunFile(path)                     # before issue 16 the refused "w" had truncated it to 96 bytes
    assert rf.n_frames == 3 and len(rf.frame(-1)["l"]) == 3


def test_run_command_refuses_a_file_being_written(holder, tmp_path):
    path, _ = holder
    rc, out, err = stress.cli(["run", stress.SMALL, "--out", path, "--quiet", "--set", "run.t_end_h=0.01"])
    assert rc == 2 and stress.ERROR_LINE.match(err.strip()) and "locked" in err, err
    with live_snapshot(path) as copy:
        assert copy != path and RunFile(copy).n_frames == 3


def test_reading_a_run_being_written_sees_its_complete_frames(holder):
    path, _ = holder
    with pytest.raises(RunFileError, match="locked"):
        RunFile(path)                      # plain readers: one line (as before)
    with live_snapshot(path) as copy:
        rf = RunFile(copy)
        assert rf.n_frames == 3
        np.testing.assert_array_equal(rf.frame(2)["l"], np.arange(3))
    assert not os.path.exists(copy)        # the copy is gone after the block


def test_ctrl_c_during_a_write_waits_for_the_write(tmp_path):
    from biofilm_jax.sim.run import one_write

    path = str(tmp_path / "w.h5")
    w = RunWriter(path, {"mode": "quasi3d"})
    # Python's own Ctrl-C handler, whatever an earlier test in this worker left installed
    # (one full-suite run here got no KeyboardInterrupt at all; alone, it always passed)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            with one_write(w, 0.0):
                w.write_frame(0.0, _cells(2), 0, 0)
                os.kill(os.getpid(), signal.SIGINT)   # held until the write ends
                w.write_frame(1.0, _cells(3), 0, 0)
                w.flush()
    finally:
        w.close()
        restored = signal.getsignal(signal.SIGINT)
        signal.signal(signal.SIGINT, before)
    assert RunFile(path).n_frames == 2
    assert restored is signal.default_int_handler


_FULL = textwrap.dedent("""
    import resource, signal
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (1_000_000, 1_000_000))
    from biofilm_jax.errors import RunFileError
    from biofilm_jax.io import RunWriter
    from biofilm_jax.sim.run import close_writer, one_write
    w = RunWriter({path!r}, {{"mode": "quasi3d"}})
    try:
        for k in range(100000):
            with one_write(w, float(k)):
                w.write_frame(float(k), cells(50), 0, k)
                w.flush()
    except RunFileError as e:
        print(e)
    close_writer(w, failing=True)
""")


def test_a_full_disk_is_one_line_and_leaves_every_frame_before(tmp_path):
    """A file-size limit (RLIMIT_FSIZE) stands in for a full disk here (no mount rights
    needed); benchmarks/stress.py uses a real tmpfs where it may mount one."""
    path = str(tmp_path / "full.h5")
    r = subprocess.run([sys.executable, "-c", _CELLS + _FULL.format(path=path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    line = r.stdout.strip()
    assert "\n" not in line and line.startswith(path), line
    assert "no room to write the frame at t =" in line and "file-size limit" in line, line
    rf = RunFile(path)
    last = int(line.split("t = ")[1].split(" ")[0])
    assert rf.n_frames >= last - 1 > 0           # every frame before the failed one (or its flush) is there
    for k in range(rf.n_frames):
        np.testing.assert_array_equal(rf.frame(k)["l"], np.arange(50))


# -- slow: the real command killed at random moments --------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_killed_runs_keep_their_frames_and_resume_bit_for_bit(tmp_path, sig):
    rng = random.Random(int(sig))
    sets = stress.KILL_SETUPS["writes"]
    ref = str(tmp_path / "ref.h5")
    span = stress.timed_reference(stress.SMALL, sets, ref)
    for _ in range(2):
        res = stress.kill_trial(stress.SMALL, sets, ref, str(tmp_path), rng, sig, 0.0, 0.95 * span)
        assert res["readable"] and res["prefix_identical"] and res["resumed_identical"], res
        assert res["lost"] == 0 and res["took_effect"], res


@pytest.mark.slow
def test_a_run_onto_a_full_disk(tmp_path):
    res = stress.disk_full_trial(str(tmp_path))
    assert res["outcome"] == "clean" and res["intact"], res


@pytest.mark.slow
def test_a_run_killed_before_its_first_checkpoint_resumes_from_the_start(tmp_path):
    """A kill right after frame 0 (or before the first of checkpoint_every frames) leaves no
    checkpoint: resume starts the same run again (was: 'has no checkpoint to resume from')."""
    from biofilm_jax.config import load_config
    from biofilm_jax.sim.run import resume, simulate

    cfg = load_config(stress.SMALL, ["run.t_end_h=0.5", "run.checkpoint_every=100"])
    ref, cut = str(tmp_path / "ref.h5"), str(tmp_path / "cut.h5")
    simulate(cfg, ref, progress=False)
    simulate(cfg, cut, progress=False, stop_after_frames=1)
    assert not RunFile(cut).has_checkpoint and RunFile(cut).n_frames == 2
    resume(cut, progress=False)
    assert stress.frames_equal(cut, ref)
