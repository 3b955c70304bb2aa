"""Provenance (issue 15): every rendered frame says which statement, PCAL path and clip
frame made it, or what generated it (padlc.motion.provenance), and ``padlc why`` reads
it back from a BVH's OUT.provenance.json, a glTF shot and a USD shot (padlc.why).

The clip database is synthetic, written in tmp_path: the built-in library's walk, idle
and wave clips as BVH text, with two more walks made from the first by editing the text
(tests/mocap_fixtures.py): a cut (its own clip, so walks join clips) and a taller
performer (retargeted on load).  A frame marked as clip c's frame k must be c's pose at
k (the slerp between its two frames where k is fractional) in every joint, up to the
root's translation and heading and the joints of a leg the foot lock re-solves; frames
that are not must be marked blended.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from padlc import pcal, pipeline
from padlc.cli import cli
from padlc.config import DEFAULT
from padlc.errors import InputError
from padlc.motion import provenance as pv
from padlc.motion.bvh import dumps_bvh
from padlc.motion.database import ClipDatabase, load_database
from padlc.motion.graph import build_graph
from padlc.motion.library import library_motions
from padlc.motion.render import output_paths, render
from padlc.motion.skeleton import qconj, qmul, qslerp
from padlc.why import parse_frames, read_records, why

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mocap_fixtures as mf  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
H, FPS = 30.0, 30.0

#: A hand-made document: a long walk (several clips joined), a gap, a wave played twice,
#: an action the database lacks, an idle statement, a walk too slow for the gait (it
#: arrives early and stands), a move the database has no clips for (walks instead); bob has
#: no paths at all.
DOC = """\
pcal 1.
fps 30.
subject 1 alice: human, height 30, width 4, arm 10.
subject 2 bob: human, height 30, width 5, arm 11.
path 1: (0, 0, 0), (60, 0, 0), 0, 59, walk, statement: 1.
path 1: (60, 0, 0), (60, 0, 90), 60, 129, walk, statement: 1.
path 1: (60, 0, 90), (60, 0, 90), 150, 209, wave, statement: 2, repeat: 2.
path 1: (60, 0, 90), (60, 0, 90), 210, 239, dance, statement: 3.
path 1: (60, 0, 90), (60, 0, 90), 240, 269, idle, statement: 4.
path 1: (60, 0, 90), (70, 0, 90), 270, 359, walk, statement: 5.
path 1: (70, 0, 90), (100, 0, 90), 360, 389, crawl, statement: 6.
"""

STORY = """\
scene "square.toml".
fps 30.

character alice: human, height 30, width 4, arm 10.
character bob: human, height 30, width 5, arm 11.

