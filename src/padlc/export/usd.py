"""One USD stage of a rendered shot: the scene's meshes and every subject as a UsdSkel
character (written with usd-core's ``pxr``).

Glossary (the PCAL's units, +Y up -- the stage declares both, nothing is turned or
scaled):

- ``trans: (F, J, 3)``, ``rot: (F, J, 4)`` (w, x, y, z): a subject's motion
  (:mod:`padlc.motion.skeleton`).  USD's ``quatf[]`` arrays are laid out
  (x, y, z, w), as glTF's are, so the glTF writer's keys are reused.
- time code k is frame k: ``timeCodesPerSecond = framesPerSecond = fps`` of the
  PCAL, ``startTimeCode = 0``, ``endTimeCode = F - 1``.

Layout of the stage::

    /shot                                Xform, the default prim
      scene/<object>                     a Mesh per object of the scene (customData padlc:
                                         name, origin, kind)
      materials/scene_obstacle|scene_terrain|<subject>_material
                                         a Material with one UsdPreviewSurface each
      characters/<subject>               SkelRoot (customData padlc: the statements, frames,
                                         the source of every frame (provenance, JSON),
                                         clip joins, display options)
        <subject>_skeleton               Skeleton: joints = the BVH hierarchy as paths
                                         ("Hips", "Hips/Spine", ...), jointNames = the BVH
                                         names, rest and bind transforms
        <subject>_animation              SkelAnimation: every joint's translation and rotation
                                         at every frame; the scales (1, time-sampled where
                                         a statement's ``scale`` changes the root's)
        <subject>_body                   Mesh: the capsule body (:mod:`padlc.export.body`),
                                         SkelBindingAPI with its joint indices and weights,
                                         its vertex normals

Normals: every Mesh has ``normals``: the body's per vertex (from its capsules' axes),
the scene's ``faceVarying`` on the shared points, smooth across flat edges and apart
at sharp ones (:func:`padlc.export.shapes.shade_many`, the glTF's normals).

Scale: a statement's ``scale`` (:mod:`padlc.export.scaling`) is the root joint's
``scales`` time-sampled where it changes (the last frame of the old value and the first
of the new), with the root's height above the floor scaled alike, as in the glTF.
UsdSkel's scales are half floats (``half3[]``): the scale written is the nearest
half (1.2 is 1.2001953: within 2^-11, 0.05 %, of any scale), and the root's
height is scaled by that same value, so the feet stay on the floor exactly.

Prim names (and joint path elements) are the names made valid USD identifiers
(ASCII: ``Tf.MakeValidIdentifier``, ``_`` before a leading digit, ``_2``, ``_3``...
where two would collide); the
names as written are kept in each prim's customData and in the skeleton's
``jointNames``.  The subject's name leads its prims' names because importers name
objects, armatures and materials after prims (Blender has one name space for them).

Binding: ``bindTransforms`` are the joints' world matrices in the rest pose (rotation
identity, translation :func:`padlc.export.body.rest_positions`), ``restTransforms``
their local ones (the BVH offsets), ``geomBindTransform`` the identity: the body is
bound in the rest pose, as in the glTF.  Between frames USD interpolates linearly
(slerp for the rotations), so a joint's world position in UsdSkel is padlc's forward
kinematics (:func:`padlc.motion.skeleton.world_transforms`) up to float32.

Units: ``metersPerUnit = 1``: one scene unit is declared one metre, which is what the
glTF export says of the same numbers (glTF's unit is the metre by specification,
and :mod:`padlc.export.gltf` writes the scene's coordinates unchanged); a mesh scene
read from glTF is in metres by the same rule.  padlc has no unit of its own (the
paper's human is 30 units tall), so any other factor would be a guess; a pipeline
that knows its scenes' unit sets the layer's ``metersPerUnit`` (or scales a reference
to this layer) without touching a coordinate.

Materials: a ``UsdPreviewSurface`` with ``diffuseColor`` linear (PADL's ``#rrggbb``
is sRGB, converted as for glTF) and ``opacity = 1 - transparency``.  The default
value is the glTF material's (each option's first value, :func:`display_of`).  Where
a statement changes the colour or the transparency, both inputs are time-sampled: a
statement without an option keeps the value before it, and each change is keyed at
the last frame of the old value and the first frame of the new one, so every frame
shows its statement's value (a viewer scrubbing between those two frames sees one
frame's blend).

Writing: the stage is built in memory; ``.usda`` is its text, ``.usdc`` and ``.usd``
the binary crate format, which usd-core writes only into a file (a scratch file in a
temporary folder, read back).  Either way the bytes go through
:func:`padlc.fileio.write_bytes`: a temporary file beside the target renamed over
it when complete, so a failed run leaves the old file, or none.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..draw.style import subject_colour
from ..errors import InputError
from ..fileio import write_bytes, write_text
from ..motion.provenance import embedded
from ..motion.skeleton import Motion, Skeleton
from ..padl.story import Story
from ..pcal import Document
from ..scene.model import Scene
from .body import body_mesh, rest_positions
from .display import RGBA, display_of, material_keys, statements
from .gltf import OBSTACLE_RGBA, TERRAIN_RGBA, _xyzw
from .scaling import frame_scales, ground_line, scale_keys, scaled_root
from .shapes import object_mesh, shade_many

try:                                    # usd-core: only writing USD needs it
    from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, UsdSkel, Vt
except ImportError:                     # pragma: no cover - checked by require_usd()
    Usd = None

USD_SUFFIXES = (".usda", ".usdc", ".usd")
#: One scene unit is declared one metre (see the module docstring).
METERS_PER_UNIT = 1.0
#: The UsdPreviewSurface inputs that are not display options (as the glTF material's).
ROUGHNESS, METALLIC = 0.8, 0.0
ROOT = "/shot"



def require_usd(path: str | Path) -> None:
    """Fail, as a user error naming ``path``, when usd-core is not installed."""
    if Usd is None:
        raise InputError.in_file(str(path), None, "writing USD needs the usd-core package, "
                                 "which is not installed",
                                 "pip install usd-core (or write .glb)")


def _names(raw: Sequence[str]) -> list[str]:
    """``raw`` as valid, distinct USD prim names, in order."""
    out: list[str] = []
    seen: set[str] = set()
    for name in raw:
        # ASCII identifiers (every USD reader takes them); a leading digit is kept
        base = Tf.MakeValidIdentifier("_" + name if name[:1].isdigit() else name) or "_"
        cand, k = base, 1
        while cand in seen:
            k += 1
            cand = f"{base}_{k}"
        seen.add(cand)
        out.append(cand)
    return out


def _custom(prim: Any, data: dict[str, Any]) -> None:
    """``data`` (None values left out) as the prim's customData ``padlc``."""
    prim.SetCustomDataByKey("padlc", {k: v for k, v in data.items() if v is not None})


