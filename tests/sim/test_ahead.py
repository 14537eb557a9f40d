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
from biofilm_jax.sim import ahead as ahead_module
from biofilm_jax.sim import run as run_module
from biofilm_jax.sim.ahead import CompileAhead, Planner, enabled, net_growth_rate, signature, worth_compiling_ahead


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


def test_the_growth_rate_is_the_observed_net_rate_over_the_last_half_hour():
    """`net_growth_rate`: a history N(t) = N₀ e^{rt} (frames 5 min apart) gives r back
    (ln(N₁/N₀)/Δt of an exponential is r exactly); a colony that grew at r₁ and then at
    r₂ for the last 40 min gives r₂ (the window is 30 min); one that shrinks gives a
    negative rate; below 32 cells it is ⟨α⟩ whatever the history."""
    r, r2, alpha = 2.0e-4, 5.0e-5, 3.3e-4
    ts = 300.0 * np.arange(25)
    hist = [(t, 100.0 * np.exp(r * t)) for t in ts]
    assert net_growth_rate(hist, alpha) == pytest.approx(r, rel=1e-12)
    t_k = ts[-1]  # then 8 more frames (40 min) at r₂
    hist2 = hist + [(t_k + 300.0 * j, hist[-1][1] * np.exp(r2 * 300.0 * j)) for j in range(1, 9)]
    assert net_growth_rate(hist2, alpha) == pytest.approx(r2, rel=1e-12)
    shrink = [(t, 500.0 * np.exp(-r * t)) for t in ts]
    assert net_growth_rate(shrink, alpha) == pytest.approx(-r, rel=1e-12)
    few = [(t, 2.0 ** (t / 2100.0)) for t in ts]   # 1 → 2^(7200/2100) ≈ 10.8 cells
    assert net_growth_rate(few, alpha) == alpha
    assert net_growth_rate([(0.0, 40.0)], alpha) == alpha  # one frame: nothing observed yet


def test_compile_ahead_only_when_the_colony_fills_its_slots_early_enough():
    """`worth_compiling_ahead` by hand: one cell at t = 600 s doubling every 2,100 s fills
    256 slots at t_hit = 600 + 8 × 2,100 = 17,400 s; to t_end = 36,000 s that leaves
    18,600/300 = 62 frames of 0.05 s × 1,280/256 = 0.25 s, i.e. 15.5 s after the hit:
    worth a 7.5-s compile, not a 16-s one.  A colony that does not grow (rate ≤ 0), or
    fills its slots after t_end, never; one already full (N ≥ capacity) fills them now."""
    base = dict(t=600.0, t_end=36000.0, n=1, capacity=256, next_capacity=1280, rate=np.log(2.0) / 2100.0,
                frame_dt=300.0, frame_wall=0.05)
    assert worth_compiling_ahead(**base, compile_wall=7.5)
    assert worth_compiling_ahead(**base, compile_wall=15.4)
    assert not worth_compiling_ahead(**base, compile_wall=15.6)
    assert not worth_compiling_ahead(**{**base, "rate": 0.0}, compile_wall=0.1)
    assert not worth_compiling_ahead(**{**base, "rate": -1e-4}, compile_wall=0.1)
    assert not worth_compiling_ahead(**{**base, "t_end": 17000.0}, compile_wall=0.1)   # fills after t_end
    # full now: 35,400 s left = 118 frames × 0.25 s = 29.5 s after the hit
    assert worth_compiling_ahead(**{**base, "n": 256}, compile_wall=29.4)
    assert not worth_compiling_ahead(**{**base, "n": 256}, compile_wall=29.6)


