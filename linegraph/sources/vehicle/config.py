"""The vehicle config: which topics carry what, where the sonar sits, and how messages become events.

Minimal by default: the ``[topics]`` table and the sonar's mounting are what a user writes
(``docs/OWN_DATA.md``); every other field has a default that holds for a forward-looking
multibeam of up to 50 m range and for a mechanically scanned sonar (MSIS), with its reason
beside it. A TOML file of the command's config (``linegraph run --config vehicle.toml``) may
set any field, e.g. ``[sonar] keyframe_interval = 0.5``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Optional

import numpy as np

from linegraph.sources.bags.images import SonarImageGeometry
from linegraph.frontend.sonar_image import ImageChainParams
from linegraph.errors import ConfigError
from linegraph.frontend import MULTIBEAM_METHODS
from linegraph.frontend.msis_hough import MsisHoughParams
from linegraph.limits import (MAX_DURATION, MAX_INTERVAL, MAX_MOUNT_ANGLE_DEG, MAX_MOUNT_OFFSET, MAX_PTU_RATE_DEG,
                              MAX_RANGE, SIGMA_SPEED_MAX, SIGMA_YAW_RATE_MAX, FieldRangeError, Range, check_choice,
                              check_fields, non_negative, positive, symmetric)

#: the roles a topic can fill, in the order a bag is described (linegraph.sources.bags.messages.ROLE_TYPES)
ROLES = ("sonar", "velocity", "imu", "pan", "ground_truth")
#: the pointing policies a [ptu] section may name (linegraph.attention.director), the default first
PTU_POLICIES = ("IG", "A1", "A2", "P1", "P2", "P3", "FWD")


@dataclass(frozen=True)
class TopicsConfig:
    """Topic names by role; "" leaves a role out (sonar and velocity are required)."""

    #: sensor_msgs/LaserScan (a multibeam frame, or one MSIS ping), sensor_msgs/PointCloud2, or a
    #: polar image: marine_acoustic_msgs/ProjectedSonarImage (or acoustic_msgs/), sensor_msgs/Image
    #: or CompressedImage (with [sonar.image])
    sonar: str = ""
    #: body-frame velocity: geometry_msgs/TwistWithCovarianceStamped, TwistStamped or nav_msgs/Odometry
    velocity: str = ""
    #: sensor_msgs/Imu: heading (orientation) and yaw rate (angular velocity z)
    imu: str = ""
    #: sensor_msgs/JointState of a pan-tilt unit (its pan joint turns the sonar about its mounting)
    pan: str = ""
    #: for evaluation only: geometry_msgs/PoseStamped, nav_msgs/Odometry or sensor_msgs/NavSatFix
    ground_truth: str = ""

    def roles(self) -> dict[str, str]:
        """Role -> topic for the roles that are set."""
        return {r: getattr(self, r) for r in ROLES if getattr(self, r)}


@dataclass(frozen=True)
class SonarConfig:
    """The sonar's mounting and how its messages become keyframes."""

    #: mounting in the vehicle frame (REP-103: x forward, y left), m. None: not stated, which
    #: a user's vehicle config may not be (``linegraph run`` refuses it: the mounting moves
    #: every wall, and no default fits another vehicle); 0 for the simulators and tests
    x: Optional[float] = 0.0
    y: Optional[float] = 0.0
    #: the sonar's x axis against the vehicle's, counter-clockwise, deg (None: not stated)
    yaw_deg: Optional[float] = 0.0
    #: multibeam: at most one keyframe per this many seconds (a frame in between adds little
    #: the next one does not, and the graph grows with keyframes); 0 uses every frame
    keyframe_interval: float = 1.0
    #: multibeam extractor (split_merge, incremental, hough)
    method: str = "split_merge"
    #: derive the extractor's thresholds from the data instead of fixed defaults: multibeam
    #: from each frame (beam spacing, range, measured noise; linegraph.frontend.scan.frame_thresholds),
    #: MSIS from its pings (range bin, head step, range; SonarFrontend.msis_params)
    auto_thresholds: bool = True
    #: a frame with at least this many returns but no line is counted and reported (the
    #: extractor settings likely do not fit the sonar; docs/OWN_DATA.md)
    warn_returns: int = 50
    #: MSIS: head rotation that completes one line set, deg (360: one full turn, as the marina);
    #: a head that turns back (a sector scan) completes one at each reversal too
    sector_deg: float = 360.0
    #: MSIS: a bin is a return when its intensity is at least this fraction of the ping's
    #: strongest (the strongest bin is the first echo of a wall in open water)
    ping_threshold: float = 0.5
    #: MSIS: ... and at least this many times the ping's median intensity (its background), so
    #: a ping into open water, whose strongest bin is noise, gives no return
    ping_snr: float = 4.0
    #: MSIS: bins closer than this are the vehicle's own ringing, m
    min_range: float = 1.0
    #: MSIS and point clouds: the point Hough extractor's settings (its defaults: a 50-m MSIS)
    lines: MsisHoughParams = field(default_factory=MsisHoughParams)
    #: name of the pan joint in the JointState messages; "" takes the first joint
    pan_joint: str = ""
    #: a polar sonar image's geometry ([sonar.image]): what a sensor_msgs/Image does not carry
    #: (field of view, range), and the layout / azimuth sign / frame of a driver that differs
    #: from ProjectedSonarImage's definition (linegraph.sources.bags.images.SonarImageGeometry)
    image: SonarImageGeometry = field(default_factory=SonarImageGeometry)
    #: how a sonar image becomes points ([sonar.image_chain]): by default thresholds from the
    #: image's own statistics (noise floor per range, ringing, seabed band, blobs, side lobes),
    #: since a driver's intensity scale and gain are not known (linegraph.frontend.sonar_image)
    image_chain: ImageChainParams = field(default_factory=ImageChainParams)

    def __post_init__(self) -> None:
        check_choice("sonar", "method", self.method, MULTIBEAM_METHODS)
        check_fields(self, "sonar", {
            "x": symmetric(MAX_MOUNT_OFFSET, "m", "a lever arm beyond the largest vehicle: linegraph.limits.MAX_MOUNT_OFFSET"),
            "y": symmetric(MAX_MOUNT_OFFSET, "m", "a lever arm beyond the largest vehicle: linegraph.limits.MAX_MOUNT_OFFSET"),
            "yaw_deg": symmetric(MAX_MOUNT_ANGLE_DEG, "deg", "one turn either way"),
            "keyframe_interval": non_negative(MAX_INTERVAL, "s", "0 uses every frame; an hour leaves no keyframes"),
            "warn_returns": Range(1, 10 ** 9, "returns", "a count of returns per frame"),
            "sector_deg": Range(0.0, 720.0, "deg", "at most two head turns per line set", lo_open=True),
            "ping_threshold": Range(0.0, 1.0, "", "a fraction of the ping's strongest bin", lo_open=True),
            "ping_snr": non_negative(reason="a ratio of intensities"),
            "min_range": non_negative(MAX_RANGE, "m", "within the sonar's range: linegraph.limits.MAX_RANGE"),
        })

    def require_mounting(self) -> None:
        """Refuse a mounting that was not stated (a None of x, y, yaw_deg) with the line to write."""
        missing = [k for k in ("x", "y", "yaw_deg") if getattr(self, k) is None]
        if missing:
            raise ConfigError(f"the vehicle config does not state the sonar's mounting ({', '.join('sonar.' + k for k in missing)}): "
                              "write it in the [sonar] table, e.g. [sonar] x = 0.5, y = 0.0, yaw_deg = 0.0 "
                              "(m forward, m left, deg counter-clockwise; docs/OWN_DATA.md)")

    @property
    def mount(self) -> tuple[float, float, float]:
        """``(x, y, yaw rad)`` of the sonar in the vehicle frame (a ConfigError when not stated)."""
        self.require_mounting()
        return (float(self.x), float(self.y), float(np.deg2rad(self.yaw_deg)))


