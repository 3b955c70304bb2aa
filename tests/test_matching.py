"""Motion matching (``RenderConfig.synthesis = "matching"``, :mod:`padlc.motion.matching`):
the second synthesis method for walks and runs, measured as an independent reader would.

Stories are planned by padlc (natural timing: ramps in and out, corners slowed) on an open
ground -- a cruise, a start-stop-start, a square walked as four statements, a run -- and
rendered with the built-in library and with the shared CMU clips (read in place from
../shared/mocap/cmu, never copied).  The written BVH is read back by tests/indep.py (bvhio
and its own forward kinematics): the hips against the PCAL position at every frame, frozen
frames.  The playback rates are the synthesiser's (``SynthMotion.rates``) and the
provenance's, on the frames of moving statements.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

import indep
from padlc import pipeline
from padlc.cli import cli
from padlc.config import DEFAULT, RenderConfig
from padlc.motion.bvh import dumps_bvh, write_bvh
from padlc.motion.heading import smooth, smooth_fit
from padlc.motion.library import builtin_database
from padlc.motion.matchfeatures import (
    GROUPS,
    MOVING,
    START,
    STEADY,
    STEADY_ROOM,
    STOP,
    _transition_span,
    is_loop,
    match_database,
)
from padlc.motion.matching import TIE, _nearest, _Offset, inertial_weights
from padlc.motion.provenance import CLIP
from padlc.motion.render import prepare, render
from padlc.motion.skeleton import Motion, qmul, qslerp
from padlc.plan import Plan
from shots import OPEN_SCENE

ROOT = Path(__file__).resolve().parents[1]
CMU = ROOT.parent / "shared" / "mocap" / "cmu"
BAND = (0.8, 1.25)
MATCHING = replace(DEFAULT.render, synthesis="matching")


STORY = """\
scene "open.toml".
fps 30.
character sam: human, height 30, width 4, arm 10.
character cal: human, height 30, width 4, arm 10.
character ann: human, height 30, width 4, arm 10.
character jo: human, height 30, width 4, arm 10.
walk, sam, 0-386, (10, 0, 30), target: (310, 0, 30).
walk, cal, 0-90, (40, 0, 100), target: (100, 0, 100).
walk, cal, 150-240, here, target: (160, 0, 100).
walk, ann, 0-150, (40, 0, 180), target: (140, 0, 180).
walk, ann, 151-300, here, target: (140, 0, 280).
walk, ann, 301-450, here, target: (40, 0, 280).
run, jo, 0-187, (10, 0, 380), target: (390, 0, 380).
"""


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Plan:
    folder = tmp_path_factory.mktemp("matching")
    (folder / "open.toml").write_text(OPEN_SCENE, encoding="utf-8")
    (folder / "story.padl").write_text(STORY, encoding="utf-8")
    return pipeline.compile_story(pipeline.read_story(str(folder / "story.padl")))


@pytest.fixture(scope="module", params=["builtin", "cmu"])
def library(request: pytest.FixtureRequest) -> tuple:
    if request.param == "cmu" and not CMU.is_dir():
        pytest.skip(f"no CMU clips at {CMU}")
    return prepare(None if request.param == "builtin" else str(CMU))


@pytest.fixture(scope="module")
def rendered(planned: Plan, library: tuple,
             tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple]:
    """subject -> (its SynthMotion, its BVH read back by tests/indep.py)."""
    db, graph = library
    results, _ = render(planned.document, db, graph, MATCHING)
    folder = tmp_path_factory.mktemp("bvh")
    out = {}
    for name, motion in results:
        write_bvh(str(folder / f"{name}.bvh"), motion)
        out[name] = (motion, indep.load(folder / f"{name}.bvh"))
    return out


def _moving_frames(doc: object, name: str) -> np.ndarray:
    sid = doc.subject(name).id
    frames: set[int] = set()
    for p in doc.paths:
        if p.subject == sid and p.action in ("walk", "run") and tuple(p.start) != tuple(p.end):
            frames.update(range(p.start_frame, p.end_frame + 1))
    return np.array(sorted(frames), dtype=np.int64)


def test_matching_is_the_default() -> None:
    """Issue 13: motion matching makes the walks and runs unless asked otherwise; the
    paper's motion graph stays as ``--method graph``."""
    assert RenderConfig().synthesis == DEFAULT.render.synthesis == "matching"


