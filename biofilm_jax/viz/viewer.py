"""An interactive 3D viewer of a run in one self-contained HTML file (host side: numpy).

``write_viewer(path, out)`` writes a page that shows the colony in 3D as spherocylinders
on the surface z = 0 (three.js, instanced meshes: one cylinder and two spheres per cell),
with orbit / zoom / pan (OrbitControls), a time slider and a play button over the frames,
a colour-by selector, a legend (time, cell count, vertical fraction, colour key) and a
click on a cell showing its id, parent, birth time, n_z and length.

Colours follow `biofilm_jax.viz.render` (``COLORS`` and its vertical rule
`render.is_vertical`, |n_z| > 0.5): vertical red, horizontal blue, the surface brown.
The other colourings: surface pressure (pN/μm, `biofilm_jax.analysis.cell_contact_forces`),
age t − t_birth (h), and lineage (the descendants of each cell of the first frame with
at least `LINEAGE_FOUNDERS` cells share a colour).

Self-contained: three.js (vendored in ``viz/vendor``, MIT, see its README) and the app
are inlined; the ES modules are loaded from ``blob:`` URLs made by an inline script, so
the page works from a ``file://`` URL with no network.  The frames are stored once as
little-endian float32 / int32 arrays in base64 (about 53 bytes per cell and frame;
the default 10-h run, 121 frames: 2.5 MB, three.js 0.7 MB of it).

Units: μm, s (times shown in h).  Bad arguments raise `ConfigError`, bad run files
`RunFileError` (`biofilm_jax.errors`).
"""

from __future__ import annotations

import base64
import html
import json
import os
from importlib import resources

import numpy as np

from ..analysis import cell_contact_forces, frame_counts, open_run, params_from_config
from ..errors import ConfigError
from . import render

__all__ = ["COLOR_MODES", "THREE_VERSION", "LINEAGE_FOUNDERS", "frame_indices", "check_color",
           "lineage_clades", "frame_pressures", "viewer_data", "viewer_html", "write_viewer"]

#: the colourings of the viewer (``--color``)
COLOR_MODES = ("nz", "pressure", "age", "lineage")
#: the vendored three.js release (viz/vendor/README.md)
THREE_VERSION = "0.170.0"
#: lineage colouring: the clades are the cells of the first frame with this many cells
LINEAGE_FOUNDERS = 8


def frame_indices(n_frames: int, every: int = 1) -> list[int]:
    """Frames 0, K, 2K, … and always the last one (K = ``every`` ≥ 1); `ConfigError`."""
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ConfigError(f"--every must be a whole number ≥ 1, got {every!r}")
    idx = list(range(0, int(n_frames), int(every)))
    if idx and idx[-1] != n_frames - 1:
        idx.append(n_frames - 1)
    return idx


def check_color(color: str, pressure: bool = True) -> str:
    """The colour mode, checked: one of `COLOR_MODES` (``pressure`` needs the pressures)."""
    if color not in COLOR_MODES:
        raise ConfigError(f"--color must be one of {', '.join(COLOR_MODES)}; got {color!r}")
    if color == "pressure" and not pressure:
        raise ConfigError("--color pressure needs the pressures (drop --no-pressure)")
    return color


def frame_pressures(rf, indices, params=None) -> list[np.ndarray]:
    """Surface pressure p (pN/μm) of every cell of the given frames of a run file:
    (M_k,) arrays, `biofilm_jax.analysis.cell_contact_forces` (JAX, on the host CPU)."""
    p = params_from_config(rf.config) if params is None else params
    out = []
    for k in indices:
        fr = rf.frame(k)
        out.append(np.asarray(cell_contact_forces(fr, p)["pressure"], float) if len(fr["l"])
                   else np.zeros(0))
    return out


