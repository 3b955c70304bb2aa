"""Which nodes of a mesh file are objects, and by which names (padlc.scene.nodes):
named nodes, their primitives folded in, wrappers named by their outer node,
groups not objects; OBJ objects and groups; the shared town read in place."""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh

from padlc.errors import PadlcError
from padlc.padl import check_source
from padlc.scene.load import load_scene, object_names
from padlc.source import Source

SHARED = Path(__file__).resolve().parents[2] / "shared" / "scenes"
TOWN = SHARED / "truck_town" / "town_model.gltf"


# a glTF writer: nodes, meshes with several primitives (trimesh writes one per mesh) --

def _box(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> trimesh.Trimesh:
    m = trimesh.creation.box(extents=np.subtract(hi, lo))
    m.apply_translation(np.add(lo, hi) / 2)
    return m


def write_gltf(path: Path, nodes: list[dict[str, Any]], meshes: list[list[trimesh.Trimesh]],
               roots: list[int]) -> Path:
    """A ``.gltf`` with one embedded buffer; ``meshes[i]`` the primitives of mesh i."""
    blob = bytearray()
    views: list[dict[str, Any]] = []
    accessors: list[dict[str, Any]] = []
    out_meshes = []
    for prims in meshes:
        out_prims = []
        for m in prims:
            v = np.asarray(m.vertices, np.float32)
            f = np.asarray(m.faces, np.uint32)
            for arr, target in ((v, 34962), (f, 34963)):
                views.append({"buffer": 0, "byteOffset": len(blob),
                              "byteLength": arr.nbytes, "target": target})
                blob += arr.tobytes()
            accessors.append({"bufferView": len(views) - 2, "componentType": 5126,
                              "count": len(v), "type": "VEC3",
                              "min": v.min(axis=0).tolist(), "max": v.max(axis=0).tolist()})
            accessors.append({"bufferView": len(views) - 1, "componentType": 5125,
                              "count": f.size, "type": "SCALAR"})
            out_prims.append({"attributes": {"POSITION": len(accessors) - 2},
                              "indices": len(accessors) - 1})
        out_meshes.append({"primitives": out_prims})
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": roots}],
           "nodes": nodes, "meshes": out_meshes, "accessors": accessors,
           "bufferViews": views,
           "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64,"
                        + base64.b64encode(bytes(blob)).decode()}]}
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def _yaw(deg: float) -> list[float]:
    """A glTF rotation (x, y, z, w) by ``deg`` about +Y."""
    h = math.radians(deg) / 2
    return [0.0, math.sin(h), 0.0, math.cos(h)]


def town(folder: Path) -> Path:
    """The truck town's shape: a group ``Houses`` of empty nodes ``HouseA`` (moved,
    turned 90 degrees) and ``HouseB``, each over a collider without geometry and a
    mesh node ``HouseAMesh`` of several primitives; a ``Tree`` mesh with an
    ``Apple`` mesh parented to it; an empty ``Lamp`` over an unnamed mesh node;
    an unnamed mesh node at the root; a ground mesh."""
    body = _box((-2, 0, -3), (2, 3, 3))
    roof = _box((-2.5, 3, -3.5), (2.5, 4, 3.5))
    door = _box((-0.5, 0, 3), (0.5, 2, 3.2))
    meshes = [[body, roof, door], [_box((-1, 0, -1), (1, 2, 1))],
              [_box((-0.3, 0, -0.3), (0.3, 4, 0.3))], [_box((-0.2, 3, -0.2), (0.2, 3.4, 0.2))],
              [_box((-0.2, 0, -0.2), (0.2, 2.5, 0.2))], [_box((-0.5, 0, -0.5), (0.5, 1, 0.5))],
              [_box((-50, -1, -50), (50, 0, 50))]]
    nodes = [
        {"name": "Houses", "children": [1, 4]},
        {"name": "HouseA", "children": [2, 3], "translation": [10, 0, 0], "rotation": _yaw(90)},
        {"name": "HouseACollider"},
        {"name": "HouseAMesh", "mesh": 0},
        {"name": "HouseB", "children": [5, 6], "translation": [-10, 0, 5]},
        {"name": "HouseBCollider"},
        {"name": "HouseBMesh", "mesh": 1},
        {"name": "Tree", "mesh": 2, "children": [8], "translation": [0, 0, 20]},
        {"name": "Apple", "mesh": 3, "translation": [0.5, 0, 0]},
        {"name": "Lamp", "children": [10], "translation": [5, 0, -20]},
        {"mesh": 4},
        {"mesh": 5, "translation": [-20, 0, -20]},
        {"name": "ground", "mesh": 6},
    ]
    return write_gltf(folder / "town.gltf", nodes, meshes, [0, 7, 9, 11, 12])


# the rule ----------------------------------------------------------------------------

