"""The built-in clip library: a procedural biped and its clips, made by padlc.

No motion capture is needed to render: ``builtin_database()`` builds, in
memory, a BVH skeleton for a human of a given height (hips, spine, chest, neck,
head, shoulders, arms, forearms, hands, thighs, shins, feet, toes; Y up, facing
+Z, left on +X) and cyclic clips for walk, run, idle, wave, jump, sit and
turning in place.  Walk and run each come in three variants, so that every
speed of the planner's natural ranges has a clip within about 0.8-1.25x of its
own pace (:data:`GAITS`: ``walk/stroll`` 0.6, ``walk/walk`` 0.8, ``walk/brisk``
1.15, ``run/jog`` 1.6, ``run/run`` 2.2, ``run/fast`` 2.9 heights/s); the
synthesiser picks the one nearest a statement's speed.  ``padlc clips synth
OUT_DIR`` writes the same library as BVH files laid out as a database
(``walk/walk.bvh``, ``walk/stroll.bvh``, ...), with a ``clips.toml``
index that lists them and carries the library's aliases (``stroll`` plays
``walk``), so that the written folder renders with the same clips (a database
read from files measures its standing height from the idle clip, 0.5% under the
built-in library's rest-pose height, so the figures differ by that much).

Gaits are built foot-first (:class:`Gait`): each foot strikes with its heel,
rolls onto the sole and over the toe joint, each turn about a point that stays
put (heel, ankle, toe joint), and swings to its next footprint clear of the
floor; the legs are solved by two-bone IK from the hips to those targets, so the
contact foot cannot skate by construction.  The pelvis rides the legs: as high
as the stance knee's bend allows (a walk vaults over its leg, a run sinks into
it and flies between steps on a thrown body's arc), and sways once per cycle;
the arms swing against the legs, the spine counter-rotates.  The speeds,
cadences, stance knee bends and flight are the shared CMU walks' and runs' at
similar speeds (see tests/test_library_gaits.py).  A cycle spans a whole number of frames and a clip
whole cycles, so its last frame is its first one cycle on and the motion graph
finds clean loops.

Glossary: ``H`` body height; ``t (F,)`` seconds; world points ``(F, 3)``;
rotation matrices ``(F, 3, 3)``; quaternions (w, x, y, z).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..arrays import Bools, Floats, Matrices, Points3, Quats
from .database import INDEX_NAME, Clip, ClipDatabase, normalise
from .roles import find_roles
from .skeleton import Motion, Skeleton

ROOT_CH = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
ROT_CH = ("Zrotation", "Xrotation", "Yrotation")


@dataclass(frozen=True, slots=True)
class Proportions:
    """Segment lengths as fractions of the height (an adult, after Drillis & Contini)."""

    hip: float = 0.53
    hip_width: float = 0.09
    thigh: float = 0.235
    shin: float = 0.235
    ankle: float = 0.03          # ankle above the sole
    foot: float = 0.11           # ankle to toe joint, forward
    heel: float = 0.035          # ankle to the back of the heel, backward (no joint)
    toes: float = 0.04           # toe joint to the toe tip (the End Site), forward
    spine: float = 0.10
    chest: float = 0.14
    neck: float = 0.06
    head: float = 0.06
    head_top: float = 0.15
    shoulder: float = 0.045
    shoulder_up: float = 0.03
    upper_arm: float = 0.17
    forearm: float = 0.15
    hand: float = 0.10


def build_skeleton(height: float = 30.0, p: Proportions | None = None) -> Skeleton:
    p = p or Proportions()
    H = height
    hip_drop = p.hip - p.thigh - p.shin - p.ankle        # hip joint below the pelvis
    joints: list[tuple[str, int, tuple[float, float, float], tuple[str, ...],
                       tuple[float, float, float] | None]] = []

    def scaled(v: tuple[float, float, float]) -> tuple[float, float, float]:
        return (v[0] * H, v[1] * H, v[2] * H)

    def add(name: str, parent: int, off: tuple[float, float, float],
            end: tuple[float, float, float] | None = None, root: bool = False) -> int:
        joints.append((name, parent, scaled(off), ROOT_CH if root else ROT_CH,
                       None if end is None else scaled(end)))
        return len(joints) - 1

    hips = add("Hips", -1, (0.0, p.hip, 0.0), root=True)
    spine = add("Spine", hips, (0.0, p.spine * 0.3, 0.0))
    chest = add("Chest", spine, (0.0, p.spine * 0.7 + 0.02, 0.0))
    neck = add("Neck", chest, (0.0, p.chest, 0.0))
    add("Head", neck, (0.0, p.neck, 0.0), end=(0.0, p.head_top, 0.0))
    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        sh = add(f"{side}Shoulder", chest, (sx * p.shoulder, p.chest - p.shoulder_up, 0.0))
        arm = add(f"{side}Arm", sh, (sx * p.shoulder, 0.0, 0.0))
        fore = add(f"{side}ForeArm", arm, (sx * p.upper_arm, 0.0, 0.0))
        add(f"{side}Hand", fore, (sx * p.forearm, 0.0, 0.0), end=(sx * p.hand, 0.0, 0.0))
    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        up = add(f"{side}UpLeg", hips, (sx * p.hip_width, -hip_drop, 0.0))
        leg = add(f"{side}Leg", up, (0.0, -p.thigh, 0.0))
        foot = add(f"{side}Foot", leg, (0.0, -p.shin, 0.0))
        add(f"{side}ToeBase", foot, (0.0, -p.ankle, p.foot), end=(0.0, 0.0, p.toes))
    names = tuple(j[0] for j in joints)
    return Skeleton(names, np.array([j[1] for j in joints], np.int64),
                    np.array([j[2] for j in joints], np.float64),
                    tuple(j[3] for j in joints), tuple(j[4] for j in joints))


# rotation helpers ----------------------------------------------------------------

def _about(axis: str, a: Floats) -> Matrices:
    """``(F, 3, 3)`` rotations by the angles ``a (F,)`` about ``axis``."""
    m: Matrices = Rotation.from_euler(axis, np.asarray(a, np.float64).reshape(-1, 1)).as_matrix()
    return m


def _rx(a: Floats) -> Matrices:
    return _about("x", a)


def _ry(a: Floats) -> Matrices:
    return _about("y", a)


def _rz(a: Floats) -> Matrices:
    return _about("z", a)


def _quat(m: Matrices) -> Quats:
    xyzw = Rotation.from_matrix(m).as_quat()
    q = xyzw[:, [3, 0, 1, 2]]
    out: Quats = q * np.where(q[:, :1] < 0, -1.0, 1.0)        # a fixed hemisphere: w >= 0
    return out


def _norm(v: Points3) -> Points3:
    out: Points3 = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return out


def _frame(x: Points3, y: Points3) -> Matrices:
    """Rotation matrices whose columns are x, y, x cross y (x, y orthonormal)."""
    m: Matrices = np.stack([x, y, np.cross(x, y)], axis=-1)
    return m


def _smoothstep(u: Floats) -> Floats:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


# the body driver ------------------------------------------------------------------

@dataclass(slots=True)
class _Pose:
    """World-space drive of one clip: the pelvis and the feet; arms and spine angles."""

    root: Points3               # (F, 3) pelvis position
    yaw: Floats                 # (F,) pelvis heading
    pitch: Floats               # (F,) pelvis forward lean
    roll: Floats                # (F,) pelvis side tilt
    feet: dict[str, Points3]         # side -> (F, 3) ankle targets
    foot_pitch: dict[str, Floats]    # side -> (F,) toe down angle
    foot_yaw: dict[str, Floats]      # side -> (F,) heading of each foot
    toe: dict[str, Floats]           # side -> (F,) toe joint bend, down positive
    arm_swing: dict[str, Floats]     # side -> (F,) shoulder forward angle
    arm_down: dict[str, Floats]      # side -> (F,) angle from T-pose down
    elbow: dict[str, Floats]         # side -> (F,) elbow bend
    spine_twist: Floats         # (F,) yaw of the chest against the pelvis
    spine_bend: Floats          # (F,) forward bend of the chest
    head_nod: Floats            # (F,)
    cyclic: bool = False        # the last frame is the first one period later


def _reachable(skel: Skeleton, pose: _Pose) -> None:
    """Lower the pelvis where a foot target is out of the legs' reach (knees at
    most 99% straight), smoothly: the feet then land exactly on their targets.

    A cyclic clip (a gait, whose pelvis rides its legs already) has only its
    deficit smoothed, wrapping round the loop, so a pelvis within reach is left as
    driven; the other clips are smoothed whole (a short moving minimum, then a
    moving average), which also rounds their pelvis's corners."""
    ix = {n: k for k, n in enumerate(skel.names)}
    y = pose.root[:, 1].copy()
    for side in ("Left", "Right"):
        up, leg, foot = ix[f"{side}UpLeg"], ix[f"{side}Leg"], ix[f"{side}Foot"]
        reach = (0.995 if pose.cyclic else 0.99) * (np.linalg.norm(skel.offsets[leg])
                                                    + np.linalg.norm(skel.offsets[foot]))
        off = skel.offsets[up]
        hip_xz = pose.root[:, [0, 2]] + np.stack(
            [off[0] * np.cos(pose.yaw), -off[0] * np.sin(pose.yaw)], 1)
        horiz = np.linalg.norm(pose.feet[side][:, [0, 2]] - hip_xz, axis=1)
        vert = np.sqrt(np.maximum(reach ** 2 - horiz ** 2, 0.0))
        y = np.minimum(y, pose.feet[side][:, 1] + vert - off[1])
    k = 5
    if pose.cyclic:
        deficit = (pose.root[:, 1] - y)[:-1]            # the last frame repeats the first
        hi = np.max(np.lib.stride_tricks.sliding_window_view(
            np.pad(deficit, k, mode="wrap"), 2 * k + 1), axis=1)
        smooth = np.mean(np.lib.stride_tricks.sliding_window_view(
            np.pad(hi, k, mode="wrap"), 2 * k + 1), axis=1)
        pose.root[:, 1] -= np.maximum(np.append(smooth, smooth[:1]), pose.root[:, 1] - y)
        return
    pad = np.concatenate([np.repeat(y[:1], k), y, np.repeat(y[-1:], k)])
    lo = np.min(np.lib.stride_tricks.sliding_window_view(pad, 2 * k + 1), axis=1)
    pad = np.concatenate([np.repeat(lo[:1], k), lo, np.repeat(lo[-1:], k)])
    pose.root[:, 1] = np.mean(np.lib.stride_tricks.sliding_window_view(pad, 2 * k + 1), axis=1)
    pose.root[:, 1] = np.minimum(pose.root[:, 1], y)


