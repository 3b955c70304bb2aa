"""Space-time planning: every subject keeps clear of every other at every frame.

Each statement of each subject is planned alone first (its route and its
natural timing); this stage then makes the subjects keep out of each other's
way, frame by frame, with the freedom each statement has inside its own frame
window (which never changes):

1. **Fixed bodies** are reserved first: stationary statements (a wave, an idle,
   a stand) and the frames a subject is on no statement at all (before its first
   statement, between two, after its last: PCAL holds it there, and so does the
   render).  They cannot yield.
2. **Moving statements** follow in priority order -- story order (the
   statement's index), then subject name -- each against everything reserved
   before it.  A statement that already keeps clear is reserved as planned.
   Otherwise it yields, cheapest first:
   - **re-timed** along its own route (:mod:`padlc.plan.retime`): slower,
     faster within the action's natural range, or a wait (an explicit
     stationary ``stand`` segment), with the action's acceleration.  The
     timing is first looked for within a few seconds of the first one, then
     in bands twice as wide each time, then anywhere; a table (or band) in
     which no walk at all -- of any acceleration -- keeps clear is left out
     (:meth:`padlc.plan.retime.Table.can_clear`, a cheap test), and where a
     band holds such a walk but its timing still does not keep clear, the
     whole table is next;
   - **detoured**: re-routed with the bodies in its way blocked on the grid
     (``reroute``), then re-timed;
   - **swapped**: where it is still boxed in by one earlier moving statement,
     that one is re-planned against it instead (once per pair).
3. What none of that solves is kept as the plan with the least overlap found,
   and reported (a warning naming both subjects, the frames and the place).

Bodies are discs of the MIN pose (:func:`padlc.plan.planner.poses_of`):
two subjects touch when their centres are closer than the sum of the radii.
The timing is planned with a margin of ``PlanConfig.crowd_margin`` heights
plus most of a frame's walk, and the PCAL paths written from it (whose knots
sit at whole frames) are checked again, frame by frame, against everything
reserved: what still touches is reported, never silently kept.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numba
import numpy as np

from .. import pcal
from ..arrays import Floats, Ints, Points2
from .retime import Pen, Table, Weights, arc, knots

WAIT_ACTION = "stand"
#: The first re-timing keeps within this many seconds (at the fastest pace) of the
#: first timing: a narrow table, fast; the wider ones follow only where it fails.
BAND_SECONDS = 6.0


@dataclass(frozen=True, slots=True)
class Track:
    """One statement of one subject, as PCAL paths (or a stretch of frames a
    subject holds its place on no statement: ``statement`` is -1)."""

    key: int                                # the planner's statement number (-1: a hold)
    subject: str
    statement: int                          # the action's index in the story (-1: a hold)
    radius: float                           # half the MIN pose
    height: float
    paths: tuple[pcal.Path, ...]
    start_frame: int
    end_frame: int
    speeds: tuple[float, float] = (0.0, 0.0)   # natural pace, units/s
    accel: float = 0.0                      # units/s²
    ease_in: bool = True                    # starts from rest (else moving in)
    body_radius: float = 0.0                # unscaled (the frames on no statement); 0: radius

    @property
    def moving(self) -> bool:
        return any(p.start != p.end for p in self.paths)


@dataclass(frozen=True, slots=True)
class Conflict:
    """Two subjects that came too close in the independent plans, and what was
    done about it (``how``: "wait", "speed", "detour", "swap" or "unsolved")."""

    subject: str
    statement: int
    other: str
    other_statement: int
    frames: tuple[int, int]                 # the overlap's frames around its deepest
    place: tuple[float, float]              # where (x, z) it was deepest
    need: float                             # the sum of the radii
    closest: float                          # the closest approach afterwards
    how: str
    key: int = -1                           # the yielding statement's planner number
    at: str = ""                            # "start" / "end": at a place that cannot move

    def describe(self) -> str:
        a, b = self.frames
        verb = {"wait": "waits", "speed": "changes speed", "detour": "takes a detour",
                "swap": "goes first; the other re-plans", "unsolved": "cannot keep clear"}
        return (f"'{self.subject}' (statement {self.statement}) {verb.get(self.how, self.how)} "
                f"for '{self.other}' (statement {self.other_statement}) at frames {a}-{b} near "
                f"({self.place[0]:.1f}, {self.place[1]:.1f}); closest approach "
                f"{self.closest:.2f} units (they need {self.need:.2f})")


@dataclass(frozen=True, slots=True)
class Result:
    paths: dict[int, tuple[pcal.Path, ...]]         # new paths by track key (changed only)
    routes: dict[int, Points2]                      # new routes by track key (detours)
    conflicts: tuple[Conflict, ...]
    closest: dict[tuple[str, str], float] = field(default_factory=dict)


#: chord(track, a (2,), b (2,)) -> whether the straight chord keeps the body clear
Chord = Callable[[Track, Points2, Points2], bool]
#: reroute(track, discs (n, 3) x, z, radius) -> (route (k, 2), paths) or None
Reroute = Callable[[Track, Floats], tuple[Points2, tuple[pcal.Path, ...]] | None]


# per-frame positions ------------------------------------------------------------------

def positions(paths: Sequence[pcal.Path], f0: int, f1: int) -> Points2:
    """``(f1 - f0 + 1, 2)`` the (x, z) of a track at each frame, read as PCAL says
    (:func:`padlc.pcal.track.positions`)."""
    # the window alone (frames shifted to start at 0): no rows before f0
    shifted = paths if f0 == 0 else \
        [replace(p, start_frame=p.start_frame - f0, end_frame=p.end_frame - f0) for p in paths]
    pos, _ = pcal.track_positions(shifted, f1 - f0 + 1)
    return np.ascontiguousarray(pos[:, [0, 2]])


@dataclass(slots=True)
class _Body:
    track: Track
    f0: int
    xz: Points2                              # (F, 2) from f0
    lo: Floats                               # (2,) bounding box
    hi: Floats


def _body(track: Track, paths: Sequence[pcal.Path]) -> _Body:
    xz = positions(paths, track.start_frame, track.end_frame)
    return _Body(track, track.start_frame, xz, xz.min(axis=0), xz.max(axis=0))


class _Reserved:
    """The bodies reserved so far, with their per-frame positions (and, for the
    queries, their frame spans and bounding boxes as arrays)."""

    def __init__(self) -> None:
        self.bodies: list[_Body] = []
        self._index: tuple[Floats, Floats, list[str], float] | None = None

    def add(self, b: _Body) -> None:
        self.bodies.append(b)
        self._index = None

    def remove(self, key: int) -> _Body:
        for k, b in enumerate(self.bodies):
            if b.track.key == key and b.track.statement >= 0:
                self._index = None
                return self.bodies.pop(k)
        raise KeyError(key)

    def _arrays(self) -> tuple[Floats, Floats, list[str], float]:
        """(spans (M, 2) first and last frame, boxes (M, 4) lo x, lo z, hi x, hi z,
        subjects, the largest radius)."""
        if self._index is None:
            bs = self.bodies
            spans = np.array([(b.f0, b.f0 + len(b.xz) - 1) for b in bs], np.float64)
            boxes = np.array([(*b.lo, *b.hi) for b in bs], np.float64)
            self._index = (spans.reshape(-1, 2), boxes.reshape(-1, 4),
                           [b.track.subject for b in bs], _max_radius(bs))
        return self._index

    @property
    def max_radius(self) -> float:
        return self._arrays()[3]

    def near(self, me: _Body, reach: float) -> list[_Body]:
        """Bodies of other subjects whose frames and bounding boxes come within
        ``reach`` of ``me``'s."""
        spans, boxes, subjects, _ = self._arrays()
        f1 = me.f0 + len(me.xz) - 1
        ok = ((spans[:, 0] <= f1) & (spans[:, 1] >= me.f0)
              & (boxes[:, 0] - reach <= me.hi[0]) & (boxes[:, 1] - reach <= me.hi[1])
              & (me.lo[0] - reach <= boxes[:, 2]) & (me.lo[1] - reach <= boxes[:, 3]))
        return [self.bodies[k] for k in np.nonzero(ok)[0]
                if subjects[k] != me.track.subject]

    def overlap(self, me: _Body, margin: float = 0.0) -> tuple[Floats, list[tuple[_Body, Floats]]]:
        """``(F,)`` the deepest penetration at each of ``me``'s frames (units; <= 0:
        clear), and the penetration by each body that touches it."""
        F = len(me.xz)
        worst = np.full(F, -np.inf)
        hits: list[tuple[_Body, Floats]] = []
        for b in self.near(me, me.track.radius + 2 * self.max_radius + margin):
            a0, a1 = max(me.f0, b.f0), min(me.f0 + F, b.f0 + len(b.xz))
            d = np.hypot(*(me.xz[a0 - me.f0:a1 - me.f0] - b.xz[a0 - b.f0:a1 - b.f0]).T)
            val = me.track.radius + b.track.radius + margin - d
            part = worst[a0 - me.f0:a1 - me.f0]
            np.maximum(part, val, out=part)
            if np.any(val > 0):
                pen = np.full(F, -np.inf)
                pen[a0 - me.f0:a1 - me.f0] = val
                hits.append((b, pen))
        return worst, hits

    def cloud(self, me: Track, lo: Floats, hi: Floats, margin: float
              ) -> tuple[Ints, Points2, Floats]:
        """The reserved bodies' positions that may touch ``me`` within the box
        ``lo``-``hi`` (its route's): ``(frames (n,) offsets in me's window, points
        (n, 2), need (n,) the sum of the radii plus margin)``."""
        F = me.end_frame - me.start_frame + 1
        probe = _Body(me, me.start_frame, lo[None].repeat(max(F, 1), 0), lo, hi)
        reach = me.radius + self.max_radius + margin
        frames, pts, need = [], [], []
        for b in self.near(probe, reach):
            a0, a1 = max(me.start_frame, b.f0), min(me.end_frame + 1, b.f0 + len(b.xz))
            if a1 <= a0:
                continue
            xz = b.xz[a0 - b.f0:a1 - b.f0]
            keep = np.all((xz >= lo - reach) & (xz <= hi + reach), axis=1)
            frames.append(np.arange(a0, a1)[keep] - me.start_frame)
            pts.append(xz[keep])
            need.append(np.full(int(keep.sum()), me.radius + b.track.radius + margin))
        if not frames:
            return np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0)
        return np.concatenate(frames), np.concatenate(pts), np.concatenate(need)

    def pen_map(self, me: Track, samples: Points2, margin: float, first: int = 0,
                last: int | None = None,
                cloud: tuple[Ints, Points2, Floats] | None = None) -> Pen:
        """``(F, S)`` float32 penetration (units, 0 where clear) of ``me`` at each
        frame of its window from offset ``first`` to ``last`` (default: its end) at
        each sample point of its route, by the reserved bodies (``cloud``: their
        positions near the route, :meth:`cloud`, when already gathered)."""
        return self.pen_rows(me, samples, margin, first, last, cloud)[0]

    def pen_rows(self, me: Track, samples: Points2, margin: float, first: int = 0,
                 last: int | None = None,
                 cloud: tuple[Ints, Points2, Floats] | None = None
                 ) -> tuple[Pen, Ints, Ints]:
        """:meth:`pen_map`, and ``(F,)`` each frame's first and last sample it is
        not 0 at (first > last: none)."""
        last = me.end_frame - me.start_frame if last is None else \
            min(last, me.end_frame - me.start_frame)
        F = max(last - first + 1, 0)
        out = np.zeros((F, len(samples)), np.float32)
        lo = np.full(F, len(samples), np.int64)
        hi = np.full(F, -1, np.int64)
        if cloud is None:
            cloud = self.cloud(me, samples.min(axis=0), samples.max(axis=0), margin)
        fr, P, nd = cloud
        rows = (fr >= first) & (fr <= last)
        if not rows.any():
            return out, lo, hi
        _pen_fill(out, np.ascontiguousarray(fr[rows] - first, np.int64),
                  np.ascontiguousarray(P[rows], np.float64),
                  np.ascontiguousarray(nd[rows], np.float64),
                  np.ascontiguousarray(samples, np.float64), float(nd[rows].max()), lo, hi)
        return out, lo, hi


