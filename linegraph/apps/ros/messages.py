"""What the node publishes, as rosbags messages of a given type store (ROS 1 or ROS 2).

The builders know no middleware: an adapter turns their messages into its own by their wire
bytes (``store.serialize_ros1`` into a rospy class's ``deserialize``, or ``serialize_cdr``
into ``rclpy.serialization.deserialize_message``). :func:`make` fills every field not given
with its zero, so one builder serves ROS 1's types (``Header.seq``) and ROS 2's (a
``Marker``'s texture fields) alike.

Poses are 2D: the covariance of ``(x, y, yaw)`` goes to the REP-103 indices of the 6x6
row-major ``(x, y, z, roll, pitch, yaw)`` matrix, x, y -> 0, 1 and yaw -> 5; z, roll and pitch
are not estimated and their rows stay 0.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from linegraph.estimation.backends.base import PoseBelief
from linegraph.stream import Estimate

#: the map frame every output is in (the vehicle's first pose, heading its first compass yaw)
FRAME = "map"
#: where x, y, yaw sit in a ROS 6x6 pose covariance (x, y, z, roll, pitch, yaw)
COV_INDEX = (0, 1, 5)
#: the markers' namespace (rviz lists markers by it)
WALLS_NS = "walls"
#: wall line width in rviz, m: visible from a harbour's width away, thinner than a pier
WALL_WIDTH = 0.15

_BASE_ZERO = {"string": "", "bool": False, "float32": 0.0, "float64": 0.0}
_NUMPY = {"float32": np.float32, "float64": np.float64, "uint8": np.uint8, "int8": np.int8, "int16": np.int16,
          "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64}


def make(store, typename: str, **values: Any):
    """A ``typename`` message of ``store``: ``values`` where given (a dict for a nested message),
    every other field its zero (0, "", False, an empty sequence, a zero array)."""
    _, fields = store.fielddefs[typename]
    cls = store.types[typename]
    kw = {}
    for name, (kind, spec) in fields:
        if name in values:
            v = values[name]
            kw[name] = make(store, spec, **v) if isinstance(v, dict) and kind.name == "NAME" else v
        else:
            kw[name] = _zero(store, kind.name, spec)
    return cls(**kw)


def _zero(store, kind: str, spec):
    if kind == "NAME":
        return make(store, spec)
    if kind == "BASE":
        return _BASE_ZERO.get(spec[0], 0)
    if kind == "SEQUENCE":
        (sub, inner), _ = spec
        return np.zeros(0, dtype=_NUMPY[inner[0]]) if sub.name == "BASE" and inner[0] in _NUMPY else []
    (sub, inner), n = spec  # ARRAY
    if sub.name == "BASE" and inner[0] in _NUMPY:
        return np.zeros(n, dtype=_NUMPY[inner[0]])
    return [_zero(store, sub.name, inner) for _ in range(n)]


def stamp(t: float) -> dict:
    """A builtin_interfaces Time from seconds (both stores spell it sec / nanosec)."""
    sec = math.floor(t)
    nsec = min(int(round((t - sec) * 1e9)), 999_999_999)
    return {"sec": sec, "nanosec": nsec}


def header(t: float, frame: str = FRAME) -> dict:
    return {"stamp": stamp(t), "frame_id": frame}


def _pose(x: float, y: float, yaw: float) -> dict:
    """A geometry_msgs Pose in the plane: heading ``yaw`` about z."""
    return {"position": {"x": float(x), "y": float(y), "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}}


def pose_covariance(cov3: np.ndarray) -> np.ndarray:
    """The 6x6 row-major ROS covariance (36,) of a 3x3 ``(x, y, yaw)`` one (module docstring)."""
    cov6 = np.zeros((6, 6))
    cov6[np.ix_(COV_INDEX, COV_INDEX)] = np.asarray(cov3, dtype=float)
    return cov6.ravel()


def pose_message(store, t: float, belief: PoseBelief):
    """``geometry_msgs/PoseWithCovarianceStamped`` of the keyframe at ``t``."""
    x, y, yaw = (float(v) for v in belief.pose)
    return make(store, "geometry_msgs/msg/PoseWithCovarianceStamped", header=header(t),
                pose={"pose": _pose(x, y, yaw), "covariance": pose_covariance(belief.cov)})


def ptu_command_message(store, cmd):
    """``sensor_msgs/JointState`` of a :class:`~linegraph.attention.director.PtuCommand`:
    stamped with the command's time, ``name = [joint]``, ``position = [target pan]`` (rad),
    ``velocity = [rate]`` (rad/s, the speed to move at), no effort."""
    return make(store, "sensor_msgs/msg/JointState", header=header(cmd.t), name=[cmd.joint],
                position=np.array([cmd.pan], dtype=float), velocity=np.array([cmd.rate], dtype=float),
                effort=np.zeros(0))


def path_message(store, est: Estimate):
    """``nav_msgs/Path`` of every keyframe pose of ``est``, stamped with the latest keyframe."""
    poses = [make(store, "geometry_msgs/msg/PoseStamped", header=header(float(t)), pose=_pose(*p))
             for t, p in zip(est.times, est.poses)]
    t = float(est.times[-1]) if len(est.times) else 0.0
    return make(store, "nav_msgs/msg/Path", header=header(t), poses=poses)


class WallMarkers:
    """One ``LINE_LIST`` marker per landmark (ns :data:`WALLS_NS`, id the landmark's id, so a
    wall keeps its marker as it moves), and a ``DELETE`` for each landmark that left the map
    (merged into another) since the last array."""

    def __init__(self, store) -> None:
        self.store = store
        self.shown: set[int] = set()

    def message(self, est: Estimate, t: float):
        """The ``visualization_msgs/MarkerArray`` of ``est``'s landmarks at stamp ``t``."""
        markers = [self._line(lm.id, lm.endpoints, t) for lm in est.landmarks]
        ids = {lm.id for lm in est.landmarks}
        markers += [self._marker(i, t, "DELETE") for i in sorted(self.shown - ids)]
        self.shown = ids
        return make(self.store, "visualization_msgs/msg/MarkerArray", markers=markers)

    def _marker(self, ident: int, t: float, action: str, **values):
        cls = self.store.types["visualization_msgs/msg/Marker"]
        return make(self.store, "visualization_msgs/msg/Marker", header=header(t), ns=WALLS_NS, id=int(ident),
                    type=cls.LINE_LIST, action=getattr(cls, action), **values)

    def _line(self, ident: int, endpoints: np.ndarray, t: float):
        pts = [{"x": float(p[0]), "y": float(p[1]), "z": 0.0} for p in np.asarray(endpoints)]
        return self._marker(ident, t, "ADD", pose={"orientation": {"w": 1.0}},
                            scale={"x": WALL_WIDTH}, color={"r": 0.1, "g": 0.6, "b": 1.0, "a": 1.0},
                            points=[make(self.store, "geometry_msgs/msg/Point", **p) for p in pts])


def diagnostics_message(store, t: float, values: dict[str, Any], level: int = 0, message: str = "ok",
                        name: str = "linegraph", hardware_id: str = ""):
    """``diagnostic_msgs/DiagnosticArray`` with one status of ``values`` (as key / value strings)."""
    kv = [make(store, "diagnostic_msgs/msg/KeyValue", key=k, value=_text(v)) for k, v in values.items()]
    status = make(store, "diagnostic_msgs/msg/DiagnosticStatus", level=level, name=name, message=message, hardware_id=hardware_id, values=kv)
    return make(store, "diagnostic_msgs/msg/DiagnosticArray", header=header(t, ""), status=[status])


def _text(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return str(v)

