"""One glTF 2.0 file of a rendered shot: the scene's meshes and every subject as a
skinned, animated character (written with pygltflib).

Glossary (the PCAL's units, +Y up -- glTF's own axes, so nothing is turned):

- ``trans: (F, J, 3)``, ``rot: (F, J, 4)`` (w, x, y, z): a subject's motion
  (:mod:`padlc.motion.skeleton`); glTF quaternions are (x, y, z, w).
- ``times: (F,) float32`` seconds of frame k, ``k / fps``.

Layout of the file::

    scene "shot"
      node "scene"            the scene's objects, one mesh node each (extras: origin, kind)
      node "<subject>"        extras: statements, frame ranges, clip joins, and the
                              source of every frame (padlc.motion.provenance)
        node "<subject>:<joint>" ...   the BVH hierarchy: rest offsets as translations
      node "<subject>:body"   the capsule body (:mod:`padlc.export.body`), skinned to them

Every mesh has its vertex normals (NORMAL): the body's from its capsules' axes, the
scene's shaded smooth across flat edges and split at sharp ones
(:func:`padlc.export.shapes.shade_many`).

Each joint node's rest TRS is the BVH rest pose (offset, no rotation), and the
inverse bind matrices are the inverses of those rest transforms, so the body is
bound in the rest pose.  The animation (one per file, "shot") has a rotation
channel for every joint and a translation channel for the root (and for any
other joint whose translation moves), sampled at every frame, LINEAR.  A
joint's world position in glTF is then exactly padlc's forward kinematics
(:func:`padlc.motion.skeleton.world_transforms`), up to float32.

A statement's ``scale`` (:mod:`padlc.export.scaling`) is a scale channel on the
root joint, keyed where it changes (LINEAR, two keys a change), with the root's
height above the floor scaled alike: every joint is then the forward kinematics
scaled by ``s`` about the floor point under the root.
"""

from __future__ import annotations

import base64
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pygltflib as gl

from ..draw.style import subject_colour
from ..fileio import write_bytes, write_text
from ..motion.provenance import embedded
from ..motion.skeleton import Motion
from ..padl.story import Story
from ..pcal import Document
from ..scene.model import Scene
from .body import body_mesh, rest_positions
from .display import RGBA, Display, display_of, material_keys, statements
from .scaling import frame_scales, ground_line, scale_keys, scaled_root
from .shapes import object_mesh, shade_many

FLOAT, UINT16, UINT32 = 5126, 5123, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
POINTER = "KHR_animation_pointer"
#: The materials of the scene's objects: obstacles grey, terrain a muted green (linear).
OBSTACLE_RGBA = (0.45, 0.45, 0.45, 1.0)
TERRAIN_RGBA = (0.25, 0.33, 0.2, 1.0)
GLTF_SUFFIXES = (".glb", ".gltf")
FLOAT32_EPS = float(np.finfo(np.float32).eps)


class _Blob:
    """The one binary buffer: arrays appended 4-byte aligned, an accessor each, one
    bufferView each (:meth:`add`) or one shared by a list of them (:meth:`add_many`:
    a scene's hundreds of meshes, whose views would otherwise be most of the JSON)."""

    def __init__(self, g: Any) -> None:
        self.g = g
        self.parts: list[bytes] = []
        self.size = 0

    def add(self, arr: npt.NDArray[Any], kind: str, target: int | None = None,
            bounds: bool = False) -> int:
        return self.add_many([arr], kind, target, bounds)[0]

    def add_many(self, arrays: Sequence[npt.NDArray[Any]], kind: str, target: int | None = None,
                 bounds: bool = False, stride: int | None = None) -> list[int]:
        """One bufferView holding ``arrays`` (of one dtype) back to back, an accessor
        for each; ``stride``: the view's byteStride (which glTF requires of a vertex
        attribute view that several accessors share)."""
        arrays = [np.ascontiguousarray(a) for a in arrays]
        comp = {np.dtype(np.float32): FLOAT, np.dtype(np.uint16): UINT16,
                np.dtype(np.uint32): UINT32}[arrays[0].dtype]
        pad = -self.size % 4
        self.parts.append(b"\0" * pad)
        self.size += pad
        start, offset, out = self.size, 0, []
        view = len(self.g.bufferViews)
        for arr in arrays:
            data = arr.tobytes()
            self.parts.append(data)
            acc = gl.Accessor(bufferView=view, byteOffset=offset or None, componentType=comp,
                              count=len(arr), type=kind)
            if bounds:
                flat = arr.reshape(len(arr), -1)
                acc.min = [float(x) for x in flat.min(axis=0)]
                acc.max = [float(x) for x in flat.max(axis=0)]
            self.g.accessors.append(acc)
            out.append(len(self.g.accessors) - 1)
            offset += len(data)             # float32 and uint32 rows: 4-byte aligned
        self.g.bufferViews.append(gl.BufferView(buffer=0, byteOffset=start, byteLength=offset,
                                                byteStride=stride, target=target))
        self.size += offset
        return out

    def data(self) -> bytes:
        return b"".join(self.parts)


