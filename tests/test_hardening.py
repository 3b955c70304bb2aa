"""Hardening, round two (issue 16): each test reproduces one attack.

Attacks that could hang or exhaust the machine if they regressed (FIFOs, /dev/zero,
huge files, silent servers) run padlc in a subprocess under ``timeout`` and an
address-space limit (``RLIMIT_AS``), so that a regression fails the test instead.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from padlc import fileio, pcal
from padlc.batch import STAMP, SUMMARY
from padlc.cli import cli
from padlc.errors import InputError, PadlcError, error
from padlc.source import Source

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
CHARACTER = "character a: human, height 30, width 4, arm 10."
STORY = f"fps 30.\n{CHARACTER}\nwalk, a, 0-60, (0, 0, 0), target: (20, 0, 0).\n"
ONE_SUBJECT_PCAL = ("pcal 1.\nfps 30.\nsubject 1 a: human, height 30, width 4, arm 10.\n"
                    "path 1: (0, 0, 0), (30, 0, 0), 0, 40, walk.\n")
MEMORY = 3 << 30            # bytes of address space a bounded padlc may use
posix_only = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs POSIX")


def _limit() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY, MEMORY))


def bounded(*args: str, timeout: float = 60, cwd: Path | None = None
            ) -> subprocess.CompletedProcess[str]:
    """``padlc ARGS`` in a subprocess with a time and an address-space limit; its
    peak resident memory is on the result (``.peak_mib``)."""
    cmd = [sys.executable, "-c", "import resource, sys\nfrom padlc.cli import main\n"
           "try:\n    main(sys.argv[1:])\nfinally:\n"
           "    print(f'PEAK {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}', "
           "file=sys.stderr)", *args]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=cwd,
                       preexec_fn=_limit, check=False)
    lines = r.stderr.splitlines()
    peak = [ln for ln in lines if ln.startswith("PEAK ")]
    r.peak_mib = int(peak[-1].split()[1]) / 1024 if peak else 0.0  # type: ignore[attr-defined]
    r.stderr = "\n".join(ln for ln in lines if not ln.startswith("PEAK ")) + "\n"
    return r


def invoke(*args: str) -> Any:
    try:
        runner = CliRunner(mix_stderr=False)    # type: ignore[call-arg]  # click < 8.2
    except TypeError:
        runner = CliRunner()
    return runner.invoke(cli, list(args), catch_exceptions=False)


def story_file(folder: Path, text: str = STORY, name: str = "s.padl") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(text, encoding="utf-8")
    return p


# 1. outputs ---------------------------------------------------------------------------

def test_dev_null_is_written_through_not_replaced(tmp_path: Path) -> None:
    before = os.stat("/dev/null")
    r = invoke(str(story_file(tmp_path)), "-o", "/dev/null")
    assert r.exit_code == 0, r.output
    after = os.stat("/dev/null")
    assert stat.S_ISCHR(after.st_mode)
    assert (after.st_ino, after.st_rdev) == (before.st_ino, before.st_rdev)
    assert not list(Path("/dev").glob(".null.*"))          # no temporary file beside it


@posix_only
def test_a_fifo_without_a_reader_fails_at_once(tmp_path: Path) -> None:
    fifo = tmp_path / "out.pcal"
    os.mkfifo(fifo)
    r = bounded(str(story_file(tmp_path)), "-o", str(fifo), timeout=30)
    assert r.returncode == 1, r.stderr
    assert f"{fifo}: error: cannot write: no process is reading this FIFO" in r.stderr
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


@posix_only
def test_a_fifo_with_a_reader_gets_the_output(tmp_path: Path) -> None:
    fifo = tmp_path / "out.pcal"
    os.mkfifo(fifo)
    got: list[bytes] = []

    def read() -> None:
        with open(fifo, "rb") as f:
            got.append(f.read())

    t = threading.Thread(target=read, daemon=True)
    t.start()
    time.sleep(0.1)                          # the reader opens first
    r = bounded(str(story_file(tmp_path)), "-o", str(fifo), "-q", timeout=60)
    t.join(10)
    assert r.returncode == 0, r.stderr
    assert got and pcal.loads(got[0].decode()).subjects
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_a_symlink_output_is_followed_and_stays_a_link(tmp_path: Path) -> None:
    target = tmp_path / "real" / "out.pcal"
    target.parent.mkdir()
    target.write_text("old", encoding="utf-8")
    link = tmp_path / "link.pcal"
    link.symlink_to(target)
    r = invoke(str(story_file(tmp_path)), "-o", str(link), "-q")
    assert r.exit_code == 0, r.output
    assert link.is_symlink()
    assert pcal.read(str(target)).subjects
    assert sorted(p.name for p in target.parent.iterdir()) == ["out.pcal"]


def test_a_symlink_loop_output_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    r = invoke(str(story_file(tmp_path)), "-o", str(tmp_path / "a"))
    assert r.exit_code == 1
    assert r.stderr == f"{tmp_path / 'a'}: error: cannot write: is a symbolic link loop\n"


@posix_only
def test_a_socket_output_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "sock"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(path))
        r = invoke(str(story_file(tmp_path)), "-o", str(path))
    assert r.exit_code == 1
    assert "cannot write: is a socket" in r.stderr


def _pcal_and_story(tmp_path: Path) -> tuple[Path, Path]:
    story = story_file(tmp_path)
    out = tmp_path / "s.pcal"
    assert invoke(str(story), "-o", str(out), "-q").exit_code == 0
    return story, out


@pytest.mark.parametrize("case", ["story", "scene", "hardlink", "render-over-pcal",
                                  "report-over-pcal", "map-over-output", "pcal-over-itself",
                                  "json-over-bvh"])
def test_an_output_over_an_input_or_another_output_is_refused_before_any_work(
        tmp_path: Path, case: str) -> None:
    shutil.copy(EXAMPLES / "square.toml", tmp_path)
    story = story_file(tmp_path, STORY.replace("fps 30.", 'scene "square.toml".\nfps 30.'))
    one = tmp_path / "one.pcal"
    one.write_text(ONE_SUBJECT_PCAL, encoding="utf-8")
    if case == "story":
        args, victim, words = [str(story), "-o", str(story)], story, "the output is also the input"
    elif case == "scene":
        victim = tmp_path / "square.toml"
        args, words = [str(story), "-o", str(victim)], "the output is also the scene"
    elif case == "hardlink":
        os.link(story, tmp_path / "alias.pcal")
        args, victim = [str(story), "-o", str(tmp_path / "alias.pcal")], story
        words = f"the output is the same file as the input '{story}'"
    elif case == "render-over-pcal":
        args, victim, words = ["render", str(one), "-o", str(one)], one, "also the PCAL file"
    elif case == "report-over-pcal":
        args, victim = ["render", str(one), "-o", str(tmp_path / "a.bvh"), "--report",
                        str(one)], one
        words = "the report is also the PCAL file"
    elif case == "map-over-output":
        m = tmp_path / "m.png"
        args, victim, words = [str(story), "-o", str(m), "--plot", str(m)], m, \
            "the map is also the output"
    elif case == "pcal-over-itself":
        args, victim, words = ["pcal", str(one), "-o", str(one)], one, "also the input"
    else:
        bvh = tmp_path / "a.bvh"
        assert invoke("render", str(one), "-o", str(bvh), "-q").exit_code == 0
        args, victim, words = ["stats", str(bvh), "--pcal", str(one), "--json", str(bvh)], \
            bvh, "the report is also the input"
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    r = invoke(*args)
    assert r.exit_code == 1, r.output
    assert words in r.stderr, r.stderr
    assert "padlc does not write over its inputs" in r.stderr
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    assert after == before                          # nothing written, nothing replaced
    assert victim.name in after or case == "map-over-output"


def test_two_outputs_to_dev_null_are_fine(tmp_path: Path) -> None:
    one = tmp_path / "one.pcal"
    one.write_text(ONE_SUBJECT_PCAL, encoding="utf-8")
    r = invoke("render", str(one), "-o", "/dev/null", "--report", "/dev/null", "-q")
    assert r.exit_code == 0, r.output
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


@pytest.mark.parametrize("command", ["compile", "pcal", "preview"])
def test_a_trailing_slash_names_a_folder_for_every_command(tmp_path: Path,
                                                           command: str) -> None:
    story, out = _pcal_and_story(tmp_path)
    target = str(tmp_path / "newdir") + "/"
    args = {"compile": [str(story), "-o", target], "pcal": ["pcal", str(out), "-o", target],
            "preview": ["preview", str(tmp_path / "x.bvh"), "-o", target]}[command]
    if command == "preview":
        (tmp_path / "x.bvh").write_text("", encoding="utf-8")
    r = invoke(*args)
    assert r.exit_code in (1, 2), r.output
    assert not (tmp_path / "newdir").exists()       # no file named 'newdir'
    if command != "preview":
        assert f"{target}: error: names a folder (it ends in '/'); give a file name" in r.stderr


def test_render_into_a_trailing_slash_makes_the_folder(tmp_path: Path) -> None:
    one = tmp_path / "one.pcal"
    one.write_text(ONE_SUBJECT_PCAL, encoding="utf-8")
    r = invoke("render", str(one), "-o", str(tmp_path / "newdir") + "/", "-q")
    assert r.exit_code == 0, r.output
    assert "a.bvh" in [p.name for p in (tmp_path / "newdir").iterdir()]


@posix_only
def test_stale_temp_files_of_a_killed_run_are_cleaned(tmp_path: Path) -> None:
    import fcntl

    out = tmp_path / "out.pcal"
    old = time.time() - 3600
    stale = tmp_path / ".out.pcal.abc12345.tmp"
    probe = tmp_path / ".out.pcal.zz_99xyz.probe"
    fresh = tmp_path / ".out.pcal.fresh123.tmp"       # a live writer's, just made
    locked = tmp_path / ".out.pcal.locked12.tmp"      # a live writer's, old but locked
    other = tmp_path / ".other.pcal.abc12345.tmp"     # another output's
    mine_not = tmp_path / ".out.pcal.tmp"             # not our pattern
    for f in (stale, probe, fresh, locked, other, mine_not):
        f.write_text("partial", encoding="utf-8")
        if f is not fresh:
            os.utime(f, (old, old))
    fd = os.open(locked, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        r = invoke(str(story_file(tmp_path)), "-o", str(out), "-q")
    finally:
        os.close(fd)
    assert r.exit_code == 0, r.output
    left = {p.name for p in tmp_path.iterdir()}
    assert stale.name not in left and probe.name not in left
    assert {fresh.name, locked.name, other.name, mine_not.name} <= left


# 2. reads -------------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["fifo", "device", "directory", "loop", "broken-link",
                                  "too-large"])
def test_read_capped_accepts_regular_files_only(tmp_path: Path, kind: str) -> None:
    p = tmp_path / "x"
    if kind == "fifo":
        os.mkfifo(p)
        words = "is a FIFO (named pipe), not a file"
    elif kind == "device":
        p, words = Path("/dev/zero"), "is a device, not a file"
    elif kind == "directory":
        p.mkdir()
        words = "is a directory, not a file"
    elif kind == "loop":
        p.symlink_to(tmp_path / "y")
        (tmp_path / "y").symlink_to(p)
        words = "is a symbolic link loop"
    elif kind == "broken-link":
        p.symlink_to(tmp_path / "nowhere")
        words = f"is a broken symbolic link (to '{tmp_path / 'nowhere'}')"
    else:
        p.write_bytes(b"x" * 101)
        words = "story is larger than the limit of 100 bytes"
    with pytest.raises(InputError) as e:
        fileio.read_capped(p, 100, "story")
    assert e.value.render() == f"{p}: error: {words}"


def test_read_capped_reads_at_most_the_cap(tmp_path: Path) -> None:
    p = tmp_path / "x"
    p.write_bytes(b"y" * 100)
    assert fileio.read_capped(p, 100) == b"y" * 100


@pytest.mark.parametrize("command", ["check", "pcal", "render", "stats-pcal"])
@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "huge"])
def test_endless_and_huge_inputs_are_refused_in_bounded_memory(tmp_path: Path, command: str,
                                                               kind: str) -> None:
    if kind == "fifo":
        path = tmp_path / "in.padl"
        os.mkfifo(path)                       # nobody writes: reading would block for ever
    elif kind == "dev-zero":
        path = Path("/dev/zero")
    else:
        path = tmp_path / "in.padl"           # 200 MB, sparse: no disk used
        with open(path, "wb") as f:
            f.truncate(200 * 1024 * 1024)
    args = {"check": ["check", str(path)], "pcal": ["pcal", str(path)],
            "render": ["render", str(path)],
            "stats-pcal": ["stats", str(tmp_path / "none.bvh"), "--pcal", str(path)]}[command]
    if command == "render" and path.suffix == ".padl":
        path = path.rename(path.with_suffix(".pcal"))
        args = ["render", str(path)]
    r = bounded(*args, timeout=60)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    expected = {"fifo": "is a FIFO (named pipe), not a file",
                "dev-zero": "is a device, not a file",
                "huge": "larger than the limit of 67,108,864 bytes"}[kind]
    assert expected in r.stderr, r.stderr
    assert r.peak_mib < 600, r.peak_mib       # the cap, not the file, sets the memory


def test_a_nul_in_a_file_name_is_an_error() -> None:
    with pytest.raises(InputError) as e:
        fileio.read_capped("a\0b", 10)
    assert "NUL" in e.value.render()


# 3. tracebacks found -------------------------------------------------------------------

@pytest.mark.parametrize("param", ["speed: 1e400", "speed: -1e400", "offset: (1, 1e999, 0)"])
def test_an_infinite_extra_parameter_is_a_positioned_error(tmp_path: Path, param: str) -> None:
    story = story_file(tmp_path, STORY.replace("target: (20, 0, 0)",
                                               f"target: (20, 0, 0), {param}"))
    for args in (["check", str(story)], [str(story), "-o", str(tmp_path / "o.pcal")]):
        r = invoke(*args)
        assert r.exit_code == 1, r.output
        assert f"{story}:3:" in r.stderr
        assert "is beyond the largest number" in r.stderr
        assert "Traceback" not in r.stderr
    assert not (tmp_path / "o.pcal").exists()


@pytest.mark.parametrize("edit, words", [
    (("(30, 0, 0)", "(1e155, 0, 0)"), "coordinates must be from -10000000 to 10000000"),
    (("height 30", "height 1e300"), "height must be from 0.001 to 1000000"),
    (("width 4", "width 0.0000001"), "width must be from 0.001 to 1000000"),
    (("walk.", "walk, speed: 1e400."), "parameter 'speed' must be a finite number"),
    (("fps 30.", "fps 1e-300."), "fps must be from 0.001 to 1000, not 1e-300"),
])
def test_the_pcal_reader_enforces_the_documented_limits(edit: tuple[str, str],
                                                        words: str) -> None:
    text = ONE_SUBJECT_PCAL.replace(*edit)
    with pytest.raises(PadlcError) as e:
        pcal.loads(text, "x.pcal")
    assert words in e.value.render()
    assert "x.pcal:" in e.value.render()


def test_pcal_json_form_enforces_the_limits_too() -> None:
    doc = json.loads(pcal.dumps(pcal.loads(ONE_SUBJECT_PCAL), "json"))
    doc["paths"][0]["start"] = [1e155, 0, 0]
    with pytest.raises(PadlcError) as e:
        pcal.loads(json.dumps(doc), "x.json")
    assert "coordinates must be from" in e.value.render()


@pytest.mark.parametrize("cell", ["inf", "nan", "-inf", "1e300", "0", "1e-300"])
def test_cell_must_be_finite_and_in_range(tmp_path: Path, cell: str) -> None:
    r = invoke(str(story_file(tmp_path)), "-o", str(tmp_path / "o.pcal"), "--cell", cell)
    assert r.exit_code == 2, r.output
    assert "--cell" in r.stderr
    assert "Traceback" not in r.stderr


def test_cell_in_a_pcal_file_has_the_same_range() -> None:
    text = ONE_SUBJECT_PCAL.replace("fps 30.", "fps 30.\noptions cell: 1e300.")
    with pytest.raises(PadlcError) as e:
        pcal.loads(text, "x.pcal")
    assert "option 'cell' must be from 1e-06 to 1e+07" in e.value.render()


@pytest.mark.parametrize("fps, ok", [("1e-300", False), ("0.0001", False), ("0.001", True),
                                     ("1000", True), ("1000.5", False)])
def test_one_fps_range_for_stories_and_pcal(tmp_path: Path, fps: str, ok: bool) -> None:
    story = story_file(tmp_path, STORY.replace("fps 30.", f"fps {fps}."))
    r = invoke("check", str(story))
    assert (r.exit_code == 0) == ok, r.output
    if not ok:
        assert f"fps must be from 0.001 to 1000, not {fps}" in r.stderr
    text = ONE_SUBJECT_PCAL.replace("fps 30.", f"fps {fps}.")
    if ok:
        pcal.loads(text)
    else:
        with pytest.raises(PadlcError):
            pcal.loads(text)


def test_preview_fps_is_finite() -> None:
    r = invoke("preview", "x.bvh", "-o", "x.gif", "--fps", "nan")
    assert r.exit_code == 2
    assert "--fps" in r.stderr


@pytest.fixture()
def quick_handshake(monkeypatch: pytest.MonkeyPatch) -> None:
    from padlc.batch import runners
    monkeypatch.setattr(runners, "HANDSHAKE_TIMEOUT", 0.5)


def _server(behaviour: str) -> tuple[socket.socket, threading.Thread]:
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held: list[socket.socket] = []

    def serve() -> None:
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            if behaviour == "http":
                c.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")
            held.append(c)                    # "silent": accept, say nothing

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    return srv, t


@pytest.mark.parametrize("behaviour, words", [
    ("silent", "it accepted the connection but sent nothing within 0.5 s"),
    ("http", "it answered in another protocol ('HTTP/1.1...')"),
    ("closed", "cannot reach the Dask scheduler"),
])
def test_a_hostile_scheduler_fails_fast(tmp_path: Path, quick_handshake: None, behaviour: str,
                                        words: str) -> None:
    story = story_file(tmp_path)
    if behaviour == "closed":
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()                              # nobody listens there now
        srv = None
    else:
        srv, _ = _server(behaviour)
        port = srv.getsockname()[1]
    # a hang guard, not a measurement: the message says the handshake's own bound
    old = signal.signal(signal.SIGALRM, lambda *a: pytest.fail("the handshake hung"))
    signal.alarm(60)
    try:
        r = invoke("batch", str(story), "-o", str(tmp_path / "out"), "--scheduler",
                   f"tcp://127.0.0.1:{port}")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
        if srv is not None:
            srv.close()
    assert r.exit_code == 1, r.output
    assert words in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert not list(tmp_path.rglob("*.pcal"))


# 4. messages ---------------------------------------------------------------------------

def test_control_and_bidi_characters_are_escaped_in_errors(tmp_path: Path) -> None:
    line = "walk, a\u202e\x1b[2J\r, 0-60, (0, 0, 0) target: (20, 0, 0)."
    story = story_file(tmp_path, f"fps 30.\n{CHARACTER}\n{line}\n")
    r = invoke("check", str(story))
    assert r.exit_code == 1
    assert "\x1b" not in r.stderr and "\u202e" not in r.stderr and "\r" not in r.stderr
    assert "\\u202e\\x1b[2J\\r" in r.stderr


def test_the_caret_follows_the_escaped_line() -> None:
    src = Source("s.padl", "walk, \x1bbob, x.\n")
    text = error("here", src.span(1, 13, 1, 14)).render()
    shown, caret = text.splitlines()[1:3]
    assert shown == " 1 | walk, \\x1bbob, x."
    assert caret.index("^") == shown.index("x.")


def test_escape_keeps_ordinary_text() -> None:
    from padlc.errors import escape_display
    assert escape_display("café 房 ß\t😀") == "café 房 ß\t😀"
    assert escape_display("a\nb", keep_newlines=True) == "a\nb"
    assert escape_display("a\nb\r") == "a\\nb\\r"


# 5. batch ------------------------------------------------------------------------------

def _batch(*args: str) -> Any:
    r = invoke("batch", *args, "--workers", "0")
    return r


def _statuses(out: Path) -> dict[str, str]:
    data = json.loads((out / SUMMARY).read_text(encoding="utf-8"))
    return {s["name"]: s["status"] for s in data["stories"]}


def test_resume_hashes_the_scene_the_compile_read_not_a_comment(tmp_path: Path) -> None:
    folder = tmp_path / "stories"
    folder.mkdir()
    shutil.copy(EXAMPLES / "square.toml", folder / "real.toml")
    shutil.copy(EXAMPLES / "square.toml", folder / "decoy.toml")
    story = story_file(folder, '# scene "decoy.toml".\nscene "real.toml".\n' + STORY.replace(
        "(0, 0, 0), target: (20, 0, 0)", "(10, 0, 10), target: (20, 0, 10)"))
    out = tmp_path / "out"
    assert _batch(str(story), "-o", str(out)).exit_code == 0
    assert _batch(str(story), "-o", str(out)).exit_code == 0
    assert _statuses(out) == {"s": "skipped"}
    with open(folder / "real.toml", "a", encoding="utf-8") as f:
        f.write("# the real scene changed\n")
    assert _batch(str(story), "-o", str(out)).exit_code == 0
    assert _statuses(out) == {"s": "ok"}                      # redone
    with open(folder / "decoy.toml", "a", encoding="utf-8") as f:
        f.write("# the decoy changed\n")
    assert _batch(str(story), "-o", str(out)).exit_code == 0
    assert _statuses(out) == {"s": "skipped"}                 # a comment is not read
    stamp = json.loads((out / "s" / STAMP).read_text(encoding="utf-8"))
    assert [Path(p).name for p, _ in stamp["inputs"]] == ["s.padl", "real.toml"]


@posix_only
def test_a_comment_naming_a_fifo_or_dev_zero_is_never_read(tmp_path: Path) -> None:
    folder = tmp_path / "stories"
    folder.mkdir()
    os.mkfifo(folder / "fifo")
    story = story_file(folder, '# scene "fifo".\n# scene "/dev/zero".\n' + STORY)
    out = tmp_path / "out"
    for _ in range(2):                                        # the run, then the resume
        r = bounded("batch", str(story), "-o", str(out), "--workers", "0", timeout=60)
        assert r.returncode == 0, r.stderr
        assert r.peak_mib < 600
    assert _statuses(out) == {"s": "skipped"}


def test_scene_inputs_stay_inside_the_scene_folder(tmp_path: Path) -> None:
    from padlc.batch.jobs import scene_inputs
    (tmp_path / "m.obj").write_text("", encoding="utf-8")
    toml = tmp_path / "s.toml"
    toml.write_text('[[object]]\nname = "a"\nfile = "m.obj"\n[[object]]\nname = "b"\n'
                    'file = "../../etc/passwd"\n[[object]]\nname = "c"\nfile = "/etc/passwd"\n'
                    '[[object]]\nname = "d"\nfile = "https://x/y.glb"\n', encoding="utf-8")
    assert scene_inputs(toml) == [str(toml), str(tmp_path / "m.obj")]
    gltf = tmp_path / "s.gltf"
    gltf.write_text(json.dumps({"buffers": [{"uri": "b%20in.bin"}, {"uri": "../x.bin"},
                                            {"uri": "data:application/octet-stream;base64,AA"}]}),
                    encoding="utf-8")
    assert scene_inputs(gltf) == [str(gltf), str(tmp_path / "b in.bin")]


def test_bvh_files_of_a_render_turned_off_are_removed(tmp_path: Path) -> None:
    story = story_file(tmp_path / "stories")
    out = tmp_path / "out"
    r = _batch(str(story), "-o", str(out), "--render")
    assert r.exit_code == 0, r.output
    assert (out / "s" / "a.bvh").is_file()
    r = _batch(str(story), "-o", str(out))
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in (out / "s").iterdir()) == [STAMP, "s.pcal"]   # sidecars too
    data = json.loads((out / SUMMARY).read_text(encoding="utf-8"))
    assert [Path(o).name for o in data["stories"][0]["outputs"]] == ["s.pcal"]


def test_story_names_stay_inside_out_dir_and_never_take_reserved_names(tmp_path: Path) -> None:
    folder = tmp_path / "stories"
    names = ["...padl", "summary.json.padl", "SUMMARY.JSON.padl", ".padlc-stamp.padl",
             "con.padl", "Case.padl", "case.padl"]
    stories = [str(story_file(folder, name=n)) for n in names]
    out = tmp_path / "deep" / "out"
    r = _batch(*stories, "-o", str(out))
    assert r.exit_code == 0, r.output
    data = json.loads((out / SUMMARY).read_text(encoding="utf-8"))
    assert len(data["stories"]) == len(names)                 # the summary is intact
    folders = [s["name"] for s in data["stories"]]
    assert len({f.casefold() for f in folders}) == len(folders)
    for s in data["stories"]:
        [o] = s["outputs"]
        assert Path(o).resolve().parent.parent == out.resolve()
        assert s["status"] == "ok"
    assert sorted(p.name for p in (tmp_path / "deep").iterdir()) == ["out"]
    assert not any(f.startswith(".") or f.casefold() in ("summary.json", "con")
                   for f in folders)


def test_folder_name_rules() -> None:
    from padlc.batch.jobs import folder_name
    assert folder_name("..") == "story_"
    assert folder_name("") == "story"
    assert folder_name("summary.json") == "summary.json_"
    assert folder_name("a/b\x1b") == "a_b_"
    assert folder_name("village") == "village"
    assert len(folder_name("x" * 300)) <= 120



@pytest.mark.parametrize("args_of", [
    lambda d: ["check", str(story_file(d, STORY.replace("(20, 0, 0)", "(1e308, 0, 0)")))],
    lambda d: ["render", str(_write(d / "p.pcal", ONE_SUBJECT_PCAL.replace(
        "(30, 0, 0)", "(1e308, -1e308, 1e308)")))],
], ids=["story", "pcal"])
def test_huge_coordinates_give_an_error_not_numpy_warnings(tmp_path: Path, args_of: Any) -> None:
    r = bounded(*args_of(tmp_path), timeout=60)
    assert r.returncode == 1, r.stderr
    assert "coordinates must be from -10000000 to 10000000" in r.stderr
    assert "Warning" not in r.stderr and "Traceback" not in r.stderr


def _write(p: Path, text: str) -> Path:
    p.write_text(text, encoding="utf-8")
    return p


@pytest.mark.parametrize("kind", ["fifo", "loop", "directory"])
def test_a_scene_that_is_not_a_file_says_what_it_is(tmp_path: Path, kind: str) -> None:
    if kind == "fifo":
        os.mkfifo(tmp_path / "x.toml")
        words = "scene 'x.toml' is not a file: it is a FIFO (named pipe)"
    elif kind == "loop":
        (tmp_path / "x.toml").symlink_to(tmp_path / "y.toml")
        (tmp_path / "y.toml").symlink_to(tmp_path / "x.toml")
        words = "scene 'x.toml' is a symbolic link loop"
    else:
        (tmp_path / "x.toml").mkdir()
        words = "scene 'x.toml' is not a file: it is a directory"
    story = story_file(tmp_path, 'scene "x.toml".\n' + STORY)
    r = bounded("check", str(story), timeout=30)
    assert r.returncode == 1, r.stderr
    assert f"{story}:1:7: error: {words}" in r.stderr


def test_the_statement_cap_holds_while_parsing(tmp_path: Path) -> None:
    """300,000 statements, three times the cap: refused at statement 100,001 with the
    memory of the cap, not of the story."""
    story = story_file(tmp_path, CHARACTER + "\n" + "".join(
        f"wave, a, {k}, (0, 0, 0).\n" for k in range(300_000)))
    r = bounded("check", str(story), timeout=120)
    assert r.returncode == 1, r.stderr
    assert f"{story}:100002:1: error: the story has more statements than the limit of " \
           "100000" in r.stderr
    assert r.peak_mib < 600, r.peak_mib


def test_pcal_caps_subjects_while_parsing() -> None:
    from dataclasses import replace

    from padlc.config import DEFAULT, Limits
    config = replace(DEFAULT, limits=Limits(max_subjects=2))
    text = "pcal 1.\nfps 30.\n" + "".join(
        f"subject {k} s{k}: human, height 30, width 4, arm 10.\n" for k in range(1, 5))
    with pytest.raises(PadlcError) as e:
        pcal.loads(text, "x.pcal", config)
    assert e.value.render().startswith("x.pcal:5:1: error: more subjects than the limit of 2")


@pytest.mark.parametrize("ref, uri, words", [
    ("../../../../etc/passwd", False, "is outside the folder"),
    ("/etc/passwd", False, "is an absolute path"),
    ("https://example.com/b.bin", True, "is a URL; padlc reads local files only"),
    ("file:///etc/passwd", True, "is a URL"),
    ("sub/%2E%2E/%2E%2E/x.bin", True, "is outside the folder"),
    ("link/x.bin", False, "is outside the folder"),            # a link out of the folder
])
def test_references_resolve_inside_the_naming_files_folder(tmp_path: Path, ref: str, uri: bool,
                                                           words: str) -> None:
    (tmp_path / "scene").mkdir()
    (tmp_path / "scene" / "link").symlink_to(tmp_path)
    with pytest.raises(InputError) as e:
        fileio.resolve_reference(tmp_path / "scene", ref, "s.gltf", "buffer", uri=uri)
    assert e.value.render().startswith("s.gltf: error: buffer ")
    assert words in e.value.render()


def test_references_inside_the_folder_resolve(tmp_path: Path) -> None:
    got = fileio.resolve_reference(tmp_path, "a%20b/c.bin", "s.gltf", uri=True)
    assert got == tmp_path / "a b" / "c.bin"
    assert fileio.resolve_reference(tmp_path, "x/../y.obj", "s.toml") == tmp_path / "x/../y.obj"
    assert fileio.resolve_reference(tmp_path, "/etc/hosts", "s.toml",
                                    allow_outside=True) == Path("/etc/hosts")


def _long_story(statements: int) -> str:
    lines = ["fps 30.", CHARACTER]
    for i in range(statements):
        at = "(0, 0, 0)" if i == 0 else "here"
        target = "(40, 0, 0)" if i % 2 == 0 else "(0, 0, 0)"
        lines.append(f"walk, a, {61 * i}-{61 * i + 60}, {at}, target: {target}.")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("workers", ["0", "2"])
def test_a_story_past_the_batch_timeout_is_stopped_and_reported(tmp_path: Path,
                                                                workers: str) -> None:
    folder = tmp_path / "stories"
    slow = story_file(folder, _long_story(6000), "slow.padl")      # 15 s and more
    quick = [story_file(folder, STORY.replace("(20, 0, 0)", f"({k}, 0, 0)"), f"q{k}.padl")
             for k in (10, 20, 30)]
    out = tmp_path / "out"
    # the subprocess's own timeout is the hang guard: no wall-clock assertion here
    r = bounded("batch", str(slow), *map(str, quick), "-o", str(out), "--workers", workers,
                "--timeout", "5", timeout=120)
    assert r.returncode == 1, r.stderr
    data = {s["name"]: s for s in json.loads((out / SUMMARY).read_text("utf-8"))["stories"]}
    assert data["slow"]["status"] == "failed"
    assert data["slow"]["error"].startswith(f"{slow}: error: timed out after 5 s")
    assert {n: data[n]["status"] for n in ("q10", "q20", "q30")} == dict.fromkeys(
        ("q10", "q20", "q30"), "ok")
    assert not (out / "slow" / STAMP).exists()
    assert not fileio_partials(out)
    assert "timed out after 5 s" in r.stdout


def fileio_partials(folder: Path) -> list[Path]:
    return [p for p in folder.rglob(".*") if p.name.endswith((".tmp", ".probe"))]
