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

An entry is ``PADLCSCN``, the length of a JSON header (little-endian uint64),
the JSON (names, objects, aliases, and where each object's triangles are),
zero padding to a multiple of 64 bytes, then every object's triangles as raw
little-endian float64, ``(n, 3, 3)`` after one another.  A hit maps that data
(``numpy.memmap``, read-only) instead of reading it: a 1M-triangle scene's
72 MB cost 0.3 s to read and copy out of an ``.npz`` (the format of version
3), and the walkable-surface model then reads the pages it needs from the OS
page cache.  A hit needs numpy only.  Entries hold JSON text and float64
arrays, never pickles.  An entry whose header does not parse or whose size
disagrees with it is rebuilt (a bit flipped inside the triangle data is not
noticed: checking it would cost the read the mapping saves), and an
unwritable cache is skipped.  ``PADLC_NO_CACHE=1`` turns the cache off (see
``fileio.cache_dir``).  TOML scenes are not cached: they may name other mesh
files, and their primitives need no mesh library.
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Config
from ..fileio import cache_dir, store_cache
from .model import Circle, MeshScene, Rect, SceneObject

# 2: every mesh object keeps its triangles (the surface model)
# 3: objects are the named nodes (scene/nodes.py), with their aliases
# 4: one file, a JSON header and the raw triangles, mapped on a hit
CACHE_VERSION = 4
_SOURCES = ("load.py", "mesh.py", "nodes.py", "model.py", "cache.py")
_MAGIC = b"PADLCSCN"
_HEAD = struct.Struct("<8sQ")
_ALIGN = 64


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
            "front": list(o.front), "left": list(o.left), "origin": o.origin,
            "triangles": o.triangles is not None}


def _decode(d: dict[str, Any], tri: np.ndarray | None) -> SceneObject:
    fp = d["footprint"]
    if "rect" in fp:
        cx, cz, hx, hz, yaw = (float(v) for v in fp["rect"])
        footprint: Rect | Circle = Rect((cx, cz), (hx, hz), yaw)
    else:
        cx, cz, r = (float(v) for v in fp["circle"])
        footprint = Circle((cx, cz), r)
    front, left = (tuple(float(v) for v in d[k]) for k in ("front", "left"))
    return SceneObject(str(d["name"]), d["kind"], footprint, float(d["y"][0]),
                       float(d["y"][1]), front, left, str(d["origin"]), tri)  # type: ignore[arg-type]


def _data_start(meta_len: int) -> int:
    return -(-(_HEAD.size + meta_len) // _ALIGN) * _ALIGN


def load(path: Path) -> MeshScene | None:
    """The names, objects and aliases of a cache entry, or None if there is no usable one."""
    try:
        with open(path, "rb") as fh:
            magic, n = _HEAD.unpack(fh.read(_HEAD.size))
            if magic != _MAGIC or n > 1 << 30:
                return None
            meta = json.loads(fh.read(n).decode("utf-8"))
            size = os.fstat(fh.fileno()).st_size
        count, start = int(meta["triangles"]), _data_start(n)
        if count < 0 or size != start + count * 72:
            return None
        data = (np.memmap(path, dtype="<f8", mode="r", offset=start, shape=(count, 3, 3))
                .view(np.ndarray) if count else np.zeros((0, 3, 3)))
        objects = []
        for d in meta["objects"]:
            span = d["triangles"]
            tri = None if span is None else data[int(span[0]):int(span[1])]
            if tri is not None and len(tri) != int(span[1]) - int(span[0]):
                return None
            objects.append(_decode(d, tri))
        aliases = tuple((str(a), str(t)) for a, t in meta["aliases"])
        return MeshScene(tuple(str(x) for x in meta["names"]), objects, aliases)
    except (OSError, KeyError, ValueError, TypeError, IndexError, struct.error,
            UnicodeDecodeError):
        return None


def store(path: Path, scene: MeshScene) -> None:
    objects = scene.objects or []
    blocks: list[memoryview] = []
    records = []
    at = 0
    for o in objects:
        record = _encode(o)
        if o.triangles is None:
            record["triangles"] = None
        else:
            t = np.ascontiguousarray(o.triangles, "<f8").reshape(-1, 3, 3)
            blocks.append(t.data.cast("B"))
            record["triangles"] = [at, at + len(t)]
            at += len(t)
        records.append(record)
    meta = {"names": list(scene.names), "objects": records,
            "aliases": [list(p) for p in scene.aliases], "triangles": at}
    text = json.dumps(meta).encode("utf-8")
    head = _HEAD.pack(_MAGIC, len(text)) + text
    pad = b"\0" * (_data_start(len(text)) - len(head))
    store_cache(path, b"".join([head, pad, *blocks]))
