"""Reading padlc's cache entries as data from disk: framed, checksummed, validated.

Every cache (``scene/cache.py``, ``scene/gridcache.py``, ``motion/dbcache.py``
and the per-clip entries of ``motion/database.py``) reads its entries through
this module, and treats anything off as a miss: the caller builds the result
again, from the source, and writes the entry anew.  A damaged entry never
raises and never changes a result; nothing is printed (padlc has no debug log).

Two layers:

- framing, :func:`frame` / :func:`open_entry` / :func:`read_head`: an entry is
  ``magic (8 bytes)``, the JSON header's length (uint64) and its CRC-32 (uint32,
  then 4 zero bytes), the JSON, zero padding to a multiple of :data:`ALIGN`
  bytes, then the arrays' raw bytes.  Only a regular file is read (a folder, a
  FIFO, a device is a miss), the header is bounded by the file's size, its CRC
  and its padding are checked before it is parsed: a bit flipped anywhere in
  the header, a truncated or zero-filled file, is a miss without a look at the
  fields.  ``.npz`` entries (:func:`read_npz`) are read member by member: only
  stored (uncompressed) members, each one's dtype and number of dimensions
  checked from its ``.npy`` header *before* its data is allocated, and read to
  its end, so that the zip's CRC-32 is checked.
- fields, :func:`num`, :func:`whole`, :func:`text`, :func:`record`, ... : a
  JSON value of the wrong type, out of range, NaN or infinite, a dict with a
  key missing or one too many raises :class:`Bad`.  A header that passes its
  CRC may still have been edited by hand (and its CRC recomputed): the fields
  are checked anyway, each cache against its own invariants.

:data:`LOAD_ERRORS` is what a loader catches around all of this: :class:`Bad`
is a ``ValueError``; the rest are what reading a damaged file can raise.

Digests (:func:`remember_digest`, :func:`digest_of`): the scene cache verifies
each object's triangles against their SHA-256 on a hit and records it here,
and the grid cache's key, which hashes the same triangles, takes it from here
instead of hashing 72 MB again (1M triangles): the check costs a warm run
nothing.
"""

from __future__ import annotations

import hashlib
import json
import math
import mmap
import os
import stat
import struct
import sys
import tokenize
import weakref
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any, NoReturn

import numpy as np
import numpy.typing as npt

from .fileio import store_cache

#: magic, JSON length, CRC-32 of the JSON, 4 zero bytes.
HEAD = struct.Struct("<8sQI4x")
#: The arrays of an entry start at a multiple of this many bytes.
ALIGN = 64
#: The largest finite float: a bound that NaN and the infinities fail.
BIG = sys.float_info.max

#: What a cache loader catches: a damaged entry is a miss, never a traceback.
#: (:func:`read_npz` turns the zip module's own errors into :class:`Bad`.)  numpy parses
#: an array's header with the tokenizer and ``ast.literal_eval``: a flipped byte there
#: is a ``SyntaxError`` or a ``tokenize.TokenError`` (Hypothesis found one:
#: tests/test_cache_validation.py).
LOAD_ERRORS: tuple[type[BaseException], ...] = (
    OSError, ValueError, TypeError, KeyError, IndexError, struct.error, RecursionError,
    OverflowError, EOFError, SyntaxError, tokenize.TokenError)


class Bad(ValueError):
    """A cache entry that is not what padlc writes (a miss)."""


def fail() -> NoReturn:
    raise Bad("not a valid cache entry")


def need(ok: object) -> None:
    """Raise :class:`Bad` unless ``ok``."""
    if not ok:
        fail()


# JSON fields ------------------------------------------------------------------------

def num(v: object, lo: float = -BIG, hi: float = BIG) -> float:
    """``v`` as a float: a JSON number (not a bool) in ``[lo, hi]`` (so finite)."""
    t = type(v)
    if (t is float or t is int) and lo <= v <= hi:      # type: ignore[operator]
        return float(v)                                 # type: ignore[arg-type]
    fail()


def nums(v: object, n: int, lo: float = -BIG, hi: float = BIG) -> tuple[float, ...]:
    """``v`` as ``n`` floats in ``[lo, hi]`` (a list of ``n`` JSON numbers)."""
    if type(v) is not list or len(v) != n:
        fail()
    for x in v:
        t = type(x)
        if not ((t is float or t is int) and lo <= x <= hi):
            fail()
    return tuple(map(float, v))


