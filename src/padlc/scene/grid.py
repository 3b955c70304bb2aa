"""The grid scene (Algorithm 1): obstacles and terrain rasterised onto ground cells.

Glossary:

- cell ``(row, col)``: row along +Z, col along +X; cell (r, c) covers
  x in [x0 + c*cell, x0 + (c+1)*cell), z in [z0 + r*cell, z0 + (r+1)*cell).
- ``blocked: (H, W) bool``: True where no character may stand (an obstacle, or
  off the terrain when the scene has terrain).
- ``owner: (H, W) int32``: index of the obstacle that blocks the cell, -1 none
  (-2: off the terrain).
- ``ground: (H, W) float64``: ground height y at the cell centre.
- ``clearance: (H, W) float32``: distance, in world units, from the cell centre
  to the centre of the nearest blocked cell (the grid's outside counts as
  blocked).  A pose of size P fits in a cell when clearance >= P/2 + cell/2:
  the obstacle's edge is at least half a cell nearer than its cell centre.

Rectangles (rotated boxes as polygons) block the cells whose interior they
overlap (the paper's "integer parts of the corner coordinates", without the
cells that only touch an edge); circles block the cells whose four corners lie
inside the circle, as the paper says.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..arrays import Cells, CellValues, Floats, Mask, Points2
from ..config import DEFAULT, Config
from ..errors import PlanError
from .model import Circle, Rect, Scene

#: The cell size, in scene units, without a finer one asked for (Hao & Lin's 1x1).
DEFAULT_CELL = 1.0


@dataclass(frozen=True, slots=True, eq=False)
class Grid:
    x0: float
    z0: float
    cell: float
    blocked: Mask                   # (H, W) bool
    owner: npt.NDArray[np.int32]    # (H, W) int32
    ground: CellValues              # (H, W) float64
    clearance: CellValues           # (H, W) float32

    def __post_init__(self) -> None:
        for a in (self.blocked, self.owner, self.ground, self.clearance):
            a.flags.writeable = False

    @property
    def shape(self) -> tuple[int, int]:
        h, w = self.blocked.shape
        return (int(h), int(w))

    def to_cell(self, x: float, z: float) -> tuple[int, int]:
        """The cell containing world point (x, z) (may lie outside the grid)."""
        return (math.floor((z - self.z0) / self.cell), math.floor((x - self.x0) / self.cell))

    def to_world(self, row: int, col: int) -> tuple[float, float]:
        """World (x, z) of a cell's centre."""
        return (self.x0 + (col + 0.5) * self.cell, self.z0 + (row + 0.5) * self.cell)

    def cells_to_world(self, cells: Cells) -> Points2:
        """``(n, 2) int`` cells -> ``(n, 2) float64`` world (x, z) centres."""
        cells = np.asarray(cells)
        return np.column_stack([self.x0 + (cells[:, 1] + 0.5) * self.cell,
                                self.z0 + (cells[:, 0] + 0.5) * self.cell])

    def ground_at(self, x: float, z: float) -> float:
        """The ground's height at world point (x, z): bilinear between the four
        nearest cell centres that are free (a blocked cell's ground is no floor), the
        cell's own where none is, 0 outside the grid.  Taken cell by cell, a smooth
        slope read as stairs (flat across a cell, a step at its edge) and a diagonal
        across it as a zigzag: on the shared truck town's 0.2 m cells the hips of a
        run following such heights accelerated up and down by 10.7 heights/s² in the
        99th percentile, 7.4 on this."""
        h, w = self.shape
        row, col = self.to_cell(x, z)
        if not self.inside(row, col):
            return 0.0
        fx = (x - self.x0) / self.cell - 0.5
        fz = (z - self.z0) / self.cell - 0.5
        c0, r0 = math.floor(fx), math.floor(fz)
        tx, tz = fx - c0, fz - r0
        total = weight = 0.0
        for r, wr in ((r0, 1.0 - tz), (r0 + 1, tz)):
            for c, wc in ((c0, 1.0 - tx), (c0 + 1, tx)):
                if 0 <= r < h and 0 <= c < w and not self.blocked[r, c] and wr * wc > 0.0:
                    total += wr * wc * float(self.ground[r, c])
                    weight += wr * wc
        if weight <= 1e-12:
            return float(self.ground[row, col])
        return total / weight

    def ground_under(self, x: Floats, z: Floats) -> Floats:
        """:meth:`ground_at` of many points at once: ``x, z (N,)`` -> ``(N,)``, the same
        numbers (the same sums in the same order)."""
        total, weight, inside, own = self._bilinear(x, z)
        out: Floats = np.where(inside, np.where(weight > 1e-12, total / np.where(
            weight > 1e-12, weight, 1.0), own), 0.0)
        return out

    def floor_under(self, x: Floats, z: Floats) -> Floats:
        """:meth:`ground_under`, but nan where no floor is known: no free cell centre
        among the four nearest (a blocked cell's ground is no floor: 0 in the surface
        model; more than half a cell off the grid, none is there) (the feet,
        :class:`padlc.motion.floor.Terrain`)."""
        total, weight, _, _ = self._bilinear(x, z)
        out: Floats = np.where(weight > 1e-12, total / np.where(weight > 1e-12, weight, 1.0),
                               np.nan)
        return out

    def _bilinear(self, x: Floats, z: Floats) -> tuple[Floats, Floats, Mask, Floats]:
        """The weighted sum and the weights of the free cell centres about each point
        ``x, z (N,)``, whether it is on the grid, and its own cell's ground."""
        x, z = np.asarray(x, np.float64), np.asarray(z, np.float64)
        h, w = self.shape
        fx = (x - self.x0) / self.cell - 0.5
        fz = (z - self.z0) / self.cell - 0.5
        c0, r0 = np.floor(fx).astype(np.int64), np.floor(fz).astype(np.int64)
        tx, tz = fx - c0, fz - r0
        total, weight = np.zeros(x.shape), np.zeros(x.shape)
        for dr, wr in ((0, 1.0 - tz), (1, tz)):
            for dc, wc in ((0, 1.0 - tx), (1, tx)):
                r, c = r0 + dr, c0 + dc
                ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
                rr, cc = np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)
                ww = np.where(ok & ~self.blocked[rr, cc], wr * wc, 0.0)
                total += ww * self.ground[rr, cc].astype(np.float64)
                weight += ww
        row = np.floor((z - self.z0) / self.cell).astype(np.int64)
        col = np.floor((x - self.x0) / self.cell).astype(np.int64)
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        own = self.ground[np.clip(row, 0, h - 1), np.clip(col, 0, w - 1)].astype(np.float64)
        return total, weight, inside, own

    def inside(self, row: int, col: int) -> bool:
        h, w = self.shape
        return 0 <= row < h and 0 <= col < w

    def fits(self, pose: float) -> Mask:
        """``(H, W) bool``: cells where a pose of size ``pose`` fits."""
        return self.clearance >= pose / 2 + self.cell / 2


