"""Explicit Euler above its stability bound stops with one clear line (issue 16, docs/stress.md).

The bound.  A horizontal cell resting on the surface at penetration δ0 has, per unit
length, the elastic energy E δ² (S8–S9: E_el = E ℓ δ² for n_z = 0) and the adhesion
−Σ0 √(R δ) (S10–S11: a = √(R δ)).  Rest (S13): 2 E δ0 = Σ0 √R / (2 √δ0), i.e.
Σ0 √R = 4 E δ0^{3/2}.  The stiffness per length is 2E from the elastic term and
Σ0 √R δ0^{-3/2} / 4 = E from the adhesion: 3E in all, whatever δ0, R or ℓ.  The vertical
friction per length is η0 (S15; the surface drag η1 acts in the plane only), so the
height mode relaxes at λ = 3E/η0 and explicit Euler, δz ← (1 − λ dt) δz, is stable only
for dt < 2/λ = 2η0/(3E) (the tilt mode's rate, 12/ℓ³ × its ∫s² stiffness, is at most the
same).  configs/default.toml: E = 450/(2 − 2·0.49²) = 296.06 Pa, η0 = 1e-2 × 2e5 Pa·s,
2/λ = 4.5036 s.  Above it the founder's height and tilt oscillate with period 2 and grow
by |1 − λ dt| a step (2.56 at dt = 8 s) until it leaves the surface; before the check,
quasi-3D removed it as "detached" and the run ended with 0 cells and no error.
"""

import dataclasses
import os
import re

import jax.numpy as jnp
import pytest

from biofilm_jax.config import load_config
from biofilm_jax.errors import StepTooLargeError
from biofilm_jax.sim.run import Run, simulate

DEFAULT = os.path.join(os.path.dirname(__file__), "..", "..", "configs", "default.toml")


def euler_config(dt: float, frames: int = 2, steps: int = 100, sets=()):
    """configs/default.toml with explicit Euler at dt (s), ``frames`` frames of ``steps`` steps."""
    frame = steps * dt
    return load_config(DEFAULT, overrides=list(sets) + [
        "run.scheme='euler'", f"run.dt_s={dt!r}", f"run.frame_interval_min={frame / 60!r}",
        f"run.t_end_h={frames * frame / 3600!r}"])


def bound_s(params) -> float:
    """2/λ = 2η0/(3E) (module docstring), s."""
    return 2.0 * float(params.eta0) / (3.0 * float(params.E_surface))


@pytest.mark.parametrize("sets, dt", [
    ([], 8.0),                                  # the table's default row, 1.78 × the bound
    (["params.delta0_over_R=0.001"], 8.0),      # the bound does not depend on δ0
    (["params.l0_um=5.0"], 8.0),                # nor on ℓ
    (["params.Y_Pa=45000.0"], 0.25),            # E × 100: bound 0.045 s, 5.6 × below dt
])
def test_euler_above_its_bound_stops_naming_time_cell_and_bound(sets, dt):
    """Each case of the table's silent blow-ups: a StepTooLargeError naming the time, the
    founder (id 0), the bound 2η0/(3E) to 4 digits and what to change.  The founder
    leaves the surface within ~50 steps (a growth of 2.56 (dt = 8 s) or 10 (0.25 s) a
    step from round-off); the runs have 200."""
    cfg = euler_config(dt, sets=sets)
    with pytest.raises(StepTooLargeError) as err:
        simulate(cfg, None, progress=False)
    msg = str(err.value)
    assert "\n" not in msg
    assert re.search(r"cell id 0 was thrown off the surface at t = [0-9.]+ s", msg), msg
    assert "reduce run.dt_s" in msg and "semi_implicit" in msg
    printed = float(re.search(r"Euler needs dt < ([0-9.e+-]+) s", msg).group(1))
    assert printed == pytest.approx(bound_s(cfg.params), rel=1e-3)
    if not sets:
        assert printed == pytest.approx(4.5036, rel=1e-3)


def test_full3d_euler_above_its_bound_stops_too():
    """Full 3D (configs/full3d.toml, η0 = 20 Pa·s): 2η0/(3E) = 45.04 ms (45.03 in float32), and
    at the config's dt = 0.2 s (4.4 × the bound, a growth of |1 − λ dt| = 7.9 a step) the founder was thrown
    up to z = 1.45 μm (its rest height is 0.768 μm) and floated there: no removal in full 3D,
    no error, a "stable" run of cells in the air.  Now: the cell off the surface at the
    end of the first chunk (200 steps, 40 s) stops the run."""
    full3d = os.path.join(os.path.dirname(DEFAULT), "full3d.toml")
    cfg = load_config(full3d, overrides=["run.scheme='euler'", "run.frame_interval_min=0.33333333333333337",
                                         "run.t_end_min=0.6666666666666667"])
    with pytest.raises(StepTooLargeError, match=r"cell id 0 was off the surface at t = 20 s, thrown up by the "
                                                r"growing oscillation .* dt < 0\.0450[34] s"):
        simulate(cfg, None, progress=False)


def with_a_removal(run: Run):
    """(start, new): the founders' carry and the same carry with one removal logged in
    its event buffers (cell id 0 at t = 100 s), as a chunk that removed a cell leaves it."""
    start = run.founders()
    ev = start.events
    ev = dataclasses.replace(ev, n_rem=jnp.int32(1), rem_id=ev.rem_id.at[0].set(0), rem_t=ev.rem_t.at[0].set(100.0))
    return start, dataclasses.replace(start, events=ev)


@pytest.mark.parametrize("factor", [0.98, 1.02])
def test_the_check_refuses_a_removal_just_above_the_bound_only(factor):
    """`Run.check` on a chunk that removed a cell: silent at 0.98 × 2η0/(3E) (a stable
    step, |1 − λ dt| = 0.96: the removal is the physics), a StepTooLargeError at 1.02 ×
    (|1 − λ dt| = 1.04: the mode grows); no removal, no error at any dt."""
    cfg = euler_config(1.0)
    dt = factor * bound_s(cfg.params)
    cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, dt=dt, frame_interval=100 * dt, t_end=200 * dt))
    run = Run(cfg)
    start, new = with_a_removal(run)
    run.check(start, start, 100)  # nothing removed: never refused
    if factor < 1:
        run.check(start, new, 100)
    else:
        with pytest.raises(StepTooLargeError, match=r"cell id 0 was thrown off the surface at t = 100 s"):
            run.check(start, new, 100)


def test_other_schemes_are_never_refused_for_a_removal():
    """The check is Euler's alone: `semi_implicit` (the default) at 10 × the Euler bound
    with a removal logged passes (its removals are physics, e.g. at η0/η1 = 1e-7)."""
    cfg = euler_config(45.0)
    cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, scheme="semi_implicit"))
    run = Run(cfg)
    start, new = with_a_removal(run)
    run.check(start, new, 100)


def test_euler_below_its_bound_runs_with_its_removals():
    """δ0/R = 0.5, Euler at dt = 2 s (0.44 × the bound): cells are removed (the physics:
    the same ones at every dt ≤ 2 s and with semi_implicit, docs/stress.md) and the run
    ends normally."""
    cfg = euler_config(2.0, frames=27, sets=["params.delta0_over_R=0.5"])  # 1.5 h
    res = simulate(cfg, None, progress=False)
    assert res.summary["n_removed"] > 0
