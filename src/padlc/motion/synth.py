"""Path following: PCAL paths + motion graph -> one animation per subject.

For each subject, its PCAL paths are grouped into segments (one per PADL
statement).  A *moving* segment walks the motion graph of its action from the
best entry clip, choosing at each step the successor with the lowest
transition cost plus speed mismatch, until the clips cover the path's length.
The clips are joined end to start (each aligned to the previous clip's last
root position and heading) and the joints are blended across each junction.

The joined source is then *time-warped* so that its travelled distance
follows the path's own timing: output frame t plays source time tau(t) with
d_src(tau) = s(t), where s(t) is the arc length the PCAL paths ask for at
frame t.  The root is placed on the path at s(t), plus the clip's own sway
turned into the path's direction, and the body turns with the path's
tangent, smoothed over a fraction of the body height so that corners are
rounded into turns instead of snapped.  Because the source plays exactly as
far as the root moves, the stride matches the travel and the feet do not
skate on straight runs.  Each path therefore ends on its end frame.

A *stationary* segment plays its action in place ``repeat`` times, time-scaled
to its frames; frames without a statement (and actions the database lacks)
hold a standing pose.  Where segments meet, the difference between the last
pose and the new one is decayed over ``blend_seconds`` (an ease-out weight
on a slerp of every joint rotation, and on the root height), never a pop.

Glossary: ``tau`` float source frame index; ``s (T,)`` arc length wanted per
output frame; headings are radians about +Y (0 = facing +Z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import Diagnostic, warning
from ..pcal import Document, Path
from .database import ClipDatabase, MotionError, facing, standing_pose
from .graph import MotionGraph
from .skeleton import Motion, qmul, qrot, qslerp, qyaw


@dataclass(frozen=True, slots=True)
class SynthConfig:
    blend_seconds: float = 0.3          # seam blending (Kovar: about 1/3 s)
    smooth_seconds: float = 1.0         # window of the source root's smoothed trajectory
    turn_radius: float = 0.35           # heading smoothing, in body heights of arc length
    speed_weight: float = 2.0           # clip choice: cost + weight * relative speed mismatch
    cover: float = 1.15                 # clips cover this many times the path's length
    max_rate: float = 2.0               # in-place actions play at most this much faster/slower
    min_rate: float = 0.5               # a gait slower than this share of its pace arrives
                                        # early and stands instead
    lock_feet: bool = True              # pin planted feet by leg IK after synthesis


@dataclass(frozen=True, slots=True, eq=False)
class Segment:
    statement: int
    action: str
    start_frame: int
    end_frame: int
    points: np.ndarray          # (k + 1, 3) path knots
    knots: np.ndarray           # (k + 1,) frames at which the knots are reached
    repeat: int

    @property
    def moving(self) -> bool:
        return bool(np.any(np.abs(np.diff(self.points, axis=0)) > 1e-9))


def segments_of(paths: tuple[Path, ...]) -> list[Segment]:
    """Consecutive paths of one statement (same ``statement`` param and action)."""
    groups: list[list[Path]] = []
    for p in paths:
        key = (p.param("statement"), p.action)
        if groups and (groups[-1][-1].param("statement"), groups[-1][-1].action) == key \
                and p.start_frame == groups[-1][-1].end_frame + 1:
            groups[-1].append(p)
        else:
            groups.append([p])
    out = []
    for g in groups:
        pts = np.array([g[0].start] + [p.end for p in g], np.float64)
        # knot k is reached at the start frame of path k (the next path starts
        # where this one ends, one frame later); the last at the end frame
        knots = np.array([p.start_frame for p in g] + [g[-1].end_frame], np.float64)
        rep = g[0].param("repeat", 1.0)
        st = g[0].param("statement", -1.0)
        out.append(Segment(int(st) if isinstance(st, float) else -1, g[0].action,
                           g[0].start_frame, g[-1].end_frame, pts, knots,
                           int(rep) if isinstance(rep, float) else 1))
    return out


def _rot2(a: np.ndarray | float, xz: np.ndarray) -> np.ndarray:
    """Turn (x, z) vectors by yaw ``a`` (the same turn as :func:`qyaw`)."""
    c, s = np.cos(a), np.sin(a)
    return np.stack([xz[..., 0] * c + xz[..., 1] * s, -xz[..., 0] * s + xz[..., 1] * c], -1)


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    """Moving average of ``x (N, ...)`` over ``n`` samples.  The ends are padded by
    point reflection (2 x[0] - x[k]), which keeps a steady trend: a trajectory
    moving at constant speed is its own average, with no lag at the ends."""
    if n <= 1 or len(x) < 3:
        return x.copy()
    n = min(n, len(x) - 1)
    pad = np.concatenate([2 * x[:1] - x[n:0:-1], x, 2 * x[-1:] - x[-2:-n - 2:-1]])
    c = np.cumsum(pad, axis=0)
    c = np.concatenate([np.zeros_like(c[:1]), c])
    half = n // 2
    idx = np.arange(len(x)) + n
    return (c[idx + half + 1] - c[idx - half]) / (2 * half + 1)


def _ease(n: int) -> np.ndarray:
    """Blend weights 1 -> 0 over n frames (Kovar's 2p^3 - 3p^2 + 1)."""
    p = (np.arange(n) + 1) / (n + 1)
    return 2 * p ** 3 - 3 * p ** 2 + 1


@dataclass(slots=True)
class _Source:
    """A joined clip sequence at the clips' frame rate."""

    trans: np.ndarray           # (N, J, 3)
    rot: np.ndarray             # (N, J, 4)
    head: np.ndarray            # (N,) smoothed facing
    path: np.ndarray            # (N, 2) smoothed root xz
    dist: np.ndarray            # (N,) arc length of `path`
    last_clip: int


class Synthesiser:
    def __init__(self, db: ClipDatabase, graph: MotionGraph, scale: float, fps: float,
                 config: SynthConfig) -> None:
        self.db, self.graph, self.scale, self.fps, self.cfg = db, graph, scale, fps, config
        self.warnings: list[Diagnostic] = []
        st, sr = standing_pose(db)
        st = st * scale
        st[0, [0, 2]] = 0.0
        self.stand = (st, sr)
        self._warned: set[str] = set()

    # clips ------------------------------------------------------------------
    def _clip(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = self.db.clips[i]
        return c.motion.trans * self.scale, c.motion.rot, facing(self.db.skeleton,
                                                                 c.pos, c.motion.rot)

    def _candidates(self, action: str) -> np.ndarray:
        idx = self.db.indices(action)
        alive = idx[self.graph.alive[idx]]
        return alive if len(alive) else idx

    def _pick(self, action: str, prev: int | None, speed: float | None) -> int:
        cands = self._candidates(action)
        if prev is not None and self.db.clips[prev].action == action:
            succ = self.graph.successors(prev)
            if len(succ):
                cands = succ
        score = np.zeros(len(cands))
        if prev is not None:
            row = self.graph.cost[prev, cands]
            score += row / (np.median(self.graph.cost) + 1e-12)
        if speed is not None and speed > 0:
            sp = np.array([self.db.clips[i].speed * self.scale for i in cands])
            score += self.cfg.speed_weight * np.abs(sp - speed) / speed
        return int(cands[int(np.argmin(score))])      # argmin: first on ties (fixed order)

    def _join(self, clips: list[int]) -> _Source:
        """Join clips end to start, aligned, with blended junctions."""
        ts: list[np.ndarray] = []
        rs: list[np.ndarray] = []
        hs: list[np.ndarray] = []
        nb = max(int(round(self.cfg.blend_seconds * self.db.fps)), 1)
        for k, i in enumerate(clips):
            t, r, h = self._clip(i)
            t, r = t.copy(), r.copy()
            if k == 0:
                t[:, 0, [0, 2]] -= t[0, 0, [0, 2]]
            else:
                # align frame 0 of this clip to one step past the previous last frame
                pt, pr, ph = ts[-1], rs[-1], hs[-1]
                turn = ph[-1] - h[0]
                step = pt[-1, 0, [0, 2]] - pt[-2, 0, [0, 2]] if len(pt) > 1 else 0.0
                xz = _rot2(turn, t[:, 0, [0, 2]] - t[0, 0, [0, 2]])
                t[:, 0, [0, 2]] = xz + pt[-1, 0, [0, 2]] + step
                t[:, 0, 1] += 0.0
                r[:, 0] = qmul(qyaw(turn)[None], r[:, 0])
                h = h + turn
                # blend the joints (and root height) from the previous pose
                n = min(nb, len(t))
                w = _ease(n)
                d = qmul(pr[-1], _conj(r[0]))             # (J, 4) offsets at the seam
                dy = pt[-1, 0, 1] - t[0, 0, 1]
                ident = np.zeros_like(d)
                ident[:, 0] = 1.0
                for p in range(n):
                    off = qslerp(ident, d, w[p])
                    r[p] = qmul(off, r[p])
                    t[p, 0, 1] += dy * w[p]
            ts.append(t)
            rs.append(r)
            hs.append(h)
        trans = np.concatenate(ts)
        rot = np.concatenate(rs)
        head = np.concatenate(hs)
        win = max(int(round(self.cfg.smooth_seconds * self.db.fps)), 1)
        path = _smooth(trans[:, 0, [0, 2]], win)
        head = _smooth(np.unwrap(head), win // 2)
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        dist = np.concatenate([[0.0], np.cumsum(seg)])
        return _Source(trans, rot, head, path, dist, clips[-1])

    # sampling ----------------------------------------------------------------------
    @staticmethod
    def _sample(src: _Source, tau: np.ndarray) -> tuple[np.ndarray, ...]:
        n = len(src.rot)
        tau = np.clip(tau, 0, n - 1)
        a = np.floor(tau).astype(np.int64)
        b = np.minimum(a + 1, n - 1)
        f = tau - a
        trans = src.trans[a] * (1 - f)[:, None, None] + src.trans[b] * f[:, None, None]
        rot = qslerp(src.rot[a], src.rot[b], f[:, None])
        head = src.head[a] * (1 - f) + src.head[b] * f
        path = src.path[a] * (1 - f)[:, None] + src.path[b] * f[:, None]
        return trans, rot, head, path

    # segments ------------------------------------------------------------------------
    def moving(self, seg: Segment, action: str, prev: int | None, height: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        pts = seg.points
        seglen = np.linalg.norm(np.diff(pts[:, [0, 2]], axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seglen)])
        total = float(cum[-1])
        frames = np.arange(seg.start_frame, seg.end_frame + 1, dtype=np.float64)
        s = np.interp(frames, seg.knots, cum)
        seconds = max((seg.end_frame - seg.start_frame) / self.fps, 1e-9)
        speed = total / seconds
        clips = [self._pick(action, prev, speed)]
        covered = self._clip_length(clips[0])
        guard = 0
        while covered < self.cfg.cover * total + height and guard < 10_000:
            clips.append(self._pick(action, clips[-1], speed))
            covered += self._clip_length(clips[-1])
            guard += 1
        # Too slow for the gait (a walk asked to creep): walk at no less than
        # `min_rate` of the clips' own pace, arrive early and stand until the end
        # frame, instead of playing the gait in slow motion (which slides the feet).
        pace = float(np.median([self.db.clips[i].speed for i in clips])) * self.scale
        n = len(frames)
        walk_n = n
        if pace > 0 and speed < self.cfg.min_rate * pace and n > 2:
            walk_n = int(np.clip(math.ceil(total / (self.cfg.min_rate * pace) * self.fps) + 1,
                                 2, n))
            squeeze = (n - 1) / max(walk_n - 1, 1)
            t_walk = seg.start_frame + np.minimum(np.arange(n), walk_n - 1) * squeeze
            s = np.interp(t_walk, seg.knots, cum)
        src = self._join(clips)
        scale_d = src.dist[-1] / max(total, 1e-9) if src.dist[-1] < total else 1.0
        tau = np.interp(s * scale_d, src.dist, np.arange(len(src.dist), dtype=np.float64))
        trans, rot, head_src, spath = self._sample(src, tau)
        # the path's point and smoothed heading at arc length s
        q = np.stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1]),
                      np.interp(s, cum, pts[:, 2])], -1)
        r = self.cfg.turn_radius * height
        ahead = np.stack([np.interp(s + r, cum, pts[:, 0]), np.interp(s + r, cum, pts[:, 2])], -1)
        behind = np.stack([np.interp(s - r, cum, pts[:, 0]), np.interp(s - r, cum, pts[:, 2])], -1)
        v = ahead - behind
        h_path = np.unwrap(np.arctan2(v[:, 0], v[:, 1]))
        sway = _rot2(-head_src, trans[:, 0, [0, 2]] - spath)
        out_t = trans.copy()
        out_t[:, 0, [0, 2]] = q[:, [0, 2]] + _rot2(h_path, sway)
        out_t[:, 0, 1] = trans[:, 0, 1] + q[:, 1]
        out_r = rot.copy()
        out_r[:, 0] = qmul(qyaw(h_path - head_src), rot[:, 0])
        if walk_n < n:                       # arrived early: stand at the end point
            st, sr = self.stand
            end = pts[-1]
            rest = n - walk_n
            out_t[walk_n:] = st[None]
            out_t[walk_n:, 0, 0] = end[0]
            out_t[walk_n:, 0, 2] = end[2]
            out_t[walk_n:, 0, 1] = st[0, 1] + end[1]
            out_r[walk_n:] = np.repeat(sr[None], rest, 0)
            out_r[walk_n:, 0] = qmul(qyaw(h_path[walk_n - 1] - _stand_head(self))[None],
                                     out_r[walk_n:, 0])
            h_path[walk_n:] = h_path[walk_n - 1]
            _blend_seam(out_t, out_r, walk_n, max(int(round(self.cfg.blend_seconds * self.fps)),
                                                  1))
        return out_t, out_r, h_path, src.last_clip

    def _clip_length(self, i: int) -> float:
        c = self.db.clips[i]
        xz = c.motion.root[:, [0, 2]] * self.scale
        win = max(int(round(self.cfg.smooth_seconds * self.db.fps)), 1)
        sm = _smooth(xz, win)
        return float(np.linalg.norm(np.diff(sm, axis=0), axis=1).sum())

    def stationary(self, seg: Segment, action: str | None, prev: int | None, heading: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int | None]:
        n = seg.end_frame - seg.start_frame + 1
        point = seg.points[0]
        if action is None:
            t, r = self.stand
            trans = np.repeat(t[None], n, 0)
            trans[:, 0, 0] += point[0]
            trans[:, 0, 2] += point[2]
            trans[:, 0, 1] += point[1]
            rot = np.repeat(r[None], n, 0)
            rot[:, 0] = qmul(qyaw(heading - _stand_head(self))[None], rot[:, 0])
            return trans, rot, np.full(n, heading), prev
        i = self._pick(action, prev, None)
        t, r, h = self._clip(i)
        m = len(t)
        reps = max(seg.repeat, 1)
        # Play `repeat` times at the clip's own pace, sped up or slowed down (at
        # most 2x either way) to fill the statement's frames; loop beyond that.
        natural = reps * (m - 1)
        needed = max(n - 1, 1) * self.db.fps / self.fps
        rate = min(max(natural / needed, 1 / self.cfg.max_rate), self.cfg.max_rate)
        pos = np.arange(n) * self.db.fps / self.fps * rate
        tau = pos % (m - 1) if m > 1 else np.zeros(n)
        a = np.floor(tau).astype(np.int64)
        b = np.minimum(a + 1, m - 1)
        f = tau - a
        trans = t[a] * (1 - f)[:, None, None] + t[b] * f[:, None, None]
        rot = qslerp(r[a], r[b], f[:, None])
        loops = np.nonzero(np.diff(np.floor(pos / max(m - 1, 1))) > 0)[0] + 1
        nb = max(int(round(self.cfg.blend_seconds * self.fps)), 1)
        for t0 in loops:                     # blend each loop's seam
            _blend_seam(trans, rot, int(t0), nb)
        # in place: remove the clip's travel (its linear drift), keep its sway
        xz0, xz1 = t[0, 0, [0, 2]], t[-1, 0, [0, 2]]
        drift = xz0 + (tau / max(m - 1, 1))[:, None] * (xz1 - xz0)
        turn = heading - h[0]
        trans[:, 0, [0, 2]] = point[[0, 2]] + _rot2(turn, trans[:, 0, [0, 2]] - drift)
        trans[:, 0, 1] += point[1]
        rot[:, 0] = qmul(qyaw(turn)[None], rot[:, 0])
        hh = np.interp(tau, np.arange(m), np.unwrap(h)) + turn
        return trans, rot, hh, i


