"""The pipeline, assembled once: story -> plan -> PCAL -> animation -> quality report.

The command line, batch runs and library users all call these functions;
nothing else chains the stages.  Each takes the one :class:`~padlc.config.Config`
and returns frozen results::

    import padlc
    story = padlc.read_story("examples/village.padl")
    plan = padlc.compile_story(story, seed=0)
    padlc.write_plan(plan, "village.pcal")
    planned = padlc.read_plan("village.pcal")
    grid = planned.grid()           # the grid it was planned on: the feet stand on its ground
    rendering = padlc.render_document(planned.document, planned.config, grid=grid)
    reports = padlc.measure_rendering(rendering, grid)

A PCAL document records the options it was planned with and its story's path
relative to itself (:mod:`padlc.pcal.options`); :func:`read_plan` applies the
options to the config and finds the story, so measuring and drawing use the
grid the story was planned on.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from . import pcal
from .config import DEFAULT, Config
from .errors import Diagnostic, PadlcError, warning
from .fileio import write_text
from .padl import read_story as _read_story
from .padl.story import Story
from .plan import Plan, plan_story
from .plan.planner import load_story_scene, story_grid
from .scene.grid import Grid
from .scene.model import Scene

if TYPE_CHECKING:
    # The render stage is imported when first used: a compile does not pay the
    # half second its imports take (scipy.spatial.transform, measured).
    from .arrays import Floats
    from .motion.database import ClipDatabase
    from .motion.graph import MotionGraph
    from .motion.measures import SourceCache
    from .motion.skeleton import Motion
    from .motion.stats import QualityReport

__all__ = ["Planned", "Rendering", "StoryScene", "compile_story", "measure_rendering",
           "read_plan", "read_story", "render_document", "story_scene", "write_plan",
           "write_rendering"]


def read_story(path: str | Path, config: Config = DEFAULT) -> Story:
    """Read, parse and check the PADL story at ``path``."""
    return _read_story(path, config)


def compile_story(story: Story, config: Config = DEFAULT, seed: int = 0,
                  scene: Scene | None = None) -> Plan:
    """Plan every statement of ``story`` (raises :class:`~padlc.errors.PlanError`);
    ``plan.document`` is the PCAL document, recording ``config``'s options."""
    return plan_story(story, config, seed, scene=scene)


def speeds_from_clips(config: Config, bvh_db: str | None, *, cache: bool = True
                      ) -> tuple[Config, tuple[str, ...]]:
    """``config`` with its walk and run speed ranges refined from the clip database at
    ``bvh_db`` (None: the built-in library; :mod:`padlc.motion.speeds`), and a note per
    range.  The PCAL records the ranges (its options), so render and stats read them."""
    from .motion.speeds import refine

    if bvh_db is None:
        from .motion.library import builtin_database
        db = builtin_database()
    else:
        from .motion.database import load_database
        db = load_database(bvh_db, min_frames=config.render.window, cache=cache,
                           up=config.render.clip_up)
    return refine(config, db)


def document_for(doc: pcal.Document, output: str | Path) -> pcal.Document:
    """``doc`` with its story path relative to the folder ``output`` goes in (as is
    for standard output, and for a story that is not a file)."""
    if doc.story is None or str(output) == "-" or not Path(doc.story).is_file():
        return doc
    here = Path(os.path.abspath(output)).parent
    rel = os.path.relpath(os.path.abspath(doc.story), here)
    return replace(doc, story=Path(rel).as_posix())


def write_plan(plan: Plan, output: str | Path, fmt: pcal.Format = "pcal") -> pcal.Document:
    """Write ``plan``'s document to ``output`` (atomically; ``-``: standard output)
    and return the document as written."""
    doc = document_for(plan.document, output)
    write_text(output, pcal.dumps(doc, fmt))
    return doc


@dataclass(frozen=True, slots=True, eq=False)
class StoryScene:
    """A story with its scene and the grid it was planned on."""

    story: Story
    scene: Scene
    grid: Grid


def story_scene(story_path: str | Path, config: Config = DEFAULT) -> StoryScene:
    """The story at ``story_path``, its scene, and its planner grid under ``config``."""
    story = _read_story(story_path, config)
    scene = load_story_scene(story, config)
    return StoryScene(story, scene, story_grid(story, scene, config))


@dataclass(frozen=True, slots=True, eq=False)
class Planned:
    """A PCAL document read back, with the config it was planned with (the
    defaults plus its recorded options) and the story it names, if found."""

    path: str
    document: pcal.Document
    config: Config
    story_path: str | None
    warnings: tuple[Diagnostic, ...] = field(default=())

    def scene(self) -> StoryScene | None:
        """The story, scene and grid (None when the story was not found)."""
        if self.story_path is None:
            return None
        return story_scene(self.story_path, self.config)

    def grid(self) -> Grid | None:
        ss = self.scene()
        return ss.grid if ss is not None else None


