"""Where the body faces: the path's smoothed tangent, and the timeline's turn-rate limit.

The synthesiser (:mod:`padlc.motion.synth`) turns the body with the path's
tangent, smoothed over a fraction of the body height so that corners are
rounded into turns instead of snapped.  The tangent is smoothed over the
subject's whole walk, not one statement's polyline: consecutive moving
statements that continue one another (the next starts on the frame after,
where the last one ended) form a *chain* (:func:`chains`), and the heading at
arc length s is the mean direction of the chain's legs over ``[s - r, s + r]``
(:func:`path_heading`), so a corner between two statements is rounded exactly
as one inside a statement.  The mean is taken of the legs' unwrapped angles,
not of their vectors, so a path that doubles back turns through 180 degrees
(to the side of the shorter turn) instead of flipping where its vectors cancel.

Then the heading of the whole timeline is held to ``max_turn_rate`` degrees per
second (:func:`turn_smoothly`): where it would change faster (a sharp corner at
speed, a walk starting off in a new direction after standing, waving or a
gap), the turn is spread over more frames, centred on the corner
(:func:`limit_rate`), so the body turns in place or through the corner instead
of popping.  In-place actions keep their own turning (a spin stays a spin);
only the change of direction between them and what comes before or after is
spread.  The body turns about the point of the path it stands on, so the root
stays as close to the path as before.

Glossary: headings are radians about +Y (0 = facing +Z); ``xz (..., 2)``
horizontal (x, z) coordinates; ``s (n,)`` arc lengths along a polyline;
``trans (T, J, 3)``, ``rot (T, J, 4)`` a timeline's joint translations and
rotations (quaternions w, x, y, z).
"""

from __future__ import annotations

import math

import numpy as np

from ..arrays import Bools, Floats, Points2, Positions, Quats
from .savgol import savgol
from .segments import Segment, continues
from .skeleton import qmul, qyaw


def turn_xz(a: Floats | float, xz: Points2) -> Points2:
    """Turn (x, z) vectors by yaw ``a`` (the same turn as :func:`qyaw`)."""
    c, s = np.cos(a), np.sin(a)
    out: Points2 = np.stack([xz[..., 0] * c + xz[..., 1] * s, -xz[..., 0] * s + xz[..., 1] * c],
                            -1)
    return out


def smooth(x: Floats, n: int) -> Floats:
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
    out: Floats = (c[idx + half + 1] - c[idx - half]) / (2 * half + 1)
    return out


def smooth_fit(x: Floats, n: int, order: int = 2) -> Floats:
    """``x (N, ...)`` smoothed by a polynomial of ``order`` fitted over ``n`` samples
    about each frame (Savitzky-Golay; within half a window of either end, the value
    at that frame of the polynomial fitted over the first or last window: scipy's
    "interp" ends).  A trend whose speed changes (a take's first steps) and a
    curve's bend are kept, ends included, where :func:`smooth` lags the one and cuts
    inside the other.  The price is at the ends: an oscillation of about one cycle
    per window (the hips' sway, one stride a second) leaks into the fitted end by up
    to 1.8x its amplitude, about twice what the moving average's ends let through.
    On the captures here the trade pays (the matcher's hips against the PCAL: CMU
    mean 1.2 -> 0.6 % of the height, the figure-eight's worst frame 7.9 -> 5.9 %)."""
    m = min(n, len(x))
    m -= 1 - m % 2                                   # odd, at most len(x)
    if m <= order:
        return np.asarray(x, np.float64).copy()
    out: Floats = savgol(np.asarray(x, np.float64), m, order, axis=0)
    return out


def smooth_curve(x: Floats, n: int) -> Floats:
    """``x (N, ...)`` smoothed over ``n`` samples so that a curve is followed, not cut
    inside: a moving average (:func:`smooth`) of an arc lies inside it by about
    ``(speed x window)^2 / (24 radius)`` (4 % of the height on a figure-8 walk), so the
    average of what it leaves out is added back (Tukey's "twicing"): the step-rate
    wobble is averaged away twice, the slow bend of a curve is kept."""
    m = smooth(x, n)
    out: Floats = m + smooth(x - m, n)
    return out


