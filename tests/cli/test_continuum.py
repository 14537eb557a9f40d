"""``biofilm-jax continuum`` and ``continuum-phase``: JSON out, a plot, one-line errors.

The numbers behind them are tested in tests/models/test_continuum.py and the config
parser in tests/test_config.py; here the commands must run a small config, print the
measurements, write the plot, and report a bad config in one line with exit code 2.
"""

import argparse
import json

import jax
import pytest

jax.config.update("jax_enable_x64", True)

from biofilm_jax.cli import continuum as continuum_cli  # noqa: E402


def test_cli_json_and_error(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="biofilm-jax")
    continuum_cli.register(parser.add_subparsers())
    f = tmp_path / "small.toml"
    f.write_text("[continuum]\nbeta = 2.5\nxi = 0.5\nrho_t = 1.5\n"
                 "[continuum.numerics]\ndx = 0.2\nt_final = 10.0\nlength = 14.0\n")
    args = parser.parse_args(["continuum", str(f), "--json", "--plot", str(tmp_path / "a.png")])
    assert args.func is continuum_cli.cmd_continuum
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("c_star", "c_star_front", "periphery_width", "interior_decay_rate", "plateau",
              "regime", "inputs", "kappa"):
        assert k in out
    assert out["regime"] == "isobaric" and out["inputs"]["beta"] == 2.5
    assert out["c_star"] == pytest.approx(out["c_star_front"], rel=2e-2)
    assert (tmp_path / "a.png").stat().st_size > 1000
    bad = tmp_path / "bad.toml"
    bad.write_text("[continuum]\nbeta = 0\nxi = 0.5\nrho_t = 1.5\n")
    from biofilm_jax.cli import main  # a handler raises ConfigError; cli.main prints it

    assert main(["continuum", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("biofilm-jax continuum: error:")
    assert "continuum.beta = 0" in err and "\n" not in err
    args = parser.parse_args(["continuum-phase", "--plot", "x.png"])
    assert args.func is continuum_cli.cmd_continuum_phase


def test_cli_run_failure_one_line(tmp_path, capsys):
    """A run that fails (here: the edge reaches the end of a short domain) exits 1 with
    the `ContinuumError` message on one line."""
    parser = argparse.ArgumentParser(prog="biofilm-jax")
    continuum_cli.register(parser.add_subparsers())
    f = tmp_path / "short.toml"
    f.write_text("[continuum]\nbeta = 2.5\nxi = 0.5\nrho_t = 1.5\n"
                 "[continuum.numerics]\ndx = 0.2\nt_final = 10.0\nlength = 4.0\n")
    assert continuum_cli.cmd_continuum(parser.parse_args(["continuum", str(f)])) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("biofilm-jax continuum: run failed: the edge reached the end")
    assert "\n" not in err