# materials -------------------------------------------------------------------------------

def _material(stage: Any, path: str, rgba: RGBA,
              keys: Sequence[tuple[float, RGBA]] = ()) -> Any:
    """A Material at ``path`` with a UsdPreviewSurface of colour and opacity ``rgba``
    (linear), time-sampled at ``keys`` ((time code, rgba), see the module docstring)."""
    mat = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, f"{path}/surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    colour = shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
    opacity = shader.CreateInput("opacity", Sdf.ValueTypeNames.Float)
    colour.Set(Gf.Vec3f(*rgba[:3]))
    opacity.Set(float(rgba[3]))
    # only an input whose value changes is time-sampled
    vary_colour = len({v[:3] for _, v in keys}) > 1
    vary_opacity = len({v[3] for _, v in keys}) > 1
    for t, value in keys:
        if vary_colour:
            colour.Set(Gf.Vec3f(*value[:3]), t)
        if vary_opacity:
            opacity.Set(float(value[3]), t)
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(ROUGHNESS)
    shader.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(METALLIC)
    mat.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return mat


# the scene -------------------------------------------------------------------------------

def _mesh(stage: Any, path: str, verts: npt.NDArray[np.float32],
          faces: npt.NDArray[np.uint32], material: Any, normals: npt.NDArray[np.float32],
          interpolation: str, custom: dict[str, Any] | None = None) -> Any:
    """A triangle Mesh (no subdivision: the triangles are the surface) bound to
    ``material``, with ``normals`` (``(n, 3)`` per vertex, or ``(3 m, 3)`` per face
    corner: ``interpolation`` vertex or faceVarying) and customData ``padlc``
    ``custom``; its prim spec.  Written as specs on the root layer (what
    ``UsdGeom.Mesh`` and ``UsdShade.MaterialBindingAPI`` author, a third of their
    time: a scene has hundreds), so a caller may batch many in one
    ``Sdf.ChangeBlock``."""
    spec = Sdf.CreatePrimInLayer(stage.GetRootLayer(), path)
    spec.specifier = Sdf.SpecifierDef
    spec.typeName = "Mesh"
    spec.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=["MaterialBindingAPI"]))
    names = Sdf.ValueTypeNames

    def attr(name: str, kind: Any, value: Any, uniform: bool = False) -> Any:
        a = Sdf.AttributeSpec(spec, name, kind,
                              Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying)
        a.default = value
        return a

    attr("points", names.Point3fArray,
         Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(verts, np.float32)))
    attr("faceVertexCounts", names.IntArray,
         Vt.IntArray.FromNumpy(np.full(len(faces), 3, np.int32)))
    attr("faceVertexIndices", names.IntArray,
         Vt.IntArray.FromNumpy(np.ascontiguousarray(faces, np.int32).reshape(-1)))
    attr("subdivisionScheme", names.Token, UsdGeom.Tokens.none, uniform=True)
    attr("normals", names.Normal3fArray, Vt.Vec3fArray.FromNumpy(
        np.ascontiguousarray(normals, np.float32))).SetInfo("interpolation", interpolation)
    attr("extent", names.Float3Array, Vt.Vec3fArray.FromNumpy(
        np.stack([verts.min(axis=0), verts.max(axis=0)]).astype(np.float32)))
    rel = Sdf.RelationshipSpec(spec, UsdShade.Tokens.materialBinding, False)
    rel.targetPathList.explicitItems = [material.GetPath()]
    if custom is not None:
        spec.customData = {"padlc": {k: v for k, v in custom.items() if v is not None}}
    return spec


