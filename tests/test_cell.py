"""The grid's cell follows the characters: a metre-scale scene's walker is not planned on
cells wider than itself (a path crosses a cell anywhere, not at its centre, and on 1 m
cells a 0.4 m wide walker's path through the shared truck town cut a house's corner,
its body 0.15 m into the house)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import padlc
from indep import plan_positions
from padlc.config import DEFAULT
from padlc.scene.grid import DEFAULT_CELL, Grid, story_cell

SHARED = Path(__file__).resolve().parents[2] / "shared" / "scenes"
TOWN = SHARED / "truck_town" / "town_model.gltf"
needs_town = pytest.mark.skipif(not TOWN.is_file(), reason="../shared/scenes is not here")

TOWN_STORY = ('scene "{scene}".\nfps 30.\n'
              "character ann: human, height 1.7, width 0.4, arm 0.6.\n"
              "character ben: human, height 1.8, width 0.45, arm 0.6.\n"
              "walk, ann, 0-1500, in_front_of(House01) close, "
              "target: in_front_of(House05) close.\n"
              "run, ben, 0-660, behind_of(House07) close, target: in_front_of(House04) far.\n")

BOXES = """[scene]
version = 1
name = "yard"

[[object]]
name = "ground"
shape = "box"
size = [{size}, 0.1, {size}]
position = [0, -0.1, 0]
kind = "terrain"