def test_same_bytes_twice(planned: Plan, library: tuple) -> None:
    db, graph = library
    a, _ = render(planned.document, db, graph, MATCHING)
    b, _ = render(planned.document, db, graph, MATCHING)
    assert [dumps_bvh(m) for _, m in a] == [dumps_bvh(m) for _, m in b]


def test_root_follows_the_pcal(planned: Plan, rendered: dict) -> None:
    """The hips against the PCAL position at each frame: mean at most 3%, max 10% of
    the height."""
    for name, (_, take) in rendered.items():
        h = planned.document.subject(name).body.height
        dev = indep.root_deviation(take, planned.document, name)
        assert dev["mean"] <= 0.03 * h, (name, dev["mean"] / h)
        assert dev["max"] <= 0.10 * h, (name, dev["max"] / h)


def test_rates_within_the_band(planned: Plan, rendered: dict) -> None:
    """Every frame of a moving statement plays its clip at 0.8-1.25x, as the synthesiser
    says and as the provenance's source frames show (the frames next to a switch, where
    the source frame jumps, left out)."""
    doc = planned.document
    for name, (motion, _) in rendered.items():
        frames = _moving_frames(doc, name)
        r = motion.rates[frames]
        assert ((r >= BAND[0] - 1e-9) & (r <= BAND[1] + 1e-9)).all(), name
        prov = motion.provenance
        near = {j + d for j in motion.joins for d in (-1, 0)}
        keep = [f for f in frames[:-1] if f not in near and f + 1 in set(frames)]
        pr = np.abs(prov.rate[keep])
        assert ((pr >= BAND[0] - 0.01) & (pr <= BAND[1] + 0.01)).mean() >= 0.98, name


def test_no_frozen_frames(rendered: dict) -> None:
    for name, (_, take) in rendered.items():
        assert indep.frozen_frames(take)["frozen"] == 0, name


def test_switches_are_joins_with_a_blend(rendered: dict) -> None:
    """A switch of source inside a statement is listed in the motion's joins, and the
    provenance says which pose the frames blend from (the inertialised offset)."""
    for name, (motion, _) in rendered.items():
        prov = motion.provenance
        for j in motion.joins:
            if prov.kind[j] == 0 and prov.kind[j - 1] == 0 and prov.segment[j] == \
                    prov.segment[j - 1]:
                assert prov.blend[j] > 0, (name, j)
        assert ((prov.blend >= 0) & (prov.blend <= 1)).all()


def test_features_are_built_once_per_database(library: tuple) -> None:
    db, _ = library
    c = DEFAULT.render
    args = (db, "walk", c.match_horizons, c.match_weights, c.smooth_seconds)
    md = match_database(*args)
    assert match_database(*args) is md
    own = np.isin(md.clip, db.indices("walk"))              # (and a start's frames, below)
    assert own.sum() == sum(db.clips[int(i)].frames for i in db.indices("walk"))
    assert (md.first <= np.arange(len(md.clip))).all() and (md.last >= np.arange(len(md.clip))).all()
    assert md.feats.shape[1] == 4 * len(c.match_horizons) + 15
    assert len(c.match_weights) == len(GROUPS)
    assert np.isfinite(md.feats).all()


