"""Grid A* (Algorithm 2), compiled with numba, and the multi-path loop.

Glossary:

- ``passable: (H, W) bool``; cells are flattened to ``idx = row * W + col``.
- a path is ``(n, 2) int64`` cells (row, col) from start to goal inclusive.

Two searches, both A* with an admissible, consistent heuristic, so both
return shortest paths:

- 4-connected, unit cost, Manhattan heuristic (the paper), taken to the goal's
  nearest free neighbour when some are blocked (``_goal_targets``).  With unit costs the
  key f = g + h takes only two values at a time (f and f + 2), so the open list
  is two stacks instead of a heap.  Ties: the most recently generated node of
  the lowest f is expanded first (depth-first among equals), which heads
  straight for the goal on open ground; neighbours are generated in the fixed
  order +x, +z, -x, -z.  Same input, same path.
- 8-connected, costs 1 and sqrt(2), octile heuristic: a binary heap keyed
  (f, -g, -sequence), i.e. lowest f, then deepest, then newest.  Diagonal moves
  may not cut a blocked corner.

Buffers are allocated once per grid size and reused; stale entries are
recognised by a per-search generation stamp, so no array is cleared between
searches (on 2048 x 2048 grids clearing costs more than an easy search).
"""

from __future__ import annotations

import math
import os
import threading
from typing import Any

import numba
import numpy as np
import numpy.typing as npt

from ..arrays import CellCosts, Cells, Floats, Ints, Mask

_SQRT2 = math.sqrt(2.0)


# The two 4-connected kernels below share their layout:
#
# - ``state: (H*W,) int32``: ``gen`` = open in this search, ``gen + 1`` = closed,
#   anything else = not reached (``gen`` grows by 2 per search, no clearing);
# - ``g: (H*W,) int32`` moves from the start; ``move: (H*W,) int8`` the move
#   (0..3 = +x, +z, -x, -z) that reached the cell, for ``_trace4``;
# - ``stack: (2*H*W,) int32`` holds both buckets, [0, n) and [n, 2n), addressed
#   by offset.  Swapping two array variables instead costs numba reference
#   counting and reloads on every f step (2.5x slower on a maze, measured).  A
#   bucket never holds more than n entries: within one f level a cell enters
#   it at most once, since its g would have to be the same.
#
# They differ only in how they tell whether a move lowers h.  That test sits
# in the innermost loop, and one kernel with a run-time switch between the two
# rules was 40% slower on the maze than this one (measured), hence two.


@numba.njit(cache=True, nogil=True)
def _astar4(passable, h, w, start, goal, tr, tc, g, move, state, gen, stack):  # pragma: no cover
    """h = Manhattan distance to (tr, tc) (the goal, or its one free neighbour)."""
    n = h * w
    co, no = 0, n
    shut = gen + 1
    state[start] = gen
    g[start] = 0
    ncur = 1
    nnxt = 0
    stack[co] = start
    while True:
        if ncur == 0:
            if nnxt == 0:
                return -1
            co, no = no, co
            ncur, nnxt = nnxt, 0
        ncur -= 1
        node = stack[co + ncur]
        if state[node] == shut:
            continue
        state[node] = shut
        if node == goal:
            return g[node]
        r = node // w
        c = node - r * w
        gn = g[node] + 1
        for k in range(4):
            if k == 0:
                if c + 1 >= w:
                    continue
                nb = node + 1
                down = c < tc
            elif k == 1:
                if r + 1 >= h:
                    continue
                nb = node + w
                down = r < tr
            elif k == 2:
                if c == 0:
                    continue
                nb = node - 1
                down = c > tc
            else:
                if r == 0:
                    continue
                nb = node - w
                down = r > tr
            if not passable[nb]:
                continue
            st = state[nb]
            if st == shut or (st == gen and g[nb] <= gn):
                continue
            state[nb] = gen
            g[nb] = gn
            move[nb] = k
            if down or nb == goal:  # h - 1: f unchanged, same bucket
                stack[co + ncur] = nb
                ncur += 1
            else:                   # h + 1: f + 2
                stack[no + nnxt] = nb
                nnxt += 1


