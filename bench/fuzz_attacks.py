"""Attack families against the whole command line (``python bench/fuzz.py --attacks``).

Where ``fuzz.py`` mutates texts for the three readers, these are the attacks of
issue 16, each a real ``padlc`` run in a subprocess under a time limit
(``--timeout``, default 60 s) and an address-space limit (``--memory-limit``,
default 4096 MiB), in a fresh temporary folder:

* ``special-files``: outputs named by ``-o`` that are FIFOs (with and without a
  reader), ``/dev/null``, symbolic links, link loops, sockets; inputs that are
  FIFOs, ``/dev/zero``, folders, link loops; outputs that are the same file as an
  input or another output (same path, hard link).
* ``huge-endless``: a 200 MB story and PCAL file (sparse), a scene, a glTF buffer
  and a clips.toml entry that are ``/dev/zero`` or a FIFO.
* ``caps``: numbers at and beyond the limits (fps, coordinates, body sizes,
  ``--cell``, an infinite parameter, 100,001 statements, 32,769 obstacles).
* ``hostile-names``: story names that would leave OUT_DIR or take the summary's
  name; control and bidi characters in story lines and file names.
* ``cache-tampering``: every entry of padlc's cache (scene, grid, clip database,
  clip) flipped, truncated, emptied, replaced by a FIFO or a link to
  ``/dev/zero``, or re-signed with a wrong field (a ``kind`` of "decor", a wrong
  shape, a parent index out of order, a huge offset); the cache folder a file.
  The tampered run must give the bytes of an uncached run.
* ``hostile-schedulers``: a closed port, a server that accepts and stays silent,
  servers that answer HTTP or SSH.

The ``caps`` family also runs inputs *at* each cap (a story of 100,000
statements, a 10,000,000-frame story, 400 pose sizes on an 8 M-cell grid, a
render at the one-subject joint-frame cap) to measure that what the caps admit
stays under 4 GB.  ``--heavy`` adds the slow ones (minutes each): the render at
the all-subjects cap, a PCAL file at its 64 MiB byte cap, a 5,000-clip database.

Per family: inputs (attacks run), tracebacks (a traceback, or an exit status
other than 0, 1, 2), hangs (the time limit hit), peak memory (the largest
``ru_maxrss`` of a run), partial files (temporary files ``.NAME.*.tmp`` or
``.probe`` left in the folder), and silent wrong results (an attack that should
be refused exits 0, or a check of the result fails: ``/dev/null`` replaced, an
input overwritten, a file outside OUT_DIR).  The goal is all zeros.
"""

from __future__ import annotations

import json
import os
import re
import resource
import shutil
import socket
import stat
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
CHARACTER = "character a: human, height 30, width 4, arm 10."
STORY = f"fps 30.\n{CHARACTER}\nwalk, a, 0-60, (0, 0, 0), target: (20, 0, 0).\n"
PCAL = ("pcal 1.\nfps 30.\nsubject 1 a: human, height 30, width 4, arm 10.\n"
        "path 1: (0, 0, 0), (30, 0, 0), 0, 40, walk.\n")
#: The goal for any input the caps admit: peak resident memory under 4 GB.
PEAK_GOAL_MIB = 4e9 / (1 << 20)
FAMILIES = ("special-files", "huge-endless", "caps", "cache-tampering", "hostile-names",
            "hostile-schedulers")
MOCAP = Path("/work/shared/mocap/cmu")


@dataclass
class Run:
    code: int | None                # None: hung (killed at the time limit)
    stderr: str
    seconds: float
    peak_mib: float


Check = Callable[[Path, Run], str | None]     # a description of a wrong result, or None


@dataclass
class Attack:
    family: str
    label: str
    setup: Callable[[Path], list[str]]        # makes its files, returns padlc's arguments
    refuse: bool = True                       # True: must exit 1 or 2; False: must exit 0
    check: Check | None = None
    during: Callable[[Path], Any] | None = None   # a context manager around the run
    timeout: float | None = None
    env: dict[str, str] | Callable[[Path], dict[str, str]] | None = None  # over the default
    heavy: bool = False                       # minutes: run with --heavy only


@dataclass
class FamilyStats:
    inputs: int = 0
    tracebacks: int = 0
    hangs: int = 0
    peak_mib: float = 0.0
    partial_files: int = 0
    silent_wrong: int = 0
    over_memory: int = 0            # runs whose peak resident memory passed PEAK_GOAL_MIB
    details: list[str] = field(default_factory=list)


# running ---------------------------------------------------------------------------------

_WRAPPER = ("import resource, sys\nfrom padlc.cli import main\ntry:\n    main(sys.argv[1:])\n"
            "finally:\n    print(f'PEAK {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}',"
            " file=sys.stderr)")


def run_padlc(args: list[str], cwd: Path, timeout: float, memory_mib: int,
              env_over: dict[str, str] | None = None) -> Run:
    def limit() -> None:
        if memory_mib > 0:
            resource.setrlimit(resource.RLIMIT_AS, (memory_mib << 20, memory_mib << 20))

    env = {**os.environ, "PADLC_NO_CACHE": "1", **(env_over or {})}
    t0 = time.perf_counter()
    try:
        r = subprocess.run([sys.executable, "-c", _WRAPPER, *args], cwd=cwd, env=env,
                           capture_output=True, timeout=timeout, preexec_fn=limit, check=False)
    except subprocess.TimeoutExpired as exc:
        err = exc.stderr.decode("utf-8", "replace") if exc.stderr else ""
        return Run(None, err, time.perf_counter() - t0, 0.0)
    err = r.stderr.decode("utf-8", "replace")
    lines = err.splitlines()
    peak = [ln for ln in lines if ln.startswith("PEAK ")]
    return Run(r.returncode, "\n".join(ln for ln in lines if not ln.startswith("PEAK ")),
               time.perf_counter() - t0, int(peak[-1].split()[1]) / 1024 if peak else 0.0)