def _cell_centres(x0: float, z0: float, cell: float, r0: int, r1: int, c0: int, c1: int
                  ) -> tuple[Floats, Floats]:
    cols = x0 + (np.arange(c0, c1) + 0.5) * cell
    rows = z0 + (np.arange(r0, r1) + 0.5) * cell
    return np.meshgrid(cols, rows)


def _window(bounds: tuple[float, float, float, float], x0: float, z0: float, cell: float,
            shape: tuple[int, int]) -> tuple[int, int, int, int]:
    bx0, bz0, bx1, bz1 = bounds
    h, w = shape
    c0 = max(math.floor((bx0 - x0) / cell), 0)
    c1 = min(math.floor((bx1 - x0) / cell) + 1, w)
    r0 = max(math.floor((bz0 - z0) / cell), 0)
    r1 = min(math.floor((bz1 - z0) / cell) + 1, h)
    return r0, r1, c0, c1


def _rasterise_rect(fp: Rect, x0: float, z0: float, cell: float,
                    shape: tuple[int, int]) -> tuple[tuple[int, int, int, int], Mask]:
    import shapely

    corners = fp.corners()
    poly = shapely.Polygon(corners)
    win = _window((corners[:, 0].min(), corners[:, 1].min(), corners[:, 0].max(),
                   corners[:, 1].max()), x0, z0, cell, shape)
    r0, r1, c0, c1 = win
    if r1 <= r0 or c1 <= c0:
        return win, np.zeros((0, 0), bool)
    cx, cz = _cell_centres(x0, z0, cell, r0, r1, c0, c1)
    if abs(math.remainder(fp.yaw, math.pi / 2)) < 1e-6:   # float32 sources land near 90°
        # axis-aligned: the overlap test is exact on the corner coordinates
        hx, hz = (fp.half if abs(math.remainder(fp.yaw, math.pi)) < 1e-6
                  else fp.half[::-1])
        ox = np.minimum(cx + cell / 2, fp.center[0] + hx) - np.maximum(cx - cell / 2,
                                                                        fp.center[0] - hx)
        oz = np.minimum(cz + cell / 2, fp.center[1] + hz) - np.maximum(cz - cell / 2,
                                                                        fp.center[1] - hz)
        return win, (ox > 1e-9) & (oz > 1e-9)
    boxes = shapely.box(cx - cell / 2, cz - cell / 2, cx + cell / 2, cz + cell / 2)
    shapely.prepare(poly)
    mask = shapely.intersects(poly, boxes) & ~shapely.touches(poly, boxes)
    return win, mask


