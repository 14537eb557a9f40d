"""Tests of the pictures and movies of a run (biofilm_jax.viz.render) on synthetic frames
(biofilm_jax.analysis.synthetic); the command line is tested in tests/cli/test_render.py."""

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402

from biofilm_jax.analysis import synthetic as S  # noqa: E402
from biofilm_jax.physics import surface  # noqa: E402
from biofilm_jax.errors import ConfigError, RunFileError  # noqa: E402
from biofilm_jax.viz import render  # noqa: E402

R = 0.8


# -- colour rule -------------------------------------------------------------------------
def test_vertical_classification_and_colors():
    n = np.array([[0.0, 0.0, 1.0],                     # vertical
                  [1.0, 0.0, 0.0],                     # horizontal
                  [np.sqrt(0.75), 0.0, 0.5],           # n_z = 0.5 exactly: horizontal
                  [np.sqrt(1 - 0.51**2), 0.0, 0.51],   # just above: vertical
                  [0.3, 0.0, -np.sqrt(1 - 0.09)]])     # pointing down, |n_z| > 0.5: vertical
    assert render.is_vertical(n).tolist() == [True, False, False, True, True]
    assert np.array_equal(render.is_vertical(n), surface.is_vertical(n))     # the one rule
    assert render.VERTICAL_NZ is surface.VERTICAL_NZ
    c = render.cell_colors(n)
    red, blue = to_rgba(render.COLORS["vertical"]), to_rgba(render.COLORS["horizontal"])
    assert red != blue
    np.testing.assert_allclose(c[[0, 3, 4]], [red] * 3)
    np.testing.assert_allclose(c[[1, 2]], [blue] * 2)
    # red is reddish, blue is bluish
    assert red[0] > red[2] and blue[2] > blue[0]


# -- exact top-view outlines ---------------------------------------------------------------
def _extent_along(poly, d):
    s = poly @ d
    return s.max() - s.min()


def test_stadium_outline_of_horizontal_cell():
    l, phi = 2.3, np.deg2rad(30.0)
    d = np.array([np.cos(phi), np.sin(phi)])
    perp = np.array([-np.sin(phi), np.cos(phi)])
    poly = render.stadium_outlines([[1.0, -2.0, 0.7]], [[d[0], d[1], 0.0]], [l], R)[0]
    # by hand: along the axis ℓ + 2R = 3.9 μm, across 2R = 1.6 μm
    assert _extent_along(poly, d) == pytest.approx(3.9, abs=1e-12)
    assert _extent_along(poly, perp) == pytest.approx(1.6, abs=1e-12)
    assert poly.mean(axis=0) == pytest.approx([1.0, -2.0], abs=1e-12)
    # every vertex lies on the stadium boundary: distance R from the projected segment
    a = np.array([1.0, -2.0]) + 0.5 * l * d
    b = np.array([1.0, -2.0]) - 0.5 * l * d
    t = np.clip((poly - b) @ (a - b) / l**2, 0, 1)
    dist = np.linalg.norm(poly - (b + t[:, None] * (a - b)), axis=1)
    np.testing.assert_allclose(dist, R, atol=1e-12)
    # a stadium, not a rectangle: polygon area ≈ 2Rℓ + πR² (inscribed polygon, slightly less)
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    exact = 2 * R * l + np.pi * R**2
    assert 0.99 * exact < area < exact


def test_stadium_outline_of_tilted_and_vertical_cells():
    th = np.deg2rad(40.0)
    l = 2.0
    polys = render.stadium_outlines([[0, 0, 1.0], [5.0, 5.0, 1.5]],
                                    [[np.cos(th), 0.0, np.sin(th)], [0.0, 0.0, 1.0]],
                                    [l, l], R)
    tilted, vertical = polys
    # tilted: projected length ℓ cos θ = 1.5321 μm, plus 2R along x; 2R along y
    assert _extent_along(tilted, np.array([1.0, 0.0])) == pytest.approx(
        l * np.cos(th) + 2 * R, abs=1e-12)
    assert _extent_along(tilted, np.array([0.0, 1.0])) == pytest.approx(2 * R, abs=1e-12)
    # vertical: a disc of radius R about (5, 5)
    np.testing.assert_allclose(np.linalg.norm(vertical - [5.0, 5.0], axis=1), R, atol=1e-12)
    assert _extent_along(vertical, np.array([1.0, 0.0])) == pytest.approx(2 * R, abs=1e-12)


def test_stadium_outline_rejects_even_arc():
    with pytest.raises(ValueError):
        render.stadium_outlines([[0, 0, 0]], [[1, 0, 0]], [1.0], R, n_arc=12)


