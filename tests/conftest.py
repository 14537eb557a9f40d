"""Test configuration: x64 available, and every physics test run in both dtypes.

x64 is enabled so that float64 arrays exist; float32 tests build float32
arrays and parameters explicitly (and assert the dtype is kept), so they
exercise honest single-precision arithmetic.
"""

import os

# Compile flags of the test processes (and of the subprocesses and notebook kernels they
# start, which inherit the environment): XLA:CPU's loop emitters instead of its fusion
# emitters.  The suite is mostly compiles (several hundred programs of small colonies),
# and these compile ~25 % faster; the programs run slower (~30 % at 1,000 cells), which
# the tests' short runs barely feel.  A user's run compiles with XLA's defaults (plus the
# chunk's sim/compiler.py options, which the tests keep).  The
# same HLO through the other code generator differs at round-off only:
# tests/test_xla_flags.py checks a run against one under XLA's defaults.  (LLVM at -O1,
# --xla_backend_optimization_level=1, would save ~15 % more, but its round-off differs
# between programs that are otherwise bit for bit equal — the contact-list and all-pairs
# runs of tests/sim/test_contacts.py — and the adaptive scheme's accept/reject then took
# other substeps.)  BIOFILM_JAX_TEST_XLA=default runs the suite with XLA's defaults.
TEST_XLA_FLAGS = "--xla_cpu_use_fusion_emitters=false"
if os.environ.get("BIOFILM_JAX_TEST_XLA", "") != "default" and TEST_XLA_FLAGS not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {TEST_XLA_FLAGS}".strip()

import jax  # noqa: E402  (after XLA_FLAGS: read when jax's backend starts)
import numpy as np
import pytest

# The CLI commands the tests run would turn on the persistent compilation cache
# (cli._common.compilation_cache) for the whole test process; keep it off: with it, a
# clean CI checkout here segfaulted twice inside jax's cache (reading, then writing a
# run_chunk executable, several hundred compilations into the session).
os.environ["BIOFILM_JAX_CACHE"] = ""
# No background compiles of the next capacity's chunk (sim.ahead, opt-in) in the tests'
# many short runs, whatever the environment says: tests/sim/test_ahead.py turns it on.
os.environ["BIOFILM_JAX_COMPILE_AHEAD"] = "0"

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

from biofilm_jax.params import default_params  # noqa: E402


@pytest.fixture(params=["float32", "float64"])
def dtype(request):
    return jnp.dtype(request.param)


@pytest.fixture
def params64():
    return default_params("full3d", dtype=jnp.float64)


def by_id(cells):
    """A run's cells (a dict of per-cell arrays) sorted by cell id: two runs' cells compared
    row by row, whatever slots they occupy."""
    o = np.argsort(cells["id"])
    return {k: np.asarray(v)[o] for k, v in cells.items()}


def rtol_for(dtype, loose=False):
    """Relative tolerance for comparisons with an exact value in this dtype."""
    if jnp.dtype(dtype) == jnp.float64:
        return 1e-6 if loose else 1e-10
    return 1e-2 if loose else 2e-4


@pytest.fixture
def rng():
    return np.random.default_rng(20180702)


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop jax's in-memory compiled programs after each test module: the suite compiles
    several hundred programs in one process (RSS reached 6 GB), and a clean CI checkout
    here segfaulted inside XLA compiling the next one (tests/sim/test_verticalization.py,
    which passes alone)."""
    yield
    jax.clear_caches()
