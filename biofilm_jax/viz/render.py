"""Pictures and movies of a run (host side: numpy + matplotlib, no JAX).

The style follows the visualizations of Beroz et al. (Supplementary Figs. 2, 10 and 16,
Supplementary Videos 2 and 3): cells drawn as spherocylinders of radius R, horizontal
cells (|n_z| ≤ 0.5) blue, vertical cells (|n_z| > 0.5) red, the surface z = 0 brown,
and a scale bar.

A cell is a spherocylinder: a cylinder of length ℓ (the *cylinder length* ``l``, μm)
and radius R (μm) capped by two hemispheres, centre r (μm), unit orientation n.

* ``render_frame(frame, R, out)`` — top view (x–y) and perspective (3D) view of one
  frame (a dict as returned by `biofilm_jax.io.RunFile.frame`).
* ``render_run(path, frame, out)`` — read one frame of a run file and save a PNG.
* ``render_movie(path, out)`` — one picture per frame, written to an mp4
  (needs ``imageio-ffmpeg``).
* ``is_vertical``, ``cell_colors``, ``stadium_outlines``, ``capsule_mesh`` — the
  geometry and colour rules, exposed for tests and for custom figures.

The vertical rule is the library's one (`biofilm_jax.physics.surface.is_vertical`,
``VERTICAL_NZ``); R of a run file comes from its stored config
(`biofilm_jax.analysis.params_from_config`).  Host-side numpy; matplotlib is imported
only inside the functions, with the Agg backend, so importing this module is cheap.
Bad arguments raise `ConfigError`, bad run files `RunFileError` (`biofilm_jax.errors`).
"""

from __future__ import annotations

import numpy as np

from . import pyplot

from ..analysis import frame_arrays, open_run, params_from_config
from ..errors import ConfigError
from ..physics import surface
from ..physics.surface import VERTICAL_NZ

__all__ = [
    "VERTICAL_NZ",
    "COLORS",
    "VIEWS",
    "is_vertical",
    "cell_colors",
    "stadium_outlines",
    "capsule_mesh",
    "scale_bar_length",
    "frame_limits",
    "render_frame",
    "render_run",
    "render_movie",
]

#: colours (hex): horizontal cells, vertical cells, the surface, the scale bar
COLORS = {
    "horizontal": "#2f6fd8",
    "vertical": "#d8312f",
    "surface": "#8b5a2b",
    "scale_bar": "#ffffff",
}

#: the views `render_frame` draws
VIEWS = ("top", "perspective")


def is_vertical(n) -> np.ndarray:
    """Vertical cells: |n_z| > 0.5 (`biofilm_jax.physics.surface.is_vertical`).

    Args:
      n: (M, 3) unit orientations (or a single (3,) orientation).
    Returns:
      (M,) bool, True for vertical cells (drawn red), False for horizontal (blue).
    Raises:
      `ConfigError` when n is not (M, 3).
    """
    n = np.atleast_2d(np.asarray(n, dtype=float))
    if n.shape[-1] != 3:
        raise ConfigError(f"orientations must have shape (M, 3), got {n.shape}")
    return np.asarray(surface.is_vertical(n))


def cell_colors(n) -> np.ndarray:
    """RGBA colour of each cell: red if vertical (|n_z| > 0.5), blue otherwise.

    Args:
      n: (M, 3) unit orientations.
    Returns:
      (M, 4) float RGBA in [0, 1].
    """
    from matplotlib.colors import to_rgba

    vert = is_vertical(n)
    out = np.empty((len(vert), 4))
    out[:] = to_rgba(COLORS["horizontal"])
    out[vert] = to_rgba(COLORS["vertical"])
    return out


def _unit_xy_direction(n):
    """(M, 2) unit in-plane direction of n, and (M,) |n_xy|; x̂ where n is vertical."""
    nxy = np.asarray(n, dtype=float)[:, :2]
    length = np.hypot(nxy[:, 0], nxy[:, 1])
    safe = length > 1e-12
    d = np.zeros_like(nxy)
    d[:, 0] = 1.0
    d[safe] = nxy[safe] / length[safe, None]
    return d, length


