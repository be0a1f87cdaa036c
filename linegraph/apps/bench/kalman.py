"""``linegraph bench kalman``: forms of the Kalman covariance update on ill-conditioned priors.

**Accuracy.** Each draw (seeds ``seed .. seed + draws - 1``): ``N = 9``,
``P = Q diag(logspace(-14, 4, 9)) Q^T`` with ``Q`` a random orthogonal matrix (condition number
1e18: beyond float64, whose round-off of ``eps ||P|| ~ 2e-12`` already swamps the smallest
eigenvalues), then 20 updates of columns ``[0, 1, 2, 5, 6]`` with ``Hc`` random normal 2x5,
``nu`` random normal and ``R = diag(1e-10, 1e-12)`` -- the largest eigenvalue falls from 1e4
to ~1e-6, so what was round-off at the start is no longer small. Counted per form: draws that
raised, draws where some step left ``lambda_min < -1e-9 lambda_max`` (the filters'
``ROUND_OFF``), and the worst ``lambda_min / lambda_max`` seen.

**Cost.** One update (``m = 2``, the 5 columns of a pose and a landmark) of a well-conditioned
``N x N`` state, fastest of ``repeats``; the ratio to today's expanded-Joseph form is what to read.

The forms:

* ``expanded``: ``P - U K^T - K U^T + K S K^T`` with ``U = P H^T`` -- algebraically Joseph,
  numerically ``P - K S K^T``: ``O(N^2 m)`` (the library's form before the inflation);
* ``joseph``: ``(I - K H) P (I - K H)^T + K R K^T`` as two sparse products, ``O(N^2 m)``;
* ``sqrt-qr``: array square root -- ``P = L L^T`` (``eigh``, negative eigenvalues clipped to 0),
  QR of ``[[R^1/2, H L], [0, L]]``, ``P' = L' L'^T``: ``O(N^3)``;
* ``floor-always``: ``expanded`` then the eigenvalue floor (:func:`floor_eigenvalues`) every
  update, ``O(N^3)``;
* ``cholesky-guard``: ``expanded``, then a Cholesky factorisation of ``P'`` (a certificate of
  ``lambda_min >= -O(N eps) lambda_max``) and the eigenvalue floor only if it fails, ``O(N^3 / 3)``;
* ``inflated`` (the library's :func:`kalman_update`): ``expanded`` with the bound on its own
  round-off (:func:`~linegraph.estimation.backends.kalman.round_off_bound`) added to the
  diagonal, ``O(N^2 m)``.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from linegraph.apps.bench import write_figures
from linegraph.estimation.backends.kalman import ROUND_OFF, floor_eigenvalues, kalman_update, symmetrise
from linegraph.errors import DataError

COLS = np.array([0, 1, 2, 5, 6])


def _gain(P, cols, Hc, nu, R):
    """``U = P H^T``, ``S``, ``K`` as :func:`kalman_update` forms them; the NIS ``nu^T S^-1 nu``
    it also returns is computed (and dropped) so every form does the same work besides ``P'``."""
    U = P[:, cols] @ Hc.T
    S = symmetrise(Hc @ U[cols] + R)
    try:
        cf = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        raise DataError("the innovation covariance S = H P H^T + R is not positive definite") from None
    K = np.linalg.solve(cf.T, np.linalg.solve(cf, U.T)).T
    np.linalg.solve(S, nu)
    return U, S, K


def expanded(x, P, cols, Hc, nu, R):
    U, S, K = _gain(P, cols, Hc, nu, R)
    return x + K @ nu, symmetrise(P - U @ K.T - K @ U.T + (K @ S) @ K.T)


def joseph(x, P, cols, Hc, nu, R):
    U, _, K = _gain(P, cols, Hc, nu, R)
    W = P - K @ U.T                                     # (I - K H) P
    return x + K @ nu, symmetrise(W - (W[:, cols] @ Hc.T) @ K.T + K @ R @ K.T)


def sqrt_qr(x, P, cols, Hc, nu, R):
    w, V = np.linalg.eigh(symmetrise(P))
    L = V * np.sqrt(np.maximum(w, 0.0))
    N, m = len(x), len(nu)
    pre = np.zeros((m + N, m + N))
    pre[:m, :m] = np.linalg.cholesky(R)
    pre[:m, m:] = Hc @ L[cols]
    pre[m:, m:] = L
    post = np.linalg.qr(pre.T, mode="r").T              # [[S^1/2, 0], [K S^1/2, L']]
    K = np.linalg.solve(post[:m, :m].T, post[m:, :m].T).T
    np.linalg.solve(post[:m, :m] @ post[:m, :m].T, nu)                 # the NIS, as everywhere
    Ln = post[m:, m:]
    return x + K @ nu, Ln @ Ln.T


