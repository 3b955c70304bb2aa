"""Benchmark: a mesh scene made ready for planning (loading + walkable-surface model)
against its triangle count, vs. trimesh's own voxelisation of the same scene.

The scenes are generated here, deterministically (``numpy.random.default_rng(
[seed, triangles])``, ``--seed``, default 0), with trimesh and written as GLB
into a temporary folder: a square of SIDE x SIDE metres (``--side``, default
200) of hilly terrain, one node ``ground`` (a height field of k x k quads,
``y = 2 sin(x / 15) cos(z / 20)``, slopes under 8 degrees), and ``B = clamp(T /
500, 2, 400)`` boxes ``box_NNNN`` (2 to 6 m wide, 2 to 8 m tall, turned up to
45 degrees, sunk 0.5 m into the ground, none within 12 m of the centre), k
chosen so that the scene has about T triangles in all (T = 1k, 10k, 100k, 1M;
``--sizes``).

Per scene, each in a fresh subprocess (``python bench/scene_load.py --worker
...``), in turn for ``--rounds`` rounds (default 3):

* ``padlc cold``: ``load_scene(glb)`` then ``build_grid(scene, config, seeds=
  [centre], headroom=1.75)`` with a ``PADLC_CACHE`` folder new for the run:
  trimesh reads the file, padlc names the objects, builds their footprints,
  stores the scene cache entry, then rasterises every triangle into the
  height field of spans, walks it from the centre and computes the clearance
  (the grid the planner searches);
* ``padlc warm``: the same with a ``PADLC_CACHE`` a first run filled: the
  objects and triangles come from the cache (trimesh is not imported), the
  walkable model is built again (it depends on the story's places and the cell
  size, so it is not cached);
* ``trimesh voxels``: ``trimesh.load(glb, force="scene").to_mesh()`` then
  ``mesh.voxelized(pitch=cell).matrix`` (the ``subdivide`` method: the mesh is
  subdivided until every edge is shorter than the pitch and its vertices are
  binned; surface voxels, no walkability, no heights per cell).  trimesh's
  ray casting (one ray per cell) needs ``rtree`` or ``embreex``, which are not
  dependencies; the script uses it (``trimesh rays`` row, one downward ray per
  cell centre through ``mesh.ray.intersects_first``) only when one of them is
  importable.

All at the same cell size (``--cell``, default 0.5 m: a 400 x 400 grid).  The
worker times, in-process with ``time.perf_counter``: ``import`` (padlc's
scene modules, or trimesh), ``load`` (``load_scene``; trimesh's load and
``to_mesh``), ``model`` (``build_grid``; the voxelisation) and ``ready`` (load
+ model); the parent times the whole process (``process``).  numba compiles
the surface kernels on their first call and caches them on disk: all workers
share one temporary ``NUMBA_CACHE_DIR``, filled by a warm-up run that is not
timed (its time is printed as ``numba compile``), so the source tree is not
written to.  The table gives medians; the JSON every run.

The goal in issue 11: a 1M-triangle scene ready in under 5 s cold and under
0.2 s warm (``ready``, in-process).

Run from the repository root in the project's virtualenv::

    python bench/scene_load.py [--tiny] [--sizes LIST] [--rounds R] [--cell C]
                               [--side S] [--seed S] [--no-peer] [--keep DIR]
                               [--json FILE]

``--tiny`` runs the 1k scene once on 40 x 40 m at 1 m cells (a smoke run, a
few seconds).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_SIZES = (1_000, 10_000, 100_000, 1_000_000)
HEIGHT = 1.75                   # the character: headroom of the walkable model
GOAL_COLD, GOAL_WARM = 5.0, 0.2
MODES = ("padlc cold", "padlc warm", "trimesh voxels", "trimesh rays")


# the scenes -------------------------------------------------------------------------

def terrain_y(x: np.ndarray | float, z: np.ndarray | float) -> Any:
    return 2.0 * np.sin(np.asarray(x) / 15.0) * np.cos(np.asarray(z) / 20.0)


def n_boxes(triangles: int) -> int:
    return int(min(max(triangles // 500, 2), 400))


def build_scene(triangles: int, side: float, seed: int) -> Any:
    """A ``trimesh.Scene``: terrain ``ground`` plus boxes, about ``triangles`` in all."""
    import trimesh

    rng = np.random.default_rng([seed, triangles])
    nb = n_boxes(triangles)
    k = max(2, round(math.sqrt(max(triangles - 12 * nb, 8) / 2)))
    xs = np.linspace(0.0, side, k + 1)
    X, Z = np.meshgrid(xs, xs)
    verts = np.column_stack([X.ravel(), terrain_y(X, Z).ravel(), Z.ravel()])
    i = np.arange(k)
    a = (i[:, None] * (k + 1) + i[None, :]).ravel()          # each quad's corner (row, col)
    b, c, d = a + 1, a + k + 1, a + k + 2
    # wound so that the normals point up (+Y)
    faces = np.concatenate([np.column_stack([a, c, b]), np.column_stack([b, c, d])])
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.Trimesh(verts, faces, process=False), node_name="ground",
                       geom_name="ground")
    centre = side / 2
    placed = 0
    while placed < nb:
        x, z = rng.uniform(5, side - 5, 2)
        w, dpt, h = rng.uniform(2, 6), rng.uniform(2, 6), rng.uniform(2, 8)
        yaw = rng.uniform(-45, 45)
        if math.hypot(x - centre, z - centre) < 12 + max(w, dpt):
            continue
        box = trimesh.creation.box(extents=[w, h, dpt])
        T = trimesh.transformations.rotation_matrix(math.radians(yaw), [0, 1, 0])
        T[:3, 3] = [x, float(terrain_y(x, z)) - 0.5 + h / 2, z]
        name = f"box_{placed:04d}"
        scene.add_geometry(box, node_name=name, geom_name=name, transform=T)
        placed += 1
    return scene


def write_scene(folder: Path, triangles: int, side: float, seed: int) -> tuple[Path, int]:
    """The GLB file of the scene of about ``triangles`` and its exact triangle count."""
    path = folder / f"scene_{triangles}.glb"
    scene = build_scene(triangles, side, seed)
    count = sum(len(g.faces) for g in scene.geometry.values())
    path.write_bytes(scene.export(file_type="glb"))
    return path, count


# the workers (in a fresh process each) ----------------------------------------------

def worker_padlc(glb: Path, cell: float, side: float) -> dict[str, Any]:
    t0 = time.perf_counter()
    from dataclasses import replace

    import scipy.ndimage  # noqa: F401   (build_grid's distance transform; a padlc run has it)

    from padlc.config import DEFAULT
    from padlc.scene.grid import build_grid
    from padlc.scene.load import load_scene
    from padlc.scene.surface import walkable
    t1 = time.perf_counter()
    # numba's per-process start: its target context and the cached kernels (the
    # planner's numba search pays the first part in a padlc run anyway)
    tri = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]])
    frozen = tri.copy()
    frozen.flags.writeable = False          # objects' triangles are read-only arrays
    walkable([(frozen, 0), (tri, -1)], 0.0, 0.0, 1.0, (1, 1), 45.0, 0.1, 1.0,
             [(0.2, 0.0, 0.2)])
    t2 = time.perf_counter()
    config = replace(DEFAULT, plan=replace(DEFAULT.plan, cell=cell))
    scene = load_scene(glb, config=config)
    t3 = time.perf_counter()
    c = side / 2
    grid = build_grid(scene, config, seeds=[(c, float(terrain_y(c, c)), c)], headroom=HEIGHT)
    t4 = time.perf_counter()
    free = float(np.mean(~grid.blocked))
    return {"import": t1 - t0, "numba": t2 - t1, "load": t3 - t2, "model": t4 - t3,
            "ready": t4 - t2, "cells": int(grid.blocked.size), "free": free,
            "trimesh_imported": "trimesh" in sys.modules,
            "triangles": sum(len(o.triangles) for o in scene.objects
                             if o.triangles is not None)}


def worker_voxels(glb: Path, cell: float, side: float) -> dict[str, Any]:
    t0 = time.perf_counter()
    import trimesh
    t1 = time.perf_counter()
    mesh = trimesh.load(str(glb), force="scene").to_mesh()
    t2 = time.perf_counter()
    occ = mesh.voxelized(pitch=cell).matrix
    t3 = time.perf_counter()
    return {"import": t1 - t0, "numba": None, "load": t2 - t1, "model": t3 - t2,
            "ready": t3 - t1, "cells": int(occ.shape[0] * occ.shape[2]),
            "voxels": int(occ.sum()), "shape": list(occ.shape),
            "triangles": int(len(mesh.faces))}


def worker_rays(glb: Path, cell: float, side: float) -> dict[str, Any]:
    t0 = time.perf_counter()
    import trimesh
    t1 = time.perf_counter()
    mesh = trimesh.load(str(glb), force="scene").to_mesh()
    t2 = time.perf_counter()
    n = int(round(side / cell))
    cs = (np.arange(n) + 0.5) * cell
    X, Z = np.meshgrid(cs, cs)
    top = float(mesh.bounds[1][1]) + 1.0
    origins = np.column_stack([X.ravel(), np.full(X.size, top), Z.ravel()])
    dirs = np.tile([0.0, -1.0, 0.0], (X.size, 1))
    hit = mesh.ray.intersects_first(origins, dirs)
    t3 = time.perf_counter()
    return {"import": t1 - t0, "numba": None, "load": t2 - t1, "model": t3 - t2,
            "ready": t3 - t1, "cells": int(X.size), "hits": int(np.sum(hit >= 0)),
            "triangles": int(len(mesh.faces))}


WORKERS = {"padlc": worker_padlc, "voxels": worker_voxels, "rays": worker_rays}


def rays_available() -> bool:
    import importlib.util

    return any(importlib.util.find_spec(m) is not None for m in ("embreex", "rtree"))


# running ----------------------------------------------------------------------------

class Problem(Exception):
    """A run that failed: reported, and the benchmark goes on."""


def source_state() -> str:
    try:
        p = subprocess.run(["git", "-C", str(HERE), "describe", "--always", "--dirty"],
                           capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "?"
    return p.stdout.strip() or "?"


def run_worker(kind: str, glb: Path, cell: float, side: float, env: dict[str, str]
               ) -> dict[str, Any]:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", kind, str(glb),
           "--cell", str(cell), "--side", str(side)]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=env, cwd=HERE.parent, stdin=subprocess.DEVNULL,
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        tail = "\n".join((p.stdout + p.stderr).strip().splitlines()[-12:])
        raise Problem(f"{kind} worker exited with {p.returncode}:\n{tail}")
    out: dict[str, Any] = json.loads(p.stdout.strip().splitlines()[-1])
    out["process"] = wall
    return out


def bench_scene(glb: Path, triangles: int, cell: float, side: float, rounds: int,
                work: Path, base_env: dict[str, str], rays: bool, peer: bool = True
                ) -> dict[str, Any]:
    warm_cache = work / f"cache-warm-{triangles}"
    runs: dict[str, list[dict[str, Any]]] = {m: [] for m in MODES}
    # fill the warm cache (not timed)
    run_worker("padlc", glb, cell, side, dict(base_env, PADLC_CACHE=str(warm_cache)))
    for r in range(rounds):
        cold = work / f"cache-cold-{triangles}-{r}"
        runs["padlc cold"].append(run_worker("padlc", glb, cell, side,
                                             dict(base_env, PADLC_CACHE=str(cold))))
        if peer:
            runs["trimesh voxels"].append(run_worker("voxels", glb, cell, side, base_env))
        if rays and peer:
            runs["trimesh rays"].append(run_worker("rays", glb, cell, side, base_env))
        runs["padlc warm"].append(run_worker("padlc", glb, cell, side,
                                             dict(base_env, PADLC_CACHE=str(warm_cache))))
    med = {m: {k: (statistics.median(run[k] for run in rs) if rs[0][k] is not None else None)
               for k in ("import", "numba", "load", "model", "ready", "process")}
           for m, rs in runs.items() if rs}
    problems = []
    if any(run["trimesh_imported"] for run in runs["padlc warm"]):
        problems.append("PROBLEM: a warm padlc run imported trimesh (the cache missed)")
    first = runs["padlc cold"][0]
    return {"triangles": triangles, "cells": first["cells"], "free": first["free"],
            "rounds": rounds, "median": med, "runs": runs, "problems": problems,
            "voxels": runs["trimesh voxels"][0].get("voxels") if peer else None,
            "voxel_shape": runs["trimesh voxels"][0].get("shape") if peer else None}


def _s(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def table(rows: list[dict[str, Any]]) -> str:
    head = (f"{'triangles':>9} {'cells':>7} {'mode':<15} {'import s':>8} {'numba s':>7} "
            f"{'load s':>7} {'model s':>7} {'ready s':>7} {'process s':>9}")
    out = [head, "-" * len(head)]
    for r in rows:
        for m in MODES:
            if m not in r["median"]:
                continue
            t = r["median"][m]
            out.append(f"{r['triangles']:>9,} {r['cells']:>7,} {m:<15} {_s(t['import']):>8} "
                       f"{_s(t['numba']):>7} {_s(t['load']):>7} {_s(t['model']):>7} "
                       f"{_s(t['ready']):>7} {_s(t['process']):>9}")
    return "\n".join(out)


def ratios(rows: list[dict[str, Any]]) -> list[str]:
    out = []
    for r in rows:
        m = r["median"]
        if "trimesh voxels" not in m:
            continue
        vox = m["trimesh voxels"]
        line = (f"{r['triangles']:>9,} triangles: padlc cold / trimesh voxels = "
                f"{m['padlc cold']['ready'] / vox['ready']:.2f}x ready, "
                f"{m['padlc cold']['process'] / vox['process']:.2f}x process; "
                f"warm / voxels = {m['padlc warm']['ready'] / vox['ready']:.3f}x ready, "
                f"{m['padlc warm']['process'] / vox['process']:.2f}x process")
        out.append(line)
    return out


def _ints(text: str) -> tuple[int, ...]:
    return tuple(int(float(v)) for v in text.replace("k", "e3").replace("M", "e6").split(",")
                 if v.strip())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tiny", action="store_true", help="the 1k scene once: a smoke run")
    ap.add_argument("--sizes", type=_ints, metavar="LIST",
                    help="triangle counts, e.g. 1k,10k,100k,1M (the default)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds per scene (3)")
    ap.add_argument("--cell", type=float, default=None,
                    help="cell size and voxel pitch (0.5; --tiny: 1)")
    ap.add_argument("--side", type=float, default=None,
                    help="scene side in metres (200; --tiny: 40)")
    ap.add_argument("--seed", type=int, default=0, help="scene generator seed (0)")
    ap.add_argument("--no-peer", action="store_true",
                    help="padlc only (trimesh's voxelisation takes over a minute at 1M)")
    ap.add_argument("--keep", type=Path, metavar="DIR",
                    help="generate into DIR and keep it (default: a temporary folder)")
    ap.add_argument("--json", type=Path, metavar="FILE", help="also write the results as JSON")
    ap.add_argument("--worker", nargs=2, metavar=("KIND", "GLB"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    args.cell = args.cell or (1.0 if args.tiny else 0.5)
    args.side = args.side or (40.0 if args.tiny else 200.0)
    if args.worker:
        kind, glb = args.worker
        print(json.dumps(WORKERS[kind](Path(glb), args.cell, args.side)))
        return 0

    sizes = (min(args.sizes or DEFAULT_SIZES),) if args.tiny else (args.sizes or DEFAULT_SIZES)
    rounds = 1 if args.tiny else args.rounds
    rays = rays_available()
    tmp = None if args.keep else tempfile.TemporaryDirectory(prefix="padlc-scene-load-")
    work = args.keep or Path(tmp.name)     # type: ignore[union-attr]
    work.mkdir(parents=True, exist_ok=True)
    base_env = dict(os.environ, NUMBA_CACHE_DIR=str(work / "numba"))
    base_env.pop("PADLC_NO_CACHE", None)
    rows: list[dict[str, Any]] = []
    problems: list[str] = []
    t_all = time.perf_counter()
    load0 = os.getloadavg()
    try:
        scenes = []
        for t in sizes:
            print(f"  generating a scene of about {t:,} triangles ...", file=sys.stderr,
                  flush=True)
            scenes.append(write_scene(work, t, args.side, args.seed))
        # numba's compile of the surface kernels, once (empty NUMBA_CACHE_DIR)
        compile_run = run_worker("padlc", scenes[0][0], args.cell, args.side,
                                 dict(base_env, PADLC_CACHE=str(work / "cache-compile")))
        for glb, count in scenes:
            print(f"  {count:,} triangles, {rounds} round(s) ...", file=sys.stderr, flush=True)
            try:
                r = bench_scene(glb, count, args.cell, args.side, rounds, work, base_env, rays,
                                not args.no_peer)
            except Problem as exc:
                problems.append(f"PROBLEM: {count:,} triangles: {exc}")
                print(problems[-1], file=sys.stderr, flush=True)
                continue
            problems += r["problems"]
            rows.append(r)
    finally:
        if tmp is not None:
            tmp.cleanup()
    load1 = os.getloadavg()
    state = source_state()
    print(f"padlc scene-load benchmark: wall seconds, medians of R rounds, each run a fresh "
          f"process (padlc {state}, python {platform.python_version()}, {platform.machine()}, "
          f"{os.cpu_count()} cores, load {load0[0]:.2f} -> {load1[0]:.2f})")
    print(f"scenes: {args.side:g} x {args.side:g} m terrain + boxes, cell {args.cell:g} m; "
          f"numba compile (first run, empty cache): {compile_run['numba']:.2f} s"
          + ("" if rays else "; trimesh rays: skipped (neither rtree nor embreex installed)"))
    print()
    for line in problems:
        print(line.splitlines()[0])
    if not rows:
        return 1
    print(table(rows))
    print("(import: padlc's scene modules and scipy.ndimage, or trimesh; numba: numba's start "
          "in the process, the cached\n kernels' load; load: load_scene, or trimesh.load + "
          "to_mesh; model: build_grid, or voxelized(pitch).matrix;\n ready: load + model; "
          "process: the whole subprocess, from outside)")
    print()
    for line in ratios(rows):
        print(line)
    big = max(rows, key=lambda r: r["triangles"])
    m = big["median"]
    print(f"goal, {big['triangles']:,} triangles: ready {m['padlc cold']['ready']:.2f} s cold "
          f"(goal < {GOAL_COLD:g} s), {m['padlc warm']['ready']:.3f} s warm "
          f"(goal < {GOAL_WARM:g} s)")
    print(f"total {time.perf_counter() - t_all:.0f} s")
    if args.json:
        args.json.write_text(json.dumps({
            "padlc": state, "python": platform.python_version(),
            "platform": platform.platform(), "cores": os.cpu_count(),
            "load": [load0, load1], "cell": args.cell, "side": args.side,
            "numba_compile": compile_run, "rows": rows, "problems": problems}, indent=1),
            encoding="utf-8")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
