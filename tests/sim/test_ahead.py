"""Compiling the next capacity's chunk in the background (`sim.ahead`).

The executable made ahead must be the one jit would make for the same signature and be
used only for that signature; a run that uses it gives bit for bit the frames of a run
that does not.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.config import load_config
from biofilm_jax.sim import run as run_module
from biofilm_jax.sim.ahead import CompileAhead, signature


@jax.jit
def _affine(x, y):
    return 2.0 * x + y


def test_an_executable_made_ahead_serves_its_own_signature_only():
    """start() compiles in a thread; get() waits for it and returns an executable that
    gives jit's result; another shape or dtype gets None (the caller compiles)."""
    ahead = CompileAhead()
    x, y = jnp.arange(4.0), jnp.ones(4)
    ahead.start(_affine, (x, y), {})
    compiled = ahead.get((x, y), {})
    assert compiled is not None and ahead.used == 1
    np.testing.assert_array_equal(np.asarray(compiled(x, y)), np.asarray(_affine(x, y)))
    assert ahead.get((jnp.arange(5.0), jnp.ones(5)), {}) is None            # another shape
    assert ahead.get((x.astype(jnp.int32), y), {}) is None                 # another dtype
    assert signature((x, y), {"k": 1}) != signature((x, y), {"k": 2})     # static args count


def test_a_failed_compile_is_dropped():
    """A function that cannot be compiled for these arguments: get() gives None, no raise."""
    ahead = CompileAhead()

    @jax.jit
    def bad(x):
        return x @ jnp.ones((3, 3))  # (4,) @ (3, 3): a shape error at trace time

    ahead.start(bad, (jnp.ones(4),), {})
    assert ahead.get((jnp.ones(4),), {}) is None


@pytest.mark.slow
def test_a_run_with_chunks_compiled_ahead_is_bit_identical(monkeypatch):
    """A 2-h run from capacity 8 grows to 32 slots: with compile-ahead on, the chunks at 32
    slots run on the executable compiled in the background (used ≥ 1), and every cell of
    the final state equals that of the same run with it off."""
    cfg = load_config("configs/small.toml", ["run.t_end_h=2.5", "run.capacity=8", "run.dtype=\"float64\""])
    runs = []
    original = run_module.Run.compile_ahead

    def spy(self, carry):
        runs.append(self)
        return original(self, carry)

    monkeypatch.setattr(run_module.Run, "compile_ahead", spy)
    monkeypatch.setenv("BIOFILM_JAX_COMPILE_AHEAD", "1")
    on = run_module.simulate(cfg, None, progress=False)
    assert on.summary["capacity"] == 32 and runs[0].ahead.used >= 1
    monkeypatch.setenv("BIOFILM_JAX_COMPILE_AHEAD", "0")
    off = run_module.simulate(dataclasses.replace(cfg), None, progress=False)
    assert runs[-1].ahead is None
    for k in ("r", "n", "l", "id", "parent", "t_birth"):
        np.testing.assert_array_equal(on.cells[k], off.cells[k])
    assert not runs[0].ahead.running()  # the run waited for its compile thread (no abort at exit)