def test_named_nodes_are_the_objects(tmp_path: Path) -> None:
    scene = load_scene(town(tmp_path))
    # HouseA/B: wrappers (their collider has no geometry); Houses: a group of two;
    # Tree and Apple: both have geometry; Lamp: wraps an unnamed mesh; "11": an
    # unnamed mesh at the root keeps trimesh's name for it (there is no other)
    assert scene.names == ("11", "Apple", "HouseA", "HouseB", "Lamp", "Tree", "ground")
    assert scene.aliases == (("HouseAMesh", "HouseA"), ("HouseBMesh", "HouseB"))
    names = object_names(tmp_path / "town.gltf")
    assert names == scene.names + ("HouseAMesh", "HouseBMesh")
    for gone in ("Houses", "HouseAMesh_1", "HouseACollider", "10"):
        assert gone not in names


def test_primitives_fold_into_one_footprint(tmp_path: Path) -> None:
    house = load_scene(town(tmp_path)).object("HouseA")
    assert house.triangles is not None and len(house.triangles) == 3 * 12
    # the union of body, roof and door, turned 90 degrees and moved to x = 10:
    # local x (-2.5 .. 2.5) runs along -z, local z (-3.5 .. 3.2 door) along +x
    assert (house.y_min, house.y_max) == pytest.approx((0.0, 4.0))
    xs, zs = house.triangles[..., 0], house.triangles[..., 2]
    assert (xs.min(), xs.max()) == pytest.approx((10 - 3.5, 10 + 3.5), abs=1e-5)
    assert (zs.min(), zs.max()) == pytest.approx((-2.5, 2.5), abs=1e-5)


def test_relations_use_the_named_nodes_frame(tmp_path: Path) -> None:
    scene = load_scene(town(tmp_path))
    house = scene.object("HouseA")
    assert house.front == pytest.approx((1.0, 0.0), abs=1e-6)    # +Z turned 90 degrees
    assert scene.object("HouseAMesh") is house                   # the alias resolves
    assert scene.object("HouseB").front == pytest.approx((0.0, 1.0), abs=1e-6)
    assert scene.object("HouseB").center == pytest.approx((-10.0, 5.0), abs=1e-5)
    assert scene.aliases_of("HouseA") == ("HouseAMesh",)


def test_a_child_mesh_is_its_own_object(tmp_path: Path) -> None:
    scene = load_scene(town(tmp_path))
    tree, apple = scene.object("Tree"), scene.object("Apple")
    assert tree.triangles is not None and len(tree.triangles) == 12
    assert apple.y_min == pytest.approx(3.0)
    assert apple.center == pytest.approx((0.5, 20.0), abs=1e-5)
    assert scene.object("Lamp").center == pytest.approx((5.0, -20.0), abs=1e-5)


def test_extras_of_the_outer_node_win(tmp_path: Path) -> None:
    nodes = [{"name": "Deck", "children": [1], "extras": {"padlc_kind": "terrain"}},
             {"name": "DeckMesh", "mesh": 0, "extras": {"padlc_kind": "obstacle"}},
             {"name": "Crate", "mesh": 1, "translation": [5, 0, 0]}]
    path = write_gltf(tmp_path / "deck.gltf", nodes,
                      [[_box((-2, 0, -2), (2, 3, 2))], [_box((0, 0, 0), (1, 1, 1))]], [0, 2])
    scene = load_scene(path)
    assert scene.object("Deck").kind == "terrain"
    assert scene.object("Crate").kind == "obstacle"


def test_an_alias_matches_the_terrain_pattern(tmp_path: Path) -> None:
    nodes = [{"name": "Level", "children": [1]}, {"name": "floor_mesh", "mesh": 0},
             {"name": "Crate", "mesh": 1, "translation": [5, 0, 0]}]
    path = write_gltf(tmp_path / "lvl.gltf", nodes,
                      [[_box((-2, 0, -2), (2, 3, 2))], [_box((0, 0, 0), (1, 1, 1))]], [0, 2])
    assert load_scene(path).object("Level").kind == "terrain"


def test_a_group_of_one_wrapper_chain_takes_the_outermost_name(tmp_path: Path) -> None:
    nodes = [{"name": "Root", "children": [1], "translation": [1, 0, 0]},
             {"name": "Inner", "children": [2]}, {"name": "Chair", "mesh": 0}]
    path = write_gltf(tmp_path / "one.gltf", nodes, [[_box((0, 0, 0), (1, 1, 1))]], [0])
    scene = load_scene(path)
    assert scene.names == ("Root",)
    assert scene.aliases == (("Chair", "Root"), ("Inner", "Root"))


