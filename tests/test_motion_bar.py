"""Issue 13's bar on every kind of story, three clip libraries, an independent reader.

The generated stories of ``bench/quality.py`` (a stroll, a brisk walk, a run, a start,
stop, wait and return, a zig-zag of corners, a long straight with time to spare, a
group of three; over an open ground) and the three examples (``examples/``: their own
scenes, several subjects, waves, waits and runs) are compiled and rendered by ``padlc`` with the
built-in library, the shared CMU clips and a second rig (the PyMO figure-8 walk of
``../shared/mocap/other``), and every written BVH is read back by ``tests/indep.py``:

* position error against the PCAL at each frame: mean at most 3 % and max at most
  10 % of the height, on every library (the motion graph's render of the PyMO rig's
  one figure-8 clip leaves 5.7-15 % at the worst frame; motion matching, the default,
  plays its straighter stretches);
* no frozen frames (every joint equal to the previous frame's), on every library:
  a database with no standing material breathes (:func:`padlc.motion.idle.breathing`);
* toes never more than 1 % of the height below the PCAL's ground;
* planted ankles within 1.25 % of the height of where the source clips' stood;
* walks and runs play their clips at no less than 0.8x (the render's sidecar rates on
  every frame that moves, each one known): starts and stops keep a walking cadence,
  no slow motion.  (This reads what the render says of itself; the foot strikes of a
  start's first second, counted from the motion, are too few to tell 0.3x from 0.8x.)

and every bar of the matrix (``quality.misses``: skating against the played frames' own,
the largest pop against 1.5x the sources' p99, playback rates within 0.8-1.25, root
acceleration against 1.5x the sources' p99, with the three above) holds on every
story and library but the misses listed in ``KNOWN``: no new miss, and a
known one that is gone must leave the list (issue 13 says why each stands).  The
renders use the default synthesis, ``RenderConfig.synthesis``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import indep
from padlc import pcal
from padlc.config import DEFAULT

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
import quality  # noqa: E402

LIBRARIES = ["builtin", "cmu", "pymo"]
#: the generated stories and the examples (courtyard, square, village: their scenes,
#: several subjects, waits, waves and runs)
STORIES = sorted(quality.GENERATED) + sorted(p.stem for p in (ROOT / "examples").glob("*.padl"))


def _render_all(tmp: Path, method: str) -> dict[str, Path]:
    """library -> folder of the generated stories' renders by ``method`` (one
    sub-folder a story)."""
    out: dict[str, Path] = {}
    stories = quality._stories("all", tmp)
    for library in LIBRARIES:
        if library == "cmu" and not quality.CMU.is_dir() or \
                library == "pymo" and not quality.PYMO.is_file():
            continue
        db = quality._db(library, tmp)
        for story in stories:
            quality.render_story(story, db, method, tmp / library / story.stem, [])
        out[library] = tmp / library
    return out


@pytest.fixture(scope="module")
def renders(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The default synthesis's renders (:func:`_render_all`)."""
    return _render_all(tmp_path_factory.mktemp("bar"), DEFAULT.render.synthesis)


