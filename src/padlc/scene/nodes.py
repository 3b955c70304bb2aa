"""Which nodes of a mesh file are the scene's objects: the names the user gave.

A glTF file is a tree of named nodes (what Blender's outliner shows); trimesh
reads it into a scene graph and adds names of its own.  padlc's objects are the
named nodes, by this rule (applied bottom-up, to trimesh's graph):

1. **Generated names fold into their parent.**  trimesh gives each primitive of
   a multi-primitive glTF mesh (one per material) a frame of its own, named
   after the node (``House01Mesh`` -> ``House01Mesh_1`` ... ``_5``, and
   ``Cube`` -> ``Cube_1`` ...); a node the file leaves unnamed gets its index
   (``"12"``).  Neither is a name the user typed: such a node's geometry is
   part of its parent's own geometry and its children are its parent's children.  (A generated node directly
   under the scene root has no parent to join and stays an object under its
   generated name; so does a repeated name, which trimesh makes unique with a
   suffix, ``Chair_1``: it is the best name there is.)
2. **A node with geometry of its own is an object**: its own geometry and that
   of its generated children.  Named nodes below it that carry geometry are
   objects of their own (a vase parented to a table, a wheel to a car: the
   user named them, and can place characters by them).
3. **A node without geometry whose subtree makes exactly one object is a
   wrapper**: that object takes the wrapper's name and frame (its position
   and yaw: ``in_front_of(House01)`` uses ``House01``'s front), and the inner
   names become *aliases* that resolve to it.  So the town's ``House01``
   (an empty node over the mesh node ``House01Mesh`` and a collider without
   geometry) is one object ``House01``, its footprint the union of the five
   primitives; ``House01Mesh`` still names it.  The outermost name wins
   because it is the one a scene's author places and turns (the mesh node
   inside usually sits at the identity).
4. **A node without geometry whose subtree makes several objects is a group**
   (``Houses``, ``Terrain``, ``Racetrack``): not an object (its members are,
   each on its own; an object for the group too would count their triangles
   twice), and its name is not resolvable.  The scene root is always a group.

Nodes without geometry below them (colliders, lights, cameras, empties)
make nothing.  OBJ files have no tree: each ``o`` object is one object (its
``g`` groups and materials are its parts); a file without ``o`` lines is split
by its ``g`` groups instead (see :func:`padlc.scene.mesh.read_mesh_scene`).

Names a user typed before this rule (``House01Mesh_1``) are not objects; the
story checker's "did you mean" finds, by spelling, the object they fold into or
its alias (``House01Mesh``).  A story may use an alias wherever it names an
object: :func:`padlc.scene.load.object_names` lists the aliases after the
objects, and ``Scene.object`` resolves them.
"""

from __future__ import annotations

import json
import re
import struct
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

_EYE = np.eye(4)


@dataclass(frozen=True, slots=True)
class NamedObject:
    """One object of a mesh scene: ``name`` (a node name), ``frame`` (the node whose
    world transform gives its yaw), ``parts`` (the graph nodes whose geometry it
    unites), ``aliases`` (inner node names that also name it) and ``nodes`` (every
    node from its parts up to ``frame``, deepest first: their extras apply, the
    outer ones last)."""

    name: str
    frame: str
    parts: tuple[str, ...]
    aliases: tuple[str, ...]
    nodes: tuple[str, ...]


def unnamed_nodes(path: Path, data: bytes) -> frozenset[str]:
    """The names trimesh gives the nodes a ``.gltf`` / ``.glb`` file leaves unnamed
    (their index, ``"12"``); empty for other formats or an unreadable file."""
    suffix = path.suffix.lower()
    try:
        if suffix == ".gltf":
            doc = json.loads(data)
        elif suffix == ".glb" and len(data) >= 20 and data[:4] == b"glTF":
            length, kind = struct.unpack_from("<II", data, 12)
            if kind != 0x4E4F534A:          # "JSON"
                return frozenset()
            doc = json.loads(data[20:20 + length])
        else:
            return frozenset()
        nodes = doc.get("nodes", [])
        return frozenset(str(i) for i, n in enumerate(nodes)
                         if isinstance(n, dict) and not isinstance(n.get("name"), str))
    except (ValueError, AttributeError, TypeError, struct.error):
        return frozenset()


