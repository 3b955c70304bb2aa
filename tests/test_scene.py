"""Scene loading (padlc.scene.load): mesh files, the terrain rule, TOML descriptions, examples."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh

from padlc.config import Config, SceneConfig
from padlc.errors import PadlcError, SceneError
from padlc.scene.examples import EXAMPLES, write_examples
from padlc.scene.load import footprint_of, load_scene, object_names
from padlc.scene.model import Circle, Rect, Scene, SceneObject

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES_DIR = ROOT / "examples"


# helpers ------------------------------------------------------------------------

def _box(x: float, y: float, z: float) -> trimesh.Trimesh:
    """A box of extents (x, y, z) standing on y = 0, centred on the local origin."""
    m = trimesh.creation.box(extents=[x, y, z])
    m.apply_translation([0, y / 2, 0])
    return m


def _cylinder(r: float, h: float, sections: int = 64) -> trimesh.Trimesh:
    """A vertical (+Y) cylinder standing on y = 0."""
    m = trimesh.creation.cylinder(radius=r, height=h, sections=sections)
    m.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2, [1, 0, 0]))
    m.apply_translation([0, h / 2, 0])
    return m


def _node(scene: trimesh.Scene, name: str, mesh: trimesh.Trimesh,
          pos: tuple[float, float, float] = (0.0, 0.0, 0.0), yaw_deg: float = 0.0,
          kind: str | None = None) -> None:
    T = trimesh.transformations.rotation_matrix(math.radians(yaw_deg), [0, 1, 0])
    T[:3, 3] = pos
    if kind is not None:
        mesh.metadata["padlc_kind"] = kind
    scene.add_geometry(mesh, node_name=name, geom_name=name, transform=T)


def _glb(folder: Path, scene: trimesh.Scene, name: str = "scene.glb") -> Path:
    path = folder / name
    path.write_bytes(scene.export(file_type="glb"))
    return path


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def _kinds(scene: Scene) -> dict[str, str]:
    return {o.name: o.kind for o in scene.objects}


def _header_lines(text: str) -> list[int]:
    return [i for i, line in enumerate(text.splitlines(), 1) if line.strip() == "[[object]]"]


# glTF: names, yaw, footprints -----------------------------------------------------

def test_gltf_node_names_become_object_names(tmp_path: Path) -> None:
    s = trimesh.Scene()
    _node(s, "houseA", _box(10, 8, 6), (20, 0, 20))
    _node(s, "well", _cylinder(3, 4), (0, 0, 0))
    _node(s, "房子B", _box(4, 4, 4), (-20, 0, 5))
    scene = load_scene(_glb(tmp_path, s), display="town.glb")
    assert sorted(scene.names) == sorted(["houseA", "well", "房子B"])
    assert scene.name == "town.glb"
    assert scene.object("houseA").origin == "town.glb node 'houseA'"
    # objects are listed by name, whatever the file's node order
    assert list(scene.names) == sorted(scene.names)


@pytest.mark.parametrize("yaw_deg, front", [
    (0, (0.0, 1.0)), (90, (1.0, 0.0)), (180, (0.0, -1.0)), (-90, (-1.0, 0.0)),
    (30, (0.5, math.sqrt(3) / 2)),
])
def test_gltf_yaw_turns_front(tmp_path: Path, yaw_deg: float, front: tuple[float, float]
                              ) -> None:
    s = trimesh.Scene()
    _node(s, "box", _box(6, 3, 2), (5, 0, -4), yaw_deg)
    _node(s, "other", _box(1, 1, 1), (40, 0, 40))
    o = load_scene(_glb(tmp_path, s)).object("box")
    assert o.front == pytest.approx(front, abs=1e-9)
    # left is local +X: front turned clockwise (seen from above) by 90 degrees
    assert o.left == pytest.approx((front[1], -front[0]), abs=1e-9)
    assert isinstance(o.footprint, Rect)
    assert math.remainder(o.footprint.yaw - math.radians(yaw_deg), 2 * math.pi) \
        == pytest.approx(0.0, abs=1e-9)


def test_box_footprint_is_rect_with_half_extents(tmp_path: Path) -> None:
    s = trimesh.Scene()
    _node(s, "flat", _box(10, 3, 4), (20, 0, 30), 0)
    _node(s, "turned", _box(10, 3, 4), (-20, 1, 30), 90)
    scene = load_scene(_glb(tmp_path, s))
    flat, turned = scene.object("flat"), scene.object("turned")
    for o, centre in ((flat, (20, 30)), (turned, (-20, 30))):
        fp = o.footprint
        assert isinstance(fp, Rect)
        # half extents along the object's own left (+X) and front (+Z) axes
        assert fp.half == pytest.approx((5.0, 2.0))
        assert fp.center == pytest.approx(centre, abs=1e-9)
    assert (flat.y_min, flat.y_max) == pytest.approx((0.0, 3.0))
    assert (turned.y_min, turned.y_max) == pytest.approx((1.0, 4.0))
    # turned by 90 degrees, the long side runs along world Z
    c = turned.footprint.corners()
    assert np.ptp(c[:, 0]) == pytest.approx(4.0)
    assert np.ptp(c[:, 1]) == pytest.approx(10.0)
    assert turned.extent_along((1.0, 0.0)) == pytest.approx(2.0)
    assert turned.extent_along((0.0, 1.0)) == pytest.approx(5.0)


def test_vertical_cylinder_gets_a_circle(tmp_path: Path) -> None:
    s = trimesh.Scene()
    _node(s, "tower", _cylinder(4, 20), (12, 0, -7), 33)
    _node(s, "crate", _box(2, 2, 2), (-30, 0, 0))
    scene = load_scene(_glb(tmp_path, s))
    fp = scene.object("tower").footprint
    assert isinstance(fp, Circle)
    assert fp.center == pytest.approx((12, -7), abs=1e-6)
    assert fp.radius == pytest.approx(4.0, rel=1e-6)
    assert isinstance(scene.object("crate").footprint, Rect)


def _ring(n: int, r: float, phase: float = 0.0) -> np.ndarray:
    a = phase + 2 * math.pi * np.arange(n) / n
    pts = np.column_stack([r * np.cos(a), np.zeros(n), r * np.sin(a)])
    return np.vstack([pts, pts + [0, 5, 0]])


@pytest.mark.parametrize("points, yaw, expected", [
    (_ring(4, 1.0, math.pi / 4), 0.0, Rect),            # a square prism: box area 2 < circle pi
    (_ring(6, 1.0), 0.0, Circle),                       # hexagon: box 2 sqrt3 > circle pi
    (_ring(64, 1.0), 0.0, Circle),
    (_ring(64, 1.0), 0.7, Circle),
    (np.array([[0, 0, 0], [10, 0, 0], [10, 1, 1], [0, 1, 1]], float), 0.0, Rect),
])
def test_smaller_footprint_rule(points: np.ndarray, yaw: float, expected: type) -> None:
    """Algorithm 1: whichever of the object-aligned box and the vertical cylinder
    has the smaller ground area."""
    import shapely

    fp = footprint_of(points, yaw)
    assert isinstance(fp, expected)
    # independent areas: the box in the object's axes, the minimum bounding circle
    xz = points[:, [0, 2]]
    front = np.array([math.sin(yaw), math.cos(yaw)])
    left = np.array([math.cos(yaw), -math.sin(yaw)])
    box_area = np.ptp(xz @ left) * np.ptp(xz @ front)
    radius = shapely.minimum_bounding_radius(shapely.MultiPoint(xz))
    assert fp.area == pytest.approx(min(box_area, math.pi * radius ** 2), rel=1e-6)


# the terrain rule ---------------------------------------------------------------------

def test_terrain_by_extras(tmp_path: Path) -> None:
    s = trimesh.Scene()
    _node(s, "stage", _box(10, 10, 10), (0, 0, 0), kind="terrain")     # not flat, yet terrain
    _node(s, "ground_rock", _box(2, 2, 2), (20, 0, 0), kind="obstacle")  # extras beat the name
    _node(s, "crate", _box(2, 2, 2), (-20, 0, 0))
    scene = load_scene(_glb(tmp_path, s))
    assert _kinds(scene) == {"stage": "terrain", "ground_rock": "obstacle", "crate": "obstacle"}
    stage = scene.object("stage")
    assert stage.triangles is not None
    assert stage.triangles.shape == (12, 3, 3)
    crate = scene.object("crate").triangles       # obstacles keep theirs too: the surface model
    assert crate is not None
    assert crate.shape == (12, 3, 3)


def _with_node_extras(glb: bytes, extras: dict[str, dict]) -> bytes:
    """The GLB with ``extras`` set on the named nodes (trimesh writes mesh extras only)."""
    import json
    import struct

    n = struct.unpack_from("<I", glb, 12)[0]
    doc = json.loads(glb[20:20 + n])
    for node in doc["nodes"]:
        if node.get("name") in extras:
            node["extras"] = extras[node["name"]]
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    rest = glb[20 + n:]
    body = struct.pack("<II", len(text), 0x4E4F534A) + text + rest
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def test_node_extras_beat_mesh_extras(tmp_path: Path) -> None:
    s = trimesh.Scene()
    _node(s, "stage", _box(10, 10, 10), (0, 0, 0))
    _node(s, "rug", _box(4, 0.1, 2), (20, 0, 0), kind="terrain")
    _node(s, "crate", _box(2, 2, 2), (-20, 0, 0))
    path = tmp_path / "nodes.glb"
    path.write_bytes(_with_node_extras(s.export(file_type="glb"), {
        "stage": {"padlc_kind": "terrain"},
        "rug": {"padlc_kind": "obstacle", "padlc_front": "-x"}}))
    scene = load_scene(path)
    assert _kinds(scene) == {"stage": "terrain", "rug": "obstacle", "crate": "obstacle"}
    assert scene.object("rug").front == pytest.approx((-1.0, 0.0))


def test_terrain_by_name_pattern(tmp_path: Path) -> None:
    s = trimesh.Scene()
    # small cubes: neither flat nor wide, so only the name can make them terrain
    _node(s, "ground_patch", _box(2, 2, 2), (0, 0, 0))
    _node(s, "Ground2", _box(2, 2, 2), (5, 0, 0))        # patterns ignore case
    _node(s, "lawn_1", _box(2, 2, 2), (10, 0, 0))
    _node(s, "playground", _box(2, 2, 2), (15, 0, 0))    # 'ground*' anchors at the start
    _node(s, "tower", _box(2, 30, 2), (30, 0, 30))
    path = _glb(tmp_path, s)
    assert _kinds(load_scene(path)) == {"ground_patch": "terrain", "Ground2": "terrain",
                                        "lawn_1": "obstacle", "playground": "obstacle",
                                        "tower": "obstacle"}
    config = Config(scene=replace(SceneConfig(), terrain_patterns=("lawn*",)))
    assert _kinds(load_scene(path, config=config)) == {
        "ground_patch": "obstacle", "Ground2": "obstacle", "lawn_1": "terrain",
        "playground": "obstacle", "tower": "obstacle"}


def test_terrain_by_flat_and_wide_shape(tmp_path: Path) -> None:
    s = trimesh.Scene()
    _node(s, "slab", _box(100, 0.5, 100), (0, -0.5, 0))     # under the scene, thin, wide
    _node(s, "plate", _box(4, 0.05, 4), (10, 0, 10))        # flat but small
    _node(s, "tall", _box(5, 30, 5), (-20, 0, 20))
    _node(s, "wide_block", _box(60, 20, 60), (0, 0, 0))     # wide but not flat
    path = _glb(tmp_path, s)
    assert _kinds(load_scene(path)) == {"slab": "terrain", "plate": "obstacle",
                                        "tall": "obstacle", "wide_block": "obstacle"}
    # the ratios come from the config
    strict = Config(scene=replace(SceneConfig(), cover_ratio=1.01))
    assert load_scene(path, config=strict).object("slab").kind == "obstacle"
    lax = Config(scene=replace(SceneConfig(), flat_ratio=0.5))
    assert load_scene(path, config=lax).object("wide_block").kind == "terrain"


# other mesh formats ---------------------------------------------------------------------

def test_obj_objects_load_separately(tmp_path: Path) -> None:
    s = trimesh.Scene()
    for i, (x, z) in enumerate([(0, 0), (10, 0), (0, 10)]):
        m = _box(2, 3, 2)
        m.apply_translation([x, 0, z])
        s.add_geometry(m, node_name=f"crate{i}", geom_name=f"crate{i}")
    path = _write(tmp_path, "crates.obj", s.export(file_type="obj"))
    scene = load_scene(path)
    assert scene.names == ("crate0", "crate1", "crate2")
    assert [o.center for o in scene.objects] == [pytest.approx(c) for c in
                                                 [(0, 0), (10, 0), (0, 10)]]
    assert all(o.kind == "obstacle" and o.footprint.area == pytest.approx(4.0)
               for o in scene.objects)


@pytest.mark.parametrize("suffix", ["stl", "ply"])
def test_single_mesh_formats_load_one_object(tmp_path: Path, suffix: str) -> None:
    m = _box(2, 3, 4)
    m.apply_translation([5, 0, -5])
    path = tmp_path / f"thing.{suffix}"
    path.write_bytes(m.export(file_type=suffix))
    scene = load_scene(path)
    assert len(scene.objects) == 1
    o = scene.objects[0]
    assert o.kind == "obstacle"
    assert isinstance(o.footprint, Rect)
    assert o.footprint.half == pytest.approx((1.0, 2.0))
    assert o.center == pytest.approx((5.0, -5.0))
    assert (o.y_min, o.y_max) == pytest.approx((0.0, 3.0))


def test_z_up_scene_is_converted(tmp_path: Path) -> None:
    s = trimesh.Scene()
    tall = trimesh.creation.box(extents=[2, 4, 10])     # tall along +Z in a Z-up source
    tall.apply_translation([5, 3, 5])                   # base on z = 0, at (x 5, y 3)
    s.add_geometry(tall, node_name="pole", geom_name="pole")
    s.add_geometry(trimesh.creation.box(extents=[1, 1, 1]), node_name="cube", geom_name="cube")
    path = _glb(tmp_path, s)

    as_y = load_scene(path).object("pole")
    assert as_y.y_max - as_y.y_min == pytest.approx(4.0)

    z_up = Config(scene=replace(SceneConfig(), up="z"))
    pole = load_scene(path, config=z_up).object("pole")
    assert (pole.y_min, pole.y_max) == pytest.approx((0.0, 10.0))
    # (x, y, z) -> (x, z, -y): the source's y = 3 becomes world z = -3
    assert pole.center == pytest.approx((5.0, -3.0))
    corners = pole.footprint.corners() if isinstance(pole.footprint, Rect) else None
    assert corners is not None
    assert np.ptp(corners[:, 0]) == pytest.approx(2.0)
    assert np.ptp(corners[:, 1]) == pytest.approx(4.0)


# TOML scene descriptions -----------------------------------------------------------

SMALL_TOML = """\
[scene]
version = 1