@pytest.fixture(scope="module")
def graph_renders(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The motion graph's renders (``--method graph``, the paper's method)."""
    return _render_all(tmp_path_factory.mktemp("bar_graph"), "graph")


def _takes(renders: dict[str, Path], library: str, story: str
           ) -> list[tuple[str, indep.Take, pcal.Document]]:
    if library not in renders:
        pytest.skip(f"no {library} clips here")
    folder = renders[library] / story
    doc = pcal.read(str(folder / "plan.pcal"))
    return [(s.name, indep.load(folder / f"{s.name}.bvh"), doc) for s in doc.subjects]


@pytest.mark.slow
def test_the_built_in_walk_and_run_render_as_a_walk_and_a_run(renders: dict[str, Path]
                                                             ) -> None:
    """Issue 13: the built-in walk and run are rebuilt "(a run has a flight phase; a
    walk's stance knee within the mocap range)" -- as rendered, not only as written
    (tests/test_library_gaits.py reads the clips).  The independent reader's stance
    knee bend (``gait_measures``) has its median within the sources' 25-41 degrees on
    the built-in renders of the stroll, the brisk walk, the corners and the start-stop
    (29, 36, 31 and 28 degrees measured; the old walk crouched at 53-63), and the run
    has both feet off the floor in a fifth of its frames or more (0.30; its clips
    0.315).  (The long straight's 0.42 heights/s, slower than any of the library's
    walks, bends its stance knee 16 degrees.)"""
    from test_library_gaits import gait_measures

    if "builtin" not in renders:
        pytest.skip("no built-in renders")
    for story, name in (("stroll", "sam"), ("brisk", "bea"), ("corners", "cora"),
                        ("startstop", "sid")):
        knee = gait_measures(indep.load(renders["builtin"] / story / f"{name}.bvh"),
                             quality.H)["knee_median"]
        assert 25.0 <= knee <= 41.0, (story, knee)
    run = gait_measures(indep.load(renders["builtin"] / "run" / "ray.bvh"), quality.H)
    assert run["flight"] >= 0.2, run


@pytest.mark.slow
@pytest.mark.parametrize("story", STORIES)
@pytest.mark.parametrize("library", LIBRARIES)
def test_root_follows_the_pcal(renders: dict[str, Path], library: str, story: str) -> None:
    for name, take, doc in _takes(renders, library, story):
        h = doc.subject(name).body.height
        dev = indep.root_deviation(take, doc, name)
        assert dev["mean"] <= 0.03 * h, (name, dev["mean"] / h)
        assert dev["max"] <= 0.10 * h, (name, dev["max"] / h)


@pytest.mark.slow
@pytest.mark.parametrize("story", STORIES)
@pytest.mark.parametrize("library", LIBRARIES)
def test_no_frozen_frames_and_no_toes_through_the_floor(renders: dict[str, Path],
                                                        library: str, story: str) -> None:
    for name, take, doc in _takes(renders, library, story):
        h = doc.subject(name).body.height
        assert indep.frozen_frames(take)["frozen"] == 0, name
        points = take.points()[:, indep.foot_points(take)]
        feet = indep.heights(take, points)
        # the ground under each foot point: a mesh scene's triangles (the village's
        # plaza is 0.3 units up: a foot stepping off it is not through the floor), a
        # TOML scene's PCAL heights
        reader = quality.scene_ground(doc, renders[library] / story)
        if reader is None:
            ground = indep.plan_positions(doc, name,
                                          np.arange(take.frames) / take.fps * doc.fps)[:, 1]
            under = np.broadcast_to(ground[:, None], feet.shape)
        else:
            under = reader.under(points, 0.25 * h)
            assert not np.isnan(under).any(), name
        assert float((feet - under).min()) >= -0.01 * h, name


@pytest.mark.slow
@pytest.mark.parametrize("story", ["courtyard", "square", "startstop", "village"])
@pytest.mark.parametrize("library", LIBRARIES)
def test_a_planted_foot_does_not_swivel_after_a_turn(renders: dict[str, Path], library: str,
                                                     story: str) -> None:
    """In these stories characters stand, wave or wait, turn on the spot and walk
    off.  A foot whose ankle stands still turns less than 35 degrees about it
    (``indep.planted_swivel``).  The foot lock had held a foot at its stand's heading
    across the turn: the built-in square's bob swivelled his right foot 118 degrees
    about its pinned ankle as he set off, alice hers 65, the village's bob his left 71.
    And the turn's steps set the foot that steps first down, for the last time, at the
    body's heading, then turned it on the floor to the turn's end's as the other foot
    stepped: the PyMO courtyard guard's, 52 degrees in 4 frames.  The worst is now 20."""
    for name, take, doc in _takes(renders, library, story):
        worst = indep.planted_swivel(take, doc.subject(name).body.height)
        assert float(worst["degrees"]) < 35.0, (name, worst)  # type: ignore[arg-type]


