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

A :class:`Table` is built once per window (its samples, its penetration map)
and solved for as many bands as asked; :meth:`Table.can_clear` tells first, at a
fraction of the cost, whether any walk of the table at all (with no bound on
acceleration) keeps clear, so that tables which cannot help are not solved.  The
program visits only the states that can be on a profile: reached from the start,
within the band, and with the end still in reach.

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

from ..arrays import Floats, Ints, Points2

_INF = 1e30
#: Heights of penetration every overlapping frame costs on top of its depth: a
#: graze of a few millimetres must not be cheaper than waiting a few seconds.
HIT_FLOOR = 0.05
#: ``(F, S) float32``: penetration into other bodies per frame and route sample
Pen: TypeAlias = npt.NDArray[np.float32]
#: pen_of(samples (S, 2)) -> (F, S) penetration into other bodies, in units; or that
#: and (F,) each frame's first and last sample it may be other than 0 at (when the map
#: knows: no pass over all of it)
PenFn = Callable[[Points2], Pen | tuple[Pen, Ints, Ints]]
#: chord_ok(a (2,), b (2,)): whether the straight chord a -> b keeps the body clear
ChordFn = Callable[[Points2, Points2], bool]


@dataclass(frozen=True, slots=True)
class Profile:
    """A walk's timing: ``s (F,)`` arc length at each frame of its window and the
    penetration cost of the profile (0: clear of every body it was timed against)."""

    s: Floats
    cost: float
    waits: int                  # stationary segments in the middle of the walk
    whole: bool = True          # the table had no band narrower than itself (a wider
                                # band would give the same profile)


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
    at each frame offset and sample; ``nodes (T + 1,)``: frame offsets of the nodes.

    Only the rows (samples) a node's states can hold are visited: those reached
    from the start, within ``band`` of the first timing, and from which the end can
    still be reached in the steps left (the others cannot be on any profile)."""
    F, S = pen.shape
    T = len(nodes) - 1
    # the most samples the steps from node t on can cover: a state further than
    # that from the end cannot reach it
    left = np.zeros(T + 1, np.int64)
    for t in range(T - 1, -1, -1):
        n = nodes[t + 1] - nodes[t]
        left[t] = left[t + 1] + (K * n + dt // 2) // dt
    cost = np.full((S, K + 1), _INF)
    cost[0, k0] = pen[0, 0] * c_hit
    back = np.zeros((T, S, K + 1), np.int8)
    new = np.full((S, K + 1), _INF)
    dev = np.zeros(S)                           # a step's cost of being off the first timing
    disps = np.zeros(K + 1, np.int64)           # a step's move at each level
    n_max = 1
    for t in range(T):
        n_max = max(n_max, nodes[t + 1] - nodes[t])
    offs = np.zeros((K + 1, n_max + 1), np.int64)   # ... and where it is at each frame
    offs_n = -1                                 # (the step length they are for)
    a_lo, a_hi = 0, 0                           # the rows of ``cost`` that may be finite
    for t in range(T):
        n = nodes[t + 1] - nodes[t]
        i0 = max(a_lo, S - 1 - left[t])
        top = a_hi
        if band > 0:                    # only within ``band`` samples of the first timing
            i0 = max(i0, int(s_orig[t]) - band)
            top = min(top, int(s_orig[t]) + band)
        # the rows this step can reach: cleared, then filled
        n_lo = i0
        n_hi = min(top + (K * n + dt // 2) // dt, S - 1) if i0 <= top else i0 - 1
        for j in range(n_lo, n_hi + 1):
            for kk in range(K + 1):
                new[j, kk] = _INF
            dev[j] = w_dev * abs(j - s_orig[t + 1]) * ds_h
        if n != offs_n:
            for kk in range(K + 1):
                disps[kk] = (kk * n + dt // 2) // dt
                for m in range(1, n + 1):       # the sample m frames into the step
                    offs[kk, m] = (disps[kk] * m + n // 2) // n
            offs_n = n
        f_t = nodes[t]
        for i in range(i0, top + 1):
            for k in range(K + 1):
                c0 = cost[i, k]
                if c0 >= _INF:
                    continue
                # slower, same, faster (in this order: the first of equal costs stays)
                for kk in range(max(k - 1, 0), min(k + 1, K) + 1):
                    disp = disps[kk]
                    j = i + disp
                    if j > S - 1:
                        break
                    c = c0
                    if j >= lo[t] and i <= hi[t]:
                        for m in range(1, n + 1):
                            p = pen[f_t + m, i + offs[kk, m]]
                            if p > 0.0:          # any overlap costs at least HIT_FLOOR
                                c += (p + HIT_FLOOR) * c_hit
                    if 0 < kk < kmin:
                        c += c_slow
                    if kk == 0 and k > 0 and j < S - 1:
                        c += c_stop
                    if j == S - 1 and i < S - 1 and kk > 0:
                        c += c_stop * kk / K         # arriving fast: an abrupt stop
                    c += dev[j]
                    if c < new[j, kk]:
                        new[j, kk] = c
                        back[t, j, kk] = k
                if i == S - 1 and k >= 2:        # stand at the end
                    c = c0
                    if S - 1 >= lo[t] and i <= hi[t]:
                        for m in range(1, n + 1):
                            p = pen[f_t + m, S - 1]
                            if p > 0.0:
                                c += (p + HIT_FLOOR) * c_hit
                    c += dev[S - 1]
                    if c < new[S - 1, 0]:
                        new[S - 1, 0] = c
                        back[t, S - 1, 0] = k
        # (rows outside n_lo..n_hi of the swapped-in array are never read)
        cost, new = new, cost
        a_lo, a_hi = n_lo, n_hi
        if a_lo > a_hi:
            break
    best, bk = _INF, -1
    if a_lo <= S - 1 <= a_hi:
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


@numba.njit(cache=True, nogil=True)
def _can_clear(pen: Pen, nodes: Ints, dt: int, K: int, s_orig: Floats, band: int,
               limit: float, lo: Ints, hi: Ints) -> bool:
    """Whether any walk of the table -- a step moves as one of the ``K + 1``
    levels does (:func:`_dp`), but with no bound on the change from one step to
    the next -- gets from the start to the end keeping the penetration ``pen (F,
    S)`` at every frame at most ``limit``, within ``band`` samples of the first
    timing at the nodes (0: any).  Every profile of :func:`_dp` is such a walk:
    where none is, no profile keeps clear.  ``lo``, ``hi``: :func:`_step_spans`."""
    F, S = pen.shape
    T = len(nodes) - 1
    if pen[0, 0] > limit:
        return False
    reach = np.zeros(S, np.bool_)
    nxt = np.zeros(S, np.bool_)
    reach[0] = True
    a_lo, a_hi = 0, 0                   # the samples of ``reach`` that may be True
    for t in range(T):
        n = nodes[t + 1] - nodes[t]
        i0, top = a_lo, a_hi
        if band > 0:
            i0 = max(i0, int(s_orig[t]) - band)
            top = min(top, int(s_orig[t]) + band)
        if i0 > top:
            return False
        n_hi = min(top + (K * n + dt // 2) // dt, S - 1)
        for j in range(i0, n_hi + 1):
            nxt[j] = False
        lo_j, hi_j = S, -1
        upto = i0 - 1                   # (a clear step of every level: marked up to here)
        for i in range(i0, top + 1):
            if not reach[i]:
                continue
            if n == dt and (i > hi[t] or i + K < lo[t]):
                # in no one's way: every sample i..i + K (the levels move 0..K)
                for j in range(max(i, upto + 1), min(i + K, S - 1) + 1):
                    nxt[j] = True
                upto = min(i + K, S - 1)
                lo_j, hi_j = min(lo_j, i), max(hi_j, upto)
                continue
            for kk in range(K + 1):
                disp = (kk * n + dt // 2) // dt
                j = i + disp
                if j > S - 1:
                    break
                if nxt[j]:
                    continue
                ok = True
                if j >= lo[t] and i <= hi[t]:
                    for m in range(1, n + 1):
                        if pen[nodes[t] + m, i + (disp * m + n // 2) // n] > limit:
                            ok = False
                            break
                if ok:
                    nxt[j] = True
                    lo_j, hi_j = min(lo_j, j), max(hi_j, j)
        if lo_j > hi_j:
            return False
        reach, nxt = nxt, reach
        a_lo, a_hi = lo_j, hi_j
    return bool(a_hi == S - 1)


@numba.njit(cache=True, nogil=True)
def _scaled_spans(pen: Pen, scale: np.float32, first: Ints, last: Ints
                  ) -> tuple[Ints, Ints]:
    """Divide ``pen (F, S)`` by ``scale`` in place (as numpy's float32 division
    does; only where it is not 0) and return each frame's first and last sample it
    is above 0 at (first > last: none).  ``first``, ``last``: where each frame's
    values may be other than 0 (nothing is read outside)."""
    F, S = pen.shape
    lo = np.full(F, S, np.int64)
    hi = np.full(F, -1, np.int64)
    for f in range(F):
        for j in range(max(first[f], 0), min(last[f], S - 1) + 1):
            v = pen[f, j]
            if v != 0.0:
                v = v / scale
                pen[f, j] = v
                if v > 0.0:
                    if lo[f] == S:
                        lo[f] = j
                    hi[f] = j
    return lo, hi


def nodes_of(frames: int, dt: int) -> Ints:
    """``(T + 1,)`` frame offsets of the table's nodes: every ``dt`` frames and the last."""
    out: Ints = np.unique(np.concatenate([np.arange(0, frames, dt), [frames - 1]])
                          ).astype(np.int64)
    return out