def test_the_built_in_gaits_are_loops_and_a_cut_of_one_is_not() -> None:
    """is_loop: the built-in gaits are whole cycles (their last frame is their first one
    period on); the same clip cut short mid-cycle, or a capture, is not a loop."""
    db = builtin_database()
    for name in ("walk/walk", "walk/stroll", "walk/brisk", "run/run"):
        c = next(c for c in db.clips if c.name == name)
        assert is_loop(c.motion, db.height), name
        m = c.motion
        cut = Motion(m.skeleton, m.fps, m.trans[:-m.frames // 3], m.rot[:-m.frames // 3])
        assert not is_loop(cut, db.height), name
    if CMU.is_dir():
        cmu, _ = prepare(str(CMU))
        assert not any(is_loop(c.motion, cmu.height) for c in cmu.clips)


def test_a_loop_plays_round_without_a_switch(planned: Plan) -> None:
    """With the built-in (looping) gaits, a long cruise goes round its clip's loop: the
    source frame falls from the clip's end to its start with no switch there (no join, no
    new blend), and the
    pose steps across the wrap as much as between the frames about it (the joints'
    largest rotation from one frame to the next)."""
    db, graph = prepare(None)
    results, _ = render(planned.document, db, graph, MATCHING)
    motion = dict(results)["sam"]
    prov = motion.provenance
    moving = _moving_frames(planned.document, "sam")
    wraps = [t for t in moving[1:] if prov.clip[t] == prov.clip[t - 1] and prov.kind[t] == 0
             and prov.frame[t] < prov.frame[t - 1] - 0.5 * db.clips[prov.clip[t]].frames]
    assert wraps
    rot = motion.rot[:, 1:]
    dots = np.abs(np.einsum("tjk,tjk->tj", rot[1:], rot[:-1])).clip(0.0, 1.0)
    step = (2.0 * np.arccos(dots)).max(axis=1)             # (T - 1,) radians
    for t in wraps:
        assert t not in motion.joins and prov.blend[t] <= prov.blend[t - 1], t
        assert step[t - 1] <= 2.0 * np.median(step[t - 10:t + 10]) + 1e-9, t


def test_smooth_fit_keeps_a_speeding_path_and_bounds_the_sway() -> None:
    """heading.smooth_fit: a path that speeds up (a take's first steps) or bends is
    kept exactly, ends included, where the moving average lags it; a sway of one
    cycle per window leaks into it by less than twice its amplitude (the fitted
    quadratic's ends; the moving average's own ends leak about half as much)."""
    fps = 120
    t = np.arange(3 * fps) / fps
    x = 1.3 * t + 0.2 * t ** 2
    assert np.abs(smooth_fit(x, fps) - x).max() < 1e-9
    assert np.abs(smooth(x, fps) - x).max() > 0.01
    for phase in np.linspace(0.0, 2 * np.pi, 7):
        sway = 0.02 * np.sin(2 * np.pi * t + phase)
        assert np.abs(smooth_fit(x + sway, fps) - x).max() < 2.0 * 0.02


def test_a_switch_keeps_the_root_velocity() -> None:
    """_Offset: the root's offset starts at the position difference and moves at the
    velocity difference (the hips keep the old source's velocity at a switch), then
    decays to nothing; the rotations' offset follows the inertialisation weights."""
    w = inertial_weights(0.1, 30.0)
    dq = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))
    off = _Offset(10, dq, np.array([0.3, 0.0, -0.2]), np.array([0.05, 0.0, 0.01]), 0.02)
    frames = np.arange(10, 10 + len(w))
    trans, rot = off.apply(np.zeros((len(w), 2, 3)), np.tile(dq, (len(w), 1, 1)), frames, w)
    assert np.allclose(trans[0, 0], [0.3, 0.0, -0.2])
    assert np.allclose(trans[1, 0] - trans[0, 0], [0.05, 0.0, 0.01], atol=2e-3)
    assert np.allclose(rot, dq) and (trans[:, 1] == 0).all()
    # a real rotation offset: the identity slerped towards it by the weights
    rng = np.random.default_rng(7)
    turn = rng.normal(size=(2, 4))
    turn /= np.linalg.norm(turn, axis=1, keepdims=True)
    turn[1] = [np.cos(1e-9), np.sin(1e-9), 0.0, 0.0]            # next to nothing
    base = np.tile(rng.normal(size=(2, 4)), (len(w), 1, 1))
    base /= np.linalg.norm(base, axis=-1, keepdims=True)
    spun = _Offset(10, turn, np.zeros(3), np.zeros(3), 0.02)
    _, got = spun.apply(np.zeros((len(w), 2, 3)), base, frames, w)
    ident = np.tile([1.0, 0.0, 0.0, 0.0], (len(w), 2, 1))
    want = qmul(qslerp(ident, np.broadcast_to(turn, ident.shape), w[:, None]), base)
    assert np.allclose(np.abs(np.einsum("tjk,tjk->tj", got, want)), 1.0, atol=1e-12)
    fast = _Offset(10, dq, np.array([0.3, 0.0, -0.2]), np.zeros(3), 2.0)
    end, _ = fast.apply(np.zeros((1, 2, 3)), dq[None], np.array([10 + len(w) - 1]), w)
    assert np.abs(end).max() < 0.01 * 0.3


