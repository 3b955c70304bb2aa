"""Timing a statement along its path: which frame reaches which point.

The subject is at a run's start point at the run's start frame and at its end
point at the run's end frame; consecutive runs take consecutive frames.

:func:`spread_frames` is the paper's timing: frame counts proportional to the
runs' lengths (largest remainder, at least one frame each), so the speed is
even along the whole statement, whatever it is.

:func:`natural_timing` is padlc's default for every moving statement (runs and
jogs with the run's speeds and accelerations, every other action with the
walk's): people start and stop with a bounded acceleration and walk within a
natural range of speeds.  A statement that starts from rest ramps up, one that stops ramps down
(PCAL samples the ramp: a knot every frame or few), the cruise speed
is what the window needs, but never below the slowest natural pace: a window
longer than the path needs at that pace arrives early and waits, as an
explicit stationary PCAL path, instead of playing the walk in slow motion.
Corners (rounded into arcs by :mod:`padlc.plan.corners`) are walked no faster
than a lateral acceleration allows -- relaxed where that would push the rest of
the walk past the fastest natural pace.  The profile is the usual one for a
path under speed and acceleration limits: a forward and a backward pass over
the speed limits, in squared speeds (a running minimum, vectorised).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..arrays import Bools, Floats, Ints, Points2


class FrameError(ValueError):
    pass


def spread_frames(polyline: Points2, start: int, end: int) -> list[tuple[int, int]]:
    """``polyline (k, 2)``, k >= 2 -> k - 1 inclusive (start, end) frame ranges."""
    seg = np.hypot(*np.diff(polyline, axis=0).T)
    n = len(seg)
    total = end - start + 1
    if total < n:
        raise FrameError(f"{total} frame{'s are' if total != 1 else ' is'} too few for a "
                         f"path of {n} straight runs: it needs at least {n}")
    length = float(seg.sum())
    share = seg / length * total if length > 0 else np.full(n, total / n)
    counts = np.maximum(np.floor(share).astype(np.int64), 1)
    while counts.sum() > total:              # the minimum of 1 overshot: take from the largest
        counts[int(np.argmax(counts))] -= 1
    rest = total - int(counts.sum())
    if rest > 0:                             # largest remainders first; ties to the earlier run
        order = np.lexsort((np.arange(n), -(share - np.floor(share))))
        for i in order[:rest]:
            counts[i] += 1
    out = []
    f = start
    for c in counts:
        out.append((f, f + int(c) - 1))
        f += int(c)
    return out


# natural timing ----------------------------------------------------------------------

def natural_seconds(length: float, v: float, accel: float, ramps: int) -> float:
    """Seconds a trapezoid profile at cruise ``v`` with ``ramps`` ramps takes over
    ``length`` (a triangle where the ramps do not fit)."""
    if length <= 0:
        return 0.0
    if ramps == 0:
        return length / v
    if ramps * v * v / (2 * accel) > length:            # never reaches v
        return math.sqrt(2 * length / accel) if ramps == 1 else 2 * math.sqrt(length / accel)
    return length / v + ramps * v / (2 * accel)


@dataclass(frozen=True, slots=True)
class Timing:
    """A moving statement's timing: knots on its polyline and the frame each is
    reached at; the subject arrives at ``arrive`` and waits until the statement's
    end frame when ``arrive`` is before it."""

    knots: Points2               # (n, 2) points on the polyline (see natural_timing)
    frames: Ints                 # (n,) frame at which each knot is reached, increasing
    arrive: int
    speed: float                 # cruise speed, units/s
    eased_out: bool              # it stops at the end (False: it goes on moving)
    heights: Floats              # (n,) each knot's height, linear along the polyline
    # how it keeps within its natural limits (the planner warns where it does not):
    top: float = 0.0             # its fastest speed, units/s
    relax: float = 1.0           # factor on its corners' lateral limit (0: no limit)
    squeeze: float = 1.0         # factor on every acceleration, where even that was short
    natural: float = 0.0         # seconds it needs within every natural limit


def _corner_limits(polyline: Points2, cum: Floats, turn_accel: float,
                   sharp: Points2 | None = None, jump_seconds: float = 0.0
                   ) -> tuple[Floats, Floats]:
    """(arc lengths, speed limits) at the polyline's interior vertices: a vertex
    turning by ``d`` between chords of length ``c`` lies on a circle of radius about
    ``c / (2 sin(d / 2))``, walked at most at ``sqrt(turn_accel * radius)``.  A vertex
    at one of the ``sharp (n, 2)`` corners (no arc fitted there: the walk turns at a
    point, its velocity changing by ``2 v sin(d / 2)`` at once) is passed no faster
    than keeps that change within what ``turn_accel`` gives in ``jump_seconds``."""
    if len(polyline) < 3 or turn_accel <= 0:
        return np.zeros(0), np.zeros(0)
    d = np.diff(polyline, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    ang = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs((np.diff(ang) + np.pi) % (2 * np.pi) - np.pi)             # (k - 2,)
    chord = np.minimum(seg[:-1], seg[1:])
    radius = np.where(turn > 1e-6, chord / (2 * np.sin(np.maximum(turn, 1e-6) / 2)), np.inf)
    limit = np.sqrt(turn_accel * radius)
    if jump_seconds > 0:
        at = _at_sharp(polyline, sharp)
        jump = turn_accel * jump_seconds / (2 * np.sin(np.maximum(turn, 1e-6) / 2))
        limit = np.where(at, np.minimum(limit, jump), limit)
    return cum[1:-1], limit


def _at_sharp(polyline: Points2, sharp: Points2 | None) -> Bools:
    """``(k - 2,)``: which interior vertices of ``polyline`` are ``sharp`` corners."""
    inner = polyline[1:-1]
    if sharp is None or not len(sharp) or not len(inner):
        return np.zeros(len(inner), bool)
    tol = 1e-9 * max(float(np.abs(polyline).max()), 1.0)
    at: Bools = np.min(np.linalg.norm(inner[:, None] - sharp[None], axis=2), axis=1) <= tol
    return at


def _profile(length: float, v: float, accel: float, ease_in: bool, ease_out: bool,
             at: Floats, limit: Floats, n: int = 600, v0: float | None = None
             ) -> tuple[Floats, Floats]:
    """(s (n,), t (n,)): arc length against time of a walk that cruises at ``v``,
    starts and stops at rest where ``ease_in``/``ease_out`` (ramps of ``accel``),
    and keeps below ``limit`` at arc lengths ``at`` (a forward and a backward pass
    over the speed limits, the usual way of timing a path under an acceleration
    bound).  ``v0``: not eased in, it arrives at this speed and ramps from it to
    ``v`` (up or down) at ``accel``; None: it starts at ``v``."""
    s = np.linspace(0.0, length, n)
    vmax = np.full(n, v)
    if v0 is not None and not ease_in:
        # (slowing from a faster arrival: its cap falls from v0 at accel)
        vmax = np.maximum(vmax, np.sqrt(np.maximum(v0 * v0 - 2 * accel * s, 0.0)))
    if len(at):
        idx = np.clip(np.searchsorted(s, at), 0, n - 1)
        np.minimum.at(vmax, idx, limit)
    ds = length / (n - 1)
    c = 2 * accel * ds                  # in squared speeds w = v², a pass is
    w = vmax ** 2                       # w[i] = min(W[i], w[i-1] + c): a running minimum
    if ease_in:
        w[0] = 0.0
    elif v0 is not None:
        w[0] = min(w[0], v0 * v0)
    k = np.arange(n) * c
    w = np.minimum.accumulate(w - k) + k
    if ease_out:
        w[-1] = 0.0
    w = (np.minimum.accumulate((w + k)[::-1]) - k[::-1])[::-1]
    vel = np.sqrt(np.maximum(w, 0.0))
    mean = np.maximum((vel[1:] + vel[:-1]) / 2, 1e-9)
    t = np.concatenate([[0.0], np.cumsum(ds / mean)])
    return s, t


def natural_timing(polyline: Points2, start: int, end: int, fps: float,
                   speeds: tuple[float, float], accel: float, ease_in: bool, ease_out: bool,
                   tolerance: float, turn_accel: float = 0.0, sharp: Points2 | None = None,
                   jump_seconds: float = 0.0, v_in: float | None = None,
                   v_out: float | None = None, relax_max: float | None = None,
                   corners: Points2 | None = None, heights: Floats | None = None,
                   v0: float | None = None) -> Timing | None:
    """The timing of a walk along ``polyline (k, 2)`` from frame ``start`` to at
    most ``end``: ramps of ``accel`` (units/s²) where it starts from and stops at
    rest, corners (rounded ones: :mod:`padlc.plan.corners`) no faster than a
    lateral acceleration of ``turn_accel`` allows (0: no limit), a cruise speed
    inside ``speeds`` (units/s: slowest, fastest natural pace) where the window
    allows -- a window too long for the slowest pace arrives early and waits
    (``arrive < end``), one too short goes faster than the fastest (the planner
    warns).  PCAL walks straight at constant speed from knot to knot: the knots are
    the profile sampled on whole frames, as few as keep every frame within
    ``tolerance`` (units) of it -- where the speed changes (a ramp, a corner's slowing)
    or the way bends (an arc), a knot every frame or few.  The ends and ``corners
    (n, 2)`` (the vertices the walk turns at a point; None: every vertex) are knots
    themselves, each on its nearest whole frame; the polyline's other vertices (an
    arc's chords, a draped run's kinks) are walked through, PCAL's straight runs
    between frames cutting them by at most ``tolerance`` plus a frame's travel times
    the sine of half their turn.  ``heights (k,)``: the polyline's vertices' heights
    (a draped run's), linear between them and kept within ``tolerance`` by the knots
    too.  ``sharp (n, 2)``: corners
    left sharp (no arc fits), passed slowly (:func:`_corner_limits`, ``jump_seconds``);
    ``v_in``, ``v_out``: speed limits (units/s) where it starts or ends moving (not
    eased), at a turn into or out of the statement beside it, relaxed with the corners';
    ``relax_max``: the corners' lateral limit is relaxed at most this many times (then
    the walk goes faster than the fastest pace instead); None: x2, x4, then off.
    ``v0``: the speed it arrives at, not eased in (the statement before goes on into
    it): it ramps from there to its cruise at ``accel`` instead of changing speed at
    once (None: at once, as a statement with no speed before it).
    None when the frames cannot hold the polyline's vertices (the caller falls back to
    an even speed)."""
    seg = np.hypot(*np.diff(polyline, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(cum[-1])
    seconds = (end - start) / fps
    if length <= 0 or seconds <= 0:
        return None
    v_min, v_max = speeds
    # corners slow the walk, but never so much that the rest of it must go faster
    # than the fastest natural pace: their lateral limit is relaxed (x2, x4, off; or
    # up to relax_max, and the rest goes faster)
    at, limit = _corner_limits(polyline, cum, turn_accel, sharp, jump_seconds)
    cornered = len(at) > 0          # (its corners' limits, before the junctions' join them)
    for where, lim_end, eased in ((0.0, v_in, ease_in), (length, v_out, ease_out)):
        if lim_end is not None and not eased:
            at, limit = np.append(at, where), np.append(limit, lim_end)
    # (the fewest seconds within every natural limit: the planner warns of a window
    # shorter than that)
    natural = float(_profile(length, v_max, accel, ease_in, ease_out, at, limit,
                             v0=v0)[1][-1])
    ladder = (1.0, 2.0, 4.0, 0.0) if relax_max is None else \
        tuple(sorted({r for r in (1.0, 2.0, 4.0) if r < relax_max} | {max(relax_max, 1.0)}))
    relax = 1.0
    for relax in ladder:
        if relax == 0.0:
            at, limit = np.zeros(0), np.zeros(0)
            break
        lim = limit * math.sqrt(relax)
        if relax == ladder[-1] or float(_profile(length, v_max, accel, ease_in, ease_out, at,
                                                 lim, v0=v0)[1][-1]) <= seconds:
            limit = lim
            break

    def duration(v: float, e_out: bool) -> float:
        return float(_profile(length, v, accel, ease_in, e_out, at, limit, v0=v0)[1][-1])

    if duration(v_min, ease_out) >= seconds:
        # the slowest pace is not early: the cruise speed that fills the window
        lo, hi = v_min, max(v_max, v_min)
        while duration(hi, ease_out) > seconds and hi < 1e3 * max(v_max, 1e-9):
            lo, hi = hi, hi * 2
        for _ in range(40):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if duration(mid, ease_out) > seconds else (lo, mid)
        v = hi
    else:                           # early at the slowest pace: walk it, stop, wait
        v, ease_out = v_min, True
    s_prof, t_prof = _profile(length, v, accel, ease_in, ease_out, at, limit, v0=v0)
    move = float(t_prof[-1])
    squeeze = 1.0
    if move > seconds and v0 is None:
        # (a bound the bisection could not meet: squeeze, every speed x k, every
        # acceleration x k²)
        squeeze = (move / seconds) ** 2
        t_prof = t_prof * (seconds / move)
        move = seconds
    elif move > seconds:
        # (arriving at v0: a squeeze would scale that speed too, a jump at the join;
        # the ramps' and corners' accelerations are raised instead, by the least factor
        # that fits, a bisection)
        def fits(f: float) -> bool:
            return float(_profile(length, v, accel * f, ease_in, ease_out, at,
                                  limit * math.sqrt(f), v0=v0)[1][-1]) <= seconds

        lo_f, hi_f = 1.0, 2.0
        while not fits(hi_f) and hi_f < 1e6:
            lo_f, hi_f = hi_f, hi_f * 2
        for _ in range(40):
            mid = (lo_f + hi_f) / 2
            lo_f, hi_f = (lo_f, mid) if fits(mid) else (mid, hi_f)
        squeeze = hi_f
        s_prof, t_prof = _profile(length, v, accel * squeeze, ease_in, ease_out, at,
                                  limit * math.sqrt(squeeze), v0=v0)
        if float(t_prof[-1]) > seconds:                 # (past 1e6: squeeze the rest)
            t_prof = t_prof * (seconds / float(t_prof[-1]))
        move = min(float(t_prof[-1]), seconds)
    top = float(np.max(np.diff(s_prof) / np.maximum(np.diff(t_prof), 1e-12)))

    def time_at(q: Floats) -> Floats:
        out: Floats = np.interp(q, s_prof, t_prof)
        return out

    # the knots that must be PCAL knots, each on a whole frame: the ends and the corners
    # the walk turns at a point (a rounded corner's arc and a draped run's kinks are
    # walked through: PCAL samples the profile along them, below)
    hard = np.ones(len(polyline), bool)
    if corners is not None:
        hard[1:-1] = _at_sharp(polyline, corners)
    if sharp is not None:
        hard[1:-1] |= _at_sharp(polyline, sharp)
    hard_t = time_at(cum[hard])
    hard_t[-1] = move
    vertex_f = start + np.round(hard_t * fps).astype(np.int64)
    vertex_f[-1] = start + int(math.ceil(move * fps - 1e-9))
    # corners closer than a frame are pushed a frame apart, forwards and then back
    # from the end
    for i in range(1, len(vertex_f)):
        vertex_f[i] = max(vertex_f[i], vertex_f[i - 1] + 1)
    if vertex_f[-1] > end:
        vertex_f[-1] = end
        for i in range(len(vertex_f) - 2, -1, -1):
            vertex_f[i] = min(vertex_f[i], vertex_f[i + 1] - 1)
    if vertex_f[0] != start or np.any(np.diff(vertex_f) <= 0):
        return None
    # the profile at every frame, its clock stretched between the hard knots so that
    # each is reached on its whole frame (a rounding of half a frame at most)
    g = np.arange(int(vertex_f[-1] - start) + 1, dtype=np.float64)
    clock = np.interp(g, (vertex_f - start).astype(np.float64), hard_t)
    s_at = np.interp(clock, t_prof, s_prof)
    s_at[vertex_f - start] = cum[hard]
    ys = np.zeros(len(polyline)) if heights is None else np.asarray(heights, np.float64)
    xyz = np.stack([np.interp(s_at, cum, polyline[:, 0]), np.interp(s_at, cum, ys),
                    np.interp(s_at, cum, polyline[:, 1])], axis=1)          # (F, 3)
    keep = _simplify(xyz, vertex_f - start, tolerance)
    pts: Points2 = xyz[keep][:, [0, 2]]
    all_f = start + keep.astype(np.int64)
    return Timing(pts, all_f, int(all_f[-1]), v, ease_out, xyz[keep, 1], top,
                  relax if cornered else 1.0, squeeze, natural)


def _simplify(pos: Floats, fixed: Ints, tolerance: float) -> Ints:
    """Frames (sorted indices into ``pos (F, d)``, a position per frame) to keep as
    PCAL knots so that walking straight at constant speed from knot to knot is within
    ``tolerance`` of ``pos`` at every frame; every frame in ``fixed`` is kept.  The
    Douglas-Peucker split in space-time: a stretch whose worst frame is off is split
    there."""
    keep = np.zeros(len(pos), bool)
    keep[fixed] = True
    todo = [(int(a), int(b)) for a, b in zip(fixed[:-1], fixed[1:], strict=True)]
    while todo:
        a, b = todo.pop()
        if b - a < 2:
            continue
        w = (np.arange(a + 1, b) - a)[:, None] / (b - a)
        off = np.linalg.norm(pos[a + 1:b] - (pos[a] + w * (pos[b] - pos[a])), axis=1)
        k = int(np.argmax(off))
        if off[k] > tolerance:
            m = a + 1 + k
            keep[m] = True
            todo += [(a, m), (m, b)]
    out: Ints = np.nonzero(keep)[0]
    return out
