"""The landmark store every line-landmark backend keeps (factor graphs and filters alike).

Each landmark's W line, extent (endpoints), front normal (association's ``sided``), anchor
(the position of the pose that started it, :func:`linegraph.line_model.from_anchor`) and
observation count live here and nowhere else: the :class:`~linegraph.stream.Landmark`
objects carry line, extent and count, and the rows of three arrays beside them carry line,
extent and front as association's vectorised pre-gates read them. Every write goes through
:class:`LandmarkMap`, which keeps the two in step.

The bookkeeping around them is written once too:

* a matched observation grows its landmark's extent (the union with the observed segment
  placed in W, :func:`~linegraph.estimation.backends.association.merge_extent`) and its count;
* an unmatched short piece on a mapped face is absorbed (counted, and dropped, made an
  observation of that face, or only grown into its extent, ``association.absorb`` / ``absorb_as``,
  :func:`~linegraph.estimation.backends.association.observation_face`);
* delayed initialisation (``graph.confirm_observations``): unmatched lines gather in
  tentative landmarks until confirmed or expired (:meth:`LandmarkMap.gather_tentative`);
* a merge (:mod:`linegraph.estimation.backends.merging`) retires a landmark into another.

What differs between the backends is a parameter of the call, not a second copy: which pose
places an extent, whether association sees the live arrays, whether lines are confirmed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import numpy as np

from linegraph.estimation.backends.association import (associate, front_normal, merge_extent, observation_endpoints_world,
                                            observation_face)
from linegraph.estimation.backends.config import AssociationConfig
from linegraph.line_model import to_world
from linegraph.stream import Landmark, LineObservation

#: rows the arrays start with; they double when full (a run's map grows by a few a keyframe)
INITIAL_CAPACITY = 64


@dataclass
class Tentative:
    """A line seen too few times to be a landmark yet: its first estimate and the
    observations (keyframe index, observation) waiting to become a landmark."""

    landmark: Landmark
    pending: list
    last_k: int


class LandmarkMap:
    """Line landmarks ``0 .. M-1`` (module docstring); landmark ``j`` is ``landmarks[j]`` and
    row ``j`` of :attr:`lines`, :attr:`extents` and :attr:`fronts`."""

    def __init__(self, capacity: int = INITIAL_CAPACITY):
        self.landmarks: list[Landmark] = []
        self._lines = np.zeros((capacity, 2))
        self._extents = np.zeros((capacity, 2, 2))
        self._fronts = np.zeros(capacity)
        self._anchors: list[tuple[float, float]] = []
        self.retired: set[int] = set()  # landmarks merged into another (linegraph.estimation.backends.merging)
        self.tentative: list[Tentative] = []
        self.n_absorbed = 0  # unmatched lines found on a mapped face (association.absorb)

    def __len__(self) -> int:
        return len(self.landmarks)

    def __getitem__(self, j: int) -> Landmark:
        return self.landmarks[j]

    # -- the arrays (views: rows follow every write) ----------------------------------------
    @property
    def lines(self) -> np.ndarray:
        """Every landmark's W line, (M, 2)."""
        return self._lines[:len(self.landmarks)]

    @property
    def extents(self) -> np.ndarray:
        """Every landmark's endpoints, (M, 2, 2)."""
        return self._extents[:len(self.landmarks)]

    @property
    def fronts(self) -> np.ndarray:
        """The W angle of every landmark's front normal, (M,)."""
        return self._fronts[:len(self.landmarks)]

    def front(self, j: int) -> float:
        """The W angle of landmark ``j``'s front normal (:func:`~linegraph.estimation.backends.association.front_normal`)."""
        return float(self._fronts[j])

    def anchor(self, j: int) -> tuple[float, float]:
        """The W position landmark ``j``'s anchored value is relative to."""
        return self._anchors[j]

    # -- writes -------------------------------------------------------------------------------
    def add(self, pose: Sequence[float], line, cov: np.ndarray, endpoints: np.ndarray, n_obs: int = 1) -> int:
        """A new landmark seen from ``pose`` (its anchor, and the side its front faces); its id."""
        j = len(self.landmarks)
        self.landmarks.append(Landmark(j, np.asarray(line, float), cov, endpoints, n_obs))
        if j == len(self._lines):
            self._lines = np.concatenate([self._lines, np.zeros_like(self._lines)])
            self._extents = np.concatenate([self._extents, np.zeros_like(self._extents)])
            self._fronts = np.concatenate([self._fronts, np.zeros_like(self._fronts)])
        self._lines[j] = line
        self._extents[j] = endpoints
        self._fronts[j] = front_normal(pose, line)
        self._anchors.append((float(pose[0]), float(pose[1])))
        return j

    def set_line(self, j: int, line) -> None:
        """Landmark ``j``'s W line ``(rho, theta)`` as the solver has it now (object and row alike)."""
        self.landmarks[j].line = line
        self._lines[j] = line

    def set_lines(self, lines: np.ndarray) -> None:
        """Every landmark's line at once, ``lines`` (M, 2) (each landmark gets its own copy)."""
        for lm, line in zip(self.landmarks, lines):
            lm.line = line.copy()
        self._lines[:len(self.landmarks)] = lines

    def set_extent(self, j: int, endpoints: np.ndarray) -> None:
        """Landmark ``j``'s endpoints (2x2, W) in the object and in its row of :attr:`extents`."""
        self.landmarks[j].endpoints = endpoints
        self._extents[j] = endpoints

    def extend(self, j: int, world_endpoints: np.ndarray) -> None:
        """Landmark ``j``'s extent becomes the union with ``world_endpoints`` (projected on its
        line as it stands now)."""
        self.set_extent(j, merge_extent(self.landmarks[j], world_endpoints))

    def observe(self, j: int, world_endpoints: np.ndarray) -> None:
        """A matched observation: landmark ``j``'s extent grows (:meth:`extend`), and its count by one."""
        self.extend(j, world_endpoints)
        self.landmarks[j].n_obs += 1

    def retire(self, keep: int, retire: int) -> None:
        """Landmark ``retire`` merged into ``keep``: the union of the extents, the sum of the counts."""
        kept, gone = self.landmarks[keep], self.landmarks[retire]
        self.set_extent(keep, merge_extent(kept, gone.endpoints))
        kept.n_obs += gone.n_obs
        self.retired.add(retire)

    # -- reads for association ----------------------------------------------------------------
    def active(self) -> list[Landmark]:
        """The landmarks association and the map see: all but the retired (merged) ones."""
        if not self.retired:
            return self.landmarks
        return [lm for lm in self.landmarks if lm.id not in self.retired]

    def arrays_of(self, active: list[Landmark]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(lines, extents, fronts)`` of :meth:`active`'s landmarks: views of the arrays when
        none is retired (later writes show through), else copies of their rows."""
        lines, extents, fronts = self.lines, self.extents, self.fronts
        if active is not self.landmarks:
            ids = [lm.id for lm in active]
            lines, extents, fronts = lines[ids], extents[ids], fronts[ids]
        return lines, extents, fronts

    def absorbing_face(self, pose, obs: LineObservation, absorb: tuple[float, float], extents: np.ndarray,
                       fronts: np.ndarray) -> Optional[int]:
        """The row of ``extents``/``fronts`` whose face ``obs`` (unmatched) lies on
        (``association.absorb``), or None; a line found on a face is counted in ``n_absorbed``."""
        face = observation_face(pose, obs, extents, fronts, absorb)
        if face is not None:
            self.n_absorbed += 1
        return face

    def off_mapped_faces(self, pose, observations: Sequence[LineObservation],
                         absorb: tuple[float, float]) -> list[LineObservation]:
        """The observations that lie on no mapped face as the map stands now (:meth:`split_on_faces`)."""
        return self.split_on_faces(pose, observations, absorb)[0]

    def split_on_faces(self, pose, observations: Sequence[LineObservation], absorb: tuple[float, float]
                       ) -> tuple[list[LineObservation], list[tuple[LineObservation, int]]]:
        """``(off, on)``: the observations on no mapped face as the map stands now, and the
        others with the landmark whose face each lies on (:meth:`absorbing_face`)."""
        extents, fronts = self.extents, self.fronts
        off, on = [], []
        for obs in observations:
            face = self.absorbing_face(pose, obs, absorb, extents, fronts)
            if face is None:
                off.append(obs)
            else:
                on.append((obs, face))
        return off, on

    # -- delayed initialisation -----------------------------------------------------------------
    def expire_tentative(self, k: int, lifetime: int) -> None:
        """Drop the tentative landmarks last seen more than ``lifetime`` keyframes before ``k``."""
        if self.tentative:
            self.tentative = [t for t in self.tentative if k - t.last_k <= lifetime]

    def gather_tentative(self, k: int, pose, pose_cov: np.ndarray, world_pose_cov: np.ndarray,
                         observations: Sequence[LineObservation], config: AssociationConfig, confirm: int,
                         start: Callable[[list, np.ndarray, np.ndarray], None]) -> None:
        """Delayed initialisation at keyframe ``k``: each unmatched line joins the tentative
        landmark it associates with (gated on ``G_x P G_x^T + G_z R G_z^T`` of that landmark's
        first sighting, ``P = world_pose_cov``; the association itself on ``pose_cov``) or
        starts one; a tentative landmark with ``confirm`` observations is confirmed,
        ``start(pending, endpoints, line)``, and leaves the tentative list."""
        if not observations:
            return
        matches = associate(pose, pose_cov, [t.landmark for t in self.tentative], observations, config)
        promoted = set()
        for obs, ti in zip(observations, matches):
            world_pts = observation_endpoints_world(pose, obs)
            if ti is None or ti in promoted:
                line, G_x, G_z = to_world(pose, obs.z)
                cov = G_x @ world_pose_cov @ G_x.T + G_z @ obs.R @ G_z.T
                self.tentative.append(Tentative(Landmark(-1, line, cov, world_pts), [(k, obs)], k))
                continue
            t = self.tentative[ti]
            t.pending.append((k, obs))
            t.last_k = k
            t.landmark.endpoints = merge_extent(t.landmark, world_pts)
            if len(t.pending) >= confirm:
                start(t.pending, t.landmark.endpoints, t.landmark.line)
                promoted.add(ti)
        self.tentative = [t for i, t in enumerate(self.tentative) if i not in promoted]


def reported_landmark(store: LandmarkMap, lm: Landmark, line: np.ndarray, cov: np.ndarray,
                      endpoints: Optional[np.ndarray] = None) -> Landmark:
    """The estimate's copy of ``lm`` with ``line`` and ``cov`` as the backend reads them now,
    its extent (``endpoints``, default its own), count and front."""
    return Landmark(lm.id, line, cov, lm.endpoints if endpoints is None else endpoints, lm.n_obs, store.front(lm.id))
