"""Feet clear the floor through an inertialised switch.

Motion matching's switches are inertialised in joint rotations
(:mod:`padlc.motion.matching`): the new source's pose plus the old one's offset,
decaying.  Rotations do not add up linearly in space: a swinging leg whose hip
has gone over to the new source while its knee still holds the old one's bend
lowers the foot below where either source has it.  On the PyMO figure-eight's
one straight stretch, which a long walk loops every 1.4 s, the switch back fell
mid-swing: the right toe went 2.5 % of the height over the floor where the old
source had it at 3.1 % and the new one at 5.9 %, sliding forward at 0.07 heights a
frame (a skating step of the standard measure, and a foot scuffing the floor).

Here each foot's lowest point (its ankle and the joints below it) is
inertialised too, in its height above the root: at a switch the offset between
the old source's (with its own offset still decaying) and the new source's decays
by the same weights as the joints' offsets (no velocity offset, as the joints'
own: the foot takes the new source's way up or down at the switch, as every joint
does); the root's own height is the blended pose's (its spring).  Where the
rotation blend leaves the foot lower than that, and lower than ``clearance`` over
the floor, the leg (hip, knee, ankle) is re-solved by two-bone IK so that the foot
rises to it, its ankle keeping its place across the floor and the foot its
orientation.  Feet are only raised, never lowered; only near the floor (a foot in
the air swings as blended); and never where the new source has that foot planted:
a planted foot is the foot lock's (lifted to a decaying swing height, the PyMO
run's last stand was pinned 7.6 % H over the floor).  A leg whose hip is the
skeleton's root is left alone (turning the root would tilt the body).

Tried: the height's velocity offset carried too (a spring, as the matcher's
root's): the foot kept falling into the dip after the switch, and the long
straight skated 0.557 of its steps again (0.472 without); the lift's growth or its
fall bounded to 0.15-0.3 heights/s: it came too late for the dip (0.558).

Glossary: ``n`` frames of the segment, ``J`` joints, ``L`` legs; poses are
body-frame (database units, the clip's floor at height 0).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
from scipy.ndimage import distance_transform_edt

from ..arrays import Bools, Floats, Quats
from .contacts import contacts, foot_joints
from .database import ClipDatabase
from .footlock import ankle_joints, below, separate_chains, solve_leg
from .matchfeatures import MatchDatabase
from .provenance import CLIP, Track
from .skeleton import Skeleton, world_transforms

#: One switch: its frame, and the old source's own lowest foot point above the root
#: there, per leg ``(L,)`` (no offset).
Switch = tuple[int, Floats]

#: A leg: hip, knee, ankle and the foot's joints (the ankle and those below it).
Leg = tuple[int, int, int, list[int]]


@functools.lru_cache(maxsize=8)
def candidate_lows(md: MatchDatabase, skel: Skeleton) -> Floats:
    """``(N, L)`` :func:`foot_lows` of every candidate pose of ``md`` (made once)."""
    return foot_lows(skel, md.trans, md.rot, legs_of(skel))


def sampled_lows(md: MatchDatabase, skel: Skeleton, g: Floats) -> Floats:
    """``(m, L)`` the lowest foot points above the root of fractional candidates ``g
    (m,)``, as the matcher samples their poses (blended between a clip's frames:
    here the heights, linearly: within 0.02 % of the height of the slerped poses' on
    the CMU clips, 0.3 % on the built-in library's 60 fps ones)."""
    table = candidate_lows(md, skel)
    a = np.floor(g).astype(np.int64)
    b = np.minimum(a + 1, md.last[a])
    f = (g - a)[:, None]
    out: Floats = table[a] * (1 - f) + table[b] * f
    return out


@functools.lru_cache(maxsize=8)
def clip_plants(db: ClipDatabase) -> tuple[Bools, ...]:
    """Per clip of ``db``, ``(F, K)``: where each foot (:func:`foot_joints`) is planted
    in the clip itself (low and slow in the clip's own space; made once per database)."""
    feet = foot_joints(db.skeleton)
    return tuple(contacts(c.pos, feet, c.motion.fps, db.height) for c in db.clips)


def source_plants(db: ClipDatabase, track: Track) -> Bools:
    """``(T, K)``: the frames whose source clip frame has each foot planted, by the
    timeline's ``track`` (clip frames only; rounded to the nearest source frame).
    Where a clip plays faster than the body travels (a start or a stop, played at
    no less than ``min_play_rate``), its planted foot slides backwards in the
    output, too fast for a contact found from the output alone: the foot lock
    pins it all the same (:func:`padlc.motion.footlock.lock_feet`'s ``planted``;
    only where the clip plays at most ``max_rate`` times its own pace: a clip that
    hardly travels, warped to a walk's pace, says nothing of where a walk's feet
    stand)."""
    plants = clip_plants(db)
    k = len(foot_joints(db.skeleton))
    out = np.zeros((len(track), k), bool)
    for i in np.unique(track.clip[track.kind == CLIP]):
        rows = np.flatnonzero((track.kind == CLIP) & (track.clip == i))
        frames = np.clip(np.rint(track.frame[rows]), 0, len(plants[i]) - 1).astype(np.int64)
        out[rows] = plants[int(i)][frames]
    return out


def legs_of(skel: Skeleton) -> list[Leg]:
    """The legs whose hip is a joint of its own (not the skeleton's root: turning the
    root to reach a foot would tilt the whole body)."""
    feet = foot_joints(skel)
    out: list[Leg] = []
    for a in ankle_joints(skel):
        k = int(skel.parents[a])
        h = int(skel.parents[k])
        if int(skel.parents[h]) < 0:
            continue
        out.append((h, k, a, [f for f in feet if f == a or below(skel, f, a)]))
    return out


def leg_plants(skel: Skeleton, legs: Sequence[Leg], plants: Bools) -> Bools:
    """``(n, L)`` from ``plants (n, K)`` (per foot joint, :func:`foot_joints`): a leg is
    planted where any joint of its foot is."""
    feet = list(foot_joints(skel))
    out: Bools = np.stack([plants[:, [feet.index(f) for f in mine]].any(axis=1)
                           for *_, mine in legs], axis=1)
    return out


def foot_lows(skel: Skeleton, trans: Floats, rot: Quats, legs: Sequence[Leg]) -> Floats:
    """``(m, L)`` each leg's lowest foot joint height above the root in poses
    ``trans (m, J, 3)``, ``rot (m, J, 4)``."""
    if not legs:
        return np.zeros((len(trans), 0))
    _, wp = world_transforms(skel, trans, rot, tuple(sorted({f for *_, m in legs for f in m})))
    return np.stack([wp[:, mine, 1].min(axis=1) for *_, mine in legs], axis=1) \
        - wp[:, :1, 1]


def clear_feet(skel: Skeleton, trans: Floats, rot: Quats, raw: Floats,
               switches: Sequence[Switch], weights: Floats, clearance: float,
               planted: Bools | None = None, step: float = np.inf) -> int:
    """In place: ``rot (n, J, 4)`` of the inertialised poses (with ``trans (n, J, 3)``)
    with every leg whose lowest foot point is below its inertialised height and below
    ``clearance`` (database units over the floor) lifted to the lower of the two.
    ``raw (n, L)``: the new sources' own lowest foot points above the root, per frame
    and leg (:func:`legs_of`, :func:`foot_lows`); ``switches``: each switch's frame and
    the old source's own lowest foot points above the root there ``(L,)``, in order;
    ``weights (m,)``: the offsets' decay from a switch's frame on (the joints');
    ``planted (n, K)``: where the new source has each foot (:func:`foot_joints`)
    planted: no lift there, and at most ``step`` (database units) more a frame away
    from those frames.  Returns the number of leg-frames lifted."""
    legs = legs_of(skel)
    n = len(rot)
    if not legs or not switches or clearance <= 0 or n == 0:
        return 0
    m = len(weights)
    # only the frames a switch's offset reaches: elsewhere the pose is the source's own
    near = np.zeros(n, bool)
    for i0, _ in switches:
        near[i0:i0 + m] = True
    fr = np.flatnonzero(near)                               # (p,) those frames
    offset = np.zeros((n, len(legs)))                       # the height offsets, decaying
    prev: tuple[int, Floats] | None = None                  # (frame, offset) of the last
    for i0, old in switches:
        if prev is not None and i0 - prev[0] < m:
            old = old + weights[i0 - prev[0]] * prev[1]     # its own offset, still decaying
        e = old - raw[i0]
        end = min(i0 + m, n)
        offset[i0:end] = weights[:end - i0, None] * e[None]  # (the next switch's from it on)
        prev = (i0, e)
    raw, offset = raw[fr], offset[fr]
    cap = np.full((len(fr), len(legs)), np.inf)
    if planted is not None:
        # none where the new source plants the foot, and on and off by at most ``step``
        # a frame about those frames (dropped in one, a foot landing came down up to
        # 1.8 % H in a frame)
        keep = leg_plants(skel, legs, planted)
        for col in range(len(legs)):
            if keep[:, col].any():
                d = distance_transform_edt(~keep[:, col])[fr]       # frames from one
                cap[:, col] = step * d if np.isfinite(step) else np.where(d > 0, np.inf, 0.0)
    separate = separate_chains(skel, [a for _, _, a, _ in legs])
    need = tuple(sorted({f for *_, mine in legs for f in mine}))    # (and ancestors)
    wq, wp = world_transforms(skel, trans[fr], rot[fr], need)
    want = np.minimum(wp[:, 0, 1][:, None] + raw + offset, clearance)   # (p, L)
    lifted = 0
    for col, (h, k, a, mine) in enumerate(legs):
        if col and not separate:        # a leg shares joints with one solved before
            wq, wp = world_transforms(skel, trans[fr], rot[fr], need)
        lift = np.minimum(np.maximum(want[:, col] - wp[:, mine, 1].min(axis=1), 0.0),
                          cap[:, col])
        sel = np.flatnonzero(lift > 1e-9 * max(clearance, 1.0))
        if not sel.size:
            continue
        target = wp[sel, a].copy()
        target[:, 1] += lift[sel]
        toes = [f for f in mine if f != a]
        solve_leg(skel, rot, wq[sel], wp[sel], fr[sel], h, k, a, target, np.zeros(len(sel)),
                  toes[0] if toes else -1)
        lifted += int(sel.size)
    return lifted