walk, alice, 0-120, behind_of(houseA) close, target: in_front_of(tower) far.
wave, bob, 0-60, on_right_of(well), object: well, repeat: 2.
walk, bob, 61-150, here, target: in_front_of(houseB) close.
"""


@pytest.fixture(autouse=True)
def _cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PADLC_CACHE", str(tmp_path / "cache"))


def write_clips(folder: Path) -> Path:
    """The synthetic clip database (see the module notes)."""
    lib = library_motions(H, FPS)
    for action in ("walk", "idle", "wave"):
        (folder / action).mkdir(parents=True, exist_ok=True)
        (folder / action / f"{action}.bvh").write_text(dumps_bvh(lib[action]), encoding="utf-8")
    walk = (folder / "walk" / "walk.bvh").read_text(encoding="utf-8")
    cut = mf.cut(mf.parse(walk), 9, 50)
    (folder / "walk" / "walk_cut.bvh").write_text(mf.dumps(cut), encoding="utf-8")
    tall = mf.scale(mf.parse(walk), 1.1)
    (folder / "walk" / "walk_tall.bvh").write_text(mf.dumps(tall), encoding="utf-8")
    return folder


@pytest.fixture(scope="module")
def synth(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    folder = write_clips(tmp_path_factory.mktemp("clips") / "db")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PADLC_CACHE", str(tmp_path_factory.mktemp("cache")))
        db = load_database(folder)
        graph = build_graph(db)
        doc = pcal.loads(DOC, "doc.pcal")
        motions, warns = render(doc, db, graph)
    return {"folder": folder, "db": db, "graph": graph, "doc": doc,
            "motions": dict(motions), "warnings": warns}


def _prov(m: object) -> pv.Provenance:
    p = getattr(m, "provenance", None)
    assert isinstance(p, pv.Provenance)
    return p


# every frame has a record -----------------------------------------------------------------

def test_every_frame_of_every_subject_has_a_record(synth: dict[str, Any]) -> None:
    doc = synth["doc"]
    for name, m in synth["motions"].items():
        p = _prov(m)
        assert p.frames == m.frames == doc.frame_count and p.subject == name
        for t in range(p.frames):
            fs = p.at(t)
            assert fs.frame == t and fs.source in pv.KINDS
            if fs.segment is not None:
                assert fs.segment.start <= t <= fs.segment.end
                assert fs.path is not None and fs.path.start <= t <= fs.path.end
                assert fs.path.line is not None          # read from text: it has lines
            if fs.source == "hold":
                assert fs.clip is None and fs.why is not None
            else:
                assert fs.clip is not None and fs.source_frame is not None
                assert -1e-9 <= fs.source_frame <= fs.clip.frames - 1 + 1e-9
            assert 0 <= fs.blend <= 1 and 0 <= fs.lock <= 1
        # the file form covers every frame once and reads back the same sources
        back = pv.from_dict(json.loads(pv.dumps(pv.to_dict(p))), "x")
        for col in ("segment", "kind", "why", "clip", "rep", "reps", "bclip"):
            np.testing.assert_array_equal(getattr(back, col), getattr(p, col), err_msg=col)
        ok = np.isfinite(p.frame)
        np.testing.assert_array_equal(np.isfinite(back.frame), ok)
        assert np.abs(back.frame[ok] - p.frame[ok]).max(initial=0) <= pv.TOLERANCE + 1e-9
        assert np.abs(back.blend - p.blend).max(initial=0) <= 5e-5 + 1e-12
        assert np.abs(back.lock - p.lock).max(initial=0) <= 5e-5 + 1e-12
        assert ((back.blend > 0) == (p.blend > 0)).all()
        assert ((back.lock > 0) == (p.lock > 0)).all()


def test_what_each_stretch_of_the_document_is_marked(synth: dict[str, Any]) -> None:
    alice = _prov(synth["motions"]["alice"])
    walk = [alice.at(t) for t in range(0, 130)]
    assert {f.source for f in walk} == {"clip"} and {f.segment.statement for f in walk} == {1}
    assert {f.path.index for f in walk} == {0, 1}
    # the walk switches source: frames blend from another clip frame into the one now
    # playing (the graph: a clip's last frame into the next clip; matching: the frame
    # the old source would play now, decaying)
    joins = [f for f in walk if f.blend > 0 and f.blend_from is not None
             and f.blend_from[0] is not None and f.clip is not None
             and (f.blend_from[0].name, round(f.blend_from[1])) !=
             (f.clip.name, round(f.source_frame))]
    assert joins
    assert {alice.at(t).why for t in range(130, 150)} == {"gap"}
    assert alice.at(135).segment is None and alice.at(135).source == "idle"
    wave = [alice.at(t) for t in range(150, 210)]
    assert {f.repeat for f in wave} == {(1, 2), (2, 2)}          # repeat: 2, both plays
    assert [f.repeat for f in wave] == sorted(f.repeat for f in wave)
    assert {f.clip.name for f in wave} == {"wave/wave"}
    assert {alice.at(t).why for t in range(210, 240)} == {"missing"}
    assert {alice.at(t).why for t in range(240, 270)} == {"statement"}
    tail = [alice.at(t) for t in range(270, 360)]
    # too slow for the gait: the motion graph arrives early and stands; motion
    # matching keeps to the PCAL, its steps shortened (the stride warp marks the legs)
    if DEFAULT.render.synthesis == "graph":
        assert tail[0].source == "clip" and tail[-1].why == "early"
    else:
        assert {f.source for f in tail} == {"clip"} and all(f.lock > 0 for f in tail)
    crawl = [alice.at(t) for t in range(365, 390)]
    assert {(f.source, f.why, f.clip.action) for f in crawl} == {("clip", "missing", "walk")}
    assert alice.at(150).blend > 0.9                              # a statement starts
    bob = _prov(synth["motions"]["bob"])
    assert {bob.at(t).why for t in range(bob.frames)} == {"no-paths"}


# marked frames are the clip's pose --------------------------------------------------------

def _clip_pose(db: ClipDatabase, name: str, k: float) -> np.ndarray:
    """(J, 4) the database clip ``name``'s rotations at fractional frame ``k``."""
    c = next(c for c in db.clips if c.name == name)
    a = int(np.floor(k))
    b = min(a + 1, c.frames - 1)
    return qslerp(c.motion.rot[a], c.motion.rot[b], k - a)


