"""The honest quality report (issue 13): measured against the PCAL's position at
each frame, foot skating as the standard ratio on 30 fps samples, contacts that
round-off cannot flip, and ``stats`` on a written file giving exactly what
``render --report`` gave (padlc.motion.measures, padlc.motion.stats, the sidecar
of padlc.pipeline)."""

from __future__ import annotations

import json
import math
from pathlib import Path as FilePath

import numpy as np
import pytest
from click.testing import CliRunner

from padlc import pcal, pipeline
from padlc.cli import cli
from padlc.config import DEFAULT
from padlc.model import Body
from padlc.motion import measures, stats
from padlc.motion.bvh import read_bvh
from padlc.motion.contacts import foot_joints
from padlc.motion.skeleton import Motion, Skeleton
from padlc.pcal import Document, Path, Subject

ROOT = FilePath(__file__).resolve().parents[1]
CMU = ROOT.parent / "shared" / "mocap" / "cmu"
needs_cmu = pytest.mark.skipif(not (CMU / "walk").is_dir(), reason="shared CMU mocap not present")
H = 100.0
CFG = DEFAULT.measure


def _doc(*paths: tuple) -> Document:
    """paths: (start_xz, end_xz, start_frame, end_frame, action, statement)."""
    out = [Path(1, (float(sx), 0.0, float(sz)), (float(ex), 0.0, float(ez)), f0, f1, action,
                (("statement", float(st)),))
           for (sx, sz), (ex, ez), f0, f1, action, st in paths]
    return Document(30.0, (Subject(1, "alice", Body("human", H, 4.0, 10.0)),), tuple(out))


def _walker(root: np.ndarray, fps: float = 30.0) -> Motion:
    """A root with two feet hanging 50 below it (identity rotations)."""
    names = ("root", "l_leg", "l_foot", "r_leg", "r_foot")
    parents = np.array([-1, 0, 1, 0, 3], np.int64)
    offsets = np.array([[0, 0, 0], [10, -5, 0], [0, -45, 0], [-10, -5, 0], [0, -45, 0]], float)
    chans = (("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"),
             ) + (("Zrotation", "Xrotation", "Yrotation"),) * 4
    skel = Skeleton(names, parents, offsets, chans, (None,) * 5)
    f = root.shape[0]
    trans = np.broadcast_to(offsets, (f, 5, 3)).copy()
    trans[:, 0] = root
    rot = np.zeros((f, 5, 4))
    rot[..., 0] = 1.0
    return Motion(skel, fps, trans, rot)


def _line(x0: float, x1: float, frames: int) -> np.ndarray:
    return np.column_stack([np.linspace(x0, x1, frames), np.full(frames, 50.0),
                            np.zeros(frames)])


# the plan at each frame ------------------------------------------------------------

def test_plan_track_is_the_pcal_timing() -> None:
    d = _doc(((0, 0), (10, 0), 0, 10, "walk", 1), ((10, 0), (10, 10), 11, 20, "walk", 1),
             ((20, 20), (20, 20), 30, 39, "wave", 2))
    pos, covered = measures.plan_track(d.paths, 45)
    # the first run is walked through: the second (same statement, next frame, from
    # its end) continues it, so its end is reached at frame 11, where that one starts
    assert pos[5].tolist() == pytest.approx([50 / 11, 0.0, 0.0])
    assert pos[10].tolist() == pytest.approx([100 / 11, 0.0, 0.0])
    assert pos[11].tolist() == [10.0, 0.0, 0.0]          # the next at its start
    assert pos[15].tolist() == pytest.approx([10.0, 0.0, 40 / 9])
    assert pos[20].tolist() == [10.0, 0.0, 10.0]
    assert pos[25].tolist() == [10.0, 0.0, 10.0]         # a gap holds the last position
    assert pos[42].tolist() == [20.0, 0.0, 20.0]
    assert covered.tolist() == [True] * 21 + [False] * 9 + [True] * 10 + [False] * 5


def test_plan_track_stops_at_the_end_of_a_statement() -> None:
    """Another statement (or action) next is not walked through: the end is reached
    at the end frame, as the renderer's segments reach it."""
    d = _doc(((0, 0), (10, 0), 0, 10, "walk", 1), ((10, 0), (10, 10), 11, 20, "walk", 2))
    pos, _ = measures.plan_track(d.paths, 21)
    assert pos[10].tolist() == [10.0, 0.0, 0.0]
    assert pos[5].tolist() == [5.0, 0.0, 0.0]


