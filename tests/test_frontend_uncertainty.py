"""Covariance distances, constant and Hough-accumulator line uncertainty."""

import numpy as np
import pytest

from linegraph.apps.bench.uncertainty import line_space_supports
from linegraph.frontend.sensors import MB2250
from linegraph.frontend.simulate import line_space_image
from linegraph.frontend.uncertainty import (H_EXTRACTION, bhattacharyya_distance, constant_covariance,
                                            frobenius_distance, hough_covariance)

P = np.array([[0.0025, 0.0001], [0.0001, np.deg2rad(1.0) ** 2]])


def test_distances_vanish_for_equal_covariances():
    assert frobenius_distance(P, P) == 0.0
    assert bhattacharyya_distance(P, P) == pytest.approx(0.0, abs=1e-12)


def test_frobenius_known_value():
    A = np.diag([0.01, 0.002])
    B = np.array([[0.004, 0.001], [0.001, 0.001]])
    h = H_EXTRACTION
    expected = np.sqrt(0.006 ** 2 + (-0.002 / h) ** 2 + (0.001 / h ** 2) ** 2)
    assert frobenius_distance(A, B) == pytest.approx(expected, rel=1e-12)
    assert frobenius_distance(A, B, h=1.0) == pytest.approx(np.sqrt(0.006 ** 2 + 0.002 ** 2 + 0.001 ** 2))


def test_bhattacharyya_known_value():
    # P = 2 P_T in 2D: 0.5 ln(det(1.5 P_T) / sqrt(det(2 P_T) det(P_T))) = 0.5 ln(2.25 / 2)
    assert bhattacharyya_distance(2 * P, P) == pytest.approx(0.5 * np.log(1.125), rel=1e-12)
    assert bhattacharyya_distance(P, 2 * P) == pytest.approx(0.5 * np.log(1.125), rel=1e-12)
    with pytest.raises(ValueError):
        bhattacharyya_distance(np.zeros((2, 2)), P)


def test_constant_covariance_is_the_sensor_figure():
    C = constant_covariance(MB2250)
    np.testing.assert_allclose(C, np.diag([MB2250.sigma_rho ** 2, MB2250.sigma_theta ** 2]))


def _hough_cov(sigma_rho, sigma_theta_deg, seed, cat="b/c"):
    b, r = MB2250.bearings(), MB2250.ranges()
    mask = np.zeros(len(b), bool)
    mask[150:350] = True
    line = (5.0, 0.05)
    P_T = np.diag([sigma_rho ** 2, np.deg2rad(sigma_theta_deg) ** 2])
    img, _ = line_space_image(line, P_T, b, r, np.random.default_rng(seed), n=100, beam_mask=mask)
    return hough_covariance(line_space_supports(img)[cat], b, r, line, beams=np.flatnonzero(mask))


def test_hough_covariance_is_positive_definite_and_grows_with_the_true_spread():
    small = _hough_cov(0.02, 0.3, 0)
    large = _hough_cov(0.10, 1.5, 0)
    for R in (small, large):
        assert np.all(np.linalg.eigvalsh(R) > 0) and np.allclose(R, R.T)
    assert large[0, 0] > 3 * small[0, 0]
    assert large[1, 1] > 2 * small[1, 1]
    a = _hough_cov(0.05, 1.0, 1, cat="a")     # peaks only: a narrower region than every pixel
    bc = _hough_cov(0.05, 1.0, 1, cat="b/c")
    assert a[0, 0] < bc[0, 0]


def test_hough_covariance_of_an_empty_support_is_the_cell_floor():
    b, r = MB2250.bearings(), MB2250.ranges()
    R = hough_covariance(np.zeros((len(b), len(r)), bool), b, r, (5.0, 0.0))
    assert np.all(np.linalg.eigvalsh(R) > 0) and R[0, 0] < 1e-4
