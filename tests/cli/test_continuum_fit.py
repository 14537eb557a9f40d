"""Tests of ``biofilm-jax continuum-fit`` (biofilm_jax.cli.continuum_fit): bad input is
one line, never a traceback; the slow test runs the whole command on a small run."""

import json

import numpy as np
import pytest

from biofilm_jax.analysis import synthetic as S
from biofilm_jax.cli import main as cli_main


def _one_line_error(capsys):
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err and "error" in err
    return err


def test_missing_wrong_and_short_files_are_one_line(tmp_path, capsys):
    """A missing file, a file that is not HDF5, a run with too few frames (3 < 12) and a
    reversed --window-h each exit 2 with one line naming the problem."""
    assert cli_main(["continuum-fit", str(tmp_path / "missing.h5")]) == 2
    assert "missing.h5" in _one_line_error(capsys)
    (tmp_path / "bad.h5").write_text("not hdf5")
    assert cli_main(["continuum-fit", str(tmp_path / "bad.h5")]) == 2
    _one_line_error(capsys)
    short = S.write_run(tmp_path / "short.h5", S.expanding_frames(2.0, [0.0, 600.0, 1200.0]))
    assert cli_main(["continuum-fit", short, "--no-continuum"]) == 2
    assert "3 frames" in _one_line_error(capsys)
    frames = S.expanding_frames(2.0, 600.0 * np.arange(14))
    ok = S.write_run(tmp_path / "ok.h5", frames)
    assert cli_main(["continuum-fit", ok, "--window-h", "3,1"]) == 2
    assert "--window-h" in _one_line_error(capsys)
    assert cli_main(["continuum-fit", ok, "--window-h", "20,30", "--no-continuum"]) == 2
    assert "fit window" in _one_line_error(capsys)


def test_help_lists_the_command(capsys):
    with pytest.raises(SystemExit):
        cli_main(["continuum-fit", "--help"])
    assert "--plot" in capsys.readouterr().out


@pytest.mark.slow
def test_continuum_fit_on_a_small_run(tmp_path, capsys):
    """configs/small.toml (4 h, ~60 cells): too small for λ (fewer than 3 bins behind the
    ρ_h peak, or a ρ̃0 < 0), so running the continuum is refused in one line; with --no-continuum the
    command prints the table, writes the figure, and its JSON holds a finite α within
    20 % of the division-count rate (independent observable, same window)."""
    run = str(tmp_path / "small.h5")
    assert cli_main(["run", "configs/small.toml", "--out", run, "--quiet"]) == 0
    png, toml = tmp_path / "f.png", tmp_path / "f.toml"
    assert cli_main(["continuum-fit", run, "--toml", str(toml), "--n-boot", "5"]) == 2
    _one_line_error(capsys)                     # a NaN or an out-of-range value, named
    assert not toml.exists()
    assert cli_main(["continuum-fit", run, "--plot", str(png), "--no-continuum",
                     "--n-boot", "20"]) == 0
    assert "λ" in capsys.readouterr().out and png.stat().st_size > 20000
    assert cli_main(["continuum-fit", run, "--json", "--no-continuum", "--n-boot", "5"]) == 0
    d = json.loads(capsys.readouterr().out)
    fit = d["runs"][0]
    assert np.isfinite(fit["alpha"]) and np.isfinite(fit["eta"])
    from biofilm_jax.analysis import continuum_fit as CF, open_run

    rf = open_run(run)
    t0, t1 = (x * 3600 for x in fit["alpha_window_h"])
    m = (rf.times >= t0 - 1) & (rf.times <= t1 + 1)
    born = CF.exponential_rate(rf.times[m], 1 + 2 * rf.n_divisions[m])
    assert fit["alpha"] == pytest.approx(born["rate"], rel=0.2)
