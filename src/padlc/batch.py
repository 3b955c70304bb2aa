"""Batch runs: many stories compiled (and rendered), on a process pool or a Dask cluster.

Each story is one *job*.  A job's outputs go to ``OUT_DIR/<name>/`` (``name`` is
the story's file stem, made unique when two stories share one) together with a
stamp file holding a hash of everything the outputs depend on: the story's
bytes, its scene file's bytes, the clip database's files (names, sizes, times),
the options and padlc's version.  A rerun skips jobs whose stamp matches and
whose outputs all exist, and redoes the rest: an interrupted batch resumes.

A failing story does not stop the others: its error, the same
``file:line:col`` message the CLI prints, is recorded in ``summary.json``.  A
worker that dies (killed, out of memory) loses only the jobs it had in flight:
those are retried once, each alone, then reported, and the rest go on on a
fresh pool.  The same seeds give the same outputs whether jobs run serially, on
the pool or on the cluster.

SIGINT and SIGTERM stop a batch: nothing more is started, the stories being
worked on get a short grace period to finish (then their workers are
terminated), ``summary.json`` and the table are written with the unfinished
jobs marked "interrupted", and the executor raises :class:`Interrupted`, whose
exit status is 130 (SIGINT) or 143 (SIGTERM).  An interrupted story leaves no
stamp, so a rerun does it again.  ``PADLC_BATCH_GRACE`` sets the grace period
(seconds, default 3).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import signal
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, NoReturn

STAMP = ".padlc-stamp"
SUMMARY = "summary.json"
GRACE = 3.0         # seconds the stories being worked on get to finish after a stop


def grace_period() -> float:
    """``PADLC_BATCH_GRACE`` (seconds), else :data:`GRACE`."""
    try:
        return max(float(os.environ.get("PADLC_BATCH_GRACE", GRACE)), 0.0)
    except ValueError:
        return GRACE


@dataclass(frozen=True, slots=True)
class Job:
    story: str                   # path as given
    name: str                    # output sub-folder
    out_dir: str
    render: bool = False
    bvh_db: str | None = None
    seed: int = 0

    @property
    def folder(self) -> Path:
        return Path(self.out_dir) / self.name


@dataclass(frozen=True, slots=True)
class JobResult:
    story: str
    name: str
    status: str                  # "ok", "skipped" (up to date), "failed" or "interrupted"
    outputs: tuple[str, ...] = ()
    error: str | None = None
    seconds: dict[str, float] = field(default_factory=dict)
    quality: tuple[dict[str, Any], ...] = ()
    attempts: int = 1            # 0: interrupted before it started
    warnings: tuple[str, ...] = ()   # rendered warning diagnostics, as the CLI prints them

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["outputs"] = list(self.outputs)
        d["quality"] = list(self.quality)
        d["warnings"] = list(self.warnings)
        return d


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("padlc")
    except PackageNotFoundError:
        return "0+unknown"


def _file_digest(h: Any, path: Path) -> None:
    try:
        h.update(path.read_bytes())
    except OSError:
        h.update(b"<missing>")


def job_key(job: Job) -> str:
    """The hash of everything the job's outputs depend on."""
    h = hashlib.sha256()
    h.update(repr((job.render, job.bvh_db, job.seed, _version())).encode())
    story = Path(job.story)
    _file_digest(h, story)
    try:
        text = story.read_text(encoding="utf-8", errors="replace")
    except OSError:
        text = ""
    m = re.search(r'\bscene\s+"([^"]*)"', text)
    if m:
        scene = Path(m.group(1))
        _file_digest(h, scene if scene.is_absolute() else story.parent / scene)
    if job.render and job.bvh_db:
        for p in sorted(Path(job.bvh_db).rglob("*")):
            if p.is_file():
                st = p.stat()
                h.update(f"{p.relative_to(job.bvh_db)}:{st.st_size}:{st.st_mtime_ns}".encode())
    return h.hexdigest()


