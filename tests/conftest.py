"""Test configuration: x64 available, and every physics test run in both dtypes.

x64 is enabled so that float64 arrays exist; float32 tests build float32
arrays and parameters explicitly (and assert the dtype is kept), so they
exercise honest single-precision arithmetic.
"""

import os

import jax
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
