"""Benchmark: space-time planning of many subjects (issue 14) vs. pymapf and cbs-mapf.

Generates multi-agent path finding instances, writes each one both as a PADL
story over a TOML scene (for ``padlc compile``) and as a grid file (for the
peers), runs every solver on it as a whole process, and checks every answer
with the same independent measure.

Instances (all seeded: ``numpy.random.default_rng([seed, family, size])``,
``--seed``, default 0; a map spec is FAMILY + SIZE, ``--maps``):

| family | what it is                                                            |
|--------|-----------------------------------------------------------------------|
| `open` | SIZE x SIZE cells, no obstacles                                       |
| `city` | blocks between streets (like bench/city.py, axis-aligned, in cells): max(2, SIZE/100) blocks a side, streets 2-4 % of SIZE wide (a ring road along the edge too), each block cut into up to 3 x 3 lots by alleys 2-4 cells wide, one building a lot (set back 0-2 cells) |
| `maze` | a random depth-first maze of corridors 2 cells wide between walls 1 cell thick, 10 % of the remaining inner walls knocked out (loops, so that agents can pass each other); what does not fit at the far edge is wall |

Agents (nested: the N-agent instance is the first N of the largest count's
draw, so the scaling compares like with like): starts are distinct free cells
drawn at random from the band of width SIZE/16 along the map's edge (in its
largest 4-connected free region); each goal is the free cell nearest the
start's point reflection through the map's centre that is no start and no
other goal, so every agent crosses the map and the flows meet in the middle.
Unit cells, 4-connected moves and point agents for the peers; the shortest
4-connected path of each agent (a BFS, its length L) is the lower bound.

padlc gets the same instance: the scene is a terrain box ``ground`` over the
map and the blocked cells as boxes (maximal runs of cells, merged into
rectangles), at 1.5 units a cell (``--cell 1.5``); every agent is a
character ``human, height 15, width 1, arm 0``, so its MIN pose (1.5 x width)
is exactly one cell and its MAX and rotation poses are no larger (every free
cell holds every pose, as a peer's point agent does); a body's radius is
MIN/2, half a cell, and two bodies collide when their centres are less than
one cell apart.  ``fps 8``: padlc's walking pace (0.8 heights a second, its
natural range 0.6 to 1.4) is 1 cell a frame (0.75 to 1.75).  One statement
per agent, in agent order, all in the same window::

    walk, a7, 0-T, (X0, 0, Z0), target: (X1, 0, Z1).

at cell centres, with T = ceil(1.25 x max L) + 8: a quarter more than the
longest shortest path at the walking pace, plus a second for starting and
stopping.

Solvers, each a whole process timed from outside (``time.perf_counter``
around the subprocess: interpreter start, imports, reading the instance,
building the solver's map, solving, writing the answer):

* ``padlc``: ``padlc compile story.padl -o out.pcal --cell 1.5``, the
  console script of this virtualenv (its space-time planner on, the default);
  ``padlc-off`` the same with ``--crowd off`` (each subject planned alone),
  only when ``padlc compile --help`` offers ``--crowd``.  One untimed padlc
  run on a small instance first compiles numba's kernels into its cache.
* ``pymapf-cbs``, ``pymapf-pibt``, ``pymapf-lacam``: ``python bench/mapf.py
  --worker SOLVER instance.json out.json``: pymapf's ``GridMap`` from the
  instance's rows, ``MAPFProblem``, the solver with ``time_limit`` the
  timeout (and CBS's and LaCAM's expansion caps lifted, so that the time
  limit is what stops them), ``solve``.
* ``cbs-mapf``: the same worker: ``cbs_mapf.planner.Planner(grid_size=1,
  robot_radius=0, static_obstacles=...)`` with the blocked cells and a frame
  of obstacle points one cell outside the map (its grid is the obstacles'
  bounding box), ``plan(starts, goals, assign=<keep the given pairs>,
  max_iter=10**6, low_level_max_iter=H x W, max_process=cores)``.  It has no
  time limit of its own.

Every process gets ``--timeout`` seconds (default 30; padlc
``--padlc-timeout``, default the same); a process over it is killed with its whole
process group (cbs-mapf forks a manager and worker processes) and the run is
a ``timeout``; a peer also runs under an address-space limit
(``--peer-memory``, default 4096 MiB: pymapf's PIBT and LaCAM keep one
Python dict of distances per agent over every free cell), and a
``MemoryError`` is an ``error``.  A solver that times out or errs on a map
is not run with more agents on that map (``skipped``).  Each (instance,
solver) runs ``--repeats`` times (default 3; fewer once its runs took
``--budget`` seconds, default 5; ``padlc-off``, the baseline, once); the
first run's answer is checked, the time is the median.

The measure, the same for all (nothing the solver says is trusted):

* peers: the paths, padded with the goal after their end, must start at the
  start and end at the goal, move only to free 4-neighbours (cbs-mapf: 8, it
  moves diagonally) or wait, and have no vertex conflict (two agents in one
  cell at one step) and no edge conflict (two agents swapping cells).  SoC is
  the sum of the steps at which each agent last arrives at its goal; length
  the sum of its moves (a diagonal one sqrt 2).
* padlc: the PCAL positions at every integer frame 0 .. last frame (at a
  path's start at its start frame, its end at its end frame, constant speed
  between; a run of one statement that the next run continues on the next
  frame reaches its end as that run starts; before a subject's first path at
  its first start, between paths at the last end); every subject must start
  at its start and be at its goal at the last frame (within 0.01 cell), its
  paths inside 0 .. T, no two bodies may overlap at any frame (centre
  distance >= sum of radii - 1e-6, radii MIN/2 from the PCAL's bodies), and
  no body centre may be on a blocked cell or off the map, at any frame or
  anywhere along a path (sampled every 0.25 cell).  Length is the PCAL
  paths' lengths in cells; ``closest`` the smallest centre distance of two
  bodies (cells; below 1.00 is an overlap), ``wall`` the smallest distance
  of a body centre from a blocked cell or the map's edge (cells; below 0.50
  the body overlaps it).

Prints the table (one row per instance and solver), padlc's time over each
peer's per instance and their medians (where both gave an answer in time),
padlc's time against the subject count per map (with the log-log slope) and
the issue's goals beside the numbers::

    50 subjects on a 1024^2 city: X.XX s whole process (goal < 2 s)
    never failing where LaCAM succeeds: padlc fails on K of the M instances LaCAM solves (goal 0)
    sum of costs within 5 % of CBS: padlc length / CBS SoC median X.XXx, worst X.XXx (goal <= 1.05x)

(padlc's paths are any-angle and its timing is set by the window, so its
"cost" is its path length in cells; CBS's SoC counts 4-connected moves and
waits.)  Run from the repository root in the project's virtualenv with the
``bench`` extra (pymapf, cbs-mapf)::

    python bench/mapf.py [--tiny] [--maps LIST] [--agents LIST] [--solvers LIST]
                         [--repeats R] [--budget S] [--timeout S] [--padlc-timeout S]
                         [--peer-memory MIB] [--seed S] [--keep DIR] [--json FILE]

Default: maps open256, open1024, city1024, maze256 with 2, 10, 50, 200
agents.  ``--tiny``: open16 (2 agents), city48 and maze19 (4), once each, in
seconds (a smoke run).  Everything is written into a temporary folder
(``--keep DIR`` keeps the stories, scenes, instances and answers), padlc's
cache (``PADLC_CACHE``) too.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

HERE = Path(__file__).resolve().parent
CELL = 1.5                      # scene units a cell: the bench body's MIN pose
HEIGHT, WIDTH, ARM = 15.0, 1.0, 0.0     # MIN = 1.5 x width = 1 cell; MAX = 2 arm + width
FPS = 8                         # 0.8 heights/s x 15 / 1.5 / 8 = 1 cell a frame
PACE = 0.8 * HEIGHT / CELL / FPS        # cells a frame at padlc's walking pace
SLACK, EXTRA = 1.25, 8          # window T = ceil(SLACK x longest L / PACE) + EXTRA
FAMILIES = ("open", "city", "maze")
PADLC = ("padlc", "padlc-off")
PEERS = ("pymapf-cbs", "pymapf-pibt", "pymapf-lacam", "cbs-mapf")
DEFAULT_MAPS = ("open256", "open1024", "city1024", "maze256")
DEFAULT_AGENTS = (2, 10, 50, 200)
TINY = (("open16", 2), ("city48", 4), ("maze19", 4))
HEADLINE = ("city1024", 50)
TOL = 0.01                      # cells: at the start / goal


# instances --------------------------------------------------------------------------

Cell = tuple[int, int]                  # (row, col): row along +Z, col along +X
Rect = tuple[int, int, int, int]        # r0, c0, r1, c1, half open


@dataclass
class Map:
    name: str
    family: str
    size: int
    seed: int
    blocked: npt.NDArray[np.bool_]      # (size, size)
    rects: list[Rect]                   # boxes covering exactly the blocked cells
    starts: list[Cell]
    goals: list[Cell]
    lengths: list[int]                  # shortest 4-connected path of each agent

    @property
    def free_share(self) -> float:
        return float(1.0 - self.blocked.mean())


def parse_map(spec: str) -> tuple[str, int]:
    m = re.fullmatch(r"(open|city|maze)(\d+)", spec.strip())
    if not m or not 8 <= int(m.group(2)) <= 4096:
        raise argparse.ArgumentTypeError(
            f"{spec!r}: a map is open|city|maze and a size of 8 to 4096, e.g. city1024")
    return m.group(1), int(m.group(2))


def _cuts(rng: np.random.Generator, size: int, n: int, lo: int, hi: int) -> list[tuple[int, int]]:
    """``n`` blocks along one axis between n + 1 streets of lo..hi cells (the first
    and the last along the edge)."""
    widths = rng.integers(lo, hi + 1, n + 1)
    blocks = rng.uniform(0.85, 1.15, n)
    blocks *= (size - widths.sum()) / blocks.sum()
    out, x = [], float(widths[0])
    for i in range(n):
        out.append((round(x), round(x + blocks[i])))
        x += blocks[i] + widths[i + 1]
    return out


def _split(rng: np.random.Generator, lo: int, hi: int) -> list[tuple[int, int]]:
    """A block's side cut into 1-3 lots by alleys of 2-4 cells."""
    k = int(rng.integers(1, 4))
    alleys = rng.integers(2, 5, k - 1)
    room = hi - lo - int(alleys.sum())
    if k > 1 and room < 4 * k:
        return [(lo, hi)]
    out, x = [], float(lo)
    for i in range(k):
        w = room / k
        out.append((round(x), round(x + w)))
        x += w + (alleys[i] if i < k - 1 else 0)
    return out


