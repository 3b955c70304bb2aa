"""PCAL: the quantitative path control language -- data model, writer, reader.

A :class:`Document` is what the planner produces and the renderer consumes:
per subject (by ``id``), a sequence of straight paths, each
``start (x, y, z), end (x, y, z), start frame, end frame, action`` (frames
inclusive).  Text form (grammar: ``grammars/pcal.lark``)::

    pcal 1.
    fps 30.
    story "village.padl".
    seed 0.
    subject 1 alice: human, height 30, width 4, arm 10.
    path 1: (10, 0, 20), (15, 0, 20), 0, 40, walk, statement: 1.

Numbers are written in one locale-free form (:func:`fmt_number`): integral
values without a decimal point, others as Python's shortest round-trip
``repr``; so ``loads(dumps(doc)) == doc`` and outputs are byte-identical
across runs.  ``dumps(doc, "json")`` gives the same data as JSON.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from typing import Any, Literal

from lark import Token, Tree
from lark.exceptions import UnexpectedInput

from .config import DEFAULT, Config
from .errors import Diagnostic, PcalError, error
from .grammar import lalr
from .model import KINDS, Body, Vec3
from .source import Source, Span, quote, unquote

VERSION = 1
MAX_INT = 10 ** 15          # ids and seeds: exact as doubles, so the JSON form is safe too
ParamValue = float | str | Vec3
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
    """The canonical text of a number: ``10``, ``-2.5``, ``1e-07`` (never ``-0``)."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"PCAL cannot hold the number {x!r}")
    if x.is_integer() and abs(x) < 1e16:
        return str(int(x))
    return repr(x)


def _fmt_value(v: ParamValue) -> str:
    if isinstance(v, tuple):
        return "(" + ", ".join(fmt_number(c) for c in v) + ")"
    if isinstance(v, str):
        return v if _IDENT.match(v) else quote(v)
    return fmt_number(v)


# validation (shared by reader and writer) -------------------------------------

def validate(doc: Document, config: Config = DEFAULT) -> list[Diagnostic]:
    """Every inconsistency of ``doc``, as diagnostics at the entries' spans."""
    out: list[Diagnostic] = []
    lim = config.limits
    if doc.version != VERSION:
        out.append(error(f"unsupported PCAL version {doc.version} (padlc reads version "
                         f"{VERSION})"))
    if not (math.isfinite(doc.fps) and 0 < doc.fps <= lim.max_fps):
        out.append(error(f"fps must be above 0 and at most {fmt_number(lim.max_fps)}, "
                         f"not {doc.fps!r}"))
    if doc.seed is not None and not 0 <= doc.seed <= MAX_INT:
        out.append(error(f"seed must be from 0 to {MAX_INT}, not {doc.seed}"))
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
            if not math.isfinite(v) or v < 0 or (v == 0 and k != "arm"):
                out.append(error(f"{k} of '{s.name}' must be above 0, not {v!r}", s.span))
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


# writer -----------------------------------------------------------------------

def dumps(doc: Document, format: Format = "pcal") -> str:
    """The canonical text (or JSON) of ``doc``.  Raises ``ValueError`` if invalid:
    the writer is fed by padlc's own stages, so an invalid document is a bug."""
    problems = validate(doc)
    if problems:
        raise ValueError("invalid PCAL document: " + "; ".join(d.message for d in problems))
    if format == "json":
        return json.dumps(to_json(doc), indent=2, ensure_ascii=False) + "\n"
    lines = [f"pcal {doc.version}.", f"fps {fmt_number(doc.fps)}."]
    if doc.story is not None:
        lines.append(f"story {quote(doc.story)}.")
    if doc.seed is not None:
        lines.append(f"seed {doc.seed}.")
    for s in doc.subjects:
        b = s.body
        lines.append(f"subject {s.id} {s.name}: {b.kind}, height {fmt_number(b.height)}, "
                     f"width {fmt_number(b.width)}, arm {fmt_number(b.arm)}.")
    for p in doc.paths:
        extra = "".join(f", {k}: {_fmt_value(v)}" for k, v in p.params)
        lines.append(f"path {p.subject}: {_fmt_value(p.start)}, {_fmt_value(p.end)}, "
                     f"{p.start_frame}, {p.end_frame}, {p.action}{extra}.")
    return "\n".join(lines) + "\n"


