"""Notebooks run top to bottom in their small mode (``JAXPLAN_NOTEBOOK_SMALL=1``; outputs
are not committed) and show their figures (the kernel's inline backend is left in place by
``jaxplan.plot``)."""

import os
import pathlib

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((pathlib.Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs_and_is_stripped(path, monkeypatch):
    monkeypatch.setenv("JAXPLAN_NOTEBOOK_SMALL", "1")  # the kernel inherits the environment
    assert os.environ["JAXPLAN_NOTEBOOK_SMALL"] == "1"
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert not cell.outputs and cell.execution_count is None, (
                f"{path.name}: strip outputs before commit"
            )
    client = NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    errors = [o for o in outputs if o.output_type == "error"]
    assert not errors
    draws = any("plot." in c.source or "plt." in c.source for c in nb.cells if c.cell_type == "code")
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert images or not draws, f"{path.name}: draws figures but shows none (was the backend switched?)"
