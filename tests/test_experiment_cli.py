"""The experiment and bench commands share the config surface: --help lists every default, an
unknown --set key is a one-line error, a written config.json passed back with --config repeats
the results, and compare gives the same table on one worker or two."""

import functools
import json

import pytest

from linegraph.apps.cli import main

#: fields that are wall times, not results
WALL = {"wall_time_s", "runtime_s", "kf_ms_per_frame", "phd_ms_per_frame", "wall_s"}


def _results(path):
    """A results file's JSON text with the wall-time fields left out (NaN kept comparable)."""
    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if k not in WALL}
        return [strip(v) for v in x] if isinstance(x, list) else x
    return json.dumps(strip(json.loads(path.read_text())), sort_keys=True)


@pytest.mark.parametrize("command, keys", [
    (["experiment", "compare"], ["seeds", "backends", "backend.association.max_gap"]),
    (["experiment", "tank"], ["tank_type", "configs", "policy", "sonar"]),
    (["experiment", "pier"], ["attentive", "sweep.grid", "sweep.alpha_step", "table"]),
    (["experiment", "phd-vs-kf"], ["noise", "pd_model", "survival", "excursions"]),
    (["experiment", "select"], ["min_lengths", "scale_sigmas", "cross", "marina.scan.lines.min_length",
                                "backend.graph.odometry_scale_sigma"]),
    (["bench", "graph"], ["quick", "seed"]),
])
def test_help_lists_every_default(command, keys, capsys):
    with pytest.raises(SystemExit) as e:
        main(command + ["--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert "every default" in text and "--config" in text and "--set" in text
    defaults = text.split("every default", 1)[1]
    for key in keys:
        assert f"\n  {key} " in defaults, key


@pytest.mark.parametrize("command, key", [
    (["experiment", "compare"], "seedz"),
    (["experiment", "tank"], "runz"),
    (["experiment", "pier"], "sweep.grdi"),
    (["experiment", "phd-vs-kf"], "nosie"),
    (["experiment", "select"], "marina.scan.lines.min_lenght"),
    (["bench", "filters"], "quik"),
])
def test_unknown_set_key_is_a_one_line_error(command, key, tmp_path, capsys):
    assert main(command + ["--set", f"{key}=1", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and repr(key) in err and "Traceback" not in err, err
    assert not (tmp_path / "x").exists()  # nothing is run or written


def test_bad_values_are_one_line_errors(tmp_path, capsys):
    for args in (["experiment", "tank", "--set", "configs=[\"P9\"]"], ["experiment", "pier", "--sweep-alpha", "0.3"],
                 ["experiment", "compare", "--backends", "dr,kalman"], ["experiment", "phd-vs-kf", "--noise", "loud"]):
        assert main(args + ["--out", str(tmp_path / "x")]) == 2, args
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("linegraph: error:"), err


def test_compare_config_repeats_the_table_on_two_workers(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["experiment", "compare", "--scenario", "filter-slam", "--backends", "dr,ekf", "--seeds", "1,2",
                 "--set", "backend.association.max_gap=2.0", "--out", str(a), "--quiet"]) == 0
    saved = json.loads((a / "config.json").read_text())
    assert saved["backends"] == ["dr", "ekf"] and saved["seeds"] == [1, 2]
    assert saved["backend"]["association"]["max_gap"] == 2.0
    assert main(["experiment", "compare", "--config", str(a / "config.json"), "--jobs", "2", "--out", str(b),
                 "--quiet"]) == 0
    assert _results(a / "table.json") == _results(b / "table.json")
    assert json.loads((b / "config.json").read_text()) == saved
    rows = json.loads((a / "table.json").read_text())["rows"]
    assert [(r["backend"], r["seed"]) for r in rows] == [("dr", 1), ("ekf", 1), ("dr", 2), ("ekf", 2)]


def test_compare_max_gap_changes_the_filter_result():
    """The config's backend section reaches the backends (so --set backend.* is not ignored)."""
    from linegraph.estimation.backends import AssociationConfig, BackendConfig
    from linegraph.apps.experiments.compare import compare_backends

    base = compare_backends("filter-slam", ["ekf"], [1], keep_runs=False)
    tight = compare_backends("filter-slam", ["ekf"], [1], keep_runs=False,
                             backend_config=BackendConfig(association=AssociationConfig(max_gap=0.05)))
    assert base.summary[0]["mean"] != tight.summary[0]["mean"]


def test_tank_config_repeats_the_table(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["experiment", "tank", "--runs", "1", "--configs", "DR,P1", "--out", str(a), "--quiet"]) == 0
    saved = json.loads((a / "config.json").read_text())
    assert saved["configs"] == ["DR", "P1"] and saved["runs"] == 1 and saved["tank_type"] == "I"
    assert main(["experiment", "tank", "--config", str(a / "config.json"), "--out", str(b), "--quiet"]) == 0
    assert _results(a / "results.json") == _results(b / "results.json")
    assert (a / "table.md").read_text() == (b / "table.md").read_text()


def test_pier_config_repeats_table_and_sweep(tmp_path):
    from test_active_experiments import tiny_tank

    scen = tiny_tank(tmp_path)
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["experiment", "pier", "--scenario", scen, "--runs", "1", "--backends", "ekf", "--sweep-grid", "1.0",
                 "--sweep-backend", "ekf", "--sweep-runs", "1", "--out", str(a), "--quiet"]) == 0
    saved = json.loads((a / "config.json").read_text())
    assert saved["sweep"]["grid"] == [1.0] and saved["sweep"]["backend"] == "ekf" and saved["table"] is True
    res = json.loads((a / "results.json").read_text())
    assert set(res) == {"passive", "attentive", "configs", "paired", "meta", "sweep_grid"}
    assert set(res["paired"]) == {"A1", "A2", "IG"} and set(res["paired"]["A2"]["ekf"]) == {"diff", "se2", "lower", "ratio"}
    assert main(["experiment", "pier", "--config", str(a / "config.json"), "--out", str(b), "--quiet"]) == 0
    assert _results(a / "results.json") == _results(b / "results.json")


def test_phd_vs_kf_config_repeats_the_metrics(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["experiment", "phd-vs-kf", "--noise", "high", "--seed", "3", "--excursions", "1",
                 "--survival", "everywhere", "--no-plot", "--quiet", "--out", str(a)]) == 0
    saved = json.loads((a / "config.json").read_text())
    assert saved["excursions"] == 1 and saved["survival"] == "everywhere" and saved["seed"] == 3
    assert main(["experiment", "phd-vs-kf", "--config", str(a / "config.json"), "--no-plot", "--quiet",
                 "--out", str(b)]) == 0
    assert _results(a / "metrics.json") == _results(b / "metrics.json")
    assert json.loads((b / "metrics.json").read_text())["frames"] == 21


def test_select_takes_a_marina_config_and_repeats_itself(tmp_path, monkeypatch):
    """--config of a marina run's config.json is the base of every candidate; the study's own
    config.json repeats the selection. (The log is cut to a few scans to keep this short.)"""
    from linegraph.config import dump_json, from_dict
    from linegraph.apps.jobs.marina import MarinaJobConfig, run_marina
    from linegraph.sources.marina.source import build_stream
    from linegraph.apps.studies import marina_select

    scans = range(12, 20)
    monkeypatch.setattr(marina_select, "run_marina", functools.partial(run_marina, scan_indices=scans))
    monkeypatch.setattr(marina_select, "build_stream", lambda data, cfg: build_stream(data, cfg, scans))
    job = from_dict(MarinaJobConfig, {"backend_name": "ekf", "backend": {"robust": "huber"},
                                      "marina": {"scan": {"lines": {"min_length": 5.0}}}})
    (tmp_path / "marina.json").write_text(dump_json(job))
    a, b = tmp_path / "a", tmp_path / "b"
    common = ["--no-cross", "--quiet", "--set", "min_lengths=[5.0]", "--set", 'scale_sigmas=["none"]']
    assert main(["experiment", "select", "--config", str(tmp_path / "marina.json"), "--out", str(a)] + common) == 0
    run_cfg = from_dict(MarinaJobConfig, json.loads((a / "runs" / "L5_snone" / "config.json").read_text()))
    assert run_cfg.backend.robust == "huber" and run_cfg.backend_name == "isam2"
    assert run_cfg.marina.scan.lines.min_length == 5.0
    saved = json.loads((a / "config.json").read_text())
    assert saved["cross"] is False and saved["scale_sigmas"] == [None] and saved["backend"]["robust"] == "huber"
    assert main(["experiment", "select", "--config", str(a / "config.json"), "--quiet", "--out", str(b)]) == 0
    assert _results(a / "selection.json") == _results(b / "selection.json")
    # the scale sweep starts from the base's min_length (5 m), so it is the same candidate
    names = [r["name"] for r in json.loads((a / "selection.json").read_text())["candidates"]]
    assert names == ["L5_snone"]


def test_run_tasks_progress_goes_to_stderr_in_task_order(capsys):
    from linegraph.apps.experiments._parallel import run_tasks

    tasks = [(-3,), (2,), (-1,), (-7,)]
    assert run_tasks(abs, tasks, jobs=1, progress=True, desc="serial tasks") == [3, 2, 1, 7]
    assert run_tasks(abs, tasks, jobs=2, progress=True, desc="joblib tasks") == [3, 2, 1, 7]
    captured = capsys.readouterr()
    assert "serial tasks" in captured.err and "joblib tasks" in captured.err and "/4" in captured.err
    assert captured.out == ""
    assert run_tasks(abs, tasks, jobs=2, progress=False) == [3, 2, 1, 7]
    assert capsys.readouterr().err == ""
