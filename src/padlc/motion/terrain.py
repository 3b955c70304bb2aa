"""Feet on the ground under them, not on the ground under the body.

The synthesiser stands each frame's clip on the PCAL's height under the root
(the ground line, one height a frame): on flat ground that is every foot's
floor, on a slope it is not.  Read by an independent ray caster on the shared
truck town, a walk's uphill foot went 12 % of the height into the bank and a
run's 23 % (0.4 m), with 160 and 216 frames a foot more than 1 % below the
ground under it, while the report, measuring against the ground line, saw none.

Given the scene's ground (``ground(x, z)``, the planner grid's
:meth:`~padlc.scene.grid.Grid.floor_under`), before the foot lock:

- each ankle keeps its clip's height over the floor, the floor being the ground
  under the ankle rather than under the body (:class:`padlc.motion.floor.Terrain`:
  the ground, or the PCAL's own heights where those are not the ground, plus the
  ground's rise from under the body's path to under the foot): it is raised
  (uphill) or lowered (downhill) by ``d (T, L)``, at most ``MAX_RISE``, no leg
  folded past ``FOLD`` for it; over falling ground a foot up in the air is carried
  with the body instead, kept above the ground (``AIRBORNE``);
- the pelvis is lowered by what the legs need to reach their ankles no more
  stretched than they are (a bent, swinging leg to ``STRETCH`` of its length
  first; :func:`_reach`), through a running maximum and a moving average of
  ``window`` frames either side, as :func:`padlc.motion.floor.keep_above_floor`
  smooths its lift (never less than a frame's need, no pop): the downhill leg
  keeps its extension and the uphill one bends, as people walk on a slope (lowered
  by the downhill foot's whole drop, a run's hips sank to 0.25 of the height over
  the ground where a foot swung far down the bank);
- each leg (hip, knee, ankle) is re-solved by two-bone IK
  (:func:`padlc.motion.footlock.solve_leg`) to the new ankle, the foot turned
  from the level to the ground's slope under it (its normal, from the ground's
  differences over a tenth of the height either side, at most ``MAX_TILT``) where
  it is near the ground (``TILTED``).

The foot lock and the floor pass then read each foot's height over the ground
under it (:meth:`padlc.motion.floor.Terrain.under`).  Flat ground leaves the motion as
it is (:func:`padlc.motion.synth.render_subject` then passes no terrain at all).

Glossary: ``T`` frames, ``L`` legs; ``line (T,)`` the ground under the root.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import maximum_filter1d, uniform_filter1d

from ..arrays import Floats, Points3, Positions, Quats
from .contacts import foot_joints
from .floor import GroundField, Terrain, lowest_point
from .footlock import _between, ankle_joints, below, leg_world, solve_leg
from .skeleton import Motion, Skeleton, qmul

#: Below this share of the height, a foot's ground is its body's (nothing to do).
FLAT = 1e-4
#: PCAL heights within this share of the height of the ground under the path are on it
#: (the planner drapes within 0.02); further off (twice this and more), their own.
TRUST = 0.05
#: Over a falling ground, a foot whose lowest point is this high over its body's floor
#: (shares of the height) stands on the ground under it, and this high is carried with
#: the body (a foot swinging over the far side of a bank, or a ledge's edge, stays
#: up; it follows the ground down as it lands), in between eased; never below the
#: ground.  Over a rising ground it always keeps its height over it (carried, a
#: walk's swinging feet skimmed the slope: landing 9 % of the height a frame fast,
#: 0.22 of its steps skating on a 13-degree hill).
AIRBORNE = (0.02, 0.08)
#: A raised ankle comes no nearer its hip than this share of the leg's length (raised by
#: the ground's rise and the pelvis's drop both, a run's swinging foot folded its leg
#: against the hip and the knee flipped over, 0.45 heights in a frame).
FOLD = 0.5
#: A foot whose lowest point is this high over its body's floor (shares of the height)
#: is turned to the slope under it fully, and this high not at all (a walk's feet swing
#: lower than that: turned while they swing, they come down on the slope with no turn
#: to make; a run's swing high, and turned there with every crease of the ground they
#: passed over, a toe moved 0.185 heights in a frame on the truck town's bank).
TILTED = (0.1, 0.2)
#: A foot's floor is at most this far (a share of the height) above or below its body's.
MAX_RISE = 0.2
#: A leg bent more than this (hip to ankle, over its length) stretches before the
#: pelvis comes down for it.
STRETCH = 0.97
#: The steepest slope (degrees) a foot is turned to.
MAX_TILT = 35.0
#: The ground's slope under a foot is its rise over this share of the height either side.
SLOPE_SPAN = 0.1


def _legs(skel: Skeleton) -> list[tuple[int, int, int, list[int]]]:
    """(hip, knee, ankle, its toes among the foot joints) of each leg whose hip is
    not the root."""
    feet = foot_joints(skel)
    out = []
    for a in ankle_joints(skel):
        k = int(skel.parents[a])
        h = int(skel.parents[k])
        if int(skel.parents[h]) < 0:
            continue                        # (turning the root would tilt the body)
        out.append((h, k, a, [f for f in feet if f != a and below(skel, f, a)]))
    return out


def _tilt(ground: GroundField, at: Positions, span: float, rise: Floats) -> Quats:
    """``(T, 4)``: the turn from +Y to the ground's normal under ``at (T, 3)`` (none
    where the ground is the body's floor, ``rise`` 0, or unknown around it)."""
    x, z = at[:, 0], at[:, 2]
    dx = (ground(x + span, z) - ground(x - span, z)) / (2 * span)
    dz = (ground(x, z + span) - ground(x, z - span)) / (2 * span)
    known = np.isfinite(dx) & np.isfinite(dz) & (rise != 0)
    dx, dz = np.where(known, dx, 0.0), np.where(known, dz, 0.0)
    steep = math.tan(math.radians(MAX_TILT))
    grade = np.hypot(dx, dz)
    cap = np.where(grade > steep, steep / np.maximum(grade, 1e-12), 1.0)
    normal = np.stack([-dx * cap, np.ones_like(dx), -dz * cap], axis=1)
    up = np.tile([0.0, 1.0, 0.0], (len(at), 1))
    return _between(up, normal)