@dataclass(frozen=True)
class NavigationConfig:
    """How velocity and IMU messages become controls and compass headings (docs/OWN_DATA.md)."""

    #: DVL velocity standard deviation per axis when the message gives none, m/s
    velocity_sigma: float = 0.05
    #: no velocity is trusted beyond this (a DVL's stated 1 mm/s ignores its scale error and
    #: the current), m/s
    velocity_sigma_floor: float = 0.02
    #: yaw-rate standard deviation when the IMU gives none, rad/s
    yaw_rate_sigma: float = 0.01
    #: floor of the yaw-rate standard deviation (gyro bias and vibration), rad/s
    yaw_rate_sigma_floor: float = 0.002
    #: compass standard deviation when the IMU gives none, deg
    compass_sigma_deg: float = 5.0
    #: a compass's slowly drifting bias (magnetic disturbance near steel quays): each heading's
    #: standard deviation is at least sqrt(stated^2 + this^2), deg; a compass claiming 1 deg
    #: that wanders by several does not pull the estimate
    compass_bias_deg: float = 3.0
    #: one compass heading per this many seconds: the bias is correlated over minutes, so more
    #: frequent headings would count the same error many times over
    heading_interval: float = 10.0
    #: the gyro (the sample stream, "imu") must have reached a velocity sample's stamp
    #: before its control is made; a gap longer than this on it is reported, s
    max_gap: float = 5.0
    #: use the compass at all (False: gyro and the map only)
    use_compass: bool = True

    def __post_init__(self) -> None:
        speed = positive(SIGMA_SPEED_MAX, "m/s", "a noise above the fastest speed carries no information")
        rate = positive(SIGMA_YAW_RATE_MAX, "rad/s", "a noise above the fastest turn carries no information")
        check_fields(self, "navigation", {
            "velocity_sigma": speed, "velocity_sigma_floor": speed,
            "yaw_rate_sigma": rate, "yaw_rate_sigma_floor": rate,
            "compass_sigma_deg": positive(180.0, "deg", "beyond half a turn a heading says nothing"),
            "compass_bias_deg": non_negative(180.0, "deg", "beyond half a turn a heading says nothing"),
            "heading_interval": positive(MAX_INTERVAL, "s", "an hour leaves no heading in a survey"),
            "max_gap": positive(MAX_INTERVAL, "s", "a gap of over an hour is a break in the log"),
        })


