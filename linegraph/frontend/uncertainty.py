"""Line uncertainty (docs/METHOD.md §4.5): constant per sensor, Hough-accumulator region growing, and
the distances used to compare covariances.

All covariances are 2x2 over ``(rho, theta)`` in the head frame (m^2, m rad, rad^2).

Hough-accumulator method. Around an extracted line, lay a fine grid of cells
``(rho_i, theta_j)``. A cell's *overlap ratio* is the fraction of the support beams where the
cell's line, ``r = rho_i / cos(b - theta_j)``, lands on a non-zero pixel of the support image
(category a: the per-beam peaks; b/c: the whole first-peak regions). Start at the cell of
highest ratio (the winner), grow over 4-connected cells whose ratio is at least
``overlap_fraction`` (0.52) of the winner's, and set ``R = scale * cov`` of the grown cells'
``(rho, theta)`` plus the cell quantisation variance ``diag(rho_res^2, theta_res^2) / 12``
(so a one-cell region still gives a positive-definite matrix).

Distances between an estimate ``P`` and the truth ``P_T`` (``Pd = P - P_T``, ``h`` the angle
counted as one metre)::

    d_F = sqrt(Pd00^2 + ((Pd01 + Pd10) / h)^2 + (Pd11 / h^2)^2)
    d_B = 0.5 ln( det((P + P_T) / 2) / sqrt(det P det P_T) )
"""

from __future__ import annotations

import numpy as np

from linegraph.frontend.sensors import MB2250, SonarModel

H_EXTRACTION = float(np.deg2rad(25.0))


def constant_covariance(sensor: SonarModel = MB2250) -> np.ndarray:
    """``diag(sigma_rho^2, sigma_theta^2)`` of the sensor (the thesis's better, free choice)."""
    return np.diag([sensor.sigma_rho ** 2, sensor.sigma_theta ** 2])


def frobenius_distance(P, P_T, h: float = H_EXTRACTION) -> float:
    """``d_F`` (m^2-equivalent units, ``h`` rad = 1 m); 0 iff ``P == P_T``."""
    Pd = np.asarray(P, dtype=float) - np.asarray(P_T, dtype=float)
    return float(np.sqrt(Pd[0, 0] ** 2 + ((Pd[0, 1] + Pd[1, 0]) / h) ** 2 + (Pd[1, 1] / h ** 2) ** 2))


def bhattacharyya_distance(P, P_T) -> float:
    """Covariance part of the Bhattacharyya distance; 0 iff ``P == P_T``; needs both PD."""
    P = np.asarray(P, dtype=float)
    P_T = np.asarray(P_T, dtype=float)
    d1, d2 = np.linalg.det(P), np.linalg.det(P_T)
    if not (d1 > 0 and d2 > 0):
        raise ValueError("Bhattacharyya distance needs positive-definite covariances")
    return float(0.5 * np.log(np.linalg.det(0.5 * (P + P_T)) / np.sqrt(d1 * d2)))


def overlap_ratios(support: np.ndarray, bearings, ranges, rho_c: np.ndarray, theta_c: np.ndarray,
                   beams: np.ndarray) -> np.ndarray:
    """Overlap ratio of every cell line ``(rho_c[i], theta_c[j])`` over the beams ``beams``.

    ``support``: boolean polar image (beams x bins). Returns ``(len(rho_c), len(theta_c))``.
    """
    bearings = np.asarray(bearings, dtype=float)
    ranges = np.asarray(ranges, dtype=float)
    res = ranges[1] - ranges[0]
    b = bearings[beams]
    c = np.cos(b[None, :] - theta_c[:, None])                          # (T, B)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = rho_c[:, None, None] / c[None, :, :]                        # (R, T, B)
    k = np.floor((r - ranges[0]) / res + 0.5)
    valid = (c[None] > 1e-6) & (k >= 0) & (k < len(ranges))
    kk = np.where(valid, k, 0).astype(int)
    hit = valid & support[beams[None, None, :], kk]
    return hit.mean(axis=2)


def hough_covariance(support: np.ndarray, bearings, ranges, line, beams: np.ndarray | None = None,
                     rho_res: float = 0.01, theta_res: float = float(np.deg2rad(0.2)),
                     rho_window: float = 0.4, theta_window: float = float(np.deg2rad(8.0)),
                     overlap_fraction: float = 0.52, scale: float = 1.0) -> np.ndarray:
    """Covariance of ``line = (rho, theta)`` by region growing in a local accumulator.

    ``support`` is the boolean (or non-zero) polar image of the line's returns; ``beams``
    the beam indices to score (default: every beam with a support pixel within
    ``rho_window`` of the line). ``scale`` is the factor ``s`` tuned once per category.
    """
    from scipy import ndimage

    support = np.asarray(support) > 0
    bearings = np.asarray(bearings, dtype=float)
    ranges = np.asarray(ranges, dtype=float)
    rho0, th0 = float(line[0]), float(line[1])
    if beams is None:
        c = np.cos(bearings - th0)
        with np.errstate(divide="ignore", invalid="ignore"):
            r_line = np.where(c > 1e-6, rho0 / c, np.inf)
        near = np.abs(ranges[None, :] - r_line[:, None]) < rho_window
        beams = np.flatnonzero((support & near).any(axis=1))
    beams = np.asarray(beams, dtype=int)
    floor = np.diag([rho_res ** 2, theta_res ** 2]) / 12.0
    if len(beams) == 0:
        return floor * scale
    n_r = int(round(rho_window / rho_res))
    n_t = int(round(theta_window / theta_res))
    rho_c = rho0 + rho_res * np.arange(-n_r, n_r + 1)
    theta_c = th0 + theta_res * np.arange(-n_t, n_t + 1)
    ratio = overlap_ratios(support, bearings, ranges, rho_c, theta_c, beams)
    best = ratio.max()
    if best <= 0:
        return floor * scale
    # winner: highest ratio, ties broken towards the extracted line (the grid centre)
    ii, jj = np.nonzero(ratio == best)
    w = int(np.argmin((ii - n_r) ** 2 + (jj - n_t) ** 2))
    wi, wj = ii[w], jj[w]
    labels, _ = ndimage.label(ratio >= overlap_fraction * best)   # default structure: 4-connected
    ri, tj = np.nonzero(labels == labels[wi, wj])
    if len(ri) < 2:
        return floor * scale
    cells = np.column_stack([rho_c[ri], theta_c[tj]])
    return scale * (np.cov(cells, rowvar=False) + floor)
