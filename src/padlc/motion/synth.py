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

The tangent is smoothed over the subject's whole walk, not one statement's
polyline: consecutive moving statements that continue one another (the next
starts on the frame after, where the last one ended) form a *chain*, and the
heading at arc length s is the mean direction of the chain's legs over
``[s - r, s + r]`` (``r = turn_radius * height``), so a corner between two
statements is rounded exactly as one inside a statement.  The mean is taken
of the legs' unwrapped angles, not of their vectors, so a path that doubles
back turns through 180 degrees (to the side of the shorter turn) instead of
flipping where its vectors cancel.  Then the heading of the whole timeline is
held to ``max_turn_rate`` degrees per second: where it would change faster (a
sharp corner at speed, a walk starting off in a new direction after standing,
waving or a gap), the turn is spread over more frames, centred on the
corner, so the body turns in place or through the corner instead of popping.
In-place actions keep their own turning (a spin stays a spin); only the
change of direction between them and what comes before or after is spread.
The body turns about the point of the path it stands on, so the root stays
as close to the path as before.

A *stationary* segment plays its action in place ``repeat`` times, time-scaled
to its frames; frames without a statement (and actions the database lacks)
hold a standing pose.  Where segments meet, the difference between the last
pose and the new one is decayed over ``blend_seconds`` (an ease-out weight
on a slerp of every joint rotation, and on the root height), never a pop.

Every frame where the output switches from one source to another (a clip
join inside a statement, an in-place clip looping, an early arrival standing,
a statement or a gap starting) is listed in the result's ``joins``
(:class:`SynthMotion`), for the quality report to look for pops there.

