"""KF line mapper on known poses: one linear Kalman filter per landmark (docs/METHOD.md §3).

Each frame's lines are associated with the map by nearest neighbour and the individual
compatibility gate (:func:`linegraph.estimation.backends.association.associate`, the pose known
exactly, so only the landmark covariance and ``R`` enter ``S``); an ungated line starts a
landmark at ``g(z)``. A matched landmark ``m`` (covariance ``P``) is updated with the
measurement already in W, ``z_W = g(z)``, ``R_W = G_z R G_z^T``, through the identity
observation in the flip-aware form ``H = diag(s, 1)``::

    e = h(m) - z_W,   S = H P H^T + R_W,   K = P H^T S^-1
    m' = m - K e,     P' = (I - K H) P (I - K H)^T + K R_W K^T

Extents grow with every matched observation (union of the projected extents).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from linegraph.estimation.backends.association import AssociationConfig, associate, merge_extent, observation_endpoints_world
from linegraph.errors import DataError
from linegraph.estimation.mapping._lines import canonicalise, line_difference, observation_to_world
from linegraph.stream import Landmark, LineObservation


@dataclass(frozen=True)
class KFMapperConfig:
    """Association gate and the minimum number of observations for a landmark to be reported."""

    association: AssociationConfig = field(default_factory=AssociationConfig)
    min_observations: int = 1


def kf_line_update(m: np.ndarray, P: np.ndarray, z_w: np.ndarray, R_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One identity-observation Kalman update of a W line (module docstring); canonical result."""
    e, s = line_difference(m[None], z_w)
    e, s = e[0], float(s[0])
    H = np.diag([s, 1.0])
    S = H @ P @ H.T + R_w
    K = P @ H.T @ np.linalg.inv(S)
    m_new = m - K @ e
    A = np.eye(2) - K @ H
    P_new = A @ P @ A.T + K @ R_w @ K.T
    mm, PP = canonicalise(m_new[None], (0.5 * (P_new + P_new.T))[None])
    return mm[0], PP[0]


class KFMapper:
    """Landmark map from known poses: :meth:`step` per frame, :meth:`map` to read it."""

    def __init__(self, config: KFMapperConfig = KFMapperConfig()):
        self.config = config
        self.landmarks: list[Landmark] = []
        self.steps = 0

    def step(self, pose: Sequence[float], observations: Sequence[LineObservation]) -> list[int]:
        """Use one frame; returns the landmark index each observation went to."""
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise DataError(f"pose must be a finite (x, y, psi), got {pose!r}")
        self.steps += 1
        if not observations:
            return []
        # the pose is known: a zero pose covariance leaves P_m and R in the gate
        matches = associate(pose, np.zeros((3, 3)), self.landmarks, observations, self.config.association,
                            pose_coords="world")
        out = []
        for obs, j in zip(observations, matches):
            z_w, R_w = observation_to_world(pose, obs)
            pts = observation_endpoints_world(pose, obs)
            if j is None:
                j = len(self.landmarks)
                self.landmarks.append(Landmark(j, z_w, R_w, pts))
            else:
                lm = self.landmarks[j]
                lm.line, lm.cov = kf_line_update(lm.line, lm.cov, z_w, R_w)
                lm.endpoints = merge_extent(lm, pts)
                lm.n_obs += 1
            out.append(j)
        return out

    def map(self) -> list[Landmark]:
        return [lm for lm in self.landmarks if lm.n_obs >= self.config.min_observations]

    def lines(self) -> np.ndarray:
        return np.array([lm.line for lm in self.map()]).reshape(-1, 2)
