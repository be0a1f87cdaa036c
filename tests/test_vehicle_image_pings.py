"""MSIS image pings (one beam a message) gathered into a sector: a wall that few pings reach,
a dB image, and a bright return inside the minimum range before the wall."""

import numpy as np
import pytest

from linegraph.sources.bags.messages import SonarPing
from linegraph.frontend.msis_hough import MsisHoughParams
from linegraph.sources.vehicle import SonarConfig
from linegraph.sources.vehicle.sonar import SonarFrontend, ping_support

STEP = np.deg2rad(1.8)
BINS = np.arange(1, 301) * 0.1  # 0.1 .. 30 m


def _sector(seed, near_blob=False, db=False):
    """One turn of 200 image pings, the vehicle still: a wall x = 20 m reached by the 12 pings
    within +-10.8 deg (7.6 m of wall, about 30 returns: under the marina's 40), speckled
    background elsewhere; ``near_blob``: those pings also have a bright return at 0.7 m."""
    rng = np.random.default_rng(seed)
    pings = []
    for k in range(202):  # 201 steps: a turn and a rounding
        b = float(np.angle(np.exp(1j * (k * STEP - np.pi))))
        mean = np.full(BINS.size, 0.02)
        if abs(b) < np.deg2rad(10.9):
            mean += 0.6 * np.exp(-0.5 * ((BINS - 20.0 / np.cos(b)) / 0.12) ** 2)
            if near_blob:
                mean += 0.8 * np.exp(-0.5 * ((BINS - 0.7) / 0.1) ** 2)
        x = mean * rng.standard_exponential(BINS.size)
        x = 10 * np.log10(np.maximum(x, 1e-6)) if db else np.round(255 * np.minimum(x, 1.0))
        pings.append(SonarPing(0.05 * k, b, BINS, x, 30.0, image=True))
    return pings


def _lines(pings, **cfg):
    frontend = SonarFrontend(SonarConfig(**cfg), lambda t: np.zeros((len(t), 3)))
    scans = [s for s in (frontend.ping(p) for p in pings) if s is not None]
    assert len(scans) == 1
    return scans[0].lines


def test_the_support_a_line_needs_is_counted_in_pings_and_never_above_the_configured():
    p = MsisHoughParams()
    got = ping_support(p, 30.0, STEP, 3.0)
    # a 6-m wall at 60 deg incidence at 30 m spans 3.2 pings: 4 pings of 3 returns
    assert got == {"min_points": 12, "min_votes": 12, "min_pings": 4}
    assert ping_support(p, 30.0, STEP / 2, 3.0)["min_pings"] == 7  # finer steps: more pings
    assert ping_support(p, 30.0, STEP, 50.0)["min_points"] == p.min_points  # thick echoes: as configured


@pytest.mark.parametrize("seed", [0, 1])
def test_a_wall_that_few_pings_reach_gives_its_line(seed):
    lines = _lines(_sector(seed))
    assert len(lines) == 1
    assert lines[0].z == pytest.approx([20.0, 0.0], abs=0.1)


def test_a_db_image_is_read_as_db():
    (line,) = _lines(_sector(0, db=True))
    assert line.z == pytest.approx([20.0, 0.0], abs=0.1)


def test_a_return_inside_min_range_does_not_hide_the_wall_behind_it():
    (line,) = _lines(_sector(0, near_blob=True))
    assert line.z == pytest.approx([20.0, 0.0], abs=0.1)


def _dark_sector(seed):
    """One turn of 8-bit pings whose background is a fraction of a count (0 almost everywhere,
    now and then 1 or 2), a wall x = 20 m in the 13 pings within +-10.8 deg, open water elsewhere."""
    rng = np.random.default_rng(seed)
    pings = []
    for k in range(202):
        b = float(np.angle(np.exp(1j * (k * STEP - np.pi))))
        x = 0.3 * rng.standard_exponential(BINS.size)
        if abs(b) < np.deg2rad(10.9):
            x += 60.0 * np.exp(-0.5 * ((BINS - 20.0 / np.cos(b)) / 0.08) ** 2)
        x = np.round(np.minimum(x, 255.0))
        pings.append(SonarPing(0.05 * k, b, BINS, x, 30.0, image=True))
    return pings


@pytest.mark.parametrize("seed", [0, 1])
def test_pings_into_open_water_of_a_dark_8_bit_image_give_no_returns(seed, monkeypatch):
    import linegraph.sources.vehicle.sonar as sonar

    seen = []
    real = sonar.point_lines
    monkeypatch.setattr(sonar, "point_lines", lambda t, xy, *a: seen.append(xy) or real(t, xy, *a))
    for line in _lines(_dark_sector(seed)):
        assert line.z == pytest.approx([20.0, 0.0], abs=0.1)  # no line through blips
    (xy,) = seen
    assert len(xy) >= 20  # the wall's returns stay
    assert np.all(np.abs(xy[:, 0] - 20.0) < 0.5)  # and nothing else: count blips are no return


def test_the_shortest_line_follows_the_sonars_range():
    def params(range_max):
        frontend = SonarFrontend(SonarConfig(), lambda t: np.zeros((len(t), 3)))
        frontend.ping(SonarPing(0.0, 0.0, BINS, np.ones(BINS.size), range_max, image=True))
        return frontend.msis_params()

    p = MsisHoughParams()
    assert params(30.0).min_length == pytest.approx(p.min_length * 30.0 / p.max_range)
    assert params(p.max_range).min_length == p.min_length
    assert params(2 * p.max_range).min_length == p.min_length  # never longer than configured


def test_a_sector_scan_gives_one_line_set_a_sweep():
    """A head sweeping +-45 deg and back, 50 pings a sweep, four sweeps: each sweep (a bearing
    once) is a line set; 360 deg of turning would have put all four, folded, into one."""
    rng = np.random.default_rng(3)
    k = np.arange(201)
    phase = np.mod(k * STEP, np.pi)  # 90 deg out, 90 deg back
    bearings = np.where(phase < np.pi / 2, phase, np.pi - phase) - np.pi / 4
    pings = []
    for i, b in enumerate(bearings):
        x = 0.02 * rng.standard_exponential(BINS.size)
        if abs(b) < np.deg2rad(10.9):
            x += 0.6 * np.exp(-0.5 * ((BINS - 20.0 / np.cos(b)) / 0.12) ** 2)
        pings.append(SonarPing(0.05 * i, float(b), BINS, np.round(255 * np.minimum(x, 1.0)), 30.0, image=True))
    frontend = SonarFrontend(SonarConfig(), lambda t: np.zeros((len(t), 3)))
    scans = [s for s in (frontend.ping(p) for p in pings) if s is not None]
    assert len(scans) == 3  # three reversals; the fourth sweep waits for its end
    lines = [line for scan in scans for line in scan.lines]
    assert len(lines) >= 2
    for line in lines:
        assert line.z == pytest.approx([20.0, 0.0], abs=0.1)
