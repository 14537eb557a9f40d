"""Tests of the interactive viewer (biofilm_jax.viz.viewer, ``biofilm-jax view``) on a
synthetic run file (biofilm_jax.analysis.synthetic): the page's data against the run,
that it is self-contained, the command line's errors, and the page itself in headless
Chromium (Debian's ``chromium`` driven by Playwright; skipped, with the reason, when
either is missing — nothing is downloaded)."""

import base64
import io
import json
import os
import re
import shutil

import numpy as np
import pytest

from biofilm_jax.analysis import cell_contact_forces, params_from_config
from biofilm_jax.analysis import synthetic as S
from biofilm_jax.cli import main as cli_main
from biofilm_jax.errors import ConfigError, RunFileError
from biofilm_jax.io import RunFile
from biofilm_jax.viz import render, viewer

TIMES = [0.0, 612.5, 1234.25]
COUNTS = [4, 32, 52]


@pytest.fixture
def run(tmp_path):
    return S.write_run(tmp_path / "run.h5", S.lineage_frames(), times=TIMES)


def _decode(s, dtype):
    return np.frombuffer(base64.b64decode(s), dtype=dtype)


# -- the page's data ----------------------------------------------------------------------
def test_data_holds_every_cell_of_every_frame(run):
    d = viewer.viewer_data(run, pressure=False)
    rf = RunFile(run)
    assert d["times"] == TIMES and d["counts"] == COUNTS and d["frames"] == [0, 1, 2]
    r = _decode(d["rows"]["r"], "<f4").reshape(-1, 3)
    n = _decode(d["rows"]["n"], "<f4").reshape(-1, 3)
    cell = _decode(d["rows"]["cell"], "<i4")
    ids = _decode(d["cells"]["id"], "<i4")
    parent = _decode(d["cells"]["parent"], "<i4")
    vert = _decode(d["rows"]["vert"], "u1")
    for k, (a, m) in enumerate(zip(d["offsets"], d["counts"])):
        fr = rf.frame(k)
        np.testing.assert_allclose(r[a:a + m], fr["r"], atol=1e-5)
        np.testing.assert_allclose(n[a:a + m], fr["n"], atol=1e-6)
        assert ids[cell[a:a + m]].tolist() == fr["id"].tolist()
        assert parent[cell[a:a + m]].tolist() == fr["parent"].tolist()
        assert vert[a:a + m].tolist() == render.is_vertical(fr["n"]).tolist()   # render's rule
    assert d["vertical_fraction"][2] == pytest.approx(40 / 52)
    assert d["colors"] == render.COLORS and d["rows"]["pressure"] is None


def test_pressure_is_the_analysis_one(run):
    d = viewer.viewer_data(run, every=2)
    rf = RunFile(run)
    assert d["frames"] == [0, 2]
    p = _decode(d["rows"]["pressure"], "<f4")[d["offsets"][1]:]
    want = cell_contact_forces(rf.frame(2), params_from_config(rf.config))["pressure"]
    np.testing.assert_allclose(p, want, rtol=1e-5, atol=1e-6)


def test_frame_indices_and_lineage(run):
    assert viewer.frame_indices(10, 3) == [0, 3, 6, 9]
    assert viewer.frame_indices(10, 4) == [0, 4, 8, 9]
    for bad in (0, -2, 1.5):
        with pytest.raises(ConfigError):
            viewer.frame_indices(10, bad)
    rf = RunFile(run)
    clade, t0 = viewer.lineage_clades(rf, [rf.frame(k) for k in range(3)], founders=8)
    assert t0 == TIMES[1]                               # first frame with >= 8 cells
    # the founders are frame 1's cells; frame 2's cells inherit their parent's clade
    assert len({clade[i] for i in range(10, 42)}) == 32
    for i, p in zip(range(100, 152), 10 + np.arange(52) % 32):
        assert clade[i] == clade[int(p)]


def test_page_is_self_contained(run, tmp_path):
    info = viewer.write_viewer(run, tmp_path / "v.html", color="age")
    text = (tmp_path / "v.html").read_text()
    assert info["bytes"] == os.path.getsize(tmp_path / "v.html") and info["n_frames"] == 3
    assert not re.search(r"<script[^>]*\bsrc=", text)                  # every script inlined
    assert not re.search(r"<link[^>]*href=\"(?!data:)", text)
    assert not re.search(r"<(img|iframe)\b", text)
    data = json.loads(re.search(r'<script type="application/json" id="data">(.*?)</script>',
                                text, re.S).group(1))
    assert data["initial_color"] == "age" and data["counts"] == COUNTS
    assert viewer.THREE_VERSION in text


