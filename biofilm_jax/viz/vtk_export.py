"""A run as VTK files for ParaView: one PolyData file (.vtp) per frame and a .pvd time
series (host side: numpy + the ``vtk`` package, imported only inside the functions).

``export_vtk(path, out_dir)`` writes, for each kept frame k of the run ``RUN.h5``:

* ``RUN_{k:05d}.vtp`` — one point per cell at its centre r (μm), with a vertex cell each,
  and the point-data arrays

    ``orientation`` (M, 3) unit n; ``length`` (M,) cylinder length ℓ (μm);
    ``radius`` (M,) R (μm); ``n_z`` (M,); ``vertical`` (M,) 0/1 (|n_z| > 0.5, the rule
    of `biofilm_jax.viz.render`); ``id``, ``parent`` (M,) int64; ``t_birth`` (M,) s;
    ``age`` (M,) t − t_birth (s); ``glyph_scale`` (M, 3) = (ℓ + 2R, 2R, 2R) μm, the
    cell's extent along and across its axis; ``pressure`` (M,) surface pressure,
    pN/μm (`biofilm_jax.analysis.cell_contact_forces`; absent with ``pressure=False``)

  so that ParaView's Glyph filter (orientation array ``orientation``, scale array
  ``glyph_scale``, see docs/viewer.md) draws the cells;
* with ``capsules=True`` also ``RUN_capsules_{k:05d}.vtp`` — each cell tessellated as a
  spherocylinder (`biofilm_jax.viz.render.capsule_mesh`; quads, float32 vertices with
  smooth point normals), the same arrays as cell data of every quad plus ``cell`` (row
  in the frame);
* ``RUN.pvd`` (and ``RUN_capsules.pvd``) — ParaView's time-series index: one
  ``<DataSet timestep="t" file="…"/>`` per frame, t the frame's time in s.

Files are written by ``vtkXMLPolyDataWriter`` (binary, zlib-compressed) and read back by
``vtkXMLPolyDataReader`` (`read_vtp`); the .pvd is a few lines of XML (xml.etree:
VTK's pip package has no PVD writer).  Bad arguments raise `ConfigError`, bad run files
`RunFileError`; without the ``vtk`` package `VTKMissing` (a RuntimeError).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET

import numpy as np

from ..analysis import frame_arrays, open_run, params_from_config
from . import render
from .viewer import frame_indices, frame_pressures

__all__ = ["VTKMissing", "POINT_FIELDS", "frame_polydata", "capsule_polydata", "export_vtk",
           "read_vtp", "read_pvd"]

#: the per-cell arrays of every exported frame (and ``pressure`` when computed)
POINT_FIELDS = ("orientation", "length", "radius", "n_z", "vertical", "id", "parent",
                "t_birth", "age", "glyph_scale")


class VTKMissing(RuntimeError):
    """The ``vtk`` package is not installed (``pip install vtk``)."""


def _vtk():
    """The vtk modules used here, imported lazily; `VTKMissing` without the package."""
    try:
        from vtkmodules.util import numpy_support
        from vtkmodules.vtkCommonCore import vtkPoints
        from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData
        from vtkmodules.vtkIOXML import vtkXMLPolyDataReader, vtkXMLPolyDataWriter
    except ImportError as e:
        raise VTKMissing("the VTK export needs the vtk package: pip install vtk "
                         f"(or pip install 'biofilm_jax[vtk]'); {e}") from None
    return dict(np=numpy_support, Points=vtkPoints, CellArray=vtkCellArray,
                PolyData=vtkPolyData, Reader=vtkXMLPolyDataReader, Writer=vtkXMLPolyDataWriter)


def _cell_fields(frame: dict, R: float, pressure=None) -> dict:
    """The per-cell arrays (`POINT_FIELDS`, and ``pressure`` if given) of a frame."""
    r, n, l = frame_arrays(frame)
    M = len(l)
    out = {"orientation": n, "length": l, "radius": np.full(M, float(R)), "n_z": n[:, 2],
           "vertical": render.is_vertical(n).astype(np.uint8) if M else np.zeros(0, np.uint8),
           "id": np.asarray(frame["id"], np.int64), "parent": np.asarray(frame["parent"], np.int64),
           "t_birth": np.asarray(frame["t_birth"], float),
           "age": float(frame.get("t", 0.0)) - np.asarray(frame["t_birth"], float),
           "glyph_scale": np.column_stack([l + 2 * R, np.full(M, 2 * R), np.full(M, 2 * R)])}
    if pressure is not None:
        out["pressure"] = np.asarray(pressure, float).reshape(M)
    return out


def _add_arrays(V, data, fields: dict, repeat: int = 1):
    """Attach arrays (each row repeated ``repeat`` times) to a vtkPointData/vtkCellData."""
    for name, a in fields.items():
        a = np.repeat(np.asarray(a), repeat, axis=0)
        va = V["np"].numpy_to_vtk(np.ascontiguousarray(a), deep=True)
        va.SetName(name)
        data.AddArray(va)


def _polydata(V, points, offsets, conn, kind: str, dtype=np.float64):
    pd = V["PolyData"]()
    pts = V["Points"]()
    pts.SetData(V["np"].numpy_to_vtk(np.ascontiguousarray(points, dtype=dtype), deep=True))
    pd.SetPoints(pts)
    cells = V["CellArray"]()
    cells.SetData(V["np"].numpy_to_vtkIdTypeArray(np.asarray(offsets, np.int64), deep=True),
                  V["np"].numpy_to_vtkIdTypeArray(np.asarray(conn, np.int64), deep=True))
    (pd.SetVerts if kind == "verts" else pd.SetPolys)(cells)
    return pd


def frame_polydata(frame: dict, R: float, pressure=None):
    """vtkPolyData of a frame: one point (and vertex) per cell at its centre (μm), the
    arrays of `POINT_FIELDS` (and ``pressure``, pN/μm) as point data."""
    V = _vtk()
    r, _, _ = frame_arrays(frame)
    M = len(r)
    pd = _polydata(V, r.reshape(-1, 3), np.arange(M + 1), np.arange(M), "verts")
    _add_arrays(V, pd.GetPointData(), _cell_fields(frame, R, pressure))
    return pd


def capsule_polydata(frame: dict, R: float, pressure=None, n_around: int = 12, n_cap: int = 3):
    """vtkPolyData of a frame's cells as tessellated spherocylinders (μm): Q = (2 n_cap +
    1) n_around quads per cell (`render.capsule_mesh`), smooth point normals, the arrays
    of `POINT_FIELDS` (and ``pressure``) plus ``cell`` (row in the frame) as cell data."""
    V = _vtk()
    r, n, l = frame_arrays(frame)
    Q = (2 * n_cap + 1) * n_around
    quads = (render.capsule_mesh(r, n, l, R, n_around=n_around, n_cap=n_cap)[0] if len(l)
             else np.zeros((0, Q, 4, 3)))                               # a frame without cells
    M = len(l)
    pts = quads.reshape(-1, 3)
    cell = np.repeat(np.arange(M), Q * 4)
    s = np.clip(np.einsum("ij,ij->i", pts - r[cell], n[cell]), -0.5 * l[cell], 0.5 * l[cell])
    normal = pts - (r[cell] + s[:, None] * n[cell])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    pd = _polydata(V, pts, np.arange(0, 4 * M * Q + 1, 4), np.arange(4 * M * Q), "polys",
                   dtype=np.float32)                                  # a picture: float32
    vn = V["np"].numpy_to_vtk(np.ascontiguousarray(normal, dtype=np.float32), deep=True)
    vn.SetName("Normals")
    pd.GetPointData().SetNormals(vn)
    fields = dict(_cell_fields(frame, R, pressure), cell=np.arange(M, dtype=np.int64))
    _add_arrays(V, pd.GetCellData(), fields, repeat=Q)
    return pd


def _write_vtp(V, pd, path: str):
    w = V["Writer"]()
    w.SetFileName(path)
    w.SetInputData(pd)
    w.SetDataModeToBinary()
    w.SetCompressorTypeToZLib()
    if not w.Write():
        raise OSError(f"{path}: vtkXMLPolyDataWriter could not write it")


def _write_pvd(path: str, entries):
    """ParaView's .pvd collection: (time s, file name relative to the .pvd) pairs."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    col = ET.SubElement(root, "Collection")
    for t, name in entries:
        ET.SubElement(col, "DataSet", timestep=repr(float(t)), group="", part="0", file=name)
    ET.indent(root)
    ET.ElementTree(root).write(path, xml_declaration=True, encoding="utf-8")


