"""The marina notebook runs end to end on a 12-minute slice of the bundled log."""

from pathlib import Path

import nbformat
from nbclient import NotebookClient

from linegraph.sources.datasets import load_bundled

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "marina.ipynb"


def test_marina_notebook_committed_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")


def test_marina_notebook_runs_on_a_slice(tmp_path):
    t_end = float(load_bundled().mti.time[0]) + 720.0
    nb = nbformat.read(NOTEBOOK, as_version=4)
    cells = [c for c in nb.cells if "parameters" in c.get("metadata", {}).get("tags", [])]
    assert len(cells) == 1
    cells[0].source = (f"BACKENDS = ['dr', 'isam2']\nT_END = {t_end!r}\nMOUNTING_SWEEP = False\n"
                       f"OUT = {str(tmp_path / 'runs')!r}\n")
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    assert (tmp_path / "runs" / "compare.png").exists()
    for b in ("dr", "isam2"):
        assert (tmp_path / "runs" / b / "trajectory.tum").exists()
    text = "\n".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs
                     if o.get("output_type") == "stream")
    assert "isam2" in text
