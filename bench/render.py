"""Benchmark: padlc's render stage -- clip database, motion graph, synthesis.

In one run this measures, on real BVH clips (the CMU set, 120 fps):

1. **Database build against the number of clips** N (default 37 = the real
   set, 100, 300, 1000).  The clips are copied, cycled, into action
   sub-folders of a temporary folder; copy round r of a file gets r blank
   lines appended (padlc's BVH reader ignores blank lines), so every copy has
   its own bytes and its own entry in padlc's content-keyed clip cache.  Per N:
   ``load_database`` with an empty cache (``PADLC_CACHE`` pointing at a fresh
   temporary folder: parse, normalise and write the cache) and with the warm
   cache, ``windows(db, 10)``, ``cost_matrix(db)`` (the paper's Eq. 5),
   ``cost_matrix(db, method="kovar")`` and ``build_graph(db)``, and the scaling
   exponent log(t2/t1) / log(N2/N1) between consecutive N.  The goal: the
   transition matrix grows no worse than the number of clip pairs (exponent
   <= 2).
2. **A per-pair Python loop** computing the same Eq. 5 cost from the same
   ``windows(db, 10)``: ``for i: for j:`` one numpy expression per pair
   (``loop: pair``), and the way fairmotion builds its motion graph, a Python
   loop over pairs, frame pairs and joints (``loop: joint``).  Each must equal
   ``cost_matrix`` (``np.allclose``); the ratio loop / ``cost_matrix`` is the
   speed-up of the vectorised code (goal >= 50x).  A loop runs where its
   predicted time is under a limit; beyond, its time is extrapolated by N^2.
3. **Synthesis**: ``render`` (path following on the motion graph, no I/O) of
   the example story ``examples/village.padl`` (planned through the API) and
   of a generated 60-second zig-zag walk at 30 fps (1800 frames, 72 paths of
   20 units), with the real database loaded and its graph built beforehand;
   output frames per second and the ratio to real time (animation seconds /
   wall seconds, goal >= 100x), and ``dumps_bvh`` of the result; each document
   by both synthesis methods (``RenderConfig.synthesis``: the motion graph and
   motion matching), with their source switches and the share of the moving
   frames played within the 0.8-1.25x band.

Times are wall-clock (``time.perf_counter``), medians of ``--repeats`` runs
(a cell stops adding runs once its runs took ``--budget`` seconds, at least
one run).  Everything is written under one temporary folder, deleted at the
end; nothing is written into the source tree or the user's padlc cache.

Run from the repository root in the project's virtualenv::

    python bench/render.py [--quick] [--repeats R] [--sizes 37,100,300,1000]
                           [--clips DIR] [--budget S] [--profile] [--json FILE]
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import io
import json
import math
import os
import platform
import pstats
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from padlc.config import RenderConfig
from padlc.model import Body
from padlc.motion.bvh import dumps_bvh
from padlc.motion.database import ClipDatabase, load_database
from padlc.motion.graph import build_graph, cost_matrix, windows
from padlc.motion.render import prepare, render
from padlc.pcal import Document, Subject
from padlc.pcal import Path as PcalPath

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CLIPS = os.environ.get("PADLC_BENCH_CLIPS", "/work/shared/mocap/cmu")
SIZES = (37, 100, 300, 1000)
QUICK_SIZES = (37, 100, 300)
K = 10                                   # Eq. 5 window, padlc's default
GOAL_EXPONENT = 2.0
GOAL_SPEEDUP = 50.0
GOAL_REALTIME = 100.0
METHODS = ("graph", "matching")          # RenderConfig.synthesis, each timed
BAND = (0.8, 1.25)                       # issue 13's playback-rate band
ZIGZAG_SECONDS, ZIGZAG_FPS, ZIGZAG_FRAMES_PER_PATH, ZIGZAG_LEG = 60, 30, 25, 20.0


# input ------------------------------------------------------------------------

def source_clips(folder: Path) -> list[tuple[str, Path]]:
    """(action, file) of every clip of a database folder laid out by action."""
    out = []
    for p in sorted(folder.rglob("*.bvh")):
        rel = p.relative_to(folder)
        out.append((rel.parts[0] if len(rel.parts) > 1 else "clip", p))
    if not out:
        raise SystemExit(f"no BVH clips under {folder}")
    return out


def make_copies(clips: list[tuple[str, Path]], dest: Path, n: int) -> int:
    """``n`` clips in ``dest/<action>/``, the real ones cycled; copy round r of a
    file ends in r extra blank lines, so all ``n`` files differ.  Returns bytes."""
    data = [(action, p.stem, p.read_bytes()) for action, p in clips]
    total = 0
    for i in range(n):
        action, stem, raw = data[i % len(data)]
        r = i // len(data)
        (dest / action).mkdir(parents=True, exist_ok=True)
        blob = raw + b"\n" * r
        (dest / action / f"{stem}_{r:03d}.bvh").write_bytes(blob)
        total += len(blob)
    return total


def zigzag_document() -> Document:
    """One subject walking a zig-zag polyline for 60 s at 30 fps (one statement)."""
    frames = ZIGZAG_SECONDS * ZIGZAG_FPS
    per = ZIGZAG_FRAMES_PER_PATH
    paths = []
    x = z = 0.0
    for k in range(frames // per):
        a = math.radians(45.0 if k % 2 == 0 else -45.0)
        nx, nz = x + ZIGZAG_LEG * math.cos(a), z + ZIGZAG_LEG * math.sin(a)
        paths.append(PcalPath(1, (x, 0.0, z), (nx, 0.0, nz), k * per, (k + 1) * per - 1,
                              "walk", (("statement", 1.0),)))
        x, z = nx, nz
    subject = Subject(1, "walker", Body("human", 30.0, 4.0, 10.0))
    return Document(float(ZIGZAG_FPS), (subject,), tuple(paths), "zigzag", 0)


def moving_rates(doc: Document, results: list[tuple[str, Any]]) -> np.ndarray:
    """The playback rates (``SynthMotion.rates``) of every subject's frames on walk and
    run paths that go somewhere."""
    out = []
    for name, m in results:
        sid = doc.subject(name).id
        frames = sorted({f for p in doc.paths if p.subject == sid and p.action in ("walk", "run")
                         and tuple(p.start) != tuple(p.end)
                         for f in range(p.start_frame, p.end_frame + 1)})
        if m.rates is not None and frames:
            out.append(m.rates[frames])
    return np.concatenate(out) if out else np.zeros(0)


# the loops Eq. 5 is compared with -------------------------------------------------

def cost_loop_pair(db: ClipDatabase, k: int = K) -> np.ndarray:
    """Eq. 5 for every pair, a Python loop over pairs, one numpy expression each."""
    ws, we = windows(db, k)
    n = len(ws)
    out = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            out[i, j] = np.linalg.norm(we[i] - ws[j], axis=-1).sum(axis=-1).mean()
    return out


def cost_loop_joint(db: ClipDatabase, k: int = K) -> np.ndarray:
    """Eq. 5 the way fairmotion's motion graph compares nodes: Python loops over
    pairs, then frame pairs, then joints (numpy per joint)."""
    ws, we = windows(db, k)
    n, _, jn, _ = ws.shape
    out = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            total = 0.0
            for f in range(k):
                a, b = we[i, f], ws[j, f]
                for q in range(jn):
                    d = a[q] - b[q]
                    total += math.sqrt(float(np.dot(d, d)))
            out[i, j] = total / k
    return out


LOOPS: dict[str, Callable[[ClipDatabase], np.ndarray]] = {
    "pair": cost_loop_pair, "joint": cost_loop_joint}


# measuring --------------------------------------------------------------------

def timed(fn: Callable[[], Any], repeats: int, budget: float,
          setup: Callable[[], None] | None = None) -> tuple[list[float], Any]:
    """Wall times (ms) of up to ``repeats`` calls, stopping once the calls took
    ``budget`` seconds (at least one); also the last call's result."""
    times: list[float] = []
    last: Any = None
    spent = 0.0
    for _ in range(repeats):
        if setup is not None:
            setup()
        last = None                      # free the previous result first
        gc.collect()
        t0 = time.perf_counter()
        last = fn()
        t = time.perf_counter() - t0
        times.append(t * 1000.0)
        spent += t
        if spent >= budget:
            break
    return times, last


