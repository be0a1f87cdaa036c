"""The duplicate study's helpers (linegraph.apps.studies.marina_duplicates)."""

import numpy as np
import pytest


def test_duplicate_study_helpers():
    from linegraph.stream import LineObservation
    from linegraph.geometry import Segment
    from linegraph.apps.studies.marina_duplicates import ObservationLog, angle_to

    obs = LineObservation.from_segment(Segment.from_endpoints([-1.0, 4.0], [1.0, 4.2]), np.diag([0.01, 1e-4]))
    # the line y = 4 in either form: the observation is 5.7 deg off it, from a pose at the origin
    tilt = np.rad2deg(np.arctan2(0.2, 2.0))
    assert angle_to(np.array([4.0, np.pi / 2]), np.zeros(3), obs) == pytest.approx(tilt)
    assert angle_to(np.array([-4.0, -np.pi / 2]), np.zeros(3), obs) == pytest.approx(tilt)
    log = ObservationLog()
    log.on_merge(1, 2)
    log.on_merge(0, 1)
    assert log.root(2) == 0 and log.root(5) == 5
