"""compare_backends: the same stream feeds every backend; table, formatter, 2-sigma series."""

import numpy as np
import pytest

from linegraph.errors import ConfigError
from linegraph.apps.experiments.compare import compare_backends, format_table, parse_backend, sigma_bounds


@pytest.fixture(scope="module")
def table():
    return compare_backends("filter-slam", ["dr", "ekf", "isam2"], [1, 2], observation_model="full")


def test_table_rows_and_pooled_summary(table):
    assert [(r["backend"], r["seed"]) for r in table.rows] == [(b, s) for s in (1, 2) for b in ("dr", "ekf", "isam2")]
    for s in table.summary:
        errs = np.concatenate([table.runs[(s["backend"], seed)].xy_error for seed in (1, 2)])
        assert s["mean"] == pytest.approx(errs.mean()) and s["max"] == pytest.approx(errs.max())
        assert s["std"] == pytest.approx(errs.std())
    # the filters beat dead reckoning on the same streams
    assert table.summary_for("ekf")["mean"] < 0.5 * table.summary_for("dr")["mean"]
    assert table.summary_for("isam2")["mean"] < 0.5 * table.summary_for("dr")["mean"]
    text = format_table(table)
    assert "mean [m]" in text and "isam2" in text and "/ DR" in text and text.count("\n") > 8


def test_online_covariances_give_two_sigma_bounds(table):
    r = table.runs[("ekf", 1)]
    err, bound = sigma_bounds(r)
    assert err.shape == bound.shape == (len(r.online_times), 3)
    assert np.all(bound > 0)
    # a consistent filter: most x/y errors within 2 sigma
    assert np.mean(np.abs(err[:, :2]) <= bound[:, :2]) > 0.8
    g = table.runs[("isam2", 1)]
    assert np.all(np.isfinite(sigma_bounds(g)[1]))


def test_single_model_and_bad_names():
    t = compare_backends("filter-slam", ["ekf"], [1], observation_model="single", keep_runs=False)
    assert t.summary[0]["backend"] == "ekf-single" and t.runs == {}
    assert parse_backend("ukf-single") == ("ukf", "single") and parse_backend("batch") == ("batch", "full")
    for bad in ("kalman", "isam2-single", "ekf-double"):
        with pytest.raises(ConfigError):
            parse_backend(bad)
    with pytest.raises(ConfigError):
        compare_backends("filter-slam", [], [1])


def test_compare_cli(tmp_path, capsys):
    import json

    from linegraph.apps.cli import main

    assert main(["experiment", "compare", "--scenario", "loop", "--backends", "dr,isam2", "--seeds", "1",
                 "--out", str(tmp_path), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "isam2" in out and "/ DR" in out
    summary = json.loads((tmp_path / "table.json").read_text())["summary"]
    assert summary[1]["mean"] < summary[0]["mean"]  # iSAM2 beats dead reckoning on loop
    with pytest.raises(SystemExit) as e:  # argparse's own error for a flag it cannot read
        main(["experiment", "compare", "--seeds", "1-x"])
    assert e.value.code == 2 and "bad list '1-x'" in capsys.readouterr().err
