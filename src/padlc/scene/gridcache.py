"""The on-disk cache of built grids (``build_grid``'s result).

On a mesh scene, building the grid is most of a warm compile: the
walkable-surface model scans every triangle and walks the cells (0.16 s on the
1024 x 1024 city of ``bench/city.py``, plus numba loading two kernels), and the
clearance is a distance transform over the whole grid (25 ms).  A user
iterating on a story rebuilds the same grid each time, so it is stored as one
entry (``grids/<key>-<objects>.grid``) keyed by everything ``build_grid`` reads:

- the scene: its name and every object's fields, triangles included (their
  SHA-256: the scene cache's, verified on its hit, else computed here, 1 ms for
  1.6 MB of triangles);
- the options it reads (``Config.plan``, ``Config.scene``, ``Config.bodies``);
- its other arguments (the story's absolute points, margin, seeds, headroom, focus);
- the source of the modules that build a grid, so a changed builder never reads
  an old entry.

An entry (:mod:`padlc.cachecheck`'s framing) is ``PADLCGR2``, the JSON
header's length and CRC-32, the JSON (version, key, ``x0``, ``z0``, ``cell``,
``shape``, ``zero``, ``crc``), zero padding to a multiple of 64 bytes, then
``blocked`` (uint8), ``owner`` (int32), ``ground`` (float64) and ``clearance``
(float32), raw little-endian, one after another (an array of all-zero bytes is
only marked in the header, ``zero``).  The entry's name is its key and the
scene's object count (``<key>-<objects>.grid``), so that ``owner`` can be
checked against the scene.

An entry is data from disk, checked on every hit (:func:`load`); anything off is
a miss, the grid is built again and its entry written anew: the framing (magic,
lengths against the file's size, the header's CRC-32 and padding), the version
and key, every field's type and range (``cell`` > 0, ``x0``/``z0`` finite, a
shape of at least :data:`MIN_CELLS` cells), the arrays' CRC-32 (``crc``, which
covers the origin, cell, shape and zero flags too: a flipped byte in the arrays
or a header edited and framed anew is a miss, not another plan; 1 ms for a
400 x 400 grid), and what a built grid always holds: ``blocked`` 0 or 1, ``owner`` -2 (off the
terrain), -1 (none) or an object's index, and -1 on every free cell,
``ground`` finite, ``clearance`` finite, 0 exactly on the blocked cells and
at most the grid's diagonal.  Only grids of at least :data:`MIN_CELLS` cells
are stored (a smaller one builds in a few milliseconds), and the folder keeps
the :data:`KEEP` newest entries (each story's places are in its key: an edited
story makes a new one).  ``PADLC_NO_CACHE=1`` turns the cache off
(``fileio.cache_dir``); an unwritable cache is skipped.
"""

from __future__ import annotations

import hashlib
import math
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..cachecheck import (
    LOAD_ERRORS,
    digest_of,
    flag,
    frame,
    in_range,
    items,
    map_data,
    need,
    num,
    open_entry,
    read_head,
    record,
    whole,
)
from ..cachecheck import store as store_entry
from ..config import Config
from ..fileio import cache_dir
from .model import MAX_COORD, Scene

#: A grid's fields: x0, z0, cell and its arrays (blocked, owner, ground, clearance).
Fields = tuple[float, float, float, tuple[np.ndarray, ...]]

# 2: the header's CRC-32, version and key, the arrays' CRC-32, the object count
CACHE_VERSION = 2
_SOURCES = ("grid.py", "surface.py", "distance.py", "model.py", "gridcache.py")
_MAGIC = b"PADLCGR2"
#: Smallest grid stored (256 x 256 cells).
MIN_CELLS = 1 << 16
#: Entries kept in the folder (the newest).
KEEP = 8
# the arrays of an entry, in order, with their on-disk types
_ARRAYS: tuple[tuple[str, np.dtype[Any]], ...] = (
    ("blocked", np.dtype(np.bool_)), ("owner", np.dtype("<i4")),
    ("ground", np.dtype("<f8")), ("clearance", np.dtype("<f4")))
_KEYS = frozenset({"version", "key", "x0", "z0", "cell", "shape", "zero", "crc"})
_MAX_CELLS = 1 << 36
_MAX_HEADER = 1 << 16
_FAR = 1e12                     # grid origins and cell sizes: finite, and sane