def _reach(hip: Points3, knee: Points3, ankle: Points3, rise: Floats) -> Floats:
    """``(T,)``: how far the pelvis must come down for a leg (its joints' world
    positions, each ``(T, 3)``) to reach its ankle raised by ``rise (T,)`` no more
    stretched than it is (a swinging, bent leg may stretch to ``STRETCH`` of its
    length first): a downhill stance foot keeps its leg's own extension; a foot
    swinging over the ground below does not pull the body down to it."""
    length = np.linalg.norm(knee - hip, axis=1) + np.linalg.norm(ankle - knee, axis=1)
    allowed = np.maximum(np.linalg.norm(ankle - hip, axis=1), STRETCH * length)
    v = ankle - hip
    v[:, 1] += rise
    across = v[:, 0] ** 2 + v[:, 2] ** 2
    down = -v[:, 1] - np.sqrt(np.maximum(allowed ** 2 - across, 0.0))
    out: Floats = np.where(np.linalg.norm(v, axis=1) > allowed, np.maximum(down, 0.0), 0.0)
    return out


def _unfolded(hip: Points3, knee: Points3, ankle: Points3, lift: Floats) -> Floats:
    """``lift (T,)`` of the ankle, less where it would bring the ankle nearer the hip
    than ``FOLD`` of the leg's length (never below the clip's own ankle: a run's knee
    comes up further than that in its swing)."""
    length = np.linalg.norm(knee - hip, axis=1) + np.linalg.norm(ankle - knee, axis=1)
    v = ankle - hip
    across = v[:, 0] ** 2 + v[:, 2] ** 2
    ceiling = -np.sqrt(np.maximum((FOLD * length) ** 2 - across, 0.0))     # (T,) of v_y
    out: Floats = np.maximum(np.minimum(v[:, 1] + lift, ceiling), v[:, 1]) - v[:, 1]
    return out


def fit_terrain(motion: Motion, terrain: Terrain, height: float, window: int) -> Motion:
    """``motion`` with its feet on ``terrain`` (see the module notes)."""
    legs = _legs(motion.skeleton)
    if not legs or motion.frames == 0:
        return motion
    wq, wp = leg_world(motion)
    ankles = [a for _, _, a, _ in legs]
    line, ground = terrain.line, terrain.ground
    d = terrain.under(wp[:, ankles]) - line[:, None]                         # (T, L)
    if not d.any():
        return motion
    d = np.clip(d, -MAX_RISE * height, MAX_RISE * height)
    # (T, L): how far each foot's lowest point is over its body's floor, and how much
    # it is down (1) or up in the air (0), on a smoothstep between the AIRBORNE heights
    up = np.stack([lowest_point(motion.skeleton, wq, wp, [a, *toes])
                   for _, _, a, toes in legs], axis=1) - line[:, None]
    u = np.clip((AIRBORNE[1] * height - up) / ((AIRBORNE[1] - AIRBORNE[0]) * height), 0.0, 1.0)
    down = u * u * (3 - 2 * u)
    need = np.zeros(motion.frames)                                             # (T,)
    for i, (h, k, a, _) in enumerate(legs):
        need = np.maximum(need, _reach(wp[:, h], wp[:, k], wp[:, a], d[:, i] * down[:, i]))
    w = 2 * max(int(window), 1) + 1
    drop = np.maximum(uniform_filter1d(maximum_filter1d(need, w, mode="nearest"), w,
                                       mode="nearest"), need)
    trans, rot = motion.trans.copy(), motion.rot.copy()
    trans[:, 0, 1] -= drop
    wp = wp.copy()
    wp[..., 1] -= drop[:, None]
    frames = np.arange(motion.frames)
    for i, (h, k, a, toes) in enumerate(legs):
        # as high over the ground under it as the clip has it over its floor; a foot up
        # in the air over a falling ground is carried with the body instead (never below
        # the ground: its lowest point); no leg folded past FOLD of its length by it
        full = d[:, i] + drop
        lift = np.where(d[:, i] >= 0, full, np.maximum(down[:, i] * full, full - up[:, i]))
        target = wp[:, a].copy()
        target[:, 1] += _unfolded(wp[:, h], wp[:, k], wp[:, a], lift)
        # turned to the slope near it (high in the air, as the clip has it: TILTED)
        tilt = _tilt(ground, wp[:, a], SLOPE_SPAN * height, d[:, i])
        near = np.clip((TILTED[1] * height - up[:, i:i + 1])
                       / ((TILTED[1] - TILTED[0]) * height), 0.0, 1.0)
        near = near * near * (3 - 2 * near)
        tilt = tilt * near + np.array([1.0, 0.0, 0.0, 0.0]) * (1 - near)
        tilt /= np.linalg.norm(tilt, axis=1, keepdims=True)
        foot = qmul(tilt, wq[:, a])
        solve_leg(motion.skeleton, rot, wq, wp, frames, h, k, a, target,
                  np.zeros(motion.frames), toe=toes[0] if toes else -1, foot=foot)
    return Motion(motion.skeleton, motion.fps, trans, rot)
