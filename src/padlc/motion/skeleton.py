"""Skeletons, motions and the rotation maths they need.

Glossary (fairmotion's, with BVH conventions):

- ``J`` joints in file order, parents before children; ``F`` frames.
- ``parents: (J,) int64``, -1 for the root.
- ``offsets: (J, 3) float64`` rest translation of each joint in its parent's frame.
- ``trans: (F, J, 3) float64`` local translation per frame (the offset, or the
  joint's position channels; the root's are its world position).
- ``rot: (F, J, 4) float64`` local rotations as unit quaternions (w, x, y, z).
- Euler channels are intrinsic, applied in channel order: ``Zrotation
  Xrotation Yrotation`` means R = Rz @ Rx @ Ry (scipy's uppercase ``"ZXY"``).
- world positions ``(F, J, 3)``; +Y up.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from scipy.spatial.transform import Rotation

from ..arrays import Floats, Ints, Points3, Positions, Quats

ROT_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
POS_CHANNELS = ("Xposition", "Yposition", "Zposition")


@dataclass(frozen=True, slots=True, eq=False)
class Skeleton:
    names: tuple[str, ...]
    parents: Ints              # (J,) -1 for the root
    offsets: Positions         # (J, 3)
    channels: tuple[tuple[str, ...], ...]
    end_sites: tuple[tuple[float, float, float] | None, ...]

    def __post_init__(self) -> None:
        self.parents.flags.writeable = False
        self.offsets.flags.writeable = False

    @property
    def size(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def same_as(self, other: Skeleton, tol: float = 1e-4) -> bool:
        return (self.names == other.names and self.channels == other.channels
                and np.array_equal(self.parents, other.parents)
                and np.allclose(self.offsets, other.offsets, atol=tol))

    def scaled(self, factor: float) -> Skeleton:
        ends = tuple(None if e is None else (float(e[0]) * factor, float(e[1]) * factor,
                                        float(e[2]) * factor)
                     for e in self.end_sites)
        return Skeleton(self.names, self.parents.copy(), self.offsets * factor, self.channels,
                        ends)

    def euler_order(self, j: int) -> str:
        """scipy's intrinsic order string of joint j's rotation channels ('' if none)."""
        return "".join(c[0] for c in self.channels[j] if c in ROT_CHANNELS)


@dataclass(frozen=True, slots=True, eq=False)
class Motion:
    skeleton: Skeleton
    fps: float
    trans: Positions        # (F, J, 3)
    rot: Quats              # (F, J, 4) w, x, y, z

    @property
    def frames(self) -> int:
        return int(self.rot.shape[0])

    @property
    def root(self) -> Positions:
        """(F, 3) root positions."""
        return self.trans[:, 0]

    def positions(self) -> Positions:
        return forward_kinematics(self.skeleton, self.trans, self.rot)

    def slice(self, a: int, b: int) -> Motion:
        return Motion(self.skeleton, self.fps, self.trans[a:b].copy(), self.rot[a:b].copy())


# quaternions (w, x, y, z) ---------------------------------------------------------

# (Written by hand in numba, as generalised ufuncs: numpy's expressions of these made
# a dozen temporaries a call, and the renderer makes hundreds of calls on a few
# hundred quaternions each -- 44 us for a (20, 31) pair, 3.7 us here.  The products,
# sums and differences are numpy's, in its order, without fused multiply-adds: the
# same bits, which tests/test_bvh.py checks.)

#: numba.guvectorize, typed for mypy (numba's own is not annotated)
_gufunc: Callable[..., Callable[[Callable[..., None]], Any]] = numba.guvectorize


@_gufunc(["void(float64[:], float64[:], float64[:])"], "(k),(k)->(k)", nopython=True,
         cache=True)
def _qmul(a: Quats, b: Quats, out: Quats) -> None:  # pragma: no cover (compiled)
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    out[0] = aw * bw - ax * bx - ay * by - az * bz
    out[1] = aw * bx + ax * bw + ay * bz - az * by
    out[2] = aw * by - ax * bz + ay * bw + az * bx
    out[3] = aw * bz + ax * by - ay * bx + az * bw


def qmul(a: Quats, b: Quats) -> Quats:
    """The Hamilton products of quaternions ``a (..., 4)`` and ``b (..., 4)``
    (broadcasting)."""
    if np.shape(a)[-1] != 4 or np.shape(b)[-1] != 4:
        raise ValueError(f"qmul: quaternions are (..., 4), not {np.shape(a)} and {np.shape(b)}")
    out: Quats = _qmul(a, b)
    return out


def qconj(q: Quats) -> Quats:
    out: Quats = q * np.array([1.0, -1.0, -1.0, -1.0])
    return out


@_gufunc(["void(float64[:], float64[:], float64[:])"], "(k),(m)->(m)", nopython=True,
         cache=True)
def _qrot(q: Quats, v: Points3, out: Points3) -> None:  # pragma: no cover (compiled)
    w, u0, u1, u2 = q[0], q[1], q[2], q[3]
    v0, v1, v2 = v[0], v[1], v[2]
    t0 = 2.0 * (u1 * v2 - u2 * v1)
    t1 = 2.0 * (u2 * v0 - u0 * v2)
    t2 = 2.0 * (u0 * v1 - u1 * v0)
    out[0] = v0 + w * t0 + (u1 * t2 - u2 * t1)
    out[1] = v1 + w * t1 + (u2 * t0 - u0 * t2)
    out[2] = v2 + w * t2 + (u0 * t1 - u1 * t0)


def qrot(q: Quats, v: Points3) -> Points3:
    """Rotate vectors ``v (..., 3)`` by quaternions ``q (..., 4)``:
    ``v + w t + u x t`` with ``t = 2 u x v`` (``u`` the vector part)."""
    if np.shape(q)[-1] != 4 or np.shape(v)[-1] != 3:
        raise ValueError(f"qrot: a quaternion (..., 4) and a vector (..., 3), not "
                         f"{np.shape(q)} and {np.shape(v)}")
    out: Points3 = _qrot(q, v)
    return out


def cross3(a: Points3, b: Points3) -> Points3:
    """``np.cross`` of broadcasting ``(..., 3)`` arrays: the same products and
    differences in the same order, so the same bits, without its axis moves and
    checks (2.0-2.7x faster on a render's (400, 3, 3) to (40, 3) arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out: Points3 = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def qyaw(angle: Floats | float) -> Quats:
    """Quaternions of rotations by ``angle`` radians about +Y."""
    a = np.asarray(angle, dtype=np.float64) / 2
    z = np.zeros_like(a)
    q: Quats = np.stack([np.cos(a), z, np.sin(a), z], axis=-1)
    return q


def qslerp(a: Quats, b: Quats, t: Floats | float) -> Quats:
    """Spherical interpolation, shortest arc; ``t`` broadcasts against ``a[..., 0]``."""
    t = np.asarray(t, dtype=np.float64)
    dot = np.sum(a * b, axis=-1)
    b = np.where(dot[..., None] < 0, -b, b)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    small = sin < 1e-6
    safe = np.where(small, 1.0, sin)
    wa = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    wb = np.where(small, t, np.sin(t * theta) / safe)
    out = wa[..., None] * a + wb[..., None] * b
    unit: Quats = out / np.linalg.norm(out, axis=-1, keepdims=True)
    return unit


def heading(q: Quats) -> Floats:
    """Yaw (radians about +Y) of the local +Z axis rotated by ``q``."""
    z = qrot(q, np.array([0.0, 0.0, 1.0]))
    yaw: Floats = np.arctan2(z[..., 0], z[..., 2])
    return yaw


def euler_to_quat(angles_deg: Floats, order: str) -> Quats:
    """``(n, k)`` degrees in channel order -> ``(n, 4)`` (w, x, y, z)."""
    xyzw: Quats = Rotation.from_euler(order.upper(), angles_deg, degrees=True).as_quat()
    return xyzw[:, [3, 0, 1, 2]]


def quat_to_euler(q: Quats, order: str) -> Floats:
    """``(n, 4)`` (w, x, y, z) -> ``(n, len(order))`` degrees in channel order."""
    r = Rotation.from_quat(q[:, [1, 2, 3, 0]])
    if len(order) == 3:
        return np.asarray(r.as_euler(order.upper(), degrees=True), np.float64)
    raise ValueError(f"cannot write rotation channels '{order}': need three axes")


def world_transforms(skel: Skeleton, trans: Positions, rot: Quats,
                     joints: tuple[int, ...] | None = None) -> tuple[Quats, Positions]:
    """World rotations ``(F, J, 4)`` and positions ``(F, J, 3)`` of every joint, or
    of ``joints`` and their ancestors only (the others' entries NaN: the foot lock and
    the feet's clearance need the legs, a third of a CMU skeleton's joints)."""
    f, j = rot.shape[:2]
    wq = np.empty((f, j, 4))
    wp = np.empty((f, j, 3))
    roots, levels = _levels(tuple(int(p) for p in skel.parents), joints)
    if joints is not None:
        wq.fill(np.nan)
        wp.fill(np.nan)
    wq[:, roots] = rot[:, roots]
    wp[:, roots] = trans[:, roots]
    # a level's joints at once (the same arithmetic per joint as one at a time: the
    # same bits, a tenth of the numpy calls)
    for kids, parents in levels:
        wq[:, kids] = qmul(wq[:, parents], rot[:, kids])
        wp[:, kids] = wp[:, parents] + qrot(wq[:, parents], trans[:, kids])
    return wq, wp


@functools.lru_cache(maxsize=64)
def _levels(parents: tuple[int, ...], joints: tuple[int, ...] | None = None
            ) -> tuple[Ints, list[tuple[Ints, Ints]]]:
    """The roots of a skeleton given by its ``parents``, and its other joints by depth:
    ``(joints, their parents)`` per level, shallowest first; with ``joints``, only
    those and their ancestors."""
    depth = np.zeros(len(parents), np.int64)
    for k, p in enumerate(parents):
        depth[k] = 0 if p < 0 else depth[p] + 1
    par = np.asarray(parents, np.int64)
    keep = np.ones(len(parents), bool)
    if joints is not None:
        keep[:] = False
        for k in joints:
            while k >= 0 and not keep[k]:
                keep[k] = True
                k = parents[k]
    roots = np.flatnonzero((depth == 0) & keep)
    levels = [(np.flatnonzero((depth == d) & keep), par[(depth == d) & keep])
              for d in range(1, int(depth.max(initial=0)) + 1)]
    return roots, [lv for lv in levels if len(lv[0])]


def forward_kinematics(skel: Skeleton, trans: Positions, rot: Quats) -> Positions:
    """World joint positions ``(F, J, 3)``."""
    return world_transforms(skel, trans, rot)[1]
