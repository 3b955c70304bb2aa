"""From any rig's clip to the database's one skeleton: up axis, root, bone lengths.

Every clip of a database goes through two steps before the motion graph sees it:

1. :func:`canonical` -- the clip in padlc's conventions, whatever the file's:

   - **+Y up.**  The body's long axis (feet to head, median over the clip's
     frames; not the rest pose, which many files give lying down or in a T) says
     which file axis is up; the whole take is turned so that it is +Y.  ``up``
     forces an axis (``"z"``, ``"-y"``, ...).
   - **The root of motion is joint 0.**  When joint 0 is a static ``Root`` (a
     common game-studio layout) and a joint below it (the hips) carries the
     translation, the skeleton is re-rooted there: the hips become joint 0 with
     their world position and rotation as channels, and the static joints above
     (and any branch that is not below the hips) are dropped from the output.
   - **Joint roles** (:mod:`padlc.motion.roles`).

2. :func:`retarget` -- a clip of another performer (same joints and hierarchy,
   other bone lengths) onto the reference skeleton: local rotations carried
   over, bone lengths the reference's, root translation scaled by the ratio of
   leg lengths (so strides and hip height fit the reference's legs).

:func:`floor_and_height` then measures, from the motion and not the rest pose,
the floor (:class:`Floor`: a plane under the feet while they are planted, so that a
tilted capture floor is levelled, moved to where the feet touch it, and that touch's
drift over the take, so that the feet stand at one height all along) and the
standing height (head top above the floor, median over upright frames).

Glossary: ``F`` frames, ``J`` joints; ``pos (F, J, 3)`` world joint positions;
quaternions ``(w, x, y, z)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import grey_opening, uniform_filter1d

from ..arrays import Floats, Positions, Quats
from .roles import Roles, find_roles, leg_length, side_of
from .skeleton import (
    POS_CHANNELS,
    Motion,
    Skeleton,
    forward_kinematics,
    qmul,
    qrot,
    world_transforms,
)

AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0),
        "-x": (-1.0, 0.0, 0.0), "-y": (0.0, -1.0, 0.0), "-z": (0.0, 0.0, -1.0)}
FLOOR_PERCENTILE = 5.0      # of planted-foot heights: the floor
PLANTED_SPEED = 0.5         # a foot is planted below this many heights per second
UPRIGHT = 0.8               # hips-to-head within acos(0.8) = 37 degrees of +Y: upright


@dataclass(frozen=True, slots=True)
class Canonical:
    """What :func:`canonical` did to one clip."""

    motion: Motion
    roles: Roles
    up: str                      # the file's up axis: "y", "z", "-z", ...
    up_forced: bool
    dropped: tuple[str, ...]     # joints above (or beside) the root of motion, dropped


def _quat_between(a: Floats, b: Floats) -> Quats:
    """The shortest rotation taking unit vector a to unit vector b, ``(4,)``."""
    c = float(np.dot(a, b))
    if c < -1.0 + 1e-9:                      # opposite: half a turn about a perpendicular
        axis = np.cross(a, (1.0, 0.0, 0.0))
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, (0.0, 0.0, 1.0))
        axis /= np.linalg.norm(axis)
        return np.array([0.0, *axis])
    q = np.array([1.0 + c, *np.cross(a, b)])
    out: Quats = q / np.linalg.norm(q)
    return out


def _ends(skel: Skeleton, wq: Quats, wp: Positions) -> tuple[list[int], Positions]:
    """Joints that have an End Site and its world positions ``(F, E, 3)``."""
    js = [j for j, e in enumerate(skel.end_sites) if e is not None]
    if not js:
        return [], np.zeros((wp.shape[0], 0, 3))
    off = np.array([skel.end_sites[j] for j in js], np.float64)       # (E, 3)
    return js, wp[:, js] + qrot(wq[:, js], off[None])


def _subtree(skel: Skeleton, j: int) -> list[int]:
    out = [j]
    for k in range(j + 1, skel.size):
        if int(skel.parents[k]) in out:
            out.append(k)
    return out


def detect_up(skel: Skeleton, pos: Positions, roles: Roles) -> str:
    """The file axis the body stands along: median over frames of head minus feet."""
    feet = [j for j in (roles.left[2], roles.right[2]) if j >= 0]
    low = pos[:, feet].mean(axis=1) if feet else pos[:, roles.hips]
    v = np.median(pos[:, roles.head] - low, axis=0)
    if float(np.linalg.norm(v)) < 1e-12:
        return "y"
    k = int(np.argmax(np.abs(v)))
    return ("-" if v[k] < 0 else "") + "xyz"[k]


def _moves(traj: Positions, size: float) -> bool:
    return bool(np.ptp(traj, axis=0).max() > 1e-4 * max(size, 1e-9))


def canonical(m: Motion, up: str | None = None,
              overrides: Mapping[str, str] | None = None) -> Canonical:
    """The clip +Y up, re-rooted at its root of motion, with its roles found."""
    skel = m.skeleton
    half = m.frames // 2
    mid = forward_kinematics(skel, m.trans[half:half + 1], m.rot[half:half + 1])[0]
    roles = find_roles(skel, mid, overrides)
    step = max(m.frames // 64, 1)               # the up axis: a median over 64 frames
    found = detect_up(skel, forward_kinematics(skel, m.trans[::step], m.rot[::step]), roles)
    axis = up if up is not None else found
    trans, rot = m.trans.copy(), m.rot.copy()
    if axis != "y":
        q = _quat_between(np.array(AXES[axis]), np.array(AXES["y"]))
        trans[:, 0] = qrot(q[None], trans[:, 0])
        rot[:, 0] = qmul(q[None], rot[:, 0])
    m = Motion(skel, m.fps, trans, rot)
    wq, wp = world_transforms(skel, trans, rot)
    size = float(np.ptp(wp[len(wp) // 2], axis=0).max())
    # the root of motion: joint 0 if it moves, else the first moving joint above the hips
    chain = []
    j = roles.hips
    while j >= 0:
        chain.append(j)
        j = int(skel.parents[j])
    chain.reverse()                                  # joint 0 ... hips
    root = chain[0]
    if not (_moves(wp[:, root], size) or _moves(rot[:, root], 1.0)):
        root = next((j for j in chain if _moves(wp[:, j], size)), roles.hips)
    dropped: tuple[str, ...] = ()
    if overrides and "root" in overrides:
        root = skel.names.index(overrides["root"])
    if root != 0:
        m, dropped = _reroot(m, root, wq, wp)
        skel = m.skeleton
    pose = forward_kinematics(skel, m.trans[half:half + 1], m.rot[half:half + 1])[0]
    roles = find_roles(skel, pose, {k: v for k, v in (overrides or {}).items()
                                    if k != "root" and v in skel.names})
    roles = Roles(0, roles.hips, roles.head, roles.left, roles.right, roles.how)
    return Canonical(m, roles, found if up is None else up, up is not None, dropped)


def _reroot(m: Motion, root: int, wq: Quats, wp: Positions) -> tuple[Motion, tuple[str, ...]]:
    """``m`` with joint ``root`` as joint 0 carrying its world transform."""
    s = m.skeleton
    keep = _subtree(s, root)
    new = {old: k for k, old in enumerate(keep)}
    parents = np.array([-1] + [new[int(s.parents[j])] for j in keep[1:]], np.int64)
    rot_ch = tuple(c for c in s.channels[root] if c.endswith("rotation")) or (
        "Zrotation", "Xrotation", "Yrotation")
    channels = (POS_CHANNELS + rot_ch,) + tuple(s.channels[j] for j in keep[1:])
    skel = Skeleton(tuple(s.names[j] for j in keep), parents, s.offsets[keep].copy(),
                    channels, tuple(s.end_sites[j] for j in keep))
    trans = m.trans[:, keep].copy()
    rot = m.rot[:, keep].copy()
    trans[:, 0] = wp[:, root]
    rot[:, 0] = wq[:, root]
    dropped = tuple(n for j, n in enumerate(s.names) if j not in new)
    return Motion(skel, m.fps, trans, rot), dropped


def topology_key(skel: Skeleton) -> tuple[tuple[str, int], ...]:
    """What two skeletons must share to be retargeted onto each other: joint
    names (side and normalised core, so ``mixamorig:Hips`` = ``Hips``) and parents."""
    return tuple((side_of(n)[0] + ":" + side_of(n)[1], int(p))
                 for n, p in zip(skel.names, skel.parents, strict=True))


def first_difference(a: Skeleton, b: Skeleton) -> str:
    """The first joint where two skeletons' hierarchies differ, for the error."""
    ka, kb = topology_key(a), topology_key(b)
    for i in range(min(len(ka), len(kb))):
        if ka[i] != kb[i]:
            pa = a.names[ka[i][1]] if ka[i][1] >= 0 else "(root)"
            pb = b.names[kb[i][1]] if kb[i][1] >= 0 else "(root)"
            return (f"joint {i + 1} is '{a.names[i]}' (child of {pa}) in one and "
                    f"'{b.names[i]}' (child of {pb}) in the other")
    return f"one has {a.size} joints, the other {b.size}"


