"""``biofilm-jax stability``: JSON rows, the table and its plot, one-line errors.

The numbers behind it (`models.stability.threshold_table`, `stability_rows`) are
tested against independent oracles in tests/models/test_stability.py; here the
command must print them unchanged, mark missing thresholds as such, and report a
bad ``--lengths`` or config in one line with exit code 2.
"""

import jax.numpy as jnp
import pytest

from biofilm_jax.cli import main as cli_main
from biofilm_jax.models import stability as st
from biofilm_jax.params import default_params

LENGTHS = [0.5, 1.0, 1.5, 2.0, 2.6]


@pytest.fixture(scope="module")
def table():
    """The thresholds for the seed's parameters (the CLI's default config)."""
    return st.threshold_table(LENGTHS, default_params("full3d", dtype=jnp.float64))


def test_cli_json_rows(capsys, table):
    import json

    assert cli_main(["stability", "--lengths", ",".join(map(str, LENGTHS)), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    rows = out["rows"]
    assert [r["l"] for r in rows] == LENGTHS
    for key in ("l", "p_t", "p_t_S36", "p_z", "b3", "tau_t", "tau_t_S42", "tau_peel_fixed",
                "tau_peel_free"):
        assert all(key in r for r in rows)
    short, one = rows[0], rows[1]
    assert short["p_t"] is None and short["tau_t"] is None and short["tau_peel_free"] is None
    assert short["flat_stable"] is False and "unstable" in short["notes"][0]
    assert short["b3"] < 0
    assert one["p_t"] == pytest.approx(table["p_t"][1], rel=1e-12)
    assert one["p_t_S36"] == pytest.approx(float(st.p_t_S36_printed(1.0, 0.8, out["params"][
        "E_surface"], out["params"]["Sigma0"])), rel=1e-12)
    assert one["tau_t"] == pytest.approx(2 * one["b3"] * out["params"]["delta0"], rel=1e-9)


def test_cli_table_and_plot(capsys, tmp_path):
    png = tmp_path / "thr.png"
    assert cli_main(["stability", "--lengths", "0.5,2.0", "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "unstable" in text and "τ_peel" in text and png.stat().st_size > 10_000


@pytest.mark.parametrize("bad", ["1.0,abc", "1.0,-2", "", "1.0,,2", "nan"])
def test_cli_bad_lengths_one_line(capsys, bad):
    assert cli_main(["stability", "--lengths", bad, "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("biofilm-jax: error: --lengths")


def test_cli_bad_config_one_line(capsys, tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[params]\nR_um = -1.0\n")
    assert cli_main(["stability", str(cfg), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "R_um" in err[0]
    assert cli_main(["stability", str(tmp_path / "missing.toml")]) == 2
