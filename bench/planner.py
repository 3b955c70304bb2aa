"""Benchmark: padlc's grid A* against the grid path finders on PyPI.

In one run this generates deterministic grids (seeded ``numpy`` Generators)
and times, on each, every contestant doing

* ``1 search`` -- one shortest-path search from a start cell near one corner
  to a goal cell near the opposite corner, 4-connected, unit cost;
* ``N=3``      -- the paper's block-and-replan loop: search, make the found
  path's cells (start and goal excepted) impassable, search again; three
  times, or until no path is left.

Contestants (each with the API its documentation recommends for this job):

* ``padlc``      -- ``Searcher(shape).search(...)`` and
  ``multi_path(..., n=3, spread=0, searcher=...)``;
* ``pyastar2d``  -- ``pyastar2d.astar_path(weights, start, goal,
  allow_diagonal=False)`` on float32 weights, 1.0 free and ``inf`` blocked;
* ``tcod``       -- ``tcod.path.SimpleGraph(cost=uint8, cardinal=1,
  diagonal=0)`` with ``set_heuristic(cardinal=1, diagonal=2)`` (Manhattan:
  with ``diagonal=0`` libtcod's heuristic degrades to Chebyshev and expands
  about four times as many cells), a fresh ``Pathfinder`` per search;
* ``networkx``   -- ``nx.grid_2d_graph`` minus the blocked cells,
  ``nx.astar_path`` with a Manhattan heuristic; blocking in the loop hides
  edges through a weight function that returns ``None``.  Skipped on a
  workload where its graph build or one round (1 search and the N=3 loop) is
  predicted to exceed ``--nx-limit`` seconds (default 20);
* ``tcod-legacy`` (only with ``--contestants``) -- the older
  ``tcod.path.AStar(cost, diagonal=0)``.

Every path is checked (ends, 4-adjacent steps, free cells only, no repeated
cell), and every contestant's first-search cost (moves) must equal padlc's:
all of them are optimal.  In the N=3 loop the number of paths and their
costs are reported; they may differ after the first path because ties are
broken differently.

Each (workload, contestant) runs in a fresh subprocess, so that its peak
memory can be read from the kernel: the peak resident set size (``VmHWM``,
reset through ``/proc/self/clear_refs`` right after the imports and loading
the grid) minus the resident size at that moment; where that is not
available, the growth of ``getrusage(RUSAGE_SELF).ru_maxrss``.  It covers
what C extensions allocate, which ``tracemalloc`` does not see.

numba compiles padlc's search on its first call and caches the machine code
on disk; the script measures, in two more subprocesses sharing an empty
temporary ``NUMBA_CACHE_DIR``, the first call with an empty cache (compile)
and with a filled one (cache load).  The workers use that cache too, so the
source tree is not written to.

Times are wall-clock (``time.perf_counter``), medians of ``R`` rounds after a
warm-up (at least 5 rounds on grids below 1024 x 1024, 3 on larger ones,
``--repeats`` sets all, and more, up to 25, until ``--min-time`` seconds
have passed); a worker stops adding rounds once it has used ``--budget``
seconds.  The goal we track: padlc's N=3 loop takes at most 0.5x
pyastar2d's time on every workload and at most 0.3x on 1024 x 1024 and
larger ones.

Run from the repository root in the project's virtualenv::

    python bench/planner.py [--quick | --tiny] [--repeats R] [--seed S] [--json FILE]
"""

from __future__ import annotations

import argparse
import gc
import importlib
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

N_PATHS = 3
MAX_ROUNDS = 25         # cap on timed rounds per worker (see --min-time)
GOAL_ALL = 0.5          # padlc N=3 / pyastar2d N=3, every workload
GOAL_LARGE = 0.3        # ... on grids of LARGE x LARGE cells and more
LARGE = 1024
COVERAGE = 0.25         # share of cells under rectangles
PATCH = 8               # side of the cleared patch around start and goal
SEED = 0
DEFAULT_CONTESTANTS = ("padlc", "pyastar2d", "tcod", "networkx")
ALL_CONTESTANTS = DEFAULT_CONTESTANTS + ("tcod-legacy",)
MODULES = {"padlc": ("padlc.plan.search",), "pyastar2d": ("pyastar2d",),
           "tcod": ("tcod.path",), "tcod-legacy": ("tcod.path",), "networkx": ("networkx",)}
RESULT_TAG = "RESULT "