@pytest.mark.slow
@pytest.mark.parametrize("story", ["courtyard", "longstraight", "square"])
@pytest.mark.parametrize("library", ["builtin", "pymo"])
def test_a_character_that_stops_stands_on_both_feet(renders: dict[str, Path], library: str,
                                                    story: str) -> None:
    """Where a character stands a second or more (no PCAL path moves under it), each
    foot's lowest joint stands, in the median frame, within 2.5 % of the height of the
    PCAL's ground (the built-in stand's toes rest on the floor; the PyMO rig's at
    1.5 %).  A walk's last step too far from the stand's own pose for the foot lock's
    stop (``footlock.STOP_REACH``) had kept the foot where it came down, out of the
    leg's reach from the stand: the built-in courtyard's guard stood 5 s with his right
    foot 5.2 % H up, the PyMO long straight's lou 4.2 %; they step into the stand now.
    (The village's alice waves where her walk ends, turning to the well: her right foot
    stood 2.8 % H up, 0.0 now that a wave stands where its clip's feet are planted; her
    left stands 2.7 % up while she turns, slower than a turn on the spot, until it
    steps.)"""
    for name, take, doc in _takes(renders, library, story):
        h = doc.subject(name).body.height
        ground = indep.plan_positions(doc, name,
                                      np.arange(take.frames) / take.fps * doc.fps)[:, 1]
        stand = ~quality._moving(doc, name, take.frames, take.fps)
        if stand.sum() < take.fps:
            continue
        for side in ("l", "r"):
            feet = [j for j, n in enumerate(take.names)
                    if indep.FOOT.search(n) and indep.side(n) == side]
            low = (indep.heights(take, take.positions[:, feet]) - ground[:, None]).min(axis=1)
            assert float(np.median(low[stand])) < 0.025 * h, (name, side,
                                                              float(np.median(low[stand])) / h)


@pytest.mark.slow
@pytest.mark.parametrize("story", STORIES)
@pytest.mark.parametrize("library", LIBRARIES)
def test_planted_feet_stand_where_the_sources_stood(renders: dict[str, Path],
                                                   sources: dict[str, dict], library: str,
                                                   story: str) -> None:
    """A render's planted ankles stand within 1.25 % of the height of where its
    source clips' stood (``indep.planted_height``, each over its own floor: the PCAL's
    ground, and the source's ``quality.source_floor``).  The CMU clips held to one
    floor height each hovered 1.8 % H over it in the median row, up to 2.7 %: their
    capture floors tilt, and those feet skated no step."""
    for name, _, doc in _takes(renders, library, story):
        row = quality.measure(renders[library] / story / f"{name}.bvh", doc, name,
                              sources[library])
        assert abs(row["plant"] - row["plant_source"]) <= 0.0125, (name, row["plant"],
                                                                 row["plant_source"])


@pytest.mark.slow
@pytest.mark.parametrize("story", STORIES)
@pytest.mark.parametrize("library", LIBRARIES)
def test_walks_and_runs_never_play_in_slow_motion(renders: dict[str, Path], library: str,
                                                  story: str) -> None:
    """The sidecar's rates (source seconds per second, the time warp's) on every frame
    of a moving PCAL path, starts and stops included."""
    for name, _, doc in _takes(renders, library, story):
        side = json.loads((renders[library] / story / f"{name}.bvh.padlc.json")
                          .read_text(encoding="utf-8"))
        sid = doc.subject(name).id
        moving = [f for p in doc.paths if p.subject == sid and p.action in ("walk", "run")
                  and tuple(p.start) != tuple(p.end)
                  for f in range(p.start_frame, p.end_frame + 1)]
        rates = np.array([side["rates"][f] for f in moving], dtype=float)
        assert rates.size and np.isfinite(rates).all(), name
        assert float(rates.min()) >= 0.8 - 1e-6, (name, float(rates.min()))


