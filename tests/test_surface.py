"""The walkable-surface model (issue 11) on indoor scenes made here and on
third-party scenes read in place from ../shared/scenes.

Judged independently of the planner's grid: every sampled point of every PCAL
path is checked with a ray caster written here (Moller-Trumbore over the
scene's triangles, as trimesh loads them): a ray down from head height must
first meet an upward surface within a step of the path's height (the character
stands on something, with nothing in its body above), and horizontal rays at
knee, waist and chest height must meet no triangle within the MIN pose's
radius less a cell (the body touches no wall).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh

import padlc
from indep import scene_triangles  # (trimesh's own loading of a mesh file)
from padlc import pcal

SHARED = Path(__file__).resolve().parents[2] / "shared" / "scenes"


# an independent ray caster ---------------------------------------------------------



def ray_hits(tris: np.ndarray, origin: np.ndarray, direction: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """Distances along the ray to every triangle it meets, and whether each of those
    faces up (normal by winding, y > 0)."""
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    e1, e2 = b - a, c - a
    p = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origin - a
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = (q @ direction) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9) & (t > 1e-9)
    normal_y = np.cross(e1, e2)[:, 1]
    return t[hit], normal_y[hit] > 0


def samples(doc: pcal.Document, spacing: float) -> list[tuple[float, float, float]]:
    out = []
    for p in doc.paths:
        a, b = np.array(p.start), np.array(p.end)
        n = max(int(math.ceil(np.linalg.norm((b - a)[[0, 2]]) / spacing)), 1)
        out.extend(tuple(a + (b - a) * k / n) for k in range(n + 1))
    return out


def assert_walks_on_surfaces(doc: pcal.Document, tris: np.ndarray, height: float,
                             step: float, radius: float, cell: float) -> None:
    """The independent check, at every sample of the PCAL paths."""
    lo, hi = tris.min(axis=1), tris.max(axis=1)            # (n, 3) boxes: only near ones
    for x, y, z in samples(doc, max(cell, radius)):
        top = np.array([x, y + height, z])
        below = (lo[:, 0] <= x) & (hi[:, 0] >= x) & (lo[:, 2] <= z) & (hi[:, 2] >= z)
        t, up = ray_hits(tris[below], top, np.array([0.0, -1.0, 0.0]))
        assert len(t), f"nothing under ({x:.2f}, {y:.2f}, {z:.2f})"
        first = int(np.argmin(t))
        floor = y + height - t[first]
        assert up[first], f"the first surface under ({x:.2f}, {z:.2f}) faces down"
        assert abs(floor - y) <= step + 1e-6, (x, y, z, floor)
        near_box = ((lo[:, 0] <= x + radius) & (hi[:, 0] >= x - radius)
                    & (lo[:, 2] <= z + radius) & (hi[:, 2] >= z - radius)
                    & (lo[:, 1] <= floor + height) & (hi[:, 1] >= floor))
        body = tris[near_box]
        for frac in (0.3, 0.55, 0.8):
            o = np.array([x, floor + frac * height, z])
            for ang in np.linspace(0, 2 * math.pi, 8, endpoint=False):
                d = np.array([math.cos(ang), 0.0, math.sin(ang)])
                t, _ = ray_hits(body, o, d)
                near = t.min() if len(t) else math.inf
                assert near >= radius - cell, (x, y, z, frac, ang, near)


def compile_text(folder: Path, text: str, cell: float | None, footprints: str = "surface",
                 ground_plane: str = "auto") -> padlc.Plan:
    story = folder / "s.padl"
    story.write_text(text, encoding="utf-8")
    d = padlc.DEFAULT
    config = replace(d, scene=replace(d.scene, footprints=footprints, ground_plane=ground_plane),
                     plan=replace(d.plan, cell=cell))
    return padlc.compile_story(padlc.read_story(story, config), config)


def reached(doc: pcal.Document, goal: tuple[float, float]) -> bool:
    end = doc.paths[-1].end
    return math.hypot(end[0] - goal[0], end[2] - goal[1]) < 1e-3


# an indoor scene made here ------------------------------------------------------------

def _box(name: str, lo: tuple, hi: tuple) -> trimesh.Trimesh:
    m = trimesh.creation.box(extents=np.subtract(hi, lo))
    m.apply_translation(np.add(lo, hi) / 2)
    m.metadata["name"] = name
    return m


def make_house(folder: Path) -> Path:
    """Two rooms (floor, walls and ceiling in one mesh, 'shell'), a door between
    them, a table in the first room, a lamp above head height in the second, a
    ramp up to a raised platform; metres, +Y up, the paper's axes."""
    parts = [
        _box("floor", (0, -0.2, 0), (12, 0, 6)),
        _box("ceiling", (0, 3.0, 0), (12, 3.2, 6)),
        _box("wallS", (0, 0, -0.2), (12, 3, 0)), _box("wallN", (0, 0, 6), (12, 3, 6.2)),
        _box("wallW", (-0.2, 0, 0), (0, 3, 6)), _box("wallE", (12, 0, 0), (12.2, 3, 6)),
        # the middle wall, with a door 1.2 wide from z = 2.4 to 3.6
        _box("midA", (5.9, 0, 0), (6.1, 3, 2.4)), _box("midB", (5.9, 0, 3.6), (6.1, 3, 6)),
    ]
    return _write_glb(folder / "house.glb", {"shell": trimesh.util.concatenate(parts),
                                             "table": _box("table", (2, 0, 2), (4, 0.75, 4)),
                                             "lamp": _box("lamp", (8, 2.2, 2), (10, 2.4, 4))})