def render_grid(planned: Planned, report: bool = False
                ) -> tuple[Grid | None, tuple[Diagnostic, ...]]:
    """The grid the story was planned on, for :func:`render_document` to stand the
    feet on its ground, and warnings: None where the story is not found or its scene
    cannot be read (the feet stand on the PCAL's heights under the body, said where
    those vary: on a slope the uphill foot goes into it), and where the scene is boxes
    and cylinders on level ground (:func:`_flat`: the feet's ground is the PCAL's)
    unless ``report`` (the report's obstacle measure reads the grid too)."""
    heights = {p.start[1] for p in planned.document.paths} | \
        {p.end[1] for p in planned.document.paths}
    if planned.story_path is None:
        if len(heights) <= 1:
            return None, ()
        return None, (warning("the story is not found, so each foot stands at the PCAL's "
                              "height under the body, not on the ground under the foot",
                              hint="keep the story (and its scene) beside the PCAL file",
                              file=planned.path),)
    try:
        story = _read_story(planned.story_path, planned.config)
        scene = load_story_scene(story, planned.config)
        # (a PCAL whose heights vary is on no level ground, whatever its scene says)
        if not report and len(heights) <= 1 and _flat(scene):
            return None, ()
        return story_grid(story, scene, planned.config), ()     # (as planned.grid() does)
    except PadlcError as exc:
        return None, (warning(f"the story or its scene cannot be read ({exc.first.message}), "
                              "so each foot stands at the PCAL's height under the body",
                              file=planned.story_path),)


def _flat(scene: Scene) -> bool:
    """Whether ``scene`` is boxes and cylinders on level ground: no obstacle mesh, and
    every terrain mesh's faces that are not walls level (either way up: a mirrored node
    turns its faces' winding over), at its top or, a slab's bottom, its foot, and every
    terrain's top at one height."""
    import numpy as np

    meshes = [o for o in scene.objects if o.triangles is not None]
    if any(o.kind != "terrain" for o in meshes):
        return False
    tops: set[float] = set()
    for o in meshes:
        t = np.asarray(o.triangles, np.float64).reshape(-1, 3, 3)
        ny = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])[:, 1]
        y = t[np.abs(ny) > 1e-12][..., 1]                       # (n, 3): the faces not walls
        if not len(y):
            continue
        if np.any(y.max(axis=1) != y.min(axis=1)):
            return False                                        # a slope
        top, foot = float(y.max()), float(y.min())
        if not set(np.unique(y).tolist()) <= {top, foot}:
            return False                                        # steps
        tops.add(top)
    return len(tops) <= 1


def locate_story(named: str | None, pcal_path: str | Path) -> str | None:
    """The story a PCAL file names: beside the PCAL file (where padlc writes it
    relative to), else as written (older files: relative to where compile ran)."""
    if not named:
        return None
    cands = [Path(named)] if Path(named).is_absolute() else \
        [Path(pcal_path).parent / named, Path(named)]
    for cand in cands:
        if cand.is_file():
            return str(cand)
    return None


def read_plan(path: str, config: Config = DEFAULT, story: str | None = None) -> Planned:
    """Read the PCAL file at ``path``; ``story`` overrides the story it names."""
    doc = pcal.read(path, config)
    cfg = pcal.apply_options(replace(config, fps=doc.fps), doc.options)
    found = story if story is not None else locate_story(doc.story, path)
    warns: list[Diagnostic] = []
    if found is None and doc.story:
        warns.append(warning(f"the story it names, '{doc.story}', is not beside it nor here: "
                             "the scene is left out (obstacle measures, drawing; feet are "
                             "measured against the PCAL's heights)",
                             hint="give --story STORY.padl", file=path))
    return Planned(path, doc, cfg, found, tuple(warns))


@dataclass(frozen=True, slots=True, eq=False)
class Rendering:
    """One motion per subject of ``document``, in subject order."""

    document: pcal.Document
    motions: tuple[tuple[str, Motion], ...]
    database: ClipDatabase
    graph: MotionGraph
    warnings: tuple[Diagnostic, ...] = field(default=())


def render_document(doc: pcal.Document, config: Config = DEFAULT, bvh_db: str | None = None,
                    *, cache: bool = True, source: str | None = None,
                    progress: Callable[[str], None] | None = None,
                    grid: Grid | None = None) -> Rendering:
    """Synthesise ``doc``'s motion over the clip database at ``bvh_db`` (None: the
    built-in library).  ``source``: the PCAL file, for errors; ``progress(name)``
    is called as each subject is done; ``grid``: the one the story was planned on
    (:meth:`Planned.grid`), whose ground the feet stand on (None: the PCAL's height
    under the body is every foot's floor: on a slope the uphill foot went into it)."""
    from .motion.render import check_length, prepare, render

    check_length(doc, source)
    rc = config.render
    db, graph = prepare(bvh_db, rc.window, rc.cost, cache=cache, up=rc.clip_up)
    results, warns = render(doc, db, graph, rc, source=source, progress=progress,
                            ground=None if grid is None else grid.floor_under)
    return Rendering(doc, tuple(results), db, graph, tuple(warns))