def floor_always(x, P, cols, Hc, nu, R):
    x, P = expanded(x, P, cols, Hc, nu, R)
    return x, floor_eigenvalues(P, "the updated covariance")


def cholesky_guard(x, P, cols, Hc, nu, R):
    x, P = expanded(x, P, cols, Hc, nu, R)
    try:
        np.linalg.cholesky(P)
        return x, P
    except np.linalg.LinAlgError:
        return x, floor_eigenvalues(P, "the updated covariance")


def inflated(x, P, cols, Hc, nu, R):
    x, P, _ = kalman_update(x, P, cols, Hc, nu, R)
    return x, P


FORMS: dict[str, Callable] = {"expanded": expanded, "joseph": joseph, "sqrt-qr": sqrt_qr,
                              "floor-always": floor_always, "cholesky-guard": cholesky_guard,
                              "inflated": inflated}


def ill_conditioned_draw(rng: np.random.Generator, update: Callable, steps: int = 20) -> float:
    """The worst ``lambda_min / lambda_max`` over ``steps`` updates of one draw (module docstring)."""
    N = 9
    Q, _ = np.linalg.qr(rng.normal(size=(N, N)))
    P = symmetrise((Q * np.logspace(-14, 4, N)) @ Q.T)
    x = np.zeros(N)
    worst = np.inf
    for _ in range(steps):
        Hc = rng.normal(size=(2, 5))
        x, P = update(x, P, COLS, Hc, rng.normal(size=2), np.diag([1e-10, 1e-12]))[:2]
        w = np.linalg.eigvalsh(P)
        worst = min(worst, w[0] / w[-1])
    return worst


def accuracy(update: Callable, draws: int, seed: int) -> dict:
    raised, below, worst = 0, 0, np.inf
    for s in range(seed, seed + draws):
        try:
            r = ill_conditioned_draw(np.random.default_rng(s), update)
        except DataError:
            raised += 1
            continue
        below += r < -ROUND_OFF
        worst = min(worst, r)
    return {"raised": raised, "below_round_off": int(below), "worst_relative_lambda_min": float(worst)}


def cost_ms(N: int, repeats: int, seed: int) -> dict[str, float]:
    """Fastest of ``repeats`` timings (ms) of one update per form, the forms interleaved so a
    shared machine's load falls on all alike."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(N, N))
    P = A @ A.T / N + 0.1 * np.eye(N)
    args = (np.zeros(N), P, COLS, rng.normal(size=(2, 5)), rng.normal(size=2), np.diag([1e-2, 1e-3]))
    best = {name: np.inf for name in FORMS}
    for _ in range(repeats):
        for name, update in FORMS.items():
            t0 = time.perf_counter()
            update(*args)
            best[name] = min(best[name], time.perf_counter() - t0)
    return {name: 1e3 * t for name, t in best.items()}


def main(args) -> int:
    quick = bool(getattr(args, "quick", False))
    seed = int(getattr(args, "seed", 0))
    draws, sizes, repeats = (30, (9, 50), 5) if quick else (300, (9, 50, 200), 200)
    rows = [{"form": name, **accuracy(f, draws, seed)} for name, f in FORMS.items()]
    for N in sizes:
        for row, ms in zip(rows, cost_ms(N, repeats, seed).values()):
            row[f"ms_N{N}"] = ms
    base = rows[0]
    print(f"Kalman covariance update: {draws} ill-conditioned draws (seeds {seed}..{seed + draws - 1}); "
          f"cost of one update (m = 2) relative to '{base['form']}'")
    head = f"{'form':>14} | {'raised':>6} {'<-1e-9':>6} {'worst':>9} | " + " ".join(f"{'N=' + str(N):>16}" for N in sizes)
    print(head + "\n" + "-" * len(head))
    for r in rows:
        cost = " ".join(f"{r[f'ms_N{N}']:>7.3f}ms {r[f'ms_N{N}'] / base[f'ms_N{N}']:>6.1f}x" for N in sizes)
        print(f"{r['form']:>14} | {r['raised']:>6} {r['below_round_off']:>6} {r['worst_relative_lambda_min']:>9.2g} | {cost}")
    write_figures(getattr(args, "out", None), "kalman", rows, indent=2, announce=False)
    return 0


if __name__ == "__main__":
    import argparse

    raise SystemExit(main(argparse.Namespace(quick=False, seed=0, out=None)))
