"""glTF export (``padlc render ... -o shot.glb|.gltf``): the file loads in pygltflib,
trimesh and Blender, and its joints move as padlc's own forward kinematics.

The joints' world positions are computed from the file alone by a small glTF
evaluator (tests/gltf_eval.py: node TRS composed down the hierarchy, the animation
sampled as the specification says) and compared with
:func:`padlc.motion.skeleton.world_transforms`.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from blender_env import bpy_python
from gltf_eval import Gltf, trs_matrix, world_matrices
from padlc import pipeline
from padlc.cli import cli
from padlc.export import write_gltf
from padlc.export.display import hex_rgb, srgb_to_linear
from padlc.motion.skeleton import qslerp, world_transforms
from shots import make_shot

ROOT = Path(__file__).resolve().parents[1]
BLENDER_SCRIPT = ROOT / "tests" / "blender" / "import_gltf.py"

STORY = """\
scene "square.toml".
fps 30.

character alice: human, height 30, width 4, arm 10.
character bob: human, height 30, width 5, arm 11.

walk, alice, 0-120, behind_of(houseA) close, target: in_front_of(tower) far, colour: "#ff8000", transparency: 0.25.
wave, bob, 0-60, on_right_of(well), object: well, repeat: 2, colour: red.
walk, bob, 61-150, here, target: in_front_of(houseB) close, colour: blue.
"""


# fixtures ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def shot(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    s = make_shot(tmp_path_factory.mktemp("shot"), STORY)
    tmp, story, planned, rendering, scene = s.tmp, s.story, s.planned, s.rendering, s.scene
    files = {}
    for suffix in (".glb", ".gltf"):
        files[suffix] = tmp / f"shot{suffix}"
        write_gltf(files[suffix], planned.document, rendering.motions, scene, story,
                   str(tmp / "shot.pcal"))
    return {"tmp": tmp, "rendering": rendering, "files": files, "doc": planned.document,
            "scene": scene}


# tests ---------------------------------------------------------------------------------

@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_loads_in_pygltflib_and_trimesh(shot: dict[str, Any], suffix: str) -> None:
    path = shot["files"][suffix]
    gf = Gltf(path)
    assert gf.g.asset.version == "2.0"
    assert len(gf.g.skins) == 2 and len(gf.g.animations) == 1
    if suffix == ".glb":
        assert path.read_bytes()[:4] == b"glTF"
    else:
        assert json.loads(path.read_text(encoding="utf-8"))["buffers"][0]["uri"].startswith(
            "data:application/octet-stream;base64,")
    loaded = trimesh.load(str(path))
    assert isinstance(loaded, trimesh.Scene)
    assert {"alice:body", "bob:body", "houseA", "ground"} <= set(loaded.geometry)
    for name in ("alice:body", "bob:body"):
        body = loaded.geometry[name]
        assert body.is_winding_consistent and body.volume > 0


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_joint_positions_equal_our_forward_kinematics(shot: dict[str, Any], suffix: str) -> None:
    gf = Gltf(shot["files"][suffix])
    doc = shot["doc"]
    worst = 0.0
    for name, motion in shot["rendering"].motions:
        skin = gf.g.skins[[s.name for s in gf.g.skins].index(f"{name}:skin")]
        assert len(skin.joints) == motion.skeleton.size          # one joint per BVH joint
        assert [gf.g.nodes[j].extras["bvh_joint"] for j in skin.joints] == \
            list(motion.skeleton.names)
        _, ours = world_transforms(motion.skeleton, motion.trans, motion.rot)
        height = doc.subject(name).body.height
        frames = sorted({0, 1, motion.frames // 3, motion.frames // 2, motion.frames - 1})
        for f in frames:
            world = world_matrices(gf, f / motion.fps)
            got = np.array([world[j][:3, 3] for j in skin.joints])
            err = float(np.abs(got - ours[f]).max())
            worst = max(worst, err / height)
            assert err <= 1e-4 * height, (name, f, err)
    assert worst < 1e-4


def test_linear_sampling_between_frames_is_our_interpolation(shot: dict[str, Any]) -> None:
    """Halfway between two frames the file gives the slerp of the joints' rotations
    and the lerp of the root: what a viewer playing it faster or slower shows."""
    gf = Gltf(shot["files"][".glb"])
    doc = shot["doc"]
    for name, motion in shot["rendering"].motions:
        skin = gf.g.skins[[s.name for s in gf.g.skins].index(f"{name}:skin")]
        height = doc.subject(name).body.height
        for f in (0, motion.frames // 2, motion.frames - 2):
            rot = qslerp(motion.rot[f], motion.rot[f + 1], 0.5)[None]
            trans = (0.5 * (motion.trans[f] + motion.trans[f + 1]))[None]
            _, ours = world_transforms(motion.skeleton, trans, rot)
            world = world_matrices(gf, (f + 0.5) / motion.fps)
            got = np.array([world[j][:3, 3] for j in skin.joints])
            assert np.abs(got - ours[0]).max() <= 1e-4 * height, (name, f)


def test_a_mesh_scene_is_written_as_loaded(tmp_path: Path) -> None:
    from padlc import pcal
    from padlc.scene.load import load_scene

    source = ROOT / "examples" / "village.glb"
    scene = load_scene(source)
    out = tmp_path / "scene.glb"
    write_gltf(out, pcal.Document(30.0, (), ()), [], scene)
    got = trimesh.load(str(out), force="scene")
    want = trimesh.load(str(source), force="scene")
    np.testing.assert_allclose(got.bounds, want.bounds, atol=1e-4)
    assert set(scene.names) <= set(got.geometry)


def test_body_is_bound_in_the_rest_pose(shot: dict[str, Any]) -> None:
    gf = Gltf(shot["files"][".glb"])
    for skin in gf.g.skins:
        ibm = gf.array(skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
        n = gf.g.nodes
        # with every joint at its rest TRS the inverse bind matrices undo the joints
        parents = gf.parents()
        for k, j in enumerate(skin.joints):
            m = np.eye(4)
            i: int | None = j
            chain = []
            while i is not None and i in skin.joints:
                chain.append(i)
                i = parents.get(i)
            for c in reversed(chain):
                m = m @ trs_matrix(np.array(n[c].translation), np.array(n[c].rotation),
                                np.ones(3))
            np.testing.assert_allclose(ibm[k] @ m, np.eye(4), atol=1e-4)
    prim = gf.g.meshes[gf.g.nodes[gf.node_named("alice:body")].mesh].primitives[0]
    w = gf.array(prim.attributes.WEIGHTS_0)
    j = gf.array(prim.attributes.JOINTS_0)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-6)
    assert ((w > 0).sum(axis=1) <= 4).all() and j.max() < len(gf.g.skins[0].joints)


def test_animation_frames_and_times(shot: dict[str, Any]) -> None:
    gf = Gltf(shot["files"][".glb"])
    doc = shot["doc"]
    anim = gf.g.animations[0]
    total = sum(m.skeleton.size + 1 for _, m in shot["rendering"].motions)
    joints = [ch for ch in anim.channels if ch.target.path != "pointer"]
    assert len(joints) == total          # a rotation per joint, the root's translation
    for s in (anim.samplers[ch.sampler] for ch in joints):
        times = gf.array(s.input)
        assert len(times) == doc.frame_count == len(gf.array(s.output))
        np.testing.assert_allclose(times, np.arange(doc.frame_count) / doc.fps, rtol=1e-6)


def _linear(colour: str) -> list[float]:
    return [srgb_to_linear(c) for c in hex_rgb(colour)]


def test_material_from_colour_and_transparency(shot: dict[str, Any]) -> None:
    gf = Gltf(shot["files"][".glb"])
    mats = {m.name: m for m in gf.g.materials}
    alice = mats["alice:material"]
    assert alice.alphaMode == "BLEND"
    np.testing.assert_allclose(alice.pbrMetallicRoughness.baseColorFactor,
                               [*_linear("#ff8000"), 0.75], atol=1e-6)
    bob = mats["bob:material"]                   # red, then blue: the first, and both recorded
    assert bob.alphaMode == "OPAQUE"
    np.testing.assert_allclose(bob.pbrMetallicRoughness.baseColorFactor,
                               [*_linear("#ff0000"), 1.0], atol=1e-6)
    extras = gf.g.nodes[gf.node_named("bob")].extras["padlc"]
    assert [s.get("colour") for s in extras["statements"]] == ["#ff0000", "#0000ff"]
    assert [s["line"] for s in extras["statements"]] == [8, 9]
    assert [s["frames"] for s in extras["statements"]] == [[0, 60], [61, 150]]
    assert extras["frames"] == [0, shot["doc"].frame_count - 1]
    assert isinstance(extras["joins"], list)
    # bob's colour changes with his statement: animated (KHR_animation_pointer), red
    # to the last frame of the wave, blue from the walk's first; alice's is constant
    assert "KHR_animation_pointer" in gf.g.extensionsUsed
    assert "KHR_animation_pointer" not in (gf.g.extensionsRequired or [])
    ptr = {ch.target.extensions["KHR_animation_pointer"]["pointer"]: ch
           for a in gf.g.animations for ch in a.channels if ch.target.path == "pointer"}
    bob_k = [m.name for m in gf.g.materials].index("bob:material")
    assert set(ptr) == {f"/materials/{bob_k}/pbrMetallicRoughness/baseColorFactor"}
    sampler = gf.g.animations[0].samplers[next(iter(ptr.values())).sampler]
    times, values = gf.array(sampler.input), gf.array(sampler.output)
    fps = shot["doc"].fps
    np.testing.assert_allclose(times, np.array([0, 60, 61]) / fps, rtol=1e-6)
    np.testing.assert_allclose(values, [[*_linear("#ff0000"), 1.0], [*_linear("#ff0000"), 1.0],
                                        [*_linear("#0000ff"), 1.0]], atol=1e-6)


def test_scene_meshes_as_loaded(shot: dict[str, Any]) -> None:
    gf = Gltf(shot["files"][".glb"])
    scene = gf.g.nodes[gf.node_named("scene")]
    names = {gf.g.nodes[c].name for c in scene.children}
    assert names == {"ground", "houseA", "houseB", "tower", "well", "tree1", "tree2"}
    house = gf.g.nodes[gf.node_named("houseA")]
    pos = gf.g.accessors[gf.g.meshes[house.mesh].primitives[0].attributes.POSITION]
    # square.toml: a 40 x 30 x 30 box on (60, 0, 60), in the scene's units, +Y up
    np.testing.assert_allclose(pos.min, [40, 0, 45], atol=1e-4)
    np.testing.assert_allclose(pos.max, [80, 30, 75], atol=1e-4)


def test_cli_render_writes_one_gltf(shot: dict[str, Any]) -> None:
    tmp = shot["tmp"]
    for suffix in (".glb", ".gltf"):
        out = tmp / f"cli{suffix}"
        r = CliRunner().invoke(cli, ["render", str(tmp / "shot.pcal"), "-o", str(out)],
                               catch_exceptions=False)
        assert r.exit_code == 0, r.output
        assert f"wrote {out}" in r.output
        assert len(Gltf(out).g.skins) == 2
    assert not list(tmp.glob("cli*.bvh")) and not list(tmp.glob("*.padlc.json"))


def test_cli_gltf_output_must_not_be_an_input(shot: dict[str, Any]) -> None:
    tmp = shot["tmp"]
    pcal = tmp / "named.glb"
    pcal.write_bytes((tmp / "shot.pcal").read_bytes())
    r = CliRunner().invoke(cli, ["render", str(pcal), "-o", str(pcal)])
    assert r.exit_code == 1, r.output


def test_cli_gltf_output_must_not_replace_the_scene(tmp_path: Path) -> None:
    for name in ("village.padl", "village.glb"):
        (tmp_path / name).write_bytes((ROOT / "examples" / name).read_bytes())
    pipeline.write_plan(pipeline.compile_story(pipeline.read_story(tmp_path / "village.padl")),
                        tmp_path / "village.pcal")
    before = (tmp_path / "village.glb").read_bytes()
    r = CliRunner().invoke(cli, ["render", str(tmp_path / "village.pcal"), "-o",
                                 str(tmp_path / "village.glb")])
    assert r.exit_code == 1, r.output
    assert "scene" in r.output
    assert (tmp_path / "village.glb").read_bytes() == before


# the Khronos glTF validator (npm's gltf-validator), where it is installed --------------

_VALIDATE_JS = """
const v = require('gltf-validator'); const fs = require('fs'); const p = process.argv[1];
const run = p.endsWith('.glb') ? v.validateBytes(new Uint8Array(fs.readFileSync(p)))
                               : v.validateString(fs.readFileSync(p, 'utf8'));
