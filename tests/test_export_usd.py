"""USD export (``padlc render ... -o shot.usda|.usdc|.usd``): usd-core opens the stage,
UsdSkel moves the joints as padlc's own forward kinematics, and Blender imports it.

The joints' world positions are computed by UsdSkel from the file alone
(``UsdSkel.Cache`` -> ``SkeletonQuery.ComputeJointWorldTransforms``) and compared with
:func:`padlc.motion.skeleton.world_transforms` of the rendered motion.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from blender_env import bpy_python
from padlc import pcal
from padlc.errors import InputError
from padlc.export import usd as usd_export
from padlc.export import write_usd
from padlc.export.body import rest_positions
from padlc.export.display import display_of, hex_rgb, srgb_to_linear
from padlc.motion.skeleton import Skeleton, qrot, qslerp, world_transforms
from shots import make_shot

Usd = pytest.importorskip("pxr.Usd")
from pxr import UsdGeom, UsdShade, UsdSkel  # noqa: E402  (after the skip)

ROOT = Path(__file__).resolve().parents[1]
BLENDER_SCRIPT = ROOT / "tests" / "blender" / "import_usd.py"
SUFFIXES = (".usda", ".usdc", ".usd")

# a short shot (71 frames): bob's colour changes between his statements
STORY = """\
scene "square.toml".
fps 30.

character alice: human, height 30, width 4, arm 10.
character bob: human, height 30, width 5, arm 11.

