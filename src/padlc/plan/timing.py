"""Timing a statement along its path: which frame reaches which point.

The subject is at a run's start point at the run's start frame and at its end
point at the run's end frame; consecutive runs take consecutive frames.

:func:`spread_frames` is the paper's timing: frame counts proportional to the
runs' lengths (largest remainder, at least one frame each), so the speed is
even along the whole statement, whatever it is.

:func:`natural_timing` is padlc's default for walks and runs: people start
and stop with a bounded acceleration and walk within a natural range of
speeds.  A statement that starts from rest ramps up, one that stops ramps down
(each ramp written as a few runs of rising or falling speed), the cruise speed
is what the window needs, but never below the slowest natural pace: a window
longer than the path needs at that pace arrives early and waits, as an
explicit stationary PCAL path, instead of playing the walk in slow motion.
Corners are not slowed down (a known limit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..arrays import Floats, Ints, Points2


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

def _profile_speed(length: float, seconds: float, accel: float, ramps: int) -> tuple[float, float]:
    """(cruise speed, acceleration) of a trapezoid profile that covers ``length``
    in ``seconds`` with ``ramps`` (0, 1 or 2) ramps at ``accel``; when the ramps
    cannot fit, the acceleration is raised until they do (a triangle)."""
    if ramps == 0 or length <= 0:
        return length / seconds, accel
    disc = seconds * seconds - 2.0 * ramps * length / accel
    if disc < 0:                                    # too short for these ramps: a triangle
        accel = 2.0 * ramps * length / (seconds * seconds)
        disc = 0.0
    return (seconds - math.sqrt(disc)) * accel / ramps, accel


def _time_at(s: Floats, length: float, v: float, accel: float, ease_in: bool,
             ease_out: bool) -> Floats:
    """Seconds at which arc lengths ``s (n,)`` are reached by the profile."""
    d_in = v * v / (2 * accel) if ease_in else 0.0
    d_out = v * v / (2 * accel) if ease_out else 0.0
    t_in = v / accel if ease_in else 0.0
    s = np.clip(np.asarray(s, np.float64), 0.0, length)
    out = np.empty_like(s)
    a = s < d_in
    out[a] = np.sqrt(2 * s[a] / accel)
    c = (s >= d_in) & (s <= length - d_out)
    out[c] = t_in + (s[c] - d_in) / v
    d = s > length - d_out
    t_out_start = t_in + max(length - d_in - d_out, 0.0) / v
    rem = length - s[d]                                 # distance left to stop
    t_stop = t_out_start + v / accel
    out[d] = t_stop - np.sqrt(np.maximum(2 * rem / accel, 0.0))
    return out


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

    knots: Points2               # (n, 2) points, the polyline's corners and the ramp steps
    frames: Ints                 # (n,) frame at which each knot is reached, increasing
    arrive: int
    speed: float                 # cruise speed, units/s
    eased_out: bool              # it stops at the end (False: it goes on moving)


def natural_timing(polyline: Points2, start: int, end: int, fps: float,
                   speeds: tuple[float, float], accel: float, ease_in: bool, ease_out: bool,
                   steps: int) -> Timing | None:
    """The timing of a walk along ``polyline (k, 2)`` from frame ``start`` to at
    most ``end``: ramps of ``accel`` (units/s²) where it starts from and stops at
    rest, a cruise speed inside ``speeds`` (units/s: slowest, fastest natural
    pace) where the window allows -- a window too long for the slowest pace
    arrives early and waits (``arrive < end``), one too short goes faster than the
    fastest (the planner warns) -- and each ramp cut into ``steps`` runs so that
    PCAL's piecewise-constant speed follows it.  None when the frames cannot hold
    the polyline's corners with the ramp steps (the caller falls back to an even
    speed)."""
    seg = np.hypot(*np.diff(polyline, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(cum[-1])
    seconds = (end - start) / fps
    if length <= 0 or seconds <= 0:
        return None
    v_min, v_max = speeds
    ramps = int(ease_in) + int(ease_out)
    v, a = _profile_speed(length, seconds, accel, ramps)
    if v < v_min:                                       # slow: walk at the slowest pace, wait
        if not ease_out:
            ease_out, ramps = True, ramps + 1
            v, a = _profile_speed(length, seconds, accel, ramps)
        if v < v_min:
            v, a = v_min, accel
            if ramps * v * v / (2 * a) > length:        # too short to reach it: a triangle
                v = math.sqrt(2 * a * length / ramps)
    t_in = v / a if ease_in else 0.0
    d_ramp = v * v / (2 * a)
    ramp_s: list[float] = []
    if ease_in:
        ramp_s += [0.5 * a * (t_in * k / steps) ** 2 for k in range(1, steps)] + [d_ramp]
    if ease_out:
        ramp_s += [length - d_ramp] + [length - 0.5 * a * (v / a * k / steps) ** 2
                                       for k in range(steps - 1, 0, -1)]
    ramp_s = [s for s in ramp_s if 0 < s < length]
    times = _time_at(cum, length, v, a, ease_in, ease_out)
    move = float(times[-1])
    if move > seconds + 1e-9:                           # (round-off) never past the window
        times *= seconds / move
        move = seconds
    corner_frames = start + np.round(times * fps).astype(np.int64)
    corner_frames[-1] = start + int(math.ceil(move * fps - 1e-9))
    if np.any(np.diff(corner_frames) <= 0):
        return None
    # ramp steps between corners, where a frame is free for them
    extra_s = np.array(sorted(set(ramp_s)), np.float64)
    extra_f = start + np.round(_time_at(extra_s, length, v, a, ease_in, ease_out) * fps
                               ).astype(np.int64)
    taken = set(corner_frames.tolist())
    keep = []
    for s_, f_ in zip(extra_s, extra_f, strict=True):
        if f_ not in taken and start < f_ < corner_frames[-1]:
            taken.add(int(f_))
            keep.append((float(s_), int(f_)))
    all_s = np.concatenate([cum, [s for s, _ in keep]])
    all_f = np.concatenate([corner_frames, [f for _, f in keep]]).astype(np.int64)
    order = np.argsort(all_f, kind="stable")
    all_s, all_f = all_s[order], all_f[order]
    pts = np.stack([np.interp(all_s, cum, polyline[:, 0]),
                    np.interp(all_s, cum, polyline[:, 1])], axis=1)
    return Timing(pts, all_f, int(all_f[-1]), v, ease_out)
