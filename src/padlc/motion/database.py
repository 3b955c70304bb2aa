"""The BVH clip database (Hao & Lin §4): clips by action, on one skeleton, cached.

A database is a folder.  A clip's action is its sub-folder (``walk/02_01.bvh``
is a walk), unless an index file ``clips.toml`` lists the clips
(:mod:`padlc.motion.clipindex`: frame ranges, aliases, a ``[skeleton]`` table).

Clips may come from several performers and from other rigs.  Each is brought
to padlc's conventions (:mod:`padlc.motion.retarget`): +Y up (the up axis is
found from the motion, or forced), joint 0 the joint that carries the motion
(a static ``Root`` above the hips is dropped), joint roles found by name or
structure (:mod:`padlc.motion.roles`); clips of other performers (the same
hierarchy, other bone lengths) are retargeted onto the reference skeleton (the
first usable clip's, or the index's ``[skeleton] reference``).

Each clip is then normalised as the paper does: its root starts at the origin
facing +Z, and its floor -- a plane under the planted feet, lowered to a low
percentile of their heights, not the single lowest point, so a noisy capture
stands on the ground and a tilted one walks level (``retarget.Floor``) -- at y = 0.
The database's standing height is measured from the clips' upright frames (head
top above the floor), not from the rest pose.  A leading T-pose and its
blend-out (frames whose joint speed is far above the clip's own) are dropped.
Per-clip results are cached on disk keyed by the file content, the options and
the reference skeleton, so a second render does not parse BVH again.

Glossary: ``pos (F, J, 3)`` world joint positions of a normalised clip;
``facing (F,)`` radians about +Y of the body's forward direction.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np

from ..arrays import Bools, Floats, Ints, Points3, Positions, Quats
from ..cachecheck import BIG, LOAD_ERRORS, in_range, need, open_entry, read_npz
from ..cachecheck import store as store_entry
from ..config import DEFAULT
from ..errors import BvhError, Diagnostic, InputError, MotionError, warning
from ..fileio import cache_dir, read_capped
from . import dbcache
from .bvh import MAX_BVH_BYTES, MAX_JOINTS, parse_bvh
from .clipindex import INDEX_NAME as INDEX_NAME  # re-exported: the library writes one
from .clipindex import Entry, Index, read_index
from .retarget import (
    Canonical,
    Floor,
    _quat_between,
    canonical,
    first_difference,
    floor_and_height,
    retarget,
    same_bones,
    topology_key,
    units_guess,
)
from .roles import Roles
from .skeleton import Motion, Skeleton, forward_kinematics, qmul, qrot, qyaw

CACHE_VERSION = 3        # 2: clips canonical (+Y up, re-rooted), retargeted, floor from contacts; 3: floor a plane
_LR = (("l", "r"), ("left", "right"), ("L", "R"), ("Left", "Right"))
#: An action's transition material: ``<action>_start`` clips start from standing,
#: ``<action>_stop`` clips come to a stand (folders named so, or an index's actions);
#: motion matching plays their transitions (:mod:`padlc.motion.matchfeatures`).
TRANSITIONS = ("start", "stop")


def transition_of(action: str) -> tuple[str, str] | None:
    """``(action, "start" | "stop")`` of a transition action's name (``walk_start``:
    ``("walk", "start")``); None for any other action."""
    base, _, kind = action.rpartition("_")
    return (base, kind) if base and kind in TRANSITIONS else None


@dataclass(frozen=True, slots=True)
class ClipInfo:
    """What the loader found and did for one clip (``padlc clips info``)."""

    up: str                      # the file's up axis ("y", "z", "-z", ...)
    up_forced: bool              # by --up or the index, not found
    root: str                    # the joint that carries the motion (joint 0 of the clip)
    dropped: tuple[str, ...]     # static joints above it, dropped
    roles: tuple[tuple[str, str], ...]   # role -> joint name ('' where none)
    how: tuple[tuple[str, str], ...]     # role -> "name" | "structure" | "clips.toml"
    source_height: float         # standing height in the file's own units
    units: str                   # the unit that height suggests ("cm", "m", "in", "?")
    scale: float                 # root translation scale of the retargeting (1: none)
    height: float                # standing height on the database's skeleton
    speed: float                 # mean horizontal root speed, units/s
    retargeted: bool = False     # put on the reference's bone lengths
    floor_grade: float = 0.0     # the capture floor's tilt, levelled (rise per unit run)

    def to_json(self) -> str:
        return json.dumps([self.up, self.up_forced, self.root, list(self.dropped),
                           [list(r) for r in self.roles], [list(h) for h in self.how],
                           self.source_height, self.units, self.scale, self.height,
                           self.speed, self.retargeted, self.floor_grade])

    @staticmethod
    def from_json(text: str) -> ClipInfo:
        v = json.loads(text)
        if not (isinstance(v, list) and len(v) == 13):
            raise ValueError("bad clip info")
        return ClipInfo(str(v[0]), bool(v[1]), str(v[2]), tuple(str(d) for d in v[3]),
                        tuple((str(a), str(b)) for a, b in v[4]),
                        tuple((str(a), str(b)) for a, b in v[5]), float(v[6]), str(v[7]),
                        float(v[8]), float(v[9]), float(v[10]), bool(v[11]), float(v[12]))


@dataclass(frozen=True, slots=True, eq=False)
class Clip:
    name: str                    # "walk/02_01" or the index's name
    action: str
    source: str                  # file (and frame range)
    motion: Motion               # normalised
    pos: Positions               # (F, J, 3) world joint positions of the normalised motion
    speed: float                 # mean horizontal root speed, units/s
    info: ClipInfo | None = None     # None: made in memory (the built-in library)

    @property
    def frames(self) -> int:
        return self.motion.frames


@dataclass(frozen=True, slots=True, eq=False)
class ClipDatabase:
    folder: str
    skeleton: Skeleton
    fps: float
    clips: tuple[Clip, ...]
    aliases: tuple[tuple[str, str], ...] = ()
    warnings: tuple[Diagnostic, ...] = field(default=())
    roles: Roles | None = None           # None: found from the skeleton on demand
    measured_height: float = 0.0         # 0: the rest pose's (see height)
    skipped: tuple[tuple[str, str], ...] = ()    # (file, why) of clips not loaded

    def actions(self) -> tuple[str, ...]:
        return tuple(sorted({c.action for c in self.clips}))

    def resolve(self, action: str) -> str | None:
        """The database action that plays ``action`` (itself, an alias, or None)."""
        if any(c.action == action for c in self.clips):
            return action
        for a, b in self.aliases:
            if a == action and any(c.action == b for c in self.clips):
                return b
        return None

    def indices(self, action: str) -> Ints:
        return np.array([i for i, c in enumerate(self.clips) if c.action == action], np.int64)

    def transitions(self, action: str) -> Ints:
        """The clips of ``action``'s transition material: its ``<action>_start`` and
        ``<action>_stop`` clips (:data:`TRANSITIONS`, in that order)."""
        return np.array([i for t in TRANSITIONS for i in self.indices(f"{action}_{t}")],
                        np.int64)

    @property
    def height(self) -> float:
        """Standing height of the database's character: head top above the floor,
        measured from the clips' upright frames (the rest pose's when unmeasured)."""
        return self.measured_height if self.measured_height > 0 else standing_height(
            self.skeleton)


# the skeleton's geometry ---------------------------------------------------------

def lateral_pairs(names: tuple[str, ...]) -> list[tuple[int, int]]:
    """Pairs (left, right) of joints whose names differ only by a side marker."""
    out = []
    index = {n: i for i, n in enumerate(names)}
    for i, n in enumerate(names):
        for left, right in _LR:
            for pre, post in ((left, ""), ("", "_" + left), ("", "." + left)):
                if n.startswith(pre) and n.endswith(post) and (pre or post):
                    core = n[len(pre):len(n) - len(post) if post else None]
                    if pre and not (core[:1].isupper() or core[:1] in "_."):
                        continue
                    rn = (right if pre else "") + core + (post.replace(left, right) if post else "")
                    if rn in index and rn != n:
                        out.append((i, index[rn]))
    return sorted(set(out))


def _depths(skel: Skeleton) -> Ints:
    d = np.zeros(skel.size, np.int64)
    for j in range(skel.size):
        p = int(skel.parents[j])
        d[j] = 0 if p < 0 else d[p] + 1
    return d


def hip_pair(skel: Skeleton) -> tuple[int, int] | None:
    """The side pair nearest the root whose rest positions are apart (the hips/thighs)."""
    pairs = lateral_pairs(skel.names)
    if not pairs:
        return None
    rest = rest_positions(skel)
    d = _depths(skel)
    good = [p for p in pairs if np.linalg.norm(rest[p[0]] - rest[p[1]]) > 1e-6]
    if not good:
        return None
    return min(good, key=lambda p: (d[p[0]], p))


def rest_positions(skel: Skeleton) -> Points3:
    """(J, 3) joint positions of the rest pose (offsets only)."""
    pos = np.zeros((skel.size, 3))
    for j in range(skel.size):
        p = int(skel.parents[j])
        pos[j] = skel.offsets[j] + (pos[p] if p >= 0 else 0.0)
    return pos


def standing_height(skel: Skeleton) -> float:
    """Head top above the feet in the rest pose, End Sites included: the height
    the renderer scales to the character's PCAL height."""
    rest = rest_positions(skel)
    pts = [rest]
    for j, e in enumerate(skel.end_sites):
        if e is not None:
            pts.append((rest[j] + np.asarray(e))[None])
    allp = np.concatenate(pts)
    return float(allp[:, 1].max() - allp[:, 1].min())