Glossary: ``tau`` float source frame index; ``s (T,)`` arc length wanted per
output frame; headings are radians about +Y (0 = facing +Z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import DEFAULT, RenderConfig
from ..errors import Diagnostic, MotionError, warning
from ..pcal import Document, Path
from .database import ClipDatabase, facing, standing_pose
from .graph import MotionGraph
from .skeleton import Motion, qmul, qslerp, qyaw


@dataclass(frozen=True, slots=True, eq=False)
class SynthMotion(Motion):
    """A rendered :class:`Motion` that knows where the synthesiser switched source:
    ``joins`` are the frames ``t`` (ascending) for which the step ``t - 1 -> t``
    crosses a clip join, a loop of an in-place clip, the start of a standing
    pose, or the start of a statement or a gap."""

    joins: tuple[int, ...] = ()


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


def _wrap(a: np.ndarray | float) -> np.ndarray:
    """Angles in [-pi, pi)."""
    return (np.asarray(a, dtype=np.float64) + math.pi) % (2 * math.pi) - math.pi


def path_heading(xz: np.ndarray, s: np.ndarray, r: float) -> np.ndarray:
    """``(n,)`` heading (radians, unwrapped) of the polyline ``xz (m, 2)`` at arc
    lengths ``s (n,)``: the mean of its legs' directions over ``[s - r, s + r]``.

    The legs' angles are unwrapped along the polyline (each corner the shorter
    turn; a reversal turns by +-180 degrees) and averaged weighted by arc
    length, the first and last leg extended beyond the ends; zero-length legs
    count for nothing.  A corner of angle a is thus rounded into a turn at a
    steady a / (2 r) radians per unit of arc length.
    """
    s = np.asarray(s, dtype=np.float64)
    d = np.diff(np.asarray(xz, dtype=np.float64), axis=0)
    length = np.linalg.norm(d, axis=1)
    keep = length > 1e-9
    if not keep.any():
        return np.zeros(len(s))
    theta = np.zeros(len(length))
    theta[keep] = np.unwrap(np.arctan2(d[keep, 0], d[keep, 1]))
    first, last = theta[keep][0], theta[keep][-1]
    cum = np.concatenate([[0.0], np.cumsum(length)])
    area = np.concatenate([[0.0], np.cumsum(theta * length)])

    def integral(x: np.ndarray) -> np.ndarray:
        return (np.interp(x, cum, area) + np.minimum(x, 0.0) * first
                + np.maximum(x - cum[-1], 0.0) * last)

    r = max(float(r), 1e-6)
    return (integral(s + r) - integral(s - r)) / (2 * r)


def _rate_pass(x: np.ndarray, rate: float, backward: bool) -> np.ndarray:
    out = x.copy()
    idx = range(len(x) - 2, -1, -1) if backward else range(1, len(x))
    step = 1 if backward else -1
    for i in idx:
        prev = out[i + step]
        out[i] = prev + min(max(x[i] - prev, -rate), rate)
    return out


def limit_rate(x: np.ndarray, rate: float) -> np.ndarray:
    """``x (n,)`` held to changes of at most ``rate`` per sample, centred in time.

    A forward and a backward rate-limited pass are averaged (the result changes
    no faster than the rate, and is ``x`` itself where ``x`` changes no faster,
    away from where it does); done at
    twice the rate and again at the rate, an isolated jump of size a becomes a
    ramp at the full rate over a / rate samples centred on the jump, while a
    sustained faster change is held to the rate.
    """
    x = np.asarray(x, dtype=np.float64)
    if len(x) < 2 or not rate > 0 or not math.isfinite(rate):
        return x.copy()
    for r in (2 * rate, rate):
        x = 0.5 * (_rate_pass(x, r, False) + _rate_pass(x, r, True))
    return x


@dataclass(slots=True, eq=False)
class _Piece:
    """One segment's synthesised frames and what the timeline needs to know."""

    trans: np.ndarray           # (n, J, 3)
    rot: np.ndarray             # (n, J, 4)
    head: np.ndarray            # (n,) the heading the frames were given
    last_clip: int | None
    pivot: np.ndarray           # (n, 2) the point the body turns about (on the path)
    steer: bool                 # the heading follows the path (False: in place)
    joins: list[int]            # frames of the piece (offsets) that start a new source
    tempo: float = 1.0          # how much faster than their own pace the clips play


@dataclass(slots=True)
class _Source:
    """A joined clip sequence at the clips' frame rate."""

    trans: np.ndarray           # (N, J, 3)
    rot: np.ndarray             # (N, J, 4)
    head: np.ndarray            # (N,) smoothed facing
    path: np.ndarray            # (N, 2) smoothed root xz
    dist: np.ndarray            # (N,) arc length of `path`
    last_clip: int
    starts: tuple[int, ...] = ()    # source frames where clips 2, 3, ... begin


class Synthesiser:
    def __init__(self, db: ClipDatabase, graph: MotionGraph, scale: float, fps: float,
                 config: RenderConfig) -> None:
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
        starts = tuple(int(v) for v in np.cumsum([len(x) for x in ts])[:-1])
        return _Source(trans, rot, head, path, dist, clips[-1], starts)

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
    def moving(self, seg: Segment, action: str, prev: int | None, height: float,
               chain: tuple[np.ndarray, float] | None = None) -> _Piece:
        """Walk ``seg`` with clips of ``action``.  ``chain``: the x, z polyline of
        the chain of statements ``seg`` belongs to and the arc length at which
        ``seg`` starts on it (default: its own polyline), for the heading."""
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
        # Clips that barely travel (a mislabelled idle in walk/) would need
        # thousands of clips to cover the path: never join more source frames
        # than a few times the statement's own; the time warp stretches them.
        budget = 4 * len(frames) + 2 * self.db.fps
        used = self.db.clips[clips[0]].frames
        while covered < self.cfg.cover * total + height and used < budget:
            clips.append(self._pick(action, clips[-1], speed))
            covered += self._clip_length(clips[-1])
            used += self.db.clips[clips[-1]].frames
        if covered < 0.5 * total and not any("hardly travel" in w.message
                                             for w in self.warnings):
            self.warnings.append(warning(
                f"the '{action}' clips hardly travel ({covered:.1f} units for a "
                f"{total:.1f}-unit path): the character slides along it",
                hint="put travelling clips in that action's folder"))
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
        cxz, off = chain if chain is not None else (pts[:, [0, 2]], 0.0)
        h_path = path_heading(cxz, s + off, r)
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
        # the output frames whose step crosses into a new clip of the joined source
        joins = [int(np.searchsorted(tau, j, side="left")) for j in src.starts]
        joins = [t for t in joins if 0 < t < walk_n]
        if walk_n < n:
            joins.append(walk_n)
        tempo = speed / pace if pace > 0 and walk_n == n else 1.0
        return _Piece(out_t, out_r, h_path, src.last_clip, q[:, [0, 2]].copy(), True, joins,
                      tempo)

    def _clip_length(self, i: int) -> float:
        c = self.db.clips[i]
        xz = c.motion.root[:, [0, 2]] * self.scale
        win = max(int(round(self.cfg.smooth_seconds * self.db.fps)), 1)
        sm = _smooth(xz, win)
        return float(np.linalg.norm(np.diff(sm, axis=0), axis=1).sum())

    def stationary(self, seg: Segment, action: str | None, prev: int | None, heading: float
                   ) -> _Piece:
        n = seg.end_frame - seg.start_frame + 1
        point = seg.points[0]
        pivot = np.repeat(point[None, [0, 2]], n, 0)
        if action is None:
            t, r = self.stand
            trans = np.repeat(t[None], n, 0)
            trans[:, 0, 0] += point[0]
            trans[:, 0, 2] += point[2]
            trans[:, 0, 1] += point[1]
            rot = np.repeat(r[None], n, 0)
            rot[:, 0] = qmul(qyaw(heading - _stand_head(self))[None], rot[:, 0])
            return _Piece(trans, rot, np.full(n, heading), prev, pivot, False, [])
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
        return _Piece(trans, rot, hh, i, pivot, False, [int(t0) for t0 in loops], rate)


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
                   config: RenderConfig | None = None) -> tuple[SynthMotion, list[Diagnostic]]:
    """The animation of one subject, at the document's fps, skeleton scaled to its height.

    The motion is a :class:`SynthMotion`: its ``joins`` list every frame where a
    new source starts (see the module notes)."""
    cfg = config or DEFAULT.render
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
    head = np.zeros(total)                  # the heading each frame was given
    pivot = np.zeros((total, 2))            # the point each frame turns about
    steer = np.zeros(total, bool)           # frames whose heading follows the path
    joins: set[int] = set()
    segs = segments_of(doc.paths_of(subj.id))
    chains = _chains(segs)
    heading = 0.0
    prev: int | None = None
    nb = max(int(round(cfg.blend_seconds * doc.fps)), 1)
    starts = []
    tempo = 1.0
    for seg, chain in zip(segs, chains, strict=True):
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
            piece = synth.moving(seg, action, prev, height, chain)
        else:
            piece = synth.stationary(seg, action, prev, heading)
        prev = piece.last_clip
        a, b = seg.start_frame, seg.end_frame + 1
        trans[a:b], rot[a:b] = piece.trans, piece.rot
        head[a:b], pivot[a:b], steer[a:b] = piece.head, piece.pivot, piece.steer
        joins.update(a + j for j in piece.joins)
        filled[a:b] = True
        heading = float(piece.head[-1])
        tempo = max(tempo, piece.tempo)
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
    gaps = _gap_starts(filled)
    _fill_gaps(synth, trans, rot, filled, segs, head, pivot)
    seams = sorted(set(starts) | set(gaps))
    if segs and cfg.max_turn_rate > 0:
        _turn_smoothly(trans, rot, head, pivot, steer, seams, _cuts(segs),
                       math.radians(cfg.max_turn_rate) / doc.fps, nb)
    for t0 in seams:
        _blend_seam(trans, rot, t0, nb)
    joins.update(seams)
    out = Motion(skel, doc.fps, trans, rot)
    if cfg.lock_feet:
        from .footlock import lock_feet
        # A gait played faster than its clips swings its feet in fewer frames:
        # blending into and out of a pin over the clips' own 0.15 s would eat
        # into the swing and let the foot go in one frame (a pop).  The blend
        # follows the fastest tempo of the subject's statements.
        lock_blend = max(int(round(cfg.lock_blend_seconds * doc.fps / max(tempo, 1.0))), 2)
        out = lock_feet(out, height, blend=lock_blend, config=cfg)
    marks = tuple(sorted(t for t in joins if 0 < t < total))
    return SynthMotion(out.skeleton, out.fps, out.trans, out.rot, marks), synth.warnings


