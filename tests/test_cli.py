"""The command line: help, version, simulate outputs, clean errors on bad arguments."""

import json
import subprocess
import sys

import numpy as np
import pytest

from linegraph import __version__
from linegraph.apps.cli import main


def test_help_and_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    assert "simulate" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["--version"])
    assert __version__ in capsys.readouterr().out


def test_simulate_writes_outputs(tmp_path):
    out = tmp_path / "run"
    assert main(["simulate", "--scenario", "loop", "--backend", "isam2", "--seed", "3", "--out", str(out), "--quiet"]) == 0
    for name in ("trajectory.tum", "trajectory_aligned.tum", "ground_truth.tum", "metrics.json", "map.json",
                 "trajectory.png", "config.json"):
        assert (out / name).exists(), name
    m = json.loads((out / "metrics.json").read_text())
    for key in ("xy_error_mean", "xy_error_max", "xy_error_rmse", "runtime_s"):
        assert np.isfinite(m[key])
    lm = json.loads((out / "map.json").read_text())["landmarks"]
    assert lm and {"rho", "theta", "length", "d", "covariance", "endpoints"} <= set(lm[0])
    assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_same_seed_same_result(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        main(["simulate", "--backend", "dr", "--seed", "4", "--out", str(d), "--quiet", "--no-plot"])
    assert (a / "trajectory.tum").read_text() == (b / "trajectory.tum").read_text()


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "linegraph.apps.cli", *args], capture_output=True, text=True)


@pytest.mark.parametrize("args", [
    ["simulate", "--scenario", "no-such-arena", "--out", "x"],
    ["simulate", "--backend", "nope", "--out", "x"],
    ["simulate", "--seed", "abc", "--out", "x"],
    ["simulate"],
    ["simulate", "--backend", "isam2", "--observation-model", "single", "--out", "x"],
    ["simulate", "--sensor", "sonar", "--out", "x"],
    ["simulate", "--backend", "dr", "--quiet", "--out", "/proc/not-writable/x"],
])
def test_bad_arguments_exit_nonzero_without_traceback(args, tmp_path):
    args = [a if a != "x" else str(tmp_path / "x") for a in args]
    r = _cli(*args)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    assert "error" in r.stderr.lower()


@pytest.mark.parametrize("gap, written", [("2.5", 2.5), ("inf", "inf")])
def test_config_file_and_set_reproduce_a_run_exactly(tmp_path, gap, written):
    """A run's config.json passed back with --config repeats it byte for byte; --set changes one
    value and config.json records it. An infinite setting (max_gap = inf: any gap) is strict
    JSON's text "inf" there, and reads back as the infinity."""
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    common = ["--quiet", "--no-plot"]
    assert main(["simulate", "--seed", "2", "--set", f"backend.association.max_gap={gap}", "--out", str(a)] + common) == 0
    saved = json.loads((a / "config.json").read_text())
    assert saved["seed"] == 2 and saved["backend"]["association"]["max_gap"] == written
    assert main(["simulate", "--config", str(a / "config.json"), "--out", str(b)] + common) == 0
    assert (a / "trajectory.tum").read_bytes() == (b / "trajectory.tum").read_bytes()
    assert json.loads((b / "config.json").read_text()) == saved
    # a named flag overrides the file, --set overrides both
    assert main(["simulate", "--config", str(a / "config.json"), "--seed", "5", "--set", "seed=6",
                 "--out", str(c)] + common) == 0
    assert json.loads((c / "config.json").read_text())["seed"] == 6


def test_toml_config_file(tmp_path):
    cfg = tmp_path / "run.toml"
    cfg.write_text('backend_name = "dr"\nseed = 3\n[backend]\nrobust = "huber"\n')
    assert main(["simulate", "--config", str(cfg), "--out", str(tmp_path / "o"), "--quiet", "--no-plot"]) == 0
    saved = json.loads((tmp_path / "o" / "config.json").read_text())
    assert saved["backend_name"] == "dr" and saved["seed"] == 3 and saved["backend"]["robust"] == "huber"


def test_marina_config_json_reads_back_to_the_same_config(tmp_path):
    from linegraph.config import from_dict
    from linegraph.apps.jobs.marina import MarinaJobConfig, run_marina

    cfg = from_dict(MarinaJobConfig, {"marina": {"scan": {"lines": {"consume": 3.5}}}, "backend": {"robust": "huber"}})
    run_marina(cfg, out=tmp_path, plot=False, progress=False, scan_indices=range(12, 20))
    assert from_dict(MarinaJobConfig, json.loads((tmp_path / "config.json").read_text())) == cfg