# -- the figure --------------------------------------------------------------------------
def test_top_view_draws_outlines_colors_and_height_order():
    # three cells: the highest (vertical) given first, the lowest last
    cells = S.cells([[0.0, 0.0, 2.5], [0.5, 0.0, 0.7], [1.0, 0.5, 0.71]],
                   [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [3.0, 2.0, 1.0])
    fig = render.render_frame({**cells, "t": 7200.0}, R, views=("top",))
    try:
        ax = fig.axes[0]
        (pc,) = [c for c in ax.collections if c.get_gid() == "cells"]
        order = pc.cell_order
        assert order.tolist() == [1, 2, 0]          # heights 1.5, 1.51, 4.8: vertical on top
        expected = render.stadium_outlines(cells["r"], cells["n"], cells["l"], R)
        for path, k in zip(pc.get_paths(), order):
            np.testing.assert_allclose(path.vertices[:len(expected[k])], expected[k])
        face = pc.get_facecolors()
        np.testing.assert_allclose(face[-1], to_rgba(render.COLORS["vertical"]))
        np.testing.assert_allclose(face[:2], [to_rgba(render.COLORS["horizontal"])] * 2)
        assert np.allclose(ax.get_facecolor(), to_rgba(render.COLORS["surface"]))
        assert "t = 2.00 h" in fig._suptitle.get_text()
        assert "N = 3 cells" in fig._suptitle.get_text()
        labels = [t.get_text() for t in ax.texts if t.get_gid() == "scale_bar_label"]
        (bar,) = [p for p in ax.patches if p.get_gid() == "scale_bar"]
        assert labels == [f"{bar.get_width():g} μm"]
    finally:
        plt.close(fig)


def test_scale_bar_and_limits():
    assert render.scale_bar_length(100.0) == 20.0
    assert render.scale_bar_length(16.0) == 3.0
    assert render.scale_bar_length(2.0) == 1.0
    cells = S.two_cells()
    (x0, x1), (y0, y1), (z0, z1) = render.frame_limits(cells, R)
    polys = render.stadium_outlines(cells["r"], cells["n"], cells["l"], R)
    assert x0 < polys[..., 0].min() and x1 > polys[..., 0].max()
    assert y0 < polys[..., 1].min() and y1 > polys[..., 1].max()
    assert x1 - x0 == pytest.approx(y1 - y0)
    assert z1 == pytest.approx(R - 0.1 + 1.0 + 1.0 + R)   # top of the vertical cell


def _pixels_near(img, color, tol=0.06):
    rgb = np.asarray(to_rgba(color)[:3])
    return int(np.sum(np.all(np.abs(img[..., :3] - rgb) < tol, axis=-1)))


def test_render_run_writes_png_with_the_colors(tmp_path):
    path = S.write_run(tmp_path / "two.h5", [S.two_cells()])
    out = tmp_path / "two.png"
    assert render.render_run(path, -1, str(out), views=("top",)) == str(out)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000
    img = plt.imread(str(out))
    assert _pixels_near(img, render.COLORS["vertical"]) > 100
    assert _pixels_near(img, render.COLORS["horizontal"]) > 100
    assert _pixels_near(img, render.COLORS["surface"]) > 1000
    # a frame of horizontal cells only has no red pixels
    only_h = S.cells([[0, 0, 0.7], [0, 3, 0.7]], [[1, 0, 0], [0, 1, 0]], [2.0, 2.0])
    path2 = S.write_run(tmp_path / "h.h5", [only_h])
    out2 = tmp_path / "h.png"
    render.render_run(path2, 0, str(out2))
    img2 = plt.imread(str(out2))
    assert _pixels_near(img2, render.COLORS["vertical"]) == 0
    assert _pixels_near(img2, render.COLORS["horizontal"]) > 100


def test_perspective_view_builds_meshes(tmp_path):
    fig = render.render_frame(S.two_cells(), R, str(tmp_path / "p.png"), views=("perspective",))
    try:
        ax = fig.axes[0]
        assert ax.name == "3d"
        (pc,) = [c for c in ax.collections if c.get_gid() == "cells3d"]
        assert len(pc.get_facecolors()) > 20
    finally:
        plt.close(fig)
    quads, normals = render.capsule_mesh([[0, 0, 1.0]], [[1, 0, 0]], [2.0], R,
                                         n_around=8, n_cap=2)
    assert quads.shape == (1, 5 * 8, 4, 3) and normals.shape == (1, 40, 3)
    pts = quads.reshape(-1, 3)
    # all vertices at distance R from the centre-line segment x ∈ [−1, 1]
    seg = np.stack([np.clip(pts[:, 0], -1.0, 1.0), np.zeros(len(pts)), np.ones(len(pts))], 1)
    np.testing.assert_allclose(np.linalg.norm(pts - seg, axis=1), R, atol=1e-12)
    assert pts[:, 0].max() == pytest.approx(1.0 + R) and pts[:, 0].min() == pytest.approx(-1.8)


def test_render_frame_rejects_bad_input():
    with pytest.raises(ValueError):
        render.render_frame(S.two_cells(), R, views=("side",))
    with pytest.raises(ValueError):
        render.render_frame(S.two_cells(), -1.0)
    with pytest.raises(ConfigError):                  # typed (a ValueError too)
        render.render_frame(S.two_cells(), R, views=("side",))


def test_render_run_bad_files_are_typed(tmp_path):
    with pytest.raises(RunFileError, match="no such run file"):
        render.render_run(str(tmp_path / "nope.h5"), 0, str(tmp_path / "x.png"))
    with pytest.raises(RunFileError, match="has no frames"):
        render.render_run(S.write_run(tmp_path / "empty.h5", []), 0, str(tmp_path / "x.png"))
    assert not list(tmp_path.glob("*.png"))


# -- movie -------------------------------------------------------------------------------
def test_movie_is_written(tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    frames = [S.two_cells(shift=0.5 * k) for k in range(3)]
    path = S.write_run(tmp_path / "m.h5", frames)
    out = tmp_path / "m.mp4"
    assert render.render_movie(path, str(out), fps=5, dpi=50, progress=False) == 3
    assert out.stat().st_size > 1000
    gen = imageio_ffmpeg.read_frames(str(out))
    meta = next(gen)
    w, h = meta["size"]
    assert w % 16 == 0 and h % 16 == 0
    assert sum(1 for _ in gen) == 3


def test_movie_frame_out_of_range(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    path = S.write_run(tmp_path / "m.h5", [S.two_cells()])
    with pytest.raises(IndexError):
        render.render_movie(path, str(tmp_path / "m.mp4"), frames=[0, 5], progress=False)