def same_bones(a: Skeleton, b: Skeleton, tol: float = 1e-4) -> bool:
    """True when b can use a's offsets unchanged (the root's OFFSET is ignored:
    its position channels override it)."""
    return (a.size == b.size and np.array_equal(a.parents, b.parents)
            and np.allclose(a.offsets[1:], b.offsets[1:], atol=tol))


def retarget(m: Motion, roles: Roles, ref: Skeleton, ref_roles: Roles) -> tuple[Motion, float]:
    """``m`` on the reference skeleton, and the root-translation scale used.
    The caller has checked ``topology_key(m.skeleton) == topology_key(ref)``."""
    src_leg = leg_length(m.skeleton, roles)
    ref_leg = leg_length(ref, ref_roles)
    scale = ref_leg / src_leg if src_leg > 0 and ref_leg > 0 else 1.0
    trans = np.broadcast_to(ref.offsets, m.trans.shape).copy()
    trans[:, 0] = m.trans[:, 0] * scale
    return Motion(ref, m.fps, trans, m.rot.copy()), scale


@dataclass(frozen=True, slots=True)
class Floor:
    """A capture's floor under its planted feet: the plane
    ``height = level + slope . (x, z)`` in the clip's own (+Y up) coordinates, and
    ``drift``: the floor's height over that plane at each frame (where the feet touch
    it; None: none, :func:`_settle`).

    A capture's floor is seldom level: over a CMU walk's few metres its planted
    feet rise or fall by 2-7 % of the performer's height (a tilted calibration),
    while a plane through them leaves 0.6-1.2 %; held to one height, the feet
    of one end of a take stand in the floor and those of the other hover over
    it.  ``slope`` is (0, 0) where the planted feet do not spread far enough to
    tell a tilt (``TILT_SPREAD``), where the fit is under ``MIN_TILT`` (a level
    clip stays as it is: the heel-to-toe roll of a synthetic walk's planted feet
    reads 0.15 %), where it is steeper than ``MAX_TILT`` (a clip that climbs:
    its rise is its own, not the floor's), or where the planted feet stray from it by
    more than ``MAX_BUMPS`` (p10 to p90: terrain, not a tilted floor -- the CMU walks
    keep within 0.5-2.8 % of theirs, the walk on uneven ground 03_02, which steps up
    onto something 15 % high and down, 15.5 %: a plane would lean it 5.7 degrees)."""

    level: float
    slope: tuple[float, float] = (0.0, 0.0)
    #: ``(F,)`` the floor's height over the plane at each frame of its clip, or None
    drift: Floats | None = field(default=None, compare=False, repr=False)

    def under(self, xz: Floats) -> Floats:
        """``(N,)`` the floor's height under ``xz (N, 2)``."""
        out: Floats = self.level + np.asarray(xz, float) @ np.asarray(self.slope)
        return out

    @property
    def grade(self) -> float:
        """The floor's steepest rise per unit of horizontal travel."""
        return float(np.hypot(*self.slope))

    def levelling(self) -> tuple[Quats, float]:
        """``(q (4,), height)``: the turn that takes the plane's normal to +Y (about a
        horizontal axis through the origin), and the plane's height after it.  A turn,
        not a shift: shifted by the floor's height under the root, a planted foot
        half a stride away would rise or sink by the grade times that distance over
        its stance; turned, the feet stand level and the body leans by the tilt
        (atan(grade): 1.1 degrees at a 2 % grade)."""
        n = np.array([-self.slope[0], 1.0, -self.slope[1]])
        norm = float(np.linalg.norm(n))
        return _quat_between(n / norm, np.array([0.0, 1.0, 0.0])), self.level / norm


