"""A map of a plan, like the paper's Figure 4: the grid, the obstacles, the paths.

``plot_plan(plan, "map.png")`` draws the grid scene (free cells light, obstacle
cells dark, off-terrain cells grey and hatched), the obstacles' footprints with
their names, every statement's numbered candidate paths (thin, one colour per
candidate number) and its chosen path (thick, in its subject's colour), with a
circle at each start and a star at each goal.  ``statement=N`` draws only the
PADL statement N (``StatementPlan.action.index``).

World axes: x to the right, z up, equal aspect, in scene units.

The drawing style lives in :data:`STYLE` and :func:`draw_scene` draws the grid
and footprints on any matplotlib axes, so that other pictures (a preview) can
look the same.  Nothing global is touched: figures are
:class:`matplotlib.figure.Figure` objects rendered by the Agg (PNG) or SVG
canvas, inside an ``rc_context``.  The same plan gives byte-identical files.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from ..fileio import write_bytes
from ..scene.model import Circle, Rect, Scene
from .grid import Grid

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from .planner import Plan, StatementPlan
    from .select import Candidate

#: Output formats, by file suffix (lower case).
FORMATS: Mapping[str, str] = MappingProxyType({".png": "png", ".svg": "svg"})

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
_Z_GRID, _Z_OFF, _Z_OUTLINE, _Z_CHOSEN, _Z_CAND, _Z_MARK, _Z_TEXT = 0, 1, 2, 3, 4, 5, 6

# Where along a candidate (fraction of its length) its number goes: near the
# middle, a little apart for each number so that identical candidates show
# all their numbers.
_LABEL_AT = (0.5, 0.38, 0.62, 0.26, 0.74, 0.44, 0.56, 0.32, 0.68)

# Settings that make a picture independent of the user's matplotlibrc and
# byte-for-byte reproducible.
_HASHSALT = "padlc"


def subject_colour(k: int, style: Mapping[str, Any] = STYLE) -> str:
    """The colour of the ``k``-th subject (0-based, in story order)."""
    colours = style["subject_colours"]
    return str(colours[k % len(colours)])


def candidate_colour(index: int, style: Mapping[str, Any] = STYLE) -> str:
    """The colour of candidate number ``index`` (1-based)."""
    colours = style["candidate_colours"]
    return str(colours[(index - 1) % len(colours)])


def subject_colours(plan: Plan, style: Mapping[str, Any] = STYLE) -> dict[str, str]:
    """Subject name -> colour, a stable palette by subject order (the PCAL ids)."""
    names = [s.name for s in plan.document.subjects]
    for sp in plan.statements:                      # a subject the document lacks
        if sp.subject not in names:
            names.append(sp.subject)
    return {n: subject_colour(k, style) for k, n in enumerate(names)}


# ---------------------------------------------------------------------------
# the scene

def grid_extent(grid: Grid) -> tuple[float, float, float, float]:
    """(x_min, x_max, z_min, z_max) of the grid, in world units."""
    h, w = grid.shape
    return (grid.x0, grid.x0 + w * grid.cell, grid.z0, grid.z0 + h * grid.cell)


def _rgb(colour: str) -> np.ndarray:
    from matplotlib.colors import to_rgb
    return np.array(to_rgb(colour), np.float64)


def grid_image(grid: Grid, style: Mapping[str, Any] = STYLE) -> np.ndarray:
    """``(H, W, 3) float64`` RGB image of the grid, row 0 (lowest z) first."""
    img = np.empty(grid.shape + (3,), np.float64)
    img[...] = _rgb(style["free"])
    img[grid.blocked] = _rgb(style["obstacle"])
    img[grid.owner == -2] = _rgb(style["off_terrain"])
    return img


def _mask_path(mask: np.ndarray, grid: Grid) -> Any:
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
    verts: list[np.ndarray] = []
    codes: list[np.ndarray] = []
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
    ``ax``; set world limits, equal aspect and the axis labels."""
    from matplotlib.patches import Circle as CirclePatch
    from matplotlib.patches import PathPatch, Polygon

    extent = grid_extent(grid)
    ax.imshow(grid_image(grid, style), origin="lower", extent=extent,
              interpolation="none", zorder=_Z_GRID)
    off = grid.owner == -2
    if off.any():
        ax.add_patch(PathPatch(_mask_path(off, grid), facecolor="none",
                               edgecolor=style["off_terrain_edge"], linewidth=0.5,
                               hatch=style["off_terrain_hatch"], zorder=_Z_OFF))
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
                  zorder=_Z_OUTLINE)
        ax.add_patch(patch)
        ax.text(fp.center[0], fp.center[1], o.name, ha="center", va="center",
                rotation=rotation, rotation_mode="anchor", fontsize=style["name_size"], color=style["name_colour"], zorder=_Z_TEXT,
                clip_on=True,
                bbox={"boxstyle": "round,pad=0.15", "facecolor": style["name_box"],
                      "edgecolor": "none", "alpha": style["name_box_alpha"]})
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (scene units)")
    ax.set_ylabel("z (scene units)")


