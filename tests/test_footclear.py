"""Feet clear the floor through an inertialised switch (:mod:`padlc.motion.footclear`).

A walk of the built-in library plays as the "new source"; its legs are then bent as a
rotation blend can bend them (each knee straightened and the hip swung back: the foot
sinks below where the source has it), and :func:`clear_feet` must raise every foot
that sinks near the floor back to its source's height, from the ankle's own place
across the floor and with the foot's own orientation, and leave every other foot as it
was.  The real case, a loop of the PyMO rig's one straight stretch, is in
``tests/test_motion_bar.py`` (its long straight skated 0.597 of its steps against its
sources' 0.523 without this).
"""

from __future__ import annotations

import numpy as np

from padlc.motion.footclear import _legs, _lows, clear_feet
from padlc.motion.library import builtin_database
from padlc.motion.skeleton import euler_to_quat, qmul, world_transforms

H = 30.0


def _walk() -> tuple[object, np.ndarray, np.ndarray]:
    db = builtin_database(H, 30.0)
    clip = next(c for c in db.clips if c.action == "walk")
    return db.skeleton, clip.motion.trans[:40].copy(), clip.motion.rot[:40].copy()


def _sunk(skel: object, trans: np.ndarray, rot: np.ndarray, degrees: float) -> np.ndarray:
    """``rot`` with every leg's hip turned ``degrees`` about the body's sideways axis
    (a swinging leg's foot moves down and back or forward)."""
    out = rot.copy()
    turn = euler_to_quat(np.array([[degrees, 0.0, 0.0]]), "xyz")[0]
    for h, _, _, _ in _legs(skel):              # type: ignore[arg-type]
        out[:, h] = qmul(np.tile(turn, (len(rot), 1)), rot[:, h])
    return out


def test_a_sunk_foot_near_the_floor_rises_to_its_source_and_stays_in_place() -> None:
    skel, trans, raw = _walk()
    rot = _sunk(skel, trans, raw, 12.0)
    legs = _legs(skel)                          # type: ignore[arg-type]
    src = _lows(skel, trans, raw, legs)         # type: ignore[arg-type]
    before = _lows(skel, trans, rot, legs)      # type: ignore[arg-type]
    clearance = 0.06 * H
    sunk = before < np.minimum(src, clearance) - 1e-6
    assert sunk.sum() >= 10                     # the test sinks feet near the floor
    _, wp0 = world_transforms(skel, trans, rot)  # type: ignore[arg-type]
    wq0, _ = world_transforms(skel, trans, rot)  # type: ignore[arg-type]
    out = rot.copy()
    # one switch at frame 0 from the new source itself: no height offset to decay
    lifted = clear_feet(skel, trans, out, trans, raw,      # type: ignore[arg-type]
                        [(0, trans[0], raw[0], len(rot))], np.ones(len(rot)), clearance)
    after = _lows(skel, trans, out, legs)       # type: ignore[arg-type]
    assert lifted == int(sunk.sum())
    want = np.minimum(src, clearance)
    assert np.allclose(after[sunk], want[sunk], atol=1e-3 * H)
    # never lowered; the feet left alone are left exactly as they were
    assert (after >= before - 1e-9).all()
    assert np.array_equal(after[~sunk], before[~sunk])
    wq1, wp1 = world_transforms(skel, trans, out)  # type: ignore[arg-type]
    for col, (_, _, a, _) in enumerate(legs):
        rows = sunk[:, col]
        # the ankle keeps its place across the floor and the foot its orientation
        assert np.abs(wp1[rows, a][:, [0, 2]] - wp0[rows, a][:, [0, 2]]).max() < 1e-3 * H
        dot = np.abs(np.sum(wq1[rows, a] * wq0[rows, a], axis=1))
        assert dot.min() > 1 - 1e-9


def test_a_foot_in_the_air_swings_as_blended() -> None:
    """Above ``clearance`` nothing is lifted, however far below its source it swings."""
    skel, trans, raw = _walk()
    rot = _sunk(skel, trans, raw, 12.0)
    out = rot.copy()
    lifted = clear_feet(skel, trans, out, trans, raw,      # type: ignore[arg-type]
                        [(0, trans[0], raw[0], len(rot))], np.ones(len(rot)), -1.0)
    assert lifted == 0 and np.array_equal(out, rot)
    legs = _legs(skel)                          # type: ignore[arg-type]
    low = _lows(skel, trans, rot, legs).min()   # type: ignore[arg-type]
    lifted = clear_feet(skel, trans, out, trans, raw,      # type: ignore[arg-type]
                        [(0, trans[0], raw[0], len(rot))], np.ones(len(rot)), low)
    assert lifted == 0 and np.array_equal(out, rot)


def test_the_old_sources_height_decays_into_the_new() -> None:
    """A switch from a pose whose feet stand higher: right after it the feet are held
    at the old height, and from there they come down to the new source's as the
    weights decay (the height is inertialised as the joints are)."""
    skel, trans, raw = _walk()
    legs = _legs(skel)                          # type: ignore[arg-type]
    src = _lows(skel, trans, raw, legs)         # type: ignore[arg-type]
    old_t = trans[0].copy()
    old_t[0, 1] += 0.02 * H                     # the old source 2 % H higher
    w = np.linspace(1.0, 0.0, 10)
    out = raw.copy()
    clear_feet(skel, trans, out, trans, raw,    # type: ignore[arg-type]
               [(0, old_t, raw[0], len(raw))], w, 1.0 * H)
    after = _lows(skel, trans, out, legs)       # type: ignore[arg-type]
    reach = (after - src) / (0.02 * H)          # (n, L): the share of the 2 % still held
    assert np.allclose(reach[:10], w[:, None], atol=0.02)
    assert np.array_equal(out[10:], raw[10:])
