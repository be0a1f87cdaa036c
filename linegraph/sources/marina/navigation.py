"""Marina navigation: DVL velocities, MTi heading and yaw rate -> :class:`Control` / :class:`Heading`.

Frames (all right-handed, z up, angles counter-clockwise):

* **W**: x east, y north (magnetic; the constant compass-to-truth offset is a rigid rotation
  of the whole solution that the evaluation's alignment removes), origin at the first pose.
* **vehicle V**: the DVL's horizontal XY instrument axes, ``v_V = (v_X, s_y v_Y)`` with
  ``s_y = +1`` (Y to the left of X): chosen by map sharpness, where ``s_y = -1`` (a mirrored
  sway) gives a blurrier map (:mod:`linegraph.sources.marina.calibration`, docs/MARINA.md). The
  vehicle mostly travels along about +64 deg in V: the DVL is mounted turned on the hull.

Heading. A compass gives ``h`` clockwise from north (rad); in W::

    psi = pi/2 - (h + c)

with ``c`` the constant compass-to-vehicle offset. The DVL compass sits in the DVL, whose
X axis is V's x, so ``c_dvl = 0``; the MTi is mounted differently and
``c_mti = circmean(h_dvl - h_mti)`` (about -25.3 deg here; estimated from the two compasses
alone, no DGPS). Yaw rate ``omega = -(g_z - b)`` with the MTi gyro z (``g_z``, rad/s, z down)
and its bias ``b = median(g_z - dh_mti/dt)`` (about 0.0116 rad/s), again from the log itself.

Velocities. Bottom track where valid, water track where only that is valid, neither: the
sample is dropped; the remaining samples are linearly interpolated to the MTi times (10 Hz),
which carry the Control events.

Input checks (whatever built the logs: the loaders check the same limits, with file and
line): times finite and strictly increasing, no pause longer than ``LIMITS.max_gap``, valid
DVL velocities within ``LIMITS.max_speed`` and the gyro within ``LIMITS.max_rate``
(:mod:`linegraph.limits`), so the integration below cannot overflow. An MTi sample
without a yaw or a gyro z (NaN, which is also what the loggers' invalid flag becomes) is
dropped with one warning: the MTi has no other validity flag, and one missing 10-Hz sample
only lengthens one Control interval.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np

from linegraph.limits import (LIMITS, MAX_DURATION, MAX_INTERVAL, SIGMA_ANGLE_MAX, SIGMA_SPEED_MAX,
                              SIGMA_YAW_RATE_MAX, Range, check_choice, check_fields, positive, symmetric)
from linegraph.errors import DataError
from linegraph.geometry import wrap_angle
from linegraph.stream import Control, Heading


@dataclass(frozen=True)
class NavConfig:
    """Navigation parameters (every value and its reason is listed in docs/MARINA.md)."""

    #: DVL velocity noise per axis, m/s
    sigma_v: float = 0.38
    #: yaw-rate noise, rad/s
    sigma_omega: float = float(np.deg2rad(1.0))
    #: compass noise, rad
    sigma_heading: float = float(np.deg2rad(2.0))
    #: emit one Heading per this many MTi samples, or 0: one Heading at every keyframe (scan)
    #: time only -- the default, since the compass error is correlated over seconds, even after
    #: the calibration (docs/MARINA.md item 6), so 1-Hz samples
    #: fused as independent would overweight it
    heading_every: int = 0
    #: +1/-1, sign of DVL Y in the vehicle's y (left)
    dvl_y_sign: float = 1.0
    #: where the absolute heading comes from: "mti" (the MTi compass) or "dvl" (its own compass)
    heading_source: str = "mti"
    #: s, longest stretch without a valid DVL sample that is bridged by interpolation (longer
    #: gaps give zero velocity with a large covariance)
    max_velocity_gap: float = 5.0
    #: heading of the dead-reckoned track used for motion compensation ("gyro" or "compass")
    compensation_heading: str = "gyro"
    #: compass calibration against the gyro (:func:`compass_calibration`): harmonics of the
    #: deviation curve (0 = none), candidate lags (s), knot spacing of the gyro drift (s)
    deviation_harmonics: int = 1
    compass_lags: tuple[float, ...] = tuple(np.round(np.arange(0.0, 2.01, 0.1), 2))
    drift_knot: float = 300.0
    #: apply the calibration to the compass heading (False: raw compass, for comparison)
    calibrate_compass: bool = True
    #: refuse a log where the DVL gives no valid velocity for more than this fraction of the
    #: MTi time span (a truncated or corrupt DVL file; the real log has 0.04 %)
    max_invalid_fraction: float = 0.05

    def __post_init__(self) -> None:
        check_choice("nav", "heading_source", self.heading_source, ("mti", "dvl"))
        check_choice("nav", "compensation_heading", self.compensation_heading, ("gyro", "compass"))
        check_choice("nav", "dvl_y_sign", self.dvl_y_sign, (1.0, -1.0))
        check_fields(self, "nav", {
            "sigma_v": positive(SIGMA_SPEED_MAX, "m/s", "a noise above the fastest speed carries no information"),
            "sigma_omega": positive(SIGMA_YAW_RATE_MAX, "rad/s", "a noise above the fastest turn carries no information"),
            "sigma_heading": positive(SIGMA_ANGLE_MAX, "rad", "beyond half a turn a heading says nothing"),
            "heading_every": Range(0, 10 ** 9, "samples"),
            "max_velocity_gap": positive(MAX_INTERVAL, "s", "a gap of over an hour is a break in the log"),
            "deviation_harmonics": Range(0, 36, "", "a compass deviation curve has a few harmonics; 36 is every 10 deg"),
            "compass_lags": symmetric(MAX_INTERVAL, "s", "a lag between two clocks of one vehicle"),
            "drift_knot": positive(MAX_DURATION, "s", "a knot spacing within the run's time"),
            "max_invalid_fraction": Range(0.0, 1.0, "", "a fraction of the log"),
        })


@dataclass(frozen=True)
class NavSeries:
    """Navigation resampled on the MTi clock: ``t`` (n,), body ``v`` (n, 2) m/s, ``omega`` (n,)
    rad/s, ``psi`` (n,) heading in W (rad), ``v_ok`` (n,) False where a DVL gap was too long,
    and the calibration numbers found (``mti_offset``, ``gyro_bias``, ``n_bottom``, ``n_water``,
    ``n_dropped``)."""

    t: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    psi: np.ndarray
    v_ok: np.ndarray
    mti_offset: float
    gyro_bias: float
    n_bottom: int
    n_water: int
    n_dropped: int
    compass_lag: float = 0.0
    deviation: tuple = ()
    compass_residual: float = float("nan")


def circular_mean(a: np.ndarray) -> float:
    """Mean direction (rad) of angles ``a``."""
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        raise DataError("circular_mean: no finite angle")
    return float(np.arctan2(np.sin(a).mean(), np.cos(a).mean()))


def _check_clock(t: np.ndarray, what: str) -> None:
    """Times finite, strictly increasing, at least two, no pause above ``LIMITS.max_gap``."""
    if t.size < 2:
        raise DataError(f"{what}: fewer than two samples")
    if not np.isfinite(t).all():
        raise DataError(f"{what}: sample {int(np.argmin(np.isfinite(t)))} has no finite time")
    step = np.diff(t)
    if np.any(step <= 0):
        i = int(np.argmax(step <= 0))
        raise DataError(f"{what}: times must increase strictly (sample {i + 1} at {float(t[i + 1]):.3f} s "
                        f"follows {float(t[i]):.3f} s)")
    if np.any(step > LIMITS.max_gap):
        i = int(np.argmax(step > LIMITS.max_gap))
        raise DataError(f"{what}: {float(step[i]):.6g} s without a sample after {float(t[i]):.3f} s, longer "
                        f"than {LIMITS.max_gap:g} s (DataLimits.max_gap)")


def _refuse_beyond(values: np.ndarray, t: np.ndarray, what: str, limit: float, name: str) -> None:
    """Refuse any ``|value| > limit`` (or non-finite), naming the sample time and the limit."""
    bad = ~(np.abs(values) <= limit)
    if bad.ndim > 1:
        bad = bad.any(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        v = np.atleast_1d(values[i])
        worst = float(v[np.argmax(~(np.abs(v) <= limit))])
        raise DataError(f"{what} {worst:.6g} at {float(t[i]):.3f} s (sample {i}) beyond {limit:g} "
                        f"(DataLimits.{name}); {int(bad.sum())} such samples")


def dvl_body_velocity(dvl, dvl_y_sign: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Valid DVL velocities in V: bottom track, else water track, else dropped.

    Returns ``(t, v (m, 2), source)`` with ``source`` 1 bottom, 2 water.

    Raises:
        DataError: DVL times not finite and increasing, or a velocity marked valid that is
            not finite or beyond ``LIMITS.max_speed``.
    """
    _check_clock(np.asarray(dvl.time, dtype=np.float64), "DVL")
    bt = np.asarray(dvl.bottom_valid, bool)
    wt = np.asarray(dvl.water_valid, bool) & ~bt
    keep = bt | wt
    v3 = np.where(bt[:, None], dvl.bottom_velocity, dvl.water_velocity)[keep]
    tv = np.asarray(dvl.time)[keep]
    _refuse_beyond(v3[:, :2], tv, "DVL: velocity marked valid (m/s)", LIMITS.max_speed, "max_speed")
    v = np.column_stack([v3[:, 0], dvl_y_sign * v3[:, 1]])
    src = np.where(bt, 1, 2)[keep]
    return tv, v, src


