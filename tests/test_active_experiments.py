"""Experiments: tank CLI writes the table, joblib and Dask give identical results, sweeps, flow diagram."""

import json

import numpy as np
import pytest

from linegraph.errors import ConfigError


def tiny_tank(tmp_path):
    """The tank type I scenario cut to the hold and the first diagonal (fast)."""
    from linegraph.sources.data import scenario_dir

    d = json.loads((scenario_dir() / "tank_I.json").read_text())
    d["trajectory"]["legs"] = d["trajectory"]["legs"][:3]
    p = tmp_path / "tiny_tank.json"
    p.write_text(json.dumps(d))
    return str(p)


def test_tank_main_writes_results_keyed_by_config(tmp_path, monkeypatch, capsys):
    from linegraph.apps.experiments import tank

    scen = tiny_tank(tmp_path)
    orig = tank.run_grid
    monkeypatch.setattr(tank, "run_grid", lambda s, *a, **k: orig(scen, *a, **k))
    out = tmp_path / "out"
    assert tank.main(["--type", "I", "--runs", "2", "--backend", "ekf", "--out", str(out), "--jobs", "1",
                      "--quiet"]) == 0
    res = json.loads((out / "results.json").read_text())
    for c in ("DR", "P1", "P2", "P3", "A1", "A2", "IG"):
        assert {"mean", "std", "max", "frames_with_lines"} <= set(res[c]) and res[c]["runs"] == 2
        assert 0.0 <= res[c]["frames_with_lines"] <= 1.0 and res[c]["max"] >= res[c]["mean"] >= 0
    assert res["DR"]["frames_with_lines"] == 0.0 and res["meta"]["backend"] == "ekf"
    assert "thesis UKF mean" in (out / "table.md").read_text()
    assert "| A2 |" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        tank.main(["--type", "IV", "--out", str(out)])
    with pytest.raises(ConfigError):
        tank.TankConfig("I", runs=1, configs=("P9",))
    with pytest.raises(ConfigError):
        tank.TankConfig("I", runs=0)


def test_same_seed_same_table(tmp_path):
    from linegraph.apps.experiments.closed_loop import aggregate
    from linegraph.apps.experiments.tank import run_grid

    scen = tiny_tank(tmp_path)
    a = run_grid(scen, ("P3", "A2"), "ekf", [0, 1])
    b = run_grid(scen, ("P3", "A2"), "ekf", [0, 1])
    assert {c: aggregate(v) for c, v in a.items()} == {c: aggregate(v) for c, v in b.items()}


def test_joblib_and_dask_give_identical_results(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    pytest.importorskip("joblib")
    from linegraph.apps.experiments._parallel import run_tasks
    from linegraph.apps.experiments.tank import run_grid

    scen = tiny_tank(tmp_path)
    configs, seeds = ("DR", "P1", "A2"), [0, 1]
    serial = run_grid(scen, configs, "ekf", seeds, jobs=1)
    local = run_grid(scen, configs, "ekf", seeds, jobs=2)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            dask = run_grid(scen, configs, "ekf", seeds, client=client)
            by_address = run_grid(scen, ("P1",), "ekf", [1], scheduler=cluster.scheduler_address)
            # the bar follows completion order; the results still come back in task order
            shown = run_tasks(abs, [(-3,), (2,), (-1,)], client=client, progress=True, desc="dask tasks")
    assert serial == local == dask
    assert by_address["P1"] == [serial["P1"][1]]
    assert shown == [3, 2, 1] and "dask tasks" in capsys.readouterr().err


def test_parallel_errors():
    from linegraph.apps.experiments._parallel import run_tasks

    with pytest.raises(ConfigError):
        run_tasks(abs, [(1,)], jobs=0)
    assert run_tasks(abs, [(-1,), (2,)], jobs=1) == [1, 2]


def test_simplex_and_flow_field(tmp_path):
    from linegraph.apps.experiments.pier import flow_field, plot_flow, simplex

    s = simplex(0.1)
    assert len(s) == 66 and all(abs(sum(a) - 1) < 1e-9 for a in s)
    with pytest.raises(ConfigError):
        simplex(0.3)
    walls = np.array([[[0, 0], [4, 0]], [[4, 0], [4, 3]]], float)
    f = flow_field(walls, (0, 0, 4, 3), 1.0, fov=np.deg2rad(77), max_range=4.0, grid_spacing=0.5)
    assert f["direction"].shape == (3, 4) and np.all(np.isfinite(f["direction"]))
    png = tmp_path / "flow.png"
    plot_flow(tiny_tank(tmp_path), png, step=1.0)
    assert png.stat().st_size > 1000


def test_pier_table_small(tmp_path):
    from linegraph.apps.experiments.pier import format_pier_table, run_pier

    from linegraph.apps.experiments.pier import PierConfig

    res = run_pier(PierConfig(tiny_tank(tmp_path), runs=1, backends=("ekf",)))
    assert set(res["passive"]) == {"DR", "ekf"} and set(res["attentive"]) == {"DR", "ekf"}
    t = format_pier_table(res)
    # the thesis's rows are its Fort William pier: beside attention_D only
    assert "passive (FWD)" in t and "attentive (IG)" in t and "thesis" not in t
    res["meta"]["scenario"] = "attention_D"
    assert "thesis attentive" in format_pier_table(res)


def test_aggregate_statistics_by_hand():
    from linegraph.apps.experiments.closed_loop import aggregate

    runs = [{"mean": 1.5, "max": 2.0, "frames_with_lines": 1.0, "sightings": [2, 0], "errors": list(np.linspace(1, 2, 20))},
            {"mean": 0.5, "max": 1.0, "frames_with_lines": 0.5, "sightings": [0, 2], "errors": [0.5] * 20}]
    a = aggregate(runs)
    assert a["mean"] == pytest.approx(1.0) and a["std"] == pytest.approx(0.5) and a["max"] == 2.0
    assert a["frames_with_lines"] == 0.75 and a["sightings_per_wall"] == [1.0, 1.0] and a["runs"] == 2
    tenths = a["error_by_tenth"]
    assert len(tenths) == 10 and tenths[0] == pytest.approx((np.mean(np.linspace(1, 2, 20)[:2]) + 0.5) / 2, abs=1e-5)
    assert np.all(np.diff(tenths) > 0)  # the first run's error grows, the second's is flat
    with pytest.raises(ConfigError):
        aggregate([])


def test_paired_comparison_by_hand():
    from linegraph.apps.experiments.tank import format_table, paired_comparison

    res = {"P1": {"mean": 0.30, "std": 0, "max": 1, "frames_with_lines": 1, "run_means": [0.3, 0.3, 0.3, 0.3]},
           "P3": {"mean": 0.20, "std": 0, "max": 1, "frames_with_lines": 1, "run_means": [0.1, 0.2, 0.3, 0.2]},
           "A1": {"mean": 0.19, "std": 0, "max": 1, "frames_with_lines": 1, "run_means": [0.12, 0.15, 0.28, 0.21]},
           "meta": {"type": "I", "backend": "ukf", "runs": 4}}
    p = paired_comparison(res, "A1", "P3")
    d = np.array([0.02, -0.05, -0.02, 0.01])
    assert p["diff"] == pytest.approx(d.mean()) and p["se"] == pytest.approx(d.std(ddof=1) / 2)
    assert p["wins"] == 0.5 and p["runs"] == 4
    assert "A1 - P3 (best passive)" in format_table(res)
    res["A1"]["run_means"] = [0.1]
    with pytest.raises(ConfigError):
        paired_comparison(res, "A1", "P3")
