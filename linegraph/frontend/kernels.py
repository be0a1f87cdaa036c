"""Compiled kernels of the per-beam line extraction (docs/METHOD.md §4.4), with numba.

Split and merge works on ~500 beams per frame; as numpy calls its steps cost ~100 calls of
a few microseconds each, so the fixed cost per call, not the arithmetic, set its time. These
``@njit`` kernels are the only implementation of the steps (the modules ``fitting`` and
``split_merge`` call them); they loop over beams, runs and groups in compiled code.

This module imports numba, so only the functions that extract lines import it, on first use
(``import linegraph`` stays light). ``cache=True`` keeps the machine code in ``__pycache__``,
so the compilation (seconds) happens once per machine and source version, not per process.

Moments: anything fitted is summarised by its raw weighted moments
``M = [W, Sx, Sy, Sxx, Sxy, Syy, W2]`` (``W2 = sum w^2``); the moments of a union are the sums
of the parts' moments, so merging needs no refit over points.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_TWO_PI = 2.0 * math.pi


@njit(cache=True)
def wrap(a):
    """``a`` wrapped to ``(-pi, pi]``: ``pi - ((pi - a) mod 2 pi)`` (as ``geometry.wrap_angle``)."""
    return math.pi - (math.pi - a) % _TWO_PI


@njit(cache=True)
def moment_line(M, g):
    """Canonical ``(rho, theta)`` (``rho >= 0``, ``theta in (-pi, pi]``) of moment row ``g``.

    Centred scatter per unit weight ``cxx, cxy, cyy`` about the centroid ``(xbar, ybar)``::

        theta = 0.5 atan2(-2 cxy, cyy - cxx),   rho = xbar cos theta + ybar sin theta

    (the minor eigenvector of the scatter), flipped by pi where ``rho < 0``."""
    W = max(M[g, 0], 1e-300)
    xb, yb = M[g, 1] / W, M[g, 2] / W
    theta = 0.5 * math.atan2(-2.0 * (M[g, 4] / W - xb * yb), (M[g, 5] / W - yb * yb) - (M[g, 3] / W - xb * xb))
    rho = xb * math.cos(theta) + yb * math.sin(theta)
    if rho < 0:  # theta in [-pi/2, pi/2]: theta + pi wrapped into (-pi, pi]
        theta = theta - math.pi if theta > 0 else theta + math.pi
    return abs(rho), theta


@njit(cache=True)
def moment_lines(M):
    """:func:`moment_line` of every row: arrays ``rho, theta``."""
    G = M.shape[0]
    rho, theta = np.empty(G), np.empty(G)
    for g in range(G):
        rho[g], theta[g] = moment_line(M, g)
    return rho, theta


@njit(cache=True)
def mean_square_residual(M, g, rho, theta):
    """Weighted mean squared distance of moment row ``g``'s points from the line ``(rho, theta)``::

        e = (c^2 Sxx + 2 c s Sxy + s^2 Syy - 2 rho (c Sx + s Sy) + rho^2 W) / W

    with ``c, s = cos theta, sin theta`` and the row's sums ``W, Sx, Sy, Sxx, Sxy, Syy``."""
    W = max(M[g, 0], 1e-300)
    c, s = math.cos(theta), math.sin(theta)
    e = (c * c * M[g, 3] + 2.0 * c * s * M[g, 4] + s * s * M[g, 5]
         - 2.0 * rho * (c * M[g, 1] + s * M[g, 2]) + rho * rho * M[g, 0]) / W
    return max(e, 0.0)


@njit(cache=True)
def effective_count(M, g):
    """``n_eff = W^2 / W2`` of moment row ``g`` (its atoms, weighted)."""
    return M[g, 0] ** 2 / max(M[g, 6], 1e-300)


@njit(cache=True)
def noise_bound(sigma, n):
    """The largest mean squared residual ``n`` points of noise ``sigma`` give, short of a
    3-sigma chance: ``sigma^2 (1 + 3 sqrt(2 / n))`` (a sample variance's spread is
    ``sigma^2 sqrt(2 / n)``), so a true wall of any length passes and a bias is caught as
    soon as the points are enough to see it."""
    return sigma * sigma * (1.0 + 3.0 * math.sqrt(2.0 / max(n, 1.0)))