#: The file beside each rendered BVH holding what its quality report needs and the
#: BVH does not hold (``OUT.bvh`` -> ``OUT.bvh.padlc.json``).
SIDECAR_SUFFIX = ".padlc.json"
SIDECAR_FORMAT = "padlc-render 1"


def sidecar_path(bvh: str | Path) -> Path:
    """Where the sidecar of the BVH file ``bvh`` goes."""
    p = Path(bvh)
    return p.with_name(p.name + SIDECAR_SUFFIX)


def write_rendering(rendering: Rendering, paths: Mapping[str, Path], config: Config = DEFAULT,
                    database: str | None = None, story: Story | None = None) -> list[Path]:
    """Write each subject's BVH to ``paths[name]`` and, beside it, its provenance
    (``OUT.provenance.json``, :mod:`padlc.motion.provenance`; ``story``: for the
    statements' lines) and its sidecar
    (:func:`sidecar_path`; all atomically): the SHA-256 of the BVH text, the
    synthesiser's clip joins and playback rates (None: unknown), and the clip
    database (``database``: its folder as given to render, None: the built-in
    library) with the transition window it was loaded with, so that ``padlc
    stats`` on the written file measures what ``render --report`` measured."""
    from .motion.bvh import dumps_bvh
    from .motion.provenance import write_beside

    written = []
    for name, motion in rendering.motions:
        text = dumps_bvh(motion)
        write_text(paths[name], text)
        write_beside(paths[name], motion, text, story)
        write_text(sidecar_path(paths[name]), _sidecar_json(name, motion, text, config, database))
        written.append(paths[name])
    return written


def _sidecar_json(name: str, motion: Motion, text: str, config: Config,
                  database: str | None) -> str:
    import hashlib
    import json

    joins = getattr(motion, "joins", None)
    rates = getattr(motion, "rates", None)
    data = {"format": SIDECAR_FORMAT, "subject": name,
            "bvh_sha256": hashlib.sha256(text.encode("utf-8")).hexdigest(),
            "frames": motion.frames, "fps": motion.fps,
            "database": None if database is None else os.path.abspath(database),
            "window": config.render.window, "synthesis": config.render.synthesis,
            "joins": None if joins is None else [int(j) for j in joins],
            "rates": _rates_list(rates),
            # where its feet stood: the scene's uneven ground, or the PCAL's heights
            "feet": "ground" if getattr(motion, "terrain", False) else "pcal"}
    return json.dumps(data, ensure_ascii=False, allow_nan=False) + "\n"


def _rates_list(rates: Floats | None) -> list[float | None] | None:
    """Playback rates as the sidecar holds them: six decimals, None where nan."""
    import math

    if rates is None:
        return None
    vals = [float(r) for r in rates]
    return [round(r, 6) if math.isfinite(r) else None for r in vals]


def _rates_array(rates: object, frames: int) -> Floats | None:
    """The inverse of :func:`_rates_list` (None unless one rate a frame)."""
    import numpy as np

    if not isinstance(rates, list) or len(rates) != frames:
        return None
    return np.array([np.nan if r is None else float(r) for r in rates])


def read_rendered(path: str) -> tuple[Motion, dict[str, object] | None, tuple[Diagnostic, ...]]:
    """The BVH at ``path`` with its sidecar's joins and rates (a
    :class:`~padlc.motion.measures.Rendered`), the sidecar's data (None: none, or
    one that does not belong to this file), and warnings saying why not."""
    import hashlib
    import json

    from .fileio import read_source
    from .motion.bvh import parse_bvh
    from .motion.measures import Rendered

    src = read_source(path)              # its errors are the user's (a missing file, ...)
    text = src.text
    m = parse_bvh(text, src.name)
    side = sidecar_path(path)
    data: dict[str, object] | None = None
    problem = None
    if not side.is_file():
        problem = "it has no sidecar"
    else:
        try:
            data = json.loads(side.read_text(encoding="utf-8"))
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            problem = f"its sidecar cannot be read ({exc})"
        if data is not None and (not isinstance(data, dict)
                                 or data.get("format") != SIDECAR_FORMAT):
            problem, data = "its sidecar is not padlc's", None
        elif data is not None and data.get("bvh_sha256") != \
                hashlib.sha256(text.encode("utf-8")).hexdigest():
            problem, data = "its sidecar belongs to another version of it", None
    if data is None:
        return m, None, (warning(f"{problem} ({side.name}): the clip joins and playback rates "
                                 "are unknown", file=path),)
    joins = data.get("joins")
    return (Rendered(m.skeleton, m.fps, m.trans, m.rot,
                     None if not isinstance(joins, list) else tuple(int(j) for j in joins),
                     _rates_array(data.get("rates"), m.frames)), data, ())