def _continues(a: Segment, b: Segment) -> bool:
    """``b`` starts where ``a`` ended (x, z)."""
    return bool(np.hypot(*(b.points[0, [0, 2]] - a.points[-1, [0, 2]])) <= 1e-6)


def _cuts(segs: list[Segment]) -> list[int]:
    """Start frames of the segments that start away from where the one before ended."""
    return [b.start_frame for a, b in zip(segs, segs[1:], strict=False) if not _continues(a, b)]


def _chains(segs: list[Segment]) -> list[tuple[np.ndarray, float] | None]:
    """For each moving segment, the x, z polyline of its chain (the consecutive
    moving segments, each starting on the frame after the one before and where
    it ended) and the arc length at which the segment starts on it; None for
    the others."""
    out: list[tuple[np.ndarray, float] | None] = [None] * len(segs)
    i = 0
    while i < len(segs):
        if not segs[i].moving:
            i += 1
            continue
        j = i + 1
        while j < len(segs) and segs[j].moving \
                and segs[j].start_frame == segs[j - 1].end_frame + 1 \
                and _continues(segs[j - 1], segs[j]):
            j += 1
        parts = [segs[i].points[:, [0, 2]]] + [segs[k].points[1:, [0, 2]] for k in range(i + 1, j)]
        xz = np.concatenate(parts)
        off = 0.0
        for k in range(i, j):
            out[k] = (xz, off)
            off += float(np.linalg.norm(np.diff(segs[k].points[:, [0, 2]], axis=0), axis=1).sum())
        i = j
    return out


