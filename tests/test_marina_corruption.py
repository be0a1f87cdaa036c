"""Corrupted marina input: every loader, the scan bundle reader, the navigation and its coverage.

Property-based (hypothesis, bounded example counts): random corruptions of real rows of the
bundled logs and of real fields of the scan bundle give either a clean one-line
:class:`~linegraph.errors.LinegraphError` or a result that keeps every stated limit -- and,
where the corruption is benign (line endings, blank lines, comments, spacing, reordered or
repeated rows of a sorted log, an extra bundle field), exactly the uncorrupted result. Then a
regression test for each class of data-entry failure, and the CLI on a
corrupted copy of the bundle (exit 2, one line on stderr, no traceback).
"""

from __future__ import annotations

import gzip
import hashlib
import math
import os
import re
import shutil
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from linegraph.apps.cli import main
from linegraph.sources.datasets import (LIMITS, KeyframeScans, KeyframeTimes, MarinaChecksumWarning, MarinaFormatWarning,
                                default_bundle_dir,
                                format_keyframe_times, format_pcd, load_bundled, load_dgps, load_dvl,
                                load_keyframe_scans, load_mti, load_original, load_pcd, load_pid, load_ping_times,
                                load_raw_sonar, load_setup, point_times, read_scan_bundle, write_scan_bundle)
from linegraph.errors import DataError, LinegraphError
from linegraph.sources.marina.config import MarinaConfig
from linegraph.sources.marina.coverage import clip_log
from linegraph.sources.marina.navigation import NavConfig, dead_reckon, navigation_series
from linegraph.sources.marina.source import build_stream, dgps_truth
from linegraph.stream import LineScan
from tests.test_marina_loaders import _raw_is_log
from tests.test_marina_pipeline import _tiny_logs

BUNDLE = default_bundle_dir()
# Optional external cross-check (tests skip without it): the original distribution beside
# the repository, not part of it.
SHARED = Path(__file__).resolve().parents[2] / "shared" / "datasets"
REPO = Path(__file__).resolve().parents[1]
PROPERTY = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

LOADERS = {"DVL": load_dvl, "MTi": load_mti, "DGPS": load_dgps, "PID": load_pid, "IS_timestamps": load_ping_times}
#: Tokens a corrupt or hand-edited log may hold in place of a number.
TOKENS = ("nan", "-nan", "inf", "-inf", "1e300", "-1e300", "1e309", "32767", "-32767", "abc", "1e", "1,5", "0",
          "-0", "1e-300", "99999999", "0x1p3")


def _log_text(sensor: str) -> str:
    return gzip.decompress((BUNDLE / f"_040825_1735_{sensor}.log.gz").read_bytes()).decode("latin-1")


def _excerpt(sensor: str, n_rows: int = 30) -> tuple[list[str], list[list[str]]]:
    """The header lines and the first ``n_rows`` data rows (as tokens) of a bundled log."""
    header, rows = [], []
    for line in _log_text(sensor).split("\n"):
        if len(rows) == n_rows:
            break
        if line.strip() and not line.strip().startswith("%"):
            rows.append(line.split())
        elif not rows:  # the header, up to the first data row
            header.append(line.rstrip("\r"))
    return header, rows


EXCERPTS = {sensor: _excerpt(sensor) for sensor in LOADERS}


def _render(header, rows, eol="\n") -> str:
    return eol.join(header + ["\t".join(r) for r in rows]) + eol


