"""Space-time planning (issue 14): subjects never walk through each other.

Judged independently of the planner: positions are read from the written PCAL
by ``tests/indep.py`` (its own reading of the PCAL rules), bodies are discs of
the MIN pose (1.5 x width; the paper's body: radius 3), and two bodies overlap
when their centres are closer than the sum of the radii.  Scenes are TOML files
written here; the property test's stories come with the generator's own proof
that a solution with waits alone exists.
"""

from __future__ import annotations

import math
import os
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import padlc
from padlc import pcal
from padlc.config import DEFAULT

sys.path.insert(0, str(Path(__file__).parent))
import indep  # noqa: E402
from test_planner_reach import box, write_scene  # noqa: E402

HEAD = ("fps 30.\n"
        "character alice: human, height 30, width 4, arm 10.\n"
        "character bob: human, height 30, width 4, arm 10.\n")
R = 3.0                                  # MIN pose 6 -> radius 3


def compile_text(tmp: Path, text: str, name: str = "s.padl", **plan: object
                 ) -> tuple[padlc.plan.planner.Plan, pcal.Document]:
    from dataclasses import replace

    from padlc import pipeline
    path = tmp / name
    path.write_text(text, encoding="utf-8")
    config = replace(DEFAULT, plan=replace(DEFAULT.plan, **plan)) if plan else DEFAULT
    planned = pipeline.compile_story(pipeline.read_story(path, config), config)
    out = tmp / (name + ".pcal")
    pipeline.write_plan(planned, out)
    return planned, pcal.read(str(out))


def radii(doc: pcal.Document) -> dict[str, float]:
    return {s.name: 0.75 * s.body.width for s in doc.subjects}


def span_of(doc: pcal.Document, name: str) -> tuple[int, int, tuple, tuple]:
    sid = doc.subject(name).id
    ps = sorted((p for p in doc.paths if p.subject == sid), key=lambda p: p.start_frame)
    return ps[0].start_frame, ps[-1].end_frame, ps[0].start, ps[-1].end


def test_crossing_walks_keep_apart_by_timing(tmp_path: Path) -> None:
    text = HEAD + ("walk, alice, 0-150, (0, 0, 50), target: (100, 0, 50).\n"
                   "walk, bob, 0-150, (50, 0, 0), target: (50, 0, 100).\n")
    off, doc_off = compile_text(tmp_path, text, "off.padl", crowd="off")
    assert indep.closest_approach(doc_off, radii(doc_off))["gap"] < -1.0   # they meet
    plan, doc = compile_text(tmp_path, text)
    near = indep.closest_approach(doc, radii(doc))
    assert near["gap"] >= 0.0, near
    # the windows and the ends stay as written; the routes stay the straight lines
    assert span_of(doc, "alice") == (0, 150, (0, 0, 50), (100, 0, 50))
    assert span_of(doc, "bob") == (0, 150, (50, 0, 0), (50, 0, 100))
    for p in doc.paths:
        assert (p.start[2] == p.end[2] == 50) if p.subject == 1 else (p.start[0] == p.end[0] == 50)
    [c] = plan.conflicts
    assert (c.subject, c.other) == ("bob", "alice")
    assert c.how in ("wait", "speed") and c.closest >= c.need
    # the later statement yields within its action's natural pace (1.4 heights/s)
    pos = indep.plan_positions(doc, "bob", np.arange(151.0))
    speed = np.hypot(*np.diff(pos[:, [0, 2]], axis=0).T) * 30 / 30
    assert speed.max() <= 1.45


def test_swap_in_the_open_detours(tmp_path: Path) -> None:
    text = HEAD + ("walk, alice, 0-150, (0, 0, 50), target: (100, 0, 50).\n"
                   "walk, bob, 0-150, (100, 0, 50), target: (0, 0, 50).\n")
    plan, doc = compile_text(tmp_path, text)
    assert indep.closest_approach(doc, radii(doc))["gap"] >= 0.0
    assert [c.how for c in plan.conflicts] == ["detour"]
    assert not [w for w in plan.warnings if "come within" in w.message]
    # the detour is drawn too: bob's statement plan has the new route
    bob = next(sp for sp in plan.statements if sp.subject == "bob")
    assert len(bob.polyline) > 2