run.then((r) => console.log(JSON.stringify(r.issues)));
"""


def _validator() -> tuple[str, str]:
    """``node`` and the folder holding ``node_modules/gltf-validator``: the one named by
    ``PADLC_GLTF_VALIDATOR``, else ``.gltf-validator`` at the top of the checkout
    (``npm install --prefix .gltf-validator gltf-validator``); skips without them."""
    node = shutil.which("node")
    folder = Path(os.environ.get("PADLC_GLTF_VALIDATOR") or ROOT / ".gltf-validator")
    if node is None or not (folder / "node_modules" / "gltf-validator").is_dir():
        pytest.skip("the Khronos glTF validator is not installed: "
                    "'npm install --prefix .gltf-validator gltf-validator' "
                    "or set PADLC_GLTF_VALIDATOR")
    return node, str(folder / "node_modules")


@pytest.mark.slow
@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_khronos_validator_finds_no_errors_nor_warnings(shot: dict[str, Any],
                                                        suffix: str) -> None:
    node, modules = _validator()
    r = subprocess.run([node, "-e", _VALIDATE_JS, str(shot["files"][suffix])],
                       capture_output=True, text=True, timeout=120, check=False,
                       env={**os.environ, "NODE_PATH": modules})
    assert r.returncode == 0, r.stderr[-2000:]
    issues = json.loads(r.stdout)
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"][:5]


# Blender as the client (the rule of tests/test_blender.py) -----------------------------



@pytest.mark.slow
def test_blender_imports_the_glb(shot: dict[str, Any]) -> None:
    doc = shot["doc"]
    frames = sorted({0, 1, doc.frame_count // 3, doc.frame_count // 2, doc.frame_count - 1})
    out = shot["tmp"] / "blender.json"
    r = subprocess.run([bpy_python(), str(BLENDER_SCRIPT), str(shot["files"][".glb"]),
                        repr(doc.fps), json.dumps(frames), str(out)],
                       capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    got = json.loads(out.read_text(encoding="utf-8"))
    assert abs(got["fps"] - doc.fps) < 1e-3 * doc.fps
    assert {"alice:body", "bob:body", "houseA"} <= set(got["meshes"])
    for name, motion in shot["rendering"].motions:
        arm = got["armatures"][name]
        assert arm["frame_range"] == [0, motion.frames - 1]
        index = {f"{name}:{n}": k for k, n in enumerate(motion.skeleton.names)}
        assert sorted(arm["bones"]) == sorted(index)
        _, ours = world_transforms(motion.skeleton, motion.trans, motion.rot)
        height = doc.subject(name).body.height
        for f in frames:
            pts = np.array(arm["positions"][str(f)])            # Blender axes: (x, -z, y)
            gltf_axes = np.stack([pts[:, 0], pts[:, 2], -pts[:, 1]], axis=1)
            mine = ours[f, [index[b] for b in arm["bones"]]]
            err = float(np.abs(gltf_axes - mine).max())
            assert err <= 1e-4 * height, (name, f, err)
    colour = got["base_colours"]["alice:material"]
    np.testing.assert_allclose(colour, [*_linear("#ff8000"), 0.75], atol=1e-4)
    # the animated colour reaches Blender's material: bob red while waving, then blue
    at = got["base_colours_at"]
    np.testing.assert_allclose(at["1"]["bob:material"][:3], _linear("#ff0000"), atol=1e-4)
    late = str(frames[-1])
    np.testing.assert_allclose(at[late]["bob:material"][:3], _linear("#0000ff"), atol=1e-4)


# normals -------------------------------------------------------------------------------

@pytest.mark.filterwarnings("ignore:pygltf.utils.validator is a provisional:UserWarning")
def test_pygltflib_structural_check(shot: dict[str, Any]) -> None:
    """pygltflib's validator (accessors, buffer views, meshes, animation channels)
    accepts both files; every primitive has a NORMAL accessor beside its POSITION."""
    from pygltflib.validator import validate

    for suffix in (".glb", ".gltf"):
        gf = Gltf(shot["files"][suffix])
        validate(gf.g)
        for mesh in gf.g.meshes:
            for prim in mesh.primitives:
                pos, nor = prim.attributes.POSITION, prim.attributes.NORMAL
                assert nor is not None, mesh.name
                acc = gf.g.accessors[nor]
                assert (acc.type, acc.componentType) == ("VEC3", 5126)
                assert acc.count == gf.g.accessors[pos].count


def test_body_normals_are_unit_and_outward(shot: dict[str, Any]) -> None:
    """The body's normals in the file are its capsules' (:func:`capsule`): unit, and
    pointing away from the bone's axis."""
    from padlc.export.body import body_mesh, capsule

    a, b = np.array([1.0, 2.0, 3.0]), np.array([4.0, -1.0, 5.0])
    verts, faces, _, normals = capsule(a, b, 0.5)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
    u = (b - a) / np.linalg.norm(b - a)
    axis = a + np.clip((verts - a) @ u, 0.0, np.linalg.norm(b - a))[:, None] * u
    assert (np.einsum("ij,ij->i", normals, verts - axis) > 0).all()
    # the vertex normal agrees with every face around it (winding and normal agree)
    t = verts[faces]
    fn = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    assert (np.einsum("ijk,ik->ij", normals[faces], fn) > 0).all()
    gf = Gltf(shot["files"][".glb"])
    for name, motion in shot["rendering"].motions:
        prim = gf.g.meshes[gf.g.nodes[gf.node_named(f"{name}:body")].mesh].primitives[0]
        got = gf.array(prim.attributes.NORMAL)
        np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-6)
        body = body_mesh(motion.skeleton, shot["doc"].subject(name).body.height)
        np.testing.assert_array_equal(got, body.normals)
        pos = gf.array(prim.attributes.POSITION)
        t = pos[gf.array(prim.indices).reshape(-1, 3)]
        fn = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        corner = got[gf.array(prim.indices).reshape(-1, 3)]
        assert (np.einsum("ijk,ik->ij", corner, fn) > 0).all()


