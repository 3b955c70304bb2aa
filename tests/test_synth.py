"""Path following: PCAL paths + motion graph -> one subject's animation.

Hand-made PCAL documents are rendered on six CMU clips (3 walks, 2 runs,
1 jump) copied into tmp_path (read from ../shared/mocap/cmu, never copied
into the repository; skipped when it is missing).  PADLC_CACHE always points
into tmp_path.  The subject is 30 units tall and the document runs at 30 fps.
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from padlc.config import DEFAULT
from padlc.model import Body
from padlc.motion import contacts, stats, steps
from padlc.motion.bvh import dumps_bvh
from padlc.motion.database import ClipDatabase, facing, load_database
from padlc.motion.graph import MotionGraph, build_graph
from padlc.motion.segments import segments_of
from padlc.motion.skeleton import Motion
from padlc.motion.synth import render_subject
from padlc.pcal import Document, Subject
from padlc.pcal import Path as PcalPath

CMU = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "cmu"
needs_cmu = pytest.mark.skipif(not CMU.is_dir(), reason=f"no CMU clips at {CMU}")

CLIPS = {"walk": ("02_01", "07_01", "08_01"), "run": ("09_01", "09_02"), "jump": ("13_39",)}
HEIGHT = 30.0
FPS = 30.0
ALICE = Subject(1, "alice", Body("human", HEIGHT, 4.0, 10.0))

Vec = tuple[float, float, float]


@pytest.fixture(autouse=True)
def _cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PADLC_CACHE", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def cmu(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[ClipDatabase, MotionGraph]]:
    if not CMU.is_dir():
        pytest.skip(f"no CMU clips at {CMU}")
    root = tmp_path_factory.mktemp("db")
    for action, stems in CLIPS.items():
        (root / action).mkdir()
        for s in stems:
            shutil.copyfile(CMU / action / f"{s}.bvh", root / action / f"{s}.bvh")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PADLC_CACHE", str(tmp_path_factory.mktemp("cache")))
        db = load_database(root)
        yield db, build_graph(db)


def _path(start: Vec, end: Vec, f0: int, f1: int, action: str, statement: int | None = 1,
          **params: float) -> PcalPath:
    extra: tuple[tuple[str, float], ...] = (() if statement is None
                                            else (("statement", float(statement)),))
    extra += tuple((k, float(v)) for k, v in params.items())
    return PcalPath(1, start, end, f0, f1, action, extra)


def _doc(*paths: PcalPath) -> Document:
    return Document(FPS, (ALICE,), tuple(paths))


def _render(cmu: tuple[ClipDatabase, MotionGraph], doc: Document) -> tuple[Motion, list]:
    db, g = cmu
    return render_subject(db, g, doc, 1)


def _heading(m: Motion) -> np.ndarray:
    """(F,) unwrapped body heading of a rendered motion, radians."""
    return np.unwrap(facing(m.skeleton, m.positions(), m.rot))


# segments ------------------------------------------------------------------------------

def test_segments_group_consecutive_paths_by_statement_and_action() -> None:
    paths = (
        _path((0, 0, 0), (10, 0, 0), 0, 29, "walk", 1),
        _path((10, 0, 0), (10, 0, 10), 30, 59, "walk", 1),            # same statement: joined
        _path((10, 0, 10), (10, 0, 10), 60, 89, "jump", 1, repeat=2),  # another action
        _path((10, 0, 10), (20, 0, 10), 90, 119, "walk", 2),           # another statement
        _path((20, 0, 10), (30, 0, 10), 130, 150, "walk", 2),          # not consecutive
        _path((30, 0, 10), (30, 0, 20), 151, 170, "run", None),        # no statement
        _path((30, 0, 20), (40, 0, 20), 171, 190, "run", None),
    )
    segs = segments_of(paths)
    assert [(s.statement, s.action, s.start_frame, s.end_frame) for s in segs] == [
        (1, "walk", 0, 59), (1, "jump", 60, 89), (2, "walk", 90, 119), (2, "walk", 130, 150),
        (-1, "run", 151, 190)]
    # knots: the paths' start frames, then the last path's end frame
    assert segs[0].knots.tolist() == [0, 30, 59]
    assert segs[0].points.tolist() == [[0, 0, 0], [10, 0, 0], [10, 0, 10]]
    assert segs[1].knots.tolist() == [60, 89]
    assert segs[3].knots.tolist() == [130, 150]
    assert segs[4].knots.tolist() == [151, 171, 190]
    assert segs[4].points.tolist() == [[30, 0, 10], [30, 0, 20], [40, 0, 20]]
    assert [s.repeat for s in segs] == [1, 2, 1, 1, 1]
    assert [s.moving for s in segs] == [True, False, True, True, True]
    assert segments_of(()) == []


# moving ----------------------------------------------------------------------------------

A: Vec = (10.0, 0.0, 20.0)
B: Vec = (58.0, 0.0, 84.0)           # 80 units from A, diagonally


def _straight(cmu: tuple[ClipDatabase, MotionGraph]) -> Motion:
    m, warns = _render(cmu, _doc(_path(A, B, 0, 119, "walk")))
    assert warns == []
    return m


def _lateral(xz: np.ndarray, a: Vec, b: Vec) -> tuple[np.ndarray, np.ndarray]:
    """(along, across) coordinates of points xz (n, 2) in the frame of the line a -> b."""
    p, q = np.array([a[0], a[2]]), np.array([b[0], b[2]])
    d = (q - p) / np.linalg.norm(q - p)
    rel = xz - p
    return rel @ d, rel @ np.array([-d[1], d[0]])


@needs_cmu
def test_straight_walk_starts_and_ends_on_the_path(cmu: tuple) -> None:
    m = _straight(cmu)
    assert m.frames == 120
    assert m.fps == FPS
    xz = m.root[:, [0, 2]]
    assert np.linalg.norm(xz[0] - [A[0], A[2]]) < 0.1 * HEIGHT
    assert np.linalg.norm(xz[119] - [B[0], B[2]]) < 0.1 * HEIGHT
    along, _ = _lateral(xz, A, B)
    assert np.all(np.diff(along) > 0)              # always forward
    h = _heading(m)                                # and facing the way it goes
    want = math.atan2(B[0] - A[0], B[2] - A[2])
    err = np.degrees(np.angle(np.exp(1j * (h - want))))
    assert np.abs(err).max() < 20.0


@needs_cmu
def test_straight_walk_stays_within_five_percent_of_height_of_the_line(cmu: tuple) -> None:
    m = _straight(cmu)
    _, across = _lateral(m.root[:, [0, 2]], A, B)
    assert np.abs(across).max() <= 0.05 * HEIGHT, np.abs(across).max()


@needs_cmu
def test_straight_walk_starts_without_a_lurch(cmu: tuple) -> None:
    m = _straight(cmu)
    step = np.linalg.norm(np.diff(m.root[:, [0, 2]], axis=0), axis=1)
    per_frame = 80.0 / 119
    assert step.max() < 1.5 * per_frame, (step[:5], per_frame)


@needs_cmu
def test_l_shaped_path_turns_by_ninety_degrees_smoothly(cmu: tuple) -> None:
    doc = _doc(_path((0, 0, 0), (60, 0, 0), 0, 89, "walk"),
               _path((60, 0, 0), (60, 0, 60), 90, 179, "walk"))
    m, warns = _render(cmu, doc)
    assert warns == []
    assert m.frames == 180
    h = _heading(m)
    turn = math.degrees(float(h[-15:].mean() - h[:15].mean()))
    assert -110.0 < turn < -70.0, turn                   # +X (90 deg) to +Z (0 deg)
    assert np.degrees(np.abs(np.diff(h))).max() < 30.0   # blended, not snapped
    xz = m.root[:, [0, 2]]
    assert np.linalg.norm(xz[-1] - [60, 60]) < 0.1 * HEIGHT


# stationary --------------------------------------------------------------------------

@needs_cmu
def test_stationary_jump_with_repeat_plays_in_place(cmu: tuple) -> None:
    point: Vec = (20.0, 0.0, 30.0)
    m, warns = _render(cmu, _doc(_path(point, point, 0, 89, "jump", repeat=2)))
    # two plays of a 2.9 s take in 3 s: played at 1.94x, and said (nothing else is)
    assert [w.message for w in warns] == [
        "'alice' plays 'jump' 2 times in 3.0 s at 1.94x its clip's pace (one play takes "
        "2.9 s)"]
    assert m.frames == 90
    off = np.linalg.norm(m.root[:, [0, 2]] - [point[0], point[2]], axis=1)
    assert off.max() < 0.5 * HEIGHT, off.max()
    # it plays: the body moves (a jump, not a held pose)
    assert steps.frame_steps(m.positions()).max() > 0.01 * HEIGHT
    assert np.allclose(np.linalg.norm(m.rot, axis=-1), 1.0, atol=1e-9)


@needs_cmu
def test_an_action_the_database_lacks_warns_and_stands(cmu: tuple) -> None:
    db, _ = cmu
    point: Vec = (20.0, 0.0, 30.0)
    m, warns = _render(cmu, _doc(_path(point, point, 0, 59, "wave", 1),
                                 _path(point, point, 60, 89, "wave", 2)))
    assert len(warns) == 1                               # once per action
    assert warns[0].severity == "warning"
    assert "'wave'" in warns[0].message
    assert "alice" in warns[0].message
    assert m.frames == 90
    assert "playing" in warns[0].message                 # says what it plays instead
    pos = m.positions()
    # it stands: upright, in place, feet down -- and it is not a statue
    off = np.linalg.norm(m.root[:, [0, 2]] - [point[0], point[2]], axis=1)
    assert off.max() < 0.1 * HEIGHT
    steps_ = np.linalg.norm(np.diff(pos - pos[:, :1], axis=0), axis=2).max(axis=1)
    assert (steps_ < 1e-6 * HEIGHT).sum() < 3, "no held frames"
    assert steps_.max() < 0.02 * HEIGHT, "standing material moves slowly"
    feet = list(contacts.foot_joints(db.skeleton))
    assert pos[:, feet, 1].min(axis=1).max() < 0.08 * HEIGHT


# seams -------------------------------------------------------------------------------------

@needs_cmu
def test_gap_between_statements_is_filled_without_a_pop(cmu: tuple) -> None:
    db, _ = cmu
    doc = _doc(_path((0, 0, 0), (40, 0, 0), 0, 59, "walk", 1),
               _path((40, 0, 0), (40, 0, 40), 90, 149, "walk", 2))
    m, warns = _render(cmu, doc)
    assert warns == []
    assert m.frames == 150
    norms = np.linalg.norm(m.rot, axis=-1)
    assert np.allclose(norms, 1.0, atol=1e-9)            # no zero quaternion anywhere
    # the gap holds the subject where statement 1 left it
    gap = m.root[60:90, [0, 2]]
    assert np.linalg.norm(gap - [40, 0], axis=1).max() < 0.1 * HEIGHT
    # no pop: the largest joint step around each seam stays below twice the 99th
    # percentile of the clips' own frame steps (same height and fps); the first 5
    # frames of every clip are left out, as clip_steps asks (a kept CMU T-pose
    # lead-in would move the percentile)
    refs = [c.motion.slice(5, c.frames) for c in db.clips]
    p99 = float(np.percentile(steps.clip_steps(refs, HEIGHT, FPS), 99))
    moves = steps.frame_steps(m.positions())
    for t0 in (60, 90):
        seam = float(moves[t0 - 2:t0 + 2].max())
        assert seam < 2 * p99, (t0, seam, p99)


# determinism ---------------------------------------------------------------------------

@needs_cmu
def test_rendering_is_deterministic(cmu: tuple, tmp_path: Path) -> None:
    doc = _doc(_path((0, 0, 0), (40, 0, 0), 0, 59, "walk", 1),
               _path((40, 0, 0), (40, 0, 0), 60, 99, "jump", 2),
               _path((40, 0, 0), (40, 0, 60), 110, 159, "run", 3))
    m1, w1 = _render(cmu, doc)
    m2, w2 = _render(cmu, doc)
    assert w1 == w2
    assert np.array_equal(m1.trans, m2.trans)
    assert np.array_equal(m1.rot, m2.rot)
    text = dumps_bvh(m1)
    assert text == dumps_bvh(m2)
    # a database loaded afresh renders the same animation
    db, _ = cmu
    again = load_database(db.folder)
    m3, _ = render_subject(again, build_graph(again), doc, 1)
    assert dumps_bvh(m3) == text


# turns between statements ---------------------------------------------------------------

@pytest.fixture(scope="module")
def builtin() -> tuple[ClipDatabase, MotionGraph]:
    from padlc.motion.library import builtin_database
    db = builtin_database()
    return db, build_graph(db)


#: Degrees per frame at 30 fps: RenderConfig.max_turn_rate (150 degrees/s, 5 a
#: frame) plus the gait's own sway of the hips (at least 3 degrees a frame; a clip
#: library's own largest, :func:`_own_turn`: the CMU runs 09_01 and 09_02 turn their
#: hips by up to 3.6 degrees a frame with each stride).
TURN_BOUND = 8.0


def _own_turn(db: ClipDatabase, actions: set[str]) -> float:
    """The largest turn of the hips' facing from one 30 fps frame to the next in the
    clips of ``actions`` themselves, degrees."""
    step = max(int(round(db.fps / FPS)), 1)
    out = 0.0
    for c in db.clips:
        if c.action in actions and c.frames > 2 * step:
            f = np.unwrap(facing(db.skeleton, c.pos, c.motion.rot))[::step]
            out = max(out, float(np.degrees(np.abs(np.diff(f))).max()))
    return out

SHARP_CORNERS = {
    # two walks meeting at a 150-degree corner
    "walk-150": (_path((0, 0, 0), (60, 0, 0), 0, 89, "walk", 1),
                 _path((60, 0, 0), (60 - 52.0, 0, 30.0), 90, 179, "walk", 2)),
    # the path doubles back: one statement there, the next one back
    "walk-180": (_path((0, 0, 0), (60, 0, 0), 0, 89, "walk", 1),
                 _path((60, 0, 0), (0, 0, 0), 90, 179, "walk", 2)),
    # a run turning 165 degrees at speed
    "run-165": (_path((0, 0, 0), (80, 0, 0), 0, 69, "run", 1),
                _path((80, 0, 0), (80 - 77.3, 0, 20.7), 70, 139, "run", 2)),
    # standing (an action the CMU set lacks), then walking off behind itself
    "stand-180": (_path((0, 0, 0), (0, 0, 0), 0, 40, "stand", 1),
                  _path((0, 0, 0), (0, 0, -60), 41, 130, "walk", 2)),
}


def _turns_smoothly(lib: tuple[ClipDatabase, MotionGraph], paths: tuple) -> None:
    doc = _doc(*paths)
    m, _ = render_subject(*lib, doc, 1)
    seam = paths[1].start_frame
    h = _heading(m)
    rate = np.degrees(np.abs(np.diff(h)))
    bound = max(TURN_BOUND, DEFAULT.render.max_turn_rate / FPS + _own_turn(
        lib[0], {p.action for p in paths}))
    assert rate.max() < bound, (int(rate.argmax()), float(rate.max()), bound)
    # it does turn: the heading at the end is the second statement's direction
    (x0, _, z0), (x1, _, z1) = paths[1].start, paths[1].end
    want = math.atan2(x1 - x0, z1 - z0)
    err = math.degrees(float(np.angle(np.exp(1j * (h[-10:].mean() - want)))))
    assert abs(err) < 20.0, err
    # ... around the seam, not afterwards (the turn is centred on the corner)
    first = math.atan2(paths[0].end[0] - paths[0].start[0],
                       paths[0].end[2] - paths[0].start[2]) if paths[0].start != paths[0].end \
        else float(h[0])
    total = abs(float(np.angle(np.exp(1j * (want - first)))))
    done = abs(float(np.angle(np.exp(1j * (h[seam] - h[seam - 40])))))
    assert 0.2 * total < done < 0.8 * total, (math.degrees(done), math.degrees(total))
    # and the root keeps to the path as before, each statement on time
    rep = stats.measure(m, doc, "alice")
    for s in rep.segments:
        if s.moving:
            assert s.deviation_mean < 0.05 * HEIGHT, s
            assert s.arrival_error <= 1, s
    assert np.isfinite(m.positions()).all()


@pytest.mark.parametrize("case", sorted(SHARP_CORNERS))
def test_heading_turns_smoothly_between_statements_builtin(builtin: tuple, case: str) -> None:
    _turns_smoothly(builtin, SHARP_CORNERS[case])


@needs_cmu
@pytest.mark.parametrize("case", sorted(SHARP_CORNERS))
def test_heading_turns_smoothly_between_statements_cmu(cmu: tuple, case: str) -> None:
    _turns_smoothly(cmu, SHARP_CORNERS[case])


def test_path_heading_rounds_corners_and_reversals() -> None:
    from padlc.motion.heading import path_heading
    xz = np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0]])     # +Z, then a right angle to +X
    s = np.array([0.0, 5.0, 10.0, 15.0, 20.0])
    h = np.degrees(path_heading(xz, s, 2.0))
    assert h.tolist() == pytest.approx([0.0, 0.0, 45.0, 90.0, 90.0])
    # doubling back turns through 180 degrees at a steady rate, no flip
    back = np.array([[0.0, 0.0], [0.0, 10.0], [0.0, 0.0]])
    s = np.linspace(6.0, 14.0, 9)
    h = np.degrees(path_heading(back, s, 4.0))
    assert abs(h[-1] - h[0]) == pytest.approx(180.0)
    assert np.allclose(np.abs(np.diff(h)), 22.5)


def test_limit_rate_centres_a_jump_and_keeps_slow_changes() -> None:
    from padlc.motion.heading import limit_rate
    x = np.concatenate([np.zeros(20), np.full(20, 10.0)])
    y = limit_rate(x, 1.0)
    assert np.abs(np.diff(y)).max() <= 1.0 + 1e-12
    assert y[:14].tolist() == [0.0] * 14
    assert y[26:].tolist() == [10.0] * 14
    assert y[20] - 5.0 == pytest.approx(0.5)              # centred on the jump
    slow = np.linspace(0.0, 5.0, 30)
    assert np.allclose(limit_rate(slow, 1.0), slow)


# joins -------------------------------------------------------------------------------------

@needs_cmu
def test_render_lists_its_joins_and_the_report_measures_each(cmu: tuple) -> None:
    doc = _doc(_path((0, 0, 0), (150, 0, 0), 0, 239, "walk", 1),
               _path((150, 0, 0), (150, 0, 0), 240, 299, "jump", 2, repeat=3))
    m, _ = _render(cmu, doc)
    assert isinstance(m.joins, tuple)
    assert list(m.joins) == sorted(set(m.joins))
    assert 240 in m.joins                                # the statement start
    inside = [j for j in m.joins if 0 < j < 240]
    assert inside, m.joins                               # clips joined along the walk
    rep = stats.measure(m, doc, "alice")
    assert rep.joins == m.joins
    walk = rep.segments[0]
    assert walk.seams == len(inside)
    assert walk.seam_frame > 0


@pytest.mark.parametrize("method", ["graph", "matching"])
def test_clips_that_do_not_travel_are_warned_not_joined_by_thousands(tmp_path: Path,
                                                                     method: str) -> None:
    """A walk/ folder holding a standing clip: the path cannot be covered by
    travel, so the renderer stops joining clips early and says why (both synthesis
    methods: motion matching plays it along the path, and says so too)."""
    import dataclasses

    from padlc import pcal
    from padlc.motion.database import load_database
    from padlc.motion.graph import build_graph
    from padlc.motion.library import write_library
    from padlc.motion.render import render

    lib = tmp_path / "lib"
    write_library(lib, 30.0, 30.0)
    db_dir = tmp_path / "db" / "walk"
    db_dir.mkdir(parents=True)
    (db_dir / "idle.bvh").write_bytes((lib / "idle" / "idle.bvh").read_bytes())
    db = load_database(tmp_path / "db", cache=False)
    doc = pcal.loads("pcal 1.\nfps 30.\nsubject 1 a: human, height 30, width 4, arm 10.\n"
                     "path 1: (0, 0, 0), (40, 0, 0), 0, 180, walk.\n")
    cfg = dataclasses.replace(DEFAULT.render, synthesis=method)
    results, warns = render(doc, db, build_graph(db, 10, "paper"), cfg)
    assert results[0][1].frames == 181
    assert any("hardly travel" in w.message for w in warns)


def test_smooth_path_rounds_kinks_keeps_stands_and_cuts() -> None:
    """synth.smooth_path: a velocity step becomes a ramp (the acceleration falls by the
    kernel's width) and the shift stays within 0.4 x step x sigma; a standing stretch
    stays put; a cut (a statement starting elsewhere, segments.cuts) is not smeared."""
    from padlc.motion.synth import smooth_path
    sigma = 2.4                                                        # frames
    v = np.r_[np.zeros(30), np.full(30, 1.0), np.zeros(30)]          # units per frame
    x = np.cumsum(v)
    x[75:] += 50.0                                                      # a jump at 75
    pivot = np.stack([x, np.zeros_like(x)], axis=1)
    trans = np.zeros((len(x), 2, 3))
    trans[:, 0, 0], trans[:, 1, 0] = x + 0.25, 7.0                     # a sway, a child
    before = pivot.copy()
    smooth_path(trans, pivot, sigma, [75])
    shift = pivot[:, 0] - before[:, 0]
    assert np.allclose(trans[:, 0, 0] - 0.25, pivot[:, 0]) and np.all(trans[:, 1, 0] == 7.0)
    assert np.abs(shift).max() <= 0.4 * 1.0 * sigma + 1e-9
    assert np.allclose(shift[:15], 0.0) and np.allclose(shift[-8:], 0.0)
    a0 = np.abs(np.diff(before[:70, 0], n=2)).max()
    a1 = np.abs(np.diff(pivot[:70, 0], n=2)).max()
    assert a1 < a0 / (2 * sigma)
    assert pivot[75, 0] - pivot[74, 0] > 45.0, "the jump stays a jump"


def test_foot_lock_correction_never_snaps() -> None:
    """footlock._slew: the correction moves from one pin to the next over frames, no
    step longer than allowed (forwards and backwards), and a hold (steps as long as the
    foot's own motion) passes unchanged."""
    from padlc.motion.footlock import _slew
    x = np.zeros((40, 3))
    x[20:, 2] = 6.8                                    # a pin-to-pin jump of 6.8 units
    step = np.full(40, 0.5)
    out = _slew(x, step)
    d = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert d.max() <= 0.5 + 1e-12
    assert out[0, 2] == 0.0 and out[-1, 2] == 6.8     # both pins are still reached
    assert np.allclose(out[:20, 2] + out[::-1][:20, 2], 6.8)   # spread evenly either side
    hold = np.cumsum(np.full((20, 3), 0.3), axis=0)
    assert np.array_equal(_slew(hold, np.full(20, 0.6)), hold)
    # (a NaN frame stays one frame: the frames after it are their own again)
    from padlc.motion.footlock import _clamp
    gap = np.cumsum(np.ones((8, 3)), axis=0)
    gap[3, 0] = np.nan
    got = _clamp(gap, np.full(8, np.inf), np.zeros((8, 3)), np.full(8, np.inf))
    assert np.isnan(got[3, 0]) and np.array_equal(got[4:], gap[4:])


def test_foot_lock_correction_never_pushes_a_foot_on() -> None:
    """footlock._slew with the foot's own way (``ahead``): a correction may hold the
    foot back as fast as its steps allow (the pin cancels the foot's motion), but it
    moves the foot on along its way by no more than ``cap`` a frame -- a pin ahead of
    a fast low swing drew the foot there faster than the swing itself (a pop)."""
    from padlc.motion.footlock import _slew
    ahead = np.tile([0.0, 0.0, 1.0], (40, 1))          # the foot moves along +z
    step, cap = np.full(40, 2.0), np.full(40, 0.25)
    on = np.zeros((40, 3))
    on[20:, 2] = 3.0                                   # a correction jumping forward ...
    out = _slew(on, step, ahead, cap)
    d = np.diff(out, axis=0)
    assert d[:, 2].max() <= 0.25 + 1e-12
    assert out[0, 2] == 0.0 and out[-1, 2] == 3.0
    back = -on                                         # ... and one jumping back
    held = _slew(back, step, ahead, cap)
    assert np.diff(held, axis=0)[:, 2].min() < -1.0    # as fast as the steps allow
    assert np.abs(np.diff(held, axis=0)).max() <= 2.0 + 1e-12
    assert np.array_equal(_slew(on, step), _slew(on, step, None, None))


LEG_H = 30.0


def _one_leg(fps: float, frames: int, low: tuple[int, int], speed: float) -> Motion:
    """A straight leg (hip, knee, ankle) under hips moving along +Z at ``speed``
    heights/s; the ankle 2 % H over the floor on frames ``low`` (inclusive), 20 % H
    elsewhere."""
    from padlc.motion.skeleton import Skeleton

    names = ("Hips", "RightUpLeg", "RightLeg", "RightFoot")
    offsets = np.array([[0.0, 0.0, 0.0], [-0.1, 0.0, 0.0], [0.0, -0.25, 0.0],
                        [0.0, -0.25, 0.0]]) * LEG_H
    rot_ch = ("Zrotation", "Xrotation", "Yrotation")
    skel = Skeleton(names, np.array([-1, 0, 1, 2]), offsets,
                    (("Xposition", "Yposition", "Zposition") + rot_ch, rot_ch, rot_ch, rot_ch),
                    (None, None, None, (0.0, -0.02 * LEG_H, 0.05 * LEG_H)))
    trans = np.tile(offsets, (frames, 1, 1))
    trans[:, 0, 2] = np.arange(frames) / fps * speed * LEG_H
    trans[:, 0, 1] = 0.7 * LEG_H
    trans[low[0]:low[1] + 1, 0, 1] = 0.52 * LEG_H
    rot = np.tile([1.0, 0.0, 0.0, 0.0], (frames, 4, 1))
    return Motion(skel, fps, trans, rot)


@pytest.mark.parametrize(("fps", "frames", "pinned"),
                         [(24.0, 2, True), (30.0, 3, True), (30.0, 2, False)])
def test_a_run_stance_of_two_frames_at_24_fps_is_pinned(fps: float, frames: int,
                                                        pinned: bool) -> None:
    """A contact of ``lock_min_seconds`` or more, in whole frames, is pinned: two frames
    at 24 fps (a run's stance: three at least, before, and the courtyard cat's feet slid
    through their stances on the CMU runs), three at 30; two at 30 fps are not (they
    held the PyMO rig's heel strikes up); with ``lock_min_seconds`` past it, none is."""
    from padlc.motion.footlock import lock_feet

    low = (20, 20 + frames - 1)
    motion = _one_leg(fps, 40, low, 0.2)
    ankle = 3
    for cfg, want in ((DEFAULT.render, pinned),
                      (replace(DEFAULT.render, lock_min_seconds=0.2), False)):
        weights: dict[int, np.ndarray] = {}
        out = lock_feet(motion, LEG_H, config=cfg, weights=weights)
        w = weights.get(ankle, np.zeros(motion.frames))
        assert bool((w[low[0]:low[1] + 1] > 0.99).all()) == want, (fps, w[16:26])
        p = out.positions()[:, ankle, :]
        moved = float(np.linalg.norm(p[low[1], [0, 2]] - p[low[0], [0, 2]]))
        if want:            # held where it stood (it slid 0.2 heights/s)
            assert moved < 1e-3 * LEG_H
        else:
            assert moved > 0.9 * 0.2 * LEG_H * (frames - 1) / fps


def test_a_sliding_contact_is_held_where_it_came_down_but_no_higher_than_it_settles(
) -> None:
    """A foot the synthesis slides through its stance (the body outpacing the clip) is
    pinned where it came down, across the floor; its ankle came down heel first,
    3.5 % H up, and sinks to 2 % as the foot flattens.  The pin holds it there across
    the floor but lets it sink: held at its landing's height, the foot hovered 1.5 % H
    over where the clip set it down for the rest of the stance (and a hovering foot
    skates no step in the measure).  Its height is the ankle's where it is slowest, the
    heart of the contact, as an unsliding contact's pin is."""
    from padlc.motion.footlock import SLIDING, lock_feet

    fps, low, speed = 30.0, (20, 33), 0.2
    motion = _one_leg(fps, 50, low, speed)
    assert speed * (low[1] - low[0]) / fps > SLIDING          # it slides: held at landing
    trans = motion.trans.copy()
    trans[low[0]:low[0] + 2, 0, 1] += 0.015 * LEG_H            # heel strike, then flat
    # the body slows through mid-stance, as a walk's does (the contact's heart)
    v = speed * LEG_H / fps * (1.0 - 0.5 * np.exp(-0.5 * ((np.arange(50) - 27) / 3.0) ** 2))
    trans[:, 0, 2] = np.r_[0.0, np.cumsum(v[1:])]
    motion = Motion(motion.skeleton, fps, trans, motion.rot)
    ankle = 3
    weights: dict[int, np.ndarray] = {}
    out = lock_feet(motion, LEG_H, weights=weights)
    w = weights.get(ankle, np.zeros(motion.frames))
    flat = np.arange(low[0] + 2, low[1] + 1)
    assert (w[flat] > 0.99).all(), w[low[0]:low[1] + 1]
    p, q = out.positions()[:, ankle], motion.positions()[:, ankle]
    assert np.ptp(p[flat][:, [0, 2]], axis=0).max() < 1e-3 * LEG_H     # held
    assert float(np.linalg.norm(p[flat[0], [0, 2]] - q[low[0], [0, 2]])) < 0.02 * LEG_H
    # (about the heart: later the body walks on from the pin and the straight leg, at
    # full stretch, cannot reach down so far)
    heart = np.arange(low[0] + 2, 31)
    assert (p[heart, 1] <= q[heart, 1] + 0.003 * LEG_H).all(), \
        (p[heart, 1] - q[heart, 1]) / LEG_H


def test_a_foot_that_came_down_high_settles_on_the_floor() -> None:
    """A standing foot (frames 20-35 low, not sliding) comes down 1.5 % H high for
    four frames, then stands on the floor, as a foot landing heel first sinks as it
    flattens.  Pinned at its slowest frame's height, the first, it stood 1.5 % H over
    the floor for the whole stance (the built-in village's alice, 2.9 % for 20 frames).
    Given the floor, the pin keeps no higher than the synthesised ankle, down to where
    the foot's lowest point (its End Site) stands on the floor; never lower."""
    from padlc.motion.footlock import lock_feet
    from padlc.motion.measures import foot_points

    low = (20, 35)
    motion = _one_leg(30.0, 50, low, 0.0)
    trans = motion.trans.copy()
    trans[20:24, 0, 1] += 0.015 * LEG_H
    motion = Motion(motion.skeleton, motion.fps, trans, motion.rot)
    ankle = 3

    def lowest(m: Motion) -> np.ndarray:
        return foot_points(m, [ankle])[0][..., 1].min(axis=1)

    ground = float(lowest(motion)[30])                 # the flat foot's, on the floor
    floor = np.full(motion.frames, ground)
    stand = np.arange(26, low[1] + 1)
    held = lowest(lock_feet(motion, LEG_H))
    assert (held[stand] - ground > 0.012 * LEG_H).all()         # (the old pin: hovering)
    out = lowest(lock_feet(motion, LEG_H, floor=floor))
    assert np.abs(out[stand] - ground).max() < 0.001 * LEG_H
    # a floor higher than the synthesised foot: the pin is not raised to it
    up = lowest(lock_feet(motion, LEG_H, floor=floor + 0.05 * LEG_H))
    assert (up[stand] <= held[stand] + 1e-9).all()


def test_a_contact_across_a_turn_on_the_spot_takes_the_turns_heading_from_its_end(
) -> None:
    """The body turns 90 degrees on the spot over frames 20-30 while the foot stands
    (frames 10-45 low).  The lock holds a planted foot's heading: without ``turned``,
    at its stand's heading to the end of the contact, where the turn's steps
    (turnstep) had left it turned with the body, so that it swivelled back about its
    ankle as the walk set off (the built-in square's bob, 118 degrees).  With the
    turn's last frame in ``turned``, from there on it keeps the heading the turn gave
    it; before, the stand's."""
    from padlc.motion.footlock import lock_feet
    from padlc.motion.skeleton import heading, qyaw, world_transforms

    fps, frames = 30.0, 60
    motion = _one_leg(fps, frames, (10, 45), 0.0)
    rot = motion.rot.copy()
    turn = np.radians(np.clip((np.arange(frames) - 20) / 10.0, 0.0, 1.0) * 90.0)
    rot[:, 0] = qyaw(turn)
    motion = Motion(motion.skeleton, fps, motion.trans, rot)
    ankle = 3

    def foot_heading(m: Motion) -> np.ndarray:
        wq, _ = world_transforms(m.skeleton, m.trans, m.rot)
        return np.degrees(heading(wq[:, ankle]))

    still = np.zeros(frames, bool)
    still[5:50] = True                      # the body stands (idle material)
    held = foot_heading(lock_feet(motion, LEG_H, still=still))
    turned = foot_heading(lock_feet(motion, LEG_H, still=still, turned=[30]))
    after = np.arange(31, 44)
    assert np.abs(held[after]).max() < 1.0, held[after]             # the stand's
    assert np.abs(turned[after] - 90.0).max() < 1.0, turned[after]  # the turn's
    assert np.abs(turned[12:20]).max() < 1.0                         # before: the stand's


def test_no_heading_is_carried_across_a_turns_end_between_two_contacts() -> None:
    """Two contacts (frames 10-26 and 34-45) a short swing apart, the body turning 90
    degrees over frames 20-30 between them: the swing's carried correction brings no
    heading of the first pin across the turn's end (the second contact was held at
    85 degrees, its foot creeping 71, 76, 81, 85 after the turn, where the turn had
    given it 90)."""
    from padlc.motion.footlock import lock_feet
    from padlc.motion.skeleton import heading, qyaw, world_transforms

    fps, frames = 30.0, 60
    motion = _one_leg(fps, frames, (10, 26), 0.0)
    trans = motion.trans.copy()
    trans[34:46, 0, 1] = 0.52 * LEG_H
    rot = motion.rot.copy()
    rot[:, 0] = qyaw(np.radians(np.clip((np.arange(frames) - 20) / 10.0, 0.0, 1.0) * 90.0))
    motion = Motion(motion.skeleton, fps, trans, rot)
    still = np.zeros(frames, bool)
    still[5:50] = True
    out = lock_feet(motion, LEG_H, still=still, turned=[30])
    wq, _ = world_transforms(out.skeleton, out.trans, out.rot)
    got = np.degrees(heading(wq[:, 3]))
    assert np.abs(got[30:46] - 90.0).max() < 1.0, got[28:46]
