"""``linegraph bench filters``: our EKF/UKF-SLAM and GM-PHD update next to filterpy and Stone Soup.

Everything is measured in the same run, on the same inputs; the ratio columns are what to
read (absolute times move with the machine). Median of ``repeats`` timings each.

**EKF/UKF-SLAM step** at ``n`` = 8, 50, 200 landmarks (state ``N = 3 + 2n``): one predict with
a control ``u`` (exact arc model, ``Q`` on ``u``) and the update with ``m`` = 4 lines of known
landmarks (four-configuration residual, wrapped angles). Ours: :class:`~linegraph.estimation.backends.ekf.EKFSlam`
and :class:`~linegraph.estimation.backends.ukf.UKFSlam` (``predict`` and one ``_update_line`` per line:
association and augmentation are left out of every column alike). The baseline:
filterpy's ``UnscentedKalmanFilter`` on the same model -- same state and size, the same
vectorised motion and measurement functions (:func:`linegraph.factors.odometry.motion_batch`), the
same sigma-point spread (Merwe points, ``alpha^2 = 3/N``, ``beta = 2``, ``kappa = 0``, as our
default), circular means and wrapped residuals for every angle (without them it would not be
the same filter). Two differences, both in filterpy's favour or neutral: filterpy adds the
control noise as ``Q_x = F_u Q F_u^T`` on the pose instead of augmenting the state with
``u``; and it updates with the ``m`` lines stacked (``dim_z = 2m``, one update) where ours
updates line by line.

**GM-PHD update** for ``J`` components and ``M`` measured lines (in W, one ``R``): ours is
:func:`linegraph.estimation.mapping.phd.predict` + :func:`~linegraph.estimation.mapping.phd.update` (survival,
missed and detected terms, Kalman updates of all ``J x M`` pairs, measurement-driven
births). Stone Soup's GM-PHD: ``GaussianMixtureHypothesiser`` over a ``DistanceHypothesiser``
(Mahalanobis, every pair kept, a static ``KalmanPredictor``) and ``PHDUpdater``
(``KalmanUpdater``, linear-Gaussian identity measurement) -- its update decomposed as Stone
Soup decomposes it. The lines are drawn away from ``rho = 0`` and ``theta = +/-pi`` so the
flip-aware and the plain linear difference coincide; the posterior expected counts are
checked equal (births excluded) so both did the same update.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from linegraph.apps.bench import write_figures
from linegraph.geometry import wrap_angle
from linegraph.line_model import residual


def _median_time(fn: Callable[[], object], repeats: int, setup: Callable[[], object] | None = None) -> float:
    """Median wall time (s) of ``fn()`` over ``repeats`` calls, ``setup()`` untimed before each."""
    ts = []
    for _ in range(repeats):
        if setup is not None:
            setup()
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


# -- SLAM filters ---------------------------------------------------------------------------

def slam_problem(n: int, m: int, rng: np.random.Generator) -> dict:
    """A state with ``n`` landmark lines around the pose, an SPD covariance with correlations,
    a control and ``m`` measured lines of the first ``m`` landmarks."""

    N = 3 + 2 * n
    pose = np.array([1.0, -0.5, 0.3])
    lines = np.c_[rng.uniform(2.0, 9.0, n), rng.uniform(-np.pi, np.pi, n)]
    x = np.concatenate([pose, lines.ravel()])
    A = rng.normal(0.0, 0.02, (N, N))
    P = A @ A.T / N + np.diag(np.r_[[0.01, 0.01, 1e-3], np.tile([0.01, 1e-3], n)])
    R = np.diag([0.05 ** 2, np.deg2rad(1.0) ** 2])
    zs = []
    for j in range(m):
        h = residual(pose, lines[j], np.zeros(2))       # predicted line (rho, theta) in the form facing theta = 0
        zs.append(np.array([abs(h[0]), wrap_angle(h[1] + (np.pi if h[0] < 0 else 0.0))]) +
                  rng.normal(0.0, [0.05, np.deg2rad(1.0)]))
    return {"x": x, "P": P, "R": R, "zs": zs, "u": np.array([0.5, 0.0, np.deg2rad(2.0)]), "dt": 1.0,
            "Q": np.diag([0.05 ** 2, 0.05 ** 2, np.deg2rad(1.15) ** 2])}


def _our_step_fn(kind: str, prob: dict):
    from linegraph.estimation.backends import make_backend
    from linegraph.geometry import Segment
    from linegraph.stream import Control, LineObservation

    f = make_backend(kind)
    obs = [LineObservation(z, prob["R"], Segment(float(z[0]), float(z[1]), 1.0, 0.0)) for z in prob["zs"]]
    ctrl = Control(1.0, prob["dt"], prob["u"], prob["Q"])

    def setup():
        f.x = prob["x"].copy()
        f.P = prob["P"].copy()

    def step():
        f.predict(ctrl)
        for j, o in enumerate(obs):
            f._update_line(o, j)
            f._normalise()

    return setup, step, lambda: f.x


def _filterpy_step_fn(prob: dict):
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    from linegraph.factors.odometry import motion_batch, motion_model

    x0, P0, zs = prob["x"], prob["P"], prob["zs"]
    N, m = len(x0), len(zs)
    angles = np.r_[2, np.arange(4, N, 2)]
    z_all = np.concatenate(zs)

    def fx(x, dt, u):
        y = x.copy()
        y[:3] = motion_batch(x[None, :3], u[None], dt)[0]
        return y

    def hx(x):
        # the m predicted lines in the form facing each measurement: z + e(x)
        out = np.empty(2 * m)
        for j in range(m):
            out[2 * j:2 * j + 2] = zs[j] + residual(x[:3], x[3 + 2 * j:5 + 2 * j], zs[j])
        return out

    def circular_mean(idx):
        def mean_fn(sigmas, Wm):
            mu = Wm @ sigmas
            mu[idx] = np.arctan2(Wm @ np.sin(sigmas[:, idx]), Wm @ np.cos(sigmas[:, idx]))
            return mu
        return mean_fn

    def wrapped(idx):
        def res(a, b):
            d = np.subtract(a, b)
            d[idx] = wrap_angle(d[idx])
            return d
        return res

    z_angles = np.arange(1, 2 * m, 2)
    points = MerweScaledSigmaPoints(N, alpha=np.sqrt(3.0 / N), beta=2.0, kappa=0.0)
    ukf = UnscentedKalmanFilter(dim_x=N, dim_z=2 * m, dt=prob["dt"], hx=hx, fx=fx, points=points,
                                x_mean_fn=circular_mean(angles), z_mean_fn=circular_mean(z_angles),
                                residual_x=wrapped(angles), residual_z=wrapped(z_angles))
    _, _, Fu = motion_model(x0[:3], prob["u"], prob["dt"])
    Q = np.zeros((N, N))
    Q[:3, :3] = Fu @ prob["Q"] @ Fu.T
    R = np.kron(np.eye(m), prob["R"])

    def setup():
        ukf.x = x0.copy()
        ukf.P = P0.copy()
        ukf.Q = Q
        ukf.R = R

    def step():
        ukf.predict(u=prob["u"])
        ukf.update(z_all)

    return setup, step, lambda: ukf.x


def bench_slam(sizes=(8, 50, 200), m: int = 4, repeats: int = 20, seed: int = 0) -> list[dict]:
    rows = []
    for n in sizes:
        prob = slam_problem(n, m, np.random.default_rng([seed, n]))
        row = {"landmarks": n, "state": 3 + 2 * n, "lines": m}
        states = {}
        for name, (setup, step, state) in (("ekf", _our_step_fn("ekf", prob)), ("ukf", _our_step_fn("ukf", prob)),
                                           ("filterpy_ukf", _filterpy_step_fn(prob))):
            setup()
            step()                                   # warm-up (imports, caches), and the result to compare
            states[name] = state().copy()
            row[f"{name}_ms"] = 1e3 * _median_time(step, repeats, setup)
        # the same filter? largest state difference after one step, angles wrapped
        diff = states["ukf"] - states["filterpy_ukf"]
        diff[2] = wrap_angle(diff[2])
        diff[4::2] = wrap_angle(diff[4::2])
        row["ukf_vs_filterpy_max_dx"] = float(np.max(np.abs(diff)))
        row["filterpy_over_ukf"] = row["filterpy_ukf_ms"] / row["ukf_ms"]
        row["filterpy_over_ekf"] = row["filterpy_ukf_ms"] / row["ekf_ms"]
        rows.append(row)
    return rows


# -- GM-PHD ---------------------------------------------------------------------------------

def phd_problem(J: int, M: int, rng: np.random.Generator) -> dict:
    """``J`` components and ``M`` measurements, half of them near components, all lines with
    ``rho`` in [2, 12] and ``|theta| < 2.5`` (no form flips)."""
    means = np.c_[rng.uniform(2.0, 12.0, J), rng.uniform(-2.5, 2.5, J)]
    covs = np.tile(np.diag([0.05 ** 2, np.deg2rad(2.0) ** 2]), (J, 1, 1))
    weights = rng.uniform(0.2, 1.0, J)
    near = means[rng.integers(0, J, M // 2)] + rng.normal(0.0, [0.1, np.deg2rad(2.0)], (M // 2, 2))
    far = np.c_[rng.uniform(2.0, 12.0, M - M // 2), rng.uniform(-2.5, 2.5, M - M // 2)]
    z = np.vstack([near, far])
    R = np.diag([0.15 ** 2, np.deg2rad(2.0) ** 2])
    return {"weights": weights, "means": means, "covs": covs, "z": z, "R": R}


def _ours_phd_fn(prob: dict):
    from linegraph.estimation.mapping.phd import GaussianMixture, PHDConfig, predict, update

    cfg = PHDConfig(clutter_rate=1.0, rho_max=20.0)
    gm = GaussianMixture(prob["weights"], prob["means"], prob["covs"])
    M = len(prob["z"])
    R_w = np.tile(prob["R"], (M, 1, 1))
    p_d = np.full(len(gm), cfg.p_detection)
    out = {}

    def step():
        post, births = update(predict(gm, cfg), prob["z"], R_w, p_d, cfg)
        out["count"] = post.expected_count

    return cfg, step, out


def _stonesoup_phd_fn(prob: dict, cfg):
    from datetime import datetime

    from stonesoup.hypothesiser.distance import DistanceHypothesiser
    from stonesoup.hypothesiser.gaussianmixture import GaussianMixtureHypothesiser
    from stonesoup.measures import Mahalanobis
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.transition.linear import CombinedLinearGaussianTransitionModel, RandomWalk
    from stonesoup.predictor.kalman import KalmanPredictor
    from stonesoup.types.detection import Detection
    from stonesoup.types.state import TaggedWeightedGaussianState
    from stonesoup.updater.kalman import KalmanUpdater
    from stonesoup.updater.pointprocess import PHDUpdater

    t = datetime(2026, 1, 1)
    mm = LinearGaussian(ndim_state=2, mapping=(0, 1), noise_covar=prob["R"])
    tm = CombinedLinearGaussianTransitionModel([RandomWalk(0.0), RandomWalk(0.0)])   # a static map
    predictor = KalmanPredictor(tm)
    updater = KalmanUpdater(mm)
    hyp = GaussianMixtureHypothesiser(DistanceHypothesiser(predictor, updater, Mahalanobis(), missed_distance=np.inf,
                                                           include_all=True), order_by_detection=True)
    phd = PHDUpdater(updater, clutter_spatial_density=cfg.clutter_intensity, prob_detection=cfg.p_detection,
                     prob_survival=cfg.p_survival)
    comps = [TaggedWeightedGaussianState(m.reshape(2, 1), P, weight=w, tag=str(i), timestamp=t)
             for i, (w, m, P) in enumerate(zip(prob["weights"], prob["means"], prob["covs"]))]
    dets = {Detection(z.reshape(2, 1), timestamp=t, measurement_model=mm) for z in prob["z"]}
    out = {}

    def step():
        hypotheses = hyp.hypothesise(comps, dets, t)
        mix = phd.update(hypotheses)
        out["count"] = float(sum(c.weight for c in mix))

    return step, out


def bench_phd(cases=((20, 5), (50, 10), (100, 20)), repeats: int = 10, seed: int = 0) -> list[dict]:
    rows = []
    for J, M in cases:
        prob = phd_problem(J, M, np.random.default_rng([seed, J, M]))
        cfg, ours, out_o = _ours_phd_fn(prob)
        ss, out_s = _stonesoup_phd_fn(prob, cfg)
        ours()
        ss()
        row = {"components": J, "measurements": M, "ours_ms": 1e3 * _median_time(ours, repeats),
               "stonesoup_ms": 1e3 * _median_time(ss, max(3, repeats // 2)),
               "ours_expected_count": out_o["count"], "stonesoup_expected_count": out_s["count"]}
        row["stonesoup_over_ours"] = row["stonesoup_ms"] / row["ours_ms"]
        rows.append(row)
    return rows


# -- report -----------------------------------------------------------------------------------

def format_tables(slam: list[dict], phd: list[dict]) -> str:
    lines = ["EKF/UKF-SLAM step (predict + 4 line updates) vs filterpy UnscentedKalmanFilter on the same model",
             f"{'lmks':>5} {'N':>4} | {'EKF':>9} {'UKF':>9} {'filterpy':>10} | {'filterpy/UKF':>12} {'filterpy/EKF':>12} | {'max|dx| UKF-fp':>15}"]
    lines.append("-" * len(lines[-1]))
    for r in slam:
        lines.append(f"{r['landmarks']:>5} {r['state']:>4} | {r['ekf_ms']:>7.3f}ms {r['ukf_ms']:>7.3f}ms "
                     f"{r['filterpy_ukf_ms']:>8.2f}ms | {r['filterpy_over_ukf']:>11.1f}x {r['filterpy_over_ekf']:>11.1f}x | {r['ukf_vs_filterpy_max_dx']:>15.2e}")
    lines += ["", "GM-PHD update (survival, detection, J x M Kalman updates) vs Stone Soup GM-PHD, same measurements",
              f"{'J':>4} {'M':>4} | {'ours':>9} {'Stone Soup':>11} | {'SS/ours':>8} | {'count ours':>10} {'count SS':>9}"]
    lines.append("-" * len(lines[-1]))
    for r in phd:
        lines.append(f"{r['components']:>4} {r['measurements']:>4} | {r['ours_ms']:>7.3f}ms {r['stonesoup_ms']:>9.2f}ms | "
                     f"{r['stonesoup_over_ours']:>7.1f}x | {r['ours_expected_count']:>10.4f} {r['stonesoup_expected_count']:>9.4f}")
    return "\n".join(lines)


def main(args) -> int:
    quick = bool(getattr(args, "quick", False))
    seed = int(getattr(args, "seed", 0))
    slam = bench_slam((8, 50, 200), repeats=3 if quick else 20, seed=seed) if not quick else \
        bench_slam((8, 50), repeats=3, seed=seed)
    phd = bench_phd(((10, 4),) if quick else ((20, 5), (50, 10), (100, 20)), repeats=3 if quick else 10, seed=seed)
    print(format_tables(slam, phd))
    write_figures(getattr(args, "out", None), "filters", {"slam": slam, "phd": phd}, indent=2, announce=False)
    return 0