@dataclass(frozen=True)
class PanTiltConfig:
    """A pan-tilt unit that turns the sonar and that linegraph commands (``[ptu]``; docs/OWN_DATA.md).

    No ``topic`` (the default, and what a config without a ``[ptu]`` section has): no PTU is
    commanded, everything runs as without one (a recorded pan still comes from ``[topics] pan``).
    """

    #: the PTU's sensor_msgs/JointState topic: the pan it reached, which turns the sonar about
    #: its mounting (the pan role of [topics], which may name the same topic or none); "": no PTU
    topic: str = ""
    #: the pan joint's name in the JointState messages, and the joint a command names
    joint: str = "pan"
    #: mechanical pan limits (lo, hi), deg: a command never leaves them; +-180 is a head that
    #: turns all round but cannot wrap (linegraph.attention.ptu)
    pan_limits_deg: tuple[float, float] = (-180.0, 180.0)
    #: the PTU's slew rate, deg/s, sent with every command: 30 deg/s is typical of small subsea
    #: PTUs and three times P3's 10 deg/s sweep (linegraph.attention.ptu.PTUConfig)
    rate_deg: float = 30.0
    #: the PTU's step, deg: the policies choose pans on this grid (2 deg, the simulated PTU's)
    resolution_deg: float = 2.0
    #: s: a command at least this often between keyframes (P3's sweep runs on its own clock,
    #: and the head should not wait on a sonar that gives no keyframe); 1 s: the keyframe interval
    command_period: float = 1.0
    #: where to look (IG, A1, A2, P1, P2, P3, FWD): IG, the one at most the forward-looking
    #: head's error on piers A, B and D with one setting (docs/ATTENTION.md)
    policy: str = "IG"
    #: the autopilot's planned path (nav_msgs/Path, each pose stamped with its planned time):
    #: the policy then looks ahead along the plan to the next sonar time, which knows a turn or
    #: a start before the velocity shows it; "": the latest velocity is held over the interval
    plan_topic: str = ""

    def __post_init__(self) -> None:
        check_choice("ptu", "policy", self.policy, PTU_POLICIES)
        check_fields(self, "ptu", {
            "pan_limits_deg": symmetric(180.0, "deg", "a pan axis that cannot wrap turns at most half a turn each way"),
            "rate_deg": positive(MAX_PTU_RATE_DEG, "deg/s", "linegraph.limits.MAX_PTU_RATE_DEG"),
            "resolution_deg": positive(90.0, "deg", "a step of a quarter turn points nowhere in particular"),
            "command_period": positive(MAX_INTERVAL, "s", "a command an hour apart points at nothing"),
        })
        lo, hi = self.pan_limits_deg
        if not lo < hi:
            raise FieldRangeError("ptu", "pan_limits_deg", f" = [{lo:g}, {hi:g}] must be [lo, hi] with lo < hi")
        if not self.topic and any(getattr(self, f.name) != f.default for f in fields(self) if f.name != "topic"):
            raise ConfigError("the [ptu] section names no topic (ptu.topic: the PTU's sensor_msgs/JointState); "
                              "without one no PTU is commanded")
        if self.topic and not self.joint:
            raise FieldRangeError("ptu", "joint", ' = "" names no joint: a command must name the pan joint')

    @property
    def present(self) -> bool:
        """Whether a PTU is configured (and commanded)."""
        return bool(self.topic)