def _conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _stand_head(s: Synthesiser) -> float:
    from .skeleton import forward_kinematics
    t, r = s.stand
    pos = forward_kinematics(s.db.skeleton, t[None], r[None])
    return float(facing(s.db.skeleton, pos, r[None])[0])


def _blend_seam(trans: np.ndarray, rot: np.ndarray, t0: int, n: int) -> None:
    """Decay the pose difference between frame t0 - 1 and the new frames from t0 on."""
    if t0 <= 0 or t0 >= len(rot):
        return
    n = min(n, len(rot) - t0)
    w = _ease(n)
    d = qmul(rot[t0 - 1], _conj(rot[t0]))
    ident = np.zeros_like(d)
    ident[:, 0] = 1.0
    dy = trans[t0 - 1, 0, 1] - trans[t0, 0, 1]
    for p in range(n):
        rot[t0 + p] = qmul(qslerp(ident, d, w[p]), rot[t0 + p])
        trans[t0 + p, 0, 1] += dy * w[p]


def render_subject(db: ClipDatabase, graph: MotionGraph, doc: Document, subject: int,
                   config: SynthConfig | None = None) -> tuple[Motion, list[Diagnostic]]:
    """The animation of one subject, at the document's fps, skeleton scaled to its height."""
    cfg = config or SynthConfig()
    subj = doc.subject(subject)
    height = subj.body.height
    scale = height / db.height
    synth = Synthesiser(db, graph, scale, doc.fps, cfg)
    skel = db.skeleton.scaled(scale)
    total = doc.frame_count
    jn = skel.size
    trans = np.zeros((total, jn, 3))
    rot = np.zeros((total, jn, 4))
    filled = np.zeros(total, bool)
    segs = segments_of(doc.paths_of(subj.id))
    heading = 0.0
    prev: int | None = None
    nb = max(int(round(cfg.blend_seconds * doc.fps)), 1)
    starts = []
    for seg in segs:
        action = db.resolve(seg.action)
        if action is None and seg.action not in synth._warned:
            synth._warned.add(seg.action)
            synth.warnings.append(warning(
                f"the clip database has no '{seg.action}' clips (it has "
                f"{', '.join(db.actions())}); '{subj.name}' stands instead",
                hint="add clips in a sub-folder of that name, or an alias in clips.toml"))
        if seg.moving:
            if action is None:
                action = db.resolve("walk")
                if action is None:
                    raise MotionError.in_file(db.folder, None, f"no clips to move '{subj.name}' "
                                              f"along a '{seg.action}' path (nor walk clips)")
            t, r, h, prev = synth.moving(seg, action, prev, height)
        else:
            t, r, h, prev = synth.stationary(seg, action, prev, heading)
        a, b = seg.start_frame, seg.end_frame + 1
        trans[a:b], rot[a:b] = t, r
        filled[a:b] = True
        heading = float(h[-1])
        starts.append(a)
    if not segs and total:
        # a subject with no paths at all: it stands at the origin the whole time
        synth.warnings.append(warning(f"'{subj.name}' has no paths; it stands at the origin"))
        st, sr = synth.stand
        trans[:] = st[None]
        trans[:, 0, 0] = 0.0
        trans[:, 0, 2] = 0.0
        rot[:] = sr[None]
        filled[:] = True
    # frames without a statement: stand where the subject is
    _fill_gaps(synth, trans, rot, filled, segs, starts)
    for t0 in sorted(set(starts) | set(_gap_starts(filled))):
        _blend_seam(trans, rot, t0, nb)
    out = Motion(skel, doc.fps, trans, rot)
    if cfg.lock_feet:
        from .footlock import lock_feet
        out = lock_feet(out, height)
    return out, synth.warnings


