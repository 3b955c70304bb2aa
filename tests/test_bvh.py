"""The BVH reader and writer against two independent readers, and on bad input.

* Real data: on shared CMU clips (read in place from ../shared/mocap/cmu, never
  copied), padlc's world joint positions equal bvhio's (float32 maths, so
  1e-3) and those of a small scipy forward kinematics over the PyPI ``bvh``
  package's parse (float64, so 1e-6 relative), on a CMU file and on a file
  padlc wrote.
* Round trips: parse -> dumps_bvh -> parse keeps positions to 1e-4; the writer
  is deterministic and never prints ``-0.000000``; bvhio reads its output.
* Errors: every malformed file is a :class:`BvhError` whose first line is
  ``name:line: error: ...`` with the right line; a hypothesis fuzz of mutated
  files gets a Motion or a PadlcError, never another exception.

bvhio is never given a truncated file (it hangs for ever when ``Frames:``
promises more lines than there are).  Importing bvhio imports ``glm``, which
warns PendingDeprecationWarning ("import glm" is going to be deprecated): the
import is done under ``warnings.catch_warnings`` so that ``filterwarnings =
error`` stays on for everything else.
"""

from __future__ import annotations

import random
import re
import tracemalloc
import warnings
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from padlc.errors import InputError, PadlcError
from padlc.motion.bvh import MAX_FRAMES, BvhError, dumps_bvh, parse_bvh, read_bvh, write_bvh
from padlc.motion.skeleton import Motion

CMU = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "cmu"

NAME = "clip.bvh"

# A root with position and rotation channels, one child, one End Site, 3 frames.
# Line numbers: 1 HIERARCHY, 6 JOINT knee, 9 knee's CHANNELS, 15 the root's '}',
# 16 MOTION, 17 Frames, 18 Frame Time, 19-21 the frames.
TINY = """\
HIERARCHY
ROOT hip
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT knee
  {
    OFFSET 0 -10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -5 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 10 0 0 0 0 10 20 30
1 10 0 5 0 0 15 25 35
2 10 0 10 0 0 20 30 40
"""
TINY_LINES = TINY.count("\n")   # 21: the file ends with a newline


def _with_line(text: str, number: int, new: str | None) -> str:
    """``text`` with 1-based line ``number`` replaced by ``new`` (deleted if None)."""
    lines = text.split("\n")
    if new is None:
        del lines[number - 1]
    else:
        lines[number - 1] = new
    return "\n".join(lines)


def _first_line(err: PadlcError) -> str:
    return str(err).splitlines()[0]


def _bvh_error(text: str, **kw: int) -> BvhError:
    with pytest.raises(BvhError) as info:
        parse_bvh(text, NAME, **kw)
    assert isinstance(info.value, PadlcError)
    return info.value


def _assert_at(err: PadlcError, line: int, fragment: str) -> None:
    first = _first_line(err)
    assert first.startswith(f"{NAME}:{line}: error:"), first
    assert fragment in first, first
    assert err.first.file == NAME
    assert err.first.line == line


# ---------------------------------------------------------------------------
# the real clips and the other readers


def _cmu(rel: str) -> Path:
    if not CMU.is_dir():
        pytest.skip(f"no CMU clips at {CMU}")
    path = CMU / rel
    if not path.is_file():
        pytest.skip(f"CMU clip {rel} is missing")
    return path


@pytest.fixture(scope="module")
def bvhio() -> ModuleType:
    with warnings.catch_warnings():
        # glm (imported by bvhio) warns that "import glm" is going to be deprecated.
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        import bvhio  # a declared test dependency

        return bvhio


@pytest.fixture(scope="module")
def bvh_package() -> type:
    from bvh import Bvh  # a declared test dependency: never skip a real client

    return Bvh


# walk and run use a TAB after 'Frames:' (all the shared clips do); 05_20 has CRLF ends.
CROSS_CHECK = ["walk/02_01.bvh", "run/09_01.bvh", "dance/05_20.bvh", "jump/13_11.bvh"]


def _check_file_kind(path: Path) -> None:
    raw = path.read_bytes()
    if path.name == "05_20.bvh":
        assert b"\r\n" in raw, "expected the CRLF file"
    assert re.search(rb"Frames:\t", raw), "expected a TAB after 'Frames:'"