def stadium_outlines(r, n, l, R, n_arc: int = 13) -> np.ndarray:
    """Exact top-view outlines (projections onto the x–y plane) of spherocylinders.

    The projection of a spherocylinder onto a plane is the Minkowski sum of the
    projected centre-line segment (length ℓ|n_xy|) and a disc of radius R: a stadium,
    a rectangle ℓ|n_xy| × 2R capped by two half-discs of radius R. Each outline is a
    polygon whose vertices lie exactly on that boundary: two half-circle arcs of
    ``n_arc`` points each (``n_arc`` odd, so the two tips on the axis are vertices and
    the extent along the axis is exactly ℓ|n_xy| + 2R, across exactly 2R). A vertical
    cell (n_xy = 0) gives a disc of radius R.

    Args:
      r: (M, 3) centres, μm (only x, y are used).
      n: (M, 3) unit orientations.
      l: (M,) cylinder lengths ℓ, μm.
      R: cell radius, μm.
      n_arc: points per half-circle arc (odd, ≥ 3).
    Returns:
      (M, 2 n_arc, 2) polygon vertices (x, y), μm, counter-clockwise.
    """
    if n_arc < 3 or n_arc % 2 == 0:
        raise ConfigError(f"n_arc must be odd and >= 3, got {n_arc}")
    r = np.asarray(r, dtype=float).reshape(-1, 3)
    l = np.asarray(l, dtype=float).reshape(-1)
    d, nxy = _unit_xy_direction(np.asarray(n, dtype=float).reshape(-1, 3))
    half = 0.5 * l * nxy                                       # (M,) projected half-length
    phi = np.arctan2(d[:, 1], d[:, 0])                         # (M,) axis angle
    s = np.linspace(-0.5 * np.pi, 0.5 * np.pi, n_arc)          # arc around the + end
    ang = np.concatenate([s, s + np.pi])[None, :] + phi[:, None]   # (M, 2 n_arc)
    sign = np.concatenate([np.ones(n_arc), -np.ones(n_arc)])   # + end arc, then − end
    ends = r[:, None, :2] + (sign[None, :, None] * half[:, None, None]) * d[:, None, :]
    return ends + R * np.stack([np.cos(ang), np.sin(ang)], axis=-1)


def _orthonormal_frames(n):
    """(M, 3) unit axes, and two (M, 3) unit vectors e1, e2 with (e1, e2, n) right-handed."""
    n = np.asarray(n, dtype=float)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    ref = np.where(np.abs(n[:, 2:3]) < 0.9, np.array([[0.0, 0.0, 1.0]]),
                   np.array([[1.0, 0.0, 0.0]]))
    e1 = np.cross(ref, n)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(n, e1)
    return n, e1, e2