def lineage_clades(rf, frames: list[dict], founders: int = LINEAGE_FOUNDERS):
    """Lineage of every cell id: the index of its ancestor among the *founders*, the cells
    of the first frame of the run with at least ``founders`` cells (or of its last frame).

    Ancestry follows the ``parent`` of the frames' rows and the run's division events;
    a cell whose line does not reach a founder gets its own oldest known ancestor.

    Returns:
      (clade, t_founders): dict id → clade index (0, 1, …), and the founders' time (s).
    """
    parent = {}
    ev = rf.events()["divisions"]
    for m, d1, d2 in zip(ev["mother"], ev["d1"], ev["d2"]):
        parent[int(d1)] = int(m)
        parent[int(d2)] = int(m)
    for fr in frames:
        parent.update(zip(fr["id"].tolist(), fr["parent"].tolist()))
    k0 = next((k for k, c in enumerate(rf.counts) if c >= founders), rf.n_frames - 1)
    roots = set(rf.frame(k0)["id"].tolist())
    clade, keys = {}, {}
    for cid in sorted(parent):
        line, a = [], cid
        while a not in clade and a not in roots and parent.get(a, -1) >= 0:
            line.append(a)
            a = parent[a]
        key = clade[a] if a in clade else keys.setdefault(a, len(keys))
        for b in line + [a]:
            clade.setdefault(b, key)
    return clade, float(rf.times[k0])


def _b64(a, dtype) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def _lut(name: str, n: int = 64) -> list[str]:
    from matplotlib import colormaps
    from matplotlib.colors import to_hex

    cmap = colormaps[name]
    return [to_hex(cmap(x)) for x in np.linspace(0.0, 1.0, n)]


def _camera(last: dict, R: float) -> dict:
    (x0, x1), (y0, y1), (_, z1) = render.frame_limits(last, R)
    return {"centre": [0.5 * (x0 + x1), 0.5 * (y0 + y1)], "span": float(x1 - x0),
            "zmax": float(z1)}


def viewer_data(path, every: int = 1, pressure: bool = True) -> dict:
    """The data of the viewer page of a run file (JSON-able).

    Args:
      path: run file.  every: keep every K-th frame (and the last, `frame_indices`).
      pressure: compute each cell's surface pressure (pN/μm) for the pressure colouring.
    Returns:
      dict: ``times`` (F,) s, ``counts``, ``offsets``, ``vertical_fraction`` (of the
      surface cells, `frame_counts`), ``frames`` (the run's frame indices), ``rows``
      (base64: r (N, 3) f4 μm, n (N, 3) f4, l (N,) f4 μm, cell (N,) i4 row of ``cells``,
      vert (N,) u1, pressure (N,) f4 or null), ``cells`` (base64: id, parent i4,
      t_birth f4 s, clade i4), ``R`` μm, ``colors``, ``lut``, ``palette``,
      ``ranges`` and the camera's ``centre``, ``span``, ``zmax`` (μm).
    """
    rf = open_run(path)
    idx = frame_indices(rf.n_frames, every)
    R = float(params_from_config(rf.config).R)
    frames = [rf.frame(k) for k in idx]
    press = frame_pressures(rf, idx) if pressure else None
    clade, t_found = lineage_clades(rf, frames)
    n_found = int(rf.counts[int(np.searchsorted(rf.times, t_found))])
    ids = np.unique(np.concatenate([f["id"] for f in frames])).astype(np.int64)
    tb = {}
    par = {}
    for f in frames:
        tb.update(zip(f["id"].tolist(), f["t_birth"].tolist()))
        par.update(zip(f["id"].tolist(), f["parent"].tolist()))
    cat = {name: np.concatenate([f[name] for f in frames]) for name in ("r", "n", "l", "id")}
    counts = [int(len(f["l"])) for f in frames]
    age_h = np.array([(f["t"] - f["t_birth"]).max() / 3600.0 if len(f["l"]) else 0.0
                      for f in frames])
    p_all = np.concatenate(press) if press else np.zeros(0)
    return {
        "title": os.path.basename(str(path)), "R": R, "frames": idx,
        "times": [float(f["t"]) for f in frames], "counts": counts,
        "offsets": np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int).tolist(),
        "vertical_fraction": [frame_counts(f, R)["vertical_fraction"] for f in frames],
        "rows": {"r": _b64(cat["r"], "<f4"), "n": _b64(cat["n"], "<f4"),
                 "l": _b64(cat["l"], "<f4"), "cell": _b64(np.searchsorted(ids, cat["id"]), "<i4"),
                 "vert": _b64(render.is_vertical(cat["n"]) if len(cat["l"]) else [], "u1"),
                 "pressure": _b64(p_all, "<f4") if press is not None else None},
        "cells": {"id": _b64(ids, "<i4"), "parent": _b64([par[i] for i in ids], "<i4"),
                  "t_birth": _b64([tb[i] for i in ids], "<f4"),
                  "clade": _b64([clade.get(int(i), 0) for i in ids], "<i4")},
        "colors": dict(render.COLORS), "lut": _lut("viridis"),
        "palette": [c for i, c in enumerate(_lut("tab20", 20)) if i % 2 == 0]
                   + [c for i, c in enumerate(_lut("tab20", 20)) if i % 2],   # tab10 first
        "ranges": {"age": [0.0, float(max(age_h.max(), 1e-6))],
                   "pressure": [0.0, float(max(np.percentile(p_all, 99), 1e-6))
                                if len(p_all) else 1.0]},
        "lineage_note": f"descendants of each of the {n_found} cells at t = "
                        f"{t_found / 3600.0:.2f} h",
        **_camera(frames[-1], R),
    }