@numba.njit(cache=True, nogil=True, inline="always")
def _h4(r, c, tr, tc):  # pragma: no cover
    best = abs(r - tr[0]) + abs(c - tc[0])
    for i in range(1, tr.shape[0]):
        d = abs(r - tr[i]) + abs(c - tc[i])
        if d < best:
            best = d
    return best


@numba.njit(cache=True, nogil=True)
def _astar4_multi(passable, h, w, start, goal, tr, tc, g, move, state, gen, stack):  # pragma: no cover
    """h = 1 + Manhattan distance to the nearest of the cells (tr[i], tc[i])."""
    n = h * w
    co, no = 0, n
    shut = gen + 1
    state[start] = gen
    g[start] = 0
    ncur = 1
    nnxt = 0
    stack[co] = start
    while True:
        if ncur == 0:
            if nnxt == 0:
                return -1
            co, no = no, co
            ncur, nnxt = nnxt, 0
        ncur -= 1
        node = stack[co + ncur]
        if state[node] == shut:
            continue
        state[node] = shut
        if node == goal:
            return g[node]
        r = node // w
        c = node - r * w
        gn = g[node] + 1
        hn = _h4(r, c, tr, tc)
        for k in range(4):
            if k == 0:
                if c + 1 >= w:
                    continue
                nb = node + 1
            elif k == 1:
                if r + 1 >= h:
                    continue
                nb = node + w
            elif k == 2:
                if c == 0:
                    continue
                nb = node - 1
            else:
                if r == 0:
                    continue
                nb = node - w
            if not passable[nb]:
                continue
            st = state[nb]
            if st == shut or (st == gen and g[nb] <= gn):
                continue
            state[nb] = gen
            g[nb] = gn
            move[nb] = k
            rr = nb // w
            if nb == goal or _h4(rr, nb - rr * w, tr, tc) < hn:
                stack[co + ncur] = nb
                ncur += 1
            else:
                stack[no + nnxt] = nb
                nnxt += 1


@numba.njit(cache=True, nogil=True)
def _astar4w(passable, cost, h, w, start, goal, tr, tc, near, g, move, state, gen,
             head, nxt, val):  # pragma: no cover
    """A* with integer cell costs: entering cell ``nb`` costs ``cost[nb] >= 1``.

    h = Manhattan distance to the nearest of (tr[i], tc[i]), plus ``near`` (1 when
    those are the goal's free neighbours, 0 when it is the goal itself); 0 at the
    goal.  Admissible and consistent (every move costs at least 1 and changes the
    distance by 1), so the path found has the least total cost.

    The open list is a bucket queue ("Dial's algorithm" with a heuristic): since
    f grows by at most ``max(cost) + 1`` per move and never falls, a ring of
    ``len(head)`` >= max(cost) + 2 buckets, each a LIFO linked list of entries
    (``nxt``, ``val``; popped entries are recycled), holds every open f.  LIFO
    within a bucket: the newest of the lowest f is expanded first, as in the
    unit-cost kernel.  ``nxt``/``val`` grow when full and are returned.
    """
    ring = head.shape[0]
    for b in range(ring):
        head[b] = -1
    cap = nxt.shape[0]
    top = 0
    free = -1
    shut = gen + 1
    state[start] = gen
    g[start] = 0
    sr = start // w
    f = _h4(sr, start - sr * w, tr, tc) + near
    # push start
    nxt[0] = -1
    val[0] = start
    head[f % ring] = 0
    top = 1
    live = 1
    while live > 0:
        b = f % ring
        e = head[b]
        if e == -1:
            f += 1
            continue
        head[b] = nxt[e]
        node = val[e]
        nxt[e] = free
        free = e
        live -= 1
        if state[node] == shut:
            continue
        state[node] = shut
        if node == goal:
            return g[node], nxt, val
        r = node // w
        c = node - r * w
        gnode = g[node]
        for k in range(4):
            if k == 0:
                if c + 1 >= w:
                    continue
                nb = node + 1
            elif k == 1:
                if r + 1 >= h:
                    continue
                nb = node + w
            elif k == 2:
                if c == 0:
                    continue
                nb = node - 1
            else:
                if r == 0:
                    continue
                nb = node - w
            if not passable[nb]:
                continue
            gn = gnode + cost[nb]
            st = state[nb]
            if st == shut or (st == gen and g[nb] <= gn):
                continue
            state[nb] = gen
            g[nb] = gn
            move[nb] = k
            if nb == goal:
                fn = gn
            else:
                rr = nb // w
                fn = gn + _h4(rr, nb - rr * w, tr, tc) + near
            if free != -1:
                e = free
                free = nxt[e]
            else:
                if top >= cap:
                    bigger_n = np.empty(cap * 2, np.int32)
                    bigger_v = np.empty(cap * 2, np.int32)
                    bigger_n[:cap] = nxt[:cap]
                    bigger_v[:cap] = val[:cap]
                    nxt, val = bigger_n, bigger_v
                    cap *= 2
                e = top
                top += 1
            bb = fn % ring
            val[e] = nb
            nxt[e] = head[bb]
            head[bb] = e
            live += 1
    return -1, nxt, val


