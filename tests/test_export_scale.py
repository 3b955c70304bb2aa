"""PADL's ``scale:`` in glTF and USD (padlc.export.scaling): during a statement with
``scale: s`` the character is ``s`` times larger about the floor point under its root
(feet on the floor), and its own size elsewhere (statements without a scale, frames
on no statement) -- checked on the files alone: forward kinematics of the glTF
(tests/gltf_eval.py), UsdSkel's joint transforms, and Blender's imports of the GLB and
of the USD.
"""

from __future__ import annotations

import json
import os
import subprocess
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from blender_env import bpy_python
from gltf_eval import Gltf, world_matrices
from padlc import pcal
from padlc.export import write_gltf, write_usd
from padlc.export.scaling import frame_scales, ground_line, scale_keys
from padlc.motion.segments import segments_of
from padlc.motion.skeleton import Motion, world_transforms
from padlc.motion.synth import _ground_line
from shots import make_shot

ROOT = Path(__file__).resolve().parents[1]
BLENDER_SCRIPT = ROOT / "tests" / "blender" / "import_gltf.py"

# alice: large for the walk, small for the wave, her own size after a gap; bob unscaled
STORY = """\
scene "square.toml".
fps 30.

character alice: human, height 30, width 4, arm 10.
character bob: human, height 30, width 5, arm 11.

walk, alice, 0-60, behind_of(houseA) close, target: in_front_of(tower) far, scale: 1.5.
wave, alice, 61-100, here, scale: 0.6.
walk, alice, 120-170, here, target: in_front_of(houseB) close.
walk, bob, 0-100, on_right_of(well), target: in_front_of(houseB) close.
"""
#: Frames to check: inside each statement, at each change, in the gap, after it.
FRAMES = (0, 30, 60, 61, 80, 100, 101, 110, 119, 120, 150, 170)
SCALE = {**dict.fromkeys(range(0, 61), 1.5), **dict.fromkeys(range(61, 101), 0.6)}


