"""The example notebook (issue 33): examples/run_in_a_notebook.ipynb executed as a reader runs
it, in a Jupyter kernel through nbclient: it flies Chapter 3's example, opens the run with
``concord.open_run``, and draws the trajectories and the agreement error against the bound."""

from __future__ import annotations

import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "run_in_a_notebook.ipynb"


@pytest.mark.timeout(300)
def test_the_example_notebook_runs_a_mission_and_draws_it(tmp_path, monkeypatch):
    monkeypatch.setenv("RUNS", str(tmp_path / "runs"))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(NOTEBOOK.parents[1]),
                                                                   os.environ.get("PYTHONPATH")])))
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not c.get("outputs") for c in notebook.cells if c.cell_type == "code"), "commit it without outputs"
    client = NotebookClient(notebook, timeout=240, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    outputs = [o for c in notebook.cells if c.cell_type == "code" for o in c.outputs]
    figures = [o for o in outputs if o.get("output_type") == "display_data" and "image/png" in o["data"]]
    assert len(figures) == 2  # the trajectories, the agreement against the bound
    assert "'reached': True" in outputs[-1]["data"]["text/plain"]
    assert len(list((tmp_path / "runs").iterdir())) == 1
