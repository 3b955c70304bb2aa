"""Turning on the spot in steps: a body that turns where it stands lifts its feet
and sets them down again, one at a time, instead of carrying them round across the
floor.

The synthesiser turns the body with the path (:mod:`padlc.motion.heading`): a walk
that sets off in a new direction after standing, waving or a wait turns on the spot
first, at up to ``RenderConfig.max_turn_rate``.  The clips meanwhile play their own
stance or first steps, and the body's turn carries the planted feet round with it,
low over the floor (the built-in square's bob turns 130 degrees into his walk after
waving: his right toe swept 0.2 heights in a third of a second, under 5 % of the
height, 23 of the 57 sliding steps of his whole take; the start-and-stop's turn back
after its wait, 16 of 68).

:func:`step_turns` finds those turns -- the steered heading (the one the
synthesiser gave the body, an in-place action's own turning left out: a spin stays a
spin) turning faster than ``TURN_RATE`` from where the root moves slower than
``TURN_SPEED`` for as long as it turns (the walk setting off meanwhile), by
``TURN_MIN`` or more in all -- and re-solves the legs there
(:func:`padlc.motion.footlock.solve_leg`) so that the feet step.  The turn is cut
into as many slots as keep each under ``RenderConfig.turn_step_degrees``, the feet
taking turns, the one on the side the body turns to first (an open step).  In its
slot a foot lifts by ``turn_step_lift`` heights, travels to where the synthesised
motion has it at the slot's end (at the turn's end, for each foot's last step) and
comes down, turning its heading with it; meanwhile the other foot stands where it
last came down, its heading held.  The lift rises over the slot's first quarter and
the foot travels in its middle 70 % (a foot that travels while it is low slides), or
more of the slot where that would swing it faster than ``SWING_SPEED`` at its peak: a
last step can be long, where the walk sets off while the body still turns (on the PyMO
rig, the courtyard guard's turn back set a foot down 0.58 heights away a quarter second
later, at 4.6 heights/s; a walking swing peaks near 2.5x the walk's 0.8-1.4).  At the
turn's first and last frames every foot is where the synthesiser put it: no blend.

Glossary: ``T`` frames; ``steered (T,)`` radians about +Y (0 = facing +Z),
unwrapped; ``wq (T, J, 4)`` world rotations, ``wp (T, J, 3)`` world positions.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import uniform_filter1d

from ..arrays import Floats, Points3, Quats
from ..config import DEFAULT, RenderConfig
from .contacts import foot_joints
from .footlock import ankle_joints, ankles, below, leg_world, separate_chains, solve_leg
from .heading import turn_xz
from .skeleton import Motion, Skeleton, qmul, qslerp, qyaw

TURN_RATE = 60.0            # degrees/s: the steered heading turning faster turns on the spot ...
TURN_SPEED = 0.3            # heights/s: ... where the root moves slower than this,
TURN_WALK = 1.0             # and on while it turns, the root slower than this
TURN_MIN = 30.0             # degrees: a shorter turn keeps its feet as the lock left them
STEP_SECONDS = 0.25         # a step takes this long or longer: a turn of two is the shortest
TRAVEL_MARGIN = 0.15        # a foot travels in its slot's middle 70 % ...
SWING_SPEED = 3.0           # heights/s: ... or more of it, to swing no faster than this
SMOOTH_SECONDS = 0.2        # the rate and the speed are read over this window


def turns(motion: Motion, height: float, steered: Floats, cuts: list[int]
          ) -> list[tuple[int, int]]:
    """The turns on the spot: ``(first, last)`` frames, none across a cut."""
    n = motion.frames
    shortest = 2 * max(int(round(STEP_SECONDS * motion.fps)), 1) + 1
    if n < shortest or len(steered) != n:
        return []
    w = max(int(round(SMOOTH_SECONDS * motion.fps)), 1)
    rate = uniform_filter1d(np.abs(np.gradient(steered)), w, mode="nearest") * motion.fps
    xz = motion.trans[:, 0][:, [0, 2]]
    step = np.linalg.norm(np.gradient(xz, axis=0), axis=1)
    speed = uniform_filter1d(step, w, mode="nearest") * motion.fps / height
    # a turn that starts where the body stands goes on as long as the heading turns
    # (a walk sets off while it still turns: held to the standing frames, the turn's
    # last step came down on a foot the lock had kept from turning with the body)
    turning = (rate > math.radians(TURN_RATE)) & (speed < TURN_WALK)
    for c in cuts:
        if 0 < c < n:
            turning[c - 1] = False
    # a turn one way, then back the other, is two turns (their net can be nothing)
    way = np.sign(uniform_filter1d(np.gradient(steered), w, mode="nearest"))
    turning[1:] &= ~((way[1:] * way[:-1]) < 0)
    seed = turning & (speed < TURN_SPEED)
    out = []
    edges = np.flatnonzero(np.diff(np.r_[0, turning.astype(np.int8), 0]))
    for a, b in zip(edges[::2], edges[1::2] - 1, strict=True):
        if not seed[a:b + 1].any():
            continue
        # (from where it stands: a walk that arrives turning keeps its clip's steps)
        a = a + int(np.argmax(seed[a:b + 1]))
        if b - a + 1 >= shortest and \
                float(np.abs(np.diff(steered[a:b + 1])).sum()) >= math.radians(TURN_MIN):
            out.append((int(a), int(b)))
    return out


def steps_feet(skel: Skeleton) -> bool:
    """Whether :func:`step_turns` steps ``skel``'s feet: two legs, neither hanging from
    the root itself (solving such a leg would turn the whole body)."""
    legs = ankle_joints(skel)
    return len(legs) == 2 and all(int(skel.parents[int(skel.parents[a])]) > 0 for a in legs)


def step_turns(motion: Motion, height: float, steered: Floats, cuts: list[int],
               config: RenderConfig = DEFAULT.render,
               weights: dict[int, Floats] | None = None,
               found: list[tuple[int, int]] | None = None) -> Motion:
    """A copy of ``motion`` whose feet step through its turns on the spot
    (:func:`turns`; see the module notes).  ``weights``: per ankle, its ``(T,)`` leg
    IK weights (the foot lock's), set to 1 over the turns whose legs this re-solves.
    ``found``: those turns, if already found (on the same root and heading)."""
    if found is None:
        found = turns(motion, height, steered, cuts)
    legs = ankles(motion)
    skel = motion.skeleton
    if not found or not steps_feet(skel):
        return motion
    rot = motion.rot.copy()
    wq, wp = leg_world(motion)     # (the legs are all the IK reads)
    feet = foot_joints(skel)
    plan = {a: (wp[:, a].copy(), wq[:, a].copy()) for a in legs}   # target, foot rotation
    toes_of = [next((f for f in feet if f != a and below(skel, f, a)), -1) for a in legs]
    touched = np.zeros(motion.frames, bool)
    for a0, b0 in found:
        _schedule(a0, b0, legs, toes_of, wp, wq, steered, height, motion.fps, config, plan)
        touched[a0:b0 + 1] = True
    idx = np.flatnonzero(touched)
    separate = separate_chains(skel, legs)
    for a, toe in zip(legs, toes_of, strict=True):
        k = int(skel.parents[a])
        h = int(skel.parents[k])
        target, foot = plan[a]
        if weights is not None:
            acc = weights.setdefault(a, np.zeros(motion.frames))
            acc[idx] = 1.0
        # (where the legs are separate chains, solving one leaves the other's hip, knee
        # and ankle where the input had them: the input's transforms serve)
        wq_n, wp_n = (wq, wp) if separate else leg_world(Motion(skel, motion.fps,
                                                                motion.trans, rot))
        solve_leg(skel, rot, wq_n[idx], wp_n[idx], idx, h, k, a, target[idx],
                  np.zeros(len(idx)), toe, foot[idx])
    return Motion(skel, motion.fps, motion.trans.copy(), rot)


def _stance(wp: Points3, steered: Floats, f: int, a0: int, at: int) -> Points3:
    """``(3,)``: where foot ``f`` stands at frame ``at`` if it keeps its place about
    the root (joint 0) that it had at ``a0``, turned with the steered heading."""
    rel = (wp[a0, f] - wp[a0, 0])[[0, 2]]
    xz = wp[at, 0, [0, 2]] + turn_xz(float(steered[at] - steered[a0]), rel[None])[0]
    out: Points3 = np.array([xz[0], wp[at, f, 1], xz[1]])
    return out


def _travel_margin(dist: float, seconds: float, height: float) -> float:
    """The share of a step's slot at either end in which its foot lifts or comes down
    without travelling: ``TRAVEL_MARGIN``, less where travelling only the rest would
    swing the foot faster than ``SWING_SPEED`` at its peak (smoothstep's, 1.5x its
    mean), none at all where even the whole slot would."""
    need = 1.5 * dist / max(seconds * SWING_SPEED * height, 1e-12)    # share of the slot
    return float(np.clip((1.0 - need) / 2.0, 0.0, TRAVEL_MARGIN))


def _schedule(a0: int, b0: int, legs: list[int], toes_of: list[int], wp: Points3,
              wq: Quats, steered: Floats, height: float, fps: float, config: RenderConfig,
              plan: dict[int, tuple[Points3, Quats]]) -> None:
    """In place: ``plan``'s ankle targets and foot rotations of both feet over the turn
    ``a0``..``b0`` (see the module notes)."""
    total = float(steered[b0] - steered[a0])         # (one way: turns() splits at a turn back)
    turned = float(np.abs(np.diff(steered[a0:b0 + 1])).sum())
    slots = max(2, int(math.ceil(math.degrees(turned) / max(config.turn_step_degrees, 1e-9))))
    step = max(int(round(STEP_SECONDS * fps)), 1)
    slots = max(2, min(slots, (b0 - a0) // step))  # each foot steps at least once
    bounds = [a0 + int(round(k * (b0 - a0) / slots)) for k in range(slots + 1)]
    # the open step: the foot on the side the body turns to goes first (the side from
    # the pose: the feet's own forward, ankle to toe; the steered heading holds still
    # over an in-place action's own turning, so it need not be where the body faces)
    root = 0.5 * (wp[a0, legs[0]] + wp[a0, legs[1]])
    fwd = np.array([math.sin(steered[a0]), math.cos(steered[a0])])   # (x, z)
    toes = [toe for toe in toes_of if toe >= 0]
    if len(toes) == 2:
        along = sum((wp[a0, t] - wp[a0, f])[[0, 2]] for t, f in zip(toes_of, legs, strict=True))
        if float(np.linalg.norm(along)) > 1e-9 * height:
            fwd = along / np.linalg.norm(along)
    side = [float(fwd[0] * (wp[a0, f, 2] - root[2]) - fwd[1] * (wp[a0, f, 0] - root[0]))
            for f in legs]
    first = 0 if (side[0] < side[1]) == (total > 0) else 1
    last = {legs[(first + k) % 2]: k for k in range(slots)}           # each foot's last slot
    lift = config.turn_step_lift * height
    # a foot stands on its lowest height over the turn, as it stood at the turn's first
    # frame (flat, if it was planted), turned to the heading of where it comes down
    floor = {f: float(wp[a0:b0 + 1, f, 1].min()) for f in legs}

    def standing(f: int, at: int) -> Quats:
        turn = float(steered[at] - steered[a0])
        out: Quats = qmul(qyaw(turn), wq[a0, f])
        return out

    held = {f: (wp[a0, f].copy(), wq[a0, f].copy()) for f in legs}
    for k in range(slots):
        mover = legs[(first + k) % 2]
        e0, e1 = bounds[k], bounds[k + 1]
        frames = np.arange(e0, e1 + 1)
        u = (frames - e0) / max(e1 - e0, 1)
        ease = u * u * (3 - 2 * u)                                    # (n,)
        # it comes down on the floor under where the synthesiser has it at the slot's
        # end (its last step: at the turn's end), and at the turn's last frame exactly
        # there (in the air, if the clip swings that foot then)
        land_at = b0 if last[mover] == k else e1
        if last[mover] == k:
            land = wp[b0, mover].copy()
        else:       # its place in the stance it turned from, turned with the body
            land = _stance(wp, steered, mover, a0, land_at)
        # (each foot's last step comes down turned as at the turn's end: landing turned
        # with the body instead, the foot that stepped first turned on the floor to it
        # while the other stepped, the PyMO courtyard guard's 52 degrees in 4 frames)
        land_rot = wq[b0, mover] if last[mover] == k else standing(mover, land_at)
        if k < slots - 1:
            land[1] = floor[mover]
        start, start_rot = held[mover]
        s0 = _travel_margin(float(np.linalg.norm((land - start)[[0, 2]])),
                            (e1 - e0) / fps, height)
        go = np.clip((u - s0) / (1.0 - 2.0 * s0), 0.0, 1.0)
        go = go * go * (3 - 2 * go)                                   # (n,) the travel
        up = np.clip(np.minimum(u, 1.0 - u) / 0.25, 0.0, 1.0)
        up = up * up * (3 - 2 * up)                                   # (n,) the lift
        target, foot = plan[mover]
        target[frames] = start + go[:, None] * (land - start)
        target[frames, 1] += lift * up
        foot[frames] = qslerp(np.broadcast_to(start_rot, (len(frames), 4)),
                              np.broadcast_to(land_rot, (len(frames), 4)), go)
        held[mover] = (land, land_rot.copy())
        for f in legs:
            if f == mover:
                continue
            pos, f_rot = held[f]
            t_f, r_f = plan[f]
            t_f[frames] = pos
            r_f[frames] = f_rot
            if k == 0:          # standing from the first slot: down on the floor
                t_f[frames, 1] = pos[1] + ease * (floor[f] - pos[1])
                held[f] = (np.array([pos[0], floor[f], pos[2]]), f_rot)
            if k == slots - 1:  # the last: to where the turn's end has it
                t_f[frames] = t_f[frames] + ease[:, None] * (wp[b0, f] - t_f[frames])
                r_f[frames] = qslerp(np.broadcast_to(f_rot, (len(frames), 4)),
                                     np.broadcast_to(wq[b0, f], (len(frames), 4)), ease)
