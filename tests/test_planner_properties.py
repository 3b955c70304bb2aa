"""Property tests for the planner on small random grids (hypothesis)."""

from __future__ import annotations

import heapq

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from padlc.plan.correct import Poses, correct, straighten
from padlc.plan.search import Searcher, multi_path, path_cost
from padlc.plan.timing import spread_frames
from padlc.scene.grid import Grid

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def grids(draw: st.DrawFn, lo: int = 4, hi: int = 24) -> tuple[np.ndarray, tuple, tuple]:
    h = draw(st.integers(lo, hi))
    w = draw(st.integers(lo, hi))
    density = draw(st.floats(0.0, 0.45))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    free = rng.random((h, w)) >= density
    cells = np.argwhere(free)
    if len(cells) < 2:
        free[0, 0] = free[h - 1, w - 1] = True
        cells = np.argwhere(free)
    i, j = draw(st.integers(0, len(cells) - 1)), draw(st.integers(0, len(cells) - 1))
    return free, tuple(int(v) for v in cells[i]), tuple(int(v) for v in cells[j])


def dijkstra(free: np.ndarray, s: tuple, t: tuple, diagonal: bool) -> float | None:
    h, w = free.shape
    moves = [(0, 1, 1.0), (1, 0, 1.0), (0, -1, 1.0), (-1, 0, 1.0)]
    if diagonal:
        moves += [(dr, dc, 2 ** 0.5) for dr in (-1, 1) for dc in (-1, 1)]
    dist = {s: 0.0}
    pq = [(0.0, s)]
    while pq:
        d, (r, c) = heapq.heappop(pq)
        if (r, c) == t:
            return d
        if d > dist[(r, c)]:
            continue
        for dr, dc, cost in moves:
            rr, cc = r + dr, c + dc
            if not (0 <= rr < h and 0 <= cc < w) or not (free[rr, cc] or (rr, cc) == t):
                continue
            if dr and dc and not (free[r, cc] and free[rr, c]):
                continue
            nd = d + cost
            if nd < dist.get((rr, cc), float("inf")) - 1e-12:
                dist[(rr, cc)] = nd
                heapq.heappush(pq, (nd, (rr, cc)))
    return None


def _valid(path: np.ndarray, free: np.ndarray, s: tuple, t: tuple, diagonal: bool) -> None:
    assert tuple(path[0]) == s
    assert tuple(path[-1]) == t
    steps = np.abs(np.diff(path, axis=0))
    if diagonal:
        assert np.all(steps.max(axis=1) == 1)
    else:
        assert np.all(steps.sum(axis=1) == 1)
    inner = path[1:-1]
    assert np.all(free[inner[:, 0], inner[:, 1]])


@SETTINGS
@given(grids(), st.sampled_from([4, 8]))
def test_search_is_optimal_and_valid(case: tuple, connectivity: int) -> None:
    free, s, t = case
    path = Searcher(free.shape).search(free, s, t, connectivity)
    best = dijkstra(free, s, t, connectivity == 8)
    if best is None:
        assert path is None
        return
    assert path is not None
    _valid(path, free, s, t, connectivity == 8)
    assert path_cost(path) == pytest.approx(best)


@SETTINGS
@given(grids(), st.integers(1, 5), st.integers(0, 3))
def test_candidates_are_disjoint(case: tuple, n: int, spread: int) -> None:
    free, s, t = case
    paths = multi_path(free, s, t, n, 4, Searcher(free.shape), spread)
    assert len(paths) <= n
    seen: set = set()
    for p in paths:
        _valid(p, free, s, t, False)
        inner = {tuple(c) for c in p[1:-1]}
        assert not inner & seen
        seen |= inner
    if paths:   # the first candidate is a shortest path
        assert path_cost(paths[0]) == pytest.approx(dijkstra(free, s, t, False))
    else:
        assert dijkstra(free, s, t, False) is None


@SETTINGS
@given(grids(), st.integers(2, 5))
def test_every_candidate_is_shortest_on_its_own_grid(case: tuple, n: int) -> None:
    """Each search of Algorithm 2 is exact on the grid with the earlier candidates
    blocked.  Later searches find some of the goal's approaches taken, which is
    what the free-neighbour heuristic (``_astar4_multi``) is for."""
    free, s, t = case
    work = free.copy()
    for p in multi_path(free, s, t, n, 4, Searcher(free.shape), 0):
        _valid(p, work, s, t, False)
        assert path_cost(p) == pytest.approx(dijkstra(work, s, t, False))
        work[p[1:-1, 0], p[1:-1, 1]] = False


def test_goal_with_one_open_side() -> None:
    """Only the far side of the goal is open: the path must go round (and the
    single-target kernel aims at that side, not at the goal)."""
    free = np.ones((12, 12), bool)
    free[6, 3:9] = False
    free[7, 5] = free[8, 4] = free[8, 6] = False    # goal (8, 5): only (9, 5) open
    path = Searcher(free.shape).search(free, (2, 5), (8, 5))
    assert path is not None
    assert tuple(path[-2]) == (9, 5)
    assert path_cost(path) == dijkstra(free, (2, 5), (8, 5), False)
    free[9, 5] = False                              # no open side: no path, at once
    assert Searcher(free.shape).search(free, (2, 5), (8, 5)) is None