# ---------------------------------------------------------------------------
# the paths

def _point_along(poly: np.ndarray, frac: float) -> tuple[float, float]:
    """The point at ``frac`` of the polyline's arc length."""
    if len(poly) == 1:
        return (float(poly[0, 0]), float(poly[0, 1]))
    seg = np.hypot(*np.diff(poly, axis=0).T)
    total = float(seg.sum())
    if total == 0.0:
        return (float(poly[0, 0]), float(poly[0, 1]))
    cum = np.concatenate(([0.0], np.cumsum(seg)))
    s = frac * total
    k = max(min(int(np.searchsorted(cum, s, side="right")) - 1, len(seg) - 1), 0)
    t = (s - cum[k]) / seg[k] if seg[k] > 0 else 0.0
    p = poly[k] + t * (poly[k + 1] - poly[k])
    return (float(p[0]), float(p[1]))


def _draw_candidate(ax: Axes, c: Candidate, style: Mapping[str, Any]) -> None:
    colour = candidate_colour(c.index, style)
    poly = np.asarray(c.polyline, np.float64)
    ax.plot(poly[:, 0], poly[:, 1], color=colour, linewidth=style["candidate_width"],
            alpha=style["candidate_alpha"], solid_capstyle="round", zorder=_Z_CAND)
    x, z = _point_along(poly, _LABEL_AT[(c.index - 1) % len(_LABEL_AT)])
    ax.text(x, z, str(c.index), ha="center", va="center", color=colour,
            fontsize=style["candidate_label_size"], fontweight="bold", zorder=_Z_TEXT,
            clip_on=True,
            bbox={"boxstyle": "circle,pad=0.15", "facecolor": "white", "edgecolor": colour,
                  "linewidth": 0.6, "alpha": 0.85})


def _draw_statement(ax: Axes, sp: StatementPlan, grid: Grid, colour: str,
                    style: Mapping[str, Any]) -> None:
    poly = np.asarray(sp.polyline, np.float64)
    if sp.chosen is not None and len(poly) > 1:
        ax.plot(poly[:, 0], poly[:, 1], color=colour, linewidth=style["chosen_width"],
                alpha=style["chosen_alpha"], solid_capstyle="round",
                solid_joinstyle="round", zorder=_Z_CHOSEN)
    for c in sp.candidates:
        _draw_candidate(ax, c, style)
    sx, sz = grid.to_world(*sp.start)
    ax.plot([sx], [sz], linestyle="none", marker=style["start_marker"],
            markersize=style["start_size"], markerfacecolor=colour,
            markeredgecolor=style["marker_edge"], markeredgewidth=0.7, zorder=_Z_MARK)
    if sp.goal is not None:
        gx, gz = grid.to_world(*sp.goal)
        ex, ez = float(poly[-1, 0]), float(poly[-1, 1])
        if math.hypot(gx - ex, gz - ez) > 1e-9:         # a partial path: show the gap
            ax.plot([ex, gx], [ez, gz], color=colour, linewidth=1.0,
                    linestyle=style["unreached_style"], zorder=_Z_CHOSEN)
        ax.plot([gx], [gz], linestyle="none", marker=style["goal_marker"],
                markersize=style["goal_size"], markerfacecolor=colour,
                markeredgecolor=style["marker_edge"], markeredgewidth=0.7, zorder=_Z_MARK)


def _tag_starts(ax: Axes, shown: Sequence[StatementPlan], grid: Grid,
                colours: Mapping[str, str], style: Mapping[str, Any]) -> None:
    """Label each start with its statements' numbers ("#3,4" where two statements
    of one subject start at the same place, as a wave then a walk from ``here``)."""
    tags: dict[tuple[str, tuple[int, int]], list[int]] = {}
    for sp in shown:
        idx = tags.setdefault((sp.subject, sp.start), [])
        if sp.action.index not in idx:
            idx.append(sp.action.index)
    for (subject, start), idx in tags.items():
        ax.annotate("#" + ",".join(str(i) for i in idx), grid.to_world(*start), xytext=(5, 5),
                    textcoords="offset points", color=colours[subject],
                    fontsize=style["statement_label_size"], fontweight="bold",
                    zorder=_Z_TEXT, annotation_clip=True)


