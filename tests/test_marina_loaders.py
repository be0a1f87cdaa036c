"""Loaders of the marina's original formats, on small files written here.

The headers below are copied from the real logs (both variants of SOURCE.txt); the data rows
are real rows too, plus the edge cases the loaders must handle or refuse.
"""

from __future__ import annotations

import gzip
import math
import warnings

import numpy as np
import pytest

from linegraph.sources.datasets import (MarinaFormatError, MarinaFormatWarning, cloud_to_grid, format_pcd,
                                load_dgps, load_dvl, load_keyframe_scans, load_keyframe_times, load_mti,
                                load_pcd, load_pid, load_ping_times, load_raw_sonar, load_setup,
                                latlon_to_local, local_to_latlon, nmea_to_degrees, rotation_sense,
                                scan_first_pings, scan_ping_rows)
from linegraph.sources.datasets.marina_nav import read_header


def write(path, lines, *, eol="\n", final_eol=True, encoding="latin-1"):
    text = eol.join(lines) + (eol if final_eol else "")
    path.write_bytes(text.encode(encoding))
    return path


# ------------------------------------------------------------------ DVL

DVL_HEADER_DIST = [
    "% ---------------------------------------",
    "% Data columns: ",
    "% logTime (s), year, month, day, hour, minute, second, waterVelX (cm/s), waterVelY (cm/s), "
    "waterVelZ (cm/s), waterVelStatus, bottomVelX (cm/s), bottomVelY (cm/s), bottomVelZ (cm/s), "
    "bottomVelStatus, rangeBottom1, rangeBottom2, rangeBottom3, amplitude1, amplitude2, amplitude3, "
    "percentGoodPings, heading, pitch, roll, temperature, pressure, powerLevel, slosv, elosv, "
    "distanceTravelX, distanceTravelY",
    "% ---------------------------------------",
    "",
]
DVL_HEADER_RAW = [
    "% ---------------------------------------",
    "% Time: 17:35:20",
    "% Configuration: ",
    "% PressOffset:  0.18 dbar",
    "% TempMode:  1 {USER, MEASURED}",
    "% CoordSystem:  1 {BEAM, XYZ, ENU}",
    "% Data columns: ",
    "% time, [idSensor], year, month, day, hour, minute, second, waterVelX, waterVelY, waterVelZ, "
    "waterVelStatus bottomVelX, bottomVelY, bottomVelZ, bottomVelStatusrangeBottom1, rangeBottom2",
    "% ---------------------------------------",
    "",
]
DVL_ROWS = [  # time, then the 31 fields; the second row has water track invalid
    ("1093455407.147", "2007 3 16 13 0 56 38.20 -47.00 1.80 1 6.10 -4.90 2.80 1 1.84 1.88 1.86 143.00 "
     "142.00 149.00 100 207.70 -0.50 1.60 14.27 1488.00 12.80 0.50 1.50 0.08 -0.25"),
    ("1093455407.822", "2007 3 16 13 0 57 32767 32767 32767 0 -1.90 8.90 -4.70 1 1.83 1.87 1.85 152.00 "
     "144.00 144.00 100 207.40 -0.50 1.60 14.27 1488.00 12.80 0.50 1.50 0.07 -0.20"),
    ("1093455408.465", "2007 3 16 13 0 58 -63.00 82.40 8.30 1 32767 32767 32767 0 1.84 1.88 1.85 134.00 "
     "136.00 142.00 100 207.60 -0.50 1.60 14.27 1488.00 12.80 0.50 1.50 -0.00 -0.17"),
]


def test_dvl_distribution_header_units_and_invalid_flags(tmp_path):
    f = write(tmp_path / "_040825_1735_DVL.log", DVL_HEADER_DIST + [f"{t}\t\t{r}" for t, r in DVL_ROWS])
    d = load_dvl(f)
    np.testing.assert_array_equal(d.time, [1093455407.147, 1093455407.822, 1093455408.465])
    np.testing.assert_allclose(d.water_velocity[0], [0.382, -0.47, 0.018])  # cm/s -> m/s
    np.testing.assert_array_equal(d.water_valid, [True, False, True])
    np.testing.assert_array_equal(d.bottom_valid, [True, True, False])
    assert np.isnan(d.water_velocity[1]).all() and np.isnan(d.bottom_velocity[2]).all()
    assert not np.any(np.abs(np.nan_to_num(d.raw)) == 32767)  # the flag never passes as a value
    assert d.n_invalid_flags == 6
    assert d.heading[0] == pytest.approx(math.radians(207.7))
    np.testing.assert_allclose(d.range_bottom[1], [1.83, 1.87, 1.85])
    assert d.raw.shape == (3, 32) and d.temperature[0] == 14.27


