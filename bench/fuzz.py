"""Nightly-style fuzzer for padlc's three readers: PADL stories, PCAL files, BVH clips.

Mutates valid seed inputs and feeds them to

* ``padl`` -- ``padlc.padl.check_source(Source(name, text))``
* ``pcal`` -- ``padlc.pcal.loads(text, name)`` (text form and JSON form)
* ``bvh``  -- ``padlc.motion.bvh.parse_bvh(text, name)``

The contract under test: a reader returns a result or raises
:class:`padlc.errors.PadlcError` (whose ``render()``, what the CLI prints, must
work too).  Any other exception is a *finding*; an input that takes longer than
``--timeout`` seconds (default 5) is a *hang*.  Each input runs in a worker
process (``multiprocessing``, fork), which the fuzzer kills and restarts on a
hang; the worker has an address-space limit (``--memory-limit``, default 4096
MiB), so a runaway allocation is a ``MemoryError`` finding, not an exhausted
machine.  Peak resident memory (``ru_maxrss``) of the workers is reported, with
the input that raised it most.

Seeds (in memory; nothing is written into the repository):

* PADL: ``examples/*.padl`` and ``tests/golden/*.padl``, each read under its
  own path so that its scene file resolves;
* PCAL: ``tests/golden/pcal/*.pcal`` and their JSON form
  (``padlc.pcal.dumps(doc, "json")``);
* BVH: padlc's built-in ``idle`` clip cut to 20 frames (``dumps_bvh``), and the
  hierarchy plus the first 40 frame lines of the first CMU clip under
  ``--cmu`` (default ``/work/shared/mocap/cmu``; read in place, skipped if
  absent).

Generation is driven by Hypothesis (``@given(st.data())``, generate phase only,
seeded by ``--seed``): per input it draws a seed, one to four mutation
operators and a Hypothesis-backed ``random.Random`` for their positions.
Operators: character insert (including control, Unicode space and
non-ASCII digit characters) / delete / duplicate / swap, token splicing from
all seeds of the reader, line deletion / duplication / multiplication,
numeric boundary values (huge, negative, NaN, ``1e999``, 5,000-digit
integers, ...), truncation, header edits (BVH ``Frames:`` / ``Frame Time:`` /
``CHANNELS``, PCAL ``pcal`` / ``fps`` / ``seed``, PADL ``fps`` / ``scene`` /
body sizes) and deep nesting (brackets, JSON arrays and objects, nested BVH
joints).

Each finding is saved to ``--findings DIR`` (default: a new temporary folder):
``<id>.input`` (the exact text, UTF-8) and ``<id>.txt`` (reader, seed,
operators, traceback); at most ``--save-per-signature`` per signature (type and
innermost padlc source line; 0: all).  Then one input per signature is
minimised (delta debugging by lines, then characters, while the signature stays
the same) and saved as ``<signature>.min.input``.  Hangs are saved, not
minimised.  ``summary.json`` holds the counts.

If ``atheris`` is importable, ``--atheris-seconds S`` (default 60 when it is)
also runs a coverage-guided libFuzzer session on the same seeds in a
subprocess; its findings go to the same folder.

``--attacks [FAMILY]`` runs the attack families of issue 16 instead
(:mod:`fuzz_attacks`: special files, huge and endless inputs, caps at their
limits, cache tampering, hostile names, hostile schedulers), each a whole
``padlc`` run in a subprocess under ``--attack-timeout`` (default 60 s) and
``--memory-limit``, and reports per family: inputs, tracebacks, hangs, peak
memory (and runs over 4 GB), partial files and silent wrong results; ``--heavy``
adds the inputs at the caps that take minutes each.

Run from the repository root in the project's virtualenv::

    python bench/fuzz.py [--examples N] [--seconds S] [--seed S] [--findings DIR]
                         [--timeout S] [--memory-limit MIB] [--json FILE]
    python bench/fuzz.py --attacks [FAMILY] [--heavy] [--attack-timeout S] [--memory-limit MIB]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import multiprocessing as mp
import os
import pickle
import platform
import re
import resource
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
PKG = str(ROOT / "src" / "padlc")
READERS = ("padl", "pcal", "bvh")
MAX_TEXT = 4 * 1024 * 1024           # mutations that would grow an input beyond this are skipped
MAX_MULTIPLY = 1024 * 1024           # most characters one line multiplication adds


# seeds ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Seed:
    reader: str
    label: str
    name: str          # the name the reader gets (a real path for PADL: scenes resolve)
    text: str


def cmu_excerpt(folder: Path, frames: int = 40) -> tuple[str, str] | None:
    """The hierarchy and the first ``frames`` frame lines of the first clip in ``folder``."""
    clips = sorted(folder.rglob("*.bvh")) if folder.is_dir() else []
    if not clips:
        return None
    path = clips[0]
    out: list[str] = []
    with path.open(encoding="utf-8", errors="strict") as f:
        in_motion = 0
        for line in f:
            if in_motion == 0:
                if line.strip().startswith("Frames:"):
                    line = f"Frames: {frames}\n"
                out.append(line)
                if line.strip().startswith("Frame Time:"):
                    in_motion = 1
            elif line.strip():
                out.append(line)
                in_motion += 1
                if in_motion > frames:
                    break
    return str(path), "".join(out)


def load_seeds(cmu: Path) -> dict[str, list[Seed]]:
    from padlc import pcal
    from padlc.motion.bvh import dumps_bvh
    from padlc.motion.library import library_motions

    seeds: dict[str, list[Seed]] = {r: [] for r in READERS}
    for p in sorted(ROOT.glob("examples/*.padl")) + sorted(ROOT.glob("tests/golden/*.padl")):
        seeds["padl"].append(Seed("padl", str(p.relative_to(ROOT)), str(p),
                                  p.read_text(encoding="utf-8")))
    for p in sorted(ROOT.glob("tests/golden/pcal/*.pcal")):
        text = p.read_text(encoding="utf-8")
        rel = str(p.relative_to(ROOT))
        seeds["pcal"].append(Seed("pcal", rel, str(p), text))
        seeds["pcal"].append(Seed("pcal", rel + " (json)", str(p) + ".json",
                                  pcal.dumps(pcal.loads(text, str(p)), "json")))
    idle = library_motions()["idle"].slice(0, 20)
    seeds["bvh"].append(Seed("bvh", "padlc idle clip, 20 frames", "idle20.bvh", dumps_bvh(idle)))
    got = cmu_excerpt(cmu)
    if got is not None:
        path, text = got
        seeds["bvh"].append(Seed("bvh", f"{path}, first 40 frames", Path(path).name, text))
    return seeds


# mutation operators --------------------------------------------------------------------

CHARS = ([chr(c) for c in range(32, 127)] + list("\n\n\n\t\r\x00\x0b\x0c\x1c\x1d\x1e\x1f")
         + ["\x85", "\xa0", "\u2028", "\u2029", "\ufeff", "\u3000", "\u200b", "é", "房", "ß",
            "\u0301", "١", "٣", "１", "𝟙", "Ⅷ", "²", "😀", "\U0010ffff"])
DIGITS_5000 = "1" + "0" * 5000
NUMBERS = ["0", "-0", "1", "-1", "0.5", "-0.0", "1e999", "-1e999", "1e308",
           "1.7976931348623157e308", "-1.7976931348623157e308", "5e-324", "1e-999",
           "nan", "NaN", "-nan", "inf", "-inf", "Infinity", "-Infinity", "2147483647",
           "2147483648", "-2147483649", "4294967296", "9223372036854775807",
           "9223372036854775808", "18446744073709551616", "1000000000000000",
           "1000000000000001", "9007199254740993", "10000000", "10000001", "2000000",
           "2000001", "1024", "1025", DIGITS_5000, "-" + DIGITS_5000, "0." + "0" * 5000 + "1",
           "1" * 4301, "1" * 4300, "1e+", "1e", ".5", "5.", "+5", "--5", "0x10", "1_000",
           "١٢", "１２", "1" + "0" * 400 + ".5", "1e-7", "0.000001", "1000", "1000.0001",
           "1e16", "1e15", "-1e15"]
NUMBER_RE = re.compile(r"[+-]?\d+(?:\.\d+)?(?:[eE][+-]?\d+)?")
TOKEN_RE = re.compile(r'"(?:[^"\\\n]|\\.)*"|[+-]?\d+(?:\.\d+)?(?:[eE][+-]?\d+)?|\w+|\s+|.',
                      re.S)
NEST_DEPTHS = (10, 100, 1000, 1100, 10_000, 100_000)

# header edits: (pattern whose group 1 is replaced, replacement values)
HEADERS: dict[str, list[tuple[re.Pattern[str], list[str]]]] = {
    "bvh": [
        (re.compile(r"Frames:[ \t]*(\d+)"),
         ["0", "1", "-1", "-40", "39", "41", "2000000", "2000001", "99999999999999",
          "9" * 5000, "1e3", "0040", "40.0", " ", "४०"]),
        (re.compile(r"Frame Time:[ \t]*(\S+)"),
         ["0", "-0.01", "nan", "inf", "1e-7", "1e999", "1001", "0x10", "1e-6", "1000", "1/30"]),
        (re.compile(r"CHANNELS[ \t]+(\d+)"),
         ["0", "-1", "7", "2", "4", "99999999999999999999", "3.0", "x"]),
        (re.compile(r"OFFSET[ \t]+(\S+)"), ["nan", "1e999", "-inf", DIGITS_5000, "x"]),
        (re.compile(r"(ROOT|JOINT)"), ["JOINT", "ROOT", "End", "MOTION", "}", "{"]),
        (re.compile(r"(End Site)"), ["End", "End Site Site", "JOINT End", ""]),
        (re.compile(r"(MOTION)"), ["", "MOTION MOTION", "HIERARCHY", "motion"]),
        (re.compile(r"(HIERARCHY)"), ["", "HIERARCHY HIERARCHY", "\ufeffHIERARCHY"]),
    ],
    "pcal": [
        (re.compile(r"pcal (\S+)\."), ["0", "2", "-1", "1e999", "nan", DIGITS_5000, "1.5"]),
        (re.compile(r'"pcal": (\S+),'), ["0", "2", "-1", "1e999", "NaN", '"1"', "true",
                                         "null", DIGITS_5000, "1.0"]),
        (re.compile(r"fps (\S+)\."), ["0", "-30", "1001", "1000", "nan", "1e999", "5e-324"]),
        (re.compile(r'"fps": (\S+),'), ["0", "-30", "1001", "NaN", "Infinity", '"30"',
                                        "null", "[]", "{}"]),
        (re.compile(r"seed (\S+)\."), ["-1", "1000000000000001", DIGITS_5000, "0.5"]),
        (re.compile(r'"seed": (\S+),'), ["-1", "1000000000000001", DIGITS_5000, "0.5",
                                         "null", "true"]),
        (re.compile(r"path (\d+):"), ["0", "99", "-1", DIGITS_5000]),
        (re.compile(r'"subject": (\d+)'), ["0", "99", "-1", DIGITS_5000, "1.5", "true"]),
        (re.compile(r'"(paths|subjects)"'), ['"x"', '"paths"', '"subjects"']),
    ],
    "padl": [
        (re.compile(r"fps (\S+)\."), ["0", "-30", "1001", "1000", "nan", "1e999", "5e-324",
                                      DIGITS_5000]),
        (re.compile(r'scene ("[^"]*")'), ['""', '"."', '"/"', '"missing.toml"',
                                          '"../golden/scene.toml"', '"scene.toml\\u0000"',
                                          '"\\"', '"a\\nb"', '"square.toml"', '"village.glb"',
                                          '"' + "a" * 300 + '"', '"' + "a/" * 3000 + '"']),
        (re.compile(r"height (\S+?)[,.]"), ["0", "-1", "1e-300", "1e999", "1e6", "1000001",
                                            DIGITS_5000]),
        (re.compile(r"\b(\d+)-\d+"), ["-1", "10000001", "10000000", DIGITS_5000, "0"]),
        (re.compile(r"repeat: (\S+?)[,.]"), ["0", "-1", "1e999", DIGITS_5000, "0.5"]),
    ],
}


@dataclass
class Ctx:
    reader: str
    tokens: list[str]
    lines: list[str]


def _span(text: str, r: Any, most: int = 64) -> tuple[int, int]:
    if not text:
        return 0, 0
    a = r.randrange(len(text))
    return a, min(len(text), a + r.randint(1, most))


def op_insert_char(text: str, r: Any, ctx: Ctx) -> str:
    i = r.randint(0, len(text))
    return text[:i] + "".join(r.choice(CHARS) for _ in range(r.randint(1, 3))) + text[i:]


def op_delete(text: str, r: Any, ctx: Ctx) -> str:
    a, b = _span(text, r, r.choice((1, 4, 64)))
    return text[:a] + text[b:]


def op_duplicate(text: str, r: Any, ctx: Ctx) -> str:
    a, b = _span(text, r, r.choice((1, 8, 256)))
    return text[:b] + text[a:b] * r.randint(1, 4) + text[b:]


def op_swap(text: str, r: Any, ctx: Ctx) -> str:
    if len(text) < 4:
        return text[::-1]
    if r.random() < 0.5:                         # two adjacent characters
        i = r.randrange(len(text) - 1)
        return text[:i] + text[i + 1] + text[i] + text[i + 2:]
    a, b = sorted(r.sample(range(len(text)), 2))
    la, lb = r.randint(1, 16), r.randint(1, 16)
    la, lb = min(la, b - a), min(lb, len(text) - b)
    return text[:a] + text[b:b + lb] + text[a + la:b] + text[a:a + la] + text[b + lb:]


def _tokens(text: str) -> list[str]:
    return TOKEN_RE.findall(text)


def op_token_splice(text: str, r: Any, ctx: Ctx) -> str:
    toks = _tokens(text)
    if not toks:
        return r.choice(ctx.tokens)
    i = r.randrange(len(toks))
    new = r.choice(ctx.tokens)
    mode = r.randrange(3)
    if mode == 0:
        toks[i] = new                           # replace
    elif mode == 1:
        toks.insert(i, new)                     # insert
    else:
        j = min(len(toks), i + r.randint(1, 8))
        del toks[i:j]                           # delete a run of tokens
    return "".join(toks)


def op_line(text: str, r: Any, ctx: Ctx) -> str:
    lines = text.splitlines(keepends=True)
    if not lines:
        return r.choice(ctx.lines)
    i = r.randrange(len(lines))
    mode = r.randrange(4)
    if mode == 0:
        del lines[i]
    elif mode == 1:
        lines.insert(i, r.choice(ctx.lines))    # a line of another seed
    elif mode == 2:
        j = r.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
    else:
        lines.insert(i, lines[i])
    return "".join(lines)


def op_multiply_line(text: str, r: Any, ctx: Ctx) -> str:
    lines = text.splitlines(keepends=True)
    if not lines:
        return text
    i = r.randrange(len(lines))
    times = r.choice((2, 10, 100, 1000, 1000, 10_000))
    if len(lines[i]) * times > MAX_MULTIPLY:
        times = max(1, MAX_MULTIPLY // max(len(lines[i]), 1))
    lines[i:i + 1] = [lines[i]] * times
    return "".join(lines)


def op_number(text: str, r: Any, ctx: Ctx) -> str:
    found = list(NUMBER_RE.finditer(text))
    value = r.choice(NUMBERS)
    if not found:
        i = r.randint(0, len(text))
        return text[:i] + value + text[i:]
    m = r.choice(found)
    return text[:m.start()] + value + text[m.end():]


def op_truncate(text: str, r: Any, ctx: Ctx) -> str:
    return text[:r.randint(0, len(text))] if text else text


def op_header(text: str, r: Any, ctx: Ctx) -> str:
    pat, values = r.choice(HEADERS[ctx.reader])
    found = list(pat.finditer(text))
    if not found:
        return text
    m = r.choice(found)
    return text[:m.start(1)] + r.choice(values) + text[m.end(1):]


def _nested_joints(depth: int, channels: bool) -> str:
    chans = "CHANNELS 3 Zrotation Xrotation Yrotation" if channels else "CHANNELS 0"
    head = "".join(f"JOINT fz{k}\n{{\nOFFSET 0 1 0\n{chans}\n" for k in range(depth))
    return head + "End Site\n{\nOFFSET 0 1 0\n}\n" + "}\n" * depth


def op_nest(text: str, r: Any, ctx: Ctx) -> str:
    depth = r.choice(NEST_DEPTHS)
    i = r.randint(0, len(text))
    if ctx.reader == "bvh" and r.random() < 0.6:
        depth = min(depth, 20_000)
        lines = text.splitlines(keepends=True)
        opens = [k for k, ln in enumerate(lines) if ln.strip() == "{"]
        if opens:
            k = r.choice(opens) + 1
            # after the OFFSET and CHANNELS lines of that joint
            while k < len(lines) and lines[k].split()[:1] in (["OFFSET"], ["CHANNELS"]):
                k += 1
            return "".join(lines[:k]) + _nested_joints(depth, r.random() < 0.5) + "".join(lines[k:])
    kind = r.randrange(5)
    if kind == 0:
        blob = "(" * depth
    elif kind == 1:
        blob = "(" * depth + "1" + ")" * depth
    elif kind == 2:
        blob = "{" * depth + "}" * depth
    elif kind == 3:
        blob = "[" * depth + "]" * depth
    else:
        blob = '{"a": ' * depth + "1" + "}" * depth
    if ctx.reader == "pcal" and text.lstrip().startswith("{") and r.random() < 0.7:
        # replace a JSON value with the nested blob
        found = list(re.finditer(r'(?<=: )(-?\d[^,\n}\]]*|"[^"]*"|\[[^\[\]]*\])', text))
        if found:
            m = r.choice(found)
            return text[:m.start()] + blob + text[m.end():]
    return text[:i] + blob + text[i:]


OPS: dict[str, Callable[[str, Any, Ctx], str]] = {
    "insert_char": op_insert_char, "delete": op_delete, "duplicate": op_duplicate,
    "swap": op_swap, "token_splice": op_token_splice, "line": op_line,
    "multiply_line": op_multiply_line, "number": op_number, "truncate": op_truncate,
    "header": op_header, "nest": op_nest,
}
# operator weights: the cheap local edits most often
WEIGHTED_OPS = (["insert_char"] * 3 + ["delete"] * 2 + ["duplicate"] * 2 + ["swap"] * 2
                + ["token_splice"] * 3 + ["line"] * 2 + ["multiply_line"] + ["number"] * 3
                + ["truncate"] + ["header"] * 3 + ["nest"])


def mutate(seed: Seed, ops: list[str], r: Any, ctx: Ctx) -> str:
    text = seed.text
    for name in ops:
        new = OPS[name](text, r, ctx)
        if len(new) <= MAX_TEXT:
            text = new
    return text


# the worker process ----------------------------------------------------------------------

def _call_reader(reader: str) -> Callable[[str, str], Any]:
    if reader == "padl":
        from padlc.padl import check_source
        from padlc.source import Source
        return lambda text, name: check_source(Source(name, text))
    if reader == "pcal":
        from padlc import pcal
        return lambda text, name: pcal.loads(text, name)
    from padlc.motion.bvh import parse_bvh
    return lambda text, name: parse_bvh(text, name)


def signature(exc: BaseException) -> str:
    """Exception type and the innermost padlc source line (else the innermost line)."""
    frames = traceback.extract_tb(exc.__traceback__)
    where = None
    for fr in reversed(frames):
        if fr.filename.startswith(PKG):
            where = f"{os.path.relpath(fr.filename, ROOT)}:{fr.lineno}"
            break
    if where is None and frames:
        where = f"{Path(frames[-1].filename).name}:{frames[-1].lineno}"
    return f"{type(exc).__name__} at {where or '?'}"


def run_one(call: Callable[[str, str], Any], text: str, name: str
            ) -> tuple[str, str | None, str | None, list[str]]:
    """(status, detail, traceback, warning categories) of one call."""
    import warnings

    from padlc.errors import PadlcError

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            call(text, name)
            status, detail, tb = "ok", None, None
        except PadlcError as exc:
            try:
                rendered = exc.render()             # what the CLI prints must work too
                status, detail, tb = "padlc", f"{type(exc).__name__}: " + \
                    (rendered.splitlines() or [""])[0][:200], None
            except Exception as exc2:               # noqa: BLE001
                status, detail = "finding", "in PadlcError.render(): " + signature(exc2)
                tb = traceback.format_exc()
        except KeyboardInterrupt:
            raise
        except BaseException as exc:                # noqa: BLE001 -- SystemExit would be one too
            status, detail, tb = "finding", signature(exc), traceback.format_exc()
    return status, detail, tb, sorted({w.category.__name__ for w in caught})


def worker_main(conn: Any, reader: str, memory_limit_mb: int) -> None:
    if memory_limit_mb > 0:
        limit = memory_limit_mb * 1024 * 1024
        _, hard = resource.getrlimit(resource.RLIMIT_AS)
        resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    call = _call_reader(reader)
    conn.send_bytes(pickle.dumps(("ready", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)))
    while True:
        try:
            msg = pickle.loads(conn.recv_bytes())
        except EOFError:
            return
        if msg is None:                 # stop
            return
        text, name = msg
        t0 = time.perf_counter()
        status, detail, tb, warns = run_one(call, text, name)
        elapsed = time.perf_counter() - t0
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        conn.send_bytes(pickle.dumps((status, detail, tb, warns, elapsed, rss)))


class Worker:
    """A reader in a child process; ``run`` returns None on a hang (the child is killed)."""

    def __init__(self, reader: str, memory_limit_mb: int) -> None:
        self.reader = reader
        self.memory_limit_mb = memory_limit_mb
        self.ctx = mp.get_context("fork")
        self.proc: Any = None
        self.conn: Any = None
        self.peak_rss_kib = 0
        self.base_rss_kib = 0
        self.restarts = 0

    def start(self) -> None:
        parent, child = self.ctx.Pipe()
        self.proc = self.ctx.Process(target=worker_main, args=(child, self.reader,
                                                               self.memory_limit_mb), daemon=True)
        self.proc.start()
        child.close()
        self.conn = parent
        tag, rss = pickle.loads(self.conn.recv_bytes())
        assert tag == "ready"
        self.base_rss_kib = self.base_rss_kib or rss

    def stop(self) -> None:
        if self.proc is not None:
            try:
                self.conn.send_bytes(pickle.dumps(None))
            except OSError:
                pass
            self.conn.close()
            self.proc.join(5)
            if self.proc.is_alive():
                self.proc.kill()
                self.proc.join()
            self.proc = None

    def kill(self) -> None:
        self.proc.kill()
        self.proc.join()
        self.conn.close()
        self.proc = None
        self.restarts += 1

    def run(self, text: str, name: str, timeout: float) -> tuple[Any, ...] | None:
        """(status, detail, traceback, warnings, seconds, rss) or None on a hang."""
        if self.proc is None:
            self.start()
        try:
            self.conn.send_bytes(pickle.dumps((text, name)))
            if not self.conn.poll(timeout):
                self.kill()
                return None
            res = pickle.loads(self.conn.recv_bytes())
        except (EOFError, OSError, BrokenPipeError):
            self.proc.join(1)
            code = self.proc.exitcode
            self.conn.close()
            self.proc = None
            self.restarts += 1
            return ("finding", f"worker process died (exit code {code})",
                    "the worker process died while reading this input\n", [], 0.0, 0)
        self.peak_rss_kib = max(self.peak_rss_kib, res[5])
        return res


# bookkeeping ---------------------------------------------------------------------------------

@dataclass
class ReaderStats:
    reader: str
    inputs: int = 0
    ok: int = 0
    padlc: int = 0
    findings: int = 0
    hangs: int = 0
    seconds: float = 0.0           # wall time of the whole loop (generation included)
    reader_seconds: float = 0.0    # time inside the reader calls
    slowest: float = 0.0
    slowest_input: str = ""
    bytes: int = 0
    largest: int = 0
    peak_rss_kib: int = 0
    base_rss_kib: int = 0
    rss_jump_kib: int = 0
    rss_jump_input: str = ""
    restarts: int = 0
    warnings: dict[str, int] = field(default_factory=dict)
    errors: dict[str, int] = field(default_factory=dict)     # padlc error class: count
    ops: dict[str, int] = field(default_factory=dict)


@dataclass
class Finding:
    signature: str
    reader: str
    count: int = 0
    saved: list[str] = field(default_factory=list)
    example: str = ""             # the smallest input seen
    example_seed: str = ""
    example_ops: list[str] = field(default_factory=list)
    traceback: str = ""
    minimal: str | None = None
    minimal_file: str | None = None
    minimise_calls: int = 0


class Fuzzer:
    def __init__(self, args: argparse.Namespace, findings_dir: Path) -> None:
        self.args = args
        self.dir = findings_dir
        self.findings: dict[tuple[str, str], Finding] = {}
        self.hangs: list[dict[str, Any]] = []
        self.stats = {r: ReaderStats(r) for r in READERS}
        self.serial = 0

    def _save(self, kind: str, reader: str, seed: Seed, ops: list[str], text: str,
              report: str) -> str:
        self.serial += 1
        ident = f"{kind}-{reader}-{self.serial:05d}"
        (self.dir / f"{ident}.input").write_text(text, encoding="utf-8", errors="surrogatepass")
        (self.dir / f"{ident}.txt").write_text(
            f"reader: {reader}\nname: {seed.name}\nseed: {seed.label}\noperators: "
            f"{', '.join(ops)}\ninput: {ident}.input ({len(text)} characters)\n\n{report}",
            encoding="utf-8")
        return ident

    def record(self, worker: Worker, seed: Seed, ops: list[str], text: str) -> None:
        st = self.stats[seed.reader]
        st.inputs += 1
        st.bytes += len(text)
        st.largest = max(st.largest, len(text))
        for o in ops:
            st.ops[o] = st.ops.get(o, 0) + 1
        before = worker.peak_rss_kib
        res = worker.run(text, seed.name, self.args.timeout)
        if res is None:
            st.hangs += 1
            ident = self._save("hang", seed.reader, seed, ops, text,
                               f"no result after {self.args.timeout} s; the worker was killed\n")
            self.hangs.append({"reader": seed.reader, "file": f"{ident}.input",
                               "seed": seed.label, "ops": ops, "chars": len(text)})
            return
        status, detail, tb, warns, elapsed, rss = res
        st.reader_seconds += elapsed
        if elapsed > st.slowest:
            st.slowest = elapsed
            st.slowest_input = f"{seed.label} + {', '.join(ops)} ({len(text)} chars)"
        if before and rss - before > st.rss_jump_kib:
            st.rss_jump_kib = rss - before
            st.rss_jump_input = f"{seed.label} + {', '.join(ops)} ({len(text)} chars)"
        for w in warns:
            st.warnings[w] = st.warnings.get(w, 0) + 1
        if status == "ok":
            st.ok += 1
        elif status == "padlc":
            st.padlc += 1
            cls = detail.split(":", 1)[0]
            st.errors[cls] = st.errors.get(cls, 0) + 1
        else:
            st.findings += 1
            key = (seed.reader, detail)
            f = self.findings.setdefault(key, Finding(detail, seed.reader))
            f.count += 1
            limit = self.args.save_per_signature
            if limit == 0 or len(f.saved) < limit:
                f.saved.append(self._save("finding", seed.reader, seed, ops, text,
                                          f"{detail}\n\n{tb}"))
            if not f.example or len(text) < len(f.example):
                f.example, f.example_seed, f.example_ops, f.traceback = text, seed.label, ops, tb

    # Hypothesis loop ----------------------------------------------------------------------

    def fuzz_reader(self, reader: str, seeds: list[Seed], examples: int, deadline: float
                    ) -> None:
        from hypothesis import HealthCheck, Phase, given, settings
        from hypothesis import seed as hseed
        from hypothesis import strategies as st

        ctx = Ctx(reader, sorted({t for s in seeds for t in _tokens(s.text)}),
                  sorted({ln for s in seeds for ln in s.text.splitlines(keepends=True)}))
        worker = Worker(reader, self.args.memory_limit)
        worker.start()
        stats = self.stats[reader]
        # every seed as it is must be read without an error
        for s in seeds:
            res = worker.run(s.text, s.name, self.args.timeout)
            if res is None or res[0] != "ok":
                print(f"PROBLEM: seed {s.label} is not read cleanly: "
                      f"{'hang' if res is None else res[1]}")
        t0 = time.perf_counter()

        @hseed(self.args.seed + READERS.index(reader))
        @settings(max_examples=examples, deadline=None, database=None,
                  phases=[Phase.generate], suppress_health_check=list(HealthCheck),
                  report_multiple_bugs=False)
        @given(st.data())
        def one(data: Any) -> None:
            if time.perf_counter() > deadline:
                return
            seed = data.draw(st.sampled_from(seeds), label="seed")
            n = data.draw(st.integers(1, 4), label="operators")
            ops = [data.draw(st.sampled_from(WEIGHTED_OPS)) for _ in range(n)]
            r = data.draw(st.randoms(use_true_random=False), label="random")
            text = mutate(seed, ops, r, ctx)
            self.record(worker, seed, ops, text)

        try:
            one()
        finally:
            stats.seconds = time.perf_counter() - t0
            stats.peak_rss_kib = max(stats.peak_rss_kib, worker.peak_rss_kib)
            stats.base_rss_kib = worker.base_rss_kib
            stats.restarts = worker.restarts
            worker.stop()

    # minimisation -------------------------------------------------------------------------

    def minimise(self, f: Finding, seeds: list[Seed]) -> None:
        seed = next(s for s in seeds if s.label == f.example_seed)
        worker = Worker(f.reader, self.args.memory_limit)
        worker.start()
        calls = 0
        t_end = time.perf_counter() + self.args.minimise_seconds

        def same(text: str) -> bool:
            nonlocal calls
            if calls >= self.args.minimise_calls or time.perf_counter() > t_end:
                return False
            calls += 1
            res = worker.run(text, seed.name, min(self.args.timeout, 2.0))
            return res is not None and res[0] == "finding" and res[1] == f.signature

        try:
            text = f.example
            if not same(text):
                f.minimal = None
                return
            for split in (lambda t: t.splitlines(keepends=True), list):
                units = ddmin(split(text), lambda u: same("".join(u)))
                text = "".join(units)
            f.minimal = text
            f.minimise_calls = calls
            slug = re.sub(r"[^\w.-]+", "_", f.signature)[:80]
            name = f"{f.reader}-{slug}.min.input"
            (self.dir / name).write_text(text, encoding="utf-8", errors="surrogatepass")
            f.minimal_file = name
        finally:
            worker.stop()


def ddmin(units: list[str], test: Callable[[list[str]], bool]) -> list[str]:
    """Zeller's delta debugging, complements only: a 1-minimal-ish subsequence."""
    n = 2
    while len(units) >= 2:
        chunk = math.ceil(len(units) / n)
        parts = [units[i:i + chunk] for i in range(0, len(units), chunk)]
        for i in range(len(parts)):
            rest = [u for k, p in enumerate(parts) if k != i for u in p]
            if test(rest):
                units = rest
                n = max(n - 1, 2)
                break
        else:
            if n >= len(units):
                break
            n = min(len(units), 2 * n)
    if len(units) == 1 and test([]):
        return []
    return units


