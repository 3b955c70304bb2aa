"""``padlc batch``: failures recorded per story, identical results on every
executor, resumable reruns, lost workers, kills while writing, early errors,
SIGINT and SIGTERM.

Most stories here are generated: a character walking back and forth with no
scene, so that compiling them needs nothing but the planner.  The size of a
story (its statement count) sets how long its compile takes, which the tests
that kill processes use to land the kill while a story is being worked on.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from padlc import batch, pcal
from padlc.batch import STAMP, SUMMARY, Job, JobResult
from padlc.cli import cli

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
CHARACTER = "character a: human, height 30, width 4, arm 10."

# Warnings filtered locally (none fired with distributed 2026.11 on Python 3.11, but
# they depend on versions and on the machine):
# - Dask's LocalCluster runs its scheduler and nannies in this process; closing it can
#   leave sockets for the garbage collector (ResourceWarning), and its dashboard still
#   starts on :8787 with dashboard_address=None, so a busy port gives a UserWarning.
# - The pool tests fork this process while a thread runs (the kill thread), which
#   Python 3.12+ warns about (DeprecationWarning).
fork_warning = pytest.mark.filterwarnings("ignore:.*multi-threaded.*fork:DeprecationWarning")


def dask_warnings(fn: Any) -> Any:
    for mark in (pytest.mark.filterwarnings("ignore::ResourceWarning"),
                 pytest.mark.filterwarnings("ignore:Port .* is already in use:UserWarning"),
                 fork_warning):
        fn = mark(fn)
    return fn


# stories ---------------------------------------------------------------------------

def small_story(k: int) -> str:
    return f"fps 30.\n{CHARACTER}\nwalk, a, 0-60, (0, 0, 0), target: ({k}, 0, 0).\n"


def big_story(statements: int, k: int = 40, frames: int = 60) -> str:
    """A walk back and forth between (0, 0, 0) and (k, 0, 0): about 1 ms of compile a
    statement (it was 10 ms; tests that need a job in flight must not time it)."""
    lines = ["fps 30.", CHARACTER]
    start = 0
    for i in range(statements):
        at = "(0, 0, 0)" if i == 0 else "here"
        target = f"({k}, 0, 0)" if i % 2 == 0 else "(0, 0, 0)"
        lines.append(f"walk, a, {start}-{start + frames}, {at}, target: {target}.")
        start += frames + 1
    return "\n".join(lines) + "\n"


def long_pcal(minutes: float = 10, fps: int = 30) -> str:
    """A PCAL document of one subject walking back and forth for ``minutes``."""
    lines = ["pcal 1.", f"fps {fps}.", f"subject 1 a: {CHARACTER.split(': ', 1)[1]}"]
    start, i = 0, 0
    while start < minutes * 60 * fps:
        a, b = ("(0, 0, 0)", "(40, 0, 0)") if i % 2 == 0 else ("(40, 0, 0)", "(0, 0, 0)")
        lines.append(f"path 1: {a}, {b}, {start}, {start + 60}, walk.")
        start += 61
        i += 1
    return "\n".join(lines) + "\n"


SYNTAX_ERROR = f"fps 30.\n{CHARACTER}\nwalk, a, 0-60, (0, 0, 0) target: (20, 0, 0).\n"
UNKNOWN_OBJECT = (f'scene "square.toml".\nfps 30.\n{CHARACTER}\n'
                  "walk, a, 0-60, behind_of(nothing) close, target: (20, 0, 0).\n")
# a warning (line 4) before the error (line 5)
WARNING_THEN_ERROR = (f'scene "square.toml".\nfps 30.\n{CHARACTER}\n'
                      "walk, carol, 0-60, (0, 0, 0), target: (20, 0, 20).\n"
                      "walk, a, 0-60, behind_of(houseZ) close, target: (20, 0, 20).\n")


def write(folder: Path, stories: dict[str, str]) -> list[str]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in stories.items():
        p = folder / f"{name}.padl"
        p.write_text(text, encoding="utf-8")
        paths.append(str(p))
    return paths


def copy_examples(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for pattern in ("*.padl", "*.glb", "*.toml"):
        for f in EXAMPLES.glob(pattern):
            shutil.copy(f, folder / f.name)


# running ---------------------------------------------------------------------------

def runner() -> CliRunner:
    try:
        return CliRunner(mix_stderr=False)      # type: ignore[call-arg]  # click < 8.2
    except TypeError:
        return CliRunner()                      # click 8.2+: stderr is kept apart


def invoke(*args: str) -> Any:
    return runner().invoke(cli, list(args), catch_exceptions=False)


def padlc(*args: str) -> list[str]:
    return [sys.executable, "-m", "padlc", *args]


def summary(out_dir: Path) -> dict[str, dict[str, Any]]:
    data = json.loads((out_dir / SUMMARY).read_text(encoding="utf-8"))
    return {s["name"]: s for s in data["stories"]}


def statuses(out_dir: Path) -> dict[str, str]:
    return {n: s["status"] for n, s in summary(out_dir).items()}


def output_files(out_dir: Path) -> dict[str, tuple[int, int]]:
    """Every file under the story folders, with (inode, mtime): a rewrite changes both."""
    out = {}
    for f in sorted(out_dir.rglob("*")):
        if f.is_file() and f.name != SUMMARY:
            st = f.stat()
            out[str(f.relative_to(out_dir))] = (st.st_ino, st.st_mtime_ns)
    return out


def wait_for(predicate: Any, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def children(pid: int) -> list[tuple[int, str]]:
    """(pid, command line) of the live child processes of ``pid``."""
    try:
        import psutil
    except ImportError:
        psutil = None
    if psutil is not None:
        kids = []
        for c in psutil.Process(pid).children():
            try:
                if c.status() != psutil.STATUS_ZOMBIE:
                    kids.append((c.pid, " ".join(c.cmdline())))
            except psutil.Error:
                pass
        return kids
    kids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            cmd = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        state, ppid = stat[stat.rindex(")") + 2:].split()[:2]     # the name may hold ')'
        if int(ppid) == pid and state != "Z":
            kids.append((int(entry), cmd))
    return kids


# 1. failures -----------------------------------------------------------------------

def test_failed_stories_are_recorded_with_the_cli_message(tmp_path: Path) -> None:
    folder = tmp_path / "stories"
    copy_examples(folder)
    for f in folder.glob("*.padl"):         # keep the batch small: one example story
        if f.name != "square.padl":
            f.unlink()
    write(folder, {"g10": small_story(10), "g30": small_story(30),
                   "bad": SYNTAX_ERROR, "unknown": UNKNOWN_OBJECT})
    out = tmp_path / "out"
    r = invoke("batch", str(folder), "-o", str(out), "--workers", "0")   # a folder is searched
    assert r.exit_code == 1, r.output
    assert "5 stories: 3 done, 0 up to date, 2 failed" in r.stdout
    s = summary(out)
    assert {n: e["status"] for n, e in s.items()} == {
        "bad": "failed", "g10": "ok", "g30": "ok", "square": "ok", "unknown": "failed"}
    for name in ("bad", "unknown"):
        story = s[name]["story"]
        assert story == str(folder / f"{name}.padl")
        check = invoke("check", story)
        assert check.exit_code == 1
        compiled = invoke(story, "-o", str(tmp_path / f"{name}.pcal"))
        assert compiled.exit_code == 1
        assert s[name]["error"] + "\n" == check.stderr == compiled.stderr
        assert re.match(rf"{re.escape(story)}:\d+:\d+: error: ", s[name]["error"])
        assert "^" in s[name]["error"].splitlines()[2]           # source line, then caret
        assert s[name]["outputs"] == []
        assert not list((out / name).glob("*.pcal"))
        assert f"failed  {story}: {s[name]['error'].splitlines()[0]}" in r.stdout
    assert "behind_of(nothing)" in s["unknown"]["error"]
    for name in ("g10", "g30", "square"):
        assert s[name]["error"] is None
        [output] = s[name]["outputs"]
        assert Path(output) == out / name / f"{name}.pcal"
        assert pcal.read(output).subjects
    # a rerun redoes the failed stories (no stamp) and skips the rest
    r2 = invoke("batch", str(folder), "-o", str(out), "--workers", "0")
    assert r2.exit_code == 1
    s2 = summary(out)
    assert {n: e["status"] for n, e in s2.items()} == {
        "bad": "failed", "g10": "skipped", "g30": "skipped", "square": "skipped",
        "unknown": "failed"}
    assert s2["bad"]["error"] == s["bad"]["error"]


def test_the_table_gives_the_first_error_not_a_warning(tmp_path: Path) -> None:
    folder = tmp_path / "stories"
    folder.mkdir()
    shutil.copy(EXAMPLES / "square.toml", folder)
    [story] = write(folder, {"mixed": WARNING_THEN_ERROR})
    r = invoke("batch", story, "-o", str(tmp_path / "out"), "--workers", "0")
    assert r.exit_code == 1
    error = summary(tmp_path / "out")["mixed"]["error"]
    # summary.json keeps the whole message, the warning first, as `padlc check` prints it
    assert error + "\n" == invoke("check", story).stderr
    assert error.index("warning: character 'carol'") < error.index("error: unknown object")
    [line] = [x for x in r.stdout.splitlines() if x.startswith("  failed")]
    assert line == f"  failed  {story}: {story}:5:26: error: unknown object 'houseZ'"
    assert batch.first_error("internal error:\nTraceback ...") == "internal error:"


# 2. the same results everywhere -----------------------------------------------------

def _story_bytes(out_dir: Path) -> dict[str, bytes]:
    return {str(f.relative_to(out_dir)): f.read_bytes()
            for f in sorted(out_dir.rglob("*")) if f.suffix in (".pcal", ".bvh")}


@pytest.mark.slow
@dask_warnings
def test_same_outputs_serially_on_the_pool_and_on_dask(tmp_path: Path) -> None:
    from distributed import LocalCluster

    folder = tmp_path / "stories"
    copy_examples(folder)
    stories = write(folder, {f"g{k}": small_story(k) for k in (10, 25, 40)})
    stories.append(str(folder / "village.padl"))
    common = ["batch", *stories, "--render", "--seed", "3"]

    serial = tmp_path / "serial"
    r = invoke(*common, "-o", str(serial), "--workers", "0")
    assert r.exit_code == 0, r.output
    pool = tmp_path / "pool"
    p = subprocess.run(padlc(*common, "-o", str(pool), "--workers", "2"),
                       capture_output=True, text=True, timeout=120, check=False)
    assert p.returncode == 0, p.stderr
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=None)
    try:
        dask = tmp_path / "dask"
        d = subprocess.run(padlc(*common, "-o", str(dask), "--scheduler",
                                 cluster.scheduler_address),
                           capture_output=True, text=True, timeout=120, check=False)
        assert d.returncode == 0, d.stderr
    finally:
        cluster.close()

    reference = _story_bytes(serial)
    assert len([f for f in reference if f.endswith(".pcal")]) == 4
    assert "village/alice.bvh" in reference
    assert "g10/a.bvh" in reference
    assert b"seed 3." in reference["g10/g10.pcal"]
    for other in (pool, dask):
        got = _story_bytes(other)
        assert got.keys() == reference.keys(), other.name
        for f, data in reference.items():
            assert got[f] == data, f"{other.name}/{f} differs from the serial run"
        assert statuses(other) == statuses(serial) == dict.fromkeys(statuses(serial), "ok")
        # the quality measures travel back from the workers unchanged
        assert ({n: e["quality"] for n, e in summary(other).items()}
                == {n: e["quality"] for n, e in summary(serial).items()})
    pcal.read(str(serial / "village" / "village.pcal"))
    from padlc.motion.bvh import read_bvh
    assert read_bvh(str(serial / "village" / "bob.bvh")).frames > 0


# 3. resuming -----------------------------------------------------------------------

def test_rerun_skips_up_to_date_stories_and_redoes_changed_ones(tmp_path: Path) -> None:
    folder = tmp_path / "stories"
    copy_examples(folder)
    for f in folder.glob("*.padl"):
        if f.name != "square.padl":         # square.padl reads square.toml
            f.unlink()
    write(folder, {f"g{k}": small_story(k) for k in (10, 20, 30)})
    out = tmp_path / "out"
    names = {"g10", "g20", "g30", "square"}

    def run(*extra: str) -> dict[str, str]:
        r = invoke("batch", str(folder), "-o", str(out), "--workers", "0", *extra)
        assert r.exit_code == 0, r.output
        got = statuses(out)
        assert got.keys() == names
        return got

    assert run() == dict.fromkeys(names, "ok")
    before = output_files(out)
    assert len(before) == 8                 # a PCAL and a stamp per story

    def rerun_only(expected: set[str], *extra: str) -> None:
        nonlocal before
        assert run(*extra) == {n: "ok" if n in expected else "skipped" for n in names}
        after = output_files(out)
        assert after.keys() == before.keys()
        changed = {f.split("/")[0] for f in after if after[f] != before[f]}
        assert changed == expected
        before = after

    rerun_only(set())                                   # nothing changed: nothing rewritten
    st = os.stat(folder / "g20.padl")                   # a new time, the same bytes
    os.utime(folder / "g20.padl", ns=(st.st_atime_ns, st.st_mtime_ns + 10**10))
    rerun_only(set())
    with open(folder / "g10.padl", "a", encoding="utf-8") as f:
        f.write("# edited\n")
    rerun_only({"g10"})
    (out / "g30" / "g30.pcal").unlink()
    rerun_only({"g30"})
    (out / "g20" / STAMP).unlink()
    rerun_only({"g20"})
    with open(folder / "square.toml", "a", encoding="utf-8") as f:
        f.write("# the scene changed\n")
    rerun_only({"square"})
    rerun_only(names, "--seed", "1")
    assert b"seed 1." in (out / "g10" / "g10.pcal").read_bytes()
    rerun_only(set(), "--seed", "1")


# 4. lost workers -------------------------------------------------------------------

KILL_JOBS = {"m1": big_story(15, 11), "m2": big_story(15, 12), "slowA": big_story(500, 13),
             "slowB": big_story(500, 14), "m3": big_story(15, 15), "m4": big_story(15, 16),
             "m5": big_story(15, 17)}


def _check_after_kill(results: list[JobResult], jobs: list[Job], victims: set[str]) -> None:
    assert [r.name for r in results] == [j.name for j in jobs]     # nothing lost
    for r in results:
        if r.name in victims and r.status == "failed":
            assert r.error is not None
            assert "worker process died" in r.error, r.error
            continue
        assert r.status == "ok", (r.name, r.error)
        [output] = r.outputs
        assert pcal.read(output).subjects
        assert (Path(output).parent / STAMP).is_file()
    assert any(r.attempts == 2 for r in results if r.name in victims), \
        "no job in flight was retried: did the kill land?"
    for r in results:
        if r.name in victims and r.status == "ok":
            assert r.attempts == 2


def _pool_workers(before: set[int]) -> list[int]:
    return [pid for pid, cmd in children(os.getpid()) if pid not in before
            and "resource_tracker" not in cmd and "forkserver" not in cmd]


def _run_pool_killing_a_worker(jobs: list[Job], also: Any = None
                               ) -> tuple[list[JobResult], list[JobResult], list[int]]:
    """``run_pool(jobs, 2)`` with one of its workers SIGKILLed once m1 and m2 are
    reported, so while it runs slowA or slowB.  ``also(r, killed)`` sees each report.
    Returns the results, the reports in order and the killed worker (if found)."""
    reported: list[JobResult] = []
    two_done = threading.Event()
    before = {pid for pid, _ in children(os.getpid())}
    killed: list[int] = []

    def report(r: JobResult) -> None:
        reported.append(r)
        if also is not None:
            also(r, bool(killed))
        if {x.name for x in reported} >= {"m1", "m2"}:
            two_done.set()

    slow = [j.folder for j in jobs if j.name in ("slowA", "slowB")]

    def killer() -> None:
        # m1 and m2 done: the two workers take slowA and slowB (the queue is FIFO);
        # kill one as soon as both have begun (a job makes its folder first), not
        # after a fixed time that a fast machine may finish them in
        if not two_done.wait(60):
            return
        deadline = time.monotonic() + 60
        while not all(f.is_dir() for f in slow) and time.monotonic() < deadline:
            time.sleep(0.005)
        time.sleep(0.05)
        workers = _pool_workers(before)
        if workers:
            os.kill(workers[0], signal.SIGKILL)
            killed.append(workers[0])

    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    results = batch.run_pool(jobs, 2, report)
    thread.join(5)
    assert killed, "no pool worker found to kill"
    return results, reported, killed


@pytest.mark.slow
@fork_warning
def test_pool_survives_a_killed_worker(tmp_path: Path) -> None:
    stories = write(tmp_path / "stories", KILL_JOBS)
    jobs = batch.make_jobs(stories, str(tmp_path / "out"), False, None, 0)
    results, reported, _ = _run_pool_killing_a_worker(jobs)
    # every job reported exactly once, the finished ones not redone
    assert sorted(r.name for r in reported) == sorted(j.name for j in jobs)
    by_name = {r.name: r for r in results}
    assert by_name["m1"].attempts == by_name["m2"].attempts == 1
    _check_after_kill(results, jobs, {"slowA", "slowB"})


@fork_warning
def test_after_a_lost_worker_only_the_jobs_in_flight_are_retried(tmp_path: Path) -> None:
    # the jobs queued behind slowA and slowB were not on the lost pool's workers:
    # they go on at their first attempt, two at a time again
    queued = {f"n{k}": big_story(15, 30 + k) for k in range(1, 7)}
    stories = write(tmp_path / "stories", {**KILL_JOBS, **queued})
    jobs = batch.make_jobs(stories, str(tmp_path / "out"), False, None, 0)
    before = {pid for pid, _ in children(os.getpid())}
    victims = {"slowA", "slowB"}
    width: dict[str, int] = {}      # workers alive when a job done after the kill is reported

    def also(r: JobResult, killed: bool) -> None:
        if killed and r.name not in victims:
            width[r.name] = len(_pool_workers(before))

    results, _, _ = _run_pool_killing_a_worker(jobs, also)
    by_name = {r.name: r for r in results}
    assert {n: r.status for n, r in by_name.items()} == dict.fromkeys(by_name, "ok"), \
        {n: r.error for n, r in by_name.items()}
    # both were in flight when the pool broke: both retried, neither to blame
    assert {n: by_name[n].attempts for n in victims} == dict.fromkeys(victims, 2)
    assert {n: r.attempts for n, r in by_name.items() if n not in victims} == \
        dict.fromkeys(set(by_name) - victims, 1)
    assert width.keys() >= {"m3", "m4", "m5", *queued}
    assert set(width.values()) == {2}, width         # not one at a time


@fork_warning
def test_a_story_that_always_kills_its_worker_loses_only_itself(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    if multiprocessing.get_start_method() != "fork":
        pytest.skip("needs forked pool workers to inherit the patched reader")
    import padlc.pipeline

    real = padlc.pipeline.read_story

    def deadly(path: str, *args: Any, **kwargs: Any) -> Any:
        if Path(path).stem == "poison":
            os.kill(os.getpid(), signal.SIGKILL)        # e.g. the OOM killer, every time
        return real(path, *args, **kwargs)

    monkeypatch.setattr(padlc.pipeline, "read_story", deadly)
    stories = write(tmp_path / "stories", {"poison": small_story(5),
                                           **{f"m{k}": big_story(40, k) for k in range(1, 5)}})
    jobs = batch.make_jobs(stories, str(tmp_path / "out"), False, None, 0)
    results = batch.run_pool(jobs, 2, lambda r: None)
    assert results[0].status == "failed"
    assert "worker process died" in (results[0].error or "")
    assert [r.status for r in results[1:]] == ["ok"] * 4, [r.error for r in results[1:]]


# 5. killed while writing -------------------------------------------------------------

def _kill_trials(cmd: list[str], out: Path, reference: bytes, seconds: float, seed: int,
                 ) -> list[str]:
    """Run ``cmd`` (which writes ``out``) and SIGKILL it: at random moments, and once as
    soon as its temporary file appears.  Returns what each trial saw."""
    rng = random.Random(seed)
    folder = out.parent
    tmp_name = re.compile(rf"^\.{re.escape(out.name)}\..+\.tmp$")
    # beside a BVH: its sidecar and its provenance file (or their temporary files)
    beside = (out.name + ".padlc.json", out.stem + ".provenance.json")
    tmp_beside = re.compile(rf"^\.({'|'.join(re.escape(b) for b in beside)})\..+\.tmp$")
    stale = b"an older output, to be replaced whole or kept\n"
    seen = []
    for trial in range(3):
        for f in folder.iterdir():
            f.unlink()
        if trial == 1:
            out.write_bytes(stale)
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            if trial < 2:
                time.sleep(rng.uniform(0.3, 1.05) * seconds)
            else:                            # the moment it writes
                deadline = time.monotonic() + seconds * 3 + 10
                while proc.poll() is None and time.monotonic() < deadline:
                    if any(tmp_name.match(n) for n in os.listdir(folder)):
                        break
                    time.sleep(0.002)           # writing the PCAL takes a few ms
        finally:
            proc.kill()
            code = proc.wait(30)
        names = sorted(os.listdir(folder))
        for n in names:
            assert n in (out.name, *beside) or tmp_name.match(n) or tmp_beside.match(n), \
                f"unexpected file {n}"      # the BVH, its sidecar and provenance, or temporaries
        if out.exists():
            data = out.read_bytes()
            assert data == reference or (trial == 1 and data == stale), \
                f"trial {trial}: {out.name} is neither complete nor the old file"
            state = "complete" if data == reference else "old file kept"
        else:
            state = "no output"
        seen.append(f"{state} (exit {code}, {len(names)} files)")
    return seen


@pytest.mark.slow
def test_sigkill_never_leaves_a_partial_pcal_or_bvh(tmp_path: Path) -> None:
    from concurrent.futures import ThreadPoolExecutor

    from padlc.motion.bvh import read_bvh

    story = tmp_path / "big.padl"
    story.write_text(big_story(60), encoding="utf-8")
    long = tmp_path / "long.pcal"
    long.write_text(long_pcal(10), encoding="utf-8")
    assert pcal.read(str(long)).frame_count >= 10 * 60 * 30

    def family(kind: str, seed: int) -> tuple[bytes, list[str]]:
        """A reference run, then the killed ones, in folders of their own."""
        ref_dir, work = tmp_path / f"ref-{kind}", tmp_path / f"work-{kind}"
        ref_dir.mkdir()
        work.mkdir()

        def cmd(folder: Path) -> list[str]:
            if kind == "pcal":
                return padlc(str(story), "-o", str(folder / "OUT.pcal"))
            return padlc("render", str(long), "-o", str(folder / "OUT.bvh"), "-q")

        t0 = time.perf_counter()
        subprocess.run(cmd(ref_dir), check=True, timeout=120, capture_output=True)
        seconds = time.perf_counter() - t0
        reference = (ref_dir / f"OUT.{kind}").read_bytes()
        return reference, _kill_trials(cmd(work), work / f"OUT.{kind}", reference, seconds,
                                       seed)

    # the two families side by side: the kills are at random moments anyway
    with ThreadPoolExecutor(2) as ex:
        compiled, rendered = ex.submit(family, "pcal", 5), ex.submit(family, "bvh", 6)
        (ref_pcal, seen_pcal), (ref_bvh, seen_bvh) = compiled.result(), rendered.result()
    assert pcal.loads(ref_pcal.decode()).frame_count == 60 * 61
    assert ref_bvh.startswith(b"HIERARCHY")
    assert read_bvh(str(tmp_path / "ref-bvh" / "OUT.bvh")).frames >= 10 * 60 * 30
    assert len(seen_pcal) == len(seen_bvh) == 3


# 6. an unwritable output folder ------------------------------------------------------

@pytest.mark.parametrize("case", ["parent-is-a-file", "out-is-a-file", "read-only-folder",
                                  "read-only-parent"])
def test_unwritable_output_folder_fails_before_any_work(tmp_path: Path, case: str,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    root = os.geteuid() == 0
    if case.startswith("read-only") and root:
        pytest.skip("root ignores folder permissions")
    # the error must come before any story is worked on: no job may start
    started: list[str] = []

    def no_job(job: Job) -> JobResult:
        started.append(job.story)
        raise AssertionError(f"a job started before the output folder was checked: {job.story}")

    monkeypatch.setattr(batch.runners, "run_job", no_job)
    stories = write(tmp_path / "stories", {"big": big_story(1000), "small": small_story(9)})
    if case == "parent-is-a-file":
        (tmp_path / "file").write_text("x")
        out, reason = tmp_path / "file" / "out", "cannot create the output folder"
    elif case == "out-is-a-file":
        (tmp_path / "file").write_text("x")
        out, reason = tmp_path / "file", "cannot create the output folder"
    elif case == "read-only-folder":
        out, reason = tmp_path / "ro", "not writable"
        out.mkdir(mode=0o500)
    else:
        (tmp_path / "ro").mkdir(mode=0o500)
        out, reason = tmp_path / "ro" / "out", "cannot create the output folder"
    try:
        r = invoke("batch", *stories, "-o", str(out), "--workers", "0")
    finally:
        if (tmp_path / "ro").exists():
            (tmp_path / "ro").chmod(0o700)
    assert r.exit_code == 1
    assert str(out) in r.stderr
    assert reason in r.stderr
    assert "Traceback" not in r.stderr
    assert r.stderr.count("\n") == 1, r.stderr                   # one line, no progress
    assert started == []
    assert not list(tmp_path.rglob("*.pcal"))
    assert not list(tmp_path.rglob(STAMP))


@pytest.mark.parametrize("address", ["garbage", "http://x", "tcp://127.0.0.1:notaport"])
def test_a_bad_scheduler_address_fails_before_any_work(tmp_path: Path, address: str) -> None:
    stories = write(tmp_path / "stories", {"big": big_story(1000), "small": small_story(9)})
    out = tmp_path / "out"
    r = invoke("batch", *stories, "-o", str(out), "--scheduler", address)
    assert r.exit_code == 1
    assert f"invalid Dask scheduler address '{address}'" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert "[1/2]" not in r.stderr
    assert not list(tmp_path.rglob("*.pcal"))
    assert not list(tmp_path.rglob(STAMP))


@pytest.mark.parametrize("case", ["missing", "a-file", "no-clips"])
def test_a_bad_clip_database_fails_before_any_work(tmp_path: Path, case: str) -> None:
    stories = write(tmp_path / "stories", {"big": big_story(1000), "small": small_story(9)})
    db = tmp_path / "db"
    if case == "a-file":
        db.write_text("x")
        reason = "the clip database is not a folder"
    elif case == "no-clips":
        (db / "walk").mkdir(parents=True)
        (db / "walk" / "README").write_text("no BVH here")
        reason = "the clip database has no clips"
    else:
        reason = "clip database folder not found"
    r = invoke("batch", *stories, "-o", str(tmp_path / "out"), "--render", "--bvh-db", str(db),
               "--workers", "0")
    assert r.exit_code == 1
    assert r.stderr.startswith(f"{db}: error: {reason}\n"), r.stderr
    assert "Traceback" not in r.stderr
    assert "[1/2]" not in r.stderr
    # checked per story, the database would fail each only after its compile
    assert not list(tmp_path.rglob("*.pcal"))
    assert not list(tmp_path.rglob(STAMP))


# 7. an interrupted batch resumes ----------------------------------------------------

def test_killed_batch_resumes_where_it_stopped(tmp_path: Path) -> None:
    names = [f"s{i}" for i in range(1, 7)]
    stories = write(tmp_path / "stories", {n: big_story(50, 20 + i)
                                           for i, n in enumerate(names)})
    out = tmp_path / "out"
    proc = subprocess.Popen(padlc("batch", *stories, "-o", str(out), "--workers", "1"),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)           # its pool worker goes with it
    try:
        wait_for(lambda: sum((out / n / STAMP).exists() for n in names) >= 2, 60,
                 "two stories to finish")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)
        err = proc.stderr.read().decode() if proc.stderr else ""
        if proc.stderr:
            proc.stderr.close()
    done = {n for n in names if (out / n / STAMP).exists()}
    assert {"s1", "s2"} <= done, done
    assert len(done) < len(names), done
    assert not (out / SUMMARY).exists()
    assert "[1/6] ok" in err
    for n in names:                         # whatever is there is complete
        for f in (out / n).glob("*.pcal") if (out / n).is_dir() else ():
            pcal.read(str(f))
    r = invoke("batch", *stories, "-o", str(out), "--workers", "0")
    assert r.exit_code == 0, r.output
    assert statuses(out) == {n: "skipped" if n in done else "ok" for n in names}
    for entry in summary(out).values():
        [output] = entry["outputs"]
        assert pcal.read(output).frame_count == 50 * 61


def _group_alive(pgid: int) -> bool:
    """Whether a process of group ``pgid`` is still there (zombies excepted)."""
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            state, _, pgrp = stat[stat.rindex(")") + 2:].split()[:3]
            if int(pgrp) == pgid and state != "Z":
                return True
    return False


@pytest.mark.slow
@fork_warning
@pytest.mark.parametrize("sig, workers, group", [
    (signal.SIGINT, "2", True),         # Ctrl-C in a terminal: the workers get it too
    (signal.SIGTERM, "2", False),       # kill PID: the batch ends its workers itself
    (signal.SIGINT, "0", False),        # the story running in the batch's own process
], ids=["SIGINT-pool-group", "SIGTERM-pool", "SIGINT-serial"])
def test_a_stopped_batch_writes_its_summary_and_resumes(
        tmp_path: Path, sig: signal.Signals, workers: str, group: bool) -> None:
    if not Path("/proc/self/stat").exists():
        pytest.skip("needs /proc")
    # s1 finishes first; "long" is being worked on when the signal comes and needs
    # far longer than the grace period; most of the others never start
    names = ["s1", "long", *[f"s{i}" for i in range(2, 11)]]
    stories = write(tmp_path / "stories", {n: big_story(300, 30) if n == "long" else
                                           big_story(20, 30 + i) for i, n in enumerate(names)})
    out = tmp_path / "out"
    # "long" compiles in about 0.5-1 s on a loaded 2-core machine: a grace period
    # well under that, or it may finish in time
    env = {**os.environ, "PADLC_BATCH_GRACE": "0.1"}
    proc = subprocess.Popen(padlc("batch", *stories, "-o", str(out), "--workers", workers),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)
    try:
        # a first story done, and "long" begun (its job folder is made when it starts):
        # a serial batch starts "long" only after writing s1's stamp
        wait_for(lambda: (any((out / n / STAMP).exists() for n in names)
                          and (out / "long").is_dir()) or proc.poll() is not None, 60,
                 "a first story to finish and 'long' to start")
        assert proc.poll() is None, "the batch ended before the signal"
        if group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=60)   # a hang fails here
        wait_for(lambda: not _group_alive(proc.pid), 30, "the workers to end")
    finally:
        if _group_alive(proc.pid):      # the batch, or workers it left behind
            os.killpg(proc.pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.communicate()
    assert proc.returncode == 128 + sig, stderr
    assert "Traceback" not in stderr
    assert f"padlc: interrupted by {sig.name}" in stderr
    s = summary(out)
    assert s.keys() == set(names)
    done = {n for n, e in s.items() if e["status"] == "ok"}
    assert "s1" in done
    assert set(statuses(out).values()) <= {"ok", "interrupted"}
    assert s["long"]["status"] == "interrupted"
    assert s["long"]["attempts"] == 1
    assert sum(e["attempts"] == 0 for e in s.values()) >= 5, s      # never started
    assert (f"{len(names)} stories: {len(done)} done, 0 up to date, 0 failed, "
            f"{len(names) - len(done)} not run (interrupted)\n") in stdout
    for n in names:                     # only finished stories have a stamp
        assert (out / n / STAMP).is_file() == (n in done), n
    stray = [f.name for f in out.rglob("*") if f.name.endswith((".tmp", ".probe"))]
    assert not stray
    # a rerun skips what was done and does the rest
    r = invoke("batch", *stories, "-o", str(out), "--workers", "2")
    assert r.exit_code == 0, r.output
    assert statuses(out) == {n: "skipped" if n in done else "ok" for n in names}
    for entry in summary(out).values():
        [output] = entry["outputs"]
        assert pcal.read(output).subjects


def test_a_stopped_runner_raises_a_plain_exception_not_an_exit(tmp_path: Path) -> None:
    """The library does not end the process: a stopped runner writes summary.json
    and raises BatchInterrupted (no SystemExit); the CLI exits with its status."""
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers need the main thread")
    stories = write(tmp_path / "stories", {f"s{i}": small_story(10 + i) for i in range(3)})
    out = tmp_path / "out"
    jobs = batch.make_jobs(stories, str(out), False, None, 0)

    def report(r: JobResult) -> None:       # a SIGTERM right after the first story
        os.kill(os.getpid(), signal.SIGTERM)

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(batch.BatchInterrupted) as e:
        batch.run_serial(jobs, report)
    assert signal.getsignal(signal.SIGTERM) == before           # the batch's handler is gone
    assert not isinstance(e.value, SystemExit)
    assert (e.value.signum, e.value.status) == (signal.SIGTERM, 143)
    assert str(e.value) == "interrupted by SIGTERM: 2 stories not run"
    assert [r.status for r in e.value.results] == ["ok", "interrupted", "interrupted"]
    assert statuses(out) == {"s0": "ok", "s1": "interrupted", "s2": "interrupted"}


# 8. progress ----------------------------------------------------------------------

def test_progress_is_plain_lines_when_not_a_terminal(tmp_path: Path) -> None:
    stories = write(tmp_path / "stories", {"a": small_story(10), "b": SYNTAX_ERROR,
                                           "c": small_story(20)})
    out = tmp_path / "out"
    r = invoke("batch", *stories, "-o", str(out), "--workers", "0")
    assert r.exit_code == 1
    line = re.compile(r"^\[(\d)/3\] (ok|failed|skipped) (\S+) \(\d+ stories/min\)$")
    lines = r.stderr.splitlines()
    assert "\r" not in r.stderr, r.stderr
    assert len(lines) == 3, r.stderr
    got = [line.match(x) for x in lines]
    assert all(got), lines
    assert [m.group(1) for m in got] == ["1", "2", "3"]           # type: ignore[union-attr]
    assert [(m.group(2), m.group(3)) for m in got] == [           # type: ignore[union-attr]
        ("ok", stories[0]), ("failed", stories[1]), ("ok", stories[2])]
    assert r.stdout.startswith("3 stories: 2 done, 0 up to date, 1 failed\n")
    r2 = invoke("batch", *stories, "-o", str(out), "--workers", "0")
    assert [x.split()[1] for x in r2.stderr.splitlines()] == ["skipped", "failed", "skipped"]


def test_quiet_batch_prints_errors_and_the_table_only(tmp_path: Path) -> None:
    # carol is no declared character: the story compiles, with warnings
    warned = f"fps 30.\n{CHARACTER}\nwalk, carol, 0-60, (0, 0, 0), target: (20, 0, 20).\n"
    stories = write(tmp_path / "stories", {"warned": warned, "bad": SYNTAX_ERROR})
    loud = invoke("batch", *stories, "-o", str(tmp_path / "loud"), "--workers", "0")
    quiet = invoke("batch", *stories, "-o", str(tmp_path / "quiet"), "--workers", "0", "-q")
    assert loud.exit_code == 1
    assert quiet.exit_code == 1
    assert len(loud.stderr.splitlines()) == 2, loud.stderr        # the progress lines
    assert quiet.stderr == ""                                      # no progress
    head, *failed = quiet.stdout.splitlines()
    assert head == "2 stories: 1 done, 0 up to date, 1 failed"     # no warning count
    assert re.fullmatch(re.escape(head) + r"; \d+ warnings? in 1 story \(see summary\.json\)",
                        loud.stdout.splitlines()[0]), loud.stdout
    assert failed == loud.stdout.splitlines()[1:]                  # the error is kept
    assert failed == [f"  failed  {stories[1]}: {summary(tmp_path / 'quiet')['bad']['error']}"
                      .splitlines()[0]]
    assert summary(tmp_path / "quiet")["warned"]["warnings"]       # still recorded


# 4b. a lost Dask worker ---------------------------------------------------------

@pytest.mark.slow
@dask_warnings
def test_dask_batch_survives_a_killed_worker(tmp_path: Path) -> None:
    from distributed import LocalCluster

    jobs = {**KILL_JOBS, "slowA": big_story(150, 13), "slowB": big_story(150, 14)}
    stories = write(tmp_path / "stories", jobs)
    out = tmp_path / "out"
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=None)
    try:
        victim = next(iter(cluster.workers.values())).process.pid
        assert victim is not None
        proc = subprocess.Popen(padlc("batch", *stories, "-o", str(out), "--scheduler",
                                      cluster.scheduler_address),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            wait_for(lambda: sum((out / n / STAMP).exists() for n in jobs) >= 2
                     or proc.poll() is not None, 90, "two stories to finish")
            assert proc.poll() is None, "the batch ended before the kill"
            os.kill(victim, signal.SIGKILL)
            done_at_kill = {n for n in jobs if (out / n / STAMP).exists()}
            stdout, stderr = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    finally:
        cluster.close()
    assert proc.returncode == 0, stderr
    assert f"{len(jobs)} stories: " in stdout
    assert ", 0 failed" in stdout
    assert sum((out / n / STAMP).exists() for n in jobs) == len(jobs)
    s = summary(out)
    assert s.keys() == jobs.keys()
    for name, entry in s.items():
        # a job done on the killed worker whose result was not yet collected is run
        # again by the scheduler, and then finds its own outputs up to date
        assert entry["status"] == "ok" or (entry["status"] == "skipped"
                                           and name in done_at_kill), (name, entry)
        [output] = entry["outputs"]
        assert pcal.read(output).subjects
