"""Standing still without freezing: idle motion from the database's own clips.

A character that waits (an early arrival, a gap between statements, an action
the database has no clips for) stands -- but a held frame is a statue.  It
plays *standing material* instead: the database's ``idle``/``stand`` clip when
it has one; otherwise the longest stretch of any clip where the body stands
(root nearly still, no limb swinging, upright, both feet on the floor), the one closest to the
database's typical standing pose, at most ``MAX_SECONDS`` long.  The stretch
is played forwards and backwards in turn (a ping-pong loop: the pose never
jumps, and standing sway and breathing read the same either way), at the
clips' own pace, with its small drift removed and its sway kept.  A database
where nothing stands (walks and runs only, mid-stride at both ends) gets
standing material generated from its standing frame (both feet set down flat): the spine breathes and
the hips shift their weight from side to side (:func:`breathing`; the foot lock
keeps the feet planted), looped, never one frame held.

Glossary: ``J`` joints; ``window trans (N, J, 3)`` / ``rot (N, J, 4)`` the
standing frames in the database's units; headings radians about +Y.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..arrays import Bools, Floats, Positions, Quats
from .database import ClipDatabase, facing, standing_pose
from .heading import turn_xz
from .roles import Roles
from .skeleton import forward_kinematics, qconj, qmul, qslerp, qyaw, world_transforms

STILL_SPEED = 0.08          # heights/s: the root moves slower than this ...
FEET_LOW = 0.05             # ... both feet lower than this x height ...
UPRIGHT = 0.8               # ... and the hips-to-head axis within 37 degrees of +Y
LIMB_SPEED = 0.4           # ... no joint faster than this (heights/s; mocap hands jitter)
MIN_SECONDS = 0.4           # a stretch this long at least (CMU: 0.4-0.65 s before jumps)
MAX_SECONDS = 4.0           # and at most this much of it is used
# generated standing material (:func:`breathing`), the size of a person's at rest
BREATH_SECONDS = 4.0        # one breath
BREATH_DEGREES = 2.0        # the spine's whole bend over a breath, hips to head
SHIFT_SECONDS = 8.0         # one weight shift, left and back (the material's length)
SHIFT_HEIGHTS = 0.004       # how far the hips shift sideways, in heights
SHIFT_DEGREES = 1.5         # and how far the spine leans over with them, hips to head


@dataclass(frozen=True, slots=True, eq=False)
class Idle:
    trans: Positions        # (N, J, 3)
    rot: Quats              # (N, J, 4)
    head: Floats            # (N,) facing
    source: str             # "walk/02_01@120-300", "(a standing frame)"
    clip: int = -1          # the database clip it is from (-1: generated)
    first: int = 0          # the clip's frame that is its frame 0
    cyclic: bool = False    # its last frame is its first: played as a loop, not ping-pong


@functools.lru_cache(maxsize=8)
def idle_of(db: ClipDatabase) -> Idle:
    """The standing material of ``db`` (see the module notes)."""
    for name in ("idle", "stand"):
        act = db.resolve(name)
        if act is not None:
            i = int(db.indices(act)[0])
            c = db.clips[i]
            return Idle(c.motion.trans, c.motion.rot, facing(db.skeleton, c.pos, c.motion.rot),
                        c.name, i)
    best: tuple[float, int, int, int] | None = None      # (score, clip, a, b)
    roles = db.roles
    typical = _typical(db)
    h = db.height
    for i, c in enumerate(db.clips):
        mask = _standing(c.pos, c.motion.fps, h, roles)
        for a, b in _runs(mask, int(MIN_SECONDS * c.motion.fps)):
            b = min(b, a + int(MAX_SECONDS * c.motion.fps))
            rel = c.pos[a:b] - c.pos[a:b, :1]
            score = float(np.linalg.norm(rel - typical, axis=2).mean()) / h \
                - 0.02 * (b - a) / c.motion.fps           # closer to typical, then longer
            if best is None or score < best[0]:
                best = (score, i, a, b)
    if best is None:                                     # nothing stands: generated
        t, r = standing_pose(db)
        trans, rot = breathing(db, t, r)
        p = forward_kinematics(db.skeleton, trans, rot)
        return Idle(trans, rot, facing(db.skeleton, p, rot),
                    "(breathing, generated from a standing frame)", cyclic=True)
    _, i, a, b = best
    c = db.clips[i]
    return Idle(c.motion.trans[a:b], c.motion.rot[a:b],
                facing(db.skeleton, c.pos[a:b], c.motion.rot[a:b]),
                f"{c.name}@{a}-{b - 1}", i, a)


def breathing(db: ClipDatabase, trans: Positions, rot: Quats
              ) -> tuple[Positions, Quats]:
    """``SHIFT_SECONDS`` of standing at the database's rate, made from one standing
    frame ``trans (J, 3)``, ``rot (J, 4)``: (trans (N, J, 3), rot (N, J, 4)).

    The joints from the hips up to the head bend forward and back about the body's
    side axis, ``BREATH_DEGREES`` in all over a breath of ``BREATH_SECONDS``; the
    root shifts sideways by ``SHIFT_HEIGHTS`` and back, the spine leaning
    ``SHIFT_DEGREES`` with it (where the render holds the root on the PCAL, the lean
    still shows the shift).  Every curve is a whole number of cycles, so the last
    frame is the first: the material loops (``Idle.cyclic``) without a seam or a
    turn.  Written here because no library makes a rest motion for an arbitrary
    skeleton; the amplitudes are a standing person's
    (CMU's standing phases sway the hips by 0.2-0.9 % of height; their joints move
    0.1-0.2 % of it a frame at 30 fps, these about 0.03 %)."""
    skel = db.skeleton
    n = max(int(round(SHIFT_SECONDS * db.fps)), 2) + 1
    u = np.arange(n) / (n - 1)                                   # 0 .. 1
    breaths = max(int(round(SHIFT_SECONDS / BREATH_SECONDS)), 1)
    inhale = 0.5 * (1.0 - np.cos(2 * np.pi * breaths * u))      # 0 -> 1 -> 0 per breath
    # left, back, right, back; an eighth of a cycle out of step with the breaths, so
    # that the lean is on the move whenever a breath turns (a body still in every
    # joint, even for a tenth of a second, reads as a statue)
    shift = np.sin(2 * np.pi * u + np.pi / 4)
    out_t = np.repeat(trans[None], n, axis=0)
    out_r = np.repeat(rot[None], n, axis=0)
    pos = forward_kinematics(skel, trans[None], rot[None])
    head0 = float(facing(skel, pos, rot[None])[0])
    side = np.array([np.cos(head0), 0.0, -np.sin(head0)])        # +X turned to the heading
    out_t[:, 0] += shift[:, None] * SHIFT_HEIGHTS * db.height * side
    roles = db.roles
    chain: list[int] = []
    if roles is not None and roles.head >= 0:
        j = int(skel.parents[roles.head])
        while j >= 0 and j != roles.hips:
            chain.append(j)
            j = int(skel.parents[j])
    if chain:
        forward = np.array([np.sin(head0), 0.0, np.cos(head0)])
        bend = qmul(_about(side, np.radians(BREATH_DEGREES) / len(chain) * (inhale - 0.5)),
                    _about(forward, np.radians(SHIFT_DEGREES) / len(chain) * shift))
        wrot, _ = world_transforms(skel, trans[None], rot[None])
        for j in chain:
            par = np.broadcast_to(wrot[0, int(skel.parents[j])], (n, 4))   # parent, world
            out_r[:, j] = qmul(qmul(qmul(qconj(par), bend), par), out_r[:, j])
    return out_t, out_r


def _about(axis: Floats, angle: Floats) -> Quats:
    """(n, 4) rotations by ``angle (n,)`` radians about the unit ``axis (3,)``."""
    q = np.zeros((len(angle), 4))
    q[:, 0] = np.cos(0.5 * angle)
    q[:, 1:] = np.sin(0.5 * angle)[:, None] * axis
    return q


def _typical(db: ClipDatabase) -> Positions:
    """(J, 3) the median root-relative pose of the database's slowest frames."""
    rel = [c.pos[::4] - c.pos[::4, :1] for c in db.clips]
    return np.median(np.concatenate(rel), axis=0)


