"""Runs on logs whose streams do not cover the whole run: a truth that starts late or stops
early, a sonar or DVL that ends before the others, scans that disagree with their own angles,
scans of absurd size, truths that cannot score anything. The run is always written, scored over
the part the truth covers, and says what it could not use."""

import json
import warnings

import numpy as np
import pytest

from linegraph.sources.bags.messages import sonar_from_laserscan
from linegraph.sources.bags.write import _scan_record
from linegraph.errors import CoverageWarning, DataError
from linegraph.jsonio import dumps
from linegraph.apps.pipeline import run_job
from linegraph.evaluation.evaluate import score, truth_covers
from linegraph.recording import Evaluation, Truth
from linegraph.sources.sim.harbour_bag import HarbourBagConfig, write_harbour_bag
from linegraph.sources.sim.scenario import load_scenario, simulate
from tests.test_run_bag import _run, vehicle_toml  # noqa: F401 (vehicle_toml: a fixture)

WALLS = 15


def _line_truth(t):
    t = np.asarray(t, float)
    return np.column_stack([0.5 * t, np.zeros_like(t), np.zeros_like(t)])


def test_truth_covers_its_span_and_not_its_gaps():
    tt = np.array([1.0, 2.0, 3.0, 30.0, 31.0])
    q = np.array([0.5, 1.0, 2.5, 3.0, 10.0, 30.0, 30.5, 31.0, 31.5])
    assert truth_covers(q, tt, max_gap=10.0).tolist() == [False, True, True, True, False, True, True, True, False]


def test_score_uses_only_the_overlap_and_reports_it():
    times = np.arange(0.0, 100.0, 1.0)
    est = _line_truth(times) + [0.1, 0.0, 0.0]
    truth = Truth(np.arange(20.0, 80.0, 0.5), _line_truth(np.arange(20.0, 80.0, 0.5)))
    sc = score(times, est, truth, Evaluation(align_window=None))
    assert sc.scored.sum() == 60 and sc.stats["xy_error_coverage"] == pytest.approx(0.6)
    assert sc.stats["xy_error_scored_span_s"] == pytest.approx(59.0)
    assert sc.stats["xy_error_mean"] == pytest.approx(0.1)
    assert len(sc.truth_at) == len(sc.errors) == 60 and len(sc.aligned) == 100


def test_the_fit_window_starts_at_the_first_scored_estimate():
    times = np.arange(0.0, 200.0, 1.0)
    rng = np.random.default_rng(5)
    est = _line_truth(times)
    # the first 50 s (no truth there) carry a large offset a fit over them would absorb
    truth = Truth(np.arange(50.0, 200.0), _line_truth(np.arange(50.0, 200.0)))
    est[times >= 50] += [0.0, 0.0, 0.0]
    est[times < 50, 1] += 10.0 + rng.normal(0, 0.1, (times < 50).sum())
    sc = score(times, est, truth, Evaluation(align_window=20.0))
    assert sc.n_fit == 21 and sc.stats["xy_error_mean"] < 1e-9


def test_too_little_truth_is_a_data_error_from_score():
    times = np.arange(0.0, 10.0)
    truth = Truth(np.array([20.0, 21.0]), _line_truth([20.0, 21.0]))
    with pytest.raises(DataError, match="covers 0 of the 10 estimates"):
        score(times, _line_truth(times), truth)


def test_a_run_whose_truth_covers_nothing_is_written_unscored(tmp_path):
    rec = simulate(load_scenario("filter-slam"), seed=0).recording()
    far = rec.truth.times + 1e5
    rec.truth = Truth(far, rec.truth.poses)
    with pytest.warns(CoverageWarning, match="not scored"):
        job = run_job(rec, "ekf", out=tmp_path / "out", plot=False)
    assert job.score is None and job.metrics["xy_error_coverage"] == 0.0
    assert "xy_error_unscored_reason" in job.metrics
    files = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert files == ["config.json", "map.json", "metrics.json", "trajectory.tum"]


def test_a_truth_of_absurd_values_still_writes_valid_json(tmp_path):
    rec = simulate(load_scenario("filter-slam"), seed=0).recording()
    rec.truth = Truth(rec.truth.times, np.full_like(rec.truth.poses, 1e300))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        run_job(rec, "ekf", out=tmp_path / "out", plot=False)
    text = (tmp_path / "out" / "metrics.json").read_text()
    json.loads(text, parse_constant=lambda c: pytest.fail(f"metrics.json holds {c}"))


def test_dumps_writes_null_for_non_finite_numbers():
    assert json.loads(dumps({"a": float("inf"), "b": np.float64("nan"), "c": np.array([1.0, -np.inf])})) == \
        {"a": None, "b": None, "c": [1.0, None]}


# -- bags whose streams do not cover the survey ----------------------------------------------

