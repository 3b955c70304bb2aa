"""The resolver: qualitative positions -> grid cells.

A relative position ``RELATION(object) DISTANCE`` asks for a point on the
object's own axis (front = its +Z, left = its +X, both turned with it):

    wanted = centre + direction * (extent of the footprint along direction + gap)

with ``gap = word factor * character height`` (``PlanConfig.very_close`` ...).
The chosen cell is the nearest cell to ``wanted`` that (1) holds the
subject's MIN pose, (2) lies in the direction sector (within
``sector_degrees`` of the direction, seen from the object's centre) and (3)
is outside the object.  Absolute coordinates snap to the cell containing
(x, z); their y is replaced by the ground height there.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from ..arrays import Mask
from ..config import Config
from ..errors import Diagnostic, error
from ..model import Distance, Relation
from ..padl.story import Absolute, Position, RelativeTo
from ..pcal import fmt_number
from ..scene.grid import Grid
from ..scene.model import Scene, SceneObject

_FACE = {Relation.IN_FRONT_OF: "front face", Relation.BEHIND_OF: "back face",
         Relation.ON_LEFT_OF: "left side", Relation.ON_RIGHT_OF: "right side",
         Relation.ON_TOP_OF: "top"}


_WORDS = {Relation.IN_FRONT_OF: "in front of", Relation.BEHIND_OF: "behind",
          Relation.ON_LEFT_OF: "on the left of", Relation.ON_RIGHT_OF: "on the right of",
          Relation.ON_TOP_OF: "on top of"}



def cell_text(cell: tuple[int, int]) -> str:
    """A grid cell in words: rows run along +z, columns along +x."""
    return f"cell (row {cell[0]}, col {cell[1]})"


def point(x: float, y: float, z: float) -> str:
    """A world point ``(x, y, z)`` rounded to 1e-4, without ``-0`` or float noise."""
    return "(" + ", ".join(fmt_number(round(v, 4) + 0.0) for v in (x, y, z)) + ")"


@dataclass(frozen=True, slots=True)
class Resolved:
    cell: tuple[int, int]
    point: tuple[float, float, float]       # world (x, y, z) of the cell centre, on the ground
    note: str                               # how it was chosen, for `padlc check`
    warning: str | None = None              # the place is far from what the words asked


def gap_of(distance: Distance | None, height: float, config: Config) -> float:
    pc = config.plan
    factor = {Distance.VERY_CLOSE: pc.very_close, Distance.CLOSE: pc.close,
              Distance.FAR: pc.far, Distance.VERY_FAR: pc.very_far}[distance or Distance.CLOSE]
    return factor * height


def direction_of(obj: SceneObject, relation: Relation) -> tuple[float, float]:
    fx, fz = obj.front
    lx, lz = obj.left
    return {Relation.IN_FRONT_OF: (fx, fz), Relation.BEHIND_OF: (-fx, -fz),
            Relation.ON_LEFT_OF: (lx, lz), Relation.ON_RIGHT_OF: (-lx, -lz),
            Relation.ON_TOP_OF: (0.0, 0.0)}[relation]


def _fmt(v: float) -> str:
    return f"{v:.1f}"


K = TypeVar("K", bound=Hashable)
V = TypeVar("V", bound=np.ndarray)


class GridCache(Generic[K, V]):
    """Full-grid arrays by key (a pose size, a set of poses), the least recently
    used dropped once they hold more than ``budget`` bytes (the newest is always
    kept): a story with hundreds of different ``scale:`` values would otherwise
    keep a mask per value."""

    def __init__(self, budget: int) -> None:
        self.budget = budget
        self._items: OrderedDict[K, V] = OrderedDict()
        self._bytes = 0

    def get(self, key: K, make: Callable[[], V]) -> V:
        if key in self._items:
            self._items.move_to_end(key)
            return self._items[key]
        value = make()
        self._items[key] = value
        self._bytes += value.nbytes
        while self._bytes > self.budget and len(self._items) > 1:
            _, old = self._items.popitem(last=False)
            self._bytes -= old.nbytes
        return value

    def __len__(self) -> int:
        return len(self._items)


class Resolver:
    """Resolves positions for one grid; caches the per-pose masks."""

    def __init__(self, grid: Grid, scene: Scene, config: Config) -> None:
        self.grid, self.scene, self.config = grid, scene, config
        self._fits: GridCache[float, Mask] = GridCache(config.limits.mask_cache_bytes)
        h, w = grid.shape
        self._xs = grid.x0 + (np.arange(w) + 0.5) * grid.cell
        self._zs = grid.z0 + (np.arange(h) + 0.5) * grid.cell

    def fits(self, pose: float) -> Mask:
        return self._fits.get(pose, lambda: self.grid.fits(pose))

    def point(self, cell: tuple[int, int]) -> tuple[float, float, float]:
        x, z = self.grid.to_world(*cell)
        return (x, float(self.grid.ground[cell]), z)

    def nearest(self, mask: Mask, x: float, z: float) -> tuple[int, int] | None:
        """The cell of ``mask`` whose centre is nearest (x, z); ties by (row, col)."""
        rows, cols = np.nonzero(mask)
        if len(rows) == 0:
            return None
        d = (self._xs[cols] - x) ** 2 + (self._zs[rows] - z) ** 2
        k = int(np.argmin(d))       # argmin takes the first: lowest (row, col) on ties
        return (int(rows[k]), int(cols[k]))

    def resolve(self, pos: Position, min_pose: float, height: float
                ) -> Resolved | Diagnostic:
        """The cell for ``pos`` (not ``here``), or an error diagnostic at its span."""
        g = self.grid
        ok = self.fits(min_pose)
        if isinstance(pos, Absolute):
            x, _, z = pos.point
            cell = g.to_cell(x, z)
            if not g.inside(*cell):
                return error(f"{pos.describe()} is outside the scene", pos.span,
                             self._alt(ok, x, z))
            if not ok[cell]:
                if g.owner[cell] == -2:
                    what = "off the scene's ground"
                elif g.blocked[cell]:
                    # (a walkable-surface cell blocked by no one object: no floor with
                    # room and headroom there that the story's places reach)
                    name = self._owner_name(cell)
                    what = f"inside '{name}'" if name is not None else \
                        "on no floor the character can reach from the story's places"
                else:
                    what = f"too close to {self._nearest_owner(cell)} for the character " \
                        "to stand"
                return error(f"{pos.describe()} is {what}", pos.span, self._alt(ok, x, z))
            return Resolved(cell, (x, float(g.ground[cell]), z), cell_text(cell))
        assert isinstance(pos, RelativeTo)
        try:
            obj = self.scene.object(pos.object)
        except KeyError:
            return error(f"unknown object '{pos.object}'", pos.object_span)
        if pos.relation is Relation.ON_TOP_OF:
            return self._on_top(pos, obj, ok)
        d = direction_of(obj, pos.relation)
        gap = gap_of(pos.distance, height, self.config)
        reach = obj.extent_along(d) + gap
        cx, cz = obj.center
        wx, wz = cx + d[0] * reach, cz + d[1] * reach
        # the direction sector, seen from the object's centre
        X, Z = np.meshgrid(self._xs - cx, self._zs - cz)
        cos_lim = math.cos(math.radians(self.config.plan.sector_degrees))
        r = np.hypot(X, Z)
        in_sector = (X * d[0] + Z * d[1]) >= cos_lim * r
        found = self.nearest(ok & in_sector, wx, wz)
        if found is None:
            return error(f"no free place {_WORDS[pos.relation]} '{obj.name}' where the "
                         "character can stand", pos.span,
                         self._alt(ok, wx, wz))
        cell = found
        px, pz = g.to_world(*cell)
        along = (px - cx) * d[0] + (pz - cz) * d[1] - obj.extent_along(d)
        off = math.hypot(px - wx, pz - wz)
        note = (f"{cell_text(cell)}, {_fmt(along)} units from the {_FACE[pos.relation]} of "
                f"'{obj.name}'")
        warn = None
        if off > 2 * g.cell:
            note += f" ({_fmt(off)} from the wanted point, which is not free)"
            if abs(along - gap) > 0.5 * gap:
                warn = (f"'{pos.describe()}' lands {_fmt(along)} units from '{obj.name}', "
                        f"not the {_fmt(gap)} asked for: that place is not free")
        return Resolved(cell, self.point(cell), note, warn)

    def _on_top(self, pos: RelativeTo, obj: SceneObject, ok: Mask) -> Resolved | Diagnostic:
        cx, cz = obj.center
        if obj.kind == "obstacle":
            return error(f"cannot stand on top of obstacle '{obj.name}'", pos.span,
                         "padlc plans on the ground; on_top_of works for terrain objects")
        cell = self.nearest(ok, cx, cz)
        if cell is None:
            return error(f"no free place on '{obj.name}'", pos.span)
        return Resolved(cell, self.point(cell), f"{cell_text(cell)}, on '{obj.name}'")

    def _nearest_owner(self, cell: tuple[int, int]) -> str:
        """What is nearest ``cell``: an obstacle by name, or the scene's edge."""
        h, w = self.grid.shape
        r, c = cell
        edge = min(r + 1, c + 1, h - r, w - c) ** 2
        rows, cols = np.nonzero(self.grid.blocked)
        if len(rows):
            d = (rows - r) ** 2 + (cols - c) ** 2
            k = int(np.argmin(d))
            if d[k] < edge:
                name = self._owner_name((int(rows[k]), int(cols[k])))
                return f"'{name}'" if name else "the edge of the ground"
        return "the edge of the scene"

    def _owner_name(self, cell: tuple[int, int]) -> str | None:
        i = int(self.grid.owner[cell])
        return self.scene.objects[i].name if i >= 0 else None

    def _alt(self, ok: Mask, x: float, z: float) -> str | None:
        alt = self.nearest(ok, x, z)
        if alt is None:
            return "the scene has no free cell for this character"
        p = self.point(alt)
        return f"the nearest place where the character fits is ({_fmt(p[0])}, {_fmt(p[1])}, " \
               f"{_fmt(p[2])})"