def capsule_mesh(r, n, l, R, n_around: int = 10, n_cap: int = 3):
    """Quadrilateral surface mesh of spherocylinders (cylinder + two hemispheres).

    Each cell is a surface of revolution about its axis, parametrised by the polar
    angle θ ∈ [0, π] from the + tip (θ ≤ π/2: + hemisphere, then the cylinder, then
    the − hemisphere) and the azimuth u around the axis. The quads at the two tips
    are degenerate (triangles).

    Args:
      r: (M, 3) centres, μm.  n: (M, 3) unit orientations.  l: (M,) cylinder lengths, μm.
      R: radius, μm.
      n_around: quads around the axis.
      n_cap: latitude bands per hemisphere.
    Returns:
      (quads, normals): (M, Q, 4, 3) vertices (μm) and (M, Q, 3) outward unit normals
      of the quad centres, Q = (2 n_cap + 1) n_around.
    """
    r = np.asarray(r, dtype=float).reshape(-1, 3)
    l = np.asarray(l, dtype=float).reshape(-1)
    n, e1, e2 = _orthonormal_frames(np.asarray(n, dtype=float).reshape(-1, 3))
    theta_cap = np.linspace(0.0, 0.5 * np.pi, n_cap + 1)
    theta = np.concatenate([theta_cap, np.pi - theta_cap[::-1]])          # (P,)
    end = np.concatenate([np.ones(n_cap + 1), -np.ones(n_cap + 1)])       # + / − end
    u = np.linspace(0.0, 2.0 * np.pi, n_around + 1)                       # (U+1,)
    # unit normals at the grid points: cosθ n + sinθ (cos u e1 + sin u e2)
    radial = (np.cos(u)[None, :, None] * e1[:, None, :]
              + np.sin(u)[None, :, None] * e2[:, None, :])                # (M, U+1, 3)
    normal = (np.cos(theta)[None, :, None, None] * n[:, None, None, :]
              + np.sin(theta)[None, :, None, None] * radial[:, None, :, :])  # (M,P,U+1,3)
    axis_pt = r[:, None, :] + (0.5 * l[:, None] * end[None, :])[..., None] * n[:, None, :]
    pts = axis_pt[:, :, None, :] + R * normal                             # (M,P,U+1,3)
    quads = np.stack([pts[:, :-1, :-1], pts[:, 1:, :-1], pts[:, 1:, 1:], pts[:, :-1, 1:]],
                     axis=3)                                              # (M,P-1,U,4,3)
    # normal at the quad centre (mid θ, mid u); at the cylinder band θ = π/2 exactly
    tm = 0.5 * (theta[:-1] + theta[1:])
    um = 0.5 * (u[:-1] + u[1:])
    radial_m = (np.cos(um)[None, :, None] * e1[:, None, :]
                + np.sin(um)[None, :, None] * e2[:, None, :])
    qn = (np.cos(tm)[None, :, None, None] * n[:, None, None, :]
          + np.sin(tm)[None, :, None, None] * radial_m[:, None, :, :])
    M = len(r)
    return quads.reshape(M, -1, 4, 3), qn.reshape(M, -1, 3)


def scale_bar_length(span: float) -> float:
    """A round scale-bar length (μm) of about a fifth of the picture's width ``span`` (μm)."""
    nice = np.array([1, 2, 3, 5, 10, 20, 30, 50, 100, 200, 300, 500, 1000], dtype=float)
    target = max(float(span), 1e-9) / 5.0
    ok = nice[nice <= target]
    return float(ok[-1]) if len(ok) else 1.0


def frame_limits(frame: dict, R: float, margin: float = 0.08):
    """Square x–y limits and the z range covering every cell of a frame, μm.

    Returns:
      ((x0, x1), (y0, y1), (z0, z1)): the square box around the cells' outlines with a
      relative ``margin``; ±5 μm when the frame has no cells.
    """
    r, n, l = frame_arrays(frame)
    if len(r) == 0:
        return (-5.0, 5.0), (-5.0, 5.0), (0.0, 2.0 * R)
    reach = 0.5 * l[:, None] * np.abs(n) + R                    # (M, 3) half-extents
    lo = (r - reach).min(axis=0)
    hi = (r + reach).max(axis=0)
    cx, cy = 0.5 * (lo[:2] + hi[:2])
    half = 0.5 * max(hi[0] - lo[0], hi[1] - lo[1]) * (1.0 + 2.0 * margin)
    half = max(half, 2.0 * R)
    return (cx - half, cx + half), (cy - half, cy + half), (min(0.0, lo[2]), max(hi[2], 2 * R))


def _top_height(r, n, l, R):
    """(M,) height of the highest point of each cell, μm: r_z + ℓ|n_z|/2 + R."""
    return r[:, 2] + 0.5 * l * np.abs(n[:, 2]) + R


