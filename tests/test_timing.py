"""Natural timing (padlc.plan.timing.natural_timing and the planner's use of it):
ramps from rest and to a stop, cruise speeds inside the natural range, an early
arrival that waits standing instead of a slow-motion walk.  Measured on the
PCAL the planner writes, position at every frame (tests/indep.plan_positions),
not on the timing function's own numbers."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import indep
from padlc import pipeline
from padlc.config import DEFAULT
from padlc.plan.timing import natural_seconds, natural_timing

FPS = 30.0
H = 30.0


def _speeds(doc: object, subject: str, a: int, b: int) -> np.ndarray:
    """(n,) horizontal speed, units/s, frame to frame over frames a..b of the PCAL."""
    p = indep.plan_positions(doc, subject, np.arange(a, b + 1, dtype=float))
    return np.linalg.norm(np.diff(p[:, [0, 2]], axis=0), axis=1) * FPS


def _story(tmp_path: Path, body: str) -> object:
    scene = Path(__file__).resolve().parents[1] / "examples" / "square.toml"
    story = tmp_path / "s.padl"
    story.write_text(f'scene "{scene}".\nfps 30.\ncharacter alice: human, height 30, width 4, '
                     f"arm 10.\n{body}\n", encoding="utf-8")
    out = tmp_path / "s.pcal"
    pipeline.write_plan(pipeline.compile_story(pipeline.read_story(story)), out)
    return pipeline.read_plan(str(out)).document


def test_a_long_window_arrives_early_and_waits_standing(tmp_path: Path) -> None:
    doc = _story(tmp_path, "walk, alice, 0-299, (60, 0, 32), target: (90, 0, 40).")
    paths = [p for p in doc.paths]                       # type: ignore[attr-defined]
    assert paths[-1].action == "stand" and paths[-1].start == paths[-1].end
    assert paths[-1].end_frame == 299
    arrive = paths[-1].start_frame
    v = _speeds(doc, "alice", 0, arrive)
    cruise = np.median(v[v > 0.5 * v.max()])
    lo = DEFAULT.plan.walk_speed_min * H
    assert cruise >= lo * 0.98, "walks at no less than the slowest natural pace"
    assert v[:3].max() < 0.5 * cruise and v[-3:].max() < 0.6 * cruise   # eases in and out


def test_a_window_that_fits_walks_the_whole_window(tmp_path: Path) -> None:
    doc = _story(tmp_path, "walk, alice, 0-90, (60, 0, 32), target: (120, 0, 46).")
    paths = list(doc.paths)                              # type: ignore[attr-defined]
    assert all(p.action == "walk" for p in paths)
    assert paths[-1].end_frame == 90
    v = _speeds(doc, "alice", 0, 90)
    assert v.max() <= DEFAULT.plan.walk_speed_max * H * 1.15


def test_continuing_statements_do_not_stop_between(tmp_path: Path) -> None:
    doc = _story(tmp_path, "walk, alice, 0-100, (60, 0, 32), target: (120, 0, 46).\n"
                 "walk, alice, 101-200, here, target: (130, 0, 120).")
    v = _speeds(doc, "alice", 80, 120)
    # PCAL: at frame 100 at the first path's end, at 101 at the next one's start (the
    # same point): one still step at the join, by the format; no ramp down and up
    assert (v < 0.4 * np.median(v)).sum() <= 1, "no stop at the join"


def test_a_statement_that_goes_on_at_another_pace_ramps_from_the_speed_it_came_at(
        tmp_path: Path) -> None:
    """A brisk walk (100 units, 3.3 heights, in 3 s) that goes on straight into a slow
    one (100 units in 10 s: the slowest pace, then a wait) slows from its pace to the
    next one's at the walk's ramp acceleration, not in one frame (it stepped from 1.37
    to 0.6 heights/s there: 23 heights/s² in a frame); and a slow walk (5 s) going on
    into a brisker one (3.6 s) speeds up so."""
    from shots import OPEN_SCENE

    (tmp_path / "open.toml").write_text(OPEN_SCENE, encoding="utf-8")
    a = DEFAULT.plan.accel * H
    for first, second in (("0-90", "91-400"), ("0-150", "151-260")):
        end = int(first.split("-")[1])
        story = tmp_path / "j.padl"
        story.write_text('scene "open.toml".\nfps 30.\ncharacter alice: human, height 30.\n'
                         f"walk, alice, {first}, (40, 0, 40), target: (140, 0, 40).\n"
                         f"walk, alice, {second}, here, target: (240, 0, 40).\n",
                         encoding="utf-8")
        doc = pipeline.compile_story(pipeline.read_story(story)).document
        v = _speeds(doc, "alice", end - 20, end + 40)                     # (60,)
        before, after = np.median(v[:8]), np.median(v[-8:])
        assert abs(before - after) > 0.3 * H, (first, before / H, after / H)   # two paces
        # the speed's change over any 6 frames (PCAL samples a ramp with a knot every
        # few frames), but across the join (its still step: PCAL's format)
        w, join = 6, 20
        dv = [abs(v[i + w] - v[i]) * FPS / w for i in range(len(v) - w)
              if not i <= join <= i + w]
        assert max(dv) <= 1.3 * a, (first, max(dv) / H)
        across = abs(v[join + 1] - v[join - 1]) * FPS / 2       # (the frames either side)
        assert across <= 1.3 * a, (first, across / H)
    # a second window too short even so (61 frames: the planner warns) keeps the speed
    # it arrives at too, its accelerations raised instead (a squeeze of the whole
    # profile scaled that speed with the rest: 0.71 -> 1.09 heights/s across the join)
    story = tmp_path / "j.padl"
    story.write_text('scene "open.toml".\nfps 30.\ncharacter alice: human, height 30.\n'
                     "walk, alice, 0-150, (40, 0, 40), target: (140, 0, 40).\n"
                     "walk, alice, 151-211, here, target: (240, 0, 40).\n", encoding="utf-8")
    plan = pipeline.compile_story(pipeline.read_story(story))
    assert any("cannot walk naturally in 61 frames" in d.message for d in plan.warnings)
    v = _speeds(plan.document, "alice", 130, 190)
    assert abs(v[21] - v[19]) <= 0.2 * H, (v[19] / H, v[21] / H)


def test_a_statement_that_turns_back_stops_first(tmp_path: Path) -> None:
    """Walking to a point and straight back (PlanConfig.carry_turn): the subject ramps
    down to a stop at the turn and up again, instead of reversing at full pace in one
    frame (a velocity step of twice the pace)."""
    doc = _story(tmp_path, "walk, alice, 0-100, (60, 0, 32), target: (120, 0, 32).\n"
                 "walk, alice, 101-200, here, target: (60, 0, 34).")
    v = _speeds(doc, "alice", 60, 140)
    assert v[35:45].min() < 0.05 * np.median(v), "it stops at the turn"
    p = indep.plan_positions(doc, "alice", np.arange(0, 201, dtype=float))[:, [0, 2]]
    accel = np.linalg.norm(np.diff(p, n=2, axis=0), axis=1) * FPS ** 2 / H
    assert accel.max() < 0.5 * 2 * float(np.median(v[v > 0])) * FPS / H, \
        "no reversal at full pace within a frame"


def test_even_timing_is_the_papers(tmp_path: Path) -> None:
    cfg = dataclasses.replace(DEFAULT, plan=dataclasses.replace(DEFAULT.plan, timing="even"))
    scene = Path(__file__).resolve().parents[1] / "examples" / "square.toml"
    story = tmp_path / "s.padl"
    story.write_text(f'scene "{scene}".\nfps 30.\ncharacter alice: human, height 30, width 4, '
                     "arm 10.\nwalk, alice, 0-299, (60, 0, 32), target: (90, 0, 40).\n",
                     encoding="utf-8")
    doc = pipeline.compile_story(pipeline.read_story(story, cfg), cfg).document
    assert all(p.action == "walk" for p in doc.paths)
    assert dict(doc.options)["timing"] == "even"


@settings(max_examples=200, deadline=None)
@given(length=st.floats(1.0, 400.0), frames=st.integers(2, 900),
       ease_in=st.booleans(), ease_out=st.booleans(), corners=st.integers(0, 4),
       seed=st.integers(0, 1000))
def test_timing_properties(length: float, frames: int, ease_in: bool, ease_out: bool,
                           corners: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = np.cumsum(np.concatenate([[[0.0, 0.0]], rng.normal(size=(corners + 1, 2))]), axis=0)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    pts = pts / max(seg.sum(), 1e-9) * length
    lo, hi, acc = 0.6 * H, 1.4 * H, 1.2 * H
    t = natural_timing(pts, 0, frames, FPS, (lo, hi), acc, ease_in, ease_out, 0.002 * H)
    if t is None:                      # the corners do not fit the frames: even spread
        return
    assert np.all(np.diff(t.frames) > 0)
    assert t.frames[0] == 0 and t.arrive == t.frames[-1] <= frames
    np.testing.assert_allclose(t.knots[0], pts[0], atol=1e-9)
    np.testing.assert_allclose(t.knots[-1], pts[-1], atol=1e-9)
    # every corner of the polyline is a knot (PCAL paths are straight)
    for c in pts[1:-1]:
        assert np.min(np.linalg.norm(t.knots - c, axis=1)) < 1e-6
    if t.arrive < frames:              # waits only when the slowest pace is early
        need = natural_seconds(length, lo, acc, int(ease_in) + 1)
        assert need * FPS <= frames + 1.5
        assert t.eased_out


def test_corners_are_rounded_and_walked_smoothly(tmp_path: Path) -> None:
    """A walk round obstacles: with rounded corners the rendered root's acceleration
    (tests/indep.py on the written BVH) is well below that of the sharp polyline,
    and every point of the rounded path keeps to where the MIN pose fits.

    (Measured on the render: read literally, PCAL holds each path's end for one frame
    before the next path starts, so more knots read as more stalls; the renderer
    reaches each knot on the next path's start frame.  Rendered by the motion graph,
    whose clips are time-warped along the path without switching source, so that the
    figure is the planner's corners: motion matching, the default, switches clips where
    a corner slows the walk, and its hips' own surge at those switches holds the
    rounded path's p99 at 4.2 heights/s^2 against the sharp one's 6.6, a ratio of 0.63.)"""
    from padlc.motion.bvh import write_bvh

    body = "walk, alice, 0-200, (40, 0, 20), target: (40, 0, 160)."

    def plan(radius: float) -> tuple[object, object, float]:
        # (radius 0 with corner_jump_seconds 0: the plain polyline at pace, corners and all)
        cfg = dataclasses.replace(DEFAULT, plan=dataclasses.replace(
            DEFAULT.plan, corner_radius=radius,
            corner_jump_seconds=DEFAULT.plan.corner_jump_seconds if radius else 0.0),
            render=dataclasses.replace(DEFAULT.render, synthesis="graph"))
        scene = Path(__file__).resolve().parents[1] / "examples" / "square.toml"
        story = tmp_path / f"s{radius}.padl"
        story.write_text(f'scene "{scene}".\nfps 30.\ncharacter alice: human, height 30, '
                         f"width 4, arm 10.\n{body}\n", encoding="utf-8")
        p = pipeline.compile_story(pipeline.read_story(story, cfg), cfg)
        (_, motion), = pipeline.render_document(p.document, cfg).motions
        out = tmp_path / f"r{radius}.bvh"
        write_bvh(str(out), motion)
        take = indep.load(out)
        xz = indep.horizontal(take, take.positions[:, indep.root_joint(take)])
        # the body's horizontal acceleration over 0.1 s spans (the hips' own sway and
        # bob, frame to frame, would drown the corners)
        v = (xz[3:] - xz[:-3]) * FPS / 3
        a = np.linalg.norm(v[3:] - v[:-3], axis=1) * FPS / 3 / H
        return p.document, p.grid, float(np.percentile(a, 99))

    sharp, _, acc_sharp = plan(0.0)
    round_, grid, acc_round = plan(0.35)
    assert len(round_.paths) > len(sharp.paths)          # type: ignore[attr-defined]
    assert acc_round < 0.6 * acc_sharp, (acc_round, acc_sharp)
    need = 1.5 * 4 / 2                                   # MIN pose = 1.5 x width
    for p in round_.paths:                               # type: ignore[attr-defined]
        r, c = grid.to_cell(p.end[0], p.end[2])          # type: ignore[attr-defined]
        assert grid.clearance[r, c] >= need              # type: ignore[attr-defined]


def test_fillet_geometry() -> None:
    from padlc.plan.corners import fillet

    poly = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    out = fillet(poly, 2.0, lambda pts: np.ones(len(pts), bool))
    arc = out[1:-1]
    centre = np.array([8.0, 2.0])                        # tangent to both runs, radius 2
    np.testing.assert_allclose(np.linalg.norm(arc - centre, axis=1), 2.0, atol=1e-9)
    np.testing.assert_allclose(arc[0], [8.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(arc[-1], [10.0, 2.0], atol=1e-9)
    # where the arc would not fit, the corner stays sharp
    kept = fillet(poly, 2.0, lambda pts: np.zeros(len(pts), bool))
    np.testing.assert_array_equal(kept, poly)


def test_a_corner_left_sharp_is_passed_slowly() -> None:
    """Where no arc fits (plan/corners.sharp_corners), the walk turns at a point and its
    velocity changes at once, by the vector difference of the runs either side: the
    timing slows there (PlanConfig.corner_jump_seconds of the lateral acceleration bound
    the change at the profile's corner; PCAL's knots either side sample the ramp), and
    a corner rounded elsewhere is not slowed by it."""
    pts = np.array([[0.0, 0.0], [60.0, 0.0], [60.0, 60.0]])
    lo, hi = DEFAULT.plan.walk_speed_min * H, DEFAULT.plan.walk_speed_max * H
    acc, turn = DEFAULT.plan.accel * H, DEFAULT.plan.turn_accel * H
    jump = 0.25                           # (PlanConfig.corner_jump_seconds is off by default)

    def change_at_corner(sharp: np.ndarray | None) -> float:
        t = natural_timing(pts, 0, 300, FPS, (lo, hi), acc, True, True, 0.002 * H, turn, sharp, jump)
        assert t is not None
        k = int(np.argmin(np.linalg.norm(t.knots - pts[1], axis=1)))
        v_in = (t.knots[k] - t.knots[k - 1]) / (t.frames[k] - t.frames[k - 1]) * FPS
        v_out = (t.knots[k + 1] - t.knots[k]) / (t.frames[k + 1] - t.frames[k]) * FPS
        return float(np.linalg.norm(v_out - v_in))

    fast = change_at_corner(None)
    slow = change_at_corner(pts[1:2])
    assert slow <= 0.6 * fast, (slow, fast)
    assert change_at_corner(np.array([[10.0, 10.0]])) == fast


def test_a_short_window_corners_at_most_twice_the_lateral_limit() -> None:
    """A run round a right angle with too little time for the corner at its lateral
    limit: with ``relax_max`` 2 the arc is run no faster than twice the limit allows
    (sqrt 2 x the speed, give or take the knots' whole frames) and the straights go
    past the fastest pace instead; the old ladder (x2, x4, then off) swept the arc at
    the straights' pace."""
    from padlc.plan.corners import fillet, sharp_corners

    h = 30.0
    radius = 0.35 * h
    poly = np.array([[0.0, 0.0], [6 * h, 0.0], [6 * h, 6 * h]])
    arc = fillet(poly, radius, lambda p: np.ones(len(p), bool), 1.0, lambda p, q: True)
    lo, hi, acc, lateral = 1.4 * h, 3.2 * h, 4.0 * h, 3.0 * h
    inner = arc[1:-1]                                       # the arc's vertices
    length = float(np.linalg.norm(np.diff(inner, axis=0), axis=1).sum())

    def arc_speed(relax: float | None) -> tuple[float, float]:
        """(mean speed over the arc, fastest knot-to-knot speed), heights/s."""
        t = natural_timing(arc, 0, 140, FPS, (lo, hi), acc, True, True, 0.002 * h, lateral,
                           None, 0.0, None, None, relax,
                           corners=sharp_corners(poly, arc))   # as the planner passes
        assert t is not None
        # when the walk passes the arc's ends: the knots' frames against the distance
        # walked along them (the arc is walked through: its vertices need not be knots)
        seg = np.linalg.norm(np.diff(t.knots, axis=0), axis=1)
        walked = np.concatenate([[0.0], np.cumsum(seg)])
        enter = float(np.linalg.norm(inner[0] - arc[0]))
        spent = float(np.diff(np.interp([enter, enter + length], walked, t.frames))[0]) / FPS
        top = float((seg / np.maximum(np.diff(t.frames), 1) * FPS).max())
        return length / spent / h, top / h

    capped, top = arc_speed(2.0)
    assert capped <= 1.2 * np.sqrt(2 * lateral * radius) / h, capped
    assert top > hi / h                                    # the straights go faster
    old, _ = arc_speed(None)
    assert old > 1.15 * capped, (old, capped)


def _read_acc(t: object) -> np.ndarray:
    """(F,) horizontal acceleration, units/s², of the timing's knots walked as PCAL does
    (straight, at constant speed from knot to knot), sampled on its frames and read as
    tests/indep and bench/quality read a take: the second derivative of a quadratic
    Savitzky-Golay fit over 0.2 s."""
    from scipy.signal import savgol_filter

    f = np.arange(int(t.frames[0]), int(t.frames[-1]) + 1, dtype=float)   # type: ignore[attr-defined]
    xz = np.stack([np.interp(f, t.frames, t.knots[:, k]) for k in (0, 1)], axis=1)  # type: ignore[attr-defined]
    out: np.ndarray = np.linalg.norm(savgol_filter(xz, 7, 2, deriv=2, delta=1 / FPS, axis=0,
                                                   mode="interp"), axis=1)
    return out


def test_a_ramp_is_sampled_not_stepped() -> None:
    """A run from rest to rest: PCAL samples the ramp (a knot every frame or few), so an
    independent reader sees the ramp's acceleration, not a step in speed at each knot
    (three knots a second, before, stepped a run's speed by 1.3 heights/s at each:
    11 heights/s² read over 0.2 s against the 4 asked)."""
    pts = np.array([[0.0, 0.0], [12 * H, 0.0]])
    acc = DEFAULT.plan.run_accel * H
    # a window for a cruise at 2.4 heights/s between the ramps (12 / v + v / a seconds)
    end = int(math.ceil((12 / 2.4 + 2.4 / DEFAULT.plan.run_accel) * FPS))
    t = natural_timing(pts, 0, end, FPS, (1.4 * H, 3.2 * H), acc, True, True,
                       DEFAULT.plan.knot_tolerance * H)
    assert t is not None
    # (the knots keep within knot_tolerance of the ramp, so each steps the speed by about
    # sqrt(8 tolerance acc): relative to acc it reads larger the gentler the ramp, 1.16x
    # at 3 heights/s², 1.08x at 4)
    assert float(_read_acc(t).max()) <= 1.2 * acc
    # and the knots are few where the speed holds: the cruise is one straight run
    assert len(t.frames) < 0.6 * (t.frames[-1] - t.frames[0])


@settings(max_examples=60, deadline=None)
@given(turn=st.floats(30.0, 150.0), frames=st.integers(100, 400))
def test_an_arc_is_walked_through_within_its_lateral_limit(turn: float, frames: int) -> None:
    """A run round a rounded corner (the planner's arc: run_corner_radius, chords of
    corners.MAX_STEP degrees): the chords are not knots of their own (a vertex rounded to
    a whole frame stepped the speed by up to half a frame in a few), PCAL samples the
    profile along the arc, every knot on the polyline, and an independent reader's
    acceleration stays within 10% of the vector sum of the ramps' and the arc's lateral
    bound (as far as it was relaxed, at most ``turn_relax_max`` times).  (The chord-vertex knots of
    before, on the arcs of before, read 1.2 times it.)"""
    from padlc.plan.corners import fillet

    pc = DEFAULT.plan
    a = np.radians(turn)
    poly = np.array([[0.0, 0.0], [6 * H, 0.0], [6 * H + 6 * H * np.cos(a), 6 * H * np.sin(a)]])
    arc = fillet(poly, pc.run_corner_radius * H, lambda p: np.ones(len(p), bool))
    lo, hi = pc.run_speed_min * H, pc.run_speed_max * H
    acc, lateral = pc.run_accel * H, pc.run_turn_accel * H
    length = float(np.hypot(*np.diff(arc, axis=0).T).sum())
    if frames < 1.2 * natural_seconds(length, hi, acc, 2) * FPS:
        return                  # a window too short for the fastest pace: squeezed, warned
    t = natural_timing(arc, 0, frames, FPS, (lo, hi), acc, True, True,
                       pc.knot_tolerance * H, lateral, None, 0.0, None, None,
                       pc.turn_relax_max, np.zeros((0, 2)))
    assert t is not None
    np.testing.assert_allclose(t.knots[[0, -1]], arc[[0, -1]], atol=1e-9)
    seg_a, seg_b = arc[:-1], arc[1:]
    d = seg_b - seg_a
    w = np.clip(np.einsum("kij,ij->ki", t.knots[:, None] - seg_a[None], d)
                / np.einsum("ij,ij->i", d, d)[None], 0.0, 1.0)
    off = np.linalg.norm(t.knots[:, None] - (seg_a[None] + w[..., None] * d[None]), axis=2)
    assert float(off.min(axis=1).max()) < 1e-3               # every knot is on the line
    # (where the braking into the arc gives way to its sideways acceleration, a 0.2 s
    # reading spans both: their vector sum, with the arc's as far as it was relaxed,
    # t.relax.  The larger of the two alone, with the relaxation's most, is what this
    # bound was: a sharp turn on a window just long enough read 1.17x it, on the ramps
    # of 3 heights/s² as on those of 4, 1.19x)
    bound = float(np.hypot(acc, t.relax * lateral))
    assert float(np.percentile(_read_acc(t), 99)) <= 1.1 * bound
