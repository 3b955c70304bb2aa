"""SIGINT and SIGTERM during a batch: stop starting stories, wind down, say what is left.

A signal is remembered (:class:`Stop`), not raised in the middle of the
runners' bookkeeping: nothing more is started, the stories being worked on get
a grace period to finish (:func:`grace_period`; then their workers are
terminated, :func:`terminate`), and the runner ends the batch with
:func:`stopped`: the unfinished jobs are marked "interrupted", their partial
files removed (an interrupted story leaves no stamp, so a rerun does it
again), ``summary.json`` is written, and :class:`BatchInterrupted` is raised
for the caller to report (the CLI prints the table and exits with
:attr:`BatchInterrupted.status`, 130 for SIGINT, 143 for SIGTERM).
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Sequence
from typing import Any, NoReturn

from .jobs import STAMP, Job, JobResult
from .report import write_summary

GRACE = 3.0         # seconds the stories being worked on get to finish after a stop


def grace_period() -> float:
    """``PADLC_BATCH_GRACE`` (seconds), else :data:`GRACE`."""
    try:
        return max(float(os.environ.get("PADLC_BATCH_GRACE", GRACE)), 0.0)
    except ValueError:
        return GRACE


class BatchInterrupted(Exception):
    """A batch stopped by SIGINT or SIGTERM, raised once its ``summary.json`` is
    written.  ``results``: every job's result, the unfinished ones
    "interrupted"; ``status``: the exit status a command should end with, 128 +
    the signal's number."""

    def __init__(self, signum: int, results: Sequence[JobResult]) -> None:
        self.signum = signum
        self.status = 128 + signum
        self.results = list(results)
        left = sum(r.status == "interrupted" for r in self.results)
        super().__init__(f"interrupted by {signal.Signals(signum).name}: {left} "
                         f"{'story' if left == 1 else 'stories'} not run")


class Abort(BaseException):
    """Raised in the story a serial batch is running, on SIGINT or SIGTERM."""


class Stop:
    """SIGINT and SIGTERM while a batch runs (in the main thread).  They are
    remembered, not raised in the middle of the executor's bookkeeping: the
    executor looks at ``bool(stop)`` and winds down.  A second signal ends the
    grace period at once.  While ``raising`` is set (a serial batch running a
    story in this process) the story is aborted with :class:`Abort`."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.count = 0
        self.raising = False
        self._old: dict[int, Any] = {}

    def __bool__(self) -> bool:
        return self.signum is not None

    @property
    def hurry(self) -> bool:
        return self.count > 1

    def __enter__(self) -> Stop:
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for s, old in self._old.items():
            signal.signal(s, signal.SIG_DFL if old is None else old)

    def _handle(self, signum: int, frame: Any) -> None:
        if self.signum is None:
            self.signum = signum
        self.count += 1
        if self.raising:
            self.raising = False
            raise Abort


def forget_job(job: Job) -> None:
    """Remove what an interrupted job may have left: its stamp, so that a rerun
    does it again, and the temporary file of an output its worker was writing
    when it was terminated.  Complete outputs stay (they were renamed whole)."""
    try:
        entries = list(job.folder.iterdir())
    except OSError:
        return
    for f in entries:
        if f.name == STAMP or (f.name.startswith(".") and f.name.endswith((".tmp", ".probe"))):
            try:
                f.unlink()
            except OSError:
                pass


def stopped(jobs: Sequence[Job], results: dict[int, JobResult], started: dict[int, int],
            signum: int, forget: bool = True) -> NoReturn:
    """End a stopped batch: the jobs not finished are "interrupted" (``started``:
    the attempt each job had reached; those started are forgotten), the summary
    is written, and :class:`BatchInterrupted` is raised."""
    out = []
    for i, j in enumerate(jobs):
        r = results.get(i)
        if r is None:
            if forget and i in started:
                forget_job(j)
            r = JobResult(j.story, j.name, "interrupted", attempts=started.get(i, 0))
        out.append(r)
    if jobs:
        write_summary(jobs[0].out_dir, out)
    raise BatchInterrupted(signum, out)


def worker_init() -> None:
    """Pool workers leave SIGINT to the batch: a Ctrl-C in a terminal reaches the
    whole process group, and a worker interrupted while it reads the pool's call
    queue can leave the others blocked on it for good.  SIGTERM gets its default
    action back (a forked worker inherits the batch's handler), so that
    terminating a worker ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def terminate(pool: Any) -> None:
    """End the pool's workers now: SIGTERM, then SIGKILL after a second."""
    from multiprocessing.connection import wait

    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        p.terminate()
    left = {p.sentinel: p for p in procs}
    deadline = time.monotonic() + 1.0
    while left and (remaining := deadline - time.monotonic()) > 0:
        for s in wait(list(left), remaining):
            del left[s]
    for p in left.values():
        p.kill()