# --------------------------------------------------------------------------------------
# the two views
# --------------------------------------------------------------------------------------
def _draw_top(ax, r, n, l, R, limits, scale_bar):
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Rectangle

    (x0, x1), (y0, y1), _ = limits
    ax.set_facecolor(COLORS["surface"])
    order = np.argsort(_top_height(r, n, l, R), kind="stable")   # lowest first
    if len(order):
        verts = stadium_outlines(r[order], n[order], l[order], R)
        face = cell_colors(n[order])
        edge = face.copy()
        edge[:, :3] *= 0.45                                      # darker rim of each cell
        pc = PolyCollection(verts, facecolors=face, edgecolors=edge, linewidths=0.4,
                            antialiaseds=True, zorder=2)
        pc.set_gid("cells")
        pc.cell_order = order                                    # row of frame per polygon
        ax.add_collection(pc)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for s in ax.spines.values():
        s.set_visible(False)
    span = x1 - x0
    bar = scale_bar if scale_bar else scale_bar_length(span)
    thick = 0.012 * span
    bx, by = x0 + 0.05 * span, y0 + 0.05 * (y1 - y0)
    ax.add_patch(Rectangle((bx, by), bar, thick, facecolor=COLORS["scale_bar"],
                           edgecolor="none", zorder=5, gid="scale_bar"))
    ax.text(bx + 0.5 * bar, by + thick + 0.012 * span, f"{bar:g} μm",
            color=COLORS["scale_bar"], ha="center", va="bottom", fontsize=9, zorder=5,
            gid="scale_bar_label")
    return bar


def _draw_perspective(ax, r, n, l, R, limits, elev=38.0, azim=-60.0):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    (x0, x1), (y0, y1), (z0, z1) = limits
    ax.computed_zorder = False      # the surface is always below the cells
    ax.set_proj_type("persp", focal_length=0.6)
    ax.view_init(elev=elev, azim=azim)
    surf = np.array([[[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]]])
    ax.add_collection3d(Poly3DCollection(surf, facecolors=COLORS["surface"],
                                         edgecolors="none", zorder=1))
    M = len(r)
    if M:
        # resolution drops for big frames to keep the polygon count ~≤ 2·10^5
        n_around, n_cap = (12, 3) if M <= 600 else (10, 2) if M <= 2000 else (8, 2)
        quads, normals = capsule_mesh(r, n, l, R, n_around=n_around, n_cap=n_cap)
        Q = quads.shape[1]
        e, a = np.deg2rad(elev), np.deg2rad(azim)
        view = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        light = np.array([-0.35, -0.55, 0.76])
        light /= np.linalg.norm(light)
        base = cell_colors(n)[:, None, :3]                              # (M, 1, 3)
        shade = 0.35 + 0.65 * np.clip(normals @ light, 0.0, 1.0)       # (M, Q)
        face = np.concatenate([base * shade[..., None],
                               np.ones((M, Q, 1))], axis=-1)          # (M, Q, 4)
        keep = (normals @ view) > -0.15                                # back-face culling
        below = quads[..., 2].max(axis=-1) < 0.0                       # under the surface
        keep &= ~below
        verts = quads[keep]
        fc = face[keep]
        pc = Poly3DCollection(verts, facecolors=fc, edgecolors=fc, linewidths=0.15,
                              zorder=2)
        pc.set_gid("cells3d")
        ax.add_collection3d(pc)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_zlim(0.0, max(z1, 0.25 * (x1 - x0)))
    ax.set_box_aspect((x1 - x0, y1 - y0, max(z1, 0.25 * (x1 - x0))), zoom=1.0)
    ax.set_axis_off()


def _parse_views(views):
    if isinstance(views, str):
        views = [v.strip() for v in views.split(",") if v.strip()]
    views = tuple(views)
    bad = [v for v in views if v not in VIEWS]
    if not views or bad:
        raise ConfigError(f"views must be a non-empty subset of {VIEWS}, got {views!r}")
    return views