def _material(g: Any, name: str, rgba: tuple[float, float, float, float]) -> int:
    g.materials.append(gl.Material(
        name=name, alphaMode=gl.BLEND if rgba[3] < 1.0 else gl.OPAQUE, doubleSided=False,
        pbrMetallicRoughness=gl.PbrMetallicRoughness(baseColorFactor=list(rgba),
                                                     metallicFactor=0.0,
                                                     roughnessFactor=0.8)))
    return len(g.materials) - 1


def _node(g: Any, **kw: Any) -> int:
    g.nodes.append(gl.Node(**kw))
    return len(g.nodes) - 1


def _add_scene(g: Any, blob: _Blob, scene: Scene) -> int | None:
    """A node holding one mesh node per object of ``scene`` (None: nothing to draw)."""
    mats: dict[str, int | None] = {"obstacle": None, "terrain": None}
    children = []
    meshes = [(obj, m) for obj in scene.objects if (m := object_mesh(obj)) is not None]
    if not meshes:
        return None
    # glTF has one normal per vertex: each mesh split where its corners' normals differ
    split = [m.split() for m in shade_many([m for _, m in meshes])]
    positions = blob.add_many([v for v, _, _ in split], gl.VEC3, ARRAY_BUFFER, True, 12)
    normals = blob.add_many([n for _, _, n in split], gl.VEC3, ARRAY_BUFFER, stride=12)
    indices = blob.add_many([f.reshape(-1) for _, f, _ in split], gl.SCALAR,
                            ELEMENT_ARRAY_BUFFER)
    for (obj, _), pos, nor, idx in zip(meshes, positions, normals, indices, strict=True):
        if mats[obj.kind] is None:
            mats[obj.kind] = _material(g, f"scene {obj.kind}", TERRAIN_RGBA
                                       if obj.kind == "terrain" else OBSTACLE_RGBA)
        g.meshes.append(gl.Mesh(name=obj.name, primitives=[gl.Primitive(
            attributes=gl.Attributes(POSITION=pos, NORMAL=nor), indices=idx,
            material=mats[obj.kind])]))
        children.append(_node(g, name=obj.name, mesh=len(g.meshes) - 1,
                              extras={"padlc": {"origin": obj.origin, "kind": obj.kind}}))
    if not children:
        return None
    return _node(g, name="scene", children=children, extras={"padlc": {"scene": scene.name}})


def _xyzw(q: npt.NDArray[np.float64]) -> npt.NDArray[np.float32]:
    """``(F, 4)`` (w, x, y, z) -> (x, y, z, w) float32, signs made continuous
    (each key on the near side of the one before: LINEAR slerps the short way)."""
    q = q.copy()
    flip = np.sum(q[1:] * q[:-1], axis=1) < 0
    sign = np.concatenate([[1.0], np.where(np.cumsum(flip) % 2 == 1, -1.0, 1.0)])
    q *= sign[:, None]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q[:, [1, 2, 3, 0]].astype(np.float32)


def _add_joints(g: Any, blob: _Blob, name: str, motion: Motion) -> int:
    """A node per joint (the BVH hierarchy in its rest pose) and the skin over
    them; the index of the root joint's node (the others follow in BVH order)."""
    skel = motion.skeleton
    first = len(g.nodes)
    kids: dict[int, list[int]] = {j: [] for j in range(skel.size)}
    for j in range(1, skel.size):
        kids[int(skel.parents[j])].append(first + j)
    for j in range(skel.size):
        _node(g, name=f"{name}:{skel.names[j]}",
              translation=[float(x) for x in skel.offsets[j]], rotation=[0.0, 0.0, 0.0, 1.0],
              children=kids[j] or None, extras={"bvh_joint": skel.names[j]})
    ibm = np.tile(np.eye(4, dtype=np.float64), (skel.size, 1, 1))
    ibm[:, :3, 3] = -rest_positions(skel)             # rest rotations are the identity
    # glTF matrices are column-major: the transpose's rows are the columns
    ibm_acc = blob.add(np.transpose(ibm, (0, 2, 1)).astype(np.float32).reshape(-1, 16),
                       gl.MAT4)
    g.skins.append(gl.Skin(name=f"{name}:skin", inverseBindMatrices=ibm_acc,
                           joints=list(range(first, first + skel.size)), skeleton=first))
    return first