def _standing(pos: Positions, fps: float, height: float, roles: Roles | None) -> Bools:
    """(F,) bool: the body stands still at each frame of ``pos (F, J, 3)``."""
    f = len(pos)
    if f < 3:
        return np.zeros(f, bool)
    k = max(int(round(0.25 * fps)), 1)
    root = pos[:, 0, [0, 2]]
    kernel = np.ones(k) / k
    sm = np.stack([np.convolve(root[:, d], kernel, mode="same") for d in range(2)], 1)
    speed = np.zeros(f)
    speed[1:] = np.linalg.norm(np.diff(sm, axis=0), axis=1) * fps
    speed[:k] = speed[-k:] = np.inf                      # the smoothing's edges
    ok = speed < STILL_SPEED * height
    # ... and no limb swings (root-relative joint speeds, the fastest joint)
    rel = pos - pos[:, :1]
    limb = np.zeros(f)
    limb[1:] = np.linalg.norm(np.diff(rel, axis=0), axis=2).max(axis=1) * fps
    limb = np.convolve(limb, kernel, mode="same")
    ok &= limb < LIMB_SPEED * height
    if roles is None:
        return ok
    up = pos[:, roles.head] - pos[:, roles.hips]
    ok &= up[:, 1] > UPRIGHT * np.linalg.norm(up, axis=1)
    for j in (roles.left[2], roles.right[2]):
        if j < 0:
            continue
        ok &= pos[:, j, 1] < FEET_LOW * height + float(np.percentile(pos[:, j, 1], 5))
    return ok


