"""notebooks/attention.ipynb runs end to end on reduced settings (QUICK = True)."""

from pathlib import Path

import pytest

NB = Path(__file__).resolve().parents[1] / "notebooks" / "attention.ipynb"


def test_attention_notebook_runs_quick():
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    nb = nbformat.read(NB, as_version=4)
    params = [c for c in nb.cells if "parameters" in c.get("metadata", {}).get("tags", [])]
    assert params and "QUICK = False" in params[0].source
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")  # committed without outputs
    params[0].source = "QUICK = True\nJOBS = 1"
    nbclient.NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(NB.parent)}}).execute()
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "| A2 |" in text and "thesis attentive" in text