@numba.njit(cache=True, nogil=True)
def _pen_fill(out: Pen, fr: Ints, pts: Points2, need: Floats, samples: Points2,
              cell: float, lo: Ints, hi: Ints) -> None:
    """``out[fr[j], i]`` raised to ``need[j] - |samples[i] - pts[j]|`` where that is
    above 0, for every point ``j`` (at frame ``fr[j]``) and sample ``i``: the
    samples binned on a grid of ``cell`` (>= every ``need``), so that a point looks
    at the samples of the 3 x 3 cells around its own only.  ``lo``, ``hi`` (per
    frame) widened to every sample written."""
    S = len(samples)
    if S == 0 or len(fr) == 0:
        return
    x0, z0 = samples[0, 0], samples[0, 1]
    x1, z1 = x0, z0
    for i in range(S):
        x0, x1 = min(x0, samples[i, 0]), max(x1, samples[i, 0])
        z0, z1 = min(z0, samples[i, 1]), max(z1, samples[i, 1])
    cell = max(cell, 1e-9 * max(x1 - x0, z1 - z0, 1.0))
    nx, nz = int((x1 - x0) / cell) + 1, int((z1 - z0) / cell) + 1
    while nx * nz > max(4 * S, 1 << 20):        # (a coarser grid: more to look at)
        cell *= 2.0
        nx, nz = int((x1 - x0) / cell) + 1, int((z1 - z0) / cell) + 1
    head = np.full(nx * nz, -1, np.int64)
    nxt = np.full(S, -1, np.int64)
    for i in range(S - 1, -1, -1):
        c = int((samples[i, 0] - x0) / cell) * nz + int((samples[i, 1] - z0) / cell)
        nxt[i] = head[c]
        head[c] = i
    for j in range(len(fr)):
        f = fr[j]
        px, pz, nd = pts[j, 0], pts[j, 1], need[j]
        cx = int(math.floor((px - x0) / cell))
        cz = int(math.floor((pz - z0) / cell))
        for a in range(max(cx - 1, 0), min(cx + 1, nx - 1) + 1):
            for b in range(max(cz - 1, 0), min(cz + 1, nz - 1) + 1):
                i = head[a * nz + b]
                while i >= 0:
                    dx = samples[i, 0] - px
                    dz = samples[i, 1] - pz
                    v = nd - math.sqrt(dx * dx + dz * dz)
                    if v > 0.0:
                        v32 = np.float32(v)
                        if v32 > out[f, i]:
                            out[f, i] = v32
                            lo[f] = min(lo[f], i)
                            hi[f] = max(hi[f], i)
                    i = nxt[i]