TILT_SPREAD = 0.5           # heights: the planted feet's spread that can tell a tilt
FIT_BAND = 0.02             # heights over the low envelope: the points the plane is fitted to
MIN_TILT = 0.005            # rise per unit run (0.3 degrees): below, the floor is level
MAX_TILT = 0.1              # rise per unit run (5.7 degrees): steeper is the clip's own
MAX_BUMPS = 0.05            # heights: feet this far about the plane (p10-p90) walk on terrain


def _plane(xz: Floats, y: Floats, rough: float) -> Floor:
    """The :class:`Floor` under planted foot points ``xz (N, 2)`` at heights
    ``y (N,)``: a least-squares plane along the directions in which the points
    spread ``TILT_SPREAD`` heights or more (one direction for a straight walk, two
    for a figure-eight), fitted again to the points within ``FIT_BAND`` heights of
    the first fit's low envelope (the speed test lets in a rolling foot's heel or toe
    lifted up to a tenth of the height: they pulled a level walk's fit to a 0.5 %
    grade, and a 2-degree take's 7 % short of its tilt), then lowered so that
    ``FLOOR_PERCENTILE`` of them lie under it.  Non-finite points are left out
    (none left: a NaN floor, which the loader reports)."""
    ok = np.isfinite(xz).all(axis=1) & np.isfinite(y)
    if not ok.any():
        return Floor(float("nan"))
    xz, y = xz[ok], y[ok]
    centre = xz.mean(axis=0)
    d = xz - centre
    _, sv, vt = np.linalg.svd(d, full_matrices=False)
    spread = sv / np.sqrt(max(len(xz), 1)) * np.sqrt(12.0)    # a uniform spread's length
    axes = vt[spread >= TILT_SPREAD * rough]
    slope = np.zeros(2)
    if len(axes):
        u = d @ axes.T                                           # (N, k)
        a = np.column_stack([np.ones(len(u)), u])
        keep = np.ones(len(y), bool)
        for _ in range(2):
            coef = np.linalg.lstsq(a[keep], y[keep], rcond=None)[0]
            res = y - a @ coef
            keep = res <= np.percentile(res, FLOOR_PERCENTILE) + FIT_BAND * rough
        slope = coef[1:] @ axes
        bumps = float(np.percentile(res, 90) - np.percentile(res, 10))
        if not MIN_TILT <= np.hypot(*slope) <= MAX_TILT or bumps > MAX_BUMPS * rough:
            slope = np.zeros(2)
    rest = y - d @ slope
    level = float(np.percentile(rest, FLOOR_PERCENTILE)) - float(centre @ slope)
    return Floor(level, (float(slope[0]), float(slope[1])))