def city_cells(size: int, rng: np.random.Generator) -> npt.NDArray[np.bool_]:
    import numpy as np

    nb = max(2, round(size / 100))
    lo = max(2, round(0.02 * size))
    hi = max(lo, round(0.04 * size))
    blocked = np.zeros((size, size), bool)
    for x0, x1 in _cuts(rng, size, nb, lo, hi):
        for z0, z1 in _cuts(rng, size, nb, lo, hi):
            for a0, a1 in _split(rng, x0, x1):
                for b0, b1 in _split(rng, z0, z1):
                    s = rng.integers(0, 3, 4)
                    c0, c1, r0, r1 = a0 + s[0], a1 - s[1], b0 + s[2], b1 - s[3]
                    if c1 - c0 >= 2 and r1 - r0 >= 2:
                        blocked[r0:r1, c0:c1] = True
    return blocked


def maze_cells(size: int, rng: np.random.Generator, corridor: int = 2,
               loops: float = 0.1) -> npt.NDArray[np.bool_]:
    import numpy as np

    step = corridor + 1
    m = max(1, (size - 1) // step)
    free = np.zeros((size, size), bool)
    for i in range(m):
        for j in range(m):
            free[1 + i * step:1 + i * step + corridor, 1 + j * step:1 + j * step + corridor] = True

    def open_wall(i: int, j: int, di: int, dj: int) -> None:
        r, c = 1 + i * step, 1 + j * step
        if di:      # the wall row below maze cell (i, j)
            free[r + corridor, c:c + corridor] = True
        else:       # the wall column right of it
            free[r:r + corridor, c + corridor] = True

    seen = np.zeros((m, m), bool)
    seen[0, 0] = True
    stack = [(0, 0)]
    walls = {(i, j, di, dj) for i in range(m) for j in range(m)
             for di, dj in ((1, 0), (0, 1)) if i + di < m and j + dj < m}
    while stack:
        i, j = stack[-1]
        nxt = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
               if 0 <= i + di < m and 0 <= j + dj < m and not seen[i + di, j + dj]]
        if not nxt:
            stack.pop()
            continue
        a, b = nxt[int(rng.integers(len(nxt)))]
        wall = (min(i, a), min(j, b), abs(a - i), abs(b - j))
        open_wall(*wall)
        walls.discard(wall)
        seen[a, b] = True
        stack.append((a, b))
    rest = sorted(walls)
    for k in np.nonzero(rng.random(len(rest)) < loops)[0]:
        open_wall(*rest[int(k)])
    return ~free