def test_position_error_counts_timing_not_only_the_line() -> None:
    # the root runs the whole path in 30 frames of the 60 planned, then waits: on the
    # line all along (old deviation 0), but half the path ahead at frame 29
    d = _doc(((0, 0), (60, 0), 0, 59, "walk", 1))
    root = np.concatenate([_line(0, 60, 30), _line(60, 60, 30)])
    (seg,) = stats.measure(_walker(root), d, "alice").segments
    assert seg.deviation_max == pytest.approx(0.0, abs=1e-9)
    plan = np.linspace(0, 60, 60)
    err = np.abs(root[:, 0] - plan)
    assert seg.error_max == pytest.approx(err.max())
    assert seg.error_mean == pytest.approx(err.mean())
    assert seg.error_max > 0.25 * H
    on_time = stats.measure(_walker(_line(0, 60, 60)), d, "alice")
    assert on_time.error_max == pytest.approx(0.0, abs=1e-9)
    data = stats.measure(_walker(root), d, "alice").to_dict()
    assert data["error_max_h"] == pytest.approx(round(err.max() / H, 6))


# contacts and skating ---------------------------------------------------------------

def test_hysteresis_holds_through_round_off() -> None:
    y = 5.0 + 5e-7 * np.where(np.arange(100) % 2, 1.0, -1.0)     # about the threshold
    plain = y < 5.0
    assert plain.any() and not plain.all()
    held = measures.hysteresis(y < 5.0, y > 6.0)
    assert held.all()
    # it switches on below the low threshold and off only above the high one
    y = np.array([7.0, 5.5, 4.0, 5.5, 5.9, 6.5, 5.5, 4.5])
    assert measures.hysteresis(y < 5.0, y > 6.0).tolist() == \
        [False, False, True, True, True, False, False, True]


def _gait_points(samples: int, slide: float) -> np.ndarray:
    """``(G, 2, 3)`` two feet at 30 fps: each stands 15 samples (sliding ``slide``
    units a sample along +X) and swings 15 samples 30 forward, 40 high (it is
    8 up one sample after lifting off and one before landing)."""
    out = np.zeros((samples, 2, 3))
    for k, phase in enumerate((0, 15)):
        t = (np.arange(samples) + phase) % 30
        swing = t >= 15
        out[:, k, 0] = np.cumsum(np.where(swing, 2.0, slide))
        out[:, k, 1] = np.where(swing, 40.0 * np.sin(np.pi * (t - 14) / 16), 0.0)
        out[:, k, 2] = 10.0 * (1 - 2 * k)
    return out


def test_skating_ratio_counts_planted_feet_sliding_beyond_the_threshold() -> None:
    floor = np.zeros(120)
    clean = measures.skating_steps(_gait_points(120, 0.0), floor, H)
    assert not clean.any()
    # 1 unit per 1/30 s is under 1.4% of 100: not skating; 2 units is, with no speed cap
    assert not measures.skating_steps(_gait_points(120, 1.0), floor, H).any()
    slid = measures.skating_steps(_gait_points(120, 2.0), floor, H)
    assert 0.9 <= slid.mean() <= 1.0          # one foot or the other stands at every step
    # a swinging foot is off the ground (above 5% of the height): not counted
    swing_only = _gait_points(120, 0.0)
    swing_only[..., 1] += 10.0                # both feet 10% up: neither is in contact
    assert not measures.skating_steps(swing_only, floor, H).any()


def test_skating_is_measured_on_30_fps_samples() -> None:
    # a 120 fps clip of feet sliding 0.5 units a frame = 2 units per 1/30 s
    root = _line(0, 0.5 * 479, 480)
    m120 = _walker(root, fps=120.0)
    t = measures.track(m120, (2, 4), H, 0.0)
    assert t.skating.shape == (119,)          # 4 s at 30 fps: 120 samples
    assert t.skating.all()
    slow = measures.track(_walker(_line(0, 0.3 * 479, 480), fps=120.0), (2, 4), H, 0.0)
    assert not slow.skating.any()             # 1.2 units per 1/30 s


