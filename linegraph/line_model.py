"""The line observation model (docs/METHOD.md §2): the one copy of its equations.

A map line ``m = (rho_m, theta_m)`` (frame W) seen from pose ``(x, y, psi)`` is predicted in
the vehicle frame as (:func:`predict`, :func:`to_vehicle`)::

    rho_p   = rho_m - x cos(theta_m) - y sin(theta_m)
    theta_p = theta_m - psi

and a vehicle-frame line ``z = (rho_z, theta_z)`` is placed in W by its inverse ``g(z)``
(:func:`to_world`)::

    g(z) = (rho_z + x cos(theta_z + psi) + y sin(theta_z + psi),  theta_z + psi)

**Four configurations.** The sonar reports lines in canonical form (``rho_z >= 0``). A line
*cuts* the segment from the map origin to the vehicle when its signed offsets of vehicle and
origin differ in sign (:func:`cuts_origin_vehicle`; the origin's offset of a vehicle-frame
line is the ``rho`` of ``g(z)``); that test, applied to the measured and the predicted line,
gives the four configurations of the thesis (:func:`configuration`). Which of the two forms
of the prediction to compare with is exactly the one whose normal agrees with the measured
normal to within 90 degrees, so the residual compares against that form: it equals the
four-case rule wherever the cases are well defined, and it stays continuous where they are
not (a line through the vehicle or the origin), which the case split is not.

**Residual** ``e = h(pose, m) - z`` (:func:`residual`, :func:`linearise`) with ``h`` the
chosen form of the prediction::

    dtheta = wrap(theta_p - theta_z),   s = -1 if |dtheta| > pi/2 else +1
    e = (s rho_p - rho_z,  wrap(theta_p + (s < 0) pi - theta_z))

``model="single"`` is the naive model that never flips (``s = +1`` always): kept only to
show why a line filter without the configuration logic diverges.

**Jacobians** (first rows multiplied by ``s``). W.r.t. the landmark ``(rho_m, theta_m)``::

    d rho_p   / d(rho_m, theta_m) = (1, x sin theta_m - y cos theta_m)
    d theta_p / d(rho_m, theta_m) = (0, 1)

w.r.t. the pose, in one of two conventions (``pose_coords``):

* ``"local"`` -- GTSAM ``Pose2`` local coordinates, a body-frame right perturbation
  ``pose * Exp([vx, vy, w])`` (the factor graphs)::

      d rho_p / d(vx, vy, w) = (-cos theta_p, -sin theta_p, 0),   d theta_p / d(...) = (0, 0, -1)

* ``"world"`` -- the filters' state ``(x, y, psi)`` directly::

      d rho_p / d(x, y, psi) = (-cos theta_m, -sin theta_m, 0),   d theta_p / d(...) = (0, 0, -1)

``g(z)``'s Jacobians w.r.t. ``(x, y, psi)`` and ``(rho_z, theta_z)``, with
``a = theta_z + psi`` and ``r_a = -x sin a + y cos a``::

    G_x = [[cos a, sin a, r_a], [0, 0, 1]],   G_z = [[1, r_a], [0, 1]]

Canonicalising a result (``rho < 0`` -> ``(-rho, theta + pi)``) negates the first row of its
Jacobians (the angle row is unaffected by the ``+pi``).

**Shapes.** Everything broadcasts: poses ``(..., 3)``, lines ``(..., 2)``; results have the
broadcast leading shape, e.g. ``e (..., 2)``, ``H_pose (..., 2, 3)``, ``H_landmark (..., 2, 2)``.
With single inputs (``(3,)`` and ``(2,)``) they are ``(2,)``, ``(2, 3)`` and ``(2, 2)``. The
single case is the hot path (a GTSAM factor calls :func:`linearise` from Python at every
linearisation), so the equations run on Python floats there and the results are packed
without broadcasting machinery (:func:`_pack`); it costs about what the scalar-only code it
replaced did (~5-7 us a call).
"""

