"""Notebooks: each is jupytext-paired, committed without outputs, and executed here on a short horizon."""

from __future__ import annotations

import json
import os

import pytest

from tests.helpers import ROOT, root_pythonpath

NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("nb", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_paired_and_has_no_outputs(nb):
    assert nb.with_suffix(".py").exists(), f"{nb.name} has no jupytext .py pair"
    doc = json.loads(nb.read_text())
    for cell in doc["cells"]:
        if cell["cell_type"] == "code":
            assert not cell.get("outputs"), f"{nb.name}: outputs are committed"


def test_every_notebook_is_executed_by_a_test():
    tests = "".join(p.read_text() for p in (ROOT / "tests").rglob("test_*.py"))
    for nb in NOTEBOOKS:  # executed as the .ipynb or as its paired .py read with jupytext
        assert nb.name in tests or f"{nb.stem}.py" in tests, f"no test executes {nb.name}"


@pytest.mark.slow
def test_absolute_vs_relative_notebook_runs(tmp_path, monkeypatch):
    import nbformat
    from nbclient import NotebookClient

    monkeypatch.setenv("KEEPSIM_NOTEBOOK_YEARS", "0.02")
    monkeypatch.setenv("KEEPSIM_NOTEBOOK_OUT", str(tmp_path / "out"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("PYTHONPATH", root_pythonpath())
    nb = nbformat.read(ROOT / "notebooks" / "absolute_vs_relative.ipynb", as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    assert (tmp_path / "out" / "comparison.csv").exists()
    assert os.environ["KEEPSIM_NOTEBOOK_YEARS"] == "0.02"
