"""The suite's compile flags do not change the physics (conftest.TEST_XLA_FLAGS).

The tests compile with XLA:CPU's loop emitters, which cuts a quarter of the
suite's compile time (most of its wall time); users' runs compile with XLA's defaults.
The two are the same HLO lowered by two code generators, so they may differ in the
order and contraction (FMA) of floating-point operations, i.e. at round-off, and in
nothing else.  This test holds them to that: one small colony run (float64, quasi-3D,
a few generations with contacts and divisions, one program on each side)
here, under the test flags, and again in a subprocess under XLA's defaults — the same
cells (ids, parents) and positions, orientations and lengths equal to 1e-9 μm (measured:
4.7e-14 μm in r, 8.6e-14 in n; float64 round-off has no instability to grow through before
the tilting onset at ~3 h).
"""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from biofilm_jax.config import parse_config
from biofilm_jax.sim.run import simulate

from conftest import TEST_XLA_FLAGS, by_id

RUN = {"model": {"mode": "quasi3d"},
       "run": {"t_end_h": 2.5, "dt_s": 2.0, "frame_interval_min": 30, "dtype": "float64", "capacity": 64, "seed": 0}}


def test_the_test_flags_change_results_at_round_off_only(tmp_path):
    if os.environ.get("BIOFILM_JAX_TEST_XLA") == "default":
        pytest.skip("the suite runs with XLA's defaults (BIOFILM_JAX_TEST_XLA=default): nothing to compare")
    assert TEST_XLA_FLAGS in os.environ.get("XLA_FLAGS", "")  # this process compiles with them (conftest)
    here = by_id(simulate(parse_config(RUN), progress=False).cells)
    script = textwrap.dedent(f"""
        import sys, numpy as np, jax
        jax.config.update("jax_enable_x64", True)
        from biofilm_jax.config import parse_config
        from biofilm_jax.sim.run import simulate
        cells = simulate(parse_config({RUN!r}), progress=False).cells
        np.savez(sys.argv[1], **cells)
    """)
    out = tmp_path / "defaults.npz"
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}  # XLA's defaults
    subprocess.run([sys.executable, "-c", script, str(out)], check=True, env=env, timeout=600)
    there = by_id(dict(np.load(out)))
    assert len(here["id"]) >= 8  # a few generations, with contacts
    assert np.array_equal(here["id"], there["id"]) and np.array_equal(here["parent"], there["parent"])
    for k in ("r", "n", "l", "t_birth"):
        np.testing.assert_allclose(here[k], there[k], rtol=0, atol=1e-9, err_msg=k)