def _wrap(a: Floats | float) -> Floats:
    """Angles in [-pi, pi)."""
    return (np.asarray(a, dtype=np.float64) + math.pi) % (2 * math.pi) - math.pi


def path_heading(xz: Points2, s: Floats, r: float) -> Floats:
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

    def integral(x: Floats) -> Floats:
        out: Floats = (np.interp(x, cum, area) + np.minimum(x, 0.0) * first
                       + np.maximum(x - cum[-1], 0.0) * last)
        return out

    r = max(float(r), 1e-6)
    mean: Floats = (integral(s + r) - integral(s - r)) / (2 * r)
    return mean


def _rate_pass(x: Floats, rate: float, backward: bool) -> Floats:
    out = x.copy()
    idx = range(len(x) - 2, -1, -1) if backward else range(1, len(x))
    step = 1 if backward else -1
    for i in idx:
        prev = out[i + step]
        out[i] = prev + min(max(x[i] - prev, -rate), rate)
    return out


def limit_rate(x: Floats, rate: float) -> Floats:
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


def chains(segs: list[Segment]) -> list[tuple[Points2, float] | None]:
    """For each moving segment, the x, z polyline of its chain (the consecutive
    moving segments, each starting on the frame after the one before and where
    it ended) and the arc length at which the segment starts on it; None for
    the others."""
    out: list[tuple[Points2, float] | None] = [None] * len(segs)
    i = 0
    while i < len(segs):
        if not segs[i].moving:
            i += 1
            continue
        j = i + 1
        while j < len(segs) and segs[j].moving \
                and segs[j].start_frame == segs[j - 1].end_frame + 1 \
                and continues(segs[j - 1], segs[j]):
            j += 1
        parts = [segs[i].points[:, [0, 2]]] + [segs[k].points[1:, [0, 2]] for k in range(i + 1, j)]
        xz = np.concatenate(parts)
        off = 0.0
        for k in range(i, j):
            out[k] = (xz, off)
            off += float(np.linalg.norm(np.diff(segs[k].points[:, [0, 2]], axis=0), axis=1).sum())
        i = j
    return out


def turn_smoothly(trans: Positions, rot: Quats, head: Floats, pivot: Points2,
                  steer: Bools, seams: list[int], cuts: list[int], rate: float,
                  window: int) -> Floats:
    """Hold the timeline's heading to ``rate`` radians per frame (in place), and
    return the steered heading the body was given, ``(T,)`` unwrapped radians (an
    in-place action's own turning left out: :mod:`padlc.motion.turnstep` reads
    where the body turns on the spot from it).

    ``head (T,)`` is the heading each frame was given, ``pivot (T, 2)`` the
    point (x, z) each frame turns about, ``steer (T,) bool`` the frames whose
    heading follows the path.  The *steered* heading follows ``head`` on moving
    frames and across each seam (by the shorter turn) and holds still over
    in-place frames, whose own turning (a spin) is theirs to keep.  It is
    rate-limited (:func:`limit_rate`) and eased over ``window`` frames between
    ``cuts``, and each frame turned by the difference about its ``pivot``.
    """
    n = len(head)
    if n < 2:
        return np.asarray(head, float).copy()
    seam = np.zeros(n, bool)
    seam[[t for t in seams if 0 < t < n]] = True
    d = np.diff(head)
    inc = np.where(seam[1:], _wrap(d), np.where(steer[1:], d, 0.0))
    want = head[0] + np.concatenate([[0.0], np.cumsum(inc)])
    got: Floats = want.copy()
    bounds = [0] + sorted(t for t in set(cuts) if 0 < t < n) + [n]
    for a, b in zip(bounds, bounds[1:], strict=False):
        if b - a > 1:
            got[a:b] = smooth(limit_rate(want[a:b], rate), window)
    turn = got - want
    idx = np.nonzero(np.abs(turn) > 1e-12)[0]
    if len(idx) == 0:
        return got
    c = turn[idx]
    rot[idx, 0] = qmul(qyaw(c), rot[idx, 0])
    rel = trans[idx, 0][:, [0, 2]] - pivot[idx]
    xz = pivot[idx] + turn_xz(c, rel)
    trans[idx, 0, 0] = xz[:, 0]
    trans[idx, 0, 2] = xz[:, 1]
    return got