Cell = tuple[int, int]
PathArray = np.ndarray


# workloads --------------------------------------------------------------------

@dataclass
class Workload:
    name: str
    kind: str           # "rect" or "maze"
    size: int
    repeats: int


def _rng(seed: int, kind: str, size: int, attempt: int) -> np.random.Generator:
    return np.random.default_rng([seed, {"rect": 1, "maze": 2}[kind], size, attempt])


def rect_grid(n: int, rng: np.random.Generator) -> np.ndarray:
    """``True`` = free.  Random axis-aligned rectangles, sides 2 .. max(3, n // 20),
    until at least ``COVERAGE`` of the cells are covered."""
    free = np.ones((n, n), np.bool_)
    hi = max(3, n // 20)
    target = int(COVERAGE * n * n)
    covered = 0
    while covered < target:
        k = 256
        hs = rng.integers(2, hi + 1, k)
        ws = rng.integers(2, hi + 1, k)
        rs = rng.integers(0, n - hs + 1)
        cs = rng.integers(0, n - ws + 1)
        for h, w, r, c in zip(hs.tolist(), ws.tolist(), rs.tolist(), cs.tolist(), strict=True):
            win = free[r:r + h, c:c + w]
            covered += int(win.sum())
            win[...] = False
            if covered >= target:
                break
    return free


def maze_grid(n: int, rng: np.random.Generator) -> np.ndarray:
    """A perfect maze (randomised depth-first search) of 2-cell corridors and
    1-cell walls: maze cell (i, j) is grid cells [1 + 3i, 3 + 3i) x [1 + 3j, 3 + 3j)."""
    m = (n - 1) // 3
    free = np.zeros((n, n), np.bool_)
    for i in range(m):
        free[1 + 3 * i:3 + 3 * i, 1:3 * m] = True      # rows of cells (walls cut below)
    for j in range(m + 1):
        free[:, 3 * j] = False
    visited = bytearray(m * m)
    rand = rng.random(m * m + 1).tolist()
    k = 0
    visited[0] = 1
    stack = [0]
    while stack:
        cell = stack[-1]
        i, j = divmod(cell, m)
        nbrs = []
        if i > 0 and not visited[cell - m]:
            nbrs.append(cell - m)
        if i + 1 < m and not visited[cell + m]:
            nbrs.append(cell + m)
        if j > 0 and not visited[cell - 1]:
            nbrs.append(cell - 1)
        if j + 1 < m and not visited[cell + 1]:
            nbrs.append(cell + 1)
        if not nbrs:
            stack.pop()
            continue
        nxt = nbrs[int(rand[k] * len(nbrs))]
        k += 1
        ni, nj = divmod(nxt, m)
        if ni == i:                                     # knock down the wall column
            wc = 3 * max(j, nj)
            free[1 + 3 * i:3 + 3 * i, wc] = True
        else:                                           # knock down the wall row
            wr = 3 * max(i, ni)
            free[wr, 1 + 3 * j:3 + 3 * j] = True
        visited[nxt] = 1
        stack.append(nxt)
    return free


def endpoints(n: int) -> tuple[Cell, Cell]:
    """Start near the top-left corner, goal near the bottom-right one, not in the
    corner cells themselves, so that up to four disjoint paths can leave them."""
    return (4, 4), (n - 5, n - 5)


def clear_patch(free: np.ndarray, cell: Cell) -> None:
    r, c = cell
    free[max(r - PATCH // 2, 0):r + PATCH // 2, max(c - PATCH // 2, 0):c + PATCH // 2] = True


def connected(free: np.ndarray, a: Cell, b: Cell) -> bool:
    from scipy import ndimage

    labels, _ = ndimage.label(free)     # default structure: 4-connectivity
    return bool(labels[a] and labels[a] == labels[b])


def make_workload(w: Workload, seed: int) -> tuple[np.ndarray, Cell, Cell, int]:
    """The grid, start, goal and the attempt that gave a connected grid (0 almost always)."""
    start, goal = endpoints(w.size)
    for attempt in range(50):
        rng = _rng(seed, w.kind, w.size, attempt)
        free = rect_grid(w.size, rng) if w.kind == "rect" else maze_grid(w.size, rng)
        clear_patch(free, start)
        clear_patch(free, goal)
        if connected(free, start, goal):
            return free, start, goal, attempt
    raise RuntimeError(f"no connected grid for {w.name} with seed {seed}")


# path checks ------------------------------------------------------------------

def path_problems(path: Any, free: np.ndarray, start: Cell, goal: Cell) -> list[str]:
    """What is wrong with ``path`` as a 4-connected path over ``free``; [] if nothing."""
    if path is None:
        return ["no path"]
    p = np.asarray(path)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) == 0:
        return [f"bad shape {p.shape}"]
    out = []
    if tuple(p[0].tolist()) != start:
        out.append(f"starts at {tuple(p[0].tolist())}, not {start}")
    if tuple(p[-1].tolist()) != goal:
        out.append(f"ends at {tuple(p[-1].tolist())}, not {goal}")
    h, w = free.shape
    if (p < 0).any() or (p[:, 0] >= h).any() or (p[:, 1] >= w).any():
        return out + ["leaves the grid"]
    steps = np.abs(np.diff(p, axis=0)).sum(axis=1)
    if len(steps) and not (steps == 1).all():
        out.append(f"{int((steps != 1).sum())} steps are not 4-adjacent moves")
    inner = p[1:-1]
    if len(inner) and not free[inner[:, 0], inner[:, 1]].all():
        out.append(f"{int((~free[inner[:, 0], inner[:, 1]]).sum())} cells are blocked")
    if len(np.unique(p[:, 0] * w + p[:, 1])) != len(p):
        out.append("visits a cell twice")
    return out


def loop_problems(paths: list[PathArray], free: np.ndarray, start: Cell, goal: Cell) -> list[str]:
    """Check each path of a block-and-replan loop on the grid it was searched on."""
    work = free.copy()
    out = []
    for k, p in enumerate(paths):
        out += [f"path {k + 1}: {msg}" for msg in path_problems(p, work, start, goal)]
        p = np.asarray(p)
        work[p[1:-1, 0], p[1:-1, 1]] = False
    return out


# contestants ------------------------------------------------------------------
# Each setup function receives the grid and returns (single, loop):
# single(start, goal) -> (n, 2) path or None; loop(start, goal) -> list of paths.

Fns = tuple[Callable[[Cell, Cell], Any], Callable[[Cell, Cell], list[Any]]]


def setup_padlc(free: np.ndarray) -> Fns:
    from padlc.plan.search import Searcher, multi_path

    searcher = Searcher(free.shape)

    def single(s: Cell, g: Cell) -> Any:
        return searcher.search(free, s, g, connectivity=4)

    def loop(s: Cell, g: Cell) -> list[Any]:
        return multi_path(free, s, g, n=N_PATHS, connectivity=4, searcher=searcher, spread=0)

    return single, loop


def setup_pyastar2d(free: np.ndarray) -> Fns:
    import pyastar2d

    # pyastar2d: the cost of entering a cell; every weight must be >= 1; inf blocks.
    weights = np.where(free, np.float32(1.0), np.float32(np.inf)).astype(np.float32)

    def single(s: Cell, g: Cell) -> Any:
        return pyastar2d.astar_path(weights, s, g, allow_diagonal=False)

    def loop(s: Cell, g: Cell) -> list[Any]:
        work = weights.copy()
        out = []
        for _ in range(N_PATHS):
            p = pyastar2d.astar_path(work, s, g, allow_diagonal=False)
            if p is None:
                break
            out.append(p)
            if len(p) <= 2:
                break
            work[p[1:-1, 0], p[1:-1, 1]] = np.inf
        return out

    return single, loop


def _tcod_graph(cost: np.ndarray) -> Any:
    import tcod.path

    graph = tcod.path.SimpleGraph(cost=cost, cardinal=1, diagonal=0)
    graph.set_heuristic(cardinal=1, diagonal=2)     # Manhattan (diagonal=0 gives Chebyshev)
    return graph


def _tcod_search(graph: Any, s: Cell, g: Cell) -> Any:
    import tcod.path

    pf = tcod.path.Pathfinder(graph)
    pf.add_root(s)
    p = pf.path_to(g)
    return None if len(p) < 2 and s != g else p     # unreachable: just [goal]


def setup_tcod(free: np.ndarray) -> Fns:
    cost = free.astype(np.uint8)        # 1 = free, 0 = blocked
    graph = _tcod_graph(cost)

    def single(s: Cell, g: Cell) -> Any:
        return _tcod_search(graph, s, g)

    def loop(s: Cell, g: Cell) -> list[Any]:
        work = cost.copy()
        graph = _tcod_graph(work)       # the graph keeps a reference to ``work``
        out = []
        for _ in range(N_PATHS):
            p = _tcod_search(graph, s, g)
            if p is None:
                break
            out.append(p)
            if len(p) <= 2:
                break
            work[p[1:-1, 0], p[1:-1, 1]] = 0
        return out

    return single, loop


def setup_tcod_legacy(free: np.ndarray) -> Fns:
    import tcod.path

    cost = free.astype(np.uint8)
    astar = tcod.path.AStar(cost, diagonal=0)

    def run(a: Any, s: Cell, g: Cell) -> Any:
        steps = a.get_path(s[0], s[1], g[0], g[1])     # excludes the start
        return np.array([s, *steps], np.int64) if steps else None

    def single(s: Cell, g: Cell) -> Any:
        return run(astar, s, g)

    def loop(s: Cell, g: Cell) -> list[Any]:
        work = cost.copy()
        a = tcod.path.AStar(work, diagonal=0)       # a view of ``work``
        out = []
        for _ in range(N_PATHS):
            p = run(a, s, g)
            if p is None:
                break
            out.append(p)
            if len(p) <= 2:
                break
            work[p[1:-1, 0], p[1:-1, 1]] = 0
        return out

    return single, loop


def setup_networkx(free: np.ndarray) -> Fns:
    import networkx as nx

    h, w = free.shape
    graph = nx.grid_2d_graph(h, w)                  # nodes (row, col)
    graph.remove_nodes_from(map(tuple, np.argwhere(~free).tolist()))

    def manhattan(a: Cell, b: Cell) -> int:
        return abs(a[0] - b[0]) + abs(a[1] - b[1])

    def single(s: Cell, g: Cell) -> Any:
        try:
            return np.array(nx.astar_path(graph, s, g, heuristic=manhattan), np.int64)
        except nx.NetworkXNoPath:
            return None

    def loop(s: Cell, g: Cell) -> list[Any]:
        blocked: set[Cell] = set()

        def weight(_u: Cell, v: Cell, _d: dict[str, Any]) -> int | None:
            return None if v in blocked else 1      # None hides the edge

        out = []
        for _ in range(N_PATHS):
            try:
                p = nx.astar_path(graph, s, g, heuristic=manhattan, weight=weight)
            except nx.NetworkXNoPath:
                break
            out.append(np.array(p, np.int64))
            if len(p) <= 2:
                break
            blocked.update(p[1:-1])
        return out

    return single, loop


SETUPS: dict[str, Callable[[np.ndarray], Fns]] = {
    "padlc": setup_padlc, "pyastar2d": setup_pyastar2d, "tcod": setup_tcod,
    "tcod-legacy": setup_tcod_legacy, "networkx": setup_networkx,
}


# measuring (inside a worker subprocess) ----------------------------------------

def _status_kib(field: str) -> int | None:
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


def _reset_peak() -> bool:
    """Reset the kernel's peak-RSS mark (Linux >= 4.0); False where not possible."""
    try:
        with open("/proc/self/clear_refs", "w", encoding="ascii") as f:
            f.write("5")
        return True
    except OSError:
        return False


class PeakRss:
    """Peak resident-memory growth (KiB) from ``start()`` to ``peak_kib()``."""

    def start(self) -> None:
        gc.collect()
        self.hwm = _reset_peak() and _status_kib("VmHWM") is not None
        if self.hwm:
            self.base = _status_kib("VmRSS") or 0
            self.method = "VmHWM after clear_refs, minus VmRSS"
        else:
            self.base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            self.method = "ru_maxrss growth"
        self.base_kib = _status_kib("VmRSS") or self.base

    def peak_kib(self) -> int:
        if self.hwm:
            return (_status_kib("VmHWM") or 0) - self.base
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - self.base


def _timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    gc.collect()
    t0 = time.perf_counter()
    out = fn()
    return (time.perf_counter() - t0) * 1000.0, out


def _as_array(p: Any) -> np.ndarray:
    return np.asarray(p, dtype=np.int64)


def worker(contestant: str, grid_file: str, start: Cell, goal: Cell, repeats: int,
           budget_s: float, min_time_s: float = 0.0) -> dict[str, Any]:
    t0 = time.perf_counter()
    for mod in MODULES[contestant]:
        importlib.import_module(mod)
    import_ms = (time.perf_counter() - t0) * 1000.0
    free = np.load(grid_file)
    # Prime: one tiny search and loop, so that one-time costs (numba's compile or
    # cache load and its memory, lazy initialisation in C extensions) stay out of
    # the measurements below.  The numba probes measure them on their own.
    t0 = time.perf_counter()
    tiny_single, tiny_loop = SETUPS[contestant](np.ones((16, 16), np.bool_))
    tiny_single((1, 1), (14, 14))
    tiny_loop((1, 1), (14, 14))
    prime_ms = (time.perf_counter() - t0) * 1000.0
    del tiny_single, tiny_loop

    mem = PeakRss()
    mem.start()
    setup_ms, (single, loop) = _timed(lambda: SETUPS[contestant](free))
    first_ms, first = _timed(lambda: single(start, goal))
    t_begin = time.perf_counter()
    if first_ms < 1000.0:                               # warm-up, when it is cheap
        single(start, goal)
        loop(start, goal)
    single_ms: list[float] = []
    loop_ms: list[float] = []
    path = paths = None
    # At least `repeats` rounds; more, up to MAX_ROUNDS, until `min_time_s` has
    # passed, so that the medians of fast contestants rest on enough runs to
    # outvote a noisy neighbour on a shared machine; never beyond the budget.
    while True:
        ms, path = _timed(lambda: single(start, goal))
        single_ms.append(ms)
        ms, paths = _timed(lambda: loop(start, goal))
        loop_ms.append(ms)
        spent = time.perf_counter() - t_begin
        if spent > budget_s or len(loop_ms) >= MAX_ROUNDS:
            break
        if len(loop_ms) >= repeats and spent >= min_time_s:
            break
    peak = mem.peak_kib()

    path = None if path is None else _as_array(path)
    paths = [_as_array(p) for p in paths or []]
    first_arr = None if first is None else _as_array(first)
    problems = [f"1 search: {m}" for m in path_problems(path, free, start, goal)]
    if first_arr is None or path is None or not np.array_equal(first_arr, path):
        problems.append("1 search: first and last runs returned different paths")
    problems += [f"N=3 {m}" for m in loop_problems(paths, free, start, goal)]
    cost = None if path is None else len(path) - 1
    costs = [len(p) - 1 for p in paths]
    if costs and cost is not None and costs[0] != cost:
        problems.append(f"N=3 path 1 costs {costs[0]}, the single search {cost}")
    return {
        "contestant": contestant, "import_ms": import_ms, "prime_ms": prime_ms,
        "setup_ms": setup_ms,
        "first_ms": first_ms, "single_ms": single_ms, "loop_ms": loop_ms,
        "single_median_ms": statistics.median(single_ms),
        "loop_median_ms": statistics.median(loop_ms),
        "runs": len(single_ms), "cost": cost, "paths": len(paths), "costs": costs,
        "peak_mib": peak / 1024.0, "rss_base_mib": mem.base_kib / 1024.0,
        "memory_method": mem.method, "problems": problems,
    }


def numba_probe() -> dict[str, Any]:
    """First and second call of padlc's search on a small grid, in a fresh process."""
    t0 = time.perf_counter()
    from padlc.plan.search import Searcher
    import_ms = (time.perf_counter() - t0) * 1000.0
    free = np.ones((64, 64), np.bool_)
    searcher = Searcher(free.shape)
    first_ms, _ = _timed(lambda: searcher.search(free, (1, 1), (62, 62), connectivity=4))
    second_ms, _ = _timed(lambda: searcher.search(free, (1, 1), (62, 62), connectivity=4))
    return {"import_ms": import_ms, "first_ms": first_ms, "second_ms": second_ms}


# orchestration ----------------------------------------------------------------

def _subprocess(args: list[str], env: dict[str, str], timeout: float) -> dict[str, Any]:
    cmd = [sys.executable, os.path.abspath(__file__), *args]
    try:
        res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout,
                             check=False)
    except subprocess.TimeoutExpired:
        return {"error": f"timeout after {timeout:.0f} s"}
    for line in reversed(res.stdout.splitlines()):
        if line.startswith(RESULT_TAG):
            return json.loads(line[len(RESULT_TAG):])  # type: ignore[no-any-return]
    tail = (res.stderr.strip().splitlines() or ["no output"])[-1]
    return {"error": f"exit {res.returncode}: {tail}"}


def _available(contestant: str) -> bool:
    import importlib.util

    return all(importlib.util.find_spec(m.split(".")[0]) is not None
               for m in MODULES[contestant])


def _nx_prediction_s(results: dict[str, dict[str, Any]], done: list[dict[str, Any]],
                     w: Workload) -> tuple[float, float] | None:
    """Predicted seconds for networkx's graph build and for one round (1 search plus
    the N=3 loop) on ``w``, scaled from the last workload where it ran: the build
    by the number of cells to the power 1.25 (measured: it grows faster than the
    graph, the cyclic garbage collector walks ever more objects), the round by
    another contestant's ratio of N=3 times between the two workloads."""
    ref = next((d for d in reversed(done) if _ok(d["results"].get("networkx"))), None)
    if ref is None:
        return None
    nx_ref = ref["results"]["networkx"]
    cells = (w.size / ref["size"]) ** 2
    build = nx_ref["setup_ms"] * cells ** 1.25
    for other in ("pyastar2d", "tcod", "padlc"):
        a, b = ref["results"].get(other, {}), results.get(other, {})
        if _ok(a) and _ok(b):
            scale = b["loop_median_ms"] / a["loop_median_ms"]
            break
    else:
        scale = cells
    one_round = (nx_ref["single_median_ms"] + nx_ref["loop_median_ms"]) * scale
    return build / 1000.0, one_round / 1000.0


def workloads(quick: bool, repeats: int | None, tiny: bool = False) -> list[Workload]:
    if tiny:                # a smoke run of every code path, not a measurement
        return [Workload(f"{k}-{n}", k, n, repeats or 1) for k, n in (("rect", 64), ("maze", 64))]
    spec = ([("rect", 256), ("rect", 512), ("maze", 512)] if quick else
            [("rect", 256), ("rect", 1024), ("maze", 1024), ("rect", 2048)])
    return [Workload(f"{k}-{n}", k, n, repeats or (3 if quick or n >= LARGE else 5))
            for k, n in spec]


def run(args: argparse.Namespace) -> dict[str, Any]:
    contestants = [c for c in args.contestants if c in SETUPS]
    t_all = time.perf_counter()
    res: dict[str, Any] = {"seed": args.seed, "n_paths": N_PATHS, "workloads": [],
                           "contestants": contestants,
                           "available": {c: _available(c) for c in contestants}}
    with tempfile.TemporaryDirectory(prefix="padlc-bench-") as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tmp, "numba-cache"),
                   PYTHONHASHSEED="0")
        if "padlc" in contestants:
            print("numba: compiling into an empty cache, then loading it ...", flush=True)
            res["numba"] = {"compile": _subprocess(["--probe"], env, 600),
                            "cache_load": _subprocess(["--probe"], env, 600)}
        done: list[dict[str, Any]] = []
        for w in workloads(args.quick, args.repeats, args.tiny):
            free, start, goal, attempt = make_workload(w, args.seed)
            grid_file = os.path.join(tmp, f"{w.name}.npy")
            np.save(grid_file, free)
            entry: dict[str, Any] = {
                "name": w.name, "kind": w.kind, "size": w.size, "repeats": w.repeats,
                "attempt": attempt, "start": start, "goal": goal,
                "blocked_share": float(1.0 - free.mean()), "results": {}}
            print(f"{w.name}: {w.size}x{w.size}, {100 * entry['blocked_share']:.1f}% blocked, "
                  f"start {start}, goal {goal}", flush=True)
            for c in contestants:
                if not res["available"][c]:
                    entry["results"][c] = {"skipped": "not installed"}
                    continue
                if c == "networkx":
                    pred = _nx_prediction_s(entry["results"], done, w)
                    entry["nx_predicted_s"] = pred and {"build": pred[0], "round": pred[1]}
                    if pred is not None and max(pred) > args.nx_limit:
                        why = (f"predicted build {pred[0]:.0f} s, round {pred[1]:.0f} s "
                               f"> {args.nx_limit:.0f} s")
                        entry["results"][c] = {"skipped": why}
                        print(f"  {c:<12} skipped ({why})", flush=True)
                        continue
                t0 = time.perf_counter()
                r = _subprocess(["--worker", c, grid_file, *map(str, start + goal),
                                 str(w.repeats), str(args.budget), str(args.min_time)],
                                env, args.timeout)
                entry["results"][c] = r
                status = r.get("error") or f"{time.perf_counter() - t0:.1f} s"
                print(f"  {c:<12} {status}", flush=True)
            done.append(entry)
            res["workloads"].append(entry)
    res["total_s"] = time.perf_counter() - t_all
    res["environment"] = {
        "python": sys.version.split()[0], "numpy": np.__version__,
        "platform": platform.platform(), "machine": platform.machine(),
        "cpus": os.cpu_count(), **_versions(contestants)}
    _judge(res)
    return res


