"""Feet never below the floor.

Clips, seams and the foot lock can put a toe through the ground for a few
frames (a toe dipping as a heel lands, a blend between two poses).  After the
foot lock, every frame's lowest foot point -- each foot's joints and End Sites
-- is compared with the ground under the character (the PCAL height at that
frame); where it is below, the whole body is raised by the difference.  The
lift is a smooth envelope of the per-frame deficits (a running maximum over
``window`` frames either side, then a moving average of the same width), so
it is never less than a frame's deficit and never changes faster than the
deficits themselves allow: no pop.

With the scene's ground (:mod:`padlc.motion.terrain`), each foot point is compared
with the ground under it instead.

Glossary: ``T`` frames; ``ground (T,)`` floor height under the root per frame.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.ndimage import maximum_filter1d, uniform_filter1d

from ..arrays import Floats, Positions, Quats
from .skeleton import Motion, Skeleton, qrot, world_transforms

#: The scene's ground under points ``x, z (N,)``: ``(N,)`` heights (the planner grid's
#: :meth:`~padlc.scene.grid.Grid.ground_under`; :mod:`padlc.motion.terrain`).
GroundField = Callable[[Floats, Floats], Floats]


def ground_heights(ground: GroundField, points: Positions) -> Floats:
    """``(T, P)``: the ground under each of ``points (T, P, 3)``."""
    flat = points.reshape(-1, 3)
    out: Floats = np.asarray(ground(flat[:, 0], flat[:, 2]), np.float64).reshape(
        points.shape[:-1])
    return out


def foot_points(motion: Motion, feet: Sequence[int]) -> Floats:
    """(T,) height of the lowest point of the feet ``feet`` (joint indices; their
    descendants and End Sites included) at each frame."""
    skel = motion.skeleton
    sub = set(int(j) for j in feet)
    for j in range(skel.size):
        if int(skel.parents[j]) in sub:
            sub.add(j)
    joints = sorted(sub)
    wq, wp = world_transforms(skel, motion.trans, motion.rot, tuple(joints))
    return lowest_point(skel, wq, wp, joints)


def _foot_positions(motion: Motion, feet: Sequence[int]) -> Positions:
    """``(T, P, 3)``: the world positions of the feet ``feet``'s joints, those
    below them and their End Sites."""
    skel = motion.skeleton
    sub = set(int(j) for j in feet)
    for j in range(skel.size):
        if int(skel.parents[j]) in sub:
            sub.add(j)
    joints = sorted(sub)
    wq, wp = world_transforms(skel, motion.trans, motion.rot, tuple(joints))
    pts = [wp[:, joints]]
    for j in joints:
        e = skel.end_sites[j]
        if e is not None:
            pts.append((wp[:, j] + qrot(wq[:, j], np.asarray(e, np.float64)[None]))[:, None])
    out: Positions = np.concatenate(pts, axis=1)
    return out


def lowest_point(skel: Skeleton, wq: Quats, wp: Positions, joints: Sequence[int]) -> Floats:
    """(T,) height of the lowest of ``joints`` and their End Sites, from world
    transforms ``wq (T, J, 4)``, ``wp (T, J, 3)`` already made."""
    ys = [wp[:, list(joints), 1]]
    for j in joints:
        e = skel.end_sites[j]
        if e is not None:
            ys.append((wp[:, j] + qrot(wq[:, j], np.asarray(e, np.float64)[None]))[:, 1:2])
    low: Floats = np.concatenate(ys, axis=1).min(axis=1)
    return low


def keep_above_floor(motion: Motion, ground: Floats | GroundField, feet: Sequence[int],
                     window: int, tolerance: float = 0.0) -> Motion:
    """``motion`` raised where its feet go more than ``tolerance`` below ``ground``:
    ``(T,)`` the floor's height under the body each frame, or the scene's ground
    (a :data:`GroundField`), read under each foot point."""
    if not len(feet) or motion.frames == 0:
        return motion
    if callable(ground):
        pts = _foot_positions(motion, feet)                                  # (T, P, 3)
        deficit = np.maximum((ground_heights(ground, pts) - tolerance
                              - pts[..., 1]).max(axis=1), 0.0)
    else:
        deficit = np.maximum(ground - tolerance - foot_points(motion, feet), 0.0)
    if not deficit.any():
        return motion
    w = max(int(window), 1)
    lift = uniform_filter1d(maximum_filter1d(deficit, 2 * w + 1, mode="nearest"), 2 * w + 1,
                            mode="nearest")
    lift = np.maximum(lift, deficit)          # (the average of maxima is >= it; round-off)
    trans = motion.trans.copy()
    trans[:, 0, 1] += lift
    return Motion(motion.skeleton, motion.fps, trans, motion.rot)
