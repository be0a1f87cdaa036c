"""Bounded memory for a live node: MSIS pings of a stalled head are capped with one warning and
a count, the latency is summarised in fixed-size histograms (quantiles to 1.2 %, the max exact),
and ``keep_history=False`` keeps no per-message record."""

import itertools
import warnings

import numpy as np
import pytest

from linegraph.sources.bags.messages import BodyVelocity, SonarPing, TruthSample
from linegraph.apps.online import OnlineSlam
from linegraph.apps.online.latency import LatencyHistogram, LatencyRecord
from linegraph.sources.sim.harbour_bag import HarbourBagConfig, write_harbour_bag
from linegraph.sources.vehicle import SonarConfig, TopicsConfig, VehicleConfig, VehicleEvents
from linegraph.sources.vehicle.source import frontend_info, read_bag_samples
from linegraph.sources.vehicle.sonar import SonarFrontend, StalledHeadWarning
from tests.test_online_threads import _assert_same, _slam, run_config  # noqa: F401 (fixture)
from tests.test_run_bag import vehicle_toml  # noqa: F401 (fixture)

STEP = np.deg2rad(1.8)


def _ping(t, bearing):
    bins = np.arange(0.1, 30.0, 0.1)
    return SonarPing(t, bearing, bins, np.exp(-0.5 * ((bins - 12.0) / 0.15) ** 2), 30.0)


def test_pings_of_a_stalled_head_are_capped_with_one_warning_and_a_count():
    front = SonarFrontend(SonarConfig(), lambda t: np.zeros((len(t), 3)), "sonar topic '/msis'")
    for k in range(101):  # the head turns 1.8 deg a ping (half a sector), then stops
        assert front.ping(_ping(0.05 * k, k * STEP)) is None
    cap = front.ping_cap()
    assert cap == 3 * 200  # three sectors' worth of 1.8-deg steps
    stalled = rf"sonar topic '/msis': {cap + 1} MSIS pings .* appears to have stalled"
    with pytest.warns(StalledHeadWarning, match=stalled):
        for k in range(101, 1101):
            assert front.ping(_ping(0.05 * k, 100 * STEP)) is None
    assert len(front._pings) == cap and front.pings_dropped == 1101 - cap
    scan = None
    for k in range(1101, 1311):  # the head turns again: a sector closes after a turn
        scan = front.ping(_ping(0.05 * k, (k - 1001) * STEP)) or scan
    assert scan is not None and len(front._pings) < cap


def test_a_head_that_never_turns_is_capped_at_the_limit(monkeypatch):
    monkeypatch.setattr("linegraph.sources.vehicle.sonar.MAX_SECTOR_PINGS", 300)
    front = SonarFrontend(SonarConfig(), lambda t: np.zeros((len(t), 3)))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for k in range(1000):
            front.ping(_ping(0.05 * k, 0.3))
    assert [w.category for w in caught] == [StalledHeadWarning]
    assert len(front._pings) == 300 and front.pings_dropped == 700


def test_the_dropped_pings_are_in_the_frontend_info(monkeypatch):
    monkeypatch.setattr("linegraph.sources.vehicle.sonar.MAX_SECTOR_PINGS", 300)
    cfg = VehicleConfig(topics=TopicsConfig(sonar="/msis", velocity="/v"))
    ev = VehicleEvents(cfg)
    with pytest.warns(StalledHeadWarning, match="sonar topic '/msis'"):
        for k in range(1000):
            t = 0.05 * k
            ev.push("velocity", BodyVelocity(t, np.array([0.5, 0.0, 0.0])))
            ev.push("sonar", _ping(t, 0.3))
    info = frontend_info(ev)
    assert info["sonar_pings_dropped"] == 1000 - 300
    assert info["sonar_keyframes"] == 0 and "late_samples_dropped" not in info


