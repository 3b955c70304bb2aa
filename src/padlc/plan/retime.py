"""Re-timing one walk along its own path so that it keeps clear of other bodies.

The path-velocity decomposition of Kant and Zucker (1986): the route is fixed,
only *when* the walker is where along it changes.  The walker's arc length
``s`` is sampled every ``ds`` units (``S`` samples, the last one the path's
end) and time every ``dt`` frames (the nodes); a state is (sample, speed
level) with speed levels ``0..K`` (level ``k`` moves ``k`` samples per ``dt``
frames), and a step changes the level by at most one: an acceleration bound
close to the action's own (``K`` is chosen so, within 4..16 levels; a walker
arriving fast at its end stops at once, at a cost).  Dynamic programming over the
nodes finds the cheapest monotone profile from the start to the end of the
path within the statement's frame window, where a step costs

- ``c_hit`` per height of penetration into another body (plus ``HIT_FLOOR``),
  per frame (a soft
  bound, so that where no clear profile exists the one with the least overlap
  comes out: the best plan found),
- ``c_stop`` per stop (a wait becomes an explicit stationary PCAL segment) and
  ``c_slow`` per node (a fifth of a second) cruising below the action's slowest
  natural pace,
- ``w_dev`` per height of distance from the original (natural) timing.

Written by hand in numba: no library solves this small, fixed-structure
dynamic program (graph libraries would build 10^7 edge objects).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeAlias

import numba
import numpy as np
import numpy.typing as npt

from ..arrays import Bools, Floats, Ints, Points2

_INF = 1e30
#: Heights of penetration every overlapping frame costs on top of its depth: a
#: graze of a few millimetres must not be cheaper than waiting a few seconds.
HIT_FLOOR = 0.05
#: ``(F, S) float32``: penetration into other bodies per frame and route sample
Pen: TypeAlias = npt.NDArray[np.float32]
#: pen_of(samples (S, 2)) -> (F, S) penetration into other bodies, in units
PenFn = Callable[[Points2], Pen]
#: chord_ok(a (2,), b (2,)): whether the straight chord a -> b keeps the body clear
ChordFn = Callable[[Points2, Points2], bool]


@dataclass(frozen=True, slots=True)
class Profile:
    """A walk's timing: ``s (F,)`` arc length at each frame of its window and the
    penetration cost of the profile (0: clear of every body it was timed against)."""

    s: Floats
    cost: float
    waits: int                  # stationary segments in the middle of the walk


@dataclass(frozen=True, slots=True)
class Weights:
    c_hit: float = 1000.0       # per height of penetration per frame
    c_stop: float = 0.5         # per stop before the end
    c_slow: float = 0.05        # per node cruising below the slowest natural pace
    w_dev: float = 0.02         # per height away from the original timing, per node


@numba.njit(cache=True, nogil=True)
def _dp(pen: Pen, nodes: Ints, dt: int, K: int, kmin: int, k0: int, s_orig: Floats,
        ds_h: float, c_hit: float, c_stop: float, c_slow: float,
        w_dev: float, band: int, lo: Ints, hi: Ints) -> tuple[Ints, float]:
    """(i (T + 1,), cost): the cheapest sample index at each node (empty when the
    end cannot be reached in the window).  ``pen (F, S)``: penetration in heights
    at each frame offset and sample; ``nodes (T + 1,)``: frame offsets of the nodes."""
    F, S = pen.shape
    T = len(nodes) - 1
    cost = np.full((S, K + 1), _INF)
    cost[0, k0] = pen[0, 0] * c_hit
    back = np.zeros((T, S, K + 1), np.int8)
    new = np.empty((S, K + 1))
    reach = 0                                   # the farthest sample reached so far
    for t in range(T):
        n = nodes[t + 1] - nodes[t]
        new[:, :] = _INF
        top = min(reach, S - 1)
        reach = reach + (K * n + dt // 2) // dt
        i0 = 0
        if band > 0:                    # only within ``band`` samples of the first timing
            i0 = max(int(s_orig[t]) - band, 0)
            top = min(top, int(s_orig[t]) + band)
        for i in range(i0, top + 1):
            for k in range(K + 1):
                c0 = cost[i, k]
                if c0 >= _INF:
                    continue
                for o in range(4):
                    kk = k - 1 + o            # slower, same, faster; 3: stand at the end
                    if o == 3:
                        if i != S - 1 or k < 2:
                            continue
                        kk = 0
                    if kk < 0 or kk > K:
                        continue
                    disp = (kk * n + dt // 2) // dt
                    j = i + disp
                    if j > S - 1:
                        continue
                    c = c0
                    if j >= lo[t] and i <= hi[t]:
                        for m in range(1, n + 1):
                            p = pen[nodes[t] + m, i + (disp * m + n // 2) // n]
                            if p > 0.0:          # any overlap costs at least HIT_FLOOR
                                c += (p + HIT_FLOOR) * c_hit
                    if 0 < kk < kmin:
                        c += c_slow
                    if kk == 0 and k > 0 and j < S - 1:
                        c += c_stop
                    if j == S - 1 and i < S - 1 and kk > 0:
                        c += c_stop * kk / K         # arriving fast: an abrupt stop
                    c += w_dev * abs(j - s_orig[t + 1]) * ds_h
                    if c < new[j, kk]:
                        new[j, kk] = c
                        back[t, j, kk] = k
        cost[:, :] = new
    best, bk = _INF, -1
    for k in range(K + 1):
        if cost[S - 1, k] < best:
            best, bk = cost[S - 1, k], k
    out = np.zeros(T + 1, np.int64)
    if bk < 0:
        return out[:0], _INF
    i, k = S - 1, bk
    out[T] = i
    for t in range(T - 1, -1, -1):
        n = nodes[t + 1] - nodes[t]
        i -= (k * n + dt // 2) // dt
        k = back[t, out[t + 1], k]
        out[t] = i
    return out, best


def nodes_of(frames: int, dt: int) -> Ints:
    """``(T + 1,)`` frame offsets of the table's nodes: every ``dt`` frames and the last."""
    out: Ints = np.unique(np.concatenate([np.arange(0, frames, dt), [frames - 1]])
                          ).astype(np.int64)
    return out