def render_frame(frame: dict, R: float, out: str | None = None, *,
                 views=("top", "perspective"), ax=None, title=None,
                 limits=None, scale_bar: float | None = None, dpi: int = 150,
                 figsize=None):
    """Picture of one frame: top view and/or perspective view of the cells.

    Top view (x–y, equal aspect): each cell's exact projected outline (a stadium, see
    `stadium_outlines`), blue if |n_z| ≤ 0.5 and red if |n_z| > 0.5, drawn in order of
    increasing height of the cell's highest point (r_z + ℓ|n_z|/2 + R) so upper cells
    lie on top; the surface as a brown background; a white scale bar (1, 2, 3, 5, 10, …
    μm, about a fifth of the width) with its label.

    Perspective view (mplot3d): every cell as a true 3D spherocylinder mesh — a
    cylinder plus two hemispheres (12×(2·3+1) quads per cell up to 600 cells, 10×5 up to
    2,000, 8×5 beyond), Lambert-shaded, back faces culled, over a brown surface patch at
    z = 0. Depth order is mplot3d's painter's sort of the quads (exact for separate
    cells, approximate where cells interpenetrate).

    Args:
      frame: dict with ``r`` (M, 3) centres (μm), ``n`` (M, 3) unit orientations, ``l``
        (M,) cylinder lengths (μm), and optionally ``t`` (s), as from `RunFile.frame`.
      R: cell radius, μm.
      out: if given, save the figure there (format from the extension, ``dpi``).
      views: ``("top",)``, ``("perspective",)`` or both (or a comma-separated string).
      ax: draw a single view into this existing axes (a 3D axes gets the perspective
        view, any other the top view); ``views`` is then ignored.
      title: figure title; default ``"t = … h, N = … cells (… vertical)"``.
      limits: ((x0, x1), (y0, y1), (z0, z1)) axis limits, μm (default: this frame's
        extent, `frame_limits`); fix them to keep a movie from jumping.
      scale_bar: scale-bar length, μm (default: chosen from the width).
      dpi: resolution of the saved picture.
      figsize: figure size in inches (default 6.4 × 6.4 per view).
    Returns:
      the matplotlib Figure.
    """
    r, n, l = frame_arrays(frame)
    if not np.isfinite(R) or R <= 0:
        raise ConfigError(f"R must be a positive number of μm, got {R!r}")
    lim = limits if limits is not None else frame_limits(frame, R)
    if title is None:
        t = frame.get("t")
        nv = int(is_vertical(n).sum()) if len(n) else 0
        head = f"t = {t / 3600.0:.2f} h, " if t is not None else ""
        title = f"{head}N = {len(r)} cells ({nv} vertical)"

    if ax is not None:
        fig = ax.figure
        if getattr(ax, "name", "") == "3d":
            _draw_perspective(ax, r, n, l, R, lim)
        else:
            _draw_top(ax, r, n, l, R, lim, scale_bar)
        if title:
            ax.set_title(title, fontsize=10)
    else:
        views = _parse_views(views)
        plt = pyplot()
        fig = plt.figure(figsize=figsize or (6.4 * len(views), 6.4))
        for i, v in enumerate(views):
            if v == "top":
                a = fig.add_subplot(1, len(views), i + 1)
                _draw_top(a, r, n, l, R, lim, scale_bar)
                a.set_title("top view", fontsize=9)
            else:
                a = fig.add_subplot(1, len(views), i + 1, projection="3d")
                _draw_perspective(a, r, n, l, R, lim)
                a.set_title("perspective", fontsize=9)
        if title:
            fig.suptitle(title, fontsize=11)
        fig.subplots_adjust(left=0.02, right=0.98, bottom=0.02, top=0.9, wspace=0.04)
    if out is not None:
        fig.savefig(out, dpi=dpi)
    return fig


