"""``linegraph bench uncertainty`` (docs/METHOD.md §6): Hough-accumulator and constant line
covariances against line-space images of known spread.

Each case is a visible line of an extraction-arena frame (:mod:`linegraph.apps.bench.arenas`)
whose returns are replaced by 100 lines sampled from ``P_T = diag(sigma_rho^2,
sigma_theta^2)``, ``sigma_rho ~ U[2, 10]`` cm, ``sigma_theta ~ U[0.3, 1.5]`` deg
(docs/METHOD.md §4.2 line-space image). The line is extracted by split and merge from every
crossed pixel weighted by its count; its covariance is estimated by the Hough-accumulator
method (category a support = the per-beam maximum, b/c = every crossed pixel) and by a
constant. The Hough scale ``s`` and the constant are tuned once on separate calibration cases
(another seed), then ``d_F`` and ``d_B`` are reported on the evaluation cases.
"""

from __future__ import annotations

import time

import numpy as np

from linegraph.apps.bench import write_figures
from linegraph.apps.bench.arenas import ARENAS, load_arena
from linegraph.apps.bench.extraction import THRESHOLD
from linegraph.frontend import extract_lines
from linegraph.frontend.sensors import MB2250
from linegraph.frontend.simulate import line_space_image, simulate_image, visible_lines
from linegraph.frontend.uncertainty import (H_EXTRACTION, bhattacharyya_distance, frobenius_distance,
                                            hough_covariance)
from linegraph.geometry import line_distance


def line_space_supports(img: np.ndarray) -> dict[str, np.ndarray]:
    """Support images of a line-space image for the Hough covariance: ``"b/c"`` every pixel
    some sampled line crosses (a line-space image has no ghosts, and its first "region" would
    break up between sparse lines), ``"a"`` the per-beam maximum only."""
    a = np.zeros(img.shape, dtype=bool)
    rows = np.flatnonzero(img.max(axis=1) > 0)
    a[rows, np.argmax(img[rows], axis=1)] = True
    return {"a": a, "b/c": img > 0}


def _uncertainty_cases(n_cases: int, seed: int):
    """Yield ``(P_T, raw Hough covs {a, bc}, seconds)`` for ``n_cases`` line-space cases."""
    rng = np.random.default_rng(seed)
    sensor = MB2250
    arenas = [load_arena(a) for a in ARENAS]
    cases = []
    tries = 0
    while len(cases) < n_cases and tries < 50 * n_cases:
        tries += 1
        segments, poses = arenas[int(rng.integers(len(arenas)))]
        pose = poses[int(rng.integers(len(poses)))]
        clean = simulate_image(segments, pose, sensor)
        vis = visible_lines(clean, segments, pose, sensor, THRESHOLD, min_beams=30, min_length=0.5)
        if not vis:
            continue
        v = vis[int(rng.integers(len(vis)))]
        s_rho = rng.uniform(0.02, 0.10)
        s_th = np.deg2rad(rng.uniform(0.3, 1.5))
        P_T = np.diag([s_rho ** 2, s_th ** 2])
        beams = clean.hit_segment == v.index
        img, _ = line_space_image((v.segment.rho, v.segment.theta), P_T, clean.bearings, clean.ranges, rng,
                                  n=100, beam_mask=beams)
        supports = line_space_supports(img)
        beam, k = np.nonzero(img)
        lines = extract_lines(clean.bearings[beam], clean.ranges[k], img[beam, k])
        if not lines:
            continue
        est = min(lines, key=lambda ln: line_distance(ln.as_array(), (v.segment.rho, v.segment.theta), H_EXTRACTION))
        t0 = time.perf_counter()
        raw = {}
        for cat in ("a", "b/c"):
            raw[cat] = hough_covariance(supports[cat], clean.bearings, clean.ranges, est.as_array(),
                                        beams=np.flatnonzero(beams))
        cases.append((P_T, raw, (time.perf_counter() - t0) / 2))
    return cases


def _scores(P_list, P_T_list):
    dF = np.array([frobenius_distance(P, T) for P, T in zip(P_list, P_T_list)])
    dB = np.array([bhattacharyya_distance(P, T) for P, T in zip(P_list, P_T_list)])
    return dF, dB