def cover(blocked: npt.NDArray[np.bool_]) -> list[Rect]:
    """Rectangles whose union is exactly ``blocked``: each cell's longer maximal run
    (horizontal, else vertical), equal runs of neighbouring rows (columns) merged."""
    import numpy as np

    def runs(a: npt.NDArray[np.bool_]) -> list[tuple[int, int, int]]:
        out = []
        for r in range(a.shape[0]):
            d = np.diff(np.concatenate(([0], a[r].astype(np.int8), [0])))
            out += [(r, int(s), int(e)) for s, e in zip(np.nonzero(d == 1)[0],
                                                         np.nonzero(d == -1)[0], strict=True)]
        return out

    def lengths(a: npt.NDArray[np.bool_], rs: list[tuple[int, int, int]]) -> npt.NDArray[Any]:
        out = np.zeros(a.shape, np.int32)
        for r, s, e in rs:
            out[r, s:e] = e - s
        return out

    h_runs, v_runs = runs(blocked), runs(blocked.T)
    use_h = lengths(blocked, h_runs) >= lengths(blocked.T, v_runs).T
    rects: list[Rect] = []
    for rs, pick, flip in ((h_runs, use_h & blocked, False), (v_runs, (~use_h & blocked).T, True)):
        open_: dict[tuple[int, int], int] = {}          # (s, e) -> first line
        last: dict[tuple[int, int], int] = {}
        for line, s, e in rs:
            if not pick[line, s:e].any():
                continue
            key = (s, e)
            if key in open_ and last[key] == line - 1:
                last[key] = line
                continue
            if key in open_:
                rects.append(_rect(open_[key], s, last[key] + 1, e, flip))
            open_[key], last[key] = line, line
        rects += [_rect(open_[k], k[0], last[k] + 1, k[1], flip) for k in open_]
    check = np.zeros_like(blocked)
    for r0, c0, r1, c1 in rects:
        check[r0:r1, c0:c1] = True
    assert (check == blocked).all(), "the boxes do not cover the blocked cells exactly"
    return rects


def _rect(l0: int, s: int, l1: int, e: int, flip: bool) -> Rect:
    return (s, l0, e, l1) if flip else (l0, s, l1, e)


