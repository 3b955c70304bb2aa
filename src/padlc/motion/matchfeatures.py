"""The candidates of motion matching: every frame of an action's clips, with its features.

:func:`match_database` turns the clips of one action into one table of
candidate frames (with the transitions of the action's start and stop clips,
``<action>_start`` and ``<action>_stop``, marked by ``part``: a start's frames from its
first steps until it first walks at its steady pace, half a second on; a stop's from
half a second before it last walks at it to its last steps; their features are those
of the whole take, so a start's last candidates look ahead into its walk), built once
per :class:`~padlc.motion.database.ClipDatabase`
and action (kept in memory, :func:`functools.lru_cache`: the last 8 tables,
and so their databases, stay alive; no disk cache: a table takes milliseconds).
Each candidate is described in *its body's frame*: the origin is its clip's root
path smoothed over ``smooth_seconds``, the forward axis its clip's smoothed
facing.  That is the frame the synthesiser puts on the PCAL path: the output root
is the PCAL position plus the clip's own sway about its smoothed path, turned with
the path's heading.

How a clip is smoothed depends on whether it is a *loop* (:func:`is_loop`: its
last frame is its first one period on, as the built-in gaits' whole cycles are).
A loop is smoothed round the loop, and its features look ahead round it: its
ends are frames like any other, and playing on past its last frame is going
round (:mod:`padlc.motion.matching`), not a switch.  Another clip (a capture) is
smoothed by a quadratic fitted over the window (:func:`padlc.motion.heading.smooth_fit`),
which keeps a take's speeding-up first steps and its curves where the moving
average lags the one and cuts inside the other: the figure-eight's first second
sat 4.1 % of the height off its moving-average path (2.3 % now), and the search
lands there (a take's start is where it is slowest and straightest).

Features (Clavet 2016, Holden et al. 2020), ``D = 4k + 15`` numbers per frame
for ``k`` horizons, in heights and heights per second:

===============  =====  ===================================================
group            dims   what
===============  =====  ===================================================
travel           k      arc length of the smoothed root path to each horizon ahead
turn             3k     at each horizon: the sideways (x) part of the chord in the
                        body frame, and (sin, cos) of the facing change
feet             6      both ankles' positions relative to the root, body frame
feet velocity    6      both ankles' velocities, body frame
hip velocity     3      the root's velocity, body frame
===============  =====  ===================================================

The future trajectory is split in two groups, weighted apart, because the
synthesiser follows the PCAL path by arc length (its time warp) and turns the
body with the path whatever the clip does: how far the clip travels decides
whether it can follow the path within the rate band; how it turns only adds its
lean.  (On a curve a chord is shorter than the arc: matching chord positions, as
in games, would favour clips too slow to follow it.)

Each group is normalised by the mean over its dimensions of their standard
deviations over the candidates (Holden's choice, rather than per dimension: a
dimension that hardly varies -- the sideways travel of straight walks -- would
otherwise be blown up to the weight of one that does), then multiplied by its
weight.  The turn group's scale has a floor of 0.2 (the sine of 12 degrees), so
that in a database whose clips hardly turn (the CMU walks turn less than 26
degrees in a take) small differences of turning do not outweigh the rest.

A horizon beyond the clip's end is extrapolated from its last half second (its
mean velocity; its facing held: a gait's facing sways with every step, and that
sway's rate extrapolated would be a turn): what the clip would do if it went on,
which is what a search landing near the end asks of the next clip.

The root's sway is its offset from the smoothed path, in the body frame, with that
offset's own moving average taken away: the within-stride sway, without the bias
of a curved clip (a moving average cuts inside a curve: a few per cent of the
height on the figure-eight walk of ``../shared/mocap/other``), which would put the
root off the PCAL.

Glossary: ``N`` candidates, ``K`` clips, ``J`` joints, ``D`` features;
``rot (N, J, 4)`` quaternions (w, x, y, z), ``trans (N, J, 3)``; headings
radians about +Y (0 = facing +Z).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..arrays import Bools, Floats, Ints, Positions, Quats
from .database import ClipDatabase, facing, transition_of
from .footlock import ankles
from .heading import smooth, smooth_fit, turn_xz
from .skeleton import Motion, qmul, qyaw

#: The feature groups, in column order, with the floor of their scale (so that a
#: group no candidate varies, such as the facing of straight clips, stays finite).
GROUPS = ("travel", "turn", "feet", "feet velocity", "hip velocity")
_SCALE_FLOOR = (0.05, 0.2, 0.02, 0.05, 0.05)
_EXTRAPOLATE_SECONDS = 0.5
#: A clip is a loop (:func:`is_loop`) if its last frame is its first to within these:
#: degrees of every joint's rotation, heights of the root's height.
LOOP_DEGREES = 1.0
LOOP_HEIGHT = 0.005


@dataclass(frozen=True, slots=True, eq=False)
class MatchDatabase:
    """Every frame of one action's clips as a candidate (see the module notes).

    ``clip (N,)`` the database clip of each candidate, ``frame (N,)`` its frame in
    it, ``first (N,)`` and ``last (N,)`` the candidate indices of its clip's first and
    last candidates (a transition clip's are the frames of its transition,
    :func:`_transition_span`), ``part (N,)`` what its clip is to the action (:data:`OWN`,
    :data:`START`, :data:`STOP`); ``trans``
    ``(N, J, 3)`` and ``rot (N, J, 4)`` the pose in the body frame (the root's
    translation: its sway (x, z) about the smoothed path, turned into the body
    frame, and its height y; the root's rotation about the smoothed facing);
    ``dist (N,)`` arc length along the clip's smoothed path (database units);
    ``raw (N, D)`` the features, ``mean (D,)`` and ``weight (D,)`` their
    normalisation (``(raw - mean) * weight`` is what is compared) and ``feats``
    ``(N, D)`` the normalised ones; ``trajectory`` the number of leading columns
    that the query's path part fills (travel and turn); ``loop (N,)`` whether the
    candidate's clip is a loop (:func:`is_loop`)."""

    clip: Ints
    frame: Ints
    first: Ints
    last: Ints
    part: Ints
    trans: Positions
    rot: Quats
    dist: Floats
    raw: Floats
    mean: Floats
    weight: Floats
    feats: Floats
    trajectory: int
    loop: Bools

    def normalise(self, raw: Floats) -> Floats:
        """``raw (..., D)`` features in the compared units."""
        out: Floats = (raw - self.mean) * self.weight
        return out

    def normalise_trajectory(self, raw: Floats) -> Floats:
        """``raw (..., trajectory)``: the leading (travel and turn) features."""
        nt = self.trajectory
        out: Floats = (raw - self.mean[:nt]) * self.weight[:nt]
        return out


def horizon_frames(horizons: tuple[float, ...], fps: float) -> Ints:
    """Frames ahead of each horizon (seconds) at ``fps``, at least one."""
    return np.maximum(np.round(np.asarray(horizons, np.float64) * fps), 1).astype(np.int64)


def _ahead(x: Floats, k: int, n_ext: int, loop: bool = False) -> Floats:
    """``x (F, ...)`` ``k`` frames on; beyond the end extrapolated from the last
    ``n_ext`` frames' mean step (0: held), or, for a ``loop`` (``x[-1]`` is ``x[0]``
    one period on), the clip going round again."""
    f = len(x)
    idx = np.arange(f) + k
    if loop and f > 1:
        p = f - 1
        wraps = (idx // p).astype(np.float64).reshape((-1,) + (1,) * (x.ndim - 1))
        looped: Floats = x[idx % p] + wraps * (x[-1] - x[0])
        return looped
    out = x[np.minimum(idx, f - 1)].copy()
    if n_ext <= 0:
        return out
    m = max(min(n_ext, f - 1), 1)
    step = (x[-1] - x[-1 - m]) / m if f > 1 else np.zeros_like(x[0])
    over = np.maximum(idx - (f - 1), 0).astype(np.float64)
    out += over.reshape((-1,) + (1,) * (x.ndim - 1)) * step
    return out


def is_loop(motion: Motion, height: float) -> bool:
    """Whether a clip's last frame is its first one period on (the built-in gaits:
    a whole number of cycles): every joint's rotation, the root's included, within
    LOOP_DEGREES, the root's height within LOOP_HEIGHT of the height.  Its root may
    have travelled, not turned: a loop is played round by translating it
    (:func:`_smooth_clip`, :func:`_ahead`), so a turn on the spot (the built-in
    turn_left) is not one."""
    rot, trans = motion.rot, motion.trans
    if len(rot) < 3:
        return False
    dots = np.clip(np.abs(np.einsum("jk,jk->j", rot[0], rot[-1])), 0.0, 1.0)
    return bool(2.0 * np.arccos(dots).max() < math.radians(LOOP_DEGREES)
                and abs(trans[0, 0, 1] - trans[-1, 0, 1]) < LOOP_HEIGHT * height)


def _smooth_clip(x: Floats, n: int, loop: bool) -> Floats:
    """``x (F, ...)`` of one clip smoothed over ``n`` frames: a loop as the periodic
    signal it is (a moving average round the loop, :func:`smooth` of the clip played
    round as often as the window needs), another clip by :func:`smooth_fit`."""
    f = len(x)
    if not loop or f < 3:
        return smooth_fit(x, n)
    p = f - 1
    reps = int(math.ceil(n / p)) + 1
    d = x[-1] - x[0]
    ext = np.concatenate([x[:p] + r * d for r in range(-reps, reps + 1)])
    out: Floats = smooth(ext, n)[reps * p:reps * p + f]
    return out


def _clip_table(db: ClipDatabase, i: int, feet: list[int], hz: Ints, win: int
                ) -> tuple[Positions, Quats, Floats, Floats, bool]:
    """One clip's body-frame poses, arc length and raw features, and whether it is a
    loop."""
    c = db.clips[i]
    pos, trans, rot = c.pos, c.motion.trans.copy(), c.motion.rot.copy()
    f = len(rot)
    loop = is_loop(c.motion, db.height)
    path = _smooth_clip(trans[:, 0, [0, 2]], win, loop)
    head = _smooth_clip(np.unwrap(facing(db.skeleton, pos, rot)), win // 2, loop)
    dist = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    h = db.height
    n_ext = max(int(round(_EXTRAPOLATE_SECONDS * db.fps)), 1)
    cols = []
    cols += [(_ahead(dist, int(k), n_ext, loop) - dist)[:, None] / h for k in hz]
    cols += [turn_xz(-head, _ahead(path, int(k), n_ext, loop) - path)[:, :1] / h for k in hz]
    turns = [_ahead(head, int(k), 0, loop) - head for k in hz]
    cols += [np.stack([np.sin(t), np.cos(t)], -1) for t in turns]
    root = pos[:, 0]
    for j in feet:                                      # positions relative to the root
        rel = pos[:, j] - root
        cols.append(np.column_stack([turn_xz(-head, rel[:, [0, 2]]), rel[:, 1]])[:, [0, 2, 1]]
                    / h)
    for j in feet:
        v = np.gradient(pos[:, j], axis=0) * db.fps if f > 1 else np.zeros((f, 3))
        cols.append(np.column_stack([turn_xz(-head, v[:, [0, 2]]), v[:, 1]])[:, [0, 2, 1]] / h)
    v = np.gradient(root, axis=0) * db.fps if f > 1 else np.zeros((f, 3))
    cols.append(np.column_stack([turn_xz(-head, v[:, [0, 2]]), v[:, 1]])[:, [0, 2, 1]] / h)
    raw = np.concatenate(cols, axis=1)
    # the pose in the body frame: sway about the smoothed path, facing removed
    sway = turn_xz(-head, trans[:, 0, [0, 2]] - path)
    sway -= _smooth_clip(sway, win, loop)     # a curve's bias (the smoothed path cuts inside)
    trans[:, 0, 0], trans[:, 0, 2] = sway[:, 0], sway[:, 1]
    rot[:, 0] = qmul(qyaw(-head), rot[:, 0])
    return trans, rot, dist, raw, loop


#: What a candidate's clip is to the action: its own, a start from standing, a stop.
OWN, START, STOP = 0, 1, 2
#: A start's candidates begin where its pace first reaches this share of its steady
#: pace (its standing lead left out: the synthesiser stands the body before a walk);
#: a stop's end where it last does.
MOVING = 0.1
#: A start is over where its pace first reaches this share of its steady pace ...
STEADY = 0.9
#: ... and its candidates run this many seconds on (a stop's, this many before).
STEADY_ROOM = 0.5


@functools.lru_cache(maxsize=8)
def match_database(db: ClipDatabase, action: str, horizons: tuple[float, ...],
                   weights: tuple[float, ...], smooth_seconds: float) -> MatchDatabase:
    """The candidates of ``action``'s clips in ``db`` (see the module notes);
    ``weights``: one per feature group of :data:`GROUPS`."""
    idx = [int(i) for i in db.indices(action)]
    if not idx:
        raise ValueError(f"no clips of action {action!r}")
    own = len(idx)
    idx += [int(i) for i in db.transitions(action)]
    feet = ankles(db.clips[idx[0]].motion)[:2]
    hz = horizon_frames(horizons, db.fps)
    win = max(int(round(smooth_seconds * db.fps)), 1)
    parts = [_clip_table(db, i, feet, hz, win) for i in idx]
    starts = [transition_of(db.clips[i].action) == (action, "start") for i in idx[own:]]
    spans = [(0, len(p[1])) for p in parts[:own]]
    spans += [_transition_span(p[2], is_start, db.fps, db.height)
              for p, is_start in zip(parts[own:], starts, strict=True)]
    parts = [(p[0][a:b], p[1][a:b], p[2][a:b], p[3][a:b], p[4] and (a, b) == (0, len(p[1])))
             for p, (a, b) in zip(parts, spans, strict=True)]
    offset = np.array([a for a, _ in spans], np.int64)   # (clips,) source frame of the first
    lengths = np.array([len(p[1]) for p in parts], np.int64)
    start = np.concatenate([[0], np.cumsum(lengths)])
    clip = np.repeat(np.array(idx, np.int64), lengths)
    frame = np.concatenate([np.arange(n, dtype=np.int64) + a
                            for n, a in zip(lengths, offset, strict=True)])
    first = np.repeat(start[:-1], lengths)
    last = np.repeat(start[1:] - 1, lengths)
    part = np.repeat(np.array([OWN] * own + [START if is_start else STOP for is_start in starts],
                              np.int64), lengths)
    trans = np.concatenate([p[0] for p in parts])
    rot = np.concatenate([p[1] for p in parts])
    dist = np.concatenate([p[2] for p in parts])
    raw = np.concatenate([p[3] for p in parts])
    loop = np.repeat(np.array([p[4] for p in parts], bool), lengths)
    k = len(hz)
    sizes = (k, 3 * k, 3 * len(feet), 3 * len(feet), 3)
    if len(weights) != len(sizes):
        raise ValueError(f"{len(weights)} feature weights for {len(sizes)} groups")
    std = raw.std(axis=0)
    weight = np.concatenate([np.full(n, w / max(float(std[a:a + n].mean()) if n else 0.0, fl))
                             for n, w, fl, a in zip(sizes, weights, _SCALE_FLOOR,
                                                    np.cumsum((0,) + sizes[:-1]), strict=True)])
    mean = raw.mean(axis=0)
    feats = (raw - mean) * weight
    out = MatchDatabase(clip, frame, first, last, part, trans, rot, dist, raw, mean, weight,
                        feats, 4 * k, loop)
    for a in (clip, frame, first, last, part, trans, rot, dist, raw, mean, weight, feats, loop):
        a.flags.writeable = False
    return out


def _transition_span(dist: Floats, start: bool, fps: float, height: float
                     ) -> tuple[int, int]:
    """The frames ``[a, b)`` of a start (``start``) or stop clip (arc length ``dist
    (F,)`` of its smoothed root path) that are its transition: a start's from where it
    first moves at MOVING of its steady pace (the median pace of its second half) until
    it first walks at STEADY of it, a stop's from where it last walks at STEADY of the
    steady pace of its first half until it last moves at MOVING of it; ``STEADY_ROOM``
    seconds more of the walk, for a search to land and play on from."""
    v = np.gradient(dist) * fps / height if len(dist) > 1 else np.zeros(len(dist))
    n = len(v)
    room = int(round(STEADY_ROOM * fps))
    if not start:                                   # a stop is a start played backwards
        a, b = _transition_span(dist[-1] - dist[::-1], True, fps, height)
        return n - b, n - a
    pace = float(np.median(v[n // 2:]))
    moves = np.flatnonzero(v >= MOVING * pace)
    steady = np.flatnonzero(v >= STEADY * pace)
    a = int(moves[0]) if moves.size else 0
    b = int(steady[0]) if steady.size else n
    return a, min(max(b, a + 1) + room, n)


def room_frames(search_seconds: float, max_rate: float, db_fps: float) -> int:
    """Source frames a landed-on candidate must have left in its clip: enough to
    play until the next search at the fastest rate."""
    return int(math.ceil(search_seconds * max_rate * db_fps)) + 1


def valid(md: MatchDatabase, room: int) -> Bools:
    """(N,) the candidates a search may land on: ``room`` frames before their
    clip's end (all but the last frame of a clip shorter than that), or any frame of
    a loop (it plays on round)."""
    ok: Bools = (md.last - np.arange(len(md.clip)) >= room) | md.loop
    if not ok.any():
        ok = md.last - np.arange(len(md.clip)) >= 1
    return ok
