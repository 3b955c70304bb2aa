"""Foot locking: planted feet stay put, by two-bone IK on each leg.

Path following keeps the stride matched to the travel, but turning the body
along a curved path (and blending seams) still slides a planted foot a
little.  After synthesis, each foot's contact phases are found (low and
slow, as the quality report measures them); during a contact the ankle is
pinned where it is slowest (a foot that slides, where it came down, no higher than
where it settles), with a short blend in and out, and the leg
(hip -> knee -> ankle) is re-solved so the ankle reaches the pin: the knee
stays in its own bend plane and the foot keeps its world orientation.

Glossary: ``wq (F, J, 4)`` world rotations, ``wp (F, J, 3)`` world positions.
"""

from __future__ import annotations

import numba
import numpy as np

from ..arrays import Bools, Floats, Ints, Points3, Positions, Quats
from ..config import DEFAULT, RenderConfig
from .contacts import CONTACT_HEIGHT, CONTACT_SPEED, foot_joints, lows_and_speeds
from .floor import Terrain, lowest_point
from .skeleton import Motion, Skeleton, cross3, heading, qconj, qmul, qrot, qyaw, world_transforms

STOP_REACH = 0.12        # heights: a stop's pin at most this far from the stand's own foot
SLIDING = 0.05           # heights: a contact whose foot travels this far slides (pin at landing)
KNEE_LEAD = 0.05         # the IK's bend plane leans this much (x the thigh) over the toes
SWING_SECONDS = 0.6      # a swing this short carries one pin's correction into the next's
LAND_SPEED = 2.5        # heights/s: a foot landing faster is not drawn to its landing spot
STOP_STEP_SECONDS = 0.3  # a stop too far for the stand's pose steps into it this long,
STEP_LIFT = 0.25         # ... lifting its foot, and setting it down, in this share of it,
SETTLE = 0.002           # ... where the stand's foot settles (heights a frame, moving less)


def world(motion: Motion) -> tuple[Quats, Positions]:
    return world_transforms(motion.skeleton, motion.trans, motion.rot)


def leg_world(motion: Motion) -> tuple[Quats, Positions]:
    """World transforms of the feet (:func:`foot_joints`) and their ancestors (the
    legs, the root); the other joints' are NaN (the lock reads none of them)."""
    return world_transforms(motion.skeleton, motion.trans, motion.rot,
                            tuple(foot_joints(motion.skeleton)))


def _between(a: Points3, b: Points3) -> Quats:
    """Shortest-arc quaternions turning directions a (n, 3) onto b (n, 3)."""
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    c = cross3(a, b)
    d = np.sum(a * b, axis=1)
    q = np.concatenate([(1.0 + d)[:, None], c], axis=1)
    bad = (1.0 + d) < 1e-9          # opposite directions: any perpendicular axis
    if bad.any():
        axis = np.cross(a[bad], np.array([1.0, 0.0, 0.0]))
        weak = np.linalg.norm(axis, axis=1) < 1e-6
        axis[weak] = np.cross(a[bad][weak], np.array([0.0, 0.0, 1.0]))
        q[bad] = np.concatenate([np.zeros((int(bad.sum()), 1)), axis], axis=1)
    unit: Quats = q / np.linalg.norm(q, axis=1, keepdims=True)
    return unit


def ankles(motion: Motion) -> list[int]:
    """Ankle joints: foot joints whose parent (knee) and grandparent (hip) exist."""
    return ankle_joints(motion.skeleton)


def ankle_joints(skel: Skeleton) -> list[int]:
    """Ankle joints of ``skel`` (:func:`ankles`)."""
    out: list[int] = []
    for f in foot_joints(skel):
        k = int(skel.parents[f])
        if k < 0 or int(skel.parents[k]) < 0:
            continue
        # the ankle is the foot joint nearest the knee (toes hang below it, however
        # many joints down: a toe's end joint is no leg of its own)
        if f in out or any(below(skel, f, a) for a in out):
            continue
        out.append(f)
    return out


def separate_chains(skel: Skeleton, legs: list[int]) -> bool:
    """Whether no leg's hip, knee or ankle (``legs``: ankles) is another leg's joint or
    an ancestor of one: then solving one leg leaves every other leg's world transforms
    as they were, and one forward-kinematics pass serves them all."""
    chains = [(int(skel.parents[int(skel.parents[a])]), int(skel.parents[a]), a)
              for a in legs]
    for i, mine in enumerate(chains):
        for j, other in enumerate(chains):
            if i != j and any(o == m or below(skel, o, m) for m in mine for o in other):
                return False
    return True


