"""One cache entry per clip database: a warm load is one file, mapped.

The per-clip cache (:mod:`padlc.motion.database`) keys each clip by its file's
content, so a warm load of a 1,000-clip database still reads and hashes every
BVH file and opens a thousand entries (about 4 s here).  This cache keeps the
whole loaded database -- every clip's arrays and what the loader found -- in
one file, keyed by the database's *listing*: each clip file's path, size,
modification time (ns) and inode, the index file's, and the load's options.
Any file added, removed, replaced or touched changes the key, and the load
falls back to the per-clip cache (which checks contents).  A warm load stats
the files and maps one file; the arrays are read as they are used.

File layout (:mod:`padlc.cachecheck`'s framing): ``PADLCDB2``, the JSON header's
length and CRC-32, the JSON (version, key, the skeleton, the clips' metadata,
warnings, roles, height), then at the next 64-byte boundary the clips' float64
blocks, in order: ``trans (F, J, 3)``, ``rot (F, J, 4)``, ``pos (F, J, 3)``
(mapped read-only: nothing writes into a loaded clip).

An entry is data from disk, checked on every hit (:func:`load`); anything off is
a miss, and the database is loaded again (through the per-clip cache) and its
entry written anew: the framing (magic, lengths against the file's size, the
header's CRC-32 and padding), the version and key (the entry's file name), every
field's type and range (joint names and channels, parents before their
children, offsets and End Sites within the BVH reader's coordinate range, fps
within the BVH reader's range and every clip's within 0.1 % of the database's,
frame counts, speeds, heights and
every clip's :class:`~padlc.motion.database.ClipInfo`, role indices within the
skeleton, warnings' severities), and the blocks' layout: each clip's ``at`` is
where the previous one ends, and the blocks end where the file does; and the
blocks' CRC-32 (``crc``): a value changed inside them changed the render
silently.  That reads the whole entry on every warm load, about 1 s per GB (a
1,000-clip database maps 1.5 GB; without the CRC its warm load read only the
frames it used, in 60 ms).  (The per-clip entries, read in full anyway, are
checked to the last value.)
"""

from __future__ import annotations

import hashlib
import json
import os
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..cachecheck import (
    BIG,
    LOAD_ERRORS,
    flag,
    frame,
    items,
    map_data,
    need,
    num,
    nums,
    open_entry,
    optional_text,
    pairs,
    read_head,
    record,
    text,
    texts,
    whole,
)
from ..cachecheck import store as store_entry
from ..errors import Diagnostic
from ..fileio import cache_dir
from ..pcal.model import MIN_FPS
from .bvh import MAX_BVH_COORD, MAX_FPS, MAX_FRAMES, MAX_JOINTS
from .clipindex import Entry
from .roles import ROLE_NAMES, Roles
from .skeleton import POS_CHANNELS, ROT_CHANNELS, Motion, Skeleton

VERSION = 3              # 2: the header's CRC-32, version and key; every field checked
                         # 3: the blocks' CRC-32 (a flipped value changed the render)
_MAGIC = b"PADLCDB2"
_MAX_HEADER = 1 << 30
_KEYS = frozenset({"version", "key", "crc", "skeleton", "fps", "clips", "aliases", "warnings",
                   "roles", "height", "skipped", "bytes"})
_SKELETON = frozenset({"names", "parents", "offsets", "channels", "ends"})
_CLIP = frozenset({"name", "action", "source", "frames", "fps", "speed", "info", "at"})
_ROLES = frozenset(ROLE_NAMES)
_SORTED_ROLES = tuple(sorted(ROLE_NAMES))
_HOW = frozenset({"name", "structure", "clips.toml", "none"})
#: ``ClipInfo.up``: the up axes ``retarget.AXES`` names.
UP_AXES = frozenset({"x", "y", "z", "-x", "-y", "-z"})
#: ``ClipInfo.units``: what ``retarget.units_guess`` says.
UNITS = frozenset({"m", "dm", "in", "cm", "mm", "?"})
#: The fps a clip may have: the BVH reader's range (1 / Frame Time, rounded).
FPS_RANGE = (MIN_FPS * (1 - 1e-9), MAX_FPS * (1 + 1e-9))
#: The channel names a joint may have.
CHANNELS = frozenset(ROT_CHANNELS + POS_CHANNELS)
_SEVERITIES = frozenset({"error", "warning"})
_NUMBER = (float, int)


def database_key(root: Path, index_file: Path, entries: Sequence[Entry], options: object,
                 version: int) -> str | None:
    """The key of a database load, or None when a file cannot be stat'ed."""
    h = hashlib.sha256(repr((VERSION, version, str(root.resolve()), options)).encode())
    try:
        for e in entries:
            st = os.stat(e.path)
            h.update(repr((str(e.path), e.action, e.name, e.frames, st.st_size,
                           st.st_mtime_ns, st.st_ino)).encode())
        if index_file.is_file():
            st = os.stat(index_file)
            h.update(repr(("index", st.st_size, st.st_mtime_ns, st.st_ino)).encode())
    except OSError:
        return None
    return h.hexdigest()


