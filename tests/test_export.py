"""glTF export (``padlc render ... -o shot.glb|.gltf``): the file loads in pygltflib,
trimesh and Blender, and its joints move as padlc's own forward kinematics.

The joints' world positions are computed from the file alone by a small glTF
evaluator (node TRS composed down the hierarchy, LINEAR sampling of the
animation) and compared with :func:`padlc.motion.skeleton.world_transforms`.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pygltflib
import pytest
import trimesh
from click.testing import CliRunner

from blender_env import bpy_python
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


# a small glTF evaluator ----------------------------------------------------------------

_DTYPES = {5126: np.float32, 5125: np.uint32, 5123: np.uint16, 5121: np.uint8}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


class Gltf:
    """A glTF file read with pygltflib, with its accessors as numpy arrays."""

    def __init__(self, path: Path) -> None:
        self.g = pygltflib.GLTF2().load(str(path))
        uri = self.g.buffers[0].uri
        self.blob = (self.g.binary_blob() if uri is None
                     else base64.b64decode(uri.split(",", 1)[1]))

    def array(self, index: int) -> np.ndarray:
        acc = self.g.accessors[index]
        view = self.g.bufferViews[acc.bufferView]
        start = (view.byteOffset or 0) + (acc.byteOffset or 0)
        n = _WIDTH[acc.type]
        a = np.frombuffer(self.blob, _DTYPES[acc.componentType], acc.count * n, start)
        return a.reshape(acc.count, n) if n > 1 else a

    def node_named(self, name: str) -> int:
        return next(i for i, n in enumerate(self.g.nodes) if n.name == name)

    def parents(self) -> dict[int, int]:
        return {c: i for i, n in enumerate(self.g.nodes) for c in (n.children or [])}

    def channels(self) -> dict[tuple[int, str], tuple[np.ndarray, np.ndarray]]:
        out = {}
        anim = self.g.animations[0]
        for ch in anim.channels:
            if ch.target.path == "pointer":          # a material's (KHR_animation_pointer)
                continue
            s = anim.samplers[ch.sampler]
            assert s.interpolation == "LINEAR"
            out[(ch.target.node, ch.target.path)] = (self.array(s.input), self.array(s.output))
        return out


def _sample(times: np.ndarray, values: np.ndarray, t: float, rotation: bool) -> np.ndarray:
    """glTF LINEAR sampling at time ``t``: lerp, or slerp for rotations (x, y, z, w)."""
    k = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1))
    if k == len(times) - 1 or t <= times[0]:
        return values[k].astype(np.float64)
    u = (t - times[k]) / (times[k + 1] - times[k])
    a, b = values[k].astype(np.float64), values[k + 1].astype(np.float64)
    if not rotation:
        return a + u * (b - a)
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    if np.dot(a, b) < 0:
        b = -b
    th = np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))
    if th < 1e-4:                   # nearly equal (float32 keys): the chord is the arc
        q = a + u * (b - a)
        return q / np.linalg.norm(q)
    return (np.sin((1 - u) * th) * a + np.sin(u * th) * b) / np.sin(th)


def _matrix(t: np.ndarray, q: np.ndarray, s: np.ndarray) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = r * s
    m[:3, 3] = t
    return m


def world_matrices(gf: Gltf, t: float) -> dict[int, np.ndarray]:
    """Every node's world matrix at time ``t``."""
    chans = gf.channels()
    parents = gf.parents()
    local = {}
    for i, n in enumerate(gf.g.nodes):
        tr = np.array(n.translation or [0.0, 0.0, 0.0])
        rot = np.array(n.rotation or [0.0, 0.0, 0.0, 1.0])
        sc = np.array(n.scale or [1.0, 1.0, 1.0])
        if (i, "translation") in chans:
            tr = _sample(*chans[(i, "translation")], t, rotation=False)
        if (i, "rotation") in chans:
            rot = _sample(*chans[(i, "rotation")], t, rotation=True)
        local[i] = _matrix(tr, rot, sc)
    world: dict[int, np.ndarray] = {}

    def of(i: int) -> np.ndarray:
        if i not in world:
            p = parents.get(i)
            world[i] = local[i] if p is None else of(p) @ local[i]
        return world[i]

    for i in range(len(gf.g.nodes)):
        of(i)
    return world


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
    return {"tmp": tmp, "rendering": rendering, "files": files, "doc": planned.document}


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
                m = m @ _matrix(np.array(n[c].translation), np.array(n[c].rotation),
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


def test_unique_points_merges_equal_corners() -> None:
    from padlc.export.shapes import unique_points

    pts = np.random.default_rng(1).integers(0, 4, (2000, 3)).astype(np.float64)
    verts, inverse = unique_points(pts)
    want = np.unique(pts, axis=0)
    np.testing.assert_array_equal(verts, want)
    np.testing.assert_array_equal(verts[inverse], pts)
