"""``linegraph bench kalman``: the comparison runs and the library's form is the one that holds."""

import argparse
import json

import numpy as np
import pytest

from linegraph.apps.bench import kalman, write_figures


def test_bench_kalman_quick_run_writes_its_table(tmp_path, capsys):
    assert kalman.main(argparse.Namespace(quick=True, seed=0, out=str(tmp_path))) == 0
    rows = {r["form"]: r for r in json.loads((tmp_path / "bench_kalman.json").read_text())}
    assert set(rows) == set(kalman.FORMS)
    assert rows["inflated"]["raised"] == 0 and rows["inflated"]["below_round_off"] == 0
    assert rows["expanded"]["raised"] + rows["expanded"]["below_round_off"] > 0   # the case is a hard one
    assert "inflated" in capsys.readouterr().out


def test_benchmark_figures_are_strict_json_when_a_figure_is_not_finite(tmp_path):
    """A benchmark that could not measure a figure (NaN) still writes JSON every reader takes:
    the figure as null, the others as they are."""
    write_figures(tmp_path, "x", {"speedup": float("nan"), "ms": np.float64(1.5), "runs": [np.inf, 2]},
                  announce=False)
    text = (tmp_path / "bench_x.json").read_text()
    assert json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}")) == \
        {"speedup": None, "ms": 1.5, "runs": [None, 2]}
