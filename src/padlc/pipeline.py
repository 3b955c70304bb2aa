"""The pipeline, assembled once: story -> plan -> PCAL -> animation -> quality report.

The command line, batch runs and library users all call these functions;
nothing else chains the stages.  Each takes the one :class:`~padlc.config.Config`
and returns frozen results::

    import padlc
    story = padlc.read_story("examples/village.padl")
    plan = padlc.compile_story(story, seed=0)
    padlc.write_plan(plan, "village.pcal")
    planned = padlc.read_plan("village.pcal")
    rendering = padlc.render_document(planned.document, planned.config)
    reports = padlc.measure_rendering(rendering, planned.grid())

A PCAL document records the options it was planned with and its story's path
relative to itself (:mod:`padlc.pcal.options`); :func:`read_plan` applies the
options to the config and finds the story, so measuring and drawing use the
grid the story was planned on.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from . import pcal
from .config import DEFAULT, Config
from .errors import Diagnostic, warning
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
    from .motion.database import ClipDatabase
    from .motion.graph import MotionGraph
    from .motion.skeleton import Motion
    from .motion.stats import QualityReport

__all__ = ["Planned", "Rendering", "StoryScene", "compile_story", "measure_rendering",
           "read_plan", "read_story", "render_document", "story_scene", "write_plan"]


def read_story(path: str | Path, config: Config = DEFAULT) -> Story:
    """Read, parse and check the PADL story at ``path``."""
    return _read_story(path, config)


def compile_story(story: Story, config: Config = DEFAULT, seed: int = 0,
                  scene: Scene | None = None) -> Plan:
    """Plan every statement of ``story`` (raises :class:`~padlc.errors.PlanError`);
    ``plan.document`` is the PCAL document, recording ``config``'s options."""
    return plan_story(story, config, seed, scene=scene)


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
                             "the scene is left out (obstacle measures, drawing)",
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
                    progress: Callable[[str], None] | None = None) -> Rendering:
    """Synthesise ``doc``'s motion over the clip database at ``bvh_db`` (None: the
    built-in library).  ``source``: the PCAL file, for errors; ``progress(name)``
    is called as each subject is done."""
    from .motion.render import check_length, prepare, render

    check_length(doc, source)
    rc = config.render
    db, graph = prepare(bvh_db, rc.window, rc.cost, cache=cache, up=rc.clip_up)
    results, warns = render(doc, db, graph, rc, source=source, progress=progress)
    return Rendering(doc, tuple(results), db, graph, tuple(warns))


def measure_rendering(rendering: Rendering, grid: Grid | None = None,
                      config: Config = DEFAULT) -> tuple[QualityReport, ...]:
    """The quality report of each subject (``grid``: for the obstacle measure)."""
    from .motion.stats import measure

    refs = [c.motion for c in rendering.database.clips]
    return tuple(measure(m, rendering.document, name, grid, reference=refs,
                         config=config.measure) for name, m in rendering.motions)


def measure_motions(motions: Sequence[tuple[str, Motion]], doc: pcal.Document,
                    grid: Grid | None = None, reference: Sequence[Motion] | None = None,
                    config: Config = DEFAULT) -> tuple[QualityReport, ...]:
    """The quality report of BVH files read back (``stats``)."""
    from .motion.stats import measure

    return tuple(measure(m, doc, name, grid, reference=reference, config=config.measure)
                 for name, m in motions)