@pytest.fixture(scope="module")
def shot(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    s = make_shot(tmp_path_factory.mktemp("scaled"), STORY)
    doc = s.planned.document
    files = {suffix: s.tmp / f"shot{suffix}" for suffix in (".glb", ".gltf", ".usda", ".usdc")}
    for suffix, path in files.items():
        write = write_gltf if suffix in (".glb", ".gltf") else write_usd
        write(path, doc, s.rendering.motions, s.scene, s.story, str(s.pcal))
    return {"tmp": s.tmp, "doc": doc, "motions": dict(s.rendering.motions), "files": files}


def expected(doc: pcal.Document, name: str, motion: Motion,
             half: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(F, J, 3)`` the joints scaled about the floor point under the root, ``(F, J, 3)``
    unscaled, ``(F,)`` the floor; ``half``: with the scale rounded to a half float
    (USD's joint scales)."""
    paths = doc.paths_of(doc.subject(name).id)
    s = frame_scales(paths, motion.frames)
    if half:
        s = s.astype(np.float16).astype(np.float64)
    g = ground_line(paths, motion.frames)
    _, ours = world_transforms(motion.skeleton, motion.trans, motion.rot)
    floor = np.stack([motion.trans[:, 0, 0], g, motion.trans[:, 0, 2]], axis=1)[:, None]
    return floor + s[:, None, None] * (ours - floor), ours, g


# which frames, which keys ------------------------------------------------------------------

def _path(start: int, end: int, statement: int, **params: Any) -> pcal.Path:
    return pcal.Path(1, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), start, end, "walk",
                     (("statement", float(statement)), *params.items()))


def test_scales_are_each_statements_and_one_elsewhere() -> None:
    paths = (_path(0, 9, 1, scale=2.0), _path(10, 19, 1, scale=2.0), _path(20, 29, 2),
             _path(40, 49, 3, scale=0.5), _path(50, 59, 4, scale=0.5))
    s = frame_scales(paths, 70)
    want = np.ones(70)
    want[0:20], want[40:60] = 2.0, 0.5               # 20-29 no scale, 30-39 and 60- a gap
    np.testing.assert_array_equal(s, want)
    assert scale_keys(s) == [(0, 2.0), (19, 2.0), (20, 1.0), (39, 1.0), (40, 0.5),
                             (59, 0.5), (60, 1.0)]
    assert scale_keys(np.ones(5)) == [] and scale_keys(np.full(5, 3.0)) == [(0, 3.0)]
    assert scale_keys(np.array([1.0, 2.0, 3.0, 3.0])) == [(0, 1.0), (1, 2.0), (2, 3.0)]


def test_the_floor_is_the_renderers(shot: dict[str, Any]) -> None:
    doc = shot["doc"]
    for name, motion in shot["motions"].items():
        paths = doc.paths_of(doc.subject(name).id)
        np.testing.assert_array_equal(ground_line(paths, motion.frames),
                                      _ground_line(segments_of(paths), motion.frames))


# glTF ------------------------------------------------------------------------------------

@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_gltf_joints_are_scaled_about_the_floor(shot: dict[str, Any], suffix: str) -> None:
    gf = Gltf(shot["files"][suffix])
    doc = shot["doc"]
    for name, motion in shot["motions"].items():
        skin = gf.g.skins[[s.name for s in gf.g.skins].index(f"{name}:skin")]
        want, ours, g = expected(doc, name, motion)
        height = doc.subject(name).body.height
        for f in FRAMES:
            if f >= motion.frames:
                continue
            world = world_matrices(gf, f / motion.fps)
            got = np.array([world[j][:3, 3] for j in skin.joints])
            assert np.abs(got - want[f]).max() <= 1e-4 * height, (name, f)
            s = SCALE.get(f, 1.0) if name == "alice" else 1.0
            # every joint's height above the floor is s times its unscaled height ...
            np.testing.assert_allclose(got[:, 1] - g[f], s * (ours[f, :, 1] - g[f]),
                                       atol=1e-4 * height)
            # ... the root stays on the path (x, z), and nothing goes below the floor
            np.testing.assert_allclose(got[0, [0, 2]], motion.trans[f, 0, [0, 2]],
                                       atol=1e-4 * height)
            assert got[:, 1].min() >= g[f] - 1e-4 * height
            if s == 1.0:
                assert np.abs(got - ours[f]).max() <= 1e-4 * height, (name, f)


def test_gltf_feet_stay_on_the_floor_between_the_frames_of_a_change(shot: dict[str, Any]
                                                                   ) -> None:
    """Scale and root height are keyed on the same two frames (60 and 61, 100 and 101)
    and interpolated alike: halfway, the lowest joint is as near the floor as on the
    frames either side."""
    gf = Gltf(shot["files"][".glb"])
    motion = shot["motions"]["alice"]
    want, _, g = expected(shot["doc"], "alice", motion)
    skin = gf.g.skins[[s.name for s in gf.g.skins].index("alice:skin")]
    for f in (60, 100):
        world = world_matrices(gf, (f + 0.5) / motion.fps)
        low = min(world[j][1, 3] for j in skin.joints) - (g[f] + g[f + 1]) / 2
        either = [want[k, :, 1].min() - g[k] for k in (f, f + 1)]
        assert min(either) - 0.02 * 30 <= low <= max(either) + 0.02 * 30, (f, low, either)


def test_gltf_scale_channel(shot: dict[str, Any]) -> None:
    gf = Gltf(shot["files"][".glb"])
    anim = gf.g.animations[0]
    scales = {ch.target.node: anim.samplers[ch.sampler] for ch in anim.channels
              if ch.target.path == "scale"}
    root = gf.g.skins[[s.name for s in gf.g.skins].index("alice:skin")].joints[0]
    assert list(scales) == [root]                  # alice's root only; bob has none
    sampler = scales[root]
    assert sampler.interpolation == "LINEAR"
    fps = shot["doc"].fps
    np.testing.assert_allclose(gf.array(sampler.input),
                               np.array([0, 60, 61, 100, 101]) / fps, rtol=1e-6)
    np.testing.assert_allclose(gf.array(sampler.output),
                               np.repeat([[1.5], [1.5], [0.6], [0.6], [1.0]], 3, axis=1),
                               rtol=1e-6)
    extras = gf.g.nodes[gf.node_named("alice")].extras["padlc"]
    assert "scale" in extras["scaling"]
    assert [s.get("scale") for s in extras["statements"]] == [1.5, 0.6, None]
    assert gf.g.nodes[gf.node_named("bob")].extras["padlc"].get("scaling") is None


def test_gltf_body_grows_with_the_skeleton(shot: dict[str, Any]) -> None:
    """The skinned body of a scaled frame, from the file's joint and inverse bind
    matrices, is the unscaled one scaled by s about the floor point (uniformly)."""
    gf = Gltf(shot["files"][".glb"])
    skin = gf.g.skins[[s.name for s in gf.g.skins].index("alice:skin")]
    prim = gf.g.meshes[gf.g.nodes[gf.node_named("alice:body")].mesh].primitives[0]
    pos = gf.array(prim.attributes.POSITION).astype(np.float64)
    joints = gf.array(prim.attributes.JOINTS_0)
    weights = gf.array(prim.attributes.WEIGHTS_0).astype(np.float64)
    ibm = gf.array(skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    motion = shot["motions"]["alice"]
    _, _, g = expected(shot["doc"], "alice", motion)

    def skinned(f: int) -> np.ndarray:
        world = world_matrices(gf, f / motion.fps)
        mats = np.array([world[j] for j in skin.joints]) @ ibm
        h = np.concatenate([pos, np.ones((len(pos), 1))], axis=1)
        out = np.einsum("vk,vkij,vj->vi", weights, mats[joints], h)
        return out[:, :3]

    f = 30                                          # scale 1.5
    body = skinned(f)
    extent = body.max(axis=0) - body.min(axis=0)
    # the same pose unscaled: written by the same writer without the scale
    out = shot["tmp"] / "unscaled.glb"
    doc = shot["doc"]
    plain = replace(doc, paths=tuple(replace(p, params=tuple(
        (k, v) for k, v in p.params if k != "scale")) for p in doc.paths))
    write_gltf(out, plain, [("alice", motion)])
    gf = Gltf(out)
    skin = gf.g.skins[0]
    small = skinned(f)
    np.testing.assert_allclose(extent, 1.5 * (small.max(axis=0) - small.min(axis=0)),
                               rtol=1e-4)
    # about the floor: the body's lowest point (its foot capsules' skin) goes as low
    # under the floor as the unscaled one's does, times 1.5
    np.testing.assert_allclose(body[:, 1].min() - g[f], 1.5 * (small[:, 1].min() - g[f]),
                               atol=1e-4 * 30)


# USD -------------------------------------------------------------------------------------

@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_usd_joints_are_scaled_about_the_floor(shot: dict[str, Any], suffix: str) -> None:
    Usd = pytest.importorskip("pxr.Usd")
    from pxr import UsdGeom, UsdSkel

    stage = Usd.Stage.Open(str(shot["files"][suffix]))
    doc = shot["doc"]
    for name, motion in shot["motions"].items():
        root = UsdSkel.Root(stage.GetPrimAtPath(f"/shot/characters/{name}"))
        cache = UsdSkel.Cache()
        cache.Populate(root, Usd.PrimDefaultPredicate)
        query = cache.GetSkelQuery(UsdSkel.Skeleton(
            stage.GetPrimAtPath(f"/shot/characters/{name}/{name}_skeleton")))
        want, ours, g = expected(doc, name, motion, half=True)
        height = doc.subject(name).body.height
        for f in FRAMES:
            if f >= motion.frames:
                continue
            xf = np.array(query.ComputeJointWorldTransforms(UsdGeom.XformCache(float(f))))
            got = xf[:, 3, :3]
            assert np.abs(got - want[f]).max() <= 1e-4 * height, (name, f)
            assert got[:, 1].min() >= g[f] - 1e-4 * height
            if SCALE.get(f, 1.0) == 1.0 or name == "bob":
                assert np.abs(got - ours[f]).max() <= 1e-4 * height, (name, f)
        # the half float's 0.6 is within 2^-11 of it (relative): the size, not the feet
        anim = UsdSkel.Animation(stage.GetPrimAtPath(f"/shot/characters/{name}/{name}_animation"))
        samples = anim.GetScalesAttr().GetTimeSamples()
        if name == "bob":
            assert samples == [] and np.all(np.array(anim.GetScalesAttr().Get()) == 1.0)
        else:
            assert samples == [0.0, 60.0, 61.0, 100.0, 101.0]
            at = np.array(anim.GetScalesAttr().Get(80.0))
            assert abs(at[0, 0] - 0.6) <= 0.6 * 2**-11 and np.all(at[1:] == 1.0)
            data = stage.GetPrimAtPath(f"/shot/characters/{name}").GetCustomDataByKey("padlc")
            assert "scale" in data["scaling"]


# clients ---------------------------------------------------------------------------------

@pytest.mark.slow
def test_blender_imports_the_scaled_glb(shot: dict[str, Any]) -> None:
    doc = shot["doc"]
    frames = [f for f in FRAMES if f < doc.frame_count]
    out = shot["tmp"] / "blender.json"
    r = subprocess.run([bpy_python(), str(BLENDER_SCRIPT), str(shot["files"][".glb"]),
                        repr(doc.fps), json.dumps(frames), str(out)],
                       capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    got = json.loads(out.read_text(encoding="utf-8"))
    for name, motion in shot["motions"].items():
        arm = got["armatures"][name]
        index = {f"{name}:{n}": k for k, n in enumerate(motion.skeleton.names)}
        want, _, _ = expected(doc, name, motion)
        height = doc.subject(name).body.height
        for f in frames:
            if f >= motion.frames:
                continue
            pts = np.array(arm["positions"][str(f)])            # Blender axes: (x, -z, y)
            gltf_axes = np.stack([pts[:, 0], pts[:, 2], -pts[:, 1]], axis=1)
            mine = want[f, [index[b] for b in arm["bones"]]]
            err = float(np.abs(gltf_axes - mine).max())
            assert err <= 1e-4 * height, (name, f, err)


@pytest.mark.slow
def test_blender_imports_the_scaled_usd(shot: dict[str, Any]) -> None:
    """Blender's USD importer applies the root joint's time-sampled scale too."""
    pytest.importorskip("pxr.Usd")
    from padlc.export.usd import joint_paths

    doc = shot["doc"]
    frames = [f for f in FRAMES if f < doc.frame_count]
    out = shot["tmp"] / "blender-usd.json"
    r = subprocess.run([bpy_python(), str(ROOT / "tests" / "blender" / "import_usd.py"),
                        str(shot["files"][".usdc"]), json.dumps(frames), str(out)],
                       capture_output=True, text=True, timeout=300, check=False,
                       env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    got = json.loads(out.read_text(encoding="utf-8"))
    for name, motion in shot["motions"].items():
        arm = got["armatures"][f"{name}_skeleton"]
        index = {joint_paths(motion.skeleton)[k].rsplit("/", 1)[-1]: k
                 for k in range(motion.skeleton.size)}
        want, _, _ = expected(doc, name, motion, half=True)
        height = doc.subject(name).body.height
        for f in frames:
            if f >= motion.frames:
                continue
            pts = np.array(arm["positions"][str(f)])            # Blender axes: (x, -z, y)
            usd_axes = np.stack([pts[:, 0], pts[:, 2], -pts[:, 1]], axis=1)
            err = float(np.abs(usd_axes - want[f, [index[b] for b in arm["bones"]]]).max())
            assert err <= 1e-4 * height, (name, f, err)


@pytest.mark.slow
def test_khronos_validator_accepts_the_scaled_shot(shot: dict[str, Any]) -> None:
    from test_export import _VALIDATE_JS, _validator

    node, modules = _validator()
    for suffix in (".glb", ".gltf"):
        r = subprocess.run([node, "-e", _VALIDATE_JS, str(shot["files"][suffix])],
                           capture_output=True, text=True, timeout=120, check=False,
                           env={**os.environ, "NODE_PATH": modules})
        assert r.returncode == 0, r.stderr[-2000:]
        issues = json.loads(r.stdout)
        assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"][:5]


def test_a_bvh_render_is_warned_that_it_shows_no_scale(shot: dict[str, Any]) -> None:
    from padlc.export.scaling import bvh_warnings

    (w,) = bvh_warnings(shot["doc"], "shot.pcal")
    assert w.severity == "warning" and w.file == "shot.pcal"
    assert "'alice'" in w.message and "statement 1: 1.5, statement 2: 0.6" in w.message
    assert "OUT.glb" in (w.hint or "")


def test_usd_validators_accept_the_scaled_stage(shot: dict[str, Any]) -> None:
    Usd = pytest.importorskip("pxr.Usd")
    try:
        from pxr import UsdValidation
    except ImportError:
        pytest.skip("this usd-core has no UsdValidation")
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errors = UsdValidation.ValidationContext(validators).Validate(
        Usd.Stage.Open(str(shot["files"][".usdc"])))
    assert [(e.GetName(), e.GetMessage()) for e in errors] == []


def test_render_to_bvh_warns_that_scale_is_not_shown(shot: dict[str, Any],
                                                     tmp_path: Path) -> None:
    from click.testing import CliRunner

    from padlc.cli import cli
    pc = str(shot["tmp"] / "shot.pcal")
    r = CliRunner().invoke(cli, ["render", pc, "-o", str(tmp_path) + "/"])
    assert r.exit_code == 0 and "a BVH file cannot show" in r.output, r.output
    r = CliRunner().invoke(cli, ["render", pc, "-o", str(tmp_path / "s.glb")])
    assert r.exit_code == 0 and "cannot show" not in r.output, r.output
