"""The built-in clip library: a procedural biped and its clips, made by padlc.

No motion capture is needed to render: ``builtin_database()`` builds, in
memory, a BVH skeleton for a human of a given height (hips, spine, chest, neck,
head, shoulders, arms, forearms, hands, thighs, shins, feet, toes; Y up, facing
+Z, left on +X) and cyclic clips for walk, run, idle, wave, jump, sit and
turning in place.  ``padlc clips synth OUT_DIR`` writes the same library as BVH
files laid out as a database (``walk/walk.bvh``, ...), with a ``clips.toml``
index that lists them and carries the library's aliases (``stroll`` plays
``walk``), so that the written folder renders as the built-in library does.

Gaits are built foot-first: each foot is planted at a fixed world point for
its stance phase and swings to its next footprint along a raised arc; the legs
are solved by two-bone IK from the hips to those targets, so the contact foot
cannot skate by construction.  The pelvis bobs twice and sways once per
cycle, the arms swing against the legs, the spine counter-rotates.  Cycles
span whole periods, so their last frame flows into their first and the motion
graph finds clean loops.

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

from ..arrays import Floats, Matrices, Points3, Quats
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
        add(f"{side}ToeBase", foot, (0.0, -p.ankle, p.foot), end=(0.0, 0.0, 0.04))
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
    arm_swing: dict[str, Floats]     # side -> (F,) shoulder forward angle
    arm_down: dict[str, Floats]      # side -> (F,) angle from T-pose down
    elbow: dict[str, Floats]         # side -> (F,) elbow bend
    spine_twist: Floats         # (F,) yaw of the chest against the pelvis
    spine_bend: Floats          # (F,) forward bend of the chest
    head_nod: Floats            # (F,)


def _reachable(skel: Skeleton, pose: _Pose) -> None:
    """Lower the pelvis where a foot target is out of the legs' reach (knees at
    most 99% straight), smoothly: the feet then land exactly on their targets,
    and the pelvis dips at double support as a walker's does."""
    ix = {n: k for k, n in enumerate(skel.names)}
    y = pose.root[:, 1].copy()
    for side in ("Left", "Right"):
        up, leg, foot = ix[f"{side}UpLeg"], ix[f"{side}Leg"], ix[f"{side}Foot"]
        reach = 0.99 * (np.linalg.norm(skel.offsets[leg]) + np.linalg.norm(skel.offsets[foot]))
        off = skel.offsets[up]
        hip_xz = pose.root[:, [0, 2]] + np.stack(
            [off[0] * np.cos(pose.yaw), -off[0] * np.sin(pose.yaw)], 1)
        horiz = np.linalg.norm(pose.feet[side][:, [0, 2]] - hip_xz, axis=1)
        vert = np.sqrt(np.maximum(reach ** 2 - horiz ** 2, 0.0))
        y = np.minimum(y, pose.feet[side][:, 1] + vert - off[1])
    # smooth the dips (a short moving minimum then average keeps them reachable)
    k = 5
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


# clips ---------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Gait:
    speed: float                # heights per second
    cadence: float              # steps per second
    stance: float               # share of a cycle a foot is on the ground
    lift: float                 # swing height, heights
    bob: float                  # pelvis bob, heights
    lean: float                 # forward lean, radians
    arm: float                  # arm swing amplitude, radians
    elbow: float                # mean elbow bend, radians
    flight: bool = False        # a run: both feet leave the ground


WALK = Gait(0.8, 1.9, 0.62, 0.06, 0.012, 0.04, 0.35, 0.25)
RUN = Gait(2.2, 2.9, 0.34, 0.12, 0.025, 0.16, 0.8, 1.35, True)


def _still(n: int, value: float = 0.0) -> Floats:
    return np.full(n, value, np.float64)


def _base(n: int, H: float, p: Proportions) -> _Pose:
    feet = {s: np.tile([sx * p.hip_width * H, p.ankle * H, 0.0], (n, 1))
            for s, sx in (("Left", 1.0), ("Right", -1.0))}
    return _Pose(root=np.tile([0.0, p.hip * H * 0.995, 0.0], (n, 1)), yaw=_still(n),
                 pitch=_still(n), roll=_still(n), feet=feet,
                 foot_pitch={s: _still(n) for s in feet}, foot_yaw={s: _still(n) for s in feet},
                 arm_swing={s: _still(n, 0.05) for s in feet},
                 arm_down={s: _still(n, math.radians(78)) for s in feet},
                 elbow={s: _still(n, 0.15) for s in feet}, spine_twist=_still(n),
                 spine_bend=_still(n), head_nod=_still(n))