def test_dvl_raw_header_variant_crlf_spaces_gives_the_same(tmp_path):
    a = load_dvl(write(tmp_path / "a.log", DVL_HEADER_DIST + [f"{t}\t\t{r}" for t, r in DVL_ROWS]))
    b = load_dvl(write(tmp_path / "b.log", DVL_HEADER_RAW + [f"{t} {r}" for t, r in DVL_ROWS], eol="\r\n"))
    for key, value in vars(a).items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, getattr(b, key), err_msg=key)
    assert any("CoordSystem" in h for h in read_header(tmp_path / "b.log"))


def test_dvl_status_one_but_nan_is_invalid(tmp_path):
    t, r = DVL_ROWS[0]
    f = write(tmp_path / "d.log", DVL_HEADER_DIST + [f"{t}\t\t{r.replace('38.20', 'nan', 1)}"])
    d = load_dvl(f)
    assert not d.water_valid[0] and d.bottom_valid[0]


# ------------------------------------------------------------------ MTi

MTI_HEADER = [
    "% ---------------------------------------",
    "% Time: 17:35:35",
    "% Data columns: ",
    "% time, [idSensor], positionX, positionY, positionZ, velocityX, velocityY, velocityZ, "
    "accelerationX, accelerationY, accelerationZ, ",
    "% ---------------------------------------",
    "",
]
MTI_VALUES = [
    "1093455407.042 0.506328 -2.5422 -126.276 0.0115654 -0.00641596 0.00508943 -0.427074 -0.0795686 -9.77331",
    "1093455407.149 0.537181 -2.56871 -126.325 -0.00123256 -0.00291132 0.000567025 -0.421376 -0.0790028 -9.77091",
    "1093455407.243 0.559865 -2.58797 179.993 0.00358028 -0.0043971 -0.00500456 -0.448674 -0.0932269 -9.75874",
]


def _mti_dist(row):
    v = row.split()  # the distribution variant groups fields with double tabs, trailing tabs
    return f"{v[0]}\t\t{v[1]}\t{v[2]}\t{v[3]}\t\t{v[4]}\t{v[5]}\t{v[6]}\t\t{v[7]}\t{v[8]}\t{v[9]}\t\t"


def test_mti_both_variants(tmp_path):
    a = load_mti(write(tmp_path / "_040825_1735_MTi.log", MTI_HEADER + [_mti_dist(r) for r in MTI_VALUES]))
    b = load_mti(write(tmp_path / "_040825_1735_MTI.log", MTI_HEADER + [r + " " for r in MTI_VALUES], eol="\r\n"))
    assert a.yaw[0] == pytest.approx(math.radians(-126.276)) and a.roll[0] == pytest.approx(math.radians(0.506328))
    assert a.gyro[1, 2] == 0.000567025 and a.accel[2, 2] == -9.75874
    for key in ("time", "roll", "pitch", "yaw", "gyro", "accel"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))


# ------------------------------------------------------------------ DGPS

DGPS_HEADER_DIST = [
    "% " + "-" * 100,
    "% Data columns: ",
    "% logTime (s), latitude (deg|min.fract_min), longitude (deg|min.fract_min), status (1=GPS 2=DGPS), "
    "altitude (m), geoideAltitude (m), trueCourse(\u00ba), magneticCourse(\u00ba), speed(kts), speed(Km/h)",
    "% " + "-" * 100,
    "",
]
DGPS_HEADER_RAW = [
    "% ---------------------------------------",
    "% Time: 17:35:52",
    "% Configuration: ",
    "% UTM:  36",
    "% time, [idSensor], latitude, longitude, status, altitude(m), geoideAltitude(m), trueCourse(\u00ba), "
    "magneticCourse(\u00ba), speed(kts), speed(Km/h)",
    "% ---------------------------------------",
    "",
]
DGPS_ROWS = ["1093455407.9 4212.225 306.2832 1 -2.1 51.8 23.6 24 0.1 0.1",
             "1093455408.9 4212.225 306.2832 1 -2.1 51.8 25.5 25.9 0.1 0.1",
             "1093455409.9 4212.225 306.2833 1 -2.1 51.8 25.7 26.1 0 0"]