def to_json(doc: Document) -> dict[str, Any]:
    def num(x: float) -> int | float:
        x = float(x)
        return int(x) if x.is_integer() and abs(x) < 1e16 else x

    def val(v: ParamValue) -> Any:
        return [num(c) for c in v] if isinstance(v, tuple) else (v if isinstance(v, str)
                                                                  else num(v))
    return {
        "pcal": doc.version, "fps": num(doc.fps), "story": doc.story, "seed": doc.seed,
        "subjects": [{"id": s.id, "name": s.name, "kind": s.body.kind,
                      "height": num(s.body.height), "width": num(s.body.width),
                      "arm": num(s.body.arm)} for s in doc.subjects],
        "paths": [{"subject": p.subject, "start": val(p.start), "end": val(p.end),
                   "start_frame": p.start_frame, "end_frame": p.end_frame,
                   "action": p.action, "params": {k: val(v) for k, v in p.params}}
                  for p in doc.paths],
    }


# reader -----------------------------------------------------------------------

def loads(text: str, name: str = "<pcal>", config: Config = DEFAULT) -> Document:
    """Read PCAL text (or its JSON form, recognised by a leading ``{``)."""
    source = Source(name, text)
    if len(text) > config.limits.max_input_bytes:
        raise PcalError.in_file(name, None, "file is larger than the limit of "
                                f"{config.limits.max_input_bytes} bytes")
    found: list[Diagnostic] = []
    if text.lstrip().startswith("{"):
        from .pcal_json import from_json
        doc = from_json(source)
    else:
        doc, found = _Reader(source, config).read()
    # The reader has repaired what it reported (e.g. a bad fps), so validate
    # adds only the consistency problems; report all together, in file order.
    problems = found + validate(doc, config)
    if problems:
        problems = [d if d.span or d.file else Diagnostic(d.severity, d.message, None, d.hint,
                                                          name) for d in problems]
        problems.sort(key=lambda d: (d.span.line, d.span.col) if d.span else (1 << 30, 0))
        raise PcalError(problems)
    return doc


def read(path: str, config: Config = DEFAULT) -> Document:
    from .source import read_source
    src = read_source(path)
    return loads(src.text, src.name, config)


def _padlc_version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("padlc")
    except PackageNotFoundError:
        return "(uninstalled)"