def _solve(skel: Skeleton, pose: _Pose, fps: float) -> Motion:
    """Joint rotations from the drive: pelvis, two-bone IK legs, arms, spine."""
    _reachable(skel, pose)
    f = len(pose.root)
    j = skel.size
    rot = np.zeros((f, j, 4))
    rot[..., 0] = 1.0
    trans = np.broadcast_to(skel.offsets, (f, j, 3)).copy()
    trans[:, 0] = pose.root
    ix = {n: k for k, n in enumerate(skel.names)}
    hips_w = _ry(pose.yaw) @ _rx(pose.pitch) @ _rz(pose.roll)          # (F, 3, 3)
    rot[:, 0] = _quat(hips_w)
    chest_local = _ry(pose.spine_twist) @ _rx(pose.spine_bend)
    rot[:, ix["Chest"]] = _quat(chest_local)
    rot[:, ix["Spine"]] = _quat(_rx(pose.spine_bend * 0.5))
    neck_local = _ry(-pose.spine_twist * 0.8) @ _rx(-pose.spine_bend * 1.2 + pose.head_nod)
    rot[:, ix["Neck"]] = _quat(neck_local)
    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        down = pose.arm_down[side]
        # T-pose arm along +-X; lower it about Z, then swing it about X (forward = +Z)
        arm = _rx(-pose.arm_swing[side]) @ _rz(-sx * down)
        rot[:, ix[f"{side}Arm"]] = _quat(arm)
        rot[:, ix[f"{side}ForeArm"]] = _quat(_ry(-sx * pose.elbow[side]))
        _leg(skel, pose, side, hips_w, rot, ix)
    return Motion(skel, fps, trans, rot)


