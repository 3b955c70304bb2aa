"""Hardening, round two (issue 16): a batch on Dask cannot be stalled by one story.

A Dask worker runs its tasks in threads, where SIGALRM cannot reach: each story
runs in a child process of the worker (``run_job_limited``), killed at the
story's time limit.  Every run here is bounded (a test timeout as a hang guard,
the child's own limit), so a regression fails instead of hanging.
"""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from padlc import batch, pcal
from padlc.batch import STAMP, SUMMARY, JobResult
from padlc.batch.runners import run_job_limited

CHARACTER = "character a: human, height 30, width 4, arm 10."


def quick_story(k: int) -> str:
    return f"fps 30.\n{CHARACTER}\nwalk, a, 0-60, (0, 0, 0), target: ({k}, 0, 0).\n"


def slow_story(statements: int) -> str:
    """Walks back and forth: many seconds of planning (minutes at 6,000 statements)."""
    lines = ["fps 30.", CHARACTER]
    for i in range(statements):
        at = "(0, 0, 0)" if i == 0 else "here"
        target = "(40, 0, 0)" if i % 2 == 0 else "(0, 0, 0)"
        lines.append(f"walk, a, {61 * i}-{61 * i + 60}, {at}, target: {target}.")
    return "\n".join(lines) + "\n"


def write(folder: Path, stories: dict[str, str]) -> list[str]:
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name, text in stories.items():
        (folder / f"{name}.padl").write_text(text, encoding="utf-8")
        out.append(str(folder / f"{name}.padl"))
    return out


def partials(folder: Path) -> list[Path]:
    return [p for p in folder.rglob(".*") if p.name.endswith((".tmp", ".probe"))]


def test_a_limited_job_gives_the_same_result_as_in_process(tmp_path: Path) -> None:
    [story] = write(tmp_path / "in", {"q": quick_story(20)})
    [job] = batch.make_jobs([story], str(tmp_path / "out"), False, None, 0)
    r = run_job_limited(job, timeout=120)
    assert isinstance(r, JobResult) and r.status == "ok", r.error
    first = Path(r.outputs[0]).read_bytes()
    (job.folder / STAMP).unlink()
    again = batch.run_job(job)
    assert again.status == "ok"
    assert Path(again.outputs[0]).read_bytes() == first
    assert pcal.read(r.outputs[0]).subjects


def test_a_limited_job_past_its_time_is_killed_and_forgotten(tmp_path: Path) -> None:
    [story] = write(tmp_path / "in", {"slow": slow_story(6000)})
    [job] = batch.make_jobs([story], str(tmp_path / "out"), False, None, 0)
    r = run_job_limited(job, timeout=3)
    assert r.status == "failed"
    assert r.error is not None and r.error.startswith(f"{story}: error: timed out after 3 s")
    assert r.seconds == {"timeout": 3}
    assert not (job.folder / STAMP).exists()
    assert not partials(tmp_path / "out")


def test_a_child_that_dies_is_a_failed_story_not_a_lost_worker(tmp_path: Path,
                                                               monkeypatch: Any) -> None:
    [story] = write(tmp_path / "in", {"q": quick_story(10)})
    [job] = batch.make_jobs([story], str(tmp_path / "out"), False, None, 0)
    # the child kills itself before it runs the job (as the OOM killer would)
    monkeypatch.setattr("padlc.batch.runners._CHILD",
                        "import os, signal; os.kill(os.getpid(), signal.SIGKILL)")
    r = run_job_limited(job, timeout=60)
    assert r.status == "failed"
    assert r.error is not None and "died (killed by SIGKILL, 2 attempts)" in r.error
    assert r.attempts == 2


def test_the_child_protocol_is_a_pickled_job_in_and_a_result_out(tmp_path: Path) -> None:
    """The child's stdout carries the result alone, whatever the job prints."""
    [story] = write(tmp_path / "in", {"q": quick_story(30)})
    [job] = batch.make_jobs([story], str(tmp_path / "out"), False, None, 0)
    code = ("import padlc.batch.runners as r\n"
            "run = r.run_job\n"
            "r.run_job = lambda job: (print('noise'), run(job))[1]\n"
            "r._child_main()\n")
    p = subprocess.run([sys.executable, "-c", code], input=pickle.dumps(job),
                       capture_output=True, timeout=120, check=False)
    assert p.returncode == 0, p.stderr.decode()
    r = pickle.loads(p.stdout)
    assert r.status == "ok"
    assert b"noise" in p.stderr


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::ResourceWarning")
@pytest.mark.filterwarnings("ignore:Port .* is already in use:UserWarning")
def test_a_dask_story_past_the_timeout_is_stopped_and_reported(tmp_path: Path) -> None:
    """On a threaded Dask worker (no SIGALRM there) a story past ``timeout`` is
    stopped and reported; the other stories of the batch finish."""
    from distributed import LocalCluster

    stories = write(tmp_path / "in", {"slow": slow_story(6000),
                                      **{f"q{k}": quick_story(k) for k in (10, 20, 30)}})
    out = tmp_path / "out"
    jobs = batch.make_jobs(stories, str(out), False, None, 0)
    got: list[JobResult] = []
    cluster = LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp",
                           host="127.0.0.1", dashboard_address=None)
    try:
        alarm = signal.signal(signal.SIGALRM, lambda *a: pytest.fail("the batch hung"))
        signal.alarm(240)                   # a hang guard, not a measurement
        try:
            results = batch.run_dask(jobs, cluster.scheduler_address, got.append, timeout=5)
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, alarm)
    finally:
        cluster.close()
    by = {r.name: r for r in results}
    assert by["slow"].status == "failed"
    assert by["slow"].error is not None and "timed out after 5 s" in by["slow"].error
    assert {n: by[n].status for n in ("q10", "q20", "q30")} == dict.fromkeys(
        ("q10", "q20", "q30"), "ok")
    assert len(got) == 4
    assert not (out / "slow" / STAMP).exists()
    assert not partials(out)
    assert not (out / SUMMARY).exists() or json.loads((out / SUMMARY).read_text("utf-8"))


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, waiting for a reaper, does not)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_the_child_ends_when_its_worker_dies(tmp_path: Path) -> None:
    """A worker killed while its story runs does not leave the story running: the
    child sees its parent go and ends."""
    [story] = write(tmp_path / "in", {"slow": slow_story(6000)})
    [job] = batch.make_jobs([story], str(tmp_path / "out"), False, None, 0)
    # a stand-in worker: starts the child the way run_job_limited does, says its
    # pid, and is killed
    worker = (
        "import pickle, subprocess, sys, time\n"
        "from padlc.batch.runners import _child_env, child_command\n"
        "job = sys.stdin.buffer.read()\n"
        "p = subprocess.Popen(child_command(), stdin=subprocess.PIPE,"
        " stdout=subprocess.DEVNULL, env=_child_env(), start_new_session=True)\n"
        "p.stdin.write(job); p.stdin.close()\n"
        "print(p.pid, flush=True)\n"
        "time.sleep(600)\n")
    w = subprocess.Popen([sys.executable, "-c", worker], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=False)
    try:
        assert w.stdin is not None and w.stdout is not None
        w.stdin.write(pickle.dumps(job))
        w.stdin.close()
        child = int(w.stdout.readline())
        assert _alive(child)
    finally:
        w.kill()
        w.wait(30)
        if w.stdout is not None:
            w.stdout.close()
    for _ in range(300):                    # the child looks at its parent each second
        if not _alive(child):
            break
        time.sleep(0.1)
    else:
        os.kill(child, signal.SIGKILL)
        pytest.fail("the child outlived its worker by 30 s")
