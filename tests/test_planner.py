"""The planner on whole stories: partial paths, exact end points, selection guards."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from padlc.padl import read_story
from padlc.plan import plan_story
from padlc.plan.planner import _line_clearance

GOLDEN = Path(__file__).resolve().parent / "golden" / "plan"
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _plan(path: Path, **kw):  # noqa: ANN003, ANN202
    return plan_story(read_story(path), **kw)


def test_unreachable_target_is_a_partial_path_clear_of_walls() -> None:
    plan = _plan(GOLDEN / "walled.padl")
    short = [d for d in plan.warnings if "cannot reach the target" in d.message]
    assert [d.span.line for d in short] == [6, 8]
    for sp in plan.statements:
        assert _line_clearance(plan.grid, sp.polyline) > 0, sp.action.index
    first, second = plan.statements[0], plan.statements[1]
    assert not first.chosen.reached
    end = first.polyline[-1]
    assert np.hypot(end[0] - 100, end[1] - 100) > 30      # not moved onto the target
    # the next statement ('here') starts where the partial path stopped
    assert np.array_equal(second.polyline[0], end)


def test_start_and_target_in_one_cell_keep_both_points() -> None:
    plan = _plan(GOLDEN / "walled.padl")
    last = plan.statements[-1]
    assert last.polyline.tolist() == [[160.1, 40.1], [160.4, 40.4]]


def _village_statement(plan, index):  # noqa: ANN001, ANN202
    return next(sp for sp in plan.statements if sp.action.index == index)


@pytest.mark.parametrize("max_detour", [0.0, 1.5])
def test_detour_guard(max_detour: float) -> None:
    """Most turns wins among the candidates no longer than max_detour x the shortest
    (0: the paper's literal rule, every goal-reaching candidate)."""
    from dataclasses import replace

    from padlc.config import DEFAULT

    config = replace(DEFAULT, plan=replace(DEFAULT.plan, max_detour=max_detour))
    plan = _plan(EXAMPLES / "village.padl", config=config)
    for sp in plan.statements:
        reached = [c for c in sp.candidates if c.reached]
        if not reached:
            continue
        shortest = min(c.length for c in reached)
        pool = [c for c in reached if not max_detour or c.length <= max_detour * shortest + 1e-9]
        assert sp.chosen in pool
        assert sp.chosen.turns == max(c.turns for c in pool)


def test_every_statement_with_too_few_frames_is_reported(tmp_path: Path) -> None:
    from padlc.errors import PlanError

    story = tmp_path / "s.padl"
    story.write_text(f'scene "{EXAMPLES / "village.glb"}".\ncharacter a: human.\n'
                     "walk, a, 0-0, (10, 0, 10), target: (190, 0, 190).\n"
                     "walk, a, 1-2, here, target: (10, 0, 10).\n", encoding="utf-8")
    with pytest.raises(PlanError) as info:
        _plan(story)
    errors = [d for d in info.value.diagnostics if d.severity == "error"]
    assert [d.span.line for d in errors] == [3, 4]
    assert "1 frame is too few" in errors[0].message
    assert "needs at least" in errors[0].message
    speed = [d for d in info.value.diagnostics if "must walk at" in d.message]
    assert len(speed) == 2
    assert "in 1 frame" in speed[0].message


def test_grid_limit_from_a_giant_points_at_the_character(tmp_path: Path) -> None:
    from padlc.errors import PlanError

    story = tmp_path / "g.padl"
    story.write_text("character g: human, height 1000000.\n"
                     "walk, g, 0-100, (0,0,0), target: (10,0,0).\n", encoding="utf-8")
    with pytest.raises(PlanError) as info:
        _plan(story)
    d = info.value.first
    assert d.span is not None
    assert (d.span.line, d.span.col) == (1, 11)
    assert "more than the limit" in d.message
    assert "border of" in d.hint


def test_a_distance_word_that_cannot_be_kept_is_warned(tmp_path: Path) -> None:
    story = tmp_path / "r.padl"
    story.write_text(f'scene "{EXAMPLES / "village.glb"}".\ncharacter f: human.\n'
                     "walk, f, 0-100, behind_of(tree2) very far, target: on_left_of(houseC) "
                     "very far.\n", encoding="utf-8")
    plan = _plan(story)
    lands = [d for d in plan.warnings if "lands" in d.message]
    assert len(lands) == 1
    assert lands[0].span.col == 17
    assert "not the 75.0 asked for" in lands[0].message


def test_pose_masks_are_kept_within_a_byte_budget() -> None:
    """Hundreds of different `scale:` values must not keep a full-grid mask each."""
    import numpy as np

    from padlc.plan.resolve import GridCache

    cache: GridCache[float, np.ndarray] = GridCache(budget=10_000)
    made = []
    for k in range(400):
        made.append(cache.get(float(k), lambda: np.zeros(3_000, bool)))
    assert len(cache) == 3 and cache.get(399.0, lambda: np.ones(1, bool)) is made[-1]
    # the newest is kept even when it alone is over the budget
    big = cache.get(-1.0, lambda: np.zeros(50_000, bool))
    assert len(cache) == 1 and cache.get(-1.0, lambda: np.ones(1, bool)) is big


def test_a_long_planning_job_is_announced_before_the_work(tmp_path) -> None:
    from padlc import pipeline
    from padlc.config import DEFAULT
    from padlc.plan.planner import _Planner, load_story_scene

    (tmp_path / "scene.toml").write_text(
        '[scene]\nversion = 1\n\n[[object]]\nname = "ground"\nshape = "box"\n'
        'size = [1000, 1, 1000]\nposition = [500, -1, 500]\nkind = "terrain"\n', encoding="utf-8")
    moves = "".join(f"walk, a, {k * 10}-{k * 10 + 9}, here, target: ({100 + k}, 0, 900).\n"
                    for k in range(1, 40))
    (tmp_path / "s.padl").write_text(
        'scene "scene.toml".\nfps 30.\ncharacter a: human, height 30, width 4, arm 10.\n'
        "walk, a, 0-9, (100, 0, 100), target: (900, 0, 900).\n" + moves, encoding="utf-8")
    config = replace(DEFAULT, plan=replace(DEFAULT.plan, cell=0.25))
    story = pipeline.read_story(tmp_path / "s.padl", config)
    planner = _Planner(story, load_story_scene(story, config), config, 0, None)
    [w] = [d for d in planner.diags if "planning may take" in d.message]
    assert "40 moves x 3 candidates over a 4000 x 4000 grid" in w.message


def test_a_straight_run_never_squeezes_through_a_wall_corner() -> None:
    """Found by bench/mapf.py on a maze of one-cell corridors: a diagonal step between
    two cell centres goes exactly through a grid corner, touching the two cells either
    side of it; when they are walls the body's centre would pass through the wall."""
    from padlc.plan.correct import segment_cells, segment_ok
    from padlc.scene.grid import Grid

    blocked = np.zeros((4, 4), bool)
    blocked[1, 2] = blocked[2, 1] = True
    z = np.zeros((4, 4))
    g = Grid(0.0, 0.0, 1.0, blocked, np.full((4, 4), -1, np.int32), z,
             np.where(blocked, 0.0, 1.0).astype(np.float32))
    a, b = np.array([1.5, 1.5]), np.array([2.5, 2.5])          # cells (1, 1) -> (2, 2)
    rows, cols = segment_cells(g, a, b)
    assert set(zip(rows.tolist(), cols.tolist(), strict=True)) == {(1, 1), (2, 2)}
    rows, cols = segment_cells(g, a, b, corners=True)
    assert {(1, 2), (2, 1)} <= set(zip(rows.tolist(), cols.tolist(), strict=True))
    assert not segment_ok(g, a, b, 0.5)
    g2 = Grid(0.0, 0.0, 1.0, np.zeros((4, 4), bool), np.full((4, 4), -1, np.int32),
              np.zeros((4, 4)), np.ones((4, 4), np.float32))
    assert segment_ok(g2, a, b, 0.5)


def test_a_rounded_corner_never_cuts_a_wall_corner() -> None:
    """Also from the maze: a chord of a corner's arc clipped a wall cell between two
    points that both held the MIN pose; every chord is now checked cell by cell."""
    from padlc.plan.corners import fillet

    poly = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    wall = (9.2, 0.6)                                 # inside the corner, near the turn
    def fits(pts: np.ndarray) -> np.ndarray:
        return np.ones(len(pts), bool)                # every arc point "fits"

    def chord_ok(p: np.ndarray, q: np.ndarray) -> bool:
        t = np.linspace(0.0, 1.0, 200)[:, None]
        seg = p + t * (q - p)
        return bool(np.all(np.hypot(seg[:, 0] - wall[0], seg[:, 1] - wall[1]) > 0.5))

    free = fillet(poly, 4.0, fits, 0.0, None)
    assert len(free) > 3                              # without a check the corner is round
    kept = fillet(poly, 4.0, fits, 0.0, chord_ok)
    for p, q in zip(kept[:-1], kept[1:], strict=True):
        assert chord_ok(p, q)


def test_the_compiled_segment_check_sees_the_cells_segment_cells_names() -> None:
    """segment_ok walks the segment in numba; it must judge exactly the cells that
    segment_cells lists (passed through, and touched at a corner)."""
    from padlc.plan.correct import segment_cells, segment_ok
    from padlc.scene.grid import Grid

    rng = np.random.default_rng(7)
    for trial in range(40):
        h, w = rng.integers(3, 12, 2)
        clear = np.round(rng.random((h, w)) * 4, 1).astype(np.float32)
        cell = float(rng.choice([0.5, 1.0, 1.5]))
        g = Grid(-1.0, 2.0, cell, clear < 0.5, np.full((h, w), -1, np.int32),
                 np.zeros((h, w)), clear)
        for _ in range(25):
            # grid-aligned points now and then: exact corners and lines
            pts = rng.random((2, 2)) * (w * cell, h * cell) + (g.x0, g.z0)
            if rng.random() < 0.5:
                pts = g.x0 + (np.round((pts - (g.x0, g.z0)) / cell * 2) / 2) * cell
                pts[:, 1] += g.z0 - g.x0
            a, b = pts
            need, corner = float(rng.random() * 3), float(rng.random() * 2)
            rows, cols = segment_cells(g, a, b)
            cr, cc = segment_cells(g, a, b, corners=True)
            def inside(r: np.ndarray, c: np.ndarray, h: int = int(h), w: int = int(w)) -> bool:
                return bool((r >= 0).all() and (c >= 0).all() and (r < h).all()
                            and (c < w).all())

            want = (inside(rows, cols) and bool(np.all(clear[rows, cols] >= need))
                    and (len(cr) == 0 or (inside(cr, cc)
                                          and bool(np.all(clear[cr, cc] >= corner)))))
            assert segment_ok(g, a, b, need, corner) == want, (trial, a, b, need, corner)


# speed work that must not change a plan ------------------------------------------

def _pcal_text(plan) -> str:  # noqa: ANN001
    from padlc import pcal

    return pcal.dumps_text(plan.document)


@pytest.mark.parametrize("story", ["village.padl", "courtyard.padl", "square.padl"])
def test_searches_prefetched_on_a_thread_give_the_same_plan(story: str,
                                                            monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    """The searches known in advance run on a worker thread (search.Prefetch); the
    plan is the one planned without it, whichever thread ran which search."""
    from padlc.plan import planner, search

    monkeypatch.setattr(search, "_cpus", lambda: 2)
    threaded = _plan(EXAMPLES / story)
    monkeypatch.setattr(planner._Planner, "_prefetch", lambda self: None)
    alone = _plan(EXAMPLES / story)
    assert _pcal_text(threaded) == _pcal_text(alone)
    assert [d.message for d in threaded.warnings] == [d.message for d in alone.warnings]


def test_prefetch_answers_only_its_own_tasks_and_each_once() -> None:
    from padlc.plan.search import Prefetch, Searcher, multi_path

    free = np.ones((30, 40), bool)
    free[10, 5:35] = False
    other = free.copy()
    tasks = [(free, (0, 0), (29, 39), 3, 4, 1, None), (free, (29, 0), (0, 39), 3, 4, 0, None),
             (free, (5, 5), (25, 30), 2, 4, 0, None)]
    pre = Prefetch(list(tasks), free.shape, Searcher(free.shape))
    try:
        for t in tasks:
            want = multi_path(t[0], t[1], t[2], t[3], t[4], Searcher(free.shape), t[5], t[6])
            got = pre.take(*t)
            assert got is not None and len(got) == len(want)
            assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))
            assert pre.take(*t) is None                 # taken: asked again, not known
        assert pre.take(other, (0, 0), (29, 39), 3, 4, 1, None) is None   # an equal mask
    finally:
        pre.close()


