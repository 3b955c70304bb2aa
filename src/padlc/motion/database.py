"""The BVH clip database (Hao & Lin §4): clips by action, normalised, cached.

A database is a folder.  A clip's action is its sub-folder (``walk/02_01.bvh``
is a walk), unless an index file ``clips.toml`` in the folder lists the clips,
cutting named clips out of longer takes by frame range::

    [[clip]]
    file = "reach/13_10.bvh"
    action = "wave"
    frames = [120, 480]          # inclusive range of source frames (optional)

    [aliases]
    idle = "stand"                # an action name -> the action that plays it

Each clip is normalised as the paper does: its root starts at the origin on
the ground plane (the lowest foot point of the clip at y = 0) facing +Z.  A
leading T-pose and its blend-out (frames whose joint speed is far above the
clip's own) are dropped.  Per-clip arrays are cached on disk keyed by the file
content, so a second render does not parse BVH again.

Glossary: ``pos (F, J, 3)`` world joint positions of a normalised clip;
``facing (F,)`` radians about +Y of the body's forward direction.
"""

from __future__ import annotations

import functools
import hashlib
import tomllib
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..arrays import Floats, Ints, Points3, Positions, Quats
from ..errors import BvhError, Diagnostic, MotionError, toml_error, warning
from ..fileio import cache_dir, store_cache
from .bvh import parse_bvh
from .skeleton import Motion, Skeleton, qmul, qrot, qyaw

CACHE_VERSION = 1
INDEX_NAME = "clips.toml"               # a database folder's optional clip index
_LR = (("l", "r"), ("left", "right"), ("L", "R"), ("Left", "Right"))


@dataclass(frozen=True, slots=True, eq=False)
class Clip:
    name: str                    # "walk/02_01" or the index's name
    action: str
    source: str                  # file (and frame range)
    motion: Motion               # normalised
    pos: Positions               # (F, J, 3) world joint positions of the normalised motion
    speed: float                 # mean horizontal root speed, units/s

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

    @property
    def height(self) -> float:
        """Standing height of the database's skeleton (head top above the feet)."""
        return standing_height(self.skeleton)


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


def normalise(m: Motion) -> tuple[Motion, Positions]:
    """Root to the origin facing +Z at frame 0, lowest point on the ground."""
    pos = m.positions()
    head = facing(m.skeleton, pos[:1], m.rot[:1])[0]
    turn = qyaw(-head)
    trans = m.trans.copy()
    rot = m.rot.copy()
    origin = trans[0, 0].copy()
    trans[:, 0, 0] -= origin[0]
    trans[:, 0, 2] -= origin[2]
    trans[:, 0] = qrot(turn[None], trans[:, 0])
    rot[:, 0] = qmul(turn[None], rot[:, 0])
    out = Motion(m.skeleton, m.fps, trans, rot)
    p = out.positions()
    ground = float(p[..., 1].min())
    trans[:, 0, 1] -= ground
    p[..., 1] -= ground
    return Motion(m.skeleton, m.fps, trans, rot), p


# loading ---------------------------------------------------------------------------

def _load_cached(data: bytes, name: str, rng: tuple[int, int] | None,
                 cache: bool) -> tuple[Motion, Positions]:
    key = hashlib.sha256(data + repr((CACHE_VERSION, rng)).encode()).hexdigest()
    folder = cache_dir() if cache else None
    path = folder / "clips" / f"{key}.npz" if folder is not None else None
    if path is not None and path.is_file():
        try:
            with open(path, "rb") as fh:
                z = dict(np.load(fh, allow_pickle=False))
            skel = Skeleton(tuple(str(s) for s in z["names"]), z["parents"], z["offsets"],
                            tuple(tuple(str(c) for c in row.split()) if row else ()
                                  for row in z["channels"]),
                            tuple(None if not np.isfinite(e).all()
                                  else (float(e[0]), float(e[1]), float(e[2]))
                                  for e in z["ends"]))
            return Motion(skel, float(z["fps"]), z["trans"], z["rot"]), z["pos"]
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
            pass                         # a damaged cache entry: rebuild it
    text = data.decode("utf-8-sig", errors="strict")
    m = parse_bvh(text, name)
    if m.frames == 0:
        raise BvhError.in_file(name, None, "the clip has no frames (Frames: 0)")
    if rng is not None:
        a, b = rng
        if not (0 <= a <= b < m.frames):
            raise MotionError.in_file(name, None, f"frame range {a}-{b} of the clip index is "
                                      f"outside the clip's {m.frames} frames (0-{m.frames - 1})")
        m = m.slice(a, b + 1)
    else:
        p = m.positions()
        drop = _blend_in_frames(p - p[:, :1])     # relative to the root: speed does not hide it
        m = m.slice(drop, m.frames)
    m, pos = normalise(m)
    if path is not None:
        _store(path, m, pos)
    return m, pos


