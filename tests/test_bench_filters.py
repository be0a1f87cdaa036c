"""bench filters: a quick-mode smoke run through the CLI, baselines included (no skips)."""

import json

from linegraph.apps.cli import main as cli_main


def test_bench_filters_quick(tmp_path, capsys):
    """Quick mode from a --config file, the seed from its flag; config.json records both."""
    cfg = tmp_path / "bench.toml"
    cfg.write_text("quick = true\nseed = 0\n")
    assert cli_main(["bench", "filters", "--config", str(cfg), "--seed", "1", "--out", str(tmp_path)]) == 0
    assert json.loads((tmp_path / "config.json").read_text()) == {"quick": True, "seed": 1}
    text = capsys.readouterr().out
    assert "filterpy" in text and "Stone Soup" in text
    res = json.loads((tmp_path / "bench_filters.json").read_text())
    assert [r["landmarks"] for r in res["slam"]] == [8, 50]
    for r in res["slam"]:
        assert r["ekf_ms"] > 0 and r["ukf_ms"] > 0 and r["filterpy_ukf_ms"] > 0
        # the same filter: one step of our UKF and filterpy's lands on (nearly) the same state
        assert r["ukf_vs_filterpy_max_dx"] < 0.02
    for r in res["phd"]:
        # the same update: equal posterior expected counts (births excluded)
        assert abs(r["ours_expected_count"] - r["stonesoup_expected_count"]) < 1e-6 * max(1.0, r["ours_expected_count"])
        assert r["ours_ms"] > 0 and r["stonesoup_ms"] > 0