def _add_scene(stage: Any, scene: Scene) -> None:
    """``/shot/scene`` with a Mesh per object of ``scene`` that has one."""
    meshes = [(obj, m) for obj in scene.objects if (m := object_mesh(obj)) is not None]
    if not meshes:
        return
    _custom(UsdGeom.Xform.Define(stage, f"{ROOT}/scene").GetPrim(), {"scene": scene.name})
    mats = {kind: _material(stage, f"{ROOT}/materials/scene_{kind}",
                            TERRAIN_RGBA if kind == "terrain" else OBSTACLE_RGBA)
            for kind in dict.fromkeys(obj.kind for obj, _ in meshes)}
    shaded = shade_many([m for _, m in meshes])
    with Sdf.ChangeBlock():
        for (obj, _), sh, name in zip(meshes, shaded, _names([o.name for o, _ in meshes]),
                                      strict=True):
            _mesh(stage, f"{ROOT}/scene/{name}", sh.vertices, sh.faces, mats[obj.kind],
                  sh.corner_normals.reshape(-1, 3), UsdGeom.Tokens.faceVarying,
                  {"name": obj.name, "origin": obj.origin, "kind": obj.kind})


# characters ------------------------------------------------------------------------------

def joint_paths(skel: Skeleton) -> list[str]:
    """The UsdSkel joint tokens of ``skel``: each joint's path of valid names from the
    root ("Hips", "Hips/Spine", ...), siblings made distinct."""
    kids: dict[int, list[int]] = {j: [] for j in range(-1, skel.size)}
    for j in range(skel.size):
        kids[int(skel.parents[j])].append(j)
    out = [""] * skel.size
    for children in kids.values():
        for j, name in zip(children, _names([skel.names[c] for c in children]), strict=True):
            out[j] = name
    for j in range(skel.size):            # parents come before children (BVH order)
        p = int(skel.parents[j])
        if p >= 0:
            out[j] = f"{out[p]}/{out[j]}"
    return out


def _translations(m: npt.NDArray[np.float64]) -> Any:
    """``(J, 3)`` translations as ``(J,)`` matrix4d (row vectors: translation in row 3)."""
    mats = np.tile(np.eye(4), (len(m), 1, 1))
    mats[:, 3, :3] = m
    return Vt.Matrix4dArray.FromNumpy(mats)