def test_truth_late_and_early_sonar_end_scores_the_overlap(vehicle_toml, tmp_path):
    cfg = HarbourBagConfig(seed=6, outages=(("ground_truth", 0.0, 20.0), ("ground_truth", 400.0, np.inf),
                                            ("sonar", 380.0, np.inf)))
    bag = write_harbour_bag(tmp_path / "survey.bag", "ros1", cfg)
    with pytest.warns(CoverageWarning) as caught:
        m = _run(bag, vehicle_toml, tmp_path / "out")
    said = " | ".join(str(w.message) for w in caught)
    assert "sonar (/sonar/scan" in said and "ends 67" in said
    assert "ground_truth (/gt/pose" in said and "starts 20.0 s after" in said
    # keyframes from 0.2 s to 380 s; the truth covers 20-400 s of them
    assert 0.93 < m["xy_error_coverage"] < 0.96, m["xy_error_coverage"]
    assert m["xy_error_mean"] <= 0.5 * m["dr_xy_error_mean"], m
    assert m["streams"]["sonar"]["last_s"] < 380.0 and m["streams"]["velocity"]["last_s"] > 447.0
    assert 0.7 * WALLS <= m["landmarks"] <= 1.5 * WALLS
    gt = np.loadtxt(tmp_path / "out" / "ground_truth.tum")
    assert len(gt) == m["xy_error_scored"] and gt[0, 0] >= HarbourBagConfig.t0 + 20.0


def test_a_truth_covering_a_small_part_warns_with_its_share(vehicle_toml, tmp_path):
    cfg = HarbourBagConfig(seed=7, outages=(("ground_truth", 200.0, np.inf),))
    bag = write_harbour_bag(tmp_path / "survey.bag", "ros1", cfg)
    with pytest.warns(CoverageWarning, match=r"covers 4\d\.\d% of the keyframes"):
        m = _run(bag, vehicle_toml, tmp_path / "out")
    assert 0.4 < m["xy_error_coverage"] < 0.5


def test_keyframes_never_take_a_pose_after_the_dvl_ends(vehicle_toml, tmp_path):
    cfg = HarbourBagConfig(seed=8, outages=(("velocity", 220.0, np.inf),))
    bag = write_harbour_bag(tmp_path / "survey.bag", "ros1", cfg)
    with pytest.warns(CoverageWarning) as caught:
        m = _run(bag, vehicle_toml, tmp_path / "out")
    said = " | ".join(str(w.message) for w in caught)
    assert "velocity (/dvl/twist" in said and "left out (no odometry" in said
    est = np.loadtxt(tmp_path / "out" / "trajectory.tum")
    assert est[-1, 0] <= HarbourBagConfig.t0 + 220.0  # no keyframe past the last DVL sample
    assert m["sonar_without_odometry"] > 1000
    assert m["xy_error_max"] < 1.0 and m["landmarks"] <= 1.5 * WALLS


def test_a_sonar_with_no_usable_return_warns(vehicle_toml, tmp_path):
    cfg = HarbourBagConfig(seed=9, range_max=0.3, laps=1)  # every wall beyond the sonar's range
    bag = write_harbour_bag(tmp_path / "survey.bag", "ros1", cfg)
    from linegraph.sources.vehicle.source import NoLinesWarning

    with pytest.warns(NoLinesWarning, match="none of the .* sonar keyframes gave a line"):
        _run(bag, vehicle_toml, tmp_path / "out")


# -- LaserScan angles and size ------------------------------------------------------------------

class _Scan:
    def __init__(self, **rec):
        self.__dict__.update(rec)


def _scan(n, inc, a1=None):
    rec = _scan_record(-0.5, inc, np.full(n, 5.0), None, 0.1, 30.0, False)
    if a1 is not None:
        rec["angle_max"] = a1
    return _Scan(**rec)


@pytest.mark.parametrize("factor", [-1.0, 100.0, 0.5])
def test_an_angle_increment_that_disagrees_with_angle_max_is_refused(factor):
    good = _scan(101, 0.01)
    bad = _Scan(**{**good.__dict__, "angle_increment": 0.01 * factor})
    sonar_from_laserscan(0.0, good)
    with pytest.raises(DataError, match="LaserScan angles disagree"):
        sonar_from_laserscan(0.0, bad)


def test_a_driver_that_writes_angle_max_one_beam_further_is_accepted():
    sonar_from_laserscan(0.0, _scan(101, 0.01, a1=-0.5 + 101 * 0.01))


def test_a_huge_scan_is_thinned_to_the_beam_limit():
    from linegraph.limits import MAX_SCAN_BEAMS

    f = sonar_from_laserscan(0.0, _scan(100_000, 1e-5))
    assert len(f.ranges) <= MAX_SCAN_BEAMS and f.beam_spacing == pytest.approx(1e-5 * 25)


# -- a refused sample loses nothing else ---------------------------------------------------

