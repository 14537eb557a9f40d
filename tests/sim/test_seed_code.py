"""The authors' code as a parameter set (issue 14): the founder of length 2R, the torque
noise, and a code-units run end to end (run, analyze, render)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.cli import main
from biofilm_jax.config import load_config
from biofilm_jax.io import RunFile
from biofilm_jax.sim.colony import StepOptions, simulate_dense, torque_noise_forces
from biofilm_jax.sim.run import initial_carry
from biofilm_jax.sim.state import make_state

jax.config.update("jax_enable_x64", True)

SEED = "configs/seed_code.toml"


def test_founder_has_cylinder_length_2R_at_rest_height():
    cfg = load_config(SEED)
    c = initial_carry(cfg, jnp.float64, 8, jax.random.PRNGKey(0)).cells
    assert float(c.l[0]) == 2.0 and bool(c.alive[0]) and int(c.alive.sum()) == 1
    np.testing.assert_array_equal(np.asarray(c.n[0]), [1.0, 0.0, 0.0])
    assert float(c.r[0, 2]) == pytest.approx(1.0 - (0.1 / 4) ** (2 / 3), rel=1e-14)
    # the default is ℓ0
    d = load_config("configs/default.toml")
    assert float(initial_carry(d, jnp.float64, 8, jax.random.PRNGKey(0)).cells.l[0]) == 1.0


def _cells(ids, alive):
    m = len(ids)
    st = make_state(np.zeros((m, 3)), np.tile([1.0, 0, 0], (m, 1)), np.ones(m), 1.0, dtype=jnp.float64)
    return st.replace(id=jnp.asarray(ids, jnp.int32), alive=jnp.asarray(alive))


def test_torque_noise_is_bounded_keyed_by_id_and_step():
    key = jax.random.PRNGKey(3)
    c = _cells([5, 9, 2, 7], [True, True, True, False])
    a = np.asarray(torque_noise_forces(key, 0.3, 0.01, c, 5e-9))
    assert np.all(np.abs(a) <= 5e-9) and np.all(a[3] == 0) and np.all(a[:3] != 0)
    # the same cells in other slots get the same draws (keyed by id, not slot)
    perm = [2, 0, 1, 3]
    cp = _cells([2, 5, 9, 7], [True, True, True, False])
    np.testing.assert_array_equal(np.asarray(torque_noise_forces(key, 0.3, 0.01, cp, 5e-9)), a[perm])
    # redrawn every step; the same step gives the same draws
    b = np.asarray(torque_noise_forces(key, 0.31, 0.01, c, 5e-9))
    assert not np.allclose(a[:3], b[:3], rtol=1e-3, atol=0)
    np.testing.assert_array_equal(np.asarray(torque_noise_forces(key, 0.3 + 1e-12, 0.01, c, 5e-9)), a)
    # many draws fill ±amplitude uniformly
    many = np.asarray(torque_noise_forces(key, 0.0, 0.01, _cells(np.arange(400), np.ones(400, bool)), 1.0))
    assert many.min() < -0.9 and many.max() > 0.9 and abs(many.mean()) < 0.05


def test_noise_breaks_the_symmetry_of_a_straight_chain():
    """division_angle_sd = 0: without noise a founder along x and its daughters keep
    n_y = 0 exactly; with the seed code's ±5e-9 they do not (and the default is no noise)."""
    assert StepOptions().torque_noise == 0.0
    cfg = load_config(SEED)
    params = cfg.params.astype(jnp.float64)
    key = jax.random.PRNGKey(0)
    carry = initial_carry(cfg, jnp.float64, 8, key)
    out = {}
    for amp in (0.0, 5e-9):
        opts = StepOptions(mode="quasi3d", scheme="semi_implicit", torque_noise=amp)
        c = simulate_dense(carry, params, jnp.float64(0.005), key, 160, opts)
        assert int(c.status) == 0 and int(c.cells.alive.sum()) == 2  # divided once (~0.64)
        out[amp] = np.abs(np.asarray(c.cells.n)[np.asarray(c.cells.alive), 1]).max()
    assert out[0.0] == 0.0
    assert out[5e-9] > 0.0


def test_code_units_end_to_end(tmp_path, capsys):
    """run → analyze → render of a short code-units run print times in code units (not
    "0.00 h") and the run file keeps the config's units."""
    out = tmp_path / "seed.h5"
    rc = main(["run", SEED, "--out", str(out), "--quiet", "--set", "run.t_end=0.3",
               "--set", "run.scheme=semi_implicit", "--set", "run.dt=0.005"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "simulated time          0.300 t.u." in text and " h\n" not in text
    rf = RunFile(out)
    assert rf.config["units"] == "code" and rf.n_frames == 4
    np.testing.assert_allclose(rf.times, [0.0, 0.1, 0.2, 0.3], atol=1e-12)
    assert main(["analyze", str(out), "--no-forces"]) == 0
    text = capsys.readouterr().out
    assert "(0 – 0.30 t.u., every 0.1 t.u.)" in text and "l.u." in text and " h" not in text.split("\n")[1]
    # resume in the run's own time unit; hours are refused with one line
    assert main(["resume", str(out), "--quiet", "--t-end-h", "1"]) == 2
    assert "use --t-end" in capsys.readouterr().err
    assert main(["resume", str(out), "--quiet", "--t-end", "0.4"]) == 0
    assert "simulated time          0.400 t.u." in capsys.readouterr().out
    assert RunFile(out).n_frames == 5
    png = tmp_path / "f.png"
    assert main(["render", str(out), "--out", str(png), "--views", "top"]) == 0
    assert "t = 0.40 t.u." in capsys.readouterr().out and png.stat().st_size > 0


def test_code_units_chunking_does_not_change_the_noise(tmp_path):
    """The noise is keyed by step and id: frames of 0.05 and of 0.1 give the same cells
    at t = 0.2 (bit for bit)."""
    from biofilm_jax.sim.run import simulate

    cfg = load_config(SEED, ["run.t_end=0.2", "run.scheme=semi_implicit", "run.dt=0.005"])
    a = simulate(cfg, None, progress=False)
    b = simulate(dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, frame_interval=0.05)), None,
                 progress=False)
    for k in ("r", "n", "l", "id"):
        np.testing.assert_array_equal(a.cells[k], b.cells[k])
    assert np.abs(a.cells["n"][:, 1]).max() > 0