def _samples(layer: Any, path: Any, values: npt.NDArray[Any], array: Any,
             times: npt.NDArray[np.float64]) -> None:
    """One time sample per frame of ``values (F, J, k)`` on the attribute at ``path``
    (the layer's own API: a hundred times fewer notices than ``UsdAttribute.Set``)."""
    with Sdf.ChangeBlock():
        for t, v in zip(times, values, strict=True):
            layer.SetTimeSample(path, float(t), array.FromNumpy(v))


def _add_animation(stage: Any, path: str, joints: Any, motion: Motion, tcps: float,
                   scales: npt.NDArray[np.float64], ground: npt.NDArray[np.float64]) -> None:
    """The SkelAnimation of ``motion`` at ``path``: time code of frame k is k * tcps / fps;
    ``scales (F,)`` the root's scale at each frame, ``ground (F,)`` the floor under it
    (:mod:`padlc.export.scaling`)."""
    anim = UsdSkel.Animation.Define(stage, path)
    anim.CreateJointsAttr(joints)
    j = motion.skeleton.size
    times = np.arange(motion.frames, dtype=np.float64) * (tcps / motion.fps)
    scales = scales.astype(np.float16).astype(np.float64)     # as the half3[] holds them
    ones = np.ones((j, 3), np.float16)
    scale_attr = anim.CreateScalesAttr(Vt.Vec3hArray.FromNumpy(ones))
    keys = scale_keys(scales)
    for k, s in keys:
        ones[0] = s
        scale_attr.Set(Vt.Vec3hArray.FromNumpy(ones), float(times[k]))
    trans_attr = anim.CreateTranslationsAttr()
    rot_attr = anim.CreateRotationsAttr()
    trans = np.array(motion.trans, np.float32)
    if keys:
        trans[:, 0] = scaled_root(motion, scales, ground)
    rot = np.ascontiguousarray(np.stack([_xyzw(motion.rot[:, k]) for k in range(j)], axis=1))
    layer = stage.GetRootLayer()
    _samples(layer, trans_attr.GetPath(), trans, Vt.Vec3fArray, times)
    _samples(layer, rot_attr.GetPath(), rot, Vt.QuatfArray, times)


def _add_character(stage: Any, path: str, name: str, motion: Motion, height: float,
                   material: Any, data: dict[str, Any], tcps: float,
                   scaling: tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]
                   | None = None) -> None:
    """The SkelRoot at ``path``: skeleton, animation (none for a motion without frames:
    the rest pose) and the body bound to them; ``scaling``: the root's scale and the
    floor under it at each frame (default: unscaled)."""
    skel = motion.skeleton
    root = UsdSkel.Root.Define(stage, path)
    _custom(root.GetPrim(), data)
    prefix = _names([name])[0]
    skeleton = UsdSkel.Skeleton.Define(stage, f"{path}/{prefix}_skeleton")
    joints = Vt.TokenArray(joint_paths(skel))
    skeleton.CreateJointsAttr(joints)
    skeleton.CreateJointNamesAttr(Vt.TokenArray(list(skel.names)))
    skeleton.CreateBindTransformsAttr(_translations(rest_positions(skel)))
    skeleton.CreateRestTransformsAttr(_translations(np.asarray(skel.offsets, np.float64)))
    if motion.frames > 0:
        anim_path = f"{path}/{prefix}_animation"
        scales, ground = scaling if scaling is not None else \
            (np.ones(motion.frames), np.zeros(motion.frames))
        _add_animation(stage, anim_path, joints, motion, tcps, scales, ground)
        UsdSkel.BindingAPI.Apply(skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets(
            [Sdf.Path(anim_path)])
    body = body_mesh(skel, height)
    spec = _mesh(stage, f"{path}/{prefix}_body", body.vertices, body.faces, material,
                 body.normals, UsdGeom.Tokens.vertex)
    binding = UsdSkel.BindingAPI.Apply(stage.GetPrimAtPath(spec.path))
    binding.CreateSkeletonRel().SetTargets([skeleton.GetPath()])
    binding.CreateJointIndicesPrimvar(False, 4).Set(
        Vt.IntArray.FromNumpy(body.joints.astype(np.int32).reshape(-1)))
    binding.CreateJointWeightsPrimvar(False, 4).Set(
        Vt.FloatArray.FromNumpy(np.ascontiguousarray(body.weights, np.float32).reshape(-1)))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))


