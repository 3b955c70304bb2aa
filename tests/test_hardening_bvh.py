"""Hardening, round two (issue 16): the BVH reader's limits on numbers.

OFFSETs of 1e300 and position channels beyond the coordinate limit overflowed
the forward kinematics to inf and NaN (a traceback in the renderer); a skeleton
whose every OFFSET is 0 gave NaN bone directions.  Each is now a positioned
:class:`BvhError`, and a clip database skips such a clip with a warning.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from padlc.errors import BvhError
from padlc.motion.bvh import MAX_BVH_COORD, dumps_bvh, parse_bvh
from padlc.motion.library import library_motions


@pytest.fixture(scope="module")
def clip_text() -> str:
    return dumps_bvh(library_motions()["idle"].slice(0, 20))


def _line_of(text: str, pattern: str) -> int:
    return next(i for i, ln in enumerate(text.split("\n"), 1) if re.search(pattern, ln))


def test_the_seed_clip_reads(clip_text: str) -> None:
    assert parse_bvh(clip_text, "c.bvh").frames == 20


@pytest.mark.parametrize("value", ["1e300", "-1e300", "10000001", "1.7976931348623157e308"])
def test_an_offset_beyond_the_limit_is_a_positioned_error(clip_text: str, value: str) -> None:
    text = re.sub(r"OFFSET (\S+)", f"OFFSET {value}", clip_text, count=2)
    with pytest.raises(BvhError) as got:
        parse_bvh(text, "c.bvh")
    d = got.value.diagnostics[0]
    assert d.line == _line_of(text, f"OFFSET {re.escape(value)}")
    assert f"beyond the limit of {MAX_BVH_COORD:g}" in d.message
    assert "c.bvh:" in got.value.render()


def test_an_offset_at_the_limit_reads(clip_text: str) -> None:
    text = re.sub(r"OFFSET (\S+)", "OFFSET 10000000", clip_text, count=2)
    assert parse_bvh(text, "c.bvh").skeleton.offsets.max() == MAX_BVH_COORD


def test_a_position_channel_beyond_the_limit_is_a_positioned_error(clip_text: str) -> None:
    lines = clip_text.split("\n")
    motion = lines.index("MOTION")
    row = motion + 3 + 5                            # the sixth frame
    words = lines[row].split()
    words[0] = "1e300"                              # the root's Xposition
    lines[row] = " ".join(words)
    with pytest.raises(BvhError) as got:
        parse_bvh("\n".join(lines), "c.bvh")
    d = got.value.diagnostics[0]
    assert d.line == row + 1
    assert "position channel is 1e+300" in d.message


def test_a_large_rotation_is_not_a_position(clip_text: str) -> None:
    """Rotations are angles: a large one wraps, it does not overflow."""
    lines = clip_text.split("\n")
    row = lines.index("MOTION") + 3
    words = lines[row].split()
    words[3] = "1e300"                              # the root's first rotation channel
    lines[row] = " ".join(words)
    assert parse_bvh("\n".join(lines), "c.bvh").frames == 20


def test_a_skeleton_without_size_is_a_positioned_error(clip_text: str) -> None:
    text = re.sub(r"OFFSET [^\n]*", "OFFSET 0 0 0", clip_text)
    with pytest.raises(BvhError) as got:
        parse_bvh(text, "c.bvh")
    d = got.value.diagnostics[0]
    assert d.line == _line_of(text, r"^ROOT ")
    assert "no size" in d.message


def test_a_single_joint_without_end_site_still_reads() -> None:
    text = ("HIERARCHY\nROOT prop\n{\n\tOFFSET 0 0 0\n\tCHANNELS 3 Xposition Yposition "
            "Zposition\n}\nMOTION\nFrames: 2\nFrame Time: 0.033333\n0 0 0\n1 0 0\n")
    assert parse_bvh(text, "p.bvh").frames == 2


def test_a_clip_database_skips_a_clip_of_huge_offsets_with_a_warning(
        tmp_path: Path, clip_text: str) -> None:
    from padlc.motion.database import load_database

    walk = tmp_path / "db" / "walk"
    walk.mkdir(parents=True)
    (walk / "good.bvh").write_text(clip_text, encoding="utf-8")
    (walk / "huge.bvh").write_text(re.sub(r"OFFSET (\S+)", "OFFSET 1e300", clip_text),
                                   encoding="utf-8")
    db = load_database(tmp_path / "db", min_frames=10, cache=False)
    assert [c.name for c in db.clips] == ["walk/good"]
    [(shown, why)] = db.skipped
    assert shown.endswith("huge.bvh") and "beyond the limit" in why
    assert any("skipped a bad clip" in w.message for w in db.warnings)