def _add_material_keys(g: Any, blob: _Blob, mat: int, keys: Sequence[tuple[float, RGBA]],
                       fps: float, channels: list[Any], samplers: list[Any]) -> None:
    """Animate material ``mat``'s base colour through ``keys`` ((frame, rgba), two at
    each change: :func:`padlc.export.display.material_keys`) with the
    KHR_animation_pointer extension; a viewer without it shows the first value."""
    times = blob.add(np.array([f / fps for f, _ in keys], np.float32), gl.SCALAR, bounds=True)
    values = blob.add(np.array([v for _, v in keys], np.float32), gl.VEC4)
    samplers.append(gl.AnimationSampler(input=times, output=values,
                                        interpolation=gl.ANIM_LINEAR))
    pointer = f"/materials/{mat}/pbrMetallicRoughness/baseColorFactor"
    channels.append(gl.AnimationChannel(sampler=len(samplers) - 1, target=gl.AnimationChannelTarget(
        path="pointer", extensions={POINTER: {"pointer": pointer}})))
    if POINTER not in g.extensionsUsed:
        g.extensionsUsed.append(POINTER)
    if any(v[3] < 1.0 for _, v in keys):
        g.materials[mat].alphaMode = gl.BLEND


def _add_body(g: Any, blob: _Blob, name: str, motion: Motion, height: float,
              look: Display) -> int:
    """The capsule body bound to the last skin, in the character's material; its node
    (a root of the scene, as the spec advises for a skinned mesh: the joints alone
    place it)."""
    body = body_mesh(motion.skeleton, height)
    attrs = gl.Attributes(POSITION=blob.add(body.vertices, gl.VEC3, ARRAY_BUFFER, bounds=True),
                          NORMAL=blob.add(body.normals, gl.VEC3, ARRAY_BUFFER),
                          JOINTS_0=blob.add(body.joints, gl.VEC4, ARRAY_BUFFER),
                          WEIGHTS_0=blob.add(body.weights, gl.VEC4, ARRAY_BUFFER))
    mat = _material(g, f"{name}:material", look.rgba)
    g.meshes.append(gl.Mesh(name=f"{name}:body", primitives=[gl.Primitive(
        attributes=attrs, indices=blob.add(body.faces.reshape(-1), gl.SCALAR,
                                           ELEMENT_ARRAY_BUFFER), material=mat)]))
    return _node(g, name=f"{name}:body", mesh=len(g.meshes) - 1, skin=len(g.skins) - 1)


def _add_channels(blob: _Blob, motion: Motion, height: float, first: int, times: int,
                  channels: list[Any], samplers: list[Any], root: npt.NDArray[np.float64],
                  scales: Sequence[tuple[int, float]] = ()) -> None:
    """A rotation channel per joint and a translation channel for the root (``root
    (F, 3)``: the root's translations, scaled, :func:`padlc.export.scaling.scaled_root`)
    and any joint whose translation leaves its rest offset, keyed at ``times``; a
    scale channel for the root when ``scales`` has keys ((frame, scale))."""
    skel = motion.skeleton

    def channel(values: npt.NDArray[np.float32], kind: str, node: int, path: str,
                keys: int = times) -> None:
        samplers.append(gl.AnimationSampler(input=keys, output=blob.add(values, kind),
                                            interpolation=gl.ANIM_LINEAR))
        channels.append(gl.AnimationChannel(
            sampler=len(samplers) - 1, target=gl.AnimationChannelTarget(node=node, path=path)))

    # below float32's resolution at the figure's size, a translation is its rest offset
    still = FLOAT32_EPS * max(height, float(np.abs(skel.offsets).max(initial=0.0)))
    for j in range(skel.size):
        if j == 0:
            channel(root.astype(np.float32), gl.VEC3, first, gl.TRANSLATION)
        elif float(np.abs(motion.trans[:, j] - skel.offsets[j]).max()) > still:
            channel(motion.trans[:, j].astype(np.float32), gl.VEC3, first + j, gl.TRANSLATION)
        channel(_xyzw(motion.rot[:, j]), gl.VEC4, first + j, gl.ROTATION)
    if scales:
        at = blob.add(np.array([f / motion.fps for f, _ in scales], np.float32), gl.SCALAR,
                      bounds=True)
        channel(np.repeat(np.array([s for _, s in scales], np.float32)[:, None], 3, axis=1),
                gl.VEC3, first, gl.SCALE, at)


