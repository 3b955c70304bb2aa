"""The scene's objects as indexed triangle meshes, in the scene's own units and axes.

Glossary (world units, +Y up, as :mod:`padlc.scene.model`):

- ``vertices: (n, 3) float32``, ``faces: (m, 3) uint32``.

An object loaded from a mesh (a glTF/OBJ/... scene, a TOML ``shape = "mesh"``,
a terrain) keeps its world triangles: they are written as loaded, shared corners
merged.  A TOML box or cylinder obstacle keeps only its footprint and height
range (the planner's rule), so it is rebuilt from them: a prism over the
rectangle, or over a polygon of :data:`CIRCLE_SIDES` sides for a circle.

Normals (:func:`shade`): ``corner_normals: (m, 3, 3) float32``, the unit normal of
each face's three corners.  Faces that share an edge and meet at less than
:data:`CREASE_DEGREES` are shaded as one smooth surface there (their corners at
the edge's two ends share the area-weighted mean of the faces' normals); across
a sharper edge (a box's, a cylinder's rim), or one of more than two faces, each
side keeps its own, so a box shades flat and a 64-sided cylinder round.  glTF
has one normal per vertex: :meth:`Shaded.split` makes a vertex per distinct
corner normal; USD takes them as ``faceVarying`` normals on the shared points.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_array
from scipy.sparse.csgraph import connected_components

from ..arrays import Points2, Points3
from ..scene.model import Circle, SceneObject
from .body import outward, unit_float32

#: Sides of the polygon standing for a circular footprint (the TOML cylinder's 64).
CIRCLE_SIDES = 64
#: Faces meeting at a sharper angle than this (degrees) are shaded apart (see above).
CREASE_DEGREES = 30.0

Mesh = tuple[npt.NDArray[np.float32], npt.NDArray[np.uint32]]


@dataclass(frozen=True, slots=True, eq=False)
class Shaded:
    """A triangle mesh with its corners' normals (see the module docstring):
    ``vertices (n, 3) float32``, ``faces (m, 3) uint32``, ``corner_normals
    (m, 3, 3) float32``, and ``groups (m, 3) int64``: the smooth group of each
    corner (corners of one vertex shaded alike share one), numbered from 0."""

    vertices: npt.NDArray[np.float32]
    faces: npt.NDArray[np.uint32]
    corner_normals: npt.NDArray[np.float32]
    groups: npt.NDArray[np.int64]

    def split(self) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint32],
                             npt.NDArray[np.float32]]:
        """One vertex per smooth group (a vertex on a crease is repeated, once per
        side): ``vertices (k, 3)``, ``faces (m, 3)`` into them, ``normals (k, 3)``."""
        k = int(self.groups.max(initial=-1)) + 1
        first = np.zeros(k, np.int64)
        corners = np.arange(self.groups.size)
        first[self.groups.reshape(-1)] = corners     # a corner of each group (any: they
        #                                              share their vertex and normal)
        verts = self.vertices[self.faces.reshape(-1)[first]]
        normals = self.corner_normals.reshape(-1, 3)[first]
        return verts, self.groups.astype(np.uint32), normals


def shade(mesh: Mesh, crease_degrees: float = CREASE_DEGREES) -> Shaded:
    """``mesh`` (vertices ``(n, 3)``, faces ``(m, 3)``, wound outward) with its
    corners' normals: smooth across edges flatter than ``crease_degrees``."""
    return shade_many([mesh], crease_degrees)[0]