def test_dgps_latin1_nmea_both_variants(tmp_path):
    fa = write(tmp_path / "a.log", DGPS_HEADER_DIST + [r.replace(" ", "\t") for r in DGPS_ROWS])
    fb = write(tmp_path / "b.log", DGPS_HEADER_RAW + DGPS_ROWS, eol="\r\n", final_eol=False)
    assert b"\xba" in fa.read_bytes()  # really Latin-1, not UTF-8
    a, b = load_dgps(fa), load_dgps(fb)
    assert a.lat_deg[0] == pytest.approx(42 + 12.225 / 60, abs=1e-12)
    assert a.lon_deg[2] == pytest.approx(3 + 6.2833 / 60, abs=1e-12)
    assert a.speed[0] == pytest.approx(0.1 * 1852 / 3600)
    for key in ("time", "lat_deg", "lon_deg", "status", "true_course_deg"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))


def test_dgps_refuses_bad_minutes_and_wrong_log(tmp_path):
    with pytest.raises(MarinaFormatError, match="latitude"):
        bad_minutes = "1093455407.9 4261.0 306.2832 1 -2.1 51.8 23.6 24 0.1 0.1"  # 61 minutes
        load_dgps(write(tmp_path / "a.log", DGPS_HEADER_RAW + [bad_minutes]))
    # The MTi log has the same column count; its header gives it away.
    with pytest.raises(MarinaFormatError, match="latitude"):
        load_dgps(write(tmp_path / "mti.log", MTI_HEADER + MTI_VALUES))


def test_nmea_to_degrees():
    np.testing.assert_allclose(nmea_to_degrees([4212.225, 306.2832, -4230.0]), [42.20375, 3.10472, -42.5])
    assert np.isnan(nmea_to_degrees([np.nan]))[0]


# ------------------------------------------------------------------ PID, SETUP

PID_HEADER = [
    "% ---------------------------------------",
    "% Time: 17:35:42",
    "% Data columns: ",
    "% units: Setopint [-1, 1]; Velocity (m/s; rad/s); VelocityQuality [0, 1] ",
    "% time, [idSensor], setpoint u, setpoint v, setpoint w, setpoint r, velocity[0], velQuality[0], "
    "velocity[1], velQuality[1], velocity[2], velQuality[2], velocity[5](rad/s), velQuality[5]",
    "% ---------------------------------------",
    "",
]


def test_pid_blank_line_after_every_row(tmp_path):
    rows = ["1093455407.074\t\t0 0 0 0 -0.018 1 0.024 1 -1.15137e-08 1 0.0116087 1", "",
            "1093455407.272\t\t0.5 0 0 -1 -0.049 0.5 0.061 1 -1.12281e-08 1 0.000567025 0", ""]
    p = load_pid(write(tmp_path / "p.log", PID_HEADER + rows, eol="\r\n"))
    np.testing.assert_array_equal(p.setpoint[1], [0.5, 0, 0, -1])
    np.testing.assert_array_equal(p.velocity[0], [-0.018, 0.024, -1.15137e-08, 0.0116087])
    np.testing.assert_array_equal(p.velocity_quality[1], [0.5, 1, 1, 0])


def test_setup(tmp_path):
    s = load_setup(write(tmp_path / "s.log", ["50 0.1 0.03141592653590"], final_eol=False))
    assert (s.range_m, s.bin_size_m, s.n_bins, s.pings_per_turn) == (50.0, 0.1, 500, 200)
    with pytest.raises(MarinaFormatError, match="one set-up row"):
        load_setup(write(tmp_path / "two.log", ["50 0.1 0.0314", "50 0.1 0.0314"]))
    with pytest.raises(MarinaFormatError, match="positive"):
        load_setup(write(tmp_path / "neg.log", ["50 -0.1 0.0314"]))


# ------------------------------------------------------------------ generic edge cases


