"""Mesh files (glTF, OBJ, PLY, STL) read with trimesh, turned into scene objects.

Which nodes are objects, and by which names, is :mod:`padlc.scene.nodes`'
rule (the named nodes; primitives fold into them).  Which objects are terrain
(walkable ground) is decided, in this order, by:

1. glTF extras on the object's nodes or meshes: ``"padlc_kind": "terrain"`` or
   ``"obstacle"`` (a node's extras beat its mesh's, an outer node's an inner one's);
2. one of the object's names (its name or an alias) matching one of
   ``SceneConfig.terrain_patterns`` (shell patterns, default ``ground*``,
   ``terrain*``, ``floor*``);
3. shape: an object that is flat (vertical extent at most ``flat_ratio`` of its
   smaller horizontal extent) and covers at least ``cover_ratio`` of the
   scene's footprint is a ground plane;
4. anything else is an obstacle.

An object's front is its named node's local +Z after its transform (glTF
convention), unless extras give ``"padlc_front": "-z"`` (or ``+x``, ``-x``, ``+z``).
"""

from __future__ import annotations

import fnmatch
import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..config import DEFAULT, Config
from ..errors import SceneError
from ..fileio import read_capped, resolve_reference
from .model import MAX_COORD, Circle, Footprint, Kind, MeshScene, Rect, SceneObject, axes_from_yaw
from .nodes import NamedObject, named_objects, unnamed_nodes

#: Largest coordinate or size accepted (beyond it, geometry maths loses all precision).
AXES = {"+z": 0.0, "-z": math.pi, "+x": math.pi / 2, "-x": -math.pi / 2}


MAX_SCENE_BYTES = 1 << 30        # a scene file (and each glTF buffer) is read up to 1 GiB


# footprints -------------------------------------------------------------------

def footprint_of(points: np.ndarray, yaw: float) -> Footprint:
    """The smaller-area footprint (Algorithm 1, step 1) of world points ``(n, 3)``.

    The box is aligned with the object's own axes (``yaw``); the cylinder is
    vertical, its circle the minimum bounding circle of the points' XZ.
    """
    import shapely

    xz = _hull_points(points[:, [0, 2]])
    front, left = axes_from_yaw(yaw)
    u = xz @ np.array(left)
    v = xz @ np.array(front)
    cu, cv = (u.min() + u.max()) / 2, (v.min() + v.max()) / 2
    center = cu * np.array(left) + cv * np.array(front)
    rect = Rect((float(center[0]), float(center[1])),
                (float(u.max() - u.min()) / 2, float(v.max() - v.min()) / 2), yaw)
    hull = shapely.MultiPoint(xz).convex_hull
    circ = shapely.minimum_bounding_circle(hull)
    c = circ.centroid
    radius = float(shapely.minimum_bounding_radius(hull))
    circle = Circle((float(c.x), float(c.y)), radius)
    return circle if circle.area < rect.area else rect


def _hull_points(xz: np.ndarray) -> np.ndarray:
    """The points of ``xz (n, 2)`` on their convex hull (all of them when qhull cannot
    tell: fewer than 3, or all on a line).  Both footprints depend on the hull
    only (a linear function's extremes lie on it), and shapely building a point
    per vertex cost 0.9 s for a 500,000-vertex terrain; qhull takes 30 ms."""
    if len(xz) < 64:
        return xz
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull: np.ndarray = xz[ConvexHull(xz).vertices]
    except (QhullError, ValueError):
        return xz
    return hull


def yaw_of(T: np.ndarray) -> float:
    """Yaw of a 4x4 transform: the heading of its local +Z projected on XZ."""
    z = T[:3, 2]
    if abs(z[0]) + abs(z[2]) < 1e-12:       # +Z points straight up/down: use +X
        x = T[:3, 0]
        return math.atan2(-x[2], x[0])
    return math.atan2(z[0], z[2])


def make_object(name: str, kind: Kind, mesh: Any, yaw: float, origin: str) -> SceneObject:
    """A scene object from a mesh's world ``vertices (n, 3)`` and ``triangles (m, 3, 3)``."""
    v = np.asarray(mesh.vertices, dtype=np.float64)
    if len(v) == 0:
        raise SceneError.in_file(origin, None, f"object '{name}' has no vertices")
    if not np.all(np.isfinite(v)) or np.abs(v).max() > MAX_COORD:
        raise SceneError.in_file(origin, None, f"object '{name}' has coordinates that are not "
                                 f"finite or beyond {MAX_COORD:g}")
    fp = footprint_of(v, yaw)
    front, left = axes_from_yaw(yaw)
    tris = np.asarray(mesh.triangles, dtype=np.float64)       # terrain, and the surface model
    return SceneObject(name, kind, fp, float(v[:, 1].min()), float(v[:, 1].max()),
                       front, left, origin, tris)


# reading, with the scene cache ----------------------------------------------------