def _vendor(name: str) -> str:
    return resources.files(__package__).joinpath("vendor", name).read_text(encoding="utf-8")


def _script_text(text: str) -> str:
    """Text safe inside a <script> element (no '</script' or '<!--' to end it early)."""
    return text.replace("</", "<\\/").replace("<!--", "<\\!--")


def viewer_html(data: dict, color: str = "nz") -> str:
    """The HTML page of `viewer_data`, with three.js and the app inlined."""
    check_color(color, data["rows"]["pressure"] is not None)
    js = json.dumps(dict(data, initial_color=color), separators=(",", ":")).replace("<", "\\u003c")
    page = _PAGE.replace("@TITLE@", html.escape(data["title"]))
    for key, val in (("@DATA@", js),
                     ("@THREE@", _script_text(_vendor("three.module.min.js"))),
                     ("@ORBIT@", _script_text(_vendor("OrbitControls.js"))),
                     ("@APP@", _script_text(_APP)), ("@VERSION@", THREE_VERSION)):
        page = page.replace(key, val, 1)
    return page


def write_viewer(path, out=None, *, every: int = 1, color: str = "nz",
                 pressure: bool = True) -> dict:
    """Write the viewer page of a run file.

    Args:
      path: run file.  out: the HTML file (default: the run file's name with .html).
      every: keep every K-th frame (and the last).  color: the initial colouring, one of
      `COLOR_MODES`.  pressure: compute the surface pressures (needed for ``"pressure"``).
    Returns:
      dict: ``out`` (path), ``bytes`` (file size), ``n_frames``, ``max_cells``.
    Raises:
      `ConfigError` (bad every / color), `RunFileError` (bad run file), OSError (writing).
    """
    check_color(color, pressure)
    frame_indices(1, every)
    data = viewer_data(path, every=every, pressure=pressure)
    out = str(out) if out else os.path.splitext(str(path))[0] + ".html"
    text = viewer_html(data, color)
    with open(out, "w", encoding="utf-8") as f:
        f.write(text)
    return {"out": out, "bytes": os.path.getsize(out), "n_frames": len(data["times"]),
            "max_cells": max(data["counts"])}


_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="icon" href="data:,">
<title>@TITLE@ — biofilm_jax viewer</title>
<style>
html, body { margin: 0; height: 100%; overflow: hidden; background: #1b1b1f;
  font: 13px/1.4 system-ui, sans-serif; color: #eee; }
#view { display: block; width: 100vw; height: 100vh; }
.panel { position: absolute; background: rgba(20, 20, 24, 0.82); border-radius: 6px;
  padding: 8px 10px; }
#legend { top: 10px; left: 10px; min-width: 220px; }
#legend .row { white-space: nowrap; }
#key { margin-top: 6px; }
.sw { display: inline-block; width: 12px; height: 12px; border-radius: 3px;
  vertical-align: -2px; margin-right: 4px; }
.bar { height: 10px; width: 200px; border-radius: 3px; }
#controls { left: 10px; right: 10px; bottom: 10px; display: flex; gap: 10px;
  align-items: center; }
