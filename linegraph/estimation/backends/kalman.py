"""The Kalman pieces the EKF- and UKF-SLAM backends share: the linearised update with a
sparse ``H``, its round-off bound, the NIS check, and the covariance repairs (symmetrise,
eigenvalue floor, the per-keyframe state check). docs/METHOD.md §3, "Numerical safety".
"""

from __future__ import annotations

import math

import numpy as np

from linegraph.errors import DataError

#: a negative eigenvalue of a covariance no larger than this times its largest one is round-off
#: (a long run of rank-2 downdates of an ill-conditioned P accumulates ~1e-13 relative): it is
#: floored; anything larger means the covariance has lost positive definiteness for real
ROUND_OFF = 1e-9
#: the eigenvalue floor (relative to the largest eigenvalue) a round-off repair puts back: keeps
#: the condition number <= 1e12, where a Cholesky factorisation still succeeds
EIG_FLOOR = 1e-12


def symmetrise(P: np.ndarray) -> np.ndarray:
    """``(P + P^T) / 2``: the symmetric part, which round-off in a product moves ``P`` off."""
    return 0.5 * (P + P.T)


def floor_eigenvalues(P: np.ndarray, what: str = "the covariance") -> np.ndarray:
    """``P`` made positive definite when only round-off pushed it off, else a :class:`DataError`.

    With ``P = V diag(w) V^T`` (symmetrised): if ``w_min >= -ROUND_OFF w_max`` the result is
    ``V diag(max(w, EIG_FLOOR w_max)) V^T`` (eigen-clipping); otherwise the negative
    eigenvalue is real and the error names ``what``. Only called when a Cholesky factorisation
    failed -- a guard, not part of a normal step (it costs ``O(N^3)``).
    """
    w, V = np.linalg.eigh(symmetrise(P))
    scale = max(float(w[-1]), 0.0)
    if not scale > 0 or w[0] < -ROUND_OFF * scale:
        raise DataError(f"{what} is not positive definite (eigenvalues from {w[0]:.3g} to {w[-1]:.3g}, beyond "
                        "round-off); look for over-confident, inconsistent or absurd covariances in the input")
    return symmetrise((V * np.maximum(w, EIG_FLOOR * scale)) @ V.T)


def _is_pd(A: np.ndarray) -> bool:
    """Whether ``A = L L^T`` has a Cholesky factor (``A`` positive definite in floats)."""
    try:
        np.linalg.cholesky(A)
        return True
    except np.linalg.LinAlgError:
        return False


def checked_state(x: np.ndarray, P: np.ndarray, full: bool = False) -> np.ndarray:
    """``P`` after checking the state: ``x`` finite, ``P``'s diagonal finite and positive, the
    pose block and every landmark's 2x2 marginal positive definite -- ``O(N)``, run at every
    keyframe -- and with ``full``, ``P`` itself (one ``O(N^3)`` Cholesky factorisation: the
    state can hold hundreds of landmarks, so only at the end of a run). A failure within
    round-off is repaired by :func:`floor_eigenvalues`, anything worse is a :class:`DataError`."""
    if not np.isfinite(x).all():
        raise DataError("the estimate became non-finite; look for absurd values or covariances in the input")
    d = P.diagonal()
    if not np.isfinite(d).all():
        raise DataError("the covariance became non-finite; look for absurd covariances in the input")
    if _marginals_pd(P, d) and (not full or _is_pd(P)):
        return P
    P = floor_eigenvalues(P, "the state covariance")
    if full and not _is_pd(P):
        raise DataError("the state covariance is not positive definite even after the eigenvalue floor")
    return P


def _marginals_pd(P: np.ndarray, d: np.ndarray) -> bool:
    """Every variance positive, every landmark's 2x2 marginal and the pose block positive
    definite (Sylvester: leading minors ``> 0``; in floats, a keyframe's check costs ~10 us)."""
    off = P.diagonal(1)[3::2]                                  # P[rho_i, theta_i]
    if not (d.min() > 0 and (d[3::2] * d[4::2] - off * off > 0).all()):
        return False
    (a, b, c), (_, e, f), (_, _, i) = P[:3, :3].tolist()
    return a * e - b * b > 0 and a * (e * i - f * f) - b * (b * i - f * c) + c * (b * f - e * c) > 0


