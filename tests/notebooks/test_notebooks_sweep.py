"""The budget-sweep notebook: paired with its percent-format script, committed without outputs, and it runs.

The notebook is executed with nbclient on a short horizon (``KEEPSIM_NOTEBOOK_DAYS``) and few samples;
it must finish without an error and leave its sweep's tables.
"""

from __future__ import annotations

import json

import pytest

from tests.helpers import ROOT, root_pythonpath

NOTEBOOK = ROOT / "notebooks" / "budget_sweep.ipynb"
SCRIPT = ROOT / "notebooks" / "budget_sweep.py"


def test_the_notebook_matches_its_script_and_has_no_outputs():
    jupytext = pytest.importorskip("jupytext")
    nb = json.loads(NOTEBOOK.read_text())
    paired = jupytext.read(SCRIPT)
    assert [c["cell_type"] for c in nb["cells"]] == [c["cell_type"] for c in paired.cells]
    assert ["".join(c["source"]) for c in nb["cells"]] == [c["source"] for c in paired.cells]
    for cell in nb["cells"]:
        assert cell.get("outputs", []) == [] and cell.get("execution_count") is None


@pytest.mark.slow
def test_the_notebook_runs_on_a_short_horizon(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("KEEPSIM_NOTEBOOK_DAYS", "2")
    monkeypatch.setenv("KEEPSIM_NOTEBOOK_SAMPLES", "3")
    monkeypatch.setenv("KEEPSIM_NOTEBOOK_OUT", str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", root_pythonpath())
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    out = tmp_path / "budget_sweep_2d_3"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_finished"] == 6 and set(summary["policies"]) == {"absolute", "relative"}
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 2