from __future__ import annotations

import math

import numpy as np

from linegraph.errors import ConfigError, DataError
from linegraph.geometry import canonical_line, wrap_angle
from linegraph.limits import MAX_ANGLE, MAX_COORDINATE

HALF_PI = 0.5 * np.pi
MODELS = ("full", "single")
POSE_COORDS = ("local", "world")


# -- plumbing: unpack the inputs, select, pack the results ----------------------------------

def _columns(a, n: int, what: str) -> tuple:
    """The ``n`` components of ``a`` (..., n): Python floats for one row (cheap arithmetic),
    arrays of the leading shape otherwise."""
    if type(a) is tuple and len(a) == n and all(type(v) is float for v in a):
        return a  # already the one-row form (the GTSAM callbacks pass these): no array round trip
    try:
        a = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"line model: {what} must be numeric, got {type(a).__name__}") from None
    if a.shape[-1:] != (n,):
        raise DataError(f"line model: {what} must have {n} components in its last axis, got shape {a.shape}")
    if a.ndim == 1:
        return tuple(a.tolist())
    return tuple(a[..., k] for k in range(n))


def _flip(cond):
    """``(sign, angle shift)`` of a change of form: ``(-1, pi)`` where ``cond``, ``(+1, 0)``
    elsewhere (kept out of numpy for one case: ``np.bool_`` arithmetic costs ~0.7 us)."""
    if isinstance(cond, np.ndarray):
        return 1.0 - 2.0 * cond, np.pi * cond
    return (-1.0, np.pi) if cond else (1.0, 0.0)


def _turned_where(flip, angle):
    """``wrap(angle + pi)`` where ``flip``, ``angle`` unchanged elsewhere (a scalar is only
    re-wrapped when it flips: a 0-d ``np.where`` and a needless wrap cost ~2 us)."""
    if isinstance(flip, np.ndarray):
        return np.where(flip, wrap_angle(angle + np.pi), angle)
    return wrap_angle(angle + np.pi) if flip else angle


def _pack(shape: tuple, rows: list) -> np.ndarray:
    """Array ``shape + (len(rows), len(rows[0]))`` (or ``shape + (len(rows),)`` for a flat
    list) from entries that broadcast to ``shape``."""
    if shape == ():
        return np.array(rows, dtype=float)
    flat = not isinstance(rows[0], list)
    out = np.empty(shape + ((len(rows),) if flat else (len(rows), len(rows[0]))))
    for i, row in enumerate(rows):
        if flat:
            out[..., i] = row
            continue
        for j, v in enumerate(row):
            out[..., i, j] = v
    return out


def _shape(a, b) -> tuple:
    """Broadcast shape of two results (``.shape`` first: ``np.shape`` costs ~1 us)."""
    sa, sb = getattr(a, "shape", ()), getattr(b, "shape", ())
    return sa if sa == sb else np.broadcast_shapes(sa, sb)


def _check(name: str, value: str, allowed: tuple) -> None:
    if value not in allowed:
        raise ConfigError(f"{name} must be one of {allowed}, not {value!r}")


def _valid(rho, theta) -> bool:
    """Whether a result ``(rho, theta)`` is finite with ``|rho| <= MAX_COORDINATE``. Checked on
    the result, not the inputs: a non-finite input always reaches it (NaN and inf propagate
    through every equation above, and ``wrap`` of an infinite angle is NaN), and for one case
    it costs two comparisons instead of seven (the GTSAM callbacks' hot path)."""
    if isinstance(rho, float) and isinstance(theta, float):
        return abs(rho) <= MAX_COORDINATE and abs(theta) <= MAX_ANGLE  # False for NaN
    return bool(np.all(np.abs(rho) <= MAX_COORDINATE) and np.all(np.abs(theta) <= MAX_ANGLE))


