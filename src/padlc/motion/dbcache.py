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

File layout: 8-byte magic, 8-byte little-endian length ``n``, ``n`` bytes of
JSON (the skeleton, the clips' metadata, warnings, roles, height), then at the
next 64-byte boundary the clips' float64 blocks, in order: ``trans (F, J, 3)``,
``rot (F, J, 4)``, ``pos (F, J, 3)`` (mapped read-only: nothing writes into a
loaded clip).
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import Diagnostic
from ..fileio import cache_dir, store_cache
from .clipindex import Entry
from .roles import Roles
from .skeleton import Motion, Skeleton

VERSION = 1
_MAGIC = b"PADLCDB1"
_HEAD = struct.Struct("<8sQ")
_ALIGN = 64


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


def _skeleton(d: dict[str, Any]) -> Skeleton:
    return Skeleton(tuple(str(n) for n in d["names"]), np.array(d["parents"], np.int64),
                    np.array(d["offsets"], np.float64).reshape(-1, 3),
                    tuple(tuple(str(c) for c in row) for row in d["channels"]),
                    tuple(None if e is None else (float(e[0]), float(e[1]), float(e[2]))
                          for e in d["ends"]))


def _diag(d: Diagnostic) -> list[Any]:
    return [d.severity, d.message, d.hint, d.file, d.line]


def store(path: Path, db: Any) -> None:
    """Write the loaded database ``db`` (a :class:`~padlc.motion.database.ClipDatabase`)."""
    blocks: list[bytes] = []
    clips = []
    at = 0
    for c in db.clips:
        arrays = [np.ascontiguousarray(c.motion.trans, "<f8"),
                  np.ascontiguousarray(c.motion.rot, "<f8"), np.ascontiguousarray(c.pos, "<f8")]
        clips.append({"name": c.name, "action": c.action, "source": c.source,
                      "frames": c.frames, "fps": c.motion.fps, "speed": c.speed,
                      "info": None if c.info is None else c.info.to_json(), "at": at})
        for a in arrays:
            blocks.append(a.tobytes())
            at += a.nbytes
    roles = db.roles
    meta = {"skeleton": _skeleton_json(db.skeleton), "fps": db.fps, "clips": clips,
            "aliases": [list(a) for a in db.aliases],
            "warnings": [_diag(d) for d in db.warnings],
            "roles": None if roles is None else [roles.root, roles.hips, roles.head,
                                                 list(roles.left), list(roles.right),
                                                 [list(h) for h in roles.how]],
            "height": db.measured_height, "skipped": [list(s) for s in db.skipped],
            "bytes": at}
    text = json.dumps(meta, separators=(",", ":")).encode("utf-8")
    start = -(-(_HEAD.size + len(text)) // _ALIGN) * _ALIGN
    head = _HEAD.pack(_MAGIC, len(text)) + text
    store_cache(path, head + b"\0" * (start - len(head)) + b"".join(blocks))


def load(path: Path, folder: str, make_db: Any, make_clip: Any, make_info: Any) -> Any | None:
    """The database stored at ``path`` (built with the given constructors, to keep
    this module below :mod:`padlc.motion.database`), or None if it is not usable."""
    try:
        with open(path, "rb") as fh:
            magic, n = _HEAD.unpack(fh.read(_HEAD.size))
            if magic != _MAGIC or n > 1 << 30:
                return None
            meta = json.loads(fh.read(n).decode("utf-8"))
            size = os.fstat(fh.fileno()).st_size
        start = -(-(_HEAD.size + n) // _ALIGN) * _ALIGN
        total = int(meta["bytes"])
        if size != start + total:
            return None
        skel = _skeleton(meta["skeleton"])
        j = skel.size
        data = (np.memmap(path, dtype="<f8", mode="r", offset=start, shape=(total // 8,))
                .view(np.ndarray) if total else np.zeros(0))
        clips = []
        for c in meta["clips"]:
            f, at = int(c["frames"]), int(c["at"]) // 8
            k = f * j
            trans = data[at:at + 3 * k].reshape(f, j, 3)
            rot = data[at + 3 * k:at + 7 * k].reshape(f, j, 4)
            pos = data[at + 7 * k:at + 10 * k].reshape(f, j, 3)
            if len(pos) != f:
                return None
            info = None if c["info"] is None else make_info(str(c["info"]))
            clips.append(make_clip(str(c["name"]), str(c["action"]), str(c["source"]),
                                   Motion(skel, float(c["fps"]), trans, rot), pos,
                                   float(c["speed"]), info))
        r = meta["roles"]
        roles = None if r is None else Roles(int(r[0]), int(r[1]), int(r[2]),
                                             tuple(int(v) for v in r[3]),  # type: ignore[arg-type]
                                             tuple(int(v) for v in r[4]),  # type: ignore[arg-type]
                                             tuple((str(a), str(b)) for a, b in r[5]))
        warns = tuple(Diagnostic(d[0], str(d[1]), None, d[2], d[3], d[4])
                      for d in meta["warnings"])
        return make_db(folder, skel, float(meta["fps"]), tuple(clips),
                       tuple((str(a), str(b)) for a, b in meta["aliases"]), warns, roles,
                       float(meta["height"]), tuple((str(a), str(b)) for a, b in meta["skipped"]))
    except (OSError, KeyError, ValueError, TypeError, IndexError, struct.error,
            UnicodeDecodeError):
        return None
