"""The command line: help, version, simulate outputs, clean errors on bad arguments."""

import json
import subprocess
import sys

import numpy as np
import pytest

from linegraph import __version__
from linegraph.cli import main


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
    for name in ("trajectory.tum", "ground_truth.tum", "metrics.json", "map.json", "trajectory.png", "config.json"):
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
    return subprocess.run([sys.executable, "-m", "linegraph.cli", *args], capture_output=True, text=True)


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