def read_pvd(path) -> list[tuple[float, str]]:
    """(time s, absolute file path) of every DataSet of a .pvd, in file order."""
    base = os.path.dirname(os.path.abspath(str(path)))
    return [(float(d.get("timestep")), os.path.join(base, d.get("file")))
            for d in ET.parse(str(path)).getroot().iter("DataSet")]


def read_vtp(path) -> dict:
    """Read a .vtp back (vtkXMLPolyDataReader): ``points`` (P, 3), ``point_data`` and
    ``cell_data`` dicts of numpy arrays by name, ``n_cells``."""
    V = _vtk()
    rd = V["Reader"]()
    rd.SetFileName(str(path))
    rd.Update()
    pd = rd.GetOutput()
    if pd is None or pd.GetPoints() is None and pd.GetNumberOfCells():
        raise OSError(f"{path}: not a readable VTK PolyData file")
    pts = pd.GetPoints()
    out = {"points": V["np"].vtk_to_numpy(pts.GetData()) if pts else np.zeros((0, 3)),
           "n_cells": pd.GetNumberOfCells()}
    for key, data in (("point_data", pd.GetPointData()), ("cell_data", pd.GetCellData())):
        out[key] = {data.GetArrayName(i): V["np"].vtk_to_numpy(data.GetArray(i))
                    for i in range(data.GetNumberOfArrays())}
    return out


