"""The world of a closed attention loop: the true motion, the odometry the vehicle measures,
the pan-tilt unit's motion, and the sonar sampled at the pan the unit has *reached*.

:class:`ActiveWorld` is an event source for :func:`linegraph.apps.pipeline.run`. Its events are made
lazily, so a hook that commands the PTU after a keyframe (:mod:`.attention_hook`) decides where
the next frame looks. Per control step ``k`` (period ``dt``)::

    truth  x_k = f(x_{k-1}, u_k)                 (exact arc, docs/METHOD.md §1)
    PTU    follows its pan schedule (P3's sweep runs on its own clock), then steps dt
    odometry u_k + noise_k, averaged over each odometry period into one Control
    at each sonar time: sample the sonar at the reached pan, emit the LineScan

**Same noise for every configuration.** All randomness comes from generators seeded by the
draw number only, never by the policy: the odometry errors of :func:`odometry_draws`, and the
lines of sonar frame ``j`` from ``default_rng([seed, 1, j])`` (frame ``j``'s noise does not
depend on how many lines earlier frames saw, which the policy does change).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable, Iterator, Optional

import numpy as np

from linegraph.attention.ptu import PanTiltUnit
from linegraph.errors import ConfigError
from linegraph.apps.experiments.active_scenario import ActiveScenario, odometry_draws
from linegraph.factors.odometry import motion_model
from linegraph.frontend.sensors import MB2250
from linegraph.frontend.simulate import simulate_image
from linegraph.geometry import compose, inverse_transform_points, wrap_angle
from linegraph.sources.sim.line_sensor import observe_lines
from linegraph.sources.sim.multibeam import image_to_observations
from linegraph.sources.sim.scenario import true_controls
from linegraph.stream import Control, Event, LineScan


def multibeam_model(asc: ActiveScenario):
    """The imaging sonar of a ``"multibeam"`` loop: the MB2250 (beam profile, 0.18-deg beams,
    1-cm bins) cut to the scenario's field of view and range (the tank's 77 deg and 4 m)."""
    s = asc.base.sensor
    fov_deg = float(np.rad2deg(s.fov))
    return replace(MB2250, name=f"MB2250 {fov_deg:.0f} deg {s.max_range:g} m", fov_h_deg=fov_deg,
                   max_range=float(s.max_range), n_beams=int(round(fov_deg / MB2250.beam_spacing_deg)) + 1)


def sonar_sampler(asc: ActiveScenario):
    """``f(pose, pan, rng) -> (observations, wall ids)``: one sonar frame at vehicle ``pose`` (W)
    with the head at ``pan``.

    ``"lines"``: :func:`~linegraph.sources.sim.line_sensor.observe_lines` (visible wall parts as lines
    with noise ``R``). ``"multibeam"``: a simulated MB2250 image (incidence-dependent returns:
    walls steeper than ~64 deg give nothing; background noise, speckle, dropouts, ghosts) through
    the frontend (first-peak points, split and merge on category c, constant covariance), so
    where the head looks decides how many lines come back and how good they are. The wall id
    of an extracted line is the wall most of the beams within its extent hit (``-1``: none).
    """
    sc = asc.base
    walls = sc.map.segments
    if asc.sonar == "lines":
        return lambda pose, pan, rng: observe_lines(pose, walls, sc.sensor, rng, pan=pan)
    model = multibeam_model(asc)

    def sample(pose, pan, rng):
        mount = (sc.sensor.mount[0], sc.sensor.mount[1], sc.sensor.mount[2] + pan)
        image = simulate_image(walls, compose(pose, mount), model, rng)
        obs = image_to_observations(image, mount, min_length=sc.sensor.min_length)
        return obs, [_wall_of(o, mount, image) for o in obs]

    return sample


def _wall_of(obs, mount, image) -> int:
    """The map wall behind an extracted line (evaluation only): the most common hit segment of
    the beams whose bearing lies within the line's extent."""
    ends = inverse_transform_points(mount, obs.segment.endpoints())
    # bearings relative to the extent's middle direction, so an extent across the head's
    # +-pi (a 360-deg sonar looking back) is not read as its complement
    mid = np.arctan2(*ends.sum(axis=0)[::-1])
    half = np.max(np.abs(wrap_angle(np.arctan2(ends[:, 1], ends[:, 0]) - mid)))
    sel = (np.abs(wrap_angle(image.bearings - mid)) <= half) & (image.hit_segment >= 0)
    hits = image.hit_segment[sel]
    return int(np.bincount(hits).argmax()) if hits.size else -1