def _runs(mask: Bools, least: int) -> list[tuple[int, int]]:
    out = []
    i, n = 0, len(mask)
    while i < n:
        if not mask[i]:
            i += 1
            continue
        j = i
        while j < n and mask[j]:
            j += 1
        if j - i >= max(least, 2):
            out.append((i, j))
        i = j
    return out


def idle_tau(m: int, n: int, rate: float, cyclic: bool = False) -> Floats:
    """(n,) the frames of ``m`` frames of standing material that ``n`` frames play,
    ``rate`` source frames a frame, ping-pong (see the module notes), or round and
    round if it is ``cyclic`` (its frame ``m - 1`` is its frame 0)."""
    # a quarter-frame phase: a turn of the ping-pong never samples one pose twice
    pos = (np.arange(n) + 0.25) * rate
    if m <= 1:
        return np.zeros(n)
    if cyclic:
        looped: Floats = np.mod(pos, float(m - 1), dtype=np.float64)
        return looped
    period = 2 * (m - 1)
    ph = pos % period
    tau: Floats = np.where(ph <= m - 1, ph, period - ph)
    return tau


def idle_frames(idle: Idle, n: int, rate: float, scale: float, point: Floats,
                heading: float) -> tuple[Positions, Quats, Floats]:
    """``n`` frames of ``idle`` played ping-pong, ``rate`` source frames a frame,
    scaled by ``scale``, standing at ``point (3,)`` facing ``heading``:
    (trans (n, J, 3), rot (n, J, 4), head (n,))."""
    m = len(idle.rot)
    tau = idle_tau(m, n, rate, idle.cyclic)
    a = np.floor(tau).astype(np.int64)
    b = np.minimum(a + 1, m - 1)
    f = (tau - a).astype(np.float64)
    trans = (idle.trans[a] * (1 - f)[:, None, None] + idle.trans[b] * f[:, None, None]) * scale
    rot = qslerp(idle.rot[a], idle.rot[b], f[:, None])
    centre = idle.trans[:, 0, [0, 2]].mean(axis=0) * scale
    turn = heading - float(idle.head[0])
    trans[:, 0, [0, 2]] = point[[0, 2]] + turn_xz(turn, trans[:, 0, [0, 2]] - centre)
    trans[:, 0, 1] += point[1]
    rot[:, 0] = qmul(qyaw(turn)[None], rot[:, 0])
    head = np.interp(tau, np.arange(m), np.unwrap(idle.head)) + turn if m > 1 \
        else np.full(n, heading)
    return trans, rot, head
