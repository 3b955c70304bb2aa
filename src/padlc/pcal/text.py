"""PCAL's text form: the canonical writer and the reader with spans (the format
itself is described in :mod:`padlc.pcal`; grammar: ``grammars/pcal.lark``)."""


from __future__ import annotations

from typing import Any

from lark import Token, Tree
from lark.exceptions import UnexpectedInput

from ..config import DEFAULT, Config
from ..errors import Diagnostic, PcalError, error
from ..grammar import lalr
from ..hints import describe_syntax_error, did_you_mean
from ..model import Body, Vec3
from ..source import Source, Span, quote, unquote
from ..version import padlc_version
from .model import MAX_INT, VERSION, Document, ParamValue, Path, Subject, fmt_number, fmt_value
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


class _Reader:
    HEADERS = ("pcal", "fps", "story", "seed", "options")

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
            elif entry.data == "options":
                self.options(entry, kw, headers)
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
                       headers.get("story"), headers.get("seed"), headers.get("pcal", VERSION),
                       headers.get("options", ()))
        return doc, self.diags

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