#: (library, story) -> the bars a subject of it misses today, in the matrix's names (all
#: subjects of a story alike), with the default synthesis (motion matching): none.  The
#: skating bar reads each played frame of a source at every phase of its frames against
#: the 30 fps samples, averaged (quality._played_skate): at one phase it moved with
#: which of a built-in clip's cycles the search played, cycles with the same features
#: (to 4e-14) but not the same share of skating steps (the stroll's two: 0.184 and
#: 0.154).  It reads them as a render at the story's frame rate holds them
#: (quality.played_steps): the built-in courtyard's cat, who runs at 24 fps, skates
#: 0.131 of her steps, against 0.117 of her played frames' read at their own 60 fps
#: frames and 0.137 read at 24 (her skating steps are toe-offs: the 30 fps samples
#: interpolate a toe that leaves the floor between two frames; the same story at 30 and
#: 60 fps, its frames scaled with the rate: 0.108 against 0.115, 0.118 against 0.119).
#: The search takes the first of a tie (matching.TIE).  Before, the foot lock held a
#: sliding contact's foot at the height it came down at, heel first, and it hovered
#: there through the stance and swung on from there, out of the measure's reach; held
#: no higher than where it settles, the built-in library's planted ankles stand 0.38 % H
#: over their sources' in the median row (0.80 %).
#: (Passing since: the PyMO
#: rig's run, whose toes swung through 4.0-5.0 % H where the capture's passed 5.1-6.2 %
#: over its own floor, 0.337 of its steps skating against 0.330: the database levelled
#: the figure-8 on its planted feet's 5th percentile, 0.7 % H over where its toes touch,
#: and the touch drifts 1.2 % H over the take; the floor follows it now (retarget's
#: _settle), 0.203 against 0.330; the PyMO rig's long straight, square and run, whose
#: one figure-8 loop's switch fell mid-swing and dragged a toe along the floor, 0.597
#: of the long straight's steps skating against its sources' 0.523:
#: padlc.motion.footclear; the courtyard's cat on the CMU clips, whose run's 2-frame
#: stances at 24 fps went unpinned, 0.150 against 0.146: RenderConfig.lock_min_seconds;
#: the courtyard's cat and the square's alice, whose runs started at 4 heights/s²,
#: 1.01x and 1.04x the root acceleration bar, at 3 now: PlanConfig.run_accel; the PyMO
#: run since motion matching lengthens no stride, RenderConfig.match_max_stride:
#: stretched 1.3x it skated 0.390 against 0.356 and popped 1.03x; its brisk walk and
#: the group since the clips are levelled on their floor; the built-in start-and-stop
#: since it steps round where it turns back: padlc.motion.turnstep; the CMU brisk
#: walk's pop since the foot lock no longer pushes a foot on along its way; the
#: built-in square's bob, 0.184 against 0.180, since the lock takes a foot's heading
#: from where a turn on the spot leaves it (footlock's ``turned``): held at his stand's
#: heading, his right foot swivelled about its ankle as he walked off, 17 of his 62
#: skating steps; 0.139 now.)
#: (The hill, a 13-degree slope, padlc.motion.terrain, passes since a landing foot
#: comes down as synthesised, not drawn down to its pin early: the built-in run skated
#: 0.145 of its steps against its played frames' 0.132, now 0.124; without the terrain
#: feet 0.221, its toes 5.5 % H into the slope.)
KNOWN: dict[tuple[str, str], set[str]] = {}

#: The same with the motion graph (``--method graph``): the PyMO rig's one figure-8
#: walk plays the run past 1.25x, and pops there.  The examples: the built-in
#: courtyard's guard plays a seam's clip at up to 1.32x (1 % of its frames), the
#: square's alice up to 1.39x (2 %); the PyMO rig's one walk, which the graph can only
#: loop, leaves the courtyard guard 13.6 % H off its path at the worst frame, and plays
#: the runs at up to 2.7x.  (Passing since the floor follows the figure-8's touch and
#: a sliding contact's foot settles: the built-in zig-zag's skating, the CMU brisk
#: walk's and group's pops, the PyMO courtyard's skating and village's position; the
#: built-in courtyard's guard and cat, 0.172 against 0.166 and 0.103 against 0.099,
#: since the bar reads the sources at the courtyard's 24 fps: 0.166 against 0.176,
#: 0.103 against 0.124; the built-in village's bob, 0.198 against 0.193 read over the
#: PCAL's heights, since his feet stand on the ground under them and are read so: 0.189,
#: where the old render reads 0.185 but with a toe 1.0 % H into the plaza's edge.)
KNOWN_GRAPH: dict[tuple[str, str], set[str]] = {
    ("builtin", "courtyard"): {"rate"},
    ("builtin", "square"): {"rate"},
    ("pymo", "courtyard"): {"rate", "pos", "pop"},
    ("pymo", "square"): {"rate", "pop"},
    ("pymo", "village"): {"rate"},
    ("pymo", "run"): {"pop", "rate"},
    # the hill: the PyMO rig's run as on the flat (the built-in run, 0.128 against 0.127,
    # since a landing foot comes down as synthesised: 0.114)
    ("pymo", "hill"): {"pop", "rate"},
}


