"""PCAL's data model: :class:`Document`, :class:`Subject`, :class:`Path`, the
canonical number form and the consistency rules shared by reader and writer.
See :mod:`padlc.pcal` for the text form."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Literal

from ..config import DEFAULT, Config
from ..errors import Diagnostic, error
from ..model import KINDS, Body, ParamValue, Vec3
from ..numbers import fmt_number as _core_fmt

__all__ = ["MAX_COORD", "MAX_INT", "MAX_SIZE", "MIN_FPS", "MIN_SIZE", "VERSION", "Document",
           "Format", "ParamValue", "Path", "Subject", "fmt_number", "fmt_value", "fps_problem",
           "size_problem", "validate", "value_problem"]
from ..source import Span, quote
from .options import problem as option_problem

VERSION = 1
MAX_INT = 10 ** 15          # ids and seeds: exact as doubles, so the JSON form is safe too
#: One fps range for stories, PCAL files and the BVH files rendered from them: a
#: BVH frame time of 1/fps must be one its reader accepts (at most 1,000 s).
MIN_FPS = 1e-3
#: Coordinates, scene units: the magnitude scenes are read with (``scene.load``).
MAX_COORD = 1e7
#: Body sizes, scene units: height and width from MIN_SIZE, all at most MAX_SIZE.
MIN_SIZE, MAX_SIZE = 1e-3, 1e6
Format = Literal["pcal", "json"]
_IDENT = re.compile(r"[^\W\d]\w*\Z")


@dataclass(frozen=True, slots=True)
class Subject:
    id: int
    name: str
    body: Body
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Path:
    """One straight path of one subject.  A stationary path has ``start == end``."""

    subject: int
    start: Vec3
    end: Vec3
    start_frame: int
    end_frame: int
    action: str
    params: tuple[tuple[str, ParamValue], ...] = ()
    span: Span | None = field(default=None, compare=False, repr=False)

    @property
    def length(self) -> float:
        return math.dist(self.start, self.end)

    @property
    def frames(self) -> int:
        return self.end_frame - self.start_frame + 1

    def param(self, key: str, default: ParamValue | None = None) -> ParamValue | None:
        for k, v in self.params:
            if k == key:
                return v
        return default


@dataclass(frozen=True, slots=True)
class Document:
    fps: float
    subjects: tuple[Subject, ...]
    paths: tuple[Path, ...]
    story: str | None = None
    seed: int | None = None
    version: int = VERSION
    #: scene and plan options it was planned with (:mod:`padlc.pcal.options`)
    options: tuple[tuple[str, ParamValue], ...] = ()

    def subject(self, key: int | str) -> Subject:
        for s in self.subjects:
            if s.id == key or s.name == key:
                return s
        raise KeyError(key)

    def paths_of(self, subject: int) -> tuple[Path, ...]:
        return tuple(p for p in self.paths if p.subject == subject)

    @property
    def frame_count(self) -> int:
        """Frames of the whole animation: last end frame + 1."""
        return max((p.end_frame for p in self.paths), default=-1) + 1


# numbers --------------------------------------------------------------------

def fmt_number(x: float) -> str:
    """PCAL's text of a number (:func:`padlc.numbers.fmt_number`: ``10``, ``-2.5``,
    ``1e-07``, never ``-0``); PCAL holds finite numbers only."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"PCAL cannot hold the number {x!r}")
    return _core_fmt(x)


def fmt_value(v: ParamValue) -> str:
    if isinstance(v, tuple):
        return "(" + ", ".join(fmt_number(c) for c in v) + ")"
    if isinstance(v, str):
        return v if _IDENT.match(v) else quote(v)
    return fmt_number(v)


# validation (shared by reader and writer) -------------------------------------

def fps_problem(fps: float, max_fps: float) -> str | None:
    """Why ``fps`` is out of the one range of stories, PCAL and BVH files (None: fine)."""
    if math.isfinite(fps) and MIN_FPS <= fps <= max_fps:
        return None
    return f"fps must be from {fmt_number(MIN_FPS)} to {fmt_number(max_fps)}"


def size_problem(key: str, v: float) -> str | None:
    """Why a body size (``height``, ``width`` or ``arm``) is out of range."""
    low = 0.0 if key == "arm" else MIN_SIZE
    if math.isfinite(v) and low <= v <= MAX_SIZE:
        return None
    return f"{key} must be from {fmt_number(low)} to {fmt_number(MAX_SIZE)}"