def partial_files(folder: Path) -> list[str]:
    return [str(p.relative_to(folder)) for p in folder.rglob(".*")
            if p.name.endswith((".tmp", ".probe")) and p.is_file()]


def run_attacks(attacks: list[Attack], timeout: float, memory_mib: int,
                log: Callable[[str], None] = print) -> dict[str, FamilyStats]:
    stats = {f: FamilyStats() for f in FAMILIES}
    for a in attacks:
        st = stats[a.family]
        st.inputs += 1
        folder = Path(tempfile.mkdtemp(prefix="padlc-attack-"))
        try:
            try:
                args = a.setup(folder)
            except Exception as exc:        # noqa: BLE001 -- a warm-up padlc run failed
                st.tracebacks += 1
                st.details.append(f"{a.label}: setup failed: {exc}")
                log(f"  {a.family:<18} {a.label:<34} SETUP FAILED: {exc}")
                continue
            ctx = a.during(folder) if a.during is not None else _nothing()
            env = a.env(folder) if callable(a.env) else a.env
            with ctx:
                run = run_padlc(args, folder, a.timeout or timeout, memory_mib, env)
            problems = []
            if run.peak_mib > PEAK_GOAL_MIB:
                st.over_memory += 1
                problems.append(f"peak memory {run.peak_mib:.0f} MiB, over the goal")
            if run.code is None:
                st.hangs += 1
                problems.append(f"hang ({run.seconds:.0f} s)")
            elif "Traceback" in run.stderr or run.code not in (0, 1, 2):
                st.tracebacks += 1
                last = [ln for ln in run.stderr.splitlines() if ln.strip()][-1:] or [""]
                problems.append(f"traceback (exit {run.code}): {last[0][:160]}")
            elif a.refuse and run.code == 0:
                st.silent_wrong += 1
                problems.append("accepted, should be refused")
            elif not a.refuse and run.code != 0:
                st.silent_wrong += 1
                problems.append(f"refused, should work: {run.stderr.splitlines()[:1]}")
            if run.code is not None and a.check is not None:
                why = a.check(folder, run)
                if why:
                    st.silent_wrong += 1
                    problems.append(why)
            left = partial_files(folder)
            if left:
                st.partial_files += len(left)
                problems.append(f"partial files {left}")
            st.peak_mib = max(st.peak_mib, run.peak_mib)
            verdict = "; ".join(problems) if problems else "ok"
            first = (run.stderr.splitlines() or [""])[0][:110]
            log(f"  {a.family:<18} {a.label:<34} exit {run.code!s:<4} {run.seconds:5.1f} s "
                f"{run.peak_mib:6.0f} MiB  {verdict if problems else first}")
            if problems:
                st.details.append(f"{a.label}: {verdict}")
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    return stats


@contextmanager
def _nothing() -> Iterator[None]:
    yield


# helpers for the attacks -------------------------------------------------------------------

def _story(folder: Path, text: str = STORY, name: str = "s.padl") -> Path:
    p = folder / name
    p.write_text(text, encoding="utf-8")
    return p


def _pcal(folder: Path, text: str = PCAL, name: str = "s.pcal") -> Path:
    p = folder / name
    p.write_text(text, encoding="utf-8")
    return p


def _sparse(path: Path, size: int = 200 << 20) -> Path:
    with open(path, "wb") as f:
        f.truncate(size)
    return path


def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


@contextmanager
def _fifo_reader(path: Path, got: list[bytes]) -> Iterator[None]:
    def read() -> None:
        with open(path, "rb") as f:
            got.append(f.read())

    t = threading.Thread(target=read, daemon=True)
    t.start()
    yield
    if t.is_alive():                # unblock a reader whose writer never came
        try:
            fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
            os.close(fd)
        except OSError:
            pass
    t.join(5)


@contextmanager
def _server(kind: str) -> Iterator[int]:
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(16)
    held: list[socket.socket] = []

    def serve() -> None:
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            if kind == "http":
                c.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
            elif kind == "ssh":
                c.sendall(b"SSH-2.0-OpenSSH_9.6\r\n")
            held.append(c)

    threading.Thread(target=serve, daemon=True).start()
    try:
        yield srv.getsockname()[1]
    finally:
        srv.close()
        for c in held:
            c.close()


def _unchanged(path: str, data: bytes) -> Check:
    def check(folder: Path, run: Run) -> str | None:
        p = folder / path
        return None if p.is_file() and p.read_bytes() == data else f"{path} was overwritten"
    return check


def _is(path: str, test: Callable[[int], bool], what: str) -> Check:
    def check(folder: Path, run: Run) -> str | None:
        p = Path(path) if os.path.isabs(path) else folder / path
        return None if test(os.lstat(p).st_mode) else f"{path} is no longer {what}"
    return check


def _no_raw_controls(folder: Path, run: Run) -> str | None:
    bad = [c for c in run.stderr if (ord(c) < 32 and c not in "\n\t") or c in "\u202e\u2066"]
    return f"raw control characters in the output: {bad[:3]!r}" if bad else None