[[object]]
name = "shed"
shape = "box"
size = [3, 2.5, 2]
position = [0, 0, 0]
yaw = 27
"""


def disc_overlap(grid: Grid, xz: np.ndarray, radius: float) -> float:
    """The most a disc of ``radius`` at any of the points ``xz (n, 2)`` reaches into
    a blocked cell's square (0: none), by plain geometry: the distance from each
    point to the nearest blocked square."""
    blocked = np.argwhere(grid.blocked)
    lo = np.stack([grid.x0 + blocked[:, 1] * grid.cell, grid.z0 + blocked[:, 0] * grid.cell], 1)
    worst = 0.0
    for p in xz:
        near = np.all(np.abs(lo + grid.cell / 2 - p) < radius + grid.cell, axis=1)
        if not near.any():
            continue
        sq = lo[near]
        d = np.maximum(np.maximum(sq - p, p - (sq + grid.cell)), 0.0)
        worst = max(worst, radius - float(np.sqrt((d ** 2).sum(axis=1)).min()))
    return worst


def compile_town(tmp_path: Path, *extra: str) -> Path:
    story = tmp_path / "town.padl"
    story.write_text(TOWN_STORY.format(scene=TOWN.as_posix()))
    out = tmp_path / "town.pcal"
    from click.testing import CliRunner

    from padlc.cli import cli

    res = CliRunner().invoke(cli, [str(story), "-o", str(out), "-q", *extra])
    assert res.exit_code == 0, res.output
    return out


@needs_town
def test_a_metre_scale_walker_keeps_its_body_off_the_houses(tmp_path: Path) -> None:
    planned = padlc.read_plan(str(compile_town(tmp_path)))
    assert planned.config.plan.cell == pytest.approx(0.2)      # half ann's width
    assert dict(planned.document.options)["cell"] == pytest.approx(0.2)
    grid = planned.grid()
    assert grid is not None and grid.cell == pytest.approx(0.2)
    doc = planned.document
    for s in doc.subjects:
        last = max(p.end_frame for p in doc.paths if p.subject == s.id)
        xz = plan_positions(doc, s.name, np.arange(0, last + 1, 0.25))[:, [0, 2]]
        # (on 1 m cells: ann 0.146 m into House01's corner cells, ben 0.018 m)
        assert disc_overlap(grid, xz, s.body.width / 2) == 0.0, s.name


@needs_town
def test_a_cell_asked_for_is_the_cell(tmp_path: Path) -> None:
    planned = padlc.read_plan(str(compile_town(tmp_path, "--cell", "1")))
    assert planned.config.plan.cell == 1.0
    grid = planned.grid()
    assert grid is not None and grid.cell == 1.0


def test_the_papers_characters_keep_the_papers_cell() -> None:
    # the examples' characters (widths 3 to 5 units) are planned on 1x1 cells as before
    story = padlc.read_story(str(Path(__file__).resolve().parents[1] / "examples"
                                 / "courtyard.padl"))
    plan = padlc.compile_story(story)
    assert plan.grid.cell == DEFAULT_CELL
    assert dict(plan.document.options)["cell"] == DEFAULT_CELL


def yard(tmp_path: Path, size: float) -> padlc.StoryScene:
    (tmp_path / "yard.toml").write_text(BOXES.format(size=size))
    (tmp_path / "yard.padl").write_text(
        'scene "yard.toml".\ncharacter kid: human, height 1.2, width 0.3, arm 0.4.\n'
        f"walk, kid, 0-300, ({-size / 2 + 1}, 0, 0), target: ({size / 2 - 1}, 0, 0).\n")
    return padlc.story_scene(str(tmp_path / "yard.padl"))


def test_a_narrow_character_gets_a_fine_cell(tmp_path: Path) -> None:
    ss = yard(tmp_path, 20.0)
    assert ss.grid.cell == pytest.approx(0.15)
    plan = padlc.compile_story(ss.story, scene=ss.scene)
    doc = plan.document
    xz = plan_positions(doc, "kid", np.arange(0, 301, 0.25))[:, [0, 2]]
    assert disc_overlap(plan.grid, xz, 0.15) == 0.0


def test_a_grid_too_large_for_the_fine_cell_is_coarsened_to_fit(tmp_path: Path) -> None:
    ss = yard(tmp_path, 400.0)
    for cfg, budget in ((replace(DEFAULT, plan=replace(DEFAULT.plan, auto_cells=1_000_000)),
                         1_000_000),
                        (replace(DEFAULT, plan=replace(DEFAULT.plan, max_cells=600_000)),
                         600_000),
                        (DEFAULT, DEFAULT.plan.auto_cells)):
        cell = story_cell(ss.scene, cfg, 0.3)
        assert 0.15 < cell <= DEFAULT_CELL
        assert float(f"{cell:.3g}") == cell                        # three digits ...
        assert (math.ceil(400 / cell) + 1) ** 2 <= budget         # ... within the budget
        finer = float(f"{cell - 10 ** (math.floor(math.log10(cell)) - 2):.3g}")
        assert (math.ceil(400 / finer) + 1) ** 2 > budget         # ... the finest that is
        grid = padlc.story_scene(str(tmp_path / "yard.padl"), cfg).grid
        assert grid.cell == cell and grid.blocked.size <= budget
    # a cell set is kept, whatever the characters
    fixed = replace(cfg, plan=replace(cfg.plan, cell=0.5))
    assert story_cell(ss.scene, fixed, 0.3) == 0.5
    # and the paper's cell where nobody is narrow
    assert story_cell(ss.scene, cfg, 4.0) == DEFAULT_CELL


def test_only_characters_that_go_somewhere_ask_for_a_cell(tmp_path: Path) -> None:
    # a 0.01-wide pebble declared and never used, or only standing, changes nothing (it
    # made the square's grid 425 times larger); walking, it asks for its cell, within
    # the working size
    examples = Path(__file__).resolve().parents[1] / "examples"
    base = (examples / "square.padl").read_text()
    (tmp_path / "square.toml").write_text((examples / "square.toml").read_text())
    pebble = "character pebble: object, height 0.1, width 0.01, arm 0.\n"
    text = base.replace("character bob:", pebble + "character bob:", 1)
    plain = padlc.compile_story(padlc.read_story(str(examples / "square.padl")))
    for extra, cell in (("", DEFAULT_CELL), ("stand, pebble, 0-100, (100, 0, 100).\n",
                                             DEFAULT_CELL)):
        (tmp_path / "s.padl").write_text(text + extra)
        plan = padlc.compile_story(padlc.read_story(str(tmp_path / "s.padl")))
        assert plan.grid.cell == cell
        alice = [p for p in plan.document.paths if p.subject == 1]
        assert alice == [p for p in plain.document.paths if p.subject == 1]
    (tmp_path / "s.padl").write_text(
        text + "walk, pebble, 0-200, (100, 0, 100), target: (140, 0, 140).\n")
    ss = padlc.story_scene(str(tmp_path / "s.padl"))
    assert 0.005 < ss.grid.cell < DEFAULT_CELL
    assert ss.grid.blocked.size <= DEFAULT.plan.auto_cells


def test_a_statements_scale_narrows_the_walker(tmp_path: Path) -> None:
    # a 4-wide human walking at scale 0.25 is 1 wide: cells of 0.5
    examples = Path(__file__).resolve().parents[1] / "examples"
    (tmp_path / "square.toml").write_text((examples / "square.toml").read_text())
    (tmp_path / "s.padl").write_text(
        'scene "square.toml".\ncharacter kim: human, height 30, width 4, arm 10.\n'
        "walk, kim, 0-200, (100, 0, 100), target: (140, 0, 140), scale: 0.25.\n")
    assert padlc.story_scene(str(tmp_path / "s.padl")).grid.cell == pytest.approx(0.5)


@needs_town
def test_a_run_over_the_towns_slopes_keeps_its_height_smooth(tmp_path: Path) -> None:
    # the PCAL's heights follow the ground between cell centres: taken cell by cell, the
    # run's own vertical acceleration was 10.7 heights/s² in the 99th percentile over
    # the town's slopes (stairs, and a zigzag where it crossed cells diagonally); 7.4 now
    from padlc.motion.measures import root_acceleration

    story = tmp_path / "town.padl"
    story.write_text(TOWN_STORY.format(scene=TOWN.as_posix()).replace("0-660", "0-830"))
    doc = padlc.compile_story(padlc.read_story(str(story))).document
    ben = doc.subject("ben")
    xyz = plan_positions(doc, "ben", np.arange(0, 831, dtype=float))
    up = root_acceleration(xyz * [0.0, 1.0, 0.0], doc.fps, DEFAULT.measure)
    assert float(np.percentile(up, 99)) < 8.5 * ben.body.height