def test_out_of_order_and_duplicate_times_sorted_with_warning(tmp_path):
    rows = [MTI_VALUES[1], MTI_VALUES[0], MTI_VALUES[2], MTI_VALUES[2].replace("179.993", "0.5")]
    f = write(tmp_path / "m.log", MTI_HEADER + rows)
    with pytest.warns(MarinaFormatWarning, match="line 8: 1 steps back, 1 duplicate"):
        m = load_mti(f)
    np.testing.assert_array_equal(m.time, [1093455407.042, 1093455407.149, 1093455407.243])
    assert m.yaw[2] == pytest.approx(math.radians(179.993))  # the first of the duplicates is kept
    with pytest.raises(MarinaFormatError, match=r"m\.log:8: time goes back"):
        load_mti(f, on_disorder="raise")
    assert load_mti(f, on_disorder="keep").time[0] == 1093455407.149


def test_duplicate_time_raise_names_the_line(tmp_path):
    f = write(tmp_path / "g.log", DGPS_HEADER_RAW + [DGPS_ROWS[0], DGPS_ROWS[0]])
    with pytest.raises(MarinaFormatError, match=r"g\.log:9: time repeats"):
        load_dgps(f, on_disorder="raise")


def test_truncated_last_line_dropped_with_warning(tmp_path):
    f = write(tmp_path / "m.log", MTI_HEADER + MTI_VALUES[:2] + ["1093455407.243 0.559865 -2.58"], final_eol=False)
    with pytest.warns(MarinaFormatWarning, match="truncated"):
        m = load_mti(f)
    assert m.time.shape == (2,)
    f = write(tmp_path / "m2.log", MTI_HEADER + MTI_VALUES[:2] + [MTI_VALUES[2][:-4] + "e"], final_eol=False)
    with pytest.warns(MarinaFormatWarning, match="truncated"):
        assert load_mti(f).time.shape == (2,)


def test_malformed_rows_refused_with_line_number(tmp_path):
    short = MTI_HEADER + [MTI_VALUES[0], "1093455407.1 0.5 -2.5", MTI_VALUES[2]]
    with pytest.raises(MarinaFormatError, match=r"m\.log:8: expected 10 fields, found 3"):
        load_mti(write(tmp_path / "m.log", short))
    bad = MTI_HEADER + [MTI_VALUES[0], MTI_VALUES[1].replace("0.537181", "0.53x"), MTI_VALUES[2]]
    with pytest.raises(MarinaFormatError, match=r"n\.log:8: not a number: '0\.53x'"):
        load_mti(write(tmp_path / "n.log", bad))
    with pytest.raises(MarinaFormatError, match="no data rows"):
        load_mti(write(tmp_path / "e.log", MTI_HEADER))
    with pytest.raises(ValueError):  # MarinaFormatError is a ValueError
        load_mti(write(tmp_path / "long.log", MTI_HEADER + [MTI_VALUES[0] + " 1 2"]))


def test_nan_values_kept_nan_and_nan_times_dropped(tmp_path):
    rows = [MTI_VALUES[0].replace("-126.276", "NaN"), "nan" + MTI_VALUES[1][14:], MTI_VALUES[2]]
    f = write(tmp_path / "m.log", MTI_HEADER + rows)
    with pytest.warns(MarinaFormatWarning, match="non-finite time"):
        m = load_mti(f)
    assert m.time.shape == (2,) and np.isnan(m.yaw[0]) and np.isfinite(m.yaw[1])
    with pytest.raises(MarinaFormatError, match=r"m\.log:8: time is not a finite"):
        load_mti(f, on_disorder="raise")


def test_gzip_and_flag_in_any_log(tmp_path):
    rows = MTI_HEADER + [MTI_VALUES[0].replace("-9.77331", "32767")] + MTI_VALUES[1:]
    plain = load_mti(write(tmp_path / "m.log", rows))
    (tmp_path / "m.log.gz").write_bytes(gzip.compress((tmp_path / "m.log").read_bytes()))
    packed = load_mti(tmp_path / "m.log.gz")
    np.testing.assert_array_equal(plain.accel, packed.accel)
    assert np.isnan(plain.accel[0, 2]) and plain.n_invalid_flags == 1
    (tmp_path / "bad.log.gz").write_bytes(gzip.compress(b"x" * 100)[:20])
    with pytest.raises(MarinaFormatError, match="cannot read"):
        load_mti(tmp_path / "bad.log.gz")


# ------------------------------------------------------------------ ping table


def test_ping_times_order_is_identity(tmp_path):
    rows = ["1093455224.578 63224578", "1093455224.646 63224646", "1093455224.718 63224718"]
    p = load_ping_times(write(tmp_path / "t.log", rows))
    assert len(p) == 3 and p.sensor_time_ms[2] == 63224718.0
    with pytest.raises(MarinaFormatError, match=r"t2\.log:3: time goes back"):
        load_ping_times(write(tmp_path / "t2.log", [rows[0], rows[2], rows[1]]))
    assert load_ping_times(tmp_path / "t2.log", on_disorder="keep").time[1] == 1093455224.718