def _angle(q: np.ndarray) -> np.ndarray:
    """Rotation angles (radians) of unit quaternions (..., 4)."""
    return 2 * np.arctan2(np.linalg.norm(q[..., 1:], axis=-1), np.abs(q[..., 0]))


def test_frames_marked_as_a_clip_frame_are_its_pose(synth: dict[str, Any]) -> None:
    db = synth["db"]
    checked = differ = 0
    for m in synth["motions"].values():
        p = _prov(m)
        names = list(m.skeleton.names)
        for t in range(p.frames):
            fs = p.at(t)
            if fs.clip is None:
                continue
            want = _clip_pose(db, fs.clip.name, float(p.frame[t]))
            got = m.rot[t]
            if fs.blend > 0:
                # a blended frame is marked: where it blends a real pose difference, the
                # pose is not the clip's (the marks are not handed out for nothing)
                if fs.blend > 0.2 and _angle(qmul(got[1:], qconj(want[1:]))).max() > 1e-3:
                    differ += 1
                continue
            locked = {names.index(j) for leg, _ in fs.locks for j in leg}
            joints = [j for j in range(1, len(names)) if j not in locked]
            err = _angle(qmul(got[joints], qconj(want[joints])))
            # (to round-off: matching samples between the clip's frames by its own slerp)
            assert err.max() < 1e-7, (fs, names[joints[int(np.argmax(err))]])
            # the root: the clip's rotation turned about +Y (the path's heading)
            d = qmul(got[0], qconj(want[0]))
            assert abs(d[1]) < 1e-7 and abs(d[3]) < 1e-7, fs
            checked += 1
    assert checked > 300 and differ > 10


def test_the_foot_lock_marks_every_leg_it_changes(synth: dict[str, Any], tmp_path: Path
                                                  ) -> None:
    """Without the foot lock and the stride warp (the leg IK's two users) the legs of
    the marked frames are the clip's too: the lock's weights are where the legs
    changed."""
    from dataclasses import replace

    from padlc.config import DEFAULT

    cfg = replace(DEFAULT.render, lock_feet=False, stride_warp=False)
    motions, _ = render(synth["doc"], synth["db"], synth["graph"], cfg)
    free = dict(motions)["alice"]
    locked = synth["motions"]["alice"]
    p = _prov(locked)
    assert not _prov(free).lock.any() and p.lock.any()
    names = list(locked.skeleton.names)
    for k, leg in enumerate(p.legs):
        idx = [names.index(j) for j in leg]
        off = p.lock[:, k] == 0
        err = _angle(qmul(locked.rot[:, idx], qconj(free.rot[:, idx])))
        assert not off.any() or err[off].max() < 1e-9    # unmarked: untouched
        assert err[p.lock[:, k] == 1].max() > 1e-4       # pinned: re-solved
    # (with both on, this story leaves no leg unmarked: the walks are stride-warped and
    # their swings carried, the stands pinned; the stride warp's own marks are checked
    # against unmarked frames below)


def test_the_stride_warp_marks_every_leg_it_changes(synth: dict[str, Any]) -> None:
    """The foot lock off, the stride warp on against off: the frames it leaves
    unmarked (standing, or a ratio of 1) are the clip's legs exactly, and there are
    such frames."""
    from dataclasses import replace

    from padlc.config import DEFAULT

    runs = {}
    for warp in (False, True):
        cfg = replace(DEFAULT.render, lock_feet=False, stride_warp=warp)
        motions, _ = render(synth["doc"], synth["db"], synth["graph"], cfg)
        runs[warp] = dict(motions)["alice"]
    p = _prov(runs[True])
    assert p.lock.any() and not _prov(runs[False]).lock.any()
    names = list(runs[True].skeleton.names)
    unmarked = 0
    for k, leg in enumerate(p.legs):
        idx = [names.index(j) for j in leg]
        off = p.lock[:, k] == 0
        unmarked += int(off.sum())
        err = _angle(qmul(runs[True].rot[:, idx], qconj(runs[False].rot[:, idx])))
        assert not off.any() or err[off].max() < 1e-9
        assert err[p.lock[:, k] > 0.05].max() > 1e-4     # warped: re-solved
    assert unmarked > 10


