"""Every cache entry is data from disk (issue 16): a damaged, edited or misplaced entry
is a miss, rebuilt from the source and written anew -- never a traceback, never a
result other than a cold run's.

For each cache (scenes, planner grids, whole clip databases, single clips) an entry is
built on a small input, then damaged in many ways: the file (truncated, zero-filled,
another format, a folder, a FIFO, a link to /dev/zero, unreadable), its header edited
by hand (the length and CRC left as they were) or edited and framed anew (so that the
field checks, not the CRC, must catch it: a kind "decor", wrong shapes and types, NaN,
negative or out-of-range indices, a key dropped, an unknown version), and its arrays
edited with their checksum recomputed.  Each reload must equal the cold result and leave
a valid entry (the same bytes where the format is deterministic).  Hypothesis flips
random bytes of each entry: a load gives the stored result or a miss, never another.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import pickle
import shutil
import stat
import zlib
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import padlc.motion.database as database
import padlc.scene.mesh as mesh
from padlc.cachecheck import HEAD, data_start
from padlc.cli import cli
from padlc.config import DEFAULT
from padlc.motion import dbcache
from padlc.motion.database import ClipDatabase, load_database
from padlc.scene import cache as scene_cache
from padlc.scene import gridcache
from padlc.scene.grid import Grid, build_grid
from padlc.scene.load import load_scene
from padlc.scene.model import MeshScene, Rect, SceneObject

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
VILLAGE = EXAMPLES / "village.glb"
CMU = ROOT.parent / "shared" / "mocap" / "cmu"
needs_cmu = pytest.mark.skipif(not CMU.is_dir(), reason=f"no CMU clips at {CMU}")
CLIPS = ("run/09_03", "run/09_02")
CONFIG = replace(DEFAULT, plan=replace(DEFAULT.plan, cell=0.5))     # 400 x 400 cells
SEEDS = [(20.0, 0.0, 20.0)]     # a walkable place of the village
FLIPS = settings(max_examples=40, deadline=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture])
# Hypothesis writes out a test's arguments, fixtures included, when it reports an example;
# a built clip database's repr is some 40 kB, and its "overly large repr" warning (an
# error under the project's filterwarnings) hid the falsifying example it was reporting
# (a flipped byte in an array header: numpy's SyntaxError, now a miss, LOAD_ERRORS).
LARGE_REPR = pytest.mark.filterwarnings(
    "ignore:Generating overly large repr:hypothesis.errors.HypothesisWarning")
# One to three (position, xor mask) flips. Positions are drawn independently of the entry's
# length and taken modulo it, so what Hypothesis draws never depends on data read from disk
# (drawing ``integers(0, len - 1)`` made its replays inconsistent: FlakyStrategyDefinition).
FLIP_SET = st.lists(st.tuples(st.integers(0, 2**32 - 1), st.integers(1, 255)),
                    min_size=1, max_size=3)


def flipped(good: bytes, flips: list[tuple[int, int]], bound: int | None = None) -> bytes:
    """``good`` with each flip applied at ``position % bound`` (``bound`` the length)."""
    raw = bytearray(good)
    for at, mask in flips:
        raw[at % (bound or len(raw))] ^= mask
    return bytes(raw)


# entries, framed as cachecheck frames them ---------------------------------------------

def split(raw: bytes) -> tuple[Any, bytes]:
    """An entry's JSON header and its data."""
    _, n, _ = HEAD.unpack_from(raw)
    return json.loads(raw[HEAD.size:HEAD.size + n]), raw[data_start(n):]


def framed(raw: bytes, meta: Any, data: bytes | None = None, body: bytes | None = None) -> bytes:
    """``raw`` (an entry) with another header (NaN allowed), framed anew: its
    length, CRC-32 and padding right, so that only the field checks can refuse it."""
    magic = raw[:8]
    body = json.dumps(meta).encode() if body is None else body
    head = HEAD.pack(magic, len(body), zlib.crc32(body)) + body
    return head + b"\0" * (data_start(len(body)) - len(head)) + (
        split(raw)[1] if data is None else data)


def put(path: Path, data: bytes) -> None:
    """Replace the entry at ``path`` (a new inode: a mapping of the old one stays valid)."""
    clear(path)
    tmp = path.with_name(path.name + ".test")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def clear(path: Path) -> None:
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        path.unlink()
    elif path.is_dir():
        shutil.rmtree(path)


# damage to the file, whatever the cache ------------------------------------------------

def _npz_bytes() -> bytes:
    buf = io.BytesIO()
    np.savez(buf, a=np.arange(10))
    return buf.getvalue()


FILE_DAMAGE: dict[str, Callable[[bytes], bytes]] = {
    "truncated": lambda raw: raw[: len(raw) // 2],
    "truncated-head": lambda raw: raw[:10],
    "truncated-by-one": lambda raw: raw[:-1],
    "one-byte-more": lambda raw: raw + b"\0",
    "empty": lambda raw: b"",
    "zeros": lambda raw: bytes(len(raw)),
    "garbage": lambda raw: b"this is not a cache entry\n" * 40,
    "json": lambda raw: json.dumps({"names": [], "objects": []}).encode(),
    "pickle": lambda raw: pickle.dumps({"names": ["houseA"]}),
    "npz": lambda raw: _npz_bytes(),
    "old-version": lambda raw: raw[:7] + b"1" + raw[8:],          # another magic
}
SPECIAL = ("directory", "directory-with-a-file", "symlink-to-dev-zero", "fifo", "unreadable")


@contextlib.contextmanager
def damaged(path: Path, how: str) -> Iterator[None]:
    """``path`` damaged as ``how`` says, for the duration of the block."""
    raw = path.read_bytes()
    with pytest.MonkeyPatch.context() as mp:
        if how in FILE_DAMAGE:
            put(path, FILE_DAMAGE[how](raw))
        elif how in ("directory", "directory-with-a-file"):
            clear(path)
            path.mkdir()
            if how == "directory-with-a-file":
                (path / "inside").write_text("x")
        elif how == "symlink-to-dev-zero":
            clear(path)
            path.symlink_to("/dev/zero")
        elif how == "fifo":
            clear(path)
            os.mkfifo(path)
        elif how == "unreadable":
            # chmod 000 does not stop root (these tests may run as root in a
            # container): the open of that one file fails as it would for a user
            os.chmod(path, 0)
            real = os.open

            def refuse(p: Any, *args: Any, **kwargs: Any) -> int:
                if os.fspath(p) == os.fspath(path):
                    raise PermissionError(13, "Permission denied", os.fspath(p))
                return real(p, *args, **kwargs)

            mp.setattr(os, "open", refuse)
        else:
            raise AssertionError(how)
        yield


def assert_regular(path: Path) -> None:
    assert stat.S_ISREG(os.lstat(path).st_mode), f"{path} was not rewritten as a file"


# the scene cache -------------------------------------------------------------------------

def same_scene(a: Any, b: Any) -> None:
    assert a.names == b.names
    assert a.aliases == b.aliases
    assert len(a.objects) == len(b.objects)
    for x, y in zip(a.objects, b.objects, strict=True):
        assert x == y
        assert (x.triangles is None) == (y.triangles is None)
        if x.triangles is not None:
            assert np.array_equal(x.triangles, y.triangles)


@pytest.fixture(scope="module")
def scene_built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, str, bytes]:
    """The village read without a cache, and its cache entry (name, bytes)."""
    folder = tmp_path_factory.mktemp("scene-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PADLC_NO_CACHE", "1")
        mesh._MEMO.clear()
        cold = load_scene(VILLAGE)
        mp.delenv("PADLC_NO_CACHE")
        mp.setenv("PADLC_CACHE", str(folder))
        mesh._MEMO.clear()
        load_scene(VILLAGE)
        mesh._MEMO.clear()
    (entry,) = (folder / "padlc" / "scenes").glob("*.scene")
    return cold, entry.name, entry.read_bytes()


