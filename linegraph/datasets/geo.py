"""Latitude/longitude to local metres, for comparing against DGPS.

A local tangent plane in the equirectangular approximation on the WGS84 ellipsoid: east and
north offsets from an origin are the angle differences times the meridian and the parallel
radii of curvature at the origin's latitude. Over the marina (a few hundred metres) the
error against an exact local ENU conversion is below a millimetre, far under the DGPS noise.
Altitude is ignored (the vehicle stayed at the surface).
"""

from __future__ import annotations

import numpy as np

from linegraph.errors import DataError

#: WGS84 semi-major axis, m, and first eccentricity squared.
WGS84_A = 6378137.0
WGS84_E2 = 6.69437999014e-3


def radii_of_curvature(lat_deg: float) -> tuple[float, float]:
    """Meridian radius M and prime-vertical radius N (m) at a latitude (deg)."""
    s = np.sin(np.deg2rad(lat_deg))
    w = np.sqrt(1.0 - WGS84_E2 * s * s)
    return WGS84_A * (1.0 - WGS84_E2) / w**3, WGS84_A / w


def latlon_to_local(lat_deg, lon_deg, lat0_deg: float | None = None,
                    lon0_deg: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """East and north (m) of each fix from an origin, x east / y north.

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
    m, n = radii_of_curvature(lat0_deg)
    north = np.deg2rad(lat - lat0_deg) * m
    east = np.deg2rad(lon - lon0_deg) * n * np.cos(np.deg2rad(lat0_deg))
    return east, north


def local_to_latlon(east, north, lat0_deg: float, lon0_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`latlon_to_local` for the same origin (deg)."""
    m, n = radii_of_curvature(lat0_deg)
    lat = lat0_deg + np.rad2deg(np.asarray(north, dtype=np.float64) / m)
    lon = lon0_deg + np.rad2deg(np.asarray(east, dtype=np.float64) / (n * np.cos(np.deg2rad(lat0_deg))))
    return lat, lon
