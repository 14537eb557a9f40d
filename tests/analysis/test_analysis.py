"""Tests of the analyses of a run (biofilm_jax.analysis) on synthetic frames with known
answers (biofilm_jax.analysis.synthetic); the command line is tested in tests/cli/test_analyze.py."""

import json
import math
import warnings

import numpy as np
import pytest

from biofilm_jax import analysis as A
from biofilm_jax.analysis import synthetic as S
from biofilm_jax.params import default_params

R = 0.8
H = 3600.0


# -- classification, counts ---------------------------------------------------------------
def test_surface_vertical_and_counts():
    r = [[0, 0, R - 0.03], [3, 0, R + 0.4], [6, 0, 0.5 * 2.0 + R - 0.05], [9, 0, 3.0]]
    n = [[1, 0, 0], [1, 0, 0], [0, 0, -1], [0, 0, 1]]      # n_z = −1 is vertical too
    l = [2.0, 2.0, 2.0, 2.0]
    c = S.cells(r, n, l)
    assert A.surface_cells(c["r"], c["n"], c["l"], R).tolist() == [True, False, True, False]
    assert A.vertical_cells(c["n"]).tolist() == [False, False, True, True]
    fc = A.frame_counts(c, R)
    assert fc == {"n_alive": 4, "n_surface": 2, "n_detached": 2, "n_vertical": 1,
                  "n_horizontal": 1, "vertical_fraction": 0.5}


def test_n_born_counts_every_id():
    # one founder, 3 divisions: ids 0 → (1, 2), 1 → (3, 4), 2 → (5, 6): 7 ids ever
    assert A.n_born(1, [0, 1, 3]).tolist() == [1, 3, 7]


def test_pnz_histogram_known():
    nz = np.array([0.01, 0.02, 0.51, 0.99, 0.999, -0.97])
    n = np.column_stack([np.sqrt(1 - nz**2), 0 * nz, nz])
    mask = np.array([1, 1, 1, 1, 1, 0], bool)
    density, counts, edges = A.pnz_histogram(n, mask, bins=20)
    assert counts.sum() == 5 and counts[0] == 2 and counts[10] == 1 and counts[19] == 2
    assert np.isclose((density * np.diff(edges)).sum(), 1.0)
    assert len(edges) == 21 and edges[0] == 0 and edges[-1] == 1


# -- radial densities, edge, core ----------------------------------------------------------
def test_ring_of_vertical_cells_gives_rho_v():
    centre = np.array([5.0, -3.0])
    rv, nv, lv = S.ring(centre, 9.0, 60)
    r = np.vstack([rv, [[*centre, R - 0.05]]])
    n = np.vstack([nv, [[1.0, 0, 0]]])
    l = np.r_[lv, 1.0]
    d = A.radial_densities(r, n, l, R, dr=2.0, r_max=14.0)
    assert np.allclose(d["centre"], centre)
    expect_v = np.zeros(7)
    expect_v[4] = 60 / (np.pi * (10.0**2 - 8.0**2))           # annulus [8, 10) μm
    expect_h = np.zeros(7)
    expect_h[0] = 1 / (np.pi * 2.0**2)
    assert np.allclose(d["rho_v"], expect_v, rtol=1e-12)
    assert np.allclose(d["rho_h"], expect_h, rtol=1e-12)
    assert d["vertical_fraction"][4] == 1.0 and d["vertical_fraction"][0] == 0.0
    assert np.isnan(d["vertical_fraction"][2])


def test_edge_radius_is_farthest_footprint_point():
    # a radial horizontal cell at distance 10: edge = 10 + ℓ/2 + R; symmetric partner
    r = np.array([[10.0, 0, R - 0.03], [-10.0, 0, R - 0.03]])
    n = np.array([[1.0, 0, 0], [1.0, 0, 0]])
    l = np.array([2.0, 2.0])
    assert math.isclose(A.edge_radius(r, n, l, R), 10 + 1.0 + R, rel_tol=1e-12)


def test_core_radius_interpolates_the_crossing():
    r_mid = np.array([1.0, 3.0, 5.0, 7.0, 9.0])
    f = np.array([1.0, 0.9, 0.7, 0.3, 0.0])
    assert math.isclose(A.core_radius(r_mid, f), 5.0 + 0.2 / 0.4 * 2.0)
    assert A.core_radius(r_mid, np.zeros(5)) == 0.0
    assert A.onset_time([0, 10, 20, 30], [0, 0.04, 0.05, 0.2]) == 20.0
    assert A.onset_time([0, 10], [0, 0.01]) is None


def test_expanding_colony_gives_set_speed(tmp_path):
    times = np.arange(0, 6 * H + 1, 600.0)
    frames = S.expanding_frames(2.5, times)
    radius = [A.edge_radius(f["r"], f["n"], f["l"], R) for f in frames]
    assert np.allclose(radius, 3.0 + 2.5 * times / H, rtol=1e-12)
    s = A.expansion_speed(times, radius)
    assert math.isclose(s["speed_um_per_h"], 2.5, rel_tol=1e-9)
    assert s["window_h"] == [3.0, 6.0] and s["n_frames"] == 19
    # through the whole pipeline and the CLI (no forces: quick), with a fit window
    path = S.write_run(tmp_path / "expand.h5", frames, times)
    a = A.analyze_run(path, forces=False, fit_window=(H, 4 * H))
    assert math.isclose(a.speed["speed_um_per_h"], 2.5, rel_tol=1e-9)
    assert a.speed["window_h"] == [1.0, 4.0]
    assert np.allclose(a.vertical_fraction, 40 / 52)
    assert a.t_onset == 0.0


