"""Tests of ``biofilm-jax render`` (biofilm_jax.cli.render) on synthetic run files
(biofilm_jax.analysis.synthetic)."""

import pytest

pytest.importorskip("matplotlib")

from biofilm_jax.analysis import synthetic as S  # noqa: E402
from biofilm_jax.cli import main as cli_main  # noqa: E402


def test_cli_writes_default_png(tmp_path, capsys):
    path = S.write_run(tmp_path / "run.h5", [S.two_cells(), S.two_cells(1.0)])
    assert cli_main(["render", path, "--views", "top"]) == 0
    assert (tmp_path / "run_frame1.png").stat().st_size > 1000
    assert cli_main(["render", path, "--frame", "0", "--out", str(tmp_path / "a.png")]) == 0
    assert (tmp_path / "a.png").stat().st_size > 1000


def test_cli_missing_file(tmp_path, capsys):
    assert cli_main(["render", str(tmp_path / "nope.h5")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "nope.h5" in err


def test_cli_frame_out_of_range(tmp_path, capsys):
    path = S.write_run(tmp_path / "run.h5", [S.two_cells(), S.two_cells(1.0)])
    assert cli_main(["render", path, "--frame", "7"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "out of range" in err
    assert not list(tmp_path.glob("*.png"))


def test_cli_invalid_file_and_views(tmp_path, capsys):
    bad = tmp_path / "bad.h5"
    bad.write_text("not hdf5")
    assert cli_main(["render", str(bad)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    path = S.write_run(tmp_path / "run.h5", [S.two_cells()])
    assert cli_main(["render", path, "--views", "side"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