def test_stance_and_cadence() -> None:
    pts = _gait_points(300, 0.0)
    stand = measures.stance(pts, np.array([0, 1]), np.zeros(300), H)
    at = measures.strikes(stand)
    # each foot strikes once per 30-sample cycle: 2 strikes a second
    assert measures.cadence_of(at) == pytest.approx(2.0, rel=0.05)
    assert 0.4 <= stand.mean() <= 0.6


def test_frozen_frames() -> None:
    root = _line(0, 60, 60)
    m = _walker(root)
    pos = m.positions()
    # carried along with nothing moving relative to the root: frozen (a statue sliding)
    assert measures.frozen_frames(pos, 30.0, H).all()
    pos2 = pos.copy()
    pos2[:, 2, 1] += 0.5 * np.sin(np.arange(60))             # a foot that moves
    assert not measures.frozen_frames(pos2, 30.0, H).any()
    pos2[20:31, 2, 1] = pos2[20, 2, 1]                        # 11 identical frames
    frozen = measures.frozen_frames(pos2, 30.0, H)
    assert frozen.tolist() == [False] * 20 + [True] * 11 + [False] * 29


def test_floor_is_the_pcal_ground() -> None:
    d = _doc(((0, 0), (60, 0), 0, 59, "walk", 1))
    root = _line(0, 60, 60)
    root[:, 1] = 48.0                      # feet 2 below the floor
    r = stats.measure(_walker(root), d, "alice")
    assert r.floor_min == pytest.approx(-2.0)
    assert r.floor_frames == 60            # below -1% of 100
    assert r.segments[0].floor_frames == 60


# stable under round-off -----------------------------------------------------------

def _perturbed(m: Motion, rng: np.random.Generator, size: float) -> Motion:
    trans = m.trans + rng.uniform(-size, size, m.trans.shape)
    return Motion(m.skeleton, m.fps, trans, m.rot)


def _masks(m: Motion, feet: tuple[int, ...], body: float) -> tuple[np.ndarray, ...]:
    t = measures.track(m, feet, body, 0.0)
    pts, _ = measures.foot_points(m, feet)
    p30 = measures.resample(pts, m.fps)
    contact = measures.ground_contact(p30[..., 1], body)
    return contact, t.stand, t.skating, t.frozen


def test_contacts_do_not_flip_under_round_off_builtin() -> None:
    d = _doc(((0, 0), (120, 0), 0, 149, "walk", 1), ((120, 0), (120, 0), 150, 209, "wave", 2))
    rendering = pipeline.render_document(d)
    (_, m), = rendering.motions
    feet = foot_joints(m.skeleton)
    base = _masks(m, feet, H)
    rng = np.random.default_rng(0)
    for _ in range(3):
        for a, b in zip(base, _masks(_perturbed(m, rng, 1e-6), feet, H), strict=True):
            assert np.array_equal(a, b)


@needs_cmu
def test_contacts_do_not_flip_under_round_off_cmu() -> None:
    m = read_bvh(str(CMU / "walk" / "02_01.bvh"))
    m = m.slice(5, m.frames)
    feet = foot_joints(m.skeleton)
    from padlc.motion.database import standing_height
    body = standing_height(m.skeleton)
    base = _masks(m, feet, body)
    assert base[0].any() and base[1].any()
    rng = np.random.default_rng(1)
    for _ in range(3):
        for a, b in zip(base, _masks(_perturbed(m, rng, 1e-6), feet, body), strict=True):
            assert np.array_equal(a, b)


@needs_cmu
def test_cmu_sources_figures_are_plausible() -> None:
    from padlc.motion.database import load_database
    db = load_database(str(CMU))
    feet = foot_joints(db.skeleton)
    walks = [("walk", c.motion) for c in db.clips if c.action == "walk"]
    sf = measures.source_figures(walks, feet, 30.0)
    # levelled on their floors' planes (retarget.Floor), the walks skate 0.28 of their
    # steps by padlc's report; the independent reader, on the raw files over their
    # feet's lower envelope (bench/quality.py's source_floor), finds 0.27
    assert 0.15 < sf.skate_ratio < 0.35
    assert sf.floor_min == 0.0             # each clip stands on its own lowest foot point
    cad = [c for _, _, c in sf.cadence]
    assert 1.3 < float(np.median(cad)) < 2.2     # foot strikes per second
    assert 1.3 < sf.cadence_at("walk", 0.8 * 30.0) < 2.2
    assert math.isnan(sf.cadence_at("run", 60.0))
    assert sf.frozen_frames == 0