def test_inertial_weights_decay_from_one() -> None:
    w = inertial_weights(0.1, 30.0)
    assert w[0] == 1.0 and (np.diff(w) < 0).all() and w[-1] > 0
    assert 0.3 < len(w) / 30.0 < 0.7                 # spent within about half a second


def test_render_command_takes_the_synthesis(tmp_path: Path) -> None:
    (tmp_path / "open.toml").write_text(OPEN_SCENE, encoding="utf-8")
    (tmp_path / "s.padl").write_text(STORY, encoding="utf-8")
    runner = CliRunner()
    result = runner.invoke(cli, ["compile", str(tmp_path / "s.padl"), "-o",
                                 str(tmp_path / "s.pcal")], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    for method in ("graph", "matching"):
        out = tmp_path / method
        result = runner.invoke(cli, ["render", str(tmp_path / "s.pcal"), "--method", method,
                                     "-o", str(out) + "/", "-q"], catch_exceptions=False)
        assert result.exit_code == 0, result.output
        assert sorted(p.name for p in out.glob("*.bvh")) == ["ann.bvh", "cal.bvh", "jo.bvh",
                                                             "sam.bvh"]
    assert (tmp_path / "graph" / "sam.bvh").read_bytes() != \
        (tmp_path / "matching" / "sam.bvh").read_bytes()
    result = runner.invoke(cli, ["render", str(tmp_path / "s.pcal"), "--synthesis", "blend"])
    assert result.exit_code == 2


def test_sway_scale_undoes_only_a_faster_play() -> None:
    from padlc.motion.stride import sway_scale

    np.testing.assert_allclose(sway_scale(np.full(30, 0.8), 30.0), 1.0)
    np.testing.assert_allclose(sway_scale(np.full(30, 1.25), 30.0), 0.8)
    steps = sway_scale(np.r_[np.full(30, 1.0), np.full(30, 1.25)], 30.0)
    assert np.all(np.diff(steps) <= 1e-12) and np.abs(np.diff(steps)).max() < 0.05


@pytest.mark.parametrize(("method", "last"), [("matching", 330), ("graph", 350)])
def test_a_faster_play_keeps_the_hips_captured_sway_speed(tmp_path: Path, method: str,
                                                          last: int) -> None:
    """A walk between the built-in walk's pace and the brisk walk's (300 units in 11-12 s)
    plays one of them faster than captured (the time warp multiplies the hips' surge
    acceleration by the rate squared): with ``calm_sway``, by either method, the hips'
    acceleration (read back
    by tests/indep.py, 0.2 s quadratic fits at 30 fps, 99th percentile) is lower than
    without, and the hips are nearer the PCAL."""
    from scipy.signal import savgol_filter

    (tmp_path / "open.toml").write_text(OPEN_SCENE, encoding="utf-8")
    (tmp_path / "s.padl").write_text(
        'scene "open.toml".\nfps 30.\ncharacter sam: human, height 30, width 4, arm 10.\n'
        f"walk, sam, 0-{last}, (10, 0, 30), target: (310, 0, 30).\n", encoding="utf-8")
    plan = pipeline.compile_story(pipeline.read_story(str(tmp_path / "s.padl")))
    db, graph = prepare(None)
    out = {}
    for calm in (True, False):
        results, _ = render(plan.document, db, graph,
                            replace(MATCHING, synthesis=method, calm_sway=calm))
        motion = dict(results)["sam"]
        assert motion.provenance.rate[np.isfinite(motion.provenance.rate)].max() > 1.05
        write_bvh(str(tmp_path / f"{calm}.bvh"), motion)
        take = indep.load(tmp_path / f"{calm}.bvh")
        xz = indep.horizontal(take, take.positions[:, indep.root_joint(take)])
        acc = np.linalg.norm(savgol_filter(xz, 7, 2, deriv=2, delta=1 / 30, axis=0), axis=1)
        out[calm] = (float(np.percentile(acc, 99)),
                     float(indep.root_deviation(take, plan.document, "sam")["mean"]))
    assert out[True][0] < 0.9 * out[False][0], out
    assert out[True][1] < out[False][1], out


def _search_case(seed: int, n: int, d: int = 27, k: int = 3) -> tuple:
    """A search's inputs at random: ``n`` candidates of ``d`` features, the first ``k``
    the travel, each with the band of travel it can follow about its own."""
    rng = np.random.default_rng(seed)
    f = rng.normal(size=(n, d))
    lo = f[:, :k] - rng.uniform(0.0, 0.5, size=(n, k))
    hi = f[:, :k] + rng.uniform(0.0, 0.5, size=(n, k))
    q = rng.normal(size=d) * rng.uniform(0.2, 1.5)
    return rng, f, lo, hi, q


def _brute_force(f: np.ndarray, lo: np.ndarray, hi: np.ndarray, q: np.ndarray, k: int,
                 keep: float, a: int, b: int) -> np.ndarray:
    """(n,) the band-aware costs as the module notes define them, term by term: the
    squared distance, the travel's part of it costing ``keep`` of itself where the
    band can follow it and in full beyond."""
    plain = ((f - q) ** 2).sum(axis=1)
    travel = ((f[:, :k] - q[:k]) ** 2).sum(axis=1)
    beyond = (np.maximum(q[:k] - hi, 0.0) + np.minimum(q[:k] - lo, 0.0)) ** 2
    cost = plain - (1.0 - keep) * (travel - beyond.sum(axis=1))
    cost[a:b] = np.inf
    return cost


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(2, 400), keep=st.floats(-0.5, 1.5),
       skip=st.tuples(st.integers(0, 400), st.integers(0, 60)))
