"""PADL text -> syntax tree (:mod:`padlc.padl.syntax`), or a PadlSyntaxError.

The LALR parser runs with an inline transformer, so the syntax nodes are built
while parsing, straight from tokens (which always carry positions), without an
intermediate lark tree or ``propagate_positions``.  The callbacks never raise:
meaning is checked later, in one pass that collects every problem.
"""

from __future__ import annotations

import threading
from typing import Any

from lark import Token, Transformer, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from ..errors import Diagnostic, PadlSyntaxError
from ..grammar import lalr
from ..model import RELATION_WORDS
from ..source import Source, Span, unquote
from . import syntax as s

#: How terminals are named in "expected ..." messages.
TERMINAL_WORDS = {
    "COMMA": "','", "DOT": "'.'", "COLON": "':'", "LPAR": "'('", "RPAR": "')'",
    "LBRACE": "'{'", "RBRACE": "'}'", "MINUS": "'-'",
    "NAME": "a name", "NUMBER": "a number", "FRAME": "a frame number",
    "STRING": "a string in double quotes", "$END": "the end of the file",
}
_ORDER = list(TERMINAL_WORDS)


@v_args(inline=True)
class _Builder(Transformer):  # type: ignore[type-arg]
    """Tokens -> syntax nodes.  ``source`` is set for the duration of one parse."""

    source: Source | None = None

    def _span(self, t: Token) -> Span:
        return Span(self.source, t.line, t.column, t.end_line, t.end_column)  # type: ignore[arg-type]

    def _name(self, t: Token) -> s.Name:
        return s.Name(str(t), self._span(t))

    def _number(self, t: Token) -> s.Number:
        return s.Number(float(t), str(t), self._span(t))

    # items ---------------------------------------------------------------
    def start(self, *items: s.Item) -> tuple[s.Item, ...]:
        return items

    def decl_string(self, kw: Token, value: Token) -> s.DeclString:
        k = self._name(kw)
        v = s.String(unquote(value), self._span(value))
        return s.DeclString(k, v, k.span.to(v.span))

    def decl_number(self, kw: Token, value: Token) -> s.DeclNumber:
        k = self._name(kw)
        v = self._number(value)
        return s.DeclNumber(k, v, k.span.to(v.span))

    def decl_character(self, kw: Token, name: Token, kind: Token, *attrs: s.Attr) -> s.DeclCharacter:
        k = self._name(kw)
        kd = self._name(kind)
        end = attrs[-1].span if attrs else kd.span
        return s.DeclCharacter(k, self._name(name), kd, attrs, k.span.to(end))

    def attr(self, key: Token, value: Token) -> s.Attr:
        k = self._name(key)
        v = self._number(value)
        return s.Attr(k, v, k.span.to(v.span))

    def statement(self, action: Token, subjects: s.Subjects, time: s.Time,
                  place: s.Place, *params: s.Param) -> s.Statement:
        a = self._name(action)
        end = params[-1].span if params else place.span
        return s.Statement(a, subjects, time, place, params, a.span.to(end))

    # parts ---------------------------------------------------------------
    def subject(self, name: Token) -> s.Subjects:
        n = self._name(name)
        return s.Subjects((n,), False, n.span)

    def group(self, lbrace: Token, *rest: Token) -> s.Subjects:
        ns = tuple(self._name(t) for t in rest[:-1])
        return s.Subjects(ns, True, self._span(lbrace).to(self._span(rest[-1])))

    def _frame(self, t: Token) -> s.Frame:
        # Python refuses int() of more than 4300 digits; anything beyond 18 digits
        # is far past the frame limit anyway, so it becomes a huge sentinel value.
        text = str(t)
        value = int(text) if len(text) <= 19 else (-(10 ** 19) if text[0] == "-" else 10 ** 19)
        return s.Frame(value, self._span(t))

    def time(self, start: Token, end: Token | None = None) -> s.Time:
        a = self._frame(start)
        b = self._frame(end) if end is not None else None
        return s.Time(a, b, a.span.to(b.span) if b else a.span)

    def vector(self, lpar: Token, *rest: Token) -> s.Vector:
        vs = tuple(self._number(t) for t in rest[:-1])
        return s.Vector(vs, self._span(lpar).to(self._span(rest[-1])))

    def word(self, name: Token) -> s.Word:
        n = self._name(name)
        return s.Word(n, n.span)

    def relative(self, relation: Token, obj: Token, rpar: Token, *distance: Token) -> s.Relative:
        r = self._name(relation)
        d = tuple(self._name(t) for t in distance)
        end = d[-1].span if d else self._span(rpar)
        # a quoted object name reaches names that are not plain words (Blender's
        # "House.001", a PLY file's "rock.ply")
        name = s.Name(unquote(obj), self._span(obj)) if obj.type == "STRING" else self._name(obj)
        return s.Relative(r, name, d, r.span.to(end))

    def param(self, key: Token, value: s.Value) -> s.Param:
        k = self._name(key)
        return s.Param(k, value, k.span.to(value.span))

    def number(self, t: Token) -> s.Number:
        return self._number(t)

    def string(self, t: Token) -> s.String:
        return s.String(unquote(t), self._span(t))


