"""The BVH clip database and the motion graph built on it.

Real CMU clips are read from ../shared/mocap/cmu and copied (a few) into
tmp_path, never into the repository; the tests that need them are skipped
when the folder is missing.  PADLC_CACHE always points into tmp_path.
"""

from __future__ import annotations

import gc
import math
import os
import shutil
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

import padlc.motion.database as database
import padlc.motion.graph as graph_mod
from padlc.errors import PadlcError
from padlc.motion.bvh import BvhError, parse_bvh
from padlc.motion.database import (
    ClipDatabase,
    MotionError,
    facing,
    hip_pair,
    lateral_pairs,
    load_database,
)
from padlc.motion.graph import build_graph, cost_matrix, windows
from padlc.motion.skeleton import Motion, qrot, world_transforms

CMU = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "cmu"
needs_cmu = pytest.mark.skipif(not CMU.is_dir(), reason=f"no CMU clips at {CMU}")

#: the small folder database: sub-folder = action
CLIPS = {"walk": ("02_01", "07_01", "08_01"), "run": ("09_01", "09_02"), "jump": ("13_39",)}
NAMES = [f"{a}/{s}" for a, stems in CLIPS.items() for s in stems]


@pytest.fixture(autouse=True)
def _cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Every test writes its clip cache under tmp_path, never to the home folder."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("PADLC_CACHE", str(cache))
    return cache


def _copy(folder: Path, names: list[str] | tuple[str, ...]) -> Path:
    for name in names:
        dst = folder / f"{name}.bvh"
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(CMU / f"{name}.bvh", dst)
    return folder


@pytest.fixture(scope="module")
def folder_db(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ClipDatabase]:
    if not CMU.is_dir():
        pytest.skip(f"no CMU clips at {CMU}")
    root = tmp_path_factory.mktemp("db")
    _copy(root, NAMES)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PADLC_CACHE", str(tmp_path_factory.mktemp("cache")))
        yield load_database(root)


def _synthetic_bvh(frames: int = 40, speed: float = 1.0, phase: float = 0.0) -> str:
    """A tiny walking biped (hip, two legs, chest): no CMU data needed."""
    head = """HIERARCHY
ROOT hip
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT lThigh
  {
    OFFSET 5 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT lShin
    {
      OFFSET 0 -20 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 -20 0
      }
    }
  }
  JOINT rThigh
  {
    OFFSET -5 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT rShin
    {
      OFFSET 0 -20 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 -20 0
      }
    }
  }
  JOINT chest
  {
    OFFSET 0 20 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
MOTION
"""
    rows = []
    for f in range(frames):
        a = 25.0 * math.sin(phase + f * 0.3)
        vals = [0.0, 40.0, speed * f, 0.0, 0.0, 0.0,
                0.0, a, 0.0, 0.0, max(-a, 0.0), 0.0,
                0.0, -a, 0.0, 0.0, max(a, 0.0), 0.0,
                0.0, 2.0, 0.0]
        rows.append(" ".join(f"{v:.6f}" for v in vals))
    return head + f"Frames: {frames}\nFrame Time: 0.0333333\n" + "\n".join(rows) + "\n"


def _angle_deg(q: np.ndarray) -> float:
    """Rotation angle of a unit quaternion (w, x, y, z), degrees."""
    return math.degrees(2 * math.acos(min(abs(float(q[0])), 1.0)))


# the skeleton's geometry -------------------------------------------------------------

def test_lateral_pairs_know_the_usual_side_markers() -> None:
    names = ("hip", "lThigh", "rThigh", "LeftUpLeg", "RightUpLeg", "hand.L", "hand.R",
             "foot_l", "foot_r", "leftEye", "rightEye", "lower", "rower", "spine")
    got = {(names[a], names[b]) for a, b in lateral_pairs(names)}
    assert got == {("lThigh", "rThigh"), ("LeftUpLeg", "RightUpLeg"), ("hand.L", "hand.R"),
                   ("foot_l", "foot_r"), ("leftEye", "rightEye")}


@needs_cmu
def test_hip_pair_of_the_cmu_skeleton_is_the_buttocks(folder_db: ClipDatabase) -> None:
    pair = hip_pair(folder_db.skeleton)
    assert pair is not None
    assert (folder_db.skeleton.names[pair[0]], folder_db.skeleton.names[pair[1]]) == \
        ("lButtock", "rButtock")


# a folder database -------------------------------------------------------------------

@needs_cmu
def test_folder_database_has_one_action_per_sub_folder(folder_db: ClipDatabase) -> None:
    assert folder_db.actions() == ("jump", "run", "walk")
    for action, stems in CLIPS.items():
        assert len(folder_db.indices(action)) == len(stems)
        assert sorted(folder_db.clips[int(i)].name for i in folder_db.indices(action)) == \
            sorted(f"{action}/{s}" for s in stems)
    assert folder_db.warnings == ()
    assert folder_db.fps == pytest.approx(120.0, rel=1e-3)
    assert folder_db.resolve("walk") == "walk"
    assert folder_db.resolve("wave") is None


def _lowest(m: Motion) -> np.ndarray:
    """(F,) the lowest point of each frame, End Sites included (toe tips touch
    the floor, not the ankle joints)."""
    wq, wp = world_transforms(m.skeleton, m.trans, m.rot)
    pts = [wp[..., 1]]
    for j, e in enumerate(m.skeleton.end_sites):
        if e is not None:
            pts.append((wp[:, j] + qrot(wq[:, j], np.asarray(e, float)[None]))[:, 1:2])
    return np.concatenate(pts, axis=1).min(axis=1)


def _assert_on_floor(m: Motion, height: float) -> None:
    """The floor is where the feet stand: the clip's low frames are at y = 0
    within 1% of height, and nothing goes more than 3% below it."""
    low = _lowest(m)
    assert abs(float(np.percentile(low, 5))) < 0.01 * height
    assert float(low.min()) > -0.03 * height


