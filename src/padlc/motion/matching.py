"""Motion matching: a moving segment's frames searched for among every frame of the clips.

The second synthesis method for moving segments (``RenderConfig.synthesis =
"matching"``, ``padlc render --synthesis matching``); the first, the motion
graph's walk of whole clips, is :meth:`padlc.motion.pieces.Synthesiser.moving`.
Both make the same :class:`~padlc.motion.pieces.Piece`: the root is the PCAL
position at every frame (plus the clip's own sway about its smoothed path) and
the body faces the path's smoothed tangent; everything after the piece (turn
rate, seam blends, foot lock, floor, provenance) is shared.

The method (Clavet 2016; Holden, Kanoun, Perepichka and Popa 2020), with our
choices:

- **Candidates**: every frame of the action's clips, and the transitions of its
  start and stop clips where the database has them (``walk_start/``: a start's first
  steps until it walks at its steady pace): a start's at the first search of a chain
  of walks from a stand (no piece before it to go on from), a stop's where the
  chain's end is within a stop's travel, the action's own clips elsewhere (searched
  everywhere, a start's slow steps were landed on in a cruise and played at the
  band's top rate); each search clamps the query to the range of the candidates it
  may land on
  (:mod:`padlc.motion.matchfeatures`: how far the root travels and how it turns
  ``match_horizons`` seconds ahead, in the body's frame; both ankles' positions
  and velocities; the hip velocity; normalised per feature group and weighted by
  ``match_weights``).
- **Query**: its trajectory part from the PCAL at the segment's own timing --
  the arc length the path asks for by each horizon, where it puts the root
  sideways and how the smoothed path heading turns by then, in the body frame of
  the current frame (beyond the segment's end the subject is at its end point),
  each number clamped to the range the searched candidates cover (a sharper turn or a
  slower pace than any clip's asks for the clips' most, instead of letting the
  excess outweigh the rest); its pose part is the features of the source frame
  now playing, its velocities scaled by the rate it plays at (continuity), or
  none at a segment's first frame (then only the trajectory is compared; a
  segment that continues the one before on the next frame goes on from that
  one's last frame).
- **Search** every ``match_search_seconds`` of output, by brute force over the
  candidates that have room to play until the next search (compiled with numba:
  six thousand candidates of 27 numbers take about 45 microseconds); also
  whenever the playing clip runs out.  The cost is the squared distance, but for
  the travel: the part of the path's travel a candidate can follow by playing
  within ``match_rate_band`` costs only ``match_band_travel`` of its plain
  difference, and a candidate that cannot follow it within the band pays up to
  its plain difference (a walk that can slow to a corner's pace at 0.8x is not
  swapped for a slower clip and back).  The playing clip *continues* unless the
  best candidate is cheaper by more than ``match_margin`` (in the compared,
  squared units) and is not the playing frame itself (within a quarter second of
  the same clip), and never lands in the second of the same clip just played
  (a stutter: at a clip's end the search would otherwise replay its last steps).
- **Playback**: between searches the source advances by the distance the path
  asks for (the time warp of the graph method, frame by frame: the clip's smoothed
  root travels as far as the PCAL's, so the stride fits the travel), at a rate
  held within ``match_rate_band`` (0.8-1.25x): where the path asks for less
  (the first steps of a start, the last of a stop) the clip plays at 0.8x and the
  stride warp shortens the steps (:mod:`padlc.motion.stride`, as for the graph;
  it lengthens them only up to ``match_max_stride``, 1.0 by default: a walk stretched
  into a run popped); nothing plays in slow motion, nothing is frozen.  There is no early
  arrival: the root is on the PCAL at every frame.  A loop's clip plays on
  round its loop; another clip that runs out forces a search.
- **Transitions** are inertialised (Bollo 2016; Holden's offset form): at a
  switch the difference between the pose the old source would play now and the
  new source's pose (every joint rotation, the root's sway and height, in the
  body frame) is added to the new source and decays as a critically damped
  spring with ``match_halflife`` seconds, weight ``(1 + y t) exp(-y t)``,
  ``y = 2 ln 2 / halflife``, cut below 0.5 %.  The switch frame is a join; the
  decaying weight is the provenance's blend weight of the old pose.  The
  joints' velocity offset is not carried (the weight starts flat, so their
  velocity is the new source's), which keeps one blend weight per frame; the
  root's is (:class:`_Offset`): the hips keep the old source's velocity at the
  switch and ease to the new one's.  Each foot's lowest point is inertialised in
  height the same way, and a foot the rotations' blend sinks below that near the
  floor is lifted to it (:mod:`padlc.motion.footclear`).

Glossary: ``n`` output frames of the segment; ``g`` a fractional candidate index
(candidate ``floor(g)`` blended towards the next frame of its clip);
``s (n,)`` arc length the PCAL asks for per frame; headings radians about +Y.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numba
import numpy as np

from ..arrays import Floats, Ints, Points2, Quats
from ..config import RenderConfig
from .database import ClipDatabase
from .footclear import Switch, clear_feet, sampled_lows, source_plants
from .heading import path_heading, turn_xz
from .matchfeatures import (
    OWN,
    START,
    STOP,
    MatchDatabase,
    horizon_frames,
    match_database,
    room_frames,
    valid,
)
from .pieces import Piece
from .provenance import CLIP, PLAYS, Track
from .segments import Segment
from .skeleton import qconj, qmul, qslerp, qyaw
from .stride import stride_ratio, sway_scale

#: A search never lands this many seconds of source or less before the playing frame
#: of the same clip: replaying what was just played would be a stutter.
BACK_SECONDS = 1.0
#: Inertialisation weights below this are dropped (the offset is spent).
CUT = 0.005
#: A best candidate this close (seconds of source) to the playing frame of the
#: same clip is the playing frame: continuing, not a switch.
SAME_SECONDS = 0.25
#: The root's spring is spent (dropped) this many time constants on: e^-12 (1 + 12) < 1e-4.
SPRING_SPENT = 12.0
#: Search costs (squared, in the features' normalised units) this close to the least
#: are a tie, which the first candidate wins: a clip's repeated cycles have features
#: equal to 4e-14, and rounding, not the data, picked among them.
TIE = 1e-9


def inertial_weights(halflife: float, fps: float) -> Floats:
    """(m,) the decay of a transition's offset per output frame from the switch on:
    a critically damped spring with zero initial velocity, ``(1 + y t) e^(-y t)``."""
    y = 2.0 * math.log(2.0) / max(halflife, 1e-6)
    t = np.arange(0, int(math.ceil(12.0 / y * fps)) + 1) / fps
    w = (1.0 + y * t) * np.exp(-y * t)
    out: Floats = w[w >= CUT]
    return out


class Matcher:
    """Motion matching for one subject: clips of ``db`` scaled by ``scale``, output at
    ``fps`` (the :class:`~padlc.motion.pieces.Synthesiser`'s)."""

    def __init__(self, db: ClipDatabase, scale: float, fps: float, config: RenderConfig
                 ) -> None:
        self.db, self.scale, self.fps, self.cfg = db, scale, fps, config
        self.weights = inertial_weights(config.match_halflife, fps)
        # (action, end frame, g) of the last moving piece
        self._last: tuple[str, int, float] | None = None

    def _search(self, md: MatchDatabase, parts: tuple[int, ...] = (OWN,)) -> _Search:
        c = self.cfg
        return _search(md, room_frames(c.match_search_seconds, c.match_rate_band[1],
                                       self.db.fps),
                       (float(c.match_rate_band[0]), float(c.match_rate_band[1])),
                       float(c.match_band_travel), parts)

    def table(self, action: str) -> MatchDatabase:
        c = self.cfg
        return match_database(self.db, action, tuple(c.match_horizons),
                              tuple(c.match_weights), c.smooth_seconds)

    def moving(self, seg: Segment, action: str, prev: int | None, height: float,
               chain: tuple[Points2, float] | None = None) -> Piece:
        """Walk ``seg`` with frames of ``action``'s clips (the arguments of
        :meth:`padlc.motion.pieces.Synthesiser.moving`)."""
        md = self.table(action)
        pts = seg.points
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts[:, [0, 2]], axis=0),
                                                              axis=1))])
        frames = np.arange(seg.start_frame, seg.end_frame + 1, dtype=np.float64)
        s = np.interp(frames, seg.knots, cum)
        q = np.stack([np.interp(s, cum, pts[:, k]) for k in range(3)], -1)
        cxz, off = chain if chain is not None else (pts[:, [0, 2]], 0.0)
        head = path_heading(cxz, s + off, self.cfg.turn_radius * height)
        query = self._trajectory(q[:, [0, 2]], s, head, height, md)
        start = None                 # continuing the piece just before: its last frame
        if self._last is not None and self._last[:2] == (action, seg.start_frame - 1) \
                and prev is not None and int(md.clip[int(self._last[2])]) == prev:
            start = self._last[2]
        ds = np.diff(s) / self.scale
        # the walk starts here from a stand, or ends here (no moving statement of the
        # chain before the segment, or after it): only then may a start's material or
        # a stop's play
        chained = float(np.sum(np.linalg.norm(np.diff(cxz, axis=0), axis=1)))
        begins = off <= 1e-6 * height
        ends = off + float(s[-1]) >= chained - 1e-6 * height
        g, switches, rates, travel = self._play(md, query, ds, start, begins, ends)
        trans, rot, track = self._frames(md, g, switches, rates)
        # the body frame onto the path
        out_t = trans * self.scale
        out_t[:, 0, [0, 2]] = q[:, [0, 2]] + turn_xz(head, out_t[:, 0, [0, 2]])
        out_t[:, 0, 1] += q[:, 1]
        rot[:, 0] = qmul(qyaw(head), rot[:, 0])
        last = int(md.clip[int(g[-1])])
        self._last = (action, seg.end_frame, float(g[-1]))
        joins = [i for i, _, _ in switches if i > 0]
        stride = None
        if len(s) >= 3:
            stride = stride_ratio(np.r_[ds, ds[-1]], np.r_[travel, travel[-1]], self.fps,
                                  self.cfg.match_max_stride)
        return Piece(out_t, rot, head, last, q[:, [0, 2]].copy(), True, joins,
                     float(np.median(rates)), rates, track, stride,
                     float(travel.sum()) * self.scale)

    # the query ---------------------------------------------------------------------
    def _trajectory(self, xz: Points2, s: Floats, head: Floats, height: float,
                    md: MatchDatabase) -> Floats:
        """(n, trajectory columns) the trajectory and facing query of every frame,
        normalised: the PCAL's ``xz (n, 2)`` positions and arc lengths ``s (n,)``
        ahead, the path heading ``head (n,)``."""
        n = len(xz)
        i = np.arange(n)
        cols = []
        ahead = [np.minimum(i + int(k), n - 1)
                 for k in horizon_frames(tuple(self.cfg.match_horizons), self.fps)]
        cols += [(s[a] - s)[:, None] / height for a in ahead]
        cols += [turn_xz(-head, xz[a] - xz)[:, :1] / height for a in ahead]
        cols += [np.stack([np.sin(head[a] - head), np.cos(head[a] - head)], -1) for a in ahead]
        raw = np.concatenate(cols, axis=1)
        out: Floats = md.normalise_trajectory(raw)      # (clamped by each search: _play)
        return out

    # the search and the playback ----------------------------------------------------
    def _play(self, md: MatchDatabase, query: Floats, ds: Floats, start: float | None,
              begins: bool = True, ends: bool = True
              ) -> tuple[Floats, list[tuple[int, float, float]], Floats, Floats]:
        """Per output frame, the candidate played ``g (n,)``; the switches ``(frame,
        g of the old source continued, g of the new)``; the rates ``(n,)``.  ``query
        (n, trajectory)``: the normalised trajectory query (each search clamps it to
        the range of the candidates it may land on: a sharper turn or a slower pace
        than any of theirs asks for their most, so that the excess does not outweigh
        every other feature); ``ds (n - 1,)``: the path's travel per frame step, in
        database units; ``start``: the candidate the piece before ended on (None: none
        to go on from); ``begins``, ``ends``: the walk starts from a stand with the
        segment, ends with it."""
        cfg = self.cfg
        n = len(query)
        lo, hi = cfg.match_rate_band
        per = self.db.fps / self.fps                   # source frames per output frame at 1x
        lo, hi = lo * per, hi * per                    # ... as source frames per output frame
        every = max(int(round(cfg.match_search_seconds * self.fps)), 1)
        search = self._search(md)
        dist, last, clip, loop = search.dist, search.last, search.clip, search.loop
        # a start's material at the first search of a walk from a stand (with no piece
        # before it to go on from); a stop's where the walk ends within a stop's travel
        starting = self._search(md, (OWN, START)) if begins and start is None \
            and (md.part == START).any() else search
        stopping = self._search(md, (OWN, STOP)) if ends and (md.part == STOP).any() \
            else search
        stops = md.part == STOP
        reach = float((md.dist[md.last[stops]] - md.dist[stops]).max()) if stops.any() else 0.0
        left = np.r_[np.cumsum(ds[::-1])[::-1], 0.0]      # (n,) the path's travel still to go
        same = SAME_SECONDS * self.db.fps
        back = int(round(BACK_SECONDS * self.db.fps))
        g = np.zeros(n)
        rates = np.ones(n)
        travel = np.zeros(max(n - 1, 0))        # the source's travel per frame step
        switches: list[tuple[int, float, float]] = []
        # continuing the piece before: one step on from its last frame
        cur = None
        ran_out = False                  # the clip before ends there: a search must land
        if start is not None:
            cur = _on(start + per, int(start), last, loop)
            if cur > last[int(start)]:
                cur, ran_out = float(last[int(start)]), True
        steps = ds.tolist()
        for i in range(n):
            a = -1 if cur is None else int(cur)
            forced = cur is None or (i == 0 and ran_out)
            if cur is not None and i > 0:
                # the time warp: as far through the source as the path goes, in the band
                if a < last[a]:
                    v = dist[a + 1] - dist[a]
                else:                                # a loop's last frame is its first
                    first = a - loop[a][1]
                    v = dist[first + 1] - dist[first] if loop[a][0] else 0.0
                step = steps[i - 1] / v if v > 1e-9 else hi
                step = min(max(step, lo), hi)
                rates[i - 1] = step / per
                travel[i - 1] = step * v
                cur = _on(cur + step, a, last, loop)
                forced = cur > last[a]
            if not (forced or i % every == 0):
                g[i] = cur
                continue
            now = None if cur is None else min(int(cur), last[a])
            # never back into the stretch just played (a stutter): at least `back`
            # source frames before the playing frame of the same clip
            pick = starting if cur is None else stopping if left[i] <= reach else search
            k, best_cost, here = pick.best(np.clip(query[i], pick.lo, pick.hi), now,
                                           rates[i - 1] if i > 0 else 1.0,
                                           None if now is None else (now - back, now))
            if cur is None or forced:
                old = float(k) if cur is None else min(cur, float(last[a]))
                switches.append((i, old, float(k)))
                cur = float(k)
            elif (clip[k] != clip[now] or abs(k - cur) > same) \
                    and best_cost < here - cfg.match_margin:
                switches.append((i, cur, float(k)))
                cur = float(k)
            g[i] = cur
        if n > 1:
            rates[-1] = rates[-2]
        return g, switches, rates, travel

    # the frames -----------------------------------------------------------------------
    def _frames(self, md: MatchDatabase, g: Floats, switches: list[tuple[int, float, float]],
                rates: Floats) -> tuple[Floats, Quats, Track]:
        """The body-frame poses of the candidates ``g (n,)`` (trans ``(n, J, 3)``,
        database units; rot ``(n, J, 4)``) with each switch's offset decaying, and
        their track; ``rates (n,)`` the rates they play at."""
        trans, rot = _sample(md, g)
        raw_root = trans[:, 0].copy()               # the new sources' own root, per frame
        olds: list[float] = []                      # the old sources' g, for the feet
        at: list[int] = []
        n = len(g)
        a = np.floor(g).astype(np.int64)
        track = Track(np.full(n, CLIP, np.int64), np.full(n, PLAYS, np.int64),
                      md.clip[a].copy(), md.frame[a] + (g - a), np.zeros(n, np.int64),
                      np.zeros(n, np.int64), np.zeros(n), np.full(n, -1, np.int64),
                      np.full(n, np.nan))
        w = self.weights
        y = 2.0 * math.log(2.0) / max(self.cfg.match_halflife * self.fps, 1e-6)  # per frame
        per = self.db.fps / self.fps
        off: _Offset | None = None
        bounds = [i for i, _, _ in switches] + [n]
        for (i0, old, new), i1 in zip(switches, bounds[1:], strict=True):
            if i0 == 0 and old == new:
                off = None
                continue
            # the pose the old source would play now and one frame on, with its own
            # offset still decaying
            step = float(rates[i0]) * per
            ahead = old + step <= md.last[int(old)]
            nxt = old + step if ahead else old - step
            ot, orot = _sample(md, np.array([old, nxt]))
            if off is not None:
                ot, orot = off.apply(ot, orot, np.array([i0, i0 + (1 if ahead else -1)]), w)
            v_old = (ot[1, 0] - ot[0, 0]) * (1.0 if ahead else -1.0)
            if i0 + 1 < i1:
                v_new = raw_root[i0 + 1] - raw_root[i0]
            else:                                   # the next switch is one frame on
                nt, _ = _sample(md, np.array([new, min(new + step, float(md.last[int(new)]))]))
                v_new = nt[1, 0] - nt[0, 0]
            off = _Offset(i0, qmul(orot[0], qconj(rot[i0])), ot[0, 0] - raw_root[i0],
                          v_old - v_new, y)
            m = min(i1 - i0, len(w))
            track.blend[i0:i0 + m] = w[:m]
            track.bclip[i0:i0 + m] = md.clip[int(old)]
            track.bframe[i0:i0 + m] = md.frame[int(old)] + (old - int(old))
            end = min(i1, i0 + max(len(w), int(math.ceil(SPRING_SPENT / y))))
            trans[i0:end], rot[i0:end] = off.apply(trans[i0:end], rot[i0:end],
                                                   np.arange(i0, end), w)
            olds.append(old)
            at.append(i0)
        if olds and self.cfg.match_foot_clearance > 0:
            planted = source_plants(self.db, track)
            skel = self.db.skeleton
            lows = sampled_lows(md, skel, np.r_[g, olds])
            switched: list[Switch] = list(zip(at, lows[n:], strict=True))
            clear_feet(skel, trans, rot, lows[:n], switched, w,
                       self.cfg.match_foot_clearance * self.db.height, planted,
                       self.cfg.match_foot_plant_speed * self.db.height / self.fps)
        if self.cfg.calm_sway:
            trans[:, 0, 0::2] *= sway_scale(rates, self.fps)[:, None]
        return trans, rot, track