def _versions(contestants: list[str]) -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for dist in ["padlc", "numba", *(c for c in ("pyastar2d", "tcod", "networkx")
                                     if c in contestants or c + "-legacy" in contestants)]:
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _ok(r: dict[str, Any] | None) -> bool:
    return bool(r) and "loop_median_ms" in r  # type: ignore[operator]


def _judge(res: dict[str, Any]) -> None:
    """Cross-check costs against padlc, compute ratios and the goal verdicts."""
    verdicts = []
    for e in res["workloads"]:
        rs = e["results"]
        pad = rs.get("padlc")
        e["notes"] = []
        for c, r in rs.items():
            e["notes"] += [f"{c}: {p}" for p in r.get("problems", [])]
            if _ok(pad) and _ok(r) and c != "padlc" and r["cost"] != pad["cost"]:
                e["notes"].append(f"{c}: first-search cost {r['cost']} != padlc's {pad['cost']}")
        e["ratios"] = {}
        if _ok(pad):
            for c, r in rs.items():
                if c != "padlc" and _ok(r):
                    e["ratios"][c] = {"single": pad["single_median_ms"] / r["single_median_ms"],
                                      "loop": pad["loop_median_ms"] / r["loop_median_ms"]}
        limit = GOAL_LARGE if e["size"] >= LARGE else GOAL_ALL
        ratio = e["ratios"].get("pyastar2d", {}).get("loop")
        e["goal"] = {"limit": limit, "ratio": ratio,
                     "met": None if ratio is None else ratio <= limit}
        verdicts.append(e["goal"]["met"])
    res["goal_met"] = None if None in verdicts else all(verdicts)


