"""A sonar frame as a keyframe: lines found in the sonar's frame, moved into the vehicle's.

* :func:`frame_to_scan` -- one frame (bearings, ranges, optional intensities, the sonar's
  mounting in the vehicle frame) to a :class:`~linegraph.stream.LineScan`; what a user with
  their own sonar calls, and what ``linegraph run`` calls for every multibeam message.
* :func:`sensor_line_to_vehicle` -- one sensor-frame line as a vehicle-frame observation.
* :func:`frame_thresholds` -- extractor settings derived from the frame itself (beam
  spacing, range, measured noise), so a 30-m sonar with 5-cm noise gets thresholds that fit
  it instead of the 10-m, 1-cm defaults of :class:`~linegraph.frontend.fitting.LineParams`.

Mounting: the sonar frame S sits at ``mount = (x, y, yaw)`` in the vehicle frame V (REP-103:
x forward, y left, yaw counter-clockwise, docs/METHOD.md §0). A line ``z_s = (rho, theta)`` in
S is ``z_v = g_mount(z_s)`` in V with covariance ``G_z R G_z^T`` (docs/METHOD.md §2).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Optional, Sequence

import numpy as np

from linegraph.frontend import extract_lines
from linegraph.geometry import project_interval, segment_from_interval, transform_points
from linegraph.line_model import to_world
from linegraph.stream import LineObservation, LineScan

#: Gaussian consistency factor of the median absolute value: sigma = 1.4826 * median(|e|)
_MAD = 1.4826


def sensor_line_to_vehicle(mount: Sequence[float], z_sensor, R_sensor: np.ndarray,
                           ends_sensor: np.ndarray) -> LineObservation:
    """A sensor-frame line (with the two points bounding its extent) as a vehicle-frame
    observation: ``z_v = g_mount(z)``, ``R_v = G_z R G_z^T``, extent projected on ``z_v``."""
    z_v, _, G_z = to_world(mount, z_sensor)
    ends_v = transform_points(mount, ends_sensor)
    seg = segment_from_interval(z_v, project_interval(z_v, ends_v))
    return LineObservation(np.array([seg.rho, seg.theta]), G_z @ np.asarray(R_sensor, float) @ G_z.T, seg)


@dataclass(frozen=True)
class FrameThresholds:
    """What :func:`frame_thresholds` measured and the split-and-merge settings it derived.

    ``noise`` (m): the returns' scatter about the surface they lie on; ``spacing`` (m): the
    median distance between neighbouring returns on one surface; ``samples``: the point
    triples the noise was measured on (0: too few, the floors below were used).
    ``merge_sigma`` and ``representative`` go with them (``LineParams``): the measured path
    is for data nobody tuned the extractors for, so it takes their robust settings, the
    noise merge and each beam's strongest point; the fixed defaults keep the documented
    simulator figures.
    """

    noise: float
    spacing: float
    samples: int
    split_threshold: float
    max_gap: float
    assign_distance: float
    merge_distance: float
    merge_gap: float
    sigma_rho: float
    #: the noise merge's bound (m; the measured noise, 0 when it was unmeasured)
    merge_sigma: float = 0.0
    #: beams a final line needs: the default's count of *independent* beams (the beams over which
    #: the errors are shared count as one), so a dense image fan asks the angle a sparse one does
    line_points: int = 10
    #: each beam's point in the candidate steps: its strongest (robust to speckle off the wall)
    representative: str = "peak"

    def params(self, method: str = "split_merge") -> dict:
        """The settings as :func:`~linegraph.frontend.extract_lines` keywords of ``method``:
        the shared ones for every multibeam method, ``split_threshold`` as split and merge's,
        as incremental's ``line_threshold``."""
        d = asdict(self)
        for k in ("noise", "spacing", "samples"):
            d.pop(k)
        split = d.pop("split_threshold")
        if method == "split_merge":
            d["split_threshold"] = split
        elif method == "incremental":
            d["line_threshold"] = split
        return d


