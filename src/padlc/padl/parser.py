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
from lark.exceptions import UnexpectedInput

from ..errors import PadlCheckError, PadlSyntaxError
from ..grammar import lalr
from ..hints import describe_syntax_error
from ..source import Source, Span, unquote
from . import syntax as s

#: How terminals are named in "expected ..." messages.


class _TooManyStatements(Exception):
    """Raised by the builder at the first statement beyond the limit: the cap holds
    while parsing, before a huge story's nodes fill the memory."""

    def __init__(self, span: Span) -> None:
        super().__init__("too many statements")
        self.span = span


@v_args(inline=True)
class _Builder(Transformer):  # type: ignore[type-arg]
    """Tokens -> syntax nodes.  ``source``, ``limit`` (most statements; None: no
    limit) and ``count`` are set for the duration of one parse."""

    source: Source | None = None
    limit: int | None = None
    count: int = 0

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
        self.count += 1
        if self.limit is not None and self.count > self.limit:
            raise _TooManyStatements(a.span)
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


def parse(source: Source, max_statements: int | None = None) -> s.Story:
    """Parse a whole story.  Raises :class:`PadlSyntaxError` at the first syntax
    error, and :class:`PadlCheckError` at statement ``max_statements + 1`` (counted
    while parsing: the lexer and parser stream, so a story far beyond the cap
    costs no more memory than the cap)."""
    parser = _parser()
    with _lock:
        _builder.source, _builder.limit, _builder.count = source, max_statements, 0
        try:
            items = parser.parse(source.text)
        except UnexpectedInput as exc:
            raise PadlSyntaxError(describe_syntax_error(source, exc)) from None
        except _TooManyStatements as exc:
            raise PadlCheckError.at(exc.span, "the story has more statements than the limit "
                                    f"of {max_statements}", "split it into several stories"
                                    ) from None
        finally:
            _builder.source, _builder.limit, _builder.count = None, None, 0
    return s.Story(source, items)