def test_scene_normals_are_flat_on_boxes_and_round_on_cylinders(shot: dict[str, Any]) -> None:
    """A box shades flat (a vertex per face corner direction: its six face normals),
    a cylinder round (its sides' normals radial), and every normal is unit and on
    the outer side of the faces around it."""
    gf = Gltf(shot["files"][".glb"])
    scene = gf.g.nodes[gf.node_named("scene")]
    for c in scene.children:
        node = gf.g.nodes[c]
        prim = gf.g.meshes[node.mesh].primitives[0]
        pos, nor = gf.array(prim.attributes.POSITION), gf.array(prim.attributes.NORMAL)
        idx = gf.array(prim.indices).reshape(-1, 3)
        np.testing.assert_allclose(np.linalg.norm(nor, axis=1), 1.0, atol=1e-6)
        t = pos[idx].astype(np.float64)
        fn = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        fn /= np.linalg.norm(fn, axis=1, keepdims=True)
        assert (np.einsum("ijk,ik->ij", nor[idx], fn) > 0.8).all(), node.name
        centre = (pos.min(axis=0) + pos.max(axis=0)) / 2
        assert (np.einsum("ij,ij->i", nor, pos - centre) > 0).all(), node.name  # convex
        if node.name == "houseA":                                     # square.toml: a box
            assert len(pos) == 24
            assert sorted(map(tuple, np.unique(np.round(nor), axis=0))) == \
                sorted(map(tuple, np.concatenate([np.eye(3), -np.eye(3)])))
        if node.name == "tower":                                      # a cylinder
            side = np.abs(nor[:, 1]) < 1e-6
            radial = (pos - centre)[side][:, [0, 2]]
            radial /= np.linalg.norm(radial, axis=1, keepdims=True)
            np.testing.assert_allclose(nor[side][:, [0, 2]], radial, atol=1e-5)