def _turn_smoothly(trans: np.ndarray, rot: np.ndarray, head: np.ndarray, pivot: np.ndarray,
                   steer: np.ndarray, seams: list[int], cuts: list[int], rate: float,
                   smooth: int) -> None:
    """Hold the timeline's heading to ``rate`` radians per frame (in place).

    The *steered* heading follows ``head`` on moving frames and across each seam
    (by the shorter turn) and holds still over in-place frames, whose own
    turning (a spin) is theirs to keep.  It is rate-limited (:func:`limit_rate`)
    and eased over ``smooth`` frames between cuts, and each frame turned by the
    difference about its ``pivot``.
    """
    n = len(head)
    if n < 2:
        return
    seam = np.zeros(n, bool)
    seam[[t for t in seams if 0 < t < n]] = True
    d = np.diff(head)
    inc = np.where(seam[1:], _wrap(d), np.where(steer[1:], d, 0.0))
    want = head[0] + np.concatenate([[0.0], np.cumsum(inc)])
    got = want.copy()
    bounds = [0] + sorted(t for t in set(cuts) if 0 < t < n) + [n]
    for a, b in zip(bounds, bounds[1:], strict=False):
        if b - a > 1:
            got[a:b] = _smooth(limit_rate(want[a:b], rate), smooth)
    turn = got - want
    idx = np.nonzero(np.abs(turn) > 1e-12)[0]
    if len(idx) == 0:
        return
    c = turn[idx]
    rot[idx, 0] = qmul(qyaw(c), rot[idx, 0])
    rel = trans[idx, 0][:, [0, 2]] - pivot[idx]
    xz = pivot[idx] + _rot2(c, rel)
    trans[idx, 0, 0] = xz[:, 0]
    trans[idx, 0, 2] = xz[:, 1]


def _gap_starts(filled: np.ndarray) -> list[int]:
    return [int(i) for i in range(1, len(filled)) if filled[i - 1] != filled[i]]


def _fill_gaps(synth: Synthesiser, trans: np.ndarray, rot: np.ndarray, filled: np.ndarray,
               segs: list[Segment], head: np.ndarray, pivot: np.ndarray) -> None:
    """Frames without a statement stand where the subject is (the end of the
    segment before, else the start of the one after), facing the way it was
    given there; ``head`` and ``pivot`` are filled in for them."""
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
        heading = float(head[ref])
        ground = _ground_of(segs, ref)
        t = np.repeat(stand_t[None], j - i, 0)
        t[:, 0, 0] = x
        t[:, 0, 2] = z
        t[:, 0, 1] = stand_t[0, 1] + ground
        r = np.repeat(stand_r[None], j - i, 0)
        r[:, 0] = qmul(qyaw(heading - h0)[None], r[:, 0])
        trans[i:j], rot[i:j] = t, r
        head[i:j] = heading
        pivot[i:j] = (x, z)
        i = j


def _ground_of(segs: list[Segment], frame: int) -> float:
    best = segs[0]
    for s in segs:
        if s.start_frame <= frame:
            best = s
    return float(best.points[-1, 1] if frame >= best.end_frame else best.points[0, 1])
