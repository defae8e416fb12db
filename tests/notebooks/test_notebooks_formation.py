"""The TanDEM-X notebook runs end to end on a short horizon (its .ipynb is generated from the paired
jupytext ``.py`` and must stay in sync with it)."""

from __future__ import annotations

import pytest

from tests.helpers import ROOT, root_pythonpath

nbclient = pytest.importorskip("nbclient")
jupytext = pytest.importorskip("jupytext")

NOTEBOOK = ROOT / "notebooks" / "tandem_x.py"
HORIZON_DAYS = 2.0


@pytest.mark.slow
def test_tandem_x_notebook_executes(tmp_path, monkeypatch):
    nb = jupytext.read(NOTEBOOK)
    monkeypatch.setenv("TANDEM_X_HORIZON_DAYS", str(HORIZON_DAYS))
    monkeypatch.setenv("TANDEM_X_OUT", str(tmp_path))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("PYTHONPATH", root_pythonpath())
    client = nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                                     resources={"metadata": {"path": str(ROOT)}})
    client.execute()
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert f"horizon {HORIZON_DAYS:g} days" in text
    assert "min_rn_separation_m" in text and "RTN points" in text
    assert (tmp_path / "kept" / "run.rrd").is_file()
    assert (tmp_path / "uncontrolled" / "summary.json").is_file()


def test_paired_ipynb_matches_the_py_file():
    ipynb = NOTEBOOK.with_suffix(".ipynb")
    assert ipynb.is_file(), "generate it: jupytext --to ipynb notebooks/tandem_x.py"
    paired, source = jupytext.read(ipynb), jupytext.read(NOTEBOOK)
    code = lambda nb: [c.source for c in nb.cells]  # noqa: E731
    assert code(paired) == code(source)
    assert all(not c.get("outputs") for c in paired.cells if c.cell_type == "code")  # outputs not committed