def cell(times: list[float]) -> dict[str, Any]:
    return {"median_ms": statistics.median(times), "min_ms": min(times), "runs": len(times),
            "times_ms": times}


def exponent(n1: int, t1: float, n2: int, t2: float) -> float:
    return math.log(t2 / t1) / math.log(n2 / n1)


def profile_top(fn: Callable[[], Any], lines: int = 12) -> str:
    pr = cProfile.Profile()
    pr.enable()
    fn()
    pr.disable()
    buf = io.StringIO()
    pstats.Stats(pr, stream=buf).strip_dirs().sort_stats("tottime").print_stats(lines)
    text = buf.getvalue()
    start = text.find("   ncalls")
    head = [ln for ln in text[:start].splitlines() if "function calls" in ln]
    return "\n".join(head + [text[start:].rstrip()])


class Caches:
    """Fresh, empty padlc caches (``PADLC_CACHE``) under the run's folder."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.current: Path | None = None
        self.count = 0

    def fresh(self) -> None:
        self.drop()
        self.count += 1
        self.current = self.root / f"cache{self.count}"
        self.current.mkdir()
        os.environ["PADLC_CACHE"] = str(self.current)

    def entries(self) -> int:
        assert self.current is not None
        return len(list((self.current / "padlc" / "clips").glob("*.npz")))

    def drop(self) -> None:
        if self.current is not None:
            shutil.rmtree(self.current, ignore_errors=True)
            self.current = None


def warm_up(clips: list[tuple[str, Path]], tmp: Path, caches: Caches) -> None:
    """Import and run every measured code path once on a tiny database."""
    folder = tmp / "warmup"
    make_copies(clips[:3], folder, 3)
    caches.fresh()
    db = load_database(folder, min_frames=K)
    db = load_database(folder, min_frames=K)
    for fn in (cost_matrix, lambda d: cost_matrix(d, method="kovar"), build_graph,
               cost_loop_pair, cost_loop_joint):
        fn(db)
    caches.drop()
    shutil.rmtree(folder)


def run_sizes(args: argparse.Namespace, clips: list[tuple[str, Path]], tmp: Path,
              caches: Caches) -> tuple[list[dict[str, Any]], dict[str, str]]:
    rows: list[dict[str, Any]] = []
    profiles: dict[str, str] = {}
    last_loop: dict[str, tuple[int, float]] = {}     # loop -> (N, median s) of its last run
    limits = {"pair": args.loop_limit, "joint": args.joint_loop_limit}
    for n in args.sizes:
        t_start = time.perf_counter()
        folder = tmp / f"db{n}"
        size = make_copies(clips, folder, n)
        row: dict[str, Any] = {"n": n, "bytes": size}
        try:
            # (a) cold: a fresh, empty cache for every run
            ts, db = timed(lambda f=folder: load_database(f, min_frames=K), args.repeats,
                           args.budget, setup=caches.fresh)
            row["cold"] = cell(ts)
            row["cache_entries"] = caches.entries()
            row["clips"] = len(db.clips)
            row["frames"] = sum(c.frames for c in db.clips)
            row["warnings"] = [d.message for d in db.warnings]
            if row["clips"] != n or row["cache_entries"] != n or db.warnings:
                row.setdefault("problems", []).append(
                    f"expected {n} clips and cache entries, got {row['clips']} clips, "
                    f"{row['cache_entries']} cache entries, {len(db.warnings)} warnings")
            db = None
            # (b) warm: the cache the last cold run filled
            ts, db = timed(lambda f=folder: load_database(f, min_frames=K), args.repeats,
                           args.budget)
            row["warm"] = cell(ts)
            # (c), (d) the windows, both transition matrices, the graph
            ts, _ = timed(lambda d=db: windows(d, K), args.repeats, args.budget)
            row["windows"] = cell(ts)
            ts, paper = timed(lambda d=db: cost_matrix(d, K), args.repeats, args.budget)
            row["paper"] = cell(ts)
            ts, _ = timed(lambda d=db: cost_matrix(d, K, method="kovar"), args.repeats,
                         args.budget)
            row["kovar"] = cell(ts)
            ts, graph = timed(lambda d=db: build_graph(d, K), args.repeats, args.budget)
            row["graph"] = cell(ts)
            row["edges"] = int(graph.edges.sum())
            graph = None
            # 2. the loops
            row["loops"] = {}
            for name, loop in LOOPS.items():
                prev = last_loop.get(name)
                predicted = prev[1] * (n / prev[0]) ** 2 if prev else 0.0
                if n > args.loop_max or predicted > limits[name]:
                    why = f"N > {args.loop_max}" if n > args.loop_max else \
                        f"predicted {predicted:.0f} s > {limits[name]:g} s"
                    row["loops"][name] = {"skipped": why}
                    continue
                ts, out = timed(lambda lp=loop, d=db: lp(d), args.repeats, args.budget)
                ok = bool(np.allclose(out, paper, rtol=1e-9, atol=1e-9))
                err = float(np.max(np.abs(out - paper)))
                row["loops"][name] = {**cell(ts), "allclose": ok, "max_abs_diff": err}
                if not ok:
                    row.setdefault("problems", []).append(
                        f"loop: {name} differs from cost_matrix (max |diff| {err:.3g})")
                last_loop[name] = (n, statistics.median(ts) / 1000.0)
            if args.profile and n == args.sizes[0]:
                caches.fresh()
                profiles[f"cold load_database, N={n}"] = profile_top(
                    lambda f=folder: load_database(f, min_frames=K))
            if args.profile and n == args.sizes[-1]:
                profiles[f"cost_matrix (paper), N={n}"] = profile_top(
                    lambda d=db: cost_matrix(d))
            db = paper = None
        finally:
            caches.drop()
            shutil.rmtree(folder, ignore_errors=True)
        row["wall_s"] = time.perf_counter() - t_start
        rows.append(row)
        print(f"  N={n}: {row['wall_s']:.0f} s", file=sys.stderr, flush=True)
    # extrapolations of the loops, by N^2 from their largest measured N
    for name in LOOPS:
        if name not in last_loop:
            continue
        n0, t0 = last_loop[name]
        for row in rows:
            r = row["loops"][name]
            if "skipped" in r:
                r["extrapolated_ms"] = t0 * 1000.0 * (row["n"] / n0) ** 2
                r["extrapolated_from"] = n0
    return rows, profiles


def run_synthesis(args: argparse.Namespace, clips_folder: Path, caches: Caches
                  ) -> dict[str, Any]:
    from padlc.padl import read_story
    from padlc.plan import plan_story

    caches.fresh()
    load_database(clips_folder, min_frames=K)             # fills the cache
    ts, (db, graph) = timed(lambda: prepare(str(clips_folder), K), args.repeats, args.budget)
    out: dict[str, Any] = {"prepare_warm": cell(ts), "clips": len(db.clips), "docs": []}
    story = ROOT / "examples" / "village.padl"
    t0 = time.perf_counter()
    village = plan_story(read_story(str(story))).document
    out["village_plan_ms"] = (time.perf_counter() - t0) * 1000.0
    # motion matching's candidate table, built once per database and action (in memory)
    from padlc.motion.matchfeatures import match_database
    cfg = RenderConfig()
    match_database.cache_clear()
    t0 = time.perf_counter()
    for action in db.actions():
        match_database(db, action, cfg.match_horizons, cfg.match_weights, cfg.smooth_seconds)
    out["match_features_ms"] = (time.perf_counter() - t0) * 1000.0
    for (name, doc), method in ((d, m) for d in (("village", village),
                                                 ("zigzag-60s", zigzag_document()))
                                for m in METHODS):
        config = replace(cfg, synthesis=method)
        render(doc, db, graph, config)                   # warm-up
        ts, (results, warns) = timed(lambda d=doc, c=config: render(d, db, graph, c),
                                     args.repeats, args.budget)
        frames = [m.frames for _, m in results]
        own = [d.message for d in warns[len(db.warnings) + len(graph.warnings):]]
        moving = moving_rates(doc, results)
        e: dict[str, Any] = {"name": name, "method": method, "subjects": len(doc.subjects),
                             "joins": sum(len(m.joins) for _, m in results),
                             "in_band": float(np.mean((moving >= BAND[0] - 1e-9)
                                                      & (moving <= BAND[1] + 1e-9)))
                             if len(moving) else 1.0,
                             "paths": len(doc.paths), "frames": doc.frame_count,
                             "fps": doc.fps, "render": cell(ts), "warnings": len(warns),
                             "synthesis_warnings": own}
        if any(f != doc.frame_count for f in frames):
            e["problems"] = [f"rendered {frames} frames, expected {doc.frame_count}"]
        if name.startswith("zigzag"):
            last = doc.paths[-1].end
            root = results[0][1].trans[-1, 0]
            e["end_error"] = float(math.hypot(root[0] - last[0], root[2] - last[2]))
        ts, texts = timed(lambda r=results: [dumps_bvh(m) for _, m in r], args.repeats,
                          args.budget)
        e["dumps_bvh"] = cell(ts)
        e["bvh_bytes"] = sum(len(t) for t in texts)
        med = e["render"]["median_ms"] / 1000.0
        e["output_fps"] = sum(frames) / med
        e["realtime"] = (doc.frame_count / doc.fps) / med
        out["docs"].append(e)
    caches.drop()
    return out


def run(args: argparse.Namespace) -> dict[str, Any]:
    t_start = time.perf_counter()
    clips_folder = Path(args.clips).resolve()
    clips = source_clips(clips_folder)
    saved = os.environ.get("PADLC_CACHE")
    tmp = Path(tempfile.mkdtemp(prefix="padlc-bench-render-"))
    if ROOT in tmp.resolve().parents:
        raise SystemExit(f"the temporary folder {tmp} is inside the repository")
    try:
        caches = Caches(tmp)
        warm_up(clips, tmp, caches)
        rows, profiles = run_sizes(args, clips, tmp, caches)
        synth = run_synthesis(args, clips_folder, caches)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if saved is None:
            os.environ.pop("PADLC_CACHE", None)
        else:
            os.environ["PADLC_CACHE"] = saved
    res: dict[str, Any] = {
        "clips_folder": str(clips_folder), "real_clips": len(clips), "k": K,
        "repeats": args.repeats, "budget_s": args.budget, "sizes": rows, "synthesis": synth,
        "profiles": profiles, "environment": _environment(),
    }
    _judge(res)
    res["total_s"] = time.perf_counter() - t_start
    return res


def _environment() -> dict[str, Any]:
    from importlib.metadata import PackageNotFoundError, version

    env: dict[str, Any] = {"python": sys.version.split()[0], "platform": platform.platform(),
                           "machine": platform.machine(), "cpus": os.cpu_count()}
    for dist in ("padlc", "numpy", "scipy"):
        try:
            env[dist] = version(dist)
        except PackageNotFoundError:
            env[dist] = "not installed"
    return env


COLUMNS = ("cold", "warm", "windows", "paper", "kovar", "graph")


def _judge(res: dict[str, Any]) -> None:
    rows = res["sizes"]
    exps: list[dict[str, Any]] = []
    for a, b in zip(rows, rows[1:], strict=False):
        e = {"from": a["n"], "to": b["n"]}
        for c in COLUMNS:
            e[c] = exponent(a["n"], a[c]["median_ms"], b["n"], b[c]["median_ms"])
        for name in LOOPS:
            ra, rb = a["loops"][name], b["loops"][name]
            if "median_ms" in ra and "median_ms" in rb:
                e["loop_" + name] = exponent(a["n"], ra["median_ms"], b["n"], rb["median_ms"])
        exps.append(e)
    res["exponents"] = exps
    goals: dict[str, Any] = {}
    if exps:
        worst = max(max(e["paper"], e["kovar"]) for e in exps)
        goals["exponent"] = {"worst": worst, "limit": GOAL_EXPONENT,
                             "met": worst <= GOAL_EXPONENT}
    for row in rows:
        p = row["paper"]["median_ms"]
        for name in LOOPS:
            r = row["loops"][name]
            t = r.get("median_ms", r.get("extrapolated_ms"))
            if t is not None:
                r["speedup"] = t / p
    for name in LOOPS:
        measured = [row for row in rows if "median_ms" in row["loops"][name]]
        if measured:
            top = measured[-1]
            s = top["loops"][name]["speedup"]
            goals["speedup_" + name] = {"n": top["n"], "speedup": s, "limit": GOAL_SPEEDUP,
                                        "met": s >= GOAL_SPEEDUP}
    for e in res["synthesis"]["docs"]:
        goals[f"realtime_{e['name']}_{e['method']}"] = {
            "realtime": e["realtime"], "limit": GOAL_REALTIME,
            "met": e["realtime"] >= GOAL_REALTIME}
    res["goals"] = goals
    res["problems"] = [f"N={row['n']}: {p}" for row in rows for p in row.get("problems", [])] \
        + [f"{e['name']}: {p}" for e in res["synthesis"]["docs"] for p in e.get("problems", [])]


# report -----------------------------------------------------------------------

def _ms(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.2f}" if x < 10 else f"{x:.1f}" if x < 10_000 else f"{x:.0f}"


def _cell(c: dict[str, Any]) -> str:
    return f"{_ms(c['median_ms'])} ({c['runs']})"


def _verdict(g: dict[str, Any]) -> str:
    return "met" if g["met"] else "NOT met"


def report(res: dict[str, Any]) -> str:
    env = res["environment"]
    rows = res["sizes"]
    lines = [f"padlc {env['padlc']}, numpy {env['numpy']}, scipy {env['scipy']}; python "
             f"{env['python']}, {env['cpus']} CPUs",
             f"clips: {res['clips_folder']} ({res['real_clips']} real clips, cycled into N "
             f"byte-different copies); Eq. 5 window k={res['k']}",
             f"ms, median of up to {res['repeats']} runs (runs in brackets; a cell stops "
             f"after {res['budget_s']:g} s)", ""]
    head = (f"{'N':>5} {'frames':>7} {'cold load':>14} {'warm load':>12} {'windows':>11} "
            f"{'cost paper':>12} {'cost kovar':>12} {'build_graph':>12}")
    lines += ["1. database build and motion graph", head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['n']:>5} {r['frames']:>7} {_cell(r['cold']):>14} "
                     f"{_cell(r['warm']):>12} {_cell(r['windows']):>11} "
                     f"{_cell(r['paper']):>12} {_cell(r['kovar']):>12} "
                     f"{_cell(r['graph']):>12}")
    if res["exponents"]:
        head = (f"{'N1->N2':>10} {'cold':>6} {'warm':>6} {'windows':>8} {'paper':>6} "
                f"{'kovar':>6} {'graph':>6} {'loop:pair':>10} {'loop:joint':>11}")
        lines += ["", "scaling exponent log(t2/t1) / log(N2/N1) (1 = linear, 2 = pairs)", head,
                  "-" * len(head)]
        for e in res["exponents"]:
            lp = f"{e['loop_pair']:.2f}" if "loop_pair" in e else "-"
            lj = f"{e['loop_joint']:.2f}" if "loop_joint" in e else "-"
            lines.append(f"{str(e['from']) + '->' + str(e['to']):>10} {e['cold']:>6.2f} "
                         f"{e['warm']:>6.2f} {e['windows']:>8.2f} {e['paper']:>6.2f} "
                         f"{e['kovar']:>6.2f} {e['graph']:>6.2f} {lp:>10} {lj:>11}")
    head = (f"{'N':>5} {'cost paper':>11} {'loop: pair':>18} {'ratio':>8} "
            f"{'loop: joint':>18} {'ratio':>8}")
    lines += ["", "2. Eq. 5: Python loops vs cost_matrix (all from windows(db, 10), whose time "
              "is included; ~ = extrapolated by N^2)", head, "-" * len(head)]
    for r in rows:
        parts = []
        for name in LOOPS:
            lp = r["loops"][name]
            if "median_ms" in lp:
                t = _cell(lp) + ("" if lp["allclose"] else " DIFF")
            elif "extrapolated_ms" in lp:
                t = "~" + _ms(lp["extrapolated_ms"])
            else:
                t = "-"
            s = f"{lp['speedup']:.2f}x" if "speedup" in lp else "-"
            parts.append(f"{t:>18} {s:>8}")
        lines.append(f"{r['n']:>5} {_ms(r['paper']['median_ms']):>11} " + " ".join(parts))
    checked = [f"N={r['n']} {name}" for r in rows for name in LOOPS
               if "allclose" in r["loops"][name]]
    bad = [f"N={r['n']} {name}" for r in rows for name in LOOPS
           if r["loops"][name].get("allclose") is False]
    lines.append("np.allclose(loop, cost_matrix): " + ("all equal" if not bad else
                 "DIFFERENT for " + ", ".join(bad)) + f" ({len(checked)} checked)")
    ran = [r for r in rows if "median_ms" in r["loops"]["pair"]]
    if ran:
        pair_rates = ", ".join(
            f"N={r['n']}: loop {1e3 * (r['loops']['pair']['median_ms'] - r['windows']['median_ms']) / r['n'] ** 2:.1f}"
            f" / cost_matrix {1e3 * (r['paper']['median_ms'] - r['windows']['median_ms']) / r['n'] ** 2:.1f}"
            for r in ran)
        lines.append(f"us per pair without windows(): {pair_rates}")
    s = res["synthesis"]
    head = (f"{'document':<11} {'method':<8} {'subj':>4} {'paths':>5} {'frames':>6} "
            f"{'anim s':>7} {'render ms':>11} {'out fps':>8} {'x real time':>11} "
            f"{'joins':>5} {'in band':>7} {'dumps_bvh ms':>13} {'BVH MB':>7}")
    lines += ["", f"3. synthesis: render() with the {s['clips']}-clip database and graph "
              f"loaded once (prepare() on a warm cache: {_cell(s['prepare_warm'])} ms; "
              f"planning village.padl: {_ms(s['village_plan_ms'])} ms; motion matching's "
              f"candidate tables: {_ms(s['match_features_ms'])} ms; none included)",
              head, "-" * len(head)]
    for e in s["docs"]:
        lines.append(f"{e['name']:<11} {e['method']:<8} {e['subjects']:>4} {e['paths']:>5} "
                     f"{e['frames']:>6} {e['frames'] / e['fps']:>7.1f} "
                     f"{_cell(e['render']):>11} {e['output_fps']:>8.0f} "
                     f"{e['realtime']:>10.0f}x {e['joins']:>5} {e['in_band']:>7.0%} "
                     f"{_cell(e['dumps_bvh']):>13} {e['bvh_bytes'] / 1e6:>7.2f}")
    for e in s["docs"]:
        own = e["synthesis_warnings"]
        where = (f"root ends {e['end_error']:.2f} units from the last path's end; "
                 if "end_error" in e else "")
        lines.append(f"{e['name']} ({e['method']}): {where}{e['warnings'] - len(own)} "
                     f"warnings of the database and graph, {len(own)} of the synthesis"
                     + "".join(f"\n  {m}" for m in own))
    out_fps = ("out fps = subject frames / render wall s; x real time = animation s / wall "
               "s; joins = source switches; in band = share of the frames of moving walks and "
               f"runs that play at {BAND[0]:g}-{BAND[1]:g}x")
    lines.append(out_fps)
    g = res["goals"]
    lines += ["", "goals"]
    if "exponent" in g:
        lines.append(f"  transition matrix exponent (worst of paper, kovar, all N steps) = "
                     f"{g['exponent']['worst']:.2f} (goal <= {GOAL_EXPONENT:g}) -- "
                     f"{_verdict(g['exponent'])}")
    for name in LOOPS:
        k = "speedup_" + name
        if k in g:
            lines.append(f"  loop: {name} / cost_matrix at N={g[k]['n']} = "
                         f"{g[k]['speedup']:.2f}x (goal >= {GOAL_SPEEDUP:g}x) -- "
                         f"{_verdict(g[k])}")
    for e in s["docs"]:
        k = f"realtime_{e['name']}_{e['method']}"
        lines.append(f"  {e['name']} ({e['method']}): {g[k]['realtime']:.0f}x real time "
                     f"(goal >= {GOAL_REALTIME:g}x) -- {_verdict(g[k])}")
    for p in res["problems"]:
        lines.append(f"PROBLEM {p}")
    for what, text in res["profiles"].items():
        lines += ["", f"profile: {what} (top functions by own time)", text]
    lines.append(f"\ntotal {res['total_s']:.0f} s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true",
                    help="N = 37, 100, 300, 3 runs, 5 s cells: about a minute")
    ap.add_argument("--repeats", type=int, default=None, help="runs per cell (default 5)")
    ap.add_argument("--sizes", default=None,
                    help="comma-separated clip counts (default 37,100,300,1000)")
    ap.add_argument("--clips", default=DEFAULT_CLIPS,
                    help=f"a clip database folder with action sub-folders (default "
                         f"{DEFAULT_CLIPS}; env PADLC_BENCH_CLIPS)")
    ap.add_argument("--budget", type=float, default=None,
                    help="seconds after which a cell stops adding runs (default 10; quick 5)")
    ap.add_argument("--loop-max", type=int, default=300,
                    help="largest N the loops run on; beyond, they are extrapolated "
                         "(default 300)")
    ap.add_argument("--loop-limit", type=float, default=60.0,
                    help="run 'loop: pair' only where one run is predicted under this many "
                         "seconds (default 60)")
    ap.add_argument("--joint-loop-limit", type=float, default=None,
                    help="the same for 'loop: joint' (default 15; quick 3)")
    ap.add_argument("--profile", action="store_true",
                    help="also cProfile a cold load at the smallest N and cost_matrix at "
                         "the largest")
    ap.add_argument("--json", metavar="FILE", type=Path,
                    help="also write the results as JSON to FILE")
    args = ap.parse_args(argv)
    if args.sizes is None:
        args.sizes = QUICK_SIZES if args.quick else SIZES
    else:
        try:
            args.sizes = tuple(sorted({int(v) for v in args.sizes.split(",") if v.strip()}))
        except ValueError:
            ap.error("--sizes takes comma-separated whole numbers")
    if not args.sizes or min(args.sizes) < 1:
        ap.error("--sizes must be at least 1")
    if args.repeats is None:
        args.repeats = 3 if args.quick else 5
    if args.budget is None:
        args.budget = 5.0 if args.quick else 10.0
    if args.joint_loop_limit is None:
        args.joint_loop_limit = 3.0 if args.quick else 15.0
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    if not Path(args.clips).is_dir():
        ap.error(f"clip folder {args.clips} not found (give --clips DIR)")

    res = run(args)
    print(report(res))
    if args.json is not None:
        args.json.write_text(json.dumps(res, indent=2) + "\n", encoding="utf-8")
        print(f"results written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