walk, alice, 0-60, behind_of(houseA) close, target: in_front_of(tower) far, colour: "#ff8000", transparency: 0.25.
wave, bob, 0-30, on_right_of(well), object: well, repeat: 2, colour: red.
walk, bob, 31-70, here, target: in_front_of(houseB) close, colour: blue.
"""


def _linear(colour: str) -> list[float]:
    return [srgb_to_linear(c) for c in hex_rgb(colour)]


@pytest.fixture(scope="module")
def shot(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    s = make_shot(tmp_path_factory.mktemp("usdshot"), STORY)
    tmp, story, planned, rendering, scene = s.tmp, s.story, s.planned, s.rendering, s.scene
    files = {}
    for suffix in SUFFIXES:
        files[suffix] = tmp / f"shot{suffix}"
        n = write_usd(files[suffix], planned.document, rendering.motions, scene, story,
                      str(tmp / "shot.pcal"))
        assert n == files[suffix].stat().st_size
    return {"tmp": tmp, "rendering": rendering, "files": files, "doc": planned.document,
            "scene": scene, "story": story}


def _skeleton_query(stage: Any, name: str) -> Any:
    root = UsdSkel.Root(stage.GetPrimAtPath(f"/shot/characters/{name}"))
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.PrimDefaultPredicate)
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(f"/shot/characters/{name}/{name}_skeleton"))
    query = cache.GetSkelQuery(skel)
    assert query  # a valid query is true
    return query


def _world_positions(query: Any, time: float) -> np.ndarray:
    xf = np.array(query.ComputeJointWorldTransforms(UsdGeom.XformCache(time)))
    return xf[:, 3, :3]                 # row vectors: the translation is the last row


def _frames(n: int) -> list[int]:
    return sorted({0, 1, n // 3, n // 2, n - 1})


# the stage -----------------------------------------------------------------------------

@pytest.mark.parametrize("suffix", SUFFIXES)
def test_stage_opens_with_the_shot_metadata(shot: dict[str, Any], suffix: str) -> None:
    path = shot["files"][suffix]
    head = path.read_bytes()[:8]
    assert head == (b"#usda 1." if suffix == ".usda" else b"PXR-USDC")   # .usd: binary
    stage = Usd.Stage.Open(str(path))
    doc = shot["doc"]
    assert stage.GetTimeCodesPerSecond() == stage.GetFramesPerSecond() == doc.fps
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, doc.frame_count - 1)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().GetPath() == "/shot"
    data = stage.GetRootLayer().customLayerData["padlc"]
    assert data["pcal"] == str(shot["tmp"] / "shot.pcal")
    assert data["story"] == shot["story"].source.name
    bob = stage.GetPrimAtPath("/shot/characters/bob").GetCustomDataByKey("padlc")
    assert bob["subject"] == "bob" and list(bob["frames"]) == [0, doc.frame_count - 1]
    recs = json.loads(bob["statements"])
    assert [r.get("colour") for r in recs] == ["#ff0000", "#0000ff"]
    assert [r["frames"] for r in recs] == [[0, 30], [31, 70]]


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_joint_positions_equal_our_forward_kinematics(shot: dict[str, Any], suffix: str) -> None:
    stage = Usd.Stage.Open(str(shot["files"][suffix]))
    doc = shot["doc"]
    for name, motion in shot["rendering"].motions:
        query = _skeleton_query(stage, name)
        skel = UsdSkel.Skeleton(stage.GetPrimAtPath(f"/shot/characters/{name}/{name}_skeleton"))
        assert list(skel.GetJointNamesAttr().Get()) == list(motion.skeleton.names)
        anim = query.GetAnimQuery()
        times = anim.GetJointTransformTimeSamples()
        assert list(times) == list(range(motion.frames))       # a sample per frame
        _, ours = world_transforms(motion.skeleton, motion.trans, motion.rot)
        height = doc.subject(name).body.height
        for f in _frames(motion.frames):
            got = _world_positions(query, float(f))
            err = float(np.abs(got - ours[f]).max())
            assert err <= 1e-4 * height, (name, f, err)
            # SkelRoot and Skeleton are not transformed: skeleton space is world space
            skel_space = np.array(query.ComputeJointSkelTransforms(float(f)))[:, 3, :3]
            np.testing.assert_allclose(skel_space, got, atol=1e-5 * height)


def test_sampling_between_frames_is_our_interpolation(shot: dict[str, Any]) -> None:
    """Halfway between two frames UsdSkel gives the slerp of the joints' rotations and
    the lerp of their translations."""
    stage = Usd.Stage.Open(str(shot["files"][".usdc"]))
    doc = shot["doc"]
    for name, motion in shot["rendering"].motions:
        query = _skeleton_query(stage, name)
        height = doc.subject(name).body.height
        for f in (0, motion.frames // 2, motion.frames - 2):
            rot = qslerp(motion.rot[f], motion.rot[f + 1], 0.5)[None]
            trans = (0.5 * (motion.trans[f] + motion.trans[f + 1]))[None]
            _, ours = world_transforms(motion.skeleton, trans, rot)
            got = _world_positions(query, f + 0.5)
            assert np.abs(got - ours[0]).max() <= 1e-4 * height, (name, f)


def test_body_is_bound_and_skins_with_the_joints(shot: dict[str, Any]) -> None:
    """UsdSkel's skinning of the body: every vertex moves rigidly with its joint where
    it has one joint (weight 1), i.e. the bind transforms are the rest pose."""
    stage = Usd.Stage.Open(str(shot["files"][".usdc"]))
    for name, motion in shot["rendering"].motions:
        root = UsdSkel.Root(stage.GetPrimAtPath(f"/shot/characters/{name}"))
        cache = UsdSkel.Cache()
        cache.Populate(root, Usd.PrimDefaultPredicate)
        (binding,) = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
        (target,) = binding.GetSkinningTargets()
        assert target.GetPrim().GetPath() == f"/shot/characters/{name}/{name}_body"
        assert target.HasJointInfluences() and target.GetNumInfluencesPerComponent() == 4
        indices, weights = (np.array(a).reshape(-1, 4) for a in target.ComputeJointInfluences())
        np.testing.assert_allclose(weights.sum(axis=1), 1.0, atol=1e-6)
        assert indices.max() < motion.skeleton.size
        query = binding.GetSkeleton()
        skel_query = cache.GetSkelQuery(query)
        bind = np.array(skel_query.GetJointWorldBindTransforms())
        np.testing.assert_allclose(bind[:, 3, :3], rest_positions(motion.skeleton), atol=1e-9)
        mesh = UsdGeom.Mesh(target.GetPrim())
        rest = np.array(mesh.GetPointsAttr().Get())
        f = motion.frames // 2
        xforms = skel_query.ComputeSkinningTransforms(float(f))
        points = mesh.GetPointsAttr().Get()
        assert target.ComputeSkinnedPoints(xforms, points, float(f))
        skinned = np.array(points)
        wq, wp = world_transforms(motion.skeleton, motion.trans[f:f + 1], motion.rot[f:f + 1])
        rigid = weights[:, 0] == 1.0
        j = indices[rigid, 0]
        want = wp[0, j] + qrot(wq[0, j], rest[rigid] - rest_positions(motion.skeleton)[j])
        height = shot["doc"].subject(name).body.height
        assert rigid.sum() > 100
        assert np.abs(skinned[rigid] - want).max() <= 1e-4 * height


def test_material_from_colour_and_transparency(shot: dict[str, Any]) -> None:
    stage = Usd.Stage.Open(str(shot["files"][".usda"]))

    def surface(name: str) -> Any:
        body = stage.GetPrimAtPath(f"/shot/characters/{name}/{name}_body")
        mat, _ = UsdShade.MaterialBindingAPI(body).ComputeBoundMaterial()
        assert mat.GetPath() == f"/shot/materials/{name}_material"
        shader = mat.ComputeSurfaceSource()[0]
        assert shader.GetIdAttr().Get() == "UsdPreviewSurface"
        return shader

    alice = surface("alice")
    np.testing.assert_allclose(alice.GetInput("diffuseColor").Get(), _linear("#ff8000"),
                               atol=1e-6)
    assert alice.GetInput("opacity").Get() == pytest.approx(0.75)
    assert alice.GetInput("diffuseColor").GetAttr().GetNumTimeSamples() == 0
    bob = surface("bob")                    # red for the wave (0-30), blue for the walk
    colour = bob.GetInput("diffuseColor")
    np.testing.assert_allclose(colour.Get(), _linear("#ff0000"), atol=1e-6)   # the default
    for frame, want in ((0, "#ff0000"), (30, "#ff0000"), (31, "#0000ff"), (70, "#0000ff")):
        np.testing.assert_allclose(colour.Get(float(frame)), _linear(want), atol=1e-6)
    assert bob.GetInput("opacity").Get(40.0) == 1.0
    assert bob.GetInput("opacity").GetAttr().GetNumTimeSamples() == 0


def test_scene_meshes_as_loaded(shot: dict[str, Any]) -> None:
    stage = Usd.Stage.Open(str(shot["files"][".usdc"]))
    scene = stage.GetPrimAtPath("/shot/scene")
    names = {p.GetName() for p in scene.GetChildren()}
    assert names == {"ground", "houseA", "houseB", "tower", "well", "tree1", "tree2"}
    house = UsdGeom.Mesh(stage.GetPrimAtPath("/shot/scene/houseA"))
    pts = np.array(house.GetPointsAttr().Get())
    # square.toml: a 40 x 30 x 30 box on (60, 0, 60), in the scene's units, +Y up
    np.testing.assert_allclose(pts.min(axis=0), [40, 0, 45], atol=1e-4)
    np.testing.assert_allclose(pts.max(axis=0), [80, 30, 75], atol=1e-4)
    np.testing.assert_allclose(np.array(house.GetExtentAttr().Get()), [pts.min(0), pts.max(0)])
    assert house.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
    assert set(house.GetFaceVertexCountsAttr().Get()) == {3}
    assert house.GetPrim().GetCustomDataByKey("padlc")["kind"] == "obstacle"
    mat, _ = UsdShade.MaterialBindingAPI(house.GetPrim()).ComputeBoundMaterial()
    assert mat.GetPath() == "/shot/materials/scene_obstacle"


def test_meshes_have_outward_unit_normals(shot: dict[str, Any]) -> None:
    """The body's normals per vertex (the glTF's: from its capsules' axes), the scene's
    per face corner on the shared points (a box flat, a cylinder's sides round); all
    unit and on the outer side of their faces."""
    from padlc.export.body import body_mesh

    stage = Usd.Stage.Open(str(shot["files"][".usdc"]))
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        pts = np.array(mesh.GetPointsAttr().Get(), np.float64)
        faces = np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        normals = np.array(mesh.GetNormalsAttr().Get(), np.float64)
        interp = mesh.GetNormalsInterpolation()
        assert interp == (UsdGeom.Tokens.vertex if prim.GetName().endswith("_body")
                          else UsdGeom.Tokens.faceVarying), prim.GetPath()
        corner = normals[faces] if interp == UsdGeom.Tokens.vertex else normals.reshape(-1, 3, 3)
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
        t = pts[faces]
        fn = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        fn /= np.linalg.norm(fn, axis=1, keepdims=True)
        assert (np.einsum("ijk,ik->ij", corner, fn) > 0).all(), prim.GetPath()
        if prim.GetName() == "houseA":
            assert len(pts) == 8 and len(normals) == 36
            np.testing.assert_allclose(np.abs(corner).sum(axis=2), 1.0, atol=1e-6)  # flat
    for name, motion in shot["rendering"].motions:
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(f"/shot/characters/{name}/{name}_body"))
        body = body_mesh(motion.skeleton, shot["doc"].subject(name).body.height)
        np.testing.assert_array_equal(np.array(mesh.GetNormalsAttr().Get()), body.normals)


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_usd_validators_find_nothing(shot: dict[str, Any], suffix: str) -> None:
    """usd-core's own validators (UsdValidation, since 24.11: schema types, material and
    skeleton bindings, encapsulation, stage metadata) accept the stage."""
    try:
        from pxr import UsdValidation
    except ImportError:
        pytest.skip("this usd-core has no UsdValidation")
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    stage = Usd.Stage.Open(str(shot["files"][suffix]))
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    assert [(e.GetName(), e.GetMessage()) for e in errors] == []


def test_a_mesh_scene_is_written_as_loaded(tmp_path: Path) -> None:
    from padlc.scene.load import load_scene

    source = ROOT / "examples" / "village.glb"
    scene = load_scene(source)
    out = tmp_path / "scene.usdc"
    write_usd(out, pcal.Document(30.0, (), ()), [], scene)
    stage = Usd.Stage.Open(str(out))
    pts = np.concatenate([np.array(UsdGeom.Mesh(p).GetPointsAttr().Get())
                          for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)])
    want = trimesh.load(str(source), force="scene")
    np.testing.assert_allclose([pts.min(axis=0), pts.max(axis=0)], want.bounds, atol=1e-4)
    written = {p.GetCustomDataByKey("padlc")["name"] for p in stage.Traverse()
               if p.IsA(UsdGeom.Mesh)}
    assert set(scene.names) <= written
    assert not stage.GetPrimAtPath("/shot/characters")


# names, material keys ------------------------------------------------------------------

def test_names_are_made_valid_and_distinct() -> None:
    assert usd_export._names(["alice", "a b", "a_b", "1x", "", "é", "__"]) == \
        ["alice", "a_b", "a_b_2", "_1x", "_", "__", "___2"]
    skel = Skeleton(("mixamorig:Hips", "spine.1", "spine:1", "L Leg"),
                    np.array([-1, 0, 0, 0]), np.zeros((4, 3)), ((),) * 4, (None,) * 4)
    assert usd_export.joint_paths(skel) == ["mixamorig_Hips", "mixamorig_Hips/spine_1",
                                            "mixamorig_Hips/spine_1_2", "mixamorig_Hips/L_Leg"]


def _path(start: int, end: int, statement: int, **params: Any) -> pcal.Path:
    return pcal.Path(1, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), start, end, "walk",
                     (("statement", float(statement)), *params.items()))


def test_material_keys_follow_the_statements() -> None:
    paths = (_path(0, 9, 1, transparency=0.0), _path(10, 19, 2, colour="#00ff00"),
             _path(20, 29, 2), _path(30, 39, 3), _path(40, 49, 4, transparency=0.5),
             _path(50, 59, 5, colour="#0000ff"))
    look = display_of(paths, "#ffffff")
    # each option's first value (the glTF material): frames 0-9 are green too
    assert look.colour == "#00ff00" and look.rgba[3] == 1.0
    keys = usd_export.material_keys(paths, look)
    green, blue = (*_linear("#00ff00"),), (*_linear("#0000ff"),)
    # statement 3 gives nothing: green stays; 4 makes it half transparent; 5 blue, still so
    assert keys == [(0.0, (*green, 1.0)), (39.0, (*green, 1.0)), (40.0, (*green, 0.5)),
                    (49.0, (*green, 0.5)), (50.0, (*blue, 0.5))]
    assert usd_export.material_keys(paths[:4], look) == []      # one colour throughout


# writing -------------------------------------------------------------------------------

def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_write_is_atomic(shot: dict[str, Any], tmp_path: Path, suffix: str,
                         monkeypatch: pytest.MonkeyPatch) -> None:
    doc, motions = shot["doc"], shot["rendering"].motions
    out = tmp_path / f"out{suffix}"
    out.write_bytes(b"old")
    write_usd(out, doc, motions[:1])
    assert out.read_bytes() != b"old" and Usd.Stage.Open(str(out))
    assert _leftovers(tmp_path) == []
    before = out.read_bytes()

    def broken(*args: Any, **kwargs: Any) -> None:
        raise RuntimeError("boom")

    monkeypatch.setattr(usd_export, "_add_character", broken)
    with pytest.raises(RuntimeError):
        write_usd(out, doc, motions)
    assert out.read_bytes() == before and _leftovers(tmp_path) == []
    monkeypatch.undo()

    def no_space(*args: Any, **kwargs: Any) -> bytes:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(usd_export, "usd_bytes", no_space)
    with pytest.raises(InputError, match="cannot write"):
        write_usd(out, doc, motions)
    assert out.read_bytes() == before and _leftovers(tmp_path) == []


def test_binary_scratch_file_is_removed(shot: dict[str, Any], tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setenv("TMPDIR", str(scratch))
    import tempfile
    monkeypatch.setattr(tempfile, "tempdir", None)      # re-read TMPDIR
    write_usd(tmp_path / "a.usd", shot["doc"], shot["rendering"].motions)
    assert list(scratch.iterdir()) == []


def test_motions_without_frames_are_the_rest_pose(shot: dict[str, Any], tmp_path: Path) -> None:
    name, motion = shot["rendering"].motions[0]
    out = tmp_path / "rest.usda"
    write_usd(out, shot["doc"], [(name, motion.slice(0, 0))])
    stage = Usd.Stage.Open(str(out))
    query = _skeleton_query(stage, name)
    got = _world_positions(query, 0.0)
    np.testing.assert_allclose(got, rest_positions(motion.skeleton), atol=1e-6)


def test_without_usd_core_it_is_a_user_error(shot: dict[str, Any], tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(usd_export, "Usd", None)            # as if pxr were not installed
    out = tmp_path / "shot.usdc"
    with pytest.raises(InputError, match="usd-core"):
        write_usd(out, shot["doc"], shot["rendering"].motions)
    assert not out.exists() and _leftovers(tmp_path) == []


def test_cli_render_writes_one_usd(shot: dict[str, Any]) -> None:
    from padlc.cli import cli

    tmp = shot["tmp"]
    for suffix in SUFFIXES:
        out = tmp / f"cli{suffix}"
        r = CliRunner().invoke(cli, ["render", str(tmp / "shot.pcal"), "-o", str(out)],
                               catch_exceptions=False)
        assert r.exit_code == 0, r.output
        assert f"wrote {out}" in r.output
        stage = Usd.Stage.Open(str(out))
        assert stage.GetPrimAtPath("/shot/characters/alice").IsA(UsdSkel.Root)
        assert stage.GetPrimAtPath("/shot/scene/houseA")
    assert not list(tmp.glob("cli*.bvh")) and not list(tmp.glob("*.padlc.json"))


def test_cli_says_when_usd_core_is_missing(shot: dict[str, Any],
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    from padlc.cli import cli

    monkeypatch.setattr(usd_export, "Usd", None)
    out = shot["tmp"] / "missing.usdc"
    r = CliRunner().invoke(cli, ["render", str(shot["tmp"] / "shot.pcal"), "-o", str(out)])
    assert r.exit_code == 1, r.output
    assert "usd-core" in r.output and "Traceback" not in r.output
    assert not out.exists()


# Blender as the client (the rule of tests/blender_env.py) ------------------------------

@pytest.mark.slow
def test_blender_imports_the_usd(shot: dict[str, Any]) -> None:
    """Blender's USD importer: an armature per skeleton, a bone per joint (named after
    the joint path's last element), time code k on frame k and the frame range from the
    stage.  Blender 5.0.1's importer does not read the stage's rate (its scene keeps
    its own, 24 fps, for a 25 or a 30 fps stage): the frames are the check, and the
    rate is the stage's (test_stage_opens_with_the_shot_metadata)."""
    doc = shot["doc"]
    frames = _frames(doc.frame_count)
    out = shot["tmp"] / "blender-usd.json"
    r = subprocess.run([bpy_python(), str(BLENDER_SCRIPT), str(shot["files"][".usdc"]),
                        json.dumps(frames), str(out)],
                       capture_output=True, text=True, timeout=300, check=False,
                       env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    got = json.loads(out.read_text(encoding="utf-8"))
    assert got["frame_range"] == [0, doc.frame_count - 1]
    assert {"alice_body", "bob_body", "houseA", "ground"} <= set(got["meshes"])
    for name, motion in shot["rendering"].motions:
        arm = got["armatures"][f"{name}_skeleton"]
        assert arm["frame_range"] == [0, motion.frames - 1]
        index = {usd_export.joint_paths(motion.skeleton)[k].rsplit("/", 1)[-1]: k
                 for k in range(motion.skeleton.size)}
        assert sorted(arm["bones"]) == sorted(index)
        _, ours = world_transforms(motion.skeleton, motion.trans, motion.rot)
        height = doc.subject(name).body.height
        for f in frames:
            pts = np.array(arm["positions"][str(f)])            # Blender axes: (x, -z, y)
            usd_axes = np.stack([pts[:, 0], pts[:, 2], -pts[:, 1]], axis=1)
            mine = ours[f, [index[b] for b in arm["bones"]]]
            err = float(np.abs(usd_axes - mine).max())
            assert err <= 1e-4 * height, (name, f, err)
    np.testing.assert_allclose(got["base_colours"]["alice_material"],
                               [*_linear("#ff8000"), 0.75], atol=1e-4)
    np.testing.assert_allclose(got["base_colours"]["scene_obstacle"][:3],
                               usd_export.OBSTACLE_RGBA[:3], atol=1e-4)