def shade_many(meshes: Sequence[Mesh], crease_degrees: float = CREASE_DEGREES) -> list[Shaded]:
    """:func:`shade` of each of ``meshes``, in one pass over all their faces (a scene's
    hundreds of small objects cost one set of numpy calls, not one each)."""
    if not meshes:
        return []
    nv = np.array([len(v) for v, _ in meshes], np.int64)
    nf = np.array([len(f) for _, f in meshes], np.int64)
    voff = np.concatenate([[0], np.cumsum(nv)])
    foff = np.concatenate([[0], np.cumsum(nf)])
    verts = np.concatenate([np.asarray(v, np.float64).reshape(-1, 3) for v, _ in meshes])
    faces = np.concatenate([np.asarray(f, np.int64).reshape(-1, 3) + o
                            for (_, f), o in zip(meshes, voff[:-1], strict=True)])
    corner, groups = _corner_normals(verts, faces, crease_degrees)
    # renumber each mesh's groups from 0 (no group spans two meshes: no shared vertex)
    obj = np.repeat(np.arange(len(meshes)), 3 * nf)
    flat = groups.reshape(-1)
    owner = np.zeros(int(flat.max(initial=-1)) + 1, np.int64)
    owner[flat] = obj
    order = np.lexsort((np.arange(len(owner)), owner))
    rank = np.empty(len(owner), np.int64)
    rank[order] = np.arange(len(owner)) - np.searchsorted(owner[order], owner[order])
    local = rank[flat].reshape(-1, 3)
    out = []
    for k, (v, f) in enumerate(meshes):
        a, b = foff[k], foff[k + 1]
        out.append(Shaded(np.asarray(v, np.float32), np.asarray(f, np.uint32), corner[a:b],
                          local[a:b]))
    return out


def _corner_normals(v: Points3, f: npt.NDArray[np.int64], crease_degrees: float
                    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int64]]:
    """``(m, 3, 3)`` unit normals and ``(m, 3)`` smooth groups of the corners of faces
    ``f (m, 3)`` over vertices ``v (n, 3)``: corners of one vertex joined across each
    edge of two faces meeting flatter than ``crease_degrees``, each group's normal the
    mean of its faces' normals weighted by their angles at the vertex (so that
    splitting a face in two does not tilt it)."""
    m = len(f)
    t = v[f]                                                   # (m, 3 corners, 3)
    edge = np.roll(t, -1, axis=1) - t                          # corner k to corner k + 1
    cross = np.cross(edge[:, 0], -edge[:, 2])
    length = np.linalg.norm(cross, axis=1)
    unit = np.divide(cross, length[:, None], out=np.zeros_like(cross),
                     where=length[:, None] > 0)
    # each corner's angle, between its outgoing edge and the incoming one reversed
    size = np.linalg.norm(edge, axis=2)
    prev = np.roll(edge, 1, axis=1)
    prev_size = np.roll(size, 1, axis=1)
    cos = -np.einsum("ijk,ijk->ij", edge, prev) / np.maximum(size * prev_size, 1e-300)
    angle = np.arccos(np.clip(cos, -1.0, 1.0)).reshape(-1)
    # every edge as (its start corner, its end corner), keyed by its two vertices
    start = np.arange(3 * m)
    end = (start // 3) * 3 + (start + 1) % 3
    a = f.reshape(-1)
    b = a[end]
    key = np.minimum(a, b) * (int(a.max(initial=0)) + 1) + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    same = key[order][1:] == key[order][:-1]
    # an edge of exactly two faces: the edge before and the one after it differ
    pair = same & np.concatenate([[True], ~same[:-1]]) & np.concatenate([~same[1:], [True]])
    e1, e2 = order[:-1][pair], order[1:][pair]
    smooth = np.einsum("ij,ij->i", unit[e1 // 3], unit[e2 // 3]) >= \
        math.cos(math.radians(crease_degrees))
    e1, e2 = e1[smooth], e2[smooth]
    # join the two faces' corners at each end of the edge (at the same vertex)
    flip = a[e1] != a[e2]                       # wound opposite ways (the usual case)
    rows = np.concatenate([e1, end[e1]])
    cols = np.concatenate([np.where(flip, end[e2], e2), np.where(flip, e2, end[e2])])
    graph = coo_array((np.ones(len(rows), np.int8), (rows, cols)), shape=(3 * m, 3 * m))
    k, groups = connected_components(graph, directed=False)
    weighted = unit[start // 3] * angle[:, None]
    total = np.stack([np.bincount(groups, weighted[:, i], k) for i in range(3)],
                     axis=1).astype(np.float64)
    total[np.linalg.norm(total, axis=1) <= 0] = (0.0, 1.0, 0.0)   # degenerate faces only
    return unit_float32(total)[groups].reshape(m, 3, 3), groups.astype(np.int64).reshape(m, 3)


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
