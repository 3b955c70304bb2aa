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
inertialised too, in height alone: at a switch the offset between the height the
old source (with its own offset still decaying) would give the foot and the new
source's decays by the same weights as the joints' offsets.  Where the rotation
blend leaves the foot lower than that, and lower than ``clearance`` over the floor,
the leg (hip, knee, ankle) is re-solved by two-bone IK so that the foot rises to
it, its ankle keeping its place across the floor and the foot its orientation.
Feet are only raised, never lowered, and only near the floor (a foot in the air
swings as blended): a planted foot is the foot lock's.

Glossary: ``n`` frames of the segment, ``J`` joints, ``L`` legs; poses are
body-frame (database units, the clip's floor at height 0).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..arrays import Floats, Quats
from .contacts import foot_joints
from .footlock import ankle_joints, below, separate_chains, solve_leg
from .skeleton import Skeleton, world_transforms

#: One switch: ``(frame, trans (J, 3), rot (J, 4))``, the old source's raw pose at
#: the switch frame (no offset), and the next switch's frame (or ``n``).
Switch = tuple[int, Floats, Quats, int]


def _legs(skel: Skeleton) -> list[tuple[int, int, int, list[int]]]:
    """Per leg: hip, knee, ankle and the foot's joints (the ankle and those below it)."""
    feet = foot_joints(skel)
    out = []
    for a in ankle_joints(skel):
        k = int(skel.parents[a])
        mine = [f for f in feet if f == a or below(skel, f, a)]
        out.append((int(skel.parents[k]), k, a, mine))
    return out


def _lows(skel: Skeleton, trans: Floats, rot: Quats,
          legs: list[tuple[int, int, int, list[int]]]) -> Floats:
    """``(m, L)`` each leg's lowest foot joint height in poses ``trans (m, J, 3)``,
    ``rot (m, J, 4)``."""
    _, wp = world_transforms(skel, trans, rot)
    return np.stack([wp[:, mine, 1].min(axis=1) for *_, mine in legs], axis=1)


def clear_feet(skel: Skeleton, trans: Floats, rot: Quats, raw_trans: Floats,
               raw_rot: Quats, switches: Sequence[Switch], weights: Floats,
               clearance: float) -> int:
    """In place: ``rot (n, J, 4)`` of the inertialised poses (with ``trans (n, J, 3)``)
    with every leg whose lowest foot point is below its inertialised height and below
    ``clearance`` (database units over the floor) lifted to the lower of the two.
    ``raw_trans``, ``raw_rot``: the new sources' own poses, per frame, without offsets;
    ``switches``: each switch's frame, the old source's raw pose there, and the next
    switch's frame; ``weights (m,)``: the offsets' decay from a switch's frame on.
    Returns the number of leg-frames lifted."""
    legs = _legs(skel)
    n = len(rot)
    if not legs or not switches or clearance <= 0 or n == 0:
        return 0
    raw = _lows(skel, raw_trans, raw_rot, legs)            # (n, L) the sources' own
    offset = np.zeros((n, len(legs)))                       # the height offsets, decaying
    m = len(weights)
    prev: tuple[int, Floats] | None = None                  # (frame, offset) of the last
    for i0, old_t, old_r, i1 in switches:
        old = _lows(skel, old_t[None], old_r[None], legs)[0]
        if prev is not None and i0 - prev[0] < m:
            old = old + weights[i0 - prev[0]] * prev[1]     # its own offset, still decaying
        e = old - raw[i0]
        end = min(i0 + m, n)
        offset[i0:end] = weights[:end - i0, None] * e[None]
        if i1 < end:
            offset[i1:end] = 0.0                            # the next switch's from there on
        prev = (i0, e)
    want = np.minimum(raw + offset, clearance)
    separate = separate_chains(skel, [a for _, _, a, _ in legs])
    wq, wp = world_transforms(skel, trans, rot)
    lifted = 0
    for col, (h, k, a, mine) in enumerate(legs):
        if col and not separate:        # a leg shares joints with one solved before
            wq, wp = world_transforms(skel, trans, rot)
        lack = want[:, col] - wp[:, mine, 1].min(axis=1)
        idx = np.flatnonzero(lack > 1e-9 * max(clearance, 1.0))
        if not idx.size:
            continue
        target = wp[idx, a].copy()
        target[:, 1] += lack[idx]
        toes = [f for f in mine if f != a]
        solve_leg(skel, rot, wq[idx], wp[idx], idx, h, k, a, target, np.zeros(len(idx)),
                  toes[0] if toes else -1)
        lifted += int(idx.size)
    return lifted
