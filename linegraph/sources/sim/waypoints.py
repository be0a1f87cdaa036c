"""Control legs that fly a vehicle through waypoints (used once to write the scenario files)."""

from __future__ import annotations

import numpy as np

from linegraph.errors import ConfigError
from linegraph.factors.odometry import motion_model
from linegraph.geometry import wrap_angle


def legs_from_waypoints(start, waypoints, v: float, dt: float, turn_rate: float = np.deg2rad(15.0),
                        turn_radius: float = 0.0) -> list[dict]:
    """Control legs ``{"duration", "v", "omega"}`` that fly ``start`` through ``waypoints``.

    Used once to write the scenario files (which then keep the legs as data). Each waypoint is
    ``[x, y]`` (go there) or ``{"loop": r}`` (a full circle of radius ``r``, ``r > 0`` turning
    left). With ``turn_radius = 0`` the vehicle turns in place at ``turn_rate`` (an ROV in a
    tank), otherwise on an arc of that radius at speed ``v`` while the target's bearing exceeds
    half a step (a simple pure-pursuit, integrated exactly so no error accumulates). Every
    duration is a whole number of ``dt``.
    """
    pose = np.array(start, dtype=float)
    steps: list[tuple[float, float]] = []

    def fly(vv: float, om: float, n: int) -> None:
        nonlocal pose
        for _ in range(n):
            pose = motion_model(pose, (vv, 0.0, om), dt)[0]
            steps.append((vv, om))

    for wp in waypoints:
        if isinstance(wp, dict):
            r = float(wp["loop"])
            n = int(round(2 * np.pi * abs(r) / v / dt))
            om = 2 * np.pi / (n * dt) * np.sign(r)
            fly(abs(om * r), om, n)
            continue
        target = np.asarray(wp, dtype=float)
        if turn_radius <= 0:
            d = float(wrap_angle(np.arctan2(*(target - pose[:2])[::-1]) - pose[2]))
            n = int(round(abs(d) / turn_rate / dt))
            if n:
                fly(0.0, d / (n * dt), n)
        else:
            om_max = v / turn_radius
            n_max = int(np.ceil(2 * np.pi / (om_max * dt)))
            for i in range(n_max + 1):
                d = float(wrap_angle(np.arctan2(*(target - pose[:2])[::-1]) - pose[2]))
                if abs(d) <= 0.5 * om_max * dt:
                    break
                if i == n_max:
                    # a target inside the turning circle is never faced: the arc would circle forever
                    raise ConfigError(f"waypoint {wp} is unreachable from {np.round(pose, 2).tolist()} "
                                      f"with turn radius {turn_radius} m")
                fly(v, np.sign(d) * om_max, 1)
        # straight: aim exactly (residual heading error below half a turn step), then go
        dist = float(np.hypot(*(target - pose[:2])))
        d = float(wrap_angle(np.arctan2(*(target - pose[:2])[::-1]) - pose[2]))
        n = int(round(dist / v / dt))
        if n:
            fly(dist / (n * dt), d / (n * dt), n)
    legs: list[dict] = []
    for vv, om in steps:
        if legs and abs(legs[-1]["v"] - vv) < 1e-12 and abs(legs[-1]["omega"] - om) < 1e-12:
            legs[-1]["n"] += 1
        else:
            legs.append({"v": vv, "omega": om, "n": 1})
    return [{"duration": round(l["n"] * dt, 6), "v": round(l["v"], 9), "omega": round(l["omega"], 9)} for l in legs]
