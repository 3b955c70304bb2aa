"""Source text and positions.

Every syntax node, checked statement and PCAL entry carries a :class:`Span`
pointing back at the text it came from, so any later stage can report an error
at the user's own words.  Lines and columns are 1-based (like lark's); columns
count Unicode code points; ``end_col`` is exclusive.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True, eq=False)
class Source:
    """A named text: a story file, a PCAL file, a scene description.

    ``name`` is the file name as the user gave it (it is what error messages
    print); ``text`` is the whole decoded text.
    """

    name: str
    text: str
    _lines: tuple[str, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # Split on "\n" only, as lark counts lines; drop the "\r" of CRLF files.
        lines = self.text.split("\n")
        if lines and lines[-1] == "":
            lines.pop()
        object.__setattr__(self, "_lines", tuple(ln.removesuffix("\r") for ln in lines))

    def line(self, number: int) -> str:
        """The text of 1-based line ``number`` without its end of line ('' if none)."""
        if 1 <= number <= len(self._lines):
            return self._lines[number - 1]
        return ""

    @property
    def line_count(self) -> int:
        return len(self._lines)

    def span(self, line: int, col: int, end_line: int | None = None,
             end_col: int | None = None) -> Span:
        return Span(self, line, col, line if end_line is None else end_line,
                    col + 1 if end_col is None else end_col)

    def end_span(self) -> Span:
        """A one-character span just after the last character of the text."""
        n = max(self.line_count, 1)
        col = len(self.line(n)) + 1
        return Span(self, n, col, n, col + 1)


_ESCAPES = {"n": "\n", "t": "\t", "r": "\r"}
_QUOTE = {"\\": "\\\\", '"': '\\"', "\n": "\\n", "\t": "\\t", "\r": "\\r"}


def quote(text: str) -> str:
    """``text`` as a double-quoted string literal of PADL and PCAL."""
    return '"' + "".join(_QUOTE.get(c, c) for c in text) + '"'


def unquote(literal: str) -> str:
    """The value of a string literal (with its quotes): the inverse of :func:`quote`."""
    out = []
    it = iter(literal[1:-1])
    for c in it:
        if c == "\\":
            nxt = next(it, "")
            out.append(_ESCAPES.get(nxt, nxt))
        else:
            out.append(c)
    return "".join(out)


@dataclass(frozen=True, slots=True)
class Span:
    """A range of source text: from (line, col) up to (end_line, end_col), exclusive.

    ``source`` is excluded from comparison and repr so that nodes compare by
    their content and position only.
    """

    source: Source | None = field(compare=False, repr=False)
    line: int
    col: int
    end_line: int
    end_col: int

    @property
    def file(self) -> str:
        return self.source.name if self.source is not None else "<unknown>"

    def to(self, other: Span) -> Span:
        """The span from the start of ``self`` to the end of ``other``."""
        return Span(self.source, self.line, self.col, other.end_line, other.end_col)

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


_WORD = re.compile(r"[^\W\d]\w*")


def name_literal(name: str) -> str:
    """How PADL writes an object name: as is if it is a plain word, else quoted."""
    return name if _WORD.fullmatch(name) else quote(name)