def test_compiled_polyline_cells_and_clearance_match_the_numpy_walk() -> None:
    """segment_cells / polyline_cells / line_clearance run in numba; the cells are
    those of the numpy walk (_crossings + _passed), to the last bit."""
    from padlc.plan import correct
    from padlc.scene.grid import Grid

    rng = np.random.default_rng(7)
    for _ in range(400):
        cell = float(rng.choice([1.0, 1.5, 0.25, 0.7]))
        h, w = 30, 40
        g = Grid(float(rng.uniform(-10, 10)), float(rng.uniform(-10, 10)), cell,
                 np.zeros((h, w), bool), np.zeros((h, w), np.int32), np.zeros((h, w)),
                 rng.random((h, w)).astype(np.float32))
        k = int(rng.integers(2, 6))
        if rng.random() < 0.5:              # cell centres and corners: exact crossings
            poly = g.cells_to_world(rng.integers(-2, 32, (k, 2))) + (rng.random() < 0.3) * cell / 2
        else:
            poly = np.column_stack([rng.uniform(g.x0 - 3, g.x0 + w * cell + 3, k),
                                    rng.uniform(g.z0 - 3, g.z0 + h * cell + 3, k)])
        parts, low = [], np.inf
        for a, b in zip(poly[:-1], poly[1:], strict=True):
            rows, cols = correct._passed(*correct._crossings(g, a, b))
            got = correct.segment_cells(g, a, b)
            assert rows.tolist() == got[0].tolist() and cols.tolist() == got[1].tolist()
            parts.append(np.stack([rows, cols], axis=1))
            low = min(low, float(g.clearance[rows.clip(0, h - 1), cols.clip(0, w - 1)].min()))
        cells = np.concatenate(parts)
        keep = np.ones(len(cells), bool)
        keep[1:] = np.any(cells[1:] != cells[:-1], axis=1)
        assert correct.polyline_cells(g, poly).tolist() == cells[keep].tolist()
        assert correct.line_clearance(g, poly) == low