def test_trimesh_written_glb_keeps_one_object_per_node(tmp_path: Path) -> None:
    """What padlc's own example scenes are: flat named nodes, one geometry each."""
    s = trimesh.Scene()
    for i in range(3):
        s.add_geometry(_box((i * 5, 0, 0), (i * 5 + 1, 1, 1)), node_name=f"crate_{i}",
                       geom_name=f"crate_{i}")
    path = tmp_path / "crates.glb"
    path.write_bytes(s.export(file_type="glb"))
    scene = load_scene(path)
    assert scene.names == ("crate_0", "crate_1", "crate_2")
    assert scene.aliases == ()


# OBJ -------------------------------------------------------------------------------------

def _obj_box(lo: tuple[float, float, float], hi: tuple[float, float, float], first: int
             ) -> tuple[list[str], list[str]]:
    m = _box(lo, hi)
    return ([f"v {x} {y} {z}" for x, y, z in m.vertices],
            [f"f {a + first} {b + first} {c + first}" for a, b, c in m.faces])


def test_obj_objects_with_several_materials_stay_one_object(tmp_path: Path) -> None:
    lines, first = [], 1
    for name, parts in (("table", [((0, 0, 0), (2, 1, 2)), ((0, 1, 0), (2, 1.1, 2))]),
                        ("chair", [((5, 0, 0), (6, 1, 1))])):
        lines.append(f"o {name}")
        for k, (lo, hi) in enumerate(parts):
            v, f = _obj_box(lo, hi, first)
            first += len(v)
            lines += v + [f"g part{k}", f"usemtl mat{k}"] + f
    path = tmp_path / "room.obj"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    scene = load_scene(path)
    assert scene.names == ("chair", "table")
    table = scene.object("table")
    assert table.triangles is not None and len(table.triangles) == 24
    assert table.y_max == pytest.approx(1.1)


def test_obj_with_groups_only_splits_by_group(tmp_path: Path) -> None:
    lines, first = [], 1
    for name, (lo, hi) in (("wall", ((0, 0, 0), (5, 3, 0.2))), ("post", ((8, 0, 8), (9, 2, 9)))):
        v, f = _obj_box(lo, hi, first)
        first += len(v)
        lines += [f"g {name}"] + v + f
    path = tmp_path / "yard.obj"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    assert load_scene(path).names == ("post", "wall")


# the cache keeps the aliases -------------------------------------------------------------

def test_warm_load_keeps_objects_and_aliases(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                             ) -> None:
    monkeypatch.setenv("PADLC_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("PADLC_NO_CACHE", raising=False)
    from padlc.scene import mesh
    path = town(tmp_path)
    cold = load_scene(path)
    mesh._MEMO.clear()
    assert list((tmp_path / "cache").rglob("*.scene"))
    warm = load_scene(path)
    assert warm.names == cold.names and warm.aliases == cold.aliases
    assert warm.objects == cold.objects


# the shared town, read in place ------------------------------------------------------------

needs_town = pytest.mark.skipif(not TOWN.is_file(), reason="../shared/scenes is not here")


@needs_town
def test_truck_town_objects_are_its_named_nodes() -> None:
    scene = load_scene(TOWN)
    names = set(scene.names)
    assert {f"House{i:02d}" for i in range(1, 11)} <= names
    assert {"GrassMesh", "RoadMesh", "OuterGroundMesh", "HugeTire", "RacetrackMain"} <= names
    assert not any("Mesh_" in n or n.endswith("Collider") for n in names)
    assert "Houses" not in names and "Terrain" not in names
    assert scene.object("House01Mesh") is scene.object("House01")
    house = scene.object("House01")
    assert house.triangles is not None and len(house.triangles) == 1103   # 5 primitives


@needs_town
def test_an_old_primitive_name_gets_a_hint_that_resolves(tmp_path: Path) -> None:
    text = (f'scene "{TOWN}".\ncharacter bob: human, height 1.75, width 0.4, arm 0.6.\n'
            "walk, bob, 0-300, (-20, 0, 20), target: in_front_of(House09Mesh_1).\n")
    with pytest.raises(PadlcError) as exc:
        check_source(Source(str(tmp_path / "s.padl"), text))
    rendered = exc.value.render()
    assert "unknown object 'House09Mesh_1'" in rendered
    assert "did you mean 'House09" in rendered
    ok = text.replace("House09Mesh_1", "House09")
    assert check_source(Source(str(tmp_path / "s.padl"), ok)).scene_objects is not None


def test_padlc_scene_lists_the_aliases(tmp_path: Path) -> None:
    from padlc.scene.describe import describe_scene, scene_records

    scene = load_scene(town(tmp_path))
    records = {r["name"]: r for r in scene_records(scene)}
    assert records["HouseA"]["aliases"] == ["HouseAMesh"]
    assert records["Tree"]["aliases"] == []
    table = describe_scene(scene)
    assert "also named" in table.splitlines()[1]
    assert any(ln.startswith("HouseA ") and ln.rstrip().endswith("HouseAMesh")
               for ln in table.splitlines())