# stats on the written file = the report at render time -------------------------------

def _compile(tmp: FilePath) -> FilePath:
    out = tmp / "v.pcal"
    r = CliRunner().invoke(cli, [str(ROOT / "examples" / "village.padl"), "-o", str(out), "-q"],
                           catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return out


def _render_then_stats(tmp: FilePath, extra: list[str]) -> tuple[dict, dict, FilePath]:
    out = _compile(tmp)
    runner = CliRunner()
    r = runner.invoke(cli, ["render", str(out), *extra, "-o", str(tmp / "r") + "/",
                            "--report", str(tmp / "render.json"), "-q"],
                      catch_exceptions=False)
    assert r.exit_code == 0, r.output
    doc = pcal.read(str(out))
    files = [str(tmp / "r" / f"{s.name}.bvh") for s in doc.subjects]
    for f in files:
        assert pipeline.sidecar_path(f).is_file()
        assert pipeline.sidecar_path(f).name == FilePath(f).name + ".padlc.json"
    r = runner.invoke(cli, ["stats", *files, "--pcal", str(out), "--json",
                            str(tmp / "stats.json"), "-q"], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return (json.loads((tmp / "render.json").read_text()),
            json.loads((tmp / "stats.json").read_text()), out)


def test_stats_on_the_written_file_gives_the_render_report(tmp_path: FilePath) -> None:
    at_render, from_file, out = _render_then_stats(tmp_path, [])
    assert from_file == at_render                     # every figure, joins and seams too
    subj = at_render["subjects"][0]
    assert subj["joins"]                              # the clip joins came from the sidecar
    assert subj["sources"]["clips"] > 0
    for key in ("error_mean", "error_max", "skate_ratio", "floor_min", "floor_frames",
                "planted_median", "planted_p95", "cadence", "frozen_frames", "accel_p99",
                "pop"):
        assert key in subj
    # a BVH changed after the render no longer matches its sidecar: the joins are
    # unknown (and stats says so) rather than wrong
    bvh = tmp_path / "r" / "alice.bvh"
    bvh.write_text(bvh.read_text().replace("\n", "\n", 1) + "\n")
    m, side, warns = pipeline.read_rendered(str(bvh))
    assert side is None and getattr(m, "joins", None) is None
    assert "another version" in warns[0].message


@needs_cmu
def test_stats_on_the_written_file_gives_the_render_report_cmu(tmp_path: FilePath) -> None:
    at_render, from_file, _ = _render_then_stats(tmp_path, ["--bvh-db", str(CMU)])
    assert from_file == at_render
    assert all(s["sources"]["clips"] > 0 for s in at_render["subjects"])


def test_stats_without_a_sidecar_says_what_it_cannot_know(tmp_path: FilePath) -> None:
    out = _compile(tmp_path)
    runner = CliRunner()
    r = runner.invoke(cli, ["render", str(out), "-o", str(tmp_path / "r") + "/", "-q"],
                      catch_exceptions=False)
    assert r.exit_code == 0, r.output
    bvh = tmp_path / "r" / "alice.bvh"
    pipeline.sidecar_path(bvh).unlink()
    r = runner.invoke(cli, ["stats", str(bvh), "--pcal", str(out), "--subject", "alice",
                            "--json", str(tmp_path / "s.json")], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    assert "has no sidecar" in r.output
    assert "no clip database known" in r.output
    data = json.loads((tmp_path / "s.json").read_text())["subjects"][0]
    assert data["joins"] is None and data["sources"] is None
    assert data["rate_min"] is None                   # the playback rate is unknown
    assert data["error_max"] is not None              # the rest is measured all the same


def test_playback_rates_come_from_the_motion() -> None:
    d = _doc(((0, 0), (60, 0), 0, 59, "walk", 1))
    m = _walker(_line(0, 60, 60))
    rates = np.full(60, 0.9)
    rates[:10] = np.nan                                # no clip plays there
    rates[30:] = 1.1
    r = stats.measure(m, d, "alice", rates=rates)
    seg = r.segments[0]
    assert (seg.rate_min, seg.rate_max) == (pytest.approx(0.9), pytest.approx(1.1))
    assert (r.rate_min, r.rate_max) == (pytest.approx(0.9), pytest.approx(1.1))
    from padlc.motion.measures import Rendered
    rm = Rendered(m.skeleton, m.fps, m.trans, m.rot, (), rates)
    assert stats.measure(rm, d, "alice").segments[0].rate_median == seg.rate_median
    assert math.isnan(stats.measure(m, d, "alice").rate_min)


def test_the_older_contacts_are_stable_too_with_a_band() -> None:
    """padlc.motion.contacts.contacts (the foot lock's, and the older foot_skate's)
    takes hysteresis on request; without it the built-in library's planted ankle
    sits exactly on the height threshold."""
    from padlc.motion.contacts import contacts
    d = _doc(((0, 0), (120, 0), 0, 149, "walk", 1))
    (_, m), = pipeline.render_document(d).motions
    pos = m.positions()
    feet = foot_joints(m.skeleton)
    base = contacts(pos, feet, 30.0, H, band=0.1)
    assert base.any()
    rng = np.random.default_rng(2)
    for _ in range(3):
        moved = pos + rng.uniform(-1e-6, 1e-6, pos.shape)
        assert np.array_equal(contacts(moved, feet, 30.0, H, band=0.1),
                              base)


def test_strikes_alternate_and_merge_feet_landing_together() -> None:
    stand = np.zeros((40, 2), bool)
    stand[5:12, 0] = True
    stand[15:22, 1] = True
    stand[24:27, 1] = True                 # the same foot again: a shuffle, not a step
    stand[30:35, 0] = True
    assert measures.strikes(stand, 3).tolist() == [5, 15, 30]
    both = np.zeros((40, 2), bool)
    both[10:20, 0] = True
    both[11:20, 1] = True                  # a jump's landing: one strike
    both[30:35, 1] = True                  # then either foot may strike next
    assert measures.strikes(both, 3).tolist() == [10, 30]


def test_the_table_heads_with_the_honest_figures() -> None:
    d = _doc(((0, 0), (60, 0), 0, 59, "walk", 1))
    root = np.concatenate([_line(0, 60, 30), _line(60, 60, 30)])
    text = stats.format_report([stats.measure(_walker(root), d, "alice")])
    lines = text.splitlines()
    err = np.abs(root[:, 0] - np.linspace(0, 60, 60))
    assert f"position error vs the PCAL mean {100 * err.mean() / H:.1f}%, max " \
        f"{100 * err.max() / H:.1f}%" in lines[1]
    # the feet hang under a root sliding 2.07 a frame for 29 of the 59 steps
    assert f"skating {100 * 29 / 59:.1f}% of steps" in lines[1]
    assert "playback rate unknown" in lines[2]
    assert lines[4].split()[:7] == ["stmt", "action", "frames", "moving", "err", "mean", "err"]
    row = lines[5].split()
    assert row[:4] == ["1", "walk", "0-59", "yes"]
    assert row[5] == f"{100 * err.max() / H:.1f}%"


@pytest.mark.slow
@pytest.mark.parametrize("library", ["builtin", "cmu"])
@pytest.mark.parametrize("story", ["square", "village", "courtyard"])
def test_the_reports_skating_is_what_an_independent_reader_counts(tmp_path: FilePath,
                                                                 story: str, library: str
                                                                 ) -> None:
    """One definition of skating (issue 13): the share of 1/30 s steps in which an ankle
    or toe joint in contact (below 5% of the height) slides more than 1.4% of it.  The
    report's figure (``render --report``) and the independent reader's on the written
    BVH (tests/indep.skating_steps_share, its own forward kinematics and contact loop,
    with the report's 1% hysteresis band) agree within half a percentage point; without the
    band the reader counts fewer contacts, never more skating.  Both read the ground under
    each foot (the reader from the scene's triangles)."""
    import indep
    if library == "cmu" and not (CMU / "walk").is_dir():
        pytest.skip("shared CMU mocap not present")
    import shutil
    for f in (ROOT / "examples").glob(f"{story}.*"):
        shutil.copyfile(f, tmp_path / f.name)
    for f in (ROOT / "examples").glob("*.toml"):
        shutil.copyfile(f, tmp_path / f.name)
    runner = CliRunner()
    r = runner.invoke(cli, [str(tmp_path / f"{story}.padl"), "-o", str(tmp_path / "s.pcal")],
                      catch_exceptions=False)
    assert r.exit_code == 0, r.output
    extra = ["--bvh-db", str(CMU)] if library == "cmu" else []
    r = runner.invoke(cli, ["render", str(tmp_path / "s.pcal"), "-o", str(tmp_path / "r") + "/",
                            "--report", str(tmp_path / "rep.json"), "-q", *extra],
                      catch_exceptions=False)
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "rep.json").read_text())
    doc = pipeline.read_plan(str(tmp_path / "s.pcal")).document
    # the ground under each foot joint, from the scene's own triangles (the village's
    # paths cross a hill); the square's TOML scene is flat: the PCAL's heights
    scene = tmp_path / f"{story}.glb"
    reader = indep.SceneGround(scene) if scene.is_file() else None
    for subj in report["subjects"]:
        take = indep.load(tmp_path / "r" / f"{subj['subject']}.bvh")
        sid = doc.subject(subj["subject"]).id
        ground = indep.plan_positions(doc, sid, np.arange(take.frames, dtype=float))[:, 1]
        if reader is not None:
            under = reader.under(take.positions[:, indep.foot_joints(take)],
                                 0.25 * subj["height"])
            assert not np.isnan(under).any()
            ground = under
        ours = indep.skating_steps_share(take, subj["height"], ground, band=0.01)
        assert abs(subj["skate_ratio"] - ours) <= 0.005, (subj["subject"], subj["skate_ratio"],
                                                         ours)
        assert indep.skating_steps_share(take, subj["height"], ground) <= ours + 1e-12


def _held(clip: Motion, fps: float, start: int) -> Motion:
    """``clip`` as a render at ``fps`` holds it from its frame ``start``: each joint's
    rotation slerped (scipy) and the translations lerped between its frames."""
    from scipy.spatial.transform import Rotation, Slerp

    t = np.arange(clip.frames) / clip.fps
    at = np.arange(start / clip.fps, t[-1] + 1e-9, 1.0 / fps)
    trans = np.stack([np.stack([np.interp(at, t, clip.trans[:, j, c]) for c in range(3)], -1)
                      for j in range(clip.skeleton.size)], 1)
    rot = np.empty((len(at), clip.skeleton.size, 4))
    for j in range(clip.skeleton.size):
        q = clip.rot[:, j]                                         # (w, x, y, z)
        r = Slerp(t, Rotation.from_quat(q[:, [1, 2, 3, 0]]))(at).as_quat()
        rot[:, j] = r[:, [3, 0, 1, 2]]
    return Motion(clip.skeleton, fps, trans, rot)


def test_sources_are_read_as_a_render_at_its_rate_holds_them() -> None:
    from padlc.motion.library import builtin_database

    db = builtin_database()
    feet = foot_joints(db.skeleton)
    run = next(c.motion for c in db.clips if c.name == "run/jog")
    own = measures.source_figures([("run", run)], feet, 30.0)
    # where the 30 fps samples fall on a render's frames, its own frames' reading
    for fps in (30.0, 60.0):
        assert measures.source_figures([("run", run)], feet, 30.0, fps=fps) == own
    # at 24 fps: from each of its frames within a 24 fps frame, as a render holds it
    # (the render's frames slerped between the clip's; a toe leaving the floor between
    # two 30 fps samples reads low and moving: 0.163 of the steps skate, 0.130 at its
    # own frames)
    got = measures.source_figures([("run", run)], feet, 30.0, fps=24.0)
    held = [measures.source_figures([("run", _held(run, 24.0, i))], feet, 30.0)
            for i in range(3)]                                    # 60 / 24: 3 frames
    # (each held motion stands on its own lowest point: the clip's is the same, bar
    # the frames between the clip's it no longer holds)
    steps = [measures._source_track(_held(run, 24.0, i), feet, 30.0, DEFAULT.measure)[0][0]
             for i in range(3)]
    pooled = sum(int(t.skating.sum()) for t in steps) / sum(t.skating.shape[0] for t in steps)
    assert got.skate_ratio == pytest.approx(pooled, abs=1e-12)
    assert got.skate_ratio > own.skate_ratio + 0.02
    assert got.accel_p99 == pytest.approx(np.percentile(np.concatenate(
        [t.accel for t in steps]), DEFAULT.measure.clip_step_percentile), rel=1e-9)
    assert got.cadence[0][2] == pytest.approx(held[0].cadence[0][2], rel=0.02)