@dataclass(frozen=True)
class MtiSamples:
    """The MTi samples the navigation uses: ``time`` (n,) s, ``yaw`` (n,) rad, ``gyro`` (n, 3) rad/s."""

    time: np.ndarray
    yaw: np.ndarray
    gyro: np.ndarray


def usable_mti(mti):
    """``mti`` itself when every sample has a yaw and a gyro z, else :class:`MtiSamples` of
    those that do (one warning with the count): the module docstring says why.

    Raises:
        DataError: times not finite and increasing, a gyro z beyond ``LIMITS.max_rate``.
    """
    t = np.asarray(mti.time, dtype=np.float64)
    ok = np.isfinite(np.asarray(mti.yaw, dtype=np.float64)) & np.isfinite(np.asarray(mti.gyro)[:, 2])
    if not ok.all():
        first = float(t[np.argmin(ok)])
        warnings.warn(f"MTi: {int((~ok).sum())} of {t.size} samples without a yaw or gyro z (NaN or the invalid "
                      f"flag) dropped, the first at {first:.3f} s", stacklevel=3)
        mti = MtiSamples(t[ok], np.asarray(mti.yaw)[ok], np.asarray(mti.gyro)[ok])
        t = mti.time
    _check_clock(t, "MTi")
    _refuse_beyond(np.asarray(mti.gyro)[:, 2], t, "MTi: gyro z (rad/s)", LIMITS.max_rate, "max_rate")
    return mti