@dataclass(frozen=True, slots=True)
class _Offset:
    """A switch's offset from output frame ``start`` on: the joints' rotation offset
    ``dq (J, 4)`` decays by the inertialisation weights; the root's translation offset
    ``x0 (3,)`` with its velocity offset ``v0 (3,)`` (database units per frame) as a
    critically damped spring of rate ``y`` per frame, ``e^(-y t) (x0 + (v0 + y x0) t)``:
    the root keeps the old source's velocity at the switch, no kink in its path (the
    hips' sway and surge differ from clip to clip; a velocity step there was a spike of
    the root's acceleration at every switch)."""

    start: int
    dq: Quats
    x0: Floats
    v0: Floats
    y: float

    def apply(self, trans: Floats, rot: Quats, frames: Ints, w: Floats
              ) -> tuple[Floats, Quats]:
        """Poses ``trans (m, J, 3)``, ``rot (m, J, 4)`` at output ``frames (m,)`` with
        the offset added."""
        k = frames - self.start
        trans, rot = trans.copy(), rot.copy()
        t = k.astype(np.float64)
        near = (k >= 0) & (t * self.y < SPRING_SPENT)
        if near.any():
            trans[near, 0] += np.exp(-self.y * t[near])[:, None] * (
                self.x0 + (self.v0 + self.y * self.x0) * t[near][:, None])
        on = (k >= 0) & (k < len(w))
        if on.any():
            # the identity slerped towards dq by w: dq to the power w (the shorter arc)
            dq = np.where(self.dq[:, :1] < 0, -self.dq, self.dq)         # (J, 4)
            sin = np.linalg.norm(dq[:, 1:], axis=1)                       # (J,)
            half = np.arctan2(sin, dq[:, 0])
            axis = dq[:, 1:] / np.where(sin < 1e-9, 1.0, sin)[:, None]
            wh = w[k[on]][:, None] * half                                # (m, J)
            part = np.concatenate([np.cos(wh)[..., None],
                                   np.sin(wh)[..., None] * axis], axis=-1)
            rot[on] = qmul(part, rot[on])
        return trans, rot


