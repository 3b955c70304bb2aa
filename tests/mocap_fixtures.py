"""Temporary clip databases built from the shared CMU clips by editing BVH text.

Nothing here uses padlc: a BVH file is read as text (:func:`parse`), its OFFSET lines and
MOTION columns are changed with numpy/scipy, and it is written back (:func:`dumps`, six
decimals).  Every builder takes a destination folder (give it one under pytest's ``tmp_path``;
the shared data is only read) and returns the database folder, laid out by action
(``walk/``, ``run/``, ...).  The clips are read from ``CMU`` (``/work/shared/mocap/cmu``) in place.

Conventions: Euler angles are intrinsic in channel order (as BVH readers and tests/indep.py
read them); a builder that rotates writes the angles back in the joint's own channel order.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

CMU = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "cmu"


@dataclass
class Bvh:
    """A BVH file as lines and numbers.  ``joints`` in file order; per joint its ``parent``
    index (-1: root), ``channels`` and first MOTION column ``column``; ``offset_lines``: for each
    OFFSET line, (line index, joint index, is an End Site)."""

    lines: list[str]                       # HIERARCHY ... up to the line before MOTION
    joints: list[str]
    parents: list[int]
    channels: list[list[str]]
    column: list[int]
    offset_lines: list[tuple[int, int, bool]]
    frame_time: float
    motion: np.ndarray                     # (F, C)
    indent: dict[int, str] = field(default_factory=dict)

    def offset(self, i: int) -> np.ndarray:
        return np.array(self.lines[i].split()[1:4], dtype=float)

    def set_offset(self, i: int, v: np.ndarray) -> None:
        lead = self.lines[i][: len(self.lines[i]) - len(self.lines[i].lstrip())]
        self.lines[i] = lead + "OFFSET " + " ".join(f"{x:.6f}" for x in v)

    def cols(self, j: int, kind: str) -> tuple[list[int], str]:
        """MOTION columns of joint ``j``'s 'position' or 'rotation' channels, and their axes."""
        out, axes = [], ""
        for k, c in enumerate(self.channels[j]):
            if c[1:].lower() == kind:
                out.append(self.column[j] + k)
                axes += c[0].upper()
        return out, axes

    def descendants(self, j: int) -> list[int]:
        out: list[int] = []
        for k, p in enumerate(self.parents):
            if p == j or p in out:
                out.append(k)
        return out


def parse(text: str) -> Bvh:
    lines = text.replace("\r", "").split("\n")
    at = next(i for i, ln in enumerate(lines) if ln.strip() == "MOTION")
    joints: list[str] = []
    parents: list[int] = []
    channels: list[list[str]] = []
    column: list[int] = []
    offsets: list[tuple[int, int, bool]] = []
    stack: list[tuple[int, bool]] = []       # (joint, is an End Site) per open brace
    pending: tuple[int, bool] | None = None
    col = 0
    for i, ln in enumerate(lines[:at]):
        tok = ln.split()
        if not tok:
            continue
        if tok[0] in ("ROOT", "JOINT"):
            parent = next((j for j, end in reversed(stack) if not end), -1)
            joints.append(tok[1])
            parents.append(parent)
            channels.append([])
            column.append(col)
            pending = (len(joints) - 1, False)
        elif tok[0] == "End":
            pending = (stack[-1][0], True)
        elif tok[0] == "{":
            assert pending is not None
            stack.append(pending)
            pending = None
        elif tok[0] == "}":
            stack.pop()
        elif tok[0] == "OFFSET":
            offsets.append((i, stack[-1][0], stack[-1][1]))
        elif tok[0] == "CHANNELS":
            channels[stack[-1][0]] = tok[2:]
            col += int(tok[1])
    frames = int(lines[at + 1].split(":", 1)[1])
    frame_time = float(lines[at + 2].split(":", 1)[1])
    rows = [r for r in lines[at + 3:] if r.strip()][:frames]
    motion = np.array(" ".join(rows).split(), dtype=float).reshape(frames, col)
    return Bvh(lines[:at], joints, parents, channels, column, offsets, frame_time, motion)


def dumps(b: Bvh) -> str:
    rows = "\n".join(" ".join(f"{x:.6f}" for x in row) for row in b.motion)
    return ("\n".join(b.lines) + f"\nMOTION\nFrames: {len(b.motion)}\n"
            f"Frame Time: {b.frame_time:.8f}\n" + rows + "\n")


def read(path: Path) -> Bvh:
    return parse(path.read_text(encoding="utf-8"))


def _euler(r: Rotation, axes: str) -> np.ndarray:
    with warnings.catch_warnings():                  # gimbal lock is exact enough here
        warnings.simplefilter("ignore", UserWarning)
        return r.as_euler(axes, degrees=True)


def _joint(b: Bvh, name: str) -> int:
    return b.joints.index(name)


# transformations (in place) ------------------------------------------------------------------

