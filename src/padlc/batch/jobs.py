"""A batch's jobs: one per story, its output folder, its stamp, and running it.

A job's outputs go to ``OUT_DIR/<name>/`` (``name`` is the story's file stem;
two stories with one stem in different folders get ``<stem>-<8 hex digits>``,
the start of a hash of the story's resolved path) together with a stamp file
(:data:`STAMP`) holding a hash of everything the outputs depend on
(:func:`job_key`): the story's bytes, its scene file's bytes, the clip
database's files (names, sizes, times), the options and padlc's version.  A
rerun skips jobs whose stamp matches and whose outputs all exist
(:func:`up_to_date`), and redoes the rest.  The stamp is written last, so a job
stopped before it ends is redone.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import time
import traceback
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..version import padlc_version

STAMP = ".padlc-stamp"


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


def _file_digest(h: Any, path: Path) -> None:
    try:
        h.update(path.read_bytes())
    except OSError:
        h.update(b"<missing>")


def job_key(job: Job) -> str:
    """The hash of everything the job's outputs depend on."""
    h = hashlib.sha256()
    h.update(repr((job.render, job.bvh_db, job.seed, padlc_version())).encode())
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


def stamp_field(job: Job, key: str) -> tuple[Any, ...]:
    """What the job's stamp holds under ``key`` (its quality reports, its
    warnings); empty without a readable stamp."""
    try:
        return tuple(json.loads((job.folder / STAMP).read_text(encoding="utf-8"))
                     .get(key, ()))
    except (OSError, ValueError, AttributeError):
        return ()


def skipped(job: Job, outputs: tuple[str, ...]) -> JobResult:
    """The result of a job found up to date: what its stamp recorded."""
    return JobResult(job.story, job.name, "skipped", outputs,
                     quality=stamp_field(job, "quality"), warnings=stamp_field(job, "warnings"))


def run_job(job: Job) -> JobResult:
    """Compile (and render) one story.  Never raises for the story's own errors."""
    from ..errors import PadlcError
    from ..fileio import write_text

    done = up_to_date(job)
    if done is not None:
        return skipped(job, done)
    seconds: dict[str, float] = {}
    try:
        job.folder.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        from .. import pipeline
        from ..motion.render import output_paths, write_outputs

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
    from ..errors import InputError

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