def gait_clip(g: Gait, H: float, fps: float, cycles: int = 2,
              p: Proportions | None = None) -> _Pose:
    """A straight gait along +Z: feet planted at footprints, swinging between them."""
    p = p or Proportions()
    period = 2.0 / g.cadence                    # one cycle = two steps
    n = int(round(cycles * period * fps))
    t = np.arange(n + 1) / fps                  # the last frame equals the first, shifted
    v = g.speed * H
    stride = v * period
    pose = _base(n + 1, H, p)
    phase = (t / period) % 1.0
    pose.root[:, 2] = v * t
    hip_h = p.hip * H * (0.985 if not g.flight else 0.97)
    pose.root[:, 1] = hip_h + g.bob * H * np.cos(4 * math.pi * phase)
    pose.root[:, 0] = 0.012 * H * np.sin(2 * math.pi * phase) * (0.4 if g.flight else 1.0)
    pose.pitch[:] = g.lean
    pose.roll[:] = 0.03 * np.sin(2 * math.pi * phase)
    for side, sx, off in (("Left", 1.0, 0.0), ("Right", -1.0, 0.5)):
        ph = (t / period + off) % 1.0
        k = np.floor(t / period + off)          # footprint index
        # stance: planted at footprint k (centred under the hip at mid-stance)
        mid = (k + g.stance / 2 - off) * period
        z_plant = v * mid
        in_stance = ph < g.stance
        u = (ph - g.stance) / (1 - g.stance)     # swing progress 0..1
        # the foot rises before it travels and lands before it stops travelling
        # down: near the ground it moves vertically, as at toe-off and heel strike
        hold = 0.0 if g.flight else 0.18        # a runner's foot leaves at once
        z_swing = v * ((k + g.stance / 2 - off) * period) + stride * _smoothstep(
            (u - hold) / (1 - 2 * hold))
        z = np.where(in_stance, z_plant, z_swing)
        y = p.ankle * H + np.where(in_stance, 0.0, g.lift * H * np.sin(math.pi * np.clip(u, 0, 1)))
        pose.feet[side] = np.stack([np.full_like(t, sx * p.hip_width * H * 0.9), y, z], 1)
        # toe-off and heel strike: a little pitch around the ends of the stance
        pose.foot_pitch[side] = np.where(in_stance, 0.0, 0.35 * np.sin(math.pi * np.clip(u, 0, 1)))
        swing = -np.cos(2 * math.pi * (ph - g.stance / 2))   # opposite arm forward
        pose.arm_swing[("Right" if side == "Left" else "Left")] = g.arm * swing * 0.5 + 0.05
        pose.elbow[side] = np.full_like(t, g.elbow) + 0.15 * (1 + swing) * (g.elbow > 1)
    pose.spine_twist[:] = 0.12 * np.sin(2 * math.pi * phase) * (g.arm / 0.35) * 0.5
    return pose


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


def wave_clip(H: float, fps: float, seconds: float = 3.0, p: Proportions | None = None) -> _Pose:
    pose = idle_clip(H, fps, seconds, p)
    n = len(pose.root)
    t = np.arange(n) / fps
    raise_ = _smoothstep(t / 0.5) * _smoothstep((seconds - t) / 0.5)
    pose.arm_down["Right"] = math.radians(78) * (1 - raise_) + math.radians(-35) * raise_
    pose.arm_swing["Right"] = 0.05 + 0.25 * raise_
    pose.elbow["Right"] = 0.15 + raise_ * (1.0 + 0.45 * np.sin(2 * math.pi * 2.0 * t))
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

CLIPS: dict[str, Callable[[float, float], _Pose]] = {
    "walk": lambda H, fps: gait_clip(WALK, H, fps),
    "run": lambda H, fps: gait_clip(RUN, H, fps),
    "idle": lambda H, fps: idle_clip(H, fps),
    "wave": lambda H, fps: wave_clip(H, fps),
    "jump": lambda H, fps: jump_clip(H, fps),
    "sit": lambda H, fps: sit_clip(H, fps),
    "turn_left": lambda H, fps: turn_clip(H, fps, math.pi / 2),
    "turn_right": lambda H, fps: turn_clip(H, fps, -math.pi / 2),
}


#: Action names the library plays with another action's clips: (alias, action).
ALIASES = (("hop", "jump"), ("jog", "run"), ("stand", "idle"), ("stroll", "walk"),
           ("turn", "turn_left"))


def library_motions(height: float = 30.0, fps: float = 60.0) -> dict[str, Motion]:
    skel = build_skeleton(height)
    return {name: _solve(skel, make(height, fps), fps) for name, make in CLIPS.items()}


def builtin_database(height: float = 30.0, fps: float = 60.0) -> ClipDatabase:
    """The built-in library as a clip database, in memory (no files)."""
    clips = []
    skel = None
    for name, m in library_motions(height, fps).items():
        m, pos = normalise(m)
        skel = m.skeleton
        step = np.linalg.norm(np.diff(m.root[:, [0, 2]], axis=0), axis=1)
        speed = float(step.sum() / max(m.frames - 1, 1) * m.fps)
        clips.append(Clip(f"{name}/{name}", name, f"(built-in {name})", m, pos, speed))
    assert skel is not None
    roles = find_roles(skel, clips[0].pos[0])
    return ClipDatabase("(built-in library)", skel, fps, tuple(clips), ALIASES, roles=roles)


def write_library(folder: str | Path, height: float = 30.0, fps: float = 60.0) -> list[Path]:
    """Write the library into ``folder`` as a clip database: ``<action>/<action>.bvh``
    per clip and the index ``clips.toml`` (last), which lists them and the aliases.
    Returns the files written."""
    from ..fileio import write_text
    from .bvh import dumps_bvh

    out = []
    root = Path(folder)
    for name, m in library_motions(height, fps).items():
        d = root / name
        d.mkdir(parents=True, exist_ok=True)
        path = d / f"{name}.bvh"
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