def _sample_frames(n: int) -> list[int]:
    return sorted({0, 1, n // 3, n // 2, n - 1})


@pytest.mark.parametrize("rel", CROSS_CHECK)
def test_world_positions_match_bvhio(rel: str, bvhio) -> None:
    path = _cmu(rel)
    _check_file_kind(path)
    motion = read_bvh(str(path))
    container = bvhio.readAsBvh(str(path))
    assert motion.frames == container.FrameCount
    assert 1.0 / motion.fps == pytest.approx(container.FrameTime, rel=1e-6)

    pos = motion.positions()
    assert pos.shape == (motion.frames, motion.skeleton.size, 3)
    hierarchy = bvhio.readAsHierarchy(str(path))
    for f in _sample_frames(motion.frames):
        hierarchy.loadPose(f)
        world = {j.Name: tuple(j.PositionWorld) for j, _i, _d in hierarchy.layout()}
        assert set(world) == set(motion.skeleton.names)
        theirs = np.array([world[n] for n in motion.skeleton.names])
        np.testing.assert_allclose(pos[f], theirs, rtol=0, atol=1e-3,
                                   err_msg=f"{rel} frame {f}")


def _independent_positions(mocap, frames: list[int]) -> tuple[list[str], np.ndarray]:
    """World positions from the ``bvh`` package's parse and scipy rotations (no padlc code).

    Euler channels are intrinsic in channel order (Zrotation Xrotation Yrotation ->
    'ZXY'); a joint's local translation is its OFFSET, with the axes it has
    position channels for replaced by the channel values.
    """
    names = mocap.get_joints_names()
    parents = [mocap.joint_parent_index(n) for n in names]
    offsets = [np.array(mocap.joint_offset(n), dtype=np.float64) for n in names]
    channels = [list(mocap.joint_channels(n)) for n in names]
    out = np.zeros((len(frames), len(names), 3))
    for k, f in enumerate(frames):
        wrot: list[Rotation] = []
        wpos: list[np.ndarray] = []
        for j, name in enumerate(names):
            chans = channels[j]
            values = dict(zip(chans, mocap.frame_joint_channels(f, name, chans), strict=True))
            local = offsets[j].copy()
            for axis, c in enumerate(("Xposition", "Yposition", "Zposition")):
                if c in values:
                    local[axis] = values[c]
            rot_chans = [c for c in chans if c.endswith("rotation")]
            if rot_chans:
                r = Rotation.from_euler("".join(c[0] for c in rot_chans),
                                        [values[c] for c in rot_chans], degrees=True)
            else:
                r = Rotation.identity()
            p = parents[j]
            if p < 0:
                wrot.append(r)
                wpos.append(local)
            else:
                wpos.append(wpos[p] + wrot[p].apply(local))
                wrot.append(wrot[p] * r)
        out[k] = np.array(wpos)
    return names, out


def _compare_with_bvh_package(text: str, motion: Motion, bvh_package) -> None:
    mocap = bvh_package(text)
    assert mocap.nframes == motion.frames == len(mocap.frames)
    assert 1.0 / motion.fps == pytest.approx(mocap.frame_time, rel=1e-6)
    frames = _sample_frames(motion.frames)
    names, theirs = _independent_positions(mocap, frames)
    assert tuple(names) == motion.skeleton.names
    ours = motion.positions()[frames]
    scale = float(np.abs(theirs).max())
    np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-6 * scale)


def test_world_positions_match_bvh_package_on_cmu(bvh_package) -> None:
    path = _cmu("walk/02_01.bvh")
    text = path.read_text(encoding="utf-8")
    _compare_with_bvh_package(text, parse_bvh(text, path.name), bvh_package)


def test_world_positions_match_bvh_package_on_padlc_output(bvh_package) -> None:
    path = _cmu("run/09_01.bvh")
    written = dumps_bvh(read_bvh(str(path)))
    _compare_with_bvh_package(written, parse_bvh(written, "written.bvh"), bvh_package)


def test_world_positions_match_bvh_package_on_tiny(bvh_package) -> None:
    _compare_with_bvh_package(TINY, parse_bvh(TINY), bvh_package)


# ---------------------------------------------------------------------------
# round trips


def _assert_round_trip(motion: Motion) -> str:
    text = dumps_bvh(motion)
    assert dumps_bvh(motion) == text, "dumps_bvh is not deterministic"
    tokens = text.split()
    assert "-0.000000" not in tokens
    assert not re.search(r"(?<!\S)-0\.0+(?!\S)", text), "a negative zero was written"
    again = parse_bvh(text, "again.bvh")
    assert again.skeleton.same_as(motion.skeleton, tol=1e-6)
    assert again.skeleton.end_sites == motion.skeleton.end_sites
    assert again.frames == motion.frames
    assert again.fps == pytest.approx(motion.fps, rel=1e-6)
    np.testing.assert_allclose(again.positions(), motion.positions(), rtol=0, atol=1e-4)
    return text


@pytest.mark.parametrize("rel", ["walk/02_01.bvh", "dance/05_20.bvh"])
def test_round_trip_cmu(rel: str, bvhio, tmp_path: Path) -> None:
    motion = read_bvh(str(_cmu(rel)))
    text = _assert_round_trip(motion)
    out = tmp_path / "out.bvh"
    write_bvh(str(out), motion)
    assert out.read_text(encoding="utf-8") == text
    container = bvhio.readAsBvh(str(out))
    assert container.FrameCount == motion.frames
    assert container.FrameTime == pytest.approx(1.0 / motion.fps, rel=1e-6)
    root = [j for j, _i, _d in container.Root.layout()][0]
    for f in _sample_frames(motion.frames):
        np.testing.assert_allclose(tuple(root.Keyframes[f].Position), motion.root[f],
                                   rtol=0, atol=1e-3)


def test_round_trip_tiny_and_negative_zeros() -> None:
    text = _with_line(TINY, 20, "-0.0000001 10 -0 -0.0 -0.0000004 0 15 -1e-9 35")
    motion = parse_bvh(text)
    written = _assert_round_trip(motion)
    assert written.splitlines()[19].split()[:5] == ["0.000000", "10.000000", "0.000000",
                                                    "0.000000", "0.000000"]


ZERO_FRAMES = TINY.replace("Frames: 3", "Frames: 0").split("0 10 0 0")[0]


def test_zero_frames_parse() -> None:
    motion = parse_bvh(ZERO_FRAMES)
    assert motion.frames == 0
    assert motion.positions().shape == (0, 2, 3)


def test_zero_frames_round_trip() -> None:
    _assert_round_trip(parse_bvh(ZERO_FRAMES))


def test_round_trip_at_gimbal_lock() -> None:
    motion = parse_bvh(_with_line(TINY, 20, "1 10 0 5 0 0 15 90 35"))
    _assert_round_trip(motion)


def test_round_trip_two_rotation_channels() -> None:
    lines = TINY.split("\n")
    lines[8] = "    CHANNELS 2 Zrotation Xrotation"
    lines[18:21] = [" ".join(row.split()[:-1]) for row in lines[18:21]]
    motion = parse_bvh("\n".join(lines))
    _assert_round_trip(motion)


def test_round_trip_small_frame_time() -> None:
    # the smallest frame time padlc accepts (1000 fps, the one fps range) survives writing
    _assert_round_trip(parse_bvh(TINY.replace("0.0333333", "0.001")))
    err = _bvh_error(TINY.replace("0.0333333", "0.0009"))
    _assert_at(err, 18, "Frame Time")


def test_frame_time_with_infinite_fps() -> None:
    err = _bvh_error(TINY.replace("0.0333333", "1e-320"))
    _assert_at(err, 18, "Frame Time")


def _chain(joints: int) -> str:
    out = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    for k in range(1, joints):
        out += [f"JOINT j{k}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    out += ["}"] * joints
    out += ["MOTION", "Frames: 1", "Frame Time: 0.01", " ".join(["0"] * (3 * joints))]
    return "\n".join(out) + "\n"


def test_round_trip_chain_of_900() -> None:
    _assert_round_trip(parse_bvh(_chain(900)))


def test_round_trip_chain_of_max_joints() -> None:
    _assert_round_trip(parse_bvh(_chain(1024)))


# ---------------------------------------------------------------------------
# errors: each a BvhError at the right line


def test_tiny_is_valid() -> None:
    m = parse_bvh(TINY)
    assert m.frames == 3
    assert m.skeleton.names == ("hip", "knee")
    assert m.skeleton.end_sites == (None, (0.0, -5.0, 0.0))
    assert m.fps == pytest.approx(1 / 0.0333333)


def test_truncated_file() -> None:
    # bvhio hangs for ever here; padlc's parser must just fail.
    text = TINY.replace("Frames: 3", "Frames: 100").rstrip("\n")
    err = _bvh_error(text)
    _assert_at(err, TINY_LINES, "the file ends after 3 of the 100 frames")
    assert "truncated" in str(err)


def test_truncated_file_line_with_final_newline() -> None:
    err = _bvh_error(TINY.replace("Frames: 3", "Frames: 100"))
    _assert_at(err, TINY_LINES, "the file ends after 3 of the 100 frames")


def test_more_frame_lines_than_frames() -> None:
    err = _bvh_error(TINY.replace("Frames: 3", "Frames: 2"))
    _assert_at(err, 21, "more frame lines than the 2")


def test_frame_line_with_too_few_numbers() -> None:
    err = _bvh_error(_with_line(TINY, 20, "1 10 0 5 0 0 15 25"))
    _assert_at(err, 20, "frame line has 8 numbers, expected 9")


def test_frame_line_with_too_many_numbers() -> None:
    err = _bvh_error(_with_line(TINY, 19, "0 10 0 0 0 0 10 20 30 40"))
    _assert_at(err, 19, "frame line has 10 numbers, expected 9")


def test_non_numeric_token() -> None:
    err = _bvh_error(_with_line(TINY, 20, "1 10 0 5 0 abc 15 25 35"))
    _assert_at(err, 20, "'abc' is not a number")


@pytest.mark.parametrize("bad", ["nan", "NaN", "inf", "-inf", "Infinity", "1e999"])
def test_non_finite_frame_value(bad: str) -> None:
    err = _bvh_error(_with_line(TINY, 20, f"1 10 0 5 0 {bad} 15 25 35"))
    _assert_at(err, 20, "not finite")


@pytest.mark.parametrize("bad", ["nan", "inf", "1e999"])
def test_non_finite_offset(bad: str) -> None:
    err = _bvh_error(_with_line(TINY, 8, f"    OFFSET 0 {bad} 0"))
    _assert_at(err, 8, "OFFSET y is not a finite number")


def test_non_numeric_offset() -> None:
    err = _bvh_error(_with_line(TINY, 12, "      OFFSET 0 -5 z"))
    _assert_at(err, 12, "expected a number for OFFSET z")


def test_missing_hierarchy() -> None:
    err = _bvh_error(_with_line(TINY, 1, None))
    _assert_at(err, 1, "a BVH file starts with HIERARCHY")


def test_missing_closing_brace() -> None:
    err = _bvh_error(_with_line(TINY, 14, None))      # knee's '}'; MOTION is now line 15
    _assert_at(err, 15, "MOTION before the hierarchy is closed")


def test_extra_closing_brace() -> None:
    err = _bvh_error(_with_line(TINY, 15, "}\n}"))    # a second '}' on line 16
    _assert_at(err, 16, "expected MOTION after the hierarchy")


def test_missing_opening_brace() -> None:
    err = _bvh_error(_with_line(TINY, 7, None))       # knee's '{'; its OFFSET is now line 7
    _assert_at(err, 7, "expected '{' after joint 'knee'")


def test_channels_count_mismatch() -> None:
    err = _bvh_error(_with_line(TINY, 9, "    CHANNELS 2 Zrotation Xrotation Yrotation"))
    _assert_at(err, 9, "CHANNELS says 2 but lists 3 channels")


def test_more_than_six_channels() -> None:
    line = "    CHANNELS 7 Zrotation Xrotation Yrotation Xposition Yposition Zposition Xrotation"
    err = _bvh_error(_with_line(TINY, 9, line))
    _assert_at(err, 9, "at most 6 channels")


def test_unknown_channel() -> None:
    err = _bvh_error(_with_line(TINY, 9, "    CHANNELS 3 Zrotation Wrotation Yrotation"))
    _assert_at(err, 9, "unknown channel 'Wrotation'")
    assert "hint: channels are Xposition" in str(err)


def test_duplicate_channel() -> None:
    err = _bvh_error(_with_line(TINY, 9, "    CHANNELS 3 Zrotation Xrotation Zrotation"))
    _assert_at(err, 9, "a channel is listed twice")


def test_duplicate_joint_name() -> None:
    err = _bvh_error(TINY.replace("JOINT knee", "JOINT hip"))
    assert "duplicate joint name 'hip'" in _first_line(err)
    assert err.first.line in (6, 7)


def test_duplicate_joint_name_line() -> None:
    _assert_at(_bvh_error(TINY.replace("JOINT knee", "JOINT hip")), 6,
               "duplicate joint name 'hip'")


def test_missing_frame_time() -> None:
    err = _bvh_error(_with_line(TINY, 18, None))      # the first frame is now line 18
    _assert_at(err, 18, "expected 'Frame Time: seconds'")


@pytest.mark.parametrize("value", ["0", "0.0", "-0.0333", "nan", "inf", "1e-400"])
def test_frame_time_not_positive(value: str) -> None:
    err = _bvh_error(TINY.replace("0.0333333", value))
    _assert_at(err, 18, "Frame Time must be from")


def test_frame_time_not_a_number() -> None:
    err = _bvh_error(TINY.replace("0.0333333", "fast"))
    _assert_at(err, 18, "Frame Time is not a number")


def test_frames_not_a_number() -> None:
    err = _bvh_error(TINY.replace("Frames: 3", "Frames: three"))
    _assert_at(err, 17, "expected 'Frames: N'")


def test_frames_above_max_frames_argument() -> None:
    err = _bvh_error(TINY, max_frames=2)
    _assert_at(err, 17, "3 frames, more than the limit of 2")
    assert parse_bvh(TINY, max_frames=3).frames == 3


def test_oversized_frames_header_fails_fast() -> None:
    text = TINY.replace("Frames: 3", "Frames: 999999999999")
    tracemalloc.start()
    try:
        err = _bvh_error(text)
        _size, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    _assert_at(err, 17, f"999999999999 frames, more than the limit of {MAX_FRAMES}")
    assert peak < 10_000_000, f"{peak} bytes allocated to reject an oversized header"


def test_frames_header_with_5000_digits() -> None:
    err = _bvh_error(TINY.replace("Frames: 3", "Frames: " + "9" * 5000))
    _assert_at(err, 17, "a 5000-digit frame count, more than the limit")


def test_empty_file() -> None:
    _assert_at(_bvh_error(""), 1, "unexpected end of file in the HIERARCHY section")


def test_only_hierarchy() -> None:
    _assert_at(_bvh_error("HIERARCHY"), 1, "unexpected end of file in the HIERARCHY section")


def test_only_hierarchy_line_with_final_newline() -> None:
    _assert_at(_bvh_error("HIERARCHY\n"), 1, "unexpected end of file in the HIERARCHY section")


def test_hierarchy_without_motion() -> None:
    text = TINY.split("MOTION")[0].rstrip("\n")
    _assert_at(_bvh_error(text), 15, "unexpected end of file")


GARBAGE = bytes((k * 73 + 11) % 256 for k in range(2048))


def test_binary_garbage_text() -> None:
    err = _bvh_error(GARBAGE.decode("latin-1"))
    _assert_at(err, 1, "a BVH file starts with HIERARCHY")


def test_binary_garbage_file(tmp_path: Path) -> None:
    path = tmp_path / "garbage.bvh"
    path.write_bytes(GARBAGE)
    with pytest.raises(PadlcError) as info:
        read_bvh(str(path))
    assert isinstance(info.value, InputError)      # not UTF-8: refused before parsing
    assert _first_line(info.value).startswith(f"{path}:")
    assert "not valid UTF-8" in str(info.value)


def test_read_bvh_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.bvh"
    with pytest.raises(InputError) as info:
        read_bvh(str(path))
    assert isinstance(info.value, PadlcError)
    assert _first_line(info.value) == f"{path}: error: no such file"


def test_read_bvh_names_the_file_in_errors(tmp_path: Path) -> None:
    path = tmp_path / "short.bvh"
    path.write_text(TINY.replace("Frames: 3", "Frames: 2"), encoding="utf-8")
    with pytest.raises(BvhError) as info:
        read_bvh(str(path))
    assert _first_line(info.value).startswith(f"{path}:21: error:")


def test_crlf_and_tab_tiny() -> None:
    text = TINY.replace("Frames: 3", "Frames:\t3").replace("\n", "\r\n")
    np.testing.assert_array_equal(parse_bvh(text).positions(), parse_bvh(TINY).positions())
    err = _bvh_error(_with_line(text, 20, "1 10 0 5 0 x 15 25 35\r"))
    _assert_at(err, 20, "'x' is not a number")


# ---------------------------------------------------------------------------
# fuzz: mutated files give a Motion or a PadlcError, nothing else

FUZZ = settings(max_examples=1500, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.large_base_example])