def _load(sensor: str, path: Path):
    """The loader's result, or the LinegraphError it raised (anything else fails the test);
    format warnings are allowed, a numpy RuntimeWarning (overflow, invalid) is not."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MarinaFormatWarning)
        warnings.simplefilter("error", RuntimeWarning)
        try:
            return LOADERS[sensor](path)
        except LinegraphError as exc:
            return exc


def _assert_one_line(exc: BaseException) -> None:
    msg = str(exc)
    assert "\n" not in msg and "np.float64(" not in msg and "array(" not in msg and "np.int64(" not in msg, msg
    assert len(msg) < 700, msg


def _assert_same(a, b) -> None:
    for key, value in vars(a).items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, getattr(b, key), err_msg=key)
        elif key != "source":
            assert value == getattr(b, key), key


def _assert_within_limits(sensor: str, log) -> None:
    """Every value a loader returns is NaN or within the stated limits; times in order."""
    t = log.time
    assert np.isfinite(t).all() and np.all(np.diff(t) > 0) and np.all(np.diff(t) <= LIMITS.max_gap)

    def within(v, lo, hi):
        v = np.asarray(v, float)
        assert np.all(np.isnan(v) | ((v >= lo) & (v <= hi))), (sensor, v[~(np.isnan(v) | ((v >= lo) & (v <= hi)))])

    if sensor == "DVL":
        for v, ok in ((log.bottom_velocity, log.bottom_valid), (log.water_velocity, log.water_valid)):
            assert np.isfinite(v[ok]).all() and np.isnan(v[~ok]).all()
            within(v, -LIMITS.max_speed, LIMITS.max_speed)
        within(log.heading, 0.0, 2 * math.pi)
    elif sensor == "MTi":
        within(log.gyro, -LIMITS.max_rate, LIMITS.max_rate)
        within(log.yaw, -math.pi, math.pi)
        within(log.accel, -LIMITS.max_accel, LIMITS.max_accel)
    elif sensor == "DGPS":
        within(log.lat_deg, -90, 90)
        within(log.lon_deg, -180, 180)
        within(log.speed, 0.0, LIMITS.max_speed)
    elif sensor == "PID":
        within(log.setpoint, -1, 1)
        within(log.velocity_quality, 0, 1)


# ------------------------------------------------------------------ loaders, property-based

OPS = ("token", "scale", "extra_field", "drop_field", "truncate", "shuffle", "duplicate", "swap_times",
       "shift_time", "drop_row")
BENIGN = ("crlf", "blank_lines", "comment", "spaces", "shuffle", "duplicate")


def _corrupt(data, sensor: str, op: str) -> str:
    header, rows = EXCERPTS[sensor]
    rows = [list(r) for r in rows]
    r = data.draw(st.integers(0, len(rows) - 1), label="row")
    c = data.draw(st.integers(0, len(rows[r]) - 1), label="column")
    if op == "token":
        rows[r][c] = data.draw(st.sampled_from(TOKENS), label="token")
    elif op == "scale":
        rows[r][c] = repr(float(rows[r][c]) * data.draw(st.sampled_from([1e3, 1e6, -1e6, 1e12, 1e300])))
    elif op == "extra_field":
        rows[r].insert(c, data.draw(st.sampled_from(TOKENS)))
    elif op == "drop_field":
        del rows[r][c]
    elif op == "truncate":
        text = _render(header, rows)
        return text[: data.draw(st.integers(len(_render(header, [])), len(text)), label="cut")]
    elif op == "shuffle":
        rows = data.draw(st.permutations(rows), label="order")
    elif op == "duplicate":
        rows.insert(r, list(rows[r]))
    elif op == "swap_times":
        q = data.draw(st.integers(0, len(rows) - 1))
        rows[r][0], rows[q][0] = rows[q][0], rows[r][0]
    elif op == "shift_time":
        rows[r][0] = repr(float(rows[r][0]) + data.draw(st.sampled_from([-1e9, -3600.0, -1.0, 0.05, 1.0, 100.0, 1e9])))
    elif op == "drop_row":
        del rows[r]
    elif op == "crlf":
        return _render(header, rows, eol="\r\n")
    elif op == "blank_lines":
        return _render(header, rows).replace("\n", "\n\n")
    elif op == "comment":
        return _render(header, rows[:r] + [["%", "a", "comment"]] + rows[r:])
    elif op == "spaces":
        return _render(header, rows).replace("\t", "   ")
    return _render(header, rows)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    folder = tmp_path_factory.mktemp("clean")
    out = {}
    for sensor in LOADERS:
        path = folder / f"{sensor}.log"
        path.write_text(_render(*EXCERPTS[sensor]), encoding="latin-1")
        out[sensor] = LOADERS[sensor](path)
    return out


@PROPERTY
@given(sensor=st.sampled_from(sorted(LOADERS)), op=st.sampled_from(OPS), data=st.data())
def test_a_corrupted_log_is_refused_in_one_line_or_keeps_every_limit(sensor, op, data, tmp_path, clean):
    path = tmp_path / f"{sensor}.log"
    path.write_text(_corrupt(data, sensor, op), encoding="latin-1")
    out = _load(sensor, path)
    if isinstance(out, LinegraphError):
        _assert_one_line(out)
        assert str(path) in str(out)  # the file is named
    else:
        _assert_within_limits(sensor, out)


@PROPERTY
@given(sensor=st.sampled_from(sorted(set(LOADERS) - {"IS_timestamps"})), op=st.sampled_from(BENIGN), data=st.data())
def test_a_benign_change_to_a_log_gives_the_same_result(sensor, op, data, tmp_path, clean):
    path = tmp_path / f"{sensor}.log"
    path.write_text(_corrupt(data, sensor, op), encoding="latin-1")
    _assert_same(_load(sensor, path), clean[sensor])


def test_the_ping_table_refuses_reordered_or_repeated_rows(tmp_path):
    """Its row order is the ping numbering: nothing there is benign."""
    header, rows = EXCERPTS["IS_timestamps"]
    for name, bad in (("swap", rows[:3] + [rows[4], rows[3]] + rows[5:]), ("dup", rows[:4] + [rows[3]] + rows[4:])):
        path = tmp_path / f"{name}.log"
        path.write_text(_render(header, bad))
        with pytest.raises(DataError, match=rf"{name}\.log:\d+: time (goes back|repeats) \(\d+\.\d{{3}} s after"):
            load_ping_times(path)


# ------------------------------------------------------------------ scan bundle, property-based


@pytest.fixture(scope="module")
def small_bundle(tmp_path_factory):
    """A bundle of the first three real scans, its arrays and what it reads back to."""
    s = read_scan_bundle(BUNDLE / "keyframe_scans.npz")
    n = int(s.offsets[3])
    times = KeyframeTimes(s.number[:3], s.times.begin[:3], s.times.end[:3])
    small = KeyframeScans(s.number[:3], s.offsets[:4], s.x[:n], s.y[:n], s.beam[:n], s.bin[:n], times)
    path = tmp_path_factory.mktemp("bundle") / "keyframe_scans.npz"
    write_scan_bundle(small, path)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    return path, arrays, read_scan_bundle(path)


def _bad_value(data, name: str, a: np.ndarray) -> np.ndarray:
    """A copy of field ``name`` with one entry outside what the format allows."""
    a = a.copy()
    if a.ndim == 0:
        return np.array(data.draw(st.sampled_from([0, 2, -1])), dtype=a.dtype)
    if a.size == 0:
        return np.zeros(1, dtype=a.dtype)  # an entry where there must be none
    i = data.draw(st.integers(0, a.size - 1), label="entry")
    bad = {"beam": [200, 255], "bin": [0, 501, 65535], "offsets": [-1, 10**9], "number": [0, -5],
           "fix_x_index": [-1, 10**9], "fix_y_index": [-1, 10**9]}
    if name in bad:
        a[i] = data.draw(st.sampled_from(bad[name]))
    elif name in ("keyframe_begin", "keyframe_end"):  # (a time moved within its scan would be legal)
        a[i] = data.draw(st.sampled_from([np.nan, -np.inf, 1e300 if name == "keyframe_begin" else 0.0]))
    else:  # tables (each entry is fixed by the format), fix units (whole counts of 1e-4 m)
        a[i] = data.draw(st.sampled_from([np.nan, np.inf, 1e300, a[i] + 1e-3, -a[i] - 1.0]))
    return a


BUNDLE_OPS = ("drop", "dtype", "shape", "value", "flip_byte", "truncate", "extra", "same")


@PROPERTY
@given(op=st.sampled_from(BUNDLE_OPS), data=st.data())
def test_a_corrupted_bundle_is_refused_naming_the_field_or_reads_the_same(op, data, tmp_path, small_bundle):
    src, arrays, good = small_bundle
    d = dict(arrays)
    name = data.draw(st.sampled_from(sorted(arrays)), label="field")
    path = tmp_path / "keyframe_scans.npz"
    if op == "drop":
        del d[name]
    elif op == "dtype":
        other = [t for t in ("int64", "int32", "uint8", "uint16", "float64", "float32", "bool") if t != d[name].dtype]
        d[name] = d[name].astype(data.draw(st.sampled_from(other)))
    elif op == "shape":
        flat = d[name].reshape(-1)
        shapes = [np.append(flat, np.zeros(1, flat.dtype)), flat.reshape(-1, 1)]
        shapes += [flat[:-1]] + ([flat[:1].reshape(())] if d[name].ndim else []) if flat.size else []
        d[name] = data.draw(st.sampled_from(shapes))
    elif op == "value":
        d[name] = _bad_value(data, name, d[name])
    elif op == "extra":
        d["comment"] = np.arange(3)
    if op in ("flip_byte", "truncate"):
        raw = bytearray(src.read_bytes())
        i = data.draw(st.integers(0, len(raw) - 1), label="byte")
        if op == "flip_byte":
            raw[i] ^= 1 << data.draw(st.integers(0, 7))
        path.write_bytes(bytes(raw if op == "flip_byte" else raw[:i]))
    else:
        np.savez(path, **d)
    try:
        out = read_scan_bundle(path)
    except LinegraphError as exc:
        _assert_one_line(exc)
        assert str(path) in str(exc)
        assert op in ("flip_byte", "truncate") or f"{name!r}" in str(exc), str(exc)  # the field is named
        assert op not in ("extra", "same"), str(exc)
        return
    assert op in ("extra", "same", "flip_byte"), f"{op} of {name} was accepted"
    for key in ("number", "offsets", "x", "y", "beam", "bin"):
        np.testing.assert_array_equal(getattr(out, key), getattr(good, key))
    np.testing.assert_array_equal(np.signbit(out.x), np.signbit(good.x))


# ------------------------------------------------------------------ navigation arrays, property-based


@settings(max_examples=25, deadline=None)
@given(part=st.sampled_from(["dvl.bottom_velocity", "dvl.time", "dvl.heading", "mti.yaw", "mti.gyro", "mti.time"]),
       value=st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 1e6]), data=st.data())
def test_navigation_refuses_or_stays_finite_on_any_corrupt_sample(part, value, data):
    dvl, mti = _tiny_logs()
    log = dvl if part.startswith("dvl") else mti
    field = part.split(".")[1]
    a = np.array(getattr(log, field), dtype=float)
    i = data.draw(st.integers(0, a.shape[0] - 1))
    a[i] = value
    setattr(log, field, a)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        warnings.filterwarnings("ignore", message="MTi: .* dropped")
        try:
            nav = navigation_series(dvl, mti, NavConfig())
            track = dead_reckon(nav, heading="gyro")
        except LinegraphError as exc:
            _assert_one_line(exc)
            return
    assert np.isfinite(nav.psi).all() and np.isfinite(nav.v).all() and np.isfinite(track).all()


# ------------------------------------------------------------------ regressions, one per class of failure


def _row_file(tmp_path, sensor: str, row: int, column: int, token: str, **more: str) -> Path:
    """The excerpt of ``sensor`` with field ``column`` of ``row`` replaced (and ``c<k>=token``
    for more fields of that row)."""
    header, rows = EXCERPTS[sensor]
    rows = [list(r) for r in rows]
    rows[row][column] = token
    for key, value in more.items():
        rows[row][int(key[1:])] = value
    path = tmp_path / f"{sensor}.log"
    path.write_text(_render(header, rows), encoding="latin-1")
    return path


def test_an_extreme_dvl_velocity_is_refused_with_file_and_line(tmp_path):
    # row 0 has bottom-track status 1: 1e300 cm/s would overflow the odometry integration
    path = _row_file(tmp_path, "DVL", 0, 11, "1e300")
    with pytest.raises(DataError, match=r"DVL\.log:6: bottom-track velocity \(m/s\) 1e\+298 outside \[-10, 10\] "
                                        r"\(DataLimits\.max_speed\)$"):
        load_dvl(path)
    # where the status flags the velocity invalid, its value is never used: flagged and dropped
    d = load_dvl(_row_file(tmp_path, "DVL", 0, 11, "1e300", c14="0"))
    assert not d.bottom_valid[0] and np.isnan(d.bottom_velocity[0]).all()
    with pytest.raises(DataError, match=r"DVL\.log:\d+: bottom-track status 7 is not one of 0, 1"):
        load_dvl(_row_file(tmp_path, "DVL", 0, 14, "7"))


def test_extreme_rates_and_angles_in_the_mti_log_are_refused_with_file_and_line(tmp_path):
    with pytest.raises(DataError, match=r"MTi\.log:10: MTi gyro \(rad/s\) 1e\+300 outside \[-3\.14159, 3\.14159\]"):
        load_mti(_row_file(tmp_path, "MTi", 3, 6, "1e300"))
    with pytest.raises(DataError, match=r"MTi\.log:7: MTi roll/pitch/yaw \(deg\) inf outside \[-180, 180\]"):
        load_mti(_row_file(tmp_path, "MTi", 0, 3, "inf"))


def test_navigation_arrays_that_would_overflow_the_integration_are_refused():
    dvl, mti = _tiny_logs()
    dvl.bottom_velocity = dvl.bottom_velocity.copy()
    dvl.bottom_velocity[3] = [1e300, 0.0, 0.0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning on the way: one clean error
        with pytest.raises(DataError, match=r"^DVL: velocity marked valid \(m/s\) 1e\+300 at 1\.500 s \(sample 3\) "
                                            r"beyond 10 \(DataLimits\.max_speed\); 1 such samples$"):
            navigation_series(dvl, mti, NavConfig())
        nav = navigation_series(*_tiny_logs(), NavConfig())
        nav = replace(nav, v=np.full_like(nav.v, 1e308))
        with pytest.raises(DataError, match=r"^dead_reckon: the track is not finite from sample \d+ "
                                            r"\(\d+\.\d{3} s\): "):
            dead_reckon(nav)


def test_a_nan_heading_is_dropped_not_an_svd_failure(tmp_path):
    dvl, mti = _tiny_logs()
    mti.yaw = mti.yaw.copy()
    mti.yaw[[10, 50]] = np.nan
    with pytest.warns(UserWarning, match=r"^MTi: 2 of 200 samples without a yaw or gyro z .* dropped, the first at "
                                         r"1\.000 s$"):
        nav = navigation_series(dvl, mti, NavConfig())
    assert nav.t.size == 198 and np.isfinite(nav.psi).all()
    mti.yaw[:] = np.nan
    with pytest.warns(UserWarning), pytest.raises(DataError, match="^MTi: fewer than two samples$"):
        navigation_series(dvl, mti, NavConfig())
    # the same from a file: a nan token and the invalid flag in the yaw column load as NaN
    m = load_mti(_row_file(tmp_path, "MTi", 2, 3, "nan"))
    assert np.isnan(m.yaw[2])


def test_the_raw_sonar_log_refuses_values_off_its_limits(tmp_path):
    path, *_ = _raw_is_log(tmp_path, n_rows=12, first_zero=3, eol="\n")
    lines = path.read_text().split("\n")
    first = next(i for i, ln in enumerate(lines) if ln and not ln.startswith("%"))
    assert len(load_raw_sonar(path)) == 12

    def refused(row: int, column: int, token: str, message: str) -> None:
        bad = list(lines)
        parts = bad[first + row].split()
        parts[column] = token
        bad[first + row] = " ".join(parts)
        f = tmp_path / "bad_IS.log"
        f.write_text("\n".join(bad))
        with pytest.raises(DataError, match=rf"bad_IS\.log:{first + row + 1}: {message}"):
            load_raw_sonar(f)

    refused(4, 100, "300", r"echo intensity 300 outside \[0, 255\] \(DataLimits\.max_echo\)")
    refused(4, 2, "nan", "a time, angle or intensity is not a finite number")
    refused(4, 2, "7", r"transducer angle \(rad\) 7 outside \[0, 6\.28319\]")
    refused(11, 0, "1093459224.578", r"ping time jumps \d+\.?\d* s \(DataLimits\.max_gap\)")


def test_a_pcd_whose_fields_are_not_xyz_is_refused_with_file_and_line(tmp_path):
    text = format_pcd(np.array([1.0, 2.0]), np.array([0.0, 0.5]))
    for fields, where in (("x y", ":2: PCD FIELDS 'x y', expected 'x y z'"),
                          ("x y intensity", ":2: PCD FIELDS 'x y intensity', expected 'x y z'"),
                          ("y x z", ":2: PCD FIELDS 'y x z'")):
        path = tmp_path / "pclKeyFrame1.pcd"
        path.write_text(text.replace("FIELDS x y z", f"FIELDS {fields}"))
        with pytest.raises(DataError, match=rf"pclKeyFrame1\.pcd{where}"):
            load_pcd(path)
    for old, new, msg in (("SIZE 4 4 4", "SIZE 4 4", ":3: PCD SIZE has 2 entries for 3 fields"),
                          ("WIDTH 2", "WIDTH 5", ":6: PCD WIDTH x HEIGHT is not POINTS"),
                          ("POINTS 2", "POINTS -2", ":9: PCD POINTS needs one non-negative integer"),
                          ("VIEWPOINT 0.0 0.0 0.0 1.0 0.0 0.0 0.0", "VIEWPOINT 0 0", ":8: PCD VIEWPOINT needs 7"),
                          ("HEIGHT 1", "FIELDS x y z", ":7: PCD header repeats FIELDS")):
        path.write_text(text.replace(old, new))
        with pytest.raises(DataError, match=rf"pclKeyFrame1\.pcd{msg}"):
            load_pcd(path)
    path.write_text(text.replace("FIELDS x y z", "FIELDS a b c"))
    assert load_pcd(path, fields=None).fields == ("a", "b", "c")  # any fields when none are asked for


def test_keyframe_folder_with_a_two_field_pcd_is_refused(tmp_path):
    x, y = np.array([1.0, 2.0]), np.array([0.0, 0.0])
    times = KeyframeTimes(np.array([1]), np.array([10.0]), np.array([23.8]))
    (tmp_path / "keyFrameTimeStamps.csv").write_text(format_keyframe_times(times))
    (tmp_path / "pclKeyFrame1.pcd").write_text(format_pcd(x, y))
    assert len(load_keyframe_scans(tmp_path)) == 1
    (tmp_path / "pclKeyFrame1.pcd").write_text(format_pcd(x, y).replace("FIELDS x y z", "FIELDS x y"))
    with pytest.raises(DataError, match=r"pclKeyFrame1\.pcd:2: PCD FIELDS"):
        load_keyframe_scans(tmp_path)


@pytest.mark.parametrize("name, value, message", [
    ("beam", 250, r"field 'beam': beam index beyond 199 \(entry 5 is 250; 1 such entries\)"),
    ("bin", 0, r"field 'bin': range bin outside 1\.\.500 \(entry 5 is 0"),  # would wrap to the last bin
    ("fix_x_index", -1, r"field 'fix_x_index'"),
])
def test_bundle_indices_off_the_grid_are_refused(tmp_path, small_bundle, name, value, message):
    _, arrays, _ = small_bundle
    d = dict(arrays)
    d[name] = d[name].copy() if d[name].size else np.zeros(1, d[name].dtype)
    d[name][5 if d[name].size > 5 else 0] = value
    if name == "fix_x_index":
        d["fix_x_units"] = np.zeros(1)
    np.savez(tmp_path / "b.npz", **d)
    with pytest.raises(DataError, match=rf"b\.npz: scan bundle {message}"):
        read_scan_bundle(tmp_path / "b.npz")


def test_bundle_missing_wrong_dtype_and_wrong_shape_fields_are_named(tmp_path, small_bundle):
    _, arrays, _ = small_bundle
    cases = [({k: v for k, v in arrays.items() if k != "offsets"}, "scan bundle has no field 'offsets'"),
             ({**arrays, "beam": arrays["beam"].astype(np.int64)}, "field 'beam' is int64, expected uint8"),
             ({**arrays, "bin": arrays["bin"][:-1]},
              r"field 'bin' has shape \(13031,\), expected \(13032,\) like field 'beam'"),
             ({**arrays, "cos_table": arrays["cos_table"][:, None]}, r"field 'cos_table' has shape \(200, 1\)"),
             ({**arrays, "format": np.array([1, 1])}, r"field 'format' is array \(2,\) of int64, not format 1"),
             ({**arrays, "keyframe_end": arrays["keyframe_begin"]}, "a scan ends before its .keyframe_begin.")]
    for d, message in cases:
        np.savez(tmp_path / "b.npz", **d)
        with pytest.raises(DataError, match=message):
            read_scan_bundle(tmp_path / "b.npz")
    (tmp_path / "a.npy").write_bytes(b"")
    np.save(tmp_path / "a.npy", np.arange(3))
    with pytest.raises(DataError, match="not an npz archive"):
        read_scan_bundle(tmp_path / "a.npy")


def test_one_line_messages_without_numpy_reprs(tmp_path):
    header, rows = EXCERPTS["MTi"]
    path = tmp_path / "m.log"
    path.write_text(_render(header, [rows[1], rows[0]] + rows[2:]))
    with pytest.raises(DataError) as err:
        load_mti(path, on_disorder="raise")
    _assert_one_line(err.value)
    assert "1093455407.149 s after 1093455407.243 s" not in str(err.value)  # plain decimals, in order
    path.write_text(_render(header, rows[:5] + [[str(float(rows[5][0]) + 3600)] + rows[5][1:]]))
    with pytest.raises(DataError, match=r"m\.log:12: 3600\.\d+ s after the row at line 11, longer than the 60-s limit"):
        load_mti(path)
    with pytest.raises(DataError, match=r"s\.log:1: range 1e\+06 m above 100 m"):
        load_setup(_write(tmp_path / "s.log", "1e6 0.1 0.0314159"))
    with pytest.raises(DataError, match=r"bins, not 1 to 10000"):
        load_setup(_write(tmp_path / "s.log", "50 1e-300 0.0314159"))


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_dgps_fix_status_is_its_validity_flag_and_jumps_are_refused(tmp_path):
    header, rows = EXCERPTS["DGPS"]
    d = load_dgps(_row_file(tmp_path, "DGPS", 4, 3, "0"))  # status 0: no fix
    assert not d.valid[4] and d.valid.sum() == len(rows) - 1
    truth = dgps_truth(d)
    assert d.time[4] not in truth.times and truth.times.size == len(rows) - 1
    with pytest.raises(DataError, match=r"DGPS\.log:10: fix jumps .* m/s from the fix at line 9"):
        load_dgps(_row_file(tmp_path, "DGPS", 4, 1, "4213.225"))  # one minute of latitude: 1.85 km in 1 s
    with pytest.raises(DataError, match=r"DGPS\.log:10: fix status 9 is not one of 0, 1, 2"):
        load_dgps(_row_file(tmp_path, "DGPS", 4, 3, "9"))


# ------------------------------------------------------------------ coverage of the scans by every source


@pytest.fixture(scope="module")
def data():
    return load_bundled()


@pytest.mark.parametrize("source, cut, message", [
    ("mti", "end", r"the MTi log \(heading, yaw rate\) ends 2001\.8 s early \(truncated\?\): logs span DVL "
                   r"_040825_1735_DVL\.log\.gz 1093455407\.1-1093458750\.6 s, MTi _040825_1735_MTi\.log\.gz "
                   r"1093455407\.0-1093456407\.0 s, DGPS .*; the 217 scans inside the navigation need "
                   r"1093455414\.1-1093458408\.8 s; set marina\.allow_partial_navigation = true"),
    ("dvl", "end", r"the DVL log \(velocity\) ends 200\d\.\d s early"),
])
def test_a_navigation_log_that_does_not_cover_the_scans_is_refused(data, source, cut, message):
    t0 = float(data.mti.time[0])
    span = (-np.inf, t0 + 1000.0) if cut == "end" else (t0 + 1000.0, np.inf)
    short = replace(data, **{source: clip_log(getattr(data, source), *span)})
    with pytest.raises(DataError, match=f"^navigation does not cover the scans: {message}") as err:
        build_stream(short)
    _assert_one_line(err.value)


@pytest.mark.parametrize("cut, kept, covered", [("end", 71, r"1093455407\.9-1093456406\.9 s"),
                                                 ("start", 145, r"1093456407\.9-1093458748\.9 s")])
def test_a_truth_that_misses_part_of_the_run_is_one_warning_naming_its_span(data, cut, kept, covered):
    """The DGPS scores the run and estimates nothing: cut short, it keeps the run to the scans
    it covers (the navigation is not clipped) and says so once."""
    t0 = float(data.mti.time[0])
    span = (-np.inf, t0 + 1000.0) if cut == "end" else (t0 + 1000.0, np.inf)
    short = replace(data, dgps=clip_log(data.dgps, *span))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        stream = build_stream(short)
    assert len(caught) == 1, [str(w.message) for w in caught]
    text = str(caught[0].message)
    assert re.match(rf"the DGPS log \(truth\) _040825_1735_DGPS\.log\.gz covers {covered}, {kept} of the run's 217 "
                    r"scans \(1093455427\.9-1093458408\.8 s, ", text), text
    assert "the run is scored on those scans only" in text and "\n" not in text
    assert stream.n_scans == kept and stream.nav.t[-1] == data.mti.time[-1]


def test_a_dgps_cut_just_before_the_last_scan_is_reported(data):
    """Within the navigation's 2-s slack a short truth used to drop the last scan unscored without a word."""
    tp = point_times(data.scans, data.pings)
    last = float(tp[data.scans.scan(len(data.scans) - 1)].max())
    last_in_nav = max(float(tp[data.scans.scan(i)].max()) for i in range(len(data.scans))
                      if tp[data.scans.scan(i)].max() <= data.mti.time[-1])
    short = replace(data, dgps=clip_log(data.dgps, -np.inf, last_in_nav - 1.0))
    with pytest.warns(UserWarning, match=r"216 of the run's 217 scans"):
        stream = build_stream(short)
    assert stream.n_scans == 216 and last >= last_in_nav


