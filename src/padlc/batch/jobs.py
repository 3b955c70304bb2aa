"""A batch's jobs: one per story, its output folder, its stamp, and running it.

A job's outputs go to ``OUT_DIR/<name>/`` (:func:`folder_name`: the story's file
stem as a plain name, no separators, no leading dot, never a reserved name;
two stories whose names are equal without regard to case get
``<name>-<8 hex digits>``, the start of a hash of the story's resolved path)
together with a stamp file (:data:`STAMP`) holding what the outputs depend on:
the files the compile read, each with its sha256 (the story first, then its
scene and the files the scene names: :func:`scene_inputs`; nothing is taken
from the story's text, so a comment can neither hide the real scene nor name a
file to read), and the options' hash (:func:`job_key`: render, the clip
database's files by name, size and time, the seed, padlc's version).  A rerun
skips jobs whose stamp matches and whose outputs all exist
(:func:`up_to_date`), and redoes the rest.  With ``--render`` each subject's BVH
gets its ``OUT.provenance.json`` beside it, as ``padlc render`` writes it: the
PCAL the job wrote is read back and rendered (what ``padlc render`` of it
reads: the same motion, and the provenance names the PCAL file and each path's
line in it), with the story's statement lines (:func:`write_rendered`).  The
stamp is written last, so a job stopped before it ends is redone; outputs of an
earlier run that this one did not write (BVH files and their provenance after
``--render`` is turned off) are removed.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import traceback
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from glob import escape as glob_escape
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..version import padlc_version

if TYPE_CHECKING:
    from ..motion.skeleton import Motion
    from ..padl.story import Story

STAMP = ".padlc-stamp"
SUMMARY = "summary.json"
#: Names a story's folder never takes (compared without case: macOS and Windows
#: file systems fold it): the summary, and Windows' device names.
RESERVED = frozenset({SUMMARY, "con", "prn", "aux", "nul", *(f"com{i}" for i in range(10)),
                      *(f"lpt{i}" for i in range(10))})
MAX_NAME = 120          # characters of a story folder's name (a hash may follow)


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


#: Bytes a file hashed for a stamp may have (a story or a scene file; the compile
#: refuses larger stories before this).
HASH_CAP = 1 << 30


def _file_hash(path: str | Path) -> str | None:
    """The sha256 of a regular file (at most :data:`HASH_CAP` bytes), None if it
    cannot be read: a FIFO or a device is never opened for a stamp."""
    from ..errors import InputError
    from ..fileio import read_capped

    try:
        return hashlib.sha256(read_capped(path, HASH_CAP)).hexdigest()
    except InputError:
        return None


def job_key(job: Job) -> str:
    """The hash of the options the job's outputs depend on (its inputs' bytes are in
    the stamp apart, :func:`read_inputs`): render, database, seed, padlc's version."""
    h = hashlib.sha256()
    h.update(repr((job.render, job.bvh_db, job.seed, padlc_version())).encode())
    if job.render and job.bvh_db:
        for p in sorted(Path(job.bvh_db).rglob("*")):
            if p.is_file():
                st = p.stat()
                h.update(f"{p.relative_to(job.bvh_db)}:{st.st_size}:{st.st_mtime_ns}".encode())
    return h.hexdigest()


def scene_inputs(scene_path: Path | None, scene: Any = None) -> list[str]:
    """The files a compile read for its scene: the scene file, then what it names.

    The scene loader's own list (``Scene.sources``) when it has one; else the
    ``file =`` meshes of a TOML scene and the external buffers of a ``.gltf``, the
    ones inside the scene's folder (the rule the loader resolves them by)."""
    if scene_path is None:
        return []
    sources = getattr(scene, "sources", None)
    if sources:
        return [os.path.abspath(p) for p in sources]
    out = [os.path.abspath(scene_path)]
    base = Path(os.path.abspath(scene_path)).parent
    names: list[str] = []
    try:
        from ..fileio import read_capped
        data = read_capped(scene_path, HASH_CAP)
        suffix = scene_path.suffix.lower()
        if suffix == ".toml":
            import tomllib
            doc = tomllib.loads(data.decode("utf-8"))
            objs = doc.get("object", [])
            names = [o["file"] for o in objs if isinstance(o, dict)
                     and isinstance(o.get("file"), str)] if isinstance(objs, list) else []
        elif suffix == ".gltf":
            from urllib.parse import unquote
            doc = json.loads(data)
            bufs = doc.get("buffers", []) if isinstance(doc, dict) else []
            names = [unquote(b["uri"]) for b in bufs if isinstance(b, dict)
                     and isinstance(b.get("uri"), str) and b["uri"]
                     and not b["uri"].startswith("data:")] if isinstance(bufs, list) else []
    except Exception:           # the compile read it: a stamp never fails for it
        return out
    for n in names:
        if "://" in n:
            continue
        p = os.path.normpath(base / n)
        if os.path.commonpath([p, str(base)]) == str(base):     # no escape above the folder
            out.append(p)
    return out


