"""DGPS-free map consistency: entropy of the sonar map placed with an estimated trajectory.

For every keyframe ``k`` with a sonar scan, the scan's motion-compensated points
``q_i`` (``MarinaStream.clouds``: points in the vehicle frame V at the scan's reference time,
which is the keyframe's time; compensated with dead reckoning over the one 13.8-s turn) are
placed with the estimated keyframe pose ``(x_k, y_k, psi_k)``::

    p_i = (x_k, y_k) + R(psi_k) q_i

and all points of all keyframes form one map. The score is the Shannon entropy (nats) of its
normalised 2D histogram on a ``cell`` (m) grid (:func:`linegraph.sources.marina.calibration.map_entropy`)::

    H = -sum_c p_c ln p_c,    p_c = n_c / N

Lower is sharper: with a consistent trajectory, the walls seen from different keyframes fall
on top of each other. This is the same measure the sonar mounting calibration uses with dead
reckoning; here it compares trajectories. The point set is fixed by the stream (it does not
depend on which lines the frontend extracts or on the backend), so candidates that share a
stream's clouds are compared on the same points. A rigid motion of the whole trajectory only
changes H through the grid's phase (small), so no alignment, and no DGPS, enters.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from linegraph.errors import ConfigError, DataError
from linegraph.sources.marina.calibration import map_entropy

#: keyframe and scan times are the same float (the scan's last ping); allow rounding only
TIME_TOLERANCE_S = 1e-6


def keyframe_cloud_pairs(stream, estimate) -> list[tuple[int, np.ndarray]]:
    """``(keyframe index, points (P, 2) in V)`` for every scan of ``stream``.

    ``stream.clouds`` maps a scan key to its compensated points, ``stream.cloud_times`` the
    same key to the scan's time. Every scan must have a keyframe at its time in
    ``estimate.times``; otherwise the estimate is not of this stream and a :class:`DataError` says so.
    """
    clouds = getattr(stream, "clouds", None)
    ctimes = getattr(stream, "cloud_times", None)
    if not clouds or not ctimes:
        raise DataError("stream has no scan clouds with times (needs .clouds and .cloud_times)")
    times = np.asarray(estimate.times, dtype=float)
    poses = np.asarray(estimate.poses, dtype=float)
    if times.ndim != 1 or poses.shape != (times.size, 3):
        raise DataError(f"estimate: times {times.shape} and poses {poses.shape} do not match (K,) and (K, 3)")
    if not np.all(np.isfinite(poses)):
        raise DataError("estimate: non-finite keyframe poses")
    pairs = []
    for key, t in ctimes.items():
        if key not in clouds:
            raise DataError(f"scan {key!r} has a time but no cloud")
        near = int(np.argmin(np.abs(times - t))) if times.size else -1
        if near < 0 or abs(times[near] - t) > TIME_TOLERANCE_S:
            raise DataError(f"estimate has no keyframe at scan {key!r} (t = {t:.3f} s): "
                             "is it an estimate of this stream?")
        q = np.asarray(clouds[key], dtype=float)
        if q.ndim != 2 or q.shape[1] != 2:
            raise DataError(f"cloud of scan {key!r} has shape {q.shape}, expected (P, 2)")
        pairs.append((near, q))
    return pairs


def place_clouds(stream, estimate, max_range: Optional[float] = None) -> np.ndarray:
    """All scan points in W, ``(N, 2)``: ``p = (x_k, y_k) + R(psi_k) q`` (module docstring).

    ``max_range`` (m) drops points farther than that from the vehicle (None: keep all)."""
    poses = np.asarray(estimate.poses, dtype=float)
    out = []
    for k, q in keyframe_cloud_pairs(stream, estimate):
        if max_range is not None:
            q = q[np.hypot(q[:, 0], q[:, 1]) <= max_range]
        x, y, psi = poses[k]
        c, s = np.cos(psi), np.sin(psi)
        out.append(np.column_stack([x + c * q[:, 0] - s * q[:, 1], y + s * q[:, 0] + c * q[:, 1]]))
    pts = np.vstack(out) if out else np.zeros((0, 2))
    if len(pts) == 0:
        raise DataError("no scan points to place")
    return pts


def trajectory_map_entropy(stream, estimate, cell: float = 0.5, max_range: Optional[float] = None) -> float:
    """Entropy (nats) of the map of all scan points placed with ``estimate``'s keyframe poses.

    ``H = -sum_c p_c ln p_c`` over the ``cell``-m grid (module docstring); lower = more
    consistent. ``estimate`` needs ``times`` (K,) and ``poses`` (K, 3); ``stream`` needs
    ``clouds`` and ``cloud_times`` (a :class:`~linegraph.sources.marina.source.MarinaStream`)."""
    if not (np.isfinite(cell) and cell > 0):
        raise ConfigError(f"cell must be a positive size in metres, got {cell!r}")
    pts = place_clouds(stream, estimate, max_range)
    return map_entropy(pts[:, 0], pts[:, 1], cell=cell)


def scan_to_scan_nis(stream, gate: float = 9.21, max_gap: float = 3.0) -> np.ndarray:
    """NIS ``v^T S^-1 v`` of each line against the nearest compatible line of the previous
    line set, with dead reckoning between the two (DGPS-free check of the line covariances).

    For consecutive line sets ``a`` (time ``t_a``) and ``b`` with the dead-reckoned relative
    pose ``T = T(t_a)^-1 T(t_b)`` (``stream.track``; its error over one turn is centimetres),
    every line ``z_a`` is predicted into ``b``'s frame, ``h = to_vehicle(T, z_a)`` with
    Jacobian ``H`` w.r.t. ``z_a``; a line ``z_b`` is compared with each prediction on the same
    side (normals within 90 deg) whose extent overlaps or lies within ``max_gap`` (m)::

        v = z_b - h,   S = H R_a H^T + R_b,   NIS = v^T S^-1 v

    The smallest NIS per ``z_b`` is kept if below ``gate`` (chi2(2) 99 %: 9.21). For consistent
    covariances these follow chi2(2) truncated at the gate: mean 1.90, median 1.37.
    """
    from linegraph.geometry import (between, interpolate_poses, interval_gap, project_interval, transform_points,
                                    wrap_angle)
    from linegraph.line_model import to_vehicle
    from linegraph.stream import LineScan

    scans = [e for e in stream.events if isinstance(e, LineScan)]
    if len(scans) < 2:
        raise DataError("scan-to-scan NIS needs at least two line sets")
    poses = interpolate_poses(np.array([s.t for s in scans]), stream.track_t, stream.track, ends="hold", angle="circular")
    out = []
    for (sa, pa), (sb, pb) in zip(zip(scans, poses), zip(scans[1:], poses[1:])):
        T = between(pa, pb)
        preds = []
        for la in sa.lines:
            h, _, H = to_vehicle(T, la.z)
            ends_b = transform_points(between(pb, pa), la.endpoints())  # a's extent in b's frame
            preds.append((h, H @ la.R @ H.T, ends_b))
        for lb in sb.lines:
            best = np.inf
            for h, RH, ends_b in preds:
                if np.cos(h[1] - lb.z[1]) <= 0:
                    continue  # the other side of the vehicle
                if interval_gap(project_interval(lb.z, lb.endpoints()), project_interval(lb.z, ends_b)) > max_gap:
                    continue
                v = np.array([lb.z[0] - h[0], wrap_angle(lb.z[1] - h[1])])
                best = min(best, float(v @ np.linalg.solve(RH + lb.R, v)))
            if best < gate:
                out.append(best)
    return np.asarray(out)


def echo_twins(stream, max_drho: float = 4.5, max_dtheta: float = np.deg2rad(3.0)) -> tuple[float, np.ndarray]:
    """Share of lines with a *twin* in their own line set, and the ``|drho|`` of every twin pair.

    A twin is another line of the same set on the same side (normals within ``max_dtheta``),
    within ``max_drho`` (m) in ``rho`` and overlapping it along the line: one wall's thick echo
    read as two parallel walls (docs/MARINA.md, "Echo twins").
    """
    from linegraph.geometry import interval_gap, project_interval, wrap_angle
    from linegraph.stream import LineScan

    n_lines, with_twin, drho = 0, 0, []
    for ev in stream.events:
        if not isinstance(ev, LineScan):
            continue
        lines = ev.lines
        n_lines += len(lines)
        twin = set()
        for i, a in enumerate(lines):
            for j in range(i + 1, len(lines)):
                b = lines[j]
                d = abs(a.z[0] - b.z[0])
                if (abs(wrap_angle(a.z[1] - b.z[1])) < max_dtheta and d < max_drho
                        and interval_gap(project_interval(a.z, a.endpoints()), project_interval(a.z, b.endpoints())) < 0):
                    twin |= {i, j}
                    drho.append(d)
        with_twin += len(twin)
    if n_lines == 0:
        raise DataError("no lines in the stream")
    return with_twin / n_lines, np.asarray(drho)