# the stage -------------------------------------------------------------------------------

def build_usd(doc: Document, motions: Sequence[tuple[str, Motion]], scene: Scene | None = None,
              story: Story | None = None, source: str | None = None) -> Any:
    """The shot as an in-memory ``pxr.Usd.Stage``: ``motions`` (one per subject of
    ``doc``), with ``scene``'s meshes when given; ``story`` gives the statements'
    lines, ``source`` names the PCAL file in the layer's customLayerData.  Needs
    usd-core (:func:`require_usd`)."""
    stage = Usd.Stage.CreateInMemory()
    fps = float(doc.fps)
    last = max((m.frames for _, m in motions), default=doc.frame_count) - 1
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)
    stage.SetStartTimeCode(0.0)
    stage.SetEndTimeCode(float(max(last, 0)))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, METERS_PER_UNIT)
    layer_data = {"pcal": source, "story": story.source.name if story is not None else None,
                  "generator": "padlc"}
    stage.GetRootLayer().customLayerData = {
        "padlc": {k: v for k, v in layer_data.items() if v is not None}}
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, ROOT).GetPrim())
    UsdGeom.Scope.Define(stage, f"{ROOT}/materials")
    if scene is not None:
        _add_scene(stage, scene)
    names = [s.name for s in doc.subjects]
    prims = _names([n for n, _ in motions])
    if motions:
        UsdGeom.Scope.Define(stage, f"{ROOT}/characters")
    for k, ((name, motion), prim) in enumerate(zip(motions, prims, strict=True)):
        subj = doc.subject(name)
        paths = doc.paths_of(subj.id)
        look = display_of(paths, subject_colour(names.index(name) if name in names else k))
        keys = material_keys(paths, look)                # time code k is PCAL frame k
        per = motion.fps / fps
        scaling = (frame_scales(paths, motion.frames, per),
                   ground_line(paths, motion.frames, per))
        mat = _material(stage, f"{ROOT}/materials/{prim}_material", look.rgba, keys)
        joins = getattr(motion, "joins", None)
        data = {"subject": name, "id": subj.id, "fps": float(motion.fps),
                "frames": Vt.IntArray([0, motion.frames - 1]), "colour": look.colour,
                "scale": look.scale,
                "scaling": "each statement's scale: the root joint's scales, time-sampled, "
                           "its height above the floor scaled alike"
                if scale_keys(scaling[0]) else None,
                "material": "each statement's colour and transparency, time-sampled where "
                            "they change" if keys else "the subject's one colour and "
                            "transparency",
                "statements": json.dumps(statements(doc, subj.id, story)),
                "joins": None if joins is None else Vt.IntArray([int(j) for j in joins]),
                "provenance": None if (prov := embedded(motion, story, source)) is None
                else json.dumps(prov, ensure_ascii=False, allow_nan=False)}
        _add_character(stage, f"{ROOT}/characters/{prim}", name, motion, subj.body.height,
                       mat, data, fps, scaling)
    return stage


def usd_bytes(stage: Any, binary: bool) -> bytes:
    """The stage's file: the crate format (``binary``), else USD text."""
    layer = stage.GetRootLayer()
    if not binary:
        text: str = layer.ExportToString()
        return text.encode("utf-8")
    with tempfile.TemporaryDirectory(prefix="padlc-usd-") as scratch:
        out = os.path.join(scratch, "shot.usdc")
        if not layer.Export(out, args={"format": "usdc"}):
            raise OSError(f"usd-core could not write {out}")
        return Path(out).read_bytes()


def write_usd(path: str | Path, doc: Document, motions: Sequence[tuple[str, Motion]],
              scene: Scene | None = None, story: Story | None = None,
              source: str | None = None) -> int:
    """Write the shot to ``path`` (``.usda``: text; ``.usdc``, ``.usd``: binary),
    atomically; returns the bytes written."""
    require_usd(path)
    stage = build_usd(doc, motions, scene, story, source)
    binary = not str(path).lower().endswith(".usda")
    try:
        out = usd_bytes(stage, binary)
    except OSError as exc:                  # the scratch folder full or not writable
        raise InputError.in_file(str(path), None, f"cannot write: {exc}") from None
    if binary:
        write_bytes(path, out)
    else:
        write_text(path, out.decode("utf-8"))
    return len(out)
