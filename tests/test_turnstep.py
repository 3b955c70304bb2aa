"""Turning on the spot in steps (padlc.motion.turnstep), read back independently.

The generated start-and-stop story of ``bench/quality.py`` walks, stops, waits and
walks back: the body turns 180 degrees where it stands before the walk back.  Its
render with the built-in library is read by ``tests/indep.py``; over the turn, a
foot joint under the 5 % contact height either stands still or is lifted off the
floor: no sliding step (the standard skating test, 1.4 % of the height per 1/30 s),
where the same render without stepping slides its feet round with the body.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import indep
from padlc import pcal
from padlc.config import DEFAULT
from padlc.motion import turnstep
from padlc.motion.skeleton import Motion

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import quality  # noqa: E402


def _render(tmp: Path, sets: list[str]) -> tuple[indep.Take, pcal.Document]:
    stories = quality._stories("generated", tmp)
    story = next(s for s in stories if s.stem == "startstop")
    out = tmp / ("on" if not sets else "off")
    doc = quality.render_story(story, None, DEFAULT.render.synthesis, out, sets)
    return indep.load(out / "sid.bvh"), doc


def _turn_frames(doc: pcal.Document, take: indep.Take) -> np.ndarray:
    """The take's frames where the body turns round: about the walk back's first
    frame, the time half a turn takes at the body's fastest turn either side (the
    first steps of the walk are the foot lock's)."""
    sid = doc.subject("sid").id
    back = next(p for p in doc.paths if p.subject == sid and p.action == "walk"
                and p.start_frame >= 250)
    at = back.start_frame / doc.fps * take.fps
    half = 180.0 / DEFAULT.render.max_turn_rate / 2 * take.fps
    f = np.arange(take.frames)
    keep: np.ndarray = (f >= at - half) & (f <= at + half)
    return keep


def _sliding_steps(take: indep.Take, doc: pcal.Document) -> int:
    h = doc.subject("sid").body.height
    ground = indep.plan_positions(doc, "sid", np.arange(take.frames) / take.fps * doc.fps)[:, 1]
    steps = indep.skating_steps(take, h, floor=ground)
    keep = indep.resample(take, _turn_frames(doc, take).astype(float)) > 0.5
    return int(steps[keep[:-1] & keep[1:]].sum())


@pytest.mark.slow
def test_a_turn_on_the_spot_steps_instead_of_sliding(tmp_path: Path) -> None:
    on, doc = _render(tmp_path, [])
    off, doc_off = _render(tmp_path, ["render.step_turns=False"])
    stepped, slid = _sliding_steps(on, doc), _sliding_steps(off, doc_off)
    assert slid >= 5, slid                  # without steps the turn drags the feet
    assert stepped == 0, (stepped, slid)
    # and the feet are lifted for it: each foot's highest point over the turn
    h = doc.subject("sid").body.height
    keep = _turn_frames(doc, on)
    feet = indep.heights(on, on.points()[:, indep.foot_points(on)])[keep]
    assert float(feet.max()) > 0.06 * h


def _motion(frames: int, fps: float, root_speed: float, height: float,
            spin: float = 0.0) -> Motion:
    """A two-joint stand-in whose root moves along +Z at ``root_speed`` heights/s and
    spins ``spin`` degrees over the take (its own turning, which turns() never reads)."""
    from padlc.motion.skeleton import Skeleton, qyaw
    skel = Skeleton(("Hips", "Spine"), np.array([-1, 0]), np.zeros((2, 3)),
                    (("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation",
                      "Yrotation"), ("Zrotation", "Xrotation", "Yrotation")), (None, None))
    trans = np.zeros((frames, 2, 3))
    trans[:, 0, 2] = np.arange(frames) / fps * root_speed * height
    rot = np.tile([1.0, 0.0, 0.0, 0.0], (frames, 2, 1))
    rot[:, 0] = qyaw(np.radians(np.linspace(0.0, spin, frames)))
    return Motion(skel, fps, trans, rot)


def _steered(frames: int, *legs: tuple[int, int, float]) -> np.ndarray:
    """A steered heading (radians) turning ``degrees`` from frame ``a`` to ``b`` for
    each ``(a, b, degrees)``, still between."""
    out = np.zeros(frames)
    for a, b, deg in legs:
        out[a:b] += np.linspace(0.0, math.radians(deg), b - a)
        out[b:] += math.radians(deg)
    return out