_VOCAB_LINES = ["{", "}", "End Site", "JOINT foot", "JOINT knee", "ROOT hip", "HIERARCHY",
                "MOTION", "Frames: 2", "Frames: 4", "Frame Time: 0.1", "OFFSET 1 2 3",
                "OFFSET 1 2", "CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 0",
                "CHANNELS 1 Xposition", "CHANNELS 2 Xrotation Yrotation", "", "   ", "\r",
                "0 10 0 0 0 0 10 20 30", "1 2 3", "nan", "\t"]
_TOKENS = ["0", "-0", "1", "-1.5", "1e3", "1e308", "1e999", "-1e999", "nan", "inf", "1e-320",
           "abc", "", "-", ".", "1.2.3", "0x10", "1_0", "١٢", "{", "}", "Frames:", "9" * 400]
_CHARS = st.one_of(st.sampled_from(list("{}\n\r\t -+.:eE0123456789xXYZ")), st.characters())
_NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e-?\d+)?")


@st.composite
def _mutated(draw: st.DrawFn) -> str:
    text = draw(st.sampled_from([TINY, TINY.replace("\n", "\r\n"),
                                 TINY.replace("Frames: 3", "Frames:\t3")]))
    # Positions come from a Random seeded by hypothesis: st.integers() favours 0, which
    # would break line 1 in most examples.
    rnd = random.Random(draw(st.integers(0, 2**32)))
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["del_char", "ins_char", "dup_char", "del_line", "dup_line",
                                   "ins_line", "swap_lines", "set_number", "swap_numbers",
                                   "truncate", "frames"]))
        n = len(text)
        lines = text.split("\n")
        if op in ("del_char", "ins_char", "dup_char", "truncate"):
            i = rnd.randrange(max(n, 1))
            if op == "del_char":
                text = text[:i] + text[i + 1:]
            elif op == "ins_char":
                text = text[:i] + draw(_CHARS) + text[i:]
            elif op == "dup_char":
                text = text[:i] + text[i:i + 1] + text[i:]
            else:
                text = text[:i]
        elif op in ("del_line", "dup_line", "ins_line", "swap_lines"):
            k = rnd.randrange(len(lines))
            if op == "del_line":
                del lines[k]
            elif op == "dup_line":
                lines.insert(k, lines[k])
            elif op == "ins_line":
                lines.insert(k, draw(st.sampled_from(_VOCAB_LINES)))
            else:
                m = rnd.randrange(len(lines))
                lines[k], lines[m] = lines[m], lines[k]
            text = "\n".join(lines)
        elif op in ("set_number", "swap_numbers"):
            spans = [mt.span() for mt in _NUMBER.finditer(text)]
            if not spans:
                continue
            a, b = rnd.choice(spans)
            if op == "set_number":
                new = draw(st.one_of(st.sampled_from(_TOKENS),
                                     st.floats(allow_nan=True, allow_infinity=True).map(repr),
                                     st.integers().map(str)))
                text = text[:a] + new + text[b:]
            else:
                c, d = rnd.choice(spans)
                if (a, b) > (c, d):
                    a, b, c, d = c, d, a, b
                if b <= c:
                    text = text[:a] + text[c:d] + text[b:c] + text[a:b] + text[d:]
        else:
            # Up to 4000 digits: past 4300, int() fails (see test_frames_header_with_5000_digits).
            frames = draw(st.one_of(st.integers(0, 6), st.integers(0, 2**64),
                                    st.integers(0, 10**4000)))
            text = re.sub(r"Frames:\s*\S*", f"Frames: {frames}", text, count=1)
    return text