# padlc why ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def shot(tmp_path_factory: pytest.TempPathFactory, synth: dict[str, Any]) -> dict[str, Any]:
    """The story compiled and rendered on the synthetic database, written as BVH (with
    the story's lines), GLB and USD."""
    from padlc.export import write_gltf, write_usd
    from shots import make_shot

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PADLC_CACHE", str(tmp_path_factory.mktemp("cache")))
        s = make_shot(tmp_path_factory.mktemp("shot"), STORY, str(synth["folder"]))
    tmp, story, pcal_path, planned = s.tmp, s.story, s.pcal, s.planned
    rendering, scene = s.rendering, s.scene
    paths = output_paths(planned.document, str(tmp / "out") + "/", str(pcal_path))
    (tmp / "out").mkdir()
    pipeline.write_rendering(rendering, paths, planned.config, str(synth["folder"]), story)
    write_gltf(tmp / "shot.glb", planned.document, rendering.motions, scene, story,
               str(pcal_path))
    write_usd(tmp / "shot.usda", planned.document, rendering.motions, scene, story,
              str(pcal_path))
    return {"tmp": tmp, "rendering": rendering, "paths": paths, "story": story,
            "pcal": str(pcal_path), "planned": planned}


def test_a_provenance_file_is_written_beside_every_bvh(shot: dict[str, Any]) -> None:
    for name, bvh in shot["paths"].items():
        side = pv.provenance_path(bvh)
        assert side == bvh.with_name(f"{name}.provenance.json") and side.is_file()
        data = json.loads(side.read_text(encoding="utf-8"))
        assert data["format"] == pv.FORMAT and data["subject"] == name
        assert sum(r["count"] for r in data["runs"]) == data["frames"]
        assert all(s["line"] in (7, 8, 9) for s in data["segments"] if s["statement"] > 0)


def _one(text: str) -> dict[str, Any]:
    frames = json.loads(text)["subjects"]
    assert len(frames) == 1 and len(frames[0]["frames"]) == 1
    return dict(frames[0]["frames"][0])


@pytest.mark.parametrize("kind", ["bvh", "glb", "usda"])
def test_why_reads_the_bvh_glb_and_usd(shot: dict[str, Any], kind: str) -> None:
    out = str(shot["paths"]["bob"]) if kind == "bvh" else str(shot["tmp"] / f"shot.{kind}")
    subject = None if kind == "bvh" else "bob"
    mem = _prov(dict(shot["rendering"].motions)["bob"]).with_story(shot["story"], shot["pcal"])
    text, warns = why(out, 30, subject=subject)
    assert not warns
    assert text.startswith("bob, frame 30 of ")
    assert "  statement 2, " in text and "shot.padl:8\n" in text and "PCAL segment: wave" in text
    assert "8 | wave, bob, 0-60, on_right_of(well), object: well, repeat: 2." in text
    assert "wave/wave" in text and "repetition" in text
    for t in (0, 30, 100, 140):
        got = _one(why(out, t, subject=subject, as_json=True)[0])
        want = mem.at(t).to_dict()
        assert abs(got.pop("source_frame") - want.pop("source_frame")) <= pv.TOLERANCE
        # a run's rate is its first: at a run's last frame, the step into it (memory's
        # is the step out of it, the next run's)
        rate = got.pop("rate")
        assert min(abs(rate - want.pop("rate")), abs(rate - mem.at(max(t - 1, 0)).rate)) <= 0.1
        assert got == want
    rng, _ = why(out, 55, 70, subject=subject)
    assert rng.splitlines()[0] == f"bob, frames 55-70 of 0-{mem.frames - 1}"
    assert any("statement 3 walk" in line for line in rng.splitlines())


def test_a_glb_or_usd_answers_for_each_subject(shot: dict[str, Any]) -> None:
    for out in ("shot.glb", "shot.usda"):
        recs, _ = read_records(str(shot["tmp"] / out))
        assert [r.subject for r in recs] == ["alice", "bob"]
        text, _ = why(str(shot["tmp"] / out), 10)
        assert "alice, frame 10" in text and "bob, frame 10" in text


