"""The error model: diagnostics with positions, and one exception tree.

A :class:`Diagnostic` is one message (error or warning) about the user's input,
with the span it is about and an optional hint.  It renders as::

    story.padl:3:31: error: unknown object 'houseB'
      3 | walk, alice, 0-120, behind_of(houseB) close.
        |                               ^^^^^^
        = hint: did you mean 'houseA'?

Inputs without columns (BVH, scene files) use ``file`` and ``line`` instead of
a span and render as ``clip.bvh:120: error: ...``.

Every user-facing failure is a :class:`PadlcError` holding one or more error
diagnostics; stages subclass it.  Internal bugs stay plain Python exceptions.
"""

from __future__ import annotations

import re
import tomllib
import unicodedata
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal, Self

from .source import Span

Severity = Literal["error", "warning"]


@dataclass(frozen=True, slots=True)
class Diagnostic:
    """One message about the input.  ``span`` wins over ``file``/``line``."""

    severity: Severity
    message: str
    span: Span | None = None
    hint: str | None = None
    file: str | None = None
    line: int | None = None

    @property
    def location(self) -> str:
        if self.span is not None:
            return str(self.span)
        if self.file is not None and self.line is not None:
            return f"{self.file}:{self.line}"
        return self.file or ""

    def render(self) -> str:
        """The message as the CLI prints it.  Control and bidirectional-override
        characters from the input (a lone CR, an ANSI escape, U+202E) are shown
        escaped (``\\x1b``, ``\\u202e``), in the source line, the file name, the
        message and the hint alike, so that a story cannot garble or spoof the
        terminal; the caret follows the escaped line."""
        loc = escape_display(self.location)
        message = escape_display(self.message, keep_newlines=True)
        head = f"{loc}: {self.severity}: {message}" if loc else \
            f"{self.severity}: {message}"
        out = [head]
        gutter = 0
        if self.span is not None and self.span.source is not None:
            text = self.span.source.line(self.span.line)
            if text:
                number = str(self.span.line)
                gutter = len(number)
                out.append(f" {number} | {escape_display(text)}")
                out.append(f" {' ' * gutter} | {_caret(text, self.span)}")
        if self.hint:
            hint = escape_display(self.hint, keep_newlines=True)
            out.append(f" {' ' * gutter} = hint: {hint}" if gutter
                       else f"  hint: {hint}")
        return "\n".join(out)


#: Characters that reorder or hide text in a terminal (Unicode bidirectional
#: controls) besides the C0/C1 controls: shown escaped in messages.
_BIDI = frozenset("\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e"
                  "\u2066\u2067\u2068\u2069")


def _escaped(ch: str) -> str | None:
    """The escape a character is displayed as, or None to show it as is."""
    if ch == "\t":
        return None
    if ch in "\r\n":
        return "\\r" if ch == "\r" else "\\n"
    o = ord(ch)
    if o < 0x20 or 0x7f <= o <= 0x9f or ch in _BIDI or ch in "\u2028\u2029" \
            or 0xd800 <= o <= 0xdfff:
        return f"\\x{o:02x}" if o <= 0xff else f"\\u{o:04x}"
    return None


def escape_display(text: str, keep_newlines: bool = False) -> str:
    """``text`` with control and bidi characters escaped for a terminal (tabs kept;
    ``keep_newlines``: line feeds too, for multi-line messages)."""
    if text.isprintable():                  # the common case, fast (bidi controls are not)
        return text
    return "".join(ch if (keep_newlines and ch == "\n") or (e := _escaped(ch)) is None
                   else e for ch in text)


def _display_width(ch: str) -> int:
    return 2 if unicodedata.east_asian_width(ch) in ("W", "F") else 1


def display_width(text: str) -> int:
    """Terminal columns of ``text`` (wide CJK characters count two)."""
    return sum(_display_width(c) for c in text)


