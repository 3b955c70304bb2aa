"""Reading and writing BVH motion capture files.

padlc parses BVH itself, with validation first: bvhio (the reference reader
our tests compare against) hangs for ever when ``Frames:`` promises more lines
than the file has, and reports wrong line numbers.  Every problem here is a
:class:`BvhError` naming the file and line.  The MOTION numbers are parsed
with numpy in one pass (about 20x faster than bvhio).  The writer prints a
fixed six decimals (locale-free, never ``-0.000000``) so outputs are
byte-identical across runs.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..arrays import Floats, Quats
from ..config import DEFAULT
from ..errors import BvhError
from ..pcal.model import MAX_COORD, MIN_FPS
from .skeleton import POS_CHANNELS, ROT_CHANNELS, Motion, Skeleton, euler_to_quat, quat_to_euler

MAX_JOINTS = 1024
MAX_FRAMES = 2_000_000
MAX_BVH_BYTES = 1 << 30          # a BVH file is read only up to this size (1 GiB)
MAX_FPS = DEFAULT.limits.max_fps  # the one fps range of stories, PCAL and BVH
#: The largest OFFSET and position channel value read (any unit: 1e7 mm is 10 km).
#: Beyond it the forward kinematics overflows to inf and NaN.
MAX_BVH_COORD = MAX_COORD
_CHANNELS = set(POS_CHANNELS + ROT_CHANNELS)


@dataclass(frozen=True, slots=True)
class _Line:
    number: int
    words: list[str]


def _fail(name: str, line: int | None, msg: str, hint: str | None = None) -> BvhError:
    return BvhError.in_file(name, line, msg, hint)


def _number(name: str, ln: _Line, k: int, what: str, most: float | None = None) -> float:
    try:
        v = float(ln.words[k])
    except (IndexError, ValueError):
        raise _fail(name, ln.number, f"expected a number for {what}") from None
    if not np.isfinite(v):
        raise _fail(name, ln.number, f"{what} is not a finite number")
    if most is not None and abs(v) > most:
        raise _fail(name, ln.number, f"{what} is {v:g}, beyond the limit of {most:g}")
    return v


def parse_bvh(text: str, name: str = "<bvh>", max_frames: int = MAX_FRAMES) -> Motion:
    """Parse BVH text.  Raises :class:`BvhError` (file and line) on any problem."""
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()                 # the end of the last line is not a line of its own
    # HIERARCHY ------------------------------------------------------------
    i = 0
    n = len(lines)

    def next_line() -> _Line:
        nonlocal i
        while i < n:
            words = lines[i].split()
            i += 1
            if words:
                return _Line(i, words)
        raise _fail(name, max(n, 1), "unexpected end of file in the HIERARCHY section")

    first = next_line()
    if first.words != ["HIERARCHY"]:
        raise _fail(name, first.number, "a BVH file starts with HIERARCHY")
    names: list[str] = []
    parents: list[int] = []
    offsets: list[tuple[float, float, float]] = []
    channels: list[tuple[str, ...]] = []
    ends: list[tuple[float, float, float] | None] = []
    stack: list[int] = []          # joint indices; -2 marks an End Site block

    ln = next_line()
    if ln.words[0] != "ROOT" or len(ln.words) != 2:
        raise _fail(name, ln.number, "expected 'ROOT name'")
    pending: tuple[str, int, int] | None = (ln.words[1], -1, ln.number)
    root_line = ln.number
    while True:
        if pending is not None:
            jname, parent, at = pending
            pending = None
            if jname in names:
                raise _fail(name, at, f"duplicate joint name '{jname}'")
            ln = next_line()
            if ln.words != ["{"]:
                raise _fail(name, ln.number, f"expected '{{' after joint '{jname}'")
            if len(names) >= MAX_JOINTS:
                raise _fail(name, ln.number, f"more than {MAX_JOINTS} joints")
            names.append(jname)
            parents.append(parent)
            offsets.append((0.0, 0.0, 0.0))
            channels.append(())
            ends.append(None)
            stack.append(len(names) - 1)
            continue
        ln = next_line()
        w = ln.words
        key = w[0]
        if key == "OFFSET":
            if len(w) != 4:
                raise _fail(name, ln.number, "OFFSET needs three numbers")
            vec = (_number(name, ln, 1, "OFFSET x", MAX_BVH_COORD),
                   _number(name, ln, 2, "OFFSET y", MAX_BVH_COORD),
                   _number(name, ln, 3, "OFFSET z", MAX_BVH_COORD))
            if not stack:
                raise _fail(name, ln.number, "OFFSET outside a joint")
            top = stack[-1]
            if top == -2:
                ends[_last_joint(stack)] = vec
            else:
                offsets[top] = vec
        elif key == "CHANNELS":
            if not stack or stack[-1] == -2:
                raise _fail(name, ln.number, "CHANNELS outside a joint")
            try:
                count = int(w[1])
            except (IndexError, ValueError):
                raise _fail(name, ln.number, "CHANNELS needs a count") from None
            chans = tuple(w[2:])
            if not 0 <= count <= 6:
                raise _fail(name, ln.number, f"a joint has at most 6 channels, not {count}")
            if count != len(chans):
                raise _fail(name, ln.number, f"CHANNELS says {w[1] if len(w) > 1 else '?'} but "
                            f"lists {len(chans)} channels")
            bad = [c for c in chans if c not in _CHANNELS]
            if bad:
                raise _fail(name, ln.number, f"unknown channel '{bad[0]}'",
                            "channels are Xposition Yposition Zposition Xrotation Yrotation "
                            "Zrotation")
            if len(set(chans)) != len(chans):
                raise _fail(name, ln.number, "a channel is listed twice")
            channels[stack[-1]] = chans
        elif key in ("JOINT", "ROOT"):
            if key == "ROOT" or len(w) != 2 or not stack or stack[-1] == -2:
                raise _fail(name, ln.number, f"unexpected '{' '.join(w)}'")
            pending = (w[1], stack[-1], ln.number)
        elif key == "End" and len(w) == 2 and w[1] == "Site":
            ln2 = next_line()
            if ln2.words != ["{"]:
                raise _fail(name, ln2.number, "expected '{' after End Site")
            stack.append(-2)
        elif key == "}":
            if not stack:
                raise _fail(name, ln.number, "unbalanced '}'")
            stack.pop()
            if not stack:
                break
        elif key == "MOTION":
            raise _fail(name, ln.number, "MOTION before the hierarchy is closed",
                        "a '}' is missing")
        else:
            raise _fail(name, ln.number, f"unexpected '{key}' in the hierarchy")
    # MOTION ------------------------------------------------------------------
    ln = next_line()
    if ln.words != ["MOTION"]:
        raise _fail(name, ln.number, "expected MOTION after the hierarchy")
    ln = next_line()
    text_line = " ".join(ln.words)
    m = re.fullmatch(r"Frames:\s*([0-9]+)", text_line)
    if not m:
        raise _fail(name, ln.number, "expected 'Frames: N'")
    digits = m.group(1).lstrip("0") or "0"
    if len(digits) > 12:                # int() refuses 4300+ digits; no need to try
        raise _fail(name, ln.number, f"a {len(digits)}-digit frame count, more than the "
                    f"limit of {max_frames}")
    frames = int(digits)
    if frames > max_frames:
        raise _fail(name, ln.number, f"{frames} frames, more than the limit of {max_frames}")
    ln = next_line()
    m = re.fullmatch(r"Frame Time:\s*(\S+)", " ".join(ln.words))
    if not m:
        raise _fail(name, ln.number, "expected 'Frame Time: seconds'")
    try:
        frame_time = float(m.group(1))
    except ValueError:
        raise _fail(name, ln.number, "Frame Time is not a number") from None
    if not (np.isfinite(frame_time) and 1.0 / MAX_FPS <= frame_time <= 1.0 / MIN_FPS):
        raise _fail(name, ln.number, f"Frame Time must be from {1.0 / MAX_FPS:g} to "
                    f"{1.0 / MIN_FPS:g} seconds (one fps range: {MIN_FPS:g} to {MAX_FPS:g})")
    width = sum(len(c) for c in channels)
    data_start = i
    rows = [k for k in range(data_start, n) if lines[k].strip()]
    if len(rows) < frames:
        raise _fail(name, n, f"the file ends after {len(rows)} of the {frames} frames that "
                    "'Frames:' announces", "the file may be truncated")
    if len(rows) > frames:
        raise _fail(name, rows[frames] + 1, f"more frame lines than the {frames} that "
                    "'Frames:' announces")
    for k in rows:
        c = len(lines[k].split())
        if c != width:
            raise _fail(name, k + 1, f"frame line has {c} numbers, expected {width} "
                        "(one per channel)")
    try:
        data = np.array(" ".join(lines[k] for k in rows).split(), dtype=np.float64)
    except ValueError:
        for k in rows:
            for word in lines[k].split():
                try:
                    float(word)
                except ValueError:
                    raise _fail(name, k + 1, f"'{word}' is not a number") from None
        raise
    data = data.reshape(frames, width)
    if not np.all(np.isfinite(data)):
        bad_row = int(np.argwhere(~np.isfinite(data))[0, 0])
        raise _fail(name, rows[bad_row] + 1, "frame line holds a value that is not finite")
    _check_positions(name, data, channels, rows)
    if (len(names) > 1 or any(e is not None for e in ends)) and \
            not any(any(v) for v in offsets[1:]) and not any(any(e) for e in ends if e):
        raise _fail(name, root_line, "the skeleton has no size: every OFFSET below the root "
                    "is 0", "a BVH skeleton's bones are its joints' OFFSETs")
    skel = Skeleton(tuple(names), np.array(parents, np.int64), np.array(offsets, np.float64),
                    tuple(channels), tuple(ends))
    return _to_motion(skel, data, 1.0 / frame_time)


def _check_positions(name: str, data: Floats, channels: list[tuple[str, ...]],
                     rows: list[int]) -> None:
    """Position channels within :data:`MAX_BVH_COORD` (``data (F, C)``, ``rows``
    the frames' line indices): beyond it the forward kinematics overflows."""
    cols = [k for k, c in enumerate(c for chans in channels for c in chans)
            if c in POS_CHANNELS]
    if not cols or not len(data):
        return
    big = np.abs(data[:, cols]) > MAX_BVH_COORD
    if big.any():
        row, col = (int(v) for v in np.argwhere(big)[0])
        raise _fail(name, rows[row] + 1, f"a position channel is {data[row, cols[col]]:g}, "
                    f"beyond the limit of {MAX_BVH_COORD:g}")


def _last_joint(stack: list[int]) -> int:
    for k in reversed(stack):
        if k >= 0:
            return k
    raise AssertionError("End Site without a joint")


def _to_motion(skel: Skeleton, data: Floats, fps: float) -> Motion:
    f, jn = data.shape[0], skel.size
    trans = np.broadcast_to(skel.offsets, (f, jn, 3)).copy()
    rot = np.zeros((f, jn, 4))
    rot[..., 0] = 1.0
    col = 0
    for j, chans in enumerate(skel.channels):
        block = data[:, col:col + len(chans)]
        col += len(chans)
        for k, c in enumerate(chans):
            if c in POS_CHANNELS:
                trans[:, j, POS_CHANNELS.index(c)] = block[:, k]
        order = skel.euler_order(j)
        if order:
            idx = [k for k, c in enumerate(chans) if c in ROT_CHANNELS]
            rot[:, j] = euler_to_quat(block[:, idx], order) if f else rot[:, j]
    return Motion(skel, fps, trans, rot)


def read_bvh(path: str, max_frames: int = MAX_FRAMES) -> Motion:
    from ..fileio import read_source
    src = read_source(path, cap=MAX_BVH_BYTES, what="BVH file")
    return parse_bvh(src.text, src.name, max_frames)


# writer ----------------------------------------------------------------------

def _fmt_rows(values: Floats) -> list[str]:
    v = np.round(values, 6) + 0.0        # +0.0 turns -0.0 into 0.0
    return [" ".join(f"{x:.6f}" for x in row) for row in v]


def dumps_bvh(motion: Motion) -> str:
    skel = motion.skeleton
    out = ["HIERARCHY"]
    children: dict[int, list[int]] = {}
    for j, p in enumerate(skel.parents):
        children.setdefault(int(p), []).append(j)

    def fmt3(v: tuple[float, ...] | Floats) -> str:
        return " ".join(f"{x:.6f}" for x in np.round(np.asarray(v, np.float64), 6) + 0.0)

    # iterative, so that deep skeletons do not exhaust Python's recursion limit
    todo: list[tuple[int, int, bool]] = [(r, 0, False) for r in reversed(children.get(-1, []))]
    while todo:
        j, depth, closing = todo.pop()
        pad = "\t" * depth
        if closing:
            end = skel.end_sites[j]
            if end is not None:
                out.append(f"{pad}\tEnd Site")
                out.append(f"{pad}\t{{")
                out.append(f"{pad}\t\tOFFSET {fmt3(end)}")
                out.append(f"{pad}\t}}")
            out.append(f"{pad}}}")
            continue
        kind = "ROOT" if skel.parents[j] < 0 else "JOINT"
        out.append(f"{pad}{kind} {skel.names[j]}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET {fmt3(skel.offsets[j])}")
        chans = skel.channels[j]
        out.append(f"{pad}\tCHANNELS {len(chans)}" + "".join(f" {c}" for c in chans))
        todo.append((j, depth, True))
        for child in reversed(children.get(j, [])):
            todo.append((child, depth + 1, False))
    out.append("MOTION")
    out.append(f"Frames: {motion.frames}")
    out.append(f"Frame Time: {_frame_time(motion.fps)}")
    cols = []
    for j, chans in enumerate(skel.channels):
        order = skel.euler_order(j)
        euler = _euler(motion.rot[:, j], order) if order else None
        k = 0
        for c in chans:
            if c in POS_CHANNELS:
                cols.append(motion.trans[:, j, POS_CHANNELS.index(c)])
            else:
                assert euler is not None
                cols.append(euler[:, k])
                k += 1
    data = np.stack(cols, axis=1) if cols else np.zeros((motion.frames, 0))
    out.extend(_fmt_rows(data))
    return "\n".join(out) + "\n"


def _frame_time(fps: float) -> str:
    """Frame time in seconds, enough digits to give the same fps back."""
    return f"{1.0 / fps:.10g}"


def _euler(q: Quats, order: str) -> Floats:
    """Degrees per channel of ``order``; joints with fewer than three rotation
    channels get the three-axis angles of their axes (exact when the motion
    has no rotation about the missing axes, as a motion read from them has)."""
    import warnings

    if len(q) == 0:
        return np.zeros((0, len(order)))
    full = order + "".join(a for a in "XYZ" if a not in order)
    with warnings.catch_warnings():
        # at gimbal lock scipy warns but still returns a correct decomposition
        warnings.simplefilter("ignore", UserWarning)
        return quat_to_euler(q, full[:3])[:, :len(order)]


def write_bvh(path: str, motion: Motion) -> None:
    from ..fileio import write_text
    write_text(path, dumps_bvh(motion))
