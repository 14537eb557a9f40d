"""Issue 16, part 4 (slow): the same config and seed give the same frames — bit for bit
across processes and across ``run.capacity`` (the pair sums run in slot order,
`contacts.canonical_order`, issue 11); to round-off across the frame interval (the chunk
length: a chunk starts with a prune).  Measured (configs/small.toml, 2.5 h,
docs/stress.md): float32 ≤ 2e-5 μm, float64 ≤ 1e-9 μm, the same cells (ids) in every frame."""

import os
import subprocess
import sys

import numpy as np
import pytest

from biofilm_jax.io import RunFile

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "benchmarks"))
import stress  # noqa: E402

pytestmark = pytest.mark.slow
T_END = "run.t_end_h=2.5"
TOL = {"float32": 1e-4, "float64": 1e-8}   # μm: round-off, far below any physical length here


def _run(path, *sets):
    subprocess.run(stress.run_command(stress.SMALL, str(path), [T_END, *sets]), check=True, capture_output=True)
    return str(path)


def _max_difference(a, b, stride_b=1):
    """Largest |Δr|, |Δn|, |Δℓ| over the frames of a and the same times of b (cells
    matched by id); the cells and times must be the same."""
    ra, rb = RunFile(a), RunFile(b)
    worst, n = 0.0, 0
    for k in range(ra.n_frames):
        if k * stride_b >= rb.n_frames:
            break
        fa, fb = ra.frame(k), rb.frame(k * stride_b)
        assert fa["t"] == fb["t"]
        oa, ob = np.argsort(fa["id"]), np.argsort(fb["id"])
        np.testing.assert_array_equal(fa["id"][oa], fb["id"][ob])
        np.testing.assert_array_equal(fa["parent"][oa], fb["parent"][ob])
        for f in ("r", "n", "l"):
            worst = max(worst, float(np.max(np.abs(fa[f][oa] - fb[f][ob]), initial=0.0)))
        n += 1
    assert n >= 10
    return worst


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_same_seed_same_frames_across_processes_capacities_and_chunks(tmp_path, dtype):
    d = f"run.dtype='{dtype}'"
    a = _run(tmp_path / "a.h5", d)
    b = _run(tmp_path / "b.h5", d)
    assert stress.frames_equal(a, b)                            # another process: bit for bit
    cap = _run(tmp_path / "cap.h5", d, "run.capacity=512")
    assert stress.frames_equal(a, cap)                          # other buffer sizes: bit for bit
    chunk = _run(tmp_path / "chunk.h5", d, "run.frame_interval_min=5")
    assert _max_difference(a, chunk, stride_b=2) <= TOL[dtype]  # half the chunk length: round-off
