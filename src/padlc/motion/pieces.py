"""One segment's frames from the clips: a walk along its path, or an action in place.

:class:`Synthesiser` makes a :class:`Piece` of each segment of a subject
(:mod:`padlc.motion.segments`); :func:`padlc.motion.synth.render_subject` lays
the pieces on the subject's timeline.

A *moving* segment walks the motion graph of its action from the best entry
clip, choosing at each step the successor with the lowest transition cost plus
speed mismatch, until the clips cover the path's length.  The clips are joined
end to start (each aligned to the previous clip's last root position and
heading) and the joints are blended across each junction.

The joined source is then *time-warped* so that its travelled distance
follows the path's own timing: output frame t plays source time tau(t) with
d_src(tau) = s(t), where s(t) is the arc length the PCAL paths ask for at
frame t.  The root is placed on the path at s(t), plus the clip's own sway
turned into the path's direction, and the body turns with the path's
tangent, smoothed over a fraction of the body height
(:func:`padlc.motion.heading.path_heading`) so that corners are rounded into
turns instead of snapped.  Because the source plays exactly as far as the
root moves, the stride matches the travel and the feet do not skate on
straight runs.  Each path therefore ends on its end frame.

A *stationary* segment plays its action in place ``repeat`` times, time-scaled
to its frames; standing (an ``idle``/``stand`` segment, an action the database
lacks, an early arrival) plays the database's idle material at its own pace
(:mod:`padlc.motion.idle`), never a held frame.  Seams inside a piece (an
in-place clip looping, an early arrival standing) are blended with
:func:`blend_seam`: the difference between the last pose and the new one is
decayed over ``blend_seconds`` (an ease-out weight on a slerp of every joint
rotation, and on the root height), never a pop.

Glossary: ``tau`` float source frame index; ``s (n,)`` arc length wanted per
output frame; headings are radians about +Y (0 = facing +Z); ``trans (n, J, 3)``
and ``rot (n, J, 4)`` joint translations and rotations (quaternions w, x, y, z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..arrays import Floats, Ints, Points2, Positions, Quats
from ..config import RenderConfig
from ..errors import Diagnostic, MotionError, warning
from .database import ClipDatabase, facing, standing_pose
from .graph import MotionGraph
from .heading import path_heading, smooth, smooth_curve, turn_xz
from .idle import idle_frames, idle_of, idle_tau
from .provenance import CLIP, EARLY, HOLD, IDLE, MISSING, STATEMENT, Track
from .segments import Segment
from .skeleton import forward_kinematics, qconj, qmul, qslerp, qyaw
from .stride import stride_ratio, sway_scale


class MovingMaker(Protocol):
    """Another way to make a moving segment's piece (motion matching,
    :class:`padlc.motion.matching.Matcher`; chosen by :mod:`padlc.motion.synth`)."""

    def moving(self, seg: Segment, action: str, prev: int | None, height: float,
               chain: tuple[Points2, float] | None = None) -> Piece: ...


def ease(n: int) -> Floats:
    """Blend weights 1 -> 0 over n frames (Kovar's 2p^3 - 3p^2 + 1)."""
    p = (np.arange(n) + 1) / (n + 1)
    return 2 * p ** 3 - 3 * p ** 2 + 1


@dataclass(slots=True, eq=False)
class Piece:
    """One segment's synthesised frames and what the timeline needs to know."""

    trans: Positions            # (n, J, 3)
    rot: Quats                  # (n, J, 4)
    head: Floats                # (n,) the heading the frames were given
    last_clip: int | None
    pivot: Points2              # (n, 2) the point the body turns about (on the path)
    steer: bool                 # the heading follows the path (False: in place)
    joins: list[int]            # frames of the piece (offsets) that start a new source
    tempo: float = 1.0          # how much faster than their own pace the clips play
    rates: Floats | None = None     # (n,) source seconds played per second; None: unknown
    provenance: Track | None = None     # (n,) the source of each frame
    # (n,) the body's travel over the clip's, per frame (1: steps as captured; below
    # 1 a start or stop, above 1 a path faster than the clips at their top rate):
    # :mod:`padlc.motion.stride` scales the steps by it; None: as captured
    stride: Floats | None = None
    # how far the played clips' own root paths travel over the piece, in output units
    # (None: not known); under half the path's length the clips hardly travel
    covered: float | None = None


@dataclass(slots=True)
class _Source:
    """A joined clip sequence at the clips' frame rate."""

    trans: Positions            # (N, J, 3)
    rot: Quats                  # (N, J, 4)
    head: Floats                # (N,) smoothed facing
    path: Points2               # (N, 2) smoothed root xz
    dist: Floats                # (N,) arc length of `path`
    last_clip: int
    starts: tuple[int, ...] = ()    # source frames where clips 2, 3, ... begin
    track: Track | None = None      # (N,) which clip and frame each source frame is


#: A clip joined after another is entered within its first this many seconds, at
#: the pose nearest the other's last (:meth:`Synthesiser._entry`); joint velocities
#: count as the moves they make in ENTRY_VELOCITY seconds.
ENTRY_SECONDS = 1.2
ENTRY_VELOCITY = 0.1


class Synthesiser:
    """The pieces of one subject: clips of ``db`` scaled by ``scale``, played at
    ``fps``.  ``warnings`` collects what it had to make up (an action the
    database lacks, clips that hardly travel), each said once."""

    def __init__(self, db: ClipDatabase, graph: MotionGraph, scale: float, fps: float,
                 config: RenderConfig, maker: MovingMaker | None = None) -> None:
        self.db, self.graph, self.scale, self.fps, self.cfg = db, graph, scale, fps, config
        self.warnings: list[Diagnostic] = []
        st, sr = standing_pose(db)
        st = st * scale
        st[0, [0, 2]] = 0.0
        self.stand = (st, sr)          # (J, 3), (J, 4): the standing pose at the origin
        self._warned: set[str] = set()
        self._loop_cache: dict[int, bool] = {}
        self._steady_cache: dict[int, tuple[int, int]] = {}
        self._entry_cache: dict[tuple[int, int], int] = {}
        self._maker = maker             # moving segments made another way (None: the graph)

    def idle_frames(self, n: int, point: Floats, heading: float
                    ) -> tuple[Positions, Quats, Floats]:
        """``n`` frames standing at ``point (3,)`` facing ``heading``: the
        database's idle material (:mod:`padlc.motion.idle`), at its own pace."""
        return idle_frames(idle_of(self.db), n, self.db.fps / self.fps, self.scale, point,
                           heading)

    def idle_track(self, n: int, why: int) -> Track:
        """The source of :meth:`idle_frames`' ``n`` frames (``why``: why it stands)."""
        idle = idle_of(self.db)
        tau = idle_tau(len(idle.rot), n, self.db.fps / self.fps, idle.cyclic)
        if idle.clip < 0:
            return Track.of(HOLD, why, -1, np.full(n, np.nan))
        return Track.of(IDLE, why, idle.clip, idle.first + tau)

    def stand_heading(self) -> float:
        """The heading of the standing pose (radians)."""
        t, r = self.stand
        pos = forward_kinematics(self.db.skeleton, t[None], r[None])
        return float(facing(self.db.skeleton, pos, r[None])[0])

    def piece(self, seg: Segment, who: str, prev: int | None, heading: float, height: float,
              chain: tuple[Points2, float] | None) -> Piece:
        """``seg``'s frames for the subject ``who`` (``height`` tall): walked if it
        moves (with walk clips if its action has none), else played in place
        (standing if its action has no clips) facing ``heading``.  ``prev``: the
        clip the piece before ended on."""
        db = self.db
        action = db.resolve(seg.action)
        standing = seg.action in ("stand", "idle")       # the planner's waits among them
        if action is None and seg.action not in self._warned and not standing:
            self._warned.add(seg.action)
            self.warnings.append(warning(
                f"the clip database has no '{seg.action}' clips (it has "
                f"{', '.join(db.actions())}); '{who}' stands instead, playing "
                f"{idle_of(db).source}",
                hint="add clips in a sub-folder of that name, or an alias in clips.toml"))
        if not seg.moving:
            return self.stationary(seg, action, prev, heading, who)
        if action is None:
            action = db.resolve("walk")
            if action is None:
                raise MotionError.in_file(db.folder, None, f"no clips to move '{who}' "
                                          f"along a '{seg.action}' path (nor walk clips)")
            piece = self.moving(seg, action, prev, height, chain)
            if piece.provenance is not None:     # walk clips in place of the action's
                piece.provenance.why[piece.provenance.kind == CLIP] = MISSING
            return piece
        return self.moving(seg, action, prev, height, chain)

    # clips ------------------------------------------------------------------
    def _clip(self, i: int) -> tuple[Positions, Quats, Floats]:
        c = self.db.clips[i]
        return c.motion.trans * self.scale, c.motion.rot, facing(self.db.skeleton,
                                                                 c.pos, c.motion.rot)

    def _candidates(self, action: str) -> Ints:
        idx = self.db.indices(action)
        alive = idx[self.graph.alive[idx]]
        return alive if len(alive) else idx

    def _pick(self, action: str, prev: int | None, speed: float | None) -> int:
        """The clip of ``action`` to play after ``prev`` (None: none) at ``speed``
        (units/s; None: any), among the action's clips, or the graph's successors of
        ``prev`` if it is of the same action: the lowest transition cost (over the
        database's median) plus ``speed_weight`` times the speed mismatch
        ``|log(clip speed / speed)|`` (how far from 1x the clip would play; a clip
        played at 1.25x and one at 0.8x mismatch alike).  After a clip that loops (its
        last frame is its first pose one cycle on: a gait's cycle, such as the built-in
        library's variants, which all start at a left heel strike), any loop of the
        action may follow, itself included, at its cost in the graph: the transition
        cost grows with the clips' own motion, so the graph keeps few edges out of the
        faster variants (none back into themselves), and a gait could not change to
        the pace of the next statement."""
        cands = self._candidates(action)
        if prev is not None and self.db.clips[prev].action == action:
            succ = self.graph.successors(prev)
            if self._loops(prev):          # any loop of the action, itself included
                idx = self._candidates(action)
                succ = np.union1d(succ, [i for i in idx if self._loops(int(i))])
            if len(succ):
                cands = succ
        score = np.zeros(len(cands))
        if prev is not None:
            row = self.graph.cost[prev, cands]
            score += row / (np.median(self.graph.cost) + 1e-12)
        if speed is not None and speed > 0:
            sp = np.array([self.db.clips[i].speed * self.scale for i in cands])
            score += self.cfg.speed_weight * np.abs(np.log(np.maximum(sp, 1e-9) / speed))
        return int(cands[int(np.argmin(score))])      # argmin: first on ties (fixed order)

    def _loops(self, i: int) -> bool:
        """Whether clip ``i``'s last frame is its first pose (about the root, within
        0.1% of the body's extent): a cycle, which joins itself seamlessly."""
        if i not in self._loop_cache:
            pos = self.db.clips[i].pos
            rel = pos[[0, -1]] - pos[[0, -1], :1]
            extent = float(np.ptp(pos[0, :, 1])) or 1.0
            self._loop_cache[i] = bool(len(pos) > 2 and
                                       np.abs(rel[1] - rel[0]).max() <= 1e-3 * extent)
        return self._loop_cache[i]

    def _join(self, clips: list[int]) -> _Source:
        """Join clips end to start, aligned, with blended junctions."""
        ts: list[Positions] = []
        rs: list[Quats] = []
        hs: list[Floats] = []
        tracks: list[Track] = []
        nb = max(int(round(self.cfg.blend_seconds * self.db.fps)), 1)
        first = 0                           # the first frame played of the clip before
        for k, i in enumerate(clips):
            t, r, h = self._clip(i)
            a, b = self._steady(i)
            after_loop = k > 0 and self._loops(clips[k - 1]) and len(ts[-1]) > 2 \
                and self._steady(clips[k - 1]) == (0, self.db.clips[clips[k - 1]].frames)
            if k > 0 and not after_loop:
                a += self._entry(clips[k - 1], i)     # the pose nearest the one before
            t, r, h = t[a:b].copy(), r[a:b].copy(), h[a:b]
            tracks.append(Track.of(CLIP, 0, i, np.arange(a, b, dtype=np.float64)))
            prev_first, first = first, a
            if k == 0:
                t[:, 0, [0, 2]] -= t[0, 0, [0, 2]]
            elif after_loop:
                # After a loop, whose last frame is its first pose one cycle on, this
                # clip's frame 0 takes the place of that last frame (played once, not
                # twice: a repeated pose is a one-frame hitch in every joint), and
                # blends from its pose (none at all where a clip loops into itself).
                pt, pr, ph = ts[-1], rs[-1], hs[-1]
                ts[-1], rs[-1], hs[-1] = pt[:-1], pr[:-1], ph[:-1]
                tracks[-2] = tracks[-2].first(len(pt) - 1)
                turn = ph[-1] - h[0]
                xz = turn_xz(turn, t[:, 0, [0, 2]] - t[0, 0, [0, 2]])
                t[:, 0, [0, 2]] = xz + pt[-1, 0, [0, 2]]
                r[:, 0] = qmul(qyaw(turn)[None], r[:, 0])
                h = h + turn
                n = min(nb, len(t))
                w = ease(n)
                d = qmul(pr[-1], qconj(r[0]))
                dy = pt[-1, 0, 1] - t[0, 0, 1]
            else:
                # align frame 0 of this clip to one step past the previous last frame
                pt, pr, ph = ts[-1], rs[-1], hs[-1]
                turn = ph[-1] - h[0]
                step = pt[-1, 0, [0, 2]] - pt[-2, 0, [0, 2]] if len(pt) > 1 else 0.0
                xz = turn_xz(turn, t[:, 0, [0, 2]] - t[0, 0, [0, 2]])
                t[:, 0, [0, 2]] = xz + pt[-1, 0, [0, 2]] + step
                r[:, 0] = qmul(qyaw(turn)[None], r[:, 0])
                h = h + turn
                n = min(nb, len(t))
                w = ease(n)
                d = qmul(pr[-1], qconj(r[0]))             # (J, 4) offsets at the seam
                dy = pt[-1, 0, 1] - t[0, 0, 1]
            if k > 0:
                # blend the joints (and root height) from the previous pose
                ident = np.zeros_like(d)
                ident[:, 0] = 1.0
                for p in range(n):
                    off = qslerp(ident, d, w[p])
                    r[p] = qmul(off, r[p])
                    t[p, 0, 1] += dy * w[p]
                # (the previous clip's last frame, in its own frames: its stretch may
                # start later than its frame 0, _steady, _entry)
                tracks[-1].junction(n, w, clips[k - 1], float(prev_first + len(pr) - 1))
            ts.append(t)
            rs.append(r)
            hs.append(h)
        trans = np.concatenate(ts)
        rot = np.concatenate(rs)
        head = np.concatenate(hs)
        win = max(int(round(self.cfg.smooth_seconds * self.db.fps)), 1)
        path = smooth_curve(trans[:, 0, [0, 2]], win)
        head = smooth(np.unwrap(head), win // 2)
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        dist = np.concatenate([[0.0], np.cumsum(seg)])
        starts = tuple(int(v) for v in np.cumsum([len(x) for x in ts])[:-1])
        return _Source(trans, rot, head, path, dist, clips[-1], starts, Track.concat(tracks))

    # sampling ----------------------------------------------------------------------
    @staticmethod
    def _sample(src: _Source, tau: Floats) -> tuple[Positions, Quats, Floats, Points2]:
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

    def _travels(self, action: str, covered: float, total: float) -> None:
        """Warn (once) where the clips played for a ``total``-unit path travel less
        than half of it (``covered`` units): a mislabelled idle in walk/."""
        if covered < 0.5 * total and not any("hardly travel" in w.message
                                             for w in self.warnings):
            self.warnings.append(warning(
                f"the '{action}' clips hardly travel ({covered:.1f} units for a "
                f"{total:.1f}-unit path): the character slides along it",
                hint="put travelling clips in that action's folder"))

    # segments ------------------------------------------------------------------------
    def moving(self, seg: Segment, action: str, prev: int | None, height: float,
               chain: tuple[Points2, float] | None = None) -> Piece:
        """Walk ``seg`` with clips of ``action``.  ``chain``: the x, z polyline of
        the chain of statements ``seg`` belongs to and the arc length at which
        ``seg`` starts on it (default: its own polyline), for the heading.
        With a ``maker`` (motion matching, :mod:`padlc.motion.matching`), it makes
        the piece instead."""
        pts = seg.points
        seglen = np.linalg.norm(np.diff(pts[:, [0, 2]], axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seglen)])
        total = float(cum[-1])
        if self._maker is not None:
            piece = self._maker.moving(seg, action, prev, height, chain)
            if piece.covered is not None:
                self._travels(action, piece.covered, total)
            return piece
        frames = np.arange(seg.start_frame, seg.end_frame + 1, dtype=np.float64)
        s = np.interp(frames, seg.knots, cum)
        seconds = max((seg.end_frame - seg.start_frame) / self.fps, 1e-9)
        speed = total / seconds
        # the gait's variant is chosen for the speed the path holds, not its mean
        cruise = cruise_speed(s, self.fps)
        clips = [self._pick(action, prev, cruise)]
        covered = self._clip_length(clips[0])
        # Clips that barely travel (a mislabelled idle in walk/) would need
        # thousands of clips to cover the path: never join more source frames
        # than a few times the statement's own (in source frames: a 120 fps take
        # has four for each of a 30 fps render's); the time warp stretches them.
        budget = 4 * len(frames) * self.db.fps / self.fps + 2 * self.db.fps
        used = self.db.clips[clips[0]].frames
        while covered < self.cfg.cover * total + height and used < budget:
            clips.append(self._pick(action, clips[-1], cruise))
            covered += self._clip_length(clips[-1])
            used += self.db.clips[clips[-1]].frames
        self._travels(action, covered, total)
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
        tau = self._warp(src, s, walk_n, total)
        floor = self.cfg.min_play_rate * self.db.fps / self.fps
        while floor > 0 and tau[-1] >= len(src.rot) - 1 and used < budget:
            # the rate floor plays more source than the travel: more clips
            clips.append(self._pick(action, clips[-1], cruise))
            used += self.db.clips[clips[-1]].frames
            src = self._join(clips)
            tau = self._warp(src, s, walk_n, total)
        trans, rot, head_src, spath = self._sample(src, tau)
        track = src.track.sample(tau) if src.track is not None else None
        # the path's point and smoothed heading at arc length s
        q = np.stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1]),
                      np.interp(s, cum, pts[:, 2])], -1)
        r = self.cfg.turn_radius * height
        cxz, off = chain if chain is not None else (pts[:, [0, 2]], 0.0)
        h_path = path_heading(cxz, s + off, r)
        sway = turn_xz(-head_src, trans[:, 0, [0, 2]] - spath)
        if self.cfg.calm_sway and len(tau) > 1:         # (played faster than captured)
            sway = sway * sway_scale(np.gradient(tau) * self.fps / self.db.fps, self.fps)[:, None]
        out_t = trans.copy()
        out_t[:, 0, [0, 2]] = q[:, [0, 2]] + turn_xz(h_path, sway)
        out_t[:, 0, 1] = trans[:, 0, 1] + q[:, 1]
        out_r = rot.copy()
        out_r[:, 0] = qmul(qyaw(h_path - head_src), rot[:, 0])
        if walk_n < n:                       # arrived early: stand at the end point
            it, ir, _ = self.idle_frames(n - walk_n, pts[-1], float(h_path[walk_n - 1]))
            out_t[walk_n:], out_r[walk_n:] = it, ir
            h_path[walk_n:] = h_path[walk_n - 1]
            if track is not None:
                track.put(walk_n, self.idle_track(n - walk_n, EARLY))
            blend_seam(out_t, out_r, walk_n, max(int(round(self.cfg.blend_seconds * self.fps)),
                                                  1), track)
        # the output frames whose step crosses into a new clip of the joined source
        joins = [int(np.searchsorted(tau, j, side="left")) for j in src.starts]
        joins = [t for t in joins if 0 < t < walk_n]
        if walk_n < n:
            joins.append(walk_n)
        tempo = speed / pace if pace > 0 and walk_n == n else 1.0
        rates = np.gradient(tau) * self.fps / self.db.fps if n > 1 else np.ones(n)
        rates[walk_n:] = 1.0                 # standing: idle material at its own pace
        return Piece(out_t, out_r, h_path, src.last_clip, q[:, [0, 2]].copy(), True, joins,
                     tempo, rates, track, self._stride(src, tau, s, walk_n))

    def _stride(self, src: _Source, tau: Floats, s: Floats, walk_n: int) -> Floats:
        """(n,) the path's travel per frame over the played source's (its smoothed
        root path), :func:`padlc.motion.stride.stride_ratio`; 1 where it stands (from
        ``walk_n`` on, after easing back over the stand's blend)."""
        n = len(tau)
        out = np.ones(n)
        if n < 3 or walk_n < 3:
            return out
        played = np.interp(tau[:walk_n], np.arange(len(src.dist), dtype=np.float64), src.dist)
        out[:walk_n] = stride_ratio(np.gradient(s[:walk_n]), np.gradient(played), self.fps,
                                    self.cfg.max_stride)
        if walk_n < n:
            # arrived early: the stand's first frames blend from the last step's pose,
            # so the ratio eases back to 1 over that blend (no jump of the feet there)
            nb = min(max(int(round(self.cfg.blend_seconds * self.fps)), 1), n - walk_n)
            out[walk_n:walk_n + nb] = 1.0 + (out[walk_n - 1] - 1.0) * ease(nb)
        return out

    def _warp(self, src: _Source, s: Floats, walk_n: int, total: float) -> Floats:
        """(n,) source frame per output frame: the source's travel follows the arc
        length ``s (n,)`` (the time warp), but never plays slower than
        ``min_play_rate`` of its own pace while walking (the first ``walk_n``
        frames): where the path asks for less (starting, stopping), the steps
        keep a natural cadence and the stride warp shortens them; nor faster than
        ``max_play_rate``, up to ``max_stride`` times the path's need (the steps
        lengthen instead, :mod:`padlc.motion.stride`)."""
        scale_d = src.dist[-1] / max(total, 1e-9) if src.dist[-1] < total else 1.0
        tau: Floats = np.interp(s * scale_d, src.dist, np.arange(len(src.dist), dtype=np.float64))
        floor = self.cfg.min_play_rate * self.db.fps / self.fps
        top = self.cfg.max_play_rate * self.db.fps / self.fps
        if len(tau) < 2 or (floor <= 0 and top <= 0):
            return tau
        step = np.diff(tau)
        m = min(walk_n, len(tau)) - 1
        if top > 0:
            # a faster path takes longer strides, up to max_stride, before faster plays
            stride = max(self.cfg.max_stride, 1.0)
            step[:m] = np.minimum(step[:m], np.maximum(top, step[:m] / stride))
        if floor > 0:
            step[:m] = np.maximum(step[:m], floor)
        out: Floats = np.concatenate([[tau[0]], tau[0] + np.cumsum(step)])
        return out

    def _steady(self, i: int) -> tuple[int, int]:
        """The frames ``[a, b)`` of clip ``i`` that a walk plays: for a clip of the
        database's walks or runs, the longest stretch whose root speed (over half a
        second) stays within ``steady_band`` of the clip's median speed, if it holds
        most of the clip; else (and for other actions: start material, say) the whole
        clip.  A take whose performer slows down at its end (CMU walk/05_01, whose
        last 58 frames go) would otherwise be played fast there by the time warp
        (1.7x)."""
        if i not in self._steady_cache:
            c = self.db.clips[i]
            n = c.frames
            self._steady_cache[i] = (0, n)
            if c.action not in {self.db.resolve("walk"), self.db.resolve("run")}:
                return self._steady_cache[i]          # walks and runs only
            xz = c.motion.root[:, [0, 2]]
            k = max(int(round(0.5 * c.motion.fps)), 1)
            if n > 4 * k:
                v = np.linalg.norm(xz[k:] - xz[:-k], axis=1)       # (n - k,) over k frames
                med = float(np.median(v))
                lo, hi = self.cfg.steady_band
                ok = (v >= lo * med) & (v <= hi * med) if med > 0 else np.ones(len(v), bool)
                best, start = (0, 0), None
                for j, good in enumerate(np.append(ok, False)):
                    if good and start is None:
                        start = j
                    elif not good and start is not None:
                        if j - start > best[1] - best[0]:
                            best = (start, j)
                        start = None
                a, b = best[0], best[1] + k             # the window's frames end k later
                if b - a >= 0.6 * n and (a, b) != (0, n):
                    self._steady_cache[i] = (a, min(b, n))
        return self._steady_cache[i]

    def _entry(self, prev: int, i: int) -> int:
        """Frames into clip ``i``'s stretch (:meth:`_steady`) at which it is entered
        after clip ``prev`` ends: within its first ``ENTRY_SECONDS``, the frame whose
        pose and joint velocities, about the root and in the body's facing, are
        nearest ``prev``'s last (the paper's transitions join clip ends to clip starts;
        a take that starts on the other foot, or a clip joined to itself, dragged both
        feet through the seam's blend).  0 (the clip's start) on ties and for clips
        too short to give up their start."""
        key = (prev, i)
        if key not in self._entry_cache:
            a, b = self._steady(i)
            span = min(int(round(ENTRY_SECONDS * self.db.fps)), (b - a) // 3)
            best = 0
            if span >= 2:
                end = self._steady(prev)[1] - 1
                want = self._features(prev, np.array([end]))
                got = self._features(i, a + np.arange(span))
                cost = ((got - want) ** 2).sum(axis=1)                   # (span,)
                o = int(np.argmin(cost))
                best = o if cost[o] < 0.999 * cost[0] else 0
            self._entry_cache[key] = best
        return self._entry_cache[key]

    def _features(self, i: int, frames: Ints) -> Floats:
        """(len(frames), 6J): clip ``i``'s joint positions about the root and their
        velocities (over ENTRY_VELOCITY seconds), turned into the body's facing."""
        c = self.db.clips[i]
        pos = c.pos                                          # (F, J, 3)
        head = facing(self.db.skeleton, pos, c.motion.rot)   # (F,)
        lo = np.maximum(frames - 1, 0)
        hi = np.minimum(frames + 1, c.frames - 1)

        def about(f: Ints) -> Floats:
            out = pos[f] - pos[f, :1]                        # (n, J, 3)
            out[..., [0, 2]] = turn_xz(-head[f][:, None], out[..., [0, 2]])
            return out

        vel = (about(hi) - about(lo)) / np.maximum(hi - lo, 1)[:, None, None] \
            * (ENTRY_VELOCITY * c.motion.fps)
        feats: Floats = np.concatenate([about(frames), vel], axis=2).reshape(len(frames), -1)
        return feats

    def _clip_length(self, i: int) -> float:
        c = self.db.clips[i]
        a, b = self._steady(i)
        xz = c.motion.root[a:b, [0, 2]] * self.scale
        win = max(int(round(self.cfg.smooth_seconds * self.db.fps)), 1)
        sm = smooth(xz, win)
        return float(np.linalg.norm(np.diff(sm, axis=0), axis=1).sum())

    def stationary(self, seg: Segment, action: str | None, prev: int | None, heading: float,
                   who: str = "") -> Piece:
        n = seg.end_frame - seg.start_frame + 1
        point = seg.points[0]
        pivot = np.repeat(point[None, [0, 2]], n, 0)
        if action is None or action in (self.db.resolve("idle"), self.db.resolve("stand")):
            # standing: the idle material at its own pace, never a held frame
            trans, rot, head = self.idle_frames(n, point, heading)
            why = STATEMENT if action is not None or seg.action in ("stand", "idle") else MISSING
            return Piece(trans, rot, head, prev, pivot, False, [], 1.0, np.ones(n),
                         self.idle_track(n, why))
        i = self._pick(action, prev, None)
        t, r, h = self._clip(i)
        m = len(t)
        needed = max(n - 1, 1) * self.db.fps / self.fps
        if seg.repeat > 1:
            # `repeat: n` asked for: n plays, sped up or slowed down (at most
            # max_rate either way) to fill the statement's frames; loop beyond that
            reps = seg.repeat
            want = reps * (m - 1) / needed
            rate = min(max(want, 1 / self.cfg.max_rate), self.cfg.max_rate)
            lo, hi = self.cfg.inplace_band
            if not lo <= want <= hi:
                # (said, not hidden: the story asks for a pace the clip does not have)
                sec = (m - 1) / self.db.fps
                self.warnings.append(warning(
                    f"'{who or 'the subject'}' plays '{seg.action}' {reps} times in "
                    f"{needed / self.db.fps:.1f} s at {rate:.2f}x its clip's pace (one play "
                    f"takes {sec:.1f} s){'' if rate == want else ', and ends mid-play'}",
                    hint=f"give the statement about {reps * sec:.1f} s, or fewer repeats"))
        else:
            # no count: as many whole plays as fill the frames nearest the clip's own
            # pace, within inplace_band of it; where none fits (a statement shorter
            # than one play at the band's top) the last play ends where the frames do
            lo, hi = self.cfg.inplace_band
            reps = max(int(round(needed / max(m - 1, 1))), 1)
            rate = min(max(reps * (m - 1) / needed, lo), hi)
            reps = max(reps, int(math.ceil(rate * needed / max(m - 1, 1) - 1e-9)))
        pos = np.arange(n) * self.db.fps / self.fps * rate
        span = max(m - 1, 1)
        play = np.floor(pos / span + 1e-9)                  # (n,) which play, from 0
        tau = pos - play * span if m > 1 else np.zeros(n)
        if m > 1 and n > 1 and tau[-1] < 1e-6 and pos[-1] > 0:
            tau[-1], play[-1] = m - 1.0, play[-1] - 1       # the last play ends on its end
        tau = np.clip(tau, 0.0, m - 1.0)
        a = np.floor(tau).astype(np.int64)
        b = np.minimum(a + 1, m - 1)
        f = tau - a
        trans = t[a] * (1 - f)[:, None, None] + t[b] * f[:, None, None]
        rot = qslerp(r[a], r[b], f[:, None])
        loops = np.nonzero(np.diff(play) > 0)[0] + 1
        track = Track.of(CLIP, 0, i, tau, play.astype(np.int64) + 1, reps)
        nb = max(int(round(self.cfg.blend_seconds * self.fps)), 1)
        for t0 in loops:                     # blend each loop's seam
            blend_seam(trans, rot, int(t0), nb, track)
        # in place: remove the clip's travel (its linear drift), keep its sway
        xz0, xz1 = t[0, 0, [0, 2]], t[-1, 0, [0, 2]]
        drift = xz0 + (tau / max(m - 1, 1))[:, None] * (xz1 - xz0)
        turn = heading - h[0]
        trans[:, 0, [0, 2]] = point[[0, 2]] + turn_xz(turn, trans[:, 0, [0, 2]] - drift)
        trans[:, 0, 1] += point[1]
        rot[:, 0] = qmul(qyaw(turn)[None], rot[:, 0])
        hh = np.interp(tau, np.arange(m), np.unwrap(h)) + turn
        return Piece(trans, rot, hh, i, pivot, False, [int(t0) for t0 in loops], rate,
                     np.full(n, rate), track)


def cruise_speed(s: Floats, fps: float) -> float:
    """The speed a path of arc lengths ``s (n,)`` per frame mostly holds (units/s):
    the median speed over its frames at least half as fast as its fastest, so
    that the ramps of a start and a stop (and a corner's slowing) do not pull a
    statement's gait below its cruise, as its mean speed would."""
    if len(s) < 2:
        return 0.0
    v = np.abs(np.gradient(s)) * fps
    return float(np.median(v[v >= 0.5 * v.max()]))


def blend_seam(trans: Positions, rot: Quats, t0: int, n: int,
               track: Track | None = None) -> None:
    """Decay the pose difference between frame ``t0 - 1`` and the new frames from
    ``t0`` on, over ``n`` frames (in place); ``track``: their sources, told of the
    blend."""
    if t0 <= 0 or t0 >= len(rot):
        return
    n = min(n, len(rot) - t0)
    w = ease(n)
    if track is not None:
        track.blended(t0, w)
    d = qmul(rot[t0 - 1], qconj(rot[t0]))
    ident = np.zeros_like(d)
    ident[:, 0] = 1.0
    dy = trans[t0 - 1, 0, 1] - trans[t0, 0, 1]
    for p in range(n):
        rot[t0 + p] = qmul(qslerp(ident, d, w[p]), rot[t0 + p])
        trans[t0 + p, 0, 1] += dy * w[p]
