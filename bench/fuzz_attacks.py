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
* ``hostile-schedulers``: a closed port, a server that accepts and stays silent,
  servers that answer HTTP or SSH.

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
FAMILIES = ("special-files", "huge-endless", "caps", "hostile-names", "hostile-schedulers")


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


@dataclass
class FamilyStats:
    inputs: int = 0
    tracebacks: int = 0
    hangs: int = 0
    peak_mib: float = 0.0
    partial_files: int = 0
    silent_wrong: int = 0
    details: list[str] = field(default_factory=list)


# running ---------------------------------------------------------------------------------

_WRAPPER = ("import resource, sys\nfrom padlc.cli import main\ntry:\n    main(sys.argv[1:])\n"
            "finally:\n    print(f'PEAK {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}',"
            " file=sys.stderr)")


def run_padlc(args: list[str], cwd: Path, timeout: float, memory_mib: int) -> Run:
    def limit() -> None:
        if memory_mib > 0:
            resource.setrlimit(resource.RLIMIT_AS, (memory_mib << 20, memory_mib << 20))

    env = {**os.environ, "PADLC_NO_CACHE": "1"}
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
            args = a.setup(folder)
            ctx = a.during(folder) if a.during is not None else _nothing()
            with ctx:
                run = run_padlc(args, folder, a.timeout or timeout, memory_mib)
            problems = []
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
    ]


def _long_pcal(paths: int) -> str:
    rows = [f"path 1: ({k % 100}, 0, 0), ({k % 100 + 1}, 0, 0), {2 * k}, {2 * k + 1}, walk."
            for k in range(paths)]
    return "\n".join([*PCAL.splitlines()[:3], *rows]) + "\n"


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
    return special_files() + huge_endless() + caps() + hostile_names() + hostile_schedulers()


def main(timeout: float = 60.0, memory_mib: int = 4096, only: str | None = None
         ) -> dict[str, FamilyStats]:
    attacks = [a for a in all_attacks() if only is None or a.family == only]
    print(f"{len(attacks)} attacks, each a padlc run limited to {timeout:g} s and "
          f"{memory_mib} MiB of address space")
    stats = run_attacks(attacks, timeout, memory_mib)
    print_table(stats)
    return stats


def print_table(stats: dict[str, FamilyStats]) -> None:
    head = (f"{'family':<19} {'inputs':>6} {'tracebacks':>10} {'hangs':>5} {'peak MiB':>8} "
            f"{'partial files':>13} {'silent wrong':>12}")
    print()
    print(head)
    print("-" * len(head))
    for name, st in stats.items():
        if st.inputs:
            print(f"{name:<19} {st.inputs:>6} {st.tracebacks:>10} {st.hangs:>5} "
                  f"{st.peak_mib:>8.0f} {st.partial_files:>13} {st.silent_wrong:>12}")
    for name, st in stats.items():
        for d in st.details:
            print(f"  [{name}] {d}")


def failed(stats: dict[str, FamilyStats]) -> bool:
    return any(st.tracebacks or st.hangs or st.partial_files or st.silent_wrong
               for st in stats.values())


if __name__ == "__main__":
    sys.exit(1 if failed(main()) else 0)
