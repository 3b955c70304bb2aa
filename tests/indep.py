"""An independent measure of BVH motion, for tests: it shares no code with padlc's motion code.

The skeleton (joint names, parents, OFFSETs, CHANNELS, End Sites) comes from bvhio
(``bvhio.readAsBvh``), the channel numbers from a plain numpy parse of the MOTION section,
and the forward kinematics (FK) are our own: intrinsic Euler angles in channel order
(``scipy.spatial.transform.Rotation.from_euler`` with upper-case axes), a joint with position
channels takes them *in place of* the matching OFFSET components (bvhio's convention; the other
readers' "add the OFFSET" differs only for a root with a non-zero OFFSET).  For the PCAL side only
``padlc.read_plan`` and the PCAL document (``padlc.pcal``) are used: the per-frame planned
position is computed here from the document's paths.

Shapes: F frames, J joints (depth-first in file order), E End Sites.  ``height`` arguments are
the character's standing height in the file's units (see :func:`standing_height`); measures
that say "as fractions of height" divide by it.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

AXES = "xyz"
HIP = re.compile(r"(?i)^(.*[:|])?(hips?|pelvis)$")
FOOT = re.compile(r"(?i)(foot|toe|ankle)")
HEAD = re.compile(r"(?i)head")


@dataclass(eq=False)
class Take:
    """One BVH take.  ``positions`` (F, J, 3) and ``rotations`` (F, J, 3, 3) are world space;
    ``end_positions`` (F, E, 3) are the End Sites, ``end_parents`` (E,) their joints."""

    path: str
    names: list[str]
    parents: np.ndarray            # (J,) int, -1 for the root
    fps: float
    offsets: np.ndarray            # (J, 3) OFFSETs
    channels: list[list[str]]      # per joint, in file order
    motion: np.ndarray             # (F, C) the MOTION numbers
    positions: np.ndarray          # (F, J, 3)
    rotations: np.ndarray          # (F, J, 3, 3)
    end_parents: np.ndarray        # (E,)
    end_offsets: np.ndarray        # (E, 3)
    end_positions: np.ndarray      # (F, E, 3)
    cache: dict[str, object] = field(default_factory=dict, repr=False)

    @property
    def frames(self) -> int:
        return self.positions.shape[0]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def cut(self, start: int, stop: int | None = None) -> Take:
        """Frames ``start:stop`` as a new take (e.g. ``cut(5)`` drops CMU's T-pose lead-in)."""
        sl = slice(start, stop)
        return replace(self, motion=self.motion[sl], positions=self.positions[sl],
                       rotations=self.rotations[sl], end_positions=self.end_positions[sl],
                       cache={})

    def points(self) -> np.ndarray:
        """(F, J + E, 3): joints then End Sites."""
        return np.concatenate([self.positions, self.end_positions], axis=1)


# reading ----------------------------------------------------------------------------------

def import_bvhio():  # noqa: ANN201
    """bvhio, without glm's PendingDeprecationWarning (``filterwarnings = error`` in tests)."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        import bvhio
    return bvhio


def _motion_numbers(path: str) -> tuple[float, np.ndarray]:
    text = Path(path).read_text(encoding="utf-8", errors="replace")
    lines = text.replace("\r", "").split("\n")
    at = next(i for i, ln in enumerate(lines) if ln.strip() == "MOTION")
    frames = int(lines[at + 1].split(":", 1)[1])
    frame_time = float(lines[at + 2].split(":", 1)[1])
    rows = [ln for ln in lines[at + 3:] if ln.strip()]
    values = np.array(" ".join(rows).split(), dtype=float)
    if frames <= 0 or len(rows) != frames or values.size % frames:
        raise ValueError(f"{path}: Frames: {frames}, but {len(rows)} motion lines")
    return frame_time, values.reshape(frames, -1)


def fk(parents: np.ndarray, trans: np.ndarray, rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World (positions (F, J, 3), rotations (F, J, 3, 3)) from local translations (F, J, 3)
    and rotations (F, J, 3, 3); parents (J,) come before their children."""
    pos = np.empty_like(trans)
    wrot = np.empty_like(rot)
    for j, p in enumerate(parents):
        if p < 0:
            pos[:, j], wrot[:, j] = trans[:, j], rot[:, j]
        else:
            pos[:, j] = pos[:, p] + np.einsum("fab,fb->fa", wrot[:, p], trans[:, j])
            wrot[:, j] = wrot[:, p] @ rot[:, j]
    return pos, wrot


def local_transforms(offsets: np.ndarray, channels: list[list[str]], motion: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Local translations (F, J, 3) and rotations (F, J, 3, 3) from the MOTION numbers."""
    f, j = motion.shape[0], len(channels)
    trans = np.broadcast_to(offsets, (f, j, 3)).copy()
    rot = np.broadcast_to(np.eye(3), (f, j, 3, 3)).copy()
    col = 0
    for k, chans in enumerate(channels):
        order, angles = "", []
        for c in chans:
            axis = AXES.index(c[0].lower())
            if c[1:].lower() == "position":
                trans[:, k, axis] = motion[:, col]
            elif c[1:].lower() == "rotation":
                order += c[0].upper()
                angles.append(motion[:, col])
            col += 1
        if order:
            rot[:, k] = Rotation.from_euler(order, np.stack(angles, axis=1),
                                            degrees=True).as_matrix()
    return trans, rot


def load(path: str | Path) -> Take:
    """Read a BVH file: skeleton from ``bvhio.readAsBvh``, channels parsed here, our own FK.
    The frame count is checked before bvhio sees the file (bvhio hangs on a short file)."""
    bvhio = import_bvhio()
    path = str(path)
    frame_time, motion = _motion_numbers(path)
    bvh = bvhio.readAsBvh(path, loadKeyFrames=False)
    names, parents, offsets, channels, ends, end_par = [], [], [], [], [], []
    stack = [(bvh.Root, -1)]
    while stack:                               # depth-first, file order
        joint, parent = stack.pop()
        k = len(names)
        names.append(joint.Name)
        parents.append(parent)
        offsets.append(list(joint.Offset))
        channels.append(list(joint.Channels))
        if not joint.Children:
            ends.append(list(joint.EndSite))
            end_par.append(k)
        stack.extend((c, k) for c in reversed(joint.Children))
    if sum(len(c) for c in channels) != motion.shape[1]:
        raise ValueError(f"{path}: {motion.shape[1]} numbers per frame, not one per channel")
    par = np.array(parents, dtype=int)
    off = np.array(offsets, dtype=float)
    trans, rot = local_transforms(off, channels, motion)
    pos, wrot = fk(par, trans, rot)
    e_par, e_off = np.array(end_par, dtype=int), np.array(ends, dtype=float).reshape(-1, 3)
    return Take(path, names, par, 1.0 / frame_time, off, channels, motion, pos, wrot,
                e_par, e_off, _ends(pos, wrot, e_par, e_off))


def _ends(pos: np.ndarray, wrot: np.ndarray, par: np.ndarray, off: np.ndarray) -> np.ndarray:
    return pos[:, par] + np.einsum("feab,eb->fea", wrot[:, par], off)


def rest_points(take: Take) -> np.ndarray:
    """(J + E, 3): the rest pose (every channel 0, root at its OFFSET), joints then End Sites."""
    zero = np.zeros((1, take.motion.shape[1]))
    trans, rot = local_transforms(take.offsets, take.channels, zero)
    trans[0, 0] = take.offsets[0]
    pos, wrot = fk(take.parents, trans, rot)
    return np.concatenate([pos[0], _ends(pos, wrot, take.end_parents, take.end_offsets)[0]])


# body parts -------------------------------------------------------------------------------

def _with_ends(take: Take, joints: list[int], what: str) -> np.ndarray:
    if not joints:
        raise ValueError(f"{take.path}: no joint named {what}")
    return np.array(joints + [len(take.names) + e for e, j in enumerate(take.end_parents)
                              if j in joints])


def foot_points(take: Take) -> np.ndarray:
    """Indices into :meth:`Take.points` of the feet: joints named foot/toe/ankle (any case) and
    the End Sites of those joints (the toe tips)."""
    return _with_ends(take, [j for j, n in enumerate(take.names) if FOOT.search(n)],
                      "foot/toe/ankle")


def head_points(take: Take) -> np.ndarray:
    """Indices into :meth:`Take.points` of the head: the first joint named head and everything
    below it (eyes, HeadTop_End, ...) with their End Sites."""
    below: list[int] = []
    for j, (n, p) in enumerate(zip(take.names, take.parents, strict=True)):
        if (not below and HEAD.search(n)) or (below and p in below):
            below.append(j)
    return _with_ends(take, below, "head")


def side(name: str) -> str | None:
    """'l', 'r' or None from a joint name (Left..., lFoot, foot_l, ...)."""
    low = name.lower()
    for s, word in (("l", "left"), ("r", "right")):
        if low.startswith(word) or low.endswith((f"_{s}", f".{s}")) \
                or re.match(rf"^{s}[A-Z_]", low[:1] + name[1:]):
            return s
    return None


def root_joint(take: Take) -> int:
    """The hips: the joint named hip/hips/pelvis, else the topmost joint that moves."""
    for j, n in enumerate(take.names):
        if HIP.match(n):
            return j
    spread = np.ptp(take.positions, axis=0).max(axis=1)
    moving = np.flatnonzero(spread > 1e-6)
    return int(moving[0]) if moving.size else 0


# posture ----------------------------------------------------------------------------------

def _body(take: Take) -> np.ndarray:
    """(F, 3): mean of the feet -> mean of the head points."""
    pts = take.points()
    return pts[:, head_points(take)].mean(axis=1) - pts[:, foot_points(take)].mean(axis=1)


def up_axis(take: Take) -> str:
    """'x', 'y' or 'z' (with '-' if negative): the world axis that the median over frames of the
    feet -> head vector (:func:`_body`) points along."""
    if "up" not in take.cache:
        med = np.median(_body(take), axis=0)
        a = int(np.argmax(np.abs(med)))
        take.cache["up"] = ("-" if med[a] < 0 else "") + AXES[a]
    return str(take.cache["up"])


def _up(take: Take) -> tuple[int, float]:
    return AXES.index(up_axis(take)[-1]), (-1.0 if up_axis(take)[0] == "-" else 1.0)


def heights(take: Take, points: np.ndarray | None = None) -> np.ndarray:
    """Signed height along the up axis of ``points`` (..., 3), default all points (F, J + E)."""
    a, s = _up(take)
    p = take.points() if points is None else points
    return s * p[..., a]


def horizontal(take: Take, points: np.ndarray) -> np.ndarray:
    """(..., 2): the two world axes that are not the up axis."""
    a, _ = _up(take)
    return points[..., [i for i in range(3) if i != a]]


def upright(take: Take, degrees: float = 20.0) -> np.ndarray:
    """(F,) bool: frames whose feet -> head-top vector is within ``degrees`` of up."""
    v = _body(take)
    a, s = _up(take)
    cos = s * v[:, a] / np.maximum(np.linalg.norm(v, axis=1), 1e-12)
    return cos >= math.cos(math.radians(degrees))


def standing_height(take: Take) -> float:
    """Median over upright frames (:func:`upright`; all frames if none are) of the head top
    (highest head point) minus the lowest foot point, along up."""
    h, up = heights(take), upright(take)
    hs = h[:, head_points(take)].max(axis=1) - h[:, foot_points(take)].min(axis=1)
    return float(np.median(hs[up] if up.any() else hs))


def rest_extent(take: Take) -> float:
    """Extent of the rest pose (:func:`rest_points`) along the take's up axis."""
    return float(np.ptp(heights(take, rest_points(take))))


# feet -------------------------------------------------------------------------------------

def contacts(take: Take, height: float, speed: float = 0.3, near: float = 0.03) -> np.ndarray:
    """(F, P) bool for the P :func:`foot_points`: the point moves slower than ``speed`` heights/s
    (central differences) and lies within ``near`` heights of the frame's lowest foot point."""
    p = take.points()[:, foot_points(take)]
    v = np.linalg.norm(np.gradient(p, axis=0), axis=2) * take.fps / height
    h = heights(take, p)
    return (v < speed) & (h - h.min(axis=1, keepdims=True) < near * height)


def floor_height(take: Take, height: float | None = None) -> dict[str, float]:
    """Planted-foot heights and floor penetration, as fractions of ``height``.

    ``planted_median``/``planted_p95``: the height along up of foot points in contact
    (:func:`contacts`); ``lowest_min``: the lowest foot point of all frames;
    ``below_1pct``: frames whose lowest foot point is below -1 % of height."""
    height = height or standing_height(take)
    h = heights(take, take.points()[:, foot_points(take)]) / height
    c = contacts(take, height)
    planted = h[c] if c.any() else h.min(axis=1)
    low = h.min(axis=1)
    return {"planted_median": float(np.median(planted)),
            "planted_p95": float(np.percentile(planted, 95)),
            "lowest_min": float(low.min()), "below_1pct": int((low < -0.01).sum()),
            "contact_fraction": float(c.mean())}


def resample(take: Take, points: np.ndarray, fps: float = 30.0, start: float = 0.0
             ) -> np.ndarray:
    """``points`` (F, ...) linearly resampled from the take's fps to ``fps``, the first
    sample ``start`` seconds into the take."""
    from scipy.interpolate import interp1d

    t = np.arange(points.shape[0]) / take.fps
    return interp1d(t, points, axis=0)(np.minimum(np.arange(start, t[-1] + 1e-9, 1.0 / fps),
                                                   t[-1]))


def skating_ratio(take: Take, height: float, floor: float = 0.0, contact: float = 0.05,
                  slide: float = 0.014) -> dict[str, float]:
    """The foot-skating ratio of trajectory-controlled motion synthesis.

    Resampled to 30 fps; per foot point (:func:`foot_points`: ankle/foot/toe joints and toe
    End Sites) and step k -> k+1 (1/30 s), *contact* = its height above ``floor`` is below
    ``contact`` x height at both frames; *skating* = a contact step whose horizontal displacement
    exceeds ``slide`` x height (no speed cap).  ``ratio`` = skating steps / contact steps;
    ``of_all`` = skating steps / all steps; ``contact_steps``, ``steps`` the counts."""
    p = resample(take, take.points()[:, foot_points(take)])
    h = heights(take, p) - floor
    low = (h[:-1] < contact * height) & (h[1:] < contact * height)
    d = np.linalg.norm(np.diff(horizontal(take, p), axis=0), axis=2)
    skate = low & (d > slide * height)
    n = int(low.sum())
    return {"ratio": float(skate.sum() / n) if n else 0.0, "of_all": float(skate.mean()),
            "contact_steps": n, "steps": int(low.size)}


def skating_steps_share(take: Take, height: float, floor: float | np.ndarray = 0.0,
                        contact: float = 0.05, slide: float = 0.014, band: float = 0.0,
                        frames: np.ndarray | None = None) -> float:
    """Issue 13's foot skating figure: the share of :func:`skating_steps` among the
    steps whose both ends fall on ``frames`` (an ``(F,)`` bool of the take's frames to
    count, say those that move: a render's waits would dilute the share; None: all)."""
    steps = skating_steps(take, height, floor, contact, slide, band)
    if frames is not None:
        keep = resample(take, np.asarray(frames, float)) > 0.5
        steps = steps[keep[:-1] & keep[1:]]
    return float(steps.mean()) if steps.size else 0.0


def skating_steps(take: Take, height: float, floor: float | np.ndarray = 0.0,
                  contact: float = 0.05, slide: float = 0.014, band: float = 0.0,
                  phase: float = 0.0) -> np.ndarray:
    """Issue 13's foot skating steps: the 1/30 s steps (resampled to 30 fps) in
    which some ankle, foot or toe *joint* (no End Sites) in contact at both ends slides
    horizontally more than ``slide`` x height.  In contact: its height above ``floor``
    below ``contact`` x height; with ``band`` > 0, a joint stays in contact until it rises
    above ``(contact + band)`` x height (hysteresis, as the issue asks of the report;
    written here as a plain per-joint loop).  ``floor``: one height, or ``(F,)`` per
    frame of the take (the PCAL's ground under the subject), or ``(F, K)`` under each of
    the :func:`foot_joints` (:class:`SceneGround`).  Returns ``(S - 1,)`` bool,
    S the 30 fps samples, the first ``phase`` seconds into the take: step k, from sample
    k to k + 1, skates."""
    joints = foot_joints(take)
    if not joints:
        raise ValueError(f"{take.path}: no joint named foot/toe/ankle")
    p = resample(take, take.positions[:, joints], start=phase)
    ground = np.asarray(floor, float)
    under = resample(take, ground, start=phase) if ground.ndim else ground
    h = heights(take, p) - (under[:, None] if under.ndim == 1 else under)
    on = h < contact * height
    if band > 0:
        for k in range(h.shape[1]):
            state = bool(on[0, k])
            for i in range(h.shape[0]):
                if h[i, k] < contact * height:
                    state = True
                elif h[i, k] > (contact + band) * height:
                    state = False
                on[i, k] = state
    low = on[:-1] & on[1:]
    d = np.linalg.norm(np.diff(horizontal(take, p), axis=0), axis=2)
    out: np.ndarray = (low & (d > slide * height)).any(axis=1)
    return out


def ankle_joints(take: Take) -> list[int]:
    """The foot joints but the toes, that :func:`planted_height` reads."""
    return [j for j, n in enumerate(take.names) if FOOT.search(n) and "toe" not in n.lower()]


def foot_joints(take: Take) -> list[int]:
    """The ankle, foot and toe *joints* (no End Sites) :func:`skating_steps` reads."""
    return [j for j, n in enumerate(take.names) if FOOT.search(n)]


def scene_triangles(path: str | Path) -> np.ndarray:
    """``(n, 3, 3)`` world triangles of a mesh scene file, +Y up (trimesh loads it, with
    its own node transforms)."""
    import trimesh

    s = trimesh.load(str(path), force="scene")
    out = []
    for node in s.graph.nodes_geometry:
        T, g = s.graph[node]
        geom = s.geometry[g]
        if hasattr(geom, "triangles") and len(geom.faces):
            out.append(trimesh.transform_points(geom.vertices, T)[geom.faces])
    return np.concatenate(out)


class SceneGround:
    """The ground under points, read from a scene file's own triangles (trimesh loads
    them, with its node transforms; +Y up): the highest upward-facing surface at or
    below each point (and at most ``reach`` above it: a foot a little into the ground
    still finds it), by a barycentric test over the triangles of a bucket grid.  No
    padlc code: padlc's planner grid samples the ground at cell centres."""

    def __init__(self, path: str | Path, bucket: float = 1.0) -> None:
        t = scene_triangles(path)
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        self.t = t[n[:, 1] > 0.5 * np.linalg.norm(n, axis=1)]
        self.b = float(bucket)
        lo = np.floor(self.t[:, :, [0, 2]].min(axis=1) / self.b).astype(int)
        hi = np.floor(self.t[:, :, [0, 2]].max(axis=1) / self.b).astype(int)
        self.buckets: dict[tuple[int, int], list[int]] = {}
        for i in range(len(self.t)):
            for bx in range(lo[i, 0], hi[i, 0] + 1):
                for bz in range(lo[i, 1], hi[i, 1] + 1):
                    self.buckets.setdefault((bx, bz), []).append(i)

    def under(self, points: np.ndarray, reach: float) -> np.ndarray:
        """``(...)`` the ground under ``points (..., 3)`` (nan: none)."""
        flat = np.asarray(points, float).reshape(-1, 3)
        out = np.full(len(flat), np.nan)
        keys = np.floor(flat[:, [0, 2]] / self.b).astype(int)
        order = np.lexsort((keys[:, 1], keys[:, 0]))
        cut = np.flatnonzero(np.any(np.diff(keys[order], axis=0) != 0, axis=1)) + 1
        for group in np.split(order, cut):           # the points of one bucket at a time
            idx = self.buckets.get((int(keys[group[0], 0]), int(keys[group[0], 1])))
            if not idx:
                continue
            a, b, c = (self.t[idx, k][None] for k in range(3))      # (1, n, 3)
            x, y, z = (flat[group, k][:, None] for k in range(3))   # (m, 1)
            det = (b[..., 2] - c[..., 2]) * (a[..., 0] - c[..., 0]) \
                + (c[..., 0] - b[..., 0]) * (a[..., 2] - c[..., 2])
            ok = np.abs(det) > 1e-12
            det = np.where(ok, det, 1.0)
            l1 = ((b[..., 2] - c[..., 2]) * (x - c[..., 0])
                  + (c[..., 0] - b[..., 0]) * (z - c[..., 2])) / det
            l2 = ((c[..., 2] - a[..., 2]) * (x - c[..., 0])
                  + (a[..., 0] - c[..., 0]) * (z - c[..., 2])) / det
            l3 = 1.0 - l1 - l2
            ys = l1 * a[..., 1] + l2 * b[..., 1] + l3 * c[..., 1]           # (m, n)
            hit = ok & (l1 >= -1e-9) & (l2 >= -1e-9) & (l3 >= -1e-9) & (ys <= y + reach)
            best = np.where(hit, ys, -np.inf).max(axis=1)
            out[group] = np.where(np.isfinite(best), best, np.nan)
        return out.reshape(np.shape(points)[:-1])


def planted_height(take: Take, height: float, floor: float | np.ndarray = 0.0,
                   still: float = 0.003) -> float:
    """The median height above ``floor`` (one height, ``(F,)`` per frame, or ``(F, A)``
    under each of :func:`ankle_joints`) of the ankle joints (foot joints but the toes) in the 1/30 s steps (resampled to 30 fps)
    in which they move less than ``still`` x height: where a planted foot stands, in
    heights.  A render's against its sources' says whether its feet stand where the
    capture's stood, or hover over the floor (a hovering foot skates no step)."""
    joints = ankle_joints(take)
    if not joints:
        raise ValueError(f"{take.path}: no ankle or foot joint")
    p = resample(take, take.positions[:, joints])
    ground = np.asarray(floor, float)
    under = resample(take, ground) if ground.ndim else ground
    h = heights(take, p) - (under[:, None] if under.ndim == 1 else under)
    d = np.linalg.norm(np.diff(horizontal(take, p), axis=0), axis=2)
    stand = h[1:][d < still * height]
    return float(np.median(stand)) / height if stand.size else float("nan")


def planted_swivel(take: Take, height: float, still: float = 0.001) -> dict[str, object]:
    """The most a planted foot turns about its ankle: per ankle joint (foot joints but
    the toes) with a child joint (its toe), over each run of frames in which the ankle
    moves less than ``still`` x height a frame across the floor, the range of the
    ankle-to-toe heading in degrees; the largest, with its joint and frames.  A foot
    that stands turns little; one held at its stand's heading while the body turned
    round swivels about its pinned ankle, its toe sweeping the floor."""
    worst: dict[str, object] = {"degrees": 0.0, "joint": None, "frames": None}
    up = _up(take)[0]
    across = [i for i in range(3) if i != up]
    for a, name in enumerate(take.names):
        if not FOOT.search(name) or "toe" in name.lower():
            continue
        kids = np.flatnonzero(take.parents == a)
        if not kids.size:
            continue
        v = take.positions[:, int(kids[0])] - take.positions[:, a]
        heading = np.degrees(np.unwrap(np.arctan2(v[:, across[0]], v[:, across[1]])))
        step = np.linalg.norm(np.diff(take.positions[:, a][:, across], axis=0), axis=1)
        calm = np.r_[False, step < still * height, False]
        edges = np.flatnonzero(np.diff(calm.astype(np.int8)))
        for s, e in zip(edges[::2], edges[1::2], strict=True):   # steps s..e-1: frames s..e
            turn = float(np.ptp(heading[s:e + 1]))
            if turn > float(worst["degrees"]):  # type: ignore[arg-type]
                worst = {"degrees": turn, "joint": name, "frames": (int(s), int(e))}
    return worst


def cadence(take: Take, height: float, on: float = 0.012, off: float = 0.03) -> float:
    """Foot strikes per second.  Per side (l/r by joint name; unnamed sides together) the side's
    foot height is its lowest foot point (:func:`foot_points`) along up, measured from its own
    running minimum over 1 s (so a sloping or drifting floor does not matter); a strike is where
    it drops below ``on`` x height after having been above ``off`` x height (hysteresis, so
    heel-toe roll and noise count once)."""
    from scipy.ndimage import minimum_filter1d

    pts = foot_points(take)
    names = take.names + [take.names[j] for j in take.end_parents]
    sides = np.array([side(names[i]) or "?" for i in pts])
    h = heights(take, take.points()[:, pts]) / height
    strikes = 0
    for s in sorted(set(sides)):
        low = h[:, sides == s].min(axis=1)
        low = low - minimum_filter1d(low, max(3, int(round(take.fps)) | 1), mode="nearest")
        down = bool(low[0] < on)
        for x in low[1:]:
            if not down and x < on:
                strikes, down = strikes + 1, True
            elif down and x > off:
                down = False
    return strikes / (take.frames / take.fps)


# smoothness -------------------------------------------------------------------------------

def frozen_frames(take: Take, tol: float = 1e-6) -> dict[str, int]:
    """Frames whose every joint position equals the previous frame's (within ``tol`` x the
    skeleton's extent): ``frozen`` (count), ``longest`` (the longest run of identical poses, in
    frames, 1 if none), ``runs`` (runs of 2 or more identical frames)."""
    ext = float(np.ptp(take.positions.reshape(-1, 3), axis=0).max()) or 1.0
    same = np.abs(np.diff(take.positions, axis=0)).max(axis=(1, 2)) <= tol * ext
    edges = np.diff(np.concatenate([[0], same.astype(int), [0]]))
    lengths = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    return {"frozen": int(same.sum()), "longest": int(lengths.max(initial=0)) + 1,
            "runs": int(lengths.size)}


def joint_pop(take: Take, height: float) -> dict[str, float]:
    """The largest per-frame joint jump relative to the hips: max over frames f and joints j of
    |(p[f+1, j] - p[f+1, hip]) - (p[f, j] - p[f, hip])| / height (``pop``), at ``frame`` f,
    joint ``joint``; also ``p99`` of the same per-frame maxima."""
    r = root_joint(take)
    rel = take.positions - take.positions[:, r:r + 1]
    d = np.linalg.norm(np.diff(rel, axis=0), axis=2) / height
    per = d.max(axis=1)
    f = int(np.argmax(per))
    return {"pop": float(per[f]), "frame": f, "joint": take.names[int(np.argmax(d[f]))],
            "p99": float(np.percentile(per, 99))}


def root_acceleration_p99(take: Take, height: float, fps: float = 30.0) -> float:
    """99th percentile over frames of the hips' acceleration, in heights/s^2: the positions
    resampled to ``fps`` (so that takes at different rates compare; at 120 fps the second
    difference is mostly marker noise), |second difference| x fps^2 / height."""
    p = resample(take, take.positions[:, root_joint(take)], fps)
    a = np.linalg.norm(np.diff(p, n=2, axis=0), axis=1) * fps ** 2 / height
    return float(np.percentile(a, 99)) if a.size else 0.0


# the plan ---------------------------------------------------------------------------------

def plan_positions(doc: object, subject: int | str, frames: np.ndarray) -> np.ndarray:
    """(N, 3) PCAL position of ``subject`` at (fractional) PCAL ``frames`` (N,).

    PCAL: at a path's start frame the subject is at its start, at its end frame at its end,
    at constant speed in between (a one-frame path: at its end); a run of one statement that
    the next run continues on the next frame reaches its end as that run starts.  Before the first path it is
    at the first start, after a path (until the next starts) at that path's end."""
    sid = doc.subject(subject).id
    paths = sorted((p for p in doc.paths if p.subject == sid), key=lambda p: p.start_frame)
    if not paths:
        raise ValueError(f"subject {subject} has no paths")
    f = np.asarray(frames, dtype=float)[:, None]
    out = np.tile(np.array(paths[0].start, dtype=float), (len(f), 1))
    for k, p in enumerate(paths):
        a, b = np.array(p.start, dtype=float), np.array(p.end, dtype=float)
        nxt = paths[k + 1] if k + 1 < len(paths) else None
        # a run of one statement that the next run continues on the next frame is
        # walked through: its end is reached as the next one starts
        through = (nxt is not None and nxt.start_frame == p.end_frame + 1
                   and tuple(nxt.start) == tuple(p.end) and nxt.action == p.action
                   and dict(nxt.params).get("statement") == dict(p.params).get("statement"))
        end = p.end_frame + 1 if through else p.end_frame
        w = np.clip((f - p.start_frame) / max(end - p.start_frame, 1), 0.0, 1.0)
        w = np.where(f >= end, 1.0, w)
        out = np.where(f >= p.start_frame, a + (b - a) * w, out)
    return out


def root_deviation(take: Take, plan: object, subject: int | str) -> dict[str, object]:
    """Horizontal distance, per BVH frame, of the hips (:func:`root_joint`) from the PCAL
    position of ``subject`` at the same time (BVH frame i is at i / take.fps s, PCAL frame
    k at k / doc.fps s).  ``plan``: a PCAL path, a ``padlc.read_plan`` result or a document.
    Compared in the ground plane: the BVH's two non-up axes, the PCAL's by its ``up`` option
    (default y); a Y-up BVH of a Z-up PCAL is taken as turned -90 degrees about X from it
    (PCAL (x, y) is BVH (x, -z)), a Z-up BVH of a Y-up PCAL +90 degrees (PCAL (x, z) is BVH
    (x, -y)).  Returns ``distances`` (F,), ``mean``, ``max``."""
    if isinstance(plan, (str, Path)):
        import padlc
        plan = padlc.read_plan(str(plan))
    doc = getattr(plan, "document", plan)
    pcal_up, bvh_up = str(dict(doc.options).get("up", "y")), up_axis(take)
    planned = plan_positions(doc, subject, np.arange(take.frames) / take.fps * doc.fps)
    if pcal_up == bvh_up:
        ground = horizontal(take, planned)
    elif (pcal_up, bvh_up) in (("z", "y"), ("y", "z")):
        ground = planned[:, [0, 1 if pcal_up == "z" else 2]] * [1, -1]
    else:
        raise ValueError(f"the BVH is {bvh_up} up, the PCAL {pcal_up} up")
    d = np.linalg.norm(horizontal(take, take.positions[:, root_joint(take)]) - ground, axis=1)
    return {"distances": d, "mean": float(d.mean()), "max": float(d.max())}


def closest_approach(doc: object, radius: dict[str, float]) -> dict[str, object]:
    """Every frame of every pair of subjects of a PCAL document (:func:`plan_positions`):
    the smallest ``distance - (r_a + r_b)`` in the ground plane (x, z), where and between
    whom.  ``radius``: each subject's body radius by name.  ``gap`` < 0 is an overlap."""
    frames = np.arange(doc.frame_count, dtype=float)
    names = [s.name for s in doc.subjects if any(p.subject == s.id for p in doc.paths)]
    pos = {n: plan_positions(doc, n, frames)[:, [0, 2]] for n in names}
    best: dict[str, object] = {"gap": math.inf, "pair": None, "frame": None, "overlaps": 0}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            d = np.hypot(*(pos[a] - pos[b]).T) - radius[a] - radius[b]
            k = int(np.argmin(d))
            best["overlaps"] = int(best["overlaps"]) + int(np.sum(d < -1e-6))
            if d[k] < best["gap"]:
                best.update(gap=float(d[k]), pair=(a, b), frame=k)
    return best