# atheris (optional) -------------------------------------------------------------------------

def atheris_available() -> bool:
    try:
        import atheris  # noqa: F401
    except ImportError:
        return False
    return True


def atheris_main(args: argparse.Namespace) -> int:
    """``--atheris-worker``: a libFuzzer session; the first byte of an input picks the reader."""
    import atheris

    findings = Path(args.findings)
    seeds = load_seeds(Path(args.cmu))
    corpus = Path(tempfile.mkdtemp(prefix="padlc-fuzz-corpus-"))
    for k, r in enumerate(READERS):
        for j, s in enumerate(seeds[r]):
            (corpus / f"{r}-{j}").write_bytes(bytes([k]) + s.text.encode("utf-8"))
    calls = {r: _call_reader(r) for r in READERS}
    names = {r: seeds[r][0].name for r in READERS}
    counts = {r: {"inputs": 0, "ok": 0, "padlc": 0, "findings": 0} for r in READERS}
    seen: set[str] = set()
    state = {"last": time.monotonic()}

    def dump_counts() -> None:
        # libFuzzer ends the process with exit(), so the counts are written as they go
        (findings / "atheris-counts.json").write_text(json.dumps(counts), encoding="utf-8")
        state["last"] = time.monotonic()

    def test_one(data: bytes) -> None:
        if not data:
            return
        reader = READERS[data[0] % len(READERS)]
        text = data[1:].decode("utf-8", "replace")
        status, detail, tb, _ = run_one(calls[reader], text, names[reader])
        c = counts[reader]
        c["inputs"] += 1
        c[status if status != "finding" else "findings"] += 1
        if status == "finding" and detail is not None:
            digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:12]
            if digest not in seen:
                seen.add(digest)
                (findings / f"atheris-{reader}-{digest}.input").write_text(
                    text, encoding="utf-8", errors="surrogatepass")
                (findings / f"atheris-{reader}-{digest}.txt").write_text(
                    f"reader: {reader}\n{detail}\n\n{tb}", encoding="utf-8")
        if status == "finding" or time.monotonic() - state["last"] > 1.0:
            dump_counts()

    import atexit
    atexit.register(dump_counts)
    dump_counts()
    atheris.instrument_all()
    atheris.Setup([sys.argv[0], f"-max_total_time={int(args.atheris_seconds)}",
                   f"-timeout={int(math.ceil(args.timeout))}",
                   f"-rss_limit_mb={args.memory_limit}",
                   f"-artifact_prefix={findings}/atheris-", f"-seed={args.seed + 1}",
                   str(corpus)], test_one)
    atheris.Fuzz()
    return 0