def _rasterise_circle(fp: Circle, x0: float, z0: float, cell: float,
                      shape: tuple[int, int]) -> tuple[tuple[int, int, int, int], Mask]:
    (x, z), r = fp.center, fp.radius
    win = _window((x - r, z - r, x + r, z + r), x0, z0, cell, shape)
    r0, r1, c0, c1 = win
    if r1 <= r0 or c1 <= c0:
        return win, np.zeros((0, 0), bool)
    cx, cz = _cell_centres(x0, z0, cell, r0, r1, c0, c1)
    inside = np.ones(cx.shape, bool)
    r2 = r * r + 1e-9
    for dx in (-cell / 2, cell / 2):
        for dz in (-cell / 2, cell / 2):
            inside &= (cx + dx - x) ** 2 + (cz + dz - z) ** 2 <= r2
    return win, inside


def _terrain_heights(tris: Floats, x0: float, z0: float, cell: float,
                     ground: CellValues, covered: Mask) -> None:
    """Raise ``ground`` to the upward-facing triangles' height at each cell centre.

    Written by hand: trimesh's ray queries need rtree/embree and cast one ray per
    cell; this scans each triangle's bounding window once, vectorised.
    """
    shape = ground.shape
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    ny = (b[:, 2] - a[:, 2]) * (c[:, 0] - a[:, 0]) - (b[:, 0] - a[:, 0]) * (c[:, 2] - a[:, 2])
    for i in np.nonzero(np.abs(ny) > 1e-12)[0]:
        t = tris[i]
        win = _window((t[:, 0].min(), t[:, 2].min(), t[:, 0].max(), t[:, 2].max()),
                      x0, z0, cell, shape)
        r0, r1, c0, c1 = win
        if r1 <= r0 or c1 <= c0:
            continue
        px, pz = _cell_centres(x0, z0, cell, r0, r1, c0, c1)
        (xa, ya, za), (xb, yb, zb), (xc, yc, zc) = t
        det = (zb - zc) * (xa - xc) + (xc - xb) * (za - zc)
        l1 = ((zb - zc) * (px - xc) + (xc - xb) * (pz - zc)) / det
        l2 = ((zc - za) * (px - xc) + (xa - xc) * (pz - zc)) / det
        l3 = 1 - l1 - l2
        eps = -1e-9
        inside = (l1 >= eps) & (l2 >= eps) & (l3 >= eps)
        if not inside.any():
            continue
        y = l1 * ya + l2 * yb + l3 * yc
        g = ground[r0:r1, c0:c1]
        cov = covered[r0:r1, c0:c1]
        upd = inside & (~cov | (y > g))
        g[upd] = y[upd]
        cov |= inside


