"""Latitude/longitude to local metres and back, with PROJ (pyproj), for DGPS, NavSatFix and GIS output.

The local plane is a **transverse Mercator projection centred on the origin** on the WGS84
ellipsoid (``+proj=tmerc +lat_0 +lon_0 +k=1 +x_0=0 +y_0=0``): x east, y north, metres, the
origin at (0, 0). Chosen over the alternatives because

* it is conformal: a wall's direction (the ``theta`` of a line landmark) keeps its angle, and
  a straight quay stays straight to well under a millimetre over a harbour;
* its scale is exactly 1 on the origin's meridian and ``1 + x^2 / (2 R^2)`` away from it
  (1.2e-8 at 1 km east), where UTM's is 0.9996 (0.4 m per km) and needs a zone (the marina
  lies 0.05 deg from the 30/31 boundary) and false eastings;
* grid north is true north at the origin (the meridian convergence is ``dlon sin(lat)``,
  0.004 deg at 500 m east of it), so ``east`` / ``north`` mean what they say.

The conversion is PROJ's (a maintained library, the datum and projection code surveyors use);
it replaces an equirectangular approximation written here, whose error grows as the square of
the distance from the origin: 3.6 mm at 237 m on the marina's DGPS track, which moved the
marina's figures by at most 3 mm (docs/MARINA.md). Altitude is ignored (the vehicle stays at the surface).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from pyproj import CRS, Transformer

from linegraph.errors import DataError

#: the geographic CRS of the fixes and of GeoJSON (RFC 7946): WGS84, longitude and latitude in degrees
WGS84 = "EPSG:4326"


def local_proj_string(lat0_deg: float, lon0_deg: float) -> str:
    """The PROJ definition of the local plane about ``(lat0, lon0)`` deg (module docstring)."""
    return (f"+proj=tmerc +lat_0={float(lat0_deg)!r} +lon_0={float(lon0_deg)!r} +k=1 +x_0=0 +y_0=0 "
            "+datum=WGS84 +units=m +no_defs +type=crs")


def local_crs(lat0_deg: float, lon0_deg: float) -> CRS:
    """The local plane about ``(lat0, lon0)`` deg: transverse Mercator on WGS84, scale 1 at the origin."""
    return CRS.from_proj4(local_proj_string(lat0_deg, lon0_deg))


@lru_cache(maxsize=32)
def _transformer(lat0_deg: float, lon0_deg: float) -> tuple[Transformer, float, float]:
    """WGS84 (lon, lat) -> local (east, north), and PROJ's own (east, north) of the origin (under
    a nanometre, its series' rounding), subtracted so the origin is exactly (0, 0); cached, since
    a bag converts fix by fix."""
    tr = Transformer.from_crs(CRS.from_user_input(WGS84), local_crs(lat0_deg, lon0_deg), always_xy=True)
    e0, n0 = tr.transform(lon0_deg, lat0_deg)
    return tr, float(e0), float(n0)


def _nan_where_not_finite(out: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """PROJ gives ``inf`` for a NaN coordinate; a missing fix stays NaN."""
    return np.where(np.isfinite(a) & np.isfinite(b), out, np.nan)


def latlon_to_local(lat_deg, lon_deg, lat0_deg: float | None = None,
                    lon0_deg: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """East and north (m) of each fix from an origin, x east / y north (module docstring).

    Args:
        lat_deg, lon_deg: arrays of latitude north and longitude east, decimal degrees.
        lat0_deg, lon0_deg: the origin; by default the first finite fix.

    Returns:
        ``(east, north)`` float64 arrays, m. NaN fixes give NaN.
    """
    lat = np.asarray(lat_deg, dtype=np.float64)
    lon = np.asarray(lon_deg, dtype=np.float64)
    if lat0_deg is None or lon0_deg is None:
        ok = np.flatnonzero(np.isfinite(lat) & np.isfinite(lon))
        if ok.size == 0:
            raise DataError("lat_deg, lon_deg: no finite fix to use as origin")
        lat0_deg = float(lat.flat[ok[0]]) if lat0_deg is None else lat0_deg
        lon0_deg = float(lon.flat[ok[0]]) if lon0_deg is None else lon0_deg
    tr, e0, n0 = _transformer(float(lat0_deg), float(lon0_deg))
    east, north = tr.transform(lon, lat)
    return (_nan_where_not_finite(np.asarray(east, dtype=np.float64) - e0, lat, lon),
            _nan_where_not_finite(np.asarray(north, dtype=np.float64) - n0, lat, lon))


def local_to_latlon(east, north, lat0_deg: float, lon0_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`latlon_to_local` for the same origin (deg): ``(lat, lon)`` deg."""
    e = np.asarray(east, dtype=np.float64)
    n = np.asarray(north, dtype=np.float64)
    tr, e0, n0 = _transformer(float(lat0_deg), float(lon0_deg))
    lon, lat = tr.transform(e + e0, n + n0, direction="INVERSE")
    return (_nan_where_not_finite(np.asarray(lat, dtype=np.float64), e, n),
            _nan_where_not_finite(np.asarray(lon, dtype=np.float64), e, n))