@njit(cache=True)
def moment_stats(M, g, theta):
    """``sigma2, n_eff, var_s, s_mean`` of moment row ``g`` fitted by the line of normal ``theta``.

    With the scatter's eigenvalues ``lambda_min <= lambda_max`` (residual and along-line
    variance per unit weight) and ``n_eff = W^2 / W2``::

        sigma2 = lambda_min n_eff / max(n_eff - 2, 1),   var_s = lambda_max,
        s_mean = -xbar sin theta + ybar cos theta
    """
    W = max(M[g, 0], 1e-300)
    xb, yb = M[g, 1] / W, M[g, 2] / W
    cxx, cxy, cyy = M[g, 3] / W - xb * xb, M[g, 4] / W - xb * yb, M[g, 5] / W - yb * yb
    disc = math.sqrt(max(0.25 * (cxx - cyy) ** 2 + cxy ** 2, 0.0))
    half_tr = 0.5 * (cxx + cyy)
    n_eff = effective_count(M, g)
    sigma2 = max(half_tr - disc, 0.0) * n_eff / max(n_eff - 2.0, 1.0)
    return sigma2, n_eff, half_tr + disc, -xb * math.sin(theta) + yb * math.cos(theta)


@njit(cache=True)
def beam_atoms(rng, weight, starts, cos_b, sin_b):
    """One atom per beam, its moments summed along the beam's ray: ``(M, x, y)``.

    ``weight`` empty: every point counts 1. With ``c, s = cos b, sin b`` of the beam's bearing
    (``cos_b, sin_b``, one per beam: numpy's vectorised ones are much cheaper than a scalar
    call per beam) and the beam's sums
    ``W = sum w``, ``R1 = sum w r``, ``R2 = sum w r^2``, ``W2 = sum w^2``::

        M = [W, c R1, s R1, c^2 R2, c s R2, s^2 R2, W2],   centroid (x, y) = (c, s) R1 / W

    (exact: a beam's points share its bearing), so the per-point work is three products and
    four sums. The centroid is the beam's representative (docs/METHOD.md §4.4 step 1): the
    point itself in category a, the mean range in b, the intensity-weighted mean range in c.
    """
    B, N = len(starts), len(rng)
    weighted = len(weight) > 0
    M, x, y = np.empty((B, 7)), np.empty(B), np.empty(B)
    for k in range(B):
        lo, hi = starts[k], starts[k + 1] if k + 1 < B else N
        W = R1 = R2 = W2 = 0.0
        for i in range(lo, hi):
            r = rng[i]
            if weighted:
                w = weight[i]
                wr = w * r
                W += w
                W2 += w * w
                R1 += wr
                R2 += wr * r
            else:
                R1 += r
                R2 += r * r
        if not weighted:
            W = W2 = float(hi - lo)
        c, s = cos_b[k], sin_b[k]
        r_bar = R1 / W
        M[k, 0], M[k, 1], M[k, 2] = W, c * R1, s * R1
        M[k, 3], M[k, 4], M[k, 5], M[k, 6] = (c * c) * R2, (c * s) * R2, (s * s) * R2, W2
        x[k], y[k] = c * r_bar, s * r_bar
    return M, x, y


@njit(cache=True)
def beam_peaks(rng, weight, starts, cos_b, sin_b, x, y):
    """Each beam's representative for the candidate steps (docs/METHOD.md §4.4 step 1): its
    strongest point (the first of equal weights) when weighted, else the atom centroid
    ``(x, y)`` (the mean range); used with ``LineParams.representative = "peak"``. The peak, not the weighted centroid: a beam of a speckled
    image has points off the wall too, and their centroid lies between the wall and them."""
    if len(weight) == 0:
        return x, y
    B, N = len(starts), len(rng)
    xr, yr = np.empty(B), np.empty(B)
    for k in range(B):
        lo, hi = starts[k], starts[k + 1] if k + 1 < B else N
        best = lo
        for i in range(lo + 1, hi):
            if weight[i] > weight[best]:
                best = i
        xr[k], yr[k] = cos_b[k] * rng[best], sin_b[k] * rng[best]
    return xr, yr