@pytest.mark.parametrize("speed, turned, spin, found", [
    (0.0, 180.0, 0.0, True),      # a turn where it stands
    (1.5, 180.0, 0.0, False),     # a walk round a corner: its clip steps
    (0.5, 180.0, 0.0, False),     # turning while it walks on: never standing
    (0.0, 20.0, 0.0, False),      # a small turn: the lock's
    (0.0, 0.0, 360.0, False),     # an in-place spin: the body turns, the steering does not
])
def test_turns_are_the_steered_heading_turning_where_the_body_stands(
        speed: float, turned: float, spin: float, found: bool) -> None:
    fps, h = 30.0, 30.0
    m = _motion(60, fps, speed, h, spin)
    got = turnstep.turns(m, h, _steered(60, (15, 45, turned)), [])
    assert bool(got) == found, got
    if found:
        (a, b), = got
        assert a <= 17 and b >= 42


def test_a_turn_is_never_across_a_cut_and_a_turn_back_is_a_second_turn() -> None:
    fps, h = 30.0, 30.0
    m = _motion(90, fps, 0.0, h)
    whole = turnstep.turns(m, h, _steered(90, (10, 70, 360.0)), [])
    assert len(whole) == 1
    cut = turnstep.turns(m, h, _steered(90, (10, 70, 360.0)), [40])
    assert cut and all(not a < 40 <= b for a, b in cut)
    # 120 degrees one way, a pause, 120 back: two turns (their net is nothing)
    there_and_back = _steered(90, (5, 35, 120.0), (40, 70, -120.0))
    assert len(turnstep.turns(m, h, there_and_back, [])) == 2


@pytest.mark.parametrize("walk_off", [0.0, 0.3, 0.6])
def test_a_long_last_step_swings_no_faster_than_a_swing(walk_off: float) -> None:
    """A turn of 120 degrees in 13 frames at 24 fps (two slots of about a quarter
    second) while the walk sets off ``walk_off`` heights: each foot's last step comes
    down where the synthesis has it at the turn's end, as far as that.  Its ankle
    target never moves faster than ``SWING_SPEED`` heights/s (the PyMO courtyard
    guard's 0.58-height last step went 0.19 heights a frame, 4.6 heights/s, with the
    travel held to the slot's middle 70 %), and a short step still lifts first and
    comes down before it travels: it moves under 5 % of its step in its slot's first
    and last frames."""
    h, fps, a0, b0 = 30.0, 24.0, 5, 17
    n = 24
    steered = np.interp(np.arange(n), [a0, b0], [0.0, math.radians(120)])
    wp = np.zeros((n, 3, 3))
    wp[:, 0, 2] = np.interp(np.arange(n), [a0, b0], [0.0, walk_off * h])
    for j, side in ((1, 1.0), (2, -1.0)):
        rel = np.stack([np.full(n, 0.1 * h * side), np.zeros(n)], axis=1)
        c, s = np.cos(steered), np.sin(steered)
        wp[:, j, 0] = wp[:, 0, 0] + c * rel[:, 0] + s * rel[:, 1]
        wp[:, j, 2] = wp[:, 0, 2] - s * rel[:, 0] + c * rel[:, 1]
        wp[:, j, 1] = 0.05 * h
    wq = np.broadcast_to(np.array([1.0, 0.0, 0.0, 0.0]), (n, 3, 4)).copy()
    plan = {a: (wp[:, a].copy(), wq[:, a].copy()) for a in (1, 2)}
    turnstep._schedule(a0, b0, [1, 2], [-1, -1], wp, wq, steered, h, fps,
                       DEFAULT.render, plan)
    for a in (1, 2):
        target = plan[a][0]
        speed = np.linalg.norm(np.diff(target[a0:b0 + 1, [0, 2]], axis=0), axis=1) * fps / h
        # (each foot steps once, in a slot of 6 frames; a step too long for SWING_SPEED
        # even over its whole slot swings as slowly as the slot allows)
        dist = float(np.linalg.norm((target[b0] - target[a0])[[0, 2]])) / h
        bound = max(turnstep.SWING_SPEED, 1.5 * dist / (6 / fps))
        assert speed.max() <= 1.05 * bound, (a, speed.max(), bound)
        middle = 1.5 * dist / (6 * 0.7 / fps)      # (travelling in the middle 70 % only)
        assert middle <= turnstep.SWING_SPEED or speed.max() < 0.9 * middle, (a, speed.max())
        assert np.allclose(target[b0], wp[b0, a])           # where the synthesis has it
    if walk_off == 0.0:     # a short step: hardly moving at its slot's ends
        bounds = [(a0, 11), (11, b0)]               # (two slots of 6 frames)
        for a in (1, 2):
            xz = plan[a][0][:, [0, 2]]
            e0, e1 = max(bounds, key=lambda b: float(np.linalg.norm(xz[b[1]] - xz[b[0]])))
            moved = np.linalg.norm(np.diff(xz[e0:e1 + 1], axis=0), axis=1)   # its slot's
            assert moved[0] < 0.05 * moved.sum() and moved[-1] < 0.05 * moved.sum(), \
                (a, moved / moved.sum())