def _write_glb(path: Path, nodes: dict[str, trimesh.Trimesh]) -> Path:
    """A glb scene of ``nodes`` (name -> mesh) at ``path``."""
    s = trimesh.Scene()
    for name, mesh in nodes.items():
        s.add_geometry(mesh, node_name=name, geom_name=name)
    path.write_bytes(s.export(file_type="glb"))
    return path


HOUSE_STORY = ('scene "house.glb".\ncharacter bob: human, height 1.75, width 0.4, arm 0.6.\n'
               "walk, bob, 0-600, (1, 0, 1), target: (9, 0, 3).\n")


def test_a_room_shell_is_walkable_inside_through_its_door(tmp_path: Path) -> None:
    glb = make_house(tmp_path)
    plan = compile_text(tmp_path, HOUSE_STORY, 0.1)
    doc = plan.document
    assert reached(doc, (9.0, 3.0))
    assert not [d for d in plan.warnings if "cannot reach" in d.message]
    # through the door: where the path crosses x = 6 it is between z 2.4 and 3.6
    for p in doc.paths:
        (x0, _, z0), (x1, _, z1) = p.start, p.end
        if (x0 - 6) * (x1 - 6) < 0:
            z = z0 + (z1 - z0) * (6 - x0) / (x1 - x0)
            assert 2.4 + 0.2 < z < 3.6 - 0.2, z
    assert_walks_on_surfaces(doc, scene_triangles(glb), 1.75, 0.09 * 1.75, 0.3, 0.1)


def test_furniture_blocks_and_a_lamp_above_head_does_not(tmp_path: Path) -> None:
    make_house(tmp_path)
    plan = compile_text(tmp_path, HOUSE_STORY, 0.1)
    g = plan.grid
    assert g.blocked[g.to_cell(3.0, 3.0)]                  # under the table: no headroom
    assert not g.blocked[g.to_cell(9.0, 3.0)]              # under the lamp at 2.2 m: free
    assert abs(float(g.ground[g.to_cell(9.0, 3.0)])) < 1e-9
    assert g.blocked[g.to_cell(6.0, 1.0)]                  # the middle wall
    assert not g.blocked[g.to_cell(6.0, 3.0)]              # its door


def test_hull_footprints_keep_the_old_behaviour(tmp_path: Path) -> None:
    """--footprints hull blocks each object's convex footprint: the shell covers the
    whole house, so the start inside it is an error."""
    make_house(tmp_path)
    with pytest.raises(padlc.PadlcError) as exc:
        compile_text(tmp_path, HOUSE_STORY, 0.1, footprints="hull")
    assert "shell" in str(exc.value)


# the ground plane: laid for objects on nothing, not around a scene's own floors ---------

OUTSIDE = (-3.0, 3.0)                  # beside the house's west wall, on no floor of its own