def test_a_truth_that_covers_no_scan_is_refused(data):
    t0 = float(data.mti.time[0])
    short = replace(data, dgps=clip_log(data.dgps, t0 - 10.0, t0 + 3.0))
    with pytest.raises(DataError, match=r"^the DGPS log \(truth\) covers none of the run's 217 scans"):
        build_stream(short)


def test_allow_partial_navigation_runs_on_the_covered_part_with_one_warning(data):
    cut = float(data.mti.time[0]) + 1000.0
    short = replace(data, mti=clip_log(data.mti, -np.inf, cut))
    cfg = MarinaConfig(allow_partial_navigation=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        stream = build_stream(short, cfg, scan_indices=range(80, 90))  # scans 80-83 end before the cut
    assert len(caught) == 1 and "running on the 4 scans inside 1093455407.1-1093456407.0 s" in str(caught[0].message)
    scans = [e for e in stream.events if isinstance(e, LineScan)]
    assert len(scans) == stream.n_scans == 4 and scans[-1].t <= cut and stream.nav.t[-1] <= cut
    # they are scans 80-83, each at its last ping
    tp = point_times(data.scans, data.pings)
    assert [e.t for e in scans] == [tp[data.scans.scan(i)].max() for i in range(80, 84)]


def test_logs_covering_the_requested_scans_pass(data):
    """Coverage is of the scans a run asks for: a log cut after them is no shortfall."""
    cut = float(data.mti.time[0]) + 1000.0
    short = replace(data, mti=clip_log(data.mti, -np.inf, cut))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        stream = build_stream(short, MarinaConfig(), scan_indices=range(20, 24))
    assert stream.n_scans == 4


def test_a_ping_table_too_short_for_the_scans_names_its_file(data):
    from linegraph.sources.datasets import PingTimes

    pings = PingTimes(data.pings.time[:20000], data.pings.sensor_time_ms[:20000], data.pings.source)
    with pytest.raises(DataError, match=r"_IS_timestamps\.log\.gz: scan 100 on needs ping rows up to 46146 but "
                                        r"the table has 20000 rows \(truncated\?\)"):
        build_stream(replace(data, pings=pings))


# ------------------------------------------------------------------ the CLI on corrupted copies


def _bundle_copy(tmp_path) -> Path:
    copy = tmp_path / "bundle"
    shutil.copytree(BUNDLE, copy)
    return copy


def _reseal(folder: Path) -> None:
    """``SHA256SUMS`` rewritten for the files as they are now (an edited copy passed off as intact)."""
    names = [ln.split(None, 1)[1] for ln in (folder / "SHA256SUMS").read_text().splitlines() if ln.strip()]
    (folder / "SHA256SUMS").write_text("".join(f"{hashlib.sha256((folder / n).read_bytes()).hexdigest()}  {n}\n"
                                               for n in names))


def _edit_log(folder: Path, sensor: str, edit) -> None:
    f = folder / f"_040825_1735_{sensor}.log.gz"
    lines = gzip.decompress(f.read_bytes()).decode("latin-1").split("\n")
    f.write_bytes(gzip.compress("\n".join(edit(lines)).encode("latin-1")))


def _replace_field(lines, row, column, token):
    """Field ``column`` of data row ``row`` replaced (the row re-joined with tabs: the format
    splits on any whitespace)."""
    data_rows = [i for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("%")]
    parts = lines[data_rows[row]].split()
    parts[column] = token
    lines[data_rows[row]] = "\t".join(parts)
    return lines


def _cli(args) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "linegraph.apps.cli", *args], capture_output=True, text=True, env=env,
                          cwd=REPO, timeout=120)