@njit(cache=True)
def unit_moments(x, y):
    """``(B, 7)`` moments of points of weight 1 each: the candidate lines fit the beams'
    representatives, one vote a beam, whatever the beam's point count or intensity."""
    B = len(x)
    M = np.empty((B, 7))
    for k in range(B):
        M[k, 0], M[k, 1], M[k, 2] = 1.0, x[k], y[k]
        M[k, 3], M[k, 4], M[k, 5], M[k, 6] = x[k] * x[k], x[k] * y[k], y[k] * y[k], 1.0
    return M


@njit(cache=True)
def gap_runs(xr, yr, max_gap, smooth_window):
    """Inclusive index runs ``lo[k] .. hi[k]`` of the bearing-ordered points between gaps.

    With raw gaps ``g_i = |p_{i+1} - p_i|`` and their centred moving average ``gbar_i``
    (window ``smooth_window``, zero beyond the ends, as numpy's ``'same'`` convolution), a
    stretch of ``gbar_i > max_gap`` or ``g_i > smooth_window max_gap`` is cut once, between the
    points of its largest raw gap (the second test catches a jump the average hides at the
    ends, where the zero padding dilutes it)."""
    m = len(xr)
    if m < 2:
        return np.zeros(min(m, 1), np.int64), np.full(min(m, 1), m - 1, np.int64)
    n = m - 1
    gaps = np.empty(n)
    for i in range(n):
        dx, dy = xr[i + 1] - xr[i], yr[i + 1] - yr[i]
        gaps[i] = math.sqrt(dx * dx + dy * dy)        # (hypot is 3x slower; no overflow here)
    w = smooth_window if 1 < smooth_window <= n else 1  # (a longer window cannot smooth)
    inv, off = 1.0 / w, (w - 1) // 2
    cuts, n_cuts = np.empty(n, np.int64), 0
    a = -1                                              # start of the current stretch
    for i in range(n + 1):
        above = False
        if i < n:
            sm = gaps[i]
            if w > 1:
                sm = 0.0
                for j in range(max(i + off - w + 1, 0), min(i + off, n - 1) + 1):
                    sm += gaps[j] * inv
            above = sm > max_gap or gaps[i] > smooth_window * max_gap
        if above and a < 0:
            a = i
        elif not above and a >= 0:
            best = a
            for j in range(a + 1, i):
                if gaps[j] > gaps[best]:
                    best = j
            cuts[n_cuts] = best                         # a cut between point best and best + 1
            n_cuts += 1
            a = -1
    lo, hi = np.empty(n_cuts + 1, np.int64), np.empty(n_cuts + 1, np.int64)
    lo[0], hi[n_cuts] = 0, m - 1
    for k in range(n_cuts):
        hi[k], lo[k + 1] = cuts[k], cuts[k] + 1
    return lo, hi