def _step_spans(pen: Pen, nodes: Ints) -> tuple[Ints, Ints]:
    """``(lo (T,), hi (T,))``: per step of the table, the first and last sample any of
    its frames (after its first node) penetrates (lo > hi: none), so that a step clear
    of everybody costs no look-ups."""
    F, S = pen.shape
    hit = pen > 0.0
    any_: Bools = np.asarray(hit.any(axis=1))
    first = np.where(any_, np.argmax(hit, axis=1), S)
    last = np.where(any_, S - 1 - np.argmax(hit[:, ::-1], axis=1), -1)
    lo = np.full(len(nodes) - 1, S, np.int64)
    hi = np.full(len(nodes) - 1, -1, np.int64)
    for k in range(len(nodes) - 1):
        a, b = nodes[k] + 1, nodes[k + 1] + 1
        if a < b and any_[a:b].any():
            lo[k], hi[k] = int(first[a:b].min()), int(last[a:b].max())
    return lo, hi


def arc(polyline: Points2) -> Floats:
    """``(k,)`` arc length at each vertex of ``polyline (k, 2)``."""
    seg = np.hypot(*np.diff(polyline, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(seg)])


#: The largest table: states (samples x nodes x levels, one byte of back pointer
#: each) and penetration look-ups (frames x samples, four bytes each).
MAX_STATES = 2e8
MAX_LOOKUPS = 4e7


