"""Running a batch's jobs: in this process, on a local process pool, or on a Dask cluster.

Each runner takes the jobs and a ``report`` called with each result as it comes
(the CLI's progress), and returns the results in the jobs' order.  A failing
story does not stop the others (:func:`padlc.batch.jobs.run_job` never raises
for it).  A pool worker that dies (killed, out of memory) loses only the jobs
it had in flight: those are retried once, each alone, then reported, and the
rest go on on a fresh pool.  The same seeds give the same outputs whichever
runner runs them.  On SIGINT or SIGTERM a runner winds down and raises
:class:`padlc.batch.signals.BatchInterrupted`.

A Dask scheduler is probed before Dask's client connects (:func:`probe_scheduler`):
each step of the handshake is bounded by :data:`HANDSHAKE_TIMEOUT`, so a closed
port fails at once and a server that is silent, or speaks another protocol,
fails within seconds instead of hanging or allocating exabytes.
"""

from __future__ import annotations

import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace
from typing import Any

from ..errors import PadlcError
from .jobs import Job, JobResult, run_job, skipped, up_to_date
from .signals import Abort, Stop, forget_job, grace_period, stopped, terminate, worker_init

Report = Callable[[JobResult], None]

#: Seconds one story may take by default (``padlc batch --timeout``): a story whose
#: planning would take hours is stopped and reported, not left to stall the batch.
TIMEOUT = 3600.0


def timed_out(job: Job, seconds: float) -> JobResult:
    """The result of a story stopped at the batch's time limit."""
    return JobResult(job.story, job.name, "failed", (),
                     f"{job.story}: error: timed out after {seconds:g} s\n"
                     "  hint: a longer --timeout lets it finish; --timeout 0 sets no limit",
                     seconds={"timeout": seconds})


class _Timeout(BaseException):
    """Raised in the story a serial batch is running when its time is up."""


class _Limit:
    fired = False


@contextmanager
def _time_limit(seconds: float | None) -> Iterator[_Limit]:
    """Raise :class:`_Timeout` in this (main) thread after ``seconds`` (SIGALRM);
    nothing where there is no SIGALRM or off the main thread.  The yielded object's
    ``fired`` says whether the time ran out: an exception raised from the signal
    handler inside compiled code (numba's dispatcher) comes back as a SystemError,
    which the job reports as an internal error; ``fired`` still tells."""
    limit = _Limit()
    if not seconds or not hasattr(signal, "setitimer") or \
            threading.current_thread() is not threading.main_thread():
        yield limit
        return

    def ring(signum: int, frame: Any) -> None:
        limit.fired = True
        raise _Timeout

    old = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield limit
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def run_serial(jobs: Sequence[Job], report: Report, timeout: float | None = None
               ) -> list[JobResult]:
    """Every job in this process, one after the other; ``timeout``: seconds a job
    may take (None or 0: no limit)."""
    results: dict[int, JobResult] = {}
    started: dict[int, int] = {}
    with Stop() as stop:
        for i, j in enumerate(jobs):
            if stop:
                break
            started[i] = 1
            try:
                stop.raising = True
                with _time_limit(timeout) as limit:
                    r = run_job(j)
                if limit.fired:             # caught inside the job as another error
                    raise _Timeout
            except Abort:
                break
            except _Timeout:
                forget_job(j)
                r = timed_out(j, timeout or 0.0)
            finally:
                stop.raising = False
            results[i] = r
            report(r)
        if stop.signum is not None:
            stopped(jobs, results, started, stop.signum)
    return [results[i] for i in range(len(jobs))]