def _runs(mask: Bools) -> list[tuple[int, int]]:
    runs: list[tuple[int, int]] = []
    start: int | None = None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        elif not m and start is not None:
            runs.append((start, i - 1))
            start = None
    if start is not None:
        runs.append((start, len(mask) - 1))
    return runs


def lock_feet(motion: Motion, height: float, blend: int | None = None,
              min_run: int | None = None, passes: int = 2, config: RenderConfig = DEFAULT.render,
              weights: dict[int, Floats] | None = None, still: Bools | None = None,
              cuts: list[int] | None = None, planted: Bools | None = None,
              turned: list[int] | None = None, floor: Floats | None = None,
              ground: Terrain | None = None) -> Motion:
    """A copy of ``motion`` with each ankle pinned during its contacts (contacts
    are found again after each pass: pinning can make neighbours count).
    ``weights``, if given, gets per ankle joint whose leg is re-solved its
    ``(F,)`` correction weights (0: the leg is the synthesiser's, 1: fully
    pinned; the larger of the passes').  ``still (F,)``: frames where the body
    stands (idle material, and the blend into it): there a low foot is planted
    however fast the blend moves it, and a contact that reaches such frames is
    pinned where the foot came down, not where it ends up: a walk that stops keeps
    its feet where its last steps put them instead of gliding them into the idle's
    stance.  ``cuts``: frames where a statement starts away from where the one before
    ended (the story moves the character): no pin, blend or speed bound reaches across
    one.  ``planted (F, K)``: where each foot (:func:`foot_joints`) is planted in the
    source clip: there a low foot is in contact however fast it moves (a clip played
    faster than the body travels slides its planted foot backwards).  ``min_run``: the
    fewest frames of a contact that is pinned (None: ``config.lock_min_seconds``).
    ``turned``: the last frames of turns on the spot whose feet
    :func:`padlc.motion.turnstep.step_turns` steps round after the lock: a contact
    held across one keeps its pin's place, but from there on the heading the body
    turned the foot to, in one frame (inside the turn's steps, which take the foot
    from the lock's pose at the turn's first frame to its pose at the last; without
    them, the foot's heading would change there in one frame).  ``floor (F,)``: the
    floor under the body, no pinned foot goes below it; ``ground``: the floor under
    each foot on uneven ground (:class:`padlc.motion.floor.Terrain`), read instead, its
    contacts found over it."""
    nb = blend if blend is not None else max(int(round(config.lock_blend_seconds * motion.fps)), 2)
    if min_run is None:
        min_run = max(int(round(config.lock_min_seconds * motion.fps)), 2)
    for _ in range(passes):
        motion = _lock_once(motion, height, nb, min_run, config, weights, still, cuts or [],
                            planted, turned or [], floor, ground)
    return motion