class ActiveWorld:
    """Event source of one closed-loop run (module docstring).

    ``sensing=False`` keeps the sonar off (the dead-reckoning configuration: empty frames at
    pan 0). ``pan_schedule(t)`` (optional) commands the PTU at every control step (a sweep).
    ``odometry_period``: one Control per period, the mean of its ``n`` samples with covariance
    ``Q / n`` (the samples' noise is independent). Records per sonar frame: ``times``,
    ``true_poses``, ``pans_reached``, ``n_lines``, ``wall_ids``.
    """

    def __init__(self, asc: ActiveScenario, seed: int, ptu: PanTiltUnit, sensing: bool = True,
                 pan_schedule: Optional[Callable[[float], float]] = None, odometry_period: Optional[float] = None):
        sc = asc.base
        self.asc, self.seed, self.ptu, self.sensing, self.pan_schedule = asc, int(seed), ptu, sensing, pan_schedule
        self.U = true_controls(sc)
        self.noise = odometry_draws(asc, seed, len(self.U))
        self.Q = asc.odometry.Q
        self.dt = sc.dt
        self.steps_per_scan = max(1, int(round(sc.sensor_period / sc.dt)))
        op = asc.odometry_period if odometry_period is None else odometry_period
        self.per_odo = max(1, int(round((op or sc.dt) / sc.dt)))
        if self.steps_per_scan % self.per_odo:
            raise ConfigError(f"odometry period {op} s must divide the sonar period {sc.sensor_period} s")
        self.sample_sonar = sonar_sampler(asc)
        self.k = 0
        self.times, self.true_poses, self.pans_reached, self.n_lines, self.wall_ids = [], [], [], [], []
        # id(observation) -> (observation, wall): the ground truth of every line emitted, for
        # the association audit (the observation is kept so its id stays unique)
        self._truth: dict[int, tuple] = {}

    def wall_of(self, observation) -> Optional[int]:
        """The true wall of a line this world emitted (``-1``: clutter); ``None`` if not ours."""
        hit = self._truth.get(id(observation))
        return hit[1] if hit is not None and hit[0] is observation else None

    def planned_controls(self) -> np.ndarray:
        """The autopilot's noise-free set-points over the next sonar interval (from step ``k``)."""
        return self.U[self.k:self.k + self.steps_per_scan]

    def events(self) -> Iterator[Event]:
        """Controls and sonar frames in time order; each frame is sampled when it is asked for."""
        pose = np.array(self.asc.base.start, dtype=float)
        u_acc, j = np.zeros(3), 0
        for k in range(1, len(self.U) + 1):
            t = k * self.dt
            pose = motion_model(pose, self.U[k - 1], self.dt)[0]
            if self.pan_schedule is not None:
                self.ptu.command(self.pan_schedule(t))
            self.ptu.step(self.dt)
            u_acc += self.U[k - 1] + self.noise[k - 1]
            if k % self.per_odo == 0:
                yield Control(t, self.per_odo * self.dt, u_acc / self.per_odo, self.Q / self.per_odo)
                u_acc = np.zeros(3)
            if k % self.steps_per_scan:
                continue
            self.k = k
            yield self._frame(t, pose, j)
            j += 1

    def _frame(self, t: float, pose: np.ndarray, j: int) -> LineScan:
        obs, ids, pan = [], [], 0.0
        if self.sensing:
            pan = self.ptu.pan  # the reached pan is what the sonar samples
            obs, ids = self.sample_sonar(pose, pan, np.random.default_rng([self.seed, 1, j]))
        self.times.append(t)
        self.true_poses.append(pose.copy())
        self.pans_reached.append(pan)
        self.n_lines.append(len(obs))
        self.wall_ids.append(list(ids))
        self._truth.update((id(o), (o, int(w))) for o, w in zip(obs, ids))
        return LineScan(t, tuple(obs))
