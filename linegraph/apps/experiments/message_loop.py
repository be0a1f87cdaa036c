"""The closed attention loop through messages: a simulated vehicle that speaks only ROS messages
to :class:`~linegraph.apps.online.OnlineSlam` and obeys the PTU commands it gets back.

The direct loop (:mod:`.closed_loop`) hands the backend lines and asks the director itself; this
one is the path a real vehicle takes. Each control step ``k`` (period ``dt``) of an active
scenario, the vehicle

* moves (the same true controls and the same odometry errors :func:`~.active_scenario.odometry_draws`
  as the direct loop, draw by draw) and steps its :class:`~linegraph.attention.ptu.PanTiltUnit`;
* sends, as rosbags messages built by :mod:`linegraph.sources.bags.write`: the gyro's yaw rate
  (``sensor_msgs/Imu``, no compass: the active scenarios have none), the PTU's reached pan
  (``sensor_msgs/JointState`` on the ``[ptu]`` topic), at each sonar time a multibeam frame
  (``sensor_msgs/LaserScan`` in the *sonar's* frame, ray-cast at the pan reached: the fixed
  mounting is the vehicle config's ``[sonar]``, the pan the JointState's), and at each odometry
  period the DVL's body velocity (``geometry_msgs/TwistWithCovarianceStamped``, covariance
  ``Q / n`` as the direct loop's control; angular z 0, as a real DVL's: the turn is the gyro's),
  and at each step the autopilot's plan (``nav_msgs/Path`` on ``[ptu] plan_topic``: the poses its
  noise-free set-points fly over the next two sonar periods, stamped with their times), which
  the policy's lookahead follows as the direct loop follows the planned controls;
* after every message takes :meth:`~linegraph.apps.online.OnlineSlam.ptu_command` and commands its
  PTU (unless ``obey=False``: a PTU that does not move).

**Message order at a step**, chosen so the navigation sees exactly the direct loop's controls:
the gyro reports each step's rate at both of its ends (two messages at each step boundary: the
rate that ends the step, then the one that starts the next), so the navigation's trapezoid
integral over the step is that step's rate, not the mean of two; the JointState and the frame
come before the DVL message at the same stamp, so the DVL message releases the step (the frame
waits for the velocity stream, :class:`~linegraph.sources.vehicle.VehicleEvents`) and the keyframe's
command is taken before the PTU moves on, as in the direct loop.

**What differs from the direct loop, by construction.** The sonar is a ray-cast multibeam
(``beams`` beams over the scenario's FoV, Gaussian range noise) whose lines the library's frontend
extracts, where the direct loop's line sensor draws noisy lines; each lookahead control's noise
is the DVL's reported covariance; and the first command waits for the first frame (it gives the
FoV), so the first frame looks at pan 0. With ``plan=False`` the autopilot publishes no plan and
the lookahead holds the latest velocity over the interval. The estimate is in the frame of the start pose (the online API starts
at the origin) and is carried into the scenario's frame by the start pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from linegraph.attention.ptu import PanTiltUnit
from linegraph.sources.bags.write import imus, joint_states, laser_scans, messages, paths, twists
from linegraph.estimation.backends import BackendConfig
from linegraph.errors import ConfigError
from linegraph.apps.experiments.active_scenario import ActiveScenario, load_active, odometry_draws
from linegraph.apps.experiments.closed_loop import LoopResult, loop_backend_config
from linegraph.factors.odometry import motion_model
from linegraph.frontend.simulate import cast_rays
from linegraph.geometry import compose
from linegraph.apps.online import OnlineSlam
from linegraph.sources.sim.scenario import true_controls
from linegraph.stream import LineScan
from linegraph.sources.vehicle import NavigationConfig, SonarConfig, TopicsConfig, VehicleConfig
from linegraph.sources.vehicle.config import PTU_POLICIES, PanTiltConfig

#: the vehicle's topics
TOPICS = {"sonar": "/sonar/scan", "velocity": "/dvl/twist", "imu": "/imu/data", "ptu": "/ptu/joint_states",
          "plan": "/autopilot/plan"}
#: the pan joint's name in the JointState messages and the commands
JOINT = "pan"


@dataclass(frozen=True)
class MultibeamConfig:
    """The simulated multibeam whose frames the vehicle sends (its FoV and range: the scenario's)."""

    #: beams over the field of view: 0.5 deg apart at 90 deg, so a 0.8-m pillar face 4 m away
    #: gets about 20 beams, enough for the split-and-merge fit
    beams: int = 181
    #: range noise per beam, m: 2 cm, the line sensor's sigma_rho, spread over every beam of a line
    range_noise: float = 0.02

    def __post_init__(self) -> None:
        if self.beams < 2 or not 0.0 <= self.range_noise < 1.0:
            raise ConfigError(f"multibeam: beams >= 2 and 0 <= range_noise < 1 m, got {self.beams}, "
                              f"{self.range_noise}")


def message_vehicle_config(asc: ActiveScenario, policy: Optional[str], plan: bool = True) -> VehicleConfig:
    """The vehicle config of the simulated vehicle: its topics, the sonar's mounting, a keyframe
    every sonar period, and a ``[ptu]`` with the scenario's PTU and ``policy`` (None: no PTU),
    which looks ahead along the autopilot's plan (``plan``) or holds the latest velocity.

    The command period is two sonar periods: frames come every period, each a keyframe with its
    command, so the between-keyframe command (for a sonar that stops giving keyframes) does not
    ask the policy a second time per interval. The navigation's sigma floors are lowered to the
    scenario's reported sigmas where those are smaller, so the backend gets the direct loop's Q.
    """
    sc = asc.base
    x, y, yaw = sc.sensor.mount
    sonar = SonarConfig(x=float(x), y=float(y), yaw_deg=float(np.rad2deg(yaw)), keyframe_interval=sc.sensor_period)
    sig = np.asarray(asc.odometry.reported_sigma, dtype=float)
    d = NavigationConfig()
    nav = NavigationConfig(velocity_sigma_floor=_floor(d.velocity_sigma_floor, sig[:2]),
                           yaw_rate_sigma_floor=_floor(d.yaw_rate_sigma_floor, sig[2:]), use_compass=False)
    topics = TopicsConfig(sonar=TOPICS["sonar"], velocity=TOPICS["velocity"], imu=TOPICS["imu"])
    if policy is None:
        return VehicleConfig(topics=topics, sonar=sonar, navigation=nav)
    if policy not in PTU_POLICIES:
        raise ConfigError(f"unknown pointing policy {policy!r}; choose from {', '.join(PTU_POLICIES)}")
    p = asc.ptu
    ptu = PanTiltConfig(topic=TOPICS["ptu"], joint=JOINT, pan_limits_deg=tuple(np.rad2deg(p.pan_limits)),
                        rate_deg=float(np.rad2deg(p.pan_rate)), resolution_deg=float(np.rad2deg(p.resolution)),
                        command_period=2.0 * sc.sensor_period, policy=policy,
                        plan_topic=TOPICS["plan"] if plan else "")
    return VehicleConfig(topics=topics, sonar=sonar, navigation=nav, ptu=ptu)


def _floor(default: float, sigmas: np.ndarray) -> float:
    """The smaller of a default floor and the positive reported sigmas."""
    pos = sigmas[sigmas > 0]
    return float(min(default, pos.min())) if pos.size else default


def multibeam_frame(t: float, pose: np.ndarray, pan: float, asc: ActiveScenario, mb: MultibeamConfig,
                    rng: np.random.Generator):
    """One ``LaserScan`` in the sonar's frame (beam 0 at ``-fov / 2``) from the vehicle at ``pose``
    with the head at ``pan``: first returns of the walls ray-cast to the range, plus noise;
    beyond the range or no wall: ``inf`` (no return). ``rng`` draws the noise of every beam."""
    s = asc.base.sensor
    half = 0.5 * float(s.fov)
    beams = np.linspace(-half, half, mb.beams)
    head = compose(compose(pose, s.mount), (0.0, 0.0, pan))
    r, _, _ = cast_rays(asc.base.map.segments, head[:2], head[2] + beams, 0.0, float(s.max_range))
    r = r + rng.normal(0.0, mb.range_noise, r.shape)
    r[~(r <= s.max_range) | ~(r > 0)] = np.inf
    topic = laser_scans([t], [r], angle_min=-half, angle_increment=beams[1] - beams[0], range_min=0.0,
                        range_max=float(s.max_range))
    return messages(topic)[0]


class MessageVehicle:
    """One run of ``asc`` through :class:`OnlineSlam` (module docstring); :meth:`run` flies it.

    ``policy``: the ``[ptu]`` policy (None: no PTU, the frames at pan 0 -- the DR configuration);
    ``obey``: the PTU follows the commands (False: it never moves, the commands are still
    taken and recorded); ``steps``: fly only the first ``steps`` control steps; ``plan``: the
    autopilot publishes its plan (False: the policy holds the latest velocity instead).
    """

    def __init__(self, asc: ActiveScenario, backend: str = "isam2", seed: int = 0, policy: Optional[str] = "IG",
                 backend_config: Optional[BackendConfig] = None, multibeam: MultibeamConfig = MultibeamConfig(),
                 obey: bool = True, steps: Optional[int] = None, plan: bool = True):
        sc = asc.base
        self.asc, self.seed, self.mb, self.obey = asc, int(seed), multibeam, obey
        self.U = true_controls(sc)[:steps]
        self.noise = odometry_draws(asc, seed, len(true_controls(sc)))[:len(self.U)]
        self.dt = float(sc.dt)
        self.per_scan = max(1, int(round(sc.sensor_period / sc.dt)))
        self.per_odo = max(1, int(round((asc.odometry_period or sc.dt) / sc.dt)))
        if self.per_scan % self.per_odo:
            raise ConfigError(f"odometry period {asc.odometry_period} s must divide the sonar period "
                              f"{sc.sensor_period} s")
        self.vehicle = message_vehicle_config(asc, policy, plan)
        self.slam = OnlineSlam(self.vehicle, backend, loop_backend_config(asc, backend_config))
        self.ptu = PanTiltUnit(asc.ptu, pan=0.0)
        self.start = np.asarray(sc.start, dtype=float)
        self.times, self.est_poses, self.true_poses, self.pans_reached, self.n_lines = [], [], [], [], []
        self.commands: list = []  # every PtuCommand taken

    def send(self, topic: str, msg) -> None:
        """One message to the SLAM; the command it gives back (if any) to the PTU."""
        self.slam.add_message(topic, msg)
        cmd = self.slam.ptu_command()
        if cmd is not None:
            self.commands.append(cmd)
            if self.obey:
                self.ptu.command(cmd.pan)

    def _gyro(self, t: float, rates) -> None:
        var = float(self.asc.odometry.Q[2, 2]) / self.per_odo
        for w in rates:
            self.send(TOPICS["imu"], messages(imus([t], yaw_rate=w, yaw_rate_var=var))[0])

    def _dvl(self, t: float, v: np.ndarray) -> None:
        cov = self.asc.odometry.Q / self.per_odo
        v = np.array([v[0], v[1], 0.0])  # a DVL measures translation: its twist's angular z is 0
        self.send(TOPICS["velocity"], messages(twists([t], v[None, :], cov))[0])

    def _plan(self, t: float, k: int, pose: np.ndarray) -> None:
        """The autopilot's plan from step ``k`` (at ``t``, the vehicle at ``pose``): the poses its
        set-points fly over the next two sonar periods, each stamped with its time."""
        if not self.vehicle.ptu.plan_topic:
            return
        ahead = self.U[k:k + 2 * self.per_scan]
        if not len(ahead):
            return
        poses = [np.asarray(pose, dtype=float)]
        for u in ahead:
            poses.append(motion_model(poses[-1], u, self.dt)[0])
        times = t + self.dt * np.arange(len(poses))
        self.send(TOPICS["plan"], messages(paths([t], [(times, np.array(poses))]))[0])

    def _joint(self, t: float) -> None:
        if self.vehicle.ptu.present:
            self.send(TOPICS["ptu"], messages(joint_states([t], [self.ptu.pan], names=(JOINT,)))[0])

    def run(self) -> LoopResult:
        """Fly the scenario (module docstring) and score the online pose after each keyframe."""
        odo = self.U + self.noise  # what the DVL and the gyro measure, step by step
        pose, acc, j = self.start.copy(), np.zeros(3), 0
        self._gyro(0.0, [odo[0, 2]] if len(odo) else [0.0])
        self._joint(0.0)
        self._plan(0.0, 0, pose)
        self._dvl(0.0, odo[0] if len(odo) else np.zeros(3))
        for k in range(1, len(self.U) + 1):
            t = round(k * self.dt, 9)
            pose = motion_model(pose, self.U[k - 1], self.dt)[0]
            self.ptu.step(self.dt)
            acc += odo[k - 1]
            self._gyro(t, [odo[k - 1, 2]] + ([odo[k, 2]] if k < len(odo) else []))
            self._joint(t)
            self._plan(t, k, pose)
            if k % self.per_scan == 0:
                rng = np.random.default_rng([self.seed, 1, j])
                self.send(TOPICS["sonar"], multibeam_frame(t, pose, self.ptu.pan, self.asc, self.mb, rng))
                j += 1
            if k % self.per_odo == 0:
                keyframes = len(self.slam.record.times)
                self._dvl(t, acc / self.per_odo)
                acc = np.zeros(3)
                if len(self.slam.record.times) > keyframes:
                    self._record(t, pose)
        self.slam.finish()
        return self._result()

    def _record(self, t: float, pose: np.ndarray) -> None:
        self.times.append(t)
        self.est_poses.append(compose(self.start, self.slam.record.poses[-1]))
        self.true_poses.append(pose.copy())
        self.pans_reached.append(self.ptu.pan if self.vehicle.ptu.present else 0.0)
        scan = self.slam.events[-1]
        self.n_lines.append(len(scan.lines) if isinstance(scan, LineScan) else 0)

    def _result(self) -> LoopResult:
        name = self.vehicle.ptu.policy if self.vehicle.ptu.present else "DR"
        return LoopResult(name, self.slam.backend_name, self.seed, np.asarray(self.times),
                          np.asarray(self.est_poses).reshape(-1, 3), np.asarray(self.true_poses).reshape(-1, 3),
                          np.asarray(self.pans_reached), np.asarray([c.pan for c in self.commands]),
                          np.asarray(self.n_lines, dtype=int), [[] for _ in self.times],
                          len(self.asc.base.map.segments))


def run_message_loop(asc: ActiveScenario, config: str, backend: str = "isam2", seed: int = 0, **kwargs) -> LoopResult:
    """Fly ``asc`` once through messages with sensor configuration ``config`` (``DR``: the
    dead-reckoning backend, no PTU; otherwise the ``[ptu]`` policy of that name) and ``backend``."""
    if config == "DR":
        return MessageVehicle(asc, "dr", seed, policy=None, **kwargs).run()
    return MessageVehicle(asc, backend, seed, policy=config, **kwargs).run()


def message_task(scenario: str, config: str, backend: str, seed: int, overrides: Optional[dict] = None) -> dict:
    """One run through messages as a picklable task (:func:`~.closed_loop.loop_task`'s arguments
    and result); ``overrides`` of the policy's parameters are not taken (a ``[ptu]`` names a
    policy, not its parameters)."""
    if overrides:
        raise ConfigError(f"the message path takes no policy overrides (got {sorted(overrides)}): "
                          "a [ptu] section names a policy only")
    r = run_message_loop(load_active(scenario), config, backend, int(seed))
    out = r.summary()
    out["errors"] = np.round(r.xy_errors, 6).tolist()
    return out