def _max_radius(bodies: Sequence[_Body]) -> float:
    return max((b.track.radius for b in bodies), default=0.0)


# the tracks ---------------------------------------------------------------------------

def holds(tracks: Sequence[Track], frames: int) -> list[Track]:
    """The stretches of frames (of ``0..frames-1``) each subject spends on no
    statement, holding its place (as PCAL and the render do)."""
    out: list[Track] = []
    by: dict[str, list[Track]] = {}
    for t in tracks:
        by.setdefault(t.subject, []).append(t)
    for name in sorted(by):
        ts = sorted(by[name], key=lambda t: t.start_frame)
        first = ts[0]
        gaps: list[tuple[int, int, tuple[float, float, float]]] = []
        if first.start_frame > 0:
            gaps.append((0, first.start_frame - 1, first.paths[0].start))
        for a, b in zip(ts[:-1], ts[1:], strict=True):
            if b.start_frame > a.end_frame + 1:
                gaps.append((a.end_frame + 1, b.start_frame - 1,
                             max(a.paths, key=lambda p: p.end_frame).end))
        last = ts[-1]
        if last.end_frame < frames - 1:
            gaps.append((last.end_frame + 1, frames - 1,
                         max(last.paths, key=lambda p: p.end_frame).end))
        # on no statement the body has no `scale:`: its own size (as proximity reads it)
        radius = first.body_radius or first.radius
        for f0, f1, pt in gaps:
            p = pcal.Path(first.paths[0].subject, pt, pt, f0, f1, WAIT_ACTION)
            out.append(Track(-1, name, -1, radius, first.height, (p,), f0, f1))
    return out


