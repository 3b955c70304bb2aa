"""Benchmark: the whole ``padlc STORY -o OUT.pcal`` process on a generated city vs. a peer script.

The city is generated with padlc's own scene code (the helpers of
``padlc.scene.examples``, written with trimesh as ``examples/*.glb`` are):
a square ground plane ``ground`` (terrain) of SIZE x SIZE units, a street
grid whose streets are 20 to 40 units wide (a ring road along the edge too),
city blocks cut into lots, and OBJECTS buildings, boxes (some turned up to 25
degrees) and cylinders, one per lot and one named glTF node each, covering
about 25 % of the ground.  Two square plazas at opposite corners stay empty;
the story walks one character (the paper's body: MIN pose 6) from the centre
of one plaza to the centre of the other::

    scene "city.glb".
    character alice: human, height 30, width 4, arm 10.
    walk, alice, 0, (X0, 0, Z0), target: (X1, 0, Z1).

Everything is seeded (``numpy.random.default_rng([seed, size, objects])``),
so a (size, objects, seed) triple always gives the same bytes.

Per city, two whole processes are timed from outside, in turn, for
``--rounds`` rounds (wall clock, ``time.perf_counter`` around
``subprocess.run``):

* ``padlc``: ``padlc city.padl -o out.pcal``, the console script of this
  virtualenv, *cold* (``PADLC_CACHE`` a new empty folder for every run, so
  the scene is read with trimesh) and *warm* (``PADLC_CACHE`` a folder a
  first run has filled: the scene and the grid come from padlc's caches);
  numba's compiled kernels are on disk in both (compiled once per installation);
* ``peer``: ``python bench/city_peer.py city.glb X0 Z0 X1 Z1 out.txt``, about
  30 lines of trimesh + shapely + scipy + pyastar2d: footprints as convex
  hulls rasterised with ``shapely.contains_xy``, dilated by the MIN pose
  radius (3) with a distance transform, pyastar2d's N = 3 block-and-replan
  loop, the paths written as text.

A round runs cold padlc, the peer, warm padlc; the ratios padlc/peer are
taken round by round (each padlc run against the peer run next to it) and
the table gives their medians, with the median times.  Before timing, one
``padlc ... --explain`` run (also the warm-up, and the one that fills the warm
cache) and one peer run give the paths: the length of padlc's planned path
(the PCAL paths' lengths summed) and how far its end is from the target
(``short``; padlc's own "stops N units short" warning is kept too), and the
moves of the peer's three paths.  ``reached`` says whether padlc's path ends
at the target.

Run from the repository root in the project's virtualenv, with the ``bench``
extra (pyastar2d) installed::

    python bench/city.py [--tiny] [--scaling] [--rounds R] [--scaling-rounds R]
                         [--budget S] [--sizes LIST] [--objects LIST] [--no-table]
                         [--no-cold] [--seed S] [--keep DIR] [--explain] [--json FILE]

The default run is the 1024 x 1024 city with 500 objects (``--rounds``
rounds, default 5) and a scaling table of 256 to 2048 units at 500 objects
and 100 / 1000 objects at 1024 (``--scaling-rounds``, default 3): about 2
minutes on a 2-core machine.  ``--scaling`` crosses every size from 256 to
4096 with 100, 1000 and 10,000 objects (about 13 minutes; a 4096 city takes
10 to 20 s a padlc run); a city stops adding rounds once its rounds took ``--budget`` seconds
(default 60), so the big ones run fewer.  ``--tiny`` runs the 256 / 100 city
once, in under 10 s (a smoke run).  The cities are generated into a
temporary folder (``--keep DIR`` keeps them, with the PCAL and peer output),
and every cache folder the runs use lies inside it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
PEER = HERE / "city_peer.py"
COVERAGE = 0.25
STREET = (20.0, 40.0)           # street widths
HEADLINE = (1024, 500)
DEFAULT_SIZES = (256, 512, 1024, 2048)
DEFAULT_OBJECTS = (100, 1000)
SCALING_SIZES = (256, 512, 1024, 2048, 4096)
SCALING_OBJECTS = (100, 1000, 10000)


# the city ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Building:
    name: str
    shape: str                  # "box" | "cylinder"
    x: float                    # centre of the base
    z: float
    height: float
    sx: float = 0.0             # box extents along its own x and z
    sz: float = 0.0
    yaw: float = 0.0            # degrees about +Y
    radius: float = 0.0         # cylinder

    @property
    def area(self) -> float:
        return self.sx * self.sz if self.shape == "box" else math.pi * self.radius ** 2


@dataclass
class City:
    size: int
    objects: int
    seed: int
    plaza: float
    start: tuple[float, float]
    goal: tuple[float, float]
    buildings: list[Building] = field(default_factory=list)

    @property
    def coverage(self) -> float:
        return sum(b.area for b in self.buildings) / self.size ** 2


Box = tuple[float, float, float, float]     # x0, z0, x1, z1


def _cuts(rng: np.random.Generator, size: float, n: int) -> list[tuple[float, float]]:
    """``n`` blocks along one axis: (lo, hi) between n + 1 streets of 20-40 units
    (the first and the last along the edge of the ground)."""
    widths = rng.uniform(*STREET, n + 1)
    blocks = rng.uniform(0.85, 1.15, n)
    blocks *= (size - widths.sum()) / blocks.sum()
    out, x = [], widths[0]
    for i in range(n):
        out.append((x, x + blocks[i]))
        x += blocks[i] + widths[i + 1]
    return out


def _outside_plazas(block: Box, plaza: float, size: float) -> Box | None:
    """The largest part of a block (a rectangle) clear of the two corner plazas."""
    x0, z0, x1, z1 = block
    if x0 < plaza and z0 < plaza:                       # the (0, 0) plaza
        parts = [(plaza, z0, x1, z1), (x0, plaza, x1, z1)]
    elif x1 > size - plaza and z1 > size - plaza:       # the (size, size) plaza
        parts = [(x0, z0, size - plaza, z1), (x0, z0, x1, size - plaza)]
    else:
        return block
    parts = [p for p in parts if p[2] - p[0] > 20 and p[3] - p[1] > 20]
    return max(parts, key=lambda p: (p[2] - p[0]) * (p[3] - p[1])) if parts else None


def _split(block: Box, k: int) -> list[Box]:
    """``k`` lots filling a block: columns of nearly equal counts, each cut into rows."""
    x0, z0, x1, z1 = block
    cols = min(k, max(1, round(math.sqrt(k * (x1 - x0) / (z1 - z0)))))
    counts = [k // cols + (i < k % cols) for i in range(cols)]
    lw = (x1 - x0) / cols
    lots = []
    for i, n in enumerate(counts):
        ld = (z1 - z0) / n
        lots += [(x0 + i * lw, z0 + j * ld, x0 + (i + 1) * lw, z0 + (j + 1) * ld)
                 for j in range(n)]
    return lots


def layout(size: int, objects: int, seed: int = 0, coverage: float = COVERAGE) -> City:
    """The city's buildings: deterministic for (size, objects, seed)."""
    rng = np.random.default_rng([seed, size, objects])
    plaza = max(48.0, round(0.1 * size))
    city = City(size, objects, seed, plaza, (plaza / 2, plaza / 2),
                (size - plaza / 2, size - plaza / 2))
    # about 5 buildings a block; blocks at least ~70 units wide
    nb = max(1, min(round(math.sqrt(objects / 5)), size // 100))
    xs, zs = _cuts(rng, size, nb), _cuts(rng, size, nb)
    blocks = [b for b in (_outside_plazas((bx0, bz0, bx1, bz1), plaza, size)
                          for bx0, bx1 in xs for bz0, bz1 in zs) if b is not None]
    # the buildings go to the blocks in proportion to their area (largest remainders)
    area = np.array([(x1 - x0) * (z1 - z0) for x0, z0, x1, z1 in blocks])
    share = objects * area / area.sum()
    counts = np.floor(share).astype(int)
    counts[np.argsort(counts - share, kind="stable")[:objects - counts.sum()]] += 1
    lots = np.array([lot for b, k in zip(blocks, counts, strict=True) if k for lot in _split(b, int(k))])
    lw, ld = lots[:, 2] - lots[:, 0], lots[:, 3] - lots[:, 1]
    # one building a lot, covering a share f of it (jittered, at most 64 %); the
    # shares are scaled until the buildings cover ``coverage`` of the ground
    jitter = rng.uniform(0.8, 1.2, objects)
    aspect = rng.uniform(0.9, 1.1, objects)
    is_cyl = rng.random(objects) < 0.3
    yaw = np.where(rng.random(objects) < 0.15, rng.uniform(-25, 25, objects), 0.0)
    yaw[is_cyl] = 0.0
    c, s = np.abs(np.cos(np.radians(yaw))), np.abs(np.sin(np.radians(yaw)))
    height = rng.uniform(8, 60, objects)
    place = rng.random((objects, 2))

    def dims(frac: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        f = np.minimum(frac * jitter, 0.64)
        r = np.minimum(np.sqrt(f * lw * ld / math.pi), 0.45 * np.minimum(lw, ld))
        sx, sz = lw * np.sqrt(f) * aspect, ld * np.sqrt(f) / aspect
        fit = np.minimum.reduce([0.9 * lw / (sx * c + sz * s), 0.9 * ld / (sx * s + sz * c),
                                 np.ones(objects)])         # a turned box stays in its lot
        sx, sz = sx * fit, sz * fit
        return r, sx, sz

    frac = coverage * size * size / (lw * ld).sum()
    for _ in range(20):
        r, sx, sz = dims(frac)
        got = np.where(is_cyl, math.pi * r * r, sx * sz).sum() / size ** 2
        if abs(got - coverage) < 1e-4 or got <= 0:
            break
        frac *= coverage / got
    ex = np.where(is_cyl, r, (sx * c + sz * s) / 2)         # half extents along x, z
    ez = np.where(is_cyl, r, (sx * s + sz * c) / 2)
    cx = lots[:, 0] + ex + place[:, 0] * np.maximum(lw - 2 * ex, 0)
    cz = lots[:, 1] + ez + place[:, 1] * np.maximum(ld - 2 * ez, 0)
    n_box = n_cyl = 0
    for i in range(objects):
        if is_cyl[i]:
            n_cyl += 1
            city.buildings.append(Building(f"tower_{n_cyl:05d}", "cylinder", float(cx[i]),
                                           float(cz[i]), float(height[i]), radius=float(r[i])))
        else:
            n_box += 1
            city.buildings.append(Building(f"block_{n_box:05d}", "box", float(cx[i]),
                                           float(cz[i]), float(height[i]), sx=float(sx[i]),
                                           sz=float(sz[i]), yaw=float(yaw[i])))
    return city


def build_scene(city: City) -> Any:
    """The trimesh scene, with padlc's example-scene helpers: one named node each."""
    import trimesh

    from padlc.scene.examples import _box, _cylinder, _node

    s = trimesh.Scene()
    n = city.size
    _node(s, "ground", _box(n, 0.5, n), (n / 2, -0.5, n / 2), kind="terrain")
    for b in city.buildings:
        mesh = _box(b.sx, b.height, b.sz) if b.shape == "box" else _cylinder(b.radius, b.height)
        _node(s, b.name, mesh, (b.x, 0.0, b.z), b.yaw)
    return s


def _num(x: float) -> str:
    return f"{x:.1f}".rstrip("0").rstrip(".")


def story_text(city: City, scene_file: str = "city.glb") -> str:
    (x0, z0), (x1, z1) = city.start, city.goal
    return (f"# generated by bench/city.py: {city.size} x {city.size} city, "
            f"{len(city.buildings)} objects, seed {city.seed}\n"
            f'scene "{scene_file}".\n'
            "character alice: human, height 30, width 4, arm 10.\n"
            f"walk, alice, 0, ({_num(x0)}, 0, {_num(z0)}), "
            f"target: ({_num(x1)}, 0, {_num(z1)}).\n")


def write_city(folder: Path, size: int, objects: int, seed: int = 0) -> City:
    """``folder/city.glb`` and ``folder/city.padl``."""
    from padlc.fileio import write_bytes

    city = layout(size, objects, seed)
    folder.mkdir(parents=True, exist_ok=True)
    write_bytes(folder / "city.glb", build_scene(city).export(file_type="glb"))
    (folder / "city.padl").write_text(story_text(city), encoding="utf-8")
    return city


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


def _env(cache: Path | None) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PADLC_NO_CACHE", None)
    if cache is not None:
        env["PADLC_CACHE"] = str(cache)
    return env


def _run(cmd: list[str], env: dict[str, str], cwd: Path) -> tuple[float, subprocess.CompletedProcess[str]]:
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=env, cwd=cwd, stdin=subprocess.DEVNULL, capture_output=True,
                       text=True)
    return time.perf_counter() - t0, p


# The start-up floors: what any process pays before its own work, timed the same way.  The
# numba row calls one trivial cached kernel (its cache in the run's folder, filled by a
# first untimed run): numba's first call in a process loads its CPU target (its lowering
# registries, and scipy.linalg for BLAS), whatever the kernel, so no padlc compile that
# runs a numba kernel can finish sooner.
FLOORS = {
    "python + numpy": "import numpy",
    "python + numba kernel": ("import os, numba, numpy\n"
                              "@numba.njit(cache=True)\n"
                              "def f(x):\n    return x.sum()\n"
                              "f(numpy.ones(3))"),
    "peer's imports": "import numpy, pyastar2d, shapely, trimesh, scipy.ndimage",
}


def floors(work: Path, rounds: int) -> dict[str, float]:
    """Median wall seconds of each :data:`FLOORS` snippet as a whole process."""
    folder = work / "floors"
    folder.mkdir(parents=True, exist_ok=True)
    env = {**_env(None), "NUMBA_CACHE_DIR": str(folder / "numba")}
    out = {}
    for name, code in FLOORS.items():
        script = folder / f"{len(out)}.py"
        script.write_text(code + "\n")
        _run([sys.executable, str(script)], env, folder)        # untimed: fills the cache
        times = []
        for _ in range(rounds):
            dt, p = _run([sys.executable, str(script)], env, folder)
            _check(p, name)
            times.append(dt)
        out[name] = statistics.median(times)
    return out


class Problem(Exception):
    """A run that failed: reported, and the benchmark goes on with the next city."""


def _check(p: subprocess.CompletedProcess[str], what: str) -> None:
    if p.returncode != 0:
        tail = "\n".join((p.stdout + p.stderr).strip().splitlines()[-12:])
        raise Problem(f"{what} exited with {p.returncode}:\n{tail}")


def padlc_result(pcal_file: Path, city: City, output: str) -> dict[str, Any]:
    """Length of padlc's planned path, its end's distance from the target, warnings."""
    from padlc import pcal

    doc = pcal.read(str(pcal_file))
    if not doc.paths:
        raise Problem(f"{pcal_file} has no paths")
    length = sum(math.dist((p.start[0], p.start[2]), (p.end[0], p.end[2])) for p in doc.paths)
    end = doc.paths[-1].end
    short = math.dist((end[0], end[2]), city.goal)
    said = [float(m) for m in re.findall(r"stops ([0-9.]+) units short", output)]
    return {"length": length, "short": short, "reached": short < 1.0, "paths": len(doc.paths),
            "said_short": said[0] if said else None,
            "warnings": [ln.strip() for ln in output.splitlines() if "warning" in ln]}


def explain_candidates(output: str) -> list[dict[str, str]]:
    """The candidate table of ``padlc --explain`` (column names from its header)."""
    rows: list[dict[str, str]] = []
    names: list[str] | None = None
    for line in output.splitlines():
        if "A* moves" in line:
            names = re.split(r"\s{2,}", line.strip())
            continue
        cells = line.split()
        if names and cells and cells[0].isdigit():
            row = dict(zip(names, cells, strict=False))
            row["chosen"] = "*" if line.rstrip().endswith("*") else ""
            rows.append(row)
        elif names and rows:
            names = None
    return rows


def peer_result(out_file: Path) -> dict[str, Any]:
    moves = [int(m) for m in re.findall(r"^path \d+: (\d+) moves$", out_file.read_text(),
                                         re.MULTILINE)]
    return {"moves": moves, "reached": bool(moves)}


def bench_city(size: int, objects: int, seed: int, rounds: int, work: Path,
               cold: bool = True, budget: float = 60.0) -> dict[str, Any]:
    folder = work / f"city-{size}-{objects}"
    t0 = time.perf_counter()
    city = write_city(folder, size, objects, seed)
    gen_s = time.perf_counter() - t0
    story, glb = folder / "city.padl", folder / "city.glb"
    ours = [*padlc_command(), story.name, "-o", "out.pcal"]
    peer = [sys.executable, str(PEER), glb.name, *map(_num, (*city.start, *city.goal)),
            "peer.txt"]
    warm_cache = folder / "cache-warm"
    shutil.rmtree(warm_cache, ignore_errors=True)
    # warm-up, paths and the warm cache: one --explain run, one peer run
    _, p = _run([*ours, "--explain"], _env(warm_cache), folder)
    _check(p, "padlc --explain")
    explain = p.stdout + p.stderr
    res_padlc = padlc_result(folder / "out.pcal", city, explain)
    res_padlc["candidates"] = explain_candidates(explain)
    _, p = _run(peer, _env(None), folder)
    _check(p, "peer")
    res_peer = peer_result(folder / "peer.txt")
    times: dict[str, list[float]] = {"cold": [], "warm": [], "peer": []}
    ratios: dict[str, list[float]] = {"cold": [], "warm": []}
    t_rounds = time.perf_counter()
    for i in range(rounds):
        if i and time.perf_counter() - t_rounds > budget:
            break
        if cold:
            with tempfile.TemporaryDirectory(prefix="padlc-cold-") as cache:
                t, p = _run(ours, _env(Path(cache)), folder)
            _check(p, "padlc (cold)")
            times["cold"].append(t)
        t, p = _run(peer, _env(None), folder)
        _check(p, "peer")
        times["peer"].append(t)
        if cold:
            ratios["cold"].append(times["cold"][-1] / t)
        t, p = _run(ours, _env(warm_cache), folder)
        _check(p, "padlc (warm)")
        times["warm"].append(t)
        ratios["warm"].append(t / times["peer"][-1])
    shutil.rmtree(warm_cache, ignore_errors=True)
    med = {k: statistics.median(v) if v else None for k, v in times.items()}
    return {"size": size, "objects": len(city.buildings), "seed": seed,
            "coverage": city.coverage, "plaza": city.plaza, "start": city.start,
            "goal": city.goal, "glb_bytes": glb.stat().st_size, "generate_s": gen_s,
            "rounds": len(times["peer"]), "times": times, "median": med,
            "ratio": {k: statistics.median(v) if v else None for k, v in ratios.items()},
            "padlc": res_padlc, "peer": res_peer, "explain": explain}


# report -----------------------------------------------------------------------------

def _s(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def _x(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}x"


def table(rows: list[dict[str, Any]]) -> str:
    head = (f"{'size':>5} {'objects':>7} {'cover':>5} {'R':>2}  {'padlc cold':>10} "
            f"{'padlc warm':>10} {'peer':>6}  {'cold/peer':>9} {'warm/peer':>9}  "
            f"{'padlc A* moves':<16} {'path':>7} {'short':>7} {'reached':>7}  "
            f"{'peer moves':<16}")
    out = [head, "-" * len(head)]
    for r in rows:
        pa, pe = r["padlc"], r["peer"]
        ours = "/".join(c.get("A* moves", "?") for c in pa["candidates"]) or "?"
        moves = "/".join(map(str, pe["moves"])) or "none"
        out.append(f"{r['size']:>5} {r['objects']:>7} {r['coverage']:>5.1%} {r['rounds']:>2}  "
                   f"{_s(r['median']['cold']):>10} {_s(r['median']['warm']):>10} "
                   f"{_s(r['median']['peer']):>6}  {_x(r['ratio']['cold']):>9} "
                   f"{_x(r['ratio']['warm']):>9}  {ours:<16} {pa['length']:>7.1f} "
                   f"{pa['short']:>7.1f} {'yes' if pa['reached'] else 'NO':>7}  {moves:<16}")
    return "\n".join(out)


def cities(args: argparse.Namespace) -> list[tuple[int, int, int]]:
    """(size, objects, rounds) to run, the headline city first."""
    if args.tiny:
        return [(min(args.sizes or SCALING_SIZES), min(args.objects or SCALING_OBJECTS), 1)]
    out = [(*HEADLINE, args.rounds)]
    if args.no_table:
        return out
    if args.scaling or args.sizes or args.objects:
        sizes = args.sizes or (SCALING_SIZES if args.scaling else DEFAULT_SIZES)
        objs = args.objects or (SCALING_OBJECTS if args.scaling else DEFAULT_OBJECTS)
        grid = [(s, o) for s in sizes for o in objs]
    else:       # a size sweep at the headline's objects, an object sweep at its size
        grid = ([(s, HEADLINE[1]) for s in DEFAULT_SIZES]
                + [(HEADLINE[0], o) for o in DEFAULT_OBJECTS])
    out += [(s, o, args.scaling_rounds) for s, o in grid if (s, o) != HEADLINE]
    return sorted(out, key=lambda t: (t != (*HEADLINE, args.rounds), t[1], t[0]))


def _ints(text: str) -> tuple[int, ...]:
    return tuple(int(v) for v in text.split(",") if v.strip())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tiny", action="store_true",
                    help="the smallest city (256 units, 100 objects) once: a smoke run")
    ap.add_argument("--scaling", action="store_true",
                    help="sizes 256..4096 x objects 100, 1000, 10000 (takes long)")
    ap.add_argument("--sizes", type=_ints, metavar="LIST", help="e.g. 256,512,1024")
    ap.add_argument("--objects", type=_ints, metavar="LIST", help="e.g. 100,1000")
    ap.add_argument("--no-table", action="store_true", help="the headline city only")
    ap.add_argument("--rounds", type=int, default=5, help="rounds on the headline city (5)")
    ap.add_argument("--scaling-rounds", type=int, default=3, help="rounds per table city (3)")
    ap.add_argument("--budget", type=float, default=60.0, metavar="S",
                    help="a city stops adding rounds once its rounds took S seconds (60)")
    ap.add_argument("--no-cold", action="store_true", help="warm padlc runs only")
    ap.add_argument("--seed", type=int, default=0, help="city generator seed (default 0)")
    ap.add_argument("--keep", type=Path, metavar="DIR",
                    help="generate into DIR and keep it (default: a temporary folder)")
    ap.add_argument("--explain", action="store_true", help="print padlc's --explain output")
    ap.add_argument("--json", type=Path, metavar="FILE", help="also write the results as JSON")
    args = ap.parse_args(argv)
    if not PEER.exists():
        raise SystemExit(f"PROBLEM: {PEER} is missing")
    try:
        import pyastar2d  # noqa: F401
    except ImportError:
        raise SystemExit("PROBLEM: pyastar2d is not installed (pip install -e '.[bench]')"
                         ) from None

    todo = cities(args)
    tmp = None if args.keep else tempfile.TemporaryDirectory(prefix="padlc-city-")
    work = args.keep or Path(tmp.name)     # type: ignore[union-attr]
    rows: list[dict[str, Any]] = []
    problems: list[str] = []
    t_all = time.perf_counter()
    load0 = os.getloadavg()
    try:
        for size, objects, rounds in todo:
            print(f"  city {size} x {size}, {objects} objects, {rounds} round(s) ...",
                  file=sys.stderr, flush=True)
            try:
                r = bench_city(size, objects, args.seed, rounds, work,
                               cold=not args.no_cold, budget=args.budget)
            except Problem as exc:
                problems.append(f"PROBLEM: {size} x {size} city, {objects} objects: {exc}")
                print(problems[-1], file=sys.stderr, flush=True)
                continue
            rows.append(r)
            print(f"    padlc cold {_s(r['median']['cold'])} s, warm {_s(r['median']['warm'])}"
                  f" s, peer {_s(r['median']['peer'])} s ({r['rounds']} round(s))",
                  file=sys.stderr, flush=True)
        floor = {} if args.tiny else floors(work, 5)
    finally:
        if tmp is not None:
            tmp.cleanup()
    load1 = os.getloadavg()
    state = source_state()
    print(f"padlc city benchmark: whole processes, wall seconds, medians of R rounds "
          f"(padlc {state}, python {platform.python_version()}, {platform.machine()}, "
          f"{os.cpu_count()} cores, load {load0[0]:.2f} -> {load1[0]:.2f})")
    print(f"padlc: {' '.join(Path(c).name for c in padlc_command())} city.padl -o out.pcal; "
          "peer: python bench/city_peer.py (trimesh + shapely + pyastar2d, N=3)")
    print()
    for line in problems:
        print(line.splitlines()[0])
    if not rows:
        return 1
    print(table(rows))
    print("(padlc A* moves: each candidate of its multi-path A*, from --explain; path: the "
          "PCAL path's length;\n short: its end's distance from the target; peer moves: "
          "pyastar2d's N=3 paths, 4-connected unit moves)")
    print()
    head = rows[0]
    if args.explain:
        for r in rows:
            print(f"--- padlc --explain, {r['size']} / {r['objects']}:\n{r['explain']}")
    pa = head["padlc"]
    label = "headline" if (head["size"], head["objects"]) == HEADLINE else "city"
    print(f"{label}, {head['size']} x {head['size']} city, {head['objects']} objects: "
          f"padlc/peer = {_x(head['ratio']['cold'])} cold (goal <= 1.0x), "
          f"{_x(head['ratio']['warm'])} warm (goal <= 0.5x)")
    verdict = ("reaches the target" if pa["reached"] else
               f"stops {pa['short']:.1f} units short of the target"
               + (f" (its warning says {pa['said_short']:g})" if pa["said_short"] else ""))
    print(f"padlc's path: {pa['length']:.1f} units, {verdict}; "
          f"peer's paths: {', '.join(map(str, head['peer']['moves'])) or 'none'} moves")
    for w in pa["warnings"]:
        print(f"  padlc: {w}")
    if floor:
        peer = head["median"]["peer"]
        print("start-up floors (whole processes, medians): " + ", ".join(
            f"{k} {v:.2f} s" for k, v in floor.items()))
        print(f"  the goals as seconds: cold <= {peer:.2f} s, warm <= {0.5 * peer:.2f} s; "
              f"numba's floor alone is {floor['python + numba kernel'] / peer:.2f}x the peer")
    print(f"total {time.perf_counter() - t_all:.0f} s")
    if args.json:
        args.json.write_text(json.dumps({
            "padlc": state, "python": platform.python_version(),
            "platform": platform.platform(),
            "cores": os.cpu_count(), "load": [load0, load1],
            "rows": rows, "floors": floor, "problems": problems}, indent=1), encoding="utf-8")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
