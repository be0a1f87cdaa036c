"""Typed settings of every backend, with their defaults in this one place.

:class:`BackendConfig` holds what all backends share (prior, association gate, robust kernel,
compass use, map reporting) and one section per family: :class:`GraphConfig` for the factor
graphs (``isam2``, ``batch``) and :class:`FilterConfig` for the filters (``ekf``, ``ukf``). A
backend reads the shared fields and its own family's section only, so one config serves every
backend and a command line can set any of them (``--set backend.graph.relinearize_skip=1``).
Defaults work in simulation; the marina run keeps its own values in
:class:`linegraph.sources.marina.config.MarinaJobConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from linegraph.errors import ConfigError
from linegraph.limits import (MAX_COORDINATE, MAX_RANGE, SIGMA_ANGLE_MAX, Range, check_choice, check_fields,
                              non_negative, positive)

#: a probability strictly inside (0, 1): a gate or merge test at 0 or 1 accepts nothing or everything
PROBABILITY = Range(0.0, 1.0, "", "a probability", lo_open=True, hi_open=True)

ROBUST_KERNELS = ("huber", "cauchy")
OBSERVATION_MODELS = ("full", "single")
ASSOCIATION_METHODS = ("nn", "jcbb")
ABSORB_USES = ("drop", "observation", "extent")


def chi2_2_quantile(alpha: float) -> float:
    """``chi2_2(alpha)``: in two dimensions the quantile has the closed form ``-2 ln(1 - alpha)``
    (no statistics library on the hot path)."""
    return float(-2.0 * np.log1p(-alpha))


@dataclass(frozen=True)
class AssociationConfig:
    """Gate settings of nearest-neighbour association (docs/METHOD.md §3)."""

    #: gate probability of the individual-compatibility test (0.95 or 0.99 in the thesis)
    alpha: float = 0.99
    #: metres along the line between a landmark's extent and an observed one that still count
    #: as the same wall; a larger gap means two collinear walls
    max_gap: float = 1.0
    #: cheap pre-gate before any covariance is looked up: ``|drho|`` in m
    coarse_rho: float = 3.0
    #: cheap pre-gate: ``|dtheta|`` in rad (30 deg)
    coarse_theta: float = float(np.deg2rad(30.0))
    #: "nn": each line to its nearest individually compatible landmark; "jcbb": the keyframe's
    #: lines jointly (joint-compatibility branch and bound, linegraph.estimation.backends.association.jcbb)
    method: str = "nn"
    #: a landmark is one face of a solid wall, seen only from its front (the side of the line
    #: the vehicle was on when it was first seen): an observer behind it sees another face
    #: (a pillar's opposite side, a pontoon's other edge), so that landmark is not a candidate.
    #: On: an unmapped far face no longer passes the gate of its mapped near face (which moved
    #: the pose by a pillar's width), and the marina's iSAM2 error and map entropy improve
    #: (docs/ATTENTION.md, docs/MARINA.md)
    sided: bool = True
    #: metres an observer may stand behind a face's line and still count as in front: the
    #: pose and line uncertainty at a wall seen edge-on (the test is on the estimated pose)
    sided_margin: float = 0.5
    #: (deg, m) or None: an unmatched line that lies on a mapped face (same facing, within this
    #: angle, and within this distance of the face's line over their common part) is dropped
    #: instead of starting a landmark beside it (``absorb_as``). Off by default: how far off a
    #: face a piece may lie depends on the sensor's line errors; the marina sets it per backend
    #: family (linegraph.sources.marina.config.WallFamilies; docs/MARINA.md, "One landmark per wall")
    absorb: Optional[tuple[float, float]] = None
    #: what becomes of a line ``absorb`` finds on a mapped face: "drop" (it is discarded),
    #: "observation" (it is one more observation of that face, a line factor or a filter
    #: update on that landmark, and grows its extent) or "extent" (it grows the face's extent
    #: and is no measurement). Such a line has failed association's gate against that face, so
    #: as a measurement it is an outlier of its own noise (on the marina three quarters are
    #: beyond chi2_2(0.99), docs/MARINA.md); where it lies is still evidence of how far the face reaches
    absorb_as: str = "drop"

    def __post_init__(self) -> None:
        check_choice("association", "method", self.method, ASSOCIATION_METHODS)
        check_choice("association", "absorb_as", self.absorb_as, ABSORB_USES)
        if self.absorb is not None and len(self.absorb) != 2:
            raise ConfigError(f"association.absorb must be None or [angle deg, distance m], got {list(self.absorb)}")
        check_fields(self, "association", {
            "alpha": PROBABILITY,
            "max_gap": Range(0.0, np.inf, "m", "a gap along a wall; inf: any gap is the same wall"),
            "coarse_rho": positive(MAX_COORDINATE, "m", "a distance in the map frame"),
            "coarse_theta": positive(np.pi, "rad", "an angle between two lines"),
            "sided_margin": non_negative(MAX_COORDINATE, "m", "a distance in the map frame"),
            "absorb": (Range(0.0, 90.0, "deg", "an angle between two lines' directions", lo_open=True, hi_open=True),
                       positive(MAX_COORDINATE, "m", "a distance in the map frame")),
        })

    @property
    def threshold(self) -> float:
        """``chi2_2(alpha)``, the gate on ``v^T S^-1 v`` (:func:`chi2_2_quantile`)."""
        return chi2_2_quantile(self.alpha)


@dataclass(frozen=True)
class GraphConfig:
    """Factor-graph settings (``isam2``, ``batch``)."""

    #: iSAM2 relinearisation threshold; 0.05 keeps the p95 step time flat as landmarks collect
    #: hundreds of factors, at no measurable accuracy cost on the loop scenario (bench graph)
    relinearize_threshold: float = 0.05
    #: iSAM2 relinearises every this many updates (same reason as the threshold)
    relinearize_skip: int = 5
    #: iSAM2 relinearisation threshold of the lengths (m): a pose's x and y and a landmark's
    #: offset rho; relinearize_threshold holds the angles and the odometry scale. Both lengths
    #: enter the factors linearly but for a rotation's lever arm, so being off the
    #: linearisation point by dt changes a Jacobian only by dt times a rotation step: second
    #: order. At 0.05 the trajectory's slow shift as the map firms up made hundreds of
    #: variables relinearise at once on the harbour bag, in long steps; 0.5 keeps the steps
    #: short at the same errors (docs/RESULTS.md, "Measurements behind defaults")
    relinearize_threshold_length: float = 0.5
    #: keyframes between two batch re-solves, so association sees a fresh estimate
    batch_every: int = 20
    #: Levenberg-Marquardt iteration cap of each batch solve
    lm_max_iterations: int = 100
    #: a line starts a landmark only once this many observations associate with it; until then
    #: it is tentative and constrains nothing, so one-off clutter never enters the graph (1: at once)
    confirm_observations: int = 1
    #: keyframes a tentative landmark survives without a new observation
    tentative_lifetime: int = 5
    #: estimate an odometry (DVL) scale factor ``s ~ N(1, sigma^2)`` jointly with the map when
    #: set; None trusts the odometry's scale
    odometry_scale_sigma: Optional[float] = None
    #: merge two landmarks whose lines pass a joint-covariance test at this probability and
    #: whose extents overlap or leave at most association.max_gap (linegraph.estimation.backends.merging);
    #: None never merges
    merge_alpha: Optional[float] = None
    #: standard deviations (m, rad) by which two fits of one wall may differ beyond their
    #: covariances (a thick echo band fits differently from different viewpoints); 0: none
    merge_wall_sigma: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        check_fields(self, "graph", {
            "relinearize_threshold": positive(reason="a step size in the tangent space"),
            "relinearize_skip": Range(1, 10 ** 9, "updates"),
            "relinearize_threshold_length": positive(MAX_COORDINATE, "m", "a step of a position or a line's offset"),
            "batch_every": Range(1, 10 ** 9, "keyframes"),
            "lm_max_iterations": Range(1, 10 ** 9, "iterations"),
            "confirm_observations": Range(1, 10 ** 9, "observations"),
            "tentative_lifetime": Range(0, 10 ** 9, "keyframes"),
            "odometry_scale_sigma": positive(1e3, "", "a standard deviation of a scale factor near 1"),
            "merge_alpha": PROBABILITY,
            "merge_wall_sigma": (non_negative(MAX_RANGE, "m", "a rho difference within the sonar's range"),
                                 non_negative(SIGMA_ANGLE_MAX, "rad", "an angle's sigma beyond half a turn says nothing")),
        })


@dataclass(frozen=True)
class FilterConfig:
    """EKF / UKF settings."""

    #: "full" (the four configurations) or "single" (the naive model, kept to show it diverges)
    observation_model: str = "full"
    #: UKF sigma-point spread; None picks alpha^2 = 3 / (N + kappa), so the points sit sqrt(3)
    #: standard deviations out at every map size (docs/METHOD.md §3)
    ukf_alpha: Optional[float] = None
    #: UKF beta (2 is optimal for Gaussian priors)
    ukf_beta: float = 2.0
    #: UKF kappa
    ukf_kappa: float = 0.0
    #: a line or compass innovation with a larger NIS nu^T S^-1 nu stops the run (DataError):
    #: 1e4 is a 100-sigma innovation (chi2 tail ~e^-5000), which neither an outlier that passed
    #: the association gate nor round-off explains -- the covariances no longer describe the
    #: errors (over-confident R or Q). Valid runs stay far below it, even the pier experiment's
    #: diverging passive EKF, while an over-confident R reaches it (docs/METHOD.md §3).
    #: inf disables the check
    max_nis: float = 1e4

    def __post_init__(self) -> None:
        check_choice("filter", "observation_model", self.observation_model, OBSERVATION_MODELS)
        check_fields(self, "filter", {
            "ukf_alpha": positive(reason="a sigma-point spread"),
            "max_nis": Range(0.0, np.inf, "", "a normalised innovation squared; inf disables the check", lo_open=True),
        })


@dataclass(frozen=True)
class BackendConfig:
    """Settings shared by all backends, and one section per family."""

    #: per-axis standard deviation (x m, y m, psi rad) of the prior on the first pose
    initial_sigma: tuple[float, float, float] = (1e-2, 1e-2, 1e-2)
    association: AssociationConfig = field(default_factory=AssociationConfig)
    #: "huber", "cauchy" or None: robust kernel on line observations (factor graphs: on the
    #: line factors; EKF/UKF: one reweighting of R per update)
    robust: Optional[str] = None
    #: use compass headings when the stream has them
    use_heading: bool = True
    #: observations a landmark needs before it is reported in the map
    min_observations: int = 1
    graph: GraphConfig = field(default_factory=GraphConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)

    def __post_init__(self) -> None:
        if len(self.initial_sigma) != 3:
            raise ConfigError(f"initial_sigma must be three values (x m, y m, psi rad), got {list(self.initial_sigma)}")
        check_fields(self, "", {
            "initial_sigma": positive(MAX_COORDINATE, "", "a standard deviation of the first pose (m, m, rad)"),
            "min_observations": Range(1, 10 ** 9, "observations"),
        })
        if self.robust is not None and self.robust not in ROBUST_KERNELS:
            raise ConfigError(f"unknown robust kernel {self.robust!r} (use one of {ROBUST_KERNELS} or None)")
