"""The colony simulator: growth law, bookkeeping, capacity growth, reproducibility,
resume, differentiability, vmap, bad input.

These runs are small (tens to a few hundred cells, ≤ 4 h) so the suite stays
fast; the full default run is in `test_verticalization.py` (marked slow).
"""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.config import parse_config
from biofilm_jax.io import RunFile
from biofilm_jax.errors import NonFiniteStateError, Status, StepTooLargeError
from biofilm_jax.params import default_params
from biofilm_jax.sim.run import Run, initial_carry, resume, simulate
from biofilm_jax.sim.colony import StepOptions, new_carry, simulate_dense
from biofilm_jax.sim.schemes import Adaptive
from biofilm_jax.sim.state import make_state


def cfg_for(mode="quasi3d", **run):
    base = {"t_end_h": 2.0, "dt_s": 2.0, "frame_interval_min": 10, "dtype": "float64"}
    base.update(run)
    return parse_config({"model": {"mode": mode}, "run": base})


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("runs") / "small.h5"
    cfg = cfg_for(t_end_h=2.5, capacity=4)
    res = simulate(cfg, path, progress=False)
    return cfg, path, res


def test_bookkeeping_every_frame(small_run):
    """Each division adds one cell, each removal takes one: n_founders + divisions =
    alive + removed, at every frame; the event tables hold every event."""
    cfg, path, res = small_run
    rf = RunFile(path)
    assert rf.n_frames == 1 + 15
    assert np.all(rf.counts + rf.n_removed == cfg.init.n_cells + rf.n_divisions)
    ev = rf.events()
    assert len(ev["divisions"]["t"]) == rf.n_divisions[-1]
    assert len(ev["removals"]["t"]) == rf.n_removed[-1]
    last = rf.frame(-1)
    assert len(np.unique(last["id"])) == len(last["id"])
    # every live cell's parent divided, at the cell's birth time
    mothers = dict(zip(ev["divisions"]["d1"], ev["divisions"]["mother"]))
    mothers.update(zip(ev["divisions"]["d2"], ev["divisions"]["mother"]))
    for i, p in zip(last["id"], last["parent"]):
        assert p == -1 or mothers[i] == p
    assert res.summary["capacity"] >= 16 > res.summary["n_alive"] / 4  # grew from 4, twice


def test_capacity_growth_loses_nothing_and_changes_nothing(small_run, tmp_path):
    """The run above started at capacity 4 and grew several times (chunks redone, the
    neighbour list re-allocated each time); a run with enough capacity from the start
    must give the same cells.  Slots are filled lowest first in both, so the same cell
    sits in the same slot; what differs is the compiled program (array sizes, hence
    XLA's fusion and the order of the jax-md pairs), so agreement is to round-off:
    measured 6e-14 μm over this window in float64, asserted below 1e-11."""
    cfg, _, res = small_run
    big = simulate(dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, capacity=512)),
                   None, progress=False)
    a, b = res.cells, big.cells
    assert sorted(a["id"]) == sorted(b["id"])
    ia, ib = np.argsort(a["id"]), np.argsort(b["id"])
    for k in ("parent", "t_birth", "alpha"):
        np.testing.assert_array_equal(a[k][ia], b[k][ib], err_msg=k)
    np.testing.assert_allclose(a["r"][ia], b["r"][ib], rtol=0, atol=1e-11)
    np.testing.assert_allclose(a["n"][ia], b["n"][ib], rtol=0, atol=1e-11)
    np.testing.assert_allclose(a["l"][ia], b["l"][ib], rtol=1e-12)


def test_same_seed_same_frames_and_other_seed_differs(small_run):
    cfg, path, res = small_run
    again = simulate(cfg, None, progress=False)
    assert np.array_equal(np.sort(again.cells["id"]), np.sort(res.cells["id"]))
    assert np.array_equal(again.cells["r"], res.cells["r"])
    other = simulate(dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, seed=1)), None, progress=False)
    assert not np.array_equal(np.sort(other.cells["alpha"]), np.sort(res.cells["alpha"]))


