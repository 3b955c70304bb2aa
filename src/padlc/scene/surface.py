"""Where a character can walk, from the triangles themselves: a height field of
walkable spans per cell, as Recast (the navigation-mesh builder behind Unity,
Unreal and Godot) builds one, on padlc's grid.

For each cell, from every triangle of the scene's meshes:

- a **span** is an upward-facing triangle (its normal, by its winding, within
  ``max_slope`` degrees of +Y) over the cell's centre, at the triangle's height
  there: a floor, the ground, a table top, a roof, a balcony;
- a span is **standable** when no geometry occupies the character's body above
  it: nothing from ``step`` above it (a kerb, a stair step is climbed) up to
  ``headroom`` (the tallest character's height).  Geometry is every triangle over
  the cell's centre (a table top above the floor, a low ceiling) and every steep
  triangle (walls, the sides of furniture) whose footprint on the ground touches
  the cell, with that triangle's whole height range (conservative for a sloping
  wall); a span with another surface less than a step above it is *covered*
  (the floor inside the foot of a ramp, under a rug): the one on top is stood on;
- the **level** of each cell is found by walking: from the story's own places
  (``seeds``: its absolute positions, the bases of the objects it names) to each
  neighbour's standable span within reach of the current one: a step, or what a
  walkable slope rises over a cell (``cell x tan(max_slope)``), whichever is more
  (a rise with faces steeper than ``max_slope`` is a wall, blocked above).  A cell the walk
  never reaches is blocked: walls, furniture, the inside of a hill, a table top,
  the far side of a ledge.

So a room's shell (floor, walls and ceiling in one mesh) is walkable inside and
its doors are openings; a lamp or a shelf above head height does not block, a
table does.

**Several levels.**  The grid has one level per cell, so where levels overlap
(a balcony over a floor, a bridge deck over a road) a cell gets the level the
walk reaches first, and the walk starts from the seeds *in turn*: the first
seed's walk goes everywhere it can before the second starts.  The planner
passes the story's absolute places in statement order (each start before its
target), then the bases of the objects it names, so the level under the first
statement's start point wins: a story that starts on the deck walks over the
road, one that starts on the road walks under the deck (where the deck's
underside leaves headroom).  Within one walk, overlapping levels split where the walk reaches
them first, and a level is kept apart from the one beside it: two free
neighbouring cells never differ by more than the reach (``_seams`` blocks the
later-reached cell of such a pair, a one-cell wall; without it the planner
would step off a deck's edge onto the road below).  A later statement that
starts on another level over the same cells starts on the first one's level
there.

**Stairs and ramps** are walked like any floor: a ramp where its faces are
within ``max_slope`` (it rises at most ``cell x tan(max_slope)`` a cell), stairs
where every riser is at most ``step`` (``step_ratio`` of the tallest
character's height, 0.09: about a third of the knee height; a riser is a steep
face, and one no higher than a step leaves the body above it free).  Higher
risers are walls.  Stairs or a ramp up to a balcony over a floor lead onto the
balcony only where the floor below is not reached first: from a start on the
floor, the balcony's cells over the floor are floor, and the stairs end at a
one-cell wall.

Written by hand in numba: trimesh's ray queries need rtree/embree and cast one
ray per cell and per level, and no library builds per-cell walkable spans from a
triangle soup; this scans each triangle's bounding window twice (count, fill).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from ..arrays import CellValues, Mask


@numba.njit(cache=True, nogil=True, inline="always")
def _window(a, b, c, origin, cell, n):  # pragma: no cover
    """The range of cell indices whose centres may lie within [min(a,b,c), max(a,b,c)]."""
    lo = max(int(math.floor((min(a, b, c) - origin) / cell - 0.5)) + 1, 0)
    hi = min(int(math.floor((max(a, b, c) - origin) / cell - 0.5)) + 1, n)
    return lo, hi


@numba.njit(cache=True, nogil=True)
def _scan(tris, x0, z0, cell, h, w, cos_slope, fill, hit_start, hit_y, hit_up, hit_owner,
          wall_start, wall_lo, wall_hi, wall_owner, owner, hit_count, wall_count
          ):  # pragma: no cover
    """Count (``fill`` False) or record (True) every triangle's hits over cell centres
    (height, upward or not) and every steep triangle's cells (its height range), for
    the triangles of one object (index ``owner``).

    Counts go to ``hit_count``/``wall_count`` (H*W,); records to the CSR arrays
    ``hit_*``/``wall_*`` from ``hit_start``/``wall_start`` (running cursors)."""
    for i in range(tris.shape[0]):
        xa, ya, za = tris[i, 0, 0], tris[i, 0, 1], tris[i, 0, 2]
        xb, yb, zb = tris[i, 1, 0], tris[i, 1, 1], tris[i, 1, 2]
        xc, yc, zc = tris[i, 2, 0], tris[i, 2, 1], tris[i, 2, 2]
        ux, uy, uz = xb - xa, yb - ya, zb - za
        vx, vy, vz = xc - xa, yc - ya, zc - za
        nx = uy * vz - uz * vy
        ny = uz * vx - ux * vz
        nz = ux * vy - uy * vx
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)
        if norm <= 0.0:
            continue
        up = ny >= cos_slope * norm
        steep = abs(ny) < cos_slope * norm
        det = (zb - zc) * (xa - xc) + (xc - xb) * (za - zc)
        if steep or abs(det) < 1e-18:
            # a wall: the cells its ground footprint (edges sampled at a quarter
            # cell) passes through, with the triangle's whole height range
            ylo, yhi = min(ya, yb, yc), max(ya, yb, yc)
            last = -1
            for e in range(3):
                pxa, pza = tris[i, e, 0], tris[i, e, 2]
                pxb, pzb = tris[i, (e + 1) % 3, 0], tris[i, (e + 1) % 3, 2]
                n = int(math.ceil(max(abs(pxb - pxa), abs(pzb - pza)) / (cell * 0.25))) + 1
                for k in range(n + 1):
                    t = k / n
                    c = int(math.floor((pxa + (pxb - pxa) * t - x0) / cell))
                    r = int(math.floor((pza + (pzb - pza) * t - z0) / cell))
                    if r < 0 or r >= h or c < 0 or c >= w:
                        continue
                    idx = r * w + c
                    if idx == last:
                        continue
                    last = idx
                    if fill:
                        j = wall_start[idx]
                        wall_lo[j] = ylo
                        wall_hi[j] = yhi
                        wall_owner[j] = owner
                        wall_start[idx] = j + 1
                    else:
                        wall_count[idx] += 1
            if steep or abs(det) < 1e-18:
                continue
        c0, c1 = _window(xa, xb, xc, x0, cell, w)
        r0, r1 = _window(za, zb, zc, z0, cell, h)
        for r in range(r0, r1):
            pz = z0 + (r + 0.5) * cell
            for c in range(c0, c1):
                px = x0 + (c + 0.5) * cell
                l1 = ((zb - zc) * (px - xc) + (xc - xb) * (pz - zc)) / det
                l2 = ((zc - za) * (px - xc) + (xa - xc) * (pz - zc)) / det
                l3 = 1.0 - l1 - l2
                if l1 < -1e-9 or l2 < -1e-9 or l3 < -1e-9:
                    continue
                idx = r * w + c
                if fill:
                    j = hit_start[idx]
                    hit_y[j] = l1 * ya + l2 * yb + l3 * yc
                    hit_up[j] = up
                    hit_owner[j] = owner
                    hit_start[idx] = j + 1
                else:
                    hit_count[idx] += 1


@numba.njit(cache=True, nogil=True)
def _standable(idx, y, step, headroom, hs, he, hit_y, ws, we, wall_lo, wall_hi):  # pragma: no cover
    """Whether a span at height ``y`` in cell ``idx`` has room for the body above it;
    returns (ok, index of the blocking hit or -1, of the blocking wall or -1)."""
    lo, hi = y + step, y + headroom
    for j in range(hs[idx], he[idx]):
        if lo < hit_y[j] < hi:
            return False, j, -1
    for j in range(ws[idx], we[idx]):
        if wall_hi[j] > lo and wall_lo[j] < hi:
            return False, -1, j
    return True, -1, -1


@numba.njit(cache=True, nogil=True)
def _best_span(idx, target, reach, step, headroom, hs, he, hit_y, hit_up, ws, we, wall_lo,
               wall_hi):  # pragma: no cover
    """The standable span of cell ``idx`` nearest ``target`` within ``reach`` (nan: none).

    A span with another surface less than a step above it is covered (the floor
    under the foot of a ramp, under a rug): the surface on top is the one stood on,
    so a walk from the floor meets the ramp's own rising span, not the floor
    inside it, and climbs."""
    best = np.nan
    gap = reach + 1e-9
    for j in range(hs[idx], he[idx]):
        if not hit_up[j]:
            continue
        y = hit_y[j]
        eps = 1e-5 * max(1.0, abs(y))
        covered = False
        for m in range(hs[idx], he[idx]):
            if y + eps < hit_y[m] <= y + step:
                covered = True
                break
        if covered:
            continue
        d = abs(y - target)
        if d <= gap:
            ok, _, _ = _standable(idx, hit_y[j], step, headroom, hs, he, hit_y, ws, we,
                                  wall_lo, wall_hi)
            if ok:
                best = hit_y[j]
                gap = d
    return best


@numba.njit(cache=True, nogil=True)
def _seed_span(idx, y, step, headroom, hs, he, hit_y, hit_up, ws, we, wall_lo, wall_hi
               ):  # pragma: no cover
    """The span a seed at height ``y`` in cell ``idx`` stands on (nan: none): the
    standable span within a step of its height; a seed below every surface of its
    cell ((x, 0, z) written over a hill) takes the nearest one, but not one above a
    floor that is there and taken (a seat over the floor)."""
    best = _best_span(idx, y, step, step, headroom, hs, he, hit_y, hit_up, ws, we, wall_lo,
                      wall_hi)
    if np.isnan(best):
        for j in range(hs[idx], he[idx]):
            if hit_up[j] and abs(hit_y[j] - y) <= step:
                return best
        best = _best_span(idx, y, np.inf, step, headroom, hs, he, hit_y, hit_up, ws, we,
                          wall_lo, wall_hi)
    return best


@numba.njit(cache=True, nogil=True)
def _flood(h, w, seeds, seed_y, step, climb, headroom, hs, he, hit_y, hit_up, ws, we, wall_lo,
           wall_hi, level, rank):  # pragma: no cover
    """Walk from each seed cell in turn, to the end, before the next one starts, to
    every neighbour span within ``climb`` of the current one; ``level`` (H*W,) gets
    each reached cell's span height (nan: not reached) and ``rank`` (H*W,) the order
    in which the cells were reached (-1: not reached)."""
    queue = np.empty(h * w, np.int64)
    head = 0
    tail = 0
    for k in range(seeds.shape[0]):
        idx = seeds[k]
        if not np.isnan(level[idx]):
            continue
        y = _seed_span(idx, seed_y[k], step, headroom, hs, he, hit_y, hit_up, ws, we,
                       wall_lo, wall_hi)
        if np.isnan(y):
            continue
        level[idx] = y
        rank[idx] = tail
        queue[tail] = idx
        tail += 1
        while head < tail:
            idx = queue[head]
            head += 1
            r = idx // w
            c = idx - r * w
            y = level[idx]
            for d in range(4):
                rr = r + (0, 1, 0, -1)[d]
                cc = c + (1, 0, -1, 0)[d]
                if rr < 0 or rr >= h or cc < 0 or cc >= w:
                    continue
                nb = rr * w + cc
                if not np.isnan(level[nb]):
                    continue
                yn = _best_span(nb, y, climb, step, headroom, hs, he, hit_y, hit_up, ws, we,
                                wall_lo, wall_hi)
                if not np.isnan(yn):
                    level[nb] = yn
                    rank[nb] = tail
                    queue[tail] = nb
                    tail += 1


def _seams(level: np.ndarray, rank: np.ndarray, climb: float) -> Mask:
    """``(H, W) bool``: the cells to block so that no two free 4-neighbours differ by
    more than ``climb`` in level: of each such pair (a deck cell beside a ground
    cell the walk reached another way, the top and foot of a cliff), the one
    reached later.  The planner moves between any free neighbours, so without
    this it would step off a bridge deck onto the road below."""
    out = np.zeros(level.shape, bool)
    for axis in (0, 1):
        a = [slice(None), slice(None)]
        b = [slice(None), slice(None)]
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        ta, tb = tuple(a), tuple(b)
        with np.errstate(invalid="ignore"):
            jump = np.abs(level[tb] - level[ta]) > climb + 1e-9      # nan: False
        later = rank[tb] > rank[ta]
        out[tb] |= jump & later
        out[ta] |= jump & ~later
    return out


def _lay_plane(y: float, x0: float, z0: float, cell: float, shape: tuple[int, int],
               cos_slope: float, hs: np.ndarray, hit_y: np.ndarray, hit_up: np.ndarray,
               hit_owner: np.ndarray, hit_count: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The hits (``hs (H*W + 1,)`` and the CSR arrays) with a plane at height ``y``
    under the grid (two triangles a cell beyond it, owner -1) after each cell's
    own hits, as if scanned last; ``hit_count (H*W,)`` is raised in place."""
    h, w = shape
    n = h * w
    X0, Z0, X1, Z1 = x0 - cell, z0 - cell, x0 + (w + 1) * cell, z0 + (h + 1) * cell
    tris = np.array([[[X0, y, Z0], [X0, y, Z1], [X1, y, Z1]],
                     [[X0, y, Z0], [X1, y, Z1], [X1, y, Z0]]], np.float64)
    e64, ef, eb, e16 = (np.zeros(0, np.int64), np.zeros(0, np.float64), np.zeros(0, np.bool_),
                        np.zeros(0, np.int32))
    count, no_walls = np.zeros(n, np.int64), np.zeros(n, np.int64)
    _scan(tris, x0, z0, cell, h, w, cos_slope, False, e64, ef, eb, e16, e64, ef, ef, e16, -1,
          count, no_walls)
    out = np.zeros(n + 1, np.int64)
    np.cumsum(hit_count + count, out=out[1:])
    of = np.repeat(np.arange(n), hit_count)                  # each old hit's cell
    dest = np.arange(len(hit_y)) + (out[:-1] - hs[:-1])[of]
    y2, up2 = np.empty(out[-1], np.float64), np.empty(out[-1], np.bool_)
    owner2 = np.empty(out[-1], np.int32)
    y2[dest], up2[dest], owner2[dest] = hit_y, hit_up, hit_owner
    _scan(tris, x0, z0, cell, h, w, cos_slope, True, out[:-1] + hit_count, y2, up2, owner2,
          e64, ef, ef, e16, -1, count, no_walls)
    hit_count += count
    return out, y2, up2, owner2