def up_to_date(job: Job) -> tuple[str, ...] | None:
    """The job's outputs if its stamp matches and they all exist, else None."""
    stamp = job.folder / STAMP
    try:
        data = json.loads(stamp.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if data.get("key") != job_key(job):
        return None
    # the stamp names outputs relative to the job's folder: a rerun from another
    # working directory still recognises them
    outs = tuple(str(job.folder / o) for o in data.get("outputs", ()))
    return outs if outs and all(Path(o).is_file() for o in outs) else None


def _stamp_field(job: Job, key: str) -> tuple[Any, ...]:
    try:
        return tuple(json.loads((job.folder / STAMP).read_text(encoding="utf-8"))
                     .get(key, ()))
    except (OSError, ValueError, AttributeError):
        return ()


def run_job(job: Job) -> JobResult:
    """Compile (and render) one story.  Never raises for the story's own errors."""
    from .errors import PadlcError
    from .fileio import write_text

    done = up_to_date(job)
    if done is not None:
        return JobResult(job.story, job.name, "skipped", done,
                         quality=_stamp_field(job, "quality"),
                         warnings=_stamp_field(job, "warnings"))
    seconds: dict[str, float] = {}
    try:
        job.folder.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        from . import pipeline
        from .motion.render import output_paths, write_outputs

        story = pipeline.read_story(job.story)
        plan = pipeline.compile_story(story, seed=job.seed)
        warns = [d.render() for d in plan.warnings]
        pcal_path = job.folder / f"{job.name}.pcal"
        pipeline.write_plan(plan, pcal_path)
        seconds["compile"] = time.perf_counter() - t0
        outputs = [str(pcal_path)]
        quality: list[dict[str, Any]] = []
        if job.render:
            t1 = time.perf_counter()
            rendering = pipeline.render_document(plan.document, plan.config, job.bvh_db)
            warns.extend(d.render() for d in rendering.warnings)
            paths = output_paths(plan.document, str(job.folder) + os.sep, str(pcal_path))
            outputs.extend(str(p) for p in write_outputs(list(rendering.motions), paths))
            quality = [r.to_dict() for r in pipeline.measure_rendering(rendering, plan.grid,
                                                                       plan.config)]
            seconds["render"] = time.perf_counter() - t1
        # the stamp comes last: a job killed before this point is redone
        rel = [os.path.relpath(o, job.folder) for o in outputs]
        write_text(job.folder / STAMP, json.dumps({"key": job_key(job), "outputs": rel,
                                                   "quality": quality, "warnings": warns},
                                                  allow_nan=False))
        return JobResult(job.story, job.name, "ok", tuple(outputs), None, seconds, tuple(quality),
                         warnings=tuple(warns))
    except PadlcError as exc:
        return JobResult(job.story, job.name, "failed", (), exc.render(), seconds)
    except Exception:   # an internal bug: keep the batch going, keep the evidence
        return JobResult(job.story, job.name, "failed", (), "internal error:\n" +
                         traceback.format_exc(limit=20), seconds)


def check_database(folder: str) -> None:
    """Fail early, before any job runs, if the clip database folder is missing,
    unreadable or without clips (each render would fail after its compile)."""
    from .errors import InputError

    p = Path(folder)
    if not p.is_dir():
        raise InputError.in_file(folder, None, "clip database folder not found"
                                 if not p.exists() else "the clip database is not a folder")
    try:
        with os.scandir(p):
            pass
        has_clips = (p / "clips.toml").is_file() or any(p.rglob("*.bvh"))
    except OSError as exc:
        raise InputError.in_file(folder, None, "cannot read the clip database folder: "
                                 f"{exc.strerror or exc}") from None
    if not has_clips:
        raise InputError.in_file(folder, None, "the clip database has no clips",
                                 "put BVH files in sub-folders named after their action: "
                                 "walk/, run/, ...")


def make_jobs(stories: Sequence[str], out_dir: str, render: bool, bvh_db: str | None,
              seed: int) -> list[Job]:
    """One job per story; the clip database is checked here, once."""
    if bvh_db is not None:
        check_database(bvh_db)
    unique: dict[Path, str] = {}
    for s in stories:                   # a story given twice is one job
        unique.setdefault(Path(s).resolve(), s)
    stories = list(unique.values())
    stems = [Path(s).stem for s in stories]
    jobs = []
    for s, stem in zip(stories, stems, strict=True):
        name = stem
        if stems.count(stem) > 1:       # same file name in two folders: keep both
            name = f"{stem}-{hashlib.sha256(str(Path(s).resolve()).encode()).hexdigest()[:8]}"
        jobs.append(Job(s, name, out_dir, render, bvh_db, seed))
    return jobs


# executors ----------------------------------------------------------------------------

Report = Callable[[JobResult], None]


class Interrupted(SystemExit):
    """A batch stopped by SIGINT or SIGTERM, raised once its summary is written.
    Uncaught, it ends the process with status 128 + the signal's number."""

    def __init__(self, signum: int, results: Sequence[JobResult]) -> None:
        super().__init__(128 + signum)
        self.signum = signum
        self.results = list(results)


class _Abort(BaseException):
    """Raised in the story a serial batch is running, on SIGINT or SIGTERM."""


class _Stop:
    """SIGINT and SIGTERM while a batch runs (in the main thread).  They are
    remembered, not raised in the middle of the executor's bookkeeping: the
    executor looks at ``bool(stop)`` and winds down.  A second signal ends the
    grace period at once.  While ``raising`` is set (a serial batch running a
    story in this process) the story is aborted with :class:`_Abort`."""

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

    def __enter__(self) -> _Stop:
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
            raise _Abort


def _forget(job: Job) -> None:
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


def _interrupted(jobs: Sequence[Job], results: dict[int, JobResult], started: dict[int, int],
                 signum: int, report: Report, forget: bool = True) -> NoReturn:
    """End a stopped batch: the jobs not finished are "interrupted" (``started``:
    the attempt each job had reached; those started are forgotten), the summary
    and the table are written, and :class:`Interrupted` is raised."""
    out = []
    for i, j in enumerate(jobs):
        r = results.get(i)
        if r is None:
            if forget and i in started:
                _forget(j)
            r = JobResult(j.story, j.name, "interrupted", attempts=started.get(i, 0))
        out.append(r)
    close = getattr(report, "close", None)
    if callable(close):
        close()                         # a progress bar goes before the table
    if jobs:
        write_summary(jobs[0].out_dir, out)
    sys.stdout.write(summary_table(out))
    sys.stdout.flush()
    left = sum(r.status == "interrupted" for r in out)
    sys.stderr.write(f"padlc: interrupted by {signal.Signals(signum).name}: {left} "
                     f"{'story' if left == 1 else 'stories'} not run; the same command "
                     "resumes the batch\n")
    sys.stderr.flush()
    raise Interrupted(signum, out)


def run_serial(jobs: Sequence[Job], report: Report) -> list[JobResult]:
    results: dict[int, JobResult] = {}
    started: dict[int, int] = {}
    with _Stop() as stop:
        for i, j in enumerate(jobs):
            if stop:
                break
            started[i] = 1
            try:
                stop.raising = True
                r = run_job(j)
            except _Abort:
                break
            finally:
                stop.raising = False
            results[i] = r
            report(r)
        if stop.signum is not None:
            _interrupted(jobs, results, started, stop.signum, report)
    return [results[i] for i in range(len(jobs))]


def _worker_init() -> None:
    """Pool workers leave SIGINT to the batch: a Ctrl-C in a terminal reaches the
    whole process group, and a worker interrupted while it reads the pool's call
    queue can leave the others blocked on it for good.  SIGTERM gets its default
    action back (a forked worker inherits the batch's handler), so that
    terminating a worker ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _terminate(pool: Any) -> None:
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


def _on_pool(jobs: Sequence[Job], todo: deque[tuple[int, int]], width: int, stop: _Stop,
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

    pool = ProcessPoolExecutor(max_workers=width, initializer=_worker_init)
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
                _terminate(pool)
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

    with _Stop() as stop:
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
            _interrupted(jobs, results, started, stop.signum, report)
    return [results[i] for i in range(len(jobs))]


def _dask_client(address: str) -> Any:
    from distributed import Client

    from .errors import BatchError, Diagnostic, InputError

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
        with _Stop() as stop:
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
                        results[i] = JobResult(j.story, j.name, "skipped", outs,
                                               quality=_stamp_field(j, "quality"),
                                               warnings=_stamp_field(j, "warnings"))
                _interrupted(jobs, results, {}, stop.signum, report, forget=False)
        return [results[i] for i in range(len(jobs))]
    finally:
        client.close()


# reporting ---------------------------------------------------------------------------

class Progress:
    """A progress bar on a terminal (tqdm), plain log lines otherwise."""

    def __init__(self, total: int, stream: Any = None) -> None:
        self.stream = stream or sys.stderr
        self.total = total
        self.done = 0
        self.failed = 0
        self.start = time.perf_counter()
        self.bar = None
        if getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm
            self.bar = tqdm(total=total, file=self.stream, unit="story", dynamic_ncols=True)

    def __call__(self, r: JobResult) -> None:
        self.done += 1
        self.failed += r.status == "failed"
        if self.bar is not None:
            self.bar.set_postfix(failed=self.failed, refresh=False)
            self.bar.update(1)
            if r.status == "failed":
                self.bar.write(f"failed: {r.story}")
            return
        rate = self.done / max(time.perf_counter() - self.start, 1e-9) * 60
        self.stream.write(f"[{self.done}/{self.total}] {r.status} {r.story} "
                          f"({rate:.0f} stories/min)\n")
        self.stream.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# a diagnostic's first line: "LOCATION: SEVERITY: message" or "SEVERITY: message"
# (the non-greedy location stops at the first severity, not at one quoted in the message)
_HEAD = re.compile(r"^(?:\S.*?: )?(error|warning): ")


def first_error(error: str | None) -> str:
    """The first line of the first *error* of a rendered error: warnings come
    before it when they are about earlier lines.  Other text (an internal error,
    a lost worker): its first line."""
    lines = (error or "").splitlines()
    for line in lines:
        m = _HEAD.match(line)
        if m and m.group(1) == "error":
            return line
    return lines[0] if lines else ""


def summary_table(results: Sequence[JobResult]) -> str:
    counts = {s: sum(r.status == s for r in results)
              for s in ("ok", "skipped", "failed", "interrupted")}
    head = (f"{len(results)} stories: {counts['ok']} done, {counts['skipped']} up to date, "
            f"{counts['failed']} failed")
    if counts["interrupted"]:
        head += f", {counts['interrupted']} not run (interrupted)"
    warned = [r for r in results if r.warnings]
    if warned:
        n = sum(len(r.warnings) for r in warned)
        head += (f"; {n} warning{'s' if n != 1 else ''} in {len(warned)} "
                 f"stor{'ies' if len(warned) != 1 else 'y'} (see {SUMMARY})")
    lines = [head]
    for r in results:
        if r.status == "failed":
            lines.append(f"  failed  {r.story}: {first_error(r.error)}")
    return "\n".join(lines) + "\n"


def write_summary(out_dir: str, results: Sequence[JobResult]) -> Path:
    from .fileio import write_text
    path = Path(out_dir) / SUMMARY
    write_text(path, json.dumps({"padlc": _version(), "stories": [r.to_dict() for r in results]},
                                indent=2, ensure_ascii=False, allow_nan=False) + "\n")
    return path
