"""Planner reach (issue 9): on layouts nobody tuned for, every statement whose
target is reachable reaches it, and the path keeps clear of the obstacles.

Both judgements are independent of the planner's grid: the layouts are written
as TOML scenes and compiled through the public pipeline; feasibility is a flood
fill over points whose exact distance (shapely) to every footprint leaves the
rotation pose room to turn, and collisions are the exact distance of each PCAL
segment to the footprints against the MIN pose.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import shapely
from scipy import ndimage

import padlc
from padlc import pcal

# The paper's body: MAX 24, rotation 14, MIN 6 (height 30, width 4, arm 10).
ROT, MIN = 14.0, 6.0
CELL = 1.0


def box(name: str, x: float, z: float, sx: float, sz: float) -> dict:
    return {"name": name, "shape": "box", "x": x, "z": z, "sx": sx, "sz": sz}


def cyl(name: str, x: float, z: float, r: float) -> dict:
    return {"name": name, "shape": "cylinder", "x": x, "z": z, "r": r}


def write_scene(folder: Path, size: tuple[float, float], objs: list[dict]) -> Path:
    w, d = size
    lines = ["[scene]", "version = 1", "", "[[object]]", 'name = "ground"', 'shape = "box"',
             f"size = [{w}, 1, {d}]", f"position = [{w / 2}, -1, {d / 2}]", 'kind = "terrain"']
    for o in objs:
        lines += ["", "[[object]]", f'name = "{o["name"]}"', f'shape = "{o["shape"]}"']
        if o["shape"] == "box":
            lines.append(f"size = [{o['sx']}, 20, {o['sz']}]")
        else:
            lines += [f"radius = {o['r']}", "height = 20"]
        lines.append(f"position = [{o['x']}, 0, {o['z']}]")
    path = folder / "scene.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def footprints(objs: list[dict]) -> shapely.Geometry:
    shapes = [shapely.box(o["x"] - o["sx"] / 2, o["z"] - o["sz"] / 2, o["x"] + o["sx"] / 2,
                          o["z"] + o["sz"] / 2) if o["shape"] == "box"
              else shapely.Point(o["x"], o["z"]).buffer(o["r"], 64) for o in objs]
    return shapely.union_all(shapes) if shapes else shapely.GeometryCollection()


def exact_clearance(size: tuple[float, float], obstacles: shapely.Geometry) -> np.ndarray:
    """``(H, W)`` exact distance from each cell centre to the nearest footprint or
    the edge of the ground (independent of padlc's raster)."""
    w, d = size
    xs = np.arange(int(w)) + 0.5
    zs = np.arange(int(d)) + 0.5
    gx, gz = np.meshgrid(xs, zs)
    pts = shapely.points(gx.ravel(), gz.ravel())
    dist = (shapely.distance(pts, obstacles).reshape(gx.shape) if not obstacles.is_empty
            else np.full(gx.shape, np.inf))
    edge = np.minimum.reduce([gx, gz, w - gx, d - gz])
    return np.minimum(dist, edge)


def feasible(size: tuple[float, float], obstacles: shapely.Geometry, start: tuple[float, float],
             goal: tuple[float, float]) -> bool:
    """Start and goal in one component of the points where the rotation pose turns
    freely (with a cell to spare for the raster)."""
    room = exact_clearance(size, obstacles) >= ROT / 2 + 2 * CELL
    labels, _ = ndimage.label(room)
    a = labels[int(start[1]), int(start[0])]
    return bool(a) and a == labels[int(goal[1]), int(goal[0])]


def compile_walk(folder: Path, size: tuple[float, float], objs: list[dict],
                 start: tuple[float, float], goal: tuple[float, float],
                 extra: str = "", correction: str = "clearance") -> tuple[padlc.Plan, pcal.Document]:
    write_scene(folder, size, objs)
    story = folder / "s.padl"
    story.write_text('scene "scene.toml".\ncharacter hero: human, height 30, width 4, arm 10.\n'
                     f"walk, hero, 0-4000, ({start[0]}, 0, {start[1]}), "
                     f"target: ({goal[0]}, 0, {goal[1]}){extra}.\n", encoding="utf-8")
    d = padlc.DEFAULT
    config = replace(d, plan=replace(d.plan, correction=correction))
    plan = padlc.compile_story(padlc.read_story(story, config), config)
    return plan, plan.document


def reached(doc: pcal.Document, goal: tuple[float, float]) -> bool:
    end = doc.paths[-1].end
    return math.hypot(end[0] - goal[0], end[2] - goal[1]) < 1e-3     # PCAL rounds to 1e-4


def assert_clear(doc: pcal.Document, obstacles: shapely.Geometry) -> None:
    """Every segment keeps the MIN pose (less one cell for the raster) off every footprint."""
    for p in doc.paths:
        seg = (shapely.LineString([(p.start[0], p.start[2]), (p.end[0], p.end[2])])
               if p.start != p.end else shapely.Point(p.start[0], p.start[2]))
        gap = shapely.distance(seg, obstacles) if not obstacles.is_empty else math.inf
        assert gap >= MIN / 2 - CELL, (p, gap)


# layouts --------------------------------------------------------------------------

def wall_side_start(rng: np.random.Generator) -> tuple:
    """A long wall with the start a few units from it (a "close" relation), and a
    target across an open field."""
    size = (200.0, 160.0)
    wz = float(rng.uniform(40, 60))
    objs = [box("wall", 100, wz, 160, 4)]
    gap = float(rng.uniform(MIN / 2 + 1.2, ROT / 2 - 0.5))       # MIN fits, rotation does not
    start = (float(rng.uniform(40, 160)), wz + 2 + gap)
    goal = (float(rng.uniform(20, 180)), float(rng.uniform(110, 140)))
    objs.append(cyl("fountain", goal[0] + 15, goal[1] + 10, 5))
    return size, objs, start, goal


def doorway(rng: np.random.Generator) -> tuple:
    """Two rooms joined only by a doorway 1.5 x the MIN pose wide."""
    size = (200.0, 120.0)
    door = 1.5 * MIN
    dz = float(rng.uniform(30, 90))
    objs = [box("wallS", 100, (dz - door / 2) / 2, 4, dz - door / 2),
            box("wallN", 100, (dz + door / 2 + 120) / 2, 4, 120 - dz - door / 2)]
    start = (float(rng.uniform(20, 75)), float(rng.uniform(20, 100)))
    goal = (float(rng.uniform(125, 180)), float(rng.uniform(20, 100)))
    return size, objs, start, goal


def city(rng: np.random.Generator, coverage: float, n: int = 40, side: float = 320.0) -> tuple:
    """Blocks and towers on a square, about ``coverage`` of it, streets between,
    plazas at two opposite corners."""
    size = (side, side)
    objs: list[dict] = []
    covered = 0.0
    blocks = int(math.sqrt(n))
    pitch = side / blocks
    for i in range(blocks):
        for j in range(blocks):
            if (i, j) in ((0, 0), (blocks - 1, blocks - 1)):
                continue                                    # the plazas
            cx, cz = (i + 0.5) * pitch, (j + 0.5) * pitch
            street = float(rng.uniform(20, 40))
            s = pitch - street
            want = coverage * pitch * pitch * rng.uniform(0.7, 1.3)
            a = min(math.sqrt(want), s)
            if rng.random() < 0.25:
                objs.append(cyl(f"t{i}_{j}", cx, cz, a / 2))
                covered += math.pi * a * a / 4
            else:
                objs.append(box(f"b{i}_{j}", cx + rng.uniform(-1, 1) * (s - a) / 2,
                                cz + rng.uniform(-1, 1) * (s - a) / 2, a, a))
                covered += a * a
    start = (pitch * 0.5 + rng.uniform(-5, 5), pitch * 0.5 + rng.uniform(-5, 5))
    goal = (side - pitch * 0.5 + rng.uniform(-5, 5), side - pitch * 0.5 + rng.uniform(-5, 5))
    return size, objs, start, goal


def maze(rng: np.random.Generator) -> tuple:
    """Walls with gaps (wider than the rotation pose) at random places."""
    size = (240.0, 240.0)
    objs = []
    for k, x in enumerate((60, 120, 180)):
        gz = float(rng.uniform(40, 200))
        objs.append(box(f"w{k}a", x, (gz - 14) / 2, 4, gz - 14))
        objs.append(box(f"w{k}b", x, (gz + 14 + 240) / 2, 4, 240 - gz - 14))
    start = (20.0, float(rng.uniform(20, 220)))
    goal = (220.0, float(rng.uniform(20, 220)))
    return size, objs, start, goal


LAYOUTS = {
    "wall_side": wall_side_start,
    "doorway": doorway,
    "city25": lambda rng: city(rng, 0.25),
    "city35": lambda rng: city(rng, 0.35),
    "maze": maze,
}


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("kind", sorted(LAYOUTS))
def test_reachable_targets_are_reached_without_collision(kind: str, seed: int,
                                                         tmp_path: Path) -> None:
    rng = np.random.default_rng(1000 * seed + len(kind))
    size, objs, start, goal = LAYOUTS[kind](rng)
    obstacles = footprints(objs)
    if kind == "wall_side":
        known = feasible(size, obstacles, (start[0], start[1] + ROT), goal)
    elif kind == "doorway":
        known = True                  # walked straight through: MIN fits, by construction
    else:
        known = feasible(size, obstacles, start, goal)
    assert known, "the generator made an infeasible layout"
    plan, doc = compile_walk(tmp_path, size, objs, start, goal)
    stops = [d.message for d in plan.warnings if "cannot reach" in d.message]
    assert reached(doc, goal), stops
    assert not stops
    assert_clear(doc, obstacles)


def test_a_turn_where_the_rotation_pose_cannot_fit_is_cut_and_named(tmp_path: Path) -> None:
    """An L-shaped alley 1.5 x MIN wide: walking it means turning inside it, where
    the rotation pose does not fit.  The path stops at the corner, the warning
    names the place, the walls and the widths."""
    size = (160.0, 160.0)
    wide = 1.5 * MIN
    # an L-shaped corridor: from (10, 20) east to x = 100, then north to z = 150
    objs = [box("south", 60, 20 - wide / 2 - 10, 140, 20),            # below the east leg
            box("block", 50, 85, 100 - wide / 2 - (-0) + 0, 130 - wide),  # inside the L
            box("east", 100 + wide / 2 + 30, 90, 60, 180)]              # right of the north leg
    # 'block' spans x in [0, 100 - wide/2], z in [20 + wide/2, 150]
    objs[1] = box("block", (100 - wide / 2) / 2, (20 + wide / 2 + 160) / 2,
                  100 - wide / 2, 160 - 20 - wide / 2)
    start, goal = (10.0, 20.0), (100.0, 150.0)
    plan, doc = compile_walk(tmp_path, size, objs, start, goal)
    msgs = [d.message for d in plan.warnings if "cannot reach" in d.message]
    assert len(msgs) == 1
    assert "would have to turn at" in msgs[0]
    assert "units wide and turning needs 14.0" in msgs[0]
    assert "'" in msgs[0].split("turn at", 1)[1]                        # names a wall
    assert not reached(doc, goal)
    assert_clear(doc, footprints(objs))
    text = padlc.pipeline.__name__ and __import__("padlc.plan.report", fromlist=["explain"])
    assert "turn at (" in text.explain(plan)


def test_paper_rule_is_kept_behind_an_option(tmp_path: Path) -> None:
    """--correction paper is the literal Algorithm 3 over a shortest path: next to a
    wall it stops short, where the clearance rule gets there."""
    rng = np.random.default_rng(7)
    size, objs, start, goal = wall_side_start(rng)
    _, doc = compile_walk(tmp_path, size, objs, start, goal, correction="clearance")
    assert reached(doc, goal)
    _, paper = compile_walk(tmp_path, size, objs, start, goal, correction="paper")
    assert dict(paper.options)["correction"] == "paper"
    assert dict(doc.options)["correction"] == "clearance"


def _group_ends(doc: pcal.Document) -> tuple[list, list]:
    starts, ends = [], []
    for s in doc.subjects:
        ps = doc.paths_of(s.id)
        starts.append((ps[0].start[0], ps[0].start[2]))
        ends.append((ps[-1].end[0], ps[-1].end[2]))
    return starts, ends


def _min_gap(points: list) -> float:
    return min(math.dist(a, b) for i, a in enumerate(points) for b in points[i + 1:])


def test_group_members_never_share_a_spot(tmp_path: Path) -> None:
    """Three members `in_front_of(house) far` with the house near the scene's edge:
    each stands at its own place, at least a MAX pose (24) apart, less a cell."""
    size = (200.0, 160.0)
    objs = [box("house", 100, 120, 40, 30)]
    write_scene(tmp_path, size, objs)
    story = tmp_path / "g.padl"
    story.write_text('scene "scene.toml".\ncharacter a: human.\ncharacter b: human.\n'
                     "character c: human.\n"
                     "walk, {a, b, c}, 0-300, in_front_of(house) far, target: (100, 0, 20).\n",
                     encoding="utf-8")
    plan = padlc.compile_story(padlc.read_story(story))
    starts, ends = _group_ends(plan.document)
    assert _min_gap(starts) >= 24 - CELL
    assert _min_gap(ends) >= 24 - CELL
    assert_clear(plan.document, footprints(objs))


def test_a_group_in_a_narrow_place_falls_into_single_file(tmp_path: Path) -> None:
    """A corridor 30 wide holds one MAX pose across: the group's target places line
    up one behind the other, with a warning, and never overlap."""
    size = (240.0, 160.0)
    objs = [box("north", 120, 115, 120, 70), box("south", 120, 25, 120, 30)]
    write_scene(tmp_path, size, objs)   # corridor z in (40, 80) between x 60 and 180
    story = tmp_path / "g.padl"
    story.write_text('scene "scene.toml".\ncharacter a: human.\ncharacter b: human.\n'
                     "character c: human.\n"
                     "walk, {a, b, c}, 0-600, (20, 0, 60), target: (120, 0, 60).\n",
                     encoding="utf-8")
    plan = padlc.compile_story(padlc.read_story(story))
    starts, ends = _group_ends(plan.document)
    assert _min_gap(ends) >= 24 - CELL
    assert any("line up one behind the other" in d.message for d in plan.warnings)
    assert all(abs(z - 60) < 8 for _, z in ends)                      # all inside the corridor
    assert_clear(plan.document, footprints(objs))


def test_check_places_group_members_where_the_planner_does(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from padlc.cli import cli

    write_scene(tmp_path, (200.0, 160.0), [box("house", 100, 120, 40, 30)])
    story = tmp_path / "g.padl"
    story.write_text('scene "scene.toml".\ncharacter a: human.\ncharacter b: human.\n'
                     "walk, {a, b}, 0-300, in_front_of(house) far, target: (100, 0, 20).\n",
                     encoding="utf-8")
    plan = padlc.compile_story(padlc.read_story(story))
    starts, _ = _group_ends(plan.document)
    out = CliRunner().invoke(cli, ["check", str(story)]).output
    for (x, z), who in zip(starts, ("a", "b"), strict=True):
        assert f"for {who} -> ({x:g}, 0, {z:g})" in out, out
