"""Loading the lark grammars.

The files in the checkout's top-level ``grammars/`` folder are the source of
truth.  A wheel ships them as ``padlc/grammars/*.lark`` (see pyproject.toml);
an editable install has no copy inside the package, so we fall back to the
checkout's folder next to ``src/``.
"""

from __future__ import annotations

import functools
from importlib import resources
from pathlib import Path
from typing import Any

from lark import Lark


def grammar_path(name: str) -> Path:
    """Where grammar ``name`` (e.g. ``"padl.lark"``) is read from."""
    packaged = resources.files("padlc") / "grammars" / name
    if packaged.is_file():
        return Path(str(packaged))
    checkout = Path(__file__).resolve().parents[2] / "grammars" / name
    if checkout.is_file():
        return checkout
    raise FileNotFoundError(f"padlc is installed without its grammar {name!r}")


def grammar_text(name: str) -> str:
    return grammar_path(name).read_text(encoding="utf-8")


@functools.cache
def lalr(name: str, **options: Any) -> Lark:
    """A LALR parser for grammar ``name``, built once per process.

    The contextual lexer lets the same digits be a FRAME in a time range and a
    NUMBER elsewhere.
    """
    return Lark(grammar_text(name), parser="lalr", lexer="contextual", **options)
