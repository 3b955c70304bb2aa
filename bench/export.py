"""Benchmark: writing a rendered shot as glTF (GLB) and as USD, against writing its BVH files.

The shot (issue 15's size): ``--subjects`` (default 2) characters walking zig-zags for
``--frames`` frames (default 3,000, 100 s at 30 fps), rendered once with padlc's
built-in clip library, in a scene of ``--objects`` objects (default 500: a ground
box, then boxes and 64-sided cylinders in turn on a grid, sizes and turns from
``numpy.random.default_rng(0)``), written as a TOML scene and loaded by
``padlc.scene.load.load_scene`` as ``padlc render`` loads one.

Timed, each ``--repeats`` times (default 5) into one temporary folder after one
untimed run, wall-clock (``time.perf_counter``), after a ``gc.collect()``:

* ``bvh``: ``pipeline.write_rendering`` -- what ``padlc render -o OUT.bvh`` writes: a
  BVH file and its sidecar per subject (the reference: no scene, no body, no material);
* ``glb``: ``padlc.export.write_gltf`` to ``shot.glb`` (scene meshes with their normals,
  skinned bodies, animation), and ``glb build``, its in-memory part (``build_gltf``);
* ``usdc``, ``usda``: ``padlc.export.write_usd`` to ``shot.usdc`` (binary crate) and
  ``shot.usda`` (text), and ``usd build``, the in-memory stage (``build_usd``).

Every write goes through padlc's atomic writer (a temporary file beside the target,
fsync, rename), as the CLI's do.  The table gives the median and the minimum per
row, the file size, and the ratio of the median to the BVH write's; the goal (issue
15): GLB and USD within 3x of the BVH write.

Run from the repository root in the project's virtualenv::

    python bench/export.py [--tiny] [--frames F] [--subjects S] [--objects N]
                           [--repeats R] [--json FILE]

``--tiny``: 2 subjects, 90 frames, 20 objects, one repeat (a smoke run, seconds).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from padlc import pipeline
from padlc.fileio import write_text
from padlc.model import Body
from padlc.pcal import Document, Subject
from padlc.pcal import Path as PcalPath
from padlc.scene.load import load_scene

FPS = 30.0
LEG, FRAMES_PER_LEG = 20.0, 25           # zig-zag legs of 20 units, 25 frames each
GOAL_RATIO = 3.0
SPACING = 40.0                           # grid pitch of the scene's objects


def zigzag_document(subjects: int, frames: int) -> Document:
    """``subjects`` walkers, each on a zig-zag of its own, ``frames`` frames long."""
    subs, paths = [], []
    for s in range(subjects):
        subs.append(Subject(s + 1, f"walker{s + 1}", Body("human", 30.0, 4.0, 10.0)))
        x, z = 0.0, 60.0 * s
        for k in range(math.ceil(frames / FRAMES_PER_LEG)):
            a = math.radians(45.0 if k % 2 == 0 else -45.0)
            nx, nz = x + LEG * math.cos(a), z + LEG * math.sin(a)
            end = min((k + 1) * FRAMES_PER_LEG, frames) - 1
            paths.append(PcalPath(s + 1, (x, 0.0, z), (nx, 0.0, nz), k * FRAMES_PER_LEG, end,
                                  "walk", (("statement", float(s + 1)),)))
            x, z = nx, nz
    return Document(FPS, tuple(subs), tuple(paths), "zigzag", 0)


def scene_toml(objects: int, seed: int = 0) -> str:
    """A TOML scene: a ground box and ``objects - 1`` boxes and cylinders on a grid."""
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(max(objects - 1, 1)))
    extent = side * SPACING
    out = ['[scene]\nversion = 1\nname = "bench"\n',
           f'[[object]]\nname = "ground"\nshape = "box"\nsize = [{extent}, 1, {extent}]\n'
           f'position = [{extent / 2}, -1, {extent / 2}]\nkind = "terrain"\n']
    for i in range(objects - 1):
        x, z = (i % side + 0.5) * SPACING, (i // side + 0.5) * SPACING
        h = float(rng.uniform(5, 40))
        if i % 2 == 0:
            w, d, yaw = rng.uniform(4, 20), rng.uniform(4, 20), rng.uniform(0, 90)
            shape = f'shape = "box"\nsize = [{w:.3f}, {h:.3f}, {d:.3f}]\nyaw = {yaw:.2f}\n'
        else:
            shape = f'shape = "cylinder"\nradius = {rng.uniform(2, 8):.3f}\nheight = {h:.3f}\n'
        out.append(f'[[object]]\nname = "obj{i:04d}"\n{shape}position = [{x}, 0, {z}]\n'
                   'kind = "obstacle"\n')
    return "\n".join(out)


def timed(fn: Callable[[], Any], repeats: int) -> list[float]:
    """``repeats`` wall-clock times of ``fn()``, after one untimed run (imports, usd-core's
    plugin registry, numpy's first calls)."""
    fn()
    times = []
    for _ in range(repeats):
        gc.collect()
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return times


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--subjects", type=int, default=2)
    ap.add_argument("--objects", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--tiny", action="store_true", help="a smoke run: 90 frames, 20 objects")
    ap.add_argument("--json", metavar="FILE", default=None)
    args = ap.parse_args(argv)
    if args.tiny:
        args.frames, args.subjects, args.objects, args.repeats = 90, 2, 20, 1

    from padlc.export import build_gltf, build_usd, write_gltf, write_usd

    with tempfile.TemporaryDirectory(prefix="padlc-bench-export-") as tmp_name:
        tmp = Path(tmp_name)
        (tmp / "bench.toml").write_text(scene_toml(args.objects), encoding="utf-8")
        t = time.perf_counter()
        scene = load_scene(tmp / "bench.toml")
        doc = zigzag_document(args.subjects, args.frames)
        rendering = pipeline.render_document(doc, cache=False)
        setup = time.perf_counter() - t
        motions = rendering.motions
        joints = motions[0][1].skeleton.size
        print(f"shot: {args.subjects} subjects x {args.frames} frames ({joints} joints), "
              f"{len(scene.objects)} scene objects; rendered in {setup:.1f} s; "
              f"median of {args.repeats}")
        bvh_paths = {name: tmp / f"shot_{name}.bvh" for name, _ in motions}
        cases: list[tuple[str, Callable[[], Any], list[Path]]] = [
            ("bvh", lambda: pipeline.write_rendering(rendering, bvh_paths),
             [*bvh_paths.values(), *(pipeline.sidecar_path(p) for p in bvh_paths.values())]),
            ("glb build", lambda: build_gltf(doc, motions, scene), []),
            ("glb", lambda: write_gltf(tmp / "shot.glb", doc, motions, scene), [tmp / "shot.glb"]),
            ("usd build", lambda: build_usd(doc, motions, scene), []),
            ("usdc", lambda: write_usd(tmp / "shot.usdc", doc, motions, scene),
             [tmp / "shot.usdc"]),
            ("usda", lambda: write_usd(tmp / "shot.usda", doc, motions, scene),
             [tmp / "shot.usda"]),
        ]
        rows: dict[str, dict[str, Any]] = {}
        for what, fn, files in cases:
            times = timed(fn, args.repeats)
            rows[what] = {"median_s": statistics.median(times), "min_s": min(times),
                          "runs_s": times, "bytes": sum(p.stat().st_size for p in files)}
    base = rows["bvh"]["median_s"]
    print(f"\n{'format':<12}{'median ms':>11}{'min ms':>10}{'MB':>9}{'x BVH':>9}")
    print("-" * 51)
    for what, r in rows.items():
        r["ratio"] = r["median_s"] / base
        size = f"{r['bytes'] / 1e6:.2f}" if r["bytes"] else "-"
        print(f"{what:<12}{r['median_s'] * 1e3:>11.1f}{r['min_s'] * 1e3:>10.1f}{size:>9}"
              f"{r['ratio']:>8.2f}x")
    verdict = ", ".join(f"{w} {rows[w]['ratio']:.2f}x "
                        f"{'ok' if rows[w]['ratio'] <= GOAL_RATIO else 'OVER'}"
                        for w in ("glb", "usdc", "usda"))
    print(f"\ngoal (issue 15): within {GOAL_RATIO:g}x of the BVH write: {verdict}")
    if args.json:
        write_text(args.json, json.dumps({
            "frames": args.frames, "subjects": args.subjects, "objects": len(scene.objects),
            "joints": joints, "repeats": args.repeats, "goal_ratio": GOAL_RATIO,
            "python": platform.python_version(), "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