def _refuse(fn: str, **inputs) -> None:
    """Raise the one-line :class:`DataError` of an invalid result of ``fn``, naming the input."""
    for name, a in inputs.items():
        a = np.asarray(a, dtype=float)
        bad = a.size - int(np.count_nonzero(np.isfinite(a)))
        if bad:
            raise DataError(f"line model {fn}: {name} has {bad} non-finite value(s) of {a.size}")
    big = max(float(np.abs(np.asarray(a, dtype=float)).max(initial=0.0)) for a in inputs.values())
    raise DataError(f"line model {fn}: the result is beyond {MAX_COORDINATE:g} m (absurd inputs, values up to "
                    f"{big:.3g}; linegraph.limits.MAX_COORDINATE)")


# -- the equations ----------------------------------------------------------------------------

def _prediction(pose, landmark):
    """``(x, y, cos theta_m, sin theta_m, rho_p, theta_p)``, ``theta_p`` not wrapped."""
    x, y, psi = _columns(pose, 3, "pose")
    rho_m, theta_m = _columns(landmark, 2, "landmark")
    c, s = np.cos(theta_m), np.sin(theta_m)
    return x, y, c, s, rho_m - x * c - y * s, theta_m - psi


def _jacobian_rows(x, y, c, s, theta_p, sign, pose_coords: str) -> tuple[list, list]:
    """The rows of ``H_pose`` (``pose_coords``) and ``H_landmark`` of ``(sign rho_p, theta_p)``."""
    _check("pose_coords", pose_coords, POSE_COORDS)
    if pose_coords == "local":
        ca, sa = np.cos(theta_p), np.sin(theta_p)
    else:
        ca, sa = c, s
    return [[-sign * ca, -sign * sa, 0.0], [0.0, 0.0, -1.0]], [[sign, sign * (x * s - y * c)], [0.0, 1.0]]


def _jacobians(shape, x, y, c, s, theta_p, sign, pose_coords: str):
    """``H_pose`` and ``H_landmark`` (:func:`_jacobian_rows`) as arrays of the leading ``shape``."""
    rows_pose, rows_landmark = _jacobian_rows(x, y, c, s, theta_p, sign, pose_coords)
    return _pack(shape, rows_pose), _pack(shape, rows_landmark)


def _residual(pose, landmark, measured, model: str):
    """``(e_rho, e_theta, sign, (x, y, c, s, theta_p))`` of the module docstring."""
    _check("model", model, MODELS)
    x, y, c, s, rho_p, theta_p = _prediction(pose, landmark)
    rho_z, theta_z = _columns(measured, 2, "measured")
    dtheta = wrap_angle(theta_p - theta_z)
    sign = 1.0
    if model == "full":
        # the other form of the prediction faces the measured normal
        flip = abs(dtheta) > HALF_PI
        sign, _ = _flip(flip)
        dtheta = _turned_where(flip, dtheta)
    e_rho = sign * rho_p - rho_z
    if not _valid(e_rho, dtheta):
        _refuse("residual", pose=pose, landmark=landmark, measured=measured)
    return e_rho, dtheta, sign, (x, y, c, s, theta_p)


def residual(pose, landmark, measured, model: str = "full") -> np.ndarray:
    """``e = h(pose, m) - z`` (..., 2) of a measured line against a map line (module docstring).

    ``landmark`` in W in either form; ``measured`` in the vehicle frame (canonical, though
    the other form works too); ``model`` ``"full"`` (four configurations) or ``"single"``.
    """
    e_rho, e_theta, _, _ = _residual(pose, landmark, measured, model)
    return _pack(_shape(e_rho, e_theta), [e_rho, e_theta])


