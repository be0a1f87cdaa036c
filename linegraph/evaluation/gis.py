"""GIS output of a run with a geodetic origin: ``map.geojson`` and ``trajectory.geojson``.

GeoJSON as RFC 7946 has it: WGS84 positions in ``[longitude, latitude]`` order (degrees, 8
decimals: 1.1 mm of latitude, under 1.1 mm of longitude), no ``crs`` member, one
``FeatureCollection`` per file. The positions come from the local plane of
:mod:`linegraph.sources.datasets.geo` (transverse Mercator about the recording's
``geodetic_origin``, by PROJ): the frame the run is scored in, which the estimate reaches
through the evaluation's rigid fit (the marina: the fit onto DGPS; without truth, W itself).

``map.geojson``: one ``LineString`` per landmark, its extent's two endpoints, with
``properties`` ``id``, ``rho`` / ``theta`` (m, rad: the line in the local plane,
``x cos theta + y sin theta = rho``), ``covariance`` (2x2 of ``(rho, theta)`` there: the
estimate's, carried through the fit, which is taken as exact), ``length`` (m),
``observations`` and ``endpoints_local`` (the extent, east / north m in the local plane).

``trajectory.geojson``: the estimate's keyframes as one ``LineString`` (``properties``:
``kind`` "estimate", the backend, and ``times``, s, one per position), and the truth at the
same keyframes as a second one (``kind`` "truth") when the run has truth.

Both carry a ``linegraph`` foreign member (RFC 7946 section 6.1) naming the local plane (its
PROJ string and origin) so a reader can come back to the metres the figures use.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from linegraph.sources.datasets.geo import local_proj_string, local_to_latlon
from linegraph.line_model import to_world
from linegraph.recording import check_geodetic_origin

#: file names, beside the run folder's other files
MAP_GEOJSON = "map.geojson"
TRAJECTORY_GEOJSON = "trajectory.geojson"

#: decimals of a degree in a position: 1e-8 deg is 1.1 mm of latitude
DECIMALS = 8


def lonlat(points: np.ndarray, origin: tuple[float, float]) -> list[list[float]]:
    """``(N, 2)`` east / north m about ``origin`` (lat, lon deg) as GeoJSON ``[lon, lat]`` positions."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    lat, lon = local_to_latlon(pts[:, 0], pts[:, 1], origin[0], origin[1])
    return np.round(np.column_stack([lon, lat]), DECIMALS).tolist()


def local_plane(origin: tuple[float, float]) -> dict[str, Any]:
    """The ``linegraph`` foreign member: how the positions map back to local metres."""
    return {"local_plane": local_proj_string(*origin),
            "origin_lon_lat": [float(origin[1]), float(origin[0])],
            "axes": "x east, y north, m (transverse Mercator about the origin, scale 1 there)"}


def fit_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The rigid fit ``p -> R p + t`` as a pose ``(x, y, psi)`` (what :func:`to_world` takes)."""
    return np.array([t[0], t[1], np.arctan2(R[1, 0], R[0, 0])])


def wall_feature(lm, R: np.ndarray, t: np.ndarray, origin: tuple[float, float]) -> dict[str, Any]:
    """One landmark as a ``LineString`` feature (module docstring).

    The line moves with the fit as ``theta' = theta + phi``, ``rho' = rho + t . n(theta')``
    (canonical sign), and its covariance as ``G Sigma G^T`` with ``G`` the Jacobian of that map
    (:func:`linegraph.line_model.to_world`)."""
    seg = lm.segment()
    ends = seg.endpoints() @ R.T + t
    line, _, G = to_world(fit_pose(R, t), (seg.rho, seg.theta))
    cov = G @ np.asarray(lm.cov, dtype=float) @ G.T
    props = {"id": int(lm.id), "rho": float(line[0]), "theta": float(line[1]),
             "covariance": np.round(cov, 12).tolist(), "length": float(seg.length),
             "observations": int(lm.n_obs), "endpoints_local": np.round(ends, 6).tolist()}
    return {"type": "Feature", "geometry": {"type": "LineString", "coordinates": lonlat(ends, origin)},
            "properties": props}


def map_geojson(estimate, R: np.ndarray, t: np.ndarray, origin: tuple[float, float]) -> dict[str, Any]:
    """``map.geojson``'s document: every landmark of ``estimate`` placed with the fit ``(R, t)``."""
    origin = check_geodetic_origin(origin)
    return {"type": "FeatureCollection", "linegraph": local_plane(origin),
            "features": [wall_feature(lm, R, t, origin) for lm in estimate.landmarks]}


def track_feature(kind: str, label: str, times, xy, origin: tuple[float, float]) -> dict[str, Any]:
    """A track as a ``LineString`` with its time stamps (s) in ``properties.times``."""
    return {"type": "Feature",
            "geometry": {"type": "LineString", "coordinates": lonlat(xy, origin)},
            "properties": {"kind": kind, "label": label,
                           "times": np.round(np.asarray(times, dtype=float), 6).tolist()}}


def trajectory_geojson(backend: str, times, poses, origin: tuple[float, float],
                       truth: Optional[tuple[str, Any, Any]] = None) -> dict[str, Any]:
    """``trajectory.geojson``'s document: ``poses`` (K, 3) in the local plane at ``times``,
    and ``truth`` ``(label, times, xy)`` beside them when given."""
    origin = check_geodetic_origin(origin)
    features = [track_feature("estimate", backend, times, np.asarray(poses)[:, :2], origin)]
    if truth is not None:
        features.append(track_feature("truth", truth[0], truth[1], np.asarray(truth[2])[:, :2], origin))
    return {"type": "FeatureCollection", "linegraph": local_plane(origin), "features": features}
