"""PHD vs KF mapping experiment (docs/METHOD.md §6): the arena, the metrics, the must-shows, the CLI."""

import json

import numpy as np
import pytest

from linegraph.apps.cli import main as cli_main
from linegraph.errors import ConfigError
from linegraph.apps.experiments.phd_vs_kf import (evaluate_map, excursion_poses, load_experiment, run_experiment,
                                             run_phd_vs_kf, simulate_frames, wall_groups)


def test_arena_has_five_walls_and_the_arc_on_its_circle():
    cfg, m = load_experiment("low", 1)
    groups = wall_groups(m)
    assert len(groups) == 5 and sorted(i for g in groups for i in g) == list(range(len(m)))
    arc = next(g for g, w in zip(groups, m.extra["walls"]) if "arc" in w["name"])
    ends = m.segments[arc].reshape(-1, 2)
    # every chord end lies on the circle centred at (3, 0), radius sqrt(74)
    assert np.allclose(np.linalg.norm(ends - [3.0, 0.0], axis=1), np.sqrt(74.0), atol=1e-5)
    assert cfg.level.sigma_rho == 0.15 and cfg.level.clutter_rate == 0
    hi, _ = load_experiment("high", 1)
    assert hi.level.sigma_rho == 0.5 and np.isclose(np.rad2deg(hi.level.sigma_theta), 5) and hi.level.clutter_rate > 0
    with pytest.raises(ConfigError):
        load_experiment("medium", 1)


def test_trajectory_goes_out_and_back_from_the_origin():
    cfg, m = load_experiment("low", 3, excursions=3)
    poses = excursion_poses(cfg, m.segments, np.random.default_rng(0))
    trip = 1 + 2 * cfg.steps_out
    assert len(poses) == 3 * trip
    for k in range(3):
        p = poses[k * trip:(k + 1) * trip]
        assert np.allclose(p[0, :2], 0) and np.allclose(p[-1, :2], 0)
        # the way back retraces the way out
        assert np.allclose(p[cfg.steps_out + 1:, :2], p[:cfg.steps_out][::-1, :2])
    # the same seed gives the same frames
    a, b = simulate_frames(cfg, m), simulate_frames(cfg, m)
    assert np.array_equal(a.poses, b.poses) and a.sources == b.sources


def test_evaluate_map_truth_to_map_with_cutoff():
    truth = np.array([[5.0, 0.0], [5.0, np.pi / 2], [3.0, np.pi]])
    groups = [[0], [1, 2]]
    seen = np.array([True, True, False])
    lines = np.array([[5.1, 0.0], [20.0, 1.0]])
    e = evaluate_map(lines, truth, groups, seen, gate=0.3, cutoff=1.0)
    # line 0 at 0.1, line 1 unmapped (capped at 1), line 2 not seen yet
    assert e["rmse"] == pytest.approx(np.sqrt((0.1 ** 2 + 1.0) / 2))
    assert e["found"] == 1 and e["spurious"] == 1 and e["mapped"] == 2
    assert evaluate_map(np.zeros((0, 2)), truth, groups, seen)["found"] == 0


def test_low_noise_kf_beats_gm_phd_on_accuracy():
    """Must-show: at [0.15 m, 2 deg] without clutter the KF mapper's final landmark error is
    below GM-PHD's -- over seeds 1-5 on average, and on seed 1 (the CLI's default)."""
    kf, phd = [], []
    for seed in range(1, 6):
        cfg, m = load_experiment("low", seed)
        r = run_phd_vs_kf(cfg, m).metrics
        kf.append(r["kf_landmark_rmse_final"])
        phd.append(r["phd_landmark_rmse_final"])
        assert r["kf_landmarks_found"] == 5 and r["phd_landmarks_found"] == 5
    assert np.mean(kf) < np.mean(phd)
    assert kf[0] < phd[0]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_high_noise_with_clutter_gm_phd_recovers_four_of_five_walls(seed):
    """Must-show: at [0.5 m, 5 deg] with clutter lines GM-PHD still has >= 4 of the 5 walls at
    the end, and far fewer spurious lines than the KF mapper (which has no clutter model)."""
    cfg, m = load_experiment("high", seed)
    r = run_phd_vs_kf(cfg, m).metrics
    assert r["phd_landmarks_found"] >= 4
    assert r["phd_spurious_final"] < r["kf_spurious_final"] / 3


def test_cli_writes_metrics_series_and_plots(tmp_path, capsys):
    out = tmp_path / "pk"
    assert cli_main(["experiment", "phd-vs-kf", "--noise", "high", "--seed", "2", "--out", str(out), "--excursions", "2",
                     "--quiet"]) == 0
    met = json.loads((out / "metrics.json").read_text())
    for key in ("kf_landmark_rmse_final", "phd_landmark_rmse_final", "kf_landmarks_found", "phd_landmarks_found"):
        assert key in met
    n = met["frames"]
    assert n == 2 * 21
    assert len(met["series"]["kf_landmark_rmse"]) == n and len(met["series"]["visible_walls"]) == n
    for png in ("landmark_error.png", "visibility.png", "map.png"):
        assert (out / png).stat().st_size > 1000
    assert "GM-PHD" in capsys.readouterr().out
    # a noise level the arena does not define: a one-line error naming the levels it has
    assert cli_main(["experiment", "phd-vs-kf", "--noise", "loud", "--out", str(out), "--quiet"]) == 2
    assert "'loud'" in capsys.readouterr().err


def test_footprint_models_are_selectable():
    r = run_experiment("low", 1, excursions=1, pd_model="footprint", survival="everywhere").metrics
    assert r["phd_pd_model"] == "footprint" and r["phd_survival"] == "everywhere"
    with pytest.raises(ConfigError):
        load_experiment("low", 1, survival="never")
