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
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d, uniform_filter1d

from ..arrays import Floats, Positions, Quats
from .skeleton import Motion, Skeleton, qrot, world_transforms

#: The scene's ground under points ``x, z (N,)``: ``(N,)`` heights, nan where the
#: scene has no floor (the planner grid's :meth:`~padlc.scene.grid.Grid.floor_under`).
GroundField = Callable[[Floats, Floats], Floats]


def ground_heights(ground: GroundField, points: Positions) -> Floats:
    """``(...)``: the ground under each of ``points (..., 3)``."""
    flat = points.reshape(-1, 3)
    out: Floats = np.asarray(ground(flat[:, 0], flat[:, 2]), np.float64).reshape(
        points.shape[:-1])
    return out


@dataclass(frozen=True, slots=True, eq=False)
class Terrain:
    """The floor under each foot on uneven ground: the floor under the body plus the
    scene's ground's rise from under the body to under the foot.

    The floor under the body is the scene's ground under the PCAL's path (``base
    (T,)``, nan: none) where the PCAL's heights (``line (T,)``) are that ground within
    ``trust`` (a PCAL planned on it keeps within its drape tolerance, 0.02 of the
    height), and the PCAL's own heights where they are further off, eased between
    ``trust`` and twice that: a PCAL edited by hand, or planned on a scene changed
    since, keeps its heights (placed by the grid's, a walk raised by a metre had its
    feet pulled 0.3-0.44 m down and its hips 0.36 m).  Within ``flat`` it is the
    PCAL's height exactly, and a rise within ``flat`` is none (a flat floor reads the
    PCAL's heights to the bit, not an ulp off: one ulp flipped a foot-lock decision on
    a floor at 7.3); where the scene has no floor under a point (a blocked cell, off
    the grid), the body's."""

    ground: GroundField
    line: Floats
    base: Floats
    body: Floats            # (T,) the floor under the body
    flat: float
    trust: float

    @classmethod
    def of(cls, ground: GroundField, line: Floats, path: Floats, flat: float, trust: float
           ) -> Terrain:
        """The terrain under a body whose PCAL path is at ``path (T, 2)`` (x, z) and
        ``line (T,)`` (its height) each frame."""
        line = np.asarray(line, np.float64)
        base = np.asarray(ground(path[:, 0], path[:, 1]), np.float64)
        off = line - base
        gap = np.abs(off)
        u = np.clip((gap - trust) / max(trust, 1e-12), 0.0, 1.0)
        body = np.where(np.isfinite(off) & (gap > flat) & (u < 1),
                        base + off * (u * u * (3 - 2 * u)), line)     # (past 2 x trust: line)
        return cls(ground, line, base, body, float(flat), float(trust))

    def rise(self, points: Positions) -> Floats:
        """``(T, P)``: the ground's rise from under the body to under ``points (T, P, 3)``
        (0 within ``flat``, or where either is unknown)."""
        r = ground_heights(self.ground, points) - self.base[:, None]
        out: Floats = np.where(np.isfinite(r) & (np.abs(r) > self.flat), r, 0.0)
        return out

    def under(self, points: Positions) -> Floats:
        """``(T, P)``: the floor under ``points (T, P, 3)``."""
        out: Floats = self.body[:, None] + self.rise(points)
        return out

    def uneven(self, points: Positions) -> bool:
        """Whether the floor under ``points (T, P, 3)`` is anywhere not the PCAL's height."""
        return bool((self.under(points) != self.line[:, None]).any())

    def disagrees(self) -> float:
        """The most the PCAL's heights are off the ground under its path where they are
        kept as its own (past ``trust``; 0: nowhere)."""
        off = np.abs(self.line - self.base)
        kept = np.isfinite(off) & (off > self.trust)
        return float(off[kept].max()) if kept.any() else 0.0


def foot_points(motion: Motion, feet: Sequence[int]) -> Floats:
    """(T,) height of the lowest point of the feet ``feet`` (joint indices; their
    descendants and End Sites included) at each frame."""
    joints, wq, wp = _feet_world(motion, feet)
    return lowest_point(motion.skeleton, wq, wp, joints)


def foot_positions(motion: Motion, feet: Sequence[int]) -> Positions:
    """``(T, P, 3)``: the world positions of the feet ``feet``'s joints, those
    below them and their End Sites."""
    joints, wq, wp = _feet_world(motion, feet)
    pts = [wp[:, joints]]
    for j in joints:
        e = motion.skeleton.end_sites[j]
        if e is not None:
            pts.append((wp[:, j] + qrot(wq[:, j], np.asarray(e, np.float64)[None]))[:, None])
    out: Positions = np.concatenate(pts, axis=1)
    return out


def _feet_world(motion: Motion, feet: Sequence[int]) -> tuple[list[int], Quats, Positions]:
    """The feet ``feet`` and the joints below them (sorted), and the world transforms
    (only theirs and their ancestors' are made)."""
    skel = motion.skeleton
    sub = set(int(j) for j in feet)
    for j in range(skel.size):
        if int(skel.parents[j]) in sub:
            sub.add(j)
    joints = sorted(sub)
    wq, wp = world_transforms(skel, motion.trans, motion.rot, tuple(joints))
    return joints, wq, wp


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


def keep_above_floor(motion: Motion, ground: Floats | Terrain, feet: Sequence[int],
                     window: int, tolerance: float = 0.0) -> Motion:
    """``motion`` raised where its feet go more than ``tolerance`` below ``ground``:
    ``(T,)`` the floor's height under the body each frame, or the :class:`Terrain`,
    read under each foot point."""
    if not len(feet) or motion.frames == 0:
        return motion
    if isinstance(ground, Terrain):
        pts = foot_positions(motion, feet)                                   # (T, P, 3)
        deficit = np.maximum((ground.under(pts) - tolerance - pts[..., 1]).max(axis=1), 0.0)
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