def entry_path(scene: Scene, config: Config, extra_points: np.ndarray | None,
               margin: float | None, seeds: Sequence[tuple[float, float, float]],
               headroom: float | None,
               focus: tuple[float, float, float, float] | None, own_seeds: int = 0
               ) -> Path | None:
    """Where the grid of these ``build_grid`` arguments would be stored (None: no cache)."""
    folder = cache_dir()
    if folder is None:
        return None
    h = hashlib.sha256()
    h.update(repr((CACHE_VERSION, config.plan, config.scene, config.bodies, scene.name,
                   margin, [tuple(map(float, s)) for s in seeds], headroom, focus,
                   own_seeds)).encode())
    if extra_points is not None:
        pts = np.ascontiguousarray(extra_points, np.float64)
        h.update(repr(pts.shape).encode())
        h.update(pts.data)
    for o in scene.objects:
        h.update(repr(o).encode())          # every field but the triangles
        if o.triangles is None:
            h.update(b"-")
        else:
            # the SHA-256 of the triangles: the scene cache verified it on a hit
            h.update(repr(np.shape(o.triangles)).encode())
            h.update(digest_of(o.triangles))
    here = Path(__file__).parent
    for name in _SOURCES:
        h.update((here / name).read_bytes())
    return folder / "grids" / f"{h.hexdigest()}-{len(scene.objects)}.grid"


def _arrays(data: np.ndarray, h: int, w: int, zero: list[bool]) -> list[np.ndarray]:
    """The four arrays of an entry's data (mapped, not read: the planner reads all
    of blocked and clearance, but of owner and ground only the cells it names and
    walks; an all-zero array is ``np.zeros``, whose pages are never touched)."""
    arrays = []
    for (_, dtype), z in zip(_ARRAYS, zero, strict=True):
        native = dtype.newbyteorder("=")
        if z:
            arrays.append(np.zeros((h, w), native))
            continue
        a = data[:h * w * dtype.itemsize].view(dtype).reshape(h, w)
        arrays.append(a.astype(native, copy=False))
        data = data[h * w * dtype.itemsize:]
    return arrays


def _crc(x0: float, z0: float, cell: float, h: int, w: int, zero: list[bool],
         blocks: list[memoryview]) -> int:
    """The CRC-32 of an entry's arrays and of the fields that say how to read them:
    a header whose shape, cell or origin was edited (and framed anew) does not match."""
    fields = (float(x0), float(z0), float(cell), int(h), int(w), [bool(z) for z in zero])
    crc = zlib.crc32(repr(fields).encode())
    for b in blocks:
        crc = zlib.crc32(b, crc)
    return crc


def _check(arrays: list[np.ndarray], objects: int, cell: float) -> None:
    """What every built grid holds (see the module docstring)."""
    blocked, owner, ground, clearance = arrays
    h, w = blocked.shape
    in_range(blocked.view(np.uint8), 0, 1)
    in_range(owner, -2, objects - 1)
    in_range(ground, -4 * MAX_COORD, 4 * MAX_COORD)
    in_range(clearance, 0.0, (math.hypot(h, w) + 2) * cell)
    free = ~blocked
    need(np.array_equal(clearance > 0, free) and not np.any(owner[free] != -1))


def load(path: Path) -> Fields | None:
    """The grid fields of a cache entry, or None if there is no usable one (see
    the module docstring for what is checked)."""
    try:
        key, _, count = path.stem.rpartition("-")
        need(count.isascii() and count.isdigit())
        objects = int(count)
        with open_entry(path) as fh:
            meta, start, size = read_head(fh, _MAGIC, _MAX_HEADER)
            record(meta, _KEYS)
            whole(meta["version"], CACHE_VERSION, CACHE_VERSION)
            need(meta["key"] == path.stem and key)
            x0, z0 = num(meta["x0"], -_FAR, _FAR), num(meta["z0"], -_FAR, _FAR)
            cell = num(meta["cell"], 0.0, _FAR)
            h, w = (whole(v, 1, _MAX_CELLS) for v in items(meta["shape"], 2))
            zero = [flag(z) for z in items(meta["zero"], len(_ARRAYS))]
            crc = whole(meta["crc"], 0, 0xFFFFFFFF)
            stored = [d for (_, d), z in zip(_ARRAYS, zero, strict=True) if not z]
            need(cell > 0 and MIN_CELLS <= h * w <= _MAX_CELLS
                 and size - start == h * w * sum(d.itemsize for d in stored))
            data = map_data(fh, start, size)
        need(_crc(x0, z0, cell, h, w, zero, [data.data]) == crc)
        arrays = _arrays(data, h, w, zero)
        _check(arrays, objects, cell)
        return x0, z0, cell, tuple(arrays)
    except LOAD_ERRORS:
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
    crc = _crc(x0, z0, cell, h, w, zero, [r.data for r, z in zip(raw, zero, strict=True)
                                          if not z])
    try:
        head = frame(_MAGIC, {"version": CACHE_VERSION, "key": path.stem, "x0": x0, "z0": z0,
                              "cell": cell, "shape": [h, w], "zero": zero, "crc": crc})
    except ValueError:
        return
    # one copy: join takes the arrays' buffers as they are
    store_entry(path, b"".join([head, *(r.data for r, z in zip(raw, zero, strict=True)
                                        if not z)]))
    try:
        entries = sorted(path.parent.glob("*.grid"), key=lambda p: p.stat().st_mtime_ns)
        for old in entries[:-KEEP]:
            old.unlink(missing_ok=True)
    except OSError:
        pass