def _add_character(g: Any, blob: _Blob, name: str, motion: Motion, height: float,
                   look: Display, extras: dict[str, Any], times: int | None,
                   channels: list[Any], samplers: list[Any],
                   keys: Sequence[tuple[float, RGBA]] = (),
                   scaling: tuple[npt.NDArray[np.float64], Sequence[tuple[int, float]]]
                   | None = None) -> tuple[int, int]:
    """The joints, body, skin and animation channels of one subject (``times``:
    the keys' accessor, None for a motion without frames: the rest pose; ``scaling``:
    the root's translations and scale keys, default unscaled); its node and its
    body's node."""
    first = _add_joints(g, blob, name, motion)
    body = _add_body(g, blob, name, motion, height, look)
    if times is not None:
        root, scales = scaling if scaling is not None else (motion.trans[:, 0], ())
        _add_channels(blob, motion, height, first, times, channels, samplers, root, scales)
        if keys:
            _add_material_keys(g, blob, len(g.materials) - 1, keys, motion.fps, channels,
                               samplers)
    return _node(g, name=name, children=[first], extras={"padlc": extras}), body


def build_gltf(doc: Document, motions: Sequence[tuple[str, Motion]], scene: Scene | None = None,
               story: Story | None = None, source: str | None = None) -> tuple[Any, bytes]:
    """The glTF document (a ``pygltflib.GLTF2``) and its binary buffer for ``motions``
    (one per subject of ``doc``), with ``scene``'s meshes when given; ``story``
    gives the statements' lines, ``source`` names the PCAL file in the provenance."""
    g = gl.GLTF2(asset=gl.Asset(version="2.0", generator="padlc"))
    blob = _Blob(g)
    roots: list[int] = []
    if scene is not None:
        node = _add_scene(g, blob, scene)
        if node is not None:
            roots.append(node)
    channels: list[Any] = []
    samplers: list[Any] = []
    inputs: dict[tuple[int, float], int] = {}
    names = [s.name for s in doc.subjects]
    for k, (name, motion) in enumerate(motions):
        subj = doc.subject(name)
        key = (motion.frames, float(motion.fps))
        if key not in inputs and motion.frames > 0:
            t = (np.arange(motion.frames, dtype=np.float64) / motion.fps).astype(np.float32)
            inputs[key] = blob.add(t, gl.SCALAR, bounds=True)
        paths = doc.paths_of(subj.id)
        look = display_of(paths, subject_colour(names.index(name) if name in names else k))
        per = motion.fps / doc.fps                      # motion frames per PCAL frame
        keys = material_keys(paths, look, per)
        scales = frame_scales(paths, motion.frames, per)
        scaling = (scaled_root(motion, scales, ground_line(paths, motion.frames, per)),
                   scale_keys(scales))
        joins = getattr(motion, "joins", None)
        extras = {"subject": name, "id": subj.id, "fps": float(motion.fps),
                  "frames": [0, motion.frames - 1], "pcal": source,
                  "story": story.source.name if story is not None else None,
                  "colour": look.colour, "scale": look.scale,
                  "scaling": ("each statement's scale: the root joint's scale channel, its "
                              "height above the floor scaled alike") if scaling[1] else None,
                  "material": ("each statement's colour and transparency (animated with "
                               "KHR_animation_pointer; without it, the first)") if keys else
                              "the subject's one colour and transparency",
                  "statements": statements(doc, subj.id, story),
                  "joins": None if joins is None else [int(j) for j in joins],
                  "provenance": embedded(motion, story, source)}
        roots.extend(_add_character(g, blob, name, motion, subj.body.height, look, extras,
                                    inputs.get(key), channels, samplers, keys, scaling))
    if channels:
        g.animations.append(gl.Animation(name="shot", channels=channels, samplers=samplers))
    g.scenes.append(gl.Scene(name="shot", nodes=roots))
    g.scene = 0
    data = blob.data()
    g.buffers.append(gl.Buffer(byteLength=len(data)))
    return g, data


def gltf_bytes(g: Any, data: bytes, binary: bool) -> bytes:
    """The file's bytes: GLB (``binary``), else glTF JSON with the buffer embedded
    as a base64 data URI."""
    if binary:
        g.set_binary_blob(data)
        return b"".join(g.save_to_bytes())
    g.buffers[0].uri = "data:application/octet-stream;base64," + \
        base64.b64encode(data).decode("ascii")
    return str(g.gltf_to_json()).encode("utf-8") + b"\n"


def write_gltf(path: str | Path, doc: Document, motions: Sequence[tuple[str, Motion]],
               scene: Scene | None = None, story: Story | None = None,
               source: str | None = None) -> int:
    """Write the shot to ``path`` (``.glb``: binary; ``.gltf``: JSON with the buffer
    embedded), atomically; returns the bytes written."""
    g, data = build_gltf(doc, motions, scene, story, source)
    binary = str(path).lower().endswith(".glb")
    out = gltf_bytes(g, data, binary)
    if binary:
        write_bytes(path, out)
    else:
        write_text(path, out.decode("utf-8"))
    return len(out)
