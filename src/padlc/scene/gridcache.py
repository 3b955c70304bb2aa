"""The on-disk cache of built grids (``build_grid``'s result).

On a mesh scene, building the grid is most of a warm compile: the
walkable-surface model scans every triangle and walks the cells (0.16 s on the
1024 x 1024 city of ``bench/city.py``, plus numba loading two kernels), and the
clearance is a distance transform over the whole grid (25 ms).  A user
iterating on a story rebuilds the same grid each time, so it is stored as one
entry (``grids/<key>.grid``) keyed by everything ``build_grid`` reads:

- the scene: its name and every object's fields, triangles included (hashed:
  1 ms for 1.6 MB of triangles);
- the options it reads (``Config.plan``, ``Config.scene``, ``Config.bodies``);
- its other arguments (the story's absolute points, margin, seeds, headroom, focus);
- the source of the modules that build a grid, so a changed builder never reads
  an old entry.

An entry is ``PADLCGRD``, the length of a JSON header (little-endian uint64),
the JSON (``x0``, ``z0``, ``cell``, ``shape``), zero padding to a multiple of
64 bytes, then ``blocked`` (uint8), ``owner`` (int32), ``ground`` (float64) and
``clearance`` (float32), raw little-endian, one after another (an array of
all-zero bytes is only marked in the header, ``zero``).  An entry
whose header does not parse or whose size disagrees with it is rebuilt.  Only
grids of at least :data:`MIN_CELLS` cells are stored (a smaller one builds
in a few milliseconds), and the folder keeps the :data:`KEEP` newest entries
(each story's places are in its key: an edited story makes a new one).
``PADLC_NO_CACHE=1`` turns the cache off (``fileio.cache_dir``); an
unwritable cache is skipped.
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

from ..config import Config
from ..fileio import cache_dir, store_cache
from .model import Scene

#: A grid's fields: x0, z0, cell and its arrays (blocked, owner, ground, clearance).
Fields = tuple[float, float, float, tuple[np.ndarray, ...]]

CACHE_VERSION = 1
_SOURCES = ("grid.py", "surface.py", "distance.py", "model.py", "gridcache.py")
_MAGIC = b"PADLCGRD"
_HEAD = struct.Struct("<8sQ")
_ALIGN = 64
#: Smallest grid stored (256 x 256 cells).
MIN_CELLS = 1 << 16
#: Entries kept in the folder (the newest).
KEEP = 8
# the arrays of an entry, in order, with their on-disk types
_ARRAYS: tuple[tuple[str, np.dtype[Any]], ...] = (
    ("blocked", np.dtype(np.bool_)), ("owner", np.dtype("<i4")),
    ("ground", np.dtype("<f8")), ("clearance", np.dtype("<f4")))


def entry_path(scene: Scene, config: Config, extra_points: np.ndarray | None,
               margin: float | None, seeds: Sequence[tuple[float, float, float]],
               headroom: float | None,
               focus: tuple[float, float, float, float] | None) -> Path | None:
    """Where the grid of these ``build_grid`` arguments would be stored (None: no cache)."""
    folder = cache_dir()
    if folder is None:
        return None
    h = hashlib.sha256()
    h.update(repr((CACHE_VERSION, config.plan, config.scene, config.bodies, scene.name,
                   margin, [tuple(map(float, s)) for s in seeds], headroom, focus)).encode())
    if extra_points is not None:
        pts = np.ascontiguousarray(extra_points, np.float64)
        h.update(repr(pts.shape).encode())
        h.update(pts.data)
    for o in scene.objects:
        h.update(repr(o).encode())          # every field but the triangles
        if o.triangles is None:
            h.update(b"-")
        else:
            t = np.ascontiguousarray(o.triangles, np.float64)
            h.update(repr(t.shape).encode())
            h.update(t.data)
    here = Path(__file__).parent
    for name in _SOURCES:
        h.update((here / name).read_bytes())
    return folder / "grids" / f"{h.hexdigest()}.grid"


def _data_start(meta_len: int) -> int:
    return -(-(_HEAD.size + meta_len) // _ALIGN) * _ALIGN


def load(path: Path) -> Fields | None:
    """The grid fields of a cache entry, or None if there is no usable one."""
    try:
        with open(path, "rb") as fh:
            magic, n = _HEAD.unpack(fh.read(_HEAD.size))
            if magic != _MAGIC or n > 1 << 20:
                return None
            meta = json.loads(fh.read(n).decode("utf-8"))
            size = os.fstat(fh.fileno()).st_size
        h, w = (int(v) for v in meta["shape"])
        zero = [bool(z) for z in meta["zero"]]
        at = _data_start(n)
        stored = [d for (_, d), z in zip(_ARRAYS, zero, strict=True) if not z]
        if h < 1 or w < 1 or size != at + h * w * sum(d.itemsize for d in stored):
            return None
        # mapped, not read: the planner reads all of blocked and clearance, but of
        # owner and ground only the cells it names and walks
        data = np.memmap(path, np.uint8, "r", at).view(np.ndarray)
        arrays = []
        for (_, dtype), z in zip(_ARRAYS, zero, strict=True):
            native = dtype.newbyteorder("=")
            if z:       # np.zeros: pages the planner never reads are never touched
                arrays.append(np.zeros((h, w), native))
                continue
            a = data[:h * w * dtype.itemsize].view(dtype).reshape(h, w)
            arrays.append(a.astype(native, copy=False))
            data = data[h * w * dtype.itemsize:]
        return float(meta["x0"]), float(meta["z0"]), float(meta["cell"]), tuple(arrays)
    except (OSError, KeyError, ValueError, TypeError, struct.error, UnicodeDecodeError):
        return None


def store(path: Path, fields: Fields) -> None:
    """Store a grid's fields (if it is large enough to be worth it), drop old entries.

    An array whose every byte is zero (``ground`` on a flat scene at y = 0;
    -0.0 is not zero here) is not written, only marked: the entry of the
    1024 x 1024 city is 9 MB instead of 17, and writing it costs a cold run less."""
    x0, z0, cell, arrays = fields
    h, w = arrays[0].shape
    if h * w < MIN_CELLS:
        return
    raw = [np.ascontiguousarray(a, dtype).reshape(-1).view(np.uint8)
           for a, (_, dtype) in zip(arrays, _ARRAYS, strict=True)]
    zero = [not r.any() for r in raw]
    text = json.dumps({"x0": x0, "z0": z0, "cell": cell, "shape": [h, w],
                       "zero": zero}).encode("utf-8")
    head = _HEAD.pack(_MAGIC, len(text)) + text
    pad = b"\0" * (_data_start(len(text)) - len(head))
    # one copy: join takes the arrays' buffers as they are
    store_cache(path, b"".join([head, pad, *(r.data for r, z in zip(raw, zero, strict=True)
                                             if not z)]))
    try:
        entries = sorted(path.parent.glob("*.grid"), key=lambda p: p.stat().st_mtime_ns)
        for old in entries[:-KEEP]:
            old.unlink(missing_ok=True)
    except OSError:
        pass
