"""The split-and-merge pieces (docs/METHOD.md §4.4), compiled in linegraph.frontend.kernels:
beam atoms, gap cuts, end-point fit, one-pass merge; numba only once lines are extracted."""

import subprocess
import sys

import numpy as np
from hypothesis import given, settings, strategies as st

from linegraph.frontend import extract_lines, kernels
from linegraph.frontend.fitting import LineParams, beam_atoms, make_points, point_moments


def _recursive_split(x, y, lo, hi, thr, min_points):
    """The end-point fit by its recursive definition (the reference for the iterative one)."""
    if hi - lo + 1 < min_points:
        return []
    vx, vy = x[hi] - x[lo], y[hi] - y[lo]
    norm = np.hypot(vx, vy)
    px, py = x[lo:hi + 1] - x[lo], y[lo:hi + 1] - y[lo]
    d = np.abs(px * vy - py * vx) / norm if norm >= 1e-9 else np.hypot(px, py)
    k = int(np.argmax(d))
    if d[k] > thr and 0 < k < hi - lo:
        return _recursive_split(x, y, lo, lo + k, thr, min_points) + _recursive_split(x, y, lo + k, hi, thr, min_points)
    return [(lo, hi)]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=60), st.integers(2, 6), st.floats(0.01, 0.5))
def test_endpoint_fit_equals_the_recursive_definition(wiggle, min_points, thr):
    m = len(wiggle)
    x = np.linspace(0.0, 3.0, m)
    y = np.cumsum(np.asarray(wiggle)) * 0.2                      # a random polyline
    lo, hi = kernels.gap_runs(x, y, 10.0, 3)                    # one run
    got = list(zip(*(v.tolist() for v in kernels.endpoint_fit(x, y, lo, hi, thr, float(min_points)))))
    assert got == sorted(_recursive_split(x, y, 0, m - 1, thr, min_points))


def _numpy_gap_runs(x, y, max_gap, w):
    """The gap cuts by their definition with numpy: ``'same'`` moving average, stretches above."""
    gaps = np.hypot(np.diff(x), np.diff(y))
    sm = np.convolve(gaps, np.full(w, 1.0 / w), mode="same") if 1 < w <= len(gaps) else gaps
    above = np.concatenate(([False], (sm > max_gap) | (gaps > w * max_gap), [False]))
    edges = np.flatnonzero(above[1:] != above[:-1])
    cuts = [a + int(np.argmax(gaps[a:b])) for a, b in zip(edges[0::2], edges[1::2])]
    return [0] + [c + 1 for c in cuts], cuts + [len(x) - 1]


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(0.0, 0.3), min_size=2, max_size=40), st.integers(1, 6))
def test_gap_runs_equal_the_moving_average_definition(steps, window):
    x = np.cumsum(np.asarray(steps))                            # gaps around max_gap = 0.1
    y = np.zeros_like(x)
    lo, hi = kernels.gap_runs(x, y, 0.1, window)
    want_lo, want_hi = _numpy_gap_runs(x, y, 0.1, window)
    assert lo.tolist() == want_lo and hi.tolist() == want_hi