@numba.njit(cache=True, nogil=True)
def _block_disks(work, path, spread, sr, sc, er, ec):  # pragma: no cover
    """Set ``work`` False within ``spread`` cells (a disc) of every cell of ``path``,
    except within ``spread + 1`` of the start (sr, sc) and the goal (er, ec)."""
    h, w = work.shape
    s2 = spread * spread
    keep = (spread + 1) * (spread + 1)
    for i in range(path.shape[0]):
        pr, pc = path[i, 0], path[i, 1]
        for dr in range(-spread, spread + 1):
            r = pr + dr
            if r < 0 or r >= h:
                continue
            for dc in range(-spread, spread + 1):
                if dr * dr + dc * dc > s2:
                    continue
                c = pc + dc
                if c < 0 or c >= w or not work[r, c]:
                    continue
                if (r - sr) ** 2 + (c - sc) ** 2 <= keep or (r - er) ** 2 + (c - ec) ** 2 <= keep:
                    continue
                work[r, c] = False


@numba.njit(cache=True, nogil=True)
def _trace4(move, start, goal, w):  # pragma: no cover
    n = 1
    node = goal
    while node != start:
        k = move[node]
        node -= 1 if k == 0 else (w if k == 1 else (-1 if k == 2 else -w))
        n += 1
    out = np.empty((n, 2), np.int64)
    node = goal
    for i in range(n - 1, -1, -1):
        out[i, 0] = node // w
        out[i, 1] = node % w
        if i:
            k = move[node]
            node -= 1 if k == 0 else (w if k == 1 else (-1 if k == 2 else -w))
    return out


@numba.njit(cache=True, nogil=True)
def _heap_push(heap, n, f, g, seq, node):  # pragma: no cover
    if n >= heap.shape[0]:
        bigger = np.empty((heap.shape[0] * 2, 4), np.float64)
        bigger[:n] = heap[:n]
        heap = bigger
    i = n
    heap[i, 0], heap[i, 1], heap[i, 2], heap[i, 3] = f, -g, -seq, node
    while i > 0:
        p = (i - 1) // 2
        if (heap[p, 0], heap[p, 1], heap[p, 2]) <= (heap[i, 0], heap[i, 1], heap[i, 2]):
            break
        for j in range(4):
            heap[p, j], heap[i, j] = heap[i, j], heap[p, j]
        i = p
    return heap, n + 1


