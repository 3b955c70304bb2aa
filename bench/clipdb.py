"""Benchmark: loading a clip database of one skeleton vs. one of several performers.

Builds, in a temporary folder, two databases of N clips (default 1000) from a folder of real
BVH clips laid out by action (default the 37 CMU clips, 120 fps), cycled:

* ``single``: plain copies of the clips (one skeleton), renamed; copy round r of a file gets r
  blank lines appended, so every copy has its own bytes and its own cache entry;
* ``mixed``: the same copies, each scaled as one of several performers (``--factors``, default
  0.85, 0.95, 1.05, 1.15 cycled over the copies): every OFFSET and every position channel
  multiplied by the factor, by editing the text (same topology, other bone lengths).

Then it times ``padlc.motion.database.load_database(folder, cache=True)`` on each, every run in
a fresh Python subprocess (``python bench/clipdb.py --worker ...``; the import of padlc is
timed apart and not included): ``cold`` with ``PADLC_CACHE`` a new empty folder, ``warm`` with
the folder that cold run filled.  Medians over ``--repeats`` rounds; a round runs both
databases in turn (single cold, single warm, mixed cold, mixed warm).  A database that padlc
refuses (today's code: "its skeleton differs") is reported as a ``refused`` row with the
message and the time to the refusal, not as a crash.  The goals, from the issue::

    mixed / single <= 1.5x (cold and warm)
    warm load < 1 s (both)

Everything is written under one temporary folder, deleted at the end; nothing is written into
the source tree or the user's padlc cache.

Run from the repository root in the project's virtualenv::

    python bench/clipdb.py [--tiny] [--clips-count N] [--repeats R] [--factors LIST]
                           [--clips DIR] [--timeout S] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CLIPS = os.environ.get(
    "PADLC_BENCH_CLIPS", str(Path(__file__).resolve().parents[2] / "shared" / "mocap" / "cmu"))
FACTORS = (0.85, 0.95, 1.05, 1.15)
GOAL_RATIO = 1.5
GOAL_WARM_S = 1.0


# input ------------------------------------------------------------------------------------

def source_clips(folder: Path) -> list[tuple[str, Path]]:
    """(action, file) of every clip of a database folder laid out by action."""
    out = []
    for p in sorted(folder.rglob("*.bvh")):
        rel = p.relative_to(folder)
        out.append((rel.parts[0] if len(rel.parts) > 1 else "clip", p))
    if not out:
        raise SystemExit(f"no BVH clips under {folder}")
    return out


def _num(x: float) -> str:
    return f"{x:.6f}".rstrip("0").rstrip(".") if x == x else "nan"


def scaled_text(text: str, k: float) -> str:
    """The BVH ``text`` of the same motion by a performer ``k`` times as tall: every OFFSET
    (End Sites too) and every position channel times ``k``; the other numbers keep their text."""
    if k == 1.0:
        return text
    lines = text.replace("\r", "").split("\n")
    at = next(i for i, ln in enumerate(lines) if ln.strip() == "MOTION")
    pos: list[int] = []
    col = 0
    for i, ln in enumerate(lines[:at]):
        tok = ln.split()
        if tok and tok[0] == "OFFSET":
            lead = ln[: len(ln) - len(ln.lstrip())]
            lines[i] = lead + "OFFSET " + " ".join(_num(float(v) * k) for v in tok[1:4])
        elif tok and tok[0] == "CHANNELS":
            pos += [col + c for c, name in enumerate(tok[2:]) if name.lower().endswith("position")]
            col += int(tok[1])
    for i in range(at + 3, len(lines)):
        tok = lines[i].split()
        if len(tok) == col:
            for c in pos:
                tok[c] = _num(float(tok[c]) * k)
            lines[i] = " ".join(tok)
    return "\n".join(lines)


def make_database(clips: list[tuple[str, Path]], dest: Path, n: int,
                  factors: tuple[float, ...]) -> dict[str, Any]:
    """``n`` clips in ``dest/<action>/``, the real ones cycled, copy i scaled by
    ``factors[i % len(factors)]``; copy round r ends in r extra blank lines (own bytes)."""
    texts = [(action, p.stem, p.read_text(encoding="utf-8")) for action, p in clips]
    done: dict[tuple[int, float], bytes] = {}
    total = 0
    for i in range(n):
        s = i % len(texts)
        action, stem, text = texts[s]
        k = factors[i % len(factors)]
        if (s, k) not in done:
            done[(s, k)] = scaled_text(text, k).encode("utf-8")
        r = i // len(texts)
        (dest / action).mkdir(parents=True, exist_ok=True)
        blob = done[(s, k)] + b"\n" * r
        (dest / action / f"{stem}_{r:03d}_p{round(k * 100):03d}.bvh").write_bytes(blob)
        total += len(blob)
    return {"clips": n, "bytes": total, "performers": len(set(factors[:n]))}


# measuring --------------------------------------------------------------------------------

def worker(folder: str) -> dict[str, Any]:
    """One load in this process (run by the parent in a fresh subprocess)."""
    t0 = time.perf_counter()
    from padlc.errors import PadlcError
    from padlc.motion.database import load_database
    out: dict[str, Any] = {"import_s": time.perf_counter() - t0}
    t0 = time.perf_counter()
    try:
        db = load_database(folder, cache=True)
    except PadlcError as exc:
        out["s"] = time.perf_counter() - t0
        d = exc.diagnostics[0]
        msg = d.message.replace(str(Path(folder)) + os.sep, "")      # the temporary folder
        out["refused"] = msg + (f" ({Path(d.file).relative_to(folder)})" if d.file else "")
        return out
    out["s"] = time.perf_counter() - t0
    out["clips"] = len(db.clips)
    out["frames"] = int(sum(getattr(c, "frames", 0) for c in db.clips))
    out["warnings"] = [d.message for d in db.warnings]
    return out


def run_worker(folder: Path, cache: Path, timeout: float) -> dict[str, Any]:
    env = dict(os.environ, PADLC_CACHE=str(cache))
    env.pop("PADLC_NO_CACHE", None)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(folder)]
    t0 = time.perf_counter()
    try:
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout,
                           check=False)
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout:g} s"}
    res: dict[str, Any]
    try:
        res = json.loads(r.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        tail = (r.stderr.strip().splitlines() or ["no output"])[-1]
        res = {"error": f"exit status {r.returncode}: {tail}"}
    res["process_s"] = time.perf_counter() - t0
    res["cache_files"] = sum(1 for p in cache.rglob("*") if p.is_file())
    return res


def summarise(runs: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """Medians and results of one database's cold and warm runs."""
    out: dict[str, Any] = {"runs": runs}
    for kind, rs in runs.items():
        errors = [x["error"] for x in rs if "error" in x]
        refused = [x["refused"] for x in rs if "refused" in x]
        times = [x["s"] for x in rs if "s" in x]
        out[kind] = {"median_s": statistics.median(times) if times else None,
                     "min_s": min(times) if times else None, "runs": len(times),
                     "refused": refused[0] if refused else None,
                     "error": errors[0] if errors else None,
                     "cache_files": rs[-1].get("cache_files"),
                     "import_s": statistics.median([x["import_s"] for x in rs
                                                    if "import_s" in x] or [0.0])}
        ok = [x for x in rs if "clips" in x]
        if ok:
            out[kind].update(clips=ok[-1]["clips"], frames=ok[-1]["frames"],
                             warnings=ok[-1]["warnings"])
    return out


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Both databases built first, then ``repeats`` rounds of (single cold, single warm, mixed
    cold, mixed warm), each pair with a new cache folder, so that a neighbour's load on a
    shared machine falls on both alike."""
    t_start = time.perf_counter()
    clips = source_clips(Path(args.clips).resolve())
    tmp = Path(tempfile.mkdtemp(prefix="padlc-bench-clipdb-"))
    if ROOT in tmp.resolve().parents:
        raise SystemExit(f"the temporary folder {tmp} is inside the repository")
    modes: dict[str, Any] = {}
    runs: dict[str, dict[str, list[dict[str, Any]]]] = {}
    try:
        for name, factors in (("single", (1.0,)), ("mixed", args.factors)):
            modes[name] = make_database(clips, tmp / name, args.clips_count, factors)
            modes[name]["factors"] = list(factors)
            runs[name] = {"cold": [], "warm": []}
        for r in range(args.repeats):
            for name in modes:
                cache = tmp / f"cache-{name}-{r}"
                cache.mkdir()
                for kind in ("cold", "warm"):
                    runs[name][kind].append(run_worker(tmp / name, cache, args.timeout))
                shutil.rmtree(cache, ignore_errors=True)
                print(f"  round {r + 1}/{args.repeats} {name}: cold "
                      f"{runs[name]['cold'][-1].get('s', 0):.2f} s, warm "
                      f"{runs[name]['warm'][-1].get('s', 0):.2f} s", file=sys.stderr, flush=True)
        for name in modes:
            modes[name].update(summarise(runs[name]))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    res: dict[str, Any] = {"clips_folder": str(Path(args.clips).resolve()),
                           "real_clips": len(clips), "n": args.clips_count,
                           "repeats": args.repeats, "modes": modes,
                           "environment": _environment()}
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


def _judge(res: dict[str, Any]) -> None:
    s, m = res["modes"]["single"], res["modes"]["mixed"]
    goals: dict[str, Any] = {}
    for kind in ("cold", "warm"):
        a, b = s[kind]["median_s"], m[kind]["median_s"]
        if s[kind]["refused"] or m[kind]["refused"] or a is None or b is None \
                or s[kind]["error"] or m[kind]["error"]:
            why = "refused" if (s[kind]["refused"] or m[kind]["refused"]) else "failed"
            goals[f"ratio_{kind}"] = {"ratio": None, "limit": GOAL_RATIO, "met": False,
                                      "why": why}
        else:
            goals[f"ratio_{kind}"] = {"ratio": b / a, "limit": GOAL_RATIO,
                                      "met": b / a <= GOAL_RATIO}
    for name in ("single", "mixed"):
        w = res["modes"][name]["warm"]
        ok = w["median_s"] is not None and not w["refused"] and not w["error"]
        goals[f"warm_{name}"] = {"s": w["median_s"] if ok else None, "limit": GOAL_WARM_S,
                                 "met": bool(ok and w["median_s"] < GOAL_WARM_S)}
    res["goals"] = goals
    problems = []
    for name, mode in res["modes"].items():
        for kind in ("cold", "warm"):
            c = mode[kind]
            if c["error"]:
                problems.append(f"{name} {kind}: {c['error']}")
            elif not c["refused"] and c.get("clips") != res["n"]:
                problems.append(f"{name} {kind}: {c.get('clips')} clips loaded, expected "
                                f"{res['n']}")
    res["problems"] = problems


# report -----------------------------------------------------------------------------------

def _s(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}" if x < 10 else f"{x:.1f}"


def _result(c: dict[str, Any]) -> str:
    if c["error"]:
        return "ERROR " + c["error"]
    if c["refused"]:
        return "REFUSED: " + c["refused"]
    w = len(c.get("warnings", []))
    return f"ok, {c.get('clips')} clips" + (f", {w} warnings" if w else "")


def report(res: dict[str, Any]) -> str:
    env = res["environment"]
    lines = [f"padlc {env['padlc']}, numpy {env['numpy']}, scipy {env['scipy']}; python "
             f"{env['python']}, {env['cpus']} CPUs",
             f"clips: {res['clips_folder']} ({res['real_clips']} real clips, cycled into "
             f"{res['n']} byte-different copies)",
             f"load_database(folder, cache=True) in a fresh subprocess per run, seconds, median "
             f"of {res['repeats']} (runs in brackets); import of padlc not included", ""]
    head = (f"{'mode':<7} {'clips':>6} {'performers':>10} {'MB':>7} {'load':>5} "
            f"{'seconds':>13} {'min s':>8} {'cache files':>11}  result")
    lines += [head, "-" * len(head)]
    for name, m in res["modes"].items():
        for kind in ("cold", "warm"):
            c = m[kind]
            lines.append(f"{name:<7} {m['clips']:>6} {m['performers']:>10} "
                         f"{m['bytes'] / 1e6:>7.1f} {kind:>5} "
                         f"{_s(c['median_s']) + ' (' + str(c['runs']) + ')':>13} "
                         f"{_s(c['min_s']):>8} {c['cache_files'] or 0:>11}  {_result(c)}")
    imp = res["modes"]["single"]["cold"]["import_s"]
    lines.append(f"performer factors (mixed): {', '.join(f'{k:g}' for k in res['modes']['mixed']['factors'])}; "
                 f"padlc import per subprocess {imp:.2f} s (not included)")
    g = res["goals"]
    lines += ["", "goals"]
    for kind in ("cold", "warm"):
        r = g[f"ratio_{kind}"]
        val = f"{r['ratio']:.2f}x" if r["ratio"] is not None else f"- ({r['why']})"
        lines.append(f"  mixed / single {kind} = {val} (goal <= {GOAL_RATIO:g}x) -- "
                     f"{'met' if r['met'] else 'NOT met'}")
    for name in ("single", "mixed"):
        w = g[f"warm_{name}"]
        val = f"{w['s']:.3f} s" if w["s"] is not None else "-"
        lines.append(f"  warm load ({name}) = {val} (goal < {GOAL_WARM_S:g} s) -- "
                     f"{'met' if w['met'] else 'NOT met'}")
    for p in res["problems"]:
        lines.append(f"PROBLEM {p}")
    lines.append(f"\ntotal {res['total_s']:.0f} s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tiny", action="store_true",
                    help="20 clips, 1 run: a smoke run of the script, not a measurement")
    ap.add_argument("--clips-count", type=int, default=None, metavar="N",
                    help="clips per database (default 1000; tiny 20)")
    ap.add_argument("--repeats", type=int, default=None,
                    help="(cold, warm) runs per database (default 3; tiny 1)")
    ap.add_argument("--factors", default=None,
                    help="comma-separated bone-length factors of the mixed database's "
                         "performers (default 0.85,0.95,1.05,1.15)")
    ap.add_argument("--clips", default=DEFAULT_CLIPS,
                    help=f"a clip database folder with action sub-folders (default "
                         f"{DEFAULT_CLIPS}; env PADLC_BENCH_CLIPS)")
    ap.add_argument("--timeout", type=float, default=900.0,
                    help="seconds one load subprocess may take (default 900)")
    ap.add_argument("--json", metavar="FILE", type=Path,
                    help="also write the results as JSON to FILE")
    ap.add_argument("--worker", metavar="FOLDER", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args.worker)))
        return 0
    if args.clips_count is None:
        args.clips_count = 20 if args.tiny else 1000
    if args.repeats is None:
        args.repeats = 1 if args.tiny else 3
    try:
        args.factors = FACTORS if args.factors is None else tuple(
            float(v) for v in args.factors.split(",") if v.strip())
    except ValueError:
        ap.error("--factors takes comma-separated numbers")
    if len(args.factors) < 2 or min(args.factors) <= 0:
        ap.error("--factors needs at least two positive factors")
    if args.clips_count < len(args.factors) or args.repeats < 1:
        ap.error("--clips-count must be at least the number of factors, --repeats at least 1")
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
