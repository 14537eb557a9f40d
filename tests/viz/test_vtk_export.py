"""Tests of the ParaView export (biofilm_jax.viz.vtk_export, ``biofilm-jax export``) on
synthetic run files (biofilm_jax.analysis.synthetic): every file is read back with VTK's
own reader (vtkXMLPolyDataReader) and the .pvd with xml.etree."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

pytest.importorskip("vtk")
from vtkmodules.util.numpy_support import vtk_to_numpy  # noqa: E402
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader  # noqa: E402

from biofilm_jax.analysis import cell_contact_forces, params_from_config  # noqa: E402
from biofilm_jax.analysis import synthetic as S  # noqa: E402
from biofilm_jax.cli import main as cli_main  # noqa: E402
from biofilm_jax.errors import ConfigError  # noqa: E402
from biofilm_jax.io import RunFile  # noqa: E402
from biofilm_jax.viz import vtk_export  # noqa: E402

R = S.SEED_R


@pytest.fixture
def run(tmp_path):
    return S.write_run(tmp_path / "run.h5", S.lineage_frames(), times=[0.0, 612.5, 1234.25])


def _read(path):
    rd = vtkXMLPolyDataReader()
    rd.SetFileName(str(path))
    rd.Update()
    pd = rd.GetOutput()
    pts = vtk_to_numpy(pd.GetPoints().GetData())
    arrays = {}
    for data in (pd.GetPointData(), pd.GetCellData()):
        for i in range(data.GetNumberOfArrays()):
            arrays[data.GetArrayName(i)] = vtk_to_numpy(data.GetArray(i))
    return pd, pts, arrays


def _pvd(path):
    return [(float(d.get("timestep")), d.get("file")) for d in ET.parse(path).getroot().iter("DataSet")]


def test_every_cell_of_every_frame_with_its_fields(run, tmp_path):
    out = tmp_path / "vtk"
    info = vtk_export.export_vtk(run, out, pressure=False)
    rf = RunFile(run)
    entries = _pvd(info["pvd"])
    assert [t for t, _ in entries] == rf.times.tolist()          # exactly the run's times
    for k, (t, name) in enumerate(entries):
        fr = rf.frame(k)
        pd, pts, a = _read(out / name)
        M = len(fr["l"])
        assert pd.GetNumberOfPoints() == M and pd.GetNumberOfVerts() == M
        np.testing.assert_allclose(pts, fr["r"])
        np.testing.assert_allclose(a["orientation"], fr["n"])
        np.testing.assert_allclose(a["length"], fr["l"])
        np.testing.assert_allclose(a["radius"], R)
        np.testing.assert_allclose(a["n_z"], fr["n"][:, 2])
        assert a["id"].tolist() == fr["id"].tolist()
        assert a["parent"].tolist() == fr["parent"].tolist()
        np.testing.assert_allclose(a["t_birth"], fr["t_birth"])
        np.testing.assert_allclose(a["age"], t - fr["t_birth"])
        assert a["vertical"].tolist() == (np.abs(fr["n"][:, 2]) > 0.5).astype(int).tolist()
        np.testing.assert_allclose(a["glyph_scale"][:, 0], fr["l"] + 2 * R)
        np.testing.assert_allclose(a["glyph_scale"][:, 1:], 2 * R)
        assert "pressure" not in a


def test_every_and_pressure(run, tmp_path):
    info = vtk_export.export_vtk(run, tmp_path / "v", every=2, pressure=True)
    rf = RunFile(run)
    assert info["frames"] == [0, 2]
    assert [t for t, _ in _pvd(info["pvd"])] == rf.times[[0, 2]].tolist()
    _, _, a = _read(info["files"][-1])
    want = cell_contact_forces(rf.frame(2), params_from_config(rf.config))["pressure"]
    np.testing.assert_allclose(a["pressure"], want, rtol=1e-6, atol=1e-9)
    assert np.all(np.isfinite(a["pressure"])) and a["pressure"].max() > 0


def test_capsules_are_spherocylinders(run, tmp_path):
    info = vtk_export.export_vtk(run, tmp_path / "v", capsules=True, pressure=False)
    caps = _pvd(info["capsules_pvd"])
    assert len(caps) == 3 and all("capsules" in name for _, name in caps)
    fr = RunFile(run).frame(1)
    pd, pts, a = _read(tmp_path / "v" / caps[1][1])
    M = len(fr["l"])
    assert pd.GetNumberOfPolys() % M == 0
    assert sorted(set(a["cell"].tolist())) == list(range(M))
    # every vertex lies on its cell's spherocylinder: distance R from the centre segment
    cell = np.repeat(a["cell"], 4)                    # 4 vertices per quad, in order
    r, n, l = fr["r"][cell], fr["n"][cell], fr["l"][cell]
    s = np.clip(np.einsum("ij,ij->i", pts - r, n), -l / 2, l / 2)
    np.testing.assert_allclose(np.linalg.norm(pts - (r + s[:, None] * n), axis=1), R, atol=1e-5)
    assert a["id"][a["cell"] == 5][0] == fr["id"][5]


def test_cli_export(run, tmp_path, capsys):
    assert cli_main(["export", run, "--vtk", str(tmp_path / "out"), "--no-pressure"]) == 0
    assert "run.pvd" in capsys.readouterr().out
    assert len(list((tmp_path / "out").glob("run_*.vtp"))) == 3


def test_cli_export_bad_input(run, tmp_path, capsys):
    assert cli_main(["export", str(tmp_path / "nope.h5"), "--vtk", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "nope.h5" in err
    assert cli_main(["export", run, "--vtk", str(tmp_path / "o"), "--every", "0"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--every" in err
    with pytest.raises(ConfigError):
        vtk_export.export_vtk(run, tmp_path / "o", every=-1)
