"""The grid scene (Algorithm 1, padlc.scene.grid) and the resolver (padlc.plan.resolve)."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import shapely
import trimesh
from scipy import ndimage

from padlc.config import Config, PlanConfig
from padlc.errors import Diagnostic, PadlcError, PlanError
from padlc.model import Distance, Relation
from padlc.padl.story import Absolute, RelativeTo
from padlc.plan.resolve import Resolved, Resolver
from padlc.scene.grid import Grid, build_grid
from padlc.scene.load import load_scene
from padlc.scene.model import Circle, Rect, Scene, SceneObject, axes_from_yaw
from padlc.source import Source

SOURCE = Source("story.padl", "walk, alice, 0-10, (0, 0, 0).\n")
SPAN = SOURCE.span(1, 20, 1, 29)
MIN_POSE = 6.0          # the paper's MIN pose for the default human
HEIGHT = 30.0


# helpers -------------------------------------------------------------------------------

def _cfg(cell: float = 1.0, **plan: float) -> Config:
    return Config(plan=replace(PlanConfig(), cell=cell, **plan))


def _obstacle(name: str, fp: Rect | Circle, yaw: float = 0.0) -> SceneObject:
    front, left = axes_from_yaw(yaw)
    return SceneObject(name, "obstacle", fp, 0.0, 10.0, front, left, f"test {name}")


def _terrain(name: str, mesh: trimesh.Trimesh) -> SceneObject:
    v = np.asarray(mesh.vertices)
    xz = v[:, [0, 2]]
    lo, hi = xz.min(axis=0), xz.max(axis=0)
    fp = Rect((float(lo[0] + hi[0]) / 2, float(lo[1] + hi[1]) / 2),
              (float(hi[0] - lo[0]) / 2, float(hi[1] - lo[1]) / 2), 0.0)
    front, left = axes_from_yaw(0.0)
    return SceneObject(name, "terrain", fp, float(v[:, 1].min()), float(v[:, 1].max()),
                       front, left, f"test {name}",
                       np.asarray(mesh.triangles, dtype=np.float64).copy())


def _slab(x0: float, z0: float, x1: float, z1: float, top: float) -> trimesh.Trimesh:
    m = trimesh.creation.box(extents=[x1 - x0, 1.0, z1 - z0])
    m.apply_translation([(x0 + x1) / 2, top - 0.5, (z0 + z1) / 2])
    return m


def _cell_boxes(g: Grid) -> tuple[np.ndarray, np.ndarray]:
    """World x and z ranges of every cell: ``(W, 2)``, ``(H, 2)``."""
    h, w = g.shape
    xs = g.x0 + np.arange(w)[:, None] * g.cell + np.array([0.0, g.cell])
    zs = g.z0 + np.arange(h)[:, None] * g.cell + np.array([0.0, g.cell])
    return xs, zs


# circles -------------------------------------------------------------------------------

@pytest.mark.parametrize("center, radius, cell", [
    ((3.3, 4.7), 2.6, 0.5),
    ((-7.2, 1.1), 5.05, 1.0),
    ((0.0, 0.0), 0.9, 1.0),          # smaller than the cells around it: blocks nothing
    ((12.25, -3.5), 3.0, 0.25),
])
def test_circle_blocks_cells_with_all_corners_inside(center: tuple[float, float],
                                                     radius: float, cell: float) -> None:
    scene = Scene("s", (_obstacle("c", Circle(center, radius)),))
    g = build_grid(scene, _cfg(cell, margin=4.0))
    xs, zs = _cell_boxes(g)
    expected = np.zeros(g.shape, bool)
    for r in range(g.shape[0]):
        for c in range(g.shape[1]):
            expected[r, c] = all((x - center[0]) ** 2 + (z - center[1]) ** 2 <= radius ** 2
                                 for x in xs[c] for z in zs[r])
    np.testing.assert_array_equal(g.blocked, expected)
    np.testing.assert_array_equal(g.owner, np.where(expected, 0, -1))
    if radius < cell:
        assert not g.blocked.any()


def test_circle_through_cell_corners() -> None:
    """Corners exactly on the circle count as inside."""
    scene = Scene("s", (_obstacle("c", Circle((10.0, 10.0), math.sqrt(2))),))
    g = build_grid(scene, _cfg(1.0, margin=3.0))
    rows, cols = np.nonzero(g.blocked)
    cells = sorted(zip(rows.tolist(), cols.tolist(), strict=True))
    assert len(cells) == 4
    centres = sorted(g.to_world(r, c) for r, c in cells)
    assert centres == [(9.5, 9.5), (9.5, 10.5), (10.5, 9.5), (10.5, 10.5)]


# rectangles ----------------------------------------------------------------------------

def _overlap_mask(g: Grid, fp: Rect) -> np.ndarray:
    """Brute force: cells whose interior overlaps the (axis-aligned) rectangle."""
    c = fp.corners()
    rx0, rx1, rz0, rz1 = c[:, 0].min(), c[:, 0].max(), c[:, 1].min(), c[:, 1].max()
    xs, zs = _cell_boxes(g)
    out = np.zeros(g.shape, bool)
    for r in range(g.shape[0]):
        for col in range(g.shape[1]):
            ox = min(xs[col, 1], rx1) - max(xs[col, 0], rx0)
            oz = min(zs[r, 1], rz1) - max(zs[r, 0], rz0)
            out[r, col] = ox > 1e-9 and oz > 1e-9
    return out


@pytest.mark.parametrize("center, half, yaw_deg, cell", [
    ((3.3, 4.7), (2.6, 1.2), 0, 0.5),
    ((3.3, 4.7), (2.6, 1.2), 90, 0.5),
    ((-1.4, 7.9), (0.3, 4.1), 180, 1.0),
    ((-1.4, 7.9), (0.3, 4.1), -90, 1.0),
    ((0.1, 0.1), (0.05, 0.05), 0, 1.0),    # inside one cell: blocks that cell
])
def test_axis_aligned_rect_blocks_overlapped_cells(center: tuple[float, float],
                                                   half: tuple[float, float], yaw_deg: float,
                                                   cell: float) -> None:
    yaw = math.radians(yaw_deg)
    fp = Rect(center, half, yaw)
    g = build_grid(Scene("s", (_obstacle("r", fp, yaw),)), _cfg(cell, margin=3.0))
    expected = _overlap_mask(g, fp)
    assert expected.any()
    np.testing.assert_array_equal(g.blocked, expected)


@pytest.mark.parametrize("yaw_deg, span_x, span_z", [(0, 4, 6), (90, 6, 4), (180, 4, 6),
                                                     (270, 6, 4)])
def test_rect_on_cell_boundaries_blocks_no_extra_row(yaw_deg: float, span_x: int,
                                                     span_z: int) -> None:
    yaw = math.radians(yaw_deg)
    fp = Rect((5.0, 5.0), (2.0, 3.0), yaw)      # x 3..7, z 2..8 at yaw 0
    g = build_grid(Scene("s", (_obstacle("r", fp, yaw),)), _cfg(1.0, margin=3.0))
    rows, cols = np.nonzero(g.blocked)
    assert len(rows) == span_x * span_z
    assert cols.max() - cols.min() + 1 == span_x
    assert rows.max() - rows.min() + 1 == span_z
    x_lo, z_lo = g.to_world(rows.min(), cols.min())
    assert (x_lo, z_lo) == (5.0 - span_x / 2 + 0.5, 5.0 - span_z / 2 + 0.5)


def test_rect_from_toml_yaw_90_on_boundaries(tmp_path: Path) -> None:
    """The same through the loader: a box turned by 90 degrees in a TOML scene."""
    path = tmp_path / "s.toml"
    path.write_text('[[object]]\nname = "shed"\nsize = [4, 3, 6]\nposition = [5, 0, 5]\n'
                    'yaw = 90\n', encoding="utf-8")
    scene = load_scene(path)
    g = build_grid(scene, _cfg(1.0, margin=3.0))
    rows, cols = np.nonzero(g.blocked)
    # turned: 6 along x (2..8), 4 along z (3..7)
    assert len(rows) == 24
    assert g.to_world(rows.min(), cols.min()) == (2.5, 3.5)
    assert g.to_world(rows.max(), cols.max()) == (7.5, 6.5)


@pytest.mark.parametrize("yaw_deg, cell", [(30, 1.0), (30, 0.5), (-63, 0.7), (45, 1.0)])
def test_rotated_rect(yaw_deg: float, cell: float) -> None:
    yaw = math.radians(yaw_deg)
    fp = Rect((4.2, -3.1), (5.5, 2.25), yaw)
    g = build_grid(Scene("s", (_obstacle("r", fp, yaw),)), _cfg(cell, margin=3.0))
    poly = shapely.Polygon(fp.corners())
    xs, zs = _cell_boxes(g)
    blocked_seen = 0
    for r in range(g.shape[0]):
        for c in range(g.shape[1]):
            box = shapely.box(xs[c, 0], zs[r, 0], xs[c, 1], zs[r, 1])
            area = poly.intersection(box).area
            centre = shapely.Point(*g.to_world(r, c))
            if g.blocked[r, c]:
                blocked_seen += 1
                assert area > 0, f"cell {(r, c)} is blocked but does not overlap"
            if poly.contains(centre):
                assert g.blocked[r, c], f"cell {(r, c)} has its centre inside but is free"
            if area > 1e-9 * cell * cell:
                assert g.blocked[r, c], f"cell {(r, c)} overlaps by {area} but is free"
    # the blocked area covers the rectangle and not much more than a cell ring around it
    assert blocked_seen * cell * cell >= poly.area
    assert blocked_seen * cell * cell <= shapely.buffer(poly, cell * math.sqrt(2)).area


# terrain -------------------------------------------------------------------------------

def test_terrain_blocks_outside_and_sets_heights() -> None:
    ground = _terrain("ground", _slab(0, 0, 20, 10, top=2.5))
    post = _obstacle("post", Rect((25.0, 15.0), (1.0, 1.0), 0.0))   # off the ground
    rock = _obstacle("rock", Circle((10.0, 5.0), 2.0))
    scene = Scene("s", (ground, post, rock))
    g = build_grid(scene, _cfg(1.0))
    assert (g.x0, g.z0) == (0.0, 0.0)           # no margin around a scene with terrain
    assert g.shape == (16, 26)
    inside = np.zeros(g.shape, bool)
    inside[:10, :20] = True
    # off the terrain: blocked, owner -2 (unless an obstacle claims the cell)
    off = ~inside & (g.owner != 1)
    assert g.blocked[~inside].all()
    assert (g.owner[off] == -2).all()
    assert (g.owner[~inside] != -1).all()
    assert (g.owner[14:16, 24:26] == 1).all()
    # on the terrain: the box top, free except the rock
    np.testing.assert_allclose(g.ground[inside], 2.5)
    rock_cells = g.owner == 2
    assert rock_cells.any()
    assert not (rock_cells & ~inside).any()
    assert not g.blocked[inside & ~rock_cells].any()


def test_higher_terrain_wins() -> None:
    ground = _terrain("ground", _slab(0, 0, 20, 20, top=0.0))
    stage = _terrain("stage", _slab(5, 5, 10, 10, top=1.5))
    g = build_grid(Scene("s", (ground, stage)), _cfg(1.0))
    assert g.ground[7, 7] == pytest.approx(1.5)
    assert g.ground[2, 2] == pytest.approx(0.0)
    assert g.ground[5:10, 5:10] == pytest.approx(np.full((5, 5), 1.5))
    assert not g.blocked.any()


def test_sloped_terrain_heights() -> None:
    def plane(x: float, z: float) -> float:
        return 0.2 * x + 0.5 * z - 1.0
    corners = [(0.0, 0.0), (16.0, 0.0), (16.0, 12.0), (0.0, 12.0)]
    verts = np.array([(x, plane(x, z), z) for x, z in corners])
    quad = trimesh.Trimesh(vertices=verts, faces=[[0, 2, 1], [0, 3, 2]], process=False)
    scene = Scene("s", (_terrain("slope", quad),))
    g = build_grid(scene, _cfg(0.5))
    assert g.shape == (24, 32)
    assert not g.blocked.any()
    for r, c in [(0, 0), (3, 17), (11, 11), (12, 0), (23, 31), (20, 5)]:
        x, z = g.to_world(r, c)
        assert g.ground[r, c] == pytest.approx(plane(x, z), abs=1e-9)
    # linear: constant differences along each axis
    np.testing.assert_allclose(np.diff(g.ground, axis=1), 0.2 * 0.5)
    np.testing.assert_allclose(np.diff(g.ground, axis=0), 0.5 * 0.5)


# clearance -----------------------------------------------------------------------------

@pytest.mark.parametrize("cell", [1.0, 0.5])
def test_clearance_is_edt_times_cell(cell: float) -> None:
    # one blocked cell: a tiny box in the middle of a 5-unit margin
    scene = Scene("s", (_obstacle("dot", Rect((0.5 * cell, 0.5 * cell),
                                               (0.1 * cell, 0.1 * cell), 0.0)),))
    g = build_grid(scene, _cfg(cell, margin=5 * cell))
    h, w = g.shape
    assert (h, w) == (11, 11)
    assert np.argwhere(g.blocked).tolist() == [[5, 5]]
    # independent: nearest of the blocked cell and the outside of the grid
    expected = np.zeros((h, w))
    for r in range(h):
        for c in range(w):
            expected[r, c] = min(math.hypot(r - 5, c - 5), r + 1, c + 1, h - r, w - c) * cell
    np.testing.assert_allclose(g.clearance, expected, rtol=1e-6)
    padded = np.pad(~g.blocked, 1, constant_values=False)
    edt = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]
    np.testing.assert_allclose(g.clearance, edt * cell, rtol=1e-6)
    assert g.clearance.dtype == np.float32
    assert g.clearance[5, 5] == 0.0
    assert g.clearance[0, 5] == pytest.approx(cell)          # border: one cell
    assert g.clearance[5, 4] == pytest.approx(cell)
    assert g.clearance[3, 3] == pytest.approx(2 * math.sqrt(2) * cell)
    # a pose fits when the clearance is at least pose/2 + cell/2
    assert g.fits(cell).sum() == (g.clearance >= cell).sum()
    np.testing.assert_array_equal(g.fits(2 * cell), g.clearance >= 1.5 * cell)


def test_clearance_of_empty_grid_counts_outside_as_blocked() -> None:
    scene = Scene("s", (_terrain("ground", _slab(0, 0, 7, 4, top=0.0)),))
    g = build_grid(scene, _cfg(1.0))
    assert g.shape == (4, 7)
    assert not g.blocked.any()
    np.testing.assert_allclose(g.clearance[0], 1.0)
    np.testing.assert_allclose(g.clearance[:, 0], 1.0)
    np.testing.assert_allclose(g.clearance[1, 1:6], 2.0)


# coordinates ---------------------------------------------------------------------------

def test_cell_world_round_trip() -> None:
    scene = Scene("s", (_obstacle("c", Circle((-13.3, 7.7), 2.0)),))
    g = build_grid(scene, _cfg(0.75, margin=2.0))
    assert g.x0 <= -15.3
    assert g.z0 <= 5.7
    h, w = g.shape
    rows, cols = np.mgrid[0:h, 0:w]
    cells = np.column_stack([rows.ravel(), cols.ravel()])
    for r, c in cells[:: max(len(cells) // 200, 1)]:
        x, z = g.to_world(int(r), int(c))
        assert g.to_cell(x, z) == (r, c)
        # any point inside the cell maps back to it; the cell's low corner too
        assert g.to_cell(x - 0.3 * g.cell, z + 0.49 * g.cell) == (r, c)
        assert g.to_cell(g.x0 + c * g.cell, g.z0 + r * g.cell) == (r, c)
    world = g.cells_to_world(cells)
    assert world.shape == (len(cells), 2)
    assert world.dtype == np.float64
    assert world[0].tolist() == list(g.to_world(0, 0))
    assert world[-1].tolist() == list(g.to_world(h - 1, w - 1))
    assert g.cells_to_world(np.zeros((0, 2), int)).shape == (0, 2)
    assert g.inside(0, 0)
    assert g.inside(h - 1, w - 1)
    assert not g.inside(-1, 0)
    assert not g.inside(h, 0)
    assert not g.inside(0, w)
    assert g.to_cell(g.x0 - 0.01, g.z0) == (0, -1)


def test_grid_is_read_only() -> None:
    g = build_grid(Scene("s", (_obstacle("c", Circle((0.0, 0.0), 2.0)),)), _cfg(1.0))
    for a in (g.blocked, g.owner, g.ground, g.clearance):
        with pytest.raises(ValueError):
            a[0, 0] = 1


def test_extra_points_extend_a_scene_without_terrain() -> None:
    scene = Scene("s", (_obstacle("c", Circle((0.0, 0.0), 2.0)),))
    g = build_grid(scene, _cfg(1.0, margin=1.0), np.array([[40.0, -25.0]]))
    assert g.inside(*g.to_cell(40.0, -25.0))
    assert g.inside(*g.to_cell(0.0, 0.0))
    g = build_grid(Scene("empty", ()), _cfg(1.0, margin=1.0), np.array([[5.0, 5.0]]))
    assert g.inside(*g.to_cell(5.0, 5.0))


# the cell limit ------------------------------------------------------------------------

def test_cell_limit() -> None:
    scene = Scene("big.toml", (_obstacle("a", Circle((0.0, 0.0), 1.0)),
                               _obstacle("b", Circle((100.0, 100.0), 1.0))))
    config = _cfg(1.0, max_cells=1000, margin=0.0)
    with pytest.raises(PlanError) as exc:
        build_grid(scene, config)
    assert isinstance(exc.value, PadlcError)
    d = exc.value.first
    assert d.severity == "error"
    assert d.file == "big.toml"
    assert "1,000" in d.message
    assert "102 x 102" in d.message
    assert d.hint is not None
    assert "cell" in d.hint
    # a larger cell fits
    g = build_grid(scene, replace(config, plan=replace(config.plan, cell=4.0)))
    assert g.shape[0] * g.shape[1] <= 1000


def test_cell_limit_counts_extra_points() -> None:
    scene = Scene("s", (_obstacle("a", Circle((0.0, 0.0), 1.0)),))
    config = _cfg(1.0, max_cells=5000, margin=0.0)
    build_grid(scene, config, np.array([[10.0, 10.0]]))
    with pytest.raises(PlanError):
        build_grid(scene, config, np.array([[1e6, 10.0]]))


def test_cell_limit_with_a_tiny_cell() -> None:
    scene = Scene("s", (_obstacle("a", Circle((0.0, 0.0), 1.0)),
                        _obstacle("b", Circle((100.0, 100.0), 1.0))))
    with pytest.raises(PlanError):
        build_grid(scene, _cfg(1e-310))


# the resolver --------------------------------------------------------------------------

def _rel(relation: Relation, obj: str, distance: Distance | None = None) -> RelativeTo:
    return RelativeTo(relation, obj, distance, SPAN, SPAN)


def _turned_scene(size: float = 200.0) -> tuple[Scene, SceneObject]:
    """A 'shed' turned by yaw 90 (front +X) in the middle of a square of terrain."""
    yaw = math.pi / 2
    shed = _obstacle("shed", Rect((0.0, 0.0), (8.0, 3.0), yaw), yaw)   # 16 wide, 6 deep
    ground = _terrain("ground", _slab(-size / 2, -size / 2, size / 2, size / 2, top=0.0))
    return Scene("s", (ground, shed)), shed


@pytest.fixture(scope="module")
def turned() -> tuple[Scene, SceneObject, Resolver]:
    scene, shed = _turned_scene()
    config = _cfg(1.0)
    return scene, shed, Resolver(build_grid(scene, config), scene, config)


def test_in_front_of_turned_object_is_on_its_plus_x_side(
        turned: tuple[Scene, SceneObject, Resolver]) -> None:
    _, shed, res = turned
    assert shed.front == pytest.approx((1.0, 0.0))
    front = res.resolve(_rel(Relation.IN_FRONT_OF, "shed"), MIN_POSE, HEIGHT)
    assert isinstance(front, Resolved)
    x, y, z = front.point
    # the front face is at x = 3 (half depth); "close" is 0.4 x height = 12 beyond it
    assert x > 3.0
    assert abs(z) <= 1.0
    assert x - 3.0 == pytest.approx(12.0, abs=1.0)
    assert y == 0.0
    assert "front face of 'shed'" in front.note
    behind = res.resolve(_rel(Relation.BEHIND_OF, "shed"), MIN_POSE, HEIGHT)
    assert isinstance(behind, Resolved)
    assert behind.point[0] < -3.0
    assert abs(behind.point[2]) <= 1.0
    assert -3.0 - behind.point[0] == pytest.approx(12.0, abs=1.0)


def test_left_and_right_of_turned_object(turned: tuple[Scene, SceneObject, Resolver]) -> None:
    _, shed, res = turned
    assert shed.left == pytest.approx((0.0, -1.0))        # local +X turned by 90: world -Z
    left = res.resolve(_rel(Relation.ON_LEFT_OF, "shed"), MIN_POSE, HEIGHT)
    right = res.resolve(_rel(Relation.ON_RIGHT_OF, "shed"), MIN_POSE, HEIGHT)
    assert isinstance(left, Resolved)
    assert isinstance(right, Resolved)
    assert left.point[2] < -8.0
    assert abs(left.point[0]) <= 1.0
    assert right.point[2] > 8.0
    assert abs(right.point[0]) <= 1.0


def test_distance_words_order(turned: tuple[Scene, SceneObject, Resolver]) -> None:
    _, shed, res = turned
    gaps = []
    for d in (Distance.VERY_CLOSE, Distance.CLOSE, Distance.FAR, Distance.VERY_FAR):
        r = res.resolve(_rel(Relation.IN_FRONT_OF, "shed", d), MIN_POSE, HEIGHT)
        assert isinstance(r, Resolved), r
        gap = r.point[0] - shed.extent_along(shed.front)       # from the footprint
        gaps.append(gap)
    assert gaps[0] < gaps[1] < gaps[2] < gaps[3]
    # the configured factors times the height, to within a cell
    assert gaps == pytest.approx([0.15 * HEIGHT, 0.4 * HEIGHT, 1.2 * HEIGHT, 2.5 * HEIGHT],
                                 abs=1.0)
    # no word means "close"
    plain = res.resolve(_rel(Relation.IN_FRONT_OF, "shed"), MIN_POSE, HEIGHT)
    close = res.resolve(_rel(Relation.IN_FRONT_OF, "shed", Distance.CLOSE), MIN_POSE, HEIGHT)
    assert isinstance(plain, Resolved)
    assert isinstance(close, Resolved)
    assert plain.cell == close.cell


def test_distance_words_order_without_terrain() -> None:
    yaw = math.pi / 2
    shed = _obstacle("shed", Rect((0.0, 0.0), (8.0, 3.0), yaw), yaw)
    scene = Scene("s", (shed,))
    config = Config()
    res = Resolver(build_grid(scene, config), scene, config)
    xs = []
    for d in (Distance.VERY_CLOSE, Distance.CLOSE, Distance.FAR, Distance.VERY_FAR):
        r = res.resolve(_rel(Relation.IN_FRONT_OF, "shed", d), MIN_POSE, HEIGHT)
        assert isinstance(r, Resolved)
        xs.append(r.point[0])
    assert xs[0] < xs[1] < xs[2] < xs[3]


def test_a_blocked_cell_of_no_object_is_not_inside_none() -> None:
    # the walkable-surface model blocks cells that no one object blocks (no floor with
    # headroom the story's places reach): the error says so, not "inside 'None'"
    scene, _ = _turned_scene()
    config = _cfg(1.0)
    grid = build_grid(scene, config)
    blocked = grid.blocked.copy()
    cell = grid.to_cell(-40.0, -40.0)
    blocked[cell] = True
    clearance = grid.clearance.copy()
    clearance[cell] = 0.0
    assert grid.owner[cell] == -1
    g = Grid(grid.x0, grid.z0, grid.cell, blocked, grid.owner, grid.ground, clearance)
    d = Resolver(g, scene, config).resolve(Absolute((-39.5, 0.0, -39.5), SPAN), MIN_POSE,
                                           HEIGHT)
    assert isinstance(d, Diagnostic) and "None" not in d.message
    assert "on no floor the character can reach from the story's places" in d.message


def test_position_inside_obstacle_is_an_error(
        turned: tuple[Scene, SceneObject, Resolver]) -> None:
    _, _, res = turned
    d = res.resolve(Absolute((0.4, 0.0, 2.2), SPAN), MIN_POSE, HEIGHT)
    assert isinstance(d, Diagnostic)
    assert d.severity == "error"
    assert d.span is SPAN
    assert "inside 'shed'" in d.message
    assert d.hint is not None
    m = re.fullmatch(r"the nearest place where the character fits is "
                     r"\((-?[\d.]+), (-?[\d.]+), (-?[\d.]+)\)", d.hint)
    assert m, d.hint
    x, y, z = (float(v) for v in m.groups())
    g = res.grid
    cell = g.to_cell(x, z)
    assert g.fits(MIN_POSE)[cell]
    assert y == 0.0
    # it is the nearest such cell (brute force over the grid)
    ok = np.argwhere(g.fits(MIN_POSE))
    centres = g.cells_to_world(ok)
    best = np.min(np.hypot(centres[:, 0] - 0.4, centres[:, 1] - 2.2))
    assert math.hypot(x - 0.4, z - 2.2) == pytest.approx(best, abs=0.1)
    # the free place is outside the shed's footprint plus the pose's half size
    assert abs(z) > 8.0 + MIN_POSE / 2 or abs(x) > 3.0 + MIN_POSE / 2


def test_other_resolver_errors(turned: tuple[Scene, SceneObject, Resolver]) -> None:
    _, _, res = turned
    near = res.resolve(Absolute((5.5, 0.0, 0.5), SPAN), MIN_POSE, HEIGHT)
    assert isinstance(near, Diagnostic)
    assert near.severity == "error"
    assert "too close to 'shed'" in near.message
    outside = res.resolve(Absolute((500.0, 0.0, 0.0), SPAN), MIN_POSE, HEIGHT)
    assert isinstance(outside, Diagnostic)
    assert "outside the scene" in outside.message
    unknown = res.resolve(_rel(Relation.IN_FRONT_OF, "barn"), MIN_POSE, HEIGHT)
    assert isinstance(unknown, Diagnostic)
    assert "unknown object 'barn'" in unknown.message
    top = res.resolve(_rel(Relation.ON_TOP_OF, "shed"), MIN_POSE, HEIGHT)
    assert isinstance(top, Diagnostic)
    assert "on top of obstacle 'shed'" in top.message
    ok = res.resolve(Absolute((50.0, 7.0, -20.25), SPAN), MIN_POSE, HEIGHT)
    assert isinstance(ok, Resolved)
    assert ok.point == (50.0, 0.0, -20.25)          # y comes from the ground
    assert ok.cell == res.grid.to_cell(50.0, -20.25)


def test_off_terrain_is_an_error() -> None:
    ground = _terrain("ground", _slab(0, 0, 50, 50, top=0.0))
    far_post = _obstacle("post", Circle((90.0, 90.0), 2.0))
    scene = Scene("s", (ground, far_post))
    config = _cfg(1.0)
    res = Resolver(build_grid(scene, config), scene, config)
    d = res.resolve(Absolute((70.0, 0.0, 70.0), SPAN), MIN_POSE, HEIGHT)
    assert isinstance(d, Diagnostic)
    assert d.severity == "error"
    assert "off the scene's ground" in d.message
    assert d.hint is not None
    assert "nearest place" in d.hint


# the compiled distance transform and the grid cache ---------------------------------------

def test_distance_transform_equals_scipys_bit_for_bit() -> None:
    from scipy.ndimage import distance_transform_edt

    from padlc.scene.distance import distance_to_blocked

    rng = np.random.default_rng(7)
    for _ in range(60):
        h, w = int(rng.integers(3, 60)), int(rng.integers(3, 60))
        free = rng.random((h, w)) > rng.uniform(0.02, 0.6)
        free[0, :] = free[-1, :] = False            # padlc pads with a blocked border
        got = distance_to_blocked(free)
        np.testing.assert_array_equal(got, distance_transform_edt(free))


def test_a_large_grid_is_cached_and_read_back_equal(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Grids of 256x256 cells or more are kept in the cache; a second build reads the
    entry and gives equal arrays; a damaged entry is rebuilt."""
    from padlc.config import DEFAULT
    from padlc.scene.grid import build_grid
    from padlc.scene.model import Rect, Scene, SceneObject

    monkeypatch.setenv("PADLC_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("PADLC_NO_CACHE", raising=False)
    objects = [SceneObject(f"b{i}", "obstacle", Rect((40.0 * i, 30.0), (5.0, 5.0), 0.0), 0.0,
                           10.0, (0.0, 1.0), (1.0, 0.0), "toml") for i in range(8)]
    objects.append(SceneObject("ground", "terrain", Rect((150.0, 150.0), (160.0, 160.0), 0.0),
                               0.0, 0.0, (0.0, 1.0), (1.0, 0.0), "toml"))
    scene = Scene("s.toml", tuple(objects))
    first = build_grid(scene, DEFAULT)
    entries = list((tmp_path / "cache").rglob("*"))
    again = build_grid(scene, DEFAULT)
    for name in ("blocked", "owner", "ground", "clearance"):
        np.testing.assert_array_equal(getattr(first, name), getattr(again, name))
    files = [p for p in entries if p.is_file()]
    assert first.shape[0] >= 256 and first.shape[1] >= 256     # large enough to be kept
    assert files, "a large grid is cached"
    files[0].write_bytes(files[0].read_bytes()[:100])           # damaged: rebuilt
    third = build_grid(scene, DEFAULT)
    np.testing.assert_array_equal(first.clearance, third.clearance)


def test_the_ground_between_cell_centres_is_bilinear_over_free_cells() -> None:
    """A slope rising 0.1 a cell along z: taken cell by cell it read as stairs; between
    cell centres the height is bilinear, so along the slope it rises evenly, equal to
    each cell's own at its centre; a blocked cell's ground (no floor) is left out."""
    rows, cols = 6, 5
    ground = np.repeat(np.arange(rows, dtype=float)[:, None] * 0.1, cols, axis=1)
    blocked = np.zeros((rows, cols), bool)
    blocked[:, 4] = True
    ground[:, 4] = 0.0
    g = Grid(0.0, 0.0, 1.0, blocked, np.full((rows, cols), -1, np.int32), ground,
             np.ones((rows, cols), np.float32))
    zs = np.linspace(0.5, 5.5, 51)
    ys = np.array([g.ground_at(2.5, z) for z in zs])
    assert np.allclose(ys, (zs - 0.5) * 0.1, atol=1e-12)          # even, no steps
    for r in range(rows):
        assert g.ground_at(1.5, r + 0.5) == pytest.approx(0.1 * r)  # a centre: its own
    # beside the blocked column, only the free cells count: not pulled to 0
    assert g.ground_at(3.9, 2.5) == pytest.approx(0.2)
    assert g.ground_at(-1.0, 2.5) == 0.0                            # outside the grid