@needs_cmu
@pytest.mark.parametrize("name", NAMES)
def test_every_clip_is_normalised(folder_db: ClipDatabase, name: str) -> None:
    clip = next(c for c in folder_db.clips if c.name == name)
    root = clip.motion.root
    assert root[0, 0] == pytest.approx(0.0, abs=1e-9)
    assert root[0, 2] == pytest.approx(0.0, abs=1e-9)
    head = facing(folder_db.skeleton, clip.pos[:1], clip.motion.rot[:1])
    assert head[0] == pytest.approx(0.0, abs=1e-6)
    _assert_on_floor(clip.motion, folder_db.height)
    # pos is the normalised motion's own forward kinematics
    np.testing.assert_allclose(clip.pos, clip.motion.positions(), atol=1e-9)
    assert clip.speed > 0


# Fast runs were the hard case: their own speed used to hide the lead-in when
# steps were measured with the root's travel included (now relative to the root).


@needs_cmu
@pytest.mark.parametrize("name", [
    n for n in NAMES])
def test_cmu_t_pose_lead_in_is_dropped(folder_db: ClipDatabase, name: str) -> None:
    raw = parse_bvh((CMU / f"{name}.bvh").read_text(encoding="utf-8"), name)
    skel = raw.skeleton
    lh, rh = skel.index("lHand"), skel.index("rHand")
    raw_pos = raw.positions()
    # the precondition: the file's frame 0 is the T-pose (no root rotation, arms spread)
    assert _angle_deg(raw.rot[0, 0]) < 1e-6
    tpose_span = float(np.linalg.norm(raw_pos[0, lh] - raw_pos[0, rh]))

    clip = next(c for c in folder_db.clips if c.name == name)
    assert clip.frames < raw.frames
    assert _angle_deg(clip.motion.rot[0, 0]) > 1.0
    span = float(np.linalg.norm(clip.pos[0, lh] - clip.pos[0, rh]))
    assert span < 0.5 * tpose_span, (span, tpose_span)
    # what is left is the file's tail, untouched apart from the root
    drop = raw.frames - clip.frames
    np.testing.assert_allclose(clip.motion.rot[:, 1:], raw.rot[drop:, 1:], atol=1e-12)


# clips.toml ---------------------------------------------------------------------------

def _index(folder: Path, body: str) -> None:
    (folder / "clips.toml").write_text(body, encoding="utf-8")


@needs_cmu
def test_index_cuts_named_clips_out_of_one_take(tmp_path: Path) -> None:
    root = _copy(tmp_path / "db", ["walk/02_01", "run/09_02"])   # run/09_02 is not listed
    _index(root, """
[[clip]]
file = "walk/02_01.bvh"
action = "walk"
frames = [10, 150]

[[clip]]
file = "walk/02_01.bvh"
action = "reach"
name = "arms"
frames = [151, 300]

[aliases]
wave = "reach"
idle = "sit"
""")
    db = load_database(root)
    assert db.warnings == ()
    assert db.actions() == ("reach", "walk")
    assert [c.name for c in db.clips] == ["walk/02_01@10-150", "arms"]
    assert [c.frames for c in db.clips] == [141, 150]
    assert db.resolve("wave") == "reach"
    assert db.resolve("reach") == "reach"
    assert db.resolve("walk") == "walk"
    assert db.resolve("idle") is None          # an alias to an action the database lacks
    assert db.resolve("run") is None           # files the index does not list are not clips
    raw = parse_bvh((root / "walk" / "02_01.bvh").read_text(encoding="utf-8"))
    np.testing.assert_allclose(db.clips[0].motion.rot[:, 1:], raw.rot[10:151, 1:], atol=1e-12)
    np.testing.assert_allclose(db.clips[1].motion.rot[:, 1:], raw.rot[151:301, 1:], atol=1e-12)
    for c in db.clips:                          # a cut clip is normalised like any other
        assert np.allclose(c.motion.root[0, [0, 2]], 0.0, atol=1e-9)
        _assert_on_floor(c.motion, db.height)


@needs_cmu
@pytest.mark.parametrize("frames", ["[200, 9999]", "[150, 100]", "[-1, 20]"])
def test_index_entry_with_a_bad_frame_range_is_an_error(tmp_path: Path, frames: str) -> None:
    root = _copy(tmp_path / "db", ["walk/02_01"])
    _index(root, f"""
[[clip]]
file = "walk/02_01.bvh"
action = "walk"
frames = [10, 150]

[[clip]]
file = "walk/02_01.bvh"
action = "walk"
frames = {frames}
""")
    with pytest.raises((MotionError, BvhError)) as info:
        load_database(root)
    assert isinstance(info.value, PadlcError)
    assert "02_01.bvh" in str(info.value)
    assert "frame" in str(info.value)


def test_index_entry_with_malformed_frames_names_the_index(tmp_path: Path) -> None:
    root = tmp_path / "db"
    (root / "a").mkdir(parents=True)
    (root / "a" / "x.bvh").write_text(_synthetic_bvh(), encoding="utf-8")
    _index(root, '[[clip]]\nfile = "a/x.bvh"\naction = "walk"\nframes = [1, "end"]\n')
    with pytest.raises(MotionError) as info:
        load_database(root)
    assert "clips.toml" in str(info.value)
    assert "frames" in str(info.value)
    _index(root, '[[clip]]\nfile = "a/x.bvh"\n')
    with pytest.raises(MotionError, match="needs 'file' and 'action'"):
        load_database(root)