def read_inputs(paths: Sequence[str | Path]) -> list[list[str | None]]:
    """``[[path, sha256], ...]`` of the files a compile read, for its stamp."""
    return [[os.path.abspath(p), _file_hash(p)] for p in paths]


def _stamp(job: Job) -> dict[str, Any] | None:
    try:
        data = json.loads((job.folder / STAMP).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def up_to_date(job: Job) -> tuple[str, ...] | None:
    """The job's outputs if its stamp matches and they all exist, else None.

    The stamp holds what the compile read (the story first, then its scene's
    files) with their hashes: the job is up to date when each still hashes the
    same.  Nothing is taken from the story's text (a comment cannot name or hide
    a file)."""
    data = _stamp(job)
    if data is None or data.get("key") != job_key(job):
        return None
    inputs = data.get("inputs")
    if not isinstance(inputs, list) or not inputs or not all(
            isinstance(e, list) and len(e) == 2 and isinstance(e[0], str) for e in inputs):
        return None
    if inputs[0][0] != os.path.abspath(job.story):
        return None
    if any(e[1] is None or _file_hash(e[0]) != e[1] for e in inputs):
        return None
    # the stamp names outputs relative to the job's folder: a rerun from another
    # working directory still recognises them
    outs = _outputs_of(job, data)
    return outs if outs and all(Path(o).is_file() for o in outs) else None


def _outputs_of(job: Job, data: dict[str, Any]) -> tuple[str, ...]:
    """The outputs a stamp lists, those inside the job's folder only."""
    rel = data.get("outputs", ())
    if not isinstance(rel, list):
        return ()
    return tuple(str(job.folder / o) for o in rel if isinstance(o, str) and o
                 and not os.path.isabs(o) and ".." not in Path(o).parts)


def stamp_field(job: Job, key: str) -> tuple[Any, ...]:
    """What the job's stamp holds under ``key`` (its quality reports, its
    warnings); empty without a readable stamp."""
    data = _stamp(job)
    value = data.get(key, ()) if data is not None else ()
    return tuple(value) if isinstance(value, list) else ()


def skipped(job: Job, outputs: tuple[str, ...]) -> JobResult:
    """The result of a job found up to date: what its stamp recorded."""
    return JobResult(job.story, job.name, "skipped", outputs,
                     quality=stamp_field(job, "quality"), warnings=stamp_field(job, "warnings"))


def _remove_stale(job: Job, old: tuple[str, ...], outputs: Sequence[str]) -> None:
    """Remove what an earlier run wrote in the job's folder and this one did not
    (BVH files left from a ``--render`` since turned off): the outputs the old
    stamp lists, and any BVH file in the folder (the job's folder is padlc's)."""
    keep = {os.path.abspath(o) for o in outputs}
    stale = set(old)
    try:
        bvhs = [f for f in job.folder.glob("*.bvh") if os.path.abspath(f) not in keep]
        stale.update(str(f) for f in bvhs)
        for f in bvhs:                  # a BVH's sidecar files: <name>.bvh.<...>
            stale.update(str(g) for g in job.folder.glob(glob_escape(f.name) + ".*"))
    except OSError:
        pass
    for name in stale:
        if os.path.abspath(name) not in keep and Path(name).parent == job.folder:
            try:
                os.unlink(name)
            except OSError:
                pass


def run_job(job: Job) -> JobResult:
    """Compile (and render) one story.  Never raises for the story's own errors."""
    from ..errors import PadlcError
    from ..fileio import write_text

    done = up_to_date(job)
    if done is not None:
        return skipped(job, done)
    seconds: dict[str, float] = {}
    old = _stamp(job)
    old_outputs = _outputs_of(job, old) if old is not None else ()
    try:
        job.folder.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        from .. import pipeline
        from ..motion.render import output_paths

        story = pipeline.read_story(job.story)
        plan = pipeline.compile_story(story, seed=job.seed)
        inputs = read_inputs([job.story, *scene_inputs(story.scene, plan.scene)])
        warns = [d.render() for d in plan.warnings]
        pcal_path = job.folder / f"{job.name}.pcal"
        pipeline.write_plan(plan, pcal_path)
        seconds["compile"] = time.perf_counter() - t0
        outputs = [str(pcal_path)]
        quality: list[dict[str, Any]] = []
        if job.render:
            t1 = time.perf_counter()
            from .. import pcal
            written = pcal.read(str(pcal_path), plan.config)
            rendering = pipeline.render_document(written, plan.config, job.bvh_db,
                                                 source=str(pcal_path), grid=plan.grid)
            warns.extend(d.render() for d in rendering.warnings)
            from ..export.scaling import bvh_warnings
            warns.extend(d.render() for d in bvh_warnings(written, str(pcal_path)))
            paths = output_paths(written, str(job.folder) + os.sep, str(pcal_path))
            outputs.extend(str(p) for p in write_rendered(rendering.motions, paths, story))
            quality = [r.to_dict() for r in pipeline.measure_rendering(rendering, plan.grid,
                                                                       plan.config)]
            seconds["render"] = time.perf_counter() - t1
        _remove_stale(job, old_outputs, outputs)
        # the stamp comes last: a job killed before this point is redone
        rel = [os.path.relpath(o, job.folder) for o in outputs]
        write_text(job.folder / STAMP, json.dumps({"key": job_key(job), "inputs": inputs,
                                                   "outputs": rel, "quality": quality,
                                                   "warnings": warns}, allow_nan=False))
        return JobResult(job.story, job.name, "ok", tuple(outputs), None, seconds, tuple(quality),
                         warnings=tuple(warns))
    except PadlcError as exc:
        return JobResult(job.story, job.name, "failed", (), exc.render(), seconds)
    except Exception:   # an internal bug: keep the batch going, keep the evidence
        return JobResult(job.story, job.name, "failed", (), "internal error:\n" +
                         traceback.format_exc(limit=20), seconds)


def write_rendered(motions: Sequence[tuple[str, Motion]], paths: dict[str, Path],
                   story: Story | None) -> list[Path]:
    """Write each subject's BVH to ``paths[name]`` and its provenance beside it
    (``OUT.provenance.json`` with the BVH's SHA-256 and ``story``'s statement lines,
    :func:`padlc.motion.provenance.write_beside`, as ``padlc render`` writes them;
    both atomically): the files written, each BVH followed by its provenance."""
    from ..fileio import write_text
    from ..motion.bvh import dumps_bvh
    from ..motion.provenance import write_beside

    written: list[Path] = []
    for name, motion in motions:
        text = dumps_bvh(motion)
        write_text(paths[name], text)
        written.append(paths[name])
        side = write_beside(paths[name], motion, text, story)
        if side is not None:
            written.append(side)
    return written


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


def folder_name(stem: str) -> str:
    """A story's output folder name from its file stem: always one plain name inside
    OUT_DIR.  No separators or control characters, no leading dot (so never
    ``.``, ``..`` or the stamp), never a reserved name (``summary.json``, ``CON``)."""
    name = "".join("_" if c in "/\\:" or not c.isprintable() else c for c in stem).strip()
    name = name[:MAX_NAME]
    if name.startswith("."):
        name = "_" + name.lstrip(".")
    if not name.strip("._ "):
        name = "story" + name
    if name.lower() in RESERVED or name.lower().split(".")[0] in RESERVED:
        name += "_"
    return name


def make_jobs(stories: Sequence[str], out_dir: str, render: bool, bvh_db: str | None,
              seed: int) -> list[Job]:
    """One job per story; the clip database is checked here, once.  Folder names
    are unique without regard to case: two stories of one name (in different
    folders, or differing in case only) get ``<name>-<8 hex digits>``, the start
    of a hash of the story's resolved path."""
    if bvh_db is not None:
        check_database(bvh_db)
    unique: dict[Path, str] = {}
    for s in stories:                   # a story given twice is one job
        unique.setdefault(Path(s).resolve(), s)
    stories = list(unique.values())
    names = [folder_name(Path(s).stem) for s in stories]
    folded = [n.casefold() for n in names]
    jobs = []
    for s, name, key in zip(stories, names, folded, strict=True):
        if folded.count(key) > 1:       # same name twice: keep both
            name = f"{name}-{hashlib.sha256(str(Path(s).resolve()).encode()).hexdigest()[:8]}"
        jobs.append(Job(s, name, out_dir, render, bvh_db, seed))
    return jobs