def test_cli_view_and_its_errors(run, tmp_path, capsys):
    assert cli_main(["view", run, "--no-pressure"]) == 0
    assert (tmp_path / "run.html").stat().st_size > 500_000
    assert "run.html" in capsys.readouterr().out
    for argv, word in ((["--color", "rainbow"], "--color"), (["--every", "0"], "--every"),
                       (["--color", "pressure", "--no-pressure"], "pressure")):
        assert cli_main(["view", run, *argv, "--out", str(tmp_path / "x.html")]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and word in err
    bad = tmp_path / "bad.h5"
    bad.write_text("not hdf5")
    for path in (str(bad), str(tmp_path / "nope.h5")):
        assert cli_main(["view", path]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and os.path.basename(path) in err
    assert not (tmp_path / "x.html").exists()
    with pytest.raises(RunFileError):
        viewer.write_viewer(str(tmp_path / "nope.h5"))


# -- the page in headless Chromium ----------------------------------------------------------
def _chromium():
    for name in (os.environ.get("BIOFILM_CHROMIUM"), "chromium", "chromium-browser",
                 "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


@pytest.fixture(scope="module")
def browser():
    sync = pytest.importorskip("playwright.sync_api", reason="playwright is not installed "
                               "(pip install playwright; its browsers are not needed)")
    exe = _chromium()
    if exe is None:
        pytest.skip("no Chromium found (apt-get install chromium, or set BIOFILM_CHROMIUM)")
    with sync.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=[
            "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"])
        yield b
        b.close()


def _pixels(page):
    from PIL import Image

    shot = page.locator("#view").screenshot(mask=[page.locator(".panel")], mask_color="#000000")
    a = np.asarray(Image.open(io.BytesIO(shot)).convert("RGB"))     # the 3D view, panels blacked
    r, g, b = (a[..., i].astype(int) for i in range(3))
    red = (r > 120) & (r > 2 * g) & (r > 2 * b)
    blue = (b > 120) & (b > r + 60) & (b > g + 40)
    return a, int(red.sum()), int(blue.sum())


def test_page_in_headless_chromium(browser, run, tmp_path):
    out = viewer.write_viewer(run, tmp_path / "v.html", pressure=False)["out"]
    page = browser.new_page(viewport={"width": 900, "height": 650})
    problems = []
    page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(str(e)))
    page.goto("file://" + os.path.abspath(out))
    page.wait_for_selector('body[data-ready="1"]', timeout=20_000)
    assert problems == []
    # the last frame first: 52 cells, 40 vertical (red) and 12 horizontal (blue)
    assert "N = 52 cells" in page.inner_text("#count")
    assert "t = 0.34 h" in page.inner_text("#time")
    assert "76.9 %" in page.inner_text("#vfrac")
    img, red, blue = _pixels(page)
    assert img.std() > 5, "blank canvas"
    assert red > 200 and blue > 100, (red, blue)
    # the slider: frame 0 has 4 horizontal cells, no vertical one
    page.locator("#frame").fill("0")
    assert "N = 4 cells" in page.inner_text("#count")
    assert page.evaluate("document.body.dataset.frame") == "0"
    _, red0, blue0 = _pixels(page)
    assert red0 == 0 and blue0 > 20, (red0, blue0)
    page.locator("#frame").fill("2")
    assert "N = 52 cells" in page.inner_text("#count")
    # the colour-by selector: every cell of frame 2 has one age, a viridis green
    page.select_option("#color", "age")
    assert "age" in page.inner_text("#key")
    _, red_a, blue_a = _pixels(page)
    assert red_a < red / 20 and blue_a < blue / 20, (red_a, blue_a)
    page.select_option("#color", "nz")
    assert _pixels(page)[1] > 200
    # a click on a cell shows its id, parent, birth time, n_z and length
    x, y = page.evaluate("biofilmViewer.screenOf(0)")
    page.mouse.click(x, y)
    info = page.inner_text("#info")
    m = re.search(r"cell (\d+)", info)
    assert m and 100 <= int(m.group(1)) < 152, info
    for word in ("parent", "born", "n_z", "length"):
        assert word in info
    assert problems == []
    page.close()