@pytest.mark.parametrize("body, words", [
    ("clip = 3\n", "'clip' must be an array of tables"),
    ('aliases = 5\n[[clip]]\nfile = "a/x.bvh"\naction = "walk"\n', "[aliases] must map"),
    ('[[clip]]\nfile = "a/x.bvh"\naction = "walk"\nframes = [true, 50]\n', "frames must be"),
    ('[[clip]]\nfile = "a/x.bvh"\naction = "walk"\n\n[[clip]]\nfile = 7\naction = "run"\n',
     "clips.toml:5: error: clip 2 needs 'file' and 'action'"),
])
def test_index_of_the_wrong_shape_is_an_error_naming_the_index(tmp_path: Path, body: str,
                                                               words: str) -> None:
    root = tmp_path / "db"
    (root / "a").mkdir(parents=True)
    (root / "a" / "x.bvh").write_text(_synthetic_bvh(), encoding="utf-8")
    _index(root, body)
    with pytest.raises(MotionError) as info:
        load_database(root)
    assert "clips.toml" in info.value.first.render()
    assert words in info.value.render()


def test_a_clip_without_frames_is_skipped_with_a_warning(tmp_path: Path) -> None:
    root = tmp_path / "db"
    (root / "walk").mkdir(parents=True)
    good = _synthetic_bvh()
    (root / "walk" / "a.bvh").write_text(good, encoding="utf-8")
    head = good[:good.index("Frames:")]
    empty = root / "walk" / "b.bvh"
    empty.write_text(head + "Frames: 0\nFrame Time: 0.0333333\n", encoding="utf-8")
    db = load_database(root)
    assert [c.name for c in db.clips] == ["walk/a"]
    assert len(db.warnings) == 1
    assert str(empty) in db.warnings[0].render()
    assert "no frames" in db.warnings[0].message


# bad inputs ---------------------------------------------------------------------------