def _as_written(motion: Motion) -> Motion:
    """``motion`` as its BVH reads back (six decimals), with its joins and rates:
    the report at render time measures exactly what ``stats`` reads."""
    from .motion.bvh import dumps_bvh, parse_bvh
    from .motion.measures import Rendered

    m = parse_bvh(dumps_bvh(motion))
    joins = getattr(motion, "joins", None)
    return Rendered(m.skeleton, m.fps, m.trans, m.rot,
                    None if joins is None else tuple(int(j) for j in joins),
                    _rates_array(_rates_list(getattr(motion, "rates", None)), m.frames))


def measure_rendering(rendering: Rendering, grid: Grid | None = None,
                      config: Config = DEFAULT) -> tuple[QualityReport, ...]:
    """The quality report of each subject (``grid``: for the obstacle measure),
    measured on the motion as its BVH file reads back; the yardsticks are the
    database's clips of the actions each subject plays."""
    from .motion.measures import sources_of
    from .motion.stats import measure

    doc, db = rendering.document, rendering.database
    cache: SourceCache = {}
    out = []
    for name, m in rendering.motions:
        subj = doc.subject(name)
        out.append(measure(_as_written(m), doc, name, grid,
                           sources=sources_of(db, doc.paths_of(subj.id)),
                           source_height=db.height,
                           config=config.measure, source_cache=cache))
    return tuple(out)


def measure_motions(motions: Sequence[tuple[str, Motion]], doc: pcal.Document,
                    grid: Grid | None = None, reference: Sequence[Motion] | None = None,
                    config: Config = DEFAULT, database: ClipDatabase | None = None,
                    source_cache: SourceCache | None = None) -> tuple[QualityReport, ...]:
    """The quality report of BVH files read back (``stats``); ``database``: the
    clip database they were rendered from, whose clips of each subject's actions
    are the yardsticks (else ``reference``, for every action)."""
    from .motion.measures import sources_of
    from .motion.stats import measure

    cache: SourceCache = {} if source_cache is None else source_cache
    out = []
    for name, m in motions:
        subj = doc.subject(name)
        src = sources_of(database, doc.paths_of(subj.id)) if database is not None else None
        out.append(measure(m, doc, name, grid, reference=reference, sources=src,
                           config=config.measure, source_cache=cache,
                           source_height=database.height if database is not None else None))
    return tuple(out)


def measure_files(files: Sequence[tuple[str, str]], planned: Planned,
                  db_folder: str | None = None
                  ) -> tuple[tuple[QualityReport, ...], tuple[Diagnostic, ...]]:
    """``padlc stats``: the quality report of each ``(subject, BVH file)``, with
    what the file's sidecar records (clip joins, playback rates, and the clip
    database, unless ``db_folder`` names one), and warnings."""
    from .motion.database import load_database
    from .motion.library import builtin_database

    warns: list[Diagnostic] = []
    dbs: dict[tuple[str | None, int], ClipDatabase] = {}
    cache: SourceCache = {}
    reports: list[QualityReport] = []
    grid = planned.grid()
    for subject, path in files:
        m, side, w = read_rendered(path)
        warns.extend(w)
        folder: str | None = db_folder
        window = planned.config.render.window
        if side is not None:
            if folder is None:
                f = side.get("database")
                folder = f if isinstance(f, str) else None
            win = side.get("window")
            window = win if isinstance(win, int) else window
        elif folder is None:
            warns.append(warning(f"no clip database known for {path}: the source clips' "
                                 "figures are left out", hint="give --bvh-db DIR", file=path))
        db = None
        if folder is not None or side is not None:
            key = (folder, window)
            if key not in dbs:
                dbs[key] = (builtin_database() if folder is None
                            else load_database(folder, min_frames=window))
            db = dbs[key]
        if side is not None and side.get("feet") == "ground" and grid is None:
            warns.append(warning(f"'{subject}' was rendered standing on the scene's ground; "
                                 "without the story its feet are measured against the PCAL's "
                                 "heights (floor, skating and planted figures differ from "
                                 "render --report's)", hint="give --story STORY.padl",
                                 file=path))
        reports.extend(measure_motions([(subject, m)], planned.document, grid,
                                       config=planned.config, database=db, source_cache=cache))
    return tuple(reports), tuple(warns)