def kalman_update(x: np.ndarray, P: np.ndarray, cols: np.ndarray, Hc: np.ndarray, nu: np.ndarray,
                  R: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Linearised Kalman update with a sparse ``H`` (non-zero only in columns ``cols``).

    ``H = [0 .. Hc .. 0]`` (m x N), innovation ``nu = z - h(x)`` (m,), noise ``R`` (m x m)::

        S = H P H^T + R,   K = P H^T S^-1,   x' = x + K nu
        P' = (I - K H) P (I - K H)^T + K R K^T                       (Joseph form)

    The Joseph product is expanded with ``U = P H^T`` so it costs ``O(N^2 m)``, not
    ``O(N^3)``: ``P' = P - U K^T - K U^T + K S K^T``; every term is written in a symmetric
    pair, and the result is symmetrised against round-off. Returns ``(x', P', nu^T S^-1 nu)``.

    Numerically that expansion is ``P - K S K^T``: its round-off is ``~eps ||P||`` absolute,
    which an update (or a run of them) that shrinks ``P`` by many orders makes large next to
    ``P'`` -- enough to leave ``lambda_min < -ROUND_OFF lambda_max`` or a later ``S`` that is not
    positive definite. So ``P'`` gets the bound ``delta`` on that round-off
    (:func:`round_off_bound`) added to its diagonal: then ``P' >= `` the exact update of ``P``,
    which is positive semi-definite for a positive semi-definite ``P`` (and monotone in it),
    so a run of updates stays so; ``delta ~ (m + 4) u ||P||_F`` is below any variance that
    float64 can resolve next to ``lambda_max``. docs/METHOD.md §3 compares it with the Joseph
    product, a square-root form and an eigenvalue floor (``linegraph bench kalman``).

    ``S`` must be positive definite: with ``R`` positive definite it can only fail to be when
    ``P`` has lost positive definiteness along ``H``, which is reported (a :class:`DataError`),
    not repaired -- a repaired ``S`` would hide a broken ``P`` and the update would be garbage.
    """
    U = P[:, cols] @ Hc.T                       # N x m
    S = symmetrise(Hc @ U[cols] + R)
    try:
        cf = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        raise DataError("the innovation covariance S = H P H^T + R is not positive definite: the state "
                        "covariance has lost positive definiteness") from None
    # K = U S^-1 via the Cholesky factor (S symmetric PD)
    Kt = np.linalg.solve(cf.T, np.linalg.solve(cf, U.T))   # m x N
    K = Kt.T
    x = x + K @ nu
    KS = K @ S
    P_new = symmetrise(P - U @ Kt - K @ U.T + KS @ Kt)
    P_new.flat[::P_new.shape[0] + 1] += round_off_bound(P, U, Kt, KS)
    d2 = float(nu @ np.linalg.solve(S, nu))
    return x, P_new, d2


def round_off_bound(P: np.ndarray, U: np.ndarray, Kt: np.ndarray, KS: np.ndarray) -> float:
    """A bound on the 2-norm of the round-off of :func:`kalman_update`'s ``P'``.

    Each entry of ``(P - U K^T - K U^T + (K S) K^T)`` symmetrised is three length-``m`` dot
    products and four additions, so its error is at most ``gamma (|P| + 2 |U| |K|^T + |K S| |K|^T)``
    entrywise with ``gamma = (m + 4) u`` (``u = eps / 2``, Higham's ``gamma_n``); with
    ``||E||_2 <= ||E||_F`` and ``|| |A| |B| ||_F <= ||A||_F ||B||_F``::

        ||E||_2 <= gamma (||P||_F + 2 ||U||_F ||K||_F + ||K S||_F ||K||_F)

    ``||P||_F`` is one ``O(N^2)`` pass, the rest ``O(N m)``.
    """
    gamma = (Kt.shape[0] + 4) * 0.5 * np.finfo(float).eps
    return gamma * (_frobenius(P) + (2.0 * _frobenius(U) + _frobenius(KS)) * _frobenius(Kt))


def _frobenius(A: np.ndarray) -> float:
    """``||A||_F = sqrt(sum_ij A_ij^2)``."""
    return math.sqrt(float(np.vdot(A, A)))            # np.linalg.norm's checks cost more at N = 9


def check_innovation(d2: float, max_nis: float, what: str) -> None:
    """Refuse an update whose normalised innovation squared ``d2 = nu^T S^-1 nu`` exceeds
    ``max_nis`` (``filter.max_nis``) or is not finite: the filter's covariances then no longer
    describe its errors, and applying the update would only make that worse."""
    if not d2 <= max_nis:
        raise DataError(f"{what} has NIS {d2:.3g} > filter.max_nis = {max_nis:g}: the filter's "
                        "covariances no longer describe its errors; the line covariances R (or the compass "
                        "sigma, or the odometry Q) are likely over-confident")