_builder = _Builder()
_lock = threading.Lock()


def _parser() -> Any:
    return lalr("padl.lark", transformer=_builder)


def parse(source: Source) -> s.Story:
    """Parse a whole story.  Raises :class:`PadlSyntaxError` at the first syntax error."""
    parser = _parser()
    with _lock:
        _builder.source = source
        try:
            items = parser.parse(source.text)
        except UnexpectedInput as exc:
            raise PadlSyntaxError(describe_syntax_error(source, exc)) from None
        finally:
            _builder.source = None
    return s.Story(source, items)


# syntax errors in words -------------------------------------------------------

def _expected_words(names: set[str]) -> str:
    words = sorted({TERMINAL_WORDS.get(n, n) for n in names},
                   key=lambda w: (_ORDER.index(k) if (k := _key_of(w)) else 99, w))
    if len(words) == 1:
        return words[0]
    return ", ".join(words[:-1]) + " or " + words[-1]


def _key_of(word: str) -> str | None:
    for k, v in TERMINAL_WORDS.items():
        if v == word:
            return k
    return None


def _previous_text(text: str, pos: int) -> tuple[str, int]:
    """The last non-blank character before ``pos`` (skipping comments), and its line."""
    i = pos - 1
    while i >= 0:
        line_start = text.rfind("\n", 0, i + 1) + 1
        hash_at = _comment_start(text[line_start:i + 1])
        if hash_at is not None:
            i = line_start + hash_at - 1
            continue
        if not text[i].isspace():
            return text[i], text.count("\n", 0, i) + 1
        i -= 1
    return "", 0


def _comment_start(line: str) -> int | None:
    in_str = False
    for k, c in enumerate(line):
        if c == '"':
            in_str = not in_str
        elif c == "#" and not in_str:
            return k
    return None


def _previous_word(text: str, pos: int) -> str:
    i = pos
    while i > 0 and text[i - 1].isspace():
        i -= 1
    j = i
    while j > 0 and (text[j - 1].isalnum() or text[j - 1] == "_"):
        j -= 1
    return text[j:i]


def describe_syntax_error(source: Source, exc: UnexpectedInput,
                          padl: bool = True) -> Diagnostic:
    """lark's exception as a diagnostic in words; ``padl`` adds PADL-specific hints."""
    text = source.text
    hint: str | None = None
    if isinstance(exc, UnexpectedToken):
        tok = exc.token
        expected = set(exc.expected) if exc.expected else set(exc.accepts or ())
        if tok.type == "$END":
            span = source.end_span()
            msg = f"unexpected end of file; expected {_expected_words(expected)}"
            if "DOT" in expected:
                hint = "every statement and declaration ends with '.'"
            return Diagnostic("error", msg, span, hint)
        span = Span(source, tok.line, tok.column, tok.end_line, tok.end_column)
        found = str(tok)
        msg = f"expected {_expected_words(expected)}, found '{found}'"
        prev_char, prev_line = _previous_text(text, tok.start_pos or 0)
        if not padl:
            pass
        elif "DOT" in expected and prev_line and prev_line < tok.line and tok.type == "NAME":
            hint = f"did you forget the '.' at the end of line {prev_line}?"
        elif _previous_word(text, tok.start_pos or 0) in RELATION_WORDS and "LPAR" in expected | {"LPAR"} \
                and tok.type == "NAME":
            rel = _previous_word(text, tok.start_pos or 0)
            hint = f"put the object in parentheses: {rel}({found})"
        elif tok.type == "DOT" and "MINUS" in expected and text[tok.end_pos or 0:(tok.end_pos or 0) + 1].isdigit():
            hint = "frames are whole numbers: 0-120"
        elif tok.type == "DOT" and "COMMA" in expected:
            hint = ("an action statement is: action, subject, time, initial position "
                    "[, key: value ...].")
        elif "COLON" in expected and tok.type in ("FRAME", "NUMBER", "NAME"):
            hint = "separate the fields of a statement with commas: walk, alice, 0-120, ..."
        return Diagnostic("error", msg, span, hint)
    if isinstance(exc, UnexpectedCharacters):
        pos = exc.pos_in_stream or 0
        ch = text[pos] if 0 <= pos < len(text) else ""
        span = Span(source, exc.line, exc.column, exc.line, exc.column + 1)
        if ch == '"':
            return Diagnostic("error", "unterminated string", span,
                              "close the string with '\"' on the same line")
        allowed = set(exc.allowed or ())
        shown = repr(ch)[1:-1] if ch else ch
        msg = f"unexpected character '{shown}'"
        if allowed:
            msg += f"; expected {_expected_words(allowed)}"
        if ch == "." and "FRAME" in allowed:
            hint = "frames are whole numbers: 0-120"
        return Diagnostic("error", msg, span, hint)
    # UnexpectedEOF and anything else lark may add
    return Diagnostic("error", "unexpected end of file", source.end_span())