def _lock_once(motion: Motion, height: float, blend: int, min_run: int,
               config: RenderConfig, weights: dict[int, Floats] | None = None,
               still: Bools | None = None, cuts: list[int] | None = None,
               planted: Bools | None = None, turned: list[int] | None = None,
               floor: Floats | None = None, ground: Terrain | None = None) -> Motion:

    skel = motion.skeleton
    legs = ankles(motion)
    if not legs or motion.frames < 3:
        return motion

    rot = motion.rot.copy()
    wq0, wp = leg_world(motion)
    separate = separate_chains(skel, legs)
    feet = foot_joints(skel)
    # find contacts a little more generously than the quality report does, so
    # that its contact frames fall inside the pinned run, not in the blend
    # (one pass for both: their heights and speeds are the same)
    if ground is not None:
        # heights over the ground under each foot (speeds are across it: the same)
        over = wp.copy()
        over[:, feet, 1] -= ground.under(wp[:, feet])
        up, speed = lows_and_speeds(over, tuple(feet), motion.fps)
    else:
        up, speed = lows_and_speeds(wp, tuple(feet), motion.fps)
    low = up < config.lock_height_factor * CONTACT_HEIGHT * height
    con_all = low & (speed < config.lock_speed_factor * CONTACT_SPEED * height)
    anyway = np.zeros_like(con_all)
    if still is not None and still.any():
        anyway |= still[:, None]
    if planted is not None and planted.any():
        anyway |= planted
    if anyway.any():
        con_all = np.where(anyway, low & (speed < np.inf), con_all)
    cut = sorted(c for c in set(cuts or []) if 0 < c < motion.frames)
    ends = sorted(b for b in set(turned or []) if 0 < b < motion.frames)
    busy: list[tuple[int, int]] = []        # the stops' steps so far: one foot at a time
    for a in legs:
        # the ankle is planted when it, or one of its toes, is in contact
        mine = [i for i, f in enumerate(feet) if f == a or below(skel, f, a)]
        con_a = np.asarray(con_all[:, mine].any(axis=1))
        gap = int(round(config.lock_merge_seconds * motion.fps))
        runs = _runs(con_a)
        for (_, e0), (s1, _) in zip(runs, runs[1:], strict=False):
            if s1 - e0 - 1 <= gap:          # one contact, broken for a frame or two
                con_a[e0 + 1:s1] = True
        for c in cut:                       # a contact never runs across a cut
            con_a[c - 1] = False
        foot_heading = heading(wq0[:, a])
        k = int(skel.parents[a])
        h = int(skel.parents[k])
        target = wp[:, a].copy()
        yaw = np.zeros(motion.frames)
        weight = np.zeros(motion.frames)
        con_self = np.asarray(con_all[:, feet.index(a)]) if a in feet else con_a
        toes = [f for f in feet if f != a and below(skel, f, a)]
        touch = None
        under = floor if ground is None else \
            ground.under(wp[:, a][:, None])[:, 0]                      # (F,) under the ankle
        if under is not None:
            # (F,) the ankle's height at which the foot's lowest point (its joints and
            # their End Sites, turned as synthesised: the solve keeps the foot's
            # orientation) stands on the floor
            touch = under - (lowest_point(skel, wq0, wp, [a, *toes]) - wp[:, a, 1])
        pins: list[tuple[int, int]] = []
        xz = wp[:, a][:, [0, 2]]
        step_xz = np.linalg.norm(xz[1:] - xz[:-1], axis=1)                # (T - 1,)
        mid_xz = np.linalg.norm((xz[2:] - xz[:-2]) / 2.0, axis=1)        # (T - 2,)
        for r0, r1 in _runs(con_a):
            if r1 - r0 + 1 < min_run:
                continue
            # pin where the foot is slowest: the heart of the contact
            # (np.gradient of the contact's x, z: one-sided at its ends, central
            # between, the same numbers as on the stretch alone)
            pace = np.r_[step_xz[r0], mid_xz[r0:r1 - 1], step_xz[r1 - 1]] if r1 > r0 \
                else np.zeros(1)
            slowest = r0 + int(np.argmin(pace))
            settled = slowest
            if float(np.linalg.norm(wp[r1, a, [0, 2]] - wp[r0, a, [0, 2]])) > SLIDING * height:
                # a foot the synthesis slides along the floor (a clip outpacing the
                # travel): held where it came down, as a foot is, so that the pin
                # starts with no correction and grows with the slide
                slowest = r0
            # the point that bears the contact: the ankle while it is down, else the
            # lowest toe (a foot rolling heel to toe turns about its toes; pinning
            # the ankle there would drag the toes); hold that point, not the ankle
            frames = np.arange(r0 + 1, r1 + 1)
            bearer = np.full(len(frames), a, np.int64)         # (n,) the joint bearing it
            if toes:
                lowest = np.asarray(toes)[np.argmin(wp[frames][:, toes, 1], axis=1)]
                bearer = np.where(con_self[frames], a, lowest)
            drift = np.zeros((r1 - r0 + 1, 3))
            drift[1:] = np.cumsum(wp[frames, bearer] - wp[frames - 1, bearer], axis=0)
            m, pinned = slowest, wp[r0:r1 + 1, a] - (drift - drift[slowest - r0])
            if settled != slowest:
                # held where it came down, but no higher than where it settles: a
                # foot comes down heel first and its ankle sinks as it flattens; held
                # at its landing's height, a sliding contact's foot hovered over the
                # floor (planted ankles over their sources', median row: the built-in
                # library's renders 0.80 % H, 0.38 % now; the PyMO long straight's
                # 1.12 %, 0.33 % now) and swung on from there, out of the skating
                # measure's reach
                sunk = wp[r0:r1 + 1, a, 1] - (drift[:, 1] - drift[settled - r0, 1])
                pinned[:, 1] = np.minimum(pinned[:, 1], sunk)
            if touch is not None:
                # and no higher than the synthesised ankle, down to where the foot stands
                # on the floor: its height is the source's own roll (the heel coming
                # down, rising again to the toes); held at its slowest frame's height, a
                # foot that came down heel first stood on its heel with its toes up (the
                # built-in village's alice, 2.9 % H for 20 frames of a stance)
                lowered = np.maximum(np.minimum(pinned[:, 1], wp[r0:r1 + 1, a, 1]),
                                     touch[r0:r1 + 1])
                pinned[:, 1] = np.minimum(pinned[:, 1], lowered)
            step_at, step_go, land_at = -1, np.zeros(0), -1
            if still is not None and bool(still[r0:r1 + 1].any()):
                # a stop: held where it came down across the floor (not in the air:
                # the blend into the stand may still lower it), unless the stand's
                # pose is too far from there for the leg (a run's long last stride)
                held = wp[r0:r1 + 1, a] - (drift - drift[0])
                held[:, 1] = wp[r0:r1 + 1, a, 1]
                reach = np.linalg.norm((held - wp[r0:r1 + 1, a])[:, [0, 2]], axis=1)
                if float(reach.max()) <= STOP_REACH * height:
                    m, pinned = r0, held
                else:
                    # too far for that: held where it came down until the body stands,
                    # then a step into the stand's own place (kept there, the leg could
                    # not reach it from the stand: the built-in courtyard's guard stood
                    # 5 s with his right foot 5.2 % H in the air)
                    stepped = _stop_step(wp[r0:r1 + 1, a], pinned, still[r0:r1 + 1],
                                         busy, r0, max(int(round(STOP_STEP_SECONDS
                                                                 * motion.fps)), 2),
                                         config.turn_step_lift * height,
                                         SETTLE * height)
                    if stepped is not None:
                        pinned, step_at, step_go, land_at = stepped
                        busy.append((step_at, step_at + len(step_go) - 1))
            # a pin the leg cannot hold (the body has walked on from it) lets go:
            # the contact is the frames about the pin's within lock_max_reach of it
            # (a stop's pin has its own bound, STOP_REACH, from the stand's foot)
            reach = np.linalg.norm((pinned - wp[r0:r1 + 1, a])[:, [0, 2]], axis=1)
            if still is not None:
                reach[still[r0:r1 + 1]] = 0.0
            far = np.flatnonzero(reach > config.lock_max_reach * height) + r0
            if far.size:
                before, after = far[far < m], far[far > m]
                n0 = int(before.max()) + 1 if before.size else r0
                n1 = int(after.min()) - 1 if after.size else r1
                pinned = pinned[n0 - r0:n1 - r0 + 1]
                r0, r1 = n0, n1
            pin_yaw = np.full(r1 - r0 + 1, float(foot_heading[m]))        # (n,)
            if r0 <= step_at <= r1:
                # the stop's step turns the foot to the stand's heading as it travels
                span_s = np.arange(step_at, min(step_at + len(step_go), r1 + 1))
                turn = float(_wrap(foot_heading[land_at] - pin_yaw[step_at - r0]))
                pin_yaw[span_s - r0] = pin_yaw[step_at - r0] + step_go[:len(span_s)] * turn
                pin_yaw[span_s[-1] - r0 + 1:] = pin_yaw[span_s[-1] - r0]
            for b in ends:
                # a turn on the spot ends in the contact: the foot's heading from there
                # is where the body's turn took it (held at its stand's heading, the
                # built-in square's bob swivelled his planted right foot 118 degrees
                # about its ankle as he walked off after his turn, the toe sliding 0.2
                # heights: 17 of the 62 sliding steps of his take)
                if r0 < b <= r1:
                    pin_yaw[b - r0:] = foot_heading[b]
            pins.append((r0, r1))
            lo, hi = max(r0 - blend, 0), min(r1 + blend, motion.frames - 1)
            for c in cut:                   # nor does its blend in or out
                if lo < c <= r0:
                    lo = c
                if r1 < c <= hi:
                    hi = c - 1
            span = np.arange(lo, hi + 1)
            w = np.ones(len(span))
            w[span < r0] = (span[span < r0] - lo + 1) / (r0 - lo + 1)
            w[span > r1] = (hi - span[span > r1] + 1) / (hi - r1 + 1)
            w = w * w * (3 - 2 * w)                  # ease in and out: no speed step
            more = w > weight[span]                  # a stronger pin than one before wins
            at, wm = span[more], w[more]
            weight[at] = wm
            # into the pin, the foot is drawn across the floor to where it lands; out of
            # it, the pin's correction fades (a swinging foot blended toward where it was
            # pinned is held back ever more as it swings away, then let go in a leap)
            near = np.clip(at, r0, r1)
            held = pinned[near - r0]
            out = at > r1
            held[out] = wp[at[out], a] + pinned[-1] - wp[r1, a]
            if r0 > lo:
                # a foot coming down faster than LAND_SPEED (a run's) is not drawn to
                # its landing in the blend's frame or two (a leap): the correction fades in
                v_in = float(np.linalg.norm(wp[r0, a] - wp[lo, a])) / (r0 - lo) * motion.fps
                into = at < r0
                if v_in > LAND_SPEED * height:
                    held[into] = wp[at[into], a] + pinned[0] - wp[r0, a]
                else:
                    # nor down to the pin's height: the foot comes down as synthesised,
                    # the first contact frame's offset fading in (drawn down to the pin,
                    # a landing foot came low early while still travelling: the built-in
                    # run's toe 4.5 % H up where its source's is 6 %, sliding 1.6 % H a
                    # 1/30 s, a skating step before every landing; the courtyard cat,
                    # played at 18 lengths, skated more than its clips at 11, now 6)
                    held[into, 1] = wp[at[into], a, 1] + pinned[0, 1] - wp[r0, a, 1]
            target[at] = wp[at, a] * (1 - wm)[:, None] + held * wm[:, None]
            yaw[at] = _wrap(pin_yaw[near - r0] - foot_heading[near]) * wm
            for b in ends:
                if r1 < b <= hi:            # (nor is the heading held letting go)
                    yaw[at[at >= b]] = 0.0
        carried = _carry_through_swings(pins, target, yaw, weight, wp[:, a],
                                        int(round(SWING_SECONDS * motion.fps)), cut, ends)
        if config.lock_max_speed > 0 and weight.any():
            # the correction (pin - foot) changes by no more than the synthesised
            # foot's own step plus lock_max_speed heights/s (holding a pin cancels the
            # foot's own motion: that much change is the pin's): where two pins of one
            # foot come a frame or two apart (a slowing walk whose clip outpaces the
            # travel), the foot goes from one to the next over frames, not in one (a pop)
            active = (weight > 0) | carried
            off = np.where(active[:, None], target - wp[:, a], 0.0)
            own = np.r_[0.0, np.linalg.norm(np.diff(wp[:, a], axis=0), axis=1)]
            # (a carried swing's correction, too, changes by no more than the pins'
            # blend weight of the foot's own step plus lock_max_speed: let move with the
            # swinging foot, as a pin's is, a correction that grows with a fast swing
            # doubled the swing's speed, a pop of up to 1.25 x the bar on the matrix)
            step = weight * own \
                + config.lock_max_speed * height / motion.fps
            step[cut] = np.inf
            # and never pushes the foot on along its own way faster than lock_max_speed:
            # a pin ahead of a fast low swing drew it there at the swing's speed and more
            # (CMU brisk walk: 0.19 heights in a frame where the clip's foot moved 0.13)
            moves = np.r_[np.zeros((1, 3)), np.diff(wp[:, a], axis=0)]
            ahead = moves / np.maximum(own, 1e-12)[:, None]
            ahead[own < 1e-9 * height] = 0.0
            cap = np.full(motion.frames, config.lock_max_speed * height / motion.fps)
            cap[cut] = np.inf
            lim = _slew(off, step, ahead, cap)
            # the planted foot's heading correction, likewise: no faster than the
            # foot's own turn plus the body's limit (a pin's heading never snaps)
            own_turn = np.r_[0.0, np.abs(_wrap(np.diff(foot_heading)))]
            turn = own_turn + np.radians(config.max_turn_rate or 360.0) / motion.fps
            turn[cut] = np.inf
            turn[ends] = np.inf
            yaw = _slew(np.where(active, yaw, 0.0)[:, None], turn)[:, 0]
            size = np.linalg.norm(lim, axis=1)
            added = (weight == 0) & ((size > 1e-9 * height) | (carried & (yaw != 0)))
            weight[added] = np.clip(size[added] / (CONTACT_HEIGHT * height), 1e-4, 1.0)
            target = wp[:, a] + lim
        else:
            # (no slew: a carried frame is marked by its correction's size likewise)
            size = np.linalg.norm(target - wp[:, a], axis=1)
            added = (weight == 0) & carried
            weight[added] = np.clip(size[added] / (CONTACT_HEIGHT * height), 1e-4, 1.0)
        idx = np.nonzero(weight > 0)[0]
        if len(idx) == 0:
            continue
        if weights is not None:
            acc = weights.setdefault(a, np.zeros(motion.frames))
            np.maximum(acc, weight, out=acc)
        # (where the legs are separate chains, solving one leaves the others' hips,
        # knees and ankles where the input had them: the input's transforms serve)
        if separate:
            wq, wp2 = wq0, wp
        else:
            wq, wp2 = leg_world(Motion(skel, motion.fps, motion.trans, rot))
        solve_leg(skel, rot, wq[idx], wp2[idx], idx, h, k, a, target[idx], yaw[idx],
                  toes[0] if toes else -1)
    return Motion(skel, motion.fps, motion.trans.copy(), rot)