def _run_radius(rf, R) -> float:
    """R (μm): the argument, or else the run's (its stored config, the seed's if absent)."""
    return float(params_from_config(rf.config).R) if R is None else float(R)


def render_run(path, frame: int = -1, out: str = "frame.png", *,
               views=("top", "perspective"), dpi: int = 150, R: float | None = None):
    """Read frame ``frame`` (negative counts from the end) of a run file, save a PNG.

    R (μm): default the run's, from its stored config (`params_from_config`: the
    seed's 0.8 μm if the config has none).
    Raises `RunFileError` for a missing or bad file or one without frames, IndexError
    for a frame out of range.  Returns the output path.
    """
    rf = open_run(path)
    fr = rf.frame(int(frame))
    plt = pyplot()
    fig = render_frame(fr, _run_radius(rf, R), out, views=views, dpi=dpi)
    plt.close(fig)
    return out


def render_movie(path, out: str = "run.mp4", *, fps: int = 10, views=("top",),
                 frames=None, dpi: int = 100, progress: bool = True, R: float | None = None):
    """One picture per frame of a run file, written to an H.264 mp4.

    Axis limits (and the scale bar) are fixed over the whole movie from the extent of
    the last frame used, so the colony does not jump. Needs ``imageio-ffmpeg`` (the
    ffmpeg binary from PyPI).

    Args:
      path: run file.
      out: mp4 file.
      fps: frames per second of the movie.
      views: as in `render_frame`.
      frames: frame indices to use (default: all, in order).
      dpi: pixels per inch; each view is 6.4 in square (640 px at 100 dpi).
      progress: show a tqdm progress bar.
      R: cell radius (μm); default the run's (as in `render_run`).
    Returns:
      the number of frames written.
    Raises:
      `ConfigError` for bad arguments, `RunFileError` for a bad run file, IndexError
      for a frame out of range, RuntimeError without imageio-ffmpeg.
    """
    try:
        import imageio_ffmpeg
    except ImportError as e:
        raise RuntimeError("render_movie needs imageio-ffmpeg: pip install imageio "
                           "imageio-ffmpeg") from e
    from tqdm.auto import tqdm

    if not fps or fps <= 0:
        raise ConfigError(f"fps must be positive, got {fps!r}")
    views = _parse_views(views)
    rf = open_run(path)
    R = _run_radius(rf, R)
    idx = list(range(rf.n_frames)) if frames is None else [int(k) for k in frames]
    if not idx:
        raise ConfigError(f"{path}: no frames to render")
    for k in idx:
        if not -rf.n_frames <= k < rf.n_frames:
            raise IndexError(f"frame {k} out of range: {path} has {rf.n_frames} frames")
    last = rf.frame(idx[-1])
    lim = frame_limits(last, R)
    bar = scale_bar_length(lim[0][1] - lim[0][0])
    # pixel size: a multiple of 16 in both directions (H.264 macro blocks)
    w_px = int(round(6.4 * dpi / 16.0)) * 16
    size = (w_px * len(views) / dpi, w_px / dpi)

    plt = pyplot()
    writer = None
    count = 0
    try:
        for k in tqdm(idx, desc="render", unit="frame", disable=not progress):
            fig = render_frame(rf.frame(k), R, views=views, limits=lim, scale_bar=bar,
                               figsize=size)
            fig.set_dpi(dpi)
            fig.canvas.draw()
            img = np.asarray(fig.canvas.buffer_rgba())[..., :3]
            plt.close(fig)
            if writer is None:
                h, w = img.shape[:2]
                writer = imageio_ffmpeg.write_frames(
                    str(out), (w, h), fps=float(fps), codec="libx264",
                    pix_fmt_in="rgb24", pix_fmt_out="yuv420p", quality=7,
                    macro_block_size=16, ffmpeg_log_level="error")
                writer.send(None)
            writer.send(np.ascontiguousarray(img).tobytes())
            count += 1
    finally:
        if writer is not None:
            writer.close()
    return count