@numba.njit(cache=True, nogil=True)
def _heap_pop(heap, n):  # pragma: no cover
    node = int(heap[0, 3])
    n -= 1
    for j in range(4):
        heap[0, j] = heap[n, j]
    i = 0
    while True:
        a, b, m = 2 * i + 1, 2 * i + 2, i
        if a < n and (heap[a, 0], heap[a, 1], heap[a, 2]) < (heap[m, 0], heap[m, 1], heap[m, 2]):
            m = a
        if b < n and (heap[b, 0], heap[b, 1], heap[b, 2]) < (heap[m, 0], heap[m, 1], heap[m, 2]):
            m = b
        if m == i:
            break
        for j in range(4):
            heap[m, j], heap[i, j] = heap[i, j], heap[m, j]
        i = m
    return node, n


@numba.njit(cache=True, nogil=True)
def _astar8(passable, cost, h, w, start, goal, gf, parent, seen, closed, gen, heap):  # pragma: no cover
    """``cost[nb] >= 1``: a move into ``nb`` costs 1 or sqrt(2) times it (all 1: lengths)."""
    sqrt2 = 1.4142135623730951
    gr, gc = goal // w, goal % w
    seen[start] = gen
    gf[start] = 0.0
    parent[start] = -1
    dr, dc = abs(start // w - gr), abs(start % w - gc)
    hs = max(dr, dc) + (sqrt2 - 1.0) * min(dr, dc)
    heap, n = _heap_push(heap, 0, hs, 0.0, 0, start)
    seq = 1
    while n > 0:
        node, n = _heap_pop(heap, n)
        if closed[node] == gen:
            continue
        closed[node] = gen
        if node == goal:
            return gf[node], heap
        r, c = node // w, node % w
        for k in range(8):
            dr = (0, 1, 0, -1, 1, 1, -1, -1)[k]
            dc = (1, 0, -1, 0, 1, -1, -1, 1)[k]
            rr, cc = r + dr, c + dc
            if rr < 0 or rr >= h or cc < 0 or cc >= w:
                continue
            nb = rr * w + cc
            if not passable[nb] or closed[nb] == gen:
                continue
            if k >= 4 and (not passable[r * w + cc] or not passable[rr * w + c]):
                continue    # no corner cutting
            gn = gf[node] + (1.0 if k < 4 else sqrt2) * cost[nb]
            if seen[nb] == gen and gf[nb] <= gn + 1e-12:
                continue
            seen[nb] = gen
            gf[nb] = gn
            parent[nb] = node
            ar, ac = abs(rr - gr), abs(cc - gc)
            hn = max(ar, ac) + (sqrt2 - 1.0) * min(ar, ac)
            heap, n = _heap_push(heap, n, gn + hn, gn, seq, nb)
            seq += 1
    return -1.0, heap


@numba.njit(cache=True, nogil=True)
def _trace(parent, goal, w):  # pragma: no cover
    n = 0
    node = goal
    while node != -1:
        n += 1
        node = parent[node]
    out = np.empty((n, 2), np.int64)
    node = goal
    for i in range(n - 1, -1, -1):
        out[i, 0] = node // w
        out[i, 1] = node % w
        node = parent[node]
    return out


def _goal_targets(flat: Mask, h: int, w: int, goal: tuple[int, int]
                  ) -> tuple[Ints, Ints] | None:
    """The cells the 4-connected heuristic measures to, or None if no free cell
    touches the goal (then no path reaches it).

    The heuristic is the Manhattan distance to the nearest *free* neighbour of
    the goal, plus one.  When all of them are free that is just the Manhattan
    distance to the goal.  When some are blocked it is larger, and still exact
    for the last step, so it stays admissible and consistent (each term changes
    by one per move and all terms have the same parity, so f still changes by 0
    or 2 and the two buckets still work).  This matters for Algorithm 2: each
    candidate takes one of the goal's approaches, and the next search, told
    nothing, would flood every cell that a path one step longer could use
    before trying the far side (81% of a 1024 x 1024 grid, measured).
    """
    gr, gc = goal
    rows, cols = [], []
    inside = 0
    for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        r, c = gr + dr, gc + dc
        if 0 <= r < h and 0 <= c < w:
            inside += 1
            if flat[r * w + c]:
                rows.append(r)
                cols.append(c)
    if not rows:
        return None
    if len(rows) == inside:
        rows, cols = [gr], [gc]
    return np.array(rows, np.int64), np.array(cols, np.int64)


#: a cost map ready for the kernels: (flat uint8 costs, the same as int32, their maximum)
_Costs = tuple[npt.NDArray[np.uint8], npt.NDArray[np.int32], int]


def _prepare(cost: CellCosts, start: tuple[int, int], goal: tuple[int, int], w: int) -> _Costs:
    """``cost`` flattened, its start and goal cells made enterable (at least 1)."""
    cflat = np.ascontiguousarray(cost, dtype=np.uint8).reshape(-1)
    if cflat[goal[0] * w + goal[1]] == 0 or cflat[start[0] * w + start[1]] == 0:
        cflat = cflat.copy()
        cflat[goal[0] * w + goal[1]] = max(int(cflat[goal[0] * w + goal[1]]), 1)
        cflat[start[0] * w + start[1]] = max(int(cflat[start[0] * w + start[1]]), 1)
    return cflat, cflat.astype(np.int32), int(cflat.max())


class Searcher:
    """Reusable A* buffers for one grid size (the 8-connected ones made on first use)."""

    def __init__(self, shape: tuple[int, int]) -> None:
        h, w = shape
        n = h * w
        self.shape = (h, w)
        self.g = np.zeros(n, np.int32)
        self.move = np.zeros(n, np.int8)
        self.state = np.zeros(n, np.int32)
        self.stack = np.zeros(2 * n, np.int32)
        self.gen = 0
        self._eight: tuple[npt.NDArray[Any], ...] | None = None
        self.heap = np.zeros((1024, 4), np.float64)
        self._ones: Floats | None = None
        # bucket queue of the weighted kernel (grown on demand)
        self.nxt = np.zeros(max(1024, n // 8), np.int32)
        self.val = np.zeros(max(1024, n // 8), np.int32)

    def _buffers8(self) -> tuple[npt.NDArray[Any], ...]:
        if self._eight is None:
            n = self.shape[0] * self.shape[1]
            self._eight = (np.zeros(n, np.float64), np.zeros(n, np.int32),
                           np.zeros(n, np.int32), np.zeros(n, np.int32))
        return self._eight

    def search(self, passable: Mask, start: tuple[int, int], goal: tuple[int, int],
               connectivity: int = 4, cost: CellCosts | None = None,
               prepared: _Costs | None = None) -> Cells | None:
        """A shortest path ``(n, 2)`` from ``start`` to ``goal`` over ``passable (H, W)``
        (start and goal are used even if not passable), or None.

        ``cost: (H, W) uint8`` (optional, >= 1 where passable): entering a cell costs
        that much (times sqrt(2) diagonally), and the path has the least total cost;
        without it every move costs 1 (the paper's shortest path).  ``prepared``:
        :func:`_prepare` of the same ``cost``, ``start`` and ``goal`` (a caller
        searching them again and again converts them once)."""
        h, w = self.shape
        flat = np.ascontiguousarray(passable, dtype=np.bool_).reshape(-1)
        if cost is not None and prepared is None:
            prepared = _prepare(cost, start, goal, w)
        cflat = None if prepared is None else prepared[0]
        s, t = start[0] * w + start[1], goal[0] * w + goal[1]
        if s == t:
            return np.array([start], np.int64)
        keep = flat[s], flat[t]
        flat = flat.copy() if not (keep[0] and keep[1]) else flat
        flat[s] = flat[t] = True
        self.gen += 2
        if self.gen >= 2**31 - 4:
            self.state[:] = 0
            if self._eight is not None:
                self._eight[2][:] = 0
                self._eight[3][:] = 0
            self.gen = 2
        if connectivity == 4:
            targets = _goal_targets(flat, h, w, goal)
            if targets is None:
                return None
            tr, tc = targets
            if prepared is not None:
                ring = np.full(prepared[2] + 2, -1, np.int32)
                near = 0 if (len(tr) == 1 and tr[0] == goal[0] and tc[0] == goal[1]) else 1
                cost4, self.nxt, self.val = _astar4w(
                    flat, prepared[1], h, w, s, t, tr, tc, near, self.g, self.move,
                    self.state, self.gen, ring, self.nxt, self.val)
                return None if cost4 < 0 else _trace4(self.move, s, t, w)
            if len(tr) == 1:
                cost = _astar4(flat, h, w, s, t, int(tr[0]), int(tc[0]), self.g, self.move,
                               self.state, self.gen, self.stack)
            else:
                cost = _astar4_multi(flat, h, w, s, t, tr, tc, self.g, self.move,
                                     self.state, self.gen, self.stack)
            return None if cost < 0 else _trace4(self.move, s, t, w)
        if connectivity == 8:
            gf, parent, seen, closed = self._buffers8()
            if cflat is not None:
                c8 = cflat.astype(np.float64)
            else:
                if self._ones is None:
                    self._ones = np.ones(h * w, np.float64)
                c8 = self._ones
            costf, self.heap = _astar8(flat, c8, h, w, s, t, gf, parent, seen, closed,
                                       self.gen, self.heap)
            return None if costf < 0 else _trace(parent, t, w)
        raise ValueError(f"connectivity must be 4 or 8, not {connectivity}")


def path_cost(path: Cells) -> float:
    """Length of a cell path: 1 per straight move, sqrt(2) per diagonal one."""
    d = np.abs(np.diff(path, axis=0)).sum(axis=1)
    return float(np.sum(np.where(d == 2, _SQRT2, 1.0))) if len(d) else 0.0


def _block_around(work: Mask, path: Cells, spread: int,
                  start: tuple[int, int], goal: tuple[int, int]) -> None:
    """Also block the cells within ``spread`` cells of ``path``, except near the
    start and goal (so the next candidate can still leave and arrive).  A disc
    per path cell, in a compiled loop: a whole-grid dilation cost a third of a
    city compile (measured)."""
    _block_disks(work, np.ascontiguousarray(path, np.int64), int(spread), int(start[0]),
                 int(start[1]), int(goal[0]), int(goal[1]))


def multi_path(passable: Mask, start: tuple[int, int], goal: tuple[int, int],
               n: int, connectivity: int = 4, searcher: Searcher | None = None,
               spread: int = 0, cost: CellCosts | None = None) -> list[Cells]:
    """Algorithm 2: up to ``n`` candidate paths; each search after the first runs
    with the cells of the earlier candidates impassable (start and goal
    excepted).  Fewer than ``n`` is a normal outcome.

    ``spread > 0`` (padlc's option, not the paper's) also blocks a band of that
    many cells around earlier candidates, so that the next one takes a really
    different route instead of running alongside in the next row of cells.
    ``cost``: the cell costs of a clearance-aware search (:meth:`Searcher.search`).
    """
    searcher = searcher or Searcher(passable.shape)
    work = np.array(passable, dtype=np.bool_, copy=True)
    prepared = None if cost is None else _prepare(cost, start, goal, passable.shape[1])
    out: list[Cells] = []
    for _ in range(n):
        p = searcher.search(work, start, goal, connectivity, cost, prepared)
        if p is None:
            break
        out.append(p)
        if len(p) <= 2:     # start next to goal: no disjoint alternative exists
            break
        work[p[1:-1, 0], p[1:-1, 1]] = False
        if spread > 0:
            _block_around(work, p[1:-1], spread, start, goal)
    return out


#: a prefetch worker has a :class:`Searcher` of its own (about 18 bytes a cell): none on
#: grids larger than this, where that memory matters more than the time
PREFETCH_MAX_CELLS = 1 << 23


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):            # pragma: no cover - not Linux
        return os.cpu_count() or 1


class Prefetch:
    """:func:`multi_path` for searches known in advance, shared with a worker thread
    (the kernels release the GIL): the caller works through them in order, running
    each the worker has not started itself, while the worker takes them from the
    last one back, so that the two meet in the middle.

    ``tasks`` are the argument tuples ``(passable, start, goal, n, connectivity,
    spread, cost)`` in the order the caller will ask for them.  :meth:`take` returns
    the paths of a task given the same arguments (``passable`` and ``cost`` the very
    same objects), computing it on the calling thread when the worker has not
    started it, and None when it was not one of the tasks.  A search's result does
    not depend on which thread or buffers ran it, so the plan is the same as
    without prefetching.  Each task is taken at most once.
    """

    def __init__(self, tasks: list[tuple[Any, ...]], shape: tuple[int, int],
                 searcher: Searcher) -> None:
        self._tasks = tasks
        self._searcher = searcher
        self._shape = shape
        self._lock = threading.Lock()
        self._back = len(tasks) - 1                  # the worker works from the last one
        self._done: dict[int, threading.Event] = {}
        self._out: dict[int, list[Cells] | BaseException] = {}
        self._index: dict[tuple[Any, ...], list[int]] = {}
        for i, t in enumerate(tasks):
            self._index.setdefault(self._key(t), []).append(i)
        self._stop = False
        self._thread: threading.Thread | None = None
        if len(tasks) >= 2 and _cpus() >= 2 and shape[0] * shape[1] <= PREFETCH_MAX_CELLS:
            self._thread = threading.Thread(target=self._work, name="padlc-search",
                                            daemon=True)
            self._thread.start()

    @staticmethod
    def _key(t: tuple[Any, ...]) -> tuple[Any, ...]:
        passable, start, goal, n, connectivity, spread, cost = t
        return (id(passable), tuple(start), tuple(goal), n, connectivity, spread, id(cost))

    def _claim(self) -> int | None:
        with self._lock:
            while self._back >= 0 and self._back in self._done:    # the caller's already
                self._back -= 1
            if self._stop or self._back < 0:
                return None
            i = self._back
            self._back -= 1
            self._done[i] = threading.Event()
            return i

    def _run(self, i: int, searcher: Searcher) -> None:
        passable, start, goal, n, connectivity, spread, cost = self._tasks[i]
        try:
            self._out[i] = multi_path(passable, start, goal, n, connectivity, searcher,
                                      spread, cost)
        except BaseException as exc:      # re-raised (recomputed) on the caller's thread
            self._out[i] = exc
        finally:
            self._done[i].set()

    def _work(self) -> None:
        searcher = Searcher(self._shape)
        while (i := self._claim()) is not None:
            self._run(i, searcher)

    def take(self, passable: Mask, start: tuple[int, int], goal: tuple[int, int], n: int,
             connectivity: int, spread: int, cost: CellCosts | None) -> list[Cells] | None:
        t = (passable, start, goal, n, connectivity, spread, cost)
        with self._lock:
            left = self._index.get(self._key(t), [])
            # the same objects, not just equal ids (a freed array's id can come back)
            i = next((j for j in left if self._tasks[j][0] is passable
                      and self._tasks[j][6] is cost), None)
            if i is None:
                return None
            left.remove(i)
            mine = i not in self._done
            if mine:                            # not started: the caller runs it
                self._done[i] = threading.Event()
        if mine:
            self._run(i, self._searcher)
        self._done[i].wait()
        out = self._out.pop(i)
        if isinstance(out, BaseException):
            return multi_path(passable, start, goal, n, connectivity, self._searcher,
                              spread, cost)
        return out

    def close(self, wait: bool = True) -> None:
        """Stop the worker after its current search (and wait for it)."""
        with self._lock:
            self._stop = True
        if self._thread is not None and wait:
            self._thread.join()
        self._thread = None