def _stop_step(foot: Points3, pinned: Points3, stands: Bools, busy: list[tuple[int, int]],
               r0: int, n: int, lift: float, settle: float
               ) -> tuple[Points3, int, Floats, int] | None:
    """A stop's step into the stand: ``pinned (n, 3)``, the contact's pin, kept to
    the body's first standing frame (``stands (n,)``), then over ``n`` frames lifted by
    ``lift`` and carried to where the synthesised foot (``foot (n, 3)``) settles
    (moving less than ``settle`` a frame), and held there across the floor, at the
    synthesised foot's height, to the stretch's last standing frame (then as the pin
    goes on from there).  The lift rises over the step's first quarter and falls over
    its last, the foot travelling only between, lifted (a foot that travels while it
    rises is low and moving: a sliding step); after another foot's step (``busy``:
    absolute first and last frames), not with it.  ``r0``: the contact's first frame.
    Returns the new
    pin, the step's first frame and its travel ``(n + 1,)`` (0 to 1), and the frame
    whose heading the foot takes; None where the contact ends too soon for a step."""
    if not stands.any():
        return None
    s0 = int(np.argmax(stands))
    for b0, b1 in sorted(busy):
        if b0 - r0 <= s0 + n and s0 <= b1 - r0:
            s0 = b1 - r0 + 1
    e = s0 + n
    if e > len(foot) - 1:
        return None
    last = s0 + int(np.argmin(stands[s0:])) - 1 if not stands[s0:].all() else len(foot) - 1
    last = max(last, e)
    # it comes down where the synthesised foot settles (the blend into the stand done)
    pace = np.linalg.norm(np.diff(foot[e:last + 1], axis=0), axis=1)       # (last - e,)
    calm = np.flatnonzero(pace < settle)
    land_at = e + int(calm[0]) if calm.size else last
    u = np.arange(n + 1) / n
    go = np.clip((u - STEP_LIFT) / (1.0 - 2.0 * STEP_LIFT), 0.0, 1.0)
    go = go * go * (3 - 2 * go)
    up = np.clip(np.minimum(u, 1.0 - u) / STEP_LIFT, 0.0, 1.0)
    up = up * up * (3 - 2 * up)
    out = pinned.copy()
    start, land = pinned[s0].copy(), foot[land_at].copy()
    out[s0:e + 1] = start + go[:, None] * (land - start)
    out[s0:e + 1, 1] = start[1] + go * (foot[s0:e + 1, 1] - start[1]) + lift * up
    out[e + 1:last + 1, 0], out[e + 1:last + 1, 2] = land[0], land[2]
    out[e + 1:last + 1, 1] = foot[e + 1:last + 1, 1]
    # (on from the stand, as the pin was from there: where the body moves again)
    out[last + 1:] = pinned[last + 1:] - pinned[last] + out[last]
    return out, r0 + s0, go, r0 + land_at