def _settle(floor: Floor, low: Floats, where: Floats, fps: float, rough: float) -> Floor:
    """``floor`` moved to where the feet touch it, frame by frame.

    The plane is fitted under the planted feet, but where a capture's feet touch the
    floor is the lowest foot point of each stride (a rolling toe, a heel strike), and
    the two differ by the rig's End Sites and by the capture's drift: on the PyMO
    figure-8 the planted feet's 5th percentile sat 0.7 % H over the toes' touch
    (the render's swinging toes passed 1 % H lower than the capture's over its own
    floor), and over the take that touch wanders by 1.2 % H about the plane.  The
    lowest foot point of each frame over the plane, its lower envelope over
    ``TOUCH_SECONDS`` (a grey opening: a swing or a flight shorter than that is cut),
    smoothed over as long again, is the floor under the feet at each frame: its
    median moves ``level``, the rest is ``drift``.  A drift wider than ``MAX_BUMPS``
    (p5-p95) is terrain the performer walks over, not the floor's: kept as captured
    (the median moves, no drift)."""
    k = np.argmin(low, axis=1)
    idx = np.arange(len(low))
    y = low[idx, k] - floor.under(where[idx, k])                  # (F,)
    if len(y) < 3 or not np.isfinite(y).all():
        return floor
    w = int(round(TOUCH_SECONDS * fps)) | 1
    env = uniform_filter1d(grey_opening(y, size=w, mode="nearest"), w, mode="nearest")
    mid = float(np.median(env))
    drift: Floats | None = env - mid
    if float(np.percentile(env, 95) - np.percentile(env, 5)) > MAX_BUMPS * rough:
        drift = None
    return Floor(floor.level + mid, floor.slope, drift)