def _store(path: Path, m: Motion, pos: Positions) -> None:
    import io

    s = m.skeleton
    ends = np.array([e if e is not None else (np.nan,) * 3 for e in s.end_sites], np.float64)
    buf = io.BytesIO()
    np.savez(buf, names=np.array(s.names), parents=s.parents, offsets=s.offsets,
             channels=np.array([" ".join(c) for c in s.channels]), ends=ends,
             fps=np.float64(m.fps), trans=m.trans, rot=m.rot, pos=pos)
    store_cache(path, buf.getvalue())


def _index_entries(folder: Path, index: Path
                   ) -> tuple[list[tuple[Path, str, str, tuple[int, int] | None]],
                              tuple[tuple[str, str], ...]]:
    """The clips and aliases a ``clips.toml`` lists; errors name its file and line."""
    import re

    shown = str(index)
    try:
        text = index.read_text(encoding="utf-8")
        data = tomllib.loads(text)
    except (OSError, UnicodeDecodeError) as exc:
        raise MotionError.in_file(shown, None, f"cannot read the clip index: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise toml_error(MotionError, shown, exc) from None
    lines = [i for i, ln in enumerate(text.split("\n"), 1)          # as tomllib counts
             if re.match(r"\s*\[\[\s*clip\s*\]\]", ln)]
    table = data.get("clip", [])
    if not isinstance(table, list):
        raise MotionError.in_file(shown, None, "'clip' must be an array of tables ([[clip]])")
    out = []
    for k, c in enumerate(table, 1):
        line = lines[k - 1] if k <= len(lines) else None
        if not isinstance(c, dict) or not isinstance(c.get("file"), str) \
                or not isinstance(c.get("action"), str):
            raise MotionError.in_file(shown, line, f"clip {k} needs 'file' and 'action' "
                                      "(strings)")
        fr = c.get("frames")
        rng = None
        if fr is not None:
            if not (isinstance(fr, list) and len(fr) == 2
                    and all(isinstance(v, int) and not isinstance(v, bool) for v in fr)
                    and 0 <= fr[0] <= fr[1]):
                raise MotionError.in_file(shown, line, f"clip {k} ({c['file']}): frames must "
                                          "be [first, last], whole numbers with 0 <= first "
                                          "<= last")
            rng = (fr[0], fr[1])
        name = c.get("name")
        if name is not None and not isinstance(name, str):
            raise MotionError.in_file(shown, line, f"clip {k}: name must be a string")
        name = name or f"{c['action']}/{Path(c['file']).stem}" + (
            f"@{rng[0]}-{rng[1]}" if rng else "")
        out.append((folder / c["file"], c["action"], str(name), rng))
    table = data.get("aliases", {})
    if not isinstance(table, dict) or not all(isinstance(v, str) for v in table.values()):
        raise MotionError.in_file(shown, None, "[aliases] must map action names to action "
                                  'names: idle = "stand"')
    return out, tuple(sorted((str(a), str(b)) for a, b in table.items()))


def _entries(folder: Path) -> tuple[list[tuple[Path, str, str, tuple[int, int] | None]],
                                    tuple[tuple[str, str], ...]]:
    index = folder / INDEX_NAME
    if index.is_file():
        return _index_entries(folder, index)
    files = sorted(p for p in folder.rglob("*.bvh") if p.is_file())
    out: list[tuple[Path, str, str, tuple[int, int] | None]] = []
    for p in files:
        rel = p.relative_to(folder)
        action = rel.parts[0] if len(rel.parts) > 1 else p.stem
        out.append((p, action, rel.with_suffix("").as_posix(), None))
    return out, ()


def load_database(folder: str | Path, min_frames: int = 10, cache: bool = True
                  ) -> ClipDatabase:
    """Load every clip of ``folder``.  Bad files are skipped with a warning; a
    skeleton that differs from the first clip's is an error naming the file."""
    root = Path(folder)
    if not root.is_dir():
        raise MotionError.in_file(str(folder), None, "clip database folder not found")
    entries, aliases = _entries(root)
    clips: list[Clip] = []
    warns: list[Diagnostic] = []
    skel: Skeleton | None = None
    first = ""
    for path, action, name, rng in entries:
        shown = str(path)
        try:
            data = path.read_bytes()
            m, pos = _load_cached(data, shown, rng, cache)
        except BvhError as exc:
            d = exc.diagnostics[0]
            warns.append(Diagnostic("warning", f"skipped a bad clip: {d.message}", None,
                                    d.hint, d.file or shown, d.line))
            continue
        except (UnicodeDecodeError, OSError) as exc:
            warns.append(Diagnostic("warning", f"skipped a bad clip: cannot read it ({exc})",
                                    None, None, shown))
            continue
        if skel is None:
            skel, first = m.skeleton, shown
        elif not m.skeleton.same_as(skel):
            raise MotionError.in_file(shown, None, f"its skeleton differs from {first}'s",
                                      "all clips of one database share one skeleton")
        if m.frames < min_frames:
            warns.append(warning(f"{shown}: skipped: {m.frames} frames, fewer than the "
                                 f"{min_frames} the smoothness window needs"))
            continue
        step = np.linalg.norm(np.diff(m.root[:, [0, 2]], axis=0), axis=1)
        speed = float(step.sum() / max(m.frames - 1, 1) * m.fps)
        clips.append(Clip(name, action, shown, m, pos, speed))
    if not clips or skel is None:
        raise MotionError.in_file(str(folder), None, "the clip database has no usable clips",
                                  "put BVH files in sub-folders named after their action: "
                                  "walk/, run/, ...")
    fps = clips[0].motion.fps
    if any(abs(c.motion.fps - fps) > 1e-3 * fps for c in clips):
        raise MotionError.in_file(str(folder), None, "clips have different frame rates")
    return ClipDatabase(str(folder), skel, fps, tuple(clips), aliases, tuple(warns))


def standing_pose(db: ClipDatabase) -> tuple[Points3, Quats]:
    """(trans (J, 3), rot (J, 4)) of a standing frame (see :func:`_standing_pose`);
    computed once per database, returned as fresh copies."""
    t, r = _standing_pose(db)
    return t.copy(), r.copy()


@functools.lru_cache(maxsize=8)
def _standing_pose(db: ClipDatabase) -> tuple[Points3, Quats]:
    """(trans (J, 3), rot (J, 4)) of a standing frame.

    An ``idle``/``stand`` clip's first frame when there is one; otherwise, among
    the database's slowest frames (the slowest tenth), the one closest to the
    database's typical pose, so that a stray T-pose is never chosen.
    """
    for name in ("idle", "stand"):
        act = db.resolve(name)
        if act is not None:
            c = db.clips[int(db.indices(act)[0])]
            return c.motion.trans[0].copy(), c.motion.rot[0].copy()
    rel: list[Positions] = []
    speed: list[Floats] = []
    where: list[tuple[int, int]] = []
    for i, c in enumerate(db.clips):
        if c.frames < 3:
            continue
        r = c.pos - c.pos[:, :1]                                       # (F, J, 3)
        v = np.linalg.norm(np.diff(c.pos, axis=0), axis=2).mean(axis=1) * c.motion.fps
        rel.append(r[1:])
        speed.append(v)
        where.extend((i, k + 1) for k in range(len(v)))
    allrel = np.concatenate(rel)
    allspeed = np.concatenate(speed)
    typical = np.median(allrel, axis=0)
    slow = np.nonzero(allspeed <= np.quantile(allspeed, 0.1))[0]
    dist = np.linalg.norm(allrel[slow] - typical, axis=2).mean(axis=1)
    i, k = where[int(slow[int(np.argmin(dist))])]
    c = db.clips[i]
    return c.motion.trans[k].copy(), c.motion.rot[k].copy()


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