def _chord_distances(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For consecutive returns ``p_{i-1}, p_i, p_{i+1}``: the distance of ``p_i`` from the chord
    ``p_{i-1} p_{i+1}`` and the chord's length."""
    ax, ay = x[2:] - x[:-2], y[2:] - y[:-2]
    chord = np.hypot(ax, ay)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.abs(ax * (y[1:-1] - y[:-2]) - ay * (x[1:-1] - x[:-2])) / chord
    return d, chord


#: deg: beams closer than this are taken to share their errors (an image's beams oversample
#: its acoustic beam, about a degree wide, so neighbours' ranges err alike and their second
#: differences see only part of the noise); the noise is measured up to this lag
DECORRELATION_DEG = 0.5


def second_difference_noise(b: np.ndarray, r: np.ndarray) -> tuple[float, int, int]:
    """``(sigma, triples, lag)``: the range noise from second differences at lags of ``L``
    beams, ``d = r_{i-L} - 2 r_i + r_{i+L}`` ~ ``N(0, 6 sigma^2)`` on a smooth surface (its own
    curvature ``r'' (L db)^2`` is millimetres at these lags), ``sigma = 1.4826 median|d| /
    sqrt(6)`` over the triples exactly ``L`` beam steps apart (a corner or a jump to another
    wall is an outlier the median ignores), the largest over ``L = 1 ..`` the lag of
    :data:`DECORRELATION_DEG` (neighbours that share their errors give too small a figure at
    ``L = 1``). ``lag``: the first ``L`` whose figure reaches 0.9 of that largest, the beams
    over which the errors are shared (1: independent). ``(0, 0, 1)`` with fewer than 5 triples
    at every lag."""
    db = np.diff(b)
    one = float(np.median(db)) if db.size else 0.0
    if one <= 0:
        return 0.0, 0, 1
    figures, n = [], 0
    for lag in range(1, max(1, int(np.ceil(np.deg2rad(DECORRELATION_DEG) / one - 1e-9))) + 1):
        i = np.arange(lag, len(b) - lag)
        same = (np.abs(b[i + lag] - b[i] - lag * one) < 0.5 * one) & (np.abs(b[i] - b[i - lag] - lag * one) < 0.5 * one)
        if same.sum() < 5:
            figures.append(0.0)
            continue
        i = i[same]
        d = r[i + lag] - 2.0 * r[i] + r[i - lag]
        figures.append(float(_MAD * np.median(np.abs(d)) / np.sqrt(6.0)))
        n = max(n, len(i))
    noise = max(figures) if figures else 0.0
    lag = next((k + 1 for k, f in enumerate(figures) if f >= 0.9 * noise), 1) if noise > 0 else 1
    return noise, n, lag


def independent_beams(count: int, lag: int) -> int:
    """Beams that hold ``count`` independent ones when errors are shared over ``lag`` beams
    (:func:`second_difference_noise`): ``count * lag`` (1024 image beams over 130 deg that
    share their errors over 4: 40, the angle 10 of 256 span)."""
    return int(count * max(lag, 1))


def range_quantum(ranges) -> float:
    """The step of the grid the ranges lie on (m; 0 when they lie on none): the smallest gap
    between distinct ranges, when every range is a whole number of such steps from the
    nearest (a sonar image's range bins, a driver that rounds to centimetres)."""
    u = np.unique(np.asarray(ranges, float))
    if u.size < 3:
        return 0.0
    q = float(np.min(np.diff(u)))
    k = (u - u[0]) / q
    return q if q > 0 and np.all(np.abs(k - np.round(k)) <= 1e-3) else 0.0


def frame_thresholds(bearings, ranges, floor: Optional[dict] = None) -> FrameThresholds:
    """Split-and-merge thresholds measured on one frame (one return per beam, sorted by bearing).

    The spacing ``s`` is the median neighbour distance where the bearing step is one beam's
    (``r * db``, larger at oblique incidence). The noise ``sigma``:
    :func:`second_difference_noise` (it does not depend on the beam spacing, so neither do the
    thresholds below), no lower than the rounding of ranges on a grid, ``q / sqrt(12)``
    (:func:`range_quantum`). Then (each no lower than the
    :class:`~linegraph.frontend.fitting.LineParams` default, ``floor``)::

        split_threshold = 4 sigma          max_gap = 3 s + 4 sigma
        assign_distance = 3 sigma          merge_distance = 2 sigma
        merge_gap = 2 max_gap              sigma_rho = sigma (the line's constant covariance)
        merge_sigma = sigma (0 when unmeasured)
        line_points = the default min_points in independent beams (:func:`independent_beams`)

    ``merge_sigma`` and ``line_points`` make the lines hold across beam counts. The end-point
    fit splits a wall wherever one of its returns lies ``4 sigma`` off the chord, which happens
    more often the more returns a wall has, and the geometric merge test (end points within
    ``merge_distance``, normals within ``merge_angle``) fails for the short, noisy parts that
    result; neighbours whose union, and each of them, fit one line within the noise are one
    wall whatever their length. A line of ten beams spans 5 deg of a 256-beam fan but 1.3 deg
    of a 1024-beam image, whose neighbours share their errors: ten *independent* beams (the
    lag at which the measured noise levels off) ask about the same angle of both, so a dense
    fan does not pass short fragments whose angle it does not know; a LaserScan's independent
    ranges keep ten (tests/test_frontend_beam_counts.py).
    """
    from linegraph.frontend.fitting import LineParams

    base = LineParams()
    floor = {"split_threshold": 0.05, "max_gap": base.max_gap, "assign_distance": base.assign_distance,
             "merge_distance": base.merge_distance, "merge_gap": base.merge_gap,
             "sigma_rho": base.sigma_rho, **(floor or {})}
    b, r = np.asarray(bearings, float), np.asarray(ranges, float)
    order = np.argsort(b, kind="stable")
    b, r = b[order], r[order]
    x, y = r * np.cos(b), r * np.sin(b)
    step = np.hypot(np.diff(x), np.diff(y))
    spacing = float(np.median(step)) if step.size else 0.0
    noise, n, lag = 0.0, 0, 1
    if b.size >= 3:
        noise, n, lag = second_difference_noise(b, r)
        # ranges on a grid (image bins) change by whole steps: where the wall moves less
        # than a step a beam, most second differences are 0 and the median says no noise,
        # though every return is off by up to half a step (rounding: q / sqrt(12) RMS)
        if n:
            noise = max(noise, range_quantum(r) / np.sqrt(12.0))
    max_gap = max(floor["max_gap"], 3.0 * spacing + 4.0 * noise)
    return FrameThresholds(
        noise, spacing, n, split_threshold=max(floor["split_threshold"], 4.0 * noise), max_gap=max_gap,
        assign_distance=max(floor["assign_distance"], 3.0 * noise),
        merge_distance=max(floor["merge_distance"], 2.0 * noise),
        merge_gap=max(floor["merge_gap"], 2.0 * max_gap), sigma_rho=max(floor["sigma_rho"], noise),
        merge_sigma=noise, line_points=independent_beams(base.min_points, lag))


def frame_to_scan(t: float, bearings, ranges, intensities=None, mount: Sequence[float] = (0.0, 0.0, 0.0),
                  method: str = "split_merge", **params) -> LineScan:
    """The lines of one sonar frame as a vehicle-frame :class:`~linegraph.stream.LineScan` at ``t``.

    ``bearings`` (rad, CCW from the sonar's x axis), ``ranges`` (m) and ``intensities`` as
    :func:`~linegraph.frontend.extract_lines` takes them (invalid returns already removed);
    ``mount`` the sonar's pose in the vehicle frame ``(x m, y m, yaw rad)``, including the pan
    of a pan-tilt unit; ``params`` the extractor's settings (``**frame_thresholds(...).params()``
    for settings measured on the frame).
    """
    lines = extract_lines(bearings, ranges, intensities, method=method, **params)
    return LineScan(float(t), tuple(sensor_line_to_vehicle(mount, ln.as_array(), ln.cov, ln.segment.endpoints())
                                    for ln in lines))