def whole(v: object, lo: int, hi: int) -> int:
    """``v`` as an int (not a bool) in ``[lo, hi]``."""
    if type(v) is int and lo <= v <= hi:
        return v
    fail()


def text(v: object) -> str:
    """``v``, which must be a string."""
    if type(v) is str:
        return v
    fail()


def optional_text(v: object) -> str | None:
    return None if v is None else text(v)


def flag(v: object) -> bool:
    if type(v) is bool:
        return v
    fail()


def items(v: object, n: int | None = None) -> list[Any]:
    """``v``, which must be a list (of ``n`` items if given)."""
    if type(v) is list and (n is None or len(v) == n):
        return v
    fail()


def texts(v: object) -> tuple[str, ...]:
    """``v``, which must be a list of strings."""
    out = tuple(items(v))
    need(all(type(s) is str for s in out))
    return out


def pairs(v: object) -> tuple[tuple[str, str], ...]:
    """``v``, which must be a list of two-string lists."""
    out = []
    for p in items(v):
        need(type(p) is list and len(p) == 2 and type(p[0]) is str and type(p[1]) is str)
        out.append((p[0], p[1]))
    return tuple(out)


def record(v: object, keys: frozenset[str]) -> dict[str, Any]:
    """``v``, which must be a dict with exactly these keys."""
    if type(v) is dict and v.keys() == keys:
        return v
    fail()


# arrays -----------------------------------------------------------------------------

#: Values per block of :func:`in_range` (1 MB of float64: min and max of a block
#: read it once from memory, the second pass from the CPU's cache).
_BLOCK = 1 << 17


def in_range(a: npt.NDArray[Any], lo: float, hi: float) -> None:
    """Every value of ``a`` in ``[lo, hi]`` (NaN is not: min and max propagate it).
    numpy's vectorised reductions, block by block: about 4 ms for 72 MB."""
    if not a.size:
        return
    if a.size <= 2 * _BLOCK or not a.flags.c_contiguous:
        need(lo <= a.min() and a.max() <= hi)
        return
    flat = a.reshape(-1)
    for i in range(0, flat.size, _BLOCK):
        block = flat[i:i + _BLOCK]
        need(lo <= block.min() and block.max() <= hi)


# framing ----------------------------------------------------------------------------