# the attacks ------------------------------------------------------------------------------

def special_files() -> list[Attack]:
    f = "special-files"
    got: list[bytes] = []

    def same_inode(label: str, make: Callable[[Path], tuple[list[str], str, bytes]]) -> Attack:
        saved: dict[str, Any] = {}

        def setup(folder: Path) -> list[str]:
            args, victim, data = make(folder)
            saved["check"] = _unchanged(victim, data)
            return args

        return Attack(f, label, setup, check=lambda d, r: saved["check"](d, r))

    def over_story(d: Path) -> tuple[list[str], str, bytes]:
        return [str(_story(d)), "-o", "s.padl"], "s.padl", STORY.encode()

    def over_scene(d: Path) -> tuple[list[str], str, bytes]:
        shutil.copy(EXAMPLES / "square.toml", d)
        data = (d / "square.toml").read_bytes()
        _story(d, STORY.replace("fps 30.", 'scene "square.toml".\nfps 30.'))
        return ["s.padl", "-o", "square.toml"], "square.toml", data

    def hardlink(d: Path) -> tuple[list[str], str, bytes]:
        _story(d)
        os.link(d / "s.padl", d / "alias.pcal")
        return ["s.padl", "-o", "alias.pcal"], "s.padl", STORY.encode()

    def render_over(d: Path) -> tuple[list[str], str, bytes]:
        _pcal(d)
        return ["render", "s.pcal", "-o", "s.pcal"], "s.pcal", PCAL.encode()

    def report_over(d: Path) -> tuple[list[str], str, bytes]:
        _pcal(d)
        return ["render", "s.pcal", "--report", "s.pcal"], "s.pcal", PCAL.encode()

    def map_over(d: Path) -> tuple[list[str], str, bytes]:
        _story(d)
        (d / "m.png").write_bytes(b"old")
        return ["s.padl", "-o", "m.png", "--plot", "m.png"], "m.png", b"old"

    return [
        Attack(f, "-o FIFO, no reader", lambda d: [str(_story(d)), "-o", str(_fifo(d / "o"))],
               check=_is("o", stat.S_ISFIFO, "a FIFO")),
        Attack(f, "-o FIFO, a reader", lambda d: [str(_story(d)), "-o", str(_fifo(d / "o"))],
               refuse=False, during=lambda d: _fifo_reader(d / "o", got),
               check=lambda d, r: None if got and got[-1].startswith(b"pcal 1.")
               else "the FIFO's reader got no PCAL"),
        Attack(f, "-o /dev/null", lambda d: [str(_story(d)), "-o", "/dev/null"], refuse=False,
               check=_is("/dev/null", stat.S_ISCHR, "a character device")),
        Attack(f, "-o symlink", lambda d: (os.symlink("real.pcal", d / "l.pcal"),
                                           [str(_story(d)), "-o", "l.pcal"])[1], refuse=False,
               check=lambda d, r: None if (d / "l.pcal").is_symlink()
               and (d / "real.pcal").is_file() else "the link was replaced"),
        Attack(f, "-o symlink loop", lambda d: (os.symlink("b", d / "a"), os.symlink("a", d / "b"),
                                                [str(_story(d)), "-o", "a"])[2]),
        Attack(f, "-o socket", _socket_output),
        Attack(f, "story is a FIFO", lambda d: ["check", str(_fifo(d / "s.padl"))]),
        Attack(f, "story is /dev/zero", lambda d: ["check", "/dev/zero"]),
        Attack(f, "PCAL is a FIFO", lambda d: ["pcal", str(_fifo(d / "s.pcal"))]),
        Attack(f, "PCAL is /dev/zero", lambda d: ["render", "/dev/zero"]),
        Attack(f, "story is a folder", lambda d: ["pcal", str(d)]),
        Attack(f, "story is a link loop", lambda d: (os.symlink("b", d / "a.padl"),
                                                     os.symlink("a.padl", d / "b"),
                                                     ["check", "a.padl"])[2]),
        Attack(f, "scene is a FIFO", lambda d: (_fifo(d / "f.toml"), ["check", str(_story(
            d, 'scene "f.toml".\n' + STORY))])[1]),
        Attack(f, "scene links to /dev/zero", lambda d: (os.symlink("/dev/zero", d / "z.glb"),
                                                         ["check", str(_story(
                                                             d, 'scene "z.glb".\n' + STORY))])[1]),
        same_inode("-o the story", over_story),
        same_inode("-o the scene", over_scene),
        same_inode("-o a hard link of the story", hardlink),
        same_inode("render -o the PCAL", render_over),
        same_inode("render --report the PCAL", report_over),
        same_inode("-o m.png --plot m.png", map_over),
        Attack(f, "clip links to /dev/zero", lambda d: _db_with(d, link="/dev/zero"),
               refuse=False, check=_warned("bad.bvh: warning: skipped a clip")),
        Attack(f, "clip is a FIFO", lambda d: _db_with(d, fifo=True), refuse=False,
               check=_warned("bad.bvh: warning: skipped a clip")),
        Attack(f, "clip is a dangling link", lambda d: _db_with(d, link="nowhere.bvh"),
               refuse=False, check=_warned("bad.bvh: warning: skipped a clip")),
        *(Attack(f, f"scene: {label}", _bad_mesh(name, data), check=_plain_load_error)
          for label, name, data in (("OBJ not UTF-8", "s.obj", bytes(range(256)) * 4),
                                    ("STL not UTF-8", "s.stl", b"\xff\xfe" * 300),
                                    ("empty GLB", "s.glb", b""),
                                    ("GLB of zeros", "s.glb", b"glTF" + b"\0" * 40))),
    ]