# -- contact forces --------------------------------------------------------------------
def test_contact_force_is_hertz_and_newton3():
    p = default_params("quasi3d")
    delta, l = 0.1, 2.0
    r = np.array([[0.0, 0.0, R], [0.0, 2 * R - delta, R]])     # parallel, side by side
    n = np.array([[1.0, 0, 0], [1.0, 0, 0]])
    f = A.cell_contact_forces(S.cells(r, n, [l, l]), p)
    F = 2.5 * float(p.E0) * math.sqrt(R) * delta**1.5        # −dE/dδ of S6
    assert f["pairs"].tolist() == [[0], [1]]
    assert np.allclose(f["f_pair"][0], [0.0, -F, 0.0], rtol=1e-6, atol=1e-9)
    assert np.allclose(f["f_net"][1], -f["f_net"][0], rtol=1e-12, atol=1e-12)
    assert np.allclose(f["f_inplane_sum"], F, rtol=1e-6)
    assert np.allclose(f["pressure"], F / (2 * l + 2 * np.pi * R), rtol=1e-6)
    assert np.allclose(A.footprint_perimeter(np.array([[0, 0, 1.0]]), [2.0], R), 2 * np.pi * R)


def test_kdtree_pairs_find_every_contact(rng):
    from biofilm_jax.physics.energy import all_pairs

    p = default_params("quasi3d")
    M = 120
    r = np.column_stack([rng.uniform(0, 12, (M, 2)), np.full(M, R - 0.03)])
    ang = rng.uniform(0, 2 * np.pi, M)
    n = np.column_stack([np.cos(ang), np.sin(ang), rng.uniform(-0.3, 0.3, M)])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    l = rng.uniform(1.0, 3.6, M)
    c = S.cells(r, n, l)
    fk = A.cell_contact_forces(c, p)
    fa = A.cell_contact_forces(c, p, pairs=np.asarray(all_pairs(M)))
    assert fk["pairs"].shape[1] > 50
    assert np.array_equal(fk["pairs"], fa["pairs"])
    assert np.allclose(fk["f_net"], fa["f_net"], rtol=1e-10, atol=1e-10)
    d = A.force_chains(c, p, forces=fk)
    assert d["segments"].shape == (fk["pairs"].shape[1], 2, 2)


# -- reorientation events --------------------------------------------------------------
def test_planted_force_peak_gives_t_r(tmp_path):
    p = default_params("quasi3d")
    frames, times, deltas, l = S.planted_event_frames()
    tab = A.track_table(frames, p)
    ev = A.reorientation_events(tab)
    assert ev["id"].tolist() == [10]
    assert ev["t_r"][0] == times[4] and ev["k_r"][0] == 4 and ev["t_cross"][0] == times[7]
    F = 2.5 * float(p.E0) * math.sqrt(R) * 0.12**1.5
    assert math.isclose(ev["F_r"][0], F, rel_tol=1e-6)
    assert math.isclose(ev["p_r"][0], F / (2 * l + 2 * np.pi * R), rel_tol=1e-6)
    assert np.allclose(ev["r"][0], [0, 0, R - 0.03]) and ev["l"][0] == l
    # through the run file and analyze_run: 30-s frames, no warning
    path = S.write_run(tmp_path / "event.h5", frames, times)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a = A.analyze_run(path)
    assert a.frame_warning is None and a.events["t_r"].tolist() == [times[4]]
    s = a.summary()
    assert s["n_reorientation_events"] == 1 and s["mean_avalanche_size"] == 1.0


def test_coarse_frames_warn():
    assert A.check_frame_interval([0, 30, 60], warn=False) is None
    with pytest.warns(A.FrameIntervalWarning, match="300 s"):
        A.check_frame_interval([0, 300, 600])


# -- avalanches ------------------------------------------------------------------------
def test_planted_clusters_give_planted_avalanche_sizes():
    l_f, t_f = 3.6, 300.0
    planted = [1, 2, 3, 5, 8, 1, 4, 2]
    xy, t = [], []
    for c, size in enumerate(planted):
        for i in range(size):            # a chain: neighbours 0.4 ℓ_f and 0.3 t_f apart
            xy.append([40.0 * c + 0.4 * l_f * i, 0.0])
            t.append(1000.0 * c + 0.3 * t_f * i)
    labels, sizes = A.avalanches(np.array(xy), np.array(t), l_f, t_f)
    assert sorted(sizes.tolist()) == sorted(planted)
    assert len(set(labels[:1])) == 1 and sizes.sum() == len(t)
    # close in space but not in time, close in time but not in space: not linked
    assert A.avalanches(np.zeros((2, 2)), np.array([0.0, 1.01 * t_f]), l_f, t_f)[1].tolist() == [1, 1]
    assert A.avalanches(np.array([[0, 0], [1.01 * l_f, 0]]), np.zeros(2), l_f, t_f)[1].tolist() == [1, 1]


