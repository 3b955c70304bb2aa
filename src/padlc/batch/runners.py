"""Running a batch's jobs: in this process, on a local process pool, or on a Dask cluster.

Each runner takes the jobs and a ``report`` called with each result as it comes
(the CLI's progress), and returns the results in the jobs' order.  A failing
story does not stop the others (:func:`padlc.batch.jobs.run_job` never raises
for it).  A pool worker that dies (killed, out of memory) loses only the jobs
it had in flight: those are retried once, each alone, then reported, and the
rest go on on a fresh pool.  The same seeds give the same outputs whichever
runner runs them.  On SIGINT or SIGTERM a runner winds down and raises
:class:`padlc.batch.signals.BatchInterrupted`.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

from .jobs import Job, JobResult, run_job, skipped, up_to_date
from .signals import Abort, Stop, grace_period, stopped, terminate, worker_init

Report = Callable[[JobResult], None]


def run_serial(jobs: Sequence[Job], report: Report) -> list[JobResult]:
    """Every job in this process, one after the other."""
    results: dict[int, JobResult] = {}
    started: dict[int, int] = {}
    with Stop() as stop:
        for i, j in enumerate(jobs):
            if stop:
                break
            started[i] = 1
            try:
                stop.raising = True
                r = run_job(j)
            except Abort:
                break
            finally:
                stop.raising = False
            results[i] = r
            report(r)
        if stop.signum is not None:
            stopped(jobs, results, started, stop.signum)
    return [results[i] for i in range(len(jobs))]


def _on_pool(jobs: Sequence[Job], todo: deque[tuple[int, int]], width: int, stop: Stop,
             grace: float, finish: Callable[[int, JobResult, int], None],
             started: dict[int, int]) -> list[tuple[int, int]]:
    """Run the (job index, attempt) pairs of ``todo`` on a fresh pool of ``width``
    workers, never more at once than there are workers: nothing waits in the
    pool's own queue, so a stop has nothing there to cancel and a lost worker
    takes only the jobs in flight with it.

    Returns when ``todo`` is done or the batch is stopped (an empty list), or
    when a worker died: then with the jobs that were in flight, lost with the
    pool.  Once stopped, the jobs in flight get ``grace`` seconds to finish;
    then their workers are terminated."""
    from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    inflight: dict[Future[JobResult], tuple[int, int]] = {}
    lost: list[tuple[int, int]] = []

    def collect(timeout: float) -> None:
        ready, _ = wait(inflight, timeout, FIRST_COMPLETED)
        for fut in ready:
            i, attempt = inflight.pop(fut)
            try:
                r = fut.result()
            except BrokenProcessPool:
                lost.append((i, attempt))
            else:
                finish(i, r, attempt)

    pool = ProcessPoolExecutor(max_workers=width, initializer=worker_init)
    try:
        broken = False
        while not stop:
            while todo and not broken and len(inflight) < width:
                i, attempt = todo.popleft()
                try:
                    fut = pool.submit(run_job, jobs[i])
                except BrokenProcessPool:       # a worker died since the last look
                    todo.appendleft((i, attempt))
                    broken = True
                    break
                inflight[fut] = (i, attempt)
                started[i] = attempt
            if not inflight:
                break                           # all done, or the pool is gone
            collect(0.1)                        # short: a signal is seen soon
            broken = broken or bool(lost)
        if stop:
            deadline = time.monotonic() + grace
            while inflight and not stop.hurry and (left := deadline - time.monotonic()) > 0:
                collect(min(left, 0.1))
            if inflight:
                terminate(pool)
            return []
        return lost
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def run_pool(jobs: Sequence[Job], workers: int, report: Report, retries: int = 1,
             grace: float | None = None) -> list[JobResult]:
    """A local process pool.  When a worker dies the pool breaks and the jobs in
    flight on it are lost with it: each is run again alone, in a fresh one-worker
    pool, so that only a job that really kills its worker uses up its
    ``retries`` and is reported.  The other jobs go on, at their first attempt,
    on a fresh pool of ``workers``.  ``grace``: see :func:`grace_period`."""
    grace = grace_period() if grace is None else grace
    results: dict[int, JobResult] = {}
    started: dict[int, int] = {}

    def finish(i: int, r: JobResult, attempts: int) -> None:
        r = replace(r, attempts=attempts)
        results[i] = r
        report(r)

    with Stop() as stop:
        todo = deque((i, 1) for i in range(len(jobs)))
        while todo and not stop:
            lost = _on_pool(jobs, todo, workers, stop, grace, finish, started)
            for i, attempt in lost:
                while not stop:
                    if attempt > retries:
                        how = f" ({attempt} attempts)" if attempt > 1 else ""
                        finish(i, JobResult(jobs[i].story, jobs[i].name, "failed", (),
                                            "a worker process died while running this "
                                            f"story{how}"), attempt)
                        break
                    attempt += 1
                    if not _on_pool(jobs, deque([(i, attempt)]), 1, stop, grace, finish,
                                    started):
                        break
        if stop.signum is not None:
            stopped(jobs, results, started, stop.signum)
    return [results[i] for i in range(len(jobs))]


def _dask_client(address: str) -> Any:
    from distributed import Client

    from ..errors import BatchError, Diagnostic, InputError

    try:
        return Client(address, timeout="20s")
    except ValueError as exc:           # no port, an unknown scheme: not an address
        raise InputError(Diagnostic("error", f"invalid Dask scheduler address '{address}': "
                                    f"{exc}", hint="give the scheduler as tcp://HOST:PORT, "
                                    "e.g. tcp://10.0.0.5:8786")) from None
    except (OSError, TimeoutError) as exc:
        raise BatchError(f"cannot reach the Dask scheduler at {address}: {exc}") from None


def run_dask(jobs: Sequence[Job], address: str, report: Report, retries: int = 1
             ) -> list[JobResult]:
    """The same jobs on a Dask distributed cluster (the scheduler at ``address``).

    A stop cancels the jobs not finished; those already running on a worker
    cannot be stopped from here and may still finish (and leave their stamp).  A
    job whose stamp is there but whose result is not is reported up to date."""
    from distributed import as_completed

    client = _dask_client(address)
    try:
        results: dict[int, JobResult] = {}
        with Stop() as stop:
            futures = client.map(run_job, list(jobs), pure=False, retries=retries)
            index = {f.key: i for i, f in enumerate(futures)}
            pending = as_completed(futures)
            while not stop and not pending.is_empty():
                ready = pending.next_batch(block=False)
                if not ready:
                    time.sleep(0.05)            # short: a signal is seen soon
                for fut in ready:
                    i = index[fut.key]
                    try:
                        r = fut.result()
                    except Exception as exc:    # a worker lost for good: the job is reported
                        r = JobResult(jobs[i].story, jobs[i].name, "failed", (),
                                      f"the cluster could not run this story: {exc!r}")
                    results[i] = r
                    report(r)
            if stop.signum is not None:
                client.cancel([f for f in futures if not f.done()])
                for i, j in enumerate(jobs):    # done on a worker, the result still on its way
                    if i not in results and (outs := up_to_date(j)) is not None:
                        results[i] = skipped(j, outs)
                stopped(jobs, results, {}, stop.signum, forget=False)
        return [results[i] for i in range(len(jobs))]
    finally:
        client.close()