def test_shading_splits_only_at_sharp_edges() -> None:
    from padlc.export.shapes import CIRCLE_SIDES, prism, shade, shade_many

    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    ang = np.arange(CIRCLE_SIDES) * (2 * np.pi / CIRCLE_SIDES)
    circle = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    box, cyl = (prism(o, 0.0, 3.0) for o in (square, circle))
    v, f, n = shade(box).split()
    assert (len(v), len(f)) == (24, 12)               # 8 corners, 3 faces each
    v, f, n = shade(cyl).split()
    assert len(v) == 4 * CIRCLE_SIDES                 # rims split from the sides, sides smooth
    # one pass over many meshes gives each mesh's own result
    many = shade_many([box, cyl, box])
    for got, want in zip(many, [shade(box), shade(cyl), shade(box)], strict=True):
        np.testing.assert_array_equal(got.groups, want.groups)
        np.testing.assert_array_equal(got.corner_normals, want.corner_normals)
    # a terrain-like sheet: no edge sharper than the crease, every corner of a vertex alike
    xs, zs = np.meshgrid(np.arange(5.0), np.arange(5.0))
    pts = np.stack([xs.ravel(), 0.1 * np.sin(xs.ravel()), zs.ravel()], axis=1)
    quads = [(r * 5 + c, (r + 1) * 5 + c, r * 5 + c + 1) for r in range(4) for c in range(4)]
    quads += [(r * 5 + c + 1, (r + 1) * 5 + c, (r + 1) * 5 + c + 1)
              for r in range(4) for c in range(4)]
    sheet = shade((pts, np.array(quads)))
    v, _, n = sheet.split()
    assert len(v) == len(pts) and (n[:, 1] > 0.9).all()


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_write_is_atomic(shot: dict[str, Any], tmp_path: Path, suffix: str,
                         monkeypatch: pytest.MonkeyPatch) -> None:
    """A temporary file beside the target renamed over it: a failure while building
    (here, in the normals) leaves the old file and no temporary."""
    from padlc.export import gltf as gltf_export

    doc, motions = shot["doc"], shot["rendering"].motions
    out = tmp_path / f"out{suffix}"
    out.write_bytes(b"old")
    write_gltf(out, doc, motions[:1])
    before = out.read_bytes()
    assert before != b"old" and len(Gltf(out).g.skins) == 1

    def broken(*args: Any, **kwargs: Any) -> None:
        raise RuntimeError("boom")

    monkeypatch.setattr(gltf_export, "shade_many", broken)
    with pytest.raises(RuntimeError):
        write_gltf(out, doc, motions, shot["scene"])
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]


def test_unique_points_merges_equal_corners() -> None:
    from padlc.export.shapes import unique_points

    pts = np.random.default_rng(1).integers(0, 4, (2000, 3)).astype(np.float64)
    verts, inverse = unique_points(pts)
    want = np.unique(pts, axis=0)
    np.testing.assert_array_equal(verts, want)
    np.testing.assert_array_equal(verts[inverse], pts)