def export_vtk(path, out_dir, *, every: int = 1, capsules: bool = False,
               pressure: bool = True, progress=None) -> dict:
    """Write a run as .vtp files and a .pvd time series into ``out_dir`` (created).

    Args:
      path: run file ``RUN.h5``.  out_dir: the folder.
      every: keep every K-th frame and the last (`biofilm_jax.viz.viewer.frame_indices`).
      capsules: also write the tessellated spherocylinders (``RUN_capsules.pvd``).
      pressure: compute each cell's surface pressure (pN/μm, JAX on the CPU).
      progress: optional callable(i, n) after each frame.
    Returns:
      dict: ``pvd``, ``capsules_pvd`` (or None), ``files`` (the .vtp paths), ``frames``
      (the run's frame indices), ``times`` (s).
    Raises:
      `ConfigError`, `RunFileError`, `VTKMissing`, OSError (writing).
    """
    frame_indices(1, every)             # a bad --every before any work
    V = _vtk()
    rf = open_run(path)
    idx = frame_indices(rf.n_frames, every)
    R = float(params_from_config(rf.config).R)
    stem = os.path.splitext(os.path.basename(str(path)))[0]
    os.makedirs(out_dir, exist_ok=True)
    press = frame_pressures(rf, idx) if pressure else [None] * len(idx)
    files, entries, cap_entries = [], [], []
    for i, (k, p) in enumerate(zip(idx, press)):
        fr = rf.frame(k)
        name = f"{stem}_{k:05d}.vtp"
        _write_vtp(V, frame_polydata(fr, R, p), os.path.join(out_dir, name))
        files.append(os.path.join(out_dir, name))
        entries.append((fr["t"], name))
        if capsules:
            cname = f"{stem}_capsules_{k:05d}.vtp"
            _write_vtp(V, capsule_polydata(fr, R, p), os.path.join(out_dir, cname))
            files.append(os.path.join(out_dir, cname))
            cap_entries.append((fr["t"], cname))
        if progress:
            progress(i + 1, len(idx))
    pvd = os.path.join(out_dir, f"{stem}.pvd")
    _write_pvd(pvd, entries)
    cpvd = os.path.join(out_dir, f"{stem}_capsules.pvd") if capsules else None
    if cpvd:
        _write_pvd(cpvd, cap_entries)
    return {"pvd": pvd, "capsules_pvd": cpvd, "files": files, "frames": idx,
            "times": [float(t) for t, _ in entries]}
