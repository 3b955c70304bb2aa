"""Batch runs: many stories compiled (and rendered), on a process pool or a Dask cluster.

Each story is one *job* (:mod:`padlc.batch.jobs`).  A job's outputs go to
``OUT_DIR/<name>/`` (``name`` is the story's file stem made a plain folder name:
always inside OUT_DIR, never ``summary.json``, unique without regard to case)
together with a stamp file holding the hashes of the files the compile read
(the story, its scene and the files the scene names) and of the options (the
clip database's files: names, sizes, times; padlc's version).  A rerun skips
jobs whose stamp matches and whose outputs all exist, and redoes the rest: an
interrupted batch resumes.  Outputs an earlier run wrote and this one does not
(BVH files after ``--render`` is turned off) are removed.

The runners (:mod:`padlc.batch.runners`): :func:`run_serial` in this process,
:func:`run_pool` on a local process pool, :func:`run_dask` on a Dask
cluster.  A failing story does not stop the others: its error, the same
``file:line:col`` message the CLI prints, is recorded in ``summary.json``
(:mod:`padlc.batch.report`).  A worker that dies (killed, out of memory) loses
only the jobs it had in flight: those are retried once, each alone, then
reported, and the rest go on on a fresh pool.  The same seeds give the same
outputs whether jobs run serially, on the pool or on the cluster.

A story may take at most ``timeout`` seconds (``padlc batch --timeout``, default
:data:`TIMEOUT`, an hour): then it is stopped (its pool worker terminated, or, in
a serial batch, interrupted by SIGALRM; on a Dask cluster, its child process on
the worker killed: :func:`padlc.batch.runners.run_job_limited`) and reported
failed, "timed out".

SIGINT and SIGTERM stop a batch (:mod:`padlc.batch.signals`): nothing more is
started, the stories being worked on get a short grace period to finish (then
their workers are terminated), ``summary.json`` is written with the unfinished
jobs marked "interrupted", and the runner raises :class:`BatchInterrupted`,
which carries the results and the exit status for a command to end with, 130
(SIGINT) or 143 (SIGTERM).  An interrupted story leaves no stamp, so a rerun
does it again.  ``PADLC_BATCH_GRACE`` sets the grace period (seconds, default
3).
"""

from __future__ import annotations

from .jobs import (
    STAMP,
    SUMMARY,
    Job,
    JobResult,
    check_database,
    job_key,
    make_jobs,
    run_job,
    up_to_date,
)
from .report import Progress, first_error, summary_table, write_summary
from .runners import TIMEOUT, Report, run_dask, run_pool, run_serial, timed_out
from .signals import GRACE, BatchInterrupted, grace_period

__all__ = ["GRACE", "STAMP", "SUMMARY", "TIMEOUT", "BatchInterrupted", "Job", "JobResult", "Progress",
           "Report", "check_database", "first_error", "grace_period", "job_key", "make_jobs",
           "run_dask", "run_job", "run_pool", "run_serial", "summary_table", "timed_out",
           "up_to_date",
           "write_summary"]