def mti_offset(mti, dvl) -> float:
    """``c_mti = circmean(h_dvl - h_mti)`` at the DVL times (rad): MTi yaw + c = DVL compass."""
    h_mti = np.interp(dvl.time, mti.time, np.unwrap(mti.yaw))
    return circular_mean(np.asarray(dvl.heading) - h_mti)


def gyro_bias(mti) -> float:
    """``b = median(g_z - d h/dt)``, rad/s: the gyro z bias against the MTi's own yaw."""
    dh = np.gradient(np.unwrap(mti.yaw), mti.time)
    return float(np.median(mti.gyro[:, 2] - dh))


def _hat_basis(t: np.ndarray, knot: float) -> np.ndarray:
    """Piecewise-linear (hat) basis on knots every ``knot`` s over ``t`` (n, m)."""
    knots = np.arange(t[0], t[-1] + knot, knot)
    return np.maximum(0.0, 1.0 - np.abs(t[:, None] - knots[None, :]) / knot)


def _harmonics(psi: np.ndarray, n: int) -> np.ndarray:
    if n == 0:
        return np.zeros((psi.size, 0))
    return np.column_stack([f(k * psi) for k in range(1, n + 1) for f in (np.sin, np.cos)])


def compass_calibration(t: np.ndarray, psi_compass: np.ndarray, psi_gyro: np.ndarray, harmonics: int = 1,
                        lags=(0.0,), knot: float = 300.0) -> tuple[float, np.ndarray, float]:
    """Compass lag and deviation curve from the gyro alone (no DGPS).

    Model, with ``psi_c`` the compass heading in W (rad, unwrapped) and ``psi_g`` the
    integrated gyro (:func:`gyro_heading`)::

        psi_c(t + lag) - psi_g(t) = d(t) + sum_k a_k sin(k psi) + b_k cos(k psi) + noise

    ``d(t)`` (piecewise linear, knots every ``knot`` s) absorbs the integrated gyro bias
    error and the unknown start heading; the harmonics are the compass's heading-dependent
    deviation (hard/soft iron of the vehicle); ``lag`` (s) is the compass's delay against the
    gyro. Linear least squares for each candidate lag; the lag with the smallest residual wins.
    Returns ``(lag, coefficients (a_1, b_1, a_2, b_2, ...), residual RMS rad)``.
    """
    pc = np.unwrap(psi_compass)
    B = _hat_basis(t - t[0], knot)
    best = None
    for lag in lags:
        pl = np.interp(t + lag, t, pc)
        H = _harmonics(wrap_angle(pl), harmonics)
        A = np.hstack([B, H])
        c, *_ = np.linalg.lstsq(A, pl - psi_gyro, rcond=None)
        rms = float(np.sqrt(np.mean((pl - psi_gyro - A @ c) ** 2)))
        if best is None or rms < best[2]:
            best = (float(lag), c[B.shape[1]:], rms)
    return best