def auto_margin(config: Config, height: float | None = None) -> float:
    """Free border of a scene without terrain: room for "very far" of the tallest
    character (``height``, default the config's tallest body) plus its MAX pose."""
    pc = config.plan
    if pc.margin is not None:
        return pc.margin
    h = height if height is not None else max(b.height for b in config.bodies)
    return pc.very_far * h + h


def _largest(scene: Scene) -> str:
    """Which object makes the scene so large, in words ("" for an empty scene)."""
    best, size = None, 0.0
    for o in scene.objects:
        b = Scene(scene.name, (o,)).bounds()
        s = max(b[2] - b[0], b[3] - b[1])
        if s > size:
            best, size = o, s
    if best is None:
        return ""
    b = Scene(scene.name, (best,)).bounds()
    return (f"; the largest object, '{best.name}' ({best.origin}), spans "
            f"{b[2] - b[0]:,.0f} x {b[3] - b[1]:,.0f} units")


def build_grid(scene: Scene, config: Config = DEFAULT,
               extra_points: Points2 | None = None, margin: float | None = None,
               seeds: Sequence[tuple[float, float, float]] = (),
               headroom: float | None = None,
               focus: tuple[float, float, float, float] | None = None,
               own_seeds: int = 0) -> Grid:
    """Rasterise ``scene`` (Algorithm 1).  ``extra_points (n, 2)`` (x, z) must lie
    in the grid too (absolute positions of the story).

    Mesh objects (those with triangles) go through the walkable-surface model
    (:mod:`padlc.scene.surface`) when ``config.scene.footprints`` is "surface":
    ``seeds`` are the story's places ``(x, y, z)`` the walk starts from and
    ``headroom`` the tallest character's height.  Objects without triangles (a
    TOML box or cylinder) block their footprints, as in the paper.  Without
    terrain, a plane is laid at the meshes' foot (``config.scene.ground_plane``):
    with "auto", unless the first ``own_seeds`` seeds (the story's own positions)
    all stand on the meshes' own floors.

    ``focus`` (x_min, z_min, x_max, z_max): the part of the scene the story uses.
    A scene more than ``config.plan.focus_ratio`` times that region's area (a 2 km
    ground plane under a small town) gets a grid over the region only, padded by
    ``focus_pad`` times its larger side (and the ``margin``).

    A large grid is kept in padlc's cache (:mod:`padlc.scene.gridcache`), keyed by
    all of the above: the same story on the same scene builds it once."""
    from . import gridcache

    entry = gridcache.entry_path(scene, config, extra_points, margin, seeds, headroom, focus,
                                 own_seeds)
    hit = gridcache.load(entry) if entry is not None and entry.is_file() else None
    if hit is not None:
        x0, z0, cell, (blocked, owner, ground, clearance) = hit
        return Grid(x0, z0, cell, blocked, owner, ground, clearance)
    grid = _build_grid(scene, config, extra_points, margin, seeds, headroom, focus, own_seeds)
    if entry is not None:
        gridcache.store(entry, (grid.x0, grid.z0, grid.cell,
                                (grid.blocked, grid.owner, grid.ground, grid.clearance)))
    return grid