def test_the_search_is_the_band_aware_brute_force(seed: int, n: int, keep: float,
                                                 skip: tuple[int, int]) -> None:
    """The compiled search (matching._nearest, which makes only the candidates that can
    win band-aware) finds the cheapest of the costs computed in full, and its cost;
    also for a ``keep`` outside 0-1, where its bound does not hold and it prunes none."""
    _, f, lo, hi, q = _search_case(seed, n)
    a = min(skip[0], n - 1)
    b = min(a + skip[1], n - 1)              # (never every candidate)
    ref = _brute_force(f, lo, hi, q, 3, keep, a, b)
    got, cost = _nearest(np.ascontiguousarray(f.T), (f * f).sum(axis=1),
                         (f[:, :3] ** 2).sum(axis=1), lo, hi, q, 3, keep, a, b, TIE,
                         np.empty(n), np.empty(n))
    least = float(ref.min())
    assert not a <= got < b
    assert ref[got] <= least + TIE + 1e-12, (got, ref[got], least)
    assert cost + float(q @ q) == pytest.approx(ref[got], abs=1e-9)
    assert (ref[:got] > least + TIE - 1e-12).all()       # none before it as cheap


def test_the_search_breaks_a_tie_for_the_first_candidate_whatever_the_rounding() -> None:
    """Two candidates whose features agree to round-off (a clip's repeated cycles: 4e-14
    on the built-in walk) are a tie, and the first wins it, also where the later one
    computes the cheaper by a hair."""
    rng, f, lo, hi, q = _search_case(7, 300)
    f[250] = f[40] - 3e-14 * np.sign(f[40] - q)           # the later one nearer by a hair
    lo[250], hi[250] = lo[40], hi[40]
    f[40] = q + 0.01 * rng.normal(size=q.shape)            # both the nearest by far
    f[250] = f[40] - 3e-14 * np.sign(f[40] - q)
    ref = _brute_force(f, lo, hi, q, 3, 0.5, 0, 0)
    assert ref[250] < ref[40] and int(np.argmin(ref)) == 250
    got, _ = _nearest(np.ascontiguousarray(f.T), (f * f).sum(axis=1),
                      (f[:, :3] ** 2).sum(axis=1), lo, hi, q, 3, 0.5, 0, 0, TIE,
                      np.empty(300), np.empty(300))
    assert got == 40