def apply_compass_calibration(t: np.ndarray, psi_compass: np.ndarray, lag: float, coef: np.ndarray) -> np.ndarray:
    """Corrected heading ``psi_c(t + lag) - deviation(psi_c(t + lag))`` in W, wrapped (rad)."""
    pl = np.interp(t + lag, t, np.unwrap(psi_compass))
    dev = _harmonics(wrap_angle(pl), len(coef) // 2) @ coef if len(coef) else 0.0
    return wrap_angle(pl - dev)


def navigation_series(dvl, mti, cfg: NavConfig = NavConfig()) -> NavSeries:
    """Resample DVL velocities onto the MTi clock and convert headings/rates to W and V.

    Raises:
        DataError: input outside the checks of the module docstring, fewer than two valid DVL
            samples, or too long without a valid DVL velocity (``cfg.max_invalid_fraction``).
    """
    mti = usable_mti(mti)
    t = np.asarray(mti.time, float)
    tv, v, src = dvl_body_velocity(dvl, cfg.dvl_y_sign)
    if tv.size < 2:
        raise DataError("DVL: fewer than two valid velocity samples")
    vi = np.column_stack([np.interp(t, tv, v[:, 0]), np.interp(t, tv, v[:, 1])])
    # a query is bridged only when valid samples lie within max_velocity_gap on both sides
    j = np.searchsorted(tv, t)
    prev_t = tv[np.clip(j - 1, 0, tv.size - 1)]
    next_t = tv[np.clip(j, 0, tv.size - 1)]
    v_ok = (next_t - prev_t <= cfg.max_velocity_gap) | (np.abs(next_t - t) < 1e-9)
    v_ok &= (t >= tv[0]) & (t <= tv[-1])
    vi[~v_ok] = 0.0
    bad = float(np.mean(~v_ok))
    if bad > cfg.max_invalid_fraction:
        raise DataError(
            f"DVL: no valid velocity for {100 * bad:.1f}% of the {t[-1] - t[0]:.0f} s navigation span "
            f"(valid DVL samples end {t[-1] - tv[-1]:.0f} s before the MTi's): "
            "the DVL log looks truncated or corrupt; refusing to dead-reckon through it "
            f"(NavConfig.max_invalid_fraction = {cfg.max_invalid_fraction})")
    off = mti_offset(mti, dvl)
    if cfg.heading_source == "mti":
        h = np.asarray(mti.yaw) + off
    elif cfg.heading_source == "dvl":
        hd = np.asarray(dvl.heading, float)
        ok = np.isfinite(hd)  # a flagged compass sample is skipped, not interpolated through
        if ok.sum() < 2:
            raise DataError("DVL: fewer than two samples with a heading (heading_source 'dvl')")
        h = np.interp(t, np.asarray(dvl.time)[ok], np.unwrap(hd[ok]))
    else:
        raise DataError(f"heading_source must be 'mti' or 'dvl', got {cfg.heading_source!r}")
    b = gyro_bias(mti)
    omega = -(np.asarray(mti.gyro[:, 2]) - b)
    n_drop = int(len(dvl.time) - tv.size)
    psi = wrap_angle(np.pi / 2 - h)
    nav = NavSeries(t, vi, omega, psi, v_ok, off, b, int((src == 1).sum()), int((src == 2).sum()), n_drop)
    if not cfg.calibrate_compass:
        return nav
    lag, coef, rms = compass_calibration(t, psi, gyro_heading(nav), cfg.deviation_harmonics, cfg.compass_lags,
                                         cfg.drift_knot)
    return replace(nav, psi=apply_compass_calibration(t, psi, lag, coef), compass_lag=lag,
                   deviation=tuple(float(x) for x in coef), compass_residual=rms)


def navigation_events(nav: NavSeries, cfg: NavConfig = NavConfig(), t_start: float = -np.inf,
                      t_end: float = np.inf, heading_times=None) -> list:
    """Control events (one per MTi interval) and Heading events (every ``heading_every``
    samples, or with ``heading_every = 0`` at ``heading_times``: the compass interpolated
    circularly to each keyframe time, so every backend gets the same one heading per keyframe
    at the keyframe's own time).

    Control ``k`` holds the velocities of sample ``k`` over ``[t_{k-1}, t_k]``; where the DVL
    gap is too long the velocity is 0 with a covariance of (1 m/s)^2 so the estimators know.
    """
    Q_ok = np.diag([cfg.sigma_v ** 2, cfg.sigma_v ** 2, cfg.sigma_omega ** 2])
    Q_bad = np.diag([1.0, 1.0, cfg.sigma_omega ** 2])
    events: list = []
    sel = np.flatnonzero((nav.t >= t_start) & (nav.t <= t_end))
    for n, k in enumerate(sel):
        if n > 0:
            dt = float(nav.t[k] - nav.t[sel[n - 1]])
            events.append(Control(float(nav.t[k]), dt, np.array([nav.v[k, 0], nav.v[k, 1], nav.omega[k]]),
                                  Q_ok if nav.v_ok[k] else Q_bad))
        if cfg.heading_every > 0 and n % cfg.heading_every == 0:
            events.append(Heading(float(nav.t[k]), float(nav.psi[k]), cfg.sigma_heading))
    if cfg.heading_every == 0 and heading_times is not None:
        ht = np.asarray(heading_times, float)
        ht = ht[(ht >= max(t_start, nav.t[0])) & (ht <= min(t_end, nav.t[-1]))]
        psi = np.arctan2(np.interp(ht, nav.t, np.sin(nav.psi)), np.interp(ht, nav.t, np.cos(nav.psi)))
        events.extend(Heading(float(a), float(b), cfg.sigma_heading) for a, b in zip(ht, psi))
        events.sort(key=lambda e: e.t)  # stable: at equal times the Control stays first
    return events


def gyro_heading(nav: NavSeries) -> np.ndarray:
    """Heading in W (rad, unwrapped) from the bias-corrected gyro alone, anchored at the first
    compass sample: ``psi_g(t_k) = psi(t_0) + sum_j (omega_{j-1} + omega_j)/2 (t_j - t_{j-1})``.

    Why: over one 13.8-s sonar turn the compass under-reports heading changes (a 13.8-s
    heading change of the MTi yaw is 0.943 of the gyro's, and the yaw lags the gyro by about
    0.8 s), while the sonar's own line angles agree with the gyro (scan-to-scan line
    innovations: correlation with the turn +0.40 with the compass, -0.03 with the gyro; see
    docs/MARINA.md). The gyro drifts over minutes, which does not matter for the relative
    poses within one turn.
    """
    inc = 0.5 * (nav.omega[1:] + nav.omega[:-1]) * np.diff(nav.t)
    return float(nav.psi[0]) + np.concatenate([[0.0], np.cumsum(inc)])


def dead_reckon(nav: NavSeries, x0: tuple[float, float] = (0.0, 0.0), heading: str = "compass") -> np.ndarray:
    """Dead reckoning: ``(n, 3)`` poses ``(x, y, psi)`` in W at ``nav.t``.

    ``p_k = p_{k-1} + R(psi_k) v_k (t_k - t_{k-1})`` with ``psi`` straight from the compass
    (``heading="compass"``) or from the integrated gyro (``"gyro"``, :func:`gyro_heading`).
    The reference for motion compensation and the mounting search is ``"gyro"``: only
    relative poses over one scan enter there, and those the gyro gets right.
    """
    if heading == "compass":
        psi = nav.psi
    elif heading == "gyro":
        psi = gyro_heading(nav)
    else:
        raise DataError(f"dead_reckon: heading must be 'compass' or 'gyro', got {heading!r}")
    dt = np.diff(nav.t, prepend=nav.t[0])
    c, s = np.cos(psi), np.sin(psi)
    with np.errstate(over="ignore", invalid="ignore"):  # refused below, in one line
        dx = (c * nav.v[:, 0] - s * nav.v[:, 1]) * dt
        dy = (s * nav.v[:, 0] + c * nav.v[:, 1]) * dt
        poses = np.column_stack([x0[0] + np.cumsum(dx), x0[1] + np.cumsum(dy), wrap_angle(psi)])
    bad = ~np.isfinite(poses).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise DataError(f"dead_reckon: the track is not finite from sample {i} ({float(nav.t[i]):.3f} s): "
                        "velocities, heading or times out of range")
    return poses
