"""The bundled marina copy: integrity, exact round trip to the original files, ping timing.

Needs only the repository. The original files' checksums are in the bundle
(``ORIGINAL_SHA256SUMS``), so regenerating them from the bundle checks the round trip
without the original files; an optional external cross-check against them (the original
distribution at ``../shared/datasets`` beside the repository, not part of it) runs when
they are there.
"""

from __future__ import annotations

import gzip
import hashlib
import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from linegraph.sources.datasets import (DgpsLog, MarinaChecksumError, MarinaChecksumWarning, verify_bundle, DvlLog, KeyframeScans, MtiLog, PingTimes, default_bundle_dir, find_log,
                                format_keyframe_times, format_pcd, load_bundled, load_dgps, load_dvl,
                                load_keyframe_scans, load_mti,
                                load_original, load_pcd, point_ping_rows, point_times, read_scan_bundle,
                                scan_ping_rows, scan_ping_span)
from linegraph.sources.datasets.marina_bundle import SCANS_FILE
from linegraph.errors import DataError

BUNDLE = default_bundle_dir()
# Optional external cross-check (tests skip without it): the original distribution beside
# the repository, not part of it.
SHARED = Path(__file__).resolve().parents[2] / "shared" / "datasets"


def _sums(name):
    out = {}
    for line in (BUNDLE / name).read_text().splitlines():
        digest, fname = line.split("  ", 1)
        out[fname] = digest
    return out


@pytest.fixture(scope="module")
def data():
    return load_bundled()


@pytest.fixture(scope="module")
def originals():
    return _sums("ORIGINAL_SHA256SUMS")


def test_bundle_files_intact():
    sums = _sums("SHA256SUMS")
    assert SCANS_FILE in sums and len(sums) == 9
    for fname, digest in sums.items():
        assert hashlib.sha256((BUNDLE / fname).read_bytes()).hexdigest() == digest, fname
    total = sum((BUNDLE / f).stat().st_size for f in sums)
    assert total < 4_000_000  # "a few MB"


def test_logs_decompress_to_the_originals(originals):
    logs = sorted(BUNDLE.glob("*.log.gz"))
    assert len(logs) == 6
    for gz in logs:
        raw = gzip.decompress(gz.read_bytes())
        assert hashlib.sha256(raw).hexdigest() == originals[gz.name[:-3]], gz.name


def test_row_counts_match_source(data):
    # "Data rows: DGPS 3342, DVL 5045, MTi 33457, PID 16721, sonar pings 46259." (SOURCE.txt)
    assert isinstance(data.dvl, DvlLog) and isinstance(data.mti, MtiLog) and isinstance(data.dgps, DgpsLog)
    assert isinstance(data.pings, PingTimes) and isinstance(data.scans, KeyframeScans)
    assert (len(data.dgps.time), len(data.dvl.time), len(data.mti.time), len(data.pid.time), len(data.pings)) \
        == (3342, 5045, 33457, 16721, 46259)
    assert len(data.scans) == 230 and data.scans.x.shape == (1092294,)
    assert data.setup.n_bins == 500 and data.setup.pings_per_turn == 200
    # The invalid flags are masked, never values: status 0 rows only.
    assert (~data.dvl.water_valid).sum() == 161 and (~data.dvl.bottom_valid).sum() == 84
    assert data.dvl.n_invalid_flags == 3 * (161 + 84)
    assert np.nanmax(np.abs(data.dvl.bottom_velocity)) < 5.0
    for log in (data.dvl, data.mti, data.dgps, data.pid, data.pings):
        assert np.all(np.diff(log.time) > 0)


def test_scans_regenerate_the_original_pcd_files_byte_for_byte(data, originals):
    # Sizes from the table in SOURCE_keyframe_pcd.txt (independent of our checksums).
    table = dict(re.findall(r"^\s+(pclKeyFrame\d+\.pcd)\s+(\d+)\s+\d+\s+\d+\s*$",
                            (BUNDLE / "SOURCE_keyframe_pcd.txt").read_text(), flags=re.M))
    assert len(table) == 230
    s = data.scans
    for i, n in enumerate(s.number):
        name = f"pclKeyFrame{n}.pcd"
        sl = s.scan(i)
        text = format_pcd(s.x[sl], s.y[sl]).encode("ascii")
        assert len(text) == int(table[name]), name
        assert hashlib.sha256(text).hexdigest() == originals[name], name
    csv = format_keyframe_times(s.times).encode("ascii")
    assert hashlib.sha256(csv).hexdigest() == originals["keyFrameTimeStamps.csv"]