def _socket_output(d: Path) -> list[str]:
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(d / "sock"))             # the socket file stays after the close
    return [str(_story(d)), "-o", str(d / "sock")]


def huge_endless() -> list[Attack]:
    f = "huge-endless"

    def gltf(d: Path, uri: str) -> list[str]:
        (d / "s.gltf").write_text(json.dumps({
            "asset": {"version": "2.0"}, "buffers": [{"uri": uri, "byteLength": 12}],
            "scenes": [{"nodes": []}], "scene": 0}), encoding="utf-8")
        return ["check", str(_story(d, 'scene "s.gltf".\n' + STORY))]

    def clips(d: Path, target: str) -> list[str]:
        db = d / "db"
        db.mkdir()
        (db / "clips.toml").write_text(f'[[clip]]\naction = "walk"\nfile = "{target}"\n',
                                       encoding="utf-8")
        return ["render", str(_pcal(d)), "--bvh-db", str(db), "-o", str(d / "o.bvh")]

    return [
        Attack(f, "200 MB story", lambda d: ["check", str(_sparse(d / "s.padl"))]),
        Attack(f, "200 MB PCAL", lambda d: ["pcal", str(_sparse(d / "s.pcal"))]),
        Attack(f, "200 MB story in a batch", lambda d: ["batch", str(_sparse(d / "s.padl")),
                                                        "-o", str(d / "out"), "--workers", "0"]),
        Attack(f, "glTF buffer /dev/zero", lambda d: gltf(d, "/dev/zero")),
        Attack(f, "glTF buffer ../../etc/passwd", lambda d: gltf(d, "../../../../etc/passwd")),
        Attack(f, "glTF buffer a FIFO", lambda d: (_fifo(d / "b.bin"), gltf(d, "b.bin"))[1]),
        Attack(f, "clips.toml file /dev/zero", lambda d: clips(d, "/dev/zero")),
        Attack(f, "clips.toml file a FIFO", lambda d: (_fifo(d / "f.bvh"), clips(d, "../f.bvh"))[1]),
    ]


def caps() -> list[Attack]:
    f = "caps"

    def story(text: str, *extra: str) -> Callable[[Path], list[str]]:
        return lambda d: [str(_story(d, text)), "-o", str(d / "o.pcal"), *extra]

    def pcal_doc(text: str) -> Callable[[Path], list[str]]:
        return lambda d: ["pcal", str(_pcal(d, text))]

    many = "".join(f"wave, a, {k}, (0, 0, 0).\n" for k in range(100_001))
    # 32,769 small boxes in rows from z = 10, clear of the walk along z = 0
    obstacles = "".join(f'[[object]]\nname = "o{k}"\nshape = "box"\nsize = [0.5, 1, 0.5]\n'
                        f'position = [{2 * (k % 200) + 0.5}, 0, {2 * (k // 200) + 10.5}]\n'
                        for k in range(32_769))
    return [
        Attack(f, "fps 1e-300", story(STORY.replace("fps 30.", "fps 1e-300."))),
        Attack(f, "fps 0.001 (the limit)", story(STORY.replace("fps 30.", "fps 0.001.")),
               refuse=False),
        Attack(f, "fps 1000 (the limit)", story(STORY.replace("fps 30.", "fps 1000.")),
               refuse=False),
        Attack(f, "speed: 1e400", story(STORY.replace("(20, 0, 0).", "(20, 0, 0), speed: 1e400."))),
        Attack(f, "coordinate 1e155 in a story", story(STORY.replace("(20, 0, 0)", "(1e155, 0, 0)"))),
        Attack(f, "--cell inf", story(STORY, "--cell", "inf")),
        Attack(f, "--cell nan", story(STORY, "--cell", "nan")),
        Attack(f, "--cell 1e300", story(STORY, "--cell", "1e300")),
        Attack(f, "PCAL point 1e155", pcal_doc(PCAL.replace("(30, 0, 0)", "(1e155, 0, 0)"))),
        Attack(f, "PCAL height 1e300", pcal_doc(PCAL.replace("height 30", "height 1e300"))),
        Attack(f, "PCAL speed 1e400", pcal_doc(PCAL.replace("walk.", "walk, speed: 1e400."))),
        Attack(f, "PCAL fps 1e-300", pcal_doc(PCAL.replace("fps 30.", "fps 1e-300."))),
        Attack(f, "100,001 statements", lambda d: ["check", str(_story(d, CHARACTER + "\n" + many))]),
        Attack(f, "1,000,000 statements (28 MB)", lambda d: ["check", str(_story(
            d, CHARACTER + "\n" + "".join(f"wave, a, {k}, (0, 0, 0).\n"
                                          for k in range(1_000_000))))]),
        Attack(f, "PCAL of 200,000 paths (11 MB)", lambda d: ["pcal", str(_pcal(d, _long_pcal(
            200_000)))], refuse=False, timeout=180),
        Attack(f, "32,769 obstacles", lambda d: ((d / "o.toml").write_text(obstacles),
                                                 [str(_story(d, 'scene "o.toml".\n' + STORY)),
                                                  "-o", str(d / "o.pcal")])[1],
               refuse=False, timeout=180),
        *caps_at_limits(),
        *bvh_numbers(),
    ]