def linearise(pose, landmark, measured, pose_coords: str = "local", model: str = "full"):
    """``(e, H_pose, H_landmark)``: :func:`residual` and its analytic Jacobians.

    ``pose_coords``: ``"local"`` (GTSAM ``Pose2`` body-frame right perturbation) or
    ``"world"`` (d/d(x, y, psi)). Shapes (2,), (2, 3), (2, 2) for one case, with the
    broadcast leading shape otherwise.
    """
    e, rows_pose, rows_landmark = linearise_rows(pose, landmark, measured, pose_coords, model)
    shape = _shape(*e)
    return _pack(shape, e), _pack(shape, rows_pose), _pack(shape, rows_landmark)


def linearise_rows(pose, landmark, measured, pose_coords: str = "local", model: str = "full"):
    """:func:`linearise` unpacked: ``([e_rho, e_theta], H_pose rows, H_landmark rows)`` as
    Python lists (of floats for one case): for a caller that stacks many cases into one array
    at once (a keyframe's line factor), instead of packing three small arrays per case."""
    e_rho, e_theta, sign, (x, y, c, s, theta_p) = _residual(pose, landmark, measured, model)
    rows_pose, rows_landmark = _jacobian_rows(x, y, c, s, theta_p, sign, pose_coords)
    return [e_rho, e_theta], rows_pose, rows_landmark


def to_vehicle(pose, m, canonical: bool = True, pose_coords: str = "world"):
    """A W line ``m`` seen from ``pose``: ``(z, H_pose, H_line)``.

    ``z = (rho_p, wrap(theta_p))``, in canonical form when ``canonical``; Jacobians w.r.t.
    the pose (``pose_coords``, default the world ``(x, y, psi)``) and ``(rho_m, theta_m)``.
    """
    x, y, c, s, rho_p, theta_p = _prediction(pose, m)
    rho, theta, sign = rho_p, theta_p, 1.0
    if canonical:
        sign, shift = _flip(rho_p < 0)
        rho, theta = sign * rho_p, theta_p + shift            # + 0.0 is exact
    theta = wrap_angle(theta)
    if not _valid(rho, theta):
        _refuse("to_vehicle", pose=pose, line=m)
    shape = _shape(rho, theta)
    H_pose, H_line = _jacobians(shape, x, y, c, s, theta_p, sign, pose_coords)
    return _pack(shape, [rho, theta]), H_pose, H_line


def predict(pose, m) -> np.ndarray:
    """The map line ``m`` seen from ``pose``, not canonicalised: ``(rho_p, wrap(theta_p))``."""
    return to_vehicle(pose, m, canonical=False)[0]


def expected(pose, m) -> np.ndarray:
    """Canonical vehicle-frame line a perfect sensor at ``pose`` would report for ``m``."""
    return to_vehicle(pose, m, canonical=True)[0]


def to_world(pose, z, canonical: bool = True):
    """``g(z)``: a vehicle-frame line ``z`` seen from ``pose``, in W: ``(m, G_x, G_z)``.

    In canonical form when ``canonical`` (leave it off where ``g`` must be continuous in its
    inputs, e.g. sigma points); ``G_x`` w.r.t. the world ``(x, y, psi)``, ``G_z`` w.r.t.
    ``(rho_z, theta_z)`` (module docstring).
    """
    x, y, psi = _columns(pose, 3, "pose")
    rho_z, theta_z = _columns(z, 2, "line")
    a = theta_z + psi
    ca, sa = np.cos(a), np.sin(a)
    rho = rho_z + x * ca + y * sa
    drho_da = -x * sa + y * ca
    theta, sign = a, 1.0
    if canonical:
        sign, shift = _flip(rho < 0)
        rho, theta = sign * rho, a + shift                    # + 0.0 is exact
    theta = wrap_angle(theta)
    if not _valid(rho, theta):
        _refuse("to_world", pose=pose, line=z)
    shape = _shape(rho, theta)
    G_x = _pack(shape, [[sign * ca, sign * sa, sign * drho_da], [0.0, 0.0, 1.0]])
    G_z = _pack(shape, [[sign, sign * drho_da], [0.0, 1.0]])
    return _pack(shape, [rho, theta]), G_x, G_z