def test_fewer_candidates_in_a_corridor() -> None:
    free = np.zeros((9, 30), bool)
    free[4, :] = True           # one corridor, one cell wide
    paths = multi_path(free, (4, 0), (4, 29), 3)
    assert len(paths) == 1      # a normal outcome, not an error


def test_search_is_deterministic_and_reuses_buffers() -> None:
    rng = np.random.default_rng(3)
    free = rng.random((60, 60)) > 0.3
    free[0, 0] = free[59, 59] = True
    s = Searcher(free.shape)
    a = multi_path(free, (0, 0), (59, 59), 3, 4, s)
    b = multi_path(free, (0, 0), (59, 59), 3, 4, s)
    assert len(a) == len(b)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def _grid_from(free: np.ndarray) -> Grid:
    from scipy import ndimage
    blocked = ~free
    dist = ndimage.distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1]
    return Grid(0.0, 0.0, 1.0, blocked, np.where(blocked, 0, -1).astype(np.int16),
                np.zeros(free.shape), dist.astype(np.float32))


@st.composite
def rooms(draw: st.DrawFn) -> tuple[np.ndarray, tuple, tuple]:
    """Open rooms with a few rectangular obstacles (corrections need space)."""
    h, w = draw(st.integers(24, 48)), draw(st.integers(24, 48))
    free = np.ones((h, w), bool)
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    for _ in range(draw(st.integers(0, 4))):
        r, c = rng.integers(0, h - 2), rng.integers(0, w - 2)
        free[r:r + rng.integers(2, 10), c:c + rng.integers(2, 10)] = False
    return free, (h // 2, 3), (h // 2, w - 4)


POSES = Poses(6.0, 4.0, 2.0)


@SETTINGS
@given(rooms())
def test_corrected_paths_keep_clearance(case: tuple) -> None:
    free, s, t = case
    grid = _grid_from(free)
    fit_min = grid.fits(POSES.min)
    if not (fit_min[s] and fit_min[t]):
        return
    for raw in multi_path(fit_min, s, t, 3):
        cor = correct(raw, grid, POSES, 32)
        cells = cor.cells
        assert tuple(cells[0]) == s
        assert np.all(np.abs(np.diff(cells, axis=0)).sum(axis=1) == 1)      # 4-connected
        assert np.all(fit_min[cells[:, 0], cells[:, 1]])                     # MIN pose holds
        assert len({tuple(c) for c in cells}) == len(cells)                  # no loops
        assert cor.reached == (tuple(cells[-1]) == t)
        if not cor.reached:
            assert cor.terminal is not None
        poly = straighten(cells, grid, POSES)
        assert np.allclose(poly[0], grid.to_world(*s))
        assert np.allclose(poly[-1], grid.to_world(*cells[-1]))
        # every straight run keeps the clearance its cells had (capped at rotation)
        need = min(POSES.rot / 2 + 0.5, float(grid.clearance[cells[:, 0], cells[:, 1]].min()))
        for a, b in zip(poly[:-1], poly[1:], strict=True):
            for u in np.linspace(0, 1, 50):
                x, z = a + u * (b - a)
                assert grid.clearance[int(np.floor(z)), int(np.floor(x))] >= need - 1e-6


@SETTINGS
@given(st.lists(st.floats(0.0, 50.0), min_size=1, max_size=8), st.integers(0, 500),
       st.integers(0, 400))
def test_frames_follow_arc_length(lengths: list, start: int, extra: int) -> None:
    pts = np.zeros((len(lengths) + 1, 2))
    pts[1:, 0] = np.cumsum(lengths)
    end = start + len(lengths) - 1 + extra
    frames = spread_frames(pts, start, end)
    assert frames[0][0] == start
    assert frames[-1][1] == end
    assert all(f0 <= f1 for f0, f1 in frames)
    assert all(b[0] == a[1] + 1 for a, b in zip(frames[:-1], frames[1:], strict=True))
    total = end - start + 1
    length = sum(lengths)
    if length > 0:
        for (f0, f1), seg in zip(frames, lengths, strict=True):
            assert abs((f1 - f0 + 1) - seg / length * total) <= len(lengths) + 1


def test_paper_experiment_chooses_the_path_that_turns_most() -> None:
    """Hao & Lin §5: N = 3 candidates, the chosen one is the one with most turns."""
    from pathlib import Path

    from padlc.padl import read_story
    from padlc.plan import plan_story

    story = read_story(Path(__file__).parent / "golden" / "plan" / "paper.padl")
    plan = plan_story(story)
    (sp,) = plan.statements
    assert len(sp.candidates) == 3
    reached = [c for c in sp.candidates if c.reached]
    shortest = min(c.length for c in reached)
    eligible = [c for c in reached if c.length <= 1.5 * shortest + 1e-9]
    assert sp.chosen is not None
    assert sp.chosen.turns == max(c.turns for c in eligible)
    # the chosen polyline keeps the rotation-pose clearance all along
    assert sp.chosen.min_clearance >= 14 / 2 + 0.5 - 1e-6
