"""Execute the notebooks on reduced settings (their parameter cell replaced), with nbclient."""

from pathlib import Path

import nbformat
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"


def _with_parameters(nb, source: str):
    cells = [c for c in nb.cells if "parameters" in c.get("metadata", {}).get("tags", [])]
    assert len(cells) == 1, "a notebook needs exactly one cell tagged 'parameters'"
    cells[0].source = source
    return nb


def test_compare_backends_notebook_is_committed_without_outputs():
    nb = nbformat.read(NOTEBOOKS / "compare_backends.ipynb", as_version=4)
    for c in nb.cells:
        if c.cell_type == "code":
            assert not c.get("outputs") and c.get("execution_count") is None


def test_compare_backends_notebook_runs(tmp_path):
    nb = nbformat.read(NOTEBOOKS / "compare_backends.ipynb", as_version=4)
    _with_parameters(nb, 'SEEDS = [1]\nQUICK = True\nBACKENDS = ["dr", "ekf", "ukf", "isam2", "batch"]\n'
                         f'OUT = "{tmp_path / "out"}"')
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    text = "\n".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs
                     if o.get("output_type") == "stream")
    assert "filter-slam: XY error" in text and "isam2" in text and "GM-PHD" in text
    images = sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert images >= 3 + 6          # three comparison figures, three PNGs per noise level
    assert (tmp_path / "out" / "phd_vs_kf_high" / "metrics.json").exists()