def test_compiled_straighten_keeps_the_points_of_the_python_loop() -> None:
    """straighten's probe and bisection run in one kernel: the same points as the
    loop over segment_ok it replaced."""
    from scipy import ndimage

    from padlc.plan import correct
    from padlc.plan.search import Searcher
    from padlc.scene.grid import Grid

    def loop(cells, grid, poses):  # noqa: ANN001, ANN202
        pts = grid.cells_to_world(cells)
        if len(pts) <= 2:
            return pts
        clear = grid.clearance[cells[:, 0], cells[:, 1]]
        cap = poses.rot / 2 + grid.cell / 2
        out, i, n = [0], 0, len(pts)
        while i < n - 1:
            lo, step = i + 1, 1
            while True:
                j = min(i + step, n - 1)
                if not correct.segment_ok(grid, pts[i], pts[j],
                                          min(cap, float(clear[i:j + 1].min()))):
                    hi = j
                    break
                lo = j
                if j == n - 1:
                    hi = n
                    break
                step *= 2
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if correct.segment_ok(grid, pts[i], pts[mid],
                                      min(cap, float(clear[i:mid + 1].min()))):
                    lo = mid
                else:
                    hi = mid
            out.append(lo)
            i = lo
        return correct._drop_collinear(pts[out])

    rng = np.random.default_rng(3)
    checked = 0
    while checked < 60:
        h, w = int(rng.integers(20, 70)), int(rng.integers(20, 70))
        cell = float(rng.choice([1.0, 1.5, 0.5]))
        blocked = rng.random((h, w)) < rng.uniform(0.02, 0.2)
        clear = (ndimage.distance_transform_edt(~blocked) * cell).astype(np.float32)
        g = Grid(0.0, 0.0, cell, blocked, np.zeros((h, w), np.int32), np.zeros((h, w)), clear)
        poses = correct.Poses(*sorted(rng.uniform(0.5, 4, 3) * cell, reverse=True))
        free = np.argwhere(~blocked)
        a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
        p = Searcher((h, w)).search(~blocked, tuple(a), tuple(b), int(rng.choice([4, 8])))
        if p is None:
            continue
        assert loop(p, g, poses).tolist() == correct.straighten(p, g, poses).tolist()
        checked += 1


