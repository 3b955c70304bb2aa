"""PCAL's text form: the canonical writer and the reader with spans (the format
itself is described in :mod:`padlc.pcal`; grammar: ``grammars/pcal.lark``)."""


from __future__ import annotations

import threading
from typing import Any

from lark import Token, Transformer, Tree
from lark.exceptions import UnexpectedInput

from ..config import DEFAULT, Config
from ..errors import Diagnostic, PcalError, error
from ..grammar import lalr
from ..hints import describe_syntax_error, did_you_mean
from ..model import Body, Vec3
from ..source import Source, Span, quote, unquote
from ..version import padlc_version
from .model import (
    MAX_INT,
    VERSION,
    Document,
    ParamValue,
    Path,
    Subject,
    fmt_number,
    fmt_value,
    fps_problem,
)
from .options import KEYS as OPTION_KEYS
from .options import problem as option_problem

# writer -----------------------------------------------------------------------

def dumps_text(doc: Document) -> str:
    """The canonical text of ``doc`` (valid: see :func:`padlc.pcal.dumps`)."""
    lines = [f"pcal {doc.version}.", f"fps {fmt_number(doc.fps)}."]
    if doc.story is not None:
        lines.append(f"story {quote(doc.story)}.")
    if doc.seed is not None:
        lines.append(f"seed {doc.seed}.")
    if doc.options:
        lines.append("options " + ", ".join(f"{k}: {fmt_value(v)}" for k, v in doc.options)
                     + ".")
    for s in doc.subjects:
        b = s.body
        lines.append(f"subject {s.id} {s.name}: {b.kind}, height {fmt_number(b.height)}, "
                     f"width {fmt_number(b.width)}, arm {fmt_number(b.arm)}.")
    for p in doc.paths:
        extra = "".join(f", {k}: {fmt_value(v)}" for k, v in p.params)
        lines.append(f"path {p.subject}: {fmt_value(p.start)}, {fmt_value(p.end)}, "
                     f"{p.start_frame}, {p.end_frame}, {p.action}{extra}.")
    return "\n".join(lines) + "\n"


# reader -----------------------------------------------------------------------

def loads_text(source: Source, config: Config = DEFAULT) -> tuple[Document, list[Diagnostic]]:
    """The document of PCAL text, and the problems the reader found (and repaired)."""
    return _Reader(source, config).read()


class _Entries(Transformer):  # type: ignore[type-arg]
    """The parser's callbacks: each entry is read as soon as it is parsed (``reader``
    is set for the duration of one parse), so no tree of the whole file is built and
    memory grows with the document, not with lark's nodes."""

    reader: _Reader | None = None

    def _read(self, data: str, children: list[Any]) -> None:
        assert self.reader is not None
        self.reader.entry(Tree(data, children))

    def header_number(self, children: list[Any]) -> None:
        self._read("header_number", children)

    def header_string(self, children: list[Any]) -> None:
        self._read("header_string", children)

    def options(self, children: list[Any]) -> None:
        self._read("options", children)

    def subject(self, children: list[Any]) -> None:
        self._read("subject", children)

    def path(self, children: list[Any]) -> None:
        self._read("path", children)

    def start(self, children: list[Any]) -> None:
        return None


_entries = _Entries()
_lock = threading.Lock()