def _leg(skel: Skeleton, pose: _Pose, side: str, hips_w: Matrices, rot: Quats,
         ix: dict[str, int]) -> None:
    up, leg, foot = ix[f"{side}UpLeg"], ix[f"{side}Leg"], ix[f"{side}Foot"]
    l1 = float(np.linalg.norm(skel.offsets[leg]))
    l2 = float(np.linalg.norm(skel.offsets[foot]))
    hip = pose.root + np.einsum("fij,j->fi", hips_w, skel.offsets[up])
    target = pose.feet[side]
    d_vec = target - hip
    d = np.linalg.norm(d_vec, axis=1)
    d = np.clip(d, 1e-6, (l1 + l2) * 0.9999)
    u = d_vec / np.linalg.norm(d_vec, axis=1, keepdims=True)
    # the knee points along the foot's heading
    fy = pose.foot_yaw[side]
    pole = np.stack([np.sin(fy), np.zeros_like(fy), np.cos(fy)], 1)
    v = _norm(pole - np.sum(pole * u, 1, keepdims=True) * u)
    cos_a = np.clip((l1 ** 2 + d ** 2 - l2 ** 2) / (2 * l1 * d), -1.0, 1.0)
    sin_a = np.sqrt(1 - cos_a ** 2)
    knee = hip + l1 * (cos_a[:, None] * u + sin_a[:, None] * v)
    hinge = _norm(np.cross(v, u))
    b1 = _norm(knee - hip)
    b2 = _norm(target - knee)
    thigh_w = _frame(hinge, -b1)
    shin_w = _frame(hinge, -b2)
    # foot: flat along its heading, toe pitched down by foot_pitch
    foot_w = _ry(fy) @ _rx(pose.foot_pitch[side])
    rot[:, up] = _quat(np.transpose(hips_w, (0, 2, 1)) @ thigh_w)
    rot[:, leg] = _quat(np.transpose(thigh_w, (0, 2, 1)) @ shin_w)
    rot[:, foot] = _quat(np.transpose(shin_w, (0, 2, 1)) @ foot_w)
    rot[:, ix[f"{side}ToeBase"]] = _quat(_rx(pose.toe[side]))


# clips ---------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Gait:
    """A straight, cyclic gait.  Lengths are heights, times seconds, angles radians.

    A foot's cycle starts at its heel strike: it turns about the heel onto the flat
    sole (the first ``flat`` of the stance), stays flat until ``heel_off`` of the
    stance, then turns about the toe joint (the toes flat on the ground) until
    toe-off, and swings to its next footprint.  The pelvis rides the legs: as high
    as the stance knee's bend ``knee`` allows (see :func:`_ride`).
    """

    speed: float                # heights per second
    cadence: float              # foot strikes (steps) per second
    stance: float               # share of a cycle a foot is on the ground (duty factor)
    knee: tuple[tuple[float, float], ...]    # (share of the stance, knee bend in degrees)
    lift: float = 0.05          # swing clearance added a little before mid-swing, heights
    land: float = 0.0           # downward speed of the foot at touchdown, heights/s
    over: float = 0.08          # how far the hips pass the flat foot's ankle at mid-stance
    heel: float = 0.30          # toe-up pitch of the foot at heel strike
    flat: float = 0.12          # share of the stance turning from the heel onto the sole
    heel_off: float = 0.50      # share of the stance after which the heel rises
    toe: float = 1.15           # heel-up pitch of the foot at toe-off
    sway: float = 0.018         # pelvis side sway, heights
    roll: float = 0.03          # pelvis side tilt
    lean: float = 0.04          # forward lean
    arm: float = 0.35           # arm swing amplitude
    elbow: float = 0.25         # mean elbow bend
    # the hips' forward speed swings by this share of ``speed`` at the step rate,
    # slowest over the stance foot and fastest between the feet (a walk vaults over
    # its leg, a run brakes at landing and pushes off): the CMU walks' speed varies by
    # 9-16% (coefficient of variation), the runs' by 5-9%
    surge: float = 0.0
    flight: bool = False        # a run: both feet leave the ground between steps