def facing(skel: Skeleton, pos: Positions, rot: Quats) -> Floats:
    """(F,) body heading: forward = lateral x up, lateral = left hip - right hip.

    Falls back to the root's local +Z when the skeleton has no side pair.
    """
    pair = hip_pair(skel)
    if pair is None:
        z = qrot(rot[:, 0], np.array([0.0, 0.0, 1.0]))
        return np.arctan2(z[:, 0], z[:, 2])
    lat = pos[:, pair[0]] - pos[:, pair[1]]
    # forward = lateral x up = (-lat_z * 1, 0, lat_x) ... with up = +Y: cross(l, y) = (-l_z, 0, l_x)
    fx, fz = -lat[:, 2], lat[:, 0]
    yaw: Floats = np.arctan2(fx, fz)
    return yaw


# normalising ---------------------------------------------------------------------

def _blend_in_frames(pos: Positions) -> int:
    """Leading frames to drop: a T-pose and its blend (joint speed far above normal)."""
    if len(pos) < 8:
        return 0
    step = np.abs(np.diff(pos, axis=0)).max(axis=(1, 2))
    typical = float(np.median(step))
    k = 0
    limit = min(len(step) // 4, 30)
    while k < limit and step[k] > 4.0 * typical + 1e-9:
        k += 1
    return k + 1 if k else 0


def normalise(m: Motion, floor: Floor | None = None) -> tuple[Motion, Positions]:
    """Root to the origin facing +Z at frame 0, ``floor`` (default: the clip's
    lowest point) at height 0; a tilted floor is first turned level
    (:meth:`Floor.levelling`), and a drifting one's drift taken off the root."""
    trans = m.trans.copy()
    rot = m.rot.copy()
    ground: float | None = None
    if floor is not None:
        tilt, ground = floor.levelling()
        trans[:, 0] = qrot(tilt[None], trans[:, 0])
        rot[:, 0] = qmul(tilt[None], rot[:, 0])
    pos = forward_kinematics(m.skeleton, trans[:1], rot[:1])        # frame 0's facing
    head = facing(m.skeleton, pos, rot[:1])[0]
    turn = qyaw(-head)
    origin = trans[0, 0].copy()
    trans[:, 0, 0] -= origin[0]
    trans[:, 0, 2] -= origin[2]
    trans[:, 0] = qrot(turn[None], trans[:, 0])
    rot[:, 0] = qmul(turn[None], rot[:, 0])
    p = Motion(m.skeleton, m.fps, trans, rot).positions()
    if ground is None:
        ground = float(p[..., 1].min())
    trans[:, 0, 1] -= ground
    p[..., 1] -= ground
    if floor is not None and floor.drift is not None:
        trans[:, 0, 1] -= floor.drift
        p[..., 1] -= floor.drift[:, None]
    return Motion(m.skeleton, m.fps, trans, rot), p


# loading ---------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class _Loaded:
    motion: Motion               # normalised, on the reference skeleton
    pos: Positions               # (F, J, 3)
    info: ClipInfo


#: The modules whose code decides what a loaded clip holds: their text is part of
#: every cache key, so a padlc that loads clips differently never reads an old entry.
_SOURCES = ("database.py", "retarget.py", "roles.py", "clipindex.py", "bvh.py", "skeleton.py",
            "dbcache.py")


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    h = hashlib.sha256()
    here = Path(__file__).parent
    for name in _SOURCES:
        h.update((here / name).read_bytes())
    return h.hexdigest()


def _cache_key(data: bytes, entry: Entry, up: str | None, roles: tuple[tuple[str, str], ...],
               reference: str) -> str:
    return hashlib.sha256(data + repr((CACHE_VERSION, code_digest(), entry.frames, up, roles,
                                       reference)).encode()).hexdigest()


def _skeleton_digest(skel: Skeleton) -> str:
    h = hashlib.sha256(repr((skel.names, skel.channels, skel.end_sites)).encode())
    h.update(np.ascontiguousarray(skel.parents).tobytes())
    h.update(np.ascontiguousarray(skel.offsets).tobytes())
    return h.hexdigest()


#: The arrays of a clip's cache entry: dtype ("U": text) and number of dimensions.
_ENTRY = {"version": ("<i8", 0), "key": ("U", 0), "names": ("U", 1), "parents": ("<i8", 1),
          "offsets": ("<f8", 2), "channels": ("U", 1), "ends": ("<f8", 2), "fps": ("<f8", 0),
          "trans": ("<f8", 3), "rot": ("<f8", 3), "pos": ("<f8", 3), "info": ("U", 0)}
_UNIT = 1.0 + 1e-9          # a unit quaternion's components, rounded


def _read_cache(path: Path) -> _Loaded | None:
    """The clip of a cache entry, or None if it is not usable: an entry is data from
    disk, so every array's dtype, shape and values are checked (:mod:`padlc.cachecheck`;
    the zip's CRC-32 covers every byte), and the caller rebuilds a damaged one."""
    try:
        with open_entry(path) as fh:
            z = read_npz(fh, _ENTRY)
        need(int(z["version"]) == CACHE_VERSION and str(z["key"]) == path.stem)
        names = tuple(str(s) for s in z["names"])
        j = len(names)
        need(1 <= j <= MAX_JOINTS and z["parents"].shape == (j,) and z["offsets"].shape == (j, 3)
             and z["channels"].shape == (j,) and z["ends"].shape == (j, 3))
        dbcache.check_parents(z["parents"].tolist())
        channels = tuple(tuple(str(c).split()) for c in z["channels"])
        need(all(dbcache.CHANNELS.issuperset(c) for c in channels))
        ends = z["ends"]
        unset = np.isnan(ends).all(axis=1)
        in_range(ends[~unset], -BIG, BIG)
        in_range(z["offsets"], -BIG, BIG)
        lo, hi = dbcache.FPS_RANGE
        fps = float(z["fps"])
        need(lo <= fps <= hi)
        trans, rot, pos = z["trans"], z["rot"], z["pos"]
        f = len(trans)
        need(1 <= f and trans.shape == (f, j, 3) and rot.shape == (f, j, 4)
             and pos.shape == (f, j, 3))
        in_range(trans, -BIG, BIG)
        in_range(rot, -_UNIT, _UNIT)
        in_range(pos, -BIG, BIG)
        info = str(z["info"])
        dbcache.check_info_json(json.loads(info))
        skel = Skeleton(names, z["parents"], z["offsets"], channels,
                        tuple(None if u else (float(e[0]), float(e[1]), float(e[2]))
                              for u, e in zip(unset, ends, strict=True)))
        got = _Loaded(Motion(skel, fps, trans, rot), pos, ClipInfo.from_json(info))
        dbcache.check_info(got.info, names)
        return got
    except LOAD_ERRORS:
        return None                      # a damaged cache entry: rebuild it


def _store(path: Path, got: _Loaded) -> None:
    """Write a clip's cache entry (atomically, over a damaged one)."""
    import io

    m = got.motion
    s = m.skeleton
    ends = np.array([e if e is not None else (np.nan,) * 3 for e in s.end_sites], "<f8")
    buf = io.BytesIO()
    np.savez(buf, version=np.int64(CACHE_VERSION), key=np.array(path.stem),
             names=np.array(s.names), parents=np.asarray(s.parents, "<i8"),
             offsets=np.asarray(s.offsets, "<f8"),
             channels=np.array([" ".join(c) for c in s.channels]), ends=ends.reshape(-1, 3),
             fps=np.float64(m.fps), trans=np.asarray(m.trans, "<f8"),
             rot=np.asarray(m.rot, "<f8"), pos=np.asarray(got.pos, "<f8"),
             info=np.array(got.info.to_json()))
    store_entry(path, buf.getvalue())


def _canonical(data: bytes, entry: Entry, up: str | None,
               roles: tuple[tuple[str, str], ...]) -> Canonical:
    """Parse one clip and bring it to padlc's conventions (:mod:`.retarget`)."""
    name = str(entry.path)
    text = data.decode("utf-8-sig", errors="strict")
    m = parse_bvh(text, name)
    if m.frames == 0:
        raise BvhError.in_file(name, None, "the clip has no frames (Frames: 0)")
    if entry.frames is not None:
        a, b = entry.frames
        if not (0 <= a <= b < m.frames):
            raise MotionError.in_file(name, None, f"frame range {a}-{b} of the clip index is "
                                      f"outside the clip's {m.frames} frames (0-{m.frames - 1})")
        m = m.slice(a, b + 1)
    else:
        p = m.positions()
        drop = _blend_in_frames(p - p[:, :1])     # relative to the root: speed does not hide it
        m = m.slice(drop, m.frames)
    missing = [f"{r} = '{j}'" for r, j in roles if j not in m.skeleton.names]
    if missing:
        raise MotionError.in_file(name, None, f"the clip has no joint named in the index's "
                                  f"[skeleton] table: {', '.join(missing)}",
                                  "joints: " + ", ".join(m.skeleton.names[:12])
                                  + (" ..." if m.skeleton.size > 12 else ""))
    return canonical(m, up, dict(roles))


def _finish(c: Canonical, ref: Canonical | None, name: str, first: str) -> _Loaded:
    """Retarget a canonical clip onto ``ref`` (None: it is the reference),
    measure its floor and height, and normalise it."""
    m, roles, scale, retargeted = c.motion, c.roles, 1.0, False
    if not standing_height(m.skeleton) > 0:     # bones of length 0 give NaN directions
        raise BvhError.in_file(name, None, "the skeleton has no height: in its rest pose "
                               "the head is no higher than the feet",
                               "its joints' OFFSETs may all lie in one horizontal plane, "
                               "or the up axis is wrong (the index's [skeleton] up)")
    src_floor, src_height = floor_and_height(m, roles)
    if ref is not None:
        if topology_key(m.skeleton) != topology_key(ref.motion.skeleton):
            raise MotionError.in_file(
                name, None, f"its skeleton's joints differ from {first}'s: "
                f"{first_difference(ref.motion.skeleton, m.skeleton)}",
                "the clips of one database must share one hierarchy (bone lengths may "
                "differ: clips of other performers are retargeted)")
        if not same_bones(ref.motion.skeleton, m.skeleton):
            m, scale = retarget(m, roles, ref.motion.skeleton, ref.roles)
            roles, retargeted = ref.roles, True
        else:
            m = Motion(ref.motion.skeleton, m.fps, m.trans, m.rot)
    floor, height = floor_and_height(m, roles) if retargeted else (src_floor, src_height)
    if not (np.isfinite(height) and height > 0
            and np.isfinite([floor.level, *floor.slope]).all()):
        raise BvhError.in_file(name, None, f"the clip has no standing height (its head is "
                               f"{height:g} above its floor)", "the up axis may be wrong "
                               "(the index's [skeleton] up)")
    out, pos = normalise(m, floor)
    info = ClipInfo(c.up, c.up_forced, c.motion.skeleton.names[0], c.dropped,
                    tuple(sorted(roles.as_names(out.skeleton).items())), roles.how,
                    src_height, units_guess(src_height), scale, height,
                    _speed(out), retargeted, floor.grade)
    return _Loaded(out, pos, info)


def _speed(m: Motion) -> float:
    step = np.linalg.norm(np.diff(m.root[:, [0, 2]], axis=0), axis=1)
    return float(step.sum() / max(m.frames - 1, 1) * m.fps)


def load_database(folder: str | Path, min_frames: int = 10, cache: bool = True,
                  up: str | None = None, max_clips: int | None = None,
                  max_joint_frames: int | None = None) -> ClipDatabase:
    """Load every clip of ``folder`` onto one skeleton (see the module docstring).

    Unreadable or bad files and clips too short to use are skipped with a warning
    that says why; a hierarchy that differs from the reference clip's is an error
    naming both files and the first joint that differs.  ``up`` forces the files'
    up axis (else the index's ``[skeleton] up``, else found per clip).
    """
    root = Path(folder)
    if not root.is_dir():
        raise MotionError.in_file(str(folder), None, "clip database folder not found")
    index = read_index(root)
    up = up if up is not None else index.up
    entries = list(index.entries)
    cap = DEFAULT.limits.max_clips if max_clips is None else max_clips
    if len(entries) > cap:
        raise MotionError.in_file(
            str(root / INDEX_NAME) if (root / INDEX_NAME).is_file() else str(folder), None,
            f"the clip database has {len(entries):,} clips; padlc loads at most {cap:,} (its "
            "motion graph compares every pair of clips)",
            "split it into smaller databases (one per project or per performer), or list "
            "the clips to use in clips.toml")
    whole = dbcache.entry_path(dbcache.database_key(
        root, root / INDEX_NAME, entries, (up, index.roles, index.reference, min_frames,
                                           code_digest()), CACHE_VERSION)) if cache else None
    if whole is not None and whole.is_file():
        hit = dbcache.load(whole, str(folder), ClipDatabase, Clip, ClipInfo.from_json)
        if hit is not None:
            return cast(ClipDatabase, hit)
    limit = DEFAULT.limits.max_clip_joint_frames if max_joint_frames is None \
        else max_joint_frames
    db = _load(root, folder, index, entries, up, min_frames, cache, limit)
    if whole is not None:
        dbcache.store(whole, db)
    return db


def _load(root: Path, folder: str | Path, index: Index, entries: list[Entry], up: str | None,
          min_frames: int, cache: bool, max_joint_frames: int) -> ClipDatabase:
    if index.reference is not None:                     # the reference is loaded first
        entries.sort(key=lambda e: e.path != index.reference)
    folder_cache = cache_dir() if cache else None
    loaded: list[tuple[Entry, _Loaded]] = []
    warns: list[Diagnostic] = []
    skipped: list[tuple[str, str]] = []
    ref: Canonical | None = None
    ref_digest = "reference"
    first = ""
    held = 0                                # frames x joints of the clips loaded so far
    for entry in entries:
        shown = str(entry.path)
        try:
            data = read_capped(entry.path, MAX_BVH_BYTES, "clip")
            key = _cache_key(data, entry, up, index.roles, ref_digest)
            path = folder_cache / "clips" / f"{key}.npz" if folder_cache is not None else None
            got = _read_cache(path) if path is not None and path.is_file() else None
            if got is None:
                c = _canonical(data, entry, up, index.roles)
                if ref is None and c.motion.frames >= min_frames:
                    got = _finish(c, None, shown, shown)
                    ref, first = c, shown       # once usable: a bad clip is no reference
                else:
                    got = _finish(c, ref, shown, first)
                if path is not None:
                    _store(path, got)
            if ref is None and got.motion.frames >= min_frames:
                # a cached reference: its canonical form is its normalised motion
                first = shown
                ref = Canonical(got.motion, _roles_of(got), got.info.up, got.info.up_forced,
                                got.info.dropped)
            if ref is not None and ref_digest == "reference":
                ref_digest = _skeleton_digest(ref.motion.skeleton)
        except BvhError as exc:
            d = exc.diagnostics[0]
            warns.append(Diagnostic("warning", f"skipped a bad clip: {d.message}", None,
                                    d.hint, d.file or shown, d.line))
            skipped.append((shown, d.message))
            continue
        except InputError as exc:            # missing, a FIFO, a device, too large, ...
            d = exc.diagnostics[0]
            warns.append(Diagnostic("warning", f"skipped a clip: {d.message}", None, d.hint,
                                    d.file or shown, d.line))
            skipped.append((shown, d.message))
            continue
        except (UnicodeDecodeError, OSError) as exc:
            warns.append(Diagnostic("warning", f"skipped a bad clip: cannot read it ({exc})",
                                    None, None, shown))
            skipped.append((shown, f"cannot read it ({exc})"))
            continue
        held += got.motion.frames * got.motion.skeleton.size
        if held > max_joint_frames:
            raise MotionError.in_file(
                shown, None, f"the clip database holds more than {max_joint_frames:,} frames "
                "x joints of motion by this clip; padlc keeps every clip in memory whole "
                "(about 80 bytes a joint and frame)",
                "split it into smaller databases, or list fewer or shorter clips (frame "
                "ranges) in clips.toml")
        if got.motion.frames < min_frames:
            why = (f"{got.motion.frames} frames, fewer than the {min_frames} the transition "
                   "window needs")
            warns.append(warning(f"{shown}: skipped: {why}"))
            skipped.append((shown, why))
            continue
        loaded.append((entry, got))
    if not loaded or ref is None:
        reasons = "; ".join(f"{Path(f).name}: {why}" for f, why in skipped[:8])
        more = f" (and {len(skipped) - 8} more)" if len(skipped) > 8 else ""
        raise MotionError.in_file(
            str(folder), None, "the clip database has no usable clips" + (
                f": {len(skipped)} skipped ({reasons}{more})" if skipped else
                ": it holds no BVH files"),
            None if skipped else "put BVH files in sub-folders named after their action: "
            "walk/, run/, ...")
    clips = tuple(Clip(e.name, e.action, str(e.path), g.motion, g.pos, g.info.speed, g.info)
                  for e, g in loaded)
    fps = clips[0].motion.fps
    odd = [c for c in clips if abs(c.motion.fps - fps) > 1e-3 * fps]
    if odd:
        raise MotionError.in_file(odd[0].source, None, f"the clip runs at "
                                  f"{odd[0].motion.fps:g} fps, {first} at {fps:g}",
                                  "the clips of one database share one frame rate")
    warns.extend(_load_notes(clips))
    # standing height: from the standing clips when there are any, else every clip's
    # upright frames (walks, mostly: a walking head is about 1% lower)
    standing = {a for a in ("idle", "stand")} | {b for a, b in index.aliases
                                                  if a in ("idle", "stand")}
    pool = [c for c in clips if c.action in standing] or list(clips)
    height = float(np.median([c.info.height for c in pool if c.info is not None]))
    return ClipDatabase(str(folder), ref.motion.skeleton, fps, clips, index.aliases,
                        tuple(warns), ref.roles, height, tuple(skipped))


def _roles_of(got: _Loaded) -> Roles:
    names = dict(got.info.roles)
    skel = got.motion.skeleton

    def j(role: str) -> int:
        return skel.names.index(names[role]) if names.get(role) else -1

    return Roles(j("root"), j("hips"), j("head"),
                 (j("left_thigh"), j("left_knee"), j("left_ankle"), j("left_toe")),
                 (j("right_thigh"), j("right_knee"), j("right_ankle"), j("right_toe")),
                 got.info.how)


def _load_notes(clips: tuple[Clip, ...]) -> list[Diagnostic]:
    """One warning per thing the loader assumed: up axes, re-rooting, retargeting."""
    out = []
    infos = [(c.source, c.info) for c in clips if c.info is not None]
    turned = [(f, i) for f, i in infos if i.up != "y" and not i.up_forced]
    if turned:
        axes = sorted({i.up for _, i in turned})
        out.append(warning(f"{len(turned)} of {len(clips)} clips stand along "
                           f"{'/'.join(axes)} (e.g. {turned[0][0]}): taken as their up "
                           "axis and turned to +Y",
                           hint="force the axis with --up or [skeleton] up in clips.toml"))
    rerooted = [i for _, i in infos if i.dropped]
    if rerooted:
        out.append(warning(f"{len(rerooted)} clips move '{rerooted[0].root}', not their root "
                           f"joint: re-rooted there; joints dropped from the output: "
                           f"{', '.join(rerooted[0].dropped)}"))
    scaled = [i for _, i in infos if i.retargeted]
    if scaled:
        factors = sorted({round(i.scale, 3) for i in scaled})
        out.append(warning(f"{len(scaled)} of {len(clips)} clips are of other performers: "
                           f"retargeted onto {clips[0].source}'s bone lengths (root "
                           f"translation x{', x'.join(f'{f:g}' for f in factors[:6])})"))
    return out


FEET_DOWN = 0.02            # heights: a foot this near its clip's floor stands on it


def _both_feet_down(motion: Motion, pos: Positions, height: float) -> Bools:
    """(F,): the frames of a clip's world positions ``pos (F, J, 3)`` that stand flat
    on both feet: every foot joint (ankles and toes,
    :func:`~padlc.motion.contacts.foot_joints`) within ``FEET_DOWN`` heights of its
    own lowest over the clip (its 5th percentile); where no frame does, those whose
    feet each have their lowest joint so (a heel or a toe down); all False for a
    skeleton without two feet."""
    from .contacts import foot_joints
    from .footlock import ankles, below

    skel = motion.skeleton
    feet = foot_joints(skel)
    tops = ankles(motion)                   # (the legs the foot lock and _flat_feet solve)
    if len(tops) < 2:
        return np.zeros(pos.shape[0], bool)
    y = pos[:, list(feet), 1]                                            # (F, K)
    near = y <= np.percentile(y, 5, axis=0) + FEET_DOWN * height
    flat: Bools = np.asarray(near.all(axis=1))
    if flat.any():
        return flat
    out = np.ones(pos.shape[0], bool)
    for a in tops:
        mine = [k for k, f in enumerate(feet) if f == a or below(skel, f, a)]
        out &= np.asarray(near[:, mine].any(axis=1))
    return out


def standing_pose(db: ClipDatabase) -> tuple[Points3, Quats]:
    """(trans (J, 3), rot (J, 4)) of a standing frame (see :func:`_standing_pose`);
    computed once per database, returned as fresh copies."""
    t, r = _standing_pose(db)
    return t.copy(), r.copy()


@functools.lru_cache(maxsize=8)
def _standing_pose(db: ClipDatabase) -> tuple[Points3, Quats]:
    """(trans (J, 3), rot (J, 4)) of a standing frame.

    An ``idle``/``stand`` clip's first frame when there is one; otherwise, among
    the frames that stand on both feet (:func:`_both_feet_down`; all frames where
    none does), the slowest tenth, the one closest to the database's typical pose,
    so that a stray T-pose is never chosen.  (Among all frames, a walk-only
    database's pick stood on one leg: the PyMO figure-8's, its left ankle 10.7 %
    of the height off the floor, which every wait and every missing action then
    held up -- the planted ankles of its renders stood 1.6-4.5 % H above the
    source's.)
    """
    for name in ("idle", "stand"):
        act = db.resolve(name)
        if act is not None:
            c = db.clips[int(db.indices(act)[0])]
            return c.motion.trans[0].copy(), c.motion.rot[0].copy()
    rel: list[Positions] = []
    speed: list[Floats] = []
    down: list[Bools] = []
    where: list[tuple[int, int]] = []
    for i, c in enumerate(db.clips):
        if c.frames < 3:
            continue
        r = c.pos - c.pos[:, :1]                                       # (F, J, 3)
        v = np.linalg.norm(np.diff(c.pos, axis=0), axis=2).mean(axis=1) * c.motion.fps
        rel.append(r[1:])
        speed.append(v)
        down.append(_both_feet_down(c.motion, c.pos, db.height)[1:])
        where.extend((i, k + 1) for k in range(len(v)))
    allrel = np.concatenate(rel)
    allspeed = np.concatenate(speed)
    pool = np.concatenate(down)
    if not pool.any():
        pool[:] = True
    typical = np.median(allrel, axis=0)
    slow = np.nonzero(pool & (allspeed <= np.quantile(allspeed[pool], 0.1)))[0]
    dist = np.linalg.norm(allrel[slow] - typical, axis=2).mean(axis=1)
    i, k = where[int(slow[int(np.argmin(dist))])]
    return _flat_feet(db.clips[i], k, db.height)


def _flat_feet(c: Clip, k: int, height: float) -> tuple[Points3, Quats]:
    """(trans (J, 3), rot (J, 4)): clip ``c``'s frame ``k`` with each foot set down
    flat where it is (legs solved by :func:`~padlc.motion.footlock.solve_leg`): its
    ankle at its height over the clip's floor when it stands flat, and its toes at
    theirs (the 5th percentiles over the clip).  A walk's frame stands on both feet
    only in its double support, a heel or a toe off the floor."""
    from .contacts import foot_joints
    from .footlock import ankles, below, solve_leg, world

    m = c.motion
    one = Motion(m.skeleton, m.fps, m.trans[k:k + 1].copy(), m.rot[k:k + 1].copy())
    skel = m.skeleton
    rot = one.rot.copy()
    feet = foot_joints(skel)
    floor = np.percentile(c.pos[:, :, 1], 5, axis=0)                    # (J,)
    clip_wq: Quats | None = None           # (F, J, 4) the clip's, for End Site feet (once)
    for a in ankles(one):
        hip, knee = int(skel.parents[int(skel.parents[a])]), int(skel.parents[a])
        wq, wp = world(Motion(skel, m.fps, one.trans, rot))
        toes = [f for f in feet if f != a and below(skel, f, a)]
        target = wp[0, a].copy()
        target[1] = floor[a]
        foot = wq[0, a][None].copy()
        # the foot's tip, pitched flat: its ball (the toe joint on the ankle; a toe
        # chain's farther joints bend with the toes), else the ankle's End Site (a
        # foot without toe joints: CMU's)
        ball = [t for t in toes if int(skel.parents[t]) == a] or toes
        tip: Points3 | None = None
        if ball:
            t = ball[int(np.argmin(np.linalg.norm(wp[0, ball] - wp[0, a], axis=1)))]
            tip, tip_floor = wp[0, t] - wp[0, a], float(floor[t])
        elif skel.end_sites[a] is not None:
            off = np.asarray(skel.end_sites[a], dtype=np.float64)
            tip = qrot(wq[0, a], off)
            if clip_wq is None:
                clip_wq = world(m)[0]
            tip_floor = float(np.percentile(c.pos[:, a, 1] + qrot(clip_wq[:, a], off)[:, 1], 5))
        if tip is not None and float(np.linalg.norm(tip)) > 1e-9 * height:
            now = tip
            flat = now.copy()
            run = float(np.hypot(now[0], now[2]))
            drop = float(np.clip(tip_floor - floor[a], -np.linalg.norm(now), np.linalg.norm(now)))
            if run > 1e-9 * height:      # the same length, the flat standing pitch
                across = math.sqrt(max(float(np.dot(now, now)) - drop * drop, 0.0))
                flat = np.array([now[0] / run * across, drop, now[2] / run * across])
            foot = qmul(_quat_between(now / np.linalg.norm(now), flat / np.linalg.norm(flat)),
                        wq[0, a])[None]
        solve_leg(skel, rot, wq, wp, np.array([0]), hip, knee, a, target[None],
                  np.zeros(1), toes[0] if toes else -1, foot)
    return one.trans[0].copy(), rot[0].copy()


# describing ------------------------------------------------------------------------

def describe_database(db: ClipDatabase) -> str:
    """What ``padlc clips list`` prints: the database's actions and, per clip, its
    frames, length and travel speed (the mean horizontal root speed, in units and
    in standing heights per second), then the aliases and the load's warnings."""
    from ..errors import display_width
    from ..numbers import fmt_number

    height = db.height
    actions = db.actions()
    out = [f"clip database {db.folder}",
           f"  {len(db.clips)} clip{'s' * (len(db.clips) != 1)}, {len(actions)} "
           f"action{'s' * (len(actions) != 1)}, {fmt_number(db.fps, 6)} fps, "
           f"{db.skeleton.size} joints, standing height {fmt_number(height, 4)}",
           f"actions ({len(actions)}): {', '.join(actions)}"]
    head = ("action", "clip", "frames", "seconds", "units/s", "heights/s", "source")
    rows = [head]
    for c in sorted(db.clips, key=lambda c: (c.action, c.name)):
        rows.append((c.action, c.name, str(c.frames), f"{c.frames / db.fps:.2f}",
                     f"{c.speed:.2f}", f"{c.speed / height:.2f}" if height > 0 else "-",
                     c.source))
    widths = [max(display_width(r[i]) for r in rows) for i in range(len(head))]
    left = {0, 1, 6}
    out.append(f"clips ({len(db.clips)})")
    for r in rows:
        cells = [c + " " * (w - display_width(c)) if i in left else c.rjust(w)
                 for i, (c, w) in enumerate(zip(r, widths, strict=True))]
        out.append(("  " + "  ".join(cells)).rstrip())
    if db.aliases:
        out.append(f"aliases ({len(db.aliases)})")
        for alias, action in db.aliases:
            note = "" if db.resolve(alias) is not None else " (no clips: not played)"
            out.append(f"  {alias} -> {action}{note}")
    if db.warnings:
        out.append(f"warnings ({len(db.warnings)})")
        out.extend("  " + d.render().replace("\n", "\n  ") for d in db.warnings)
    return "\n".join(out) + "\n"