[[object]]
name = "ground"
size = [100, 1, 100]
position = [0, -1, 0]
kind = "terrain"

[[object]]
name = "shed"
shape = "box"
size = [10, 6, 4]
position = [20, 0, 10]
yaw = 90

[[object]]
name = "silo"
shape = "cylinder"
radius = 3
height = 12
position = [-15, 0, 5]
scale = 2

[[object]]
name = "door"
size = [2, 2, 2]
position = [0, 0, 30]
front = "-z"
"""


def test_toml_scene(tmp_path: Path) -> None:
    scene = load_scene(_write(tmp_path, "farm.toml", SMALL_TOML), display="farm.toml")
    assert scene.names == ("ground", "shed", "silo", "door")
    assert _kinds(scene) == {"ground": "terrain", "shed": "obstacle", "silo": "obstacle",
                             "door": "obstacle"}
    ground = scene.object("ground")
    assert ground.triangles is not None
    assert (ground.y_min, ground.y_max) == pytest.approx((-1.0, 0.0))
    shed = scene.object("shed")
    assert shed.origin == "farm.toml:10"
    assert shed.front == pytest.approx((1.0, 0.0), abs=1e-12)
    assert isinstance(shed.footprint, Rect)
    assert shed.footprint.half == pytest.approx((5.0, 2.0))
    assert shed.center == pytest.approx((20.0, 10.0))
    silo = scene.object("silo")
    assert silo.footprint == Circle((-15.0, 5.0), 6.0)        # exact, scaled
    assert (silo.y_min, silo.y_max) == pytest.approx((0.0, 24.0))
    assert scene.object("door").front == pytest.approx((0.0, -1.0), abs=1e-12)


def test_toml_mesh_shape(tmp_path: Path) -> None:
    _box(4, 2, 2).export(str(tmp_path / "crate.stl"))
    path = _write(tmp_path, "s.toml", '[[object]]\nname = "crate"\nshape = "mesh"\n'
                  'file = "crate.stl"\nposition = [3, 0, 4]\nyaw = 90\n')
    o = load_scene(path).object("crate")
    assert isinstance(o.footprint, Rect)
    assert o.footprint.half == pytest.approx((2.0, 1.0))
    assert o.center == pytest.approx((3.0, 4.0))
    assert o.front == pytest.approx((1.0, 0.0), abs=1e-12)


def test_toml_error_names_file_and_object_line(tmp_path: Path) -> None:
    text = SMALL_TOML + '\n[[object]]\nname = "bad"\nsize = [1, 2]\n'
    path = _write(tmp_path, "farm.toml", text)
    line = _header_lines(text)[-1]
    with pytest.raises(SceneError) as exc:
        load_scene(path, display="farm.toml")
    msg = str(exc.value)
    assert msg.startswith(f"farm.toml:{line}: error: ")
    assert "'bad'" in msg
    assert "'size'" in msg
    # without a display name, the path as given
    with pytest.raises(SceneError) as exc:
        load_scene(path)
    assert str(exc.value).startswith(f"{path}:{line}:")


def test_toml_error_line_of_each_object(tmp_path: Path) -> None:
    """The n-th [[object]] is reported at its own header, also with comments and blanks."""
    text = ('# objects\n\n[[object]]\nname = "a"\nsize = [1, 1, 1]\n'
            '# a comment mentioning [[object]]\n\n  [[ object ]]  # spaced header\n'
            'name = "b"\nsize = [1, 1, 1]\n\n[[object]]\nname = "c"\nradius = 1\n'
            'shape = "cylinder"\n')
    path = _write(tmp_path, "s.toml", text)
    with pytest.raises(SceneError) as exc:
        load_scene(path, display="s.toml")
    # object 'c' (line 12) has no height
    assert str(exc.value).startswith("s.toml:12: error: object 'c': 'height'")


def test_invalid_toml_syntax_has_line(tmp_path: Path) -> None:
    path = _write(tmp_path, "s.toml", '[scene]\nversion = 1\n\n[[object]]\nname = "a\n')
    with pytest.raises(SceneError) as exc:
        load_scene(path, display="s.toml")
    msg = str(exc.value)
    assert msg.startswith("s.toml:5:")
    assert "invalid TOML" in msg
    assert "Traceback" not in msg


@pytest.mark.parametrize("body, words", [
    ('shape = "pyramid"\nsize = [1, 1, 1]', ["'shape'", "box, cylinder, mesh", "'pyramid'"]),
    ('kind = "water"\nsize = [1, 1, 1]', ["'kind'", "obstacle, terrain", "'water'"]),
    ('front = "up"\nsize = [1, 1, 1]', ["'front'", "+z"]),
    ('size = [1, 0, 1]', ["'size'", "positive"]),
    ('size = [1, 1, "x"]', ["'size'"]),
    ('size = [1, 1, 1]\nposition = [0, true, 0]', ["'position'"]),
    ('size = [1, 1, 1]\nyaw = "north"', ["'yaw'", "number"]),
    ('size = [1, 1, 1]\nscale = -2', ["'scale'", "positive"]),
    ('shape = "cylinder"\nradius = -1\nheight = 2', ["'radius'", "positive"]),
    ('shape = "cylinder"\nradius = 1', ["'height'"]),
    ('shape = "mesh"\nfile = "nothere.obj"', ["cannot load mesh", "nothere.obj"]),
    ('shape = "mesh"', ["'file'"]),
])
def test_toml_object_errors(tmp_path: Path, body: str, words: list[str]) -> None:
    path = _write(tmp_path, "s.toml", f'[scene]\nversion = 1\n\n[[object]]\nname = "thing"\n'
                  f'{body}\n')
    with pytest.raises(SceneError) as exc:
        load_scene(path, display="s.toml")
    msg = str(exc.value)
    assert msg.startswith("s.toml:4: error: object 'thing': ")
    for w in words:
        assert w in msg


@pytest.mark.parametrize("text, words", [
    ('[[object]]\nsize = [1, 1, 1]\n', ["'name'"]),
    ('[[object]]\nname = ""\nsize = [1, 1, 1]\n', ["'name'"]),
    ('object = 3\n', ["array of tables"]),
    ('object = [1, 2]\n', ["must be a table"]),
])
def test_toml_structure_errors(tmp_path: Path, text: str, words: list[str]) -> None:
    path = _write(tmp_path, "s.toml", text)
    with pytest.raises(SceneError) as exc:
        load_scene(path, display="s.toml")
    assert str(exc.value).startswith("s.toml")
    for w in words:
        assert w in str(exc.value)


def test_duplicate_names(tmp_path: Path) -> None:
    """A name used twice: the error is at the second use and names the line of the first."""
    text = ('[[object]]\nname = "a"\nsize = [1, 1, 1]\n[[object]]\nname = "b"\n'
            'size = [1, 1, 1]\n[[object]]\nname = "a"\nsize = [2, 2, 2]\n')
    with pytest.raises(SceneError) as exc:
        load_scene(_write(tmp_path, "s.toml", text), display="s.toml")
    msg = str(exc.value)
    assert msg.startswith("s.toml:8:9: error: object name 'a' is already used on line 2\n")
    assert ' 8 | name = "a"' in msg
    assert "unique" in msg


def test_duplicate_names_found_by_the_checker_too(tmp_path: Path) -> None:
    """object_names (what ``padlc check`` reads) reports the same error."""
    text = '[[object]]\nname = "a"\n\n[[object]]\nname = "a"\n'
    with pytest.raises(SceneError) as exc:
        object_names(_write(tmp_path, "s.toml", text), "s.toml")
    assert str(exc.value).startswith("s.toml:5:9: error: object name 'a' is already used on line 2")


def test_duplicate_names_in_inline_tables(tmp_path: Path) -> None:
    """Objects written as inline tables have no lines of their own: the error has none."""
    text = 'object = [{name = "a", size = [1, 1, 1]}, {name = "a", size = [1, 1, 1]}]\n'
    with pytest.raises(SceneError) as exc:
        load_scene(_write(tmp_path, "s.toml", text), display="s.toml")
    assert str(exc.value) == "s.toml: error: object names must be unique: 'a' is used twice"


@pytest.mark.parametrize("text, head, hint", [
    # a typo in an object, indented
    ('[scene]\nversion = 1\n\n[[object]]\nname = "a"\nsize = [1, 1, 1]\n  yaww = 45\n',
     "s.toml:7:3: error: object 'a': unknown key 'yaww'", "did you mean 'yaw'?"),
    # in the second object: its own line, not the first object's
    ('[[object]]\nname = "a"\nsize = [1, 1, 1]\n\n[[object]]\nname = "b"\nsize = [1, 1, 1]\n'
     'colour = "red"\n',
     "s.toml:8:1: error: object 'b': unknown key 'colour'", "the keys of an object are: name,"),
    # a quoted key
    ('[[object]]\nname = "a"\nsize = [1, 1, 1]\n"positon" = [0, 0, 0]\n',
     "s.toml:4:2: error: object 'a': unknown key 'positon'", "did you mean 'position'?"),
    # a sub-table of an object
    ('[[object]]\nname = "a"\nsize = [1, 1, 1]\n[object.extras]\nx = 1\n',
     "s.toml:4:9: error: object 'a': unknown key 'extras'", "the keys of an object are"),
    # before the object's name: the name is still known
    ('[[object]]\nshap = "box"\nname = "a"\nsize = [1, 1, 1]\n',
     "s.toml:2:1: error: object 'a': unknown key 'shap'", "did you mean 'shape'?"),
    # [scene] and the top level
    ('[scene]\nversoin = 1\n[[object]]\nname = "a"\nsize = [1, 1, 1]\n',
     "s.toml:2:1: error: unknown key 'versoin' in [scene]", "did you mean 'version'?"),
    ('[scenes]\nversion = 1\n',
     "s.toml:1:2: error: unknown table or key 'scenes'", "did you mean 'scene'?"),
    ('objects = 3\n',
     "s.toml:1:1: error: unknown table or key 'objects'", "did you mean 'object'?"),
    # an inline table has no line of its own: the file only
    ('object = [{name = "a", size = [1, 1, 1], yaww = 3}]\n',
     "s.toml: error: object 'a': unknown key 'yaww'", "did you mean 'yaw'?"),
])
def test_unknown_keys_are_errors(tmp_path: Path, text: str, head: str, hint: str) -> None:
    path = _write(tmp_path, "s.toml", text)
    for read in (lambda: load_scene(path, display="s.toml"), lambda: object_names(path, "s.toml")):
        with pytest.raises(SceneError) as exc:
            read()
        msg = str(exc.value)
        assert msg.splitlines()[0] == head
        assert f"hint: {hint}" in msg


def test_key_lines_ignore_look_alikes(tmp_path: Path) -> None:
    """A header or key mentioned in a comment or a string does not move the line."""
    text = ('# [[object]] in a comment\n[[object]]\nname = "yaww = 1"\nsize = [1, 1, 1]\n'
            '# yaww = 2\nyaww = 3\n')
    with pytest.raises(SceneError) as exc:
        load_scene(_write(tmp_path, "s.toml", text), display="s.toml")
    assert str(exc.value).startswith("s.toml:6:1: error: object 'yaww = 1': unknown key 'yaww'")


def test_every_documented_key_is_known(tmp_path: Path) -> None:
    """The example scenes and the golden ones use only known keys (they load)."""
    golden = sorted((ROOT / "tests" / "golden").rglob("*.toml"))
    for path in [ROOT / "examples" / "square.toml", *golden]:
        if path.name == "broken.toml":
            continue
        object_names(path)


@pytest.mark.parametrize("name, data", [
    ("missing.toml", None),
    ("missing.glb", None),
    ("scene.txt", b"hello"),
    ("bad.glb", b"not a glb file at all"),
    ("bad.gltf", b"{not json"),
    ("bad.obj", b"v 1 2\nf 1 2 3\n"),
    ("empty.obj", b""),
    ("bad.stl", b"solid x\n facet normal 0 0 1\n outer loop\n vertex 0 0 0\n endloop\nendsolid\n"),
    ("bad.ply", b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nend_header\n1\n"),
    ("latin1.toml", b'[[object]]\nname = "caf\xe9"\n'),
])
def test_bad_files_raise_scene_error(tmp_path: Path, name: str, data: bytes | None) -> None:
    path = tmp_path / name
    if data is not None:
        path.write_bytes(data)
    with pytest.raises(SceneError) as exc:
        load_scene(path, display=name)
    assert isinstance(exc.value, PadlcError)
    assert str(exc.value).startswith(f"{name}: error: ")
    if data is None:
        assert "no such scene file" in str(exc.value)


def test_huge_coordinates_raise_scene_error(tmp_path: Path) -> None:
    """Coordinates beyond MAX_COORD are refused at the object, saying the limit."""
    text = ('[[object]]\nname = "a"\nsize = [1, 1, 1]\nposition = [1e308, 0, 0]\n'
            '[[object]]\nname = "b"\nsize = [1, 1, 1]\nposition = [-1e308, 0, 0]\n')
    path = _write(tmp_path, "s.toml", text)
    with pytest.raises(SceneError) as exc:
        load_scene(path, display="s.toml")
    assert str(exc.value) == ("s.toml:1: error: object 'a': 'position' must be [x, y, z] with "
                              "numbers from -10000000 to 10000000, not 1e+308")


@pytest.mark.parametrize("body, value", [
    ("size = [1, 1, 1]\nposition = [0, 0, inf]", "inf"),
    ("size = [1, 1, 1]\nposition = [0, nan, 0]", "nan"),
    ("size = [20000000, 1, 1]", "20000000"),
    ("size = [1, 1, 1]\nyaw = 1e9", "1000000000"),
])
def test_coordinates_beyond_the_limit(tmp_path: Path, body: str, value: str) -> None:
    path = _write(tmp_path, "s.toml", f'[[object]]\nname = "a"\n{body}\n')
    with pytest.raises(SceneError) as exc:
        load_scene(path, display="s.toml")
    msg = str(exc.value)
    assert "from -10000000 to 10000000" in msg
    assert msg.endswith(f", not {value}")


# the example scenes ---------------------------------------------------------------------

EXPECTED_NODES = {
    "village.glb": {"ground", "plaza", "houseA", "houseB", "houseC", "tower", "well",
                    "tree1", "tree2", "tree3", "tree4", "tree5"},
    "courtyard.glb": {"floor", "wall_south_w", "wall_south_e", "wall_north", "wall_west",
                      "wall_east", "inner_1", "inner_2", "inner_3", "pillar_w", "pillar_e",
                      "fountain", "bench"},
}
EXPECTED_TERRAIN = {"village.glb": {"ground", "plaza"}, "courtyard.glb": {"floor"}}


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("examples")
    return {p.name: p for p in write_examples(folder)}


def test_examples_are_what_the_code_builds(built: dict[str, Path]) -> None:
    assert set(built) == set(EXAMPLES) == set(EXPECTED_NODES)
    for name, path in built.items():
        assert path.read_bytes() == (EXAMPLES_DIR / name).read_bytes(), \
            f"examples/{name} is stale: run python -m padlc.scene.examples examples/"


@pytest.mark.parametrize("name", sorted(EXPECTED_NODES))
def test_examples_load_in_trimesh(name: str) -> None:
    s: Any = trimesh.load(str(EXAMPLES_DIR / name), force="scene")
    assert set(s.graph.nodes_geometry) == EXPECTED_NODES[name]


@pytest.mark.parametrize("name", sorted(EXPECTED_NODES))
def test_examples_terrain_and_obstacles(name: str) -> None:
    scene = load_scene(EXAMPLES_DIR / name)
    assert set(scene.names) == EXPECTED_NODES[name]
    terrain = {o.name for o in scene.objects if o.kind == "terrain"}
    assert terrain == EXPECTED_TERRAIN[name]
    assert all(o.kind == "obstacle" for o in scene.objects if o.name not in terrain)


def test_village_example_axes() -> None:
    scene = load_scene(EXAMPLES_DIR / "village.glb")
    assert scene.object("houseA").front == pytest.approx((0.0, 1.0), abs=1e-6)
    assert scene.object("houseB").front == pytest.approx((1.0, 0.0), abs=1e-6)
    a = math.radians(200)
    assert scene.object("houseC").front == pytest.approx((math.sin(a), math.cos(a)), abs=1e-6)
    assert isinstance(scene.object("tower").footprint, Circle)
    assert isinstance(scene.object("well").footprint, Circle)
    assert isinstance(scene.object("houseA").footprint, Rect)


def test_square_toml_example() -> None:
    scene = load_scene(EXAMPLES_DIR / "square.toml")
    assert len(scene.objects) == 7
    assert scene.names == ("ground", "houseA", "houseB", "tower", "well", "tree1", "tree2")
    assert _kinds(scene)["ground"] == "terrain"
    assert sum(o.kind == "obstacle" for o in scene.objects) == 6
    assert scene.object("houseB").front == pytest.approx((1.0, 0.0), abs=1e-12)
    assert scene.object("tower").footprint == Circle((120.0, 190.0), 10.0)
    assert all(isinstance(o, SceneObject) for o in scene.objects)