@njit(cache=True)
def endpoint_fit(xr, yr, lo, hi, split_threshold, min_points):
    """Iterative end-point fit of the runs ``lo .. hi``: split a run at its point farthest from
    the chord ``p_lo -> p_hi`` while that distance exceeds ``split_threshold``, the split point
    ending the left part and starting the right one (a corner: the assignment decides where it
    goes); parts of fewer than ``min_points`` points are dropped. Distances from the chord:
    ``|(p - p_lo) x (p_hi - p_lo)| / |p_hi - p_lo|`` (``|p - p_lo|`` for a degenerate chord).
    Depth first, left part first, so the runs come out in order."""
    m = len(xr)
    # a run splits into two sharing one point, so there are < m runs and < m + len(lo) pending
    out, n_out = np.empty((m, 2), np.int64), 0
    stack, top = np.empty((m + len(lo), 2), np.int64), 0
    for k in range(len(lo) - 1, -1, -1):
        if hi[k] - lo[k] + 1 >= min_points:
            stack[top, 0], stack[top, 1] = lo[k], hi[k]
            top += 1
    while top:
        top -= 1
        a, b = stack[top, 0], stack[top, 1]
        vx, vy = xr[b] - xr[a], yr[b] - yr[a]
        norm = math.hypot(vx, vy)
        kbest, dbest = 0, -1.0
        for i in range(a, b + 1):
            dx, dy = xr[i] - xr[a], yr[i] - yr[a]
            d = abs(dx * vy - dy * vx) / norm if norm >= 1e-9 else math.hypot(dx, dy)
            if d > dbest:
                kbest, dbest = i - a, d
        if dbest > split_threshold and 0 < kbest < b - a:
            if b - (a + kbest) + 1 >= min_points:      # right part below the left: popped later
                stack[top, 0], stack[top, 1] = a + kbest, b
                top += 1
            if kbest + 1 >= min_points:
                stack[top, 0], stack[top, 1] = a, a + kbest
                top += 1
        else:
            out[n_out, 0], out[n_out, 1] = a, b
            n_out += 1
    return out[:n_out, 0].copy(), out[:n_out, 1].copy()


@njit(cache=True)
def run_labels(M, x, y, lo, hi, max_distance):
    """Step 4 for beam atoms: a TLS line per inclusive run ``[lo, hi]`` of the moments ``M``
    (differences of cumulative moments; the atoms' weighted moments, or the representatives'
    :func:`unit_moments`), then each beam to the nearer (perpendicular distance of its
    centroid) of the lines of the first and last run containing it -- two at a split point
    shared by adjacent runs -- if closer than ``max_distance``; beams in no run get -1."""
    B, R = M.shape[0], len(lo)
    csum = M.copy()
    for i in range(1, B):
        for j in range(7):
            csum[i, j] += csum[i - 1, j]
    sums = np.empty((R, 7))
    for k in range(R):
        for j in range(7):
            sums[k, j] = csum[hi[k], j] - csum[lo[k], j] + M[lo[k], j]
    rho, theta = moment_lines(sums)
    c_lo, c_hi = np.full(B, -1, np.int64), np.full(B, -1, np.int64)
    for k in range(R):
        for i in range(lo[k], hi[k] + 1):
            c_hi[i] = k
            if c_lo[i] < 0:
                c_lo[i] = k
    ct, st = np.cos(theta), np.sin(theta)
    labels = np.full(B, -1, np.int64)
    for i in range(B):
        k0, k1 = c_lo[i], c_hi[i]
        if k1 < 0:
            continue
        d0 = abs(x[i] * ct[k0] + y[i] * st[k0] - rho[k0])
        d1 = abs(x[i] * ct[k1] + y[i] * st[k1] - rho[k1])
        if min(d0, d1) < max_distance:
            labels[i] = k1 if d1 < d0 else k0
    return labels


@njit(cache=True)
def _by_label(labels):
    """The labelled atoms (``labels >= 0``) grouped by label, each group in the atoms' order
    (a counting sort): ``(order, starts)``, group ``g`` being ``order[starts[g]:starts[g + 1]]``
    (empty for an unused label). Fewer than 2 labelled atoms: no groups."""
    G, count = 0, 0
    for lab in labels:
        if lab >= 0:
            G, count = max(G, lab + 1), count + 1
    if count < 2:
        G = 0
    starts = np.zeros(G + 1, np.int64)
    for lab in labels:
        if 0 <= lab < G:
            starts[lab + 1] += 1
    for g in range(G):
        starts[g + 1] += starts[g]
    order, fill = np.empty(starts[G], np.int64), starts[:G].copy()
    for i in range(len(labels)):
        lab = labels[i]
        if 0 <= lab < G:
            order[fill[lab]] = i
            fill[lab] += 1
    return order, starts


