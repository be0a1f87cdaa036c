"""GIS output: map.geojson and trajectory.geojson, read back with readers of their own.

The files are read with ``json`` and a transverse Mercator built here from PROJ's own
definition (not :mod:`linegraph.sources.datasets.geo`), and with ``shapely`` as a second, independent
reader (the ``geojson`` package would do, but it rounds positions to 6 decimals, 5 cm); the
walls must come back onto the local map within a centimetre.
"""

import dataclasses
import json

import numpy as np
import pytest
from pyproj import Transformer

from linegraph.errors import DataError
from linegraph.apps.jobs.simulate import SimulateConfig, simulate_stream
from linegraph.sources.sim.scenario import load_scenario
from linegraph.apps.pipeline import run_job
from linegraph.recording import Recording

shapely_geometry = pytest.importorskip("shapely.geometry")

WALL_PROPERTIES = {"id", "rho", "theta", "covariance", "length", "observations", "endpoints_local"}
TRACK_PROPERTIES = {"kind", "label", "times"}


def to_local(coords, origin_lat, origin_lon):
    """GeoJSON ``[lon, lat]`` positions to east / north m about the origin, by a PROJ pipeline
    written here: WGS84 -> transverse Mercator about the origin, scale 1."""
    tr = Transformer.from_crs("EPSG:4326", f"+proj=tmerc +lat_0={origin_lat!r} +lon_0={origin_lon!r} +k=1 "
                              "+x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs +type=crs", always_xy=True)
    c = np.asarray(coords, dtype=float)
    e0, n0 = tr.transform(origin_lon, origin_lat)
    e, n = tr.transform(c[:, 0], c[:, 1])
    return np.column_stack([e - e0, n - n0])


def check_closed_schema(doc, properties):
    """RFC 7946 FeatureCollection of LineStrings: no ``crs``, positions [lon, lat] with at most 8
    decimals, and exactly ``properties`` in each feature."""
    assert set(doc) == {"type", "features", "linegraph"} and doc["type"] == "FeatureCollection"
    for f in doc["features"]:
        assert set(f) == {"type", "geometry", "properties"} and f["type"] == "Feature"
        assert set(f["geometry"]) == {"type", "coordinates"} and f["geometry"]["type"] == "LineString"
        assert set(f["properties"]) == properties
        for lon, lat in f["geometry"]["coordinates"]:
            assert -180 <= lon <= 180 and -90 <= lat <= 90
            assert round(lon, 8) == lon and round(lat, 8) == lat


@pytest.fixture(scope="module")
def marina_folder(tmp_path_factory):
    from linegraph.sources.datasets import load_bundled, valid_fixes
    from linegraph.apps.jobs.marina import run_marina

    data = load_bundled()
    out = tmp_path_factory.mktemp("marina_gis")
    run_marina(data=data, out=out, plot=False, progress=False, scan_indices=range(12, 40))
    ok = np.flatnonzero(valid_fixes(data.dgps.lat_deg, data.dgps.lon_deg, data.dgps.status))
    origin = float(np.asarray(data.dgps.lat_deg)[ok[0]]), float(np.asarray(data.dgps.lon_deg)[ok[0]])
    return out, origin


def test_marina_walls_come_back_onto_the_local_map_within_a_centimetre(marina_folder):
    out, (lat0, lon0) = marina_folder
    doc = json.loads((out / "map.geojson").read_text())
    local = json.loads((out / "map.json").read_text())["landmarks"]
    check_closed_schema(doc, WALL_PROPERTIES)
    assert len(doc["features"]) == len(local) >= 3
    for f, lm in zip(doc["features"], local):
        lon, lat = np.asarray(f["geometry"]["coordinates"]).T
        assert np.all(np.abs(lat - 42.2) < 0.01) and np.all(np.abs(lon - 3.1) < 0.01)  # [lon, lat], not [lat, lon]
        back = to_local(f["geometry"]["coordinates"], lat0, lon0)
        np.testing.assert_allclose(back, lm["endpoints_aligned"], atol=0.01)
        p = f["properties"]
        assert p["id"] == lm["id"] and p["observations"] == lm["observations"]
        assert p["length"] == pytest.approx(np.linalg.norm(back[1] - back[0]), abs=0.01)
        # the local line passes through its extent; the fit rotates it, so theta's variance stays
        ends = np.asarray(p["endpoints_local"])
        np.testing.assert_allclose(ends @ [np.cos(p["theta"]), np.sin(p["theta"])], p["rho"], atol=1e-5)
        assert p["rho"] >= 0 and p["covariance"][1][1] == pytest.approx(lm["covariance"][1][1], rel=1e-6)
        assert np.all(np.linalg.eigvalsh(p["covariance"]) > 0)


