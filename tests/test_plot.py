"""The plan map (--plot): formats, determinism, one statement, the scene drawing."""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from padlc.draw.map import plot_plan, subject_colours
from padlc.draw.style import STYLE, draw_scene, grid_extent
from padlc.padl import read_story
from padlc.plan import Plan, plan_story
from padlc.scene.grid import build_grid
from padlc.scene.model import Circle, Rect, Scene, SceneObject

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "village.padl"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def plan() -> Plan:
    return plan_story(read_story(EXAMPLE))


@pytest.fixture(scope="module")
def drawn(plan: Plan, tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """The whole plan drawn twice in each format."""
    out: dict[str, bytes] = {}
    folder = tmp_path_factory.mktemp("plot")
    for run in (1, 2):
        for suffix in (".png", ".svg"):
            path = folder / f"map{run}{suffix}"
            plot_plan(plan, path)
            out[f"{suffix}{run}"] = path.read_bytes()
    leftovers = [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]
    assert leftovers == []
    return out


def test_png(drawn: dict[str, bytes]) -> None:
    data = drawn[".png1"]
    assert data.startswith(PNG_SIGNATURE)
    assert 20_000 < len(data) < 2_000_000
    # the IHDR chunk: width and height in pixels, about 150 dpi on a 10 x 7.5 in figure
    width = int.from_bytes(data[16:20], "big")
    height = int.from_bytes(data[20:24], "big")
    assert 800 < width < 2500
    assert 600 < height < 2000


def test_svg_is_xml(drawn: dict[str, bytes]) -> None:
    root = ET.fromstring(drawn[".svg1"])
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    text = drawn[".svg1"].decode("utf-8")
    assert "<dc:date>" not in text                       # no date: reproducible


def test_deterministic(drawn: dict[str, bytes]) -> None:
    assert drawn[".png1"] == drawn[".png2"]
    assert drawn[".svg1"] == drawn[".svg2"]


@pytest.mark.parametrize("name", ["map.pdf", "map.jpg", "map", "map.png.txt"])
def test_bad_suffix(plan: Plan, tmp_path: Path, name: str) -> None:
    with pytest.raises(ValueError, match=r"\.png or \.svg"):
        plot_plan(plan, tmp_path / name)
    assert list(tmp_path.iterdir()) == []


def test_suffix_case_insensitive(plan: Plan, tmp_path: Path) -> None:
    path = tmp_path / "MAP.SVG"
    plot_plan(plan, path, statement=1)
    ET.fromstring(path.read_bytes())


def test_one_statement(plan: Plan, tmp_path: Path, drawn: dict[str, bytes]) -> None:
    indices = sorted({sp.action.index for sp in plan.statements if sp.candidates})
    assert indices
    first = indices[0]
    path = tmp_path / "one.png"
    plot_plan(plan, path, statement=first)
    data = path.read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    assert data != drawn[".png1"]
    # the title names the statement; the SVG keeps text as glyph paths, so
    # compare the two SVGs instead: one statement draws fewer lines.
    svg = tmp_path / "one.svg"
    plot_plan(plan, svg, statement=first)
    one, everything = svg.read_bytes(), drawn[".svg1"]
    assert one.count(b"<path") < everything.count(b"<path")


def test_unknown_statement(plan: Plan, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no statement 999"):
        plot_plan(plan, tmp_path / "x.png", statement=999)
    assert list(tmp_path.iterdir()) == []


def test_subject_colours_stable(plan: Plan) -> None:
    colours = subject_colours(plan)
    names = [s.name for s in plan.document.subjects]
    assert list(colours) == names
    assert [colours[n] for n in names] == list(STYLE["subject_colours"][:len(names)])


def test_draw_scene_off_terrain() -> None:
    """Off-terrain cells are drawn grey and hatched; footprints outlined and named."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import PathPatch

    ground = np.array([[[0.0, 0.0, 0.0], [60.0, 0.0, 0.0], [0.0, 0.0, 60.0]]])
    scene = Scene("test", (
        SceneObject("ground", "terrain", Rect((30.0, 30.0), (30.0, 30.0), 0.0), -1.0, 0.0,
                    (0.0, 1.0), (1.0, 0.0), "test", triangles=ground),
        SceneObject("box", "obstacle", Rect((12.0, 12.0), (4.0, 3.0), 0.5), 0.0, 5.0,
                    (0.0, 1.0), (1.0, 0.0), "test"),
        SceneObject("post", "obstacle", Circle((25.0, 8.0), 3.0), 0.0, 5.0,
                    (0.0, 1.0), (1.0, 0.0), "test"),
    ))
    grid = build_grid(scene)
    assert (grid.owner == -2).any()
    fig = Figure(figsize=(4, 4), dpi=50)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    draw_scene(ax, grid, scene)
    hatched = [p for p in ax.patches if isinstance(p, PathPatch) and p.get_hatch()]
    assert len(hatched) == 1
    assert sorted(t.get_text() for t in ax.texts) == ["box", "post"]
    assert ax.get_xlim() == (grid.x0, grid.x0 + grid.shape[1] * grid.cell)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    assert buf.getvalue().startswith(PNG_SIGNATURE)


def test_the_map_is_the_scene_seen_from_above() -> None:
    """x to the right, +z toward the bottom of the picture (a camera above the
    scene, looking down -y): an obstacle at (+x, +z) is in the lower right."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import to_rgb
    from matplotlib.figure import Figure

    scene = Scene("test", (SceneObject("box", "obstacle", Rect((30.0, 30.0), (15.0, 15.0), 0.0),
                                       0.0, 5.0, (0.0, 1.0), (1.0, 0.0), "test"),))
    grid = build_grid(scene, extra_points=np.array([[-60.0, -60.0], [60.0, 60.0]]))
    x0, x1, z0, z1 = grid_extent(grid)
    assert (x0 + x1, z0 + z1) == (0.0, 0.0)         # the picture's centre is the origin
    fig = Figure(figsize=(4, 4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    draw_scene(ax, grid, scene)
    ax.set_axis_off()
    assert ax.yaxis_inverted()
    assert not ax.xaxis_inverted()
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(np.float64)   # type: ignore[attr-defined]
    dark = np.abs(img - np.array(to_rgb(STYLE["obstacle"])) * 255).max(axis=-1) < 10
    rows, cols = np.nonzero(dark)
    assert rows.size > 100
    h, w = dark.shape
    assert rows.min() > h / 2, (rows.min(), cols.min(), h, w)
    assert cols.min() > w / 2, (rows.min(), cols.min(), h, w)


def test_font_family_falls_back_to_a_font_that_has_the_glyphs() -> None:
    from padlc.draw.style import _charset, _installed, font_family

    assert font_family(["houseA", "alice: chosen path"]) == [STYLE["font"]]
    rare = "\u1d81"                 # not in DejaVu Sans, in STIX (shipped with matplotlib)
    families = font_family(["well" + rare])
    assert families[0] == STYLE["font"]
    assert len(families) == 2
    assert ord(rare) in _charset(dict(_installed())[families[1]])
    # CJK: a font that has the glyphs if one is installed, else nothing more
    cjk = font_family(["房子A", "小明"])
    assert cjk[0] == STYLE["font"]
    for name in cjk[1:]:
        assert {ord(c) for c in "房子小明"} & _charset(dict(_installed())[name])


def test_cjk_names_draw_without_glyph_warnings(tmp_path: Path) -> None:
    """The golden unicode story (a character 小明, an object 房子A): with or
    without a CJK font installed, drawing its map warns nothing (pytest turns
    warnings into errors)."""
    cjk = plan_story(read_story(ROOT / "tests" / "golden" / "unicode.padl"))
    for suffix in (".png", ".svg"):
        plot_plan(cjk, tmp_path / f"map{suffix}")
        assert (tmp_path / f"map{suffix}").stat().st_size > 1000