#: The gaits of the library, slowest first, so that a clip plays within about
#: 0.8-1.25x of its own pace at every speed of the planner's natural ranges (walks
#: 0.6-1.4 heights/s, runs 1.4-3.2: :class:`padlc.config.PlanConfig`): a speed
#: halfway between two variants plays the slower one at most 1.22x, the faster at
#: 0.85x.  With speed, as people's gaits change: cadence and step length both grow,
#: the share of a cycle a foot is on the ground falls (walks: double support shrinks;
#: runs: flight grows), the stance knee bends more, the arms swing wider with more bent
#: elbows and the body leans further forward; slow walks sway more from side to side.
#: Each is checked against the shared CMU walks and runs at similar speeds by an
#: independent reader (tests/test_library_gaits.py).
#:
#: A stroll, as the CMU walks and slow walks of 0.59-0.77 heights/s (1.35-2.0
#: strikes/s, steps 0.36-0.46 heights, double support 40-63% of the time).
STROLL = Gait(speed=0.6, cadence=1.55, stance=0.65,
              knee=((0.0, 6.0), (0.15, 30.0), (0.45, 30.0), (0.75, 4.0), (1.0, 42.0)),
              lift=0.045, over=0.07, heel=0.26, toe=1.05, sway=0.024, roll=0.03, lean=0.03,
              arm=0.26, elbow=0.22, surge=0.32)
#: A walk at the pace and knee of the shared CMU walks (as tests/test_library_gaits.py
#: measures them with an independent reader: 0.59-1.08 heights/s, 1.5-2.6 strikes/s,
#: stance knee bend 11-21 / 30-42 / 40-53 degrees at the 5th / 50th / 95th percentile).
WALK = Gait(speed=0.8, cadence=1.8, stance=0.62,
            knee=((0.0, 8.0), (0.15, 38.0), (0.45, 34.0), (0.75, 5.0), (1.0, 44.0)), surge=0.3)
#: A brisk walk, a little faster than the fastest CMU walks (1.02-1.08 heights/s,
#: 2.0-2.6 strikes/s, steps 0.41-0.53 heights, double support 23-43%).
BRISK = Gait(speed=1.15, cadence=2.25, stance=0.58,
             knee=((0.0, 6.0), (0.15, 40.0), (0.45, 35.0), (0.75, 3.0), (1.0, 50.0)),
             lift=0.055, heel=0.34, toe=1.25, sway=0.015, roll=0.028, lean=0.06, arm=0.45,
             elbow=0.35, surge=0.2)
#: A jog, a little slower than the CMU "run/jog" (1.74 heights/s, 2.8 strikes/s,
#: flight 38%): shorter flight and a less bent knee than the run.
JOG = Gait(speed=1.6, cadence=2.6, stance=0.28,
           knee=((0.0, 33.0), (0.25, 53.0), (0.65, 53.0), (1.0, 37.0)),
           lift=0.08, land=0.8, over=0.05, heel=0.10, flat=0.15, heel_off=0.40, toe=0.95,
           sway=0.011, roll=0.012, lean=0.12, arm=0.65, elbow=1.3, flight=True, surge=0.17)
#: A run at the pace and knee of the shared CMU runs (1.7-2.4 heights/s, 2.5-3.5
#: strikes/s, both feet off the ground 27-45% of the time, stance knee 24-36 / 46-52 /
#: 52-60 degrees).
RUN = Gait(speed=2.2, cadence=2.7, stance=0.28,
           knee=((0.0, 30.0), (0.25, 56.0), (0.65, 56.0), (1.0, 34.0)),
           lift=0.10, land=1.0, over=0.05, heel=0.12, flat=0.15, heel_off=0.40, toe=1.0,
           sway=0.012, roll=0.012, lean=0.16, arm=0.8, elbow=1.35, flight=True, surge=0.12)
#: A fast run, beyond the CMU runs' speeds: cadence and step length both grown on
#: (3.1 strikes/s, steps 0.94 heights, the longest CMU run step's), less time on the
#: ground (more flight), wider arms with more bent elbows, more lean; the stance knee
#: about the CMU runs' (46-49 degrees in the median at 2.3 heights/s; it deepens only
#: a little with speed).
FAST = Gait(speed=2.9, cadence=3.1, stance=0.25,
            knee=((0.0, 30.0), (0.25, 52.0), (0.65, 54.0), (1.0, 36.0)),
            lift=0.13, land=1.2, over=0.04, heel=0.14, flat=0.15, heel_off=0.40, toe=1.05,
            sway=0.011, roll=0.010, lean=0.20, arm=0.95, elbow=1.4, flight=True, surge=0.1)

#: Gravity in heights per second squared (9.81 m/s^2 for a body 1.75 m tall).
GRAVITY = 5.6
#: The least knee bend (degrees) of a swinging leg as the pelvis rides: about
#: the 99.5% of the leg's length that :func:`_reachable` allows a gait.
SWING_KNEE = 2 * math.degrees(math.acos(0.995))
#: Share of the swing at which the foot is level again after toe-off.
SWING_LEVEL = 0.4


def _still(n: int, value: float = 0.0) -> Floats:
    return np.full(n, value, np.float64)


def _base(n: int, H: float, p: Proportions) -> _Pose:
    feet = {s: np.tile([sx * p.hip_width * H, p.ankle * H, 0.0], (n, 1))
            for s, sx in (("Left", 1.0), ("Right", -1.0))}
    return _Pose(root=np.tile([0.0, p.hip * H * 0.995, 0.0], (n, 1)), yaw=_still(n),
                 pitch=_still(n), roll=_still(n), feet=feet,
                 foot_pitch={s: _still(n) for s in feet}, foot_yaw={s: _still(n) for s in feet},
                 toe={s: _still(n) for s in feet},
                 arm_swing={s: _still(n, 0.05) for s in feet},
                 arm_down={s: _still(n, math.radians(78)) for s in feet},
                 elbow={s: _still(n, 0.15) for s in feet}, spine_twist=_still(n),
                 spine_bend=_still(n), head_nod=_still(n))


