"""Hints shared by every reader: "did you mean", and lark syntax errors in words.

Core module (no stage imports): the PADL, PCAL and scene readers all use it.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from .errors import Diagnostic
from .model import RELATION_WORDS
from .source import Source, Span, name_literal, quote

TERMINAL_WORDS = {
    "COMMA": "','", "DOT": "'.'", "COLON": "':'", "LPAR": "'('", "RPAR": "')'",
    "LBRACE": "'{'", "RBRACE": "'}'", "MINUS": "'-'",
    "NAME": "a name", "NUMBER": "a number", "FRAME": "a frame number",
    "STRING": "a string in double quotes", "$END": "the end of the file",
}
_ORDER = list(TERMINAL_WORDS)


def did_you_mean(word: str, choices: Iterable[str]) -> str | None:
    match = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    if not match:
        return None
    lit = name_literal(match[0])
    if lit != match[0]:     # not a plain word: show how to write it
        return f"did you mean {lit}? (a name that is not a plain word goes in quotes)"
    return f"did you mean '{match[0]}'?"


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


def _last_char(text: str, pos: int) -> int:
    """The index of the last non-blank character before ``pos``, comments skipped; -1: none."""
    i = pos - 1
    while i >= 0:
        line_start = text.rfind("\n", 0, i + 1) + 1
        hash_at = _comment_start(text[line_start:i + 1])
        if hash_at is not None:
            i = line_start + hash_at - 1
            continue
        if not text[i].isspace():
            return i
        i -= 1
    return -1


def _previous_line(text: str, pos: int) -> int:
    """The line of the last non-blank character before ``pos`` (skipping comments); 0: none."""
    i = _last_char(text, pos)
    return text.count("\n", 0, i) + 1 if i >= 0 else 0


def _unended_line(text: str, pos: int) -> int:
    """The line before the one holding ``pos`` when that line looks like the start of
    a statement (``word,`` first) and the text before it does not end with ``.``
    (comments skipped): a statement left without its full stop.  0: no such line."""
    line_start = text.rfind("\n", 0, pos) + 1
    head = text[line_start:].lstrip()
    word = len(head) - len(head.lstrip("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ_"))
    if word == 0 or not head[word:].lstrip().startswith(","):
        return 0
    i = _last_char(text, line_start)
    return 0 if i < 0 or text[i] == "." else text.count("\n", 0, i) + 1


def _dotted_name(text: str, pos: int) -> str | None:
    """The object name around a '.' at ``pos`` inside a relation's parentheses
    (``in_front_of(House.001)``), or None."""
    open_at = text.rfind("(", 0, pos)
    close_at = text.find(")", pos)
    if open_at < 0 or close_at < 0 or "\n" in text[open_at:close_at]:
        return None
    name = text[open_at + 1:close_at].strip()
    if not name or '"' in name or "," in name:
        return None
    return name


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
        prev_line = _previous_line(text, tok.start_pos or 0)
        unended = _unended_line(text, tok.start_pos or 0) if padl else 0
        dotted = (_dotted_name(text, tok.start_pos or 0) if padl and tok.type == "DOT"
                  and "RPAR" in expected else None)
        if not padl:
            pass
        elif unended and unended < tok.line:
            hint = f"did you forget the '.' at the end of line {unended}?"
        elif dotted is not None:
            rel = _previous_word(text, text.rfind("(", 0, tok.start_pos or 0))
            hint = (f"a name that is not a plain word goes in quotes: "
                    f"{rel}({quote(dotted)})")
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