# ------------------------------------------------------------------ raw MSIS log

def _ideal_angles(n_rows, first_zero):
    """Logged head angles: down one 1.8-deg step per ping, 2*pi*k/200 printed %g, in [0, 2*pi)."""
    k = (first_zero - np.arange(n_rows)) % 200
    return k, ["%g" % (2 * math.pi * kk / 200) for kk in k]


def _raw_is_log(tmp_path, n_rows=560, first_zero=146, eol="\r\n"):
    """A raw ``_IS.log``: % header, then ``logTime sensorTime angle bin1..bin500`` rows."""
    k, angles = _ideal_angles(n_rows, first_zero)
    rng = np.random.default_rng(5)
    bins = rng.integers(0, 40, size=(n_rows, 500))
    echo_rows = [r for r in (200, 420) if r < n_rows]  # a strong echo in these pings, at bin 123
    bins[echo_rows, 122] = 255
    lines = ["% ---------------------------------------", "% Time: 17:33:44", "% Data columns: ",
             "% time, [idSensor], sensorTime, transducerAngle, bins[500]", "% -----", ""]
    t0, s0 = 1093455224.578, 63224578
    for i in range(n_rows):
        t = t0 + 0.068 * i
        lines.append(f"{t:.3f}\t\t{s0 + 68 * i} {angles[i]}\t" + " ".join(map(str, bins[i])))
    return write(tmp_path / "_040825_1735_IS.log", lines, eol=eol), k, bins, echo_rows


def test_raw_sonar_log_and_scan_mapping(tmp_path):
    path, k, bins, echo_rows = _raw_is_log(tmp_path)
    raw = load_raw_sonar(path)
    assert len(raw) == 560 and raw.bins.shape == (560, 500) and raw.bins.dtype == np.float32
    np.testing.assert_array_equal(raw.bins, bins)
    assert raw.angle[146] == 0.0 and raw.angle[147] == pytest.approx(2 * math.pi * 199 / 200, abs=1e-5)
    assert raw.sensor_time_ms[1] - raw.sensor_time_ms[0] == 68
    assert rotation_sense(raw.angle) == -1
    firsts = scan_first_pings(raw.angle)
    np.testing.assert_array_equal(firsts, [147, 347])
    # A point made from ping `row` sits on beam k = round(angle / step); the mapping must
    # send it back to that very row.
    for row in echo_rows:
        n = int(np.searchsorted(firsts, row, side="right"))  # scan number, 1-based
        beam = int(round(raw.angle[row] / (2 * math.pi / 200))) % 200
        assert beam == k[row]
        assert int(scan_ping_rows(n, beam, first_ping=int(firsts[0]))) == row
        assert raw.bins[row, 122] == 255
    np.testing.assert_array_equal(raw.ping_times().time, raw.time)


def test_raw_sonar_log_edge_cases(tmp_path):
    path, *_ = _raw_is_log(tmp_path, n_rows=30, first_zero=3, eol="\n")
    lines = path.read_text().split("\n")
    data_start = next(i for i, ln in enumerate(lines) if ln and not ln.startswith("%"))
    # truncated last row: dropped with a warning
    write(tmp_path / "trunc.log", lines[:-2] + [lines[-2][:300]], final_eol=False)
    with pytest.warns(MarinaFormatWarning, match="truncated"):
        assert len(load_raw_sonar(tmp_path / "trunc.log")) == 29
    # a short row in the middle: refused with its line
    bad = list(lines)
    bad[data_start + 4] = bad[data_start + 4][:200]
    write(tmp_path / "short.log", bad)
    with pytest.raises(MarinaFormatError, match=rf"short\.log:{data_start + 5}: expected 503"):
        load_raw_sonar(tmp_path / "short.log")
    # repeated ping time: refused (reordering would break the ping numbering)
    dup = list(lines)
    dup[data_start + 6] = dup[data_start + 5]
    write(tmp_path / "dup.log", dup)
    with pytest.raises(MarinaFormatError, match=rf"dup\.log:{data_start + 7}: ping time does not increase"):
        load_raw_sonar(tmp_path / "dup.log")
    # a missed ping between two angle-0 pings shifts every later point: refused
    angles = np.array([0.0] + [1.0] * 199 + [0.0] + [1.0] * 198 + [0.0])
    with pytest.raises(MarinaFormatError, match="199 pings apart"):
        scan_first_pings(angles)