TOUCH_SECONDS = 1.5         # a floor's touch: the lowest foot point over this long


def floor_and_height(m: Motion, roles: Roles, pos: Positions | None = None
                     ) -> tuple[Floor, float]:
    """(floor, standing height) of a +Y-up motion, from the motion.

    The feet are each leg's ankle, toe and End Sites below them; a foot is
    planted where its lowest point moves slower than ``PLANTED_SPEED`` heights
    per second.  The floor is the plane under the planted feet's lowest points
    (:func:`_plane`; all feet's when none is planted), settled where they touch it
    (:func:`_settle`).  The height is the head
    top (highest point of the head's sub-tree, End Sites included) above the
    floor under the root, median over the upright frames (all frames when none
    is upright).
    """
    skel = m.skeleton
    wq, wp = world_transforms(skel, m.trans, m.rot)
    end_j, end_p = _ends(skel, wq, wp)
    allp = np.concatenate([wp, end_p], axis=1)                  # (F, J + E, 3)
    owner = list(range(skel.size)) + end_j                       # point -> its joint

    def points_below(j: int) -> list[int]:
        sub = set(_subtree(skel, j))
        return [i for i, o in enumerate(owner) if o in sub]

    head_pts = points_below(roles.head)
    crown = np.argmax(allp[:, head_pts, 1], axis=1)              # (F,) the head's top point
    top_p = allp[:, head_pts][np.arange(len(crown)), crown]      # (F, 3)
    top = top_p[:, 1]                                            # (F,)
    feet = [leg[2] for leg in (roles.left, roles.right) if leg[2] >= 0]
    if not feet:
        low_all = allp[:, :, 1].min(axis=1)
        floor = Floor(float(np.percentile(low_all, FLOOR_PERCENTILE)))
        return floor, float(np.median(top - floor.level))
    lows, speeds, places = [], [], []
    for a in feet:
        pts = points_below(a)
        y = allp[:, pts, 1]                                      # (F, P)
        k = np.argmin(y, axis=1)
        lows.append(y[np.arange(len(y)), k])
        xz = allp[:, pts][np.arange(len(y)), k][:, [0, 2]]
        places.append(xz)
        v = np.zeros(len(y))
        if len(y) > 1:
            step = np.linalg.norm(np.diff(xz, axis=0), axis=1) * m.fps
            v[1:] = step
            v[0] = step[0]
        speeds.append(v)
    low, speed = np.stack(lows, 1), np.stack(speeds, 1)          # (F, 2)
    where = np.stack(places, 1)                                  # (F, 2, 2)
    rough = float(np.median(top - low.min(axis=1)))
    planted = speed < PLANTED_SPEED * max(rough, 1e-9)
    if not planted.any():
        planted = np.ones_like(planted)
    floor = _plane(where[planted], low[planted], rough)
    floor = _settle(floor, low, where, m.fps, rough)
    up = wp[:, roles.head] - wp[:, roles.hips]
    upright = up[:, 1] > UPRIGHT * np.linalg.norm(up, axis=1)
    # (the head top's distance from the plane: its height once the clip is turned level)
    above = (top - floor.under(top_p[:, [0, 2]])) / np.sqrt(1.0 + floor.grade ** 2)
    h = above[upright] if upright.any() else above
    return floor, float(np.median(h))


def units_guess(height: float) -> str:
    """The length unit a human standing ``height`` tall was most likely captured in."""
    for unit, lo, hi in (("m", 1.0, 2.3), ("dm", 10.0, 23.0), ("in", 40.0, 90.0),
                         ("cm", 100.0, 230.0), ("mm", 1000.0, 2300.0)):
        if lo <= height <= hi:
            return unit
    return "?"
