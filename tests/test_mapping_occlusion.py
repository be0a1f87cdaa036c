"""Detection probability with the mapped lines as occluders (linegraph.estimation.mapping.occlusion)."""

import numpy as np

from linegraph.estimation.mapping.occlusion import occlusion_detection

FOV = np.deg2rad(90)
NONE = np.zeros((0, 2))


def test_occlusion_detection_uses_the_map_as_occluders():
    ahead = np.array([[5.0, 0.0]])                 # x = 5, in front of the sensor
    assert occlusion_detection((0, 0, 0), ahead, NONE, 0.99, 10, FOV, 0.5)[0] == 0.99
    # a wall at x = 3 in front hides it; the line itself is not its own occluder
    assert occlusion_detection((0, 0, 0), ahead, np.array([[3.0, 0.0], [5.0, 0.0]]), 0.99, 10, FOV, 0.5)[0] == 0.0
    # behind the sensor or out of range: not in view
    assert occlusion_detection((0, 0, np.pi), ahead, NONE, 0.99, 10, FOV, 0.5)[0] == 0.0
    assert occlusion_detection((0, 0, 0), np.array([[12.0, 0.0]]), NONE, 0.99, 10, FOV, 0.5)[0] == 0.0


def test_occlusion_detection_needs_min_length_visible():
    # x = 9.9 from the origin: its chord in the 10 m disc is 2 sqrt(10^2 - 9.9^2) = 2.8 m long
    far = np.array([[9.9, 0.0]])
    assert occlusion_detection((0, 0, 0), far, NONE, 0.99, 10, FOV, 2.0)[0] == 0.99
    assert occlusion_detection((0, 0, 0), far, NONE, 0.99, 10, FOV, 3.0)[0] == 0.0


def test_occlusion_detection_of_no_lines_is_empty():
    assert occlusion_detection((0, 0, 0), NONE, np.array([[3.0, 0.0]]), 0.99, 10, FOV, 0.5).shape == (0,)
