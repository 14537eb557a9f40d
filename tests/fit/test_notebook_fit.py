"""The Σ0-fit notebook executes (so it cannot rot): notebooks/fit_sigma0.ipynb.

Runs it with nbclient at its "small" size (a 4-founder colony, dt = 5 s, 2 seeds, two
iterations per fit: a demonstration of every step, not a converged fit — the
full-size numbers are in docs/fit.md) in the notebooks directory.  Needs nbclient,
nbformat and ipykernel (the test extra); skipped without them.
"""

import pathlib

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOK = pathlib.Path(__file__).resolve().parents[2] / "notebooks" / "fit_sigma0.ipynb"


def test_fit_notebook_executes(monkeypatch):
    monkeypatch.setenv("BIOFILM_FIT_NOTEBOOK_SIZE", "small")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 3            # (a) the curve with tangents, (c) loss and Σ0, (d) the hours fit
    text = "".join(o.get("text", "") for o in outputs)
    assert "fitted" in text and "Sigma0 =" in text