def test_marina_geojson_reads_with_shapely(marina_folder):
    out, (lat0, lon0) = marina_folder
    for name in ("map.geojson", "trajectory.geojson"):
        for f in json.loads((out / name).read_text())["features"]:
            line = shapely_geometry.shape(f["geometry"])
            assert line.geom_type == "LineString" and line.is_valid and not line.has_z
    walls = json.loads((out / "map.geojson").read_text())["features"]
    local = json.loads((out / "map.json").read_text())["landmarks"]
    for f, lm in zip(walls, local):
        line = shapely_geometry.shape(f["geometry"])
        np.testing.assert_allclose(to_local(list(line.coords), lat0, lon0), lm["endpoints_aligned"], atol=0.01)


def test_marina_trajectory_geojson_is_the_aligned_estimate_and_the_dgps(marina_folder):
    out, (lat0, lon0) = marina_folder
    doc = json.loads((out / "trajectory.geojson").read_text())
    check_closed_schema(doc, TRACK_PROPERTIES)
    est, truth = doc["features"]
    assert est["properties"]["kind"] == "estimate" and truth["properties"] == {**truth["properties"],
                                                                                "kind": "truth", "label": "DGPS"}
    aligned = np.loadtxt(out / "trajectory_aligned.tum")
    gt = np.loadtxt(out / "ground_truth.tum")
    np.testing.assert_allclose(est["properties"]["times"], aligned[:, 0], atol=1e-6)
    np.testing.assert_allclose(to_local(est["geometry"]["coordinates"], lat0, lon0), aligned[:, 1:3], atol=0.01)
    np.testing.assert_allclose(truth["properties"]["times"], gt[:, 0], atol=1e-6)
    np.testing.assert_allclose(to_local(truth["geometry"]["coordinates"], lat0, lon0), gt[:, 1:3], atol=0.01)


@pytest.fixture(scope="module")
def simulation():
    cfg = SimulateConfig(backend_name="isam2", seed=3)
    return cfg, simulate_stream(load_scenario(cfg.scenario), cfg.seed).recording({})


def test_a_run_without_a_geodetic_origin_writes_no_geojson(simulation, tmp_path):
    cfg, rec = simulation
    assert rec.geodetic_origin is None
    run_job(rec, "isam2", cfg.backend, tmp_path / "run", plot=False)
    assert (tmp_path / "run" / "map.json").exists()
    assert not list((tmp_path / "run").glob("*.geojson"))


def test_a_datum_places_the_scored_frame_on_the_earth(simulation, tmp_path):
    cfg, rec = simulation
    rec = dataclasses.replace(rec, geodetic_origin=(-33.85, 151.2))  # southern and eastern: signs matter
    run_job(rec, "isam2", cfg.backend, tmp_path / "run", plot=False)
    doc = json.loads((tmp_path / "run" / "map.geojson").read_text())
    local = json.loads((tmp_path / "run" / "map.json").read_text())["landmarks"]
    check_closed_schema(doc, WALL_PROPERTIES)
    assert len(doc["features"]) == len(local) > 0
    for f, lm in zip(doc["features"], local):
        np.testing.assert_allclose(to_local(f["geometry"]["coordinates"], -33.85, 151.2), lm["endpoints_aligned"],
                                   atol=0.01)
    assert doc["linegraph"]["origin_lon_lat"] == [151.2, -33.85]


@pytest.mark.parametrize("origin, cause", [((95.0, 3.0), "latitude 95.0"), ((42.0, float("nan")), "longitude nan"),
                                           ((42.0,), "must be (latitude, longitude)")])
def test_a_bad_geodetic_origin_is_refused_in_one_line(origin, cause):
    with pytest.raises(DataError, match="geodetic origin") as err:
        Recording("r", [], geodetic_origin=origin)
    assert cause in str(err.value) and "\n" not in str(err.value)


def test_the_vehicle_origin_is_the_fixes_origin_else_the_configured_datum():
    from linegraph.sources.bags.messages import TruthSample
    from linegraph.sources.vehicle.config import VehicleConfig
    from linegraph.sources.vehicle.source import geodetic_origin

    fix = [TruthSample(1.0, 0.0, 0.0, None, (42.1, 3.1))]
    pose = [TruthSample(1.0, 0.0, 0.0, 0.0)]
    assert geodetic_origin(VehicleConfig(), fix) == (42.1, 3.1)
    assert geodetic_origin(VehicleConfig(origin=(42.2, 3.2)), pose) == (42.2, 3.2)
    assert geodetic_origin(VehicleConfig(), pose) is None