def caps_at_limits() -> list[Attack]:
    """Inputs *at* the caps: admitted, and each must stay under the memory goal."""
    f = "caps"
    one = RENDER_JOINT_FRAMES // LIBRARY_JOINTS             # 285,714 frames of 21 joints

    def at_cap(d: Path) -> list[str]:
        waves = "".join(f"wave, a, {2 * k}-{2 * k + 1}, (0, 0, 0).\n" for k in range(99_999))
        return [str(_story(d, f"fps 30.\n{CHARACTER}\n{waves}")), "-o", str(d / "o.pcal")]

    def scales(d: Path) -> list[str]:
        chars = "".join(f"character a{k}: human, height 30, width 4, arm 10.\n"
                        for k in range(400))
        waves = "".join(f"wave, a{k}, 0-5, ({(k % 20) * 150}, 0, {(k // 20) * 150}), "
                        f"scale: {0.5 + k * 0.005:.3f}.\n" for k in range(400))
        return [str(_story(d, f"fps 30.\n{chars}{waves}")), "-o", str(d / "o.pcal")]

    frames = STORY.replace("0-60", "0-10000000").replace("(20, 0, 0)", "(200, 0, 0)")
    return [
        Attack(f, "100,000 statements (the cap)", at_cap, refuse=False, timeout=180),
        Attack(f, "10,000,000 frames (the cap)", lambda d: [str(_story(d, frames)), "-o",
                                                           str(d / "o.pcal")], refuse=False),
        Attack(f, "10,000,001 frames", lambda d: [str(_story(d, frames.replace(
            "0-10000000", "0-10000001"))), "-o", str(d / "o.pcal")]),
        Attack(f, "400 pose sizes, 8 M-cell grid", scales, refuse=False, timeout=180),
        Attack(f, f"render {one:,} frames (the cap)", lambda d: _render_at(d, 1, one),
               refuse=False, timeout=600),
        Attack(f, f"render {one + 1:,} frames", lambda d: _render_at(d, 1, one + 1)),
        Attack(f, f"render 2 x {one:,} frames (the cap)", lambda d: _render_at(d, 2, one),
               refuse=False, timeout=900, heavy=True),
        Attack(f, f"render 2 x {CMU_ONE:,} frames, CMU clips (the cap)",
               lambda d: [*_render_at(d, 2, CMU_ONE), "--bvh-db", str(MOCAP)], refuse=False,
               timeout=1200, heavy=True),
        Attack(f, f"render 3 x {CMU_ONE:,} frames, CMU clips",
               lambda d: [*_render_at(d, 3, CMU_ONE), "--bvh-db", str(MOCAP)],
               timeout=1200, heavy=True),
        Attack(f, "PCAL of 64 MiB (the byte cap)", lambda d: ["pcal", str(_pcal(
            d, _pcal_of_bytes(64 << 20))), "-o", str(d / "o.json")], refuse=False,
               timeout=600, heavy=True),
        Attack(f, "5,001 clips", lambda d: _db_with(d, copies=5000)),
        Attack(f, "5,000 clips (the cap)", lambda d: _db_with(d, copies=4999), refuse=False,
               timeout=900, heavy=True),
    ]


RENDER_JOINT_FRAMES = 6_000_000      # Limits.max_render_joint_frames
LIBRARY_JOINTS = 21                  # the built-in skeleton's joints
CMU_ONE = RENDER_JOINT_FRAMES // 43  # frames of the CMU clips' 43-joint skeleton at the cap


