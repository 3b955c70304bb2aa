"""A small glTF evaluator for the export tests: a file read with pygltflib, its
accessors as numpy arrays, and every node's world matrix at a time computed from the
file alone (node TRS composed down the hierarchy; the animation sampled as the
specification says: LINEAR lerp, slerp for rotations, STEP holding each key)."""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np
import pygltflib

_DTYPES = {5126: np.float32, 5125: np.uint32, 5123: np.uint16, 5121: np.uint8}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}

#: A sampler: its key times, values and interpolation.
Sampler = tuple[np.ndarray, np.ndarray, str]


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

    def channels(self) -> dict[tuple[int, str], Sampler]:
        """``(node, path) -> (times, values, interpolation)`` of the node channels."""
        out = {}
        anim = self.g.animations[0]
        for ch in anim.channels:
            if ch.target.path == "pointer":          # a material's (KHR_animation_pointer)
                continue
            s = anim.samplers[ch.sampler]
            assert s.interpolation in ("LINEAR", "STEP")
            out[(ch.target.node, ch.target.path)] = (self.array(s.input), self.array(s.output),
                                                     s.interpolation)
        return out


def _sample(times: np.ndarray, values: np.ndarray, interpolation: str, t: float,
            rotation: bool) -> np.ndarray:
    """glTF sampling at time ``t``: STEP, or LINEAR (lerp, slerp for rotations (x, y, z, w))."""
    k = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1))
    if k == len(times) - 1 or t <= times[0] or interpolation == "STEP":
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


def trs_matrix(t: np.ndarray, q: np.ndarray, s: np.ndarray) -> np.ndarray:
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
        trs = {"translation": np.array(n.translation or [0.0, 0.0, 0.0]),
               "rotation": np.array(n.rotation or [0.0, 0.0, 0.0, 1.0]),
               "scale": np.array(n.scale or [1.0, 1.0, 1.0])}
        for path in trs:
            if (i, path) in chans:
                trs[path] = _sample(*chans[(i, path)], t, rotation=path == "rotation")
        local[i] = trs_matrix(trs["translation"], trs["rotation"], trs["scale"])
    world: dict[int, np.ndarray] = {}

    def of(i: int) -> np.ndarray:
        if i not in world:
            p = parents.get(i)
            world[i] = local[i] if p is None else of(p) @ local[i]
        return world[i]

    for i in range(len(gf.g.nodes)):
        of(i)
    return world