def test_transition_spans_cut_a_start_at_its_steady_pace_and_a_stop_before_it_slows() -> None:
    """matchfeatures._transition_span: a start's candidates run from where it first
    moves at MOVING of its steady pace (its standing lead left out) to where it first
    reaches STEADY of it, plus STEADY_ROOM seconds; a stop's are the same frames of the
    stop played backwards."""
    fps, h = 30.0, 2.0
    pace = np.r_[np.zeros(15), np.linspace(0.0, 1.0, 31)[1:], np.ones(60)]   # heights/s
    dist = np.r_[0.0, np.cumsum(pace[1:] * h / fps)]
    v = np.gradient(dist) * fps / h
    a, b = _transition_span(dist, True, fps, h)
    moves, reach = int(np.flatnonzero(v >= MOVING)[0]), int(np.flatnonzero(v >= STEADY)[0])
    assert (a, b) == (moves, reach + round(STEADY_ROOM * fps))
    assert 14 <= a <= 15 + 3 and 15 + 0.8 * 30 <= reach <= 15 + 30
    n = len(dist)
    assert _transition_span(dist[-1] - dist[::-1], False, fps, h) == (n - b, n - a)


@pytest.mark.skipif(not CMU.is_dir(), reason=f"no CMU clips at {CMU}")
def test_starts_play_the_database_start_material(planned: Plan) -> None:
    """Issue 13: "transitions through start, stop and turn material where the database
    has it".  The shared CMU set's walk_start/10_04 starts from standing: motion
    matching searches its start (from its first steps to its steady pace, and half a
    second on) with the walks where a walk starts from a stand (not elsewhere: played in
    a cruise its slow steps had to play at the band's top rate), and plays it in the
    first half second of each walk that starts from a stand
    (every subject's first, cal's second after his wait); the graph method plays the
    walks alone."""
    db, graph = prepare(str(CMU))
    start = [int(i) for i in db.indices("walk_start")]
    assert start
    c = DEFAULT.render
    md = match_database(db, "walk", c.match_horizons, c.match_weights, c.smooth_seconds)
    rows = np.flatnonzero(np.isin(md.clip, start))
    assert 0 < len(rows) < db.clips[start[0]].frames                  # its start only
    assert (md.first[rows] == rows[0]).all() and (md.last[rows] == rows[-1]).all()
    assert (np.diff(md.frame[rows]) == 1).all() and not md.loop[rows].any()
    assert (md.part[rows] == START).all() and 0 < md.frame[rows[0]] < 0.75 * db.fps
    doc = planned.document
    for method, plays in (("matching", True), ("graph", False)):
        results, _ = render(doc, db, graph, replace(c, synthesis=method))
        for name in ("sam", "cal", "ann"):
            prov = dict(results)[name].provenance
            moving = set(_moving_frames(doc, name).tolist())
            firsts = sorted(f for f in moving if f - 1 not in moving)
            assert firsts
            names = np.array([prov.clips[k].name if k >= 0 else "" for k in prov.clip])
            played = np.isin(names, [db.clips[i].name for i in start]) & (prov.kind == CLIP)
            for a in firsts:
                assert bool(played[a:a + 15].any()) == plays, (method, name, a)
            # and only there: every stretch of it begins as a walk starts
            for t in np.flatnonzero(played[1:] & ~played[:-1]) + 1:
                assert any(a <= t <= a + 2 for a in firsts), (method, name, t)