@njit(cache=True)
def _stable_order(keys, ok):
    """Indices ``g`` with ``ok[g]`` sorted by ``keys[g]``, ties in index order (an insertion
    sort: there are tens of groups)."""
    idx, L = np.empty(len(keys), np.int64), 0
    for g in range(len(keys)):
        if ok[g]:
            j = L
            while j > 0 and keys[idx[j - 1]] > keys[g]:
                idx[j] = idx[j - 1]
                j -= 1
            idx[j], L = g, L + 1
    return idx[:L]


@njit(cache=True)
def _add_row(A, i, B, j):
    """``A[i] += B[j]`` over the 7 moments, without a temporary."""
    for k in range(7):
        A[i, k] += B[j, k]


@njit(cache=True)
def group_fits(M, x, y, bearing, n, beam, labels, half_gate):
    """Steps 5-6: weighted TLS of every labelled group of atoms (``labels`` -1: none), the
    residual gate ``|x cos theta + y sin theta - rho| < half_gate`` and the refit of the kept
    atoms, their extent ``[s0, s1]`` along ``t = (-sin theta, cos theta)``, points ``n`` and
    beams ``nb`` (``beam`` empty: one atom per beam, else each atom's beam). Returns the
    groups of >= 2 beams and positive weight ordered by mean bearing (ties: by label), as
    ``(M, rho, theta, s0, s1, n, nb)``."""
    order, starts = _by_label(labels)
    G = len(starts) - 1
    Mg, rho, theta = np.zeros((G, 7)), np.empty(G), np.empty(G)
    s0, s1, ng, nb, mean_b = np.empty(G), np.empty(G), np.zeros(G, np.int64), np.zeros(G, np.int64), np.empty(G)
    keep = np.ones(len(order), np.bool_)
    for g in range(G):
        a, b = starts[g], starts[g + 1]
        for i in range(a, b):
            _add_row(Mg, g, M, order[i])
        rho[g], theta[g] = moment_line(Mg, g)
        c, s = math.cos(theta[g]), math.sin(theta[g])
        all_kept = True
        for i in range(a, b):
            keep[i] = abs(x[order[i]] * c + y[order[i]] * s - rho[g]) < half_gate
            all_kept &= keep[i]
        if not all_kept:                               # refit the kept atoms
            Mg[g] = 0.0
            for i in range(a, b):
                if keep[i]:
                    _add_row(Mg, g, M, order[i])
            rho[g], theta[g] = moment_line(Mg, g)
            c, s = math.cos(theta[g]), math.sin(theta[g])
        lo, hi, sb, last = np.inf, -np.inf, 0.0, -1
        for i in range(a, b):
            if keep[i]:
                j = order[i]
                t = -x[j] * s + y[j] * c
                lo, hi = min(lo, t), max(hi, t)
                ng[g] += n[j]
                sb += bearing[j]
                bj = beam[j] if len(beam) else j
                if bj != last:                         # a beam's atoms are consecutive
                    nb[g] += 1
                last = bj
        s0[g], s1[g], mean_b[g] = lo, hi, sb / max(nb[g], 1)
    out = _stable_order(mean_b, (nb >= 2) & (Mg[:, 0] > 0))
    K = len(out)
    Mo, ro, to, s0o, s1o = np.empty((K, 7)), np.empty(K), np.empty(K), np.empty(K), np.empty(K)
    no, nbo = np.empty(K, np.int64), np.empty(K, np.int64)
    for k in range(K):
        g = out[k]
        Mo[k] = 0.0
        _add_row(Mo, k, Mg, g)
        ro[k], to[k], s0o[k], s1o[k], no[k], nbo[k] = rho[g], theta[g], s0[g], s1[g], ng[g], nb[g]
    return Mo, ro, to, s0o, s1o, no, nbo