def _extent(scene: Scene, config: Config, extra_points: Points2 | None,
            margin: float | None, focus: tuple[float, float, float, float] | None
            ) -> tuple[float, float, float, float, float]:
    """The region :func:`build_grid` grids, ``(x_min, z_min, x_max, z_max)``, before its
    border, and the border (``margin``, 0 with terrain or a focus)."""
    pc = config.plan
    terrain = [o for o in scene.objects if o.kind == "terrain"]
    xs0, zs0, xs1, zs1 = scene.bounds()
    if extra_points is not None and len(extra_points) and not terrain:
        pts = np.asarray(extra_points, dtype=np.float64)
        if scene.objects:
            xs0, zs0 = min(xs0, pts[:, 0].min()), min(zs0, pts[:, 1].min())
            xs1, zs1 = max(xs1, pts[:, 0].max()), max(zs1, pts[:, 1].max())
        else:
            xs0, zs0, xs1, zs1 = pts[:, 0].min(), pts[:, 1].min(), pts[:, 0].max(), pts[:, 1].max()
    margin = 0.0 if terrain else (margin if margin is not None else auto_margin(config))
    if focus is not None and pc.focus_ratio > 0:
        f0, g0, f1, g1 = focus
        pad = pc.focus_pad * max(f1 - f0, g1 - g0) + (margin if margin else auto_margin(config))
        fx0, fz0, fx1, fz1 = f0 - pad, g0 - pad, f1 + pad, g1 + pad
        if (xs1 - xs0) * (zs1 - zs0) > pc.focus_ratio * (fx1 - fx0) * (fz1 - fz0):
            xs0, zs0 = max(xs0, fx0), max(zs0, fz0)
            xs1, zs1 = min(xs1, fx1), min(zs1, fz1)
            margin = 0.0
    return float(xs0), float(zs0), float(xs1), float(zs1), float(margin)


def story_cell(scene: Scene, config: Config, narrowest: float | None,
               extra_points: Points2 | None = None, margin: float | None = None,
               focus: tuple[float, float, float, float] | None = None) -> float:
    """The cell :func:`build_grid` uses for a story whose narrowest character is
    ``narrowest`` wide (None: no character): ``config.plan.cell`` when set; else
    :data:`DEFAULT_CELL` (the paper's 1x1), or ``narrowest / cells_per_width`` where
    that is finer, made coarser (never above :data:`DEFAULT_CELL`) until the grid
    keeps within ``auto_cells`` (a working size; ``max_cells`` is where a grid is
    refused): the finest such cell of three significant digits.

    A cell holds a pose when its centre clears the nearest blocked cell by half the
    pose (:meth:`Grid.fits`), but a path crosses cells anywhere, not at their centres:
    on cells wider than the body, a path along a wall's stepped edge cut its corners
    (a 1.7 m, 0.4 m wide walker on the shared truck-town scene's 1 m cells passed
    within 0.05 m of a house, its body 0.15 m into it; on 0.2 m cells, nowhere within
    0.2 m)."""
    pc = config.plan
    if pc.cell is not None:
        return pc.cell
    if narrowest is None or pc.cells_per_width <= 0 \
            or narrowest / pc.cells_per_width >= DEFAULT_CELL:
        return DEFAULT_CELL
    xs0, zs0, xs1, zs1, pad = _extent(scene, config, extra_points, margin, focus)
    area_w, area_h = xs1 - xs0 + 2 * pad, zs1 - zs0 + 2 * pad

    def cells(c: float) -> float:
        return (math.ceil(area_w / c) + 1) * (math.ceil(area_h / c) + 1)

    fine = narrowest / pc.cells_per_width
    budget = min(pc.auto_cells, pc.max_cells)
    if not (math.isfinite(area_w) and math.isfinite(area_h)) or cells(DEFAULT_CELL) > budget:
        return DEFAULT_CELL         # (too large even so: build_grid says so)
    if cells(fine) <= budget:
        return fine
    # the finest cell of three significant digits that keeps the grid within the budget
    # (cells(c) falls as c grows: up from the estimate until it fits, then down while
    # the next finer one does)
    c = _digits(max(fine, math.sqrt(area_w * area_h / budget)), up=True)
    while cells(c) > budget and c < DEFAULT_CELL:
        c = _digits(c, step=1)
    while c > fine and cells(finer := _digits(c, step=-1)) <= budget:
        c = finer
    return min(c, DEFAULT_CELL)


def _digits(c: float, up: bool = False, step: int = 0) -> float:
    """``c`` to three significant digits (rounded up with ``up``), then ``step`` units
    of its third digit on (0.0485 -> 0.0486 with ``step=1``; 0.100 -> 0.0999 with -1)."""
    e = math.floor(math.log10(c)) - 2              # the third digit's place
    k = math.ceil(c / 10.0 ** e - 1e-9) if up else round(c / 10.0 ** e)   # 100..1000
    if k >= 1000:
        k, e = 100, e + 1
    k += step
    if k < 100:
        k, e = 999, e - 1
    elif k >= 1000:
        k, e = 100, e + 1
    return float(f"{k * 10.0 ** e:.3g}")