def value_problem(v: ParamValue) -> str | None:
    """Why a parameter value cannot be held (a number beyond a double, a huge vector)."""
    nums = v if isinstance(v, tuple) else (v,) if isinstance(v, float | int) else ()
    if not all(math.isfinite(c) for c in nums):
        return "must be a finite number" if not isinstance(v, tuple) else \
            "must have finite coordinates"
    return None

def validate(doc: Document, config: Config = DEFAULT) -> list[Diagnostic]:
    """Every inconsistency of ``doc``, as diagnostics at the entries' spans."""
    out: list[Diagnostic] = []
    lim = config.limits
    if doc.version != VERSION:
        out.append(error(f"unsupported PCAL version {doc.version} (padlc reads version "
                         f"{VERSION})"))
    why = fps_problem(doc.fps, lim.max_fps)
    if why is not None:
        out.append(error(f"{why}, not {doc.fps!r}"))
    if doc.seed is not None and not 0 <= doc.seed <= MAX_INT:
        out.append(error(f"seed must be from 0 to {MAX_INT}, not {doc.seed}"))
    for key, value in doc.options:
        why = option_problem(key, value)
        if why is not None:
            out.append(error(why))
    ids: dict[int, Subject] = {}
    names: dict[str, Subject] = {}
    for s in doc.subjects:
        if not 1 <= s.id <= MAX_INT:
            out.append(error(f"subject id must be from 1 to {MAX_INT}, not {s.id}", s.span))
        if s.id in ids:
            out.append(error(f"duplicate subject id {s.id}", s.span,
                             _first_line("first used", ids[s.id].span)))
        if s.name in names:
            out.append(error(f"duplicate subject name '{s.name}'", s.span,
                             _first_line("first used", names[s.name].span)))
        if not _IDENT.match(s.name):
            out.append(error(f"subject name {s.name!r} is not a name", s.span))
        if s.body.kind not in KINDS:
            out.append(error(f"unknown kind '{s.body.kind}'", s.span,
                             f"the kinds are: {', '.join(KINDS)}"))
        for k in ("height", "width", "arm"):
            v = getattr(s.body, k)
            why = size_problem(k, v)
            if why is not None:
                out.append(error(f"{why} ({k} of '{s.name}' is {v!r})", s.span))
        ids.setdefault(s.id, s)
        names.setdefault(s.name, s)
    if len(doc.subjects) > lim.max_subjects:
        out.append(error(f"{len(doc.subjects)} subjects, more than the limit of "
                         f"{lim.max_subjects}"))
    last: dict[int, Path] = {}
    for p in doc.paths:
        if p.subject not in ids:
            out.append(error(f"path of unknown subject {p.subject}", p.span,
                             "declare it first: subject 1 alice: human, height 30."))
        if not all(math.isfinite(c) for c in p.start + p.end):
            out.append(error("coordinates must be finite numbers", p.span))
        elif not all(abs(c) <= MAX_COORD for c in p.start + p.end):
            out.append(error(f"coordinates must be from -{fmt_number(MAX_COORD)} to "
                             f"{fmt_number(MAX_COORD)}", p.span))
        if p.start_frame < 0 or p.end_frame < 0:
            out.append(error("frames must be 0 or more", p.span))
        elif p.end_frame < p.start_frame:
            out.append(error(f"end frame {p.end_frame} is before start frame "
                             f"{p.start_frame}", p.span))
        elif p.end_frame > lim.max_frame:
            out.append(error(f"frame {p.end_frame} is beyond the limit of {lim.max_frame}",
                             p.span))
        if not _IDENT.match(p.action):
            out.append(error(f"action {p.action!r} is not a name", p.span))
        for k, v in p.params:
            why = value_problem(v)
            if why is not None:
                out.append(error(f"parameter '{k}' {why}", p.span))
        keys = [k for k, _ in p.params]
        for k in sorted({k for k in keys if keys.count(k) > 1}):
            out.append(error(f"parameter '{k}' is given twice", p.span))
        prev = last.get(p.subject)
        if prev is not None and p.start_frame <= prev.end_frame:
            out.append(error(f"path starts at frame {p.start_frame}, before the previous path "
                             f"of subject {p.subject} ends (frame {prev.end_frame})", p.span,
                             "paths of a subject are listed in time order without overlap"))
        last[p.subject] = p
    if len(doc.paths) > lim.max_statements * 100:
        out.append(error(f"{len(doc.paths)} paths, more than the limit"))
    return out


def _first_line(what: str, span: Span | None) -> str | None:
    return f"{what} on line {span.line}" if span is not None else None
