"""The PADL front end: grammar, syntax tree, checks.

``read_story(path)`` reads, parses and checks a story file; ``parse`` and
``check`` are the two stages on their own.
"""

from __future__ import annotations

from pathlib import Path

from ..config import DEFAULT, Config
from ..errors import InputError
from ..source import Source, read_source
from .check import ObjectLoader, check
from .parser import parse
from .story import Story


def read_story(path: str | Path, config: Config = DEFAULT,
               objects: ObjectLoader | None = None) -> Story:
    """Read, parse and check the story file at ``path``."""
    source = read_source(path)
    return check_source(source, config, objects)


def check_source(source: Source, config: Config = DEFAULT,
                 objects: ObjectLoader | None = None) -> Story:
    if len(source.text) > config.limits.max_input_bytes:
        raise InputError.in_file(source.name, None, f"story is larger than the limit of "
                                 f"{config.limits.max_input_bytes} bytes")
    return check(parse(source), config, objects)


__all__ = ["Story", "check", "check_source", "parse", "read_story"]