def test_resume_reproduces_uninterrupted_run(small_run, tmp_path):
    cfg, path, res = small_run
    part = tmp_path / "part.h5"
    simulate(cfg, part, progress=False, stop_after_frames=7)
    assert RunFile(part).n_frames == 8
    resume(part, progress=False)
    a, b = RunFile(part), RunFile(path)
    assert a.n_frames == b.n_frames
    assert np.array_equal(a.times, b.times)
    for k in (8, 12, -1):
        fa, fb = a.frame(k), b.frame(k)
        assert np.array_equal(fa["id"], fb["id"])
        assert np.array_equal(fa["r"], fb["r"]) and np.array_equal(fa["n"], fb["n"])
    assert np.array_equal(a.events()["divisions"]["d2"], b.events()["divisions"]["d2"])


def euler_lotka_rate(alpha_mean, alpha_sd, c):
    """Λ with 2 E[exp(−Λ c/α)] = 1: the asymptotic growth rate of a population whose
    cells divide after τ = c/α (S4–S5: c = ln((ℓ_div + 4R/3)/(ℓ0 + 4R/3))), α drawn
    independently at birth from N(⟨α⟩, sd²) (floored at 10⁻³⟨α⟩)."""
    x, w = np.polynomial.hermite_e.hermegauss(80)
    a = np.maximum(alpha_mean + alpha_sd * x, 1e-3 * alpha_mean)
    w = w / w.sum()
    lo, hi = 0.1 * alpha_mean, 3 * alpha_mean
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 2 * np.sum(w * np.exp(-mid * c / a)) > 1:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def test_population_grows_at_the_euler_lotka_rate(tmp_path):
    """Full 3D (no cell is removed): N(t) from 1 cell over 6.2 doublings.  The fitted
    slope of ln N over the last 4 doublings must match Λ (Euler–Lotka, above) within
    the spread expected from ~100 random division times (±8 %)."""
    cfg = cfg_for("full3d", t_end_h=6.2 * 35 / 60, dt_s=0.25, frame_interval_min=5, capacity=128)
    path = tmp_path / "g.h5"
    simulate(cfg, path, progress=False)
    rf = RunFile(path)
    p = cfg.params
    c = math.log((float(p.l_div) + 4 * 0.8 / 3) / (float(p.l0) + 4 * 0.8 / 3))
    lam = euler_lotka_rate(float(p.alpha_mean), float(p.alpha_sd), c)
    assert lam == pytest.approx(math.log(2) / 2100, rel=0.05)
    t, N = rf.times, rf.counts
    assert rf.n_removed[-1] == 0 and N[-1] >= 40
    sel = t >= 2.5 * 2100
    slope = np.polyfit(t[sel], np.log(N[sel]), 1)[0]
    assert slope == pytest.approx(lam, rel=0.08)


def test_step_too_large_is_a_clear_error(tmp_path):
    """Explicit Euler far beyond its stability limit (τ = η0/3E = 23 ms in full 3D)."""
    cfg = cfg_for("full3d", t_end_h=0.5, dt_s=1.0, scheme="euler", frame_interval_min=5,
                  capacity=16)
    cfg = dataclasses.replace(cfg, init=dataclasses.replace(cfg.init, n_cells=2, spacing=1.0))
    path = tmp_path / "bad.h5"
    with pytest.raises(StepTooLargeError, match=r"reduce run.dt_s"):
        simulate(cfg, path, progress=False)
    assert RunFile(path).n_frames >= 1  # readable, frames up to the failure


def test_blowup_locator_names_time_quantity_and_cell():
    """A chunk that produces a non-finite state is replayed step by step: the error names
    the first bad step's time, the quantity and the cell by id (here a cell whose
    height is made NaN at t = 0 gives NaN positions at the first step, t = dt)."""
    cfg = cfg_for("full3d", capacity=8)
    cfg = dataclasses.replace(cfg, init=dataclasses.replace(cfg.init, n_cells=3, spacing=2.2))
    key = jax.random.PRNGKey(0)
    carry = initial_carry(cfg, jnp.float64, 8, key)
    run = Run(cfg, jnp.float64, key)
    run.regrid(carry)
    bad = dataclasses.replace(carry, cells=carry.cells.replace(r=carry.cells.r.at[1, 2].set(jnp.nan)))
    with pytest.raises(NonFiniteStateError, match=r"non-finite r\S* = nan of cell id 1 at t = 2 s"):
        run.locate_blowup(bad, 5)


