"""Long surveys (linegraph.sources.sim.survey) and ``linegraph bench scaling``."""

import pytest

from linegraph.apps.bench.scaling import flatness, format_table, run_scaling
from linegraph.apps.cli import main as cli_main
from linegraph.sources.sim.survey import SurveyConfig, survey_map


def test_survey_world_has_four_walls_a_finger_and_a_corridor_eight():
    quay = survey_map(SurveyConfig(keyframes=200))
    corridor = survey_map(SurveyConfig(keyframes=200, corridor=True))
    assert len(quay) % 4 == 0 and len(corridor) == 2 * len(quay)
    # long enough for the track: 200 s at 0.5 m/s plus a sensor range each side
    xmin, _, xmax, _ = quay.bounds()
    assert xmax - xmin >= 200 * 0.5 + 2 * 20.0


def test_bench_scaling_rows_and_batch_baseline():
    rows = run_scaling(SurveyConfig(compass_sigma_deg=None), checkpoints=(40, 80), window=20)
    assert [r["keyframes"] for r in rows] == [40, 80]
    assert rows[1]["landmarks"] > rows[0]["landmarks"] > 0
    for r in rows:
        assert r["isam2_step_ms_p95"] >= r["isam2_step_ms_median"] > 0
        assert r["batch_iterations"] >= 1 and r["batch_warm_ms"] > 0
        # iSAM2 and a batch solve of the same graph agree
        assert abs(r["isam2_xy_error_m"] - r["batch_xy_error_m"]) < 0.05
    table = format_table(rows)
    assert "LM warm" in table and len(table.splitlines()) == 4
    assert "median at 80 / median at 40 keyframes" in flatness(rows, 40, 80)


def test_bench_scaling_is_a_registered_command(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli_main(["bench", "--help"])
    assert exit_.value.code == 0 and "scaling" in capsys.readouterr().out
