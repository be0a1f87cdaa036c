"""``linegraph bench kalman``: the comparison runs and the library's form is the one that holds."""

import argparse
import json

from linegraph.bench import kalman


def test_bench_kalman_quick_run_writes_its_table(tmp_path, capsys):
    assert kalman.main(argparse.Namespace(quick=True, seed=0, out=str(tmp_path))) == 0
    rows = {r["form"]: r for r in json.loads((tmp_path / "bench_kalman.json").read_text())}
    assert set(rows) == set(kalman.FORMS)
    assert rows["inflated"]["raised"] == 0 and rows["inflated"]["below_round_off"] == 0
    assert rows["expanded"]["raised"] + rows["expanded"]["below_round_off"] > 0   # the case is a hard one
    assert "inflated" in capsys.readouterr().out