def _on_pool(jobs: Sequence[Job], todo: deque[tuple[int, int]], width: int, stop: Stop,
             grace: float, finish: Callable[[int, JobResult, int], None],
             started: dict[int, int], timeout: float | None = None
             ) -> list[tuple[int, int]]:
    """Run the (job index, attempt) pairs of ``todo`` on a fresh pool of ``width``
    workers, never more at once than there are workers: nothing waits in the
    pool's own queue, so a stop has nothing there to cancel and a lost worker
    takes only the jobs in flight with it.

    Returns when ``todo`` is done or the batch is stopped (an empty list), or
    when a worker died: then with the jobs that were in flight, lost with the
    pool.  Once stopped, the jobs in flight get ``grace`` seconds to finish;
    then their workers are terminated.  A job running longer than ``timeout``
    seconds is reported timed out and the pool is terminated (a worker cannot be
    stopped alone): the other jobs in flight are returned as lost, to be run again."""
    from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    inflight: dict[Future[JobResult], tuple[int, int]] = {}
    began: dict[Future[JobResult], float] = {}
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
                began[fut] = time.monotonic()
                started[i] = attempt
            if not inflight:
                break                           # all done, or the pool is gone
            collect(0.1)                        # short: a signal is seen soon
            broken = broken or bool(lost)
            now = time.monotonic()
            late = [f for f in inflight if timeout and now - began[f] > timeout]
            if late:
                ended = [inflight.pop(f) for f in late]
                terminate(pool)                 # then its partial files can go
                for i, attempt in ended:
                    forget_job(jobs[i])
                    finish(i, timed_out(jobs[i], timeout or 0.0), attempt)
                lost.extend(inflight.values())  # the others' workers went with the pool
                inflight.clear()
                return lost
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
             grace: float | None = None, timeout: float | None = None) -> list[JobResult]:
    """A local process pool.  When a worker dies the pool breaks and the jobs in
    flight on it are lost with it: each is run again alone, in a fresh one-worker
    pool, so that only a job that really kills its worker uses up its
    ``retries`` and is reported.  The other jobs go on, at their first attempt,
    on a fresh pool of ``workers``.  ``grace``: see :func:`grace_period`.
    ``timeout``: seconds a job may take (None or 0: no limit); a job past it is
    reported timed out, and the jobs in flight beside it are lost as above."""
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
            lost = _on_pool(jobs, todo, workers, stop, grace, finish, started, timeout)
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
                                    started, timeout):
                        break
        if stop.signum is not None:
            stopped(jobs, results, started, stop.signum)
    return [results[i] for i in range(len(jobs))]


#: Seconds to connect to a Dask scheduler and to get its first message (a loaded
#: machine can be slow to answer; a closed port fails at once whatever this is).
HANDSHAKE_TIMEOUT = 10.0
#: A Dask handshake message is small: a first frame length above this is not Dask.
_MAX_HANDSHAKE = 1 << 20


def _invalid_address(address: str, why: object) -> PadlcError:
    from ..errors import Diagnostic, InputError

    return InputError(Diagnostic("error", f"invalid Dask scheduler address '{address}': "
                                 f"{why}", hint="give the scheduler as tcp://HOST:PORT, "
                                 "e.g. tcp://10.0.0.5:8786"))


def probe_scheduler(address: str, timeout: float | None = None) -> None:
    """Check, within ``timeout`` seconds for each step, that a Dask scheduler is
    listening at ``address`` before Dask's own client is let near it: a closed
    port fails at once, a server that accepts and stays silent fails after
    ``timeout``, and one that answers but not as Dask (an HTTP or SSH server)
    fails by what it sent, instead of Dask reading its first bytes as a frame
    length ("Unable to allocate 3.07 EiB").  A Dask scheduler speaks first on a
    new connection: an 8-byte little-endian length, then its handshake."""
    import socket
    import struct

    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.comm.registry import get_backend

    from ..errors import BatchError

    timeout = HANDSHAKE_TIMEOUT if timeout is None else timeout
    try:
        scheme, loc = parse_address(address)
        get_backend(scheme)
        if scheme not in ("tcp", "tls"):
            return                      # inproc, ws, ...: Dask's client alone
        host, port = parse_host_port(loc)
    except (ValueError, TypeError) as exc:
        raise _invalid_address(address, exc) from None
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except TimeoutError:
        raise BatchError(f"cannot reach the Dask scheduler at {address}: no answer within "
                         f"{timeout:g} s") from None
    except OSError as exc:
        raise BatchError(f"cannot reach the Dask scheduler at {address}: "
                         f"{exc.strerror or exc}") from None
    with sock:
        if scheme == "tls":
            return                      # the TLS handshake comes first: Dask's to do
        sock.settimeout(timeout)
        head = b""
        try:
            while len(head) < 8:
                chunk = sock.recv(8 - len(head))
                if not chunk:
                    break
                head += chunk
        except TimeoutError:
            raise BatchError(f"no Dask scheduler at {address}: it accepted the connection "
                             f"but sent nothing within {timeout:g} s") from None
        except OSError as exc:
            raise BatchError(f"cannot reach the Dask scheduler at {address}: "
                             f"{exc.strerror or exc}") from None
    if len(head) < 8:
        raise BatchError(f"no Dask scheduler at {address}: it closed the connection")
    (size,) = struct.unpack("<Q", head)
    if not 0 < size <= _MAX_HANDSHAKE:
        shown = head.decode("ascii", "replace")
        said = f" ('{shown}...')" if shown.isprintable() else ""
        raise BatchError(f"no Dask scheduler at {address}: it answered in another "
                         f"protocol{said}")


def _dask_client(address: str) -> Any:
    from distributed import Client

    from ..errors import BatchError

    probe_scheduler(address)
    try:
        return Client(address, timeout=f"{2 * HANDSHAKE_TIMEOUT:g}s")
    except ValueError as exc:           # no port, an unknown scheme: not an address
        raise _invalid_address(address, exc) from None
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