#frame { flex: 1; }
#info { top: 10px; right: 10px; display: none; }
button, select { font: inherit; }
</style></head>
<body>
<canvas id="view"></canvas>
<div id="legend" class="panel">
  <div class="row"><b>@TITLE@</b></div>
  <div class="row"><span id="time">t = –</span> · <span id="count">N = –</span></div>
  <div class="row" id="vfrac">vertical –</div>
  <div id="key"></div>
</div>
<div id="info" class="panel"></div>
<div id="controls" class="panel">
  <button id="play" type="button">▶ play</button>
  <input id="frame" type="range" min="0" max="0" step="1" value="0" aria-label="frame">
  <label>colour <select id="color">
    <option value="nz">n_z (vertical / horizontal)</option>
    <option value="pressure">surface pressure</option>
    <option value="age">age</option>
    <option value="lineage">lineage</option>
  </select></label>
  <span style="opacity:.6">three.js @VERSION@<span id="glnote"></span></span>
</div>
<script type="application/json" id="data">@DATA@</script>
<script type="text/plain" id="src-three">@THREE@</script>
<script type="text/plain" id="src-orbit">@ORBIT@</script>
<script type="text/plain" id="src-app">@APP@</script>
<script>
(function () {
  var text = function (id) { return document.getElementById(id).textContent; };
  var url = function (s) {
    return URL.createObjectURL(new Blob([s], { type: "text/javascript" }));
  };
  var three = url(text("src-three"));
  var orbit = url(text("src-orbit").replace(/from\\s*['"]three['"]/g, "from '" + three + "'"));
  var app = url(text("src-app"));
  Promise.all([import(three), import(orbit), import(app)]).then(function (m) {
    m[2].start(m[0], m[1].OrbitControls, JSON.parse(text("data")));
  }).catch(function (e) { console.error("viewer failed to start:", e); });
})();
</script>
</body></html>
"""

_APP = r"""
const $ = (id) => document.getElementById(id);

function decode(s, T) {
  if (s === null || s === undefined) return null;
  const bin = atob(s), u = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) u[i] = bin.charCodeAt(i);
  return new T(u.buffer);
}

function colourKey(D, mode) {
  const sw = (c, label) => `<span class="sw" style="background:${c}"></span>${label}`;
  if (mode === "nz") return sw(D.colors.vertical, "vertical |n_z| &gt; 0.5") + " &nbsp; " +
    sw(D.colors.horizontal, "horizontal");
  if (mode === "lineage") return `lineage: ${D.lineage_note}`;
  const [lo, hi] = D.ranges[mode], unit = mode === "age" ? "h" : "pN/μm";
  const name = mode === "age" ? "age t − t_birth" : "surface pressure";
  return `${name}<div class="bar" style="background:linear-gradient(to right,${D.lut.join(",")})">` +
    `</div>${lo.toFixed(1)} … ${hi.toFixed(1)} ${unit}`;
}

function softwareGL() {
  // a software rasteriser (SwiftShader, llvmpipe): no MSAA and coarser meshes keep it smooth
  try {
    const gl = document.createElement("canvas").getContext("webgl2");
    const ext = gl && gl.getExtension("WEBGL_debug_renderer_info");
    const name = ext ? String(gl.getParameter(ext.UNMASKED_RENDERER_WEBGL)) : "";
    return /swiftshader|llvmpipe|softpipe|software/i.test(name);
  } catch (e) { return false; }
}

export function start(THREE, OrbitControls, D) {
  const rows = { r: decode(D.rows.r, Float32Array), n: decode(D.rows.n, Float32Array),
    l: decode(D.rows.l, Float32Array), cell: decode(D.rows.cell, Int32Array),
    vert: decode(D.rows.vert, Uint8Array), p: decode(D.rows.pressure, Float32Array) };
  const cells = { id: decode(D.cells.id, Int32Array), parent: decode(D.cells.parent, Int32Array),
    tb: decode(D.cells.t_birth, Float32Array), clade: decode(D.cells.clade, Int32Array) };
  const F = D.times.length, cap = Math.max(1, ...D.counts);
  const canvas = $("view");
  const soft = softwareGL(), seg = soft ? 10 : 16;
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: !soft });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
  document.body.dataset.gl = soft ? "software" : "hardware";
  if (soft) $("glnote").textContent = " · software GL: no antialiasing";
  const scene = new THREE.Scene();
  scene.background = new THREE.Color("#1b1b1f");
  const span = Math.max(D.span, 4 * D.R), [cx, cy] = D.centre;
  const camera = new THREE.PerspectiveCamera(40, 1, 0.01 * span, 100 * span);
  camera.up.set(0, 0, 1);
  camera.position.set(cx + 0.35 * span, cy - 1.0 * span, 0.85 * span);
  const controls = new OrbitControls(camera, canvas);
  controls.target.set(cx, cy, 0);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x555555, 2.2));
  const sun = new THREE.DirectionalLight(0xffffff, 1.6);
  sun.position.set(-0.35, -0.55, 0.76);
  scene.add(sun);
  const plane = new THREE.Mesh(new THREE.PlaneGeometry(6 * span, 6 * span),
    new THREE.MeshBasicMaterial({ color: D.colors.surface }));
  plane.position.set(cx, cy, 0);
  scene.add(plane);
  const mat = new THREE.MeshLambertMaterial({ color: 0xffffff });
  const cyl = new THREE.InstancedMesh(new THREE.CylinderGeometry(D.R, D.R, 1, seg, 1, true), mat, cap);
  const tips = new THREE.InstancedMesh(new THREE.SphereGeometry(D.R, seg, seg * 0.6), mat, 2 * cap);
  for (const m of [cyl, tips]) {
    m.frustumCulled = false;
    m.instanceMatrix.setUsage(THREE.DynamicDrawUsage);
    m.setColorAt(0, new THREE.Color());
    scene.add(m);
  }
  const lut = D.lut.map((c) => new THREE.Color(c)), pal = D.palette.map((c) => new THREE.Color(c));
  const cV = new THREE.Color(D.colors.vertical), cH = new THREE.Color(D.colors.horizontal);
  const state = { k: 0, mode: D.initial_color, timer: null, drawMs: 0, sel: -1 };
  const cSel = new THREE.Color("#ffffff");
  const ramp = (x) => lut[Math.max(0, Math.min(lut.length - 1, Math.round(x * (lut.length - 1))))];

  function colourOf(j) {
    const m = state.mode, c = rows.cell[j];
    if (c === state.sel) return cSel;
    if (m === "pressure" && rows.p) return ramp(rows.p[j] / D.ranges.pressure[1]);
    if (m === "age") return ramp((D.times[state.k] - cells.tb[c]) / 3600 / D.ranges.age[1]);
    if (m === "lineage") return pal[cells.clade[c] % pal.length];
    return rows.vert[j] ? cV : cH;
  }

  function recolour() {
    const a = D.offsets[state.k], m = D.counts[state.k];
    for (let i = 0; i < m; i++) {
      const c = colourOf(a + i);
      cyl.setColorAt(i, c); tips.setColorAt(2 * i, c); tips.setColorAt(2 * i + 1, c);
    }
    cyl.instanceColor.needsUpdate = true; tips.instanceColor.needsUpdate = true;
    $("key").innerHTML = colourKey(D, state.mode);
    document.body.dataset.color = state.mode;
  }

  const Y = new THREE.Vector3(0, 1, 0), v = new THREE.Vector3(), p = new THREE.Vector3();
  const q = new THREE.Quaternion(), q0 = new THREE.Quaternion(), s = new THREE.Vector3();
  const one = new THREE.Vector3(1, 1, 1), M = new THREE.Matrix4();
  function place() {
    const a = D.offsets[state.k], m = D.counts[state.k];
    for (let i = 0; i < m; i++) {
      const j = a + i, l = Math.max(rows.l[j], 1e-4);
      v.set(rows.n[3 * j], rows.n[3 * j + 1], rows.n[3 * j + 2]).normalize();
      p.set(rows.r[3 * j], rows.r[3 * j + 1], rows.r[3 * j + 2]);
      cyl.setMatrixAt(i, M.compose(p, q.setFromUnitVectors(Y, v), s.set(1, l, 1)));
      tips.setMatrixAt(2 * i, M.compose(p.addScaledVector(v, 0.5 * l), q0, one));
      tips.setMatrixAt(2 * i + 1, M.compose(p.addScaledVector(v, -l), q0, one));
    }
    cyl.count = m; tips.count = 2 * m;
    cyl.instanceMatrix.needsUpdate = true; tips.instanceMatrix.needsUpdate = true;
    if (m) { cyl.computeBoundingSphere(); tips.computeBoundingSphere(); }
  }

  function draw() { renderer.render(scene, camera); }

  function setFrame(k) {
    const t0 = performance.now();
    state.k = Math.max(0, Math.min(F - 1, k | 0));
    state.sel = -1;
    place(); recolour();
    const m = D.counts[state.k];
    $("time").textContent = `t = ${(D.times[state.k] / 3600).toFixed(2)} h`;
    $("count").textContent = `N = ${m} cells`;
    $("vfrac").textContent = `vertical ${(100 * D.vertical_fraction[state.k]).toFixed(1)} % of surface cells`;
    $("frame").value = String(state.k);
    $("info").style.display = "none";
    document.body.dataset.frame = String(state.k);
    draw();
    state.drawMs = performance.now() - t0;
  }

  function setColour(mode) {
    state.mode = mode; $("color").value = mode; recolour(); draw();
  }

  function resize() {
    renderer.setSize(window.innerWidth, window.innerHeight, false);
    camera.aspect = window.innerWidth / Math.max(1, window.innerHeight);
    camera.updateProjectionMatrix(); draw();
  }

  const ray = new THREE.Raycaster(), ndc = new THREE.Vector2();
  function pick(x, y) {
    const b = canvas.getBoundingClientRect();
    ndc.set(((x - b.left) / b.width) * 2 - 1, -((y - b.top) / b.height) * 2 + 1);
    ray.setFromCamera(ndc, camera);
    const hit = ray.intersectObjects([cyl, tips], false)[0];
    if (!hit) { $("info").style.display = "none"; state.sel = -1; recolour(); draw(); return null; }
    const i = hit.object === cyl ? hit.instanceId : hit.instanceId >> 1;
    const j = D.offsets[state.k] + i, c = rows.cell[j];
    $("info").innerHTML = `<b>cell ${cells.id[c]}</b><br>parent ${cells.parent[c]}<br>` +
      `born t = ${(cells.tb[c] / 3600).toFixed(2)} h<br>n_z = ${rows.n[3 * j + 2].toFixed(3)}<br>` +
      `length ℓ = ${rows.l[j].toFixed(2)} μm` +
      (rows.p ? `<br>pressure ${rows.p[j].toFixed(2)} pN/μm` : "");
    $("info").style.display = "block";
    state.sel = c; recolour(); draw();
    return cells.id[c];
  }

  let down = null;
  canvas.addEventListener("pointerdown", (e) => { down = [e.clientX, e.clientY]; });
  canvas.addEventListener("pointerup", (e) => {
    if (down && Math.hypot(e.clientX - down[0], e.clientY - down[1]) < 5) pick(e.clientX, e.clientY);
    down = null;
  });
  controls.addEventListener("change", draw);
  window.addEventListener("resize", resize);
  $("frame").max = String(F - 1);
  $("frame").addEventListener("input", (e) => setFrame(+e.target.value));
  $("color").addEventListener("change", (e) => setColour(e.target.value));
  if (!rows.p) $("color").querySelector('option[value="pressure"]').disabled = true;
  $("play").addEventListener("click", () => {
    if (state.timer) { clearInterval(state.timer); state.timer = null; $("play").textContent = "▶ play"; return; }
    if (state.k >= F - 1) setFrame(0);
    $("play").textContent = "❚❚ pause";
    state.timer = setInterval(() => {
      if (state.k >= F - 1) { $("play").click(); return; }
      setFrame(state.k + 1);
    }, 120);
  });
  $("color").value = state.mode;
  resize();
  setFrame(F - 1);
  window.biofilmViewer = { setFrame, setColour, pick, state, nFrames: F,
    screenOf(i) {
      const j = D.offsets[state.k] + i, b = canvas.getBoundingClientRect();
      p.set(rows.r[3 * j], rows.r[3 * j + 1], rows.r[3 * j + 2]).project(camera);
      return [b.left + (p.x + 1) / 2 * b.width, b.top + (1 - p.y) / 2 * b.height];
    } };
  document.body.dataset.loadMs = String(Math.round(performance.now()));
  document.body.dataset.ready = "1";
}
"""