@needs_cmu
def test_a_truncated_file_is_skipped_with_a_warning_naming_file_and_line(tmp_path: Path) -> None:
    root = _copy(tmp_path / "db", ["walk/02_01", "run/09_02"])
    text = (CMU / "walk" / "07_01.bvh").read_text(encoding="utf-8")
    cut = text[: len(text) * 2 // 3]           # ends mid-way through a frame line
    bad = root / "walk" / "07_01.bvh"
    bad.write_text(cut, encoding="utf-8")
    db = load_database(root)
    assert sorted(c.name for c in db.clips) == ["run/09_02", "walk/02_01"]
    assert len(db.warnings) == 1
    w = db.warnings[0]
    assert w.severity == "warning"
    line = len(cut.split("\n"))                # the file's last line
    assert f"{bad}:{line}" in w.render()
    assert "truncated" in w.render() or "ends after" in w.render()


@needs_cmu
def test_a_clip_with_another_skeleton_is_an_error_naming_it(tmp_path: Path) -> None:
    root = _copy(tmp_path / "db", ["walk/02_01", "run/09_02"])
    text = (CMU / "walk" / "07_01.bvh").read_text(encoding="utf-8")
    odd = root / "walk" / "zz_renamed.bvh"     # sorts after the good clips
    odd.write_text(text.replace("lThigh", "lUpLeg"), encoding="utf-8")
    with pytest.raises(MotionError) as info:
        load_database(root)
    assert info.value.first.file == str(odd)
    assert "skeleton" in str(info.value)


@needs_cmu
def test_a_clip_shorter_than_min_frames_is_skipped_with_a_warning(tmp_path: Path) -> None:
    root = _copy(tmp_path / "db", ["walk/02_01"])
    lines = (CMU / "walk" / "07_01.bvh").read_text(encoding="utf-8").split("\n")
    m = lines.index("MOTION")
    body = [ln for ln in lines[m + 3:] if ln.strip()][100:108]     # 8 mid-take frames
    short = root / "walk" / "short.bvh"
    short.write_text("\n".join(lines[:m + 1] + ["Frames: 8", lines[m + 2]] + body) + "\n",
                     encoding="utf-8")
    db = load_database(root, min_frames=10)
    assert [c.name for c in db.clips] == ["walk/02_01"]
    assert len(db.warnings) == 1
    assert str(short) in db.warnings[0].render()
    assert "fewer than the 10" in db.warnings[0].message


def test_an_empty_or_missing_folder_is_an_error(tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(MotionError, match="no usable clips"):
        load_database(empty)
    with pytest.raises(MotionError, match="not found"):
        load_database(tmp_path / "missing")
    only_bad = tmp_path / "bad"
    (only_bad / "walk").mkdir(parents=True)
    (only_bad / "walk" / "x.bvh").write_text("HIERARCHY\nROOT hip\n", encoding="utf-8")
    with pytest.raises(MotionError, match="no usable clips"):
        load_database(only_bad)


# the built-in library written out (padlc clips synth) -------------------------------

ALIAS_DOC = ("pcal 1.\nfps 30.\nsubject 1 a: human, height 30, width 4, arm 10.\n"
             "path 1: (0, 0, 0), (40, 0, 0), 0, 60, stroll.\n"
             "path 1: (40, 0, 0), (40, 0, 0), 61, 120, stand.\n")


@pytest.fixture(scope="module")
def synth_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from padlc.motion.library import write_library

    folder = tmp_path_factory.mktemp("synth") / "lib"
    written = write_library(folder, 30.0, 30.0)
    assert written[-1] == folder / "clips.toml"         # the index comes last
    return folder


def test_synth_output_is_the_builtin_library(synth_folder: Path) -> None:
    """Loaded from its files, the written library has the built-in one's actions, clips
    and aliases, and no warnings."""
    from padlc.motion.library import ALIASES, builtin_database

    db = load_database(synth_folder, cache=False)
    builtin = builtin_database(30.0, 30.0)
    assert db.actions() == builtin.actions()
    assert [c.name for c in db.clips] == [c.name for c in builtin.clips]
    assert [c.frames for c in db.clips] == [c.frames for c in builtin.clips]
    assert db.aliases == builtin.aliases
    assert db.fps == pytest.approx(builtin.fps)          # through "Frame Time: 0.033333"
    assert not db.warnings
    for alias, action in ALIASES:
        assert db.resolve(alias) == action
    assert db.resolve("moonwalk") is None


def test_synth_output_plays_aliases(synth_folder: Path) -> None:
    """'stroll' and 'stand' render with walk and idle clips, without a missing-clip warning;
    without the index they are missing (what the index is for)."""
    from padlc import pcal
    from padlc.motion.render import render

    doc = pcal.loads(ALIAS_DOC)
    db = load_database(synth_folder, cache=False)
    results, warns = render(doc, db, build_graph(db, 10, "paper"))
    assert results[0][1].frames == 121
    assert [w.message for w in warns] == []
    bare = synth_folder.parent / "bare"
    shutil.copytree(synth_folder, bare)
    (bare / "clips.toml").unlink()
    db = load_database(bare, cache=False)
    _, warns = render(doc, db, build_graph(db, 10, "paper"))
    assert any("no 'stroll' clips" in w.message for w in warns)


def test_synth_index_is_valid_toml_naming_every_clip(synth_folder: Path) -> None:
    import tomllib

    index = tomllib.loads((synth_folder / "clips.toml").read_text(encoding="utf-8"))
    files = sorted(p.relative_to(synth_folder).as_posix() for p in synth_folder.rglob("*.bvh"))
    assert sorted(c["file"] for c in index["clip"]) == files
    for c in index["clip"]:
        assert c["action"] == c["file"].split("/")[0]
    assert index["aliases"]["stroll"] == "walk"


def test_describe_database(synth_folder: Path) -> None:
    from padlc.motion.database import describe_database

    db = load_database(synth_folder, cache=False)
    text = describe_database(db)
    lines = text.splitlines()
    assert lines[0] == f"clip database {synth_folder}"
    assert lines[1].startswith("  12 clips, 8 actions, 30 fps, 21 joints, standing height ")
    assert float(lines[1].rsplit(" ", 1)[1]) == pytest.approx(30, rel=0.01)   # measured
    assert lines[2] == "actions (8): idle, jump, run, sit, turn_left, turn_right, walk, wave"
    assert lines[3] == "clips (12)"
    assert lines[4].split() == ["action", "clip", "frames", "seconds", "units/s", "heights/s",
                                "source"]
    walk = next(ln for ln in lines if ln.split()[:2] == ["walk", "walk/walk"])
    cells = walk.split()
    assert cells[:3] == ["walk", "walk/walk", "67"]
    assert cells[3] == "2.23"                          # 67 frames at 30 fps
    clip = next(c for c in db.clips if c.name == "walk/walk")
    assert float(cells[4]) == pytest.approx(clip.speed, abs=0.005)
    assert float(cells[5]) == pytest.approx(0.8, abs=0.02)   # 0.8 at the rest height
    assert cells[6] == str(synth_folder / "walk" / "walk.bvh")
    assert "aliases (5)" in lines
    assert "  stroll -> walk" in lines
    assert "warnings" not in text


def test_describe_database_notes_dead_aliases_and_warnings(tmp_path: Path) -> None:
    from padlc.motion.database import describe_database
    from padlc.motion.library import write_library

    write_library(tmp_path / "lib", 30.0, 30.0)
    index = tmp_path / "lib" / "clips.toml"
    text = index.read_text(encoding="utf-8").replace('action = "jump"', 'action = "leap"')
    index.write_text(text, encoding="utf-8")
    (tmp_path / "lib" / "walk" / "walk.bvh").write_text("HIERARCHY\nROOT hip\n",
                                                       encoding="utf-8")
    out = describe_database(load_database(tmp_path / "lib", cache=False))
    assert "  hop -> jump (no clips: not played)" in out.splitlines()
    assert "warnings (1)" in out.splitlines()
    assert "skipped a bad clip" in out


# the cache ----------------------------------------------------------------------------

def _same(a: ClipDatabase, b: ClipDatabase) -> None:
    assert [c.name for c in a.clips] == [c.name for c in b.clips]
    assert a.skeleton.same_as(b.skeleton, tol=0.0)
    assert a.skeleton.end_sites == b.skeleton.end_sites
    assert a.fps == b.fps
    for x, y in zip(a.clips, b.clips, strict=True):
        assert np.array_equal(x.motion.trans, y.motion.trans)
        assert np.array_equal(x.motion.rot, y.motion.rot)
        assert np.array_equal(x.pos, y.pos)
        assert x.speed == y.speed
        assert x.motion.fps == y.motion.fps


@needs_cmu
def test_second_load_reads_the_cache(tmp_path: Path, _cache: Path,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    root = _copy(tmp_path / "db", ["walk/02_01", "run/09_02", "jump/13_39"])
    first = load_database(root)
    stored = sorted((_cache / "padlc" / "clips").glob("*.npz"))
    assert len(stored) == 3

    def no_parse(*args: object, **kwargs: object) -> None:
        raise AssertionError("parse_bvh called although the clip is cached")

    monkeypatch.setattr(database, "parse_bvh", no_parse)
    second = load_database(root)
    _same(first, second)




@needs_cmu
@pytest.mark.parametrize("damage", [
    "garbage",
    "truncated",
    "empty",
])
def test_a_damaged_cache_file_is_rebuilt_silently(tmp_path: Path, _cache: Path,
                                                  damage: str) -> None:
    root = _copy(tmp_path / "db", ["walk/02_01", "run/09_02"])
    fresh = load_database(root, cache=False)
    load_database(root)
    stored = sorted((_cache / "padlc" / "clips").glob("*.npz"))
    assert len(stored) == 2
    data = stored[0].read_bytes()
    stored[0].write_bytes({"garbage": b"this is not a cache entry\n" * 10,
                           "truncated": data[: len(data) // 2], "empty": b""}[damage])
    for whole in (_cache / "padlc" / "databases").glob("*.db"):
        whole.unlink()                       # the per-clip entries are what is tested here
    # a file handle leaked by a failed np.load is collected here, not at some
    # later test's expense (filterwarnings=error turns it into an error there)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ResourceWarning)
        try:
            again: ClipDatabase | None = load_database(root)
            problem = None
        except Exception as exc:             # the bug: an internal exception escapes
            again, problem = None, f"{type(exc).__name__}: {exc}"
        gc.collect()
    assert problem is None, problem
    leaks = [str(w.message) for w in caught if issubclass(w.category, ResourceWarning)]
    assert leaks == [], leaks
    assert again is not None
    assert again.warnings == ()
    _same(fresh, again)
    with np.load(stored[0], allow_pickle=False) as z:       # the entry was written anew
        assert np.array_equal(z["pos"], again.clips[0].pos) or \
            np.array_equal(z["pos"], again.clips[1].pos)


@needs_cmu
@pytest.mark.parametrize("damage", ["garbage", "truncated", "empty", "bad json"])
def test_a_damaged_database_entry_is_rebuilt_silently(tmp_path: Path, _cache: Path,
                                                      damage: str) -> None:
    root = _copy(tmp_path / "db", ["walk/02_01", "run/09_02"])
    fresh = load_database(root, cache=False)
    load_database(root)
    (whole,) = (_cache / "padlc" / "databases").glob("*.db")
    data = whole.read_bytes()
    whole.write_bytes({"garbage": b"not a database\n" * 10, "truncated": data[: len(data) // 2],
                       "empty": b"", "bad json": data[:16] + b"{" + data[17:]}[damage])
    again = load_database(root)
    assert again.warnings == ()
    _same(fresh, again)
    assert whole.read_bytes() == data        # written anew, the same bytes


@needs_cmu
def test_a_touched_clip_misses_the_database_entry(tmp_path: Path, _cache: Path) -> None:
    """The database entry is keyed by the files' sizes and times: a clip replaced
    with other content (same name) is read again."""
    root = _copy(tmp_path / "db", ["walk/02_01", "run/09_02"])
    first = load_database(root)
    clip = root / "walk" / "02_01.bvh"
    text = clip.read_text(encoding="utf-8")
    clip.write_text(text.replace("Frames:", "Frames:", 1), encoding="utf-8")
    os.utime(clip, ns=(clip.stat().st_atime_ns, clip.stat().st_mtime_ns + 10 ** 9))
    again = load_database(root)
    _same(first, again)                      # same content: the same clips
    shutil.copy(CMU / "walk" / "07_01.bvh", clip)
    other = load_database(root)
    assert other.clips[1].frames != first.clips[1].frames or \
        not np.array_equal(other.clips[1].pos, first.clips[1].pos)


# the motion graph ---------------------------------------------------------------------

@needs_cmu
def test_windows_are_anchored_at_the_boundary_frame(folder_db: ClipDatabase) -> None:
    k = 10
    ws, we = windows(folder_db, k)
    n, j = len(folder_db.clips), folder_db.skeleton.size
    assert ws.shape == we.shape == (n, k, j, 3)
    for i, c in enumerate(folder_db.clips):
        # clips are normalised, so a start window is the clip's first k frames
        np.testing.assert_allclose(ws[i], c.pos[:k], atol=1e-9)
        # an end window runs backwards from the last frame, which sits at the
        # origin facing +Z; heights are untouched, distances rigidly kept
        idx = c.frames - 1 - np.arange(k)
        assert np.allclose(we[i, 0, 0, [0, 2]], 0.0, atol=1e-9)
        head = facing(folder_db.skeleton, we[i, :1], c.motion.rot[-1:])
        assert head[0] == pytest.approx(0.0, abs=1e-6)
        np.testing.assert_allclose(we[i, ..., 1], c.pos[idx, :, 1], atol=1e-9)
        d_win = np.linalg.norm(we[i] - we[i, 0, 0], axis=-1)
        d_pos = np.linalg.norm(c.pos[idx] - c.pos[idx[0], 0], axis=-1)
        np.testing.assert_allclose(d_win, d_pos, atol=1e-8)


@needs_cmu
def test_paper_cost_matches_eq5_by_brute_force(folder_db: ClipDatabase) -> None:
    k = 10
    ws, we = windows(folder_db, k)
    n, nj = len(folder_db.clips), folder_db.skeleton.size
    brute = np.zeros((n, n))
    for i in range(n):
        for jj in range(n):
            total = 0.0
            for f in range(k):
                total += sum(math.dist(we[i, f, q], ws[jj, f, q]) for q in range(nj))
            brute[i, jj] = total / k
    got = cost_matrix(folder_db, k, "paper")
    assert got.shape == (n, n)
    assert np.allclose(got, brute, rtol=1e-10, atol=1e-9)
    # block size does not matter
    assert np.allclose(cost_matrix(folder_db, k, "paper", block=4), got, rtol=1e-12)


def _kovar_brute(a: np.ndarray, b: np.ndarray) -> float:
    """min over theta (grid, then a finer grid around the best) of
    sum ||a - (R_theta b + t)||^2 / m, t the optimal ground translation."""
    a = a.reshape(-1, 3)
    b = b.reshape(-1, 3)
    m = len(a)

    def costs(theta: np.ndarray) -> np.ndarray:
        c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
        bx = c * b[None, :, 0] + s * b[None, :, 2]
        bz = -s * b[None, :, 0] + c * b[None, :, 2]
        tx = (a[None, :, 0] - bx).mean(axis=1, keepdims=True)
        tz = (a[None, :, 2] - bz).mean(axis=1, keepdims=True)
        d = (a[None, :, 0] - bx - tx) ** 2 + (a[None, :, 2] - bz - tz) ** 2 + \
            (a[None, :, 1] - b[None, :, 1]) ** 2
        return d.sum(axis=1) / m

    grid = np.linspace(-math.pi, math.pi, 7201)
    best = grid[int(np.argmin(costs(grid)))]
    step = grid[1] - grid[0]
    fine = np.linspace(best - 2 * step, best + 2 * step, 4001)
    return float(costs(fine).min())


@needs_cmu
def test_kovar_closed_form_matches_a_brute_force_minimisation(folder_db: ClipDatabase) -> None:
    k = 10
    ws, we = windows(folder_db, k)
    fwd = we[:, ::-1]                  # C1's last k frames in forward order
    got = cost_matrix(folder_db, k, "kovar")
    n = len(folder_db.clips)
    assert got.shape == (n, n)
    for i, j in [(0, 0), (0, 1), (1, 0), (2, 4), (5, 3), (4, 5)]:
        brute = _kovar_brute(fwd[i], ws[j])
        assert got[i, j] == pytest.approx(brute, rel=1e-3), (i, j)
    # the windows themselves, turned and moved: zero cost
    a = fwd[3]
    c, s = math.cos(0.7), math.sin(0.7)
    b = a.copy()
    b[..., 0], b[..., 2] = c * a[..., 0] + s * a[..., 2] + 5.0, -s * a[..., 0] + c * a[..., 2]
    assert _kovar_brute(a, b) == pytest.approx(0.0, abs=1e-6)


@needs_cmu
def test_graph_edges_stay_within_one_action(folder_db: ClipDatabase) -> None:
    g = build_graph(folder_db)
    acts = np.array([c.action for c in folder_db.clips])
    i, j = np.nonzero(g.edges)
    assert len(i) > 0
    assert np.all(acts[i] == acts[j])
    assert not g.edges[~g.alive].any()
    assert not g.edges[:, ~g.alive].any()
    assert {a for a, _ in g.thresholds} == set(folder_db.actions())


@needs_cmu
def test_pruning_loses_no_clip(folder_db: ClipDatabase) -> None:
    """The median threshold alone drops clips of small actions; the repair keeps them."""
    g = build_graph(folder_db)
    assert g.alive.all()
    for w in g.warnings:
        assert "poor" in w.message and "->" in w.message


@needs_cmu
def test_every_alive_clip_has_a_successor_and_predecessor(folder_db: ClipDatabase) -> None:
    g = build_graph(folder_db)
    for action in folder_db.actions():
        idx = folder_db.indices(action)
        alive = idx[g.alive[idx]]
        assert len(alive) > 0
        sub = g.edges[np.ix_(alive, alive)]
        assert sub.any(axis=1).all(), (action, "a clip without a successor")
        assert sub.any(axis=0).all(), (action, "a clip without a predecessor")
        ncomp, _ = connected_components(csr_matrix(sub), directed=True, connection="strong")
        assert ncomp == 1


def _synthetic_db(tmp_path: Path, n: int) -> ClipDatabase:
    root = tmp_path / "syn"
    (root / "a").mkdir(parents=True)
    for i in range(n):
        (root / "a" / f"c{i}.bvh").write_text(_synthetic_bvh(40, 1.0 + 0.2 * i, 0.5 * i),
                                             encoding="utf-8")
    return load_database(root)


def test_pruning_repairs_a_dead_end(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    db = _synthetic_db(tmp_path, 2)
    # with the median threshold, the edges are 0 -> 0 and 0 -> 1: clip 1 is a dead
    # end.  The repair gives it its cheapest way back (1 -> 0, cost 30): both play,
    # and 1 -> 0, six times the median, is named as poor.
    monkeypatch.setattr(graph_mod, "cost_matrix",
                        lambda *a, **k: np.array([[1.0, 2.0], [30.0, 8.0]]))
    g = build_graph(db)
    assert g.alive.tolist() == [True, True]
    assert 0 in g.successors(1).tolist()
    ncomp, _ = connected_components(csr_matrix(g.edges), directed=True, connection="strong")
    assert ncomp == 1
    assert len(g.warnings) == 1 and "poor" in g.warnings[0].message
    assert "a/c1 -> a/c0" in g.warnings[0].message


def test_pruning_joins_a_clip_outside_the_cycle(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    db = _synthetic_db(tmp_path, 3)
    # edges below the median: 0 <-> 1 a cycle, 2 only reachable from them
    cost = np.array([[5.0, 1.0, 2.0], [3.0, 6.0, 4.0], [9.0, 8.0, 7.0]])
    monkeypatch.setattr(graph_mod, "cost_matrix", lambda *a, **k: cost)
    g = build_graph(db)
    assert g.alive.all()
    ncomp, _ = connected_components(csr_matrix(g.edges), directed=True, connection="strong")
    assert ncomp == 1
    assert g.edges[0, 1] and g.edges[1, 0] and g.edges[0, 2]     # the cheap edges stay
    assert g.edges[2, 2]                                         # 2's cheapest edge out
    assert g.edges[2, 1] and not g.edges[2, 0]                   # its cheapest way back: 8
    assert g.thresholds == (("a", 5.0),)


def test_a_database_of_too_many_clips_is_refused_before_loading(tmp_path: Path) -> None:
    """The motion graph compares every pair of clips: a cap, checked on the listing."""
    from padlc.errors import MotionError
    from padlc.motion.library import write_library

    write_library(tmp_path / "lib", 30.0, 30.0)
    with pytest.raises(MotionError, match=r"has 12 clips; padlc loads at most 5") as e:
        load_database(tmp_path / "lib", cache=False, max_clips=5)
    assert "split it into smaller databases" in e.value.first.hint
    assert len(load_database(tmp_path / "lib", cache=False).clips) == 12


@needs_cmu
def test_a_database_with_more_motion_than_the_cap_is_refused_at_the_clip(tmp_path: Path
                                                                         ) -> None:
    """Limits.max_clip_joint_frames: the clips' frames x joints together are capped (each
    clip is kept whole); the error names the clip that passes the cap."""
    from padlc.errors import MotionError
    with pytest.raises(MotionError) as info:
        load_database(CMU, cache=False, max_joint_frames=50_000)
    d = info.value.diagnostics[0]
    assert "frames x joints" in d.message and d.file and d.file.endswith(".bvh")


# A capture's floor is seldom level: the CMU walks' planted feet rise or fall by
# 2-7 % of the height over a take.  The loader levels the clip on the plane under
# its planted feet (retarget.Floor), so a foot stands at one height all along.

def _still_ankle_spread(m: Motion, height: float, names: tuple[str, ...]) -> float:
    """p90 - p10 of the ankles' heights in the frames in which they stand still
    (slower than 0.1 heights per second), in heights."""
    p = m.positions()
    ys = []
    for name in names:
        j = m.skeleton.names.index(name)
        v = np.linalg.norm(np.diff(p[:, j, [0, 2]], axis=0), axis=1) * m.fps
        ys.append(p[1:, j, 1][v < 0.1 * height])
    y = np.concatenate(ys)
    return float(np.percentile(y, 90) - np.percentile(y, 10)) / height


@needs_cmu
@pytest.mark.parametrize("name", [n for n in NAMES if n.startswith("walk/")])
def test_a_cmu_walks_tilted_floor_is_levelled(folder_db: ClipDatabase, name: str) -> None:
    clip = next(c for c in folder_db.clips if c.name == name)
    take = parse_bvh((CMU / f"{name}.bvh").read_text(), name)
    raw = Motion(take.skeleton, take.fps, take.trans[5:], take.rot[5:])   # no T-pose
    assert clip.info is not None and clip.info.floor_grade > 0.003
    # (each in its own units: the file's, and the database's skeleton's)
    before = _still_ankle_spread(raw, clip.info.source_height, ("lFoot", "rFoot"))
    after = _still_ankle_spread(clip.motion, clip.info.height, ("lFoot", "rFoot"))
    assert after < 0.7 * before, (before, after)
    assert after < 0.03


def test_a_tilted_take_loads_as_its_level_self(tmp_path: Path) -> None:
    """The built-in walk turned 2 degrees about X (a capture floor's tilt) loads with
    its feet at the heights of the level walk's, its height and its floor's grade."""
    from scipy.spatial.transform import Rotation

    import mocap_fixtures as fx
    from padlc.motion.library import write_library

    level, tilted = tmp_path / "level", tmp_path / "tilted"
    write_library(level, 30.0, 60.0)
    shutil.copytree(level, tilted)
    walk = tilted / "walk" / "walk.bvh"
    turned = fx.rotate_take(fx.read(walk), Rotation.from_euler("x", 2.0, degrees=True))
    walk.write_text(fx.dumps(turned), encoding="utf-8")
    a, b = (next(c for c in load_database(f).clips if c.name == "walk/walk")
            for f in (level, tilted))
    assert a.info is not None and b.info is not None
    assert a.info.floor_grade == 0.0
    assert b.info.floor_grade == pytest.approx(math.tan(math.radians(2.0)), rel=0.03)
    assert b.info.height == pytest.approx(a.info.height, rel=0.005)
    legs = tuple(n for n in a.motion.skeleton.names if "foot" in n.lower() or "ankle" in n.lower())
    assert legs
    ya, yb = (np.percentile(_lowest(c.motion), [5, 50]) for c in (a, b))
    np.testing.assert_allclose(yb, ya, atol=0.004 * a.info.height)
    spread = [_still_ankle_spread(c.motion, c.info.height, legs[:2])  # type: ignore[union-attr]
              for c in (a, b)]
    assert spread[1] < spread[0] + 0.004, spread


def test_clips_info_reports_each_clips_floor_grade(tmp_path: Path) -> None:
    """``padlc clips info``: a column ``floor`` says "level" or the grade a clip was
    turned level by, and the JSON carries ``floor_grade``."""
    import json

    from click.testing import CliRunner
    from scipy.spatial.transform import Rotation

    import mocap_fixtures as fx
    from padlc.cli import cli
    from padlc.motion.library import write_library

    write_library(tmp_path, 30.0, 60.0)
    walk = tmp_path / "walk" / "walk.bvh"
    turned = fx.rotate_take(fx.read(walk), Rotation.from_euler("x", 2.0, degrees=True))
    walk.write_text(fx.dumps(turned), encoding="utf-8")
    r = CliRunner().invoke(cli, ["clips", "info", str(tmp_path)], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    head = next(line for line in r.output.splitlines() if "floor" in line and "clip" in line)
    assert "floor" in head.split()
    rows = {line.split()[1]: line.split() for line in r.output.splitlines()
            if len(line.split()) > 2 and line.split()[1] in ("walk/walk", "walk/stroll")}
    assert "3.5%" in rows["walk/walk"] and "level" in rows["walk/stroll"]
    r = CliRunner().invoke(cli, ["clips", "info", str(tmp_path), "--format", "json"],
                           catch_exceptions=False)
    grades = {c["name"]: c["floor_grade"] for c in json.loads(r.output)["clips"]}
    assert grades["walk/walk"] == pytest.approx(math.tan(math.radians(2.0)), rel=0.03)
    assert grades["walk/stroll"] == 0.0


@needs_cmu
def test_a_walk_on_uneven_ground_is_not_levelled(tmp_path: Path) -> None:
    """CMU 03_02 steps up onto something 15 % of the height high and down again: its
    planted feet stray 15 % H about any plane, so no plane is its floor (one would lean
    it 5.7 degrees), while the straight walks beside it are levelled."""
    db = load_database(_copy(tmp_path / "db", ["walk_uneven/03_02", "walk/07_06"]))
    grade = {c.name: c.info.floor_grade for c in db.clips if c.info is not None}
    assert grade["walk_uneven/03_02"] == 0.0
    assert grade["walk/07_06"] > 0.01


PYMO = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "other" / "pymo"


@pytest.mark.parametrize("source", ["cmu", "cmu-run", "pymo"])
def test_a_walk_only_database_stands_flat_on_both_feet(tmp_path: Path, source: str) -> None:
    """A database with walks only (no idle clip) stands, for every wait and every
    action it lacks, on a pose from its walks: both feet set down flat, each foot joint
    within 1 % of the height of where it stands flat in the clip (its 5th percentile),
    and each foot's tip (its End Site: CMU's feet have no toe joints) never lower than
    the clip's own lowest and within 2.5 % H of its 5th percentile (toes stay as bent as
    captured).  Picked as it was, among the slowest frames, the PyMO figure-8's stood on
    one leg, its left ankle 10.7 % H off the floor; CMU 07_01's its left ankle 8.3 %.  A
    run-only database (CMU 02_03: no frame on both feet) is set down so too (its pitched
    foot once put a toe tip 4.5 % H through the floor)."""
    from padlc.motion.contacts import foot_joints
    from padlc.motion.database import standing_pose

    root = tmp_path / "db"
    if source.startswith("cmu"):
        if not CMU.is_dir():
            pytest.skip(f"no CMU clips at {CMU}")
        if source == "cmu":
            _copy(root, ["walk/07_01"])
        else:
            dst = root / "run" / "02_03.bvh"
            dst.parent.mkdir(parents=True)
            shutil.copyfile(CMU / "run" / "02_03.bvh", dst)
    else:
        files = sorted(PYMO.glob("*.bvh")) if PYMO.is_dir() else []
        if not files:
            pytest.skip(f"no PyMO clip at {PYMO}")
        (root / "walk").mkdir(parents=True)
        (root / "walk" / files[0].name).symlink_to(files[0])
    db = load_database(root)
    trans, rot = standing_pose(db)
    clip = db.clips[0]
    skel = clip.motion.skeleton
    wq, wp = world_transforms(skel, trans[None], rot[None])
    feet = list(foot_joints(skel))
    assert len(db.clips) == 1 and len(feet) >= (4 if source == "pymo" else 2)
    lift = wp[0, feet, 1] - np.percentile(clip.pos[:, feet, 1], 5, axis=0)      # (K,)
    assert float(np.abs(lift).max()) <= 0.01 * db.height, \
        dict(zip([skel.names[f] for f in feet], (lift / db.height).round(4), strict=True))
    cq = world_transforms(skel, clip.motion.trans, clip.motion.rot)[0]          # (F, J, 4)
    tips = [f for f in feet if skel.end_sites[f] is not None]
    assert tips
    for f in tips:
        off = np.asarray(skel.end_sites[f], dtype=float)
        mine = float(wp[0, f, 1] + qrot(wq[0, f], off)[1])
        theirs = clip.pos[:, f, 1] + qrot(cq[:, f], off)[:, 1]                     # (F,)
        assert mine >= float(theirs.min()) - 0.002 * db.height, (skel.names[f], mine)
        assert mine <= float(np.percentile(theirs, 5)) + 0.025 * db.height, (skel.names[f], mine)


def test_a_floor_that_drifts_under_the_feet_is_followed(tmp_path: Path) -> None:
    """The PyMO figure-8 with its root raised and lowered by 2 % of the height over the
    take (a capture floor's drift: no plane fits it, the walk turns back and forth over
    the same floor) loads with its feet where the take's own stand, frame by frame: its
    lowest points within a quarter of the drift of the undrifted take's (p95); levelled
    by one plane, they kept all of it (2.0 % H against 2.0 %)."""
    import mocap_fixtures as fx
    from padlc.motion.floor import foot_points

    if not (PYMO / "AV_8Walk_Meredith_HVHA_Rep1.bvh").is_file():
        pytest.skip(f"no PyMO clip at {PYMO}")
    take = fx.read(PYMO / "AV_8Walk_Meredith_HVHA_Rep1.bvh")
    for name in ("flat", "drift"):
        (tmp_path / name / "walk").mkdir(parents=True)
    (tmp_path / "flat" / "walk" / "w.bvh").write_text(fx.dumps(take), encoding="utf-8")
    cols, axes = take.cols(0, "position")
    t = np.linspace(0.0, 1.0, len(take.motion))
    source_height = 58.8                                # the take's, in its units
    drift = 0.02 * source_height * np.sin(2 * np.pi * t)
    take.motion[:, cols[axes.index("Y")]] += drift
    (tmp_path / "drift" / "walk" / "w.bvh").write_text(fx.dumps(take), encoding="utf-8")
    a, b = (load_database(tmp_path / k, cache=False) for k in ("flat", "drift"))
    assert a.roles is not None
    feet = [a.roles.left[2], a.roles.right[2]]
    ca, cb = a.clips[0], b.clips[0]
    assert ca.info is not None
    d = foot_points(cb.motion, feet) - foot_points(ca.motion, feet)
    d -= np.median(d)
    left = float(np.percentile(np.abs(d), 95)) / ca.info.height
    was = float(np.percentile(np.abs(drift), 95)) / source_height
    assert left < 0.25 * was, (left, was)


def test_terrain_under_the_feet_is_not_taken_for_a_drifting_floor() -> None:
    """retarget._settle: feet stepping up onto something 15 % H high for a third of a
    take walk on terrain: the floor's level moves to where most of the take's feet
    touch and no drift is taken off (the performer stays up there, as captured); a
    drift of 1 % H is followed, and a level floor is left as it is."""
    from padlc.motion.retarget import Floor, _settle

    fps, n = 30.0, 300
    t = np.arange(n) / fps
    swing = 0.04 * np.clip(np.sin(2 * np.pi * t), 0.0, None)      # one foot's rise, H
    low = np.stack([swing, np.roll(swing, 15)], axis=1)          # (F, 2)
    where = np.zeros((n, 2, 2))
    flat = _settle(Floor(0.0), low, where, fps, 1.0)
    assert flat.level == pytest.approx(0.0, abs=1e-9)
    assert flat.drift is not None and np.abs(flat.drift).max() < 1e-9
    up = low.copy()
    up[100:200] += 0.15
    box = _settle(Floor(0.0), up, where, fps, 1.0)
    assert box.drift is None and box.level == pytest.approx(0.0, abs=1e-9)
    slow = low + 0.01 * np.sin(2 * np.pi * t / 10.0)[:, None]
    followed = _settle(Floor(0.0), slow, where, fps, 1.0)
    assert followed.drift is not None
    mid = slice(60, 240)
    err = followed.level + followed.drift[mid] - 0.01 * np.sin(2 * np.pi * t[mid] / 10.0)
    assert np.abs(err).max() < 0.004