def _carry_through_swings(pins: list[tuple[int, int]], target: Points3, yaw: Floats,
                          weight: Floats, foot: Points3, longest: int, cut: list[int],
                          ends: list[int] | None = None) -> Bools:
    """In place: between two pins of one foot (``pins``, their first and last frames)
    at most ``longest`` frames apart, with no cut between, what the pins' blends let go
    of (1 - ``weight``) is not left to the synthesised foot (``foot (T, 3)``) but to
    the foot plus a correction going smoothly, across the floor (x, z; and in ``yaw``),
    from the first pin's last correction to the next pin's first: a pin left behind by
    a slowing or turning body was caught up in the blend's few frames, the swing made
    at twice its speed.  The height keeps the blends.  ``target``, ``yaw``: the blended
    pins; ``weight``: their weights (left alone: the frames the carry corrects are marked
    by the size of their correction, as those of the slew are).  ``ends``: the last frames
    of turns on the spot (:func:`lock_feet`'s ``turned``): no heading is carried across
    one (the turn gives the foot its heading there).  Returns ``(T,)``: the frames
    carried."""
    carried = np.zeros(len(weight), bool)
    for (_, e0), (s1, _) in zip(pins, pins[1:], strict=False):
        if s1 - e0 < 2 or s1 - e0 > longest or any(e0 < c <= s1 for c in cut):
            continue
        off0, off1 = target[e0] - foot[e0], target[s1] - foot[s1]
        t = np.arange(e0 + 1, s1)
        u = (t - e0) / (s1 - e0)
        u = u * u * (3 - 2 * u)
        free = 1.0 - weight[t]                          # (n,) what the blends let go
        for ax in (0, 2):
            target[t, ax] += free * ((1 - u) * off0[ax] + u * off1[ax])
        if not any(e0 < b <= s1 for b in ends or []):
            yaw[t] += free * ((1 - u) * yaw[e0] + u * yaw[s1])
        carried[t] = True
    return carried