def _natural_warnings(tmp_path: Path, statement: str) -> list:  # noqa: ANN001
    from shots import OPEN_SCENE

    wall = ('\n[[object]]\nname = "wall"\nshape = "box"\nsize = [320, 30, 20]\n'
            'position = [260, 15, 70]\n')      # x 100-420, z 60-80
    (tmp_path / "open.toml").write_text(OPEN_SCENE + wall, encoding="utf-8")
    story = tmp_path / "n.padl"
    story.write_text('scene "open.toml".\nfps 30.\ncharacter a: human, height 30.\n'
                     + statement + "\n", encoding="utf-8")
    plan = _plan(story)
    return [d for d in plan.warnings if "naturally" in d.message]


def test_a_window_too_short_for_a_natural_run_is_warned_with_the_frames_it_needs(
        tmp_path: Path) -> None:
    """A run round the end of a wall (out 60 units, along 70, back 60: about 6.5 heights
    and four corners) whose window is short of what a natural run takes, but within
    2.5x its pace (so no "must run at" warning): its corners are swept faster than a
    run's sideways limit, and the planner says so, with the frames that would do; given
    those frames, it says nothing."""
    import re

    turn = "(150, 0, 40), target: (150, 0, 110)."
    for window, speed in ((105, False), (75, True)):
        tight = _natural_warnings(tmp_path, f"run, a, 0-{window - 1}, {turn}")
        assert len(tight) == 1, tight
        d = tight[0]
        assert f"'a' cannot run naturally in {window} frames" in d.message
        past = re.search(r"3\.\d heights/s, past a natural run's 1\.4-3\.2", d.message)
        assert bool(past) == speed, d.message
        assert re.search(r"corners at [\d.]+x a natural run's sideways acceleration "
                         r"\(3 heights/s²\)", d.message), d.message
        assert (d.span.line, d.span.col) == (4, 9)
        frames = int(re.search(r"about (\d+) frames", d.hint).group(1))
        assert 95 < frames < 130
    # (the corners are relaxed 1.5x, as far as turn_relax_max goes; the shorter window
    # squeezes the whole run: every acceleration x (95 / 75)² or so more)
    assert "1.5x" in _natural_warnings(tmp_path, f"run, a, 0-94, {turn}")[0].message
    assert _natural_warnings(tmp_path, f"run, a, 0-{frames - 1}, {turn}") == []
    # a straight walk past its fastest pace (1.4 heights/s), but not 2.5x its pace
    fast = _natural_warnings(tmp_path, "walk, a, 0-59, (40, 0, 40), target: (130, 0, 40).")
    assert len(fast) == 1 and "heights/s, past a natural walk's 0.6-1.4" in fast[0].message
    assert "corners" not in fast[0].message
    assert _natural_warnings(tmp_path, "walk, a, 0-3, (40, 0, 40), target: (130, 0, 40).") == []