def test_raw_sonar_log_in_chunks(tmp_path, monkeypatch):
    # The chunked reader must stitch chunks without losing or repeating rows.
    import linegraph.sources.datasets._text as text
    monkeypatch.setattr(text, "_CHUNK_ROWS", 7)
    path, _, bins, _ = _raw_is_log(tmp_path, n_rows=50, first_zero=10)
    raw = load_raw_sonar(path)
    np.testing.assert_array_equal(raw.bins, bins)
    assert np.all(np.diff(raw.time) > 0)


# ------------------------------------------------------------------ pcd and key frames


def _grid_points(beams, bins_):
    r = np.linspace(0.1, 50, 500)[np.asarray(bins_) - 1]
    th = np.array([float("%g" % (2 * math.pi * k / 200)) for k in beams])
    x = np.round((r * np.cos(th)).astype(np.float32).astype(np.float64), 4)
    y = np.round((r * np.sin(th)).astype(np.float32).astype(np.float64), 4)
    return x, y


def test_pcd_round_trip_and_grid(tmp_path):
    beams, bins_ = [0, 50, 100, 150, 199, 7], [69, 123, 500, 10, 250, 88]
    x, y = _grid_points(beams, bins_)
    f = tmp_path / "pclKeyFrame1.pcd"
    f.write_text(format_pcd(x, y))
    cloud = load_pcd(f)
    assert cloud.fields == ("x", "y", "z") and cloud.values.shape == (6, 3)
    np.testing.assert_array_equal(cloud.field("x"), x)
    k, b = cloud_to_grid(cloud.field("x"), cloud.field("y"))
    np.testing.assert_array_equal(k, beams)
    np.testing.assert_array_equal(b, bins_)
    # CRLF gives the same
    (tmp_path / "crlf.pcd").write_bytes(f.read_bytes().replace(b"\n", b"\r\n"))
    np.testing.assert_array_equal(load_pcd(tmp_path / "crlf.pcd").values, cloud.values)


def test_pcd_refusals(tmp_path):
    x, y = _grid_points([1, 2, 3], [100, 100, 100])
    text = format_pcd(x, y)
    (tmp_path / "short.pcd").write_text(text.rsplit("\n", 2)[0] + "\n")
    with pytest.raises(MarinaFormatError, match="POINTS says 3 but the file has 2"):
        load_pcd(tmp_path / "short.pcd")
    (tmp_path / "bin.pcd").write_text(text.replace("DATA ascii", "DATA binary"))
    with pytest.raises(MarinaFormatError, match="only ascii"):
        load_pcd(tmp_path / "bin.pcd")
    (tmp_path / "nan.pcd").write_text(text.replace(f"{x[1]:.4f} ", "abc ", 1))
    with pytest.raises(MarinaFormatError, match=r"nan\.pcd:12: not a number"):
        load_pcd(tmp_path / "nan.pcd")


def test_grid_refuses_off_grid_and_non_finite():
    x, y = _grid_points([10, 20], [100, 200])
    with pytest.raises(MarinaFormatError, match="1 points off the 200-beam"):
        cloud_to_grid(x + np.array([0.0, 0.02]), y)  # 0.02 m is 0.2 of a bin
    with pytest.raises(MarinaFormatError, match="1 points off"):
        cloud_to_grid(*_rotate(x, y, 0.1 * 2 * math.pi / 200))  # a tenth of a beam step
    with pytest.raises(MarinaFormatError, match="not finite"):
        cloud_to_grid(np.array([np.nan, 1.0]), np.array([0.0, 0.0]))
    with pytest.raises(MarinaFormatError, match="off the"):
        cloud_to_grid(np.array([0.02]), np.array([0.0]))  # bin 0 does not exist


def _rotate(x, y, a):
    c, s = math.cos(a), math.sin(a)
    xr, yr = x.copy(), y.copy()
    xr[1], yr[1] = c * x[1] - s * y[1], s * x[1] + c * y[1]
    return xr, yr


