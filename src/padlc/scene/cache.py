"""The on-disk cache of scenes read from mesh files.

Importing trimesh costs about 0.6 to 0.9 s here (it pulls in scipy.spatial
and networkx), more than the rest of ``padlc story.padl -o out.pcal``
together.  A user iterating on a story reloads the same scene each time, so
the names, objects and aliases a mesh file gives are stored as one entry
(``<key>.scene``) keyed by:

- the file's bytes (and a ``.gltf`` file's external buffers, where its geometry is),
  through their digest (``mesh.py`` hashes them once);
- the name it is shown by (it is in every object's ``origin``);
- the scene options (``Config.scene``);
- the loader's own source, so a changed loader never reads an old entry.

An entry (``cachecheck``'s framing) is the magic ``PADLCSC5``, the JSON
header's length and CRC-32, the JSON (version, key, names, objects, aliases,
and where each object's triangles are, with their SHA-256), zero padding to a
multiple of 64 bytes, then every object's triangles as raw little-endian
float64, ``(n, 3, 3)`` after one another.  A hit maps that data (read-only)
instead of reading it: a 1M-triangle scene's 72 MB cost 0.3 s to read and copy
out of an ``.npz`` (the format of version 3).  A hit needs numpy only.
Entries hold JSON text and float64 arrays, never pickles.

An entry is data from disk, checked on every hit (:func:`load`); anything off is
a miss, and the scene is read from its file again and its entry written anew:

- the framing: magic, lengths against the file's size, the header's CRC-32 and
  padding; the header's version and key (the entry's own file name);
- every field's type and range: a ``kind`` among :data:`KINDS`, footprints,
  heights and axes finite and within the mesh reader's :data:`~.mesh.MAX_COORD`
  (``front`` a unit vector, ``left`` at right angles to it, as the reader makes
  them), at least one object (the reader refuses a scene without any);
- consistency: ``names`` are the objects' names then the aliases', each alias
  names an object, the triangle spans tile the data exactly, in order;
- the triangles: each object's SHA-256 (the hash the grid cache's key takes
  from :mod:`padlc.cachecheck` instead of computing it again, so a warm run does
  not pay for it twice) and every coordinate finite and within ``MAX_COORD``.

An unwritable cache is skipped.  ``PADLC_NO_CACHE=1`` turns the cache off (see
``fileio.cache_dir``).  TOML scenes are not cached: they may name other mesh
files, and their primitives need no mesh library.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any, get_args

import numpy as np

from ..cachecheck import (
    LOAD_ERRORS,
    fail,
    frame,
    in_range,
    items,
    map_data,
    need,
    nums,
    open_entry,
    pairs,
    read_head,
    record,
    remember_digest,
    text,
    texts,
    whole,
)
from ..cachecheck import store as store_entry
from ..config import Config
from ..fileio import cache_dir
from .model import MAX_COORD, Circle, Kind, MeshScene, Rect, SceneObject

# 2: every mesh object keeps its triangles (the surface model)
# 3: objects are the named nodes (scene/nodes.py), with their aliases
# 4: one file, a JSON header and the raw triangles, mapped on a hit
# 5: the header's CRC-32, version and key; each object's triangles' SHA-256
CACHE_VERSION = 5
_SOURCES = ("load.py", "mesh.py", "nodes.py", "model.py", "cache.py")
_MAGIC = b"PADLCSC5"
#: The kinds an object may have (``model.Kind``).
KINDS = frozenset(get_args(Kind))
_KEYS = frozenset({"version", "key", "names", "objects", "aliases", "triangles"})
_OBJECT = frozenset({"name", "kind", "footprint", "y", "front", "left", "origin", "triangles"})
_MAX_HEADER = 1 << 30
_MAX_TRIANGLES = 1 << 40
_FAR = 4 * MAX_COORD            # footprint centres and sizes of points within MAX_COORD
_UNIT = 1e-9                    # |front| - 1 and left's right angle, as axes_from_yaw makes them


def _key(digest: bytes, display: str, config: Config) -> str:
    h = hashlib.sha256()
    h.update(digest)
    h.update(repr((CACHE_VERSION, display, config.scene)).encode())
    here = Path(__file__).parent
    for name in _SOURCES:
        h.update((here / name).read_bytes())
    return h.hexdigest()


def entry_path(digest: bytes, display: str, config: Config) -> Path | None:
    """Where the entry of a file whose content has ``digest`` would be (None: no cache)."""
    folder = cache_dir()
    return None if folder is None else folder / "scenes" / f"{_key(digest, display, config)}.scene"


def _encode(o: SceneObject) -> dict[str, Any]:
    fp = o.footprint
    shape = ({"rect": [*fp.center, *fp.half, fp.yaw]} if isinstance(fp, Rect)
             else {"circle": [*fp.center, fp.radius]})
    return {"name": o.name, "kind": o.kind, "footprint": shape, "y": [o.y_min, o.y_max],
            "front": list(o.front), "left": list(o.left), "origin": o.origin}


def _footprint(v: object) -> Rect | Circle:
    if type(v) is dict and v.keys() == {"rect"}:
        cx, cz, hx, hz, yaw = nums(v["rect"], 5, -_FAR, _FAR)
        need(hx >= 0 and hz >= 0 and abs(yaw) <= 2 * math.pi)
        return Rect((cx, cz), (hx, hz), yaw)
    if type(v) is dict and v.keys() == {"circle"}:
        cx, cz, r = nums(v["circle"], 3, -_FAR, _FAR)
        need(r >= 0)
        return Circle((cx, cz), r)
    fail()


def _decode(d: object, data: np.ndarray, at: int) -> tuple[SceneObject, int]:
    """One object of an entry and where the next one's triangles start (``at``:
    where this one's must)."""
    d = record(d, _OBJECT)
    kind = text(d["kind"])
    need(kind in KINDS)
    y_min, y_max = nums(d["y"], 2, -MAX_COORD, MAX_COORD)
    fx, fz = nums(d["front"], 2, -1.0, 1.0)
    lx, lz = nums(d["left"], 2, -1.0, 1.0)
    need(y_min <= y_max and abs(fx * fx + fz * fz - 1.0) <= _UNIT
         and abs(lx - fz) <= _UNIT and abs(lz + fx) <= _UNIT)
    tri = None
    span = d["triangles"]
    if span is not None:
        a, b, digest = items(span, 3)
        whole(a, at, at)
        at = whole(b, at, len(data))
        tri = data[a:at]
        sha = hashlib.sha256(tri.data).digest()
        need(text(digest) == sha.hex())
        remember_digest(tri, sha)
    return SceneObject(text(d["name"]), kind, _footprint(d["footprint"]),  # type: ignore[arg-type]
                       y_min, y_max, (fx, fz), (lx, lz), text(d["origin"]), tri), at