def few_cell_carry(dtype=jnp.float64, mode="full3d"):
    cfg = cfg_for(mode)
    cfg = dataclasses.replace(cfg, init=dataclasses.replace(cfg.init, n_cells=3, spacing=2.2))
    key = jax.random.PRNGKey(3)
    carry = initial_carry(cfg, dtype, 8, key)
    c = carry.cells
    # tilt the founders a little and press them together so n_z evolves
    n = c.n.at[:3, 2].set(jnp.array([0.15, -0.1, 0.2]))
    n = n / jnp.linalg.norm(n, axis=1, keepdims=True)
    r = c.r.at[:3, 2].add(0.02)
    return cfg, dataclasses.replace(carry, cells=c.replace(n=n, r=r)), key


def test_gradient_of_a_run_wrt_sigma0_matches_finite_differences():
    """d⟨n_z²⟩/dΣ0 after 3 s (quasi-3D: the tilt relaxes over η0/3E ≈ 2 s, at a rate set
    by Σ0; no division in the window) by jax.grad through the whole run (60
    semi-implicit steps), against a central difference of the same run."""
    cfg, carry, key = few_cell_carry(mode="quasi3d")
    p = cfg.params.astype(jnp.float64)
    opts = StepOptions(mode="quasi3d", scheme="semi_implicit")

    def observable(sigma0):
        out = simulate_dense(carry, p.replace(Sigma0=sigma0), jnp.float64(0.05), key, 60, opts)
        nz = out.cells.n[:, 2]
        return jnp.sum(jnp.where(out.cells.alive, nz**2, 0.0)) / jnp.sum(out.cells.alive)

    s0 = jnp.float64(p.Sigma0)
    g = jax.jit(jax.grad(observable))(s0)
    h = 1e-4 * float(s0)
    f = jax.jit(observable)
    fd = (float(f(s0 + h)) - float(f(s0 - h))) / (2 * h)
    assert abs(fd) > 1e-6  # the observable does depend on Σ0
    assert float(g) == pytest.approx(fd, rel=1e-4)


def test_vmap_over_l0_is_one_compiled_call():
    """A batch of ℓ0 values in one jit(vmap(...)) call equals the runs one by one."""
    cfg, carry, key = few_cell_carry()
    p = cfg.params.astype(jnp.float64)
    opts = StepOptions(mode="full3d", scheme="semi_implicit")
    l0s = jnp.array([0.8, 1.0, 1.4])

    def final_nz(l0):
        out = simulate_dense(carry, p.replace(l0=l0), jnp.float64(0.05), key, 200, opts)
        return out.cells.n[:, 2]

    batched = jax.jit(jax.vmap(final_nz))(l0s)
    assert batched.shape == (3, 8)
    for k in range(3):
        assert np.allclose(np.asarray(batched[k]), np.asarray(jax.jit(final_nz)(l0s[k])), atol=1e-12)


def test_adaptive_scheme_meets_its_tolerance():
    """The "adaptive" scheme (error-controlled substeps) against a converged reference.

    Three pressed, tilted quasi-3D cells relax for 6 s (tilt relaxation time
    η0/(3E) ≈ 2.3 s; they move by ≈ 0.02 μm). Reference: semi-implicit
    Euler at dt = 0.01 s and 0.005 s, Richardson-extrapolated (first-order
    scheme: q ≈ 2 q_{dt/2} − q_dt, error O(dt²)). The adaptive run takes 3
    steps of 2 s with tol = 1e-4 R; each accepted substep's local error is
    below tol·R, so the global error is bounded by (substeps) × tol × R.
    """
    cfg, carry, key = few_cell_carry(mode="quasi3d")
    p = cfg.params.astype(jnp.float64)
    run = jax.jit(simulate_dense, static_argnames=("n_steps", "opts"))

    def final(scheme, dt, n):
        c = dataclasses.replace(carry, h=jnp.asarray(dt, jnp.float64))
        return run(c, p, jnp.asarray(dt, jnp.float64), key, n_steps=n,
                   opts=StepOptions(mode="quasi3d", scheme=scheme))

    a = final("semi_implicit", 0.01, 600)
    b = final("semi_implicit", 0.005, 1200)
    ref = 2.0 * b.cells.r - a.cells.r
    ad = final(Adaptive(tol=1e-4, max_substeps=1000), 2.0, 3)
    live = np.asarray(carry.cells.alive)
    motion = np.abs(np.asarray(ref - carry.cells.r)[live]).max()
    assert motion > 0.01  # the cells did move (≈ 0.02 μm)
    assert not int(ad.status) & Status.SUBSTEPS
    k = int(ad.n_substeps)
    assert 3 <= k < 1000
    err = np.abs(np.asarray(ad.cells.r - ref)[live]).max()
    assert err <= k * 1e-4 * float(p.R), (err, k)
    # and it is not trivially loose: the first-order step at the same 2 s is much worse
    coarse = final("semi_implicit", 2.0, 3)
    assert np.abs(np.asarray(coarse.cells.r - ref)[live]).max() > 3 * err


