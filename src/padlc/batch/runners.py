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

On Dask a story's time limit cannot be a signal (a Dask worker runs its tasks in
threads, and only the main thread gets SIGALRM) nor a terminated pool (the
worker is shared): each story runs in a child process of the worker
(:func:`run_job_limited`), killed when its time is up and reported timed out,
and the worker goes on with the next one.
"""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace
from functools import partial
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


#: Bytes of a child's stderr kept for the message of a child that died.
_STDERR_TAIL = 2000
#: Seconds between a child's looks at its parent (a child whose worker died ends).
_ORPHAN_POLL = 1.0
_CHILD = "from padlc.batch.runners import _child_main; _child_main()"


def _child_main() -> None:
    """The child of :func:`run_job_limited`: a pickled :class:`Job` on stdin, its
    pickled :class:`JobResult` on stdout.  Anything the job prints goes to stderr
    (stdout carries the result only).  The child ends when its parent does: a
    Dask worker that is killed does not leave its stories running."""
    sys.stdout.flush()
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    # the parent's pid comes on the command line: a parent that died before this
    # line ran would otherwise be missed (getppid() would already name the reaper)
    parent = int(sys.argv[1]) if len(sys.argv) > 1 else os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(_ORPHAN_POLL)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()
    job = pickle.load(sys.stdin.buffer)
    r = run_job(job)
    pickle.dump(r, out)
    out.close()


def child_command() -> list[str]:
    """The command line of a child of :func:`run_job_limited` (this process its parent)."""
    return [sys.executable, "-c", _CHILD, str(os.getpid())]


def _child_env() -> dict[str, str]:
    """The worker's environment, with padlc's own folder first on the child's path
    (a worker may have found padlc through its sys.path, not PYTHONPATH)."""
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    path = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": here + (os.pathsep + path if path else "")}


def _kill_group(proc: subprocess.Popen[bytes]) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except OSError:
        proc.kill()


def run_job_limited(job: Job, timeout: float | None = None, retries: int = 1) -> JobResult:
    """:func:`padlc.batch.jobs.run_job` in a child process that is killed after
    ``timeout`` seconds (None or 0: no limit, the job runs in this process).

    This is how a story's time limit holds on a Dask worker: a worker thread
    cannot take SIGALRM, and a thread cannot be stopped.  A story past its time
    is reported timed out (its stamp and partial files removed, as for the local
    runners).  A child that dies (killed, out of memory) is run again up to
    ``retries`` times, as the pool does with a lost worker, then reported failed
    with the end of what it wrote to stderr."""
    if not timeout:
        return run_job(job)
    attempt = 1
    while True:
        r = _in_child(job, timeout)
        if isinstance(r, JobResult):
            return replace(r, attempts=attempt) if attempt > 1 else r
        forget_job(job)
        if attempt > retries:
            how, tail = r
            times = f", {attempt} attempts" if attempt > 1 else ""
            return JobResult(job.story, job.name, "failed", (),
                             f"the process running this story died ({how}{times})"
                             + (f":\n{tail}" if tail else ""), attempts=attempt)
        attempt += 1


def _in_child(job: Job, timeout: float) -> JobResult | tuple[str, str]:
    """One run of ``job`` in a child process: its result, or how the child died and
    the end of its stderr."""
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(child_command(), stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=err, env=_child_env(),
                                start_new_session=True)     # killed as a group
        try:
            data, _ = proc.communicate(pickle.dumps(job), timeout=timeout)
        except subprocess.TimeoutExpired:
            _kill_group(proc)
            proc.communicate()
            forget_job(job)
            return timed_out(job, timeout)
        except BaseException:
            _kill_group(proc)
            proc.wait()
            raise
        if proc.returncode == 0 and data:
            try:
                r = pickle.loads(data)
            except Exception:       # noqa: BLE001 -- a damaged result: the story failed
                r = None
            if isinstance(r, JobResult):
                return r
        err.seek(max(err.seek(0, os.SEEK_END) - _STDERR_TAIL, 0))
        tail = err.read().decode("utf-8", "replace").strip()
    code = proc.returncode
    try:
        how = f"killed by {signal.Signals(-code).name}" if code < 0 else f"exit status {code}"
    except ValueError:
        how = f"killed by signal {-code}"
    return how, tail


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


def run_dask(jobs: Sequence[Job], address: str, report: Report, retries: int = 1,
             timeout: float | None = TIMEOUT) -> list[JobResult]:
    """The same jobs on a Dask distributed cluster (the scheduler at ``address``).

    ``timeout``: seconds a job may take (None or 0: no limit); each job then runs
    in a child process of its worker (:func:`run_job_limited`), stopped and
    reported timed out when its time is up.

    A stop cancels the jobs not finished; those already running on a worker
    cannot be stopped from here and may still finish (and leave their stamp).  A
    job whose stamp is there but whose result is not is reported up to date."""
    from distributed import as_completed

    client = _dask_client(address)
    try:
        results: dict[int, JobResult] = {}
        with Stop() as stop:
            run = partial(run_job_limited, timeout=timeout or None)
            futures = client.map(run, list(jobs), pure=False, retries=retries)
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
