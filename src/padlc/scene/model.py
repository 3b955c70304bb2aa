"""The scene as the planner sees it: named objects with ground footprints and axes.

Glossary (world units, +Y up, the ground plane is XZ):

- ``Rect``: an oriented rectangle footprint, ``center (2,)`` (x, z), ``half (2,)``
  half extents along the object's own left (+X) and front (+Z) axes, ``yaw``
  radians about +Y (counter-clockwise seen from above, as glTF rotates).
- ``Circle``: ``center (2,)`` (x, z), ``radius``.
- ``front``, ``left``: unit ``(2,)`` (x, z) directions of the object's own +Z and
  +X axes after its transform (glTF convention: +Z forward, +X left).
- ``triangles``: ``(n, 3, 3) float64`` world-space triangles (terrain only, for
  sampling ground height).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np

Kind = Literal["obstacle", "terrain"]


#: Coordinates are read within +-MAX_COORD scene units (meshes, TOML scenes, caches).
MAX_COORD = 1e7

@dataclass(frozen=True, slots=True)
class Rect:
    center: tuple[float, float]
    half: tuple[float, float]
    yaw: float

    @property
    def area(self) -> float:
        return 4.0 * self.half[0] * self.half[1]

    def corners(self) -> np.ndarray:
        """``(4, 2) float64`` corners (x, z), counter-clockwise."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        left = np.array([c, -s]) * self.half[0]     # local +X in world (x, z)
        front = np.array([s, c]) * self.half[1]     # local +Z in world (x, z)
        ctr = np.array(self.center)
        return np.array([ctr - left - front, ctr + left - front,
                         ctr + left + front, ctr - left + front])


@dataclass(frozen=True, slots=True)
class Circle:
    center: tuple[float, float]
    radius: float

    @property
    def area(self) -> float:
        return math.pi * self.radius ** 2


Footprint = Rect | Circle


def axes_from_yaw(yaw: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """(front, left) unit (x, z) directions of an object turned by ``yaw`` about +Y.

    A rotation by yaw about +Y maps local +Z (0, 0, 1) to (sin yaw, 0, cos yaw)
    and local +X to (cos yaw, 0, -sin yaw).
    """
    s, c = math.sin(yaw), math.cos(yaw)
    return (s, c), (c, -s)


@dataclass(frozen=True, slots=True)
class SceneObject:
    name: str
    kind: Kind
    footprint: Footprint
    y_min: float
    y_max: float
    front: tuple[float, float]
    left: tuple[float, float]
    origin: str                          # "village.toml:23" or "village.glb node 'houseA'"
    triangles: np.ndarray | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.triangles is not None:
            self.triangles.flags.writeable = False

    @property
    def center(self) -> tuple[float, float]:
        return self.footprint.center

    def extent_along(self, direction: tuple[float, float]) -> float:
        """Distance from the footprint's centre to its boundary along a unit direction."""
        fp = self.footprint
        if isinstance(fp, Circle):
            return fp.radius
        # support of an oriented rectangle along the direction
        return (abs(direction[0] * self.left[0] + direction[1] * self.left[1]) * fp.half[0]
                + abs(direction[0] * self.front[0] + direction[1] * self.front[1]) * fp.half[1])


@dataclass(frozen=True, slots=True)
class Scene:
    name: str                            # the file name as given
    objects: tuple[SceneObject, ...]
    # (alias, object name): other node names of a mesh file's objects (the mesh
    # node inside a named wrapper node, see padlc.scene.nodes); they resolve too
    aliases: tuple[tuple[str, str], ...] = ()

    def object(self, name: str) -> SceneObject:
        """The object called ``name``, or that ``name`` is an alias of."""
        for o in self.objects:
            if o.name == name:
                return o
        for alias, target in self.aliases:
            if alias == name:
                return self.object(target)
        raise KeyError(name)

    def aliases_of(self, name: str) -> tuple[str, ...]:
        """The aliases of object ``name``, in name order."""
        return tuple(a for a, t in self.aliases if t == name)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects)

    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, z_min, x_max, z_max) of all footprints."""
        boxes = []
        for o in self.objects:
            fp = o.footprint
            if isinstance(fp, Circle):
                (x, z), r = fp.center, fp.radius
                boxes.append((x - r, z - r, x + r, z + r))
            else:
                c = fp.corners()
                boxes.append((c[:, 0].min(), c[:, 1].min(), c[:, 0].max(), c[:, 1].max()))
        if not boxes:
            return (0.0, 0.0, 0.0, 0.0)
        a = np.array(boxes)
        return (float(a[:, 0].min()), float(a[:, 1].min()), float(a[:, 2].max()),
                float(a[:, 3].max()))


class MeshScene(NamedTuple):
    """What a mesh file gives: ``names`` (the object names, then the aliases: every
    name a story may use), ``objects`` (None: the nodes could not be made into
    objects, for the planner to report) and ``aliases`` ((alias, object name) pairs)."""

    names: tuple[str, ...]
    objects: list[SceneObject] | None
    aliases: tuple[tuple[str, str], ...]
