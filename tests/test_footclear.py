"""Feet clear the floor through an inertialised switch (:mod:`padlc.motion.footclear`).

A walk of the built-in library plays as the "new source"; its legs are then bent as a
rotation blend can bend them (each hip swung: the foot sinks below where the source
has it), and :func:`clear_feet` must raise every foot that sinks near the floor back
to its inertialised height, from the ankle's own place across the floor and with the
foot's own orientation, and leave every other foot as it was; feet the new source
plants are the foot lock's.  Heights are read here by forward kinematics of our own
(the lowest foot joint over the floor), not by the module's.  The real case, a loop of
the PyMO rig's one straight stretch, is in ``tests/test_motion_bar.py`` (its long
straight skated 0.597 of its steps against its sources' 0.523 without this).
"""

from __future__ import annotations

import numpy as np
import pytest

from padlc.motion.contacts import foot_joints
from padlc.motion.footclear import clear_feet, foot_lows, legs_of
from padlc.motion.library import builtin_database
from padlc.motion.skeleton import Skeleton, euler_to_quat, qmul, world_transforms

H = 30.0
CLEAR = 0.06 * H


def _walk() -> tuple[Skeleton, np.ndarray, np.ndarray]:
    db = builtin_database(H, 30.0)
    clip = next(c for c in db.clips if c.action == "walk")
    return db.skeleton, clip.motion.trans[:40].copy(), clip.motion.rot[:40].copy()


def _sunk(skel: Skeleton, rot: np.ndarray, degrees: float) -> np.ndarray:
    """``rot`` with every leg's hip turned ``degrees`` about the sideways axis."""
    out = rot.copy()
    turn = euler_to_quat(np.array([[degrees, 0.0, 0.0]]), "xyz")[0]
    for h, _, _, _ in legs_of(skel):
        out[:, h] = qmul(np.tile(turn, (len(rot), 1)), rot[:, h])
    return out


