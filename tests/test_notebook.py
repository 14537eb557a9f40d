"""The walkthrough notebook executes (so it cannot rot): notebooks/walkthrough.ipynb.

Runs it with nbclient on a small colony (the notebook's own tiny config; 4 h of
growth, frames every 2 min), in a temporary directory.  Needs nbclient, nbformat
and ipykernel (the test extra); skipped without them.
"""

import os
import pathlib

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOK = pathlib.Path(__file__).resolve().parents[1] / "notebooks" / "walkthrough.ipynb"


def test_walkthrough_notebook_executes(tmp_path, monkeypatch):
    monkeypatch.setenv("BIOFILM_NOTEBOOK_T_END_H", os.environ.get("BIOFILM_NOTEBOOK_T_END_H", "4"))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 12            # the rendered frame and the eleven analysis figures