def _slew(x: Floats, step: Floats, ahead: Floats | None = None,
          cap: Floats | None = None) -> Floats:
    """``x (F, D)`` with no change from frame ``i - 1`` to ``i`` longer than ``step[i]``
    (``(F,)``), nor, where ``ahead (F, D)`` gives a unit direction, more than ``cap[i]``
    along ``ahead[i]``: the mean of the sequence clamped forwards and of the one clamped
    backwards, so that a jump is spread evenly over the frames either side of it
    (each bounds every step, and the bounds are convex, so their mean does too)."""
    if ahead is None or cap is None:
        ahead, cap = np.zeros_like(x), np.full(len(x), np.inf)
    fwd = _clamp(x, step, ahead, cap)
    back = np.r_[ahead[1:], np.zeros_like(ahead[:1])]
    bwd = _clamp(x[::-1], np.r_[step[1:], 0.0][::-1], -back[::-1],
                 np.r_[cap[1:], np.inf][::-1])[::-1]
    out: Floats = (fwd + bwd) / 2
    return out


def _clamp(x: Floats, step: Floats, ahead: Floats, cap: Floats) -> Floats:
    """``x (F, D)`` clamped forwards so that no step ``i - 1 -> i`` is longer than
    ``step[i]`` or goes more than ``cap[i]`` along ``ahead[i]`` (``(F, D)``): from a
    step too long, until the clamped sequence meets ``x`` again."""
    out = np.array(x, np.float64, order="C")
    _clamp_walk(out, np.ascontiguousarray(step, np.float64),
                np.ascontiguousarray(ahead, np.float64), np.ascontiguousarray(cap, np.float64))
    return out


