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

import indep
from padlc import pipeline
from padlc.cli import cli
from padlc.config import DEFAULT, RenderConfig
from padlc.motion.bvh import dumps_bvh, write_bvh
from padlc.motion.matchfeatures import GROUPS, match_database
from padlc.motion.matching import inertial_weights
from padlc.motion.render import prepare, render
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


def test_graph_stays_the_default() -> None:
    assert RenderConfig().synthesis == "graph"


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
    assert len(md.clip) == sum(db.clips[int(i)].frames for i in db.indices("walk"))
    assert md.feats.shape[1] == 4 * len(c.match_horizons) + 15
    assert len(c.match_weights) == len(GROUPS)
    assert np.isfinite(md.feats).all()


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