def _build_grid(scene: Scene, config: Config, extra_points: Points2 | None,
                margin: float | None, seeds: Sequence[tuple[float, float, float]],
                headroom: float | None, focus: tuple[float, float, float, float] | None,
                own_seeds: int = 0) -> Grid:
    pc = config.plan
    cell = pc.cell if pc.cell is not None else DEFAULT_CELL
    terrain = [o for o in scene.objects if o.kind == "terrain"]
    xs0, zs0, xs1, zs1, margin = _extent(scene, config, extra_points, margin, focus)
    fw = (xs1 - xs0 + 2 * margin) / cell + 2
    fh = (zs1 - zs0 + 2 * margin) / cell + 2
    if not (math.isfinite(fw) and math.isfinite(fh)) or fw * fh > 1e15:   # beyond int maths
        raise PlanError.in_file(scene.name, None, "the scene needs a grid of more than "
                                f"{pc.max_cells:,} cells" + _largest(scene),
                                "use a larger cell size (--cell)")
    x0 = math.floor((xs0 - margin) / cell) * cell
    z0 = math.floor((zs0 - margin) / cell) * cell
    w = max(math.ceil((xs1 + margin - x0) / cell), 1)
    h = max(math.ceil((zs1 + margin - z0) / cell), 1)
    if w * h > pc.max_cells:
        raise PlanError.in_file(scene.name, None, f"the scene needs a grid of {w} x {h} = "
                                f"{w * h:,} cells, more than the limit of {pc.max_cells:,}"
                                + _largest(scene), "use a larger cell size (--cell)")
    shape = (h, w)
    blocked = np.zeros(shape, bool)
    owner = np.full(shape, -1, np.int32)
    ground = np.zeros(shape, np.float64)
    meshes = [(i, o) for i, o in enumerate(scene.objects) if o.triangles is not None]
    # the surface model is for mesh obstacles; a scene of described boxes and
    # cylinders on a terrain keeps the paper's rasterisation
    surface = (config.scene.footprints == "surface" and bool(seeds)
               and any(o.kind == "obstacle" for _, o in meshes))
    if surface:
        tall = headroom if headroom is not None else 0.0
        parts: list[tuple[Floats, int]] = [(np.asarray(o.triangles, np.float64), i)
                                           for i, o in meshes]
        # without terrain, a plane at the scene's foot, where it is asked for
        plane = None if terrain or config.scene.ground_plane == "never" else \
            min(o.y_min for _, o in meshes)
        from .surface import walkable
        blocked, level, owner = walkable(
            parts, x0, z0, cell, shape, config.scene.max_slope,
            config.scene.step_ratio * tall, tall, seeds, plane,
            own_seeds if config.scene.ground_plane == "auto" else 0)
        ground[...] = level
    elif terrain:
        covered = np.zeros(shape, bool)
        for o in terrain:
            if o.triangles is not None:
                _terrain_heights(o.triangles, x0, z0, cell, ground, covered)
        blocked |= ~covered
        owner[~covered] = -2
    for i, o in enumerate(scene.objects):
        if o.kind != "obstacle" or (surface and o.triangles is not None):
            continue
        fp = o.footprint
        if isinstance(fp, Rect):
            (r0, r1, c0, c1), mask = _rasterise_rect(fp, x0, z0, cell, shape)
        else:
            (r0, r1, c0, c1), mask = _rasterise_circle(fp, x0, z0, cell, shape)
        if mask.size:
            blocked[r0:r1, c0:c1] |= mask
            owner[r0:r1, c0:c1][mask] = i
    # Distances to the nearest blocked cell; the outside of the grid is blocked.
    from .distance import distance_to_blocked

    padded = np.pad(~blocked, 1, constant_values=False)
    dist = distance_to_blocked(padded)[1:-1, 1:-1]
    clearance = (dist * cell).astype(np.float32)
    return Grid(x0, z0, cell, blocked, owner, ground, clearance)
