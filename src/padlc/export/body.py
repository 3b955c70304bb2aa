"""A simple body for a skeleton: one capsule along every bone, skinned to its joints.

Glossary (the skeleton's units, +Y up, bind pose = the rest pose):

- ``rest: (J, 3) float64`` world position of each joint in the rest pose (every
  rotation identity, the root at its rest offset).
- ``vertices: (n, 3) float32``, ``faces: (m, 3) uint32`` the body mesh in the
  bind pose.
- ``normals: (n, 3) float32`` each vertex's outward unit normal: from the capsule's
  axis to the vertex (exact for a capsule; the faces' average would tilt them at
  its 8 sides).
- ``joints: (n, 4) uint16`` the joints (skin indices = BVH joint indices) that
  move each vertex, ``weights: (n, 4) float32`` their weights, summing to 1.

A bone runs from a joint to each of its children (and to its End Site).  Its
capsule follows the joint; near the child end it blends towards the child (at
most half the weight at the very end), so elbows and knees bend instead of
breaking apart.  The capsules overlap at the joints: a stick figure with volume,
enough to see a character's pose, colour and transparency in any viewer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..arrays import Floats, Points3
from ..motion.skeleton import Skeleton

#: Capsule radius as a fraction of its bone's length, bounded by fractions of the
#: figure's height (a finger is not a pencil line, a spine bone not a barrel).
RADIUS_OF_LENGTH = 0.15
RADIUS_MIN, RADIUS_MAX = 0.008, 0.035
#: Sides around a capsule, and rings on each of its two hemispherical caps.
SIDES, CAP_RINGS = 8, 2
#: Where (fraction of the bone) the blend towards the child joint begins, and the
#: child's weight at the bone's end.
BLEND_FROM, BLEND_END = 0.7, 0.5
#: Bones shorter than this fraction of the height get no capsule (zero offsets).
MIN_BONE = 1e-6


@dataclass(frozen=True, slots=True, eq=False)
class Body:
    """A skinned body mesh in the bind pose (see the module glossary)."""

    vertices: npt.NDArray[np.float32]
    faces: npt.NDArray[np.uint32]
    normals: npt.NDArray[np.float32]
    joints: npt.NDArray[np.uint16]
    weights: npt.NDArray[np.float32]


def rest_positions(skel: Skeleton) -> Points3:
    """``(J, 3)`` world joint positions of the rest pose (offsets summed down the tree)."""
    out = np.zeros((skel.size, 3))
    for j in range(skel.size):
        p = int(skel.parents[j])
        out[j] = skel.offsets[j] + (out[p] if p >= 0 else 0.0)
    return out


def _bones(skel: Skeleton, rest: Points3) -> list[tuple[int, int, Floats]]:
    """``(joint, child joint or -1 for an End Site, end point (3,))`` of every bone."""
    out: list[tuple[int, int, Floats]] = []
    for j in range(skel.size):
        for c in np.flatnonzero(skel.parents == j):
            out.append((j, int(c), rest[int(c)]))
        end = skel.end_sites[j]
        if end is not None:
            out.append((j, -1, rest[j] + np.asarray(end, np.float64)))
    return out


def _profile(length: float, r: float) -> tuple[Floats, Floats]:
    """Axial positions and radii ``(k,)`` of a capsule's rings, poles excluded."""
    th = np.arange(1, CAP_RINGS + 1) * (np.pi / 2 / CAP_RINGS)
    z = np.concatenate([-r * np.cos(th), length + r * np.cos(th[::-1])])
    rho = np.concatenate([r * np.sin(th), r * np.sin(th[::-1])])
    return z, rho


