"""The seed's central result, from the simulator: a vertical core and a horizontal rim.

Fast version: quasi-3D to 5 h (a few hundred cells, float32).  Slow version
(``-m slow``): the default 10-hour run of configs/default.toml.

Checks (Fig. 1 and Supplementary Fig. 2 of the seed): the vertical fraction of
surface cells is zero while the colony is small and rises after an onset;
vertical cells sit at the centre (their mean distance from the colony centre is
well below that of horizontal cells); P(n_z) of surface cells is bimodal, with
most cells near n_z = 0 or n_z = 1 and few in between.
"""

from pathlib import Path

import numpy as np
import pytest

from biofilm_jax.config import load_config
from biofilm_jax.io import RunFile
from biofilm_jax.sim.run import simulate, summarize_cells

DEFAULT = Path(__file__).resolve().parents[2] / "configs" / "default.toml"


def check_verticalization(path):
    rf = RunFile(path)
    R = rf.config["params"]["R"]
    vf = np.array([summarize_cells(rf.frame(k), R)["vertical_fraction"] for k in range(rf.n_frames)])
    early = rf.times < 2.5 * 3600
    assert np.all(vf[early] == 0.0), "cells stood up in a colony of a few cells"
    assert vf[-1] > 0.15
    onset = rf.times[np.argmax(vf >= 0.05)]
    assert 2.5 * 3600 <= onset <= 6 * 3600
    f = rf.frame(-1)
    r, n, l = f["r"], f["n"], f["l"]
    surface = r[:, 2] - 0.5 * l * np.abs(n[:, 2]) < R
    r, nz = r[surface], np.abs(n[surface, 2])
    centre = r[:, :2].mean(0)
    dist = np.hypot(*(r[:, :2] - centre).T)
    vertical = nz > 0.5
    assert dist[vertical].mean() < 0.7 * dist[~vertical].mean()
    hist, _ = np.histogram(nz, bins=10, range=(0, 1))
    assert hist[0] + hist[-1] > 3 * hist[3:7].sum()  # bimodal: peaks at 0 and 1
    return onset, vf[-1], len(nz)


def test_vertical_core_and_horizontal_rim_small(tmp_path):
    cfg = load_config(DEFAULT, ["run.t_end_h=5.5", "run.frame_interval_min=15"])
    path = tmp_path / "v.h5"
    simulate(cfg, path, progress=False)
    check_verticalization(path)


@pytest.mark.slow
def test_vertical_core_and_horizontal_rim_default_run(tmp_path):
    cfg = load_config(DEFAULT)
    path = tmp_path / "default.h5"
    simulate(cfg, path, progress=False)
    onset, final, n_surface = check_verticalization(path)
    assert n_surface > 300
