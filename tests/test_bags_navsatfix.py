"""NavSatFix truth: a message that flags itself as no fix (STATUS_NO_FIX, a NaN coordinate) is
dropped and counted; a latitude or longitude outside WGS84's range is a one-line BagError
naming the topic and the value."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from linegraph.sources.bags import BagError, nav_sat_fixes, read_samples, write_bag

N = 6


def _bag(tmp_path, lat, lon, status=0):
    t = 100.0 + np.arange(N, dtype=float)
    return write_bag(tmp_path / "fix.bag", "ros1", {"/gps/fix": nav_sat_fixes(t, lat, lon, status=status)})


def _read(bag):
    return [s for _, s in read_samples(bag, {"ground_truth": "/gps/fix"})]


def _lat_lon():
    return 42.1 + 1e-5 * np.arange(N), 3.1 - 2e-5 * np.arange(N)


@pytest.mark.parametrize("field, value", [("lat", 95.0), ("lat", -90.5), ("lon", 181.0), ("lat", math.inf),
                                          ("lon", -math.inf)])
def test_a_coordinate_outside_wgs84_is_a_one_line_bag_error(tmp_path, field, value):
    lat, lon = _lat_lon()
    (lat if field == "lat" else lon)[3] = value
    with pytest.raises(BagError) as err:
        _read(_bag(tmp_path, lat, lon))
    text = str(err.value)
    name = "latitude" if field == "lat" else "longitude"
    assert "\n" not in text and "/gps/fix message 3" in text
    assert f"NavSatFix {name} {value!r} deg outside [{-90 if name == 'latitude' else -180}, " in text, text


def test_no_fix_and_nan_messages_are_dropped_and_counted(tmp_path):
    lat, lon = _lat_lon()
    lat[2] = math.nan  # the receiver's "no value"
    status = np.zeros(N)
    status[[0, 4]] = -1  # STATUS_NO_FIX: not a position, whatever it says (and not the origin)
    lat[4] = 95.0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        truth = _read(_bag(tmp_path, lat, lon, status))
    assert [s.t for s in truth] == [101.0, 103.0, 105.0]
    assert truth[0].x == 0.0 and truth[0].y == 0.0  # the origin is the first real fix
    assert all(s.origin == (lat[1], lon[1]) for s in truth)  # and every sample says so (for GIS output)
    msgs = [str(w.message) for w in caught if "NavSatFix" in str(w.message)]
    assert len(msgs) == 1 and "/gps/fix: 3 NavSatFix messages without a fix" in msgs[0]


def test_an_all_valid_topic_warns_nothing(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(_read(_bag(tmp_path, *_lat_lon()))) == N