def _has_geometry(scene: Any, node: str) -> bool:
    g = scene.graph.transforms.node_data.get(node, {}).get("geometry")
    geom = scene.geometry.get(g) if g is not None else None
    # hasattr on the class: on a mesh, the property computes every triangle (0.3 s for 1M)
    return geom is not None and hasattr(type(geom), "triangles") and len(geom.vertices) > 0


def _is_primitive(scene: Any, parent: str, child: str, children: dict[str, list[str]]) -> bool:
    """Whether ``child`` is a frame trimesh made for one primitive of ``parent``'s mesh:
    a leaf named ``{parent}_N`` at the identity, with geometry, under a parent
    without geometry of its own."""
    forest = scene.graph.transforms
    if children.get(child) or forest.node_data.get(parent, {}).get("geometry") is not None:
        return False
    if not re.fullmatch(re.escape(parent) + r"_\d+", child):
        return False
    matrix = forest.edge_data.get((parent, child), {}).get("matrix")
    return matrix is None or bool(np.allclose(matrix, _EYE))


def named_objects(scene: Any, unnamed: frozenset[str] = frozenset()) -> list[NamedObject]:
    """The objects of a ``trimesh.Scene`` by the rule above, in name order.

    ``unnamed``: the names trimesh gave to nodes the file leaves unnamed
    (:func:`unnamed_nodes`).  Iterative (a deep hierarchy does not reach
    Python's recursion limit)."""
    graph = scene.graph
    root = graph.base_frame
    children: dict[str, list[str]] = {}
    for child, parent in graph.transforms.parents.items():
        children.setdefault(str(parent), []).append(str(child))

    def generated(parent: str, child: str) -> bool:
        if _is_primitive(scene, parent, child, children):
            return True
        return child in unnamed and (parent != root or not _has_geometry(scene, child))

    # own[n]: n's geometry nodes (itself and folded generated descendants);
    # kids[n]: its children once generated ones are seen through
    own: dict[str, list[str]] = {}
    kids: dict[str, list[str]] = {}
    order: list[str] = []
    stack = [root]
    while stack:
        n = stack.pop()
        order.append(n)
        mine = [n] if n != root and _has_geometry(scene, n) else []
        real: list[str] = []
        todo = deque(sorted(children.get(n, [])))
        while todo:
            c = todo.popleft()
            if generated(n, c):
                if _has_geometry(scene, c):
                    mine.append(c)
                todo.extendleft(sorted(children.get(c, []), reverse=True))
            else:
                real.append(c)
        own[n], kids[n] = mine, real
        stack.extend(real)
    made: dict[str, list[NamedObject]] = {}
    for n in reversed(order):                      # children before parents
        below = [o for c in kids[n] for o in made.pop(c)]
        if n == root:
            made[n] = below
        elif own[n]:
            deep = tuple(dict.fromkeys([*_nodes_up(own[n], n, graph), n]))
            made[n] = [NamedObject(n, n, tuple(own[n]), (), deep), *below]
        elif len(below) == 1:
            o = below[0]
            between = _nodes_up([o.frame], n, graph)[1:]
            made[n] = [NamedObject(n, n, o.parts, (o.name, *o.aliases),
                                   tuple(dict.fromkeys((*o.nodes, *between, n))))]
        else:
            made[n] = below
    objects = made[root]
    objects.sort(key=lambda o: o.name)
    return objects


def _nodes_up(starts: list[str], top: str, graph: Any) -> list[str]:
    """The nodes strictly between each of ``starts`` and ``top`` (and the starts
    themselves, if not ``top``), deepest first."""
    parents = graph.transforms.parents
    out: list[str] = []
    for s in starts:
        chain = []
        n = s
        while n is not None and n != top:
            chain.append(n)
            n = parents.get(n)
        out.extend(chain)
    return out
