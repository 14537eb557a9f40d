"""Scenes: ready-made sets of cells (host side, numpy) for benchmarks, tests and notebooks."""

from __future__ import annotations

import numpy as np

__all__ = ["packed_colony", "load_scene"]


def packed_colony(n_cells: int, params, seed: int = 0):
    """(r, n, l) of ~n_cells horizontal cells packed in a disc at rest height (μm)."""
    rng = np.random.default_rng(seed)
    R, l0 = float(params.R), float(params.l0)
    ldiv = float(params.l_div)
    pitch_x, pitch_y = ldiv / 2 + l0 / 2 + 2 * R, 2 * R * 0.98
    area = n_cells * pitch_x * pitch_y
    rad = np.sqrt(area / np.pi)
    xs = np.arange(-rad, rad + pitch_x, pitch_x)
    ys = np.arange(-rad, rad + pitch_y, pitch_y)
    X, Y = np.meshgrid(xs, ys)
    X = X + (np.arange(len(ys))[:, None] % 2) * pitch_x / 2
    pts = np.c_[X.ravel(), Y.ravel()]
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) <= rad][:n_cells]
    m = len(pts)
    phi = rng.normal(0, 0.05, m)
    n = np.c_[np.cos(phi), np.sin(phi), np.zeros(m)]
    l = rng.uniform(l0, 0.5 * (l0 + ldiv), m)
    r = np.c_[pts, np.full(m, R - float(params.delta0))]
    return r, n, l


def load_scene(path):
    """(r, n, l) of the cells in an .npz file with arrays r (M, 3), n (M, 3), l (M,), in μm
    (e.g. ``../shared/perf/make_scene.py``); n is normalised by `state.make_state`.

    Raises:
      errors.ConfigError naming the file and what is wrong with it.
    """
    from ..errors import ConfigError

    try:
        with np.load(path) as f:
            arrays = {k: np.asarray(f[k], float) for k in ("r", "n", "l") if k in f}
    except (OSError, ValueError) as e:
        raise ConfigError(f"scene {path}: cannot be read as an .npz file ({e})") from None
    missing = [k for k in ("r", "n", "l") if k not in arrays]
    if missing:
        raise ConfigError(f"scene {path}: has no array {', '.join(missing)} (needs r (M, 3), n (M, 3), l (M,), μm)")
    r, n, l = arrays["r"], arrays["n"], arrays["l"]
    m = len(l)
    if r.shape != (m, 3) or n.shape != (m, 3) or l.shape != (m,) or m == 0:
        raise ConfigError(f"scene {path}: arrays r {r.shape}, n {n.shape}, l {l.shape} do not describe "
                          "M > 0 cells (r (M, 3), n (M, 3), l (M,))")
    return r, n, l