def test_beam_atom_moments_are_the_points_moments():
    rng = np.random.default_rng(4)
    b = np.repeat(np.linspace(-0.7, 0.7, 40), rng.integers(1, 6, 40))
    r = rng.uniform(0.5, 9.0, len(b))
    w = rng.uniform(0.1, 1.0, len(b))
    for weight in (None, w):
        p = make_points(b, r, weight)
        atoms = beam_atoms(p)
        M = np.add.reduceat(point_moments(p.x, p.y, weight), p.starts, axis=0)
        np.testing.assert_allclose(atoms.M, M, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(atoms.x, M[:, 1] / M[:, 0], rtol=1e-12)


def _polygon_scan(corners, n_beams=600):
    """First returns of rays from the origin on a closed polygon around it (exact, no noise)."""
    bearings = np.linspace(-np.pi * 0.49, np.pi * 0.49, n_beams)
    ranges = np.full(n_beams, np.inf)
    P = np.asarray(corners, float)
    for a, b in zip(P, np.roll(P, -1, axis=0)):
        d = np.stack([np.cos(bearings), np.sin(bearings)], 1)
        e = b - a
        den = d[:, 0] * (-e[1]) - d[:, 1] * (-e[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (a[0] * (-e[1]) - a[1] * (-e[0])) / den
            u = (d[:, 0] * a[1] - d[:, 1] * a[0]) / den
        hit = (t > 0) & (u >= 0) & (u <= 1)
        ranges = np.where(hit, np.minimum(ranges, t), ranges)
    return bearings, ranges


def test_polygon_walls_recovered_exactly():
    corners = [(2.0, -4.0), (5.0, -1.0), (5.0, 2.0), (3.0, 4.5), (-1.0, 4.5), (-1.0, -4.0)]
    b, r = _polygon_scan(corners)
    keep = np.isfinite(r)
    lines = extract_lines(b[keep], r[keep], max_incidence=np.deg2rad(85.0))
    P = np.asarray(corners, float)
    truth = []
    for a, c in zip(P, np.roll(P, -1, axis=0)):
        th = np.arctan2(a[0] - c[0], c[1] - a[1])            # normal of the edge
        rho = a @ [np.cos(th), np.sin(th)]
        truth.append((abs(rho), th + (np.pi if rho < 0 else 0.0)))
    seen = [(rho, th) for rho, th in truth if any(abs(ln.rho - rho) < 0.05 for ln in lines)]
    assert len(lines) == len(seen) >= 4                      # every line is a wall, one per wall
    for rho, th in seen:
        best = min(lines, key=lambda ln: abs(ln.rho - rho) + abs(np.angle(np.exp(1j * (ln.theta - th)))))
        assert abs(best.rho - rho) < 1e-9 and abs(np.angle(np.exp(1j * (best.theta - th)))) < 1e-9


def _groups(lines, s0, s1):
    rho = np.array([l[0] for l in lines]); th = np.array([l[1] for l in lines])
    M = np.zeros((len(lines), 7))
    for i, (rh, t) in enumerate(lines):   # moments of 11 points on each segment
        s = np.linspace(s0[i], s1[i], 11)
        x, y = rh * np.cos(t) - s * np.sin(t), rh * np.sin(t) + s * np.cos(t)
        M[i] = point_moments(x, y, None).sum(axis=0)
    count = np.full(len(lines), 11, dtype=np.int64)
    return M, rho, th, np.asarray(s0, float), np.asarray(s1, float), count, count.copy()


def _merge(groups, p=LineParams()):
    return kernels.merge_neighbours(*groups, p.merge_angle, p.merge_distance, p.merge_gap)


def test_one_pass_merge_joins_collinear_chains_only():
    # three pieces of the wall x = 3 (gaps 0.1 m), then a wall at 90 deg to it
    g = _groups([(3.0, 0.0)] * 3 + [(2.0, np.pi / 2)], [-1.0, 0.1, 1.2, -3.0], [0.0, 1.1, 2.0, 2.0])
    _, rho, theta, s0, s1, n, nb = _merge(g)
    assert len(n) == 2 and nb.tolist() == [33, 11]
    np.testing.assert_allclose([rho[0], theta[0], s0[0], s1[0]], [3.0, 0.0, -1.0, 2.0], atol=1e-9)
    rho3, theta3 = kernels.moment_lines(g[0][:3].sum(axis=0, keepdims=True))   # one fit of the summed moments
    assert rho[0] == rho3[0] and theta[0] == theta3[0]
    # a gap beyond merge_gap keeps them apart
    far = _merge(_groups([(3.0, 0.0)] * 2, [-1.0, 0.5], [0.0, 1.0]))
    assert len(far[5]) == 2


def test_group_fits_groups_in_any_label_order_like_sorted_labels():
    # Hough labels its point groups in peak order; relabelling them in bearing order changes nothing
    b, r = _polygon_scan([(2.0, -4.0), (5.0, -1.0), (5.0, 2.0), (-1.0, 2.0), (-1.0, -4.0)])
    keep = np.isfinite(r)
    atoms = beam_atoms(make_points(b[keep], r[keep], None))
    runs_lo, runs_hi = kernels.gap_runs(atoms.x, atoms.y, 0.1, 3)
    lo, hi = kernels.endpoint_fit(atoms.x, atoms.y, runs_lo, runs_hi, 0.05, 10.0)
    labels = kernels.run_labels(atoms.M, atoms.x, atoms.y, lo, hi, 0.08)
    assert len(lo) >= 3
    shuffled = np.where(labels >= 0, (len(lo) - 1) - labels, -1)   # reversed group numbers
    args = (atoms.M, atoms.x, atoms.y, atoms.bearing, atoms.n, np.arange(len(atoms.x)))
    want = kernels.group_fits(*args, labels, 0.04)
    got = kernels.group_fits(*args, shuffled, 0.04)
    assert len(want[1]) == len(lo)
    for a, c in zip(want, got):
        assert np.array_equal(a, c)


def test_extract_lines_imports_numba_only_when_it_extracts():
    code = ("import sys, numpy as np, linegraph, linegraph.apps.cli, linegraph.frontend as f; a = 'numba' in sys.modules; "
            "f.extract_lines(np.linspace(-0.5, 0.5, 20), np.full(20, 3.0)); print(a, 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "True"]


def test_read_only_input_reuses_the_compiled_kernels():
    # numba would compile (seconds) a second variant for read-only arrays; extract_lines copies them
    b, r = _polygon_scan([(2.0, -4.0), (5.0, -1.0), (5.0, 2.0), (-1.0, 2.0), (-1.0, -4.0)])
    keep = np.isfinite(r)
    b, r = b[keep], r[keep]
    w = np.linspace(0.2, 0.9, len(r))
    want = extract_lines(b, r, w)
    signatures = len(kernels.split_merge.signatures)
    for a in (b, r, w):
        a.flags.writeable = False
    got = extract_lines(b, r, w)
    assert len(kernels.split_merge.signatures) == signatures
    assert [ln.segment for ln in got] == [ln.segment for ln in want] and len(want) >= 3