def _bfs() -> Any:
    """A numba BFS: the 4-connected distance from ``src`` to ``dst`` (-1: none)."""
    import numba
    import numpy as np

    @numba.njit(cache=False)
    def bfs(free: Any, w: int, src: int, dst: int) -> int:  # pragma: no cover - numba
        dist = np.full(free.size, -1, np.int32)
        queue = np.empty(free.size, np.int32)
        dist[src], queue[0], head, tail = 0, src, 0, 1
        while head < tail:
            u = queue[head]
            head += 1
            if u == dst:
                return int(dist[u])
            r, c = u // w, u % w
            for v, ok in ((u - w, r > 0), (u + w, r < free.size // w - 1),
                          (u - 1, c > 0), (u + 1, c < w - 1)):
                if ok and free[v] and dist[v] < 0:
                    dist[v] = dist[u] + 1
                    queue[tail] = v
                    tail += 1
        return -1
    return bfs


def place_agents(blocked: npt.NDArray[np.bool_], n: int, rng: np.random.Generator
                 ) -> tuple[list[Cell], list[Cell]]:
    import numpy as np
    from scipy import ndimage

    size = blocked.shape[0]
    labels, count = ndimage.label(~blocked)
    if count == 0:
        raise ValueError("the map has no free cell")
    region = labels == 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))
    rr, cc = np.indices(blocked.shape)
    edge = np.minimum.reduce([rr, cc, size - 1 - rr, size - 1 - cc])
    band = max(2, size // 16)
    while True:
        cand = np.argwhere(region & (edge < band))
        if len(cand) >= 2 * n or band >= size:
            break
        band *= 2
    if len(cand) < n or region.sum() < 2 * n:
        raise ValueError(f"no room for {n} agents on a {size} x {size} map")
    starts = [(int(r), int(c)) for r, c in cand[rng.permutation(len(cand))[:n]]]
    taken = set(starts)
    goals: list[Cell] = []
    for r, c in starts:
        tr, tc = size - 1 - r, size - 1 - c
        for rad in range(size):
            r0, r1, c0, c1 = max(tr - rad, 0), min(tr + rad + 1, size), max(tc - rad, 0), \
                min(tc + rad + 1, size)
            win = np.argwhere(region[r0:r1, c0:c1]) + (r0, c0)
            win = [(int(a), int(b)) for a, b in win if (int(a), int(b)) not in taken]
            if win:
                g = min(win, key=lambda p: ((p[0] - tr) ** 2 + (p[1] - tc) ** 2, p))
                break
        else:
            raise ValueError("no free goal cell left")
        goals.append(g)
        taken.add(g)
    return starts, goals


def make_map(family: str, size: int, agents: int, seed: int) -> Map:
    """The map ``family + size`` with ``agents`` agents (deterministic for the seed)."""
    import numpy as np

    rng = np.random.default_rng([seed, FAMILIES.index(family), size])
    if family == "open":
        blocked = np.zeros((size, size), bool)
    elif family == "city":
        blocked = city_cells(size, rng)
    else:
        blocked = maze_cells(size, rng)
    starts, goals = place_agents(blocked, agents, rng)
    if family == "open":
        lengths = [abs(a - c) + abs(b - d) for (a, b), (c, d) in zip(starts, goals, strict=True)]
    else:
        bfs, free = _bfs(), np.ascontiguousarray(~blocked).ravel()
        lengths = [int(bfs(free, size, a * size + b, c * size + d))
                   for (a, b), (c, d) in zip(starts, goals, strict=True)]
    return Map(f"{family}{size}", family, size, seed, blocked, cover(blocked), starts, goals,
               lengths)


def window(m: Map, n: int) -> int:
    return math.ceil(SLACK * max(m.lengths[:n]) / PACE) + EXTRA


def _num(x: float) -> str:
    return f"{x:.6f}".rstrip("0").rstrip(".")


def _xz(cell: Cell) -> tuple[float, float]:
    return ((cell[1] + 0.5) * CELL, (cell[0] + 0.5) * CELL)


def scene_text(m: Map) -> str:
    side = m.size * CELL
    out = [f"# generated by bench/mapf.py: {m.name}, seed {m.seed}, {len(m.rects)} boxes, "
           f"{CELL:g} units a cell", "[scene]", "version = 1", "",
           "[[object]]", 'name = "ground"', 'shape = "box"', f"size = [{_num(side)}, 0.1, "
           f"{_num(side)}]", f"position = [{_num(side / 2)}, -0.1, {_num(side / 2)}]",
           'kind = "terrain"']
    for k, (r0, c0, r1, c1) in enumerate(m.rects, 1):
        out += ["", "[[object]]", f'name = "wall_{k:06d}"', 'shape = "box"',
                f"size = [{_num((c1 - c0) * CELL)}, 3, {_num((r1 - r0) * CELL)}]",
                f"position = [{_num((c0 + c1) / 2 * CELL)}, 0, {_num((r0 + r1) / 2 * CELL)}]"]
    return "\n".join(out) + "\n"


def story_text(m: Map, n: int, scene_file: str = "scene.toml") -> str:
    t = window(m, n)
    out = [f"# generated by bench/mapf.py: {m.name}, {n} agents, seed {m.seed}; "
           f"window 0-{t} (longest shortest path {max(m.lengths[:n])} cells)",
           f'scene "{scene_file}".', f"fps {FPS}."]
    out += [f"character a{i}: human, height {HEIGHT:g}, width {WIDTH:g}, arm {ARM:g}."
            for i in range(n)]
    for i in range(n):
        (x0, z0), (x1, z1) = _xz(m.starts[i]), _xz(m.goals[i])
        out.append(f"walk, a{i}, 0-{t}, ({_num(x0)}, 0, {_num(z0)}), "
                   f"target: ({_num(x1)}, 0, {_num(z1)}).")
    return "\n".join(out) + "\n"


def instance_json(m: Map, n: int) -> dict[str, Any]:
    return {"name": m.name, "size": m.size, "seed": m.seed,
            "rows": ["".join("#" if b else "." for b in row) for row in m.blocked.tolist()],
            "starts": [list(s) for s in m.starts[:n]], "goals": [list(g) for g in m.goals[:n]]}


# the peers (run in a worker process) ------------------------------------------------

def _solve_pymapf(which: str, inst: dict[str, Any], limit: float) -> dict[str, Any]:
    import pymapf
    from pymapf.algorithms import PIBT, ConflictBasedSearch, LaCAM

    grid = pymapf.GridMap([[ch == "#" for ch in row] for row in inst["rows"]])
    agents = [pymapf.Agent(f"a{i}", tuple(s), tuple(g))
              for i, (s, g) in enumerate(zip(inst["starts"], inst["goals"], strict=True))]
    problem = pymapf.MAPFProblem(grid, agents)
    solver = {"cbs": lambda: ConflictBasedSearch(max_expansions=10 ** 12, time_limit=limit),
              "pibt": lambda: PIBT(time_limit=limit),
              "lacam": lambda: LaCAM(time_limit=limit, max_expansions=10 ** 12)}[which]()
    t0 = time.perf_counter()
    sol = solver.solve(problem)
    solve_s = time.perf_counter() - t0
    if sol is None:
        return {"status": "timeout" if solve_s >= 0.95 * limit else "fail", "solve_s": solve_s}
    return {"status": "ok", "solve_s": solve_s, "own_soc": sol.sum_of_costs,
            "paths": [[list(c) for c in sol.paths[a.name]] for a in agents]}


def _solve_cbs_mapf(inst: dict[str, Any]) -> dict[str, Any]:
    from cbs_mapf.agent import Agent
    from cbs_mapf.planner import Planner

    rows = inst["rows"]
    h, w = len(rows), len(rows[0])
    # its points are (x, y) = (col + 1, row + 1); the frame one cell outside the map
    # bounds its grid (the obstacles' bounding box) and keeps every coordinate >= 0
    obstacles = [(c + 1, r + 1) for r, row in enumerate(rows) for c, ch in enumerate(row)
                 if ch == "#"]
    obstacles += [(x, y) for x in range(w + 2) for y in (0, h + 1)]
    obstacles += [(x, y) for x in (0, w + 1) for y in range(1, h + 1)]
    planner = Planner(1, 0, obstacles)
    starts = [(c + 1, r + 1) for r, c in inst["starts"]]
    goals = [(c + 1, r + 1) for r, c in inst["goals"]]

    def keep(s: list[Cell], g: list[Cell]) -> list[Any]:     # its default re-assigns goals
        return [Agent(a, b) for a, b in zip(s, g, strict=True)]

    t0 = time.perf_counter()
    out = planner.plan(starts, goals, assign=keep, max_iter=10 ** 6,
                       low_level_max_iter=h * w, max_process=os.cpu_count() or 1)
    solve_s = time.perf_counter() - t0
    if len(out) == 0:
        return {"status": "fail", "solve_s": solve_s}
    return {"status": "ok", "solve_s": solve_s,
            "paths": [[[int(y) - 1, int(x) - 1] for x, y in p] for p in out.tolist()]}


def worker(solver: str, inst_file: Path, out_file: Path, limit: float, memory_mib: int) -> int:
    import resource

    if memory_mib > 0:
        cap = memory_mib * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    t0 = time.perf_counter()
    inst = json.loads(inst_file.read_text(encoding="utf-8"))
    try:
        if solver.startswith("pymapf-"):
            res = _solve_pymapf(solver.removeprefix("pymapf-"), inst, limit)
        elif solver == "cbs-mapf":
            res = _solve_cbs_mapf(inst)
        else:
            raise ValueError(f"unknown solver {solver!r}")
    except MemoryError:
        res = {"status": "error", "message": f"MemoryError (address space {memory_mib} MiB)"}
    except Exception as exc:    # the peer's own failure is a result, not a crash
        res = {"status": "error", "message": f"{type(exc).__name__}: {exc}"[:300]}
    res["worker_s"] = time.perf_counter() - t0
    out_file.write_text(json.dumps(res), encoding="utf-8")
    return 0


# the measure ------------------------------------------------------------------------

def check_grid(m: Map, n: int, paths: list[list[list[int]]], diagonal: bool) -> dict[str, Any]:
    """Vertex and edge conflicts, legal moves, start and goal of a peer's unit-cell plan."""
    import numpy as np

    why: list[str] = []
    if len(paths) != n or any(len(p) == 0 for p in paths):
        return {"ok": False, "why": [f"{len(paths)} paths for {n} agents"]}
    horizon = max(len(p) for p in paths)
    at = np.empty((horizon, n, 2), np.int64)
    for i, p in enumerate(paths):
        a = np.asarray(p, np.int64).reshape(-1, 2)
        at[:len(a), i], at[len(a):, i] = a, a[-1]
    starts, goals = np.array(m.starts[:n]), np.array(m.goals[:n])
    if (at[0] != starts).any(axis=1).any():
        why.append(f"{int((at[0] != starts).any(axis=1).sum())} not at start")
    off_goal = (at[-1] != goals).any(axis=1)
    if off_goal.any():
        why.append(f"{int(off_goal.sum())} short")
    inside = ((at >= 0) & (at < m.size)).all(axis=2)
    rr, cc = np.clip(at[..., 0], 0, m.size - 1), np.clip(at[..., 1], 0, m.size - 1)
    bad = ~inside | m.blocked[rr, cc]
    if bad.any():
        why.append(f"{int(bad.any(axis=0).sum())} on walls")
    step = np.abs(np.diff(at, axis=0))
    legal = (step.max(axis=2) <= 1) if diagonal else (step.sum(axis=2) <= 1)
    if not legal.all():
        why.append(f"{int((~legal).any(axis=0).sum())} jump")
    key = at[..., 0] * m.size + at[..., 1]                  # (horizon, n) cell ids
    vertex = edge = 0
    for t in range(horizon):
        k = np.sort(key[t])
        vertex += int((k[1:] == k[:-1]).sum())
        if t + 1 < horizon:
            moved = key[t] != key[t + 1]
            fwd = key[t][moved] * (m.size * m.size) + key[t + 1][moved]
            back = key[t + 1][moved] * (m.size * m.size) + key[t][moved]
            edge += int(np.isin(fwd, back).sum()) // 2
    if vertex:
        why.append(f"{vertex} vertex conflicts")
    if edge:
        why.append(f"{edge} edge conflicts")
    moving = (key[1:] != key[:-1])
    arrive = np.where(moving.any(axis=0), horizon - 1 - np.argmax(moving[::-1], axis=0), 0)
    length = float(np.sqrt((step ** 2).sum(axis=2)).sum())
    return {"ok": not why, "why": why, "length": length, "soc": int(arrive.sum()),
            "makespan": int(arrive.max())}


def _positions(paths: list[Any], frames: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """(F, 2) x, z of one subject at ``frames``, by PCAL's rule (README, PCAL)."""
    import numpy as np

    f = frames[:, None]
    out = np.tile(np.array(paths[0].start, float)[[0, 2]], (len(frames), 1))
    for k, p in enumerate(paths):
        a, b = np.array(p.start, float)[[0, 2]], np.array(p.end, float)[[0, 2]]
        nxt = paths[k + 1] if k + 1 < len(paths) else None
        through = (nxt is not None and nxt.start_frame == p.end_frame + 1
                   and tuple(nxt.start) == tuple(p.end) and nxt.action == p.action
                   and dict(nxt.params).get("statement") == dict(p.params).get("statement"))
        end = p.end_frame + 1 if through else p.end_frame
        w = np.clip((f - p.start_frame) / max(end - p.start_frame, 1), 0.0, 1.0)
        w = np.where(f >= end, 1.0, w)
        out = np.where(f >= p.start_frame, a + (b - a) * w, out)
    return out


def _wall_distance(m: Map, pts: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Distance (cells, capped at 2) of points (k, 2) x, z in cells from the nearest
    blocked cell or the map's edge."""
    import numpy as np

    x, z = pts[:, 0], pts[:, 1]
    d = np.minimum.reduce([x, z, m.size - x, m.size - z, np.full(len(pts), 2.0)])
    c, r = np.floor(x).astype(np.int64), np.floor(z).astype(np.int64)
    for dr in range(-2, 3):
        for dc in range(-2, 3):
            rr, cc = r + dr, c + dc
            ok = (rr >= 0) & (rr < m.size) & (cc >= 0) & (cc < m.size)
            hit = np.zeros(len(pts), bool)
            hit[ok] = m.blocked[rr[ok], cc[ok]]
            gx = np.maximum.reduce([cc - x, x - (cc + 1), np.zeros(len(pts))])
            gz = np.maximum.reduce([rr - z, z - (rr + 1), np.zeros(len(pts))])
            d = np.where(hit, np.minimum(d, np.hypot(gx, gz)), d)
    return np.asarray(d, np.float64)


def check_pcal(m: Map, n: int, pcal_file: Path) -> dict[str, Any]:
    """padlc's plan, read from its PCAL file and sampled at every frame."""
    import numpy as np
    from scipy.spatial import cKDTree

    from padlc import pcal

    doc = pcal.read(str(pcal_file))
    t_end = window(m, n)
    by_name = {s.name: s for s in doc.subjects}
    missing = [f"a{i}" for i in range(n) if f"a{i}" not in by_name]
    if missing:
        return {"ok": False, "why": [f"{len(missing)} subjects missing"]}
    subj = [by_name[f"a{i}"] for i in range(n)]
    paths = {s.id: sorted((p for p in doc.paths if p.subject == s.id),
                          key=lambda p: p.start_frame) for s in subj}
    if any(not paths[s.id] for s in subj):
        return {"ok": False, "why": ["subjects without paths"]}
    last = max(p.end_frame for s in subj for p in paths[s.id])
    frames = np.arange(0, max(last, t_end) + 1, dtype=float)
    pos = np.stack([_positions(paths[s.id], frames) for s in subj], axis=1) / CELL
    radius = np.array([0.75 * s.body.width / CELL for s in subj])      # MIN / 2, cells
    why: list[str] = []
    starts = np.array([(c + 0.5, r + 0.5) for r, c in m.starts[:n]])     # x, z in cells
    goals = np.array([(c + 0.5, r + 0.5) for r, c in m.goals[:n]])
    if (np.hypot(*(pos[0] - starts).T) > TOL).any():
        why.append(f"{int((np.hypot(*(pos[0] - starts).T) > TOL).sum())} not at start")
    short = np.hypot(*(pos[-1] - goals).T) > TOL
    if short.any():
        why.append(f"{int(short.sum())} short")
    outside = sum(1 for s in subj if any(p.start_frame < 0 or p.end_frame > t_end
                                         for p in paths[s.id]))
    if outside:
        why.append(f"{outside} outside 0-{t_end}")
    # bodies: at every integer frame
    closest, pairs, frames_hit = math.inf, set(), 0
    reach = 2 * float(radius.max())
    for f in range(len(frames)):
        tree = cKDTree(pos[f])
        if n > 1:
            d, _ = tree.query(pos[f], k=2)
            closest = min(closest, float(d[:, 1].min()))
        hit = False
        for i, j in tree.query_pairs(reach):
            if np.hypot(*(pos[f, i] - pos[f, j])) < radius[i] + radius[j] - 1e-6:
                pairs.add((i, j))
                hit = True
        frames_hit += hit
    if pairs:
        why.append(f"{len(pairs)} pairs collide")
    # walls: the frames and every path sampled at 0.25 cell
    pts = [pos.reshape(-1, 2)]
    for s in subj:
        for p in paths[s.id]:
            a, b = np.array(p.start)[[0, 2]] / CELL, np.array(p.end)[[0, 2]] / CELL
            k = max(2, math.ceil(np.hypot(*(b - a)) / 0.25) + 1)
            pts.append(a + (b - a) * np.linspace(0, 1, k)[:, None])
    allp = np.concatenate(pts)
    inside = (allp >= 0).all(axis=1) & (allp < m.size).all(axis=1)
    cells = np.clip(np.floor(allp).astype(np.int64), 0, m.size - 1)
    on_wall = ~inside | m.blocked[cells[:, 1], cells[:, 0]]
    if on_wall.any():
        why.append(f"{int(on_wall.sum())} points on walls")
    length = sum(math.dist((p.start[0], p.start[2]), (p.end[0], p.end[2]))
                 for s in subj for p in paths[s.id]) / CELL
    at_goal = np.hypot(*(pos - goals[None]).transpose(2, 0, 1)) <= TOL        # (F, n)
    away = ~at_goal
    arrive = np.where(away.any(axis=0), len(frames) - np.argmax(away[::-1], axis=0), 0)
    return {"ok": not why, "why": why, "length": length, "soc": None,
            "arrival_frames": int(arrive.sum()), "closest": closest if n > 1 else None,
            "collision_pairs": len(pairs), "collision_frames": frames_hit,
            "wall": float(_wall_distance(m, allp).min()), "paths": len(doc.paths),
            "window": t_end}


# running ----------------------------------------------------------------------------

def source_state() -> str:
    """The checkout padlc runs from: ``git describe --always --dirty``, if there is one."""
    try:
        p = subprocess.run(["git", "-C", str(HERE), "describe", "--always", "--dirty"],
                           capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "?"
    return p.stdout.strip() or "?"


def padlc_command() -> list[str]:
    exe = Path(sys.executable).with_name("padlc")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "padlc"]


def has_crowd_option() -> bool:
    p = subprocess.run([*padlc_command(), "compile", "--help"], capture_output=True, text=True,
                       timeout=60)
    return "--crowd" in p.stdout


@dataclass
class Run:
    seconds: float
    status: str                 # "ok" | "timeout" | "exit N"
    stdout: str
    stderr: str


def run_process(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float) -> Run:
    """One whole process, timed from outside; on timeout its process group is killed."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, cwd=cwd, env=env, stdin=subprocess.DEVNULL,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    try:
        out, err = p.communicate(timeout=timeout)
        status = "ok" if p.returncode == 0 else f"exit {p.returncode}"
    except subprocess.TimeoutExpired:
        status = "timeout"
    seconds = time.perf_counter() - t0
    try:                        # the group: what the process left behind, or all of it
        os.killpg(p.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    if status == "timeout":
        out, err = p.communicate()
    return Run(seconds, status, out, err)


def _tail(text: str, lines: int = 8) -> str:
    return "\n".join(text.strip().splitlines()[-lines:])


class Problem(Exception):
    """A padlc run that crashed: reported, and the benchmark goes on."""


def run_solver(solver: str, m: Map, n: int, folder: Path, args: argparse.Namespace,
               env: dict[str, str]) -> dict[str, Any]:
    """``--repeats`` runs of one solver on one instance; the first run's answer checked."""
    is_padlc = solver in PADLC
    timeout = (args.padlc_timeout or args.timeout) if is_padlc else args.timeout
    out_file = folder / (f"{solver}-{n}.pcal" if is_padlc else f"{solver}-{n}.json")
    if is_padlc:
        cmd = [*padlc_command(), "compile", f"story-{n}.padl", "-o", out_file.name,
               "--cell", _num(CELL)] + (["--crowd", "off"] if solver == "padlc-off" else [])
    else:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", solver,
               f"instance-{n}.json", out_file.name, "--time-limit", _num(timeout),
               "--peer-memory", str(args.peer_memory)]
    times: list[float] = []
    row: dict[str, Any] = {"map": m.name, "agents": n, "solver": solver}
    for k in range(1 if solver == "padlc-off" else args.repeats):
        run = run_process(cmd, folder, env, timeout)
        times.append(run.seconds)
        if k == 0:
            row.update(_judge(solver, m, n, run, out_file))
            if row["status"] in ("timeout", "error"):
                break
        if sum(times) > args.budget:
            break
    row["times"] = times
    row["time"] = statistics.median(times)
    return row


def _judge(solver: str, m: Map, n: int, run: Run, out_file: Path) -> dict[str, Any]:
    res: dict[str, Any] = {}
    if run.status == "timeout":
        return {"status": "timeout", "why": []}
    if solver in PADLC:
        res["warnings"] = [ln.strip() for ln in (run.stdout + run.stderr).splitlines()
                           if "warning" in ln]
        if run.status != "ok" or not out_file.exists():
            res.update(status="error", why=[run.status],
                       message=_tail(run.stderr or run.stdout))
            return res
        check = check_pcal(m, n, out_file)
    else:
        if run.status != "ok" or not out_file.exists():
            return {"status": "error", "why": [run.status],
                    "message": _tail(run.stderr or run.stdout)}
        ans = json.loads(out_file.read_text(encoding="utf-8"))
        res.update({k: ans[k] for k in ("solve_s", "worker_s", "own_soc", "message")
                    if k in ans})
        if ans["status"] != "ok":
            res.update(status=ans["status"], why=[ans.get("message", ans["status"])])
            return res
        check = check_grid(m, n, ans["paths"], diagonal=solver == "cbs-mapf")
    res.update(check)
    res["status"] = "yes" if check["ok"] else "no"
    return res


def _env(work: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PADLC_NO_CACHE", None)
    env["PADLC_CACHE"] = str(work / "cache")
    return env


def write_instance(m: Map, n: int, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    scene = folder / "scene.toml"
    if not scene.exists():
        scene.write_text(scene_text(m), encoding="utf-8")
    (folder / f"story-{n}.padl").write_text(story_text(m, n), encoding="utf-8")
    (folder / f"instance-{n}.json").write_text(json.dumps(instance_json(m, n)), encoding="utf-8")


def warm_up(work: Path, env: dict[str, str]) -> float:
    """One untimed padlc run on a small instance (numba's kernels into its cache)."""
    m = make_map("open", 16, 2, 0)
    folder = work / "warm-up"
    write_instance(m, 2, folder)
    run = run_process([*padlc_command(), "compile", "story-2.padl", "-o", "out.pcal",
                       "--cell", _num(CELL)], folder, env, 600)
    return run.seconds


# report -----------------------------------------------------------------------------

def _s(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def _x(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}x"


def table(rows: list[dict[str, Any]]) -> str:
    head = (f"{'map':<9} {'agents':>6}  {'solver':<13} {'R':>2} {'time s':>7}  {'result':<8} "
            f"{'length':>9} {'SoC':>8} {'closest':>7} {'wall':>5}  note")
    out = [head, "-" * len(head)]
    for r in rows:
        length = f"{r['length']:.1f}" if r.get("length") is not None else "-"
        soc = str(r["soc"]) if r.get("soc") is not None else "-"
        closest = _s(r.get("closest")) if r["solver"] in PADLC else ""
        wall = _s(r.get("wall")) if r["solver"] in PADLC else ""
        note = "; ".join(r.get("why") or [])
        if r["solver"] in PADLC and r.get("warnings"):
            note = "; ".join([*([note] if note else []), f"{len(r['warnings'])} warnings"])
        out.append(f"{r['map']:<9} {r['agents']:>6}  {r['solver']:<13} "
                   f"{len(r.get('times', [])):>2} {_s(r.get('time')):>7}  {r['status']:<8} "
                   f"{length:>9} {soc:>8} {closest:>7} {wall:>5}  {note[:60]}")
    return "\n".join(out)


def _answered(r: dict[str, Any] | None) -> bool:
    return r is not None and r["status"] in ("yes", "no", "fail")


def ratios(rows: list[dict[str, Any]], peers: list[str]) -> tuple[str, dict[str, Any]]:
    """padlc's time / each peer's, per instance where both gave an answer in time."""
    by = {(r["map"], r["agents"], r["solver"]): r for r in rows}
    keys = list(dict.fromkeys((r["map"], r["agents"]) for r in rows))
    head = f"{'map':<9} {'agents':>6}  " + " ".join(f"{p:>13}" for p in peers)
    out = ["padlc time / peer time (whole processes; '-': one of them gave no answer in time):",
           head, "-" * len(head)]
    per: dict[str, list[float]] = {p: [] for p in peers}
    for key in keys:
        ours = by.get((*key, "padlc"))
        cells = []
        for p in peers:
            theirs = by.get((*key, p))
            if _answered(ours) and _answered(theirs):
                assert ours is not None and theirs is not None
                q = ours["time"] / theirs["time"]
                per[p].append(q)
                cells.append(f"{q:>12.2f}x")
            else:
                cells.append(f"{'-':>13}")
        out.append(f"{key[0]:<9} {key[1]:>6}  " + " ".join(cells))
    med = {p: statistics.median(v) if v else None for p, v in per.items()}
    out.append(f"{'median':<9} {'':>6}  " + " ".join(f"{_x(med[p]):>13}" for p in peers))
    return "\n".join(out), med


def scaling(rows: list[dict[str, Any]], counts: list[int]) -> tuple[str, dict[str, Any]]:
    import numpy as np

    maps = list(dict.fromkeys(r["map"] for r in rows))
    head = f"{'map':<9} " + " ".join(f"{n:>8}" for n in counts) + f"  {'slope':>6}"
    out = ["padlc time (s, median) by subject count, and the log-log slope (time ~ n^slope):",
           head, "-" * len(head)]
    res: dict[str, Any] = {}
    for name in maps:
        got = {r["agents"]: r for r in rows if r["map"] == name and r["solver"] == "padlc"}
        cells, pts = [], []
        for n in counts:
            r = got.get(n)
            if r is None:
                cells.append(f"{'':>8}")
            elif r["status"] in ("timeout", "skipped", "error"):
                cells.append(f"{r['status'][:8]:>8}")
            else:
                cells.append(f"{r['time']:>8.2f}")
                pts.append((n, r["time"]))
        slope = (float(np.polyfit(np.log([p[0] for p in pts]), np.log([p[1] for p in pts]), 1)[0])
                 if len(pts) >= 2 else None)
        res[name] = {"times": dict(pts), "slope": slope}
        out.append(f"{name:<9} " + " ".join(cells) + f"  {_s(slope):>6}")
    return "\n".join(out), res


def goals(rows: list[dict[str, Any]]) -> tuple[list[str], dict[str, Any]]:
    by = {(r["map"], r["agents"], r["solver"]): r for r in rows}
    out, res = [], {}
    head = by.get((*HEADLINE, "padlc"))
    if head is not None:
        ok = head["status"] == "yes"
        met = ok and head.get("time") is not None and head["time"] < 2.0
        out.append(f"goal: 50 subjects on a 1024^2 city: {_s(head.get('time'))} s whole process, "
                   f"{'solved' if ok else head['status']}: {'met' if met else 'not met'} "
                   "(goal < 2 s, and solved)")
        res["headline"] = {"time": head.get("time"), "status": head["status"], "met": met}
    else:
        out.append(f"goal: 50 subjects on a 1024^2 city: not run (needs --maps {HEADLINE[0]} "
                   f"--agents {HEADLINE[1]})")
    lacam = [k[:2] for k, r in by.items() if k[2] == "pymapf-lacam" and r["status"] == "yes"]
    lost = [k for k in lacam if by.get((*k, "padlc"), {}).get("status") != "yes"]
    out.append(f"goal: never failing where LaCAM succeeds: padlc fails on {len(lost)} of the "
               f"{len(lacam)} instances LaCAM solves (goal 0)"
               + (": " + ", ".join(f"{a}/{b}" for a, b in lost) if lost else ""))
    res["lacam"] = {"solved": len(lacam), "padlc_failed": [list(k) for k in lost]}
    cbs = [k[:2] for k, r in by.items() if k[2] == "pymapf-cbs" and r["status"] == "yes"]
    q = {k: by[(*k, "padlc")]["length"] / max(by[(*k, "pymapf-cbs")]["soc"], 1)
         for k in cbs if by.get((*k, "padlc"), {}).get("status") == "yes"}
    if q:
        worst = max(q, key=lambda k: q[k])
        out.append(f"goal: sum of costs within 5% of CBS: padlc length / CBS SoC over the "
                   f"{len(q)} instances both solve: median {_x(statistics.median(q.values()))}, "
                   f"worst {_x(q[worst])} ({worst[0]}/{worst[1]}) (goal <= 1.05x)")
    else:
        out.append(f"goal: sum of costs within 5% of CBS: no instance both solve (CBS solves "
                   f"{len(cbs)})")
    res["cbs"] = {"ratios": [[*k, v] for k, v in q.items()], "cbs_solved": len(cbs)}
    return out, res


# main -------------------------------------------------------------------------------

def _ints(text: str) -> tuple[int, ...]:
    return tuple(int(v) for v in text.split(",") if v.strip())


def _maps(text: str) -> tuple[tuple[str, int], ...]:
    return tuple(parse_map(v) for v in text.split(",") if v.strip())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tiny", action="store_true",
                    help="open16 / 2 agents, city48 and maze19 / 4 agents, once: a smoke run")
    ap.add_argument("--maps", type=_maps, metavar="LIST",
                    help="FAMILY+SIZE list (open, city, maze), default "
                         + ",".join(DEFAULT_MAPS))
    ap.add_argument("--agents", type=_ints, metavar="LIST", help="default 2,10,50,200")
    ap.add_argument("--solvers", metavar="LIST",
                    help="default: padlc, padlc-off (if --crowd exists), " + ", ".join(PEERS))
    ap.add_argument("--repeats", type=int, default=None, help="runs per instance (3)")
    ap.add_argument("--budget", type=float, default=5.0, metavar="S",
                    help="no more repeats once a solver's runs on an instance took S s (5)")
    ap.add_argument("--timeout", type=float, default=30.0, metavar="S",
                    help="seconds a peer process may take (30)")
    ap.add_argument("--padlc-timeout", type=float, default=None, metavar="S",
                    help="seconds a padlc process may take (default: --timeout)")
    ap.add_argument("--peer-memory", type=int, default=4096, metavar="MIB",
                    help="address-space limit of a peer process, MiB (4096; 0: none)")
    ap.add_argument("--seed", type=int, default=0, help="instance generator seed (0)")
    ap.add_argument("--keep", type=Path, metavar="DIR",
                    help="write into DIR and keep it (default: a temporary folder)")
    ap.add_argument("--json", type=Path, metavar="FILE", help="also write the results as JSON")
    ap.add_argument("--worker", nargs=3, metavar=("SOLVER", "INSTANCE", "OUT"),
                    help=argparse.SUPPRESS)
    ap.add_argument("--time-limit", type=float, default=30.0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        solver, inst, out = args.worker
        return worker(solver, Path(inst), Path(out), args.time_limit, args.peer_memory)

    crowd = has_crowd_option()
    solvers = (args.solvers.split(",") if args.solvers
               else ["padlc", *(["padlc-off"] if crowd else []), *PEERS])
    unknown = [s for s in solvers if s not in (*PADLC, *PEERS)]
    if unknown or ("padlc-off" in solvers and not crowd):
        raise SystemExit(f"PROBLEM: unknown solver(s) {', '.join(unknown) or 'padlc-off'} "
                         "(padlc-off needs padlc compile --crowd)")
    for mod, pkg in (("pymapf", "pymapf"), ("cbs_mapf", "cbs-mapf")):
        if any(s.startswith(pkg) for s in solvers):
            try:
                __import__(mod)
            except ImportError:
                raise SystemExit(f"PROBLEM: {pkg} is not installed (pip install -e '.[bench]')"
                                 ) from None
    if args.tiny:
        plan = [(*parse_map(spec), (n,)) for spec, n in TINY]
        args.repeats = args.repeats or 1
    else:
        counts = tuple(sorted(args.agents or DEFAULT_AGENTS))
        plan = [(f, s, counts) for f, s in (args.maps or _maps(",".join(DEFAULT_MAPS)))]
        args.repeats = args.repeats or 3
    counts_all = sorted({n for *_, ns in plan for n in ns})

    tmp = None if args.keep else tempfile.TemporaryDirectory(prefix="padlc-mapf-")
    work = args.keep or Path(tmp.name)     # type: ignore[union-attr]
    work.mkdir(parents=True, exist_ok=True)
    env = _env(work)
    rows: list[dict[str, Any]] = []
    problems: list[str] = []
    maps_info: list[dict[str, Any]] = []
    t_all = time.perf_counter()
    load0 = os.getloadavg()
    try:
        warm = warm_up(work, env)
        print(f"  padlc warm-up run: {warm:.1f} s", file=sys.stderr, flush=True)
        for family, size, ns in plan:
            t0 = time.perf_counter()
            m = make_map(family, size, max(ns), args.seed)
            gen_s = time.perf_counter() - t0
            maps_info.append({"map": m.name, "free": m.free_share, "boxes": len(m.rects),
                              "generate_s": gen_s, "lengths": m.lengths})
            print(f"  {m.name}: {m.free_share:.0%} free, {len(m.rects)} boxes, generated in "
                  f"{gen_s:.1f} s", file=sys.stderr, flush=True)
            stopped: dict[str, str] = {}
            for n in ns:
                folder = work / m.name
                write_instance(m, n, folder)
                for solver in solvers:
                    if solver in stopped:
                        rows.append({"map": m.name, "agents": n, "solver": solver,
                                     "status": "skipped", "why": [stopped[solver]],
                                     "times": [], "time": None})
                        continue
                    r = run_solver(solver, m, n, folder, args, env)
                    r["window"] = window(m, n)
                    r["lower_bound"] = sum(m.lengths[:n])
                    rows.append(r)
                    print(f"    {m.name} {n:>4} {solver:<13} {_s(r['time']):>7} s  "
                          f"{r['status']}", file=sys.stderr, flush=True)
                    if r["status"] in ("timeout", "error"):
                        stopped[solver] = f"{r['status']} at {n} agents"
                    if solver in PADLC and r["status"] == "error":
                        problems.append(f"PROBLEM: {solver} on {m.name} / {n} agents: "
                                        f"{r.get('message', '')}")
                        print(problems[-1], file=sys.stderr, flush=True)
    finally:
        if tmp is not None:
            tmp.cleanup()
    load1 = os.getloadavg()
    state = source_state()
    peers = [s for s in solvers if s in PEERS]
    print(f"padlc MAPF benchmark (issue 14): whole processes, wall seconds, medians of up to "
          f"{args.repeats} runs (padlc {state}, python {platform.python_version()}, "
          f"{platform.machine()}, {os.cpu_count()} cores, load {load0[0]:.2f} -> {load1[0]:.2f})")
    print(f"padlc: padlc compile story.padl -o out.pcal --cell {_num(CELL)} "
          f"({'space-time planner on; padlc-off: --crowd off' if crowd else 'no --crowd option'}"
          f"); peers: python bench/mapf.py --worker SOLVER; timeout {args.timeout:g} s, padlc "
          f"{args.padlc_timeout or args.timeout:g} s")
    for info in maps_info:
        print(f"  {info['map']}: {info['free']:.0%} free, {info['boxes']} boxes in the scene, "
              f"longest shortest path {max(info['lengths'])} cells")
    print()
    for line in problems:
        print(line.splitlines()[0])
    print(table(rows))
    print("(length: cells moved, summed; SoC: steps until each agent is at its goal for good, "
          "summed (padlc: -);\n closest: smallest centre distance of two bodies, wall: of a "
          "body centre from a wall, in cells:\n padlc's bodies overlap below 1.00 and touch a "
          "wall below 0.50)")
    print()
    text, med = ratios(rows, peers)
    if peers:
        print(text)
        print()
    text_s, scal = scaling(rows, counts_all)
    print(text_s)
    print()
    lines, goal = goals(rows)
    for line in lines:
        print(line)
    print(f"total {time.perf_counter() - t_all:.0f} s")
    if args.json:
        args.json.write_text(json.dumps({
            "padlc": state, "python": platform.python_version(),
            "platform": platform.platform(), "cores": os.cpu_count(), "load": [load0, load1],
            "crowd_option": crowd, "cell": CELL, "body": [HEIGHT, WIDTH, ARM], "fps": FPS,
            "maps": maps_info, "rows": rows, "ratios": med, "scaling": scal, "goals": goal,
            "problems": problems}, indent=1, default=str), encoding="utf-8")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