def test_why_errors(shot: dict[str, Any], tmp_path: Path) -> None:
    bvh = str(shot["paths"]["alice"])
    n = _prov(dict(shot["rendering"].motions)["alice"]).frames
    with pytest.raises(InputError, match=rf"frame {n} is out of range: 'alice' has frames "
                                         rf"0-{n - 1}"):
        why(bvh, 0, n)
    with pytest.raises(InputError, match="no subject 'bobb' in it") as exc:
        why(str(shot["tmp"] / "shot.glb"), 3, subject="bobb")
    assert exc.value.first.hint == "did you mean 'bob'?"
    lone = tmp_path / "lone.bvh"
    lone.write_text(Path(bvh).read_text(encoding="utf-8"), encoding="utf-8")
    with pytest.raises(InputError, match=r"lone.bvh: error: it has no provenance file "
                                         r"\(lone.provenance.json\)"):
        why(str(lone), 3)
    with pytest.raises(InputError, match="no such file"):
        why(str(tmp_path / "none.glb"), 3)
    (tmp_path / "bad.provenance.json").write_text('{"format": "padlc-provenance 1"}')
    with pytest.raises(InputError, match="not a padlc provenance record"):
        why(str(tmp_path / "bad.provenance.json"), 3)
    # a BVH changed after its render: the provenance still answers, with a warning
    edited = tmp_path / "edited.bvh"
    edited.write_text(Path(bvh).read_text(encoding="utf-8") + "\n", encoding="utf-8")
    (tmp_path / "edited.provenance.json").write_bytes(pv.provenance_path(bvh).read_bytes())
    _, warns = why(str(edited), 3)
    assert [w.message for w in warns] == [
        "its provenance file (edited.provenance.json) belongs to another version of it: "
        "the BVH changed since it was rendered"]
    for bad in ("x", "5-3", "-1", "1-"):
        with pytest.raises(ValueError):
            parse_frames(bad)
    assert parse_frames("4") == (4, 4) and parse_frames("4-9") == (4, 9)


def test_padlc_why_command(shot: dict[str, Any]) -> None:
    runner = CliRunner()
    r = runner.invoke(cli, ["why", str(shot["tmp"] / "shot.glb"), "30", "--subject", "bob"])
    assert r.exit_code == 0, r.output
    assert "shot.padl:8\n" in r.output and "PCAL segment: wave" in r.output
    r = runner.invoke(cli, ["why", str(shot["paths"]["bob"]), "20-25", "--json"])
    assert r.exit_code == 0 and len(json.loads(r.output)["subjects"][0]["frames"]) == 6
    r = runner.invoke(cli, ["why", str(shot["paths"]["bob"]), "99999"])
    assert r.exit_code == 1 and "error: frame 99999 is out of range" in r.output
    r = runner.invoke(cli, ["why", str(shot["paths"]["bob"]), "a-b"])
    assert r.exit_code == 2


# every output gets one: render into a folder or to OUT_<subject>.bvh, and batch ------------

def _check_beside(bvh: Path, subject: str, story_lines: set[int]) -> dict[str, Any]:
    """The provenance beside ``bvh``: the BVH's hash, every frame, the statements'
    story lines and the PCAL's lines; ``padlc why`` answers from it."""
    import hashlib

    side = pv.provenance_path(bvh)
    assert side.is_file(), side
    data = json.loads(side.read_text(encoding="utf-8"))
    assert data["format"] == pv.FORMAT and data["subject"] == subject
    assert data["bvh_sha256"] == hashlib.sha256(bvh.read_bytes()).hexdigest()
    assert sum(r["count"] for r in data["runs"]) == data["frames"]
    segs = [s for s in data["segments"] if s["statement"] > 0]
    assert segs and {s["line"] for s in segs} <= story_lines
    assert all(p[1] is not None for s in segs for p in s["paths"])     # PCAL lines
    r = CliRunner().invoke(cli, ["why", str(bvh), "10"])
    assert r.exit_code == 0, r.output
    assert r.output.startswith(f"{subject}, frame 10 of ") and "statement " in r.output
    return data


def test_render_writes_provenance_for_every_subject(shot: dict[str, Any], tmp_path: Path
                                                    ) -> None:
    """``padlc render -o FOLDER/`` (a BVH per subject inside it) and ``-o OUT.bvh`` with
    several subjects (``OUT_<subject>.bvh``): a provenance file beside every BVH."""
    pcal_path = shot["pcal"]
    for out, names in ((tmp_path / "renders", {"alice": "alice.bvh", "bob": "bob.bvh"}),
                       (tmp_path / "take.bvh", {"alice": "take_alice.bvh",
                                                "bob": "take_bob.bvh"})):
        arg = str(out) + "/" if out.suffix == "" else str(out)
        r = CliRunner().invoke(cli, ["render", pcal_path, "-o", arg, "-q"],
                               catch_exceptions=False)
        assert r.exit_code == 0, r.output
        folder = out if out.suffix == "" else out.parent
        for subject, file in names.items():
            data = _check_beside(folder / file, subject, {7, 8, 9})
            assert data["pcal"] == pcal_path