def _route(track: Track, paths: Sequence[pcal.Path]) -> tuple[Points2, Floats]:
    """The route (k, 2) of a moving track's paths (its knots, repeated points
    dropped) and the heights (k,) along it."""
    pts = [(p.start, p.end) for p in sorted(paths, key=lambda p: p.start_frame)
           if p.start != p.end]
    seq = [pts[0][0]] + [e for _, e in pts]
    xyz = np.array(seq, np.float64)
    keep = np.ones(len(xyz), bool)
    keep[1:] = np.any(np.abs(np.diff(xyz[:, [0, 2]], axis=0)) > 0, axis=1)
    xyz = xyz[keep]
    return np.ascontiguousarray(xyz[:, [0, 2]]), xyz[:, 1]


def _cut(route: Points2, s: float) -> Points2:
    """The part of ``route (k, 2)`` from arc length ``s`` on."""
    cum = arc(route)
    if s <= 0:
        return route
    k = int(np.searchsorted(cum, s, side="right"))
    head = np.array([[np.interp(s, cum, route[:, 0]), np.interp(s, cum, route[:, 1])]])
    rest = route[k:]
    if len(rest) and float(np.hypot(*(rest[0] - head[0]))) <= 1e-9:
        rest = rest[1:]
    out: Points2 = np.vstack([head, rest])
    return out


def _arc_of(paths: Sequence[pcal.Path], f0: int, f1: int) -> Floats:
    """``(f1 - f0 + 1,)`` the distance walked along a track's route at each frame (its
    timing): its paths read as PCAL says, each mapped onto the arc length it covers
    (the route is its paths one after another, :func:`_route`)."""
    s = 0.0
    mapped = []
    for p in sorted(paths, key=lambda p: p.start_frame):
        run = math.hypot(p.end[0] - p.start[0], p.end[2] - p.start[2])
        mapped.append(replace(p, start=(s, 0.0, 0.0), end=(s + run, 0.0, 0.0)))
        s += run
    out: Floats = np.maximum.accumulate(positions(mapped, f0, f1)[:, 0])
    return out


def _paths_of(track: Track, route: Points2, heights: Floats, s: Floats,
              chord_ok: Callable[[Points2, Points2], bool] | None = None
              ) -> tuple[pcal.Path, ...]:
    """PCAL paths that follow the timing ``s (F,)`` along ``route``: walks between
    knots (walked through where they follow each other), waits as stationary
    ``stand`` paths; no faster than the timing itself."""
    cum = arc(route)
    vmax = float(np.max(np.diff(s))) if len(s) > 1 else None
    kn_s, kn_f = knots(route, s, track.start_frame, vmax, chord_ok)
    ref = track.paths[0]
    action = next(p.action for p in track.paths if p.start != p.end)
    params = next(p.params for p in track.paths if p.start != p.end)

    # every knot's place at once (as np.interp gives each alone), rounded as PCAL is
    at = {float(q): (round(x, 4) + 0.0, round(y, 4) + 0.0, round(z, 4) + 0.0)
          for q, x, y, z in zip(kn_s.tolist(), np.interp(kn_s, cum, route[:, 0]).tolist(),
                                np.interp(kn_s, cum, heights).tolist(),
                                np.interp(kn_s, cum, route[:, 1]).tolist(), strict=True)}

    def point(q: float) -> tuple[float, float, float]:
        return at[float(q)]

    out: list[pcal.Path] = []
    n = len(kn_s)
    k = 0
    while k < n - 1:
        if kn_s[k + 1] > kn_s[k]:
            # a run of moving pieces up to the next wait (or the end)
            j = k
            while j < n - 1 and kn_s[j + 1] > kn_s[j]:
                j += 1
            for m in range(k, j):
                last = m == j - 1
                out.append(pcal.Path(ref.subject, point(kn_s[m]), point(kn_s[m + 1]),
                                     int(kn_f[m]), int(kn_f[m + 1]) - (0 if last else 1),
                                     action, params))
            k = j
        else:
            j = k
            while j < n - 1 and kn_s[j + 1] <= kn_s[j]:
                j += 1
            a, b = int(kn_f[k]) + 1, int(kn_f[j]) - (1 if j < n - 1 else 0)
            if k == 0:
                a = int(kn_f[k])
            if b >= a:
                pt = point(kn_s[k])
                out.append(pcal.Path(ref.subject, pt, pt, a, b, WAIT_ACTION, params))
            k = j
    return tuple(out)