def run_atheris(args: argparse.Namespace, findings: Path) -> dict[str, Any]:
    import subprocess
    cmd = [sys.executable, __file__, "--atheris-worker", "--findings", str(findings),
           "--atheris-seconds", str(args.atheris_seconds), "--timeout", str(args.timeout),
           "--memory-limit", str(args.memory_limit), "--seed", str(args.seed),
           "--cmu", str(args.cmu)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    out: dict[str, Any] = {"seconds": time.perf_counter() - t0, "exit_code": proc.returncode,
                           "log_tail": proc.stderr[-2000:]}
    try:
        out["counts"] = json.loads((findings / "atheris-counts.json").read_text("utf-8"))
    except (OSError, ValueError):
        out["counts"] = None
    out["artifacts"] = sorted(p.name for p in findings.glob("atheris-*")
                              if not p.name.endswith((".json", ".txt", ".input")))
    out["findings"] = sorted(p.name for p in findings.glob("atheris-*.txt"))
    return out


# main ------------------------------------------------------------------------------------------

def run(args: argparse.Namespace) -> dict[str, Any]:
    import hypothesis

    findings = Path(args.findings) if args.findings else Path(
        tempfile.mkdtemp(prefix="padlc-fuzz-findings-"))
    findings.mkdir(parents=True, exist_ok=True)
    seeds = load_seeds(Path(args.cmu))
    print("seeds: " + ", ".join(f"{r} {len(seeds[r])}" for r in READERS))
    for r in READERS:
        for s in seeds[r]:
            print(f"  {r:<5} {s.label} ({len(s.text)} characters)")
    print(f"findings folder: {findings}")
    fz = Fuzzer(args, findings)
    per = [args.examples // len(READERS) + (k < args.examples % len(READERS))
           for k in range(len(READERS))]
    t_start = time.perf_counter()
    budget_end = t_start + args.seconds if args.seconds else math.inf
    for k, r in enumerate(READERS):
        # a reader gets its share of what is left of the budget
        left = budget_end - time.perf_counter()
        deadline = time.perf_counter() + left / (len(READERS) - k) if left != math.inf \
            else math.inf
        print(f"fuzzing {r}: {per[k]} inputs ...", flush=True)
        fz.fuzz_reader(r, seeds[r], per[k], deadline)
        st = fz.stats[r]
        print(f"  {st.inputs} inputs in {st.seconds:.1f} s: {st.ok} ok, {st.padlc} padlc "
              f"errors, {st.findings} findings, {st.hangs} hangs", flush=True)
    fuzz_seconds = time.perf_counter() - t_start
    if fz.findings and args.minimise_calls > 0:
        print(f"minimising {len(fz.findings)} finding signature(s) ...", flush=True)
    for f in fz.findings.values():
        if args.minimise_calls > 0:
            fz.minimise(f, seeds[f.reader])
    atheris_res = None
    if args.atheris_seconds > 0 and atheris_available():
        print(f"atheris: {args.atheris_seconds} s of libFuzzer ...", flush=True)
        atheris_res = run_atheris(args, findings)
    from padlc.version import padlc_version
    res = {
        "env": {"python": sys.version.split()[0], "platform": platform.platform(),
                "cpus": os.cpu_count(), "hypothesis": hypothesis.__version__,
                "atheris": atheris_available(), "padlc": padlc_version()},
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        "findings_dir": str(findings), "fuzz_seconds": fuzz_seconds,
        "seeds": {r: [s.label for s in seeds[r]] for r in READERS},
        "readers": {r: vars(fz.stats[r]) for r in READERS},
        "findings": [{k: v for k, v in vars(f).items() if k != "example"}
                     | {"example_chars": len(f.example)} for f in fz.findings.values()],
        "hangs": fz.hangs, "atheris": atheris_res,
    }
    (findings / "summary.json").write_text(json.dumps(res, indent=2, ensure_ascii=False) + "\n",
                                           encoding="utf-8")
    return res


def _short(text: str | None, n: int = 300) -> str:
    if text is None:
        return "(did not reproduce)"
    r = repr(text)
    return r if len(r) <= n else r[:n] + f"... ({len(text)} characters)"


def print_report(res: dict[str, Any]) -> None:
    env = res["env"]
    print()
    print(f"padlc {env['padlc']}, Python {env['python']}, hypothesis {env['hypothesis']}, "
          f"atheris {'yes' if env['atheris'] else 'not installed'}, {env['cpus']} CPUs")
    print(f"seed {res['args']['seed']}, per-input timeout {res['args']['timeout']} s, "
          f"worker memory limit {res['args']['memory_limit']} MiB")
    print()
    head = (f"{'reader':<6} {'inputs':>7} {'ok':>7} {'padlc err':>9} {'findings':>8} "
            f"{'hangs':>5} {'inputs/s':>8} {'slowest s':>9} {'base MiB':>8} {'peak MiB':>8}")
    print(head)
    print("-" * len(head))
    tot = {"inputs": 0, "ok": 0, "padlc": 0, "findings": 0, "hangs": 0, "seconds": 0.0}
    for r, st in res["readers"].items():
        for k in tot:
            tot[k] += st[k]
        rate = st["inputs"] / st["seconds"] if st["seconds"] else 0.0
        print(f"{r:<6} {st['inputs']:>7} {st['ok']:>7} {st['padlc']:>9} {st['findings']:>8} "
              f"{st['hangs']:>5} {rate:>8.0f} {st['slowest']:>9.3f} "
              f"{st['base_rss_kib'] / 1024:>8.0f} {st['peak_rss_kib'] / 1024:>8.0f}")
    rate = tot["inputs"] / tot["seconds"] if tot["seconds"] else 0.0
    print(f"{'all':<6} {tot['inputs']:>7} {tot['ok']:>7} {tot['padlc']:>9} "
          f"{tot['findings']:>8} {tot['hangs']:>5} {rate:>8.0f}")
    print(f"\nfuzzing took {res['fuzz_seconds']:.1f} s")
    for r, st in res["readers"].items():
        print(f"{r}: slowest input {st['slowest']:.3f} s: {st['slowest_input']}; "
              f"largest {st['largest']:,} chars; worker restarts {st['restarts']}")
        if st["rss_jump_kib"]:
            print(f"{'':<5} largest RSS rise +{st['rss_jump_kib'] / 1024:.0f} MiB: "
                  f"{st['rss_jump_input']}")
        if st["warnings"]:
            print(f"{'':<5} Python warnings during reads: {st['warnings']}")
        top = sorted(st["errors"].items(), key=lambda kv: -kv[1])
        print(f"{'':<5} padlc errors by class: " + ", ".join(f"{k} {v}" for k, v in top))
    if res["atheris"] is not None:
        a = res["atheris"]
        print(f"\natheris: {a['seconds']:.0f} s, exit code {a['exit_code']}, counts "
              f"{a['counts']}")
        for name in a["findings"]:
            report = Path(res["findings_dir"]) / name
            first = report.read_text(encoding="utf-8").splitlines()[1:2]
            print(f"ATHERIS FINDING {name[:-4]}.input: {first[0] if first else ''}")
        for name in a["artifacts"]:
            print(f"ATHERIS ARTIFACT {name} (a crash, timeout or out-of-memory input "
                  "kept by libFuzzer)")
    print()
    if not res["findings"] and not res["hangs"]:
        print("no findings, no hangs")
    for f in res["findings"]:
        print(f"FINDING [{f['reader']}] {f['signature']}: {f['count']} inputs "
              f"(saved {len(f['saved'])}, e.g. {f['saved'][0] if f['saved'] else '-'})")
        print(f"  smallest: {f['example_seed']} + {', '.join(f['example_ops'])} "
              f"({f['example_chars']} chars)")
        print(f"  minimal ({f['minimise_calls']} calls): {_short(f['minimal'])}"
              + (f"  -> {f['minimal_file']}" if f["minimal_file"] else ""))
        last = [ln for ln in (f["traceback"] or "").strip().splitlines() if ln.strip()]
        if last:
            print(f"  {last[-1][:300]}")
    for h in res["hangs"]:
        print(f"HANG [{h['reader']}] {h['file']}: {h['seed']} + {', '.join(h['ops'])} "
              f"({h['chars']} chars)")
    print(f"\nfindings folder: {res['findings_dir']}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--examples", type=int, default=30_000, metavar="N",
                    help="inputs in all, split evenly across the three readers (default 30000)")
    ap.add_argument("--seconds", type=float, default=600.0, metavar="S",
                    help="time budget of the fuzzing loop, split across the readers "
                         "(default 600; 0: none)")
    ap.add_argument("--seed", type=int, default=0, help="Hypothesis seed (default 0)")
    ap.add_argument("--findings", metavar="DIR", default=None,
                    help="folder for findings and summary.json (default: a new temporary one)")
    ap.add_argument("--timeout", type=float, default=5.0, metavar="S",
                    help="per-input time limit; longer is a hang (default 5)")
    ap.add_argument("--memory-limit", type=int, default=4096, metavar="MIB",
                    help="address-space limit of the worker process (default 4096; 0: none)")
    ap.add_argument("--save-per-signature", type=int, default=50, metavar="N",
                    help="finding inputs saved per signature (default 50; 0: all)")
    ap.add_argument("--minimise-calls", type=int, default=3000, metavar="N",
                    help="reader calls to minimise one finding (default 3000; 0: no "
                         "minimisation)")
    ap.add_argument("--minimise-seconds", type=float, default=30.0, metavar="S",
                    help="time to minimise one finding (default 30)")
    ap.add_argument("--cmu", type=Path, default=Path("/work/shared/mocap/cmu"),
                    help="folder of CMU BVH clips for a BVH seed (default /work/shared/mocap/cmu)")
    ap.add_argument("--atheris-seconds", type=float, default=None, metavar="S",
                    help="libFuzzer time if atheris is importable (default 60 then; 0: off)")
    ap.add_argument("--json", metavar="FILE", type=Path, help="also write the results as JSON")
    ap.add_argument("--atheris-worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--attacks", nargs="?", const="all", default=None, metavar="FAMILY",
                    help="run the attack families of whole padlc runs instead (all, or one "
                         "of: special-files, huge-endless, caps, cache-tampering, "
                         "hostile-names, hostile-schedulers)")
    ap.add_argument("--heavy", action="store_true",
                    help="with --attacks: also the inputs at the caps that take minutes each "
                         "(a render at the all-subjects cap, a 64 MiB PCAL, 5,000 clips)")
    ap.add_argument("--attack-timeout", type=float, default=60.0, metavar="S",
                    help="time limit of one attack's padlc run (default 60)")
    args = ap.parse_args(argv)
    if args.attacks is not None:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import fuzz_attacks

        if args.attacks != "all" and args.attacks not in fuzz_attacks.FAMILIES:
            ap.error(f"--attacks: unknown family {args.attacks!r}")
        stats = fuzz_attacks.main(args.attack_timeout, args.memory_limit,
                                  None if args.attacks == "all" else args.attacks,
                                  heavy=args.heavy)
        if args.json is not None:
            args.json.write_text(json.dumps({k: vars(v) for k, v in stats.items()}, indent=2)
                                 + "\n", encoding="utf-8")
        return 1 if fuzz_attacks.failed(stats) else 0
    if args.atheris_seconds is None:
        args.atheris_seconds = 60.0 if atheris_available() else 0.0
    if args.atheris_worker:
        return atheris_main(args)
    if args.examples < len(READERS):
        ap.error(f"--examples must be at least {len(READERS)}")
    res = run(args)
    print_report(res)
    if args.json is not None:
        args.json.write_text(json.dumps(res, indent=2, ensure_ascii=False) + "\n",
                             encoding="utf-8")
        print(f"results written to {args.json}")
    ath = res["atheris"] or {}
    return 1 if res["findings"] or res["hangs"] or ath.get("findings") or \
        ath.get("artifacts") else 0


if __name__ == "__main__":
    sys.exit(main())
