"""Batch runs: many stories compiled (and rendered), on a process pool or a Dask cluster.

Each story is one *job*.  A job's outputs go to ``OUT_DIR/<name>/`` (``name`` is
the story's file stem, made unique when two stories share one) together with a
stamp file holding a hash of everything the outputs depend on: the story's
bytes, its scene file's bytes, the clip database's files (names, sizes, times),
the options and padlc's version.  A rerun skips jobs whose stamp matches and
whose outputs all exist, and redoes the rest: an interrupted batch resumes.

A failing story does not stop the others: its error, the same
``file:line:col`` message the CLI prints, is recorded in ``summary.json``.  A
worker that dies (killed, out of memory) loses only its job: the pool is
rebuilt and the job is retried once, then reported.  The same seeds give the
same outputs whether jobs run serially, on the pool or on the cluster.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

STAMP = ".padlc-stamp"
SUMMARY = "summary.json"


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
    status: str                  # "ok", "skipped" (up to date) or "failed"
    outputs: tuple[str, ...] = ()
    error: str | None = None
    seconds: dict[str, float] = field(default_factory=dict)
    quality: tuple[dict[str, Any], ...] = ()
    attempts: int = 1

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["outputs"] = list(self.outputs)
        d["quality"] = list(self.quality)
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
    import re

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


def _stamp_quality(job: Job) -> tuple[dict[str, Any], ...]:
    try:
        return tuple(json.loads((job.folder / STAMP).read_text(encoding="utf-8"))
                     .get("quality", ()))
    except (OSError, ValueError):
        return ()


def run_job(job: Job) -> JobResult:
    """Compile (and render) one story.  Never raises for the story's own errors."""
    from .errors import PadlcError
    from .fileio import write_text

    done = up_to_date(job)
    if done is not None:
        return JobResult(job.story, job.name, "skipped", done, quality=_stamp_quality(job))
    seconds: dict[str, float] = {}
    try:
        job.folder.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        from . import pcal
        from .padl import read_story
        from .plan import plan_story

        story = read_story(job.story)
        plan = plan_story(story, seed=job.seed)
        pcal_path = job.folder / f"{job.name}.pcal"
        write_text(pcal_path, pcal.dumps(plan.document))
        seconds["compile"] = time.perf_counter() - t0
        outputs = [str(pcal_path)]
        quality: list[dict[str, Any]] = []
        if job.render:
            t1 = time.perf_counter()
            from .motion import stats
            from .motion.bvh import dumps_bvh
            from .motion.render import output_paths, prepare, render

            db, graph = prepare(job.bvh_db)
            results, _ = render(plan.document, db, graph)
            paths = output_paths(plan.document, str(job.folder) + os.sep, str(pcal_path))
            for name, motion in results:
                write_text(paths[name], dumps_bvh(motion))
                outputs.append(str(paths[name]))
                quality.append(stats.measure(motion, plan.document, name, plan.grid).to_dict())
            seconds["render"] = time.perf_counter() - t1
        # the stamp comes last: a job killed before this point is redone
        rel = [os.path.relpath(o, job.folder) for o in outputs]
        write_text(job.folder / STAMP, json.dumps({"key": job_key(job), "outputs": rel,
                                                   "quality": quality}, allow_nan=False))
        return JobResult(job.story, job.name, "ok", tuple(outputs), None, seconds, tuple(quality))
    except PadlcError as exc:
        return JobResult(job.story, job.name, "failed", (), exc.render(), seconds)
    except Exception:   # an internal bug: keep the batch going, keep the evidence
        return JobResult(job.story, job.name, "failed", (), "internal error:\n" +
                         traceback.format_exc(limit=20), seconds)


def make_jobs(stories: Sequence[str], out_dir: str, render: bool, bvh_db: str | None,
              seed: int) -> list[Job]:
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


def run_serial(jobs: Iterable[Job], report: Report) -> list[JobResult]:
    out = []
    for j in jobs:
        r = run_job(j)
        report(r)
        out.append(r)
    return out


def run_pool(jobs: Sequence[Job], workers: int, report: Report, retries: int = 1
             ) -> list[JobResult]:
    """A local process pool.  When a worker dies the pool breaks and every
    unfinished job is lost with it; those jobs are then run again one at a time,
    each in a fresh one-worker pool, so that only a job that really kills its
    worker uses up its ``retries`` and is reported."""
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    results: dict[int, JobResult] = {}
    lost: list[int] = []

    def done(i: int, r: JobResult, attempts: int) -> None:
        r = JobResult(r.story, r.name, r.status, r.outputs, r.error, r.seconds, r.quality,
                      attempts)
        results[i] = r
        report(r)

    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_job, j): i for i, j in enumerate(jobs)}
        for fut in as_completed(futures):
            try:
                done(futures[fut], fut.result(), 1)
            except BrokenProcessPool:
                lost.append(futures[fut])
    for i in sorted(lost):
        if retries < 1:
            done(i, JobResult(jobs[i].story, jobs[i].name, "failed", (),
                              "a worker process died while running this story"), 1)
            continue
        for attempt in range(2, retries + 2):
            try:
                with ProcessPoolExecutor(max_workers=1) as solo:
                    done(i, solo.submit(run_job, jobs[i]).result(), attempt)
                break
            except BrokenProcessPool:
                if attempt == retries + 1:
                    done(i, JobResult(jobs[i].story, jobs[i].name, "failed", (),
                                      "a worker process died while running this story "
                                      f"({attempt} attempts)"), attempt)
    return [results[i] for i in range(len(jobs))]


def run_dask(jobs: Sequence[Job], address: str, report: Report, retries: int = 1
             ) -> list[JobResult]:
    """The same jobs on a Dask distributed cluster (the scheduler at ``address``)."""
    from distributed import Client, as_completed

    from .errors import PadlcError

    try:
        client = Client(address, timeout="20s")
    except (OSError, TimeoutError) as exc:
        raise PadlcError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    try:
        futures = client.map(run_job, list(jobs), pure=False, retries=retries)
        index = {f.key: i for i, f in enumerate(futures)}
        results: dict[int, JobResult] = {}
        for fut in as_completed(futures):
            i = index[fut.key]
            try:
                r = fut.result()
            except Exception as exc:        # a worker lost for good: the job is reported
                r = JobResult(jobs[i].story, jobs[i].name, "failed", (),
                              f"the cluster could not run this story: {exc!r}")
            results[i] = r
            report(r)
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


def summary_table(results: Sequence[JobResult]) -> str:
    counts = {s: sum(r.status == s for r in results) for s in ("ok", "skipped", "failed")}
    lines = [f"{len(results)} stories: {counts['ok']} done, {counts['skipped']} up to date, "
             f"{counts['failed']} failed"]
    for r in results:
        if r.status == "failed":
            first = (r.error or "").splitlines()[0] if r.error else ""
            lines.append(f"  failed  {r.story}: {first}")
    return "\n".join(lines) + "\n"


def write_summary(out_dir: str, results: Sequence[JobResult]) -> Path:
    from .fileio import write_text
    path = Path(out_dir) / SUMMARY
    write_text(path, json.dumps({"padlc": _version(), "stories": [r.to_dict() for r in results]},
                                indent=2, ensure_ascii=False, allow_nan=False) + "\n")
    return path