def test_batch_render_writes_provenance_beside_every_bvh(tmp_path: Path) -> None:
    """``padlc batch --render``: each BVH gets its OUT.provenance.json as ``padlc render``
    writes it (the same bytes as rendering the batch's PCAL), listed in the stamp; a
    rerun keeps them, and a rerun without ``--render`` removes them with the BVHs.
    (Only the story's spelling differs: render finds it through the PCAL's relative
    path, batch has it as given.)"""
    from padlc.batch import STAMP

    stories = tmp_path / "stories"
    stories.mkdir()
    (stories / "square.toml").write_bytes((ROOT / "examples" / "square.toml").read_bytes())
    (stories / "shot.padl").write_text(STORY, encoding="utf-8")
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["batch", str(stories / "shot.padl"), "-o", str(out),
                                 "--render", "--workers", "0", "-q"], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    folder = out / "shot"
    stamp = json.loads((folder / STAMP).read_text(encoding="utf-8"))
    assert sorted(stamp["outputs"]) == sorted(["shot.pcal", "alice.bvh", "alice.provenance.json",
                                               "bob.bvh", "bob.provenance.json"])
    ref = tmp_path / "ref"
    # the batch renders with RenderConfig's defaults; render's options are given as those
    rc = pipeline.DEFAULT.render
    r = CliRunner().invoke(cli, ["render", str(folder / "shot.pcal"), "-o", str(ref) + "/",
                                 "--method", rc.synthesis, "--window", str(rc.window),
                                 "--cost", rc.cost, "-q"], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    for subject in ("alice", "bob"):
        data = _check_beside(folder / f"{subject}.bvh", subject, {7, 8, 9})
        assert data["pcal"] == str(folder / "shot.pcal")
        assert data["story"] == str(stories / "shot.padl")      # as given to batch
        assert (folder / f"{subject}.bvh").read_bytes() == (ref / f"{subject}.bvh").read_bytes()
        theirs = json.loads(pv.provenance_path(ref / f"{subject}.bvh").read_text("utf-8"))
        assert Path(theirs.pop("story")).resolve() == Path(data.pop("story")).resolve()
        assert data == theirs
    r = CliRunner().invoke(cli, ["batch", str(stories / "shot.padl"), "-o", str(out),
                                 "--render", "--workers", "0", "-q"], catch_exceptions=False)
    assert r.exit_code == 0 and json.loads((out / "summary.json").read_text())[
        "stories"][0]["status"] == "skipped"
    r = CliRunner().invoke(cli, ["batch", str(stories / "shot.padl"), "-o", str(out),
                                 "--workers", "0", "-q"], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in folder.iterdir()) == [STAMP, "shot.pcal"]


# determinism -------------------------------------------------------------------------------

def test_same_bytes_twice(synth: dict[str, Any], tmp_path: Path) -> None:
    from padlc.export import write_gltf

    outs = []
    for k in range(2):
        motions, _ = render(synth["doc"], synth["db"], synth["graph"])
        m = dict(motions)
        folder = tmp_path / str(k)
        folder.mkdir()
        for name, motion in m.items():
            pv.write_beside(folder / f"{name}.bvh", motion, dumps_bvh(motion))
        write_gltf(folder / "shot.glb", synth["doc"], motions)
        outs.append([(folder / f).read_bytes() for f in
                     ("alice.provenance.json", "bob.provenance.json", "shot.glb")])
    assert outs[0] == outs[1]



def test_no_provenance_file_beside_a_device(synth: dict[str, Any]) -> None:
    m = synth["motions"]["alice"]
    assert pv.write_beside("/dev/null", m, dumps_bvh(m)) is None
    assert not Path("/dev/null" + pv.SUFFIX).exists()
    assert pv.provenance_path("out/alice.bvh") == Path("out/alice.provenance.json")
    assert pv.provenance_path("take") == Path("take.provenance.json")
