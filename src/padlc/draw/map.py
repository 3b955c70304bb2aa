"""A map of a plan, like the paper's Figure 4: the grid, the obstacles, the paths.

``plot_plan(plan, "map.png")`` draws the grid scene (free cells light, obstacle
cells dark, off-terrain cells grey and hatched), the obstacles' footprints with
their names, every statement's numbered candidate paths (thin, one colour per
candidate number) and its chosen path (thick, in its subject's colour), with a
circle at each start and a star at each goal.  ``statement=N`` draws only the
PADL statement N (``StatementPlan.action.index``).

World axes: the scene seen from above, x to the right and +z toward the bottom
(:func:`padlc.draw.style.draw_scene`), equal aspect, in scene units.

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

from ..arrays import Points2
from ..fileio import write_bytes
from ..scene.grid import Grid
from .style import (
    HASHSALT,
    STYLE,
    Z_CAND,
    Z_CHOSEN,
    Z_MARK,
    Z_TEXT,
    candidate_colour,
    draw_scene,
    drawing,
    subject_colour,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..plan.planner import Plan, StatementPlan
    from ..plan.select import Candidate

#: Output formats, by file suffix (lower case).
FORMATS: Mapping[str, str] = MappingProxyType({".png": "png", ".svg": "svg"})


# Where along a candidate (fraction of its length) its number goes: near the
# middle, a little apart for each number so that identical candidates show
# all their numbers.
_LABEL_AT = (0.5, 0.38, 0.62, 0.26, 0.74, 0.44, 0.56, 0.32, 0.68)

def subject_colours(plan: Plan, style: Mapping[str, Any] = STYLE) -> dict[str, str]:
    """Subject name -> colour, a stable palette by subject order (the PCAL ids)."""
    names = [s.name for s in plan.document.subjects]
    for sp in plan.statements:                      # a subject the document lacks
        if sp.subject not in names:
            names.append(sp.subject)
    return {n: subject_colour(k, style) for k, n in enumerate(names)}


# ---------------------------------------------------------------------------
# the paths

def _point_along(poly: Points2, frac: float) -> tuple[float, float]:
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
            alpha=style["candidate_alpha"], solid_capstyle="round", zorder=Z_CAND)
    x, z = _point_along(poly, _LABEL_AT[(c.index - 1) % len(_LABEL_AT)])
    ax.text(x, z, str(c.index), ha="center", va="center", color=colour,
            fontsize=style["candidate_label_size"], fontweight="bold", zorder=Z_TEXT,
            clip_on=True,
            bbox={"boxstyle": "circle,pad=0.15", "facecolor": "white", "edgecolor": colour,
                  "linewidth": 0.6, "alpha": 0.85})


def _draw_statement(ax: Axes, sp: StatementPlan, grid: Grid, colour: str,
                    style: Mapping[str, Any]) -> None:
    poly = np.asarray(sp.polyline, np.float64)
    if sp.chosen is not None and len(poly) > 1:
        ax.plot(poly[:, 0], poly[:, 1], color=colour, linewidth=style["chosen_width"],
                alpha=style["chosen_alpha"], solid_capstyle="round",
                solid_joinstyle="round", zorder=Z_CHOSEN)
    for c in sp.candidates:
        _draw_candidate(ax, c, style)
    sx, sz = grid.to_world(*sp.start)
    ax.plot([sx], [sz], linestyle="none", marker=style["start_marker"],
            markersize=style["start_size"], markerfacecolor=colour,
            markeredgecolor=style["marker_edge"], markeredgewidth=0.7, zorder=Z_MARK)
    if sp.goal is not None:
        gx, gz = grid.to_world(*sp.goal)
        ex, ez = float(poly[-1, 0]), float(poly[-1, 1])
        if math.hypot(gx - ex, gz - ez) > 1e-9:         # a partial path: show the gap
            ax.plot([ex, gx], [ez, gz], color=colour, linewidth=1.0,
                    linestyle=style["unreached_style"], zorder=Z_CHOSEN)
        ax.plot([gx], [gz], linestyle="none", marker=style["goal_marker"],
                markersize=style["goal_size"], markerfacecolor=colour,
                markeredgecolor=style["marker_edge"], markeredgewidth=0.7, zorder=Z_MARK)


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
                    zorder=Z_TEXT, annotation_clip=True)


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


def _format(path: str | Path, what: str = "the map") -> str:
    """The format of a picture file by its suffix (``FORMATS``), else ValueError."""
    suffix = Path(path).suffix.lower()
    fmt = FORMATS.get(suffix)
    if fmt is None:
        got = f"'{suffix}'" if suffix else "no suffix"
        raise ValueError(f"cannot draw {what} as '{path}' ({got}): the file name must end "
                         "in .png or .svg")
    return fmt


def figure_bytes(fig: Figure, fmt: str, style: Mapping[str, Any] = STYLE) -> bytes:
    """``fig`` as PNG or SVG bytes, without a date or software stamp, cropped to its
    drawing: the same figure gives the same bytes.  Call it inside
    :func:`~padlc.draw.style.drawing` with ``svg.hashsalt`` set (:data:`HASHSALT`)."""
    buf = io.BytesIO()
    if fmt == "png":
        fig.savefig(buf, format="png", dpi=style["dpi"], metadata={"Software": None},
                    bbox_inches="tight", pad_inches=0.1)
    else:
        fig.savefig(buf, format="svg", metadata={"Date": None},
                    bbox_inches="tight", pad_inches=0.1)
    return buf.getvalue()


def render_plan(plan: Plan, fmt: str, statement: int | None = None,
                style: Mapping[str, Any] = STYLE) -> bytes:
    """The map of ``plan`` as PNG or SVG bytes (``fmt`` is ``"png"`` or ``"svg"``)."""
    if fmt not in FORMATS.values():
        raise ValueError(f"unknown picture format '{fmt}': use png or svg")
    shown = _select(plan, statement)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    colours = subject_colours(plan, style)
    title = _title(plan, shown, statement)
    texts = [title, *colours, *(o.name for o in plan.scene.objects)]
    with drawing(texts, style, {"svg.hashsalt": HASHSALT, "svg.fonttype": "path"}):
        fig = Figure(figsize=style["figsize"], dpi=style["dpi"])
        FigureCanvasAgg(fig)
        ax = fig.add_axes((0.07, 0.08, 0.64, 0.84))
        ax.set_anchor("W")
        draw_scene(ax, plan.grid, plan.scene, style)
        for sp in shown:
            _draw_statement(ax, sp, plan.grid, colours[sp.subject], style)
        if statement is None:
            _tag_starts(ax, shown, plan.grid, colours, style)
        _legend(ax, plan, shown, colours, style)
        ax.set_title(title, fontsize=style["title_size"])
        return figure_bytes(fig, fmt, style)


def plot_plan(plan: Plan, path: str | Path, statement: int | None = None) -> None:
    """Draw ``plan`` to ``path`` (.png or .svg, by its suffix), written atomically.

    ``statement`` (a 1-based PADL statement index) draws only that statement's
    candidates and chosen path; ``None`` draws every statement.  Raises
    :class:`ValueError` for any other suffix or a statement the plan lacks.
    """
    fmt = _format(path)
    write_bytes(path, render_plan(plan, fmt, statement))
