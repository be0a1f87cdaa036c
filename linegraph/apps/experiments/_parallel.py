"""Run independent tasks across local cores (joblib) or on an existing Dask cluster.

``run_tasks(fn, tasks, jobs=J)`` is ``[fn(*t) for t in tasks]`` with ``J`` local worker
processes (joblib's ``loky`` backend; ``J = 1`` runs in this process, ``-1`` uses every core);
``run_tasks(fn, tasks, scheduler="tcp://host:8786")`` submits the same calls to a running
``dask.distributed`` scheduler instead. Results come back in task order either way, and every
task is a pure function of its arguments (seeds included), so the two paths give identical
results. Dask is imported only when a scheduler is given (it is an optional dependency).

``progress=True`` shows a tqdm bar over the tasks on stderr (stdout stays for the tables),
advanced as each task finishes: in order for ``jobs = 1`` and joblib (its ordered generator),
in completion order for Dask (the results are still returned in task order).
"""

from __future__ import annotations

from typing import Any, Callable, Optional, Sequence

from linegraph.errors import ConfigError


def run_tasks(fn: Callable[..., Any], tasks: Sequence[tuple], jobs: int = 1, scheduler: Optional[str] = None,
              client: Any = None, progress: bool = False, desc: Optional[str] = None) -> list[Any]:
    """``[fn(*t) for t in tasks]``, in order, locally (``jobs``) or on Dask (``scheduler``/``client``).

    ``fn`` must be importable by name (a module-level function) so workers can unpickle it.
    ``client`` is an existing ``dask.distributed.Client`` (tests pass one bound to a
    ``LocalCluster``); ``scheduler`` an address to connect to (the client is closed afterwards).
    ``progress`` shows a bar over the tasks (labelled ``desc``) on stderr.
    """
    tasks = [tuple(t) for t in tasks]
    dask = client is not None or bool(scheduler)
    if not dask:
        jobs = int(jobs)
        if jobs == 0 or jobs < -1:
            raise ConfigError(f"jobs must be >= 1 or -1 (all cores), got {jobs}")
    bar = _progress_bar(progress, len(tasks), desc)
    try:
        if dask:
            return _run_dask(fn, tasks, scheduler, client, bar)
        if jobs == 1 or len(tasks) <= 1:
            return [_advance(bar, fn(*t)) for t in tasks]
        return _run_joblib(fn, tasks, jobs, bar)
    finally:
        if bar is not None:
            bar.close()


def _progress_bar(progress: bool, total: int, desc: Optional[str]):
    """A tqdm bar of ``total`` tasks on stderr, or None."""
    if not progress:
        return None
    import sys

    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="task", file=sys.stderr, mininterval=0.5, leave=False)


def _advance(bar, result):
    """``result``, after one step of ``bar`` (if any)."""
    if bar is not None:
        bar.update(1)
    return result


def _run_joblib(fn, tasks, jobs, bar) -> list:
    try:
        from joblib import Parallel, delayed
    except ModuleNotFoundError as exc:  # pragma: no cover - joblib is a declared dependency
        raise ConfigError("parallel runs need joblib: pip install joblib") from exc
    # return_as="generator" (joblib >= 1.3) yields results in task order as they are ready
    results = Parallel(n_jobs=jobs, backend="loky", return_as="generator")(delayed(fn)(*t) for t in tasks)
    return [_advance(bar, r) for r in results]


def _run_dask(fn, tasks, scheduler, client, bar):
    try:
        from dask.distributed import Client, as_completed
    except ModuleNotFoundError as exc:
        raise ConfigError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from exc
    own = client is None
    if own:
        try:
            client = Client(scheduler, timeout=30)
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"cannot reach the Dask scheduler at {scheduler!r}: {exc}") from exc
    try:
        # pure=False: identical argument tuples are still separate runs (no result sharing
        # by key), though with seeds in every tuple they never are identical.
        futures = [client.submit(fn, *t, pure=False) for t in tasks]
        if bar is not None:
            for _ in as_completed(futures):
                bar.update(1)
        return client.gather(futures)
    finally:
        if own:
            client.close()