def test_latency_quantiles_are_within_a_bin_and_the_max_exact():
    rng = np.random.default_rng(4)
    s = np.exp(rng.normal(np.log(2e-3), 1.5, 20_000))  # ms-scale calls with a long tail
    h = LatencyHistogram()
    for x in s:
        h.add(x)
    assert h.n == s.size and h.max == s.max() and h.min == s.min()
    for q in (0.5, 0.95, 0.99):
        assert h.quantile(q) == pytest.approx(np.quantile(s, q, method="lower"), rel=0.012)
    assert h.quantile(1.0) == s.max()
    assert h.counts.size == 1102  # fixed, however many calls


def test_latency_stats_keep_their_keys_plus_p99_and_give_each_role():
    rec = LatencyRecord()
    for k in range(100):
        rec.add("velocity", 1e-4, 0)
        rec.add("sonar", 2e-2 + 1e-4 * k, 1 if k % 10 == 0 else 0)
    stats = rec.stats()
    assert set(stats) == {f"latency_{g}_{m}" for g in ("keyframe", "all")
                          for m in ("ms_median", "ms_p95", "ms_p99", "ms_max", "messages")}
    assert stats["latency_keyframe_messages"] == 10 and stats["latency_all_messages"] == 200
    assert stats["latency_keyframe_ms_max"] == pytest.approx(20.0 + 0.1 * 90)
    by_role = rec.stats(per_role=True)
    assert by_role["latency_role_velocity_ms_p99"] == pytest.approx(0.1, rel=0.012)
    assert by_role["latency_role_sonar_messages"] == 100


def test_without_history_no_event_or_truth_is_kept():
    cfg = VehicleConfig(topics=TopicsConfig(sonar="/s", velocity="/v", ground_truth="/gt"))
    kept, bounded = OnlineSlam(cfg, "dr"), OnlineSlam(cfg, "dr", keep_history=False)
    for slam in (kept, bounded):
        for k in range(50):
            slam.add_sample("velocity", BodyVelocity(0.2 * k, np.array([0.5, 0.0, 0.0])))
            slam.add_sample("ground_truth", TruthSample(0.2 * k, 0.1 * k, 0.0, 0.0))
        slam.finish()
    assert len(kept.events) == 49 and len(kept.truth) == 50
    assert bounded.events == [] and bounded.truth == []


def test_a_bounded_msis_run_keeps_a_short_track_and_estimates_the_same(tmp_path, run_config):  # noqa: F811
    """Without history the navigation keeps the track only from the oldest waiting ping (and the
    compass spread as running sums): the MSIS sectors' motion compensation is the same."""
    bag = write_harbour_bag(tmp_path / "msis.bag", "ros1", HarbourBagConfig(sonar="msis", seed=3))
    samples = list(itertools.takewhile(lambda rs: rs[1].t < 1_700_000_090.0, read_bag_samples(bag, run_config.vehicle)))
    kept, bounded = _slam(run_config), _slam(run_config, keep_history=False)
    longest = 0
    for role, sample in samples:
        kept.add_sample(role, sample)
        bounded.add_sample(role, sample)
        longest = max(longest, len(bounded.source.nav._track))
    assert len(kept.source.nav._track) > 400 and longest < 150  # 5 Hz DVL over 90 s; a sector is 10 s
    _assert_same(bounded.finish().estimate, kept.finish().estimate, landmarks=3)


def test_warm_up_loads_the_extractors_before_the_first_keyframe():
    """In a fresh process (another test may have compiled them in this one): no split-and-merge
    kernel before warm_up, one after it."""
    import subprocess
    import sys

    code = ("from linegraph.frontend import kernels; from linegraph.apps.online import OnlineSlam; "
            "from linegraph.sources.vehicle import TopicsConfig, VehicleConfig; "
            "s = OnlineSlam(VehicleConfig(topics=TopicsConfig(sonar='/s', velocity='/v'))); "
            "n0 = len(kernels.split_merge.signatures); s.warm_up(); "
            "print(n0, len(kernels.split_merge.signatures))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["0", "1"]