class _Reader:
    HEADERS = ("pcal", "fps", "story", "seed", "options")

    def __init__(self, source: Source, config: Config) -> None:
        self.source = source
        self.config = config
        self.diags: list[Diagnostic] = []
        self.headers: dict[str, Any] = {}
        self.subjects: list[Subject] = []
        self.paths: list[Path] = []
        self.seen_entry = False
        self.max_paths = config.limits.max_statements * 100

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
        parser = lalr("pcal.lark", transformer=_entries)
        with _lock:
            _entries.reader = self
            try:
                parser.parse(self.source.text)
            except UnexpectedInput as exc:
                raise PcalError(describe_syntax_error(self.source, exc, padl=False)) from None
            finally:
                _entries.reader = None
        headers = self.headers
        if not self.seen_entry:
            self.diags.append(Diagnostic("error", "empty PCAL file", None,
                                         "a PCAL file starts with its version: pcal 1.",
                                         self.source.name))
        if "fps" not in headers and self.seen_entry and not self.diags:
            self.diags.append(Diagnostic("error", "missing 'fps' entry", None, "add: fps 30.",
                                         self.source.name))
        doc = Document(headers.get("fps", self.config.fps), tuple(self.subjects),
                       tuple(self.paths), headers.get("story"), headers.get("seed"),
                       headers.get("pcal", VERSION), headers.get("options", ()))
        return doc, self.diags

    def entry(self, entry: Tree[Any]) -> None:
        """One entry, in file order (called by the parser as it is parsed)."""
        kw: Token = entry.children[0]  # type: ignore[assignment]
        if entry.data in ("header_number", "header_string"):
            self.header(entry, kw, self.headers, self.seen_entry)
        elif entry.data == "options":
            self.options(entry, kw, self.headers)
        elif entry.data == "subject":
            self.expect(kw, "subject")
            if len(self.subjects) >= self.config.limits.max_subjects:
                raise PcalError.at(self.span(kw), "more subjects than the limit of "
                                   f"{self.config.limits.max_subjects}")
            self.subjects.append(self.subject(entry))
        else:
            self.expect(kw, "path")
            if len(self.paths) >= self.max_paths:
                raise PcalError.at(self.span(kw), f"more paths than the limit of "
                                   f"{self.max_paths}")
            self.paths.append(self.path(entry))
        if "pcal" not in self.headers and not self.diags:
            self.fail(kw, "a PCAL file starts with its version: pcal 1.")
        self.seen_entry = True

    def expect(self, kw: Token, word: str) -> None:
        if str(kw) != word:
            self.fail(kw, f"expected '{word}', found '{kw}'")

    def header(self, entry: Tree[Any], kw: Token, headers: dict[str, Any], seen: bool) -> None:
        key, value = str(kw), entry.children[1]
        assert isinstance(value, Token)
        if key not in self.HEADERS:
            self.fail(kw, f"unknown entry '{key}'", did_you_mean(key, self.HEADERS))
            return
        if key == "options":
            self.fail(value, "'options' takes key: value pairs: options cell: 1, up: y.")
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
                               f"(padlc {padlc_version()} reads version {VERSION})")
        if key == "story":
            headers[key] = unquote(str(value))
        elif key == "fps":
            fps = float(value)
            why = fps_problem(fps, self.config.limits.max_fps)
            if why is not None:
                self.fail(value, f"{why}, not {value}")
                fps = self.config.fps
            headers[key] = fps
        else:
            seed = self.int_of(value, key)
            if seed < 0:
                self.fail(value, f"seed must be 0 or more, not {value}")
                seed = 0
            headers[key] = seed

    def options(self, entry: Tree[Any], kw: Token, headers: dict[str, Any]) -> None:
        """``options key: value, ...``: checked here, with spans; bad ones are dropped."""
        if str(kw) != "options":
            self.fail(kw, f"unknown entry '{kw}'", did_you_mean(str(kw), self.HEADERS))
            return
        if "options" in headers:
            self.fail(kw, "duplicate 'options' entry")
            return
        out: list[tuple[str, ParamValue]] = []
        for p in entry.children[1:]:
            assert isinstance(p, Tree)
            key_tok, value = p.children
            key, v = str(key_tok), self.value(value)
            why = option_problem(key, v)
            if why is not None:
                self.fail(key_tok, why, did_you_mean(key, OPTION_KEYS)  # type: ignore[arg-type]
                          if key not in OPTION_KEYS else None)
            elif key != "terrain" and any(k == key for k, _ in out):
                self.fail(key_tok, f"option '{key}' is given twice")  # type: ignore[arg-type]
            else:
                out.append((key, v))
        headers["options"] = tuple(out)

    def subject(self, entry: Tree[Any]) -> Subject:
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

    def path(self, entry: Tree[Any]) -> Path:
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