@pytest.fixture
def scene_entry(scene_built: tuple[Any, str, bytes], tmp_path: Path,
                monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("PADLC_CACHE", str(tmp_path))
    monkeypatch.delenv("PADLC_NO_CACHE", raising=False)
    entry = tmp_path / "padlc" / "scenes" / scene_built[1]
    entry.parent.mkdir(parents=True)
    entry.write_bytes(scene_built[2])
    return entry


def reload_scene(scene_built: tuple[Any, str, bytes], entry: Path) -> None:
    """A load equals the cold one, and leaves the entry as a cold run writes it."""
    cold, _, good = scene_built
    mesh._MEMO.clear()              # the process's own memo would hide the disk cache
    same_scene(cold, load_scene(VILLAGE))
    mesh._MEMO.clear()
    assert_regular(entry)
    assert entry.read_bytes() == good
    assert scene_cache.load(entry) is not None


def test_scene_warm_load_is_a_hit(scene_built: tuple[Any, str, bytes], scene_entry: Path,
                                  monkeypatch: pytest.MonkeyPatch) -> None:
    def no_trimesh(*args: object, **kwargs: object) -> None:
        raise AssertionError("the scene was read from its file although its entry is valid")

    monkeypatch.setattr(mesh, "read_mesh_scene", no_trimesh)
    reload_scene(scene_built, scene_entry)


@pytest.mark.parametrize("how", [*FILE_DAMAGE, *SPECIAL])
def test_scene_damaged_file_is_rebuilt(how: str, scene_built: tuple[Any, str, bytes],
                                       scene_entry: Path,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    with damaged(scene_entry, how):
        mesh._MEMO.clear()
        same_scene(scene_built[0], load_scene(VILLAGE))
    reload_scene(scene_built, scene_entry)


def _set_object(i: int, key: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(meta: dict[str, Any]) -> None:
        meta["objects"][i][key] = value
    return edit


def _edit(fn: Callable[[dict[str, Any]], Any]) -> Callable[[dict[str, Any]], None]:
    def edit(meta: dict[str, Any]) -> None:
        fn(meta)
    return edit


NAN, INF = float("nan"), float("inf")

SCENE_EDITS: dict[str, Callable[[dict[str, Any]], None]] = {
    "kind decor": _set_object(1, "kind", "decor"),
    "kind a number": _set_object(1, "kind", 1),
    "kind dropped": _edit(lambda m: m["objects"][1].pop("kind")),
    "unknown object key": _set_object(1, "colour", "red"),
    "name a number": _set_object(1, "name", 7),
    "origin a list": _set_object(1, "origin", ["x"]),
    "rect of four numbers": _set_object(1, "footprint", {"rect": [1.0, 2.0, 3.0, 4.0]}),
    "rect with NaN": _set_object(1, "footprint", {"rect": [NAN, 2.0, 3.0, 4.0, 0.0]}),
    "rect with a string": _set_object(1, "footprint", {"rect": ["1", 2.0, 3.0, 4.0, 0.0]}),
    "rect with a bool": _set_object(1, "footprint", {"rect": [True, 2.0, 3.0, 4.0, 0.0]}),
    "negative half": _set_object(1, "footprint", {"rect": [1.0, 2.0, -3.0, 4.0, 0.0]}),
    "rect and circle": _set_object(1, "footprint", {"rect": [1.0, 2.0, 3.0, 4.0, 0.0],
                                                    "circle": [1.0, 2.0, 3.0]}),
    "negative radius": _set_object(1, "footprint", {"circle": [1.0, 2.0, -3.0]}),
    "circle far away": _set_object(1, "footprint", {"circle": [1e300, 2.0, 3.0]}),
    "no footprint": _set_object(1, "footprint", {}),
    "y inverted": _set_object(1, "y", [5.0, 1.0]),
    "y infinite": _set_object(1, "y", [0.0, INF]),
    "y of three": _set_object(1, "y", [0.0, 1.0, 2.0]),
    "front not a unit vector": _set_object(1, "front", [0.5, 0.5]),
    "left along front": _edit(lambda m: m["objects"][1].__setitem__(
        "left", list(m["objects"][1]["front"]))),
    "span past the end": _edit(lambda m: m["objects"][-1]["triangles"].__setitem__(
        1, m["objects"][-1]["triangles"][1] + 5)),
    "span negative": _edit(lambda m: m["objects"][0]["triangles"].__setitem__(0, -1)),
    "spans overlapping": _edit(lambda m: m["objects"][1]["triangles"].__setitem__(
        0, m["objects"][1]["triangles"][0] - 1)),
    "span of floats": _edit(lambda m: m["objects"][0].__setitem__(
        "triangles", [0.0, float(m["objects"][0]["triangles"][1]),
                      m["objects"][0]["triangles"][2]])),
    "span without digest": _edit(lambda m: m["objects"][0]["triangles"].pop()),
    "digest wrong": _edit(lambda m: m["objects"][0]["triangles"].__setitem__(2, "0" * 64)),
    "triangles dropped": _set_object(2, "triangles", None),
    "triangle count": _edit(lambda m: m.__setitem__("triangles", m["triangles"] + 1)),
    "names one more": _edit(lambda m: m["names"].append("ghost")),
    "names one less": _edit(lambda m: m["names"].pop()),
    "names reordered": _edit(lambda m: m["names"].reverse()),
    "alias of nothing": _edit(lambda m: (m["aliases"].append(["gate", "ghost"]),
                                         m["names"].append("gate"))),
    "aliases a dict": _edit(lambda m: m.__setitem__("aliases", {})),
    "objects a dict": _edit(lambda m: m.__setitem__("objects", {})),
    "object a list": _edit(lambda m: m["objects"].__setitem__(0, [])),
    "version unknown": _edit(lambda m: m.__setitem__("version", 99)),
    "version a string": _edit(lambda m: m.__setitem__("version", str(m["version"]))),
    "key of another entry": _edit(lambda m: m.__setitem__("key", "0" * 64)),
    "key dropped": _edit(lambda m: m.pop("key")),
    "unknown key": _edit(lambda m: m.__setitem__("extra", 1)),
}


@pytest.mark.parametrize("edit", list(SCENE_EDITS))
def test_scene_edited_header_is_rebuilt(edit: str, scene_built: tuple[Any, str, bytes],
                                        scene_entry: Path) -> None:
    raw = scene_entry.read_bytes()
    meta, _ = split(raw)
    SCENE_EDITS[edit](meta)
    put(scene_entry, framed(raw, meta))
    assert scene_cache.load(scene_entry) is None
    reload_scene(scene_built, scene_entry)


@pytest.mark.parametrize("body", ["[]", "[1, 2]", '"text"', "null", "[" * 50000 + "]" * 50000,
                                  "{\"names\": NaN}", "{} {}", "\xff"])
def test_scene_header_of_another_type_is_rebuilt(body: str,
                                                 scene_built: tuple[Any, str, bytes],
                                                 scene_entry: Path) -> None:
    raw = scene_entry.read_bytes()
    put(scene_entry, framed(raw, None, body=body.encode("utf-8", "surrogateescape")
                            if body != "\xff" else b"\xff\xfe"))
    assert scene_cache.load(scene_entry) is None
    reload_scene(scene_built, scene_entry)


def test_scene_kind_edited_by_hand_is_rebuilt(scene_built: tuple[Any, str, bytes],
                                              scene_entry: Path) -> None:
    """The issue's case: a ``kind`` edited in a text editor (length and CRC as they were)."""
    raw = scene_entry.read_bytes()
    assert b'"kind":"obstacle"' in raw
    put(scene_entry, raw.replace(b'"kind":"obstacle"', b'"kind":"decor"', 1))
    reload_scene(scene_built, scene_entry)
    put(scene_entry, raw.replace(b'"kind":"obstacle"', b'"kind": "decor"  ', 1))  # same length
    reload_scene(scene_built, scene_entry)


def _triangle_edit(value: float, fix_digest: bool) -> Callable[[bytes], bytes]:
    def edit(raw: bytes) -> bytes:
        meta, data = split(raw)
        tri = np.frombuffer(bytearray(data), "<f8").copy()
        tri[7] = value
        if fix_digest:         # so that the range check, not the digest, must catch it
            for o in meta["objects"]:
                a, b, _ = o["triangles"]
                o["triangles"][2] = hashlib.sha256(
                    tri.reshape(-1, 3, 3)[a:b].tobytes()).hexdigest()
        return framed(raw, meta, tri.tobytes())
    return edit


@pytest.mark.parametrize("edit", [
    _triangle_edit(NAN, True), _triangle_edit(INF, True), _triangle_edit(-1e30, True),
    _triangle_edit(12.5, False), _triangle_edit(NAN, False)],
    ids=["NaN", "infinite", "far away", "changed", "NaN, digest as it was"])
def test_scene_edited_triangles_are_rebuilt(edit: Callable[[bytes], bytes],
                                            scene_built: tuple[Any, str, bytes],
                                            scene_entry: Path) -> None:
    put(scene_entry, edit(scene_entry.read_bytes()))
    assert scene_cache.load(scene_entry) is None
    reload_scene(scene_built, scene_entry)


@pytest.mark.parametrize("at, value", [(8, 0xFF), (12, 0x40), (15, 0x01), (17, 0x01),
                                       (20, 0x01)],
                         ids=["length", "length high", "length top", "crc", "padding"])
def test_scene_head_damage_is_rebuilt(at: int, value: int, scene_built: tuple[Any, str, bytes],
                                      scene_entry: Path) -> None:
    raw = bytearray(scene_entry.read_bytes())
    raw[at] ^= value
    put(scene_entry, bytes(raw))
    assert scene_cache.load(scene_entry) is None
    reload_scene(scene_built, scene_entry)


def test_scene_entry_of_another_key_is_a_miss(scene_entry: Path) -> None:
    other = scene_entry.with_name("0" * 64 + ".scene")
    shutil.copyfile(scene_entry, other)
    assert scene_cache.load(other) is None
    assert scene_cache.load(scene_entry) is not None


def test_scene_aliases_round_trip_and_are_checked(tmp_path: Path) -> None:
    """Aliases (not in the village): stored, read back, and an alias of an unknown
    object refused."""
    tri = np.arange(9.0).reshape(1, 3, 3)
    o = SceneObject("crate", "obstacle", Rect((0.0, 0.0), (1.0, 1.0), 0.0), 0.0, 1.0,
                    (0.0, 1.0), (1.0, -0.0), "x.glb node 'crate'", tri)
    scene = MeshScene(("crate", "box"), [o], (("box", "crate"),))
    entry = tmp_path / ("a" * 64 + ".scene")
    scene_cache.store(entry, scene)
    got = scene_cache.load(entry)
    assert got is not None
    same_scene(scene, got)
    raw = entry.read_bytes()
    meta, _ = split(raw)
    meta["aliases"] = [["box", "barrel"]]
    put(entry, framed(raw, meta))
    assert scene_cache.load(entry) is None


def test_scene_with_nan_is_not_stored(tmp_path: Path) -> None:
    o = SceneObject("crate", "obstacle", Rect((NAN, 0.0), (1.0, 1.0), 0.0), 0.0, 1.0,
                    (0.0, 1.0), (1.0, -0.0), "x", None)
    entry = tmp_path / ("a" * 64 + ".scene")
    scene_cache.store(entry, MeshScene(("crate",), [o], ()))
    assert not entry.exists()


@LARGE_REPR
@FLIPS
@given(flips=FLIP_SET)
def test_scene_flipped_bytes_are_a_miss(scene_built: tuple[Any, str, bytes], tmp_path: Path,
                                        flips: list[tuple[int, int]]) -> None:
    """Every byte of a scene entry is covered (head, CRC-32 of the header, zero
    padding, SHA-256 of the triangles): any flip is a miss."""
    raw = flipped(scene_built[2], flips)
    entry = tmp_path / scene_built[1]
    put(entry, bytes(raw))
    got = scene_cache.load(entry)
    if bytes(raw) != scene_built[2]:
        assert got is None
    else:
        same_scene(scene_built[0], got)


# the grid cache --------------------------------------------------------------------------

def same_grid(a: Grid, b: Grid) -> None:
    assert (a.x0, a.z0, a.cell) == (b.x0, b.z0, b.cell)
    for name in ("blocked", "owner", "ground", "clearance"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name


GRID_MODES = {"footprints": {}, "surface": {"seeds": SEEDS, "headroom": 1.75}}


@pytest.fixture(scope="module", params=list(GRID_MODES))
def grid_built(request: pytest.FixtureRequest, scene_built: tuple[Any, str, bytes],
               tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Grid, str, bytes, dict]:
    """The village's grid built without a cache, and its cache entry (name, bytes)."""
    kwargs = GRID_MODES[request.param]
    scene = scene_built[0]
    folder = tmp_path_factory.mktemp("grid-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PADLC_NO_CACHE", "1")
        cold = build_grid(scene, CONFIG, **kwargs)
        mp.delenv("PADLC_NO_CACHE")
        mp.setenv("PADLC_CACHE", str(folder))
        build_grid(scene, CONFIG, **kwargs)
    (entry,) = (folder / "padlc" / "grids").glob("*.grid")
    assert entry.name.endswith(f"-{len(scene.objects)}.grid")
    return scene, cold, entry.name, entry.read_bytes(), kwargs


@pytest.fixture
def grid_entry(grid_built: tuple[Any, Grid, str, bytes, dict], tmp_path: Path,
               monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("PADLC_CACHE", str(tmp_path))
    monkeypatch.delenv("PADLC_NO_CACHE", raising=False)
    entry = tmp_path / "padlc" / "grids" / grid_built[2]
    entry.parent.mkdir(parents=True)
    entry.write_bytes(grid_built[3])
    return entry


def reload_grid(grid_built: tuple[Any, Grid, str, bytes, dict], entry: Path) -> None:
    scene, cold, _, good, kwargs = grid_built
    same_grid(cold, build_grid(scene, CONFIG, **kwargs))
    assert_regular(entry)
    assert entry.read_bytes() == good
    assert gridcache.load(entry) is not None


def test_grid_warm_build_is_a_hit(grid_built: tuple[Any, Grid, str, bytes, dict],
                                  grid_entry: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import padlc.scene.grid as grid_mod

    def no_build(*args: object, **kwargs: object) -> None:
        raise AssertionError("the grid was built although its entry is valid")

    monkeypatch.setattr(grid_mod, "_build_grid", no_build)
    same_grid(grid_built[1], build_grid(grid_built[0], CONFIG, **grid_built[4]))


@pytest.mark.parametrize("how", [*FILE_DAMAGE, *SPECIAL])
def test_grid_damaged_file_is_rebuilt(how: str, grid_built: tuple[Any, Grid, str, bytes, dict],
                                      grid_entry: Path,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    scene, cold, _, _, kwargs = grid_built
    with damaged(grid_entry, how):
        same_grid(cold, build_grid(scene, CONFIG, **kwargs))
    reload_grid(grid_built, grid_entry)


GRID_EDITS: dict[str, Callable[[dict[str, Any]], None]] = {
    "cell zero": _edit(lambda m: m.__setitem__("cell", 0.0)),
    "cell negative": _edit(lambda m: m.__setitem__("cell", -0.5)),
    "cell NaN": _edit(lambda m: m.__setitem__("cell", NAN)),
    "cell a string": _edit(lambda m: m.__setitem__("cell", "0.5")),
    "cell changed": _edit(lambda m: m.__setitem__("cell", 0.25)),
    "x0 infinite": _edit(lambda m: m.__setitem__("x0", INF)),
    "z0 a bool": _edit(lambda m: m.__setitem__("z0", False)),
    "shape one row more": _edit(lambda m: m["shape"].__setitem__(0, m["shape"][0] + 1)),
    "shape transposed": _edit(lambda m: m.__setitem__("shape", [m["shape"][1] * 2,
                                                                m["shape"][0] // 2])),
    "shape of three": _edit(lambda m: m["shape"].append(1)),
    "shape of floats": _edit(lambda m: m.__setitem__("shape", [float(v) for v in m["shape"]])),
    "shape zero": _edit(lambda m: m.__setitem__("shape", [0, m["shape"][1]])),
    "shape negative": _edit(lambda m: m.__setitem__("shape", [-m["shape"][0],
                                                              -m["shape"][1]])),
    "zero flags all set": _edit(lambda m: m.__setitem__("zero", [True] * 4)),
    "zero flags of three": _edit(lambda m: m["zero"].pop()),
    "zero flags numbers": _edit(lambda m: m.__setitem__("zero", [int(z) for z in m["zero"]])),
    "crc wrong": _edit(lambda m: m.__setitem__("crc", (m["crc"] + 1) % (1 << 32))),
    "crc negative": _edit(lambda m: m.__setitem__("crc", -1)),
    "crc dropped": _edit(lambda m: m.pop("crc")),
    "version unknown": _edit(lambda m: m.__setitem__("version", 99)),
    "key of another entry": _edit(lambda m: m.__setitem__("key", "0" * 64 + "-12")),
    "unknown key": _edit(lambda m: m.__setitem__("extra", None)),
}


@pytest.mark.parametrize("edit", list(GRID_EDITS))
def test_grid_edited_header_is_rebuilt(edit: str,
                                       grid_built: tuple[Any, Grid, str, bytes, dict],
                                       grid_entry: Path) -> None:
    raw = grid_entry.read_bytes()
    meta, _ = split(raw)
    GRID_EDITS[edit](meta)
    put(grid_entry, framed(raw, meta))
    assert gridcache.load(grid_entry) is None
    reload_grid(grid_built, grid_entry)


def _grid_arrays(meta: dict[str, Any], data: bytearray) -> dict[str, np.ndarray]:
    """Writable views of an entry's stored arrays."""
    h, w = meta["shape"]
    out, at = {}, 0
    for (name, dtype), z in zip(gridcache._ARRAYS, meta["zero"], strict=True):
        if z:
            continue
        n = h * w * dtype.itemsize
        out[name] = np.frombuffer(data, np.uint8, n, at).view(
            np.uint8 if name == "blocked" else dtype).reshape(h, w)
        at += n
    return out


def _grid_crc(meta: dict[str, Any], data: bytearray) -> int:
    return gridcache._crc(meta["x0"], meta["z0"], meta["cell"], *meta["shape"], meta["zero"],
                          [memoryview(data)])


def _array_edit(fn: Callable[[dict[str, np.ndarray], int], None],
                fix_crc: bool = True) -> Callable[[bytes, int], bytes]:
    def edit(raw: bytes, objects: int) -> bytes:
        meta, data = split(raw)
        buf = bytearray(data)
        fn(_grid_arrays(meta, buf), objects)
        if fix_crc:           # so that the array checks, not the CRC, must catch it
            meta["crc"] = _grid_crc(meta, buf)
        return framed(raw, meta, bytes(buf))
    return edit


def _free_cell(a: dict[str, np.ndarray]) -> tuple[int, int]:
    r, c = np.argwhere(a["blocked"] == 0)[0]
    return int(r), int(c)


def _blocked_cell(a: dict[str, np.ndarray]) -> tuple[int, int]:
    r, c = np.argwhere(a["blocked"] == 1)[0]
    return int(r), int(c)


ARRAY_EDITS: dict[str, Callable[[bytes, int], bytes]] = {
    "blocked 2": _array_edit(lambda a, n: a["blocked"].__setitem__(_free_cell(a), 2)),
    "owner past the objects": _array_edit(
        lambda a, n: a["owner"].__setitem__(_blocked_cell(a), n)),
    "owner -3": _array_edit(lambda a, n: a["owner"].__setitem__(_blocked_cell(a), -3)),
    "owner on a free cell": _array_edit(lambda a, n: a["owner"].__setitem__(_free_cell(a), 0)),
    "clearance NaN": _array_edit(lambda a, n: a["clearance"].__setitem__(_free_cell(a), NAN)),
    "clearance negative": _array_edit(
        lambda a, n: a["clearance"].__setitem__(_free_cell(a), -1.0)),
    "clearance beyond the grid": _array_edit(
        lambda a, n: a["clearance"].__setitem__(_free_cell(a), 1e9)),
    "clearance 0 on a free cell": _array_edit(
        lambda a, n: a["clearance"].__setitem__(_free_cell(a), 0.0)),
    "clearance on a blocked cell": _array_edit(
        lambda a, n: a["clearance"].__setitem__(_blocked_cell(a), 3.0)),
    "unblocked without clearance": _array_edit(
        lambda a, n: a["blocked"].__setitem__(_blocked_cell(a), 0)),
    "clearance changed, crc as it was": _array_edit(
        lambda a, n: a["clearance"].__setitem__(_free_cell(a), 7.0), fix_crc=False),
    "owner changed, crc as it was": _array_edit(
        lambda a, n: a["owner"].__setitem__(_blocked_cell(a), 0), fix_crc=False),
}


@pytest.mark.parametrize("edit", list(ARRAY_EDITS))
def test_grid_edited_arrays_are_rebuilt(edit: str,
                                        grid_built: tuple[Any, Grid, str, bytes, dict],
                                        grid_entry: Path) -> None:
    raw = grid_entry.read_bytes()
    put(grid_entry, ARRAY_EDITS[edit](raw, len(grid_built[0].objects)))
    assert gridcache.load(grid_entry) is None
    reload_grid(grid_built, grid_entry)


def test_grid_ground_nan_is_rebuilt(grid_built: tuple[Any, Grid, str, bytes, dict],
                                    grid_entry: Path) -> None:
    raw = grid_entry.read_bytes()
    meta, data = split(raw)
    if meta["zero"][2]:              # a flat ground is not stored: store one
        pytest.skip("ground not stored in this entry")
    buf = bytearray(data)
    _grid_arrays(meta, buf)["ground"][0, 0] = NAN
    meta["crc"] = _grid_crc(meta, buf)
    put(grid_entry, framed(raw, meta, bytes(buf)))
    assert gridcache.load(grid_entry) is None
    reload_grid(grid_built, grid_entry)


def test_grid_entry_of_another_key_is_a_miss(grid_built: tuple[Any, Grid, str, bytes, dict],
                                             grid_entry: Path) -> None:
    n = len(grid_built[0].objects)
    key = grid_entry.name.removesuffix(f"-{n}.grid")
    for name in (f"{'0' * 64}-{n}.grid", f"{key}-{n + 1}.grid", f"{key}-x.grid",
                 f"{key}--{n}.grid", f"{key}.grid", "nokey.grid"):
        other = grid_entry.with_name(name)
        shutil.copyfile(grid_entry, other)
        assert gridcache.load(other) is None
    assert gridcache.load(grid_entry) is not None


@LARGE_REPR
@FLIPS
@given(flips=FLIP_SET)
def test_grid_flipped_bytes_are_a_miss(grid_built: tuple[Any, Grid, str, bytes, dict],
                                       tmp_path: Path, flips: list[tuple[int, int]]) -> None:
    raw = flipped(grid_built[3], flips)
    entry = tmp_path / grid_built[2]
    put(entry, bytes(raw))
    assert (gridcache.load(entry) is None) == (bytes(raw) != grid_built[3])


# the whole-database cache and the per-clip cache --------------------------------------------

def same_db(a: ClipDatabase, b: ClipDatabase) -> None:
    assert a.folder == b.folder and a.fps == b.fps
    assert a.skeleton.same_as(b.skeleton, tol=0.0)
    assert a.skeleton.end_sites == b.skeleton.end_sites
    assert (a.aliases, a.warnings, a.roles, a.measured_height, a.skipped) == \
        (b.aliases, b.warnings, b.roles, b.measured_height, b.skipped)
    assert len(a.clips) == len(b.clips)
    for x, y in zip(a.clips, b.clips, strict=True):
        assert (x.name, x.action, x.source, x.speed, x.info, x.motion.fps) == \
            (y.name, y.action, y.source, y.speed, y.info, y.motion.fps)
        assert x.motion.skeleton.same_as(y.motion.skeleton, tol=0.0)
        for u, v in ((x.motion.trans, y.motion.trans), (x.motion.rot, y.motion.rot),
                     (x.pos, y.pos)):
            assert u.dtype == v.dtype and np.array_equal(u, v)


@pytest.fixture(scope="module")
def db_built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, ClipDatabase, Path]:
    """Two real clips and a bad one (a warning), loaded without a cache, and a cache
    folder holding their entries."""
    if not CMU.is_dir():
        pytest.skip(f"no CMU clips at {CMU}")
    root = tmp_path_factory.mktemp("db")
    for name in CLIPS:
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(CMU / f"{name}.bvh", root / f"{name}.bvh")
    (root / "bad").mkdir()
    (root / "bad" / "broken.bvh").write_text("HIERARCHY\nnot a skeleton\n")
    folder = tmp_path_factory.mktemp("db-cache")
    with pytest.MonkeyPatch.context() as mp:
        cold = load_database(root, cache=False)
        mp.setenv("PADLC_CACHE", str(folder))
        mp.delenv("PADLC_NO_CACHE", raising=False)
        load_database(root)
    assert cold.warnings and len(cold.clips) == len(CLIPS)
    return root, cold, folder


@pytest.fixture
def db_cache(db_built: tuple[Path, ClipDatabase, Path], tmp_path: Path,
             monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "cache"
    shutil.copytree(db_built[2], folder)
    monkeypatch.setenv("PADLC_CACHE", str(folder))
    monkeypatch.delenv("PADLC_NO_CACHE", raising=False)
    return folder / "padlc"


def _whole(db_cache: Path) -> Path:
    (entry,) = (db_cache / "databases").glob("*.db")
    return entry


def _db_load(entry: Path, root: Path) -> Any:
    return dbcache.load(entry, str(root), database.ClipDatabase, database.Clip,
                        database.ClipInfo.from_json)


def reload_db(db_built: tuple[Path, ClipDatabase, Path], db_cache: Path,
              good: bytes | None = None) -> None:
    root, cold, _ = db_built
    same_db(cold, load_database(root))
    entry = _whole(db_cache)
    assert_regular(entry)
    if good is not None:
        assert entry.read_bytes() == good
    hit = _db_load(entry, root)
    assert hit is not None
    same_db(cold, hit)
    for clip in (db_cache / "clips").glob("*.npz"):
        assert_regular(clip)
        assert database._read_cache(clip) is not None, clip


def test_db_warm_load_is_a_hit(db_built: tuple[Path, ClipDatabase, Path], db_cache: Path,
                               monkeypatch: pytest.MonkeyPatch) -> None:
    def no_load(*args: object, **kwargs: object) -> None:
        raise AssertionError("the database was loaded although its entry is valid")

    monkeypatch.setattr(database, "_load", no_load)
    same_db(db_built[1], load_database(db_built[0]))


def test_clip_warm_load_is_a_hit(db_built: tuple[Path, ClipDatabase, Path], db_cache: Path,
                                 monkeypatch: pytest.MonkeyPatch) -> None:
    _whole(db_cache).unlink()
    real = database._canonical

    def no_parse(data: bytes, *args: Any) -> Any:
        if b"not a skeleton" in data:            # the bad clip: never cached
            return real(data, *args)
        raise AssertionError("a clip was parsed although its entry is valid")

    monkeypatch.setattr(database, "_canonical", no_parse)
    same_db(db_built[1], load_database(db_built[0]))


@pytest.mark.parametrize("how", [*FILE_DAMAGE, *SPECIAL])
def test_db_damaged_file_is_rebuilt(how: str, db_built: tuple[Path, ClipDatabase, Path],
                                    db_cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    entry = _whole(db_cache)
    good = entry.read_bytes()
    with damaged(entry, how):
        same_db(db_built[1], load_database(db_built[0]))
    reload_db(db_built, db_cache, good)


def _clip(meta: dict[str, Any], i: int = 0) -> dict[str, Any]:
    c: dict[str, Any] = meta["clips"][i]
    return c


def _info_edit(i: int, value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(meta: dict[str, Any]) -> None:
        v = json.loads(_clip(meta)["info"])
        v[i] = value
        _clip(meta)["info"] = json.dumps(v)
    return edit


def _ghost_head(info: str) -> str:
    """A ClipInfo's JSON with the head joint renamed to one the skeleton has not."""
    v = json.loads(info)
    v[4] = [[r, "ghost" if r == "head" else j] for r, j in v[4]]
    return json.dumps(v)


DB_EDITS: dict[str, Callable[[dict[str, Any]], None]] = {
    "version unknown": _edit(lambda m: m.__setitem__("version", 99)),
    "key of another entry": _edit(lambda m: m.__setitem__("key", "0" * 64)),
    "key dropped": _edit(lambda m: m.pop("key")),
    "unknown key": _edit(lambda m: m.__setitem__("extra", [])),
    "fps NaN": _edit(lambda m: m.__setitem__("fps", NAN)),
    "fps zero": _edit(lambda m: m.__setitem__("fps", 0.0)),
    "fps huge": _edit(lambda m: m.__setitem__("fps", 1e9)),
    "fps a string": _edit(lambda m: m.__setitem__("fps", "120")),
    "bytes one more": _edit(lambda m: m.__setitem__("bytes", m["bytes"] + 8)),
    "bytes negative": _edit(lambda m: m.__setitem__("bytes", -8)),
    "height NaN": _edit(lambda m: m.__setitem__("height", NAN)),
    "height negative": _edit(lambda m: m.__setitem__("height", -1.0)),
    "no clips": _edit(lambda m: m.__setitem__("clips", [])),
    "clip frames one more": _edit(lambda m: _clip(m).__setitem__("frames", _clip(m)["frames"] + 1)),
    "clip frames one less": _edit(lambda m: _clip(m).__setitem__("frames",
                                                                 _clip(m)["frames"] - 1)),
    "clip frames zero": _edit(lambda m: _clip(m).__setitem__("frames", 0)),
    "clip frames a float": _edit(lambda m: _clip(m).__setitem__("frames",
                                                                float(_clip(m)["frames"]))),
    "clip at shifted": _edit(lambda m: _clip(m, 1).__setitem__("at", _clip(m, 1)["at"] + 8)),
    "clip at negative": _edit(lambda m: _clip(m).__setitem__("at", -80)),
    "clips swapped": _edit(lambda m: m["clips"].reverse()),
    "clip fps 10% off": _edit(lambda m: _clip(m).__setitem__("fps", _clip(m)["fps"] * 1.1)),
    "clip speed negative": _edit(lambda m: _clip(m).__setitem__("speed", -1.0)),
    "clip speed not the info's": _edit(lambda m: _clip(m).__setitem__(
        "speed", _clip(m)["speed"] + 1.0)),
    "clip name a number": _edit(lambda m: _clip(m).__setitem__("name", 3)),
    "clip action dropped": _edit(lambda m: _clip(m).pop("action")),
    "clip info not JSON": _edit(lambda m: _clip(m).__setitem__("info", "[1, 2")),
    "clip info too short": _edit(lambda m: _clip(m).__setitem__(
        "info", json.dumps(json.loads(_clip(m)["info"])[:11]))),
    "clip info of the 12-field format": _edit(lambda m: _clip(m).__setitem__(
        "info", json.dumps(json.loads(_clip(m)["info"])[:12]))),
    "clip info a list": _edit(lambda m: _clip(m).__setitem__("info", [])),
    "info up axis w": _info_edit(0, "w"),
    "info role joint unknown": _edit(lambda m: _clip(m).__setitem__("info", _ghost_head(
        _clip(m)["info"]))),
    "info roles unknown": _info_edit(4, [["tail", "hip"]]),
    "info how unknown": _info_edit(5, [["root", "guessed"]]),
    "info units furlongs": _info_edit(7, "furlong"),
    "info scale zero": _info_edit(8, 0.0),
    "info height NaN": _info_edit(9, NAN),
    "info floor grade negative": _info_edit(12, -0.1),
    "info floor grade NaN": _info_edit(12, NAN),
    "info floor grade a string": _info_edit(12, "0.02"),
    "skeleton names numbers": _edit(lambda m: m["skeleton"].__setitem__(
        "names", list(range(len(m["skeleton"]["names"]))))),
    "skeleton one name less": _edit(lambda m: m["skeleton"]["names"].pop()),
    "parent after its child": _edit(lambda m: m["skeleton"]["parents"].__setitem__(
        1, len(m["skeleton"]["parents"]) - 1)),
    "parent out of range": _edit(lambda m: m["skeleton"]["parents"].__setitem__(2, 999)),
    "two roots": _edit(lambda m: m["skeleton"]["parents"].__setitem__(3, -1)),
    "root with a parent": _edit(lambda m: m["skeleton"]["parents"].__setitem__(0, 0)),
    "offset NaN": _edit(lambda m: m["skeleton"]["offsets"][1].__setitem__(0, NAN)),
    "offset of two": _edit(lambda m: m["skeleton"]["offsets"][1].pop()),
    "channel unknown": _edit(lambda m: m["skeleton"]["channels"][0].__setitem__(
        0, "Wrotation")),
    "end site of two": _edit(lambda m: m["skeleton"]["ends"].__setitem__(
        next(i for i, e in enumerate(m["skeleton"]["ends"]) if e is not None), [1.0, 2.0])),
    "end site infinite": _edit(lambda m: m["skeleton"]["ends"].__setitem__(0, [INF, 0, 0])),
    "role index out of range": _edit(lambda m: m["roles"].__setitem__(1, 999)),
    "role index -2": _edit(lambda m: m["roles"][3].__setitem__(0, -2)),
    "roles of five": _edit(lambda m: m["roles"].pop()),
    "role how unknown": _edit(lambda m: m["roles"][5].__setitem__(0, ["hips", "magic"])),
    "warning severity fatal": _edit(lambda m: m["warnings"][0].__setitem__(0, "fatal")),
    "warning line zero": _edit(lambda m: m["warnings"][0].__setitem__(4, 0)),
    "warning message a number": _edit(lambda m: m["warnings"][0].__setitem__(1, 5)),
    "skipped not pairs": _edit(lambda m: m.__setitem__("skipped", [["only one"]])),
    "aliases not pairs": _edit(lambda m: m.__setitem__("aliases", [["walk", 1]])),
}


@needs_cmu
@pytest.mark.parametrize("edit", list(DB_EDITS))
def test_db_edited_header_is_rebuilt(edit: str, db_built: tuple[Path, ClipDatabase, Path],
                                     db_cache: Path) -> None:
    entry = _whole(db_cache)
    good = entry.read_bytes()
    meta, _ = split(good)
    DB_EDITS[edit](meta)
    put(entry, framed(good, meta))
    assert _db_load(entry, db_built[0]) is None
    reload_db(db_built, db_cache, good)


@needs_cmu
def test_db_header_edited_by_hand_is_rebuilt(db_built: tuple[Path, ClipDatabase, Path],
                                             db_cache: Path) -> None:
    entry = _whole(db_cache)
    good = entry.read_bytes()
    at = good.index(b'"fps":') + 6
    put(entry, good[:at] + b"9" + good[at + 1:])          # the CRC as it was
    reload_db(db_built, db_cache, good)


@needs_cmu
@LARGE_REPR
@FLIPS
@given(flips=FLIP_SET)
def test_db_flipped_header_bytes_are_a_miss(db_built: tuple[Path, ClipDatabase, Path],
                                            tmp_path: Path, flips: list[tuple[int, int]]) -> None:
    """Flips in the head, the JSON or the padding (the clips' arrays are mapped, not
    read, and not checked: see ``motion/dbcache.py``)."""
    (entry,) = (db_built[2] / "padlc" / "databases").glob("*.db")
    good = entry.read_bytes()
    _, n, _ = HEAD.unpack_from(good)
    raw = flipped(good, flips, data_start(n))
    target = tmp_path / entry.name
    put(target, bytes(raw))
    got = _db_load(target, db_built[0])
    assert (got is None) == (bytes(raw) != good)


# the per-clip cache (.npz) ------------------------------------------------------------------

def _clip_entries(db_cache: Path) -> list[Path]:
    return sorted((db_cache / "clips").glob("*.npz"))


def _npz(arrays: dict[str, np.ndarray], compressed: bool = False) -> bytes:
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **arrays)
    return buf.getvalue()


def _arrays_of(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _set(name: str, fn: Callable[[np.ndarray], np.ndarray]
         ) -> Callable[[dict[str, np.ndarray]], None]:
    def edit(a: dict[str, np.ndarray]) -> None:
        a[name] = fn(a[name].copy())
    return edit


def _at(index: Any, value: Any) -> Callable[[np.ndarray], np.ndarray]:
    def fn(x: np.ndarray) -> np.ndarray:
        x[index] = value
        return x
    return fn


def _info(i: int, value: Any) -> Callable[[np.ndarray], np.ndarray]:
    def fn(x: np.ndarray) -> np.ndarray:
        v = json.loads(str(x))
        v[i] = value
        return np.array(json.dumps(v))
    return fn


CLIP_EDITS: dict[str, Callable[[dict[str, np.ndarray]], None]] = {
    "version unknown": _set("version", lambda x: np.int64(99)),
    "version a float": _set("version", lambda x: x.astype(np.float64)),
    "key of another entry": _set("key", lambda x: np.array("0" * 64)),
    "names numbers": _set("names", lambda x: np.arange(len(x))),
    "names one less": _set("names", lambda x: x[:-1]),
    "parents int32": _set("parents", lambda x: x.astype(np.int32)),
    "parents big-endian": _set("parents", lambda x: x.astype(">i8")),
    "parent after its child": _set("parents", _at(1, 5)),
    "parent out of range": _set("parents", _at(2, -7)),
    "parents one more": _set("parents", lambda x: np.append(x, 0)),
    "offsets NaN": _set("offsets", _at((1, 0), np.nan)),
    "offsets transposed": _set("offsets", lambda x: np.ascontiguousarray(x.T)),
    "offsets Fortran order": _set("offsets", lambda x: np.asfortranarray(x)),
    "channel unknown": _set("channels", _at(0, "Xposition Wrotation")),
    "end site half NaN": _set("ends", lambda x: _at((int(np.argwhere(
        np.isnan(x).all(axis=1))[0, 0]), 0), 1.0)(x)),
    "fps zero": _set("fps", lambda x: np.float64(0.0)),
    "fps NaN": _set("fps", lambda x: np.float64(np.nan)),
    "fps huge": _set("fps", lambda x: np.float64(1e12)),
    "trans one joint more": _set("trans", lambda x: np.concatenate([x, x[:, :1]], axis=1)),
    "trans float32": _set("trans", lambda x: x.astype(np.float32)),
    "trans NaN": _set("trans", _at((3, 0, 1), np.nan)),
    "rot not unit": _set("rot", _at((2, 1, 0), 2.0)),
    "rot a frame less": _set("rot", lambda x: x[:-1]),
    "pos infinite": _set("pos", _at((0, 0, 0), np.inf)),
    "pos flat": _set("pos", lambda x: x.reshape(-1)),
    "no frames": lambda a: a.update(trans=a["trans"][:0], rot=a["rot"][:0], pos=a["pos"][:0]),
    "info not JSON": _set("info", lambda x: np.array("[1, 2")),
    "info of eleven": _set("info", lambda x: np.array(json.dumps(json.loads(str(x))[:11]))),
    "info flag a string": _set("info", _info(1, "false")),
    "info height a string": _set("info", _info(9, "170")),
    "info role joint unknown": _set("info", lambda x: np.array(_ghost_head(str(x)))),
    "info up w": _set("info", _info(0, "w")),
    "member dropped": lambda a: a.pop("pos"),
    "member added": lambda a: a.update(extra=np.zeros(3)),
}


@needs_cmu
@pytest.mark.parametrize("edit", list(CLIP_EDITS))
def test_clip_edited_entry_is_rebuilt(edit: str, db_built: tuple[Path, ClipDatabase, Path],
                                      db_cache: Path) -> None:
    _whole(db_cache).unlink()                  # the per-clip entries are what is read
    entry = _clip_entries(db_cache)[0]
    arrays = _arrays_of(entry)
    CLIP_EDITS[edit](arrays)
    put(entry, _npz(arrays))
    assert database._read_cache(entry) is None
    reload_db(db_built, db_cache)


def _forged_shape(raw: bytes) -> bytes:
    """The entry with its ``pos`` member's .npy header claiming 10^15 frames."""
    import zipfile

    src = zipfile.ZipFile(io.BytesIO(raw))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "pos.npy":
                f = io.BytesIO(data)
                np.lib.format.read_magic(f)
                shape, _, _ = np.lib.format.read_array_header_1_0(f)
                head = io.BytesIO()
                head.write(np.lib.format.magic(1, 0))
                np.lib.format.write_array_header_1_0(
                    head, {"descr": "<f8", "fortran_order": False,
                           "shape": (10 ** 15, *shape[1:])})
                data = head.getvalue() + data[f.tell():]
            dst.writestr(info, data)
    return out.getvalue()


CLIP_FILES: dict[str, Callable[[bytes, dict[str, np.ndarray]], bytes]] = {
    "compressed": lambda raw, a: _npz(a, compressed=True),
    "an object array (a pickle)": lambda raw, a: _npz({**a, "info": np.array([{"up": "y"}],
                                                                             dtype=object)}),
    "a shape of 10^15 frames": lambda raw, a: _forged_shape(raw),
    "a flipped data byte": lambda raw, a: raw[:len(raw) // 2] + bytes([raw[len(raw) // 2] ^ 1])
    + raw[len(raw) // 2 + 1:],
    "a single .npy": lambda raw, a: (lambda b: (np.save(b, a["pos"]), b.getvalue())[1])(
        io.BytesIO()),
}


@needs_cmu
@pytest.mark.parametrize("how", [*CLIP_FILES, *FILE_DAMAGE, *SPECIAL])
def test_clip_damaged_file_is_rebuilt(how: str, db_built: tuple[Path, ClipDatabase, Path],
                                      db_cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _whole(db_cache).unlink()
    entry = _clip_entries(db_cache)[-1]
    if how in CLIP_FILES:
        put(entry, CLIP_FILES[how](entry.read_bytes(), _arrays_of(entry)))
        assert database._read_cache(entry) is None
    else:
        with damaged(entry, how):
            same_db(db_built[1], load_database(db_built[0]))
        _whole(db_cache).unlink()
    reload_db(db_built, db_cache)


@needs_cmu
@LARGE_REPR
@FLIPS
@given(flips=FLIP_SET)
@example(flips=[(4036, 8)])     # into an array's header: numpy's parser raised SyntaxError
def test_clip_flipped_bytes_never_change_the_clip(db_built: tuple[Path, ClipDatabase, Path],
                                                  tmp_path: Path, flips: list[tuple[int, int]]) -> None:
    """A flipped byte of a clip entry is a miss (the zip's CRC-32 covers the arrays and
    their headers) or lands where it changes nothing (a zip timestamp)."""
    entry = sorted((db_built[2] / "padlc" / "clips").glob("*.npz"))[0]
    good = entry.read_bytes()
    ref = database._read_cache(entry)
    assert ref is not None
    raw = flipped(good, flips)
    target = tmp_path / entry.name
    put(target, bytes(raw))
    got = database._read_cache(target)
    if got is not None:
        assert got.info == ref.info and got.motion.fps == ref.motion.fps
        assert got.motion.skeleton.same_as(ref.motion.skeleton, tol=0.0)
        assert got.motion.skeleton.end_sites == ref.motion.skeleton.end_sites
        for u, v in ((got.motion.trans, ref.motion.trans), (got.motion.rot, ref.motion.rot),
                     (got.pos, ref.pos)):
            assert np.array_equal(u, v)


# end to end: the same PCAL bytes -------------------------------------------------------------

def test_compile_with_damaged_caches_gives_the_uncached_pcal(tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch
                                                             ) -> None:
    """``padlc village.padl`` (cells small enough for the grid to be cached): its PCAL
    with every entry edited (a kind "decor", a grid cell NaN) equals the PCAL of a run
    without a cache, and the entries are written anew."""
    monkeypatch.chdir(EXAMPLES)
    monkeypatch.setenv("PADLC_CACHE", str(tmp_path / "cache"))
    runner = CliRunner()

    def compile_(name: str) -> bytes:
        mesh._MEMO.clear()
        out = tmp_path / f"{name}.pcal"
        r = runner.invoke(cli, ["village.padl", "-o", str(out), "--cell", "0.3"])
        assert r.exit_code == 0, r.output
        return out.read_bytes()

    monkeypatch.setenv("PADLC_NO_CACHE", "1")
    uncached = compile_("uncached")
    monkeypatch.delenv("PADLC_NO_CACHE")
    assert compile_("cold") == uncached
    folder = tmp_path / "cache" / "padlc"
    (scene,) = (folder / "scenes").glob("*.scene")
    grids = sorted((folder / "grids").glob("*.grid"))
    assert grids
    good = {p: p.read_bytes() for p in [scene, *grids]}
    meta, _ = split(good[scene])
    for o in meta["objects"]:
        if o["kind"] == "obstacle":
            o["kind"] = "decor"
    put(scene, framed(good[scene], meta))
    for g in grids:
        meta, _ = split(good[g])
        meta["cell"] = NAN
        put(g, framed(good[g], meta))
    assert compile_("damaged") == uncached
    for p, data in good.items():
        assert p.read_bytes() == data
    assert compile_("warm") == uncached


def test_a_copied_entry_is_not_read_for_another_scene(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """One scene's entry copied under another scene's key: a miss (its key is inside)."""
    monkeypatch.setenv("PADLC_CACHE", str(tmp_path))
    mesh._MEMO.clear()
    village = load_scene(VILLAGE)
    mesh._MEMO.clear()
    courtyard = load_scene(EXAMPLES / "courtyard.glb")
    (a, b) = sorted((tmp_path / "padlc" / "scenes").glob("*.scene"),
                    key=lambda p: p.stat().st_mtime_ns)
    put(b, a.read_bytes())                     # courtyard's entry now holds the village
    mesh._MEMO.clear()
    same_scene(courtyard, load_scene(EXAMPLES / "courtyard.glb"))
    mesh._MEMO.clear()
    same_scene(village, load_scene(VILLAGE))
    mesh._MEMO.clear()


def test_nan_and_huge_numbers_in_json_fields_never_raise() -> None:
    """The field checks themselves: NaN, infinities, huge integers and bools fail
    as numbers, and nothing but :class:`Bad` comes out of them."""
    from padlc import cachecheck as cc

    for v in (NAN, INF, -INF, 10 ** 400, True, "1", None, [1.0]):
        with pytest.raises(cc.Bad):
            cc.num(v)
    assert cc.num(3) == 3.0 and cc.whole(3, 0, 5) == 3
    for v in (3.0, True, -1, 6, "3"):
        with pytest.raises(cc.Bad):
            cc.whole(v, 0, 5)
    with pytest.raises(cc.Bad):
        cc.record({"a": 1}, frozenset({"a", "b"}))
    with pytest.raises(cc.Bad):
        cc.pairs([["a", "b"], ["c"]])
    assert cc.pairs([["a", "b"]]) == (("a", "b"),)