def walkable(parts: Sequence[tuple[np.ndarray, int]], x0: float, z0: float, cell: float,
             shape: tuple[int, int], max_slope: float, step: float, headroom: float,
             seeds: Sequence[tuple[float, float, float]], plane: float | None = None,
             own_seeds: int = 0) -> tuple[Mask, CellValues, np.ndarray]:
    """The walkable-surface model of the triangles on the grid.

    ``parts``: each object's ``triangles (n, 3, 3) float64`` (world, +Y up) with
    its index (-1: none), scanned one by one (concatenating them into one array
    cost more than the scan: a fresh 72 MB for 1M triangles); ``seeds``: world points
    ``(x, y, z)`` the walk starts from (each takes its cell's standable span
    nearest its height).  Returns ``blocked (H, W) bool``, ``ground (H, W)
    float64`` (each walkable cell's level; 0 where blocked) and ``owner (H, W)
    int32`` (the object whose geometry is nearest above a blocked cell's floor,
    -1 none known, -2 no walkable surface at all).

    ``plane``: the height of a ground plane under the whole grid (owner -1), for
    objects that stand on nothing of their own (houses as boxes); None: none.  It is
    laid unless the first ``own_seeds`` seeds (the story's own positions; 0: it is
    always laid) all stand on the triangles' own spans: a scene that brings its
    floors (a game level, a room's shell) has nothing around them to walk on (with
    the plane, a path on the shared navigation level left it through a gap and
    walked round it in the void).
    """
    h, w = shape
    n = h * w
    parts = [(np.ascontiguousarray(t, np.float64).reshape(-1, 3, 3), int(o)) for t, o in parts]
    cos_slope = math.cos(math.radians(max_slope))
    hit_count = np.zeros(n, np.int64)
    wall_count = np.zeros(n, np.int64)
    e64, ef, eb, e16 = (np.zeros(0, np.int64), np.zeros(0, np.float64), np.zeros(0, np.bool_),
                        np.zeros(0, np.int32))
    for tris, index in parts:
        _scan(tris, x0, z0, cell, h, w, cos_slope, False, e64, ef, eb, e16, e64, ef, ef, e16,
              index, hit_count, wall_count)
    hs = np.zeros(n + 1, np.int64)
    np.cumsum(hit_count, out=hs[1:])
    ws = np.zeros(n + 1, np.int64)
    np.cumsum(wall_count, out=ws[1:])
    hit_y = np.empty(hs[-1], np.float64)
    hit_up = np.empty(hs[-1], np.bool_)
    hit_owner = np.empty(hs[-1], np.int32)
    wall_lo = np.empty(ws[-1], np.float64)
    wall_hi = np.empty(ws[-1], np.float64)
    wall_owner = np.empty(ws[-1], np.int32)
    hcur, wcur = hs[:-1].copy(), ws[:-1].copy()
    for tris, index in parts:
        _scan(tris, x0, z0, cell, h, w, cos_slope, True, hcur, hit_y, hit_up, hit_owner, wcur,
              wall_lo, wall_hi, wall_owner, index, hit_count, wall_count)
    he, we = hs[1:], ws[1:]
    seed_cells, seed_y = [], []
    own = 0                                 # the story's own positions standing on the scene
    for k, (sx, sy, sz) in enumerate(seeds):
        c, r = int(math.floor((sx - x0) / cell)), int(math.floor((sz - z0) / cell))
        if 0 <= r < h and 0 <= c < w:
            seed_cells.append(r * w + c)
            seed_y.append(sy)
            if k < own_seeds and not np.isnan(_seed_span(
                    r * w + c, float(sy), float(step), float(headroom), hs, he, hit_y, hit_up,
                    ws, we, wall_lo, wall_hi)):
                own += 1
    if plane is not None and (own_seeds <= 0 or own < own_seeds):
        hs, hit_y, hit_up, hit_owner = _lay_plane(
            plane, x0, z0, cell, shape, cos_slope, hs, hit_y, hit_up, hit_owner, hit_count)
        he = hs[1:]
    level = np.full(n, np.nan)
    rank = np.full(n, -1, np.int64)
    # A walkable slope rises up to cell x tan(max_slope) from one cell centre to the
    # next; a rise that is a wall (a kerb higher than a step) is blocked by its
    # steep faces already, so neighbours connect within the larger of the two.
    climb = max(float(step), cell * math.tan(math.radians(min(max_slope, 89.0))))
    _flood(h, w, np.array(seed_cells, np.int64), np.array(seed_y, np.float64), float(step),
           climb, float(headroom), hs, he, hit_y, hit_up, ws, we, wall_lo, wall_hi, level,
           rank)
    seam = _seams(level.reshape(shape), rank.reshape(shape), climb).ravel()
    level[seam] = np.nan
    reached = ~np.isnan(level)
    blocked = ~reached.reshape(shape)
    ground = np.where(reached, level, 0.0).reshape(shape)
    owner = np.full(n, -1, np.int32)
    owner[hit_count + wall_count == 0] = -2
    # name a blocked cell's blocker: the wall there, else the highest hit
    has_wall = wall_count > 0
    last_wall = np.maximum(we - 1, 0)
    owner[has_wall & ~reached] = wall_owner[last_wall[has_wall & ~reached]] if len(wall_owner) \
        else -1
    only_hits = ~has_wall & (hit_count > 0) & ~reached
    if len(hit_owner):
        owner[only_hits] = hit_owner[np.maximum(he - 1, 0)[only_hits]]
    owner[reached] = -1
    return blocked, ground, owner.reshape(shape)