@FUZZ
@given(_mutated())
@example(TINY.replace("Frames: 3", "Frames: 999999999999999999999"))
@example(TINY.replace("Frames: 3", "Frames: 1999999"))
@example(TINY.replace("Frames: 3", "Frames: 0"))
@example(TINY[:200])
@example("\x00" * 50)
def test_fuzz_parse_gives_motion_or_padlc_error(text: str) -> None:
    try:
        motion = parse_bvh(text, "fuzz.bvh")
    except PadlcError as err:
        event(re.sub(r"'.*'|\d+", "_", err.first.message))
        assert isinstance(err, BvhError)
        assert _first_line(err).startswith("fuzz.bvh:")
        assert err.first.line is not None
        assert 1 <= err.first.line <= len(text.split("\n"))
        return
    event("parsed")
    j = motion.skeleton.size
    assert motion.trans.shape == (motion.frames, j, 3)
    assert motion.rot.shape == (motion.frames, j, 4)
    assert motion.fps > 0      # may be inf: see test_frame_time_with_infinite_fps
    assert np.all(np.isfinite(motion.trans))
    assert np.all(np.isfinite(motion.rot))


@pytest.mark.parametrize("rel", ["walk/07_01.bvh", "run/09_01.bvh"])
def test_world_transforms_of_some_joints_are_the_whole_passs_bit_for_bit(rel: str) -> None:
    """``world_transforms(..., joints)``: the joints asked for and their ancestors get
    exactly the whole pass's values (the same arithmetic), every other joint NaN (a
    joint read that was not computed shows); the quaternion product and the rotation
    of vectors (numba's) equal numpy's expressions of them bit for bit, on strided views
    and broadcast shapes too."""
    from padlc.motion.skeleton import cross3, qmul, qrot, world_transforms

    path = CMU / rel
    if not path.is_file():
        pytest.skip(f"no CMU clip at {path}")
    m = read_bvh(path)
    skel = m.skeleton
    feet = tuple(j for j, n in enumerate(skel.names) if "foot" in n.lower() or "toe" in n.lower())
    assert feet
    wq, wp = world_transforms(skel, m.trans, m.rot)
    sq, sp = world_transforms(skel, m.trans, m.rot, feet)
    need = set()
    for j in feet:
        while j >= 0:
            need.add(j)
            j = int(skel.parents[j])
    need_l = sorted(need)
    other = sorted(set(range(skel.size)) - need)
    assert other, "a leg is not the whole skeleton"
    assert np.array_equal(sq[:, need_l], wq[:, need_l]) and np.array_equal(sp[:, need_l], wp[:, need_l])
    assert np.isnan(sq[:, other]).all() and np.isnan(sp[:, other]).all()
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(50, 3)), rng.normal(size=(3,))
    assert np.array_equal(cross3(a, b), np.cross(a, b))
    p, q = rng.normal(size=(6, 5, 4)), rng.normal(size=(5, 4))
    aw, ax, ay, az = np.moveaxis(p, -1, 0)
    bw, bx, by, bz = np.moveaxis(np.broadcast_to(q, p.shape), -1, 0)
    want = np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw],
                    axis=-1)
    assert np.array_equal(qmul(p, q), want)
    assert np.array_equal(qmul(p[::2, 2], q[::-2]), qmul(p[::2, 2].copy(), q[::-2].copy()))
    v = rng.normal(size=(6, 5, 3))
    t = 2.0 * np.cross(p[..., 1:], v)
    assert np.array_equal(qrot(p, v), v + p[..., :1] * t + np.cross(p[..., 1:], t))
    assert np.array_equal(qrot(q[0], v), qrot(np.broadcast_to(q[0], (6, 5, 4)), v))
    with pytest.raises(ValueError, match="qmul"):
        qmul(p[..., :3], q)                          # (no quaternion: refused, not misread)
    with pytest.raises(ValueError, match="qrot"):
        qrot(p, p)