def load(path: Path) -> MeshScene | None:
    """The names, objects and aliases of a cache entry, or None if there is no
    usable one (see the module docstring for what is checked)."""
    try:
        with open_entry(path) as fh:
            meta, start, size = read_head(fh, _MAGIC, _MAX_HEADER)
            record(meta, _KEYS)
            whole(meta["version"], CACHE_VERSION, CACHE_VERSION)
            need(meta["key"] == path.stem)
            count = whole(meta["triangles"], 0, _MAX_TRIANGLES)
            need(size - start == count * 72)
            data = (map_data(fh, start, size).view("<f8").reshape(count, 3, 3) if count
                    else np.zeros((0, 3, 3)))
        objects, at = [], 0
        for d in items(meta["objects"]):
            o, at = _decode(d, data, at)
            objects.append(o)
        need(objects and at == count)
        aliases = pairs(meta["aliases"])
        names = texts(meta["names"])
        owners = {o.name for o in objects}
        need(names == tuple(o.name for o in objects) + tuple(a for a, _ in aliases)
             and all(t in owners for _, t in aliases) and list(aliases) == sorted(aliases))
        in_range(data, -MAX_COORD, MAX_COORD)
        return MeshScene(names, objects, aliases)
    except LOAD_ERRORS:
        return None


def store(path: Path, scene: MeshScene) -> None:
    """Write ``scene``'s entry (atomically, over a damaged one); a scene the
    format cannot hold (a NaN field) is not stored."""
    blocks: list[memoryview] = []
    records = []
    at = 0
    for o in scene.objects or []:
        rec = _encode(o)
        if o.triangles is None:
            rec["triangles"] = None
        else:
            t = np.ascontiguousarray(o.triangles, "<f8").reshape(-1, 3, 3)
            blocks.append(t.data.cast("B"))
            rec["triangles"] = [at, at + len(t), hashlib.sha256(blocks[-1]).hexdigest()]
            at += len(t)
        records.append(rec)
    meta = {"version": CACHE_VERSION, "key": path.stem,
            "names": list(scene.names), "objects": records,
            "aliases": [list(p) for p in scene.aliases], "triangles": at}
    try:
        head = frame(_MAGIC, meta)
    except ValueError:
        return
    store_entry(path, b"".join([head, *blocks]))