def _stance_foot(g: Gait, H: float, p: Proportions, s: Floats
                 ) -> tuple[Floats, Floats, Floats, Floats]:
    """The planted foot at stance progress ``s (F,)`` in [0, 1]: (ankle height, ankle
    z from where it stands flat, foot pitch, toe bend), each ``(F,)``.

    Heel strike to flat: the foot turns about its heel, which stays put; flat: the
    ankle stays put; heel off to toe-off: it turns about the toe joint, which stays
    put, the toes flat on the ground.  No point of the sole slides."""
    a, f, hl = p.ankle * H, p.foot * H, p.heel * H
    w_heel = np.clip(s / g.flat, 0.0, 1.0)
    w_toe = np.clip((s - g.heel_off) / (1.0 - g.heel_off), 0.0, 1.0)
    pitch = -g.heel * (1.0 - _smoothstep(w_heel)) + g.toe * w_toe ** 2
    c, sn = np.cos(pitch), np.sin(pitch)
    on_heel = pitch < 0
    # about the heel (-hl, 0 from the flat ankle's foot) or the toe joint (+f, 0)
    y = np.where(on_heel, a * c - hl * sn, a * c + f * sn)
    z = np.where(on_heel, a * sn + hl * c - hl, a * sn - f * c + f)
    return y, z, pitch, np.where(on_heel, 0.0, -pitch)


def _hermite(u: Floats, x0: float, x1: float, m0: float, m1: float) -> Floats:
    """A cubic Hermite curve at ``u (F,)``: values x0, x1 and slopes m0, m1 (per unit u)."""
    u2, u3 = u * u, u * u * u
    out: Floats = ((2 * u3 - 3 * u2 + 1) * x0 + (u3 - 2 * u2 + u) * m0
                   + (-2 * u3 + 3 * u2) * x1 + (u3 - u2) * m1)
    return out


def _foot_points(p: Proportions, H: float, y: Floats, pitch: Floats, toe: Floats) -> Floats:
    """``(F, 4)`` heights of the heel, ankle, toe joint and toe tip of a foot whose
    ankle is at height ``y``, pitched by ``pitch``, toes bent by ``toe``."""
    a, f, hl = p.ankle * H, p.foot * H, p.heel * H
    toe_y = y - a * np.cos(pitch) - f * np.sin(pitch)
    return np.stack([y - a * np.cos(pitch) + hl * np.sin(pitch), y, toe_y,
                     toe_y - p.toes * H * np.sin(pitch + toe)], axis=1)


def _swing(g: Gait, H: float, p: Proportions, u: Floats, period: float
           ) -> tuple[Floats, Floats, Floats, Floats]:
    """The swinging foot at swing progress ``u (F,)``, from toe-off to the next heel
    strike one stride on: (ankle height, ankle z from the last flat footprint, pitch,
    toe bend).  Each leaves and arrives with the stance's own velocity (C1), the
    foot comes level at ``SWING_LEVEL`` and turns toe-up for the heel strike; it
    rises ``lift`` above that path, never through the floor."""
    eps = 1e-5
    at = [np.array([x]) for x in (1.0, 1.0 - eps, 0.0, eps)]
    off, before, on, after = (np.array([float(v[0]) for v in _stance_foot(g, H, p, s)])
                              for s in at)
    scale = (1 - g.stance) / g.stance / eps         # per swing u, from per stance share
    d_off, d_on = (off - before) * scale, (after - on) * scale
    d_on[0] -= g.land * H * (1 - g.stance) * period           # coming down at touchdown
    stride = g.speed * H * period
    y = _hermite(u, off[0], on[0], d_off[0], d_on[0])
    z = _hermite(u, off[1], on[1] + stride, d_off[1], d_on[1])
    um, mid_slope = SWING_LEVEL, -0.8 * (g.toe + g.heel)
    first, later = u < um, np.clip((u - um) / (1 - um), 0.0, 1.0)
    pitch = np.where(first, _hermite(u / um, off[2], 0.0, d_off[2] * um, mid_slope * um),
                     _hermite(later, 0.0, on[2], mid_slope * (1 - um), d_on[2] * (1 - um)))
    toe = np.where(first, _hermite(u / um, off[3], 0.0, d_off[3] * um, 0.0), 0.0)
    y = y + g.lift * H * np.sin(math.pi * u ** 0.8) ** 2
    y = y + np.maximum(-_foot_points(p, H, y, pitch, toe).min(axis=1), 0.0)
    return y, z, pitch, toe


def _foot_track(g: Gait, H: float, p: Proportions, t: Floats, period: float, off: float
                ) -> tuple[Floats, Floats, Floats, Floats]:
    """One foot over the clip: (ankle height, ankle z, pitch, toe bend), each ``(F,)``.
    ``off`` is the foot's phase lead (0 left, 0.5 right); its heel strikes at phase 0."""
    cyc = t / period + off
    k = np.floor(cyc)                               # footprint index
    ph = cyc - k
    # the flat foot's ankle: behind the hips by ``over`` at the middle of the stance
    z_flat = g.speed * H * (k - off + g.stance / 2) * period - g.over * H
    stance = _stance_foot(g, H, p, np.minimum(ph / g.stance, 1.0))
    swing = _swing(g, H, p, np.clip((ph - g.stance) / (1 - g.stance), 0.0, 1.0), period)
    y, z, pitch, toe = (np.where(ph < g.stance, a, b) for a, b in zip(stance, swing,
                                                                      strict=True))
    return y, z + z_flat, pitch, toe