def run_uncertainty(quick: bool = False, seed: int = 0) -> dict:
    """The uncertainty benchmark (see module doc); returns rows and the tuned constants."""
    n = 20 if quick else 100
    calib = _uncertainty_cases(n, seed + 1000)
    test = _uncertainty_cases(n, seed)
    PT_cal = [c[0] for c in calib]
    PT_test = [c[0] for c in test]
    rows = {}
    tuned = {}
    scales = np.geomspace(0.002, 50.0, 177)
    for cat in ("a", "b/c"):
        # tune s once: minimise the mean d_F on the calibration cases
        cal_raw = [c[1][cat] for c in calib]
        best = min(scales, key=lambda s: float(np.mean(_scores([s * P for P in cal_raw], PT_cal)[0])))
        tuned[f"hough_scale_{cat}"] = float(best)
        dF, dB = _scores([best * c[1][cat] for c in test], PT_test)
        rows[f"Hough accumulator, {cat}"] = dict(rmse_dF=float(np.sqrt(np.mean(dF ** 2))), rmse_dB=float(np.sqrt(np.mean(dB ** 2))),
                                                 std_dF=float(np.std(dF)), std_dB=float(np.std(dB)),
                                                 ms=1e3 * float(np.mean([c[2] for c in test])))
    # constant: one (sigma_rho, sigma_theta) tuned on the calibration cases
    s_r = np.linspace(0.02, 0.10, 33)
    s_t = np.deg2rad(np.linspace(0.3, 1.5, 25))
    best_c, best_v = None, np.inf
    for a in s_r:
        for b in s_t:
            P = np.diag([a * a, b * b])
            v = float(np.mean(_scores([P] * len(PT_cal), PT_cal)[0]))
            if v < best_v:
                best_c, best_v = (a, b), v
    tuned["constant_sigma_rho_m"] = float(best_c[0])
    tuned["constant_sigma_theta_deg"] = float(np.rad2deg(best_c[1]))
    P_c = np.diag([best_c[0] ** 2, best_c[1] ** 2])
    dF, dB = _scores([P_c] * len(PT_test), PT_test)
    rows["constant"] = dict(rmse_dF=float(np.sqrt(np.mean(dF ** 2))), rmse_dB=float(np.sqrt(np.mean(dB ** 2))),
                            std_dF=float(np.std(dF)), std_dB=float(np.std(dB)), ms=0.0)
    return {"rows": rows, "tuned": tuned, "config": {"quick": quick, "seed": seed, "cases": len(test),
                                                       "calibration_cases": len(calib), "lines_per_case": 100}}


def format_uncertainty(res: dict) -> str:
    cfg, t = res["config"], res["tuned"]
    head = f"{'method':<26}{'RMSE d_F':>11}{'RMSE d_B':>10}{'STD d_F':>10}{'STD d_B':>10}{'ms/line':>9}"
    out = [f"line uncertainty: {cfg['cases']} test cases (+{cfg['calibration_cases']} calibration), 100 sampled "
           "lines each, sigma_rho ~ U[2,10] cm, sigma_theta ~ U[0.3,1.5] deg; d_F with 25 deg = 1 m", head, "-" * len(head)]
    for k, r in res["rows"].items():
        out.append(f"{k:<26}{r['rmse_dF']:>11.5f}{r['rmse_dB']:>10.4f}{r['std_dF']:>10.5f}{r['std_dB']:>10.4f}{r['ms']:>9.2f}")
    out.append(f"tuned once on the calibration cases: Hough scale a = {t['hough_scale_a']:.3g}, b/c = "
               f"{t['hough_scale_b/c']:.3g}; constant sigma_rho = {100 * t['constant_sigma_rho_m']:.1f} cm, "
               f"sigma_theta = {t['constant_sigma_theta_deg']:.2f} deg")
    rows = res["rows"]
    best_h = min((k for k in rows if k.startswith("Hough")), key=lambda k: rows[k]["rmse_dF"])
    c_better = rows["constant"]["rmse_dF"] < rows[best_h]["rmse_dF"] and rows["constant"]["rmse_dB"] < rows[best_h]["rmse_dB"]
    out.append("constant better than the Hough accumulator on both d_F and d_B (thesis finding): "
               + ("reproduced" if c_better else "NOT reproduced"))
    return "\n".join(out)


def main(args) -> int:
    """``linegraph bench uncertainty [--quick] [--seed N] [--out DIR]``."""
    res = run_uncertainty(quick=bool(getattr(args, "quick", False)), seed=int(getattr(args, "seed", 0) or 0))
    print(format_uncertainty(res))
    write_figures(getattr(args, "out", None), "uncertainty", res)
    return 0