def scale(b: Bvh, k: float) -> Bvh:
    """Every OFFSET (End Sites too) and every position channel times ``k``: the same motion by
    a performer ``k`` times as tall."""
    for i, _, _ in b.offset_lines:
        b.set_offset(i, b.offset(i) * k)
    for j in range(len(b.joints)):
        cols, _ = b.cols(j, "position")
        b.motion[:, cols] *= k
    return b


def set_root_offset(b: Bvh, offset: tuple[float, float, float]) -> Bvh:
    i = next(i for i, j, end in b.offset_lines if j == 0 and not end)
    b.set_offset(i, np.asarray(offset, dtype=float))
    return b


def rotate_take(b: Bvh, rot: Rotation) -> Bvh:
    """The whole take turned by ``rot`` about the origin: the root's OFFSET and position
    channels rotated, ``rot`` composed before its rotation channels (written back in its own
    channel order).  The root needs all three position channels."""
    pos, paxes = b.cols(0, "position")
    rcols, raxes = b.cols(0, "rotation")
    if paxes != "XYZ" or len(raxes) != 3:
        raise ValueError("rotate_take needs Xposition Yposition Zposition and 3 rotations")
    i = next(i for i, j, end in b.offset_lines if j == 0 and not end)
    b.set_offset(i, rot.apply(b.offset(i)))
    b.motion[:, pos] = rot.apply(b.motion[:, pos])
    old = Rotation.from_euler(raxes, b.motion[:, rcols], degrees=True)
    b.motion[:, rcols] = _euler(rot * old, raxes)
    return b


def rotate_rest(b: Bvh, name: str, q: Rotation) -> Bvh:
    """Change the rest pose, not the motion: the subtree below joint ``name`` turns by ``q``
    about it in the rest pose (every OFFSET below it rotated by ``q``), while its local
    rotation becomes L q^-1 and every descendant's q L q^-1, so every frame's world positions
    stay the same (up to the six written decimals)."""
    p = _joint(b, name)
    below = b.descendants(p)
    for i, j, end in b.offset_lines:
        if j in below or (end and j == p):
            b.set_offset(i, q.apply(b.offset(i)))
    qi = q.inv()
    for j in [p, *below]:
        cols, axes = b.cols(j, "rotation")
        if j != p:
            pcols, paxes = b.cols(j, "position")
            if pcols:
                if paxes != "XYZ":
                    raise ValueError(f"{b.joints[j]}: position channels other than XYZ")
                b.motion[:, pcols] = q.apply(b.motion[:, pcols])
        if not cols:
            if j == p:
                raise ValueError(f"{name} has no rotation channels")
            continue
        if len(axes) != 3:
            raise ValueError(f"{b.joints[j]}: {len(axes)} rotation channels")
        local = Rotation.from_euler(axes, b.motion[:, cols], degrees=True)
        b.motion[:, cols] = _euler(local * qi if j == p else q * local * qi, axes)
    return b