@pytest.mark.parametrize("args, words", [
    (["simulate", "--set", "backend.robus=huber"], ["backend.robust"]),
    (["simulate", "--set", "seed=one"], ["seed", "int"]),
    (["simulate", "--set", "seed"], ["KEY=VALUE"]),
    (["marina", "--set", "backend.graph=1"], ["backend.graph"]),
    (["simulate", "--config", "/no/such/file.toml"], ["file.toml"]),
])
def test_config_errors_name_the_key(args, words, tmp_path, capsys):
    assert main(args + ["--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and all(w in err for w in words), err


def test_help_lists_every_default_and_scenarios_are_listed(capsys):
    with pytest.raises(SystemExit):
        main(["marina", "--help"])
    text = capsys.readouterr().out
    for key in ("marina.scan.lines.consume", "backend.graph.relinearize_skip", "backend.association.max_gap",
                "marina.align_window"):
        assert key in text
    assert main(["scenarios"]) == 0
    listed = capsys.readouterr().out
    assert "loop" in listed and "tank_I" in listed and "attention_D" in listed


def test_errors_are_one_line_without_numpy_reprs():
    from linegraph.errors import one_line

    exc = ValueError(f"sigma {np.float64(0.5)!r} at index {np.int64(3)!r}\nand more")
    assert one_line(exc) == "sigma 0.5 at index 3 and more"
    assert len(one_line(ValueError("x" * 2000))) == 400


def test_a_bug_is_one_line_with_exit_1_unless_debugging(monkeypatch, capsys):
    import linegraph.apps.cli as cli

    def broken(argv):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(cli, "simulate_main", broken)
    assert cli.main(["simulate"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "ZeroDivisionError" in err and "LINEGRAPH_DEBUG" in err
    monkeypatch.setenv("LINEGRAPH_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        cli.main(["simulate"])


def _built(argv):
    """The config ``linegraph ARGV`` builds, without running the job."""
    from linegraph.apps.commandline import ConfigBuilt, stop_after_config

    with stop_after_config(), pytest.raises(ConfigBuilt) as built:
        main(argv)
    return built.value.config


def _short_filter_slam(folder):
    """The filter-slam arena with its first two legs flown once (10 s, 10 keyframes): a quick run."""
    from linegraph.sources.data import scenario_dir

    data = json.loads((scenario_dir() / "filter_slam.json").read_text())
    data["trajectory"].update(legs=data["trajectory"]["legs"][:2], repeat=1)
    path = folder / "short_filter_slam.json"
    path.write_text(json.dumps(data))
    return str(path)


@pytest.mark.parametrize("backend", ["ekf", "ukf"])
@pytest.mark.parametrize("backend_first", [True, False])
def test_observation_model_flag_applies_after_the_backend_in_either_order(backend, backend_first):
    pair = [["--backend", backend], ["--observation-model", "single"]]
    flags = pair[0] + pair[1] if backend_first else pair[1] + pair[0]
    cfg = _built(["simulate", "--scenario", "filter-slam", *flags, "--out", "unused"])
    assert (cfg.backend_name, cfg.backend.filter.observation_model) == (backend, "single")


@pytest.mark.parametrize("argv", [["--observation-model", "single", "--set", "backend_name=ekf"],
                                  ["--config", "single.toml", "--backend", "ekf"]])
def test_the_backend_from_a_later_layer_combines_with_the_observation_model(argv, tmp_path, monkeypatch):
    """--config, the flags and --set are layers applied at once: only the final settings are checked
    (the file's model was checked against the default isam2, the flag's before --set's backend)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "single.toml").write_text('[backend.filter]\nobservation_model = "single"\n')
    cfg = _built(["simulate", *argv, "--out", "unused"])
    assert (cfg.backend_name, cfg.backend.filter.observation_model) == ("ekf", "single")


def test_observation_model_single_runs_with_ekf_given_after_it(tmp_path, capsys):
    scenario = _short_filter_slam(tmp_path)
    assert main(["simulate", "--scenario", scenario, "--observation-model", "single", "--backend", "ekf",
                 "--out", str(tmp_path / "run"), "--quiet", "--no-plot"]) == 0
    saved = json.loads((tmp_path / "run" / "config.json").read_text())
    assert (saved["backend_name"], saved["backend"]["filter"]["observation_model"]) == ("ekf", "single")


@pytest.mark.parametrize("flags", [["--observation-model", "single", "--backend", "isam2"],
                                   ["--backend", "isam2", "--observation-model", "single"],
                                   ["--observation-model", "single"]])
def test_observation_model_single_with_a_graph_backend_is_a_one_line_error(flags, tmp_path, capsys):
    assert main(["simulate", *flags, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err == ("linegraph: error: --observation-model: observation model 'single' applies to the ekf and "
                   "ukf backends only\n")
    assert not (tmp_path / "x").exists()


def test_an_error_names_the_layer_that_causes_it_among_several(tmp_path, capsys):
    """With flags, a file and --set, the message still names the one whose key is wrong."""
    cfg = tmp_path / "run.toml"
    cfg.write_text("seed = 2\n")
    argv = ["simulate", "--config", str(cfg), "--backend", "ekf", "--observation-model", "single",
            "--set", "backend.robus=huber", "--out", str(tmp_path / "x")]
    assert main(argv) == 2
    assert capsys.readouterr().err.startswith("linegraph: error: --set: unknown key 'backend.robus'")
    cfg.write_text("sede = 2\n")
    assert main(argv[:-4] + argv[-2:]) == 2
    assert capsys.readouterr().err.startswith(f"linegraph: error: {cfg}: unknown key 'sede'")