def test_regenerated_pcd_reads_back_to_the_bundled_points(data, tmp_path):
    # Through the pcd loader and the grid check: same values (sign of zero too) and indices.
    s = data.scans
    chosen = [0, 121, 229]  # includes the smallest scan (122) and the last
    for i in chosen:
        sl = s.scan(i)
        (tmp_path / f"pclKeyFrame{s.number[i]}.pcd").write_text(format_pcd(s.x[sl], s.y[sl]))
    (tmp_path / "keyFrameTimeStamps.csv").write_text(
        "keyFrame,keyFrameBeginning,keyFrameEnd\n"
        + "".join(f"{s.number[i]},{s.times.begin[i]:.5f},{s.times.end[i]:.5f}\n" for i in chosen))
    back = load_keyframe_scans(tmp_path)
    idx = np.concatenate([np.arange(s.offsets[i], s.offsets[i + 1]) for i in chosen])
    for key in ("x", "y", "beam", "bin"):
        np.testing.assert_array_equal(getattr(back, key), getattr(s, key)[idx])
    np.testing.assert_array_equal(np.signbit(back.x), np.signbit(s.x[idx]))
    assert np.sum(np.signbit(s.x) & (s.x == 0)) == 556  # the "-0.0000" values survive
    cloud = load_pcd(tmp_path / "pclKeyFrame122.pcd")
    assert cloud.values.shape == (1641, 3) and not cloud.values[:, 2].any()


def test_grid_facts(data):
    s = data.scans
    assert s.bin.min() == 69 and s.bin.max() == 500 and s.beam.max() == 199
    np.testing.assert_allclose(np.hypot(s.x, s.y), s.range, atol=2e-4)
    counts = np.diff(s.offsets)
    assert (counts.min(), counts.max()) == (1641, 8673)


def test_point_order_shows_the_head_turns_down(data):
    # SOURCE.txt: points are in MATLAB find() order (by bin, then ping). With j = 200 - k the
    # ping number strictly increases within every bin of every scan -- only true if the
    # angle goes DOWN one step per ping. With j = k it would fail.
    s = data.scans
    rows = point_ping_rows(s)
    n = s.point_scan_numbers()
    key = (n.astype(np.int64) * 1000 + s.bin) * 100000 + rows  # scan, bin, ping
    same_run = (np.diff(n) == 0) & (np.diff(s.bin.astype(np.int64)) == 0)
    assert same_run.sum() > 1_000_000
    assert np.all(np.diff(key)[same_run] > 0)
    wrong_sense = s.beam.astype(np.int64)  # j = k, the other rotation sense
    assert np.any(np.diff(wrong_sense)[same_run] <= 0)


def test_scan_timing_against_the_ping_log(data):
    s, p = data.scans, data.pings
    first, last = scan_ping_span(s.number)
    np.testing.assert_array_equal(first[:2], [147, 347])
    assert last[-1] == 46146 and len(p) == 46259
    # begin = the angle-0 ping just before the scan, end = the scan's last ping; both a
    # constant 0.63-0.66 ms later in the csv (SOURCE.txt).
    for lag in (s.times.begin - p.time[first - 1], s.times.end - p.time[last]):
        assert lag.min() > 0.6e-3 and lag.max() < 0.7e-3
    t = point_times(s, p)
    n = s.point_scan_numbers()
    i = n - s.number[0]
    assert np.all(t > s.times.begin[i]) and np.all(t < s.times.end[i])
    # beam 0 is the scan's last ping (its time is the csv end), beam 199 its first.
    k0 = s.beam == 0
    np.testing.assert_allclose(t[k0], s.times.end[i[k0]], atol=0.7e-3)
    assert np.all(scan_ping_rows(n[s.beam == 199], 199) == first[i[s.beam == 199]])
    # One turn takes 200 pings of about 69 ms.
    assert np.median(s.times.end - s.times.begin) == pytest.approx(13.8, abs=0.05)
    with pytest.raises(ValueError, match="ping row"):
        point_times(s, PingTimes(p.time[:1000], p.sensor_time_ms[:1000]))


def test_ping_clock_is_consistent(data):
    # Sensor clock (ms) and log clock (s) advance together: the table rows are real pings
    # in order, not shuffled or duplicated.
    p = data.pings
    drift = p.sensor_time_ms / 1000.0 - p.time
    assert np.ptp(drift) < 0.005
    dt = np.diff(p.time)
    assert np.median(dt) == pytest.approx(0.068, abs=0.001) and np.sum(dt > 0.2) == 1


def test_bundle_reader_refuses_a_damaged_file(tmp_path):
    (tmp_path / SCANS_FILE).write_bytes((BUNDLE / SCANS_FILE).read_bytes()[:5000])
    with pytest.raises(ValueError, match="cannot read scan bundle"):
        read_scan_bundle(tmp_path / SCANS_FILE)
    with pytest.raises(FileNotFoundError, match="no bundled marina data"):
        load_bundled(tmp_path / "nowhere")