def _slowed_to_a_stand(path: Path) -> Motion:
    """A CMU walk whose last 1.4 s slow it to a halt and which then stands 0.6 s: a
    stop clip made from the shared take at test time (written to a temporary folder)."""
    from padlc.motion.bvh import read_bvh

    m = read_bvh(str(path))
    n, slow, hold = m.frames, int(1.4 * m.fps), int(0.6 * m.fps)
    ramp = np.linspace(1.0, 0.0, slow)
    lead = (n - 1) - float(ramp.sum())
    tau = np.clip(np.r_[np.arange(0.0, lead, 1.0), lead + np.r_[0.0, np.cumsum(ramp)[:-1]],
                        np.full(hold, lead + float(ramp.sum()))], 0, n - 1)
    a = np.floor(tau).astype(np.int64)
    b, f = np.minimum(a + 1, n - 1), tau - a
    trans = m.trans[a] * (1 - f)[:, None, None] + m.trans[b] * f[:, None, None]
    return Motion(m.skeleton, m.fps, trans, qslerp(m.rot[a], m.rot[b], f[:, None]))


@pytest.mark.skipif(not CMU.is_dir(), reason=f"no CMU clips at {CMU}")
def test_a_stop_clip_plays_where_a_walk_ends_and_only_there(tmp_path: Path,
                                                             planned: Plan) -> None:
    """A ``walk_stop/`` clip's candidates are its last steps, from STEADY_ROOM before it
    last walks at its steady pace to where it last moves: their frames are the clip's own
    (not counted from 0), each knows its clip's first and last candidate.  Motion
    matching plays it where a walk ends in a stand within the stop's travel (sam's
    cruise, cal's two walks) and nowhere else: not where a statement hands on to the
    next one walking (ann's two corners), not in a cruise.  The walks are links to the
    shared clips; the stop, one of them slowed to a stand here."""
    for name in ("07_06", "08_01", "02_01"):
        (tmp_path / "walk").mkdir(exist_ok=True)
        (tmp_path / "walk" / f"{name}.bvh").symlink_to(CMU / "walk" / f"{name}.bvh")
    (tmp_path / "walk_stop").mkdir()
    write_bvh(str(tmp_path / "walk_stop" / "07_09.bvh"), _slowed_to_a_stand(
        CMU / "walk" / "07_09.bvh"))
    db, graph = prepare(str(tmp_path))
    c = DEFAULT.render
    md = match_database(db, "walk", c.match_horizons, c.match_weights, c.smooth_seconds)
    stop = int(db.indices("walk_stop")[0])
    rows = np.flatnonzero(md.clip == stop)
    assert rows.size and (md.part[rows] == STOP).all()
    assert 0 < md.frame[rows[0]] and md.frame[rows[-1]] < db.clips[stop].frames - 1
    assert (np.diff(md.frame[rows]) == 1).all()
    assert (md.first[rows] == rows[0]).all() and (md.last[rows] == rows[-1]).all()
    doc = planned.document
    results, _ = render(doc, db, graph, MATCHING)
    for name in ("sam", "cal", "ann"):
        prov = dict(results)[name].provenance
        names = np.array([prov.clips[k].name if k >= 0 else "" for k in prov.clip])
        played = (names == "walk_stop/07_09") & (prov.kind == CLIP)
        moving = set(_moving_frames(doc, name).tolist())
        lasts = sorted(f for f in moving if f + 1 not in moving)
        second = int(round(doc.fps))
        for e in lasts:                       # (ann's three statements: one walk)
            assert played[e - second:e + 1].any(), (name, e)
        for t in np.flatnonzero(played):      # (ann's corners, 5 and 10 s on: none)
            assert any(e - 3 * second <= t <= e + 1 for e in lasts), (name, t)
            assert md.frame[rows[0]] <= prov.frame[t] <= md.frame[rows[-1]] + 1