@numba.njit(cache=True, nogil=True)
def _clamp_walk(out: Floats, step: Floats, ahead: Floats,
                cap: Floats) -> None:  # pragma: no cover (compiled)
    # Written by hand in numba: a sequential walk, frame on frame (each step starts
    # from the clamped frame before); in numpy, 0.2 ms a call, 6 ms of a 150 ms
    # render.  Where out[i - 1] is x[i - 1], out[i] is x[i] until clamped here.
    n_frames, dims = out.shape
    dv = np.empty(dims)
    for i in range(1, n_frames):
        fwd = 0.0
        for d in range(dims):
            dv[d] = out[i, d] - out[i - 1, d]
            fwd += dv[d] * ahead[i, d]
        if fwd > cap[i]:
            for d in range(dims):
                dv[d] -= (fwd - cap[i]) * ahead[i, d]
        n = 0.0
        for d in range(dims):
            n += dv[d] * dv[d]
        n = np.sqrt(n)
        if not (n == n and fwd == fwd):
            continue                        # a NaN frame is left as it is, as before
        if n > step[i]:
            for d in range(dims):
                dv[d] *= step[i] / n
        elif fwd <= cap[i]:
            continue                        # unclamped: out[i] stays x[i]
        for d in range(dims):
            out[i, d] = out[i - 1, d] + dv[d]