@pytest.mark.parametrize("corrupt, message", [
    (lambda b: _edit_log(b, "DVL", lambda ls: _replace_field(ls, 100, 11, "1e300")),
     r"_DVL\.log\.gz:106: bottom-track velocity \(m/s\) 1e\+298 outside \[-10, 10\] \(DataLimits\.max_speed\)"),
    (lambda b: np.savez(b / "keyframe_scans.npz", **{**dict(np.load(BUNDLE / "keyframe_scans.npz")),
                                                     "beam": np.full(1092294, 255, np.uint8)}),
     r"keyframe_scans\.npz: scan bundle field 'beam': beam index beyond 199"),
])
def test_cli_on_a_corrupted_bundle_exits_2_with_one_line(tmp_path, corrupt, message):
    bad = _bundle_copy(tmp_path)
    corrupt(bad)
    _reseal(bad)  # new checksums: the format checks, not SHA256SUMS, must find the damage
    r = _cli(["marina", "--backend", "dr", "--data", str(bad), "--out", str(tmp_path / "out"), "--quiet", "--no-plot"])
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.startswith("linegraph: error: ") and r.stdout == ""
    assert re.search(message, r.stderr), r.stderr
    assert not (tmp_path / "out" / "trajectory.tum").exists()


def test_a_missing_or_doubled_log_is_a_data_error(tmp_path):
    bad = _bundle_copy(tmp_path)
    (bad / "_040825_1735_PID.log.gz").unlink()
    with pytest.raises(DataError, match=r"bundle: expected one \*_PID\.log\[\.gz\], found none$") as err:
        load_bundled(bad)
    assert isinstance(err.value, FileNotFoundError)  # what callers testing for a missing file expect
    shutil.copy(BUNDLE / "_040825_1735_DVL.log.gz", bad / "copy_of_DVL.log.gz")
    with pytest.raises(DataError, match=r"found _040825_1735_DVL\.log\.gz, copy_of_DVL\.log\.gz$"):
        load_bundled(bad)
    with pytest.raises(DataError, match=r"keyFrameTimeStamps\.csv: cannot read: \[Errno 2\]") as err:
        load_original(tmp_path / "nowhere", tmp_path / "nowhere")
    assert isinstance(err.value, FileNotFoundError)


