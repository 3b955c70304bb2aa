"""Path correction (Algorithm 3) and straightening.

The character occupies more than one cell.  Its three pose sizes (§2.3):
MAX (moving freely), rotation (turning on the spot) and MIN (standing still).
"A cell holds a pose" means its obstacle clearance is at least half the pose
plus half a cell (:meth:`Grid.fits`).  The raw A* runs over the cells that
hold the MIN pose (the paper's S, "the cells the character may occupy").

For each cell of a candidate, in order (the paper's steps):

2. it holds MAX: keep it;
3. it holds the rotation pose: keep it, add it to JUMP and the next cell to TARGET;
5. else shift it away from the obstacles, one cell at a time up the clearance
   gradient (at most ``shift_steps`` cells), and go back to 3;
4. if shifting cannot reach the rotation clearance (a passage too narrow to
   turn in), the MIN pose still fits there: the cell becomes the path's
   terminal cell and the path stops short of the goal.
6. shifted cells are no longer adjacent: each JUMP -> TARGET gap is closed by a
   local A* over the cells that hold the rotation pose (MIN as a fallback).

That is the paper's rule (``--correction paper``).  padlc's default
(``clearance``, :func:`check_turns`) starts from a clearance-aware search
(entering a cell costs more where only the rotation or only the MIN pose fits,
:func:`cost_map`), whose paths keep away from walls wherever there is room, and
asks for the rotation pose only where the straightened path turns: a straight
passage that holds MIN but not the rotation pose (a doorway, an alley) is
walked straight through, facing along it.  A turn where the rotation pose does
not fit is first straightened away (if the line that skips it keeps the MIN
clearance), else moved up the clearance gradient (at most ``shift_steps``
cells) to where it fits; only when neither works is the path cut there, and
:class:`Cut` says where and how wide the way is.

**Open points decided**: the paper tests step 4 before step 5; read literally,
every A* path, which hugs obstacles, would end at the first cell near one, so
padlc shifts first and uses the terminal cell only when shifting fails.  The
local searches run in a window around each gap, and loops that shifting can
create are cut out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from ..arrays import CellCosts, Cells, CellValues, Floats, Ints, Mask, Points2
from ..scene.grid import Grid
from .search import Searcher

_N4 = ((0, 1), (1, 0), (0, -1), (-1, 0))


@dataclass(frozen=True, slots=True)
class Poses:
    max: float
    rot: float
    min: float


@dataclass(frozen=True, slots=True, eq=False)
class Corrected:
    cells: Cells                 # (n, 2) int64, 4-connected, start first
    jump: tuple[tuple[int, int], ...]
    target: tuple[tuple[int, int], ...]
    terminal: tuple[int, int] | None   # set when the path stops short of the goal
    reached: bool


def _climb(clear: CellValues, cell: tuple[int, int], ok: Mask,
           steps: int) -> tuple[int, int]:
    h, w = clear.shape
    r, c = cell
    for _ in range(steps):
        if ok[r, c]:
            break
        best, bv = None, clear[r, c]
        for dr, dc in _N4:
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w and clear[rr, cc] > bv:
                best, bv = (rr, cc), clear[rr, cc]
        if best is None:
            break
        r, c = best
    return (r, c)


def _local(searcher: Searcher | None, mask: Mask, a: tuple[int, int],
           b: tuple[int, int], pad: int) -> Cells | None:
    h, w = mask.shape
    r0, r1 = max(min(a[0], b[0]) - pad, 0), min(max(a[0], b[0]) + pad + 1, h)
    c0, c1 = max(min(a[1], b[1]) - pad, 0), min(max(a[1], b[1]) + pad + 1, w)
    sub = mask[r0:r1, c0:c1]
    s = Searcher(sub.shape) if searcher is None or searcher.shape != sub.shape else searcher
    p = s.search(sub, (a[0] - r0, a[1] - c0), (b[0] - r0, b[1] - c0), 4)
    if p is None:
        return None
    out: Cells = p + np.array([r0, c0])
    return out


def _without_loops(cells: list[tuple[int, int]]) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    where: dict[tuple[int, int], int] = {}
    for c in cells:
        if c in where:          # back at an earlier cell: drop the loop
            k = where[c]
            for d in out[k + 1:]:
                del where[d]
            del out[k + 1:]
            continue
        where[c] = len(out)
        out.append(c)
    return out


def correct(path: Cells, grid: Grid, poses: Poses, shift_steps: int) -> Corrected:
    """Algorithm 3 on one candidate ``path (n, 2)`` (from A* over MIN cells)."""
    clear = grid.clearance
    fit_max, fit_rot, fit_min = grid.fits(poses.max), grid.fits(poses.rot), grid.fits(poses.min)
    cells = [(int(p[0]), int(p[1])) for p in path]
    start, goal = cells[0], cells[-1]
    kept: list[tuple[int, int]] = [start]
    jump: list[tuple[int, int]] = []
    target: list[tuple[int, int]] = []
    terminal = None
    for i in range(1, len(cells)):
        p = cells[i]
        nxt = cells[i + 1] if i + 1 < len(cells) else p
        if p == goal or fit_max[p]:
            kept.append(p)
            continue
        q = p if fit_rot[p] else _climb(clear, p, fit_rot, shift_steps)
        if fit_rot[q]:
            kept.append(q)
            jump.append(q)
            target.append(nxt)
            continue
        terminal = p if fit_min[p] else kept[-1]
        if terminal != kept[-1]:
            kept.append(terminal)
        break
    # Step 6: close the gaps left by shifting with local searches.
    joined: list[tuple[int, int]] = [kept[0]]
    for b in kept[1:]:
        a = joined[-1]
        if a == b:
            continue
        if abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1:
            joined.append(b)
            continue
        pad = max(int(poses.max / grid.cell), 4)
        seg = None
        for mask in (fit_rot, fit_min):
            m = mask.copy()
            m[a] = m[b] = True
            seg = _local(None, m, a, b, pad)
            if seg is not None:
                break
        if seg is None:                 # cannot reconnect: stop at a
            terminal = a
            break
        joined.extend((int(c[0]), int(c[1])) for c in seg[1:])
    joined = _without_loops(joined)
    reached = joined[-1] == goal and terminal is None
    jset = set(joined)
    return Corrected(np.array(joined, np.int64),
                     tuple(j for j in jump if j in jset), tuple(target),
                     None if reached else (terminal or joined[-1]), reached)


def cost_map(grid: Grid, poses: Poses, cost_rot: int, cost_min: int) -> CellCosts:
    """``(H, W) uint8``: what entering each cell costs the clearance-aware search: 1
    where the MAX pose fits, ``1 + cost_rot`` where only the rotation pose does,
    ``1 + cost_min`` where only MIN does, 0 (impassable) elsewhere.  A path thus
    takes a detour of up to ``cost_min`` times the length of a tight stretch to
    avoid it: down the middle of a street, through a doorway only when the way
    around is that much longer."""
    out = np.zeros(grid.shape, np.uint8)
    out[grid.fits(poses.min)] = 1 + min(cost_min, 253)
    out[grid.fits(poses.rot)] = 1 + min(cost_rot, 253)
    out[grid.fits(poses.max)] = 1
    return out


@dataclass(frozen=True, slots=True)
class Cut:
    """Where a path had to stop: a turn at ``point`` (world x, z) where the way is
    ``width`` wide (twice the clearance of its cell) and turning needs ``need``."""

    point: tuple[float, float]
    cell: tuple[int, int]
    width: float
    need: float


def check_turns(poly: Points2, grid: Grid, poses: Poses, shift_steps: int
                ) -> tuple[Points2, int, Cut | None]:
    """The straightened ``poly (k, 2)`` with every interior vertex (a turn) where
    the rotation pose fits: a turn where it does not is dropped if the line
    skipping it keeps the MIN clearance, else moved (up the clearance gradient,
    at most ``shift_steps`` cells) to where it fits if both its segments keep the
    MIN clearance; else the path ends at that turn (the MIN pose still fits
    there) and the :class:`Cut` is returned.  Also returns how many turns were
    dropped or moved."""
    if len(poly) <= 2:
        return poly, 0, None
    clear = grid.clearance
    h, w = grid.shape
    need_rot = poses.rot / 2 + grid.cell / 2
    need_min = poses.min / 2 + grid.cell / 2
    fit_rot = None                      # the whole grid's mask, made at the first turn to move
    out = [poly[0]]
    fixed = 0
    for k in range(1, len(poly) - 1):
        v, nxt, prev = poly[k], poly[k + 1], out[-1]
        r, c = grid.to_cell(float(v[0]), float(v[1]))
        r, c = min(max(r, 0), h - 1), min(max(c, 0), w - 1)
        if clear[r, c] >= need_rot:
            out.append(v)
            continue
        fixed += 1
        if segment_ok(grid, prev, nxt, need_min):
            continue                                    # no turn needed here at all
        if fit_rot is None:
            fit_rot = grid.fits(poses.rot)
        q = _climb(clear, (r, c), fit_rot, shift_steps)
        if fit_rot[q]:
            qw = np.array(grid.to_world(*q), np.float64)
            if segment_ok(grid, prev, qw, need_min) and segment_ok(grid, qw, nxt, need_min):
                out.append(qw)
                continue
        out.append(v)
        return (np.array(out, np.float64), fixed,
                Cut((float(v[0]), float(v[1])), (r, c), float(2 * clear[r, c]), poses.rot))
    out.append(poly[-1])
    return np.array(out, np.float64), fixed, None


def polyline_cells(grid: Grid, poly: Points2) -> Cells:
    """``(n, 2) int64``: the cells the polyline passes through, in order."""
    if len(poly) == 1:
        return np.array([grid.to_cell(float(poly[0, 0]), float(poly[0, 1]))], np.int64)
    cells: Cells = _polyline_cells_kernel(float(grid.x0), float(grid.z0), float(grid.cell),
                                          np.ascontiguousarray(poly, np.float64))
    return cells


def line_clearance(grid: Grid, poly: Points2) -> float:
    """Smallest clearance of the cells the polyline ``(k >= 2, 2)`` passes through
    (those off the grid count as the nearest edge cell)."""
    return float(_line_clearance_kernel(grid.clearance, float(grid.x0), float(grid.z0),
                                        float(grid.cell), np.ascontiguousarray(poly, np.float64)))


def segment_cells(grid: Grid, a: Floats, b: Floats, corners: bool = False
                  ) -> tuple[Ints, Ints]:
    """(rows, cols) of every cell the straight segment a -> b passes through, in
    order.

    Exact: the segment is cut where it crosses a grid line, and each piece's
    midpoint names its cell (sampling at a fixed step can skip a cell whose
    corner the segment just clips).  ``corners``: the cells it only touches
    instead (:func:`corner_cells`).  The cells passed are walked in numba
    (:func:`_segment_cells_kernel`, the same arithmetic as :func:`_passed`, tested).
    """
    if corners:
        pa, d, cross = _crossings(grid, a, b)
        return corner_cells(pa, d, cross)
    rows, cols = _segment_cells_kernel(float(grid.x0), float(grid.z0), float(grid.cell),
                                       float(a[0]), float(a[1]), float(b[0]), float(b[1]))
    return rows, cols


@numba.njit(cache=True, nogil=True)
def _grid_lines(p: float, q: float) -> Floats:  # pragma: no cover
    """The parameters t in (0, 1) at which p + t (q - p) crosses an integer, as
    ``np.sort((np.arange(floor(lo) + 1, ceil(hi)) - p) / (q - p))`` (empty when the
    run is flat)."""
    d = q - p
    if not abs(d) > 1e-12:
        return np.empty(0)
    lo, hi = min(p, q), max(p, q)
    first = math.floor(lo) + 1.0
    count = max(int(math.ceil(math.ceil(hi) - first)), 0)
    t = np.empty(count)
    for k in range(count):
        t[k] = ((first + k) - p) / d
    t.sort()
    return t


@numba.njit(cache=True, nogil=True)
def _segment_cells_kernel(x0: float, z0: float, cell: float, ax: float, az: float,
                          bx: float, bz: float) -> tuple[Ints, Ints]:  # pragma: no cover
    """:func:`_crossings` and :func:`_passed` in one compiled pass, operation for
    operation (the same cells to the last bit)."""
    pax, paz = (ax - x0) / cell, (az - z0) / cell
    pbx, pbz = (bx - x0) / cell, (bz - z0) / cell
    dx, dz = pbx - pax, pbz - paz
    tx = _grid_lines(pax, pbx)
    tz = _grid_lines(paz, pbz)
    t = np.empty(len(tx) + len(tz) + 2)
    t[0], t[1] = 0.0, 1.0
    t[2:2 + len(tx)] = tx
    t[2 + len(tx):] = tz
    for k in range(len(t)):
        t[k] = min(max(t[k], 0.0), 1.0)
    t.sort()
    m = 1                                   # np.unique: drop repeats
    for k in range(1, len(t)):
        if t[k] != t[m - 1]:
            t[m] = t[k]
            m += 1
    n = m - 1 if m > 1 else 1
    rows = np.empty(n, np.int64)
    cols = np.empty(n, np.int64)
    for k in range(n):
        mid = (t[k] + t[k + 1]) / 2 if m > 1 else t[k]
        cols[k] = math.floor(pax + mid * dx)
        rows[k] = math.floor(paz + mid * dz)
    return rows, cols


@numba.njit(cache=True, nogil=True)
def _polyline_cells_kernel(x0: float, z0: float, cell: float,
                           poly: Points2) -> Cells:  # pragma: no cover
    total = 0
    parts = []
    for i in range(poly.shape[0] - 1):
        rows, cols = _segment_cells_kernel(x0, z0, cell, poly[i, 0], poly[i, 1],
                                           poly[i + 1, 0], poly[i + 1, 1])
        parts.append((rows, cols))
        total += len(rows)
    out = np.empty((total, 2), np.int64)
    n = 0
    for rows, cols in parts:
        for k in range(len(rows)):
            if n == 0 or rows[k] != out[n - 1, 0] or cols[k] != out[n - 1, 1]:
                out[n, 0] = rows[k]
                out[n, 1] = cols[k]
                n += 1
    return out[:n]


@numba.njit(cache=True, nogil=True)
def _line_clearance_kernel(clear: CellValues, x0: float, z0: float, cell: float,
                           poly: Points2) -> float:  # pragma: no cover
    h, w = clear.shape
    best = np.inf
    for i in range(poly.shape[0] - 1):
        rows, cols = _segment_cells_kernel(x0, z0, cell, poly[i, 0], poly[i, 1],
                                           poly[i + 1, 0], poly[i + 1, 1])
        for k in range(len(rows)):
            v = float(clear[min(max(rows[k], 0), h - 1), min(max(cols[k], 0), w - 1)])
            if v < best:
                best = v
    return best


def _passed(pa: Floats, d: Floats, cross: list[Floats]) -> tuple[Ints, Ints]:
    t = np.unique(np.clip(np.concatenate([np.array([0.0, 1.0]), *cross]), 0.0, 1.0))
    mid = (t[:-1] + t[1:]) / 2 if len(t) > 1 else t
    pts = pa[None, :] + mid[:, None] * d[None, :]
    return np.floor(pts[:, 1]).astype(np.int64), np.floor(pts[:, 0]).astype(np.int64)


def _crossings(grid: Grid, a: Floats, b: Floats) -> tuple[Floats, Floats, list[Floats]]:
    """The segment in cell units (start (2,), direction (2,)) and the parameters t
    at which it crosses the vertical and the horizontal grid lines."""
    pa = (np.asarray(a, np.float64) - (grid.x0, grid.z0)) / grid.cell
    pb = (np.asarray(b, np.float64) - (grid.x0, grid.z0)) / grid.cell
    d = pb - pa
    cross: list[Floats] = []
    for k in range(2):
        if abs(d[k]) > 1e-12:
            lo, hi = sorted((pa[k], pb[k]))
            lines = np.arange(np.floor(lo) + 1, np.ceil(hi))
            cross.append(np.sort((lines - pa[k]) / d[k]))
        else:
            cross.append(np.zeros(0))
    return pa, d, cross


def corner_cells(pa: Floats, d: Floats, cross: list[Floats]) -> tuple[Ints, Ints]:
    """(rows, cols) of the cells a segment only touches: where it goes exactly
    through a grid corner (a diagonal step between cell centres), the four cells
    around that corner (a wall on either side of the corner is in the way)."""
    cx_t, cz_t = cross
    if not len(cx_t) or not len(cz_t):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    k = np.searchsorted(cz_t, cx_t).clip(0, len(cz_t) - 1)
    both = (np.abs(cz_t[k] - cx_t) < 1e-9) | (np.abs(cz_t[(k - 1).clip(0)] - cx_t) < 1e-9)
    c = pa[None, :] + cx_t[both][:, None] * d[None, :]
    x, z = np.round(c[:, 0]).astype(np.int64), np.round(c[:, 1]).astype(np.int64)
    return (np.concatenate([z - 1, z - 1, z, z]), np.concatenate([x - 1, x, x - 1, x]))


def segment_ok(grid: Grid, a: Floats, b: Floats, need: float,
                corner_need: float | None = None) -> bool:
    """Whether the straight segment between world points a, b keeps ``need``
    clearance in every cell it passes through, and ``corner_need`` (default: half
    a cell, i.e. not a wall) in the cells it only touches at a corner: a body
    never squeezes diagonally between two walls that meet at a corner.  The same
    cells as :func:`segment_cells` (tested), walked in numba: straightening asks
    this tens of thousands of times per story."""
    return bool(_segment_ok_kernel(
        grid.clearance, float(grid.x0), float(grid.z0), float(grid.cell), float(a[0]),
        float(a[1]), float(b[0]), float(b[1]), float(need),
        grid.cell / 2 if corner_need is None else float(corner_need)))


@numba.njit(cache=True, nogil=True)
def _segment_ok_kernel(clear: CellValues, x0: float, z0: float, cell: float, ax: float,
                       az: float, bx: float, bz: float, need: float,
                       corner_need: float) -> bool:
    h, w = clear.shape
    px, pz = (ax - x0) / cell, (az - z0) / cell
    dx, dz = (bx - x0) / cell - px, (bz - z0) / cell - pz
    # the parameters t of the vertical (x) and horizontal (z) grid lines crossed
    tx = np.empty(0)
    tz = np.empty(0)
    if abs(dx) > 1e-12:
        lo, hi = min(px, px + dx), max(px, px + dx)
        first, last = math.floor(lo) + 1, math.ceil(hi) - 1
        tx = np.empty(max(last - first + 1, 0))
        for k in range(len(tx)):
            tx[k] = (first + k - px) / dx
        tx.sort()
    if abs(dz) > 1e-12:
        lo, hi = min(pz, pz + dz), max(pz, pz + dz)
        first, last = math.floor(lo) + 1, math.ceil(hi) - 1
        tz = np.empty(max(last - first + 1, 0))
        for k in range(len(tz)):
            tz[k] = (first + k - pz) / dz
        tz.sort()
    # merged with 0 and 1: the pieces between crossings, each in one cell
    ts = np.empty(len(tx) + len(tz) + 2)
    ts[0] = 0.0
    i = j = 0
    n = 1
    while i < len(tx) or j < len(tz):
        if j >= len(tz) or (i < len(tx) and tx[i] <= tz[j]):
            v = tx[i]
            i += 1
        else:
            v = tz[j]
            j += 1
        ts[n] = min(max(v, 0.0), 1.0)
        n += 1
    ts[n] = 1.0
    n += 1
    for k in range(n - 1):
        if ts[k + 1] - ts[k] <= 0.0 and n > 1:
            continue
        m = (ts[k] + ts[k + 1]) / 2
        c, r = math.floor(px + m * dx), math.floor(pz + m * dz)
        if r < 0 or c < 0 or r >= h or c >= w or clear[r, c] < need:
            return False
    # corners the segment goes exactly through: the four cells around each
    j = 0
    for i in range(len(tx)):
        while j < len(tz) and tz[j] < tx[i] - 1e-9:
            j += 1
        if j < len(tz) and abs(tz[j] - tx[i]) < 1e-9:
            cx, cz = round(px + tx[i] * dx), round(pz + tx[i] * dz)
            for r in (cz - 1, cz):
                for c in (cx - 1, cx):
                    if r < 0 or c < 0 or r >= h or c >= w or clear[r, c] < corner_need:
                        return False
    return True


def straighten(cells: Cells, grid: Grid, poses: Poses) -> Points2:
    """The cell path as a polyline ``(k, 2)`` of world (x, z) points: each run is
    extended as far as a straight line keeps the clearance the cells had
    (capped at the rotation pose), so turns are real turns, not grid steps."""
    pts = grid.cells_to_world(cells)
    if len(pts) <= 2:
        return pts
    clear = grid.clearance[cells[:, 0], cells[:, 1]].astype(np.float64)
    cap = poses.rot / 2 + grid.cell / 2
    out = _straighten_kernel(grid.clearance, float(grid.x0), float(grid.z0), float(grid.cell),
                             np.ascontiguousarray(pts), clear, float(cap), grid.cell / 2)
    poly = pts[out]
    return _drop_collinear(poly)


@numba.njit(cache=True, nogil=True)
def _straighten_kernel(clearance: CellValues, x0: float, z0: float, cell: float,
                       pts: Points2, clear: Floats, cap: float,
                       corner_need: float) -> Ints:  # pragma: no cover
    """The indices into ``pts`` that :func:`straighten` keeps: from each kept point,
    the farthest one a straight line reaches keeping the clearance the cells
    between had (capped at ``cap``; ``clear``: each point's cell's clearance),
    found by an exponential probe and then bisection."""
    n = pts.shape[0]
    out = np.empty(n, np.int64)
    out[0] = 0
    m = 1
    i = 0
    while i < n - 1:
        lo, step = i + 1, 1
        low = clear[i]                      # min(clear[i:j + 1]), grown with j
        upto = i
        while True:
            j = min(i + step, n - 1)
            for k in range(upto + 1, j + 1):
                low = min(low, clear[k])
            upto = j
            need = min(cap, low)
            if not _segment_ok_kernel(clearance, x0, z0, cell, pts[i, 0], pts[i, 1],
                                      pts[j, 0], pts[j, 1], need, corner_need):
                hi = j
                break
            lo = j
            if j == n - 1:
                hi = n
                break
            step *= 2
        while hi - lo > 1:
            mid = (lo + hi) // 2
            need = clear[i]
            for k in range(i + 1, mid + 1):
                need = min(need, clear[k])
            need = min(cap, need)
            if _segment_ok_kernel(clearance, x0, z0, cell, pts[i, 0], pts[i, 1],
                                  pts[mid, 0], pts[mid, 1], need, corner_need):
                lo = mid
            else:
                hi = mid
        out[m] = lo
        m += 1
        i = lo
    return out[:m]


def _drop_collinear(poly: Points2) -> Points2:
    if len(poly) <= 2:
        return poly
    keep = [0]
    for k in range(1, len(poly) - 1):
        a, b, c = poly[keep[-1]], poly[k], poly[k + 1]
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        if abs(cross) > 1e-9:
            keep.append(k)
    keep.append(len(poly) - 1)
    return poly[keep]