def test_a_refused_velocity_sample_leaves_the_clock_for_its_corrected_copy():
    from linegraph.sources.bags.messages import BodyVelocity, ImuSample
    from linegraph.stream import Control
    from linegraph.sources.vehicle import VehicleConfig, VehicleEvents
    from linegraph.sources.vehicle.config import TopicsConfig

    ev = VehicleEvents(VehicleConfig(topics=TopicsConfig(sonar="/s", velocity="/v", imu="/i")), roles=("velocity", "imu"))
    made = []
    for k in range(6):
        made += ev.push("imu", ImuSample(0.1 * k, None, None, 0.0, None))
    made += ev.push("velocity", BodyVelocity(0.0, np.array([0.5, 0.0, 0.0])))
    made += ev.push("velocity", BodyVelocity(0.2, np.array([0.5, 0.0, 0.0])))
    with pytest.raises(DataError, match="MAX_SPEED"):
        ev.push("velocity", BodyVelocity(0.4, np.array([500.0, 0.0, 0.0])))  # beyond any vehicle
    made += ev.push("velocity", BodyVelocity(0.4, np.array([0.5, 0.0, 0.0])))  # the driver's corrected copy
    made += ev.finish()
    controls = [e for e in made if isinstance(e, Control)]
    assert [round(c.t, 6) for c in controls] == [0.2, 0.4] and all(abs(c.dt - 0.2) < 1e-9 for c in controls)


def test_a_sensor_on_another_clock_is_refused_naming_its_topic(tmp_path):
    from dataclasses import replace

    from linegraph.sources.bags import read_messages, twists, write_bag
    from linegraph.sources.bags.errors import BagError
    from linegraph.sources.bags.write import imus

    t = 1_700_000_000.0 + np.arange(0.0, 5.0, 0.2)
    vel = twists(t, np.tile([0.5, 0.0, 0.0], (len(t), 1)))
    imu = imus(t, yaw=np.zeros(len(t)), yaw_var=1e-3, yaw_rate=np.zeros(len(t)), yaw_rate_var=1e-6)
    ok = write_bag(tmp_path / "ok.bag", "ros1", {"/v": replace(vel, receive=t + 0.3), "/i": imu})
    assert len(list(read_messages(ok, ["/v", "/i"]))) == 2 * len(t)  # a driver's latency is no other clock
    bad = write_bag(tmp_path / "bad.bag", "ros1", {"/v": vel, "/i": replace(imu, receive=t + 3600.0)})
    with pytest.raises(BagError, match=r"/i's header stamps are -3600.0 s off those of /v"):
        list(read_messages(bad, ["/v", "/i"]))


def test_stream_coverage_names_late_early_and_silent_streams():
    from linegraph.sources.vehicle.coverage import StreamCoverage

    cov = StreamCoverage()
    for t in np.arange(0.0, 100.0, 0.1):
        cov.observe("imu", t)
        if t >= 12.0:
            cov.observe("velocity", t)
        if t < 60.0 and not 20.0 <= t < 31.0:
            cov.observe("sonar", t)
    said = cov.problems(5.0, {"imu": "/i", "velocity": "/v", "sonar": "/s"})
    assert len(said) == 3
    assert any(p.startswith("velocity (/v") and "starts 12.0 s after the run" in p for p in said)
    assert any(p.startswith("sonar (/s") and "ends 40.0 s before the run" in p for p in said)
    assert any(p.startswith("sonar (/s") and "silent for 11.1 s from 19.9 s" in p for p in said)
    assert cov.as_metrics({})["sonar"]["longest_gap_s"] == pytest.approx(11.1)


def test_a_silent_waited_for_topic_keeps_the_buffer_bounded_with_one_warning():
    from linegraph.sources.bags.messages import BodyVelocity
    from linegraph.limits import MAX_STREAM_LAG, MAX_WAITING_SAMPLES
    from linegraph.stream import Control
    from linegraph.sources.vehicle import VehicleConfig, VehicleEvents
    from linegraph.sources.vehicle.config import TopicsConfig

    ev = VehicleEvents(VehicleConfig(topics=TopicsConfig(sonar="/s", velocity="/v")), roles=("velocity", "sonar"))
    made, waiting = [], []
    with pytest.warns(CoverageWarning, match="sonar topic '/s' has sent nothing while the others went on") as caught:
        for t in np.arange(0.0, 1.2 * MAX_WAITING_SAMPLES * 0.2, 0.2):  # the sonar never reports
            made += ev.push("velocity", BodyVelocity(float(t), np.array([0.5, 0.0, 0.0])))
            waiting.append(len(ev._heap))
    assert len(caught) == 1
    assert max(waiting) <= MAX_WAITING_SAMPLES + 1
    controls = [e for e in made if isinstance(e, Control)]
    assert controls[-1].t >= 1.2 * MAX_WAITING_SAMPLES * 0.2 - MAX_STREAM_LAG - 0.5  # released as they come