def gait_clip(g: Gait, H: float, fps: float, cycles: int = 2,
              p: Proportions | None = None) -> _Pose:
    """A straight gait along +Z: feet planted at footprints, rolling heel to toe,
    swinging between them, the pelvis riding the legs.  A cycle spans a whole
    number of frames (the cadence is rounded to it), so the last frame is the
    first one whole number of cycles on."""
    p = p or Proportions()
    per_cycle = max(int(round(2.0 / g.cadence * fps)), 2)
    period = per_cycle / fps                    # one cycle = two steps
    n = cycles * per_cycle
    t = np.arange(n + 1) / fps
    pose = _base(n + 1, H, p)
    pose.cyclic = True
    # phase 0 = left heel strike; the middle of each stance is at ``mid`` and ``mid + 1/2``
    phase = (t / period) % 1.0
    mid = g.stance / 2
    over_left = np.sin(2 * math.pi * (phase - mid + 0.25))     # +1 over the left foot
    pose.root[:, 0] = g.sway * H * over_left
    # speed v (1 + surge cos(w (t - t_off))) at w = 2 pi steps/s: fastest as the
    # trailing foot pushes off (its toe-off, where the leg reaches furthest: the hips
    # are where a steady body's are), slowest just after mid-stance
    w = 4 * math.pi / period
    t_off = (g.stance - 0.5) * period
    pose.root[:, 2] = g.speed * H * (t + g.surge / w * np.sin(w * (t - t_off)))
    pose.pitch[:] = g.lean
    pose.roll[:] = g.roll * over_left
    for side, sx, off in (("Left", 1.0, 0.0), ("Right", -1.0, 0.5)):
        y, z, pitch, toe = _foot_track(g, H, p, t, period, off)
        pose.feet[side] = np.stack([np.full_like(t, sx * p.hip_width * H * 0.9), y, z], 1)
        pose.foot_pitch[side] = pitch
        pose.toe[side] = toe
        ph = (t / period + off) % 1.0
        swing = -np.cos(2 * math.pi * (ph - mid))    # the opposite arm forward
        pose.arm_swing[("Right" if side == "Left" else "Left")] = g.arm * swing * 0.5 + 0.05
        pose.elbow[side] = np.full_like(t, g.elbow) + 0.15 * (1 + swing) * (g.elbow > 1)
    pose.spine_twist[:] = 0.06 * over_left * (g.arm / 0.35)
    pose.root[:, 1] = _ride(g, pose, H, p, t / period, period, 2 * cycles)
    return pose


def _ride(g: Gait, pose: _Pose, H: float, p: Proportions, cycle: Floats, period: float,
          steps: int, harmonics: int = 5) -> Floats:
    """``(F,)`` pelvis heights of a body riding its legs: per frame, the highest at
    which each stance leg's knee is bent as ``g.knee`` asks and a swinging leg is at
    most 99% straight, in flight no higher than a thrown body's arc; smoothed to the first ``harmonics`` harmonics of the step
    rate (``steps`` steps in the clip, whose last frame repeats the first), then
    lowered until no frame asks for more than that.  ``cycle (F,)``: time in cycles.
    A walk so vaults over its stance leg; a run sinks into it and flies between."""
    l1, l2 = p.thigh * H, p.shin * H
    below = (p.hip - p.thigh - p.shin - p.ankle) * H       # hip joints below the pelvis
    shares, bends = np.array(g.knee).T
    y = np.full(len(pose.root), np.inf)
    airborne = np.ones(len(pose.root), bool)
    for side, sx, off in (("Left", 1.0, 0.0), ("Right", -1.0, 0.5)):
        ph = (cycle + off) % 1.0
        airborne &= ph >= g.stance
        knee = np.where(ph < g.stance, np.radians(np.interp(ph / g.stance, shares, bends)),
                        np.radians(max(bends[0], SWING_KNEE)))
        reach = np.sqrt(l1 ** 2 + l2 ** 2 + 2 * l1 * l2 * np.cos(knee))
        hip = pose.root[:, [0, 2]] + [sx * p.hip_width * H, 0.0]
        horiz = np.linalg.norm(pose.feet[side][:, [0, 2]] - hip, axis=1)
        y = np.minimum(y, pose.feet[side][:, 1] + below
                       + np.sqrt(np.maximum(reach ** 2 - horiz ** 2, 0.0)))
    y = np.minimum(y, _ballistic(y, airborne, cycle * period, GRAVITY * H))
    spectrum = np.fft.rfft(y[:-1])
    keep = np.zeros_like(spectrum)
    keep[:harmonics * steps + 1:steps] = spectrum[:harmonics * steps + 1:steps]
    smooth = np.fft.irfft(keep, len(y) - 1)
    smooth = np.append(smooth, smooth[:1])
    out: Floats = smooth - max(float(np.max(smooth - y)), 0.0)
    return out


def _ballistic(y: Floats, airborne: Bools, t: Floats, gravity: float) -> Floats:
    """``(F,)``: over each run of ``airborne`` frames, the arc of a body thrown from
    ``y`` at the frame before to ``y`` at the frame after (``t (F,)`` seconds,
    ``gravity`` in units/s^2); ``inf`` elsewhere."""
    out = np.full_like(y, np.inf)
    edges = np.diff(np.concatenate([[0], airborne.astype(np.int64), [0]]))
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        if a == 0 or b == len(y):
            continue                                # clips start and end on the ground
        t0, t1 = t[a - 1], t[b]
        w = (t[a:b] - t0) / (t1 - t0)
        out[a:b] = y[a - 1] + (y[b] - y[a - 1]) * w + 0.5 * gravity * (t[a:b] - t0) * (t1 - t[a:b])
    return out


