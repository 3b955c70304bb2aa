"""The scene's objects as indexed triangle meshes, in the scene's own units and axes.

Glossary (world units, +Y up, as :mod:`padlc.scene.model`):

- ``vertices: (n, 3) float32``, ``faces: (m, 3) uint32``.

An object loaded from a mesh (a glTF/OBJ/... scene, a TOML ``shape = "mesh"``,
a terrain) keeps its world triangles: they are written as loaded, shared corners
merged.  A TOML box or cylinder obstacle keeps only its footprint and height
range (the planner's rule), so it is rebuilt from them: a prism over the
rectangle, or over a polygon of :data:`CIRCLE_SIDES` sides for a circle.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..arrays import Points2
from ..scene.model import Circle, SceneObject
from .body import outward

#: Sides of the polygon standing for a circular footprint (the TOML cylinder's 64).
CIRCLE_SIDES = 64

Mesh = tuple[npt.NDArray[np.float32], npt.NDArray[np.uint32]]


def object_mesh(obj: SceneObject) -> Mesh | None:
    """The mesh of ``obj`` (None: nothing to draw, e.g. an empty triangle list)."""
    if obj.triangles is not None:
        tris = np.asarray(obj.triangles, np.float64).reshape(-1, 3)
        if len(tris) == 0:
            return None
        verts, inverse = unique_points(tris)
        return verts.astype(np.float32), inverse.reshape(-1, 3).astype(np.uint32)
    fp = obj.footprint
    if isinstance(fp, Circle):
        ang = np.arange(CIRCLE_SIDES) * (2 * np.pi / CIRCLE_SIDES)
        outline = np.array(fp.center) + fp.radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    else:
        outline = fp.corners()
    if obj.y_max <= obj.y_min:
        return None
    v, f = prism(outline, obj.y_min, obj.y_max)
    return v.astype(np.float32), f.astype(np.uint32)


def unique_points(points: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64],
                                                             npt.NDArray[np.int64]]:
    """The distinct rows of ``points (n, 3)`` (exactly equal ones merged) and each
    row's index among them ``(n,)``.  A lexicographic sort of the columns:
    ``np.unique(axis=0)`` compares rows as bytes, ten times slower (measured)."""
    order = np.lexsort(points.T[::-1])
    ranked = points[order]
    new = np.ones(len(points), bool)
    new[1:] = np.any(ranked[1:] != ranked[:-1], axis=1)
    inverse = np.empty(len(points), np.int64)
    inverse[order] = np.cumsum(new) - 1
    return ranked[new], inverse


def prism(outline: Points2, y0: float, y1: float) -> tuple[npt.NDArray[np.float64],
                                                           npt.NDArray[np.int64]]:
    """A closed prism over the convex polygon ``outline (k, 2)`` (x, z) from height
    ``y0`` to ``y1``: vertices ``(2k, 3)``, outward-wound faces."""
    k = len(outline)
    low = np.column_stack([outline[:, 0], np.full(k, y0), outline[:, 1]])
    high = np.column_stack([outline[:, 0], np.full(k, y1), outline[:, 1]])
    verts = np.concatenate([low, high])
    i = np.arange(k)
    n = (i + 1) % k
    sides = np.concatenate([np.stack([i, n, n + k], axis=1), np.stack([i, n + k, i + k], axis=1)])
    fan = np.arange(1, k - 1)
    bottom = np.stack([np.zeros(k - 2, np.int64), fan + 1, fan], axis=1)
    top = np.stack([np.full(k - 2, k), fan + k, fan + 1 + k], axis=1)
    faces = np.concatenate([sides, bottom, top]).astype(np.int64)
    # every part is wound the same way round the prism: one check orients them all
    return verts, outward(verts, faces)