def _render_at(d: Path, subjects: int, frames: int) -> list[str]:
    """``render`` of ``subjects`` walking back and forth for ``frames`` frames each."""
    lines = ["pcal 1.", "fps 30."]
    lines += [f"subject {s} a{s}: human, height 30, width 4, arm 10."
              for s in range(1, subjects + 1)]
    for s in range(1, subjects + 1):
        for k in range(-(-(frames - 1) // 300)):
            a, b = k * 300 + (k > 0), min((k + 1) * 300, frames - 1)
            x0, x1 = (0, 200) if k % 2 == 0 else (200, 0)
            lines.append(f"path {s}: ({x0}, 0, {20 * s}), ({x1}, 0, {20 * s}), {a}, {b}, walk.")
    return ["render", str(_pcal(d, "\n".join(lines) + "\n")), "-o", str(d / "out") + "/"]


def _pcal_of_bytes(size: int) -> str:
    head = "".join(PCAL.splitlines(keepends=True)[:3])
    rows, n, k = [head], len(head), 0
    while True:
        r = f"path 1: ({k % 100}, 0, 0), ({k % 100 + 1}, 0, 0), {2 * k}, {2 * k + 1}, walk.\n"
        if n + len(r) > size:
            return "".join(rows)
        rows.append(r)
        n += len(r)
        k += 1


def bvh_numbers() -> list[Attack]:
    """Clips whose numbers overflow the kinematics or whose skeleton has no height."""
    f = "caps"
    flat = (r"OFFSET (\S+) (\S+) (\S+)", r"OFFSET \1 0 \3")
    return [
        Attack(f, "clip OFFSETs 1e300", lambda d: _db_with(d, edit=(r"OFFSET (\S+)",
                                                                   "OFFSET 1e300")),
               refuse=False, check=_warned("bad.bvh:4: warning: skipped a bad clip")),
        Attack(f, "clip OFFSETs all 0", lambda d: _db_with(d, edit=(r"OFFSET [^\n]*",
                                                                   "OFFSET 0 0 0")),
               refuse=False, check=_warned("bad.bvh:2: warning: skipped a bad clip")),
        Attack(f, "clip without height", lambda d: _db_with(d, edit=flat), refuse=False,
               check=_warned("bad.bvh: warning: skipped a bad clip")),
        Attack(f, "only clips without height", lambda d: _db_with(d, edit=flat, good=False)),
        Attack(f, "glTF padlc_front [\"x\"]", lambda d: _extras(d, {"padlc_front": ["x"]})),
        Attack(f, "glTF padlc_kind 7", lambda d: _extras(d, {"padlc_kind": 7})),
    ]


def _clip_text(frames: int = 60) -> str:
    from padlc.motion.bvh import dumps_bvh
    from padlc.motion.library import library_motions

    return dumps_bvh(library_motions()["idle"].slice(0, frames))


def _db_with(d: Path, link: str | None = None, fifo: bool = False,
             edit: tuple[str, str] | None = None, good: bool = True,
             copies: int = 0) -> list[str]:
    """``render`` with a clip database ``d/db`` holding a good clip and a bad one: a
    link to ``link``, a FIFO, or the good clip with ``edit`` (pattern, replacement);
    or ``copies`` copies of the good clip."""
    walk = d / "db" / "walk"
    walk.mkdir(parents=True)
    text = _clip_text()
    if good:
        (walk / "good.bvh").write_text(text, encoding="utf-8")
    bad = walk / "bad.bvh"
    if link is not None:
        os.symlink(link, bad)
    elif fifo:
        os.mkfifo(bad)
    elif edit is not None:
        bad.write_text(re.sub(edit[0], edit[1], text), encoding="utf-8")
    for k in range(copies):
        (walk / f"c{k:04d}.bvh").write_text(text, encoding="utf-8")
    return ["render", str(_pcal(d)), "--bvh-db", str(d / "db"), "-o", str(d / "out") + "/"]


def _extras(d: Path, extras: dict[str, Any]) -> list[str]:
    """``check`` of a story whose scene is a one-box GLB with node ``extras``."""
    import struct

    import trimesh

    s = trimesh.Scene()
    s.add_geometry(trimesh.creation.box(extents=(2, 2, 2)), node_name="crate",
                   geom_name="crate", transform=trimesh.transformations.translation_matrix(
                       [5, 1, 5]))
    glb = s.export(file_type="glb")
    n = struct.unpack_from("<I", glb, 12)[0]
    doc = json.loads(glb[20:20 + n])
    for node in doc["nodes"]:
        if node.get("name") == "crate":
            node["extras"] = extras
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text + glb[20 + n:]
    (d / "x.glb").write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body)
    return ["check", str(_story(d, 'scene "x.glb".\n' + STORY))]


def _bad_mesh(name: str, data: bytes) -> Callable[[Path], list[str]]:
    def setup(d: Path) -> list[str]:
        (d / name).write_bytes(data)
        return ["check", str(_story(d, f'scene "{name}".\n' + STORY))]
    return setup


def _warned(text: str) -> Check:
    def check(folder: Path, run: Run) -> str | None:
        return None if text in run.stderr else f"no '{text}' in the output"
    return check


def _plain_load_error(folder: Path, run: Run) -> str | None:
    if "No module named" in run.stderr:
        return "a missing module's message reached the user"
    said = re.search(r"cannot load scene: (.*)", run.stderr)
    if said is not None and not said.group(1).strip():
        return "an empty 'cannot load scene:' reason"
    return None


def _long_pcal(paths: int) -> str:
    rows = [f"path 1: ({k % 100}, 0, 0), ({k % 100 + 1}, 0, 0), {2 * k}, {2 * k + 1}, walk."
            for k in range(paths)]
    return "\n".join([*PCAL.splitlines()[:3], *rows]) + "\n"


# cache tampering ---------------------------------------------------------------------------

#: The cache entries each command fills: (sub-folder of the cache, the command's arguments,
#: the outputs compared with an uncached run).
CACHED = {
    "scene": ("scenes", ["village.padl", "--cell", "0.25", "-o", "v.pcal"], ["v.pcal"]),
    "grid": ("grids", ["village.padl", "--cell", "0.25", "-o", "v.pcal"], ["v.pcal"]),
    "database": ("databases", ["render", "r.pcal", "--bvh-db", "db", "-o", "out/"],
                 ["out/alice.bvh", "out/bob.bvh"]),
    "clip": ("clips", ["render", "r.pcal", "--bvh-db", "db", "-o", "out/"],
             ["out/alice.bvh", "out/bob.bvh"]),
}
def _cache_inputs(d: Path) -> None:
    """The village story and scene, a PCAL of it to render, and a two-clip database
    (two CMU walks read in place when there, else padlc's idle clip)."""
    for p in EXAMPLES.glob("village.*"):
        shutil.copy(p, d)
    walk = d / "db" / "walk"
    walk.mkdir(parents=True)
    clips = sorted(MOCAP.glob("walk/*.bvh"))[:2]
    for c in clips:
        shutil.copy(c, walk)
    if not clips:
        (walk / "idle.bvh").write_text(_clip_text(120), encoding="utf-8")
    run = run_padlc(["village.padl", "-o", "r.pcal"], d, 300, 4096)
    if run.code != 0:
        raise RuntimeError(f"cannot make the PCAL to render: {run.stderr[-300:]}")


def _outputs(d: Path, names: list[str]) -> dict[str, bytes]:
    return {n: (d / n).read_bytes() if (d / n).is_file() else b"" for n in names}


def _reference(which: str, d: Path) -> dict[str, bytes]:
    """The outputs of an uncached run, in the attack's own folder (not shared between
    attacks: padlc's code may change under a long fuzz run in a working tree)."""
    sub, args, outs = CACHED[which]
    run = run_padlc(args, d, 300, 4096)
    if run.code != 0:
        raise RuntimeError(f"the uncached run failed: {run.stderr[-300:]}")
    want = _outputs(d, outs)
    for n in outs:
        (d / n).unlink()
    return want


def _resign(path: Path, edit: Callable[[str], str]) -> bool:
    """Edit the JSON header of a framed entry (:mod:`padlc.cachecheck`'s layout) and
    frame it again -- its length, CRC-32 and padding right, the arrays moved to the
    new 64-byte boundary: damage that a check of the frame cannot see.  False if
    the edit changed nothing."""
    import struct
    import zlib

    data = path.read_bytes()
    head = struct.Struct("<8sQI4x")
    magic, n, _ = head.unpack_from(data)
    text = data[head.size:head.size + n].decode("utf-8")
    new = edit(text).encode("utf-8")
    if new == text.encode("utf-8"):
        return False

    def start(length: int) -> int:
        return -(-(head.size + length) // 64) * 64

    framed = head.pack(magic, len(new), zlib.crc32(new)) + new
    path.write_bytes(framed.ljust(start(len(new)), b"\0") + data[start(n):])
    return True


def _first(pattern: str, repl: str | Callable[[re.Match[str]], str]) -> Callable[[str], str]:
    return lambda text: re.sub(pattern, repl, text, count=1)


def _flip(p: Path) -> bool:
    data = bytearray(p.read_bytes())
    for at in (len(data) // 2, len(data) // 3, len(data) - 1):
        data[at] ^= 0x5A
    p.write_bytes(bytes(data))
    return True


def _truncate(p: Path) -> bool:
    with open(p, "r+b") as fh:
        fh.truncate(p.stat().st_size // 2)
    return True


def _empty(p: Path) -> bool:
    p.write_bytes(b"")
    return True


def _to_fifo(p: Path) -> bool:
    p.unlink()
    os.mkfifo(p)
    return True


def _to_zero(p: Path) -> bool:
    p.unlink()
    os.symlink("/dev/zero", p)
    return True


GENERIC = {"flipped bytes": _flip, "truncated": _truncate, "emptied": _empty,
           "a FIFO": _to_fifo, "a link to /dev/zero": _to_zero}
RESIGNED = [
    ("scene", "kind 'decor'", _first(r'"kind":"obstacle"', '"kind":"decor"')),
    ("scene", "a rect of NaN", _first(r'"rect":\[[-0-9.e]+,', '"rect":[NaN,')),
    ("grid", "a wrong shape", _first(r'"shape":\[(\d+),(\d+)\]',
                                     lambda m: f'"shape":[{m[1]},{int(m[2]) - 1}]')),
    ("grid", "cell 1e99", _first(r'"cell":0\.25', '"cell":1e99')),
    ("database", "a parent out of order", _first(r'"parents":\[-1,0,1,', '"parents":[-1,9,1,')),
    ("database", "an offset of 1e300", _first(r'("offsets":\[\[[^\]]*\],\[)[-0-9.e]+',
                                              r'\g<1>1e300')),
    ("database", "a clip's frames doubled", _first(r'"frames":(\d+)',
                                                   lambda m: f'"frames":{2 * int(m[1])}')),
]


def _cache_attack(which: str, label: str, tamper: Callable[[Path], bool]) -> Attack:
    sub, args, outs = CACHED[which]
    saved: dict[str, Any] = {}

    def env(d: Path) -> dict[str, str]:
        return {"PADLC_NO_CACHE": "0", "PADLC_CACHE": str(d / "cache")}

    def setup(d: Path) -> list[str]:
        _cache_inputs(d)
        saved["want"] = _reference(which, d)
        warm = run_padlc(args, d, 300, 4096, env(d))
        if warm.code != 0:
            raise RuntimeError(f"the warm-up run failed: {warm.stderr[-300:]}")
        entries = sorted((d / "cache" / "padlc" / sub).glob("*"))
        saved["tampered"] = sum(tamper(e) for e in entries)
        for n in outs:
            (d / n).unlink()
        return args

    def check(d: Path, run: Run) -> str | None:
        if not saved["tampered"]:
            return f"nothing to tamper with in the cache's {sub}/"
        got = _outputs(d, outs)
        bad = [n for n in outs if got[n] != saved["want"][n]]
        return f"{', '.join(bad)} differ from an uncached run" if bad else None

    return Attack("cache-tampering", f"{which} entry: {label}", setup, refuse=False,
                  check=check, env=env, timeout=120)


def cache_tampering() -> list[Attack]:
    attacks = [_cache_attack(which, label, tamper) for which in CACHED
               for label, tamper in GENERIC.items()]
    attacks += [_cache_attack(which, label, lambda p, e=edit: _resign(p, e))
                for which, label, edit in RESIGNED]

    def cache_is_a_file(d: Path) -> list[str]:
        (d / "cache").write_text("not a folder\n", encoding="utf-8")
        _cache_inputs(d)
        return ["village.padl", "-o", "v.pcal"]

    attacks.append(Attack("cache-tampering", "the cache folder is a file", cache_is_a_file,
                          refuse=False, env=lambda d: {"PADLC_NO_CACHE": "0",
                                                       "PADLC_CACHE": str(d / "cache")},
                          check=lambda d, r: None if (d / "v.pcal").is_file()
                          else "no output"))
    return attacks


def hostile_names() -> list[Attack]:
    f = "hostile-names"

    def batch(names: list[str]) -> Callable[[Path], list[str]]:
        def setup(d: Path) -> list[str]:
            (d / "in").mkdir()
            return ["batch", *(str(_story(d / "in", name=n)) for n in names), "-o",
                    str(d / "a" / "out"), "--workers", "0", "-q"]
        return setup

    def inside(d: Path, run: Run) -> str | None:
        out = d / "a" / "out"
        try:
            data = json.loads((out / "summary.json").read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            return f"summary.json unreadable: {exc}"
        outside = [o for s in data["stories"] for o in s["outputs"]
                   if Path(o).resolve().parent.parent != out.resolve()]
        extra = sorted(p.name for p in (d / "a").iterdir() if p.name != "out")
        if outside or extra:
            return f"outputs outside OUT_DIR: {outside or extra}"
        return None

    line = "walk, a\u202e\x1b[2J\r, 0-60, (0, 0, 0) target: (20, 0, 0)."
    return [
        Attack(f, "stories '...padl', 'summary.json.padl'",
               batch(["...padl", "summary.json.padl", "SUMMARY.JSON.padl"]), refuse=False,
               check=inside),
        Attack(f, "stories with control characters", batch(["a\x1b[31m.padl", "b\u202e.padl",
                                                             "c\r.padl", "con.padl"]),
               refuse=False, check=inside),
        Attack(f, "ANSI, bidi, CR in an error line",
               lambda d: ["check", str(_story(d, f"{CHARACTER}\n{line}\n"))],
               check=_no_raw_controls),
        Attack(f, "ANSI in a file name", lambda d: ["check", str(_story(
            d, "walk a.\n", name="\x1b[2Jx.padl"))], check=_no_raw_controls),
        Attack(f, "-o a name with a newline", lambda d: [str(_story(d)), "-o", "a\nb.pcal"],
               refuse=False),
    ]


def hostile_schedulers() -> list[Attack]:
    f = "hostile-schedulers"

    def fast(d: Path, r: Run) -> str | None:
        return None if r.seconds < 15 else f"took {r.seconds:.0f} s to fail"

    def closed(d: Path) -> list[str]:
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()                               # nobody listens there now
        return ["batch", str(_story(d)), "-o", str(d / "out"), "--scheduler",
                f"tcp://127.0.0.1:{port}"]

    return [Attack(f, "scheduler: closed port", closed, check=fast, timeout=30),
            *(_server_attack(f, kind, fast) for kind in ("silent", "http", "ssh"))]


def _server_attack(family: str, kind: str, check: Check) -> Attack:
    """A batch against a server of ``kind``, started in ``setup`` (the arguments need
    its port) and stopped when the run ends (``during``)."""
    state: dict[str, Any] = {}

    def setup(d: Path) -> list[str]:
        cm = _server(kind)
        port = cm.__enter__()
        state["cm"] = cm
        return ["batch", str(_story(d)), "-o", str(d / "out"), "--scheduler",
                f"tcp://127.0.0.1:{port}"]

    @contextmanager
    def during(d: Path) -> Iterator[None]:
        try:
            yield
        finally:
            state.pop("cm").__exit__(None, None, None)

    return Attack(family, f"scheduler: {kind}", setup, check=check, during=during, timeout=30)


def all_attacks() -> list[Attack]:
    return (special_files() + huge_endless() + caps() + cache_tampering() + hostile_names()
            + hostile_schedulers())


def main(timeout: float = 60.0, memory_mib: int = 4096, only: str | None = None,
         heavy: bool = False) -> dict[str, FamilyStats]:
    attacks = [a for a in all_attacks() if (only is None or a.family == only)
               and (heavy or not a.heavy)]
    print(f"{len(attacks)} attacks, each a padlc run limited to {timeout:g} s and "
          f"{memory_mib} MiB of address space")
    stats = run_attacks(attacks, timeout, memory_mib)
    print_table(stats)
    return stats


def print_table(stats: dict[str, FamilyStats]) -> None:
    head = (f"{'family':<19} {'inputs':>6} {'tracebacks':>10} {'hangs':>5} {'peak MiB':>8} "
            f"{'over 4 GB':>9} {'partial files':>13} {'silent wrong':>12}")
    print()
    print(head)
    print("-" * len(head))
    for name, st in stats.items():
        if st.inputs:
            print(f"{name:<19} {st.inputs:>6} {st.tracebacks:>10} {st.hangs:>5} "
                  f"{st.peak_mib:>8.0f} {st.over_memory:>9} {st.partial_files:>13} "
                  f"{st.silent_wrong:>12}")
    for name, st in stats.items():
        for d in st.details:
            print(f"  [{name}] {d}")


def failed(stats: dict[str, FamilyStats]) -> bool:
    return any(st.tracebacks or st.hangs or st.partial_files or st.silent_wrong
               or st.over_memory for st in stats.values())


if __name__ == "__main__":
    sys.exit(1 if failed(main()) else 0)