def test_the_planner_measures_a_compile_and_starts_once_per_key():
    """`Planner.decide` on recorded frames: one cell at 600 s (frames of 300 s), the first
    frame at 256 slots 8.0 s (its compile) and the next ones 0.05 s, so a compile's wall is
    8.0 − 0.05 = 7.95 s, against 15.5 s of frames after the filling at 17,400 s (the
    numbers of the test above, with rate ⟨α⟩ = ln 2/2,100 s since the colony has < 32
    cells): yes, once; no again for the same key, yes for another (a buffer grew); no
    before two frames at this capacity (no compile measured yet)."""
    alpha = np.log(2.0) / 2100.0
    p = Planner()
    p.record(300.0, 1, 256, 8.0)
    kw = dict(t=300.0, t_end=36000.0, capacity=256, next_capacity=1280, alpha_mean=alpha, frame_dt=300.0)
    assert not p.decide(**kw, key=1)
    p.record(600.0, 1, 256, 0.05)
    kw["t"] = 600.0
    assert p.decide(**kw, key=1) and p.key == 1
    assert not p.decide(**kw, key=1)
    assert p.decide(**kw, key=2)
    q = Planner()  # the same frames, a compile of 16 s: the 15.5 s after the filling do not pay for it
    q.record(300.0, 1, 256, 16.05)
    q.record(600.0, 1, 256, 0.05)
    assert not q.decide(**kw, key=1)


def test_compile_ahead_is_on_with_two_cores_or_as_the_environment_says():
    """`ahead.enabled`: BIOFILM_JAX_COMPILE_AHEAD=0/1 decides; unset (or another value),
    two or more usable cores turn it on, one does not."""
    assert enabled({}, cores=2) and not enabled({}, cores=1)
    assert not enabled({"BIOFILM_JAX_COMPILE_AHEAD": "0"}, cores=16)
    assert enabled({"BIOFILM_JAX_COMPILE_AHEAD": "1"}, cores=1)
    assert enabled({"BIOFILM_JAX_COMPILE_AHEAD": "yes"}, cores=2)


def _forced_ahead(monkeypatch) -> list:
    """Compile-ahead on, its rule forced to say yes; returns the list that collects every
    `Run` made from now on (to read its ``ahead``)."""
    runs = []
    original = run_module.Run.__init__

    def spy(self, *args, **kwargs):
        original(self, *args, **kwargs)
        runs.append(self)

    monkeypatch.setattr(run_module.Run, "__init__", spy)
    monkeypatch.setattr(ahead_module, "worth_compiling_ahead", lambda **kw: True)  # (what `Planner.decide` calls)
    monkeypatch.setenv("BIOFILM_JAX_COMPILE_AHEAD", "1")
    return runs


def test_a_run_with_chunks_compiled_ahead_is_bit_identical(monkeypatch):
    """A 1.5-h run from 4 slots grows to 64: with compile-ahead on (and its rule forced
    to say yes), the chunk at 64 slots is compiled in the background after the second
    frame and the chunks at 64 slots run on that executable (used ≥ 1); every cell of
    the final state equals that of the same run with it off."""
    cfg = load_config("configs/small.toml", ["run.t_end_h=1.5", "run.capacity=4", "run.dtype=\"float64\""])
    runs = _forced_ahead(monkeypatch)
    on = run_module.simulate(cfg, None, progress=False)
    assert on.summary["capacity"] == 64
    assert runs[0].ahead.started == 1 and runs[0].ahead.used >= 1
    monkeypatch.setenv("BIOFILM_JAX_COMPILE_AHEAD", "0")
    off = run_module.simulate(dataclasses.replace(cfg), None, progress=False)
    assert runs[-1].ahead is None and off.summary["capacity"] == 64
    for k in ("r", "n", "l", "id", "parent", "t_birth"):
        np.testing.assert_array_equal(on.cells[k], off.cells[k])
    assert not runs[0].ahead.running()  # the run waited for its compile thread (no abort at exit)


def test_a_run_stopped_early_waits_for_its_compile_thread(monkeypatch):
    """A run stopped after 3 frames, its compile ahead started after the 2nd: `simulate`
    returns with no compile thread left (a thread still inside XLA at interpreter exit
    aborts the process: docs/stress.md)."""
    cfg = load_config("configs/small.toml", ["run.t_end_h=1.5", "run.capacity=4"])
    runs = _forced_ahead(monkeypatch)
    run_module.simulate(cfg, None, progress=False, stop_after_frames=3)
    assert runs[0].ahead.started == 1 and not runs[0].ahead.running()