@dataclass(frozen=True)
class VehicleConfig:
    """Everything about the vehicle and its bag; ``[topics]`` and ``[sonar]`` x / y / yaw_deg are
    what a user must say, the rest has defaults."""

    topics: TopicsConfig = field(default_factory=TopicsConfig)
    sonar: SonarConfig = field(default_factory=SonarConfig)
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    ptu: PanTiltConfig = field(default_factory=PanTiltConfig)
    #: seconds at the start of the estimate used for the rigid fit onto the ground truth
    #: (the truth's frame is not the estimate's; the error after it is not hidden by any fit)
    align_window: float = 60.0
    #: "header" times messages by their header stamps (ROS's convention); "receive" by the
    #: bag's record times, for a driver that leaves its stamps unset
    stamp: str = "header"
    #: [latitude, longitude] deg (WGS84): the origin of NavSatFix truth's local plane (None: its
    #: first fix); without NavSatFix, the datum of the frame the run is scored in (W, the first
    #: pose, x east / y north), so the run also writes map.geojson and trajectory.geojson
    origin: Optional[tuple[float, float]] = None

    def __post_init__(self) -> None:
        check_choice("", "stamp", self.stamp, ("header", "receive"))
        if self.origin is not None and len(self.origin) != 2:
            raise ConfigError(f"origin must be [latitude, longitude] deg, got {list(self.origin)}")
        check_fields(self, "", {
            "align_window": positive(MAX_DURATION, "s", "a window of the run's time"),
            "origin": (Range(-90.0, 90.0, "deg", "WGS84 latitude"), Range(-180.0, 180.0, "deg", "WGS84 longitude")),
        })
        self._check_ptu()

    def _check_ptu(self) -> None:
        """The [ptu] section agrees with [topics] pan and [sonar] pan_joint where both are set."""
        if not self.ptu.present:
            return
        if self.topics.pan and self.topics.pan != self.ptu.topic:
            raise ConfigError(f"topics.pan = {self.topics.pan!r} and ptu.topic = {self.ptu.topic!r} name two "
                              "pan topics: the PTU's JointState is one topic (set one, or the same in both)")
        if self.sonar.pan_joint and self.sonar.pan_joint != self.ptu.joint:
            raise ConfigError(f"sonar.pan_joint = {self.sonar.pan_joint!r} and ptu.joint = {self.ptu.joint!r} "
                              "name two pan joints (set one, or the same in both)")

    @property
    def pan_joint(self) -> Optional[str]:
        """The JointState joint the pan is read from: the PTU's, else sonar.pan_joint (None: the first)."""
        return self.ptu.joint if self.ptu.present else (self.sonar.pan_joint or None)

    def topic_roles(self) -> dict[str, str]:
        """Role -> topic for the roles that are set, the PTU's JointState topic filling ``pan``."""
        roles = self.topics.roles()
        if self.ptu.present:
            roles["pan"] = self.ptu.topic
        return {r: roles[r] for r in ROLES if r in roles}

    def require_topics(self) -> dict[str, str]:
        """Role -> topic, refusing a config without a sonar or a velocity topic."""
        roles = self.topic_roles()
        missing = [r for r in ("sonar", "velocity") if r not in roles]
        if missing:
            raise ConfigError(f"the vehicle config names no {' and no '.join(missing)} topic; set "
                              + ", ".join(f"topics.{r}" for r in missing)
                              + " (linegraph bag-info PATH lists the bag's topics)")
        return roles