def _caret(text: str, span: Span) -> str:
    """The marker line under ``text``: blanks (tabs kept) then ``^`` for the span.

    Wide (CJK) characters count two columns so the caret lines up in a terminal.
    """
    start = max(span.col - 1, 0)
    end = span.end_col - 1 if span.end_line == span.line else len(text)
    end = max(end, start + 1)
    pad = "".join("\t" if c == "\t" else " " * _shown_width(c) for c in text[:start])
    marked = text[start:end]
    width = sum(_shown_width(c) for c in marked) if marked else 1
    return pad + "^" * max(width, 1)


def _shown_width(ch: str) -> int:
    """Columns ``ch`` takes once displayed (escaped, if it is a control character)."""
    e = _escaped(ch)
    return len(e) if e is not None else _display_width(ch)


def error(message: str, span: Span | None = None, hint: str | None = None) -> Diagnostic:
    return Diagnostic("error", message, span, hint)


def warning(message: str, span: Span | None = None, hint: str | None = None,
            file: str | None = None) -> Diagnostic:
    return Diagnostic("warning", message, span, hint, file)


def render_all(diagnostics: Iterable[Diagnostic]) -> str:
    return "\n".join(d.render() for d in diagnostics)


class PadlcError(Exception):
    """Base of every error caused by the user's input (exit status 1).

    Holds one or more error diagnostics; ``str(exc)`` is their rendering.
    """

    def __init__(self, diagnostics: Diagnostic | Iterable[Diagnostic] | str) -> None:
        if isinstance(diagnostics, str):
            diagnostics = Diagnostic("error", diagnostics)
        if isinstance(diagnostics, Diagnostic):
            diagnostics = (diagnostics,)
        self.diagnostics: tuple[Diagnostic, ...] = tuple(diagnostics)
        if not self.diagnostics:
            raise ValueError("PadlcError needs at least one diagnostic")
        super().__init__(self.render())

    @classmethod
    def at(cls, span: Span | None, message: str, hint: str | None = None) -> Self:
        return cls(Diagnostic("error", message, span, hint))

    @classmethod
    def in_file(cls, file: str, line: int | None, message: str,
                hint: str | None = None) -> Self:
        return cls(Diagnostic("error", message, None, hint, file, line))

    @property
    def first(self) -> Diagnostic:
        return self.diagnostics[0]

    @property
    def span(self) -> Span | None:
        return self.first.span

    def render(self) -> str:
        text = render_all(self.diagnostics)
        n = sum(d.severity == "error" for d in self.diagnostics)
        if n > 1:
            text += f"\n{n} errors"
        return text

    def __str__(self) -> str:
        return self.render()


class InputError(PadlcError):
    """A file cannot be read at all (missing, not text, not writable)."""


class PadlSyntaxError(PadlcError):
    """The story does not follow the PADL grammar."""


class PadlCheckError(PadlcError):
    """The story parses but means something impossible (all problems together)."""


class PcalError(PadlcError):
    """A PCAL document is malformed or inconsistent."""


class SceneError(PadlcError):
    """A scene file is missing, unreadable or malformed."""


class PlanError(PadlcError):
    """A story cannot be planned in its scene (a place is blocked, too big a grid)."""


class BvhError(PadlcError):
    """A BVH file is malformed (the message names the file and line)."""


class MotionError(PadlcError):
    """A clip database or a render request is unusable."""


class DrawError(PadlcError):
    """A picture cannot be written: a missing encoder, a failed ffmpeg."""


class BatchError(PadlcError):
    """A batch cannot run at all (no scheduler, no output folder)."""


def toml_error(cls: type[PadlcError], display: str, exc: tomllib.TOMLDecodeError
               ) -> PadlcError:
    """tomllib's error as ``cls`` at the file and line it names."""
    m = re.search(r"\(at line (\d+), column (\d+)\)", str(exc))
    msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", str(exc))
    if m:
        return cls.in_file(display, int(m.group(1)), f"invalid TOML: {msg} (column {m.group(2)})")
    return cls.in_file(display, None, f"invalid TOML: {msg}")
