"""PCAL: the quantitative path control language -- data model, writer, reader.

A :class:`Document` is what the planner produces and the renderer consumes:
per subject (by ``id``), a sequence of straight paths, each
``start (x, y, z), end (x, y, z), start frame, end frame, action`` (frames
inclusive).  Text form (grammar: ``grammars/pcal.lark``)::

    pcal 1.
    fps 30.
    story "village.padl".
    seed 0.
    options cell: 1, up: y, terrain: "ground*", connectivity: 4, candidates: 3.
    subject 1 alice: human, height 30, width 4, arm 10.
    path 1: (10, 0, 20), (15, 0, 20), 0, 40, walk, statement: 1.

``story`` is the PADL file, relative to the PCAL file's folder (files written
by padlc before 0.2 hold it relative to where the compile ran; readers look
in both places).  ``options`` are the scene and plan options the story was
planned with (:mod:`padlc.pcal.options`), so that whoever reads the PCAL
rebuilds the same grid; a file without them was planned with the defaults.

Numbers are written in one locale-free form (:func:`fmt_number`): integral
values without a decimal point, others as Python's shortest round-trip
``repr``; so ``loads(dumps(doc)) == doc`` and outputs are byte-identical
across runs.  ``dumps(doc, "json")`` gives the same data as JSON.

Modules: :mod:`~padlc.pcal.model` (data and consistency rules),
:mod:`~padlc.pcal.text` (text writer and reader), :mod:`~padlc.pcal.jsonform`
(the JSON form), :mod:`~padlc.pcal.options` (recorded options).
"""

from __future__ import annotations

import json

from ..config import DEFAULT, Config
from ..errors import Diagnostic, PcalError
from ..fileio import read_source
from ..source import Source
from .jsonform import from_json, to_json
from .model import (
    MAX_COORD,
    MAX_INT,
    MAX_SIZE,
    MIN_FPS,
    MIN_SIZE,
    VERSION,
    Document,
    Format,
    ParamValue,
    Path,
    Subject,
    fmt_number,
    validate,
)
from .options import apply_options, options_of
from .text import dumps_text, loads_text
from .track import positions as track_positions

__all__ = ["MAX_COORD", "MAX_INT", "MAX_SIZE", "MIN_FPS", "MIN_SIZE", "VERSION", "Document", "Format", "ParamValue", "Path", "Subject",
           "apply_options", "dumps", "track_positions", "fmt_number", "loads", "options_of", "read", "to_json",
           "validate"]


def dumps(doc: Document, format: Format = "pcal") -> str:
    """The canonical text (or JSON) of ``doc``.  Raises ``ValueError`` if invalid:
    the writer is fed by padlc's own stages, so an invalid document is a bug."""
    problems = validate(doc)
    if problems:
        raise ValueError("invalid PCAL document: " + "; ".join(d.message for d in problems))
    if format == "json":
        return json.dumps(to_json(doc), indent=2, ensure_ascii=False) + "\n"
    return dumps_text(doc)


def loads(text: str, name: str = "<pcal>", config: Config = DEFAULT) -> Document:
    """Read PCAL text (or its JSON form, recognised by a leading ``{``)."""
    source = Source(name, text)
    if len(text) > config.limits.max_input_bytes:
        raise PcalError.in_file(name, None, "file is larger than the limit of "
                                f"{config.limits.max_input_bytes} bytes")
    found: list[Diagnostic] = []
    if text.lstrip().startswith("{"):
        doc = from_json(source)
    else:
        doc, found = loads_text(source, config)
    # The reader has repaired what it reported (e.g. a bad fps), so validate
    # adds only the consistency problems; report all together, in file order.
    problems = found + validate(doc, config)
    if problems:
        problems = [d if d.span or d.file else Diagnostic(d.severity, d.message, None, d.hint,
                                                          name) for d in problems]
        problems.sort(key=lambda d: (d.span.line, d.span.col) if d.span else (1 << 30, 0))
        raise PcalError(problems)
    return doc


def read(path: str, config: Config = DEFAULT) -> Document:
    """Read the PCAL file at ``path`` (a regular file of at most the input limit)."""
    src = read_source(path, cap=config.limits.max_input_bytes, what="PCAL file")
    return loads(src.text, src.name, config)