def data_start(meta_len: int) -> int:
    """Where the arrays of an entry whose JSON is ``meta_len`` bytes start."""
    return -(-(HEAD.size + meta_len) // ALIGN) * ALIGN


def frame(magic: bytes, meta: Mapping[str, Any]) -> bytes:
    """The head, JSON and padding of an entry (its arrays follow, from
    :func:`data_start`).  Raises ``ValueError`` for a NaN or infinite field: such an
    entry would never be read back, so the caller does not store it."""
    body = json.dumps(meta, separators=(",", ":"), allow_nan=False).encode("utf-8")
    head = HEAD.pack(magic, len(body), zlib.crc32(body)) + body
    return head + b"\0" * (data_start(len(body)) - len(head))


def open_entry(path: Path) -> IO[bytes]:
    """The entry at ``path`` opened for reading: a regular file only (opened
    without blocking, so a FIFO put there is refused, not waited on)."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) \
        | getattr(os, "O_BINARY", 0) | getattr(os, "O_CLOEXEC", 0)
    fd = os.open(path, flags)
    try:
        need(stat.S_ISREG(os.fstat(fd).st_mode))
    except BaseException:
        os.close(fd)
        raise
    return os.fdopen(fd, "rb")


def read_head(fh: IO[bytes], magic: bytes, limit: int) -> tuple[dict[str, Any], int, int]:
    """``(meta, start, size)`` of the entry open in ``fh``: its JSON header (a
    dict; at most ``limit`` bytes), where its arrays start and the file's size.
    Raises :class:`Bad` on a wrong magic, length, CRC or padding."""
    size = os.fstat(fh.fileno()).st_size
    raw = fh.read(HEAD.size)
    need(len(raw) == HEAD.size and raw[-4:] == b"\0\0\0\0")
    got, n, crc = HEAD.unpack(raw)
    need(got == magic and 2 <= n <= limit)
    start = data_start(n)
    need(start <= size)
    body = fh.read(start - HEAD.size)
    need(len(body) == start - HEAD.size and zlib.crc32(body[:n]) == crc
         and not any(body[n:]))
    meta = json.loads(body[:n].decode("utf-8"))
    need(type(meta) is dict)
    return meta, start, size


def map_data(fh: IO[bytes], start: int, size: int) -> npt.NDArray[np.uint8]:
    """The bytes of the file open in ``fh`` from ``start`` to its end, mapped
    read-only (pages are read as they are used)."""
    if size == start:
        return np.zeros(0, np.uint8)
    mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
    need(len(mm) == size)
    return np.frombuffer(mm, np.uint8, size - start, start)


def read_npz(fh: IO[bytes], spec: Mapping[str, tuple[str, int]]
             ) -> dict[str, npt.NDArray[Any]]:
    """The arrays of the ``.npz`` entry open in ``fh``, by name.  ``spec`` gives
    each member's dtype (``"<f8"``, ``"<i8"``; ``"U"`` any little-endian
    unicode) and number of dimensions; the members must be exactly those, stored
    uncompressed, no larger in all than the file.  Each header is checked before
    the member's data is allocated (a forged shape cannot ask for exabytes), and
    each member is read to its end, so the zip checks its CRC-32.  The arrays
    are read-only."""
    # imported here: a scene or a grid hit does not pay for it
    import zipfile

    try:
        return _read_npz(fh, spec)
    except zipfile.BadZipFile as exc:     # a bad CRC-32, a truncated archive, ...
        raise Bad(str(exc)) from None


def _read_npz(fh: IO[bytes], spec: Mapping[str, tuple[str, int]]
              ) -> dict[str, npt.NDArray[Any]]:
    import zipfile

    out: dict[str, npt.NDArray[Any]] = {}
    size = os.fstat(fh.fileno()).st_size
    with zipfile.ZipFile(fh) as zf:
        infos = zf.infolist()
        need(len(infos) == len(spec)
             and {i.filename for i in infos} == {f"{k}.npy" for k in spec})
        need(sum(i.file_size for i in infos) <= size)
        for info in infos:
            need(info.compress_type == zipfile.ZIP_STORED and not info.flag_bits & 1
                 and info.file_size == info.compress_size)
            want, ndim = spec[info.filename[:-4]]
            with zf.open(info) as f:
                need(np.lib.format.read_magic(f) == (1, 0))
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
                need(not fortran and len(shape) == ndim and not dtype.hasobject)
                need(dtype.kind == "U" and dtype.byteorder in "<=|" if want == "U"
                     else dtype == np.dtype(want))
                count = math.prod(shape)
                need(count * dtype.itemsize <= info.file_size)
                raw = f.read()
                need(len(raw) == count * dtype.itemsize)
            out[info.filename[:-4]] = np.frombuffer(raw, dtype, count).reshape(shape)
    return out


# writing ----------------------------------------------------------------------------

def store(path: Path, data: bytes) -> None:
    """Write an entry atomically (:func:`padlc.fileio.store_cache`), over whatever
    is at ``path``: a folder put there would keep the entry from ever being
    written, so it is removed first (it is padlc's own cache folder)."""
    try:
        if stat.S_ISDIR(os.lstat(path).st_mode):
            import shutil

            shutil.rmtree(path)
    except OSError:
        pass
    store_cache(path, data)


# digests of read-only arrays ----------------------------------------------------------

# id(array) -> (a weak reference to it, its SHA-256); an entry goes with its array
_DIGESTS: dict[int, tuple[weakref.ref[np.ndarray], bytes]] = {}


def remember_digest(a: np.ndarray, digest: bytes) -> None:
    """Record the SHA-256 of read-only ``a``'s bytes (verified by the caller)."""
    if a.flags.writeable:
        return
    key = id(a)

    def forget(_ref: object) -> None:
        _DIGESTS.pop(key, None)

    _DIGESTS[key] = (weakref.ref(a, forget), digest)


def digest_of(a: np.ndarray) -> bytes:
    """The SHA-256 of ``a``'s bytes as little-endian float64, C order: recorded by
    :func:`remember_digest`, or computed."""
    known = _DIGESTS.get(id(a))
    if known is not None and known[0]() is a:
        return known[1]
    return hashlib.sha256(np.ascontiguousarray(a, "<f8").data).digest()
