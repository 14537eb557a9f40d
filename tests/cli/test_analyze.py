"""Tests of ``biofilm-jax analyze`` (biofilm_jax.cli.analyze) on synthetic run files
(biofilm_jax.analysis.synthetic)."""

import json
import os

import numpy as np

from biofilm_jax.analysis import synthetic as S
from biofilm_jax.cli import main as cli_main


def test_coarse_frames_analyze(tmp_path):
    frames, _, _, _ = S.planted_event_frames()
    path = S.write_run(tmp_path / "coarse.h5", frames, 300.0 * np.arange(len(frames)))
    assert cli_main(["analyze", path, "--json"]) == 0


def test_cli_json_keys_and_plots(tmp_path, capsys):
    frames, times, _, _ = S.planted_event_frames(dt=300.0)
    path = S.write_run(tmp_path / "run.h5", frames, times, n_div=[0] * 2 + [1] * 8)
    out = tmp_path / "plots"
    assert cli_main(["analyze", path, "--json", "--plots", str(out)]) == 0
    cap = capsys.readouterr()
    s = json.loads(cap.out)
    for key in ("t", "n_alive", "n_removed", "n_born", "n_surface", "vertical_fraction",
                "t_onset", "radius", "expansion_speed", "pnz_hist", "mean_avalanche_size"):
        assert key in s, key
    assert s["t"] == times.tolist() and s["n_alive"][:3] == [3, 3, 4]
    assert s["n_born"] == [1, 1] + [3] * 8
    assert len(s["pnz_hist"]["counts"]) == 20 and sum(s["pnz_hist"]["counts"]) == 4
    assert s["t_onset"] == 600.0                               # C (vertical) appears at frame 2
    assert set(s["expansion_speed"]) >= {"speed_um_per_h", "window_h", "window_s"}
    assert not s["frame_interval_ok"] and "300 s" in s["warnings"][0] and "warning" in cap.err
    from biofilm_jax.viz.analysis import FIGURES

    assert sorted(os.listdir(out)) == sorted(FIGURES)
    assert all(os.path.getsize(out / f) > 5000 for f in FIGURES)
    # text summary; errors
    assert cli_main(["analyze", path, "--no-forces"]) == 0
    assert "expansion speed" in capsys.readouterr().out
    assert cli_main(["analyze", str(tmp_path / "missing.h5")]) == 2
    assert cli_main(["analyze", path, "--fit-window-h", "3,1"]) == 2
    (tmp_path / "bad.h5").write_text("not hdf5")
    assert cli_main(["analyze", str(tmp_path / "bad.h5")]) == 2
