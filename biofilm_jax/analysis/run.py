"""A whole run: open a run file, rebuild its `Params`, and compute every observable
(`analyze_run` → `RunAnalysis`; its `.summary()` is the JSON of
``biofilm-jax analyze --json``).  Host side (h5py through `biofilm_jax.io`).

Units: μm, pN, s (expansion speed also in μm/h).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..config import config_from_dict
from ..errors import RunFileError
from ..io import RunFile
from ..params import MODES, OPTIONAL, SEED_T_DOUBLE, Params, seed_defaults
from .correlations import avalanche_analysis
from .events import MAX_EVENT_FRAME_INTERVAL, check_frame_interval, reorientation_events, track_table
from .forces import cell_contact_forces
from .frame import (
    colony_centre,
    core_radius,
    edge_radius,
    expansion_speed,
    frame_arrays,
    frame_counts,
    n_born,
    onset_time,
    pnz_histogram,
    radial_densities,
    surface_cells,
    vertical_kymograph,
)

__all__ = ["open_run", "params_from_config", "RunAnalysis", "analyze_run"]


def open_run(path) -> RunFile:
    """Open a run file for reading, with one-line errors.

    Args:
      path: a run file written by `biofilm_jax.io.RunWriter` (``biofilm-jax run``).
    Returns:
      the `biofilm_jax.io.RunFile`.
    Raises:
      `RunFileError` when the file is missing, unreadable, not a biofilm_jax run file,
      or has no frames; the message starts with the path.
    """
    rf = RunFile(path)  # missing, unreadable, not a run file: io's RunFileError
    if rf.n_frames == 0:
        raise RunFileError(f"{path}: has no frames")
    return rf


def params_from_config(config: dict) -> Params:
    """`Params` of a run's stored config (``RunFile.config``, μm–pN–s floats).

    A complete stored config (`biofilm_jax.config.config_to_dict`) is rebuilt by
    `biofilm_jax.config.config_from_dict`.  Configs that hold only some parameters
    (synthetic files may store only R) take the seed's defaults (`seed_defaults`) of
    the run's mode for the rest.
    """
    cfg = config if isinstance(config, dict) else {}
    given = cfg.get("params", {})
    names = [f.name for f in dataclasses.fields(Params) if f.name not in OPTIONAL]
    if all(k in given for k in names) and all(k in cfg for k in ("mode", "run", "init")):
        return config_from_dict(cfg).params
    mode = cfg.get("mode", "quasi3d")
    d = seed_defaults(mode if mode in MODES else "quasi3d")
    return Params(**{k: float(given[k]) if k in given else v for k, v in d.items()})


@dataclasses.dataclass
class RunAnalysis:
    """Everything `analyze_run` computes for one run (numpy arrays; μm, pN, s).

    Attributes:
      path, config, R (μm), l_div (μm), n_founders.
      t (F,) s; n_alive, n_removed, n_divisions, n_born, n_surface, n_vertical (F,);
      vertical_fraction (F,) of surface cells; radius (F,) edge R_B (μm);
      core (F,) vertical-core radius (μm); centres (F, 2) μm.
      t_onset (s or None); speed: `expansion_speed` dict.
      pnz: (density, counts, edges) of the final frame; radial: `radial_densities`
      of the final frame; kymograph: (t, edges, frac).
      final_forces: `cell_contact_forces` of the final frame (or None).
      table: `track_table`; events: `reorientation_events`; aval: `avalanche_analysis`
      (None without events); frame_warning: message or None; frame_interval (s).
    """

    path: str
    config: dict
    R: float
    l_div: float
    n_founders: int
    t: np.ndarray
    n_alive: np.ndarray
    n_removed: np.ndarray
    n_divisions: np.ndarray
    n_born: np.ndarray
    n_surface: np.ndarray
    n_vertical: np.ndarray
    vertical_fraction: np.ndarray
    radius: np.ndarray
    core: np.ndarray
    centres: np.ndarray
    t_onset: float | None
    speed: dict
    pnz: tuple
    radial: dict
    kymograph: tuple
    final_frame: dict
    final_forces: dict | None
    table: dict
    events: dict
    aval: dict | None
    frame_interval: float
    frame_warning: str | None

    def summary(self) -> dict:
        """The JSON summary of ``biofilm-jax analyze --json`` (plain Python types)."""
        def lst(a, f=float):
            return [f(x) for x in np.asarray(a).tolist()]

        density, counts, edges = self.pnz
        ev = self.events
        code = isinstance(self.config, dict) and self.config.get("units") == "code"
        out = {
            "path": self.path,
            "units": ({k: "code" for k in ("length", "time", "force", "pressure")}
                      | {"expansion_speed": "code (speed_um_per_s: length/time)", "system": "code"}
                      if code else
                      {"length": "um", "time": "s", "force": "pN", "pressure": "pN/um",
                       "expansion_speed": "um/h"}),
            "t": lst(self.t),
            "n_alive": lst(self.n_alive, int),
            "n_removed": lst(self.n_removed, int),
            "n_divisions": lst(self.n_divisions, int),
            "n_born": lst(self.n_born, int),
            "n_surface": lst(self.n_surface, int),
            "n_vertical": lst(self.n_vertical, int),
            "vertical_fraction": lst(self.vertical_fraction),
            "t_onset": self.t_onset,
            "radius": lst(self.radius),
            "core_radius": lst(self.core),
            "expansion_speed": self.speed,
            "pnz_hist": {"edges": lst(edges), "counts": lst(counts, int), "density": lst(density),
                         "t": float(self.t[-1])},
            "frame_interval_s": self.frame_interval,
            "frame_interval_ok": self.frame_warning is None,
            "n_reorientation_events": int(len(ev["t_r"])),
            "mean_reorientation_pressure": (float(np.nanmean(ev["p_r"])) if len(ev["p_r"])
                                            and np.isfinite(ev["p_r"]).any() else None),
            "warnings": [self.frame_warning] if self.frame_warning else [],
        }
        if self.final_forces is not None:
            p = self.final_forces["pressure"]
            out["mean_surface_pressure_final"] = float(p.mean()) if len(p) else None
        if self.aval is not None and self.aval["n_events"]:
            a = self.aval
            out.update(mean_avalanche_size=a["mean_size"], null_mean_avalanche_size=a["null_mean_size"],
                       avalanche_scale=a["scale"], null_avalanche_scale=a["null_scale"],
                       n_avalanches=int(len(a["sizes"])), t_f_s=a["t_f"],
                       t_f_measured=a["t_f_measured"], l_f_um=a["l_f"])
        return _finite_or_none(out)


def _finite_or_none(x):
    if isinstance(x, dict):
        return {k: _finite_or_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite_or_none(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _frame_indices(n_frames: int, stride: int) -> np.ndarray:
    """Every ``stride``-th frame index and the last one, (F,) int."""
    ks = np.arange(0, n_frames, max(1, int(stride)))
    return ks if ks[-1] == n_frames - 1 else np.r_[ks, n_frames - 1]


def _frame_series(frames, R: float, dr: float) -> dict:
    """Per-frame counts, colony centre, edge radius R_B and vertical-core radius.

    Returns a dict of (F,) arrays ``n_surface``, ``n_vertical``, ``vertical_fraction``,
    ``radius`` (μm), ``core`` (μm), and ``centres`` (F, 2) μm.
    """
    counts = [frame_counts(fr, R) for fr in frames]
    centres, radius, core = [], [], []
    for fr in frames:
        r, n, l = frame_arrays(fr)
        s = surface_cells(r, n, l, R)
        c = colony_centre(r, s)
        centres.append(c)
        radius.append(edge_radius(r, n, l, R, centre=c, mask=s))
        rd = radial_densities(r, n, l, R, centre=c, dr=dr)
        core.append(core_radius(rd["r"], rd["vertical_fraction"]))
    return {"n_surface": np.array([c["n_surface"] for c in counts]),
            "n_vertical": np.array([c["n_vertical"] for c in counts]),
            "vertical_fraction": np.array([c["vertical_fraction"] for c in counts]),
            "centres": np.array(centres), "radius": np.array(radius), "core": np.array(core)}


def analyze_run(path, *, forces: bool = True, fit_window=None, dr: float = 2.0,
                t_f=None, seed: int = 0, stride: int = 1, progress: bool = False,
                warn: bool = True) -> RunAnalysis:
    """All observables of a run file (the analyses of ``biofilm-jax analyze``).

    Args:
      path: run file (`biofilm_jax.io.RunFile`).
      forces: compute contact forces every frame (needed for pressures, reorientation
        events and avalanches; JAX, ~0.1 s per 1,000-cell frame on a CPU).
      fit_window: (t0, t1) s of the expansion-speed fit (default the last half).
      dr: radial bin (μm) of densities and the kymograph.
      t_f: avalanche time cutoff (s); default measured (`facilitation_time`).
      seed: random seed of the null models.
      stride: use every ``stride``-th frame only (and the last), e.g. to see what a
        coarser frame interval would give.
      warn: emit `FrameIntervalWarning` for coarse frames.
    Returns:
      `RunAnalysis`.
    Raises:
      `RunFileError` for a missing or unreadable file or one without frames (`open_run`).
    """
    rf = open_run(path)
    params = params_from_config(rf.config)
    R, l_div = float(params.R), float(params.l_div)
    n_founders = int(rf.config.get("init", {}).get("n_cells", 1)) if isinstance(rf.config, dict) else 1
    ks = _frame_indices(rf.n_frames, stride)
    frames = [rf.frame(int(k)) for k in ks]
    t = np.asarray(rf.times, float)[ks]
    ser = _frame_series(frames, R, dr)
    centres = ser["centres"]
    fin = frames[-1]
    rfin, nfin, lfin = frame_arrays(fin)
    table = track_table(frames, params, forces=forces, progress=progress)
    frame_interval = float(np.median(np.diff(t))) if len(t) > 1 else float("nan")
    # code units: the seed's time scales (in s) as fractions of its doubling time
    code = isinstance(rf.config, dict) and rf.config.get("units") == "code"
    ts = float(params.t_double) / SEED_T_DOUBLE if code else 1.0
    msg = (check_frame_interval(t, MAX_EVENT_FRAME_INTERVAL * ts, warn=warn,
                                **(dict(rerun_key="run.frame_interval", rerun_scale=1.0, unit="t.u.") if code else {}))
           if forces else None)
    events = reorientation_events(table)
    aval = None
    if forces and len(events["t_r"]):
        aval = avalanche_analysis(events, centres[-1], l_div, t_f=t_f, seed=seed,
                                  dt_bin=max(10.0 * ts, frame_interval), resolution=frame_interval,
                                  time_scale=ts)
    n_div = np.asarray(rf.n_divisions)[ks]
    return RunAnalysis(
        path=str(path), config=rf.config, R=R, l_div=l_div, n_founders=n_founders, t=t,
        n_alive=np.asarray(rf.counts)[ks], n_removed=np.asarray(rf.n_removed)[ks],
        n_divisions=n_div, n_born=n_born(n_founders, n_div),
        n_surface=ser["n_surface"], n_vertical=ser["n_vertical"],
        vertical_fraction=ser["vertical_fraction"], radius=ser["radius"], core=ser["core"],
        centres=centres, t_onset=onset_time(t, ser["vertical_fraction"]),
        speed=expansion_speed(t, ser["radius"], fit_window),
        pnz=pnz_histogram(nfin, surface_cells(rfin, nfin, lfin, R)),
        radial=radial_densities(rfin, nfin, lfin, R, centre=centres[-1], dr=dr),
        kymograph=vertical_kymograph(frames, R, dr=dr, centres=centres),
        final_frame=fin,
        final_forces=cell_contact_forces(fin, params) if forces and len(lfin) else None,
        table=table, events=events, aval=aval, frame_interval=frame_interval,
        frame_warning=msg)