def test_extrapolated_scheme_is_second_order_and_semi_implicit_first():
    """Orders of the fixed-step schemes, fitted on the three pressed, tilted cells.

    The cells relax for 4 s (they move ≈ 0.015 μm, tilt ≈ 0.04).  Reference: the
    semi-implicit step at dt = 0.01 s and 0.005 s, Richardson-extrapolated (error
    O(dt²) ≈ 1e-6 of the motion, far below the errors measured).  The error at
    dt = 0.25 … 0.03125 s (max over cells of |Δr| and (ℓ0/2)·|Δn| in μm) is fitted by
    log err = p log dt + c: a method of order p has err ∝ dt^p once dt is small
    against the relaxation times (η0/(3E) ≈ 2.3 s here), so the slope is ≈ 1 for
    `semi_implicit` (linearly implicit Euler) and ≈ 2 for `extrapolated`
    (2 q_{dt/2,dt/2} − q_dt cancels the dt² local error).
    """
    cfg, carry, key = few_cell_carry(mode="quasi3d")
    p = cfg.params.astype(jnp.float64)
    run = jax.jit(simulate_dense, static_argnames=("n_steps", "opts"))

    def final(scheme, dt, T=4.0, k=4):
        c, opts = carry, StepOptions(mode="quasi3d", scheme=scheme)
        for _ in range(int(round(T / (k * dt)))):
            c = run(c, p, jnp.float64(dt), key, n_steps=k, opts=opts)
        assert int(c.status) == 0
        return np.asarray(c.cells.r)[:3], np.asarray(c.cells.n)[:3]

    a, b = final("semi_implicit", 0.01), final("semi_implicit", 0.005)
    ref = [2 * y - x for x, y in zip(a, b)]
    dts = np.array([0.25, 0.125, 0.0625, 0.03125])
    slopes, errs = {}, {}
    for scheme in ("semi_implicit", "extrapolated"):
        e = []
        for dt in dts:
            r, n = final(scheme, float(dt))
            e.append(max(np.abs(r - ref[0]).max(), 0.5 * float(cfg.params.l0) * np.abs(n - ref[1]).max()))
        errs[scheme], slopes[scheme] = e, np.polyfit(np.log(dts), np.log(e), 1)[0]
    assert 0.75 < slopes["semi_implicit"] < 1.2, slopes
    assert 1.8 < slopes["extrapolated"] < 2.3, slopes
    assert errs["extrapolated"][1] < 0.1 * errs["semi_implicit"][1]  # and it pays at dt = 0.125 s


