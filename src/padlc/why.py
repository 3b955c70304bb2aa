"""``padlc why OUT FRAME``: which statement, PCAL path and clip frame made a frame.

The provenance of a render (:mod:`padlc.motion.provenance`) is read from what
``padlc render`` wrote: beside a BVH, its ``OUT.provenance.json``; inside a glTF
shot, each character node's ``extras.padlc.provenance``; inside a USD shot, each
character prim's ``customData["padlc"]["provenance"]`` (a JSON string).  For one
frame it prints the statement (story file, line and text), the PCAL segment and
path (file, line, frames), and the source: the clip and its frame and playback
rate, or what generated it (idle material, a held pose, a blend with its weight,
the foot lock's weight per leg).  For a range ``A-B`` it prints one line per
stretch of frames with the same statement, path and source.
"""

from __future__ import annotations

import hashlib
import json
import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import Diagnostic, InputError, escape_display, warning
from .fileio import read_capped
from .hints import did_you_mean
from .motion.bvh import MAX_BVH_BYTES
from .motion.database import transition_of
from .motion.provenance import (
    SUFFIX,
    WHY_TEXT,
    WHYS,
    ClipRef,
    FrameSource,
    Provenance,
    from_dict,
    provenance_path,
)

GLTF_SUFFIXES = (".glb", ".gltf")
USD_SUFFIXES = (".usda", ".usdc", ".usd")
#: The most a provenance file or a glTF JSON may hold (bytes).
MAX_JSON_BYTES = 512 * 1024 * 1024
_FRAMES = re.compile(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?")
_GLB_MAGIC, _GLB_JSON = 0x46546C67, 0x4E4F534A        # "glTF", "JSON" little-endian


@dataclass(frozen=True, slots=True)
class Asked:
    """What ``padlc why`` found: the subjects' records and the frames asked for."""

    output: str
    records: tuple[Provenance, ...]
    first: int
    last: int


def parse_frames(text: str) -> tuple[int, int]:
    """``"120"`` -> (120, 120); ``"100-140"`` -> (100, 140).  Raises ValueError."""
    m = _FRAMES.fullmatch(text)
    if m is None:
        raise ValueError(f"{text!r} is not a frame (N) or a range of frames (A-B)")
    a = int(m.group(1))
    b = int(m.group(2)) if m.group(2) is not None else a
    if b < a:
        raise ValueError(f"the range {text!r} ends before it starts")
    return a, b


# reading -----------------------------------------------------------------------------------

def read_records(output: str) -> tuple[list[Provenance], list[Diagnostic]]:
    """Every subject's provenance in ``output`` (a BVH, its provenance file, a glTF or
    USD shot) and warnings (a provenance file that belongs to another BVH)."""
    low = output.lower()
    if low.endswith(GLTF_SUFFIXES):
        return _from_gltf(output), []
    if low.endswith(USD_SUFFIXES):
        return _from_usd(output), []
    if low.endswith(SUFFIX):
        return [from_dict(_json(output, read_capped(output, MAX_JSON_BYTES, "file")),
                          output)], []
    _exists(output, "BVH file")
    side = provenance_path(output)
    if not side.is_file():
        raise InputError.in_file(output, None, f"it has no provenance file ({side.name})",
                                 "padlc render writes OUT.provenance.json beside every BVH: "
                                 "render it again")
    prov = from_dict(_json(str(side), read_capped(side, MAX_JSON_BYTES, "file")), str(side))
    warns = []
    want = prov.bvh_sha256
    if want is not None and want != hashlib.sha256(
            read_capped(output, MAX_BVH_BYTES, "BVH file")).hexdigest():
        warns.append(warning(f"its provenance file ({side.name}) belongs to another version "
                             "of it: the BVH changed since it was rendered", file=output))
    return [prov], warns


def _exists(path: str, what: str) -> None:
    """Raise the user error :func:`padlc.fileio.read_capped` gives unless ``path`` is
    a regular file (no such file, a folder, a FIFO, ...)."""
    if not Path(path).is_file():
        read_capped(path, 0, what)
        raise InputError.in_file(path, None, "no such file")    # (it went in between)


def _json(where: str, data: bytes) -> Any:
    try:
        return json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise InputError.in_file(where, None, f"not valid JSON ({exc})") from None


def _gltf_json(output: str) -> Any:
    """The JSON of a glTF file (``.gltf``), or the JSON chunk of a GLB."""
    if output.lower().endswith(".gltf"):
        return _json(output, read_capped(output, MAX_JSON_BYTES, "glTF file"))
    _exists(output, "GLB file")
    try:
        with open(output, "rb") as fh:
            head = fh.read(20)
            if len(head) < 20:
                raise ValueError("too short")
            magic, _, _, size, kind = struct.unpack("<IIIII", head)
            if magic != _GLB_MAGIC or kind != _GLB_JSON or size > MAX_JSON_BYTES:
                raise ValueError("no GLB header and JSON chunk")
            data = fh.read(size)
    except OSError as exc:
        raise InputError.in_file(output, None, f"cannot read it ({exc.strerror})") from None
    except ValueError as exc:
        raise InputError.in_file(output, None, f"not a GLB file ({exc})") from None
    return _json(output, data)


def _from_gltf(output: str) -> list[Provenance]:
    g = _gltf_json(output)
    nodes = g.get("nodes", []) if isinstance(g, dict) else []
    out = []
    for node in nodes if isinstance(nodes, list) else []:
        extras = node.get("extras") if isinstance(node, dict) else None
        pad = extras.get("padlc") if isinstance(extras, dict) else None
        if isinstance(pad, dict) and pad.get("provenance") is not None:
            out.append(from_dict(pad["provenance"], output))
    if not out:
        raise InputError.in_file(output, None, "it holds no padlc provenance (no character "
                                 "node has extras.padlc.provenance)",
                                 "padlc render -o SHOT.glb writes it: render it again")
    return out


def _from_usd(output: str) -> list[Provenance]:
    try:
        from pxr import Tf, Usd
    except ImportError:                     # pragma: no cover - usd-core is a dependency
        raise InputError.in_file(output, None, "reading USD needs the usd-core package, "
                                 "which is not installed", "pip install usd-core") from None
    _exists(output, "USD file")
    try:
        stage = Usd.Stage.Open(output, Usd.Stage.LoadNone)
    except Tf.ErrorException:
        raise InputError.in_file(output, None, "usd-core cannot open it: not a USD layer"
                                 ) from None
    out = []
    for prim in stage.Traverse():
        pad = prim.GetCustomDataByKey("padlc")
        text = pad.get("provenance") if isinstance(pad, dict) else None
        if isinstance(text, str):
            out.append(from_dict(_json(output, text.encode("utf-8")), output))
    if not out:
        raise InputError.in_file(output, None, "it holds no padlc provenance (no character "
                                 "prim has customData padlc.provenance)",
                                 "padlc render -o SHOT.usda writes it: render it again")
    return out


# asking ------------------------------------------------------------------------------------

def ask(output: str, first: int, last: int, subject: str | None = None
        ) -> tuple[Asked, list[Diagnostic]]:
    """The records of ``output`` for frames ``first..last`` (of ``subject``; None: every
    subject in it); raises :class:`InputError` for an unknown subject or a frame out
    of range."""
    records, warns = read_records(output)
    if subject is not None:
        names = [r.subject for r in records]
        if subject not in names:
            hint = did_you_mean(subject, names)
            raise InputError.in_file(output, None, f"no subject '{subject}' in it (it has "
                                     f"{', '.join(names)})", hint)
        records = [r for r in records if r.subject == subject]
    for r in records:
        if last >= r.frames:
            span = f"frames 0-{r.frames - 1}" if r.frames else "no frames"
            bad = first if first >= r.frames else last
            raise InputError.in_file(output, None, f"frame {bad} is out of range: "
                                     f"'{r.subject}' has {span}")
    return Asked(output, tuple(records), first, last), warns


def why(output: str, first: int, last: int | None = None, subject: str | None = None,
        as_json: bool = False) -> tuple[str, list[Diagnostic]]:
    """``padlc why``: the text to print for frame ``first`` (to ``last``, when given)
    of ``output`` (``subject``; None: every subject in it), and the warnings to show."""
    last = first if last is None else last
    asked, warns = ask(output, first, last, subject)
    if as_json:
        return to_json(asked), warns
    blocks = [describe(asked.records[k], first) if first == last
              else describe_range(asked.records[k], first, last)
              for k in range(len(asked.records))]
    return "\n".join(blocks), warns


def to_json(asked: Asked) -> str:
    data = {"output": asked.output, "frames": [asked.first, asked.last],
            "subjects": [{"subject": r.subject, "fps": r.fps,
                          "frames": [r.at(t).to_dict()
                                     for t in range(asked.first, asked.last + 1)]}
                         for r in asked.records]}
    return json.dumps(data, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


# describing ---------------------------------------------------------------------------------

def _num(x: float, nd: int = 2) -> str:
    return f"{x:.{nd}f}"


def _statement(fs: FrameSource) -> list[str]:
    seg = fs.segment
    if seg is None:
        return ["  statement: none (the frame is between statements)"]
    num = f"statement {seg.statement}" if seg.statement >= 0 else \
        "a statement without a number (a hand-written PCAL file)"
    where = f"{escape_display(fs.story or '(story)')}:{seg.line}" if seg.line is not None \
        else "line unknown (rendered without the story)"
    out = [f"  {num}, {where}"]
    if seg.text is not None and seg.line is not None:
        out.append(f"    {seg.line} | {escape_display(seg.text)}")
    return out


def _pcal(fs: FrameSource) -> str:
    seg, p = fs.segment, fs.path
    if seg is None or p is None:
        return "  PCAL: no path (between statements)"
    at = f"{escape_display(fs.pcal or '(PCAL)')}:{p.line}" if p.line is not None \
        else "line unknown"
    n = len(seg.paths)
    return (f"  PCAL segment: {escape_display(seg.action)}, frames {seg.start}-{seg.end} "
            f"({n} path{'s' * (n != 1)}); path {seg.paths.index(p) + 1}, {at}, frames "
            f"{p.start}-{p.end}")


def _source(fs: FrameSource) -> list[str]:
    c = fs.clip
    stands = f"; stands: {WHY_TEXT[WHYS.index(fs.why)]}" if fs.why else ""
    if fs.source == "clip" and fs.why == "missing" and c is not None:
        # (a walk's start or stop clip plays for the walk)
        base = (transition_of(c.action) or (c.action, ""))[0]
        stands = f"; the database has no clips of the action: {base} clips play instead"
    if fs.source == "hold" or c is None:
        return [f"  source: generated standing, breathing from the database's standing frame "
                f"(it has nothing that stands){stands}"]
    what = "clip" if fs.source == "clip" else "idle material from clip"
    rate = f"{_num(fs.rate)}x" + (" (backwards)" if fs.rate < 0 else "")
    rep = f", repetition {fs.repeat[0]} of {fs.repeat[1]}" if fs.repeat is not None else ""
    frame = _num(fs.source_frame) if fs.source_frame is not None else "?"
    return [f"  source: {what} {_clip_name(c)}, frame {frame} of 0-{c.frames - 1}, at {rate}{rep}{stands}"]


def _clip_name(c: ClipRef) -> str:
    """``walk/02_01 (file walk/02_01.bvh)``; the built-in library's as it names them."""
    file = c.file if c.file.startswith("(") else f"(file {c.file})"
    return f"{escape_display(c.name)} {escape_display(file)}"


def _generated(fs: FrameSource) -> list[str]:
    out = []
    if fs.blend > 0 and fs.blend_from is not None:
        clip, frame = fs.blend_from
        src = "generated standing" if clip is None else \
            f"{escape_display(clip.name)} frame {_num(frame or 0.0)}"
        out.append(f"  generated: blend, weight {_num(fs.blend, 3)} of the pose it blends "
                   f"from ({src})")
    for leg, w in fs.locks:
        out.append(f"  generated: foot lock, weight {_num(w, 3)} ({', '.join(leg)} "
                   "re-solved)")
    if not out and fs.source == "clip":
        out.append("  played as the clip is (up to the skeleton's scale and the path's "
                   "root translation and heading)")
    return out


def describe(p: Provenance, t: int) -> str:
    """The text of frame ``t`` of ``p``."""
    fs = p.at(t)
    head = f"{escape_display(p.subject)}, frame {t} of 0-{p.frames - 1} ({t / p.fps:.3f} s " \
           f"at {p.fps:g} fps)"
    return "\n".join([head, *_statement(fs), _pcal(fs), *_source(fs), *_generated(fs)]) + "\n"


def _key(fs: FrameSource) -> tuple[object, ...]:
    return (fs.segment, fs.path, fs.source, fs.why, fs.clip, fs.repeat, fs.blend > 0,
            tuple(leg for leg, _ in fs.locks))


def describe_range(p: Provenance, first: int, last: int) -> str:
    """One line per stretch of frames ``first..last`` of ``p`` with one statement,
    path and source."""
    lines = [f"{escape_display(p.subject)}, frames {first}-{last} of 0-{p.frames - 1}"]
    group: list[FrameSource] = []
    for t in range(first, last + 2):
        fs = p.at(t) if t <= last else None
        if group and (fs is None or _key(fs) != _key(group[0])):
            lines.append(_line(group))
            group = []
        if fs is not None:
            group.append(fs)
    return "\n".join(lines) + "\n"


def _line(group: list[FrameSource]) -> str:
    a, b = group[0], group[-1]
    seg = a.segment
    if seg is None:
        what = "no statement"
    else:
        where = f" ({escape_display(a.story or '(story)')}:{seg.line})" \
            if seg.line is not None else ""
        what = f"statement {seg.statement} {escape_display(seg.action)}{where}"
    path = "no path" if a.path is None or seg is None else \
        f"path {seg.paths.index(a.path) + 1}/{len(seg.paths)}" + (
            f" (line {a.path.line})" if a.path.line is not None else "")
    if a.clip is None:
        src = "generated standing (breathing)"
    else:
        kind = "clip" if a.source == "clip" else "idle"
        fr = _num(a.source_frame or 0.0) if a.source_frame is not None else "?"
        if len(group) > 1 and b.source_frame is not None:
            fr += f"-{_num(b.source_frame)}"
        rates = [fs.rate for fs in group]
        rate = f"{_num(min(rates))}x" if max(rates) - min(rates) < 0.005 else \
            f"{_num(min(rates))}-{_num(max(rates))}x"
        src = f"{kind} {escape_display(a.clip.name)} {fr} at {rate}"
    extra = []
    if a.why:
        extra.append(f"stands: {a.why}")
    if a.repeat is not None:
        extra.append(f"repetition {a.repeat[0]}/{a.repeat[1]}")
    if a.blend > 0:
        extra.append(f"blend <= {_num(max(fs.blend for fs in group), 3)}")
    if a.locks:
        extra.append(f"foot lock <= {_num(max(fs.lock for fs in group), 3)}")
    tail = f"  [{', '.join(extra)}]" if extra else ""
    frames = f"{a.frame}-{b.frame}" if b.frame > a.frame else f"{a.frame}"
    return f"  {frames:>11}  {what}; {path}; {src}{tail}"