def test_the_natural_window_warning_names_its_cause_and_never_doubles_the_speed_one(
        tmp_path: Path) -> None:
    """A short straight walk whose ramps alone do not fit (9 units in 19 frames: its
    peak under the fastest pace) is warned, for its accelerations; a walk that comes in
    from a run slows from the run's speed and is not warned for it when its window is
    long enough; and on either side of 2.5x the pace exactly one of the two warnings
    is given (they once tested different lengths: both, or neither, within a cell)."""
    ramps = _natural_warnings(tmp_path, "walk, a, 0-18, (40, 0, 40), target: (49, 0, 40).")
    assert len(ramps) == 1 and "starts, stops and turns at" in ramps[0].message, ramps
    assert "past a natural" not in ramps[0].message
    after_run = _natural_warnings(tmp_path, "run, a, 0-59, (40, 0, 40), target: (200, 0, 40).\n"
                                  "walk, a, 60-259, here, target: (300, 0, 40).")
    assert [d.span.line for d in after_run] == [4], after_run     # the run's own, only
    from shots import OPEN_SCENE

    (tmp_path / "open.toml").write_text(OPEN_SCENE, encoding="utf-8")
    for tenths in range(580, 625, 5):
        story = tmp_path / "n.padl"
        story.write_text('scene "open.toml".\nfps 30.\ncharacter a: human, height 30.\n'
                         f"walk, a, 0-29, (40, 0, 40), target: ({40 + tenths / 10}, 0, 40).\n",
                         encoding="utf-8")
        said = [d.message for d in _plan(story).warnings]
        both = [m for m in said if "naturally" in m or "must walk at" in m]
        assert len(both) == 1, (tenths, said)