def make_open_room(folder: Path) -> Path:
    """A room whose west side is open: a thin floor (5 cm, within a step of the
    ground under it) and three walls, in one mesh."""
    room = trimesh.util.concatenate([
        _box("floor", (0, -0.05, 0), (6, 0, 6)),
        _box("wallS", (0, 0, -0.2), (6, 3, 0)), _box("wallN", (0, 0, 6), (6, 3, 6.2)),
        _box("wallE", (6, 0, 0), (6.2, 3, 6))])
    return _write_glb(folder / "room.glb", {"room": room})


ROOM_STORY = ('scene "room.glb".\ncharacter bob: human, height 1.75, width 0.4, arm 0.6.\n'
              "walk, bob, 0-300, (1, 0, 1), target: (5, 0, 5).\n")


def test_a_scene_with_its_own_floor_gets_no_plane_around_it(tmp_path: Path) -> None:
    """The story's places stand on the room's floor: beyond its open side is no floor
    (off the scene's ground), not a plane to walk out onto."""
    make_open_room(tmp_path)
    g = compile_text(tmp_path, ROOM_STORY, 0.1).grid
    out = g.to_cell(*OUTSIDE)
    assert g.blocked[out] and g.owner[out] == -2
    assert not g.blocked[g.to_cell(1.0, 1.0)]
    old = compile_text(tmp_path, ROOM_STORY, 0.1, ground_plane="always").grid
    assert not old.blocked[old.to_cell(*OUTSIDE)]           # the plane, walked onto
    assert float(old.ground[old.to_cell(*OUTSIDE)]) == pytest.approx(-0.05)   # the room's foot
    # on the floor, the same grid either way
    (r0, c0), (r1, c1) = old.to_cell(0.5, 0.5), old.to_cell(5.5, 5.5)
    assert np.array_equal(g.blocked[r0:r1, c0:c1], old.blocked[r0:r1, c0:c1])
    assert np.array_equal(g.ground[r0:r1, c0:c1], old.ground[r0:r1, c0:c1])
    # a closed house: the outside is unreached either way, but it is no floor now
    make_house(tmp_path)
    g = compile_text(tmp_path, HOUSE_STORY, 0.1).grid
    assert g.owner[g.to_cell(*OUTSIDE)] == -2


def test_a_place_on_no_floor_of_the_scene_keeps_the_plane(tmp_path: Path) -> None:
    """A story that starts outside the house stands on nothing the scene has: the plane
    is laid, as for houses modelled as boxes; with ``never`` that start is an error at
    its own position."""
    make_house(tmp_path)
    text = HOUSE_STORY.replace("(1, 0, 1)", "(-3, 0, 3)")
    g = compile_text(tmp_path, text, 0.1).grid
    assert not g.blocked[g.to_cell(*OUTSIDE)]
    with pytest.raises(padlc.PadlcError) as exc:
        compile_text(tmp_path, text, 0.1, ground_plane="never")
    d = exc.value.diagnostics[0]
    assert "(-3, 0, 3) is off the scene's ground" in d.message
    assert d.span is not None and d.span.line == 3


def test_the_ground_plane_option_is_recorded_and_read_back(tmp_path: Path) -> None:
    from padlc import pipeline
    from padlc.pcal.options import options_of, problem

    make_open_room(tmp_path)
    plan = compile_text(tmp_path, ROOM_STORY, 0.1, ground_plane="always")
    assert ("ground_plane", "always") in options_of(plan.config)
    assert all(k != "ground_plane" for k, _ in options_of(padlc.DEFAULT))
    out = tmp_path / "s.pcal"
    pipeline.write_plan(plan, out)
    planned = pipeline.read_plan(str(out))
    assert planned.config.scene.ground_plane == "always"
    g = planned.grid()
    assert g is not None and not g.blocked[g.to_cell(*OUTSIDE)]     # the grid it was planned on
    assert "one of auto, always, never" in (problem("ground_plane", "sometimes") or "")


# third-party scenes ----------------------------------------------------------------------

needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/scenes is not here")