def _gap_starts(filled: np.ndarray) -> list[int]:
    return [int(i) for i in range(1, len(filled)) if filled[i - 1] != filled[i]]


def _fill_gaps(synth: Synthesiser, trans: np.ndarray, rot: np.ndarray, filled: np.ndarray,
               segs: list[Segment], starts: list[int]) -> None:
    total = len(filled)
    if filled.all() or not segs:
        return
    stand_t, stand_r = synth.stand
    h0 = _stand_head(synth)
    i = 0
    while i < total:
        if filled[i]:
            i += 1
            continue
        j = i
        while j < total and not filled[j]:
            j += 1
        # where: the end of the segment before, else the start of the one after
        ref = i - 1 if i > 0 else j
        x, z = trans[ref, 0, 0], trans[ref, 0, 2]
        hv = qrot(rot[ref, 0], np.array([0.0, 0.0, 1.0]))
        heading = math.atan2(hv[0], hv[2])
        ground = _ground_of(segs, ref)
        t = np.repeat(stand_t[None], j - i, 0)
        t[:, 0, 0] = x
        t[:, 0, 2] = z
        t[:, 0, 1] = stand_t[0, 1] + ground
        r = np.repeat(stand_r[None], j - i, 0)
        r[:, 0] = qmul(qyaw(heading - h0)[None], r[:, 0])
        trans[i:j], rot[i:j] = t, r
        i = j


def _ground_of(segs: list[Segment], frame: int) -> float:
    best = segs[0]
    for s in segs:
        if s.start_frame <= frame:
            best = s
    return float(best.points[-1, 1] if frame >= best.end_frame else best.points[0, 1])