@pytest.fixture(scope="module")
def sources(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    """library -> the bars' source figures (``quality.source_figures``)."""
    tmp = tmp_path_factory.mktemp("sources")
    return {lib: quality.source_figures(lib, tmp) for lib in LIBRARIES
            if not (lib == "cmu" and not quality.CMU.is_dir()
                    or lib == "pymo" and not quality.PYMO.is_file())}


@pytest.mark.slow
@pytest.mark.parametrize("story", STORIES)
@pytest.mark.parametrize("library", LIBRARIES)
def test_the_matrix_bars_hold_but_the_known_misses(renders: dict[str, Path],
                                                   sources: dict[str, dict], library: str,
                                                   story: str) -> None:
    _bars_hold(renders, sources, library, story, KNOWN)


@pytest.mark.slow
@pytest.mark.parametrize("story", STORIES)
@pytest.mark.parametrize("library", LIBRARIES)
def test_the_graph_keeps_its_bars_but_the_known_misses(graph_renders: dict[str, Path],
                                                       sources: dict[str, dict],
                                                       library: str, story: str) -> None:
    _bars_hold(graph_renders, sources, library, story, KNOWN_GRAPH)


def _bars_hold(renders: dict[str, Path], sources: dict[str, dict], library: str, story: str,
               table: dict[tuple[str, str], set[str]]) -> None:
    known = table.get((library, story), set())
    seen: set[str] = set()
    for name, _, doc in _takes(renders, library, story):
        row = quality.measure(renders[library] / story / f"{name}.bvh", doc, name,
                              sources[library])
        bad = set(quality.misses(row))
        assert bad <= known, (name, sorted(bad - known), row)
        seen |= bad
    assert seen == known, f"no longer missed: {sorted(known - seen)}: take them off the list"


@pytest.mark.parametrize("stem", ["walk/walk", "walk/brisk", "run/run"])
def test_the_source_floor_follows_a_tilted_take(tmp_path: Path, stem: str) -> None:
    """``quality.source_floor`` of a built-in clip turned to a 2 % grade (a CMU walk's
    floor) is within 0.4 % of the height of the turned floor under the hips, in the
    median frame (a moving minimum of the feet, the bench's floor before, lags a tilt by
    half its window: 0.9-3.1 % H under it on these clips)."""
    from scipy.spatial.transform import Rotation

    import mocap_fixtures as fx
    from padlc.motion.library import write_library

    write_library(tmp_path, 30.0, 60.0)
    path = tmp_path / f"{stem}.bvh"
    turn = Rotation.from_euler("x", np.degrees(np.arctan(0.02)), degrees=True)
    path.write_text(fx.dumps(fx.rotate_take(fx.read(path), turn)), encoding="utf-8")
    take = indep.load(path)
    h = indep.standing_height(take)
    n = turn.apply([0.0, 1.0, 0.0])                     # the turned floor's normal
    hips = take.positions[:, indep.root_joint(take)]
    truth = -(n[0] * hips[:, 0] + n[2] * hips[:, 2]) / n[1]  # the floor's height under them
    err = quality.source_floor(take) - truth
    assert abs(float(np.median(err))) < 0.004 * h, float(np.median(err)) / h


@pytest.mark.slow
@pytest.mark.skipif(not quality.CMU.is_dir(), reason="no CMU clips here")
def test_a_dance_keeps_its_footwork(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An action that goes nowhere stands, for the foot lock, only where its clip has
    every foot planted (``synth._in_place``): a CMU dance's steps are its own, foot for
    foot, as with no statement counted as a stand (counting the dance's every frame
    pinned its footwork, its feet up to 0.55 heights from the clip's)."""
    from padlc.motion import synth

    folder = tmp_path / "stories"
    folder.mkdir()
    (folder / "open.toml").write_text(quality.OPEN, encoding="utf-8")
    story = folder / "dance.padl"
    story.write_text(quality.HEAD + quality._who("dee")
                     + "walk, dee, 0-120, (40, 0, 100), target: (120, 0, 100).\n"
                     + "dance, dee, 121-400, here.\n", encoding="utf-8")
    doc = quality.render_story(story, quality.CMU, DEFAULT.render.synthesis, tmp_path / "on", [])
    monkeypatch.setattr(synth, "_in_place", lambda segs, total: np.zeros(total, bool))
    quality.render_story(story, quality.CMU, DEFAULT.render.synthesis, tmp_path / "off", [])
    on, off = indep.load(tmp_path / "on" / "dee.bvh"), indep.load(tmp_path / "off" / "dee.bvh")
    feet = [j for j, n in enumerate(on.names) if indep.FOOT.search(n)]
    h = doc.subject("dee").body.height
    moved = np.linalg.norm(on.positions[130:400, feet] - off.positions[130:400, feet], axis=2)
    assert float(moved.max()) < 1e-6 * h, float(moved.max()) / h