def _on(g: float, a: int, last: list[int], loop: list[tuple[bool, int]]) -> float:
    """Fractional candidate ``g``, reached from candidate ``a``'s clip: past a loop's
    last frame, the same pose one period back (the clip goes round); past another
    clip's, left past it (the clip has run out)."""
    end = last[a]
    if g > end and loop[a][0]:
        period = loop[a][1]
        g -= period * math.ceil((g - end) / period)
    return g


class _Search:
    """Brute-force nearest candidates: the squared distance ``|f|^2 - 2 f.q + |q|^2``
    of every candidate with room to play, in one compiled pass (:func:`_nearest`)."""

    def __init__(self, md: MatchDatabase, room: int, band: tuple[float, float],
                 keep: float, parts: tuple[int, ...] = (OWN,)) -> None:
        self.md = md
        nt = md.trajectory
        self.moving = np.zeros(md.raw.shape[1], bool)    # the velocity columns
        self.moving[nt + (md.raw.shape[1] - nt - 3) // 2:] = True
        mine = np.isin(md.part, parts)                   # (N,) the parts it may land on
        ok = valid(md, room) & mine
        if not ok.any():                                 # (every clip shorter than room)
            ok = (md.last - np.arange(len(md.clip)) >= 1) & mine
        self.cand = np.flatnonzero(ok)
        feats = md.feats[self.cand]                      # (N, D)
        self.sq = np.einsum("nd,nd->n", feats, feats)
        self.sq_traj = np.einsum("nd,nd->n", feats[:, :nt], feats[:, :nt])
        self.dist, self.last = md.dist.tolist(), md.last.tolist()
        self.clip = md.clip.tolist()
        # per candidate: (its clip is a loop, the loop's period in frames)
        periods = md.last - md.first
        self.loop = list(zip(md.loop.tolist(), periods.tolist(), strict=True))
        # the range of the trajectory features of the clips it may land on
        self.lo, self.hi = md.feats[mine, :nt].min(axis=0), md.feats[mine, :nt].max(axis=0)
        self.k = k = nt // 4                             # the travel columns
        self.keep = keep
        # (N, k) the travel each candidate can follow within the band, normalised as
        # the features are (increasing: clipping commutes with it)
        travel = md.raw[:, :k]
        # (a band that leaves out 1x still covers the clip's own travel: the excess
        # is then part of the plain difference, which _nearest's bound relies on)
        own = md.feats[:, :k]
        self.t_lo = np.minimum((travel * band[0] - md.mean[:k]) * md.weight[:k], own)
        self.t_hi = np.maximum((travel * band[1] - md.mean[:k]) * md.weight[:k], own)
        self.c_lo, self.c_hi = self.t_lo[self.cand], self.t_hi[self.cand]
        f_k = feats[:, :k]
        self.sq_k = np.einsum("nd,nd->n", f_k, f_k)
        # (D, N): the table as the search (_nearest) reads it, candidate after candidate
        self.feats_t = np.ascontiguousarray(feats.T)

    def best(self, traj: Floats, now: int | None, rate: float = 1.0,
             skip: tuple[int, int] | None = None) -> tuple[int, float, float]:
        """The cheapest candidate for the trajectory query ``traj`` and the pose of
        candidate ``now`` played at ``rate`` (its velocities scaled by it; None: the
        trajectory alone), candidates ``skip = (a, b)`` (inclusive, within ``now``'s
        clip) left out: its index, its cost and the cost of ``now`` itself (inf:
        none).  Costs within ``TIE`` of the least are a tie, won by the first
        candidate (a fixed order, whatever the rounding)."""
        md, nt = self.md, self.md.trajectory
        n_c = len(self.cand)
        if now is None:
            n, c = _nearest(self.feats_t[:nt], self.sq_traj, self.sq_k, self.c_lo, self.c_hi,
                            np.ascontiguousarray(traj, np.float64), self.k, self.keep, 0, 0,
                            TIE, np.empty(n_c), np.empty(n_c))
            return int(self.cand[n]), c + float(traj @ traj), math.inf
        raw = md.raw[now]
        q = np.concatenate([traj, md.normalise(np.where(self.moving, raw * rate, raw))[nt:]])
        a = b = 0
        if skip is not None:
            first = int(md.first[now])                   # the clip's first candidate
            a = int(np.searchsorted(self.cand, max(skip[0], first), side="left"))
            b = int(np.searchsorted(self.cand, skip[1], side="right"))
            if b - a >= n_c:                             # (never all of them)
                a = b = 0
        n, c = _nearest(self.feats_t, self.sq, self.sq_k, self.c_lo, self.c_hi, q, self.k,
                        self.keep, a, b, TIE, np.empty(n_c), np.empty(n_c))
        # the cost of the playing frame, by the same terms (one row: plain floats)
        want = traj[:self.k]
        d = md.feats[now] - q
        plain = d[:self.k]
        e = np.maximum(want - self.t_hi[now], 0.0) + np.minimum(want - self.t_lo[now], 0.0)
        here = float(d @ d) - (1.0 - self.keep) * (float(plain @ plain) - float(e @ e))
        return int(self.cand[n]), c + float(q @ q), here


@numba.njit(cache=True, nogil=True)
def _nearest(ft: Floats, sq: Floats, sqk: Floats, clo: Floats, chi: Floats, q: Floats,
             k_n: int, keep: float, a: int, b: int, tie: float, acc: Floats, trav: Floats
             ) -> tuple[int, float]:  # pragma: no cover (compiled)
    """The cheapest of the candidates ``ft (D, N)`` (their features, transposed; ``sq
    (N,)`` their squared norms) for the query ``q (D,)``, ``a <= n < b`` left out, and
    its cost less ``|q|^2``: the squared distance with the travel part (the first
    ``k_n`` features; ``sqk (N,)`` their squared norms; ``clo``, ``chi`` ``(N, k_n)``
    the travel each can follow within the rate band) made band-aware.  With ``p``
    the plain travel part and ``E <= p`` its excess beyond the band, the band-aware
    cost ``cost - (1 - keep) (p - E)`` lies between ``low = cost - (1 - keep) p`` and
    ``cost``, so only a candidate whose ``low`` is at most the least ``cost`` can be
    the cheapest (the one of the least ``cost`` is among them): only those are made
    band-aware.  ``acc``, ``trav``: (N,) scratch.  Ties (within ``tie``) go to the
    first candidate; (0, inf) if every cost is undefined.

    Written by hand in numba: in numpy the matrix-vector product and the band's
    dozen passes over the candidates were 120 us a search, 200 searches of a 13 s
    two-character render (25 ms of 130); fused here, 45 us."""
    d_n, n_c = ft.shape
    for n in range(n_c):                     # the travel features' products first ...
        trav[n] = 0.0
    for j in range(k_n):
        qj = q[j]
        row = ft[j]
        for n in range(n_c):
            trav[n] += row[n] * qj
    for n in range(n_c):                     # ... then all of them, four rows a pass
        acc[n] = trav[n]
    d = k_n
    while d + 4 <= d_n:
        q0, q1, q2, q3 = q[d], q[d + 1], q[d + 2], q[d + 3]
        r0, r1, r2, r3 = ft[d], ft[d + 1], ft[d + 2], ft[d + 3]
        for n in range(n_c):
            acc[n] += r0[n] * q0 + r1[n] * q1 + r2[n] * q2 + r3[n] * q3
        d += 4
    while d < d_n:
        qd = q[d]
        row = ft[d]
        for n in range(n_c):
            acc[n] += row[n] * qd
        d += 1
    for n in range(n_c):                     # the plain cost, less |q|^2
        acc[n] = sq[n] - 2.0 * acc[n]
    for n in range(max(a, 0), min(b, n_c)):
        acc[n] = np.inf
    least = np.inf
    for n in range(n_c):
        if acc[n] < least:
            least = acc[n]
    if not 0.0 <= keep <= 1.0:
        least = np.inf                       # (the bound holds for 0 <= keep <= 1 only)
    ww = 0.0
    for j in range(k_n):
        ww += q[j] * q[j]
    m1 = 1.0 - keep
    for n in range(n_c):                     # low (the travel's plain part, p, taken off)
        trav[n] = acc[n] - m1 * (sqk[n] - 2.0 * trav[n] + ww)
    best = np.inf
    for n in range(n_c):
        low = trav[n]
        if low <= least + tie:
            e = 0.0                          # the excess beyond the band, squared
            for j in range(k_n):
                over = q[j] - chi[n, j]
                under = q[j] - clo[n, j]
                v = (over if over > 0.0 else 0.0) + (under if under < 0.0 else 0.0)
                e += v * v
            low += m1 * e
            trav[n] = low
            if low < best:
                best = low
        else:
            trav[n] = np.inf
    for n in range(n_c):
        if trav[n] <= best + tie:
            return n, trav[n]
    return 0, np.inf


@functools.lru_cache(maxsize=8)
def _search(md: MatchDatabase, room: int, band: tuple[float, float], keep: float,
            parts: tuple[int, ...] = (OWN,)) -> _Search:
    """The search over ``md``'s candidates of ``parts`` with ``room`` frames left
    (made once)."""
    return _Search(md, room, band, keep, parts)


def _sample(md: MatchDatabase, g: Floats) -> tuple[Floats, Quats]:
    """The poses of fractional candidates ``g (m,)``, blended between frames of a clip."""
    a = np.floor(g).astype(np.int64)
    b = np.minimum(a + 1, md.last[a])
    f = g - a
    trans = md.trans[a] * (1 - f)[:, None, None] + md.trans[b] * f[:, None, None]
    rot = qslerp(md.rot[a], md.rot[b], f[:, None])
    return trans, rot
