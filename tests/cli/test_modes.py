"""``biofilm-jax modes``: a frame's softest modes, the events' ranks, one-line errors.

The numbers behind it are tested in tests/analysis/test_modes.py; here the command
must print them for a known frame — eight isolated flat cells at rest, one shorter
than ℓ_c, whose tilt is then the only negative direction, with eigenvalue
b3(ℓ)·(2/ℓ)² (the corrected S40 closed form, the tilt in units of the end
displacement) — and stop on bad input with one line and exit status 2.
"""

import json

import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.analysis.synthetic import cells, planted_event_frames, write_run
from biofilm_jax.cli import main as cli_main
from biofilm_jax.models import stability as st
from biofilm_jax.params import default_params


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    p = default_params("quasi3d", dtype=jnp.float64)
    z0 = float(p.R - p.delta0)
    ls = [2.0] * 8
    ls[5] = 0.4
    r = [[6.0 * i, 0.0, z0] for i in range(8)]
    fr = cells(r, [[1.0, 0.0, 0.0]] * 8, ls, list(range(20, 28)))
    path = tmp_path_factory.mktemp("modes") / "iso.h5"
    return write_run(path, [fr, fr], times=[0.0, 30.0]), p


def test_frame_json(capsys, run_file):
    path, p = run_file
    assert cli_main(["modes", path, "--frame", "0", "--n-modes", "1", "--n-iter", "32", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    R, E, S0 = (float(x) for x in (p.R, p.E_surface, p.Sigma0))
    assert out["eigenvalues"][0] == pytest.approx(float(st.b3_S40(0.4, R, E, S0)) * (2 / 0.4) ** 2, rel=1e-6)
    assert out["top_cells"][0]["id"] == 25 and out["top_cells"][0]["weight"] == pytest.approx(1.0)


def test_events_on_a_planted_event(capsys, tmp_path):
    frames, times, _, _ = planted_event_frames(dt=30.0)
    path = write_run(tmp_path / "ev.h5", frames, times=times)
    assert cli_main(["modes", path, "--events", "--n-iter", "32", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_events_run"] == 1 and out["n_events"] == 1
    assert 0 < out["modes"]["mean_pct"] < 1


@pytest.mark.parametrize("argv, words", [
    (["--frame", "5"], "--frame 5 is not allowed"),
    (["--dofs", "xy"], "--dofs 'xy' is not allowed"),
    (["--n-iter", "0"], "--n-iter 0 is not allowed"),
])
def test_bad_input_one_line(capsys, run_file, argv, words):
    path, _ = run_file
    assert cli_main(["modes", path, *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and len(err.splitlines()) == 1


def test_coarse_frames_and_missing_file(capsys, tmp_path):
    fr = cells([[0.0, 0.0, 0.77]], [[1.0, 0.0, 0.0]], [2.0])
    path = write_run(tmp_path / "coarse.h5", [fr, fr], times=[0.0, 600.0])
    assert cli_main(["modes", path, "--events"]) == 2
    assert "coarser than 30 s" in capsys.readouterr().err
    assert cli_main(["modes", str(tmp_path / "none.h5")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert np.isfinite(0.0)