@njit(cache=True)
def merge_neighbours(M, rho, theta, s0, s1, n, nb, merge_angle, merge_distance, merge_gap, merge_sigma=0.0):
    """Step 7 in one pass over groups in bearing order: neighbours ``i, i + 1`` join when
    collinear -- normals agree (mod pi) within ``merge_angle``, each one's end points lie
    within ``merge_distance`` of the other's line, and the gap between them along ``i``'s line
    is at most ``merge_gap`` -- or, with ``merge_sigma > 0``, when within ``merge_gap`` the
    union of ``i + 1`` and the run of neighbours joined so far fits one line as well as the
    range noise allows: its residual variance (:func:`moment_stats` of the summed moments), and
    each part's mean squared distance from the union's line, within :func:`noise_bound` of
    ``merge_sigma`` (the run, not the pair: a short part at a corner would otherwise join both
    walls; each part, since a long part dilutes the union's residual). The second test holds however short the parts are (the end points and
    angle of a short noisy part scatter by more than the first test's thresholds, so that a
    wall sampled by more beams came out as more parts); runs of joined neighbours become one segment, fitted once from
    the summed moments, its extent spanning its parts' end points projected on the new line.
    End points: ``rho n + s0 t`` and ``rho n + s1 t``. Returns ``(M, rho, theta, s0, s1, n, nb)``."""
    G = len(rho)
    if G < 2:
        return M, rho, theta, s0, s1, n, nb
    c, s = np.cos(theta), np.sin(theta)
    fx, fy = rho * c, rho * s
    ex0, ey0, ex1, ey1 = fx - s0 * s, fy + s0 * c, fx - s1 * s, fy + s1 * c
    starts, C = np.empty(G + 1, np.int64), 1
    starts[0] = 0
    U = np.zeros((2, 7))                               # the current chain's moments; chain + b
    U[0] = M[0]
    for a in range(G - 1):
        b = a + 1
        near = max(max(abs(ex0[b] * c[a] + ey0[b] * s[a] - rho[a]), abs(ex0[a] * c[b] + ey0[a] * s[b] - rho[b])),
                   max(abs(ex1[b] * c[a] + ey1[b] * s[a] - rho[a]), abs(ex1[a] * c[b] + ey1[a] * s[b] - rho[b])))
        sb0, sb1 = -ex0[b] * s[a] + ey0[b] * c[a], -ex1[b] * s[a] + ey1[b] * c[a]
        gap = max(s0[a], min(sb0, sb1)) - min(s1[a], max(sb0, sb1))
        joined = (abs(wrap(2.0 * (theta[a] - theta[b]))) / 2.0 <= merge_angle and near <= merge_distance
                  and gap <= merge_gap)
        if not joined and merge_sigma > 0.0 and gap <= merge_gap:
            for k in range(7):                         # the chain so far and b
                U[1, k] = U[0, k] + M[b, k]
            rho_u, th_u = moment_line(U, 1)
            s2_u, n_u, _, _ = moment_stats(U, 1, th_u)
            # each part must lie on the union's line too: the union's residual alone is
            # diluted by a long part, so a short piece of another wall would join it
            joined = (s2_u <= noise_bound(merge_sigma, n_u)
                      and mean_square_residual(U, 0, rho_u, th_u) <= noise_bound(merge_sigma, effective_count(U, 0))
                      and mean_square_residual(M, b, rho_u, th_u) <= noise_bound(merge_sigma, effective_count(M, b)))
        if joined:
            _add_row(U, 0, M, b)
        else:
            starts[C], C = b, C + 1
            U[0] = M[b]
    if C == G:
        return M, rho, theta, s0, s1, n, nb
    starts[C] = G
    Mc, rc, tc = np.zeros((C, 7)), np.empty(C), np.empty(C)
    c0, c1, nc, nbc = np.empty(C), np.empty(C), np.zeros(C, np.int64), np.zeros(C, np.int64)
    for k in range(C):
        for g in range(starts[k], starts[k + 1]):
            _add_row(Mc, k, M, g)
            nc[k] += n[g]
            nbc[k] += nb[g]
        rc[k], tc[k] = moment_line(Mc, k)
        sk, ck = math.sin(tc[k]), math.cos(tc[k])
        lo, hi = np.inf, -np.inf
        for g in range(starts[k], starts[k + 1]):
            p0, p1 = -ex0[g] * sk + ey0[g] * ck, -ex1[g] * sk + ey1[g] * ck
            lo, hi = min(lo, min(p0, p1)), max(hi, max(p0, p1))
        c0[k], c1[k] = lo, hi
    return Mc, rc, tc, c0, c1, nc, nbc


