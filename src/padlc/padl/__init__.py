"""The PADL front end: grammar, syntax tree, checks.

``read_story(path)`` reads, parses and checks a story file; ``parse`` and
``check`` are the two stages on their own.
"""

from __future__ import annotations

import gc
from pathlib import Path

from ..config import DEFAULT, Config
from ..errors import InputError
from ..fileio import read_source
from ..source import Source
from .check import ObjectLoader, check
from .parser import parse
from .story import Story


def read_story(path: str | Path, config: Config = DEFAULT,
               objects: ObjectLoader | None = None) -> Story:
    """Read, parse and check the story file at ``path``."""
    source = read_source(path, cap=config.limits.max_input_bytes, what="story")
    return check_source(source, config, objects)


def check_source(source: Source, config: Config = DEFAULT,
                 objects: ObjectLoader | None = None) -> Story:
    if len(source.text) > config.limits.max_input_bytes:
        raise InputError.in_file(source.name, None, f"story is larger than the limit of "
                                 f"{config.limits.max_input_bytes} bytes")
    # The front end builds many small objects that all stay alive until the
    # story is checked; the cyclic garbage collector finds nothing to free in
    # them but costs about 40% of the time on large stories, so it is paused.
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        return check(parse(source, config.limits.max_statements), config, objects)
    finally:
        if was_enabled:
            gc.enable()


__all__ = ["Story", "check", "check_source", "parse", "read_story"]