def idle_clip(H: float, fps: float, seconds: float = 4.0, p: Proportions | None = None) -> _Pose:
    p = p or Proportions()
    n = int(round(seconds * fps))
    t = np.arange(n + 1) / fps
    pose = _base(n + 1, H, p)
    w = 2 * math.pi * t / seconds
    pose.root[:, 0] = 0.01 * H * np.sin(w)                # a slow weight shift
    pose.root[:, 1] += 0.003 * H * np.sin(2 * w)         # breathing
    pose.spine_bend[:] = 0.02 * np.sin(2 * w)
    pose.head_nod[:] = 0.03 * np.sin(w + 1.0)
    return pose


def wave_clip(H: float, fps: float, seconds: float = 1.2, p: Proportions | None = None) -> _Pose:
    """One wave of the right hand: the arm rises (a quarter of the clip, at most 0.5 s),
    the forearm waves at 2.5 Hz, the arm comes down.  One play is one wave, about a
    second, as a wave in passing takes: ``repeat: 2`` over two seconds plays it at 1.2x
    (a 3 s clip played it at 2x, beyond the time-warp band, RenderConfig.inplace_band);
    a longer statement without a count waves as many times as fill it."""
    pose = idle_clip(H, fps, seconds, p)
    n = len(pose.root)
    t = np.arange(n) / fps
    ramp = min(0.5, seconds / 4)
    raise_ = _smoothstep(t / ramp) * _smoothstep((seconds - t) / ramp)
    pose.arm_down["Right"] = math.radians(78) * (1 - raise_) + math.radians(-35) * raise_
    pose.arm_swing["Right"] = 0.05 + 0.25 * raise_
    pose.elbow["Right"] = 0.15 + raise_ * (1.0 + 0.45 * np.sin(2 * math.pi * 2.5 * (t - ramp)))
    pose.spine_twist[:] = 0.05 * raise_
    return pose


def jump_clip(H: float, fps: float, p: Proportions | None = None) -> _Pose:
    """Crouch, push off, fly, land, recover; feet planted except in the air."""
    p = p or Proportions()
    seconds = 2.0
    n = int(round(seconds * fps))
    t = np.arange(n + 1) / fps
    pose = _base(n + 1, H, p)
    crouch = 0.12 * H * (np.exp(-((t - 0.55) / 0.18) ** 2) + np.exp(-((t - 1.35) / 0.15) ** 2))
    t0, t1 = 0.75, 1.2                          # take-off and landing
    air = (t > t0) & (t < t1)
    s = np.clip((t - t0) / (t1 - t0), 0, 1)
    height = 4 * 0.18 * H * s * (1 - s)
    pose.root[:, 1] = p.hip * H * 0.995 - crouch + np.where(air, height, 0.0)
    for side in ("Left", "Right"):
        pose.feet[side][:, 1] = p.ankle * H + np.where(air, height * 0.9, 0.0)
        pose.foot_pitch[side] = np.where(air, 0.3 * np.sin(math.pi * s), 0.0)
        pose.arm_swing[side] = 0.05 + 1.2 * np.exp(-((t - 0.85) / 0.2) ** 2) \
            - 0.5 * np.exp(-((t - 0.55) / 0.15) ** 2)
    pose.pitch[:] = 0.25 * crouch / (0.12 * H)
    return pose


def sit_clip(H: float, fps: float, p: Proportions | None = None) -> _Pose:
    """Sit down on a seat at knee height, stay, and stand up again."""
    p = p or Proportions()
    seconds = 5.0
    n = int(round(seconds * fps))
    t = np.arange(n + 1) / fps
    pose = _base(n + 1, H, p)
    down = _smoothstep((t - 0.3) / 1.0) * _smoothstep((seconds - 0.3 - t) / 1.0)
    seat = (p.shin + p.ankle + 0.02) * H
    pose.root[:, 1] = p.hip * H * 0.995 * (1 - down) + (seat + 0.05 * H) * down
    pose.root[:, 2] = -0.16 * H * down                    # back onto the seat
    pose.pitch[:] = 0.35 * np.sin(math.pi * np.clip((t - 0.3) / 1.0, 0, 1)) \
        + 0.35 * np.sin(math.pi * np.clip((t - (seconds - 1.3)) / 1.0, 0, 1))
    pose.arm_swing = {s: 0.05 + 0.6 * down for s in ("Left", "Right")}
    pose.elbow = {s: 0.15 + 1.0 * down for s in ("Left", "Right")}
    return pose


def turn_clip(H: float, fps: float, angle: float, p: Proportions | None = None) -> _Pose:
    """Turn on the spot by ``angle`` radians in small steps (left is positive)."""
    p = p or Proportions()
    steps = 4
    step_t = 0.45
    seconds = steps * step_t + 0.3
    n = int(round(seconds * fps))
    t = np.arange(n + 1) / fps
    pose = _base(n + 1, H, p)
    yaw = angle * _smoothstep(t / (steps * step_t))
    pose.yaw[:] = yaw
    for k, side in enumerate(("Left", "Right")):
        sx = 1.0 if side == "Left" else -1.0
        # this foot's heading only changes while it is lifted: in its steps
        fy = np.zeros_like(t)
        lift = np.zeros_like(t)
        for s in range(steps):
            if s % 2 != k:
                continue
            a, b = s * step_t, (s + 1) * step_t
            u = np.clip((t - a) / (b - a), 0, 1)
            target = angle * min((s + 2) / steps, 1.0)
            prev = fy.copy()
            turn_u = _smoothstep((u - 0.2) / 0.6)          # turn only while well lifted
            fy = np.where(t >= a, prev * (1 - turn_u) + target * turn_u, prev)
            lift += np.where((t >= a) & (t <= b), np.sin(math.pi * u), 0.0)
        fy = np.maximum.accumulate(fy) if angle > 0 else np.minimum.accumulate(fy)
        r = p.hip_width * H * 0.9
        pose.feet[side] = np.stack([sx * r * np.cos(fy), p.ankle * H + 0.08 * H * lift,
                                    -sx * r * np.sin(fy)], 1)
        pose.foot_yaw[side] = fy
    return pose


