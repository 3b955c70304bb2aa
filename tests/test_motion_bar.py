"""Issue 13's bar on every kind of story, three clip libraries, an independent reader.

The generated stories of ``bench/quality.py`` (a stroll, a brisk walk, a run, a start,
stop, wait and return, a zig-zag of corners, a long straight with time to spare, a
group of three; over an open ground) are compiled and rendered by ``padlc`` with the
built-in library, the shared CMU clips and a second rig (the PyMO figure-8 walk of
``../shared/mocap/other``), and every written BVH is read back by ``tests/indep.py``:

* position error against the PCAL at each frame: mean at most 3 % and max at most
  10 % of the height, on every library (the motion graph's render of the PyMO rig's
  one figure-8 clip leaves 5.7-15 % at the worst frame; motion matching, the default,
  plays its straighter stretches);
* no frozen frames (every joint equal to the previous frame's), on every library:
  a database with no standing material breathes (:func:`padlc.motion.idle.breathing`);
* toes never more than 1 % of the height below the PCAL's ground;
* walks and runs play their clips at no less than 0.8x (the render's sidecar rates on
  every frame that moves, each one known): starts and stops keep a walking cadence,
  no slow motion.  (This reads what the render says of itself; the foot strikes of a
  start's first second, counted from the motion, are too few to tell 0.3x from 0.8x.)

and every bar of the matrix (``quality.misses``: skating against the played frames' own,
the largest pop against 1.5x the sources' p99, playback rates within 0.8-1.25, root
acceleration against 1.5x the sources' p99, with the three above) holds on every
generated story and library but the misses listed in ``KNOWN``: no new miss, and a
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


def _render_all(tmp: Path, method: str) -> dict[str, Path]:
    """library -> folder of the generated stories' renders by ``method`` (one
    sub-folder a story)."""
    out: dict[str, Path] = {}
    stories = quality._stories("generated", tmp)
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
@pytest.mark.parametrize("story", sorted(quality.GENERATED))
@pytest.mark.parametrize("library", LIBRARIES)
def test_root_follows_the_pcal(renders: dict[str, Path], library: str, story: str) -> None:
    for name, take, doc in _takes(renders, library, story):
        h = doc.subject(name).body.height
        dev = indep.root_deviation(take, doc, name)
        assert dev["mean"] <= 0.03 * h, (name, dev["mean"] / h)
        assert dev["max"] <= 0.10 * h, (name, dev["max"] / h)


@pytest.mark.slow
@pytest.mark.parametrize("story", sorted(quality.GENERATED))
@pytest.mark.parametrize("library", LIBRARIES)
def test_no_frozen_frames_and_no_toes_through_the_floor(renders: dict[str, Path],
                                                        library: str, story: str) -> None:
    for name, take, doc in _takes(renders, library, story):
        h = doc.subject(name).body.height
        assert indep.frozen_frames(take)["frozen"] == 0, name
        ground = indep.plan_positions(doc, name,
                                      np.arange(take.frames) / take.fps * doc.fps)[:, 1]
        feet = indep.heights(take, take.points()[:, indep.foot_points(take)])
        assert float((feet - ground[:, None]).min()) >= -0.01 * h, name


@pytest.mark.slow
@pytest.mark.parametrize("story", sorted(quality.GENERATED))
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
#: subjects of a story alike), with the default synthesis (motion matching): the
#: built-in start-and-stop's skating (0.201, as before PCAL sampled the ramps, but the
#: frames it plays now skate 0.199 in their clips, against 0.207); the PyMO rig's one figure-8 walk skates more than the
#: frames it plays on the brisk walk, the group and the run, and the run (no run
#: material: 1.25x and 1.3x strides) pops.
KNOWN: dict[tuple[str, str], set[str]] = {
    ("builtin", "startstop"): {"skate"},
    ("pymo", "brisk"): {"skate"},
    ("pymo", "group"): {"skate"},
    ("pymo", "run"): {"skate", "pop"},
}

#: The same with the motion graph (``--method graph``): the built-in zig-zag's corners
#: skate 0.198 against 0.190; the CMU run's start (the planner's ramp and the clip's own
#: surge) passes its root acceleration bar by 1.2x; the PyMO rig's one figure-8 walk plays
#: the runs and the brisk walk past 1.25x and skates more than the frames it plays where
#: it starts, stops and runs.
KNOWN_GRAPH: dict[tuple[str, str], set[str]] = {
    ("builtin", "corners"): {"skate"},
    ("cmu", "run"): {"acc"},
    ("pymo", "brisk"): {"rate"},
    ("pymo", "run"): {"skate", "pop", "rate"},
    ("pymo", "startstop"): {"skate"},
}


@pytest.fixture(scope="module")
def sources(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    """library -> the bars' source figures (``quality.source_figures``)."""
    tmp = tmp_path_factory.mktemp("sources")
    return {lib: quality.source_figures(lib, tmp) for lib in LIBRARIES
            if not (lib == "cmu" and not quality.CMU.is_dir()
                    or lib == "pymo" and not quality.PYMO.is_file())}


@pytest.mark.slow
@pytest.mark.parametrize("story", sorted(quality.GENERATED))
@pytest.mark.parametrize("library", LIBRARIES)
def test_the_matrix_bars_hold_but_the_known_misses(renders: dict[str, Path],
                                                   sources: dict[str, dict], library: str,
                                                   story: str) -> None:
    _bars_hold(renders, sources, library, story, KNOWN)


@pytest.mark.slow
@pytest.mark.parametrize("story", sorted(quality.GENERATED))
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