def grid_of(length: float, frames: int, fps: float, v_max: float, accel: float,
            height: float) -> tuple[int, int, float]:
    """(dt frames, K levels, ds units): time steps of about a fifth of a second,
    speed levels so that one level per step is about ``accel``, samples to match
    (top level = ``v_max``).  On long walks the levels are fewer, then the steps
    longer (the samples with them), so that the table stays within
    :data:`MAX_STATES` and :data:`MAX_LOOKUPS` (about 400 MB in all)."""
    dt = max(int(round(fps / 5.0)), 1)
    K = int(min(max(math.ceil(v_max / max(accel * dt / fps, 1e-12)), 4), 16))

    def big(dt: int, K: int) -> bool:
        ds = v_max * (dt / fps) / K
        S = length / ds + 1
        return S * (frames / dt + 1) * (K + 1) > MAX_STATES or S * frames > MAX_LOOKUPS

    while big(dt, K) and K > 4:
        K = max(K // 2, 4)
    while big(dt, K) and dt < frames:
        dt *= 2
    ds = v_max * (dt / fps) / K
    return dt, K, max(ds, 1e-9 * max(height, 1.0))


def retime(polyline: Points2, f0: int, f1: int, fps: float, pen_of: PenFn,
           s_orig: Floats, speeds: tuple[float, float], accel: float, height: float,
           ease_in_speed: float, weights: Weights = Weights(),
           until: int | None = None, band: float | None = None) -> Profile | None:
    """The cheapest timing of a walk along ``polyline (k, 2)`` over frames
    ``f0..f1`` against the penetration ``pen_of(samples (S, 2)) -> (F, S)`` (in
    units, F = f1 - f0 + 1), starting at speed ``ease_in_speed`` (units/s) and
    ending at the path's end; ``s_orig (F,)`` is the original timing.  ``until``:
    arrive by this frame (and stand at the end after it; default ``f1``): a
    shorter table where the window is much longer than the walk.  ``band``:
    seconds at the fastest pace the timing may fall behind or run ahead of the
    first one (a narrow, fast table; None: any).  None when the path cannot be
    walked in the window at all."""
    cum = arc(polyline)
    length = float(cum[-1])
    total = f1 - f0 + 1
    f1 = f1 if until is None else min(max(until, f0 + 1), f1)
    frames = f1 - f0 + 1
    if length <= 0 or frames < 2:
        return None
    v_min, v_max = speeds
    v_max = max(v_max, 1.15 * length * fps / (frames - 1))      # a window too short
    dt, K, ds = grid_of(length, frames, fps, v_max, accel, height)
    S = int(math.ceil(length / ds)) + 1
    ds = length / (S - 1)
    samples_s = np.arange(S) * ds
    samples = np.stack([np.interp(samples_s, cum, polyline[:, 0]),
                        np.interp(samples_s, cum, polyline[:, 1])], axis=1)
    pen = pen_of(samples)[:frames]
    pen /= height
    nodes = nodes_of(frames, dt)
    lo, hi = _step_spans(pen, nodes)
    level = v_max / K                                   # units/s per level
    kmin = min(int(math.ceil(v_min / level - 1e-9)), K)
    k0 = min(int(round(ease_in_speed / level)), K)
    w = weights
    idx, cost = _dp(np.ascontiguousarray(pen, np.float32), nodes, dt, K, kmin, k0,
                    np.asarray(s_orig[nodes] / ds, np.float64), ds / height,
                    w.c_hit, w.c_stop, w.c_slow, w.w_dev,
                    0 if band is None else max(int(band * v_max / ds), 2 * K), lo, hi)
    if len(idx) == 0:
        return None
    s_nodes = idx * ds
    s = np.interp(np.arange(total), nodes, s_nodes)          # (standing after f1)
    s[frames - 1:] = length
    moving = np.diff(idx) > 0
    waits = int(np.sum(moving[:-1] & ~moving[1:] & (idx[1:-1] < S - 1)))
    hits = float(np.sum(pen[np.arange(frames),
                            np.clip(np.round(s[:frames] / ds).astype(np.int64), 0, S - 1)]))
    return Profile(s, hits * height, waits)


def knots(polyline: Points2, s: Floats, f0: int, vmax: float | None = None,
          chord_ok: ChordFn | None = None) -> tuple[Floats, Ints]:
    """``(arc lengths (n,), frames (n,))``: the PCAL knots of the timing ``s (F,)``
    (arc length at each frame from ``f0``): where the speed changes, where a
    wait starts and ends, and every vertex of the polyline, each at its own frame
    (the nearest, pushed a frame on where two would share one), so that PCAL's
    straight paths between knots keep to the route and never cut a corner.
    ``vmax`` (units per frame): no run faster than that (:func:`_keep_pace`)."""
    cum = arc(polyline)
    F = len(s)
    v = np.diff(s)
    tol = 1e-6 * max(float(cum[-1]), 1.0)
    change = np.zeros(F, bool)
    change[0] = change[-1] = True
    change[1:-1] = np.abs(v[1:] - v[:-1]) > tol * 10
    fr = np.nonzero(change)[0]
    inner = cum[1:-1]
    f_at = np.rint(np.interp(inner, s, np.arange(F, dtype=np.float64)))
    ks = np.concatenate([s[fr], inner])
    kf = np.concatenate([fr.astype(np.float64), f_at])
    order = np.lexsort((kf, ks))
    ks, kf = ks[order], kf[order].astype(np.int64)
    # one knot per (place, frame); a knot further along the route than the one before
    # comes at least a frame later (forwards), and the end stays on the last frame
    # (backwards)
    keep = np.ones(len(ks), bool)
    keep[1:] = (np.abs(np.diff(ks)) > tol) | (np.diff(kf) != 0)
    ks, kf = ks[keep], kf[keep]
    for i in range(1, len(ks)):
        gap = 1 if ks[i] > ks[i - 1] + tol else 0
        kf[i] = max(kf[i], kf[i - 1] + gap)
    kf[-1] = F - 1
    for i in range(len(ks) - 2, -1, -1):
        gap = 1 if ks[i + 1] > ks[i] + tol else 0
        kf[i] = min(kf[i], kf[i + 1] - gap)
    keep = np.ones(len(ks), bool)            # a wait of no frames: one knot
    keep[1:] = (np.abs(np.diff(ks)) > tol) | (np.diff(kf) != 0)
    ks, kf = ks[keep], kf[keep]
    if kf[0] < 0 or np.any(np.diff(kf) < 0):
        # more vertices than frames (a tight zigzag walked fast): the frames' own
        # positions, as many vertices as fit
        ks, kf = s[fr], fr.astype(np.int64)
    elif vmax is not None and len(ks) > 2:
        ks, kf = _keep_pace(ks, kf, cum, polyline, vmax, chord_ok, tol)
    return ks, kf + f0


def _keep_pace(ks: Floats, kf: Ints, cum: Floats, polyline: Points2, vmax: float,
               chord_ok: ChordFn | None, tol: float) -> tuple[Floats, Ints]:
    """Knots moved so that no run between them is walked faster than ``vmax``
    (units per frame; 10% over allowed): a vertex rounded to a whole frame can take
    a frame from a short run.  A vertex knot next to a run too fast moves a frame
    away from it where its other run has the time; where that cannot help, it is
    dropped when the straight chord past it keeps clear (``chord_ok``)."""
    limit = vmax * 1.1 + tol
    vertex = np.isin(ks, cum[1:-1])
    ks, kf = ks.copy(), kf.copy()

    def speeds(a: int, b: int) -> float:             # the fastest run from knot a to b
        lo, hi = max(a, 0), min(b, len(ks) - 1)
        if hi <= lo:
            return 0.0
        d = np.diff(kf[lo:hi + 1]).astype(np.float64)
        return float(np.max(np.diff(ks[lo:hi + 1]) / np.maximum(d, 1e-9)))

    for _ in range(4):
        run = np.diff(ks) / np.maximum(np.diff(kf), 1)
        bad = np.nonzero(run > limit)[0]
        if not len(bad):
            break
        for i in (int(x) for x in bad):
            best, move = speeds(i - 1, i + 2), None
            for k, step in ((i, -1), (i + 1, 1)):
                if not (0 < k < len(ks) - 1 and vertex[k]):
                    continue
                f = kf[k] + step
                if not kf[k - 1] < f < kf[k + 1]:
                    continue
                kf[k] += step
                got = speeds(i - 1, i + 2)
                kf[k] -= step
                if got < best - 1e-12:
                    best, move = got, (k, step)
            if move is not None:
                kf[move[0]] += move[1]
    run = np.diff(ks) / np.maximum(np.diff(kf), 1)
    if chord_ok is None or not np.any(run > limit):
        return ks, kf
    drop = np.zeros(len(ks), bool)
    for i in (int(x) for x in np.nonzero(run > limit)[0]):
        for k in (i, i + 1):
            if 0 < k < len(ks) - 1 and vertex[k] and not drop[k - 1] and not drop[k + 1]:
                p = np.array([np.interp(ks[k - 1], cum, polyline[:, 0]),
                              np.interp(ks[k - 1], cum, polyline[:, 1])])
                q = np.array([np.interp(ks[k + 1], cum, polyline[:, 0]),
                              np.interp(ks[k + 1], cum, polyline[:, 1])])
                if chord_ok(p, q):
                    drop[k] = True
                    break
    return ks[~drop], kf[~drop]


