"""Hardening, round two (issue 16): a clip-database cache entry re-framed around a
wrong field (valid CRC, magic and padding) is a miss, not a silent change.

Found by ``bench/fuzz.py --attacks cache-tampering``: an OFFSET of 1e300 in the
entry's skeleton was finite, so accepted, and the render changed.  The entry's
offsets now have the BVH reader's range.  Needs the ``motion/dbcache.py`` fix of
the issue-16 round-two report.
"""

from __future__ import annotations

import re
import struct
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from padlc.motion.bvh import MAX_BVH_COORD, dumps_bvh
from padlc.motion.database import load_database
from padlc.motion.library import library_motions

HEAD = struct.Struct("<8sQI4x")       # padlc.cachecheck's frame: magic, length, CRC-32


def reframe(path: Path, edit: Any) -> None:
    """Edit the JSON header of a framed entry and frame it again (length, CRC-32 and
    padding right, the arrays moved to the next 64-byte boundary)."""
    data = path.read_bytes()
    magic, n, _ = HEAD.unpack_from(data)
    text = data[HEAD.size:HEAD.size + n].decode("utf-8")
    new = edit(text).encode("utf-8")
    assert new != text.encode("utf-8"), "the edit found nothing to change"

    def start(length: int) -> int:
        return -(-(HEAD.size + length) // 64) * 64

    framed = HEAD.pack(magic, len(new), zlib.crc32(new)) + new
    path.write_bytes(framed.ljust(start(len(new)), b"\0") + data[start(n):])


@pytest.fixture
def db_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("PADLC_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("PADLC_NO_CACHE", raising=False)
    walk = tmp_path / "db" / "walk"
    walk.mkdir(parents=True)
    (walk / "idle.bvh").write_text(dumps_bvh(library_motions()["idle"].slice(0, 60)),
                                   encoding="utf-8")
    return tmp_path / "db"


@pytest.mark.parametrize("field, value", [("offsets", "1e300"), ("offsets", "-1e8"),
                                          ("ends", "1e300")])
def test_a_reframed_database_entry_with_huge_offsets_is_rebuilt(db_folder: Path, field: str,
                                                                value: str) -> None:
    cold = load_database(db_folder, min_frames=10, cache=True)
    [entry] = (db_folder.parent / "cache" / "padlc" / "databases").glob("*.db")
    pattern = r'("offsets":\[\[[^\]]*\],\[)[-0-9.e]+' if field == "offsets" \
        else r'("ends":\[(?:null,)*\[)[-0-9.e]+'
    reframe(entry, lambda t: re.sub(pattern, rf"\g<1>{value}", t, count=1))
    warm = load_database(db_folder, min_frames=10, cache=True)
    assert np.abs(warm.skeleton.offsets).max() <= MAX_BVH_COORD
    assert all(abs(v) <= MAX_BVH_COORD for e in warm.skeleton.end_sites if e for v in e)
    np.testing.assert_array_equal(warm.skeleton.offsets, cold.skeleton.offsets)
    assert warm.skeleton.end_sites == cold.skeleton.end_sites
    again = load_database(db_folder, min_frames=10, cache=True)     # the entry written anew
    np.testing.assert_array_equal(again.skeleton.offsets, cold.skeleton.offsets)


def test_a_value_changed_inside_a_database_entry_is_a_miss(db_folder: Path) -> None:
    """Found by the cache-tampering family: a flipped byte inside the entry's float
    blocks (past the header and its CRC) changed the render silently."""
    cold = load_database(db_folder, min_frames=10, cache=True)
    [entry] = (db_folder.parent / "cache" / "padlc" / "databases").glob("*.db")
    data = bytearray(entry.read_bytes())
    _, n, _ = HEAD.unpack_from(data)
    start = -(-(HEAD.size + n) // 64) * 64
    for at in (start + 8 * 7 + 7, (start + len(data)) // 2, len(data) - 1):   # high bytes
        data[at] ^= 0x5A
    entry.write_bytes(bytes(data))
    warm = load_database(db_folder, min_frames=10, cache=True)
    for c, w in zip(cold.clips, warm.clips, strict=True):
        np.testing.assert_array_equal(w.motion.trans, c.motion.trans)
        np.testing.assert_array_equal(w.motion.rot, c.motion.rot)
        np.testing.assert_array_equal(w.pos, c.pos)