def below(skel: Skeleton, j: int, a: int) -> bool:
    """Whether joint ``j`` hangs below joint ``a`` (a descendant)."""
    p = int(skel.parents[j])
    while p >= 0:
        if p == a:
            return True
        p = int(skel.parents[p])
    return False


def _wrap(a: float | Floats) -> Floats:
    return (np.asarray(a, np.float64) + np.pi) % (2 * np.pi) - np.pi


def solve_leg(skel: Skeleton, rot: Quats, wq: Quats, wp: Positions, idx: Ints,
              h: int, k: int, a: int, t: Points3, yaw: Floats, toe: int = -1,
              foot: Quats | None = None) -> None:
    """Two-bone IK, in place: the frames ``idx`` of ``rot`` turned so that the leg
    hip ``h``, knee ``k``, ankle ``a`` reaches ``t (n, 3)`` (as far as it can), the
    foot keeping its world orientation turned by ``yaw (n,)`` (``foot (n, 4)``: the
    foot's world orientation itself, ``yaw`` unused); ``wq``, ``wp``: those frames'
    world rotations and positions."""
    H, K, A = wp[:, h], wp[:, k], wp[:, a]
    l1 = np.linalg.norm(K - H, axis=1)
    l2 = np.linalg.norm(A - K, axis=1)
    d_vec = t - H
    d = np.clip(np.linalg.norm(d_vec, axis=1), 1e-9, 0.999 * (l1 + l2))
    u = d_vec / np.linalg.norm(d_vec, axis=1, keepdims=True)
    # keep the knee bending the way it bends: the pole is the knee's offset from the
    # leg's own hip-ankle line (not from the line to the target: a target behind the
    # foot would put a forward-bent knee on the far side of it, bending it backwards);
    # and over the toes a little (``toe``: the foot's toe joint; without one, the
    # body's forward), so that a leg nearly straight, whose knee lies on its line,
    # bends forward, not to either side by round-off (a knee flipping over is a pop)
    own = (A - H) / np.maximum(np.linalg.norm(A - H, axis=1, keepdims=True), 1e-12)
    pole = (K - H) - np.sum((K - H) * own, axis=1, keepdims=True) * own
    if toe >= 0:
        ahead = wp[:, toe] - A
    else:       # no toe joint: the body's forward (a database's rest pose faces +Z)
        ahead = qrot(wq[:, 0], np.array([0.0, 0.0, 1.0]))
    ahead[:, 1] = 0.0
    pole = pole + KNEE_LEAD * l1[:, None] * ahead / np.maximum(
        np.linalg.norm(ahead, axis=1, keepdims=True), 1e-12)
    v = pole - np.sum(pole * u, axis=1, keepdims=True) * u
    vn = np.linalg.norm(v, axis=1, keepdims=True)
    v = np.where(vn > 1e-9, v / np.maximum(vn, 1e-12), 0.0)
    cos_a = np.clip((l1 ** 2 + d ** 2 - l2 ** 2) / (2 * l1 * d), -1.0, 1.0)
    sin_a = np.sqrt(1 - cos_a ** 2)
    K2 = H + l1[:, None] * (cos_a[:, None] * u + sin_a[:, None] * v)
    q1 = _between(K - H, K2 - H)                      # turns the thigh
    shin_after = qrot(q1, A - K)
    q2 = _between(shin_after, t - K2)                 # then the shin
    hip_parent = int(skel.parents[h])
    parent_w = wq[:, hip_parent] if hip_parent >= 0 else np.tile([1.0, 0, 0, 0], (len(idx), 1))
    thigh_w = qmul(q1, wq[:, h])
    shin_w = qmul(q2, qmul(q1, wq[:, k]))
    foot_w = qmul(qyaw(yaw), wq[:, a]) if foot is None else foot  # the planted foot's heading
    rot[idx, h] = qmul(qconj(parent_w), thigh_w)
    rot[idx, k] = qmul(qconj(thigh_w), shin_w)
    rot[idx, a] = qmul(qconj(shin_w), foot_w)