def entry_path(key: str | None) -> Path | None:
    folder = cache_dir()
    return None if folder is None or key is None else folder / "databases" / f"{key}.db"


def _skeleton_json(s: Skeleton) -> dict[str, Any]:
    return {"names": list(s.names), "parents": [int(p) for p in s.parents],
            "offsets": s.offsets.tolist(), "channels": [list(c) for c in s.channels],
            "ends": [None if e is None else list(e) for e in s.end_sites]}


def check_parents(parents: Sequence[int]) -> None:
    """Joint 0 is a root and every joint's parent comes before it (BVH order)."""
    need(len(parents) and parents[0] == -1
         and all(0 <= p < j for j, p in enumerate(parents) if j))


def _skeleton(v: object) -> Skeleton:
    d = record(v, _SKELETON)
    names = texts(d["names"])
    j = len(names)
    need(1 <= j <= MAX_JOINTS)
    parents = [whole(p, -1, j - 1) for p in items(d["parents"], j)]
    check_parents(parents)
    # the BVH reader's range: beyond it the forward kinematics overflows
    offsets = [nums(o, 3, -MAX_BVH_COORD, MAX_BVH_COORD) for o in items(d["offsets"], j)]
    channels = tuple(texts(c) for c in items(d["channels"], j))
    need(all(CHANNELS.issuperset(c) for c in channels))
    ends = tuple(None if e is None else nums(e, 3, -MAX_BVH_COORD, MAX_BVH_COORD)
                 for e in items(d["ends"], j))
    return Skeleton(names, np.array(parents, np.int64), np.array(offsets, np.float64),
                    channels, ends)  # type: ignore[arg-type]


def check_info_json(v: object) -> None:
    """The types of a ``ClipInfo.to_json`` list (before ``ClipInfo.from_json``
    converts them): 13 fields, strings, flags, lists of strings and of pairs, numbers."""
    (up, forced, root, dropped, roles, how, source_height, units, scale, height, speed,
     retargeted, grade) = items(v, 13)
    for s in (up, root, units):
        text(s)
    for b in (forced, retargeted):
        flag(b)
    texts(dropped)
    pairs(roles)
    pairs(how)
    for x in (source_height, scale, height, speed, grade):
        num(x)


def check_info(info: Any, names: Sequence[str],
               seen: set[tuple[object, object]] | None = None) -> None:
    """A :class:`~padlc.motion.database.ClipInfo` as ``from_json`` made it: an up
    axis and a unit :data:`UP_AXES` and :data:`UNITS` name, every role of
    ``ROLE_NAMES`` with a joint among ``names`` (or none), how each was found,
    finite non-negative heights and speed, a positive scale (``from_json`` made
    the strings strings and the flags bools).  ``seen``: the
    (roles, how) tables checked already, against the same ``names`` (a
    database's clips share a few)."""
    need(info.up in UP_AXES and info.units in UNITS)
    table = (info.roles, info.how)
    if seen is None or table not in seen:
        known = set(names)
        need(tuple(r for r, _ in info.roles) == _SORTED_ROLES
             and all(n == "" or n in known for _, n in info.roles)
             and all(r in _ROLES and w in _HOW for r, w in info.how))
        if seen is not None:
            seen.add(table)
    need(0.0 <= info.source_height <= BIG and 0.0 <= info.height <= BIG
         and 0.0 <= info.speed <= BIG and 0.0 < info.scale <= BIG
         and 0.0 <= info.floor_grade <= BIG)


def _diag(d: Diagnostic) -> list[Any]:
    return [d.severity, d.message, d.hint, d.file, d.line]


def _diagnostic(v: object) -> Diagnostic:
    severity, message, hint, file, line = items(v, 5)
    need(severity in _SEVERITIES)
    return Diagnostic(severity, text(message), None, optional_text(hint), optional_text(file),
                      None if line is None else whole(line, 1, 1 << 62))


def _roles(v: object, j: int) -> Roles | None:
    if v is None:
        return None
    root, hips, head, left, right, how = items(v, 6)
    idx = [whole(x, -1, j - 1) for x in (root, hips, head, *items(left, 4), *items(right, 4))]
    ways = pairs(how)
    need(all(r in _ROLES and w in _HOW for r, w in ways))
    return Roles(idx[0], idx[1], idx[2], (idx[3], idx[4], idx[5], idx[6]),
                 (idx[7], idx[8], idx[9], idx[10]), ways)