def test_exponential_scale_of_geometric_sizes(rng):
    N0 = 1.8
    q = math.exp(-1 / N0)
    sizes = rng.geometric(1 - q, 200_000)
    assert abs(A.exponential_scale(sizes) - N0) / N0 < 0.02
    assert A.exponential_scale(np.ones(10, int)) == 0.0


def test_null_model_of_isotropic_pattern_matches_pattern(rng):
    E = 600
    rad = 20.0 * np.sqrt(rng.uniform(0, 1, E))
    ang = rng.uniform(0, 2 * np.pi, E)
    centre = np.array([3.0, -2.0])
    xy = centre + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    t = rng.uniform(0, 4 * H, E)
    re, te = np.arange(0, 41, 5.0), np.arange(0, 4 * H + 1, 1800.0)
    P = A.joint_radial_distribution(*A.pair_separations(xy, t), re, te)
    Pn = A.joint_radial_distribution(*A.null_pair_separations(xy, t, centre), re, te)
    big = Pn > 0.05 * Pn.max()
    rel = np.abs(P[big] / Pn[big] - 1)
    assert rel.mean() < 0.04 and rel.max() < 0.15
    # and avalanche sizes of the pattern and of its null model agree
    sz = A.avalanches(xy, t, 3.6, 300.0)[1]
    nsz = A.null_avalanche_sizes(xy, t, centre, 3.6, 300.0)
    assert abs(sz.mean() - nsz.mean()) < 0.1 * nsz.mean()


def test_clustered_pattern_exceeds_null_and_t_f_is_measured(rng):
    # 80 bursts of 4 events within 1.5 μm and 120 s, bursts spread over a disc and 8 h
    B, k = 80, 4
    rad = 25.0 * np.sqrt(rng.uniform(0, 1, B))
    ang = rng.uniform(0, 2 * np.pi, B)
    cxy = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    ct = rng.uniform(0, 8 * H, B)
    xy = np.repeat(cxy, k, 0) + rng.uniform(-0.75, 0.75, (B * k, 2))
    t = np.repeat(ct, k) + rng.uniform(0, 120.0, B * k)
    a = A.avalanche_analysis({"r": np.column_stack([xy, np.zeros(len(t))]), "t_r": t},
                             np.zeros(2), 3.6, dt_bin=30.0)
    assert a["P"][0, 0] > 5 * a["P_null"][0, 0]
    # Δt within a burst is triangular on [0, 120 s]: 1 − 1/e of it lies below 47 s
    assert a["t_f_measured"] and 25.0 < a["t_f"] < 80.0
    assert a["mean_size"] > 2.0 and a["null_mean_size"] < 1.5


# -- one source for each rule; run files and their config ----------------------------------
def test_surface_and_vertical_rules_are_the_physics_ones(rng):
    from biofilm_jax.physics import surface

    M = 200
    r = np.column_stack([rng.uniform(-5, 5, (M, 2)), rng.uniform(0.0, 3.0, M)])
    n = rng.normal(size=(M, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    l = rng.uniform(1.0, 3.6, M)
    s = A.surface_cells(r, n, l, R)
    assert 0 < s.sum() < M
    assert np.array_equal(s, surface.touches_surface(r, n, l, R))
    assert np.array_equal(A.vertical_cells(n), surface.is_vertical(n))
    assert A.VERTICAL_NZ is surface.VERTICAL_NZ


def test_params_from_config_full_and_partial():
    from biofilm_jax.config import config_to_dict, parse_config

    cfg = parse_config({"model": {"mode": "full3d"}, "params": {"R_um": 0.7, "l0_um": 1.2}})
    p = A.params_from_config(json.loads(json.dumps(config_to_dict(cfg))))   # as stored
    assert p.to_dict() == cfg.params.to_dict()
    q = A.params_from_config({"mode": "quasi3d", "params": {"R": 0.9}})
    d = default_params("quasi3d").to_dict()
    assert q.R == 0.9 and q.l0 == d["l0"] and q.eta0 == d["eta0"]
    assert A.params_from_config({}).to_dict() == pytest.approx(d)


def test_open_run_errors_are_typed(tmp_path):
    from biofilm_jax.errors import RunFileError

    with pytest.raises(RunFileError, match="no such run file"):
        A.open_run(str(tmp_path / "missing.h5"))
    (tmp_path / "bad.h5").write_text("not hdf5")
    with pytest.raises(RunFileError, match="not a readable run file"):
        A.open_run(str(tmp_path / "bad.h5"))
    empty = S.write_run(tmp_path / "empty.h5", [])
    with pytest.raises(RunFileError, match="has no frames"):
        A.analyze_run(empty)
    path = S.write_run(tmp_path / "one.h5", [S.two_cells()])
    assert A.open_run(path).n_frames == 1
