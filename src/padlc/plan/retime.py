"""Re-timing one walk along its own path so that it keeps clear of other bodies.

The path-velocity decomposition of Kant and Zucker (1986): the route is fixed,
only *when* the walker is where along it changes.  The walker's arc length
``s`` is sampled every ``ds`` units (``S`` samples, the last one the path's
end) and time every ``dt`` frames (the nodes); a state is (sample, speed
level) with speed levels ``0..K`` (level ``k`` moves ``k`` samples per ``dt``
frames), and a step changes the level by at most one: an acceleration bound of
about the action's own (``K`` is chosen so).  Dynamic programming over the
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

import numba
import numpy as np

from ..arrays import Bools, Floats, Ints, Points2

_INF = 1e30
#: Heights of penetration every overlapping frame costs on top of its depth: a
#: graze of a few millimetres must not be cheaper than waiting a few seconds.
HIT_FLOOR = 0.05
#: pen_of(samples (S, 2)) -> (F, S) penetration into other bodies, in units
PenFn = Callable[[Points2], Floats]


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
def _dp(pen: Floats, nodes: Ints, dt: int, K: int, kmin: int, k0: int, s_orig: Floats,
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


def _step_spans(pen: Floats, nodes: Ints) -> tuple[Ints, Ints]:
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


def grid_of(length: float, frames: int, fps: float, v_max: float, accel: float,
            height: float) -> tuple[int, int, float]:
    """(dt frames, K levels, ds units): time steps of about a fifth of a second,
    speed levels so that one level per step is about ``accel``, samples to match
    (and coarser on long walks, so that the table stays within 2e8 states)."""
    dt = max(int(round(fps / 5.0)), 1)
    step_s = dt / fps
    K = int(min(max(math.ceil(v_max / max(accel * step_s, 1e-12)), 4), 16))
    ds = v_max * step_s / K
    while (length / ds + 1) * (frames / dt + 1) * (K + 1) > 2e8 and K > 4:
        K = max(K // 2, 4)
        ds = v_max * step_s / K
    while (length / ds + 1) * (frames / dt + 1) * (K + 1) > 2e8:
        ds *= 2.0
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
    pen = pen_of(samples)[:frames] / height
    nodes = nodes_of(frames, dt)
    lo, hi = _step_spans(pen, nodes)
    level = v_max / K                                   # units/s per level
    kmin = min(int(math.ceil(v_min / level - 1e-9)), K)
    k0 = min(int(round(ease_in_speed / level)), K)
    w = weights
    idx, cost = _dp(np.ascontiguousarray(pen, np.float64), nodes, dt, K, kmin, k0,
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


def knots(polyline: Points2, s: Floats, f0: int) -> tuple[Floats, Ints]:
    """``(arc lengths (n,), frames (n,))``: the PCAL knots of the timing ``s (F,)``
    (arc length at each frame from ``f0``): where the speed changes, where a
    wait starts and ends, and every vertex of the polyline, each at its own frame
    (the nearest, pushed a frame on where two would share one), so that PCAL's
    straight paths between knots keep to the route and never cut a corner."""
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
    return ks, kf + f0


