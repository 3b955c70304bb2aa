"""Reading the JSON form of PCAL (``padlc ... --format json`` writes it).

Kept apart from :mod:`padlc.pcal.text` because its error reporting is different:
JSON has no PCAL spans, so messages name the file and the JSON path.
"""

from __future__ import annotations

import json
import math
from typing import Any

from ..errors import PcalError
from ..model import Body
from ..numbers import INT_LIMIT
from ..source import Source
from .model import Document, ParamValue, Path, Subject


class _Bad(Exception):
    def __init__(self, where: str, msg: str) -> None:
        super().__init__(f"{where}: {msg}")


def _get(obj: Any, key: str, where: str) -> Any:
    if not isinstance(obj, dict):
        raise _Bad(where, "must be an object")
    if key not in obj:
        raise _Bad(f"{where}.{key}" if where else key, "missing")
    return obj[key]


def _num(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _Bad(where, "must be a finite number")
    try:
        f = float(v)
    except OverflowError:                   # an int beyond the range of a double
        raise _Bad(where, "must be a finite number") from None
    if not math.isfinite(f):
        raise _Bad(where, "must be a finite number")
    return f


def _int(v: Any, where: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise _Bad(where, "must be a whole number")
    if abs(v) > 10 ** 15:
        raise _Bad(where, "is too large")
    return int(v)


def _str(v: Any, where: str) -> str:
    if not isinstance(v, str):
        raise _Bad(where, "must be a string")
    return v


def _vec(v: Any, where: str) -> tuple[float, float, float]:
    if not isinstance(v, list) or len(v) != 3:
        raise _Bad(where, "must be [x, y, z]")
    return (_num(v[0], where), _num(v[1], where), _num(v[2], where))


def _value(v: Any, where: str) -> ParamValue:
    if isinstance(v, str):
        return v
    if isinstance(v, list):
        return _vec(v, where)
    return _num(v, where)


def from_json(source: Source) -> Document:
    try:
        data = json.loads(source.text)
    except json.JSONDecodeError as exc:
        raise PcalError.in_file(source.name, exc.lineno, f"invalid JSON: {exc.msg} "
                                f"(column {exc.colno})") from None
    except RecursionError:
        raise PcalError.in_file(source.name, None, "JSON nested too deeply") from None
    except ValueError as exc:               # e.g. an integer of more than 4300 digits
        raise PcalError.in_file(source.name, None, f"invalid JSON: {exc}") from None
    try:
        return _document(data)
    except _Bad as exc:
        raise PcalError.in_file(source.name, None, str(exc)) from None


def _document(data: Any) -> Document:
    version = _int(_get(data, "pcal", ""), "pcal")
    fps = _num(_get(data, "fps", ""), "fps")
    story = data.get("story")
    if story is not None:
        story = _str(story, "story")
    seed = data.get("seed")
    if seed is not None:
        seed = _int(seed, "seed")
    options_raw = data.get("options", [])
    if not isinstance(options_raw, list):
        raise _Bad("options", "must be an array of [key, value] pairs")
    options = []
    for i, o in enumerate(options_raw):
        if not (isinstance(o, list) and len(o) == 2 and isinstance(o[0], str)):
            raise _Bad(f"options[{i}]", "must be a [key, value] pair")
        options.append((o[0], _value(o[1], f"options[{i}]")))
    subjects_raw = _get(data, "subjects", "")
    paths_raw = _get(data, "paths", "")
    if not isinstance(subjects_raw, list) or not isinstance(paths_raw, list):
        raise _Bad("subjects/paths", "must be arrays")
    subjects = []
    for i, s in enumerate(subjects_raw):
        w = f"subjects[{i}]"
        body = Body(_str(_get(s, "kind", w), f"{w}.kind"),
                    _num(_get(s, "height", w), f"{w}.height"),
                    _num(_get(s, "width", w), f"{w}.width"),
                    _num(_get(s, "arm", w), f"{w}.arm"))
        subjects.append(Subject(_int(_get(s, "id", w), f"{w}.id"),
                                _str(_get(s, "name", w), f"{w}.name"), body))
    paths = []
    for i, p in enumerate(paths_raw):
        w = f"paths[{i}]"
        params = p.get("params", {}) if isinstance(p, dict) else {}
        if not isinstance(params, dict):
            raise _Bad(f"{w}.params", "must be an object")
        paths.append(Path(
            _int(_get(p, "subject", w), f"{w}.subject"),
            _vec(_get(p, "start", w), f"{w}.start"), _vec(_get(p, "end", w), f"{w}.end"),
            _int(_get(p, "start_frame", w), f"{w}.start_frame"),
            _int(_get(p, "end_frame", w), f"{w}.end_frame"),
            _str(_get(p, "action", w), f"{w}.action"),
            tuple((str(k), _value(v, f"{w}.params.{k}")) for k, v in params.items())))
    return Document(fps, tuple(subjects), tuple(paths), story, seed, version, tuple(options))


def to_json(doc: Document) -> dict[str, Any]:
    def num(x: float) -> int | float:
        x = float(x)
        return int(x) if x.is_integer() and abs(x) < INT_LIMIT else x

    def val(v: ParamValue) -> Any:
        return [num(c) for c in v] if isinstance(v, tuple) else (v if isinstance(v, str)
                                                                  else num(v))
    return {
        "pcal": doc.version, "fps": num(doc.fps), "story": doc.story, "seed": doc.seed,
        "options": [[k, val(v)] for k, v in doc.options],
        "subjects": [{"id": s.id, "name": s.name, "kind": s.body.kind,
                      "height": num(s.body.height), "width": num(s.body.width),
                      "arm": num(s.body.arm)} for s in doc.subjects],
        "paths": [{"subject": p.subject, "start": val(p.start), "end": val(p.end),
                   "start_frame": p.start_frame, "end_frame": p.end_frame,
                   "action": p.action, "params": {k: val(v) for k, v in p.params}}
                  for p in doc.paths],
    }