def _legend(ax: Axes, plan: Plan, shown: Sequence[StatementPlan], colours: Mapping[str, str],
            style: Mapping[str, Any]) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[Any] = []
    subjects = [n for n in colours if any(sp.subject == n for sp in shown)]
    for n in subjects:
        handles.append(Line2D([], [], color=colours[n], linewidth=style["chosen_width"],
                              label=f"{n}: chosen path"))
    numbers = sorted({c.index for sp in shown for c in sp.candidates})
    for i in numbers:
        handles.append(Line2D([], [], color=candidate_colour(i, style),
                              linewidth=style["candidate_width"] * 1.5,
                              label=f"candidate {i}"))
    handles.append(Line2D([], [], linestyle="none", marker=style["start_marker"],
                          markersize=style["start_size"], markerfacecolor="white",
                          markeredgecolor=style["marker_edge"], label="start"))
    if any(sp.goal is not None for sp in shown):
        handles.append(Line2D([], [], linestyle="none", marker=style["goal_marker"],
                              markersize=style["goal_size"], markerfacecolor="white",
                              markeredgecolor=style["marker_edge"], label="goal"))
    handles.append(Patch(facecolor=style["free"], edgecolor="#999999", label="free cell"))
    handles.append(Patch(facecolor=style["obstacle"], edgecolor=style["outline"],
                         label="obstacle cell"))
    if (plan.grid.owner == -2).any():
        handles.append(Patch(facecolor=style["off_terrain"], edgecolor=style["off_terrain_edge"],
                             hatch=style["off_terrain_hatch"], label="off the terrain"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0),
              borderaxespad=0.0, fontsize=8, frameon=True)


def _title(plan: Plan, shown: Sequence[StatementPlan], statement: int | None) -> str:
    name = Path(plan.story.source.name).name or plan.story.source.name
    if statement is None:
        return f"{name}: planned paths"
    a = shown[0].action
    who = ", ".join(dict.fromkeys(sp.subject for sp in shown))
    return f"{name}: statement {statement} ({a.action}, {who})"


def _select(plan: Plan, statement: int | None) -> list[StatementPlan]:
    if statement is None:
        return list(plan.statements)
    shown = [sp for sp in plan.statements if sp.action.index == statement]
    if not shown:
        have = sorted({sp.action.index for sp in plan.statements})
        listed = ", ".join(str(i) for i in have) or "none"
        raise ValueError(f"the plan has no statement {statement} (statements: {listed})")
    return shown


def _format(path: str | Path) -> str:
    suffix = Path(path).suffix.lower()
    fmt = FORMATS.get(suffix)
    if fmt is None:
        got = f"'{suffix}'" if suffix else "no suffix"
        raise ValueError(f"cannot draw the map as '{path}' ({got}): the file name must end "
                         "in .png or .svg")
    return fmt


def render_plan(plan: Plan, fmt: str, statement: int | None = None,
                style: Mapping[str, Any] = STYLE) -> bytes:
    """The map of ``plan`` as PNG or SVG bytes (``fmt`` is ``"png"`` or ``"svg"``)."""
    if fmt not in FORMATS.values():
        raise ValueError(f"unknown picture format '{fmt}': use png or svg")
    shown = _select(plan, statement)
    import matplotlib
    import matplotlib.style
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    with matplotlib.style.context("default"), matplotlib.rc_context(
            {"svg.hashsalt": _HASHSALT, "svg.fonttype": "path", "font.family": style["font"]}):
        fig = Figure(figsize=style["figsize"], dpi=style["dpi"])
        FigureCanvasAgg(fig)
        ax = fig.add_axes((0.07, 0.08, 0.64, 0.84))
        ax.set_anchor("W")
        draw_scene(ax, plan.grid, plan.scene, style)
        colours = subject_colours(plan, style)
        for sp in shown:
            _draw_statement(ax, sp, plan.grid, colours[sp.subject], style)
        if statement is None:
            _tag_starts(ax, shown, plan.grid, colours, style)
        _legend(ax, plan, shown, colours, style)
        ax.set_title(_title(plan, shown, statement), fontsize=style["title_size"])
        buf = io.BytesIO()
        if fmt == "png":
            fig.savefig(buf, format="png", dpi=style["dpi"], metadata={"Software": None},
                        bbox_inches="tight", pad_inches=0.1)
        else:
            fig.savefig(buf, format="svg", metadata={"Date": None},
                        bbox_inches="tight", pad_inches=0.1)
    return buf.getvalue()


def plot_plan(plan: Plan, path: str | Path, statement: int | None = None) -> None:
    """Draw ``plan`` to ``path`` (.png or .svg, by its suffix), written atomically.

    ``statement`` (a 1-based PADL statement index) draws only that statement's
    candidates and chosen path; ``None`` draws every statement.  Raises
    :class:`ValueError` for any other suffix or a statement the plan lacks.
    """
    fmt = _format(path)
    write_bytes(path, render_plan(plan, fmt, statement))
