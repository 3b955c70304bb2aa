"""The on-disk cache of scenes read from mesh files.

Importing trimesh costs about 0.6 to 0.9 s here (it pulls in scipy.spatial
and networkx), more than the rest of ``padlc story.padl -o out.pcal``
together.  A user iterating on a story reloads the same scene each time, so
the node names and objects a mesh file gives are stored as one ``.npz`` entry
keyed by:

- the file's bytes (and a ``.gltf`` file's external buffers, where its geometry is);
- the name it is shown by (it is in every object's ``origin``);
- the scene options (``Config.scene``);
- the loader's own source, so a changed loader never reads an old entry.

A hit needs numpy only.  Entries hold JSON text and float64 arrays, never
pickles.  A damaged or unreadable entry is rebuilt, and an unwritable cache is
skipped.  ``PADLC_NO_CACHE=1`` turns the cache off (see ``fileio.cache_dir``).
TOML scenes are not cached: they may name other mesh files, and their
primitives need no mesh library.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Config
from ..fileio import cache_dir, store_cache
from .model import Circle, Rect, SceneObject

CACHE_VERSION = 2      # 2: every mesh object keeps its triangles (the surface model)
_SOURCES = ("load.py", "model.py", "cache.py")


def _key(data: bytes, display: str, config: Config) -> str:
    h = hashlib.sha256()
    h.update(data)
    h.update(repr((CACHE_VERSION, display, config.scene)).encode())
    here = Path(__file__).parent
    for name in _SOURCES:
        h.update((here / name).read_bytes())
    return h.hexdigest()


def entry_path(data: bytes, display: str, config: Config) -> Path | None:
    folder = cache_dir()
    return None if folder is None else folder / "scenes" / f"{_key(data, display, config)}.npz"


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


def load(path: Path) -> tuple[tuple[str, ...], list[SceneObject]] | None:
    """The node names and objects of a cache entry, or None if there is no usable one."""
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            objects = [_decode(d, np.array(z[f"tri{i}"]) if d["triangles"] else None)
                       for i, d in enumerate(meta["objects"])]
            return tuple(str(n) for n in meta["nodes"]), objects
    except (OSError, KeyError, ValueError, TypeError, EOFError, zipfile.BadZipFile):
        return None


def store(path: Path, nodes: tuple[str, ...], objects: list[SceneObject]) -> None:
    arrays = {f"tri{i}": np.asarray(o.triangles, np.float64)
              for i, o in enumerate(objects) if o.triangles is not None}
    meta = {"nodes": list(nodes), "objects": [_encode(o) for o in objects]}
    buf = io.BytesIO()
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(buf, **arrays)  # type: ignore[arg-type]   # numpy's stub types savez's kwargs as bool
    store_cache(path, buf.getvalue())