def _scalar(a):
    """A 0-d result as a Python scalar (the single-case return type), arrays unchanged."""
    return a.item() if np.ndim(a) == 0 else a


def cuts_origin_vehicle(pose, line_vehicle):
    """Whether a vehicle-frame line separates the vehicle from the map origin (bool, or a
    bool array).

    Vehicle side: ``rho``; origin side: the ``rho`` of ``g(z)``,
    ``rho + x cos(theta + psi) + y sin(theta + psi)`` (the source prints ``theta - psi``;
    with ``theta`` in the vehicle frame it must be ``+``).
    """
    origin_side = to_world(pose, line_vehicle, canonical=False)[0][..., 0]
    rho = np.asarray(line_vehicle, dtype=float)[..., 0]
    return _scalar(np.sign(rho) * np.sign(origin_side) < 0)


def configuration(pose, landmark, measured):
    """The thesis's configuration (1-4) of a measurement against a map line (int, or an int
    array).

    1: neither cuts the origin-vehicle segment; 2: only the map line does; 3: only the
    measured line does; 4: both. ``landmark`` is taken in canonical form (``rho_m >= 0``).
    """
    landmark = np.asarray(landmark, dtype=float)
    rho_m, theta_m = canonical_line(landmark[..., 0], landmark[..., 1])
    map_cuts = predict(pose, np.stack([rho_m, theta_m], axis=-1))[..., 0] < 0
    meas_cuts = cuts_origin_vehicle(pose, measured)
    return _scalar(1 + np.asarray(map_cuts, dtype=int) + 2 * np.asarray(meas_cuts, dtype=int))


def from_anchor(anchor, line_a) -> tuple[tuple[float, float], tuple[float, float]]:
    """A line kept relative to an anchor point ``a`` of W, back in W (one case, scalar maths).

    A factor graph keeps each landmark in the frame of W translated to a point near where it
    was first seen: ``l = (rho_a, theta)``, ``rho_a = rho - a_x cos theta - a_y sin theta``
    (:func:`to_anchor`). Its W line and the Jacobian ``J = dm/dl`` are ``g(l)`` of the pose
    ``(a_x, a_y, 0)``, not canonicalised (so the map is continuous)::

        m = (rho_a + a_x cos theta + a_y sin theta, theta),   J = [[1, -a_x sin theta + a_y cos theta], [0, 1]]

    Why: in W coordinates a wall ``d`` metres from the origin has ``drho/dtheta ~ d`` between its
    two coordinates, so the landmark's information matrix has a condition number ~``d^2`` and
    the relinearisation threshold meets ``d`` times larger steps in rho; kilometres out, the
    elimination loses every digit (GTSAM's "indeterminant linear system") and relinearises
    hundreds of variables a step. Near the anchor both stay as at the origin.

    Returns ``((rho, theta), (J01,))`` as Python floats: ``J`` is the identity but for ``J01``.
    """
    ax, ay = anchor
    rho_a, theta = float(line_a[0]), float(line_a[1])
    c, s = math.cos(theta), math.sin(theta)
    return (rho_a + ax * c + ay * s, theta), (-ax * s + ay * c,)


def to_anchor(anchor, line) -> np.ndarray:
    """The inverse of :func:`from_anchor`: a W line relative to the anchor ``a``,
    ``(rho - a_x cos theta - a_y sin theta, theta)``."""
    rho, theta = float(line[0]), float(line[1])
    return np.array([rho - anchor[0] * math.cos(theta) - anchor[1] * math.sin(theta), theta])


def anchored_covariance(anchor, line_a, cov_a: np.ndarray) -> np.ndarray:
    """The W covariance ``J P J^T`` of an anchored line with covariance ``P`` (:func:`from_anchor`)."""
    _, (j01,) = from_anchor(anchor, line_a)
    J = np.array([[1.0, j01], [0.0, 1.0]])
    return J @ np.asarray(cov_a, dtype=float) @ J.T