@needs_shared
@pytest.mark.slow
def test_living_room_walks_inside_the_room(tmp_path: Path) -> None:
    glb = SHARED / "living_room" / "living_room.glb"
    plan = compile_text(tmp_path, f'scene "{glb}".\n'
                        "character bob: human, height 1.75, width 0.4, arm 0.6.\n"
                        "walk, bob, 0-300, (-3.5, 1, 0.5), target: (0, 1, 8).\n", 0.05)
    doc = plan.document
    assert reached(doc, (0.0, 8.0))
    assert_walks_on_surfaces(doc, scene_triangles(glb), 1.75, 0.09 * 1.75, 0.3, 0.05)


@needs_shared
def test_the_navigation_level_is_walked_on_its_floors_only(tmp_path: Path) -> None:
    """The shared navigation level is floors, ramps and platforms in the air (one
    OBJ object).  With a plane laid under it, a walk to a platform the floors do not
    lead to left the level through a gap and walked round it in the void; now every
    sampled point stands on the level, and the planner says the target is out of reach."""
    obj = SHARED / "navigation_level" / "level_mesh.obj"
    text = (f'scene "{obj}".\nfps 30.\ncharacter ann: human, height 1.7, width 0.4, arm 0.6.\n'
            "walk, ann, 0-400, (0.3, 0, 3.2), target: (5.9, 1.03, 1.9).\n")
    tris = scene_triangles(obj)
    plan = compile_text(tmp_path, text, None)
    assert [d for d in plan.warnings if "cannot reach" in d.message]
    assert_walks_on_surfaces(plan.document, tris, 1.7, 0.09 * 1.7, 0.3, plan.grid.cell)
    old = compile_text(tmp_path, text, None, ground_plane="always").document
    with pytest.raises(AssertionError, match="nothing under"):
        assert_walks_on_surfaces(old, tris, 1.7, 0.09 * 1.7, 0.3, plan.grid.cell)


@needs_shared
@pytest.mark.slow
def test_truck_town_walks_over_its_hills(tmp_path: Path) -> None:
    gltf = SHARED / "truck_town" / "town_model.gltf"
    plan = compile_text(tmp_path, f'scene "{gltf}".\n'
                        "character bob: human, height 1.75, width 0.4, arm 0.6.\n"
                        "walk, bob, 0-1500, (-20, 0, 20), target: (30, 0, -20).\n", 0.5)
    doc = plan.document
    assert reached(doc, (30.0, -20.0))
    heights = [p.start[1] for p in doc.paths]
    assert max(heights) - min(heights) > 2.0               # it climbs: the path is draped
    # half a cell of tolerance more on a 0.5 m grid: the raster's own error
    assert_walks_on_surfaces(doc, scene_triangles(gltf), 1.75, 0.09 * 1.75 + 0.5 * 0.5,
                             0.3, 0.5)


# several levels: a bridge and a balcony (padlc.scene.examples.levels) ---------------------

def make_levels(folder: Path) -> Path:
    from padlc.scene.examples import levels

    path = folder / "levels.glb"
    path.write_bytes(levels().export(file_type="glb"))
    return path


def walk_story(start: tuple[float, float, float], target: tuple[float, float, float]) -> str:
    def point(p: tuple[float, float, float]) -> str:
        return "(" + ", ".join(f"{v:g}" for v in p) + ")"

    return ('scene "levels.glb".\ncharacter bob: human, height 1.75, width 0.4, arm 0.6.\n'
            f"walk, bob, 0-600, {point(start)}, target: {point(target)}.\n")


def assert_no_cliff_between_free_cells(plan: padlc.Plan, climb: float) -> None:
    """The grid never lets the planner step between free neighbours on different levels."""
    g = plan.grid
    free = ~g.blocked
    for a, b in (((slice(None), slice(1, None)), (slice(None), slice(None, -1))),
                 ((slice(1, None), slice(None)), (slice(None, -1), slice(None)))):
        both = free[a] & free[b]
        assert np.all(np.abs(g.ground[a] - g.ground[b])[both] <= climb + 1e-6)


LEVEL_CELL = 0.1
CLIMB = max(0.09 * 1.75, LEVEL_CELL)          # a step, or a 45-degree slope over a cell