def test_someone_standing_in_the_way_is_walked_around(tmp_path: Path) -> None:
    text = HEAD + ("wave, bob, 0-200, (50, 0, 50).\n"
                   "walk, alice, 0-150, (0, 0, 50), target: (100, 0, 50).\n")
    plan, doc = compile_text(tmp_path, text)
    assert indep.closest_approach(doc, radii(doc))["gap"] >= 0.0
    assert [(c.subject, c.how) for c in plan.conflicts] == [("alice", "detour")]


def test_a_subject_waiting_for_its_statement_is_in_the_way_too(tmp_path: Path) -> None:
    # bob stands at his start until frame 100 (PCAL and the render hold him there)
    text = HEAD + ("walk, alice, 0-150, (0, 0, 50), target: (100, 0, 50).\n"
                   "walk, bob, 100-200, (50, 0, 50), target: (50, 0, 150).\n")
    plan, doc = compile_text(tmp_path, text)
    assert indep.closest_approach(doc, radii(doc))["gap"] >= 0.0


def test_unsolvable_swap_in_a_corridor_warns_and_still_writes(tmp_path: Path) -> None:
    # a corridor 8 units wide (a body needs 6) and 10 frames to swap ends
    write_scene(tmp_path, (120, 60), [box("north", 60, 20, 100, 10), box("south", 60, 38, 100, 10)])
    text = ('scene "scene.toml".\n' + HEAD +
            "walk, alice, 0-10, (50, 0, 29), target: (60, 0, 29).\n"
            "walk, bob, 0-10, (60, 0, 29), target: (50, 0, 29).\n")
    (tmp_path / "s.padl").write_text(text, encoding="utf-8")
    out = tmp_path / "s.pcal"
    run = subprocess.run([sys.executable, "-m", "padlc", "compile", str(tmp_path / "s.padl"),
                          "-o", str(out)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    msg = next(line for line in run.stderr.splitlines() if "come within" in line)
    assert "'alice'" in msg and "'bob'" in msg and "frames" in msg and "near (" in msg
    doc = pcal.read(str(out))
    assert span_of(doc, "alice")[:2] == (0, 10) and span_of(doc, "bob")[:2] == (0, 10)


def test_group_members_and_others_never_overlap(tmp_path: Path) -> None:
    text = ("fps 30.\n" + "".join(f"character {n}: human, height 30, width 4, arm 10.\n"
                                  for n in ("ann", "ben", "cat", "dan")) +
            "walk, {ann, ben, cat}, 0-200, (0, 0, 60), target: (120, 0, 60).\n"
            "walk, dan, 0-200, (60, 0, 0), target: (60, 0, 120).\n")
    plan, doc = compile_text(tmp_path, text)
    near = indep.closest_approach(doc, radii(doc))
    assert near["gap"] >= 0.0, near


@pytest.mark.slow
def test_same_inputs_same_bytes_whatever_the_hash_seed(tmp_path: Path) -> None:
    """Two processes with different string-hash seeds write the same bytes (no
    dict or set order leaks into the plan)."""
    text = HEAD + ("character cat: human, height 30, width 4, arm 10.\n"
                   "walk, alice, 0-150, (0, 0, 50), target: (100, 0, 50).\n"
                   "walk, bob, 0-150, (100, 0, 50), target: (0, 0, 50).\n"
                   "walk, cat, 0-150, (50, 0, 0), target: (50, 0, 100).\n")
    (tmp_path / "s.padl").write_text(text, encoding="utf-8")
    outs = []
    for seed in ("0", "1"):
        out = tmp_path / f"s{seed}.pcal"
        env = {**os.environ, "PYTHONHASHSEED": seed}
        run = subprocess.run([sys.executable, "-m", "padlc", "compile", str(tmp_path / "s.padl"),
                              "-o", str(out), "-q"], capture_output=True, text=True,
                             timeout=120, env=env)
        assert run.returncode == 0, run.stderr
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]


def test_explain_and_stats_report_the_closest_approach(tmp_path: Path) -> None:
    text = HEAD + ("walk, alice, 0-150, (0, 0, 50), target: (100, 0, 50).\n"
                   "walk, bob, 0-150, (50, 0, 0), target: (50, 0, 100).\n")
    (tmp_path / "s.padl").write_text(text, encoding="utf-8")
    run = subprocess.run([sys.executable, "-m", "padlc", "compile", str(tmp_path / "s.padl"),
                          "-o", str(tmp_path / "s.pcal"), "--explain"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "'bob' (statement 2)" in run.stdout and "for 'alice' (statement 1)" in run.stdout
    assert "closest approach between subjects" in run.stdout
    from padlc.plan.proximity import approaches
    rows = approaches(pcal.read(str(tmp_path / "s.pcal")))
    assert {(a.subject, a.other) for a in rows} == {("alice", "bob"), ("bob", "alice")}
    assert all(a.clear and a.need == 6.0 for a in rows)


# property: random crossing stories with a waits-only solution ------------------------

def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    t = float(np.clip((p - a) @ d / max(float(d @ d), 1e-12), 0.0, 1.0))
    return float(np.hypot(*(p - (a + t * d))))


def _waits_only_solution(starts: list[np.ndarray], goals: list[np.ndarray], need: float,
                         walk: float, window: int) -> bool:
    """The generator's own check: the subjects walking one after another along their
    straight lines, each at ``walk`` units per frame while the others stand at their
    starts or goals, keep clear and fit in ``window`` frames."""
    n = len(starts)
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            for p in (starts[j], goals[j]):
                if _segment_distance(p, starts[i], goals[i]) < need + 1e-6:
                    return False
    frames = sum(math.ceil(float(np.hypot(*(g - s))) / walk) + 20 for s, g in
                 zip(starts, goals, strict=True))
    return frames <= window


@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(n=st.integers(2, 12), seed=st.integers(0, 2 ** 31 - 1))
@pytest.mark.slow
def test_random_crossing_stories_never_collide(tmp_path: Path, n: int, seed: int) -> None:
    rng = random.Random(seed)
    size = 200.0
    starts: list[np.ndarray] = []
    goals: list[np.ndarray] = []
    while len(starts) < n:
        # starts on the left and bottom edges, goals mirrored across the square
        t = rng.uniform(20, size - 20)
        s, g = ((np.array([10.0, t]), np.array([size - 10, size - t])) if rng.random() < 0.5
                else (np.array([t, 10.0]), np.array([size - t, size - 10])))
        if all(float(np.hypot(*(s - q))) > 14 and float(np.hypot(*(g - q))) > 14
               for q in starts + goals):
            starts.append(s)
            goals.append(g)
    window = 40 * 30 * n // 2 + 300
    if not _waits_only_solution(starts, goals, 2 * R, 0.6 * 30 / 30, window):
        return                              # no proof of a solution: nothing to assert
    # a random layout: boxes that keep every straight line 8 units clear (so the
    # waits-only solution stands), the others dropped
    lines = shapely.union_all([shapely.LineString([s, g]) for s, g in
                               zip(starts, goals, strict=True)])
    objs = []
    for k in range(rng.randint(0, 12)):
        o = box(f"b{k}", rng.uniform(20, size - 20), rng.uniform(20, size - 20),
                rng.uniform(4, 30), rng.uniform(4, 30))
        fp = shapely.box(o["x"] - o["sx"] / 2, o["z"] - o["sz"] / 2, o["x"] + o["sx"] / 2,
                         o["z"] + o["sz"] / 2)
        if fp.distance(lines) >= 8.0:
            objs.append(o)
    write_scene(tmp_path, (size, size), objs)
    names = [f"s{k}" for k in range(n)]
    text = ('scene "scene.toml".\nfps 30.\n' +
            "".join(f"character {m}: human, height 30, width 4, arm 10.\n" for m in names))
    for m, s, g in zip(names, starts, goals, strict=True):
        text += (f"walk, {m}, 0-{window}, ({s[0]:.2f}, 0, {s[1]:.2f}), "
                 f"target: ({g[0]:.2f}, 0, {g[1]:.2f}).\n")
    plan, doc = compile_text(tmp_path, text, f"p{seed}.padl")
    near = indep.closest_approach(doc, radii(doc))
    assert near["gap"] >= -1e-6, near
    # the windows stay as written, and nobody walks much past the fastest natural pace
    # (1.4 heights/s; a vertex rounded to a whole frame can take a frame from a short run)
    frames = np.arange(doc.frame_count, dtype=float)
    for m in names:
        assert span_of(doc, m)[:2] == (0, window)
        pos = indep.plan_positions(doc, m, frames)[:, [0, 2]]
        assert np.hypot(*np.diff(pos, axis=0).T).max() * 30 / 30 <= 1.3 * 1.4, m
    for m, g in zip(names, goals, strict=True):
        end = span_of(doc, m)[3]
        assert math.isclose(end[0], g[0], abs_tol=0.01) and math.isclose(end[2], g[1],
                                                                         abs_tol=0.01)


@pytest.mark.slow
def test_rendered_roots_keep_apart(tmp_path: Path) -> None:
    """The render follows the PCAL: the hips of the two rendered BVH files (read
    by bvhio's independent forward kinematics) keep the bodies apart too, to within
    the render's own position error (a few percent of height)."""
    text = HEAD + ("walk, alice, 0-150, (0, 0, 50), target: (100, 0, 50).\n"
                   "walk, bob, 0-150, (50, 0, 0), target: (50, 0, 100).\n")
    plan, doc = compile_text(tmp_path, text)
    out = tmp_path / "shot"
    run = subprocess.run([sys.executable, "-m", "padlc", "render", str(tmp_path / "s.padl.pcal"),
                          "-o", str(out) + "/", "-q"], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    roots = {}
    for name in ("alice", "bob"):
        take = indep.load(out / f"{name}.bvh")
        roots[name] = indep.horizontal(take, take.positions[:, indep.root_joint(take)])
    d = np.hypot(*(roots["alice"] - roots["bob"]).T)
    assert d.min() >= 2 * R - 0.05 * 30, d.min()


def test_a_group_goes_round_an_obstacle_together(tmp_path: Path) -> None:
    """A wall across the group's way: the members follow the middle one's route round
    the same end of it (beside it where there is room, else in single file, with a
    warning), never splitting to either side, and never overlap."""
    write_scene(tmp_path, (240, 240), [box("wall", 100, 120, 120, 10)])
    text = ('scene "scene.toml".\nfps 30.\n' +
            "".join(f"character {n}: human, height 30, width 4, arm 10.\n"
                    for n in ("ann", "ben", "cat")) +
            "walk, {ann, ben, cat}, 0-400, (100, 0, 60), target: (100, 0, 190).\n")
    plan, doc = compile_text(tmp_path, text)
    assert indep.closest_approach(doc, radii(doc))["gap"] >= 0.0
    frames = np.arange(401.0)
    ends = set()
    for name in ("ann", "ben", "cat"):
        pos = indep.plan_positions(doc, name, frames)
        k = int(np.argmin(np.abs(pos[:, 2] - 120)))          # passing the wall's line
        assert not 40 <= pos[k, 0] <= 160, (name, pos[k])
        ends.add(pos[k, 0] > 160)
    assert len(ends) == 1
    with_off, doc_off = compile_text(tmp_path, text, "off.padl", crowd="off")
    sides = set()
    for name in ("ann", "ben", "cat"):
        pos = indep.plan_positions(doc_off, name, frames)
        sides.add(pos[int(np.argmin(np.abs(pos[:, 2] - 120))), 0] > 160)
    assert len(sides) == 2                  # planned alone, the members split


def test_a_group_that_yields_keeps_its_formation(tmp_path: Path) -> None:
    """dan comes first in story order and crosses the group's way: the group yields
    as one (the member in the way is re-timed, the others keep the same share of
    their way at every frame), so the members stay abreast all along."""
    text = ("fps 30.\n" + "".join(f"character {n}: human, height 30, width 4, arm 10.\n"
                                  for n in ("ann", "ben", "cat", "dan")) +
            "walk, dan, 0-200, (60, 0, 0), target: (60, 0, 120).\n"
            "walk, {ann, ben, cat}, 0-200, (0, 0, 60), target: (120, 0, 60).\n")
    plan, doc = compile_text(tmp_path, text)
    assert indep.closest_approach(doc, radii(doc))["gap"] >= 0.0
    assert any(c.subject in ("ann", "ben", "cat") for c in plan.conflicts)   # it yielded
    frames = np.arange(201.0)
    xs = np.stack([indep.plan_positions(doc, n, frames)[:, 0] for n in ("ann", "ben", "cat")])
    assert float(np.ptp(xs, axis=0).max()) <= 1.0          # abreast at every frame


# the re-timing's kernels, against their definitions -----------------------------------

def test_pen_fill_is_the_deepest_penetration_of_each_frame_and_sample() -> None:
    from padlc.plan.crowd import _pen_fill

    rng = np.random.default_rng(3)
    for trial in range(40):
        S, n, F = int(rng.integers(1, 120)), int(rng.integers(1, 400)), int(rng.integers(1, 50))
        samples = np.cumsum(rng.normal(size=(S, 2)) * rng.uniform(0.1, 3), axis=0) \
            + rng.uniform(-500, 500, 2)
        pts = samples[rng.integers(0, S, n)] + rng.normal(size=(n, 2)) * rng.uniform(0.5, 5)
        need = rng.uniform(0.5, 4, n)
        fr = rng.integers(0, F, n).astype(np.int64)
        got = np.zeros((F, S), np.float32)
        lo, hi = np.full(F, S, np.int64), np.full(F, -1, np.int64)
        _pen_fill(got, fr, pts, need, samples, float(need.max()), lo, hi)
        # every pair, directly
        d = np.sqrt(((samples[None, :, :] - pts[:, None, :]) ** 2).sum(axis=2))   # (n, S)
        want = np.zeros((F, S), np.float32)
        np.maximum.at(want, fr, np.maximum(need[:, None] - d, 0).astype(np.float32))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-6, err_msg=str(trial))
        # and each frame's span of samples above 0
        for f in range(F):
            nz = np.nonzero(got[f] > 0)[0]
            assert (lo[f], hi[f]) == ((nz[0], nz[-1]) if len(nz) else (S, -1)), (trial, f)


def _table(pen: np.ndarray, seconds: float = 4.0, band: float | None = None):
    """A re-timing table of a straight 10-unit walk over ``pen`` (F, S), in a window
    just long enough to walk it (at most 1 height/s, height 10) and then some."""
    from padlc.plan.retime import Table

    F, S = pen.shape
    line = np.array([[0.0, 0.0], [10.0, 0.0]])
    s_orig = np.minimum(np.arange(F) * 10.0 / (F - 1) * 1.5, 10.0)

    def pen_of(samples: np.ndarray) -> np.ndarray:
        # the blocks of ``pen`` resampled onto the table's own samples
        at = np.minimum((samples[:, 0] / 10.0 * (S - 1)).round().astype(int), S - 1)
        return np.array(pen[:, at], np.float32)

    return Table(line, 0, F - 1, 10.0, pen_of, s_orig, (2.0, 10.0), 20.0, 10.0, 0.0)


def test_can_clear_admits_every_clear_profile_and_no_blocked_table() -> None:
    rng = np.random.default_rng(5)
    seen = {True: 0, False: 0}
    for trial in range(60):
        F, S = int(rng.integers(20, 60)), 40
        pen = np.zeros((F, S), np.float32)
        for _ in range(int(rng.integers(1, 4))):
            f0, s0 = int(rng.integers(0, F)), int(rng.integers(1, S - 1))
            pen[f0:f0 + int(rng.integers(2, 30)), s0:s0 + int(rng.integers(1, 10))] = 1.0
        tab = _table(pen)
        for band in (None, 1.0):
            prof = tab.solve(band)
            clear = prof is not None and prof.cost == 0.0
            can = tab.can_clear(band, 0.0)
            # a relaxation: a clear profile is one of its walks
            assert can or not clear, (trial, band)
            seen[can] += 1
        # the whole table holds what a band does
        assert tab.can_clear(None, 0.0) or not tab.can_clear(1.0, 0.0)
    assert seen[True] and seen[False]          # both kinds were met
    # a body that stands across the way (a quarter of it) for the whole window: no
    # walk passes (a frame's walk is a tenth of the way at most)
    blocked = np.zeros((40, 40), np.float32)
    blocked[:, 15:25] = 1.0
    assert not _table(blocked).can_clear(None, 0.0)
    assert _table(blocked).solve(None).cost > 0
    # ... unless the margin the map was drawn with (units) covers its depth
    assert _table(blocked).can_clear(None, 1.01)


def test_a_band_as_wide_as_the_table_is_the_whole_table() -> None:
    pen = np.zeros((40, 40), np.float32)
    pen[5:25, 18:22] = 0.5
    tab = _table(pen)
    whole, wide = tab.solve(None), tab.solve(1e6)
    assert whole is not None and wide is not None and whole.whole and wide.whole
    assert np.array_equal(whole.s, wide.s) and whole.cost == wide.cost
    narrow = tab.solve(0.01)
    assert narrow is None or not narrow.whole