def capsule(a: Floats, b: Floats, r: float) -> tuple[Points3, npt.NDArray[np.int64], Floats,
                                                   Points3]:
    """A capsule of radius ``r`` from ``a (3,)`` to ``b (3,)``: vertices ``(n, 3)``,
    outward-wound faces ``(m, 3)``, each vertex's place along the bone ``(n,)`` in
    [0, 1] and its outward unit normal ``(n, 3)`` (from the nearest point of the
    axis ``a``-``b``: the surface's own normal, which the faces only approximate)."""
    d = b - a
    length = float(np.linalg.norm(d))
    u = d / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    z, rho = _profile(length, r)
    ang = np.arange(SIDES) * (2 * np.pi / SIDES)
    ring = np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2          # (S, 3)
    rings = a + z[:, None, None] * u + rho[:, None, None] * ring[None]     # (K, S, 3)
    verts = np.concatenate([[a - r * u], rings.reshape(-1, 3), [b + r * u]])
    k, s = len(z), SIDES
    idx = 1 + np.arange(k * s).reshape(k, s)
    nxt = np.roll(idx, -1, axis=1)
    faces = [np.stack([np.zeros(s, np.int64), nxt[0], idx[0]], axis=1)]
    faces.append(np.stack([idx[:-1], nxt[:-1], nxt[1:]], axis=-1).reshape(-1, 3))
    faces.append(np.stack([idx[:-1], nxt[1:], idx[1:]], axis=-1).reshape(-1, 3))
    top = np.full(s, len(verts) - 1, np.int64)
    faces.append(np.stack([top, idx[-1], nxt[-1]], axis=1))
    f = np.concatenate(faces)
    axial = np.concatenate([[-r], np.repeat(z, s), [length + r]])
    along = np.clip(axial / length, 0.0, 1.0)
    normals = verts - (a + np.clip(axial, 0.0, length)[:, None] * u)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return verts, outward(verts, f), along, normals


def unit_float32(n: Points3) -> npt.NDArray[np.float32]:
    """``n (k, 3)`` as float32 unit vectors (normalised again after the cast: glTF's
    validator checks a NORMAL's length to float32 precision)."""
    out = n.astype(np.float32)
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return out


def outward(verts: Points3, faces: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """``faces`` wound so that the closed surface's signed volume is positive."""
    t = verts[faces]
    vol = float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum())
    out: npt.NDArray[np.int64] = faces[:, ::-1].copy() if vol < 0 else faces
    return out


def body_mesh(skel: Skeleton, height: float) -> Body:
    """The capsule body of ``skel`` for a figure ``height`` units tall."""
    rest = rest_positions(skel)
    verts: list[Points3] = []
    faces: list[npt.NDArray[np.int64]] = []
    normals: list[Points3] = []
    joints: list[npt.NDArray[np.int64]] = []
    weights: list[Floats] = []
    count = 0
    for j, child, end in _bones(skel, rest):
        length = float(np.linalg.norm(end - rest[j]))
        if length < MIN_BONE * height:
            continue
        r = float(np.clip(RADIUS_OF_LENGTH * length, RADIUS_MIN * height, RADIUS_MAX * height))
        v, f, along, n = capsule(rest[j], end, r)
        w_child = BLEND_END * np.clip((along - BLEND_FROM) / (1 - BLEND_FROM), 0.0, 1.0)
        if child < 0:
            w_child = np.zeros_like(along)
        jt = np.zeros((len(v), 4), np.int64)
        # an unused slot is joint 0 with weight 0 (the spec's rule for fewer than 4)
        jt[:, 0], jt[:, 1] = j, np.where(w_child > 0, max(child, 0), 0)
        wt = np.zeros((len(v), 4))
        wt[:, 0], wt[:, 1] = 1.0 - w_child, w_child
        verts.append(v)
        normals.append(n)
        faces.append(f + count)
        joints.append(jt)
        weights.append(wt)
        count += len(v)
    if not verts:                       # a skeleton of one joint: a marker at the root
        v, f, _, n = capsule(rest[0], rest[0] + np.array([0.0, height, 0.0]),
                             RADIUS_MAX * height)
        verts, faces, normals = [v], [f], [n]
        joints, weights = [np.zeros((len(v), 4), np.int64)], [np.tile([1.0, 0, 0, 0], (len(v), 1))]
    return Body(np.concatenate(verts).astype(np.float32), np.concatenate(faces).astype(np.uint32),
                unit_float32(np.concatenate(normals)), np.concatenate(joints).astype(np.uint16),
                np.concatenate(weights).astype(np.float32))
