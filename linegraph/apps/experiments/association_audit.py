"""Ground-truth audit of data association in a closed-loop run (evaluation only).

The simulator knows which wall every line came from; the backend reports, through
:class:`~linegraph.estimation.backends.base.BackendObserver`, which landmark each observation went to
and whether it created it. A landmark's *origin* is the wall of the observation that created
it. An observation of wall ``i`` that goes to a landmark of origin ``j != i`` is

* **collinear** when walls ``i`` and ``j`` lie on one infinite line (the quay's faces between
  grooves, the pillars' faces in a row): the line parameters are right, only the extent is
  joined -- harmless for the pose;
* **wrong** otherwise: a constraint that pulls the pose towards another wall's line
  (perceptual aliasing).

Also counted: landmarks per wall beyond the first (``duplicates``: a wall mapped twice,
because the drifted pose put its new sighting outside the gate of the old landmark).
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from linegraph.estimation.backends.base import BackendObserver
from linegraph.stream import LineObservation

#: Two walls are on one line when their directions differ by under 1 deg and each endpoint of
#: one lies within 5 cm of the other's line (the scenario walls are exact; this is round-off).
COLLINEAR_ANGLE = np.deg2rad(1.0)
COLLINEAR_OFFSET = 0.05


def collinear_pairs(walls: np.ndarray) -> np.ndarray:
    """``(S, S)`` bool: walls ``i`` and ``j`` lie on one infinite line (the diagonal is true)."""
    W = np.asarray(walls, dtype=float).reshape(-1, 2, 2)
    d = W[:, 1] - W[:, 0]
    u = d / np.maximum(np.linalg.norm(d, axis=1), 1e-12)[:, None]
    normal = np.stack([-u[:, 1], u[:, 0]], axis=1)
    parallel = np.abs(u @ u.T) >= np.cos(COLLINEAR_ANGLE)
    # offset of wall j's endpoints from wall i's line: |n_i . (p_j - a_i)|
    off = np.abs(np.einsum("ik,ijek->ije", normal, W[None, :, :, :] - W[:, None, None, 0, :]))
    return parallel & (off.max(axis=2) <= COLLINEAR_OFFSET)


class AssociationAudit(BackendObserver):
    """Count right / collinear / wrong associations of a run (module docstring).

    ``wall_of(observation) -> wall index or None`` is the ground truth (the world that made
    the observation); ``None`` (an observation the world did not make, e.g. a robust
    re-weighted copy) is not counted. ``events`` keeps ``(keyframe, wall, origin)`` of every
    wrong association for plots over time.
    """

    def __init__(self, walls: np.ndarray, wall_of: Callable[[LineObservation], Optional[int]]):
        self.same_line = collinear_pairs(walls)
        self.wall_of = wall_of
        self.origin: dict[int, int] = {}
        self.right = self.collinear = self.wrong = 0
        self.events: list[tuple[int, int, int]] = []

    def on_line(self, k: int, landmark_id: int, observation: LineObservation, new: bool) -> None:
        wall = self.wall_of(observation)
        if wall is None or wall < 0:
            return
        if int(landmark_id) not in self.origin:  # the creating observation sets the origin
            self.origin[int(landmark_id)] = int(wall)
            return
        origin = self.origin[int(landmark_id)]
        if origin == wall:
            self.right += 1
        elif self.same_line[wall, origin]:
            self.collinear += 1
        else:
            self.wrong += 1
            self.events.append((int(k), int(wall), int(origin)))

    def duplicates(self) -> int:
        """Landmarks beyond the first per wall (walls mapped more than once)."""
        counts = np.bincount(np.fromiter(self.origin.values(), dtype=int, count=len(self.origin)))
        return int(np.maximum(counts - 1, 0).sum()) if counts.size else 0

    def summary(self) -> dict:
        """``{"right", "collinear", "wrong", "landmarks", "duplicates"}`` counts of the run."""
        return {"right": self.right, "collinear": self.collinear, "wrong": self.wrong,
                "landmarks": len(self.origin), "duplicates": self.duplicates()}
