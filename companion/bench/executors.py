"""Where the bench's flights run: one process, a local process pool, or a Ray cluster.

Every executor calls the same top-level function on the same picklable jobs and reports each
result the moment it is back (``on_result(index, result)``, for the progress bar and the
partial ``results.csv`` a run can be resumed from); the returned list is in job order, so the
outputs do not depend on which executor ran the flights or in which order they finished.

Ray is optional (``pip install 'scp-companion[cluster]'``) and imported only for
``executor="ray"``. Each flight is one task of one CPU; a task whose worker dies (node lost,
process killed) is re-run up to ``RAY_MAX_RETRIES`` times by Ray, so its flight is not lost;
an exception raised by the flight itself is not retried (it would fail the same way).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from companion import THREAD_ENV

EXECUTORS = ("process", "ray")
RAY_MAX_RETRIES = 3
RAY_MISSING = ("the ray executor needs Ray: pip install 'scp-companion[cluster]' "
               "(or pip install 'ray>=2.9,<3')")


class ExecutorError(RuntimeError):
    """The executor cannot start (Ray missing, cluster unreachable); the message says why."""


def single_thread_numpy() -> None:
    """One BLAS/OpenMP thread per worker: the flights are the parallelism."""
    for name in THREAD_ENV:
        os.environ[name] = "1"


def run_all(fn: Callable[[Any], Any], jobs: Sequence[Any], *, executor: str = "process",
            workers: int = 1, address: str | None = None,
            cost: Callable[[Any], float] | None = None,
            on_result: Callable[[int, Any], None] | None = None) -> list[Any]:
    """``[fn(job) for job in jobs]`` on the chosen executor, in job order.

    ``workers``: processes of the pool (1: in this process), or the CPUs of the new local Ray
    instance started when Ray is not initialised yet and no ``address`` is given; ``address``:
    an existing Ray cluster (``ray.init(address=...)``, e.g. ``auto`` or ``ray://host:10001``).
    ``cost``: heavier jobs are submitted first so a run does not end on a long straggler.
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    order = sorted(range(len(jobs)), key=lambda i: -cost(jobs[i])) if cost else range(len(jobs))
    results: list[Any] = [None] * len(jobs)

    def done(i: int, result: Any) -> None:
        results[i] = result
        if on_result is not None:
            on_result(i, result)

    if executor == "ray":
        _run_ray(fn, jobs, list(order), workers, address, done)
    elif workers == 1:
        for i in range(len(jobs)):
            done(i, fn(jobs[i]))
    else:
        _run_pool(fn, jobs, list(order), workers, done)
    return results


def _run_pool(fn: Callable[[Any], Any], jobs: Sequence[Any], order: list[int], workers: int,
              done: Callable[[int, Any], None]) -> None:
    """The jobs on ``workers`` spawned processes, submitted in ``order``. Leaving early (a
    flight's exception, Ctrl-C, or SIGTERM turned into SystemExit by ``scp-bench``) kills the
    workers at once: a flight in progress would otherwise run on for minutes, orphaned. A
    worker that dies (OOM killer, segfault) fails the run with BrokenProcessPool, where
    ``multiprocessing.Pool`` would replace it and wait forever for its flight."""
    saved = {n: os.environ.get(n) for n in THREAD_ENV}
    single_thread_numpy()  # inherited by the spawned workers before they import numpy
    try:
        ctx = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                   initializer=single_thread_numpy)
        try:
            futures = {pool.submit(fn, jobs[i]): i for i in order}
            for fut in as_completed(futures):
                done(futures[fut], fut.result())
        except BaseException:
            _terminate_workers(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
    finally:
        for n, v in saved.items():
            if v is None:
                os.environ.pop(n, None)
            else:
                os.environ[n] = v


def _terminate_workers(pool: ProcessPoolExecutor) -> None:
    """SIGTERM to every worker of ``pool``: its shutdown() waits for running jobs, and has
    no way to stop them before Python 3.14's terminate_workers()."""
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.terminate()


def _run_ray(fn: Callable[[Any], Any], jobs: Sequence[Any], order: list[int], workers: int,
             address: str | None, done: Callable[[int, Any], None]) -> None:
    require("ray")
    import ray

    started = not ray.is_initialized()
    if started:
        try:
            # "local": a new instance, even when a `ray start` cluster runs on this machine
            ray.init(address=address or "local", num_cpus=None if address else workers,
                     include_dashboard=False, log_to_driver=False,
                     runtime_env={"env_vars": dict.fromkeys(THREAD_ENV, "1")})
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ExecutorError(f"cannot reach the Ray cluster at {address!r}: {exc}") from None
    try:
        task = ray.remote(num_cpus=1, max_retries=RAY_MAX_RETRIES, retry_exceptions=False)(fn)
        pending = {task.remote(jobs[i]): i for i in order}
        while pending:  # stream each result back as it finishes
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                done(pending.pop(ref), ray.get(ref))
    finally:
        if started:
            ray.shutdown()


def require(executor: str) -> None:
    """ExecutorError (saying how to install it) when the executor's engine is missing; checked
    before a run touches its outputs."""
    if executor == "ray":
        try:
            import ray  # noqa: F401
        except ModuleNotFoundError as exc:
            if exc.name != "ray":
                raise
            raise ExecutorError(RAY_MISSING) from None