# the library ---------------------------------------------------------------------

#: The gaits by clip, slowest first within each action.
GAITS: dict[str, Gait] = {"walk": WALK, "stroll": STROLL, "brisk": BRISK,
                          "run": RUN, "jog": JOG, "fast": FAST}


def _gait(g: Gait) -> Callable[[float, float], _Pose]:
    return lambda H, fps: gait_clip(g, H, fps)


#: The library's clips: file stem -> (action, maker of its pose at height H and fps).
#: Its clip in a database is named ``action/stem`` (``walk/stroll``) and written as
#: ``action/stem.bvh``; several clips of one action are its variants, which the
#: synthesiser chooses between by speed (:meth:`padlc.motion.pieces.Synthesiser._pick`).
#: The walk comes first: a database finds its body's roles in its first clip.
CLIPS: dict[str, tuple[str, Callable[[float, float], _Pose]]] = {
    "walk": ("walk", _gait(WALK)),
    "stroll": ("walk", _gait(STROLL)),
    "brisk": ("walk", _gait(BRISK)),
    "run": ("run", _gait(RUN)),
    "jog": ("run", _gait(JOG)),
    "fast": ("run", _gait(FAST)),
    "idle": ("idle", lambda H, fps: idle_clip(H, fps)),
    "wave": ("wave", lambda H, fps: wave_clip(H, fps)),
    "jump": ("jump", lambda H, fps: jump_clip(H, fps)),
    "sit": ("sit", lambda H, fps: sit_clip(H, fps)),
    "turn_left": ("turn_left", lambda H, fps: turn_clip(H, fps, math.pi / 2)),
    "turn_right": ("turn_right", lambda H, fps: turn_clip(H, fps, -math.pi / 2)),
}


def clip_name(stem: str) -> str:
    """The database name of the library's clip ``stem``: ``action/stem``."""
    return f"{CLIPS[stem][0]}/{stem}"


#: Action names the library plays with another action's clips: (alias, action).
ALIASES = (("hop", "jump"), ("jog", "run"), ("stand", "idle"), ("stroll", "walk"),
           ("turn", "turn_left"))


def library_motions(height: float = 30.0, fps: float = 60.0) -> dict[str, Motion]:
    """Every clip of the library by its file stem (``walk``, ``stroll``, ``idle``, ...)."""
    skel = build_skeleton(height)
    return {stem: _solve(skel, make(height, fps), fps) for stem, (_, make) in CLIPS.items()}


def builtin_database(height: float = 30.0, fps: float = 60.0) -> ClipDatabase:
    """The built-in library as a clip database, in memory (no files)."""
    clips = []
    skel = None
    for stem, m in library_motions(height, fps).items():
        m, pos = normalise(m)
        skel = m.skeleton
        step = np.linalg.norm(np.diff(m.root[:, [0, 2]], axis=0), axis=1)
        speed = float(step.sum() / max(m.frames - 1, 1) * m.fps)
        name = clip_name(stem)
        clips.append(Clip(name, CLIPS[stem][0], f"(built-in {name})", m, pos, speed))
    assert skel is not None
    roles = find_roles(skel, clips[0].pos[0])
    return ClipDatabase("(built-in library)", skel, fps, tuple(clips), ALIASES, roles=roles)


def write_library(folder: str | Path, height: float = 30.0, fps: float = 60.0) -> list[Path]:
    """Write the library into ``folder`` as a clip database: ``<action>/<stem>.bvh``
    per clip (``walk/stroll.bvh``) and the index ``clips.toml`` (last), which lists
    them and the aliases.  Returns the files written."""
    from ..fileio import write_text
    from .bvh import dumps_bvh

    out = []
    root = Path(folder)
    for stem, m in library_motions(height, fps).items():
        d = root / CLIPS[stem][0]
        d.mkdir(parents=True, exist_ok=True)
        path = d / f"{stem}.bvh"
        write_text(path, dumps_bvh(m))
        out.append(path)
    index = root / INDEX_NAME
    write_text(index, library_index([p.relative_to(root) for p in out], height, fps))
    out.append(index)
    return out


def library_index(files: list[Path], height: float, fps: float) -> str:
    """The ``clips.toml`` of a written library: one ``[[clip]]`` per file (its action
    is its folder) and the ``[aliases]`` whose action is among them."""
    from ..numbers import fmt_number
    from ..version import padlc_version

    lines = [f"# padlc's built-in clip library, height {fmt_number(height)}, {fmt_number(fps)} fps,",
             f"# written by padlc {padlc_version()} (padlc clips synth).",
             "# With this index, a database loads the clips listed here, not the folders:",
             "# list any clip you add (file, action; frames = [first, last] cuts a take).",
             ""]
    actions = []
    for f in files:
        action = f.parts[0]
        actions.append(action)
        lines += ["[[clip]]", f"file = {_toml_string(f.as_posix())}",
                  f"action = {_toml_string(action)}", ""]
    lines += ["# an action name = the action whose clips play it", "[aliases]"]
    lines += [f"{_toml_key(a)} = {_toml_string(b)}" for a, b in ALIASES if b in actions]
    return "\n".join(lines) + "\n"


def _toml_key(text: str) -> str:
    return text if re.fullmatch(r"[A-Za-z0-9_-]+", text) else _toml_string(text)


def _toml_string(text: str) -> str:
    """``text`` as a TOML basic string."""
    import json

    # JSON's escapes are TOML's, except that TOML also escapes DEL
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")
