"""Polar sonar images in bags: ProjectedSonarImage (both package names), sensor_msgs/Image and
CompressedImage written, read back bit for bit, and bad input refused in one line."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from linegraph.sources.bags import BagError, bag_info, read_messages, read_samples
from linegraph.sources.bags._rosbags import typestore
from linegraph.sources.bags.images import DTYPE_NAMES, SonarImageGeometry
from linegraph.sources.bags.messages import (COMPRESSED_IMAGE, IMAGE, PROJECTED_SONAR_IMAGE, Converter, SonarImage,
                                     SonarImageConverter, SonarPing)
from linegraph.sources.bags.write import projected_sonar_images, sonar_image_msgs, twists, write_bag
from linegraph.errors import ConfigError, DataError

BINS, BEAMS = 12, 6
#: bins not equally spaced and not from zero, as the message allows
RANGES = (0.4 + np.linspace(0.0, 1.0, BINS) ** 1.5 * 20.0).astype(np.float32).astype(float)
#: REP-103 bearings, port (+) to starboard (-)
BEARINGS = np.deg2rad(np.linspace(45.0, -45.0, BEAMS))
FOV = SonarImageGeometry(fov_deg=90.0, range_max=24.0)
NAMES = {"ros1": "x.bag", "sqlite3": "x", "mcap": "x"}


def _images(rng, dtype: str, n: int = 2) -> list:
    """Images of ``dtype`` using its range (signed values included) and, for floats, fractions."""
    dt = np.dtype(dtype)
    if dt.kind == "f":
        return [rng.normal(0.0, 50.0, (BINS, BEAMS)) for _ in range(n)]
    info = np.iinfo(dt)
    lo, hi = max(info.min, -2 ** 40), min(info.max, 2 ** 40)  # float64 holds these integers exactly
    out = [rng.integers(lo, hi, (BINS, BEAMS), endpoint=True).astype(float) for _ in range(n)]
    out[0][0, :2] = lo, hi
    return out


def test_registered_definitions_have_the_published_type_hash():
    # RIHS01 of the ROS 2 Jazzy build of marine_acoustic_msgs/ProjectedSonarImage: the hash covers every
    # field's name and type, nested ones included, so a wrong field list cannot match it
    want = "RIHS01_e9d0b934ee8332c9f79e04c361de0793c165b2dee14f2c0d25c3227cd50d46f1"
    assert typestore(False).hash_rihs01(PROJECTED_SONAR_IMAGE) == want
    for ros1 in (True, False):
        T = typestore(ros1).types
        assert T["acoustic_msgs/msg/SonarImageData"].DTYPE_FLOAT64 == 9
        assert T["marine_acoustic_msgs/msg/SonarImageData"].DTYPE_INT8 == 1


@pytest.mark.parametrize("fmt", ["ros1", "sqlite3", "mcap"])
def test_every_dtype_and_byte_order_round_trips_bit_for_bit(tmp_path, fmt):
    rng = np.random.default_rng(1)
    t = np.array([10.0, 10.2])
    topics, want = {}, {}
    for name in DTYPE_NAMES:
        for big in (False, True):
            topic = f"/{name}_{'be' if big else 'le'}"
            want[topic] = _images(rng, name)
            topics[topic] = projected_sonar_images(t, want[topic], RANGES, BEARINGS, dtype=name, big_endian=big)
    bag = write_bag(tmp_path / NAMES[fmt], fmt, topics)
    converters = {topic: Converter("sonar", PROJECTED_SONAR_IMAGE) for topic in want}
    got_all: dict = {topic: [] for topic in want}
    for topic, stamp, msg in read_messages(bag, list(want)):  # one pass over the bag for all 20 topics
        got_all[topic].append(converters[topic](stamp, msg))
    assert [s for _, s in read_samples(bag, {"sonar": "/uint64_be"})][1].t == t[1]
    for topic, images in want.items():
        got = got_all[topic]
        assert [s.t for s in got] == list(t)
        for s, img in zip(got, images, strict=True):
            assert isinstance(s, SonarImage) and s.intensity.dtype == np.float64
            assert np.array_equal(s.intensity, img.astype(np.float32) if "float32" in topic else img), topic
            assert np.array_equal(s.ranges, RANGES) and np.allclose(s.bearings, BEARINGS, atol=1e-6)


@pytest.mark.parametrize("fmt", ["ros1", "mcap"])
def test_older_package_name_and_the_z_forward_frame_read_the_same(tmp_path, fmt):
    rng = np.random.default_rng(2)
    img = _images(rng, "uint16", 1)
    bag = write_bag(tmp_path / NAMES[fmt], fmt, {
        "/a": projected_sonar_images([1.0], img, RANGES, BEARINGS, dtype="uint16", package="acoustic_msgs"),
        # the UW-APL drivers' vectors: (0, -sin az, cos az), z forward
        "/z": projected_sonar_images([1.0], img, RANGES, BEARINGS, dtype="uint16", frame="z_forward")})
    for topic in ("/a", "/z"):
        (_, s), = read_samples(bag, {"sonar": topic})
        assert np.array_equal(s.intensity, img[0]) and np.allclose(s.bearings, BEARINGS, atol=1e-6)
        assert not s.runs_to_port  # the first column is the port one


@pytest.mark.parametrize("fmt", ["ros1", "sqlite3", "mcap"])
def test_image_and_compressed_image_round_trip_with_the_configured_geometry(tmp_path, fmt):
    rng = np.random.default_rng(3)
    t = [5.0, 5.5]
    u8, u16, f32 = _images(rng, "uint8"), _images(rng, "uint16"), _images(rng, "float32")
    bag = write_bag(tmp_path / NAMES[fmt], fmt, {
        "/mono8": sonar_image_msgs(t, u8), "/mono16_be": sonar_image_msgs(t, u16, encoding="mono16", big_endian=True),
        "/f32": sonar_image_msgs(t, f32, encoding="32FC1"), "/png8": sonar_image_msgs(t, u8, compressed=True),
        "/png16": sonar_image_msgs(t, u16, encoding="16UC1", compressed=True)})
    for topic, images in (("/mono8", u8), ("/mono16_be", u16), ("/f32", f32), ("/png8", u8), ("/png16", u16)):
        got = [s for _, s in read_samples(bag, {"sonar": topic}, image=FOV)]
        for s, img in zip(got, images, strict=True):
            assert np.array_equal(s.intensity, img.astype(np.float32)), topic
        # equal rows over [0, range_max]: centres at (k + 1/2) 2 m; columns over 90 deg from port
        assert np.allclose(got[0].ranges, (np.arange(BINS) + 0.5) * 2.0)
        assert np.allclose(got[0].bearings, BEARINGS)


def test_a_one_beam_image_is_an_msis_ping(tmp_path):
    rng = np.random.default_rng(4)
    heads = np.deg2rad([170.0, 175.0, -180.0 + 1e-3, -175.0])  # the head sweeps across +-180 deg
    pings = [rng.integers(0, 255, (BINS, 1)).astype(float) for _ in heads]
    topic = projected_sonar_images(np.arange(4.0) + 1, pings, RANGES, [[h] for h in heads])
    bag = write_bag(tmp_path / "msis.bag", "ros1", {"/msis": topic})
    got = [s for _, s in read_samples(bag, {"sonar": "/msis"})]
    assert all(isinstance(s, SonarPing) for s in got)
    assert np.allclose([s.bearing for s in got], np.angle(np.exp(1j * heads)), atol=1e-6)
    assert np.array_equal(got[1].intensities, pings[1][:, 0]) and np.array_equal(got[1].ranges, RANGES)
    assert "1 beam (a scanning sonar's ping)" in bag_info(bag).format()


def test_layout_and_azimuth_sign_overrides():
    rng = np.random.default_rng(5)
    img = _images(rng, "uint8", 1)[0]
    rec = projected_sonar_images([1.0], [img], RANGES, BEARINGS).records[0]
    msg = _message(rec)
    flipped = SonarImageConverter(PROJECTED_SONAR_IMAGE, SonarImageGeometry(azimuth_sign=-1))(1.0, msg)
    assert np.allclose(flipped.bearings, -BEARINGS, atol=1e-6) and flipped.runs_to_port
    # a driver writing one row per beam: the same bytes read transposed
    rows = _message(rec, data=img.T.astype(np.uint8).ravel())
    beams_rows = SonarImageConverter(PROJECTED_SONAR_IMAGE, SonarImageGeometry(layout="beams_rows"))(1.0, rows)
    assert np.array_equal(beams_rows.intensity, img)


# --- bad input -------------------------------------------------------------------------------------------


def _message(rec: dict, **change):
    """A ProjectedSonarImage-like object of a writer record (attributes only, as the converters read)."""
    r = {**rec, **change}
    vec = [SimpleNamespace(x=d[0], y=d[1], z=d[2]) for d in r["directions"]]
    image = SimpleNamespace(is_bigendian=r["is_bigendian"], dtype=r["dtype"], beam_count=r["beam_count"], data=r["data"])
    return SimpleNamespace(beam_directions=vec, ranges=np.asarray(r["ranges"], np.float32), image=image)


_REC = projected_sonar_images([1.0], [np.ones((BINS, BEAMS))], RANGES, BEARINGS, dtype="uint16").records[0]


@pytest.mark.parametrize("change, words", [
    (dict(data=_REC["data"][:-2]), "142 data bytes, but 12 ranges x 6 beams x 2 bytes (uint16) is 144"),
    (dict(data=np.concatenate([_REC["data"], [0, 0]])), "146 data bytes"),
    (dict(dtype=10), "unknown dtype 10"),
    (dict(directions=np.zeros((0, 3)), beam_count=0), "no beam directions (0 beams)"),
    (dict(directions=np.vstack([_REC["directions"][:-1], [0.0, 0.0, 0.0]])), "beam direction 5 [0.0, 0.0, 0.0] has no azimuth (zero length)"),
    (dict(ranges=np.where(np.arange(BINS) == 3, np.nan, RANGES)), "range of bin 3 is nan"),
    (dict(ranges=RANGES[::-1].copy()), "ranges not increasing: bin 1"),
    (dict(beam_count=5), "image.beam_count 5 but 6 beam directions"),
])
def test_bad_projected_sonar_image_is_one_line(change, words):
    with pytest.raises(DataError) as err:
        SonarImageConverter(PROJECTED_SONAR_IMAGE)(1.0, _message(_REC, **change))
    assert words in str(err.value) and "\n" not in str(err.value)


def test_a_compressed_image_that_does_not_decode():
    msg = SimpleNamespace(format="png", data=np.frombuffer(b"\x89PNG garbage", np.uint8))
    with pytest.raises(DataError, match="does not decode as PNG or JPEG"):
        SonarImageConverter(COMPRESSED_IMAGE, FOV)(1.0, msg)


@pytest.mark.parametrize("second, words", [
    (dict(bearings=np.deg2rad(np.linspace(45.0, -45.0, BEAMS + 1))), "7 beams x 12 bins where the first message had 6 x 12"),
    (dict(ranges=RANGES * 2), "bin ranges"),
    (dict(bearings=BEARINGS * 0.5), "beam bearings"),
])
def test_a_geometry_change_names_the_message(tmp_path, second, words):
    a = projected_sonar_images([1.0], [np.zeros((BINS, BEAMS))], RANGES, BEARINGS)
    r, b = second.get("ranges", RANGES), second.get("bearings", BEARINGS)
    c = projected_sonar_images([2.0], [np.zeros((r.size, b.size))], r, b)
    topic = replace(a, stamps=np.array([1.0, 2.0]), records=a.records + c.records)
    bag = write_bag(tmp_path / "g.bag", "ros1", {"/sonar/image": topic})
    with pytest.raises(BagError) as err:
        list(read_samples(bag, {"sonar": "/sonar/image"}))
    text = str(err.value)
    assert "/sonar/image message 1 at 2.000000000 s: the sonar's geometry changed" in text and words in text


def test_an_image_topic_without_geometry_is_a_config_error_naming_the_fields(tmp_path):
    with pytest.raises(ConfigError, match=r"set sonar.image.fov_deg and sonar.image.range_max"):
        Converter("sonar", IMAGE)
    bag = write_bag(tmp_path / "i.bag", "ros1", {"/cam": sonar_image_msgs([1.0], [np.zeros((4, 3))])})
    with pytest.raises(ConfigError, match=r"/cam: a sensor_msgs/msg/Image sonar carries no geometry: set sonar.image.range_max"):
        list(read_samples(bag, {"sonar": "/cam"}, image=SonarImageGeometry(fov_deg=60.0)))


@pytest.mark.parametrize("kw, words", [
    (dict(layout="rows"), "sonar.image.layout = 'rows' is not one of"),
    (dict(azimuth_sign=0), "sonar.image.azimuth_sign = 0"),
    (dict(fov_deg=0.0), "sonar.image.fov_deg = 0"),
    (dict(range_min=5.0, range_max=5.0), "range_max = 5 m must be above sonar.image.range_min"),
    (dict(bearings_deg=(10.0, 10.0, 5.0)), "strictly increasing or decreasing"),
])
def test_geometry_config_is_checked(kw, words):
    with pytest.raises(ConfigError) as err:
        SonarImageGeometry(**kw)
    assert words in str(err.value)


def test_bag_info_and_dry_run_describe_an_image_topic(tmp_path, capsys):
    from linegraph.apps.cli import main

    t = np.arange(5) * 0.1 + 1.0
    images = [np.zeros((BINS, BEAMS))] * 5
    bag = write_bag(tmp_path / "fls.bag", "ros1", {
        "/sonar/image": projected_sonar_images(t, images, RANGES, BEARINGS, dtype="float32", big_endian=True),
        "/cam": sonar_image_msgs(t, images), "/dvl": twists(t, np.zeros(3))})
    text = bag_info(bag).format()
    assert ("sonar image /sonar/image: 6 beams over 90.0 deg (+45.0 .. -45.0 deg, port to starboard); 12 bins "
            f"{RANGES[0]:.3f} .. {RANGES[-1]:.3f} m, unequally spaced; float32 big-endian; 10.00 Hz") in text
    assert "sonar image /cam: 6 columns x 12 rows, mono8; its field of view and ranges come from the vehicle config" in text
    toml = tmp_path / "vehicle.toml"
    toml.write_text('[topics]\nsonar = "/cam"\nvelocity = "/dvl"\n[sonar]\nx = 0.0\ny = 0.0\nyaw_deg = 0.0\n')
    rc = main(["run", "--bag", str(bag), "--config", str(toml), "--dry-run"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "sonar.image.fov_deg and sonar.image.range_max" in err
    toml.write_text(toml.read_text() + "[sonar.image]\nfov_deg = 90.0\nrange_max = 24.0\n")
    assert main(["run", "--bag", str(bag), "--config", str(toml), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "6 beams over 90.0 deg (+45.0 .. -45.0 deg, port to starboard); 12 bins 1.000 .. 23.000 m, every 2 m; mono8" in out


def test_a_bad_message_in_a_run_is_one_line_exit_2(tmp_path, capsys):
    from linegraph.apps.cli import main

    t = np.arange(6) * 0.5 + 1.0
    pings = projected_sonar_images(t, [np.ones((BINS, 1))] * 6, RANGES, [[0.1 * k] for k in range(6)])
    bad = list(pings.records)
    bad[3] = {**bad[3], "data": bad[3]["data"][:-1]}
    bag = write_bag(tmp_path / "msis.bag", "ros1", {"/msis": replace(pings, records=tuple(bad)),
                                                   "/dvl": twists(t, np.zeros(3))})
    toml = tmp_path / "vehicle.toml"
    toml.write_text('[topics]\nsonar = "/msis"\nvelocity = "/dvl"\n[sonar]\nx = 0.0\ny = 0.0\nyaw_deg = 0.0\n')
    rc = main(["run", "--bag", str(bag), "--config", str(toml), "--out", str(tmp_path / "o"), "--quiet", "--no-plot"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert "/msis message 3 at 2.500000000 s: ProjectedSonarImage image: 11 data bytes, but 12 ranges x 1 beams" in err