def store(path: Path, db: Any) -> None:
    """Write the loaded database ``db`` (a :class:`~padlc.motion.database.ClipDatabase`)."""
    blocks: list[bytes] = []
    clips = []
    at = 0
    crc = 0
    for c in db.clips:
        arrays = [np.ascontiguousarray(c.motion.trans, "<f8"),
                  np.ascontiguousarray(c.motion.rot, "<f8"), np.ascontiguousarray(c.pos, "<f8")]
        clips.append({"name": c.name, "action": c.action, "source": c.source,
                      "frames": c.frames, "fps": c.motion.fps, "speed": c.speed,
                      "info": None if c.info is None else c.info.to_json(), "at": at})
        for a in arrays:
            blocks.append(a.tobytes())
            crc = zlib.crc32(blocks[-1], crc)
            at += a.nbytes
    roles = db.roles
    meta = {"version": VERSION, "key": path.stem, "crc": crc,
            "skeleton": _skeleton_json(db.skeleton),
            "fps": db.fps, "clips": clips, "aliases": [list(a) for a in db.aliases],
            "warnings": [_diag(d) for d in db.warnings],
            "roles": None if roles is None else [roles.root, roles.hips, roles.head,
                                                 list(roles.left), list(roles.right),
                                                 [list(h) for h in roles.how]],
            "height": db.measured_height, "skipped": [list(s) for s in db.skipped],
            "bytes": at}
    try:
        head = frame(_MAGIC, meta)
    except ValueError:
        return
    store_entry(path, head + b"".join(blocks))


def load(path: Path, folder: str, make_db: Any, make_clip: Any, make_info: Any) -> Any | None:
    """The database stored at ``path`` (built with the given constructors, to keep
    this module below :mod:`padlc.motion.database`), or None if it is not usable
    (see the module docstring for what is checked)."""
    try:
        with open_entry(path) as fh:
            meta, start, size = read_head(fh, _MAGIC, _MAX_HEADER)
            record(meta, _KEYS)
            whole(meta["version"], VERSION, VERSION)
            need(meta["key"] == path.stem)
            total = whole(meta["bytes"], 0, size - start)
            need(size - start == total and total % 8 == 0)
            raw = map_data(fh, start, size)
            # every value of the blocks, once: about 1 s per GB (1.5 s for a
            # 1,000-clip database, whose warm load took 60 ms without it)
            need(zlib.crc32(raw.data) == whole(meta["crc"], 0, 0xFFFFFFFF))
            data = raw.view("<f8")
        skel = _skeleton(meta["skeleton"])
        fps = num(meta["fps"], *FPS_RANGE)
        clips = tuple(_clips(items(meta["clips"]), skel, fps, data, make_clip, make_info))
        need(clips and sum(c.frames for c in clips) * skel.size * 80 == total)
        return make_db(folder, skel, fps, clips, pairs(meta["aliases"]),
                       tuple(_diagnostic(d) for d in items(meta["warnings"])),
                       _roles(meta["roles"], skel.size), num(meta["height"], 0.0),
                       pairs(meta["skipped"]))
    except LOAD_ERRORS:
        return None


def _clips(records: list[Any], skel: Skeleton, fps: float, data: np.ndarray, make_clip: Any,
           make_info: Any) -> list[Any]:
    """The clips of an entry: each record checked, its blocks where the previous
    clip's end.  (The checks are written out: this runs once per clip of a warm
    load, 1,000 times for the bench's database.)"""
    j = skel.size
    out = []
    at = 0
    seen: set[tuple[object, object]] = set()
    lo, hi = max(FPS_RANGE[0], fps * (1 - 1e-3)), min(FPS_RANGE[1], fps * (1 + 1e-3))
    for c in records:
        need(type(c) is dict and c.keys() == _CLIP)
        f, clip_fps, speed, info = c["frames"], c["fps"], c["speed"], c["info"]
        name, action, source = c["name"], c["action"], c["source"]
        need(type(f) is int and 1 <= f <= MAX_FRAMES and c["at"] == at * 8
             and type(c["at"]) is int and type(clip_fps) in _NUMBER and lo <= clip_fps <= hi
             and type(speed) in _NUMBER and 0 <= speed <= BIG
             and type(name) is str and type(action) is str and type(source) is str)
        k = f * j
        need(at + 10 * k <= len(data))
        trans = data[at:at + 3 * k].reshape(f, j, 3)
        rot = data[at + 3 * k:at + 7 * k].reshape(f, j, 4)
        pos = data[at + 7 * k:at + 10 * k].reshape(f, j, 3)
        at += 10 * k
        if info is not None:
            check_info_json(json.loads(text(info)))    # (types first: from_json converts)
            info = make_info(text(info))
            check_info(info, skel.names, seen)
            need(info.speed == speed)
        out.append(make_clip(name, action, source, Motion(skel, float(clip_fps), trans, rot),
                             pos, float(speed), info))
    return out