def test_keyframe_folder(tmp_path):
    x1, y1 = _grid_points([199, 198, 0], [69, 69, 70])
    x2, y2 = _grid_points([5], [500])
    (tmp_path / "pclKeyFrame1.pcd").write_text(format_pcd(x1, y1))
    (tmp_path / "pclKeyFrame2.pcd").write_text(format_pcd(x2, y2))
    write(tmp_path / "keyFrameTimeStamps.csv", ["keyFrame,keyFrameBeginning,keyFrameEnd",
                                                "1,1093455234.65563,1093455248.45663",
                                                "2,1093455248.45663,1093455262.25363"], eol="\r\n")
    s = load_keyframe_scans(tmp_path)
    assert len(s) == 2 and list(s.offsets) == [0, 3, 4]
    np.testing.assert_array_equal(s.beam, [199, 198, 0, 5])
    np.testing.assert_array_equal(s.point_scan_numbers(), [1, 1, 1, 2])
    assert s.times.begin[1] == 1093455248.45663
    # an off-grid point in any file refuses the whole folder
    (tmp_path / "pclKeyFrame2.pcd").write_text(format_pcd(x2 + 0.03, y2))
    with pytest.raises(MarinaFormatError, match=r"pclKeyFrame2\.pcd: 1 points off"):
        load_keyframe_scans(tmp_path)
    (tmp_path / "pclKeyFrame2.pcd").write_text(format_pcd(x2, y2).replace(" 0.0000 \n", " 0.5000 \n"))
    with pytest.raises(MarinaFormatError, match="non-zero z"):
        load_keyframe_scans(tmp_path)


def test_keyframe_times_refusals(tmp_path):
    with pytest.raises(MarinaFormatError, match="not increasing"):
        load_keyframe_times(write(tmp_path / "a.csv", ["keyFrame,a,b", "2,1.0,2.0", "1,2.0,3.0"]))
    with pytest.raises(MarinaFormatError, match=r"b\.csv:2: expected 3"):
        load_keyframe_times(write(tmp_path / "b.csv", ["keyFrame,a,b", "1,1.0"]))
    with pytest.raises(MarinaFormatError, match="end > begin"):
        load_keyframe_times(write(tmp_path / "c.csv", ["keyFrame,a,b", "1,2.0,1.0"]))


# ------------------------------------------------------------------ geo


def test_latlon_to_local_against_known_degree_lengths():
    # Independent reference: the published series for the length of a degree on WGS84,
    # 111132.92 - 559.82 cos 2p + 1.175 cos 4p - 0.0023 cos 6p (latitude) and
    # 111412.84 cos p - 93.5 cos 3p + 0.118 cos 5p (longitude), m per degree. The plane is a
    # transverse Mercator about the origin: its meridian is x = 0, and a parallel curves north
    # of the origin's tangent by x^2 tan(p) / 2N (0.4 mm at 80 m east).
    for lat0 in (42.2, 45.0):
        p = math.radians(lat0)
        per_lat = 111132.92 - 559.82 * math.cos(2 * p) + 1.175 * math.cos(4 * p) - 0.0023 * math.cos(6 * p)
        per_lon = 111412.84 * math.cos(p) - 93.5 * math.cos(3 * p) + 0.118 * math.cos(5 * p)
        e, n = latlon_to_local(np.array([lat0, lat0 + 0.001, lat0]), np.array([7.0, 7.0, 7.001]))
        assert n[1] * 1000 == pytest.approx(per_lat, abs=0.05) and e[1] == pytest.approx(0.0, abs=1e-9)
        assert e[2] * 1000 == pytest.approx(per_lon, abs=0.05)
        assert n[2] == pytest.approx(e[2] ** 2 * math.tan(p) / (2 * 6388838.3), rel=0.01)
    e, n = latlon_to_local(np.array([45.0, 45.001, 45.0]), np.array([7.0, 7.0, 7.001]))
    lat, lon = local_to_latlon(e, n, 45.0, 7.0)
    np.testing.assert_allclose(lat, [45.0, 45.001, 45.0], atol=1e-12)
    np.testing.assert_allclose(lon, [7.0, 7.0, 7.001], atol=1e-12)


def test_latlon_default_origin_skips_nan():
    e, n = latlon_to_local([np.nan, 42.2, 42.2], [np.nan, 3.1, 3.1001])
    assert np.isnan(e[0]) and e[1] == 0.0 and n[1] == 0.0 and e[2] > 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="no finite fix"):
            latlon_to_local([np.nan], [np.nan])