def _low(skel: Skeleton, trans: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """(n, L) each leg's lowest foot joint over the floor (y = 0), by our own FK."""
    _, wp = world_transforms(skel, trans, rot)
    return np.stack([wp[:, mine, 1].min(axis=1) for *_, mine in legs_of(skel)], axis=1)


def _src(skel: Skeleton, trans: np.ndarray, raw: np.ndarray) -> np.ndarray:
    """(n, L) the new source's lowest foot points above the root, as clear_feet takes
    them."""
    return foot_lows(skel, trans, raw, legs_of(skel))


def _at_zero(skel: Skeleton, trans: np.ndarray, raw: np.ndarray) -> list:
    """One switch at frame 0 from the new source itself: no height offset."""
    return [(0, _src(skel, trans, raw)[0])]


def test_a_sunk_foot_near_the_floor_rises_to_its_source_and_stays_in_place() -> None:
    skel, trans, raw = _walk()
    rot = _sunk(skel, raw, 12.0)
    legs = legs_of(skel)
    src, before = _low(skel, trans, raw), _low(skel, trans, rot)
    sunk = before < np.minimum(src, CLEAR) - 1e-6
    assert sunk.sum() >= 10                     # the test sinks feet near the floor
    wq0, wp0 = world_transforms(skel, trans, rot)
    out = rot.copy()
    # one switch at frame 0 from the new source itself: no height offset to decay
    lifted = clear_feet(skel, trans, out, _src(skel, trans, raw), _at_zero(skel, trans, raw),
                        np.ones(len(rot)), CLEAR)
    after = _low(skel, trans, out)
    assert lifted == int(sunk.sum())
    assert np.allclose(after[sunk], np.minimum(src, CLEAR)[sunk], atol=1e-3 * H)
    # never lowered; the feet left alone are left exactly as they were
    assert (after >= before - 1e-9).all()
    assert np.array_equal(after[~sunk], before[~sunk])
    wq1, wp1 = world_transforms(skel, trans, out)
    for col, (_, _, a, _) in enumerate(legs):
        rows = sunk[:, col]
        # the ankle keeps its place across the floor and the foot its orientation
        assert np.abs(wp1[rows, a][:, [0, 2]] - wp0[rows, a][:, [0, 2]]).max() < 1e-3 * H
        dot = np.abs(np.sum(wq1[rows, a] * wq0[rows, a], axis=1))
        assert dot.min() > 1 - 1e-9


def test_a_foot_in_the_air_swings_as_blended() -> None:
    """Above ``clearance`` nothing is lifted, however far below its source it swings."""
    skel, trans, raw = _walk()
    rot = _sunk(skel, raw, 12.0)
    for clearance in (-1.0, float(_low(skel, trans, rot).min())):
        out = rot.copy()
        lifted = clear_feet(skel, trans, out, _src(skel, trans, raw), _at_zero(skel, trans, raw),
                            np.ones(len(rot)), clearance)
        assert lifted == 0 and np.array_equal(out, rot)


def _rel(skel: Skeleton, trans: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """(n, L) :func:`_low` above the root."""
    _, wp = world_transforms(skel, trans, rot)
    return _low(skel, trans, rot) - wp[:, :1, 1]


def test_the_old_sources_height_decays_into_the_new_through_every_switch() -> None:
    """A switch from a pose whose foot is higher over the root: right after it the foot
    is held at its height, coming down to the new source's as the weights decay; a
    second switch, two frames on, from a pose no higher than the new source's own,
    goes on from where the first's offset had got to (the height is inertialised as
    the joints are, the offset of the switch before still decaying in the old pose)."""
    skel, trans, raw = _walk()
    rel = _rel(skel, trans, raw)
    k = int(np.argmax(rel[:, 0] - rel[0, 0]))   # a frame whose first foot is higher
    e = _rel(skel, trans[k:k + 1], raw[k:k + 1])[0] - rel[0]
    col = int(np.argmax(e))
    assert e[col] > 0.02 * H
    w = np.linspace(1.0, 0.0, 10)
    out = raw.copy()
    src = _src(skel, trans, raw)
    old = _src(skel, trans[k:k + 1], raw[k:k + 1])[0]
    clear_feet(skel, trans, out, src, [(0, old), (2, src[2])], w, 1.0 * H)
    held = (_low(skel, trans, out) - _low(skel, trans, raw))[:, col] / e[col]
    chain = np.r_[w[:2], w[2] * w]              # 1, w1, then w2 decaying again
    assert np.allclose(held[:12], chain, atol=0.01)
    assert np.array_equal(out[12:], raw[12:])   # (the second's weights end at 11)


def test_a_foot_the_new_source_plants_is_the_foot_locks() -> None:
    """Where the new source plants a foot, it is not lifted, and the lift comes off
    towards those frames by at most ``step`` a frame."""
    skel, trans, raw = _walk()
    rot = _sunk(skel, raw, 12.0)
    feet = list(foot_joints(skel))
    legs = legs_of(skel)
    free = rot.copy()
    clear_feet(skel, trans, free, _src(skel, trans, raw), _at_zero(skel, trans, raw),
               np.ones(len(rot)), CLEAR)
    lift_free = _low(skel, trans, free) - _low(skel, trans, rot)
    col = int(np.argmax(lift_free.max(axis=0)))
    peak = int(np.argmax(lift_free[:, col]))
    assert lift_free[peak, col] > 0.005 * H     # a foot the test lifts
    planted = np.zeros((len(rot), len(feet)), bool)
    mine = legs[col][3]
    planted[peak + 1:, [feet.index(f) for f in mine]] = True
    step = 0.001 * H
    out = rot.copy()
    clear_feet(skel, trans, out, _src(skel, trans, raw), _at_zero(skel, trans, raw),
               np.ones(len(rot)), CLEAR, planted, step)
    lift = _low(skel, trans, out) - _low(skel, trans, rot)
    assert np.abs(lift[peak + 1:, col]).max() < 1e-9             # planted: left alone
    ahead = np.arange(len(rot))[:peak + 1]
    assert (lift[:peak + 1, col] <= step * (peak + 1 - ahead) + 1e-6 * H).all()
    other = [c for c in range(len(legs)) if c != col]
    assert np.allclose(lift[:, other], lift_free[:, other])      # the other foot as before
    # with no bound, it comes off at the planted frames themselves
    out = rot.copy()
    clear_feet(skel, trans, out, _src(skel, trans, raw), _at_zero(skel, trans, raw),
               np.ones(len(rot)), CLEAR, planted)
    lift = _low(skel, trans, out) - _low(skel, trans, rot)
    assert np.abs(lift[peak + 1:, col]).max() < 1e-9
    assert np.allclose(lift[:peak + 1], lift_free[:peak + 1])


@pytest.mark.parametrize("n", [0, 1, 2])
def test_a_segment_of_a_frame_or_two(n: int) -> None:
    skel, trans, raw = _walk()
    rot = _sunk(skel, raw, 12.0)[:n]
    out = rot.copy()
    switches = _at_zero(skel, trans, raw) if n else []
    clear_feet(skel, trans[:n], out, _src(skel, trans, raw)[:n], switches, np.ones(3), CLEAR)
    assert out.shape == rot.shape and np.isfinite(out).all()


def test_a_leg_hung_off_the_root_is_left_alone() -> None:
    """A knee whose parent is the root: lifting it would turn the root, tilting the
    body."""
    skel, _, _ = _walk()
    h, k, a, _ = legs_of(skel)[0]
    parents = skel.parents.copy()
    parents[k] = 0                          # the knee hangs off the root
    bent = Skeleton(skel.names, parents, skel.offsets, skel.channels, skel.end_sites)
    assert all(leg[1] != k for leg in legs_of(bent))