# the stage ----------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Options:
    margin: float = 0.0          # heights added to the sum of the radii while planning
    swaps: bool = True
    detours: bool = True
    weights: Weights = Weights()


def solve(tracks: Sequence[Track], frames: int, fps: float, options: Options = Options(),
          reroute: Reroute | None = None, chord: Chord | None = None) -> Result:
    """Make the ``tracks`` (every statement of every subject) keep clear of each
    other over frames ``0..frames-1``; see the module docstring.  ``chord(track, a,
    b)``: whether the straight chord a -> b keeps the track's body clear of the
    scene (a knot may then be dropped to keep a re-timed walk within its pace)."""
    st = _Solver(tracks, frames, fps, options, reroute, chord)
    return st.run()


class _Solver:
    def __init__(self, tracks: Sequence[Track], frames: int, fps: float, options: Options,
                 reroute: Reroute | None, chord: Chord | None = None) -> None:
        self.tracks = list(tracks)
        self.frames, self.fps, self.opt, self.reroute = frames, fps, options, reroute
        self.chord = chord
        self.res = _Reserved()
        self.paths: dict[int, tuple[pcal.Path, ...]] = {}
        self.routes: dict[int, Points2] = {}
        self.conflicts: list[Conflict] = []
        self.swapped: set[tuple[int, int, int]] = set()
        self._bodies: dict[int, tuple[tuple[pcal.Path, ...], _Body]] = {}

    def current(self, t: Track) -> tuple[pcal.Path, ...]:
        return self.paths.get(t.key, t.paths)

    def body(self, t: Track, paths: tuple[pcal.Path, ...]) -> _Body:
        """``t``'s body with ``paths`` (the last one asked for each track is kept:
        the yielding asks for the same one several times)."""
        got = self._bodies.get(t.key)
        if got is None or got[0] is not paths:
            got = (paths, _body(t, paths))
            self._bodies[t.key] = got
        return got[1]

    def run(self) -> Result:
        fixed = [t for t in self.tracks if not t.moving] + holds(self.tracks, self.frames)
        moving = sorted((t for t in self.tracks if t.moving),
                        key=lambda t: (t.statement, t.subject, t.start_frame))
        for t in sorted(fixed, key=lambda t: (t.start_frame, t.subject)):
            b = self.body(t, t.paths)
            for other, pen in self.res.overlap(b)[1]:
                self._report(t, other, b, pen, "unsolved", self._closest_pair(b, other))
            self.res.add(b)
        groups: dict[int, list[Track]] = {}
        for t in moving:
            groups.setdefault(t.statement, []).append(t)
        for t in moving:
            members = groups[t.statement]
            if len(members) > 1:
                if t is members[0]:
                    self.place_group(members)
            else:
                self.place(t)
        closest = self._closest()
        return Result(self.paths, self.routes, tuple(self.conflicts), closest)

    # a group statement ----------------------------------------------------------------
    def place_group(self, members: list[Track]) -> None:
        """A group's members yield together: the member most in the way is re-timed,
        and the others keep the same share of their own way at every frame, so the
        formation holds.  Where that does not keep every member clear, each member
        is placed alone (:meth:`place`)."""
        bodies = [self.body(m, m.paths) for m in members]
        hits = [self.res.overlap(b)[1] for b in bodies]
        if not any(hits):
            # clear of everyone else: and of each other (single file may not be)?
            added: list[_Body] = []
            for b in bodies:
                if self.res.overlap(b)[1]:
                    break
                self.res.add(b)
                added.append(b)
            if len(added) == len(bodies):
                return
            for b in added:
                self.res.remove(b.track.key)
            for m in members:
                self.place(m)
            return
        k = max(range(len(members)), key=lambda i: _total(hits[i]))
        lead = members[k]
        got = self.retimed(lead, lead.paths)
        if got is not None and got[1] <= 0:
            lead_route, _ = _route(lead, lead.paths)
            share = _arc_of(got[0], lead.start_frame, lead.end_frame) \
                / max(float(arc(lead_route)[-1]), 1e-12)
            plans: list[tuple[Track, tuple[pcal.Path, ...]]] = []
            for m in members:
                if m is lead:
                    plans.append((m, got[0]))
                    continue
                route, heights = _route(m, m.paths)
                if len(route) < 2 or m.start_frame != lead.start_frame \
                        or m.end_frame != lead.end_frame:
                    break
                chord = None if self.chord is None else \
                    (lambda p, q, m=m: self.chord(m, p, q))        # type: ignore[misc]
                s = np.minimum(share, 1.0) * float(arc(route)[-1])
                plans.append((m, _paths_of(m, route, heights, s, chord)))
            if len(plans) == len(members):
                placed: list[_Body] = []
                for m, paths in plans:
                    nb = self.body(m, paths)
                    if self.res.overlap(nb)[1]:
                        break
                    self.res.add(nb)
                    placed.append(nb)
                if len(placed) == len(members):
                    how = "wait" if got[2] else "speed"
                    for (m, paths), b, h in zip(plans, bodies, hits, strict=True):
                        if paths is not m.paths:
                            self.paths[m.key] = paths
                        nb = next(p for p in placed if p.track is m)
                        for other, pen in h:
                            self._report(m, other, b, pen, how, self._closest_pair(nb, other))
                    return
                for nb in placed:
                    self.res.remove(nb.track.key)
        for m in members:
            self.place(m)

    # one moving statement ------------------------------------------------------------
    def place(self, t: Track) -> None:
        b = self.body(t, t.paths)
        _, hits = self.res.overlap(b)
        if not hits:
            self.res.add(b)
            return
        how, paths, route, pen = self.yield_to(t, t.paths, hits)
        if pen > 0 and self.opt.swaps and not _at_ends(hits, True):
            # boxed in: by one earlier moving statement as first planned, or, after
            # yielding, by one alone
            for mine, mine_route, blockers in (
                    (t.paths, None, hits), (paths, route, self.res.overlap(self.body(t, paths))[1])):
                if self.swap(t, mine, mine_route, blockers, hits):
                    return
        if paths is not t.paths:
            self.paths[t.key] = paths
        if route is not None:
            self.routes[t.key] = route
        nb = self.body(t, paths)
        _, left = self.res.overlap(nb)
        if left:
            for other, p in left:
                self._report(t, other, nb, p, "unsolved", self._closest_pair(nb, other))
        else:
            for other, p in hits:
                self._report(t, other, b, p, how, self._closest_pair(nb, other))
        self.res.add(nb)

    def yield_to(self, t: Track, paths: tuple[pcal.Path, ...],
                 hits: list[tuple[_Body, Floats]]
                 ) -> tuple[str, tuple[pcal.Path, ...], Points2 | None, float]:
        """(how, paths, new route or None, penetration left) of the cheapest way
        for ``t`` to keep clear of what is reserved."""
        best: tuple[str, tuple[pcal.Path, ...], Points2 | None, float] = \
            ("unsolved", paths, None, _total(hits))
        got = self.retimed(t, paths)
        if got is not None and got[1] < best[3]:
            best = ("wait" if got[2] else "speed", got[0], None, got[1])
        # (where another body stands on its start or its end, no route helps)
        if best[3] > 0 and self.opt.detours and self.reroute is not None \
                and not _at_ends(hits):
            alt = self.reroute(t, self._discs(t, hits))
            if alt is not None:
                route, alt_paths = alt
                _, ah = self.res.overlap(self.body(t, alt_paths))
                cand = (alt_paths, _total(ah))
                if cand[1] > 0:
                    rt = self.retimed(t, alt_paths)
                    if rt is not None and rt[1] < cand[1]:
                        cand = (rt[0], rt[1])
                if cand[1] < best[3]:
                    best = ("detour", cand[0], route, cand[1])
        return best

    def retimed(self, t: Track, paths: tuple[pcal.Path, ...]
                ) -> tuple[tuple[pcal.Path, ...], float, int] | None:
        """Re-time ``paths`` of ``t`` against the reservations: (paths, penetration
        left (summed over frames, units), waits in the middle) or None."""
        route, heights = _route(t, paths)
        if len(route) < 2:
            return None
        xz = self.body(t, paths).xz
        s0 = _arc_of(paths, t.start_frame, t.end_frame)
        length = float(arc(route)[-1])
        step = max(t.speeds[1], length * self.fps / max(t.end_frame - t.start_frame, 1)) \
            / self.fps
        # planned with a margin: PCAL's straight chords between knots, its rounding
        pad = self.opt.margin * t.height + 0.6 * step + 1e-3 * t.height

        # the table starts a few seconds before the first conflict (the timing
        # before it stays), and first reaches only a little past the first timing's
        # arrival; the whole statement when that does not keep clear
        _, hits = self.res.overlap(self.body(t, paths))
        over = [int(np.argmax(p > 0)) for _, p in hits if np.any(p > 0)]
        lead = max(min(over, default=0) - int(3.0 * self.fps), 0)
        arrive = t.start_frame + int(np.searchsorted(s0, length - 1e-6 * max(length, 1.0)))
        slack = max(3.0 * self.fps, 0.5 * (arrive - t.start_frame))
        # and within a few seconds of the first timing (waits longer than that: the
        # wider tables after it)
        horizon = min(arrive + int(slack), t.end_frame)
        # each wider table in bands doubling from there (a band is far cheaper than
        # the whole table), skipping those in which no walk at all keeps clear
        tries: list[tuple[int, int, float | None]] = [(lead, horizon, BAND_SECONDS)]
        wide = [(lead, horizon)] if horizon < t.end_frame else []
        wide += [(lead, t.end_frame)] if lead > 0 else []
        wide.append((0, t.end_frame))
        for k0, until in wide:
            wider = 2 * BAND_SECONDS
            while wider < (until - t.start_frame - k0) / self.fps:
                tries.append((k0, until, wider))
                wider *= 2
            tries.append((k0, until, None))
        best: tuple[tuple[pcal.Path, ...], float, int] | None = None
        near = self.res.cloud(t, route.min(axis=0), route.max(axis=0), pad)   # every try's
        tables: dict[tuple[int, int], Table | None] = {}    # one per window, for its bands
        whole: set[tuple[int, int]] = set()     # windows already solved without a band
        tried: set[tuple[int, int]] = set()     # windows already solved in a band

        def table(k0: int, until: int) -> Table | None:
            if (k0, until) not in tables:
                s_start = float(s0[k0])
                sub = _cut(route, s_start)
                tab = None
                if len(sub) >= 2:
                    if k0 == 0:
                        ease = 0.0 if t.ease_in or len(xz) < 2 else \
                            float(np.hypot(*(xz[1] - xz[0])) * self.fps)
                    else:
                        ease = float(s0[k0] - s0[k0 - 1]) * self.fps

                    def pen_of(samples: Points2) -> tuple[Pen, Ints, Ints]:
                        return self.res.pen_rows(t, samples, pad, k0, until - t.start_frame,
                                                 near)

                    tab = Table(sub, t.start_frame + k0, t.end_frame, self.fps, pen_of,
                                s0[k0:] - s_start, t.speeds, t.accel, t.height, ease,
                                self.opt.weights, until)
                    tab = tab if tab.ok else None
                tables[(k0, until)] = tab
            return tables[(k0, until)]

        # per window, the narrowest band known to hold a clear walk and the widest
        # known not to (math.inf: the whole table): a wider band holds all a narrower
        # one does
        known: dict[tuple[int, int], tuple[float | None, float]] = {}

        def hopeful(tab: Table, k0: int, until: int, band: float | None) -> bool:
            yes, no = known.get((k0, until), (None, -1.0))
            b = math.inf if band is None else band
            if yes is not None and b >= yes:
                return True
            if b <= no:
                return False
            ok = tab.can_clear(band, pad)
            if ok:
                yes = b
            else:
                no = b
                if band is not None and not tab.can_clear(None, pad):
                    no = math.inf               # not even the whole table: no band
            known[(k0, until)] = (yes, no)
            return ok

        def attempt(k0: int, until: int, band: float | None, check: bool
                    ) -> tuple[tuple[pcal.Path, ...], float, int, bool] | None:
            tab = table(k0, until)
            if tab is None or (check and not hopeful(tab, k0, until, band)):
                return None
            prof = tab.solve(band)
            if prof is None:
                return None
            s = np.concatenate([s0[:k0], float(s0[k0]) + prof.s])
            chord = None if self.chord is None else \
                (lambda p, q, t=t: self.chord(t, p, q))      # type: ignore[misc]
            new = _paths_of(t, route, heights, s, chord)
            _, left = self.res.overlap(self.body(t, new))
            return new, _total(left), prof.waits, prof.whole

        for k0, until, band in dict.fromkeys(tries):
            if (k0, until) in whole or (band is not None and (k0, until) in tried):
                continue
            # (until a table gave a timing at all, each is solved: the least overlap)
            check = best is not None
            got = attempt(k0, until, band, check)
            if got is None:
                continue
            tab = table(k0, until)
            if got[1] > 0 and tab is not None and (check or hopeful(tab, k0, until, band)):
                # a band that holds a clear walk and still does not keep clear: the
                # acceleration or the costs are in the way, not the band; the whole
                # table next (not the bands between)
                tried.add((k0, until))
            if got[3]:
                whole.add((k0, until))
            if best is None or got[1] < best[1]:
                best = got[:3]
            if best[1] <= 0:
                break
        return best

    def swap(self, t: Track, mine: tuple[pcal.Path, ...], mine_route: Points2 | None,
             blockers: list[tuple[_Body, Floats]], hits: list[tuple[_Body, Floats]]) -> bool:
        """Where ``t`` with ``mine`` is in the way of one earlier moving statement
        alone (``blockers``), keep ``mine`` and plan that one against it instead
        (once per pair); True when that clears both.  ``hits``: ``t``'s conflicts
        as first planned (for the report)."""
        if len(blockers) != 1 or blockers[0][0].track.statement < 0 \
                or not blockers[0][0].track.moving:
            return False
        old = blockers[0][0]
        o = old.track
        pair = (min(t.key, o.key), max(t.key, o.key), len(mine))
        if pair in self.swapped:
            return False
        self.swapped.add(pair)
        self.res.remove(o.key)
        body = self.body(t, mine)
        if self.res.overlap(body)[1]:                 # boxed in by others too
            self.res.add(old)
            return False
        self.res.add(body)
        _, oh = self.res.overlap(old)
        how, opaths, oroute, pen = self.yield_to(o, self.current(o), oh)
        if pen > 0:
            self.res.remove(t.key)
            self.res.add(old)
            return False
        if mine is t.paths:
            self.paths.pop(t.key, None)
        else:
            self.paths[t.key] = mine
        if mine_route is not None:                    # kept its detour: draw that route
            self.routes[t.key] = mine_route
        else:
            self.routes.pop(t.key, None)
        self.paths[o.key] = opaths
        if oroute is not None:
            self.routes[o.key] = oroute
        # the other was planned again: what it yielded for before no longer stands
        self.conflicts = [c for c in self.conflicts if c.key != o.key]
        nob = self.body(o, opaths)
        self.res.add(nob)
        first = next((p for b, p in hits if b.track.key == o.key), blockers[0][1])
        self._report(t, nob, self.body(t, t.paths), first, "swap", self._closest_pair(body, nob))
        return True

    # bookkeeping ---------------------------------------------------------------------
    def _discs(self, t: Track, hits: list[tuple[_Body, Floats]]) -> Floats:
        """``(n, 3)`` discs (x, z, radius) to block on the grid for a detour: each
        body in the way where it was in the way, as a disc of both radii."""
        out: list[tuple[float, float, float]] = []
        margin = self.opt.margin * t.height
        for b, pen in hits:
            fr = np.nonzero(pen > 0)[0] + t.start_frame
            fr = fr[(fr >= b.f0) & (fr < b.f0 + len(b.xz))]
            pts = b.xz[fr - b.f0]
            # one disc per body length of movement is enough
            r = t.radius + b.track.radius + margin
            last: Floats | None = None
            for p in pts:
                if last is None or math.dist(p, last) > r / 2:
                    out.append((float(p[0]), float(p[1]), r))
                    last = p
        return np.array(out, np.float64).reshape(-1, 3)

    def _closest_pair(self, a: _Body, b: _Body) -> float:
        a0, a1 = max(a.f0, b.f0), min(a.f0 + len(a.xz), b.f0 + len(b.xz))
        if a1 <= a0:
            return math.inf
        return float(np.hypot(*(a.xz[a0 - a.f0:a1 - a.f0] - b.xz[a0 - b.f0:a1 - b.f0]).T).min())

    def _report(self, t: Track, other: _Body, at: _Body, pen: Floats, how: str,
                after: float) -> None:
        """Record a conflict of ``t`` with ``other``: its frames and deepest place
        from ``pen (F,)`` over ``at``'s frames (the plan it was found in)."""
        over = np.nonzero(pen > 0)[0]
        if len(over) == 0:
            return
        k = int(over[np.argmax(pen[over])])
        # the run of overlapping frames around the deepest one
        a = b = k
        while a > 0 and pen[a - 1] > 0:
            a -= 1
        while b + 1 < len(pen) and pen[b + 1] > 0:
            b += 1
        o = other.track
        where = "start" if pen[0] > 0 else "end" if pen[-1] > 0 else ""
        if where:
            k = 0 if where == "start" else len(pen) - 1
        self.conflicts.append(Conflict(
            t.subject, t.statement, o.subject, o.statement, (a + at.f0, b + at.f0),
            (float(at.xz[k, 0]), float(at.xz[k, 1])), t.radius + o.radius, float(after), how,
            t.key, where))

    def _closest(self) -> dict[tuple[str, str], float]:
        """The closest approach of every pair of subjects that come within four
        body widths of each other (others are far apart: left out)."""
        out: dict[tuple[str, str], float] = {}
        bodies = self.res.bodies
        reach = 8 * self.res.max_radius
        for a in bodies:
            for b in self.res.near(a, reach):
                if a.track.subject >= b.track.subject:
                    continue
                d = self._closest_pair(a, b)
                if math.isfinite(d):
                    key = (a.track.subject, b.track.subject)
                    out[key] = min(out.get(key, math.inf), d)
        return dict(sorted(out.items()))


def _at_ends(hits: Sequence[tuple[_Body, Floats]], fixed_only: bool = False) -> bool:
    """Whether a body (``fixed_only``: one that cannot yield either) is in the way
    at the first or the last frame, where the statement's place is fixed."""
    return any((p[0] > 0 or p[-1] > 0) and not (fixed_only and b.track.moving
                                                and b.track.statement >= 0)
               for b, p in hits)


def _total(hits: Sequence[tuple[_Body, Floats]]) -> float:
    """Penetration summed over frames and bodies (units)."""
    return sum(float(np.maximum(p, 0.0).sum()) for _, p in hits)


__all__ = ["Conflict", "Options", "Result", "Track", "Weights", "holds", "positions", "solve"]