@njit(cache=True)
def emit(M, rho, theta, s0, s1, n, nb, min_points, min_length, max_incidence):
    """Step 8: the segments of >= ``min_points`` beams and ``min_length``, seen at no more than
    ``max_incidence`` (angle between the ray to the midpoint and the normal), as rows
    ``[rho, theta, length, mid, s0, s1, n, nb, sigma2, n_eff, var_s, s_mean]``
    (:func:`moment_stats` for the last four)."""
    out = np.empty((len(rho), 12))
    L = 0
    for g in range(len(rho)):
        length, mid = s1[g] - s0[g], 0.5 * (s0[g] + s1[g])
        c, s = math.cos(theta[g]), math.sin(theta[g])
        incidence = abs(wrap(math.atan2(rho[g] * s + mid * c, rho[g] * c - mid * s) - theta[g]))
        if nb[g] >= min_points and length >= min_length and incidence <= max_incidence:
            sigma2, n_eff, var_s, s_mean = moment_stats(M, g, theta[g])
            row = (rho[g], theta[g], length, mid, s0[g], s1[g], float(n[g]), float(nb[g]), sigma2, n_eff, var_s, s_mean)
            for j in range(12):
                out[L, j] = row[j]
            L += 1
    return out[:L]


@njit(cache=True)
def finish_lines(M, x, y, bearing, n, beam, labels, params):
    """Steps 5-8 (docs/METHOD.md §4.4) for atoms labelled by group: :func:`group_fits`,
    :func:`merge_neighbours`, :func:`emit`. ``params``: ``LineParams.kernel_params``."""
    (_, min_length, _, assign_distance, merge_angle, merge_distance, merge_gap, max_incidence,
     merge_sigma, _, line_points) = params
    g = group_fits(M, x, y, bearing, n, beam, labels, 0.5 * assign_distance)
    Mg, rho, theta, s0, s1, ng, nb = merge_neighbours(*g, merge_angle, merge_distance, merge_gap, merge_sigma)
    return emit(Mg, rho, theta, s0, s1, ng, nb, line_points, min_length, max_incidence)


@njit(cache=True)
def split_merge(bearing, rng, weight, starts, cos_b, sin_b, split_threshold, smooth_window, params):
    """Split and merge from bearing-sorted points grouped by beam (``starts``; ``cos_b, sin_b``
    of every beam's bearing): beam atoms and their representatives (the atoms' centroids and
    weighted moments, or with ``peak`` in ``params`` -- ``LineParams.representative`` "peak" --
    :func:`beam_peaks` and their unit moments), :func:`gap_runs` and :func:`endpoint_fit` on the
    representatives, candidate lines with :func:`run_labels`, :func:`finish_lines`; the rows
    of :func:`emit`."""
    min_points, _, max_gap, assign_distance, _, _, _, _, _, peak, _ = params
    M, x, y = beam_atoms(rng, weight, starts, cos_b, sin_b)
    xr, yr, Mr = x, y, M                               # LineParams.representative "centroid"
    if peak > 0.0:
        xr, yr = beam_peaks(rng, weight, starts, cos_b, sin_b, x, y)
        Mr = unit_moments(xr, yr)
    lo, hi = gap_runs(xr, yr, max_gap, smooth_window)
    lo, hi = endpoint_fit(xr, yr, lo, hi, split_threshold, min_points)
    if len(lo) == 0:
        return np.empty((0, 12))
    labels = run_labels(Mr, x, y, lo, hi, assign_distance)
    B = len(starts)
    head, count = np.empty(B), np.empty(B, np.int64)   # each beam's bearing and points
    for k in range(B):
        head[k] = bearing[starts[k]]
        count[k] = (starts[k + 1] if k + 1 < B else len(rng)) - starts[k]
    return finish_lines(M, x, y, head, count, np.empty(0, np.int64), labels, params)