class _Reader:
    HEADERS = ("pcal", "fps", "story", "seed")

    def __init__(self, source: Source, config: Config) -> None:
        self.source = source
        self.config = config
        self.diags: list[Diagnostic] = []

    def span(self, t: Token) -> Span:
        return Span(self.source, t.line, t.column, t.end_line, t.end_column)  # type: ignore[arg-type]

    def fail(self, t: Token, msg: str, hint: str | None = None) -> None:
        self.diags.append(error(msg, self.span(t), hint))

    def int_of(self, t: Token, what: str) -> int:
        v = float(t)
        if not v.is_integer() or abs(v) > MAX_INT:
            self.fail(t, f"{what} must be a whole number, not {t}")
            return 0
        return int(v)

    def read(self) -> tuple[Document, list[Diagnostic]]:
        from .padl.parser import describe_syntax_error
        try:
            tree = lalr("pcal.lark").parse(self.source.text)
        except UnexpectedInput as exc:
            raise PcalError(describe_syntax_error(self.source, exc, padl=False)) from None
        headers: dict[str, Any] = {}
        subjects: list[Subject] = []
        paths: list[Path] = []
        seen_entry = False
        for entry in tree.children:
            assert isinstance(entry, Tree)
            kw: Token = entry.children[0]  # type: ignore[assignment]
            if entry.data in ("header_number", "header_string"):
                self.header(entry, kw, headers, seen_entry)
            elif entry.data == "subject":
                self.expect(kw, "subject")
                subjects.append(self.subject(entry))
            else:
                self.expect(kw, "path")
                paths.append(self.path(entry))
            if "pcal" not in headers and not self.diags:
                self.fail(kw, "a PCAL file starts with its version: pcal 1.")
            seen_entry = True
        if not tree.children:
            self.diags.append(Diagnostic("error", "empty PCAL file", None,
                                         "a PCAL file starts with its version: pcal 1.",
                                         self.source.name))
        if "fps" not in headers and tree.children and not self.diags:
            self.diags.append(Diagnostic("error", "missing 'fps' entry", None, "add: fps 30.",
                                         self.source.name))
        doc = Document(headers.get("fps", self.config.fps), tuple(subjects), tuple(paths),
                       headers.get("story"), headers.get("seed"), headers.get("pcal", VERSION))
        return doc, self.diags

    def expect(self, kw: Token, word: str) -> None:
        if str(kw) != word:
            self.fail(kw, f"expected '{word}', found '{kw}'")

    def header(self, entry: Tree, kw: Token, headers: dict[str, Any], seen: bool) -> None:
        key, value = str(kw), entry.children[1]
        assert isinstance(value, Token)
        if key not in self.HEADERS:
            from .padl.check import did_you_mean
            self.fail(kw, f"unknown entry '{key}'", did_you_mean(key, self.HEADERS))
            return
        if key in headers:
            self.fail(kw, f"duplicate '{key}' entry")
            return
        if key == "pcal" and seen:
            self.fail(kw, "the version entry 'pcal 1.' must come first")
        is_string = entry.data == "header_string"
        if (key == "story") != is_string:
            self.fail(value, f"'{key}' takes {'a string' if key == 'story' else 'a number'}")
            return
        if key == "pcal" and str(value) != str(VERSION):
            # Later versions may change the rest of the format: stop here.
            raise PcalError.at(self.span(value), f"unsupported PCAL version {value} "
                               f"(padlc {_padlc_version()} reads version {VERSION})")
        if key == "story":
            headers[key] = unquote(str(value))
        elif key == "fps":
            fps = float(value)
            if not (0 < fps <= self.config.limits.max_fps):
                self.fail(value, f"fps must be above 0 and at most "
                          f"{fmt_number(self.config.limits.max_fps)}, not {value}")
                fps = self.config.fps
            headers[key] = fps
        else:
            seed = self.int_of(value, key)
            if seed < 0:
                self.fail(value, f"seed must be 0 or more, not {value}")
                seed = 0
            headers[key] = seed

    def subject(self, entry: Tree) -> Subject:
        _, id_tok, name, kind, *attrs = entry.children
        sizes: dict[str, float] = {}
        for a in attrs:
            assert isinstance(a, Tree)
            k, v = (str(c) for c in a.children)
            if k not in ("height", "width", "arm"):
                self.fail(a.children[0], f"unknown body size '{k}'")  # type: ignore[arg-type]
            sizes[k] = float(v)
        missing = [k for k in ("height", "width", "arm") if k not in sizes]
        if missing:
            self.fail(name, f"subject '{name}' lacks {', '.join(missing)}")  # type: ignore[arg-type]
        body = Body(str(kind), sizes.get("height", 1.0), sizes.get("width", 1.0),
                    sizes.get("arm", 0.0))
        return Subject(self.int_of(id_tok, "subject id"), str(name), body,  # type: ignore[arg-type]
                       self.span(entry.children[0]))  # type: ignore[arg-type]

    def path(self, entry: Tree) -> Path:
        kw, sid, start, end, f0, f1, action, *params = entry.children
        pairs: list[tuple[str, ParamValue]] = []
        for p in params:
            assert isinstance(p, Tree)
            key, value = p.children
            pairs.append((str(key), self.value(value)))
        return Path(self.int_of(sid, "subject id"), self.vec(start), self.vec(end),  # type: ignore[arg-type]
                    self.int_of(f0, "start frame"), self.int_of(f1, "end frame"),  # type: ignore[arg-type]
                    str(action), tuple(pairs),
                    self.span(kw).to(self.span(action)))  # type: ignore[arg-type]

    @staticmethod
    def vec(t: Any) -> Vec3:
        nums = [float(c) for c in t.children if c.type == "NUMBER"]
        return (nums[0], nums[1], nums[2])

    def value(self, v: Any) -> ParamValue:
        if v.data == "vector":
            return self.vec(v)
        tok = v.children[0]
        if v.data == "number":
            return float(tok)
        if v.data == "string":
            return unquote(str(tok))
        return str(tok)