def _step_spans(first: Ints, last: Ints, nodes: Ints, S: int) -> tuple[Ints, Ints]:
    """``(lo (T,), hi (T,))``: per step of the table, the first and last sample any of
    its frames (after its first node) penetrates (lo > hi: none), from each frame's
    ``first`` and ``last`` (:func:`_scaled_spans`), so that a step clear of
    everybody costs no look-ups."""
    T = len(nodes) - 1
    lo = np.full(T, S, np.int64)
    hi = np.full(T, -1, np.int64)
    hit = np.nonzero(last >= 0)[0]
    if len(hit):
        step = np.searchsorted(nodes, hit, side="left") - 1    # frame f is in step k
        ok = step >= 0                                       # when nodes[k] < f <= nodes[k+1]
        np.minimum.at(lo, step[ok], first[hit[ok]])
        np.maximum.at(hi, step[ok], last[hit[ok]])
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


class Table:
    """The re-timing table of a walk along ``polyline (k, 2)`` over frames
    ``f0..f1`` against the penetration ``pen_of(samples (S, 2)) -> (F, S)`` (in
    units, F = f1 - f0 + 1; read once, here, and taken over: scaled in place),
    starting at speed ``ease_in_speed`` (units/s) and ending at the path's end;
    ``s_orig (F,)`` is the original timing.
    ``until``: arrive by this frame (and stand at the end after it; default
    ``f1``): a shorter table where the window is much longer than the walk.
    :meth:`solve` gives its cheapest timing, within a band or not: one table
    serves every band.  ``ok`` is False when the path cannot be walked in the
    window at all."""

    def __init__(self, polyline: Points2, f0: int, f1: int, fps: float, pen_of: PenFn,
                 s_orig: Floats, speeds: tuple[float, float], accel: float, height: float,
                 ease_in_speed: float, weights: Weights = Weights(),
                 until: int | None = None) -> None:
        cum = arc(polyline)
        self.length = length = float(cum[-1])
        self.total = f1 - f0 + 1
        f1 = f1 if until is None else min(max(until, f0 + 1), f1)
        self.frames = frames = f1 - f0 + 1
        self.ok = length > 0 and frames >= 2
        if not self.ok:
            return
        v_min, v_max = speeds
        self.v_max = v_max = max(v_max, 1.15 * length * fps / (frames - 1))   # too short
        self.dt, self.K, ds = grid_of(length, frames, fps, v_max, accel, height)
        self.S = S = int(math.ceil(length / ds)) + 1
        self.ds = ds = length / (S - 1)
        samples_s = np.arange(S) * ds
        samples = np.stack([np.interp(samples_s, cum, polyline[:, 0]),
                            np.interp(samples_s, cum, polyline[:, 1])], axis=1)
        self.height = height
        got = pen_of(samples)
        pen, first, last = got if isinstance(got, tuple) else \
            (got, np.zeros(len(got), np.int64), np.full(len(got), S - 1, np.int64))
        self.pen: Pen = np.ascontiguousarray(pen[:frames], np.float32)
        first, last = _scaled_spans(self.pen, np.float32(height),      # now in heights
                                    np.ascontiguousarray(first[:frames], np.int64),
                                    np.ascontiguousarray(last[:frames], np.int64))
        self.nodes = nodes_of(frames, self.dt)
        self.lo, self.hi = _step_spans(first, last, self.nodes, S)
        self.s_nodes = np.asarray(s_orig[self.nodes] / ds, np.float64)
        level = v_max / self.K                              # units/s per level
        self.kmin = min(int(math.ceil(v_min / level - 1e-9)), self.K)
        self.k0 = min(int(round(ease_in_speed / level)), self.K)
        self.weights = weights

    def band_samples(self, band: float | None) -> int:
        """The band (seconds at the fastest pace) in samples; 0: the whole table."""
        if band is None:
            return 0
        n = max(int(band * self.v_max / self.ds), 2 * self.K)
        return 0 if n >= self.S else n          # a band that holds the whole table

    def can_clear(self, band: float | None, margin: float) -> bool:
        """Whether any walk (of any acceleration) within ``band`` keeps every frame
        within ``margin`` units of clear (the margin ``pen_of``'s map was drawn
        with: its samples then keep out of the other bodies themselves).  Where none
        does, no timing of this table can (:func:`_can_clear`): a cheap test, to
        leave out tables that cannot help."""
        return bool(_can_clear(self.pen, self.nodes, self.dt, self.K, self.s_nodes,
                               self.band_samples(band), margin / self.height,
                               self.lo, self.hi))

    def solve(self, band: float | None = None) -> Profile | None:
        """The cheapest timing within ``band`` seconds (at the fastest pace) of the
        first timing (None: any); None when the end cannot be reached."""
        if not self.ok:
            return None
        w, S, ds, frames = self.weights, self.S, self.ds, self.frames
        band_n = self.band_samples(band)
        idx, cost = _dp(self.pen, self.nodes, self.dt, self.K, self.kmin, self.k0,
                        self.s_nodes, ds / self.height,
                        w.c_hit, w.c_stop, w.c_slow, w.w_dev, band_n, self.lo, self.hi)
        if len(idx) == 0:
            return None
        s_nodes = idx * ds
        s = np.interp(np.arange(self.total), self.nodes, s_nodes)    # (standing after f1)
        s[frames - 1:] = self.length
        moving = np.diff(idx) > 0
        waits = int(np.sum(moving[:-1] & ~moving[1:] & (idx[1:-1] < S - 1)))
        at = np.clip(np.round(s[:frames] / ds).astype(np.int64), 0, S - 1)
        hits = float(np.sum(self.pen[np.arange(frames), at]))
        return Profile(s, hits * self.height, waits, band_n == 0)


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
    walked in the window at all.  (One :class:`Table`, solved once.)"""
    return Table(polyline, f0, f1, fps, pen_of, s_orig, speeds, accel, height,
                 ease_in_speed, weights, until).solve(band)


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