def mesh_scene(path: Path, display: str, config: Config = DEFAULT,
               names_only: bool = False) -> MeshScene:
    """The names, objects and aliases of a mesh file, from the scene cache when it
    has them (see ``scene/cache.py``).

    With ``names_only`` (the checker, before planning), an error in turning the
    nodes into objects is left for the planner to report: the names come back
    with ``None`` objects.
    """
    from . import cache

    data = read_capped(path, MAX_SCENE_BYTES, "scene", display)
    # one hash of the bytes, for both keys; sha256 has CPU instructions on x86 and
    # ARM: 15 ms for 18 MB here, blake2b 40 ms
    h = hashlib.sha256(data)
    h.update(_gltf_buffers(path, data))
    digest = h.digest()
    memo_key = (digest, display, config.scene)
    entry = cache.entry_path(digest, display, config)
    if memo_key in _MEMO:           # the checker read it already (for its names)
        found = _MEMO[memo_key]
        if entry is not None and not entry.is_file():
            cache.store(entry, found)
        return found
    hit = cache.load(entry) if entry is not None and entry.is_file() else None
    if hit is not None:
        _remember(memo_key, hit)
        return hit
    scene = read_mesh_scene(path, display)
    named = named_objects(scene, unnamed_nodes(path, data))
    aliases = tuple(sorted((a, o.name) for o in named for a in o.aliases))
    names = tuple(o.name for o in named) + tuple(a for a, _ in aliases)
    try:
        objects = _objects_of(scene, named, display, config)
    except SceneError:
        if names_only:
            return MeshScene(names, None, aliases)
        raise
    result = MeshScene(names, objects, aliases)
    if entry is not None:
        cache.store(entry, result)
    _remember(memo_key, result)
    return result


# The last mesh scene read, in this process: the checker (names) and the planner
# (objects) read the same file one after the other, and without the disk cache
# (PADLC_NO_CACHE, a read-only cache folder) it was loaded twice.
_MEMO: dict[tuple[bytes, str, Any], MeshScene] = {}


def _remember(key: tuple[bytes, str, Any], value: MeshScene) -> None:
    if value.objects is None:
        return
    _MEMO.clear()
    _MEMO[key] = value


def _gltf_buffers(path: Path, data: bytes) -> bytes:
    """The bytes of the external buffers a ``.gltf`` file names, for the cache key
    (its geometry lives there, not in the JSON).  Unreadable ones add nothing:
    trimesh then reports the problem."""
    if path.suffix.lower() != ".gltf":
        return b""
    import json

    try:
        doc = json.loads(data)
        uris = [b.get("uri", "") for b in doc.get("buffers", []) if isinstance(b, dict)]
    except (ValueError, AttributeError, TypeError):
        return b""
    out = []
    for uri in uris:
        if isinstance(uri, str) and uri and not uri.startswith("data:"):
            # glTF URIs are relative to the file; never above its folder, never a URL
            ref = resolve_reference(path.parent, uri, str(path), "glTF buffer", uri=True)
            out.append(read_capped(ref, MAX_SCENE_BYTES, "glTF buffer"))
    return b"".join(out)


def read_mesh_scene(path: Path, display: str) -> Any:
    """The ``trimesh.Scene`` of a mesh file.

    An OBJ file is split into its ``o`` objects (``group_material=False``: a
    multi-material object stays one geometry, named as the file names it, not
    ``name_material``); a file without ``o`` lines is split by its ``g``
    groups instead (exporters that write only groups use them as objects)."""
    import trimesh

    kwargs: dict[str, Any] = {}
    if path.suffix.lower() == ".obj":
        kwargs = {"split_objects": True, "group_material": False}
        try:
            with open(path, "rb") as fh:
                head = fh.read()
            if b"\no " not in b"\n" + head and b"\ng " in b"\n" + head:
                kwargs = {"split_groups": True, "group_material": False}
        except OSError:
            pass                    # trimesh reports it
    try:
        return trimesh.load(str(path), force="scene", **kwargs)
    except Exception as exc:  # trimesh raises many kinds of exception on bad files
        raise SceneError.in_file(display, None, f"cannot load scene: {_load_error(exc, path)}"
                                 ) from None


def _load_error(exc: Exception, path: Path) -> str:
    """What a trimesh failure says to a user: not an internal message (a missing
    optional module trimesh falls back on for text that is not UTF-8, an index
    out of range in its parser) nor an empty one."""
    what = f"not a valid {path.suffix.lstrip('.').upper() or 'mesh'} file"
    if isinstance(exc, ImportError):        # charset_normalizer: text it cannot decode
        return f"{what} (it is not UTF-8 text)"
    text = " ".join(str(exc).split())
    if not text or isinstance(exc, (IndexError, KeyError, TypeError, AttributeError,
                                    ZeroDivisionError)):
        return f"{what} ({type(exc).__name__}{': ' + text if text else ''})"
    return text


def _shown(value: Any) -> str:
    """A short rendering of a JSON value in a message."""
    text = repr(value) if isinstance(value, str) else json.dumps(value, default=str)
    return text if len(text) <= 40 else text[:37] + "..."


# objects ----------------------------------------------------------------------------