@pytest.mark.parametrize("mode", ["quasi3d", "full3d"])
def test_a_cell_flung_off_the_surface_is_removed_not_a_step_too_large(mode):
    """At η0/η1 = 1e-7 a cell pressed 0.3 μm into the surface and released has only the
    ambient drag: one explicit step of 2 s flings it ~10⁴ μm up (Δz = dt·F_z/(η0 ℓ)).
    Quasi-3D removes a cell that left the surface, so its flight does not count for
    the MAX_MOVE check (status clear, one removal); in full 3D the cell stays and the
    step is too large (Status.TOO_FAR)."""
    p = default_params(mode, dtype=jnp.float64).replace(eta0=1e-7 * default_params(mode).eta1)
    z0 = float(p.R - p.delta0)
    r = np.array([[0.0, 0.0, z0], [10.0, 0.0, z0 - 0.3]])
    cells = make_state(r, np.array([[1.0, 0, 0], [1.0, 0, 0]]), np.array([1.5, 1.5]), float(p.alpha_mean),
                       capacity=4, dtype=jnp.float64)
    out = simulate_dense(new_carry(cells, h=2.0), p, jnp.float64(2.0), jax.random.PRNGKey(0), 1,
                         StepOptions(mode=mode, scheme="euler"))
    assert float(out.cells.r[1, 2]) > 100.0  # it did fly
    if mode == "quasi3d":
        assert int(out.status) == 0 and int(out.n_removed) == 1
    else:
        assert int(out.status) & Status.TOO_FAR and int(out.n_removed) == 0


def test_resume_after_a_regrid_is_bit_for_bit(tmp_path, monkeypatch):
    """A frame after which the colony outgrew its grid: the host lays out a new grid
    (`Run.regrid`) that the next chunk runs on, and the frame's checkpoint must hold that
    grid — a resumed run rebuilds its lists from the checkpoint's grid, and the grid fixes
    the order of the pair sums.  Forced here: `outgrown` says yes after frame ``AT``, and
    that regrid moves the region's centre by 7 μm (a new layout, as a colony that outgrew
    its region gets).  The run stopped after that frame and resumed must give the frames
    of the uninterrupted run bit for bit (with the checkpoint written before the regrid,
    the resumed chunks ran on the old grid and the cells differed)."""
    from biofilm_jax.sim.neighbors import NeighborGrid

    AT = 6
    seen = {"frames": 0, "moved": False}
    regrid = Run.regrid

    def outgrown(self, xy):
        seen["frames"] += 1
        return seen["frames"] == AT

    def moved_regrid(self, carry):
        if seen["frames"] == AT and not seen["moved"]:
            seen["moved"] = True
            self.centre = self.centre + 7.0
        regrid(self, carry)

    monkeypatch.setattr(NeighborGrid, "outgrown", outgrown)
    monkeypatch.setattr(Run, "regrid", moved_regrid)
    cfg = cfg_for(t_end_h=2.5, capacity=64)
    whole, part = tmp_path / "whole.h5", tmp_path / "part.h5"
    simulate(cfg, whole, progress=False)
    assert seen["moved"]
    seen.update(frames=0, moved=False)
    simulate(cfg, part, progress=False, stop_after_frames=AT)
    assert seen["moved"]
    resume(part, progress=False)
    a, b = RunFile(part), RunFile(whole)
    assert a.n_frames == b.n_frames
    for k in (AT + 1, AT + 3, -1):
        fa, fb = a.frame(k), b.frame(k)
        assert np.array_equal(fa["id"], fb["id"])
        assert np.array_equal(fa["r"], fb["r"]) and np.array_equal(fa["n"], fb["n"])


@pytest.mark.parametrize("where", ["launch", "finish"])
def test_a_failing_chunk_loses_no_frame_written_while_it_runs(tmp_path, monkeypatch, where):
    """`simulate` writes each frame while the device runs the next chunk (`Run.launch`,
    `Run.finish`).  When the 4th chunk fails — in its launch (a compile interrupted by
    Ctrl-C) or when it is finished (a failed check) — the file still holds the founders'
    frame and the three frames of the chunks before it, written in order, and the error is
    the chunk's own."""
    cfg = cfg_for(t_end_h=1.0, frame_interval_min=5, capacity=16)
    calls = []
    original = getattr(Run, where)

    def failing(self, *args):
        calls.append(1)
        if len(calls) == 4:
            raise KeyboardInterrupt if where == "launch" else StepTooLargeError("chunk 4 failed")
        return original(self, *args)

    monkeypatch.setattr(Run, where, failing)
    path = tmp_path / "cut.h5"
    with pytest.raises(KeyboardInterrupt if where == "launch" else StepTooLargeError):
        simulate(cfg, path, progress=False)
    rf = RunFile(path)
    assert rf.n_frames == 1 + 3
    np.testing.assert_allclose(rf.times, [0.0, 300.0, 600.0, 900.0])
