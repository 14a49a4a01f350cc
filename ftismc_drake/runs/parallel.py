"""Independent simulations in separate processes, results in submission order.

Each job is a picklable callable plus arguments; a job's result must not depend on which
process ran it, so a parallel run equals a serial one.
"""

from __future__ import annotations

import os
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Sequence


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def run_jobs(
    fn: Callable[..., Any],
    jobs: Sequence[tuple],
    *,
    workers: int | None = None,
    on_done: Callable[[int, Any], None] | None = None,
    executor: Executor | None = None,
) -> list[Any]:
    """fn(*job) for every job; with workers == 1 (and no executor) runs in this process.

    on_done(index, result) is called in this process as each job finishes (for progress bars
    and for writing each result as soon as it exists).
    executor: run the jobs on this `concurrent.futures.Executor` instead of a local process
        pool (e.g. `dask_executor()`); the caller owns it and shuts it down.
    If a job or on_done raises (or the user interrupts), the jobs not yet started are cancelled.
    """
    workers = default_workers() if workers is None else workers
    results: list[Any] = [None] * len(jobs)
    if executor is not None:
        _collect(executor, fn, jobs, results, on_done)
        return results
    if workers <= 1 or len(jobs) <= 1:
        for i, job in enumerate(jobs):
            results[i] = fn(*job)
            if on_done:
                on_done(i, results[i])
        return results
    pool = ProcessPoolExecutor(max_workers=min(workers, len(jobs)))
    try:
        _collect(pool, fn, jobs, results, on_done)
    except BaseException:
        # Without this, leaving the pool would first run every queued job to its end.
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return results


def _collect(executor: Executor, fn: Callable[..., Any], jobs: Sequence[tuple], results: list[Any],
             on_done: Callable[[int, Any], None] | None) -> None:
    futures = {executor.submit(fn, *job): i for i, job in enumerate(jobs)}
    try:
        for future in as_completed(futures):
            i = futures[future]
            results[i] = future.result()
            if on_done:
                on_done(i, results[i])
    finally:
        for future in futures:
            future.cancel()


@contextmanager
def dask_executor(address: str | None = None, workers: int | None = None) -> Iterator[Executor]:
    """A `concurrent.futures.Executor` on Dask distributed (the optional `dask` extra).

    address: a running scheduler, e.g. "tcp://scheduler:8786"; None starts a `LocalCluster` of
        `workers` single-threaded worker processes on this machine (Drake's Python systems hold
        the GIL, so one thread per process is the useful shape).
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError as err:
        raise RuntimeError('the dask backend needs Dask distributed: pip install "ftismc-drake[dask]"') from err
    if address:
        client, cluster = Client(address), None
    else:
        cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1,
                               processes=True, dashboard_address=None, host="127.0.0.1")
        client = Client(cluster)
    try:
        # pure=False: two equal jobs are still two runs; results are not cached by argument hash.
        yield client.get_executor(pure=False)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()