def test_cli_refuses_a_heading_log_that_ends_early(tmp_path, capsys):
    bad = _bundle_copy(tmp_path)
    _edit_log(bad, "MTi", lambda ls: ls[: len(ls) // 3] + [""])  # cut at a line: no truncated-row warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", MarinaChecksumWarning)  # the edit is deliberate
        rc = main(["marina", "--backend", "dr", "--data", str(bad), "--set", "marina.verify_checksums=false",
                   "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert "navigation does not cover the scans: the MTi log (heading, yaw rate) ends" in err


@pytest.mark.skipif(not (SHARED / "st_pere_pescador").is_dir(), reason="optional external cross-check: originals not at ../shared")
def test_original_distribution_with_a_corrupt_pcd_is_refused(tmp_path):
    pcd = tmp_path / "pcd"
    shutil.copytree(SHARED / "st_pere_pescador_keyframe_pcd", pcd)
    f = pcd / "pclKeyFrame7.pcd"
    f.chmod(0o644)
    f.write_text(f.read_text().replace("FIELDS x y z", "FIELDS x y"))
    pcd.chmod(0o755)  # copied read-only from the originals; let the tmp folder be removed
    with pytest.raises(DataError, match=r"pclKeyFrame7\.pcd:2: PCD FIELDS 'x y', expected 'x y z'"):
        load_original(SHARED / "st_pere_pescador", pcd)