# report -----------------------------------------------------------------------

def _ms(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.2f}" if x < 10 else f"{x:.1f}" if x < 1000 else f"{x:.0f}"


def _ratio(x: float) -> str:
    return f"{x:.2f}" if x >= 0.1 else f"{x:.3f}" if x >= 0.01 else f"{x:.4f}"


def report(res: dict[str, Any]) -> str:
    env = res["environment"]
    lines = [f"padlc {env['padlc']}, numba {env['numba']}, "
             + ", ".join(f"{k} {env[k]}" for k in ("pyastar2d", "tcod", "networkx") if k in env)
             + f"; python {env['python']}, numpy {env['numpy']}, {env['cpus']} CPUs",
             f"4-connected, unit cost; seed {res['seed']}; N={res['n_paths']} block-and-replan "
             "loop; medians of the runs after a warm-up; peak MiB = peak RSS growth in a "
             "fresh process (imports and grid excluded)"]
    nb = res.get("numba")
    if nb:
        c, ld = nb["compile"], nb["cache_load"]
        if "error" in c or "error" in ld:
            lines.append(f"numba probe failed: {c.get('error') or ld.get('error')}")
        else:
            lines.append(
                f"numba first call (64x64 grid): compile {c['first_ms']:.0f} ms, cache load "
                f"{ld['first_ms']:.0f} ms (warm call {ld['second_ms']:.2f} ms; importing "
                f"padlc.plan.search {ld['import_ms']:.0f} ms)")
    head = (f"{'workload':<10} {'contestant':<12} {'setup ms':>9} {'1 search ms':>12} "
            f"{'N=3 ms':>9} {'runs':>5}  {'paths/costs':<24} {'peak MiB':>9}")
    lines += ["", head, "-" * len(head)]
    for e in res["workloads"]:
        for c, r in e["results"].items():
            if "skipped" in r or "error" in r:
                lines.append(f"{e['name']:<10} {c:<12} "
                             f"{'skipped: ' + r['skipped'] if 'skipped' in r else r['error']}")
                continue
            pc = f"{r['paths']}: " + "/".join(map(str, r["costs"]))
            lines.append(f"{e['name']:<10} {c:<12} {_ms(r['setup_ms']):>9} "
                         f"{_ms(r['single_median_ms']):>12} {_ms(r['loop_median_ms']):>9} "
                         f"{r['runs']:>5}  {pc:<24} {r['peak_mib']:>9.1f}")
    lines.append("")
    for e in res["workloads"]:
        pad = e["results"].get("padlc", {})
        if "first_ms" in pad:
            lines.append(f"{e['name']}: padlc cache load + tiny search {pad['prime_ms']:.0f} ms, "
                         f"then first search {_ms(pad['first_ms'])} ms, warm "
                         f"{_ms(pad['single_median_ms'])} ms")
        else:
            lines.append(f"{e['name']}:")
        for c, rr in e["ratios"].items():
            lines.append(f"  padlc / {c} (N=3) = {_ratio(rr['loop'])}   "
                         f"(1 search {_ratio(rr['single'])})")
        for c, r in e["results"].items():
            if "skipped" in r or "error" in r:
                lines.append(f"  padlc / {c} (N=3): {r.get('skipped') or r.get('error')}")
        for note in e["notes"]:
            lines.append(f"  PROBLEM {note}")
    lines += ["", f"goal: padlc N=3 <= {GOAL_ALL}x pyastar2d on every workload, "
              f"<= {GOAL_LARGE}x on {LARGE}x{LARGE} and larger"]
    for e in res["workloads"]:
        g = e["goal"]
        if g["ratio"] is None:
            lines.append(f"  {e['name']:<10} no ratio")
        else:
            lines.append(f"  {e['name']:<10} {g['ratio']:.3f} (limit {g['limit']}) -- "
                         f"{'met' if g['met'] else 'NOT met'}")
    verdict = {True: "met", False: "NOT met", None: "not determined"}[res["goal_met"]]
    if not any(e["size"] >= LARGE for e in res["workloads"]):
        verdict += f" (no workload of {LARGE}x{LARGE} or larger in this run)"
    lines += [f"goal {verdict}", f"total {res['total_s']:.0f} s"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:
        c, grid_file, r0, c0, r1, c1, reps, budget, min_time = argv[1:10]
        out = worker(c, grid_file, (int(r0), int(c0)), (int(r1), int(c1)), int(reps),
                     float(budget), float(min_time))
        print(RESULT_TAG + json.dumps(out))
        return 0
    if argv[:1] == ["--probe"]:
        print(RESULT_TAG + json.dumps(numba_probe()))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true",
                    help="smaller grids (256, 512, maze 512), 3 rounds: about half a minute")
    ap.add_argument("--tiny", action="store_true",
                    help="64 x 64 rectangles and maze, 1 round: a smoke run of the script "
                         "(the test suite's), not a measurement")
    ap.add_argument("--repeats", type=int, default=None,
                    help="timed rounds per workload (default 5 below 1024x1024, 3 from there)")
    ap.add_argument("--seed", type=int, default=SEED, help=f"workload seed (default {SEED})")
    ap.add_argument("--contestants", default=",".join(DEFAULT_CONTESTANTS),
                    help=f"comma-separated, from {', '.join(ALL_CONTESTANTS)} "
                         f"(default {','.join(DEFAULT_CONTESTANTS)})")
    ap.add_argument("--nx-limit", type=float, default=20.0,
                    help="skip networkx where its graph build or one round (1 search + N=3) "
                         "is predicted to take longer, in seconds (default 20)")
    ap.add_argument("--budget", type=float, default=30.0,
                    help="seconds after which a worker stops adding timed rounds (default 30)")
    ap.add_argument("--min-time", type=float, default=1.0,
                    help=f"keep adding timed rounds (up to {MAX_ROUNDS}) until this many "
                         "seconds have passed (default 1)")
    ap.add_argument("--timeout", type=float, default=300.0,
                    help="seconds after which a worker is killed (default 300)")
    ap.add_argument("--json", metavar="FILE", type=Path,
                    help="also write the results as JSON to FILE")
    args = ap.parse_args(argv)
    args.contestants = [c.strip() for c in args.contestants.split(",") if c.strip()]
    unknown = [c for c in args.contestants if c not in ALL_CONTESTANTS]
    if unknown:
        ap.error(f"unknown contestants: {', '.join(unknown)}")
    if args.repeats is not None and args.repeats < 1:
        ap.error("--repeats must be at least 1")

    res = run(args)
    print()
    print(report(res))
    if args.json is not None:
        args.json.write_text(json.dumps(res, indent=2) + "\n", encoding="utf-8")
        print(f"results written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
