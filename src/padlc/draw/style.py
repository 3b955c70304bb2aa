"""The drawing style shared by every picture padlc makes (map, preview), and the
scene drawn from above: the grid as an image and the obstacles' footprints with
their names.

Seen from above: x to the right and +z toward the bottom of the picture, as a
camera above the scene looking down (-y) sees a right-handed, Y-up scene; so
``on_left_of(well)`` is on the well's left in every picture.

Names come from the user's story and scene, in any script.  :func:`drawing`
draws with :data:`STYLE`'s font and, for the characters it lacks, installed
fonts that have them (:func:`font_family`; matplotlib falls back glyph by
glyph); a character no installed font has is drawn as the font's empty box,
without matplotlib's "Glyph ... missing from font" warning.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import numpy.typing as npt

from ..arrays import Colours, Mask, Points2
from ..scene.grid import Grid
from ..scene.model import Circle, Rect, Scene

if TYPE_CHECKING:
    from matplotlib.axes import Axes


#: The drawing style, shared with any other picture of a plan.  Read-only: make
#: a variant with ``{**STYLE, "chosen_width": 4.0}`` and pass it as ``style=``.
STYLE: Mapping[str, Any] = MappingProxyType({
    # the grid
    "free": "#f4f1e8",             # free cells
    "obstacle": "#4a4a4a",         # cells blocked by an obstacle
    "off_terrain": "#b8b8b8",      # cells off the terrain (owner == -2)
    "off_terrain_hatch": "////",
    "off_terrain_edge": "#8a8a8a",
    # obstacle footprints
    "outline": "#111111",
    "outline_width": 1.0,
    "name_colour": "#111111",
    "name_size": 7.0,
    "name_box": "#ffffff",
    "name_box_alpha": 0.75,
    # paths
    "subject_colours": ("#1f5fbf", "#c0392b", "#2e8b3a", "#8e44ad", "#d4760a",
                        "#00838f", "#6d4c41", "#c2185b"),
    "candidate_colours": ("#e6a100", "#17a589", "#e7298a", "#7570b3", "#66a61e",
                          "#a6761d", "#1b9e77", "#666666"),
    "candidate_width": 1.0,
    "candidate_alpha": 0.9,
    "candidate_label_size": 7.0,
    "chosen_width": 3.2,
    "chosen_alpha": 0.85,
    "unreached_style": ":",        # from a partial path's end to its goal
    "start_marker": "o",
    "goal_marker": "*",
    "start_size": 7.0,
    "goal_size": 12.0,
    "marker_edge": "#000000",
    "statement_label_size": 7.0,
    # the figure
    "figsize": (10.0, 7.5),
    "dpi": 150,
    "title_size": 11.0,
    "font": "DejaVu Sans",
})

# Drawing order, bottom to top.
Z_GRID, Z_OFF, Z_OUTLINE, Z_CHOSEN, Z_CAND, Z_MARK, Z_TEXT = 0, 1, 2, 3, 4, 5, 6


# Settings that make a picture independent of the user's matplotlibrc and
# byte-for-byte reproducible.
HASHSALT = "padlc"

# matplotlib's warning for a character its fonts lack
_MISSING_GLYPH = r"Glyph \d+ .*missing from (current )?font"
# a font that draws a placeholder for every character: it has no real glyphs
_PLACEHOLDER_FONTS = ("Last Resort",)


def subject_colour(k: int, style: Mapping[str, Any] = STYLE) -> str:
    """The colour of the ``k``-th subject (0-based, in story order)."""
    colours = style["subject_colours"]
    return str(colours[k % len(colours)])


def candidate_colour(index: int, style: Mapping[str, Any] = STYLE) -> str:
    """The colour of candidate number ``index`` (1-based)."""
    colours = style["candidate_colours"]
    return str(colours[(index - 1) % len(colours)])


# ---------------------------------------------------------------------------
# fonts

@functools.cache
def _charset(path: str) -> frozenset[int]:
    """The characters (code points) the font file at ``path`` has glyphs for."""
    from matplotlib import font_manager
    try:
        return frozenset(font_manager.get_font(path).get_charmap())
    except (OSError, RuntimeError, ValueError):      # an unreadable font file: no glyphs
        return frozenset()


@functools.cache
def _installed() -> tuple[tuple[str, str], ...]:
    """(family name, file) of each installed font family, by name; its regular face."""
    from matplotlib import font_manager
    entries = sorted(font_manager.fontManager.ttflist,
                     key=lambda e: (e.name, e.weight != 400, e.style != "normal", e.fname))
    out: dict[str, str] = {}
    for e in entries:
        if not e.name.startswith(_PLACEHOLDER_FONTS):
            out.setdefault(e.name, e.fname)
    return tuple(out.items())


def font_family(texts: Iterable[str], style: Mapping[str, Any] = STYLE) -> list[str]:
    """The font families to draw ``texts`` in: ``style["font"]``, then for the
    characters it lacks, installed fonts that have them (each the one that has
    most of those left, ties by name); just ``[style["font"]]`` when it has them
    all, which keeps such pictures byte-identical."""
    from matplotlib import font_manager
    primary = str(style["font"])
    chars = {ord(c) for t in texts for c in t if c.isprintable() and not c.isspace()}
    missing = chars - _charset(font_manager.findfont(font_manager.FontProperties(
        family=primary)))
    families = [primary]
    while missing:
        best, most = None, 0
        for name, path in _installed():             # by name: the first wins a tie
            n = len(missing & _charset(path))
            if n > most and name not in families:
                best, most = (name, path), n
        if best is None:
            break                                   # no installed font has the rest
        families.append(best[0])
        missing -= _charset(best[1])
    return families


@contextmanager
def drawing(texts: Iterable[str], style: Mapping[str, Any] = STYLE,
            rc: Mapping[str, Any] | None = None) -> Iterator[None]:
    """Draw inside matplotlib's default style with ``rc`` settings and the font
    family for ``texts`` (:func:`font_family`), with matplotlib's missing-glyph
    warnings silenced: nothing global is touched."""
    import matplotlib
    import matplotlib.style

    settings = {**(rc or {}), "font.family": font_family(texts, style)}
    with matplotlib.style.context("default"), matplotlib.rc_context(cast(Any, settings)), \
            warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=_MISSING_GLYPH, category=UserWarning)
        yield


# ---------------------------------------------------------------------------
# the scene

def grid_extent(grid: Grid) -> tuple[float, float, float, float]:
    """(x_min, x_max, z_min, z_max) of the grid, in world units."""
    h, w = grid.shape
    return (grid.x0, grid.x0 + w * grid.cell, grid.z0, grid.z0 + h * grid.cell)


def _rgb(colour: str) -> Colours:
    from matplotlib.colors import to_rgb
    return np.array(to_rgb(colour), np.float64)


def grid_image(grid: Grid, style: Mapping[str, Any] = STYLE) -> Colours:
    """``(H, W, 3) float64`` RGB image of the grid, row 0 (lowest z) first."""
    img = np.empty(grid.shape + (3,), np.float64)
    img[...] = _rgb(style["free"])
    img[grid.blocked] = _rgb(style["obstacle"])
    img[grid.owner == -2] = _rgb(style["off_terrain"])
    return img


def _mask_path(mask: Mask, grid: Grid) -> Any:
    """A matplotlib Path outlining the True cells of ``mask`` (world units)."""
    import shapely
    from matplotlib.path import Path as MplPath

    boxes = []
    cell = grid.cell
    for r in np.nonzero(mask.any(axis=1))[0]:
        row = np.concatenate(([False], mask[r], [False])).astype(np.int8)
        edges = np.diff(row)
        for c0, c1 in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0], strict=True):
            boxes.append(shapely.box(grid.x0 + c0 * cell, grid.z0 + r * cell,
                                     grid.x0 + c1 * cell, grid.z0 + (r + 1) * cell))
    merged = shapely.union_all(boxes)
    polys = getattr(merged, "geoms", [merged])
    verts: list[Points2] = []
    codes: list[npt.NDArray[np.uint8]] = []       # matplotlib Path codes
    for poly in polys:
        poly = shapely.geometry.polygon.orient(poly, 1.0)   # holes wind the other way
        for ring in (poly.exterior, *poly.interiors):
            xy = np.asarray(ring.coords, np.float64)
            code = np.full(len(xy), MplPath.LINETO, np.uint8)
            code[0], code[-1] = MplPath.MOVETO, MplPath.CLOSEPOLY
            verts.append(xy)
            codes.append(code)
    return MplPath(np.concatenate(verts), np.concatenate(codes))


def draw_scene(ax: Axes, grid: Grid, scene: Scene, style: Mapping[str, Any] = STYLE) -> None:
    """Draw the grid (as an image) and the obstacles' footprints with their names on
    ``ax``, seen from above (x to the right, +z toward the bottom); set world
    limits, equal aspect and the axis labels."""
    from matplotlib.patches import Circle as CirclePatch
    from matplotlib.patches import PathPatch, Polygon

    extent = grid_extent(grid)
    ax.imshow(grid_image(grid, style), origin="lower", extent=extent,
              interpolation="none", zorder=Z_GRID)
    off = grid.owner == -2
    if off.any():
        ax.add_patch(PathPatch(_mask_path(off, grid), facecolor="none",
                               edgecolor=style["off_terrain_edge"], linewidth=0.5,
                               hatch=style["off_terrain_hatch"], zorder=Z_OFF))
    for o in scene.objects:
        if o.kind != "obstacle":
            continue
        fp = o.footprint
        rotation = 0.0
        if isinstance(fp, Rect):
            corners = fp.corners()
            patch: Any = Polygon(corners, closed=True)
            size = corners.max(axis=0) - corners.min(axis=0)
            if size[1] > 2 * size[0]:                   # a tall thin wall: name along it
                rotation = 90.0
        elif isinstance(fp, Circle):
            patch = CirclePatch(fp.center, fp.radius)
        else:  # pragma: no cover - Footprint is Rect | Circle
            continue
        patch.set(fill=False, edgecolor=style["outline"], linewidth=style["outline_width"],
                  zorder=Z_OUTLINE)
        ax.add_patch(patch)
        ax.text(fp.center[0], fp.center[1], o.name, ha="center", va="center",
                rotation=rotation, rotation_mode="anchor", fontsize=style["name_size"], color=style["name_colour"], zorder=Z_TEXT,
                clip_on=True,
                bbox={"boxstyle": "round,pad=0.15", "facecolor": style["name_box"],
                      "edgecolor": "none", "alpha": style["name_box_alpha"]})
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[3], extent[2])               # seen from above: +z down the picture
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (scene units)")
    ax.set_ylabel("z (scene units)")