class _Placed:
    """A mesh's vertices in the scene's frame, ``(n, 3)``, and its faces ``(m, 3)``."""

    __slots__ = ("faces", "vertices")

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        self.vertices = vertices
        self.faces = faces

    @property
    def triangles(self) -> np.ndarray:
        """``(m, 3, 3)`` the corners of each face."""
        out: np.ndarray = self.vertices[self.faces]
        return out


def _metadata(forest: Any, node: str) -> list[dict[str, Any]]:
    """A node's own metadata: trimesh keeps a glTF node's extras on the edge from
    its parent (``edge_data``), older versions on the node (``node_data``)."""
    out = [forest.node_data.get(node, {}).get("metadata") or {}]
    parent = getattr(forest, "parents", {}).get(node)
    if parent is not None:
        out.append(forest.edge_data.get((parent, node), {}).get("metadata") or {})
    return out


def _meta(scene: Any, obj: NamedObject) -> dict[str, Any]:
    """The extras of an object: its meshes', overridden by its nodes', inner first."""
    forest = scene.graph.transforms
    sources: list[dict[str, Any]] = []
    for part in obj.parts:
        g = forest.node_data.get(part, {}).get("geometry")
        sources.append(getattr(scene.geometry.get(g), "metadata", None) or {})
    for node in obj.nodes:
        sources.extend(_metadata(forest, node))
    meta: dict[str, Any] = {}
    for source in sources:
        meta.update(source)
        extras = source.get("extras")
        if isinstance(extras, dict):
            meta.update(extras)
    return meta


def _placed(scene: Any, obj: NamedObject, up: np.ndarray) -> _Placed:
    """The union of an object's parts in the scene's frame."""
    import trimesh

    verts, faces, offset = [], [], 0
    for part in obj.parts:
        T, gname = scene.graph[part]
        geom = scene.geometry[gname]
        # only the placed vertices are needed: copying the whole mesh (caches,
        # normals, visuals) to transform it cost 3 s on a 10,000-object city
        v = trimesh.transform_points(np.asarray(geom.vertices, np.float64), up @ T)
        verts.append(v)
        faces.append(np.asarray(geom.faces, np.int64).reshape(-1, 3) + offset)
        offset += len(v)
    return _Placed(np.concatenate(verts), np.concatenate(faces))


def _objects_of(scene: Any, named: list[NamedObject], display: str,
                config: Config) -> list[SceneObject]:
    import trimesh

    up = np.eye(4)
    if config.scene.up == "z":      # Z-up source: (x, y, z) -> (x, z, -y)
        up = trimesh.transformations.rotation_matrix(  # type: ignore[no-untyped-call]
            -math.pi / 2, [1, 0, 0])
    if not named:
        raise SceneError.in_file(display, None, "the scene has no objects with geometry")
    items = [(o, _placed(scene, o, up), yaw_of(up @ scene.graph[o.frame][0]), _meta(scene, o))
             for o in named]
    # scene footprint, for the "flat and wide" ground rule
    allv = np.concatenate([m.vertices for _, m, _, _ in items])
    span = np.ptp(allv[:, [0, 2]], axis=0)
    scene_area = max(float(span[0] * span[1]), 1e-12)
    out = []
    for o, mesh, yaw, meta in items:       # by name: independent of the file's node order
        k = meta.get("padlc_kind")
        if k is not None and (not isinstance(k, str) or k not in ("terrain", "obstacle")):
            raise SceneError.in_file(display, None, f"object '{o.name}': padlc_kind must be "
                                     f"terrain or obstacle, not {_shown(k)}")
        kind = _kind_of((o.name, *o.aliases), mesh, meta, scene_area, config)
        front = meta.get("padlc_front", "+z")
        if not isinstance(front, str) or front not in AXES:
            raise SceneError.in_file(display, None, f"object '{o.name}': padlc_front must be "
                                     f"one of {', '.join(AXES)}, not {_shown(front)}")
        obj = make_object(o.name, kind, mesh, yaw, f"{display} node '{o.name}'")
        if front != "+z":
            f, left = axes_from_yaw(yaw + AXES[front])
            obj = SceneObject(obj.name, obj.kind, obj.footprint, obj.y_min, obj.y_max, f,
                              left, obj.origin, obj.triangles)
        out.append(obj)
    return out


def _kind_of(names: tuple[str, ...], mesh: Any, meta: dict[str, Any], scene_area: float,
             config: Config) -> Kind:
    k = meta.get("padlc_kind")
    if k in ("terrain", "obstacle"):
        return k  # type: ignore[no-any-return]
    if any(fnmatch.fnmatchcase(name.lower(), p.lower()) for name in names
           for p in config.scene.terrain_patterns):
        return "terrain"
    ext = np.ptp(np.asarray(mesh.vertices), axis=0)
    flat = ext[1] <= config.scene.flat_ratio * max(min(ext[0], ext[2]), 1e-12)
    wide = ext[0] * ext[2] >= config.scene.cover_ratio * scene_area
    return "terrain" if flat and wide else "obstacle"