@pytest.mark.skipif(not (SHARED / "st_pere_pescador").is_dir(), reason="optional external cross-check: originals not at ../shared")
def test_cross_check_against_the_originals(data):
    orig = load_original(SHARED / "st_pere_pescador", SHARED / "st_pere_pescador_keyframe_pcd")
    for part in ("dvl", "mti", "dgps", "pid", "pings"):
        a, b = getattr(data, part), getattr(orig, part)
        for key, value in vars(a).items():
            if isinstance(value, np.ndarray):
                np.testing.assert_array_equal(value, getattr(b, key), err_msg=f"{part}.{key}")
    for key in ("number", "offsets", "x", "y", "beam", "bin"):
        np.testing.assert_array_equal(getattr(data.scans, key), getattr(orig.scans, key))
    np.testing.assert_array_equal(np.signbit(data.scans.x), np.signbit(orig.scans.x))
    np.testing.assert_array_equal(data.scans.times.end, orig.scans.times.end)
    # The raw-logger header variant (CRLF, single spaces, _MTI.log) holds the same numbers.
    raw = SHARED / "st_pere_pescador" / "raw_header_variant"
    for part, loader in (("dvl", load_dvl), ("mti", load_mti), ("dgps", load_dgps)):
        a, b = getattr(data, part), loader(find_log(raw, part.upper()))
        for key, value in vars(a).items():
            if isinstance(value, np.ndarray):
                np.testing.assert_array_equal(value, getattr(b, key), err_msg=f"raw {part}.{key}")


# ------------------------------------------------------------------ SHA256SUMS checked on load


def _bundle_copy(tmp_path) -> Path:
    copy = tmp_path / "bundle"
    shutil.copytree(BUNDLE, copy)
    return copy


def _edit_dvl_value(folder: Path) -> None:
    """One DVL velocity changed within its legal range (0.1 -> 0.2 m/s in spirit): every format
    check passes, only the checksum can tell."""
    f = folder / "_040825_1735_DVL.log.gz"
    text = gzip.decompress(f.read_bytes()).decode("latin-1")
    i = text.index("\n", text.index("\n") + 1) + 1  # the second line's start
    line = text[i:text.index("\n", i)]
    digit = next(k for k in range(len(line) - 1, -1, -1) if line[k].isdigit())
    edited = line[:digit] + ("1" if line[digit] != "1" else "2") + line[digit + 1:]
    f.write_bytes(gzip.compress((text[:i] + edited + text[i + len(line):]).encode("latin-1")))


def test_an_edited_bundle_file_is_refused_naming_it_and_the_override(tmp_path):
    bad = _bundle_copy(tmp_path)
    _edit_dvl_value(bad)
    with pytest.raises(MarinaChecksumError, match=r"^\S+/bundle/_040825_1735_DVL\.log\.gz differs from its SHA256 in "
                                                  r"SHA256SUMS \(edited or damaged\); set marina\.verify_checksums = "
                                                  r"false") as err:
        load_bundled(bad)
    assert "\n" not in str(err.value) and isinstance(err.value, DataError)


def test_a_bundle_without_its_sha256sums_is_refused_naming_the_file(tmp_path):
    bad = _bundle_copy(tmp_path)
    (bad / "SHA256SUMS").unlink()
    with pytest.raises(MarinaChecksumError, match=r"^\S+/bundle/SHA256SUMS is missing") as err:
        load_bundled(bad)
    assert "\n" not in str(err.value)
    (bad / "SHA256SUMS").write_text((BUNDLE / "SHA256SUMS").read_text())
    (bad / "SOURCE_keyframe_pcd.txt").unlink()
    with pytest.raises(MarinaChecksumError, match=r"SOURCE_keyframe_pcd\.txt is listed in SHA256SUMS but missing"):
        load_bundled(bad)


def test_the_override_loads_an_edited_copy_with_one_warning(tmp_path):
    bad = _bundle_copy(tmp_path)
    _edit_dvl_value(bad)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        edited = load_bundled(bad, verify_checksums=False)
    assert len(caught) == 1 and caught[0].category is MarinaChecksumWarning
    assert "_040825_1735_DVL.log.gz differs" in str(caught[0].message)
    assert len(edited.dvl.time) == 5045


def test_the_marina_config_carries_the_override(tmp_path):
    """marina.verify_checksums reaches the loader, so a run's config.json replays it."""
    from linegraph.config import from_dict
    from linegraph.apps.jobs.marina import MarinaJobConfig, run_marina

    bad = _bundle_copy(tmp_path)
    _edit_dvl_value(bad)
    with pytest.raises(MarinaChecksumError):
        run_marina(MarinaJobConfig(backend_name="dr", data=str(bad)), plot=False, progress=False, t_end=0.0)
    cfg = from_dict(MarinaJobConfig, {"backend_name": "dr", "data": str(bad), "marina": {"verify_checksums": False}})
    with pytest.warns(MarinaChecksumWarning), pytest.raises(DataError, match="no scan"):
        run_marina(cfg, plot=False, progress=False, t_end=0.0)  # past the checksums: t_end leaves no scan


def test_verifying_the_shipped_bundle_is_fast_and_clean():
    assert verify_bundle(BUNDLE) == []