@pytest.mark.parametrize("start, target, y", [
    ((15, 0, 1), (15, 0, 11), 0.0),            # on the floor: under the bridge deck
    ((11, 3, 6), (19, 3, 6), 3.0),             # on the deck: over the floor
    ((15, 3, 19), (11, 3, 20), 3.0),           # on the balcony
    ((15, 0, 12), (15, 0, 20), 0.0),           # on the floor: under the balcony
])
def test_the_level_is_the_one_under_the_start(tmp_path: Path, start: tuple, target: tuple,
                                              y: float) -> None:
    glb = make_levels(tmp_path)
    plan = compile_text(tmp_path, walk_story(start, target), LEVEL_CELL)
    doc = plan.document
    assert reached(doc, (target[0], target[2]))
    heights = [p.start[1] for p in doc.paths] + [doc.paths[-1].end[1]]
    assert heights == pytest.approx([y] * len(heights), abs=1e-6)
    g = plan.grid
    middle = g.to_cell((start[0] + target[0]) / 2, (start[2] + target[2]) / 2)
    assert not g.blocked[middle] and float(g.ground[middle]) == pytest.approx(y)
    assert_no_cliff_between_free_cells(plan, CLIMB)
    assert_walks_on_surfaces(doc, scene_triangles(glb), 1.75, 0.09 * 1.75, 0.3, LEVEL_CELL)


def test_ramps_and_stairs_are_climbed(tmp_path: Path) -> None:
    """From the floor up the bridge's west ramp onto the deck's first metres (the deck
    over the floor is the floor's level where the floor walk reached it first), and
    up the stairs to their top step."""
    glb = make_levels(tmp_path)
    tris = scene_triangles(glb)
    plan = compile_text(tmp_path, walk_story((1, 0, 6), (8, 2, 6)), LEVEL_CELL)
    doc = plan.document
    assert reached(doc, (8.0, 6.0))
    assert doc.paths[-1].end[1] == pytest.approx(2.0, abs=0.06)    # on the ramp, 2 m up
    assert_no_cliff_between_free_cells(plan, CLIMB)
    assert_walks_on_surfaces(doc, tris, 1.75, 0.09 * 1.75, 0.3, LEVEL_CELL)
    plan = compile_text(tmp_path, walk_story((2, 0, 18), (9.85, 3, 18)), LEVEL_CELL)
    doc = plan.document
    assert reached(doc, (9.85, 18.0))
    assert doc.paths[-1].end[1] == pytest.approx(3.0, abs=1e-6)
    assert_no_cliff_between_free_cells(plan, CLIMB)
    assert_walks_on_surfaces(doc, tris, 1.75, 0.09 * 1.75, 0.3, LEVEL_CELL)


def test_a_deck_edge_is_not_a_way_down(tmp_path: Path) -> None:
    """Walking on the deck, the floor beside it is on another level: the grid keeps
    a one-cell wall between them (the later-reached side), so the path goes down
    a ramp, not off the edge."""
    make_levels(tmp_path)
    plan = compile_text(tmp_path, walk_story((15, 3, 6), (15, 0, 10)), LEVEL_CELL)
    g = plan.grid
    assert_no_cliff_between_free_cells(plan, CLIMB)
    doc = plan.document
    assert reached(doc, (15.0, 10.0))
    xs = [p.end[0] for p in doc.paths]
    assert max(xs) > 20 or min(xs) < 10                 # down one of the ramps
    assert g.blocked[g.to_cell(15.0, 8.05)] or g.blocked[g.to_cell(15.0, 7.95)]


def test_ground_plane_on_the_command_line(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from padlc.cli import cli

    make_open_room(tmp_path)
    story = tmp_path / "s.padl"
    story.write_text(ROOM_STORY, encoding="utf-8")
    out = tmp_path / "s.pcal"
    r = CliRunner().invoke(cli, [str(story), "-o", str(out), "--cell", "0.1",
                                 "--ground-plane", "always", "-q"])
    assert r.exit_code == 0, r.output
    assert "ground_plane: always" in out.read_text(encoding="utf-8")
    r = CliRunner().invoke(cli, ["check", str(story), "--ground-plane", "sometimes"])
    assert r.exit_code == 2 and "'sometimes' is not one of" in r.output