def insert_root(b: Bvh, name: str = "Root", channels: int = 0,
                offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
                rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Bvh:
    """A static joint ``name`` above the old root, which keeps its channels and becomes a
    JOINT.  ``channels``: 0 (``CHANNELS 0``), 3 (``Zrotation Xrotation Yrotation``, holding the
    constant ``rotation`` = (x, y, z) degrees, so R = Rz Rx Ry intrinsic) or 6 (``X/Y/Zposition``
    then the same rotations).
    ``offset`` is its translation: its OFFSET with 0 or 3 channels; with 6 the OFFSET is
    0 0 0 and the position channels hold ``offset`` (the same place whether a reader adds the
    OFFSET of a joint with position channels or replaces it).  World positions become
    R(rotation) p + offset."""
    if channels not in (0, 3, 6):
        raise ValueError("channels must be 0, 3 or 6")
    if channels == 0 and any(rotation):
        raise ValueError("a rotation needs rotation channels")
    names = {6: "Xposition Yposition Zposition Zrotation Xrotation Yrotation",
             3: "Zrotation Xrotation Yrotation", 0: ""}[channels]
    head = 1 + next(i for i, ln in enumerate(b.lines) if ln.strip() == "HIERARCHY")
    body = ["\t" + ("JOINT" + ln.lstrip()[4:] if ln.lstrip().startswith("ROOT") else ln)
            for ln in b.lines[head:] if ln.strip()]
    off = (0.0, 0.0, 0.0) if channels == 6 else offset
    top = [f"ROOT {name}", "{", "\tOFFSET " + " ".join(f"{x:.6f}" for x in off),
           f"\tCHANNELS {channels} {names}".rstrip()]
    new = parse("\n".join(b.lines[:head] + top + body + ["}", "MOTION", "Frames: 1",
                                                          "Frame Time: 1",
                                                          " ".join(["0"] * (
                                                              channels + b.motion.shape[1]))]))
    values = list(offset) * (channels == 6) + [rotation[2], rotation[0], rotation[1]] * (
        channels > 0)
    const = np.broadcast_to(np.array(values, dtype=float), (len(b.motion), channels))
    new.motion = np.concatenate([const, b.motion], axis=1)
    new.frame_time = b.frame_time
    return new


def cut(b: Bvh, start: int, stop: int) -> Bvh:
    b.motion = b.motion[start:stop].copy()
    return b


# databases ----------------------------------------------------------------------------------

def sources(actions: tuple[str, ...] = ("walk", "run"), per_action: int = 2,
            root: Path = CMU) -> list[tuple[str, Path]]:
    """(action, file) of the first ``per_action`` clips (sorted by name) of each action."""
    out = []
    for a in actions:
        files = sorted((root / a).glob("*.bvh"))[:per_action]
        if not files:
            raise FileNotFoundError(f"no clips in {root / a}")
        out += [(a, f) for f in files]
    return out


def _write(dest: Path, action: str, name: str, b: Bvh) -> None:
    (dest / action).mkdir(parents=True, exist_ok=True)
    (dest / action / name).write_text(dumps(b), encoding="utf-8")


def performers_db(dest: Path, factors: tuple[float, ...] = (0.85, 1.0, 1.15),
                  actions: tuple[str, ...] = ("walk", "run"), per_action: int = 2) -> Path:
    """(a) Several performers: each source clip once per factor, every OFFSET and position
    channel scaled by it, as ``<action>/<stem>_p<factor*100>.bvh``."""
    for a, f in sources(actions, per_action):
        for k in factors:
            _write(dest, a, f"{f.stem}_p{round(k * 100):03d}.bvh", scale(read(f), k))
    return dest


def root_offset_db(dest: Path, offsets: tuple[tuple[float, float, float], ...] = (
        (0.0, 0.0, 0.0), (3.0, 0.0, -2.0), (0.0, 85.0, 0.0)),
        actions: tuple[str, ...] = ("walk", "run"), per_action: int = 2) -> Path:
    """(b) Each source clip once per root OFFSET (nothing else changed), ``<stem>_o<k>.bvh``.
    The root has position channels, so whether the OFFSET moves the body depends on the reader
    (bvhio and tests/indep.py: the channels replace it; others add it)."""
    for a, f in sources(actions, per_action):
        for k, off in enumerate(offsets):
            _write(dest, a, f"{f.stem}_o{k}.bvh", set_root_offset(read(f), off))
    return dest


def static_root_db(dest: Path, channels: int = 0,
                   offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   rotation: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   actions: tuple[str, ...] = ("walk", "run"), per_action: int = 2,
                   name: str = "Root") -> Path:
    """(c) A static joint ``name`` above the moving ``hip`` (see :func:`insert_root`)."""
    for a, f in sources(actions, per_action):
        _write(dest, a, f.name, insert_root(read(f), name, channels, offset, rotation))
    return dest


Z_UP = Rotation.from_euler("x", 90, degrees=True)        # +Y becomes +Z


def z_up_db(dest: Path, actions: tuple[str, ...] = ("walk", "run"),
            per_action: int = 2) -> Path:
    """(d) Z-up copies: the whole take turned +90 degrees about X (:func:`rotate_take`)."""
    for a, f in sources(actions, per_action):
        _write(dest, a, f.name, rotate_take(read(f), Z_UP))
    return dest


ARMS_UP = (("rShldr", Rotation.from_euler("z", -90, degrees=True)),     # -X arm to +Y
           ("lShldr", Rotation.from_euler("z", 90, degrees=True)))      # +X arm to +Y


def rest_pose_db(dest: Path, turns: tuple[tuple[str, Rotation], ...] = ARMS_UP,
                 actions: tuple[str, ...] = ("walk", "run"), per_action: int = 2) -> Path:
    """(e) A rest pose that is not the standing T-pose, the motion unchanged: by default both
    arms point straight up in the rest pose (rest extent about 1.25 x standing height), the
    shoulder and arm rotations compensating (:func:`rotate_rest`)."""
    for a, f in sources(actions, per_action):
        b = read(f)
        for joint, q in turns:
            rotate_rest(b, joint, q)
        _write(dest, a, f.name, b)
    return dest


def one_per_action_db(dest: Path, actions: tuple[str, ...] | None = None) -> Path:
    """(f) A small database: the first clip of every action folder (byte copies)."""
    acts = actions or tuple(sorted(p.name for p in CMU.iterdir() if p.is_dir()))
    for a, f in sources(acts, 1):
        (dest / a).mkdir(parents=True, exist_ok=True)
        (dest / a / f.name).write_bytes(f.read_bytes())
    return dest


def short_walk_db(dest: Path, frames: int = 8, start: int = 20,
                  others: tuple[str, ...] = ("run", "jump"), per_action: int = 2) -> Path:
    """(g) ``walk/`` holds one clip of ``frames`` frames (cut from frame ``start`` of the first
    walk), the other actions good clips (byte copies)."""
    (a, f), = sources(("walk",), 1)
    _write(dest, a, f"{f.stem}_short.bvh", cut(read(f), start, start + frames))
    for a, f in sources(others, per_action):
        (dest / a).mkdir(parents=True, exist_ok=True)
        (dest / a / f.name).write_bytes(f.read_bytes())
    return dest
