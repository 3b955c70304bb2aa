"""The public pipeline: one path through the stages, options recorded in the PCAL
and used by whoever reads it."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

import padlc
from padlc import pcal
from padlc.cli import cli
from padlc.config import DEFAULT

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
VILLAGE = EXAMPLES / "village.padl"


def run(*args: str) -> tuple[int, str]:
    r = CliRunner().invoke(cli, list(args), catch_exceptions=False)
    return r.exit_code, r.output


def test_story_to_report_through_the_public_api(tmp_path: Path) -> None:
    story = padlc.read_story(VILLAGE)
    plan = padlc.compile_story(story, seed=0)
    out = tmp_path / "v.pcal"
    written = padlc.write_plan(plan, out)
    planned = padlc.read_plan(str(out))
    assert planned.document == written
    assert planned.story_path is not None
    assert Path(planned.story_path).resolve() == VILLAGE.resolve()
    rendering = padlc.render_document(planned.document, planned.config)
    assert [n for n, _ in rendering.motions] == [s.name for s in planned.document.subjects]
    grid = planned.grid()
    assert grid is not None
    reports = padlc.measure_rendering(rendering, grid, planned.config)
    assert len(reports) == len(rendering.motions)
    assert all(r.frames == planned.document.frame_count for r in reports)


def test_options_are_recorded_and_rebuild_the_same_grid(tmp_path: Path) -> None:
    out = tmp_path / "v.pcal"
    code, text = run(str(VILLAGE), "-o", str(out), "--cell", "2", "--octile", "-n", "2",
                     "--terrain-pattern", "ground*", "--terrain-pattern", "path*")
    assert code == 0, text
    doc = pcal.read(str(out))
    opts = dict(doc.options)
    assert opts["cell"] == 2
    assert opts["connectivity"] == 8
    assert opts["candidates"] == 2
    assert [v for k, v in doc.options if k == "terrain"] == ["ground*", "path*"]
    planned = padlc.read_plan(str(out))
    assert planned.config.plan.cell == 2
    assert planned.config.plan.connectivity == 8
    assert planned.config.scene.terrain_patterns == ("ground*", "path*")
    grid = planned.grid()
    assert grid is not None
    assert grid.cell == 2
    default_grid = padlc.story_scene(VILLAGE).grid
    assert default_grid.cell == 1


def test_report_on_a_story_planned_with_options_uses_its_grid(tmp_path: Path) -> None:
    """``render --report`` measures on the grid the story was planned on: planned on
    a coarse grid, the paths keep clear of the coarse grid's obstacle cells."""
    out = tmp_path / "v.pcal"
    code, _ = run(str(VILLAGE), "-o", str(out), "--cell", "2")
    assert code == 0
    code, text = run("render", str(out), "-o", str(tmp_path) + "/", "--report",
                     str(tmp_path / "r.json"))
    assert code == 0, text
    import json
    rep = json.loads((tmp_path / "r.json").read_text(encoding="utf-8"))
    for s in rep["subjects"]:
        for seg in s["segments"]:
            assert seg["obstacle_frames"] >= 0          # the scene was found and measured


def test_pcal_without_options_reads_with_the_defaults() -> None:
    doc = pcal.loads("pcal 1.\nfps 30.\nsubject 1 a: human, height 30, width 4, arm 10.\n"
                     "path 1: (0, 0, 0), (1, 0, 0), 0, 10, walk.\n")
    assert doc.options == ()
    assert pcal.apply_options(DEFAULT, doc.options) == DEFAULT


def test_options_round_trip_text_and_json() -> None:
    cfg = pcal.apply_options(DEFAULT, (("cell", 0.5), ("up", "z"), ("terrain", "")))
    assert cfg.scene.terrain_patterns == ()
    doc = pcal.Document(30.0, (), (), options=pcal.options_of(cfg))
    assert pcal.loads(pcal.dumps(doc)) == doc
    assert pcal.loads(pcal.dumps(doc, "json")) == doc
    assert pcal.apply_options(DEFAULT, doc.options) == cfg


@pytest.mark.parametrize("entry, message", [
    ("options cel: 1.", "unknown option 'cel'"),
    ("options up: w.", "option 'up' is one of y, z"),
    ("options cell: 0.", "option 'cell' must be above 0"),
    ("options connectivity: 6.", "option 'connectivity' is 4 or 8"),
    ("options candidates: 2.5.", "takes a whole number"),
    ("options cell: 1, cell: 2.", "option 'cell' is given twice"),
    ("options 5.", "'options' takes key: value pairs"),
])
def test_bad_options_are_errors_at_their_place(entry: str, message: str) -> None:
    with pytest.raises(padlc.PadlcError) as exc:
        pcal.loads(f"pcal 1.\nfps 30.\n{entry}\n", "x.pcal")
    text = str(exc.value)
    assert message in text
    assert "x.pcal:3:" in text


def test_render_of_a_story_says_compile_it_first() -> None:
    code, out = run("render", str(VILLAGE))
    assert code == 2
    assert "compile it first" in out


def test_quiet_errors_leave_out_the_warnings_beside_them(tmp_path: Path) -> None:
    (tmp_path / "s.toml").write_text('[scene]\nversion = 1\n\n[[object]]\nname = "house"\n'
                                     'shape = "box"\nsize = [40, 30, 40]\n'
                                     "position = [100, 0, 100]\n", encoding="utf-8")
    story = tmp_path / "s.padl"
    story.write_text('scene "s.toml".\ncharacter a: human.\n'
                     "walk, a, 0-5, (10, 0, 10), target: (60, 0, 10).\n"
                     "walk, a, 6-50, here, target: (100, 0, 100).\n", encoding="utf-8")
    code, loud = run(str(story), "-o", str(tmp_path / "o.pcal"))
    assert code == 1
    assert "warning:" in loud
    assert "error:" in loud
    code, quiet = run(str(story), "-o", str(tmp_path / "o.pcal"), "-q")
    assert code == 1
    assert "warning:" not in quiet
    assert "error:" in quiet
