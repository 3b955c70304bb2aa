"""The preview's pictures: one panel per view, the 3-D fit, the legend, the figures.

A :class:`Panel` is one view of the scene on a matplotlib axes, with a stick
figure (one line per bone tour) per subject; :meth:`Panel.show` poses them at
a frame.  The static parts (ground, obstacles, paths) are drawn once, when the
panel is made.

Views (world +Y up):

- ``"top"``: the scene seen from above, as the planner's map draws it
  (:func:`padlc.draw.style.draw_scene`): x to the right, +z toward the bottom
  of the picture; the grid and obstacle footprints under the figures, each
  subject's PCAL path as a thin polyline in its colour;
- ``"side"``: x to the right, y up, looking along -Z; obstacles as faint
  silhouettes (their x extent from ``y_min`` to ``y_max``);
- ``"perspective"``: a 3D view from a fixed camera (:data:`CAMERA`), in front
  of the scene (on its +z side) and above it, so that it is the top view
  tilted toward the viewer: x to the right, +z toward the camera (the bottom of
  the picture); the ground, the footprints and the PCAL paths drawn on the
  ground.

matplotlib centres a 3D box in its axes with much room to spare;
:func:`fit_3d` zooms and moves it to fill its space.  :func:`animation_figure`
makes the animation's figure, :func:`sheet_layout` and :func:`panel_size` the
contact sheet's grid of panels.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from ..arrays import Floats, Ints, Points2, Points3
from ..scene.model import Circle, Rect, Scene
from .prepare import Setup, StickFigure, limits
from .style import draw_scene

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..scene.grid import Grid

#: The perspective view's camera: degrees above the ground, and the azimuth
#: (matplotlib's: -90 looks from the +z side straight on, -60 from front right).
CAMERA: Mapping[str, float] = MappingProxyType({"elev": 24.0, "azim": -58.0})

_Z_PATH, _Z_FIGURE = 3.5, 7.0      # above the map's grid / outline, below nothing


def _footprint_xy(fp: Rect | Circle) -> Points2:
    if isinstance(fp, Rect):
        return fp.corners()
    a = np.linspace(0.0, 2 * math.pi, 48, endpoint=False)
    return np.column_stack([fp.center[0] + fp.radius * np.cos(a),
                            fp.center[1] + fp.radius * np.sin(a)])


def _draw_footprints(ax: Axes, scene: Scene, style: Mapping[str, Any]) -> None:
    """The obstacles' outlines and names (the top view without a grid)."""
    from matplotlib.patches import Polygon

    for o in scene.objects:
        if o.kind != "obstacle":
            continue
        xy = _footprint_xy(o.footprint)
        ax.add_patch(Polygon(xy, closed=True, fill=False, edgecolor=style["outline"],
                             linewidth=style["outline_width"], zorder=2))
        ax.text(o.center[0], o.center[1], o.name, ha="center", va="center",
                fontsize=style["name_size"], color=style["name_colour"], zorder=6,
                clip_on=True)


class Panel:
    """One view of the scene with a stick figure per subject; ``show`` poses them."""

    def __init__(self, fig: Figure, rect: tuple[float, float, float, float], su: Setup, *,
                 small: bool, animated: bool) -> None:
        """A panel of ``su`` on ``fig`` at ``rect`` (figure fractions); ``small``: a
        contact sheet's (thinner lines, fewer labels); ``animated``: its figures
        are blitted (:class:`padlc.draw.encode.Animator`)."""
        view, subjects, style = su.view, su.figures, su.style
        runs, lo, hi, grid, scene = su.runs, su.lo, su.hi, su.grid, su.scene
        self.view = view
        self.subjects = subjects
        self.box_aspect: tuple[float, float, float] | None = None   # 3D only
        self.ax: Any
        self.lines: list[list[Any]] = []
        self.roots: list[Any] = []
        if view == "perspective":
            self.ax = fig.add_axes(rect, projection="3d", computed_zorder=False)
            self._setup_3d(runs, lo, hi, scene, style, small)
        else:
            self.ax = fig.add_axes(rect)
            self._setup_2d(runs, lo, hi, grid, scene, style, small)
        width = style["bone_width_top"] if view == "top" else style["bone_width"]
        if small:
            width *= 0.75
        for s in subjects:
            lines = []
            for _ in s.tours:
                if view == "perspective":
                    # 3D axes clip to their 2D box, which a zoomed view overflows
                    (ln,) = self.ax.plot([], [], [], color=s.colour, linewidth=width,
                                         solid_capstyle="round", solid_joinstyle="round",
                                         zorder=_Z_FIGURE, animated=animated, clip_on=False)
                else:
                    (ln,) = self.ax.plot([], [], color=s.colour, linewidth=width,
                                         solid_capstyle="round", solid_joinstyle="round",
                                         zorder=_Z_FIGURE, animated=animated)
                lines.append(ln)
            self.lines.append(lines)
            if view == "top":
                (dot,) = self.ax.plot([], [], linestyle="none", marker="o",
                                      markersize=style["root_size"] * (0.8 if small else 1.0),
                                      markerfacecolor=s.colour,
                                      markeredgecolor=style["marker_edge"],
                                      markeredgewidth=0.6, zorder=_Z_FIGURE + 0.1,
                                      animated=animated)
                self.roots.append(dot)

    # static parts ---------------------------------------------------------

    def _setup_2d(self, runs: Sequence[tuple[str, Points3]], lo: Floats,
                  hi: Floats, grid: Grid | None, scene: Scene | None,
                  style: Mapping[str, Any], small: bool) -> None:
        from matplotlib.patches import Rectangle

        ax = self.ax
        top = self.view == "top"
        axes = (0, 2) if top else (0, 1)
        (x0, x1), (y0, y1) = limits(lo, hi, axes)
        if top:
            if grid is not None:
                draw_scene(ax, grid, scene if scene is not None else Scene("", ()), style)
            elif scene is not None:
                _draw_footprints(ax, scene, style)
            for colour, r in runs:
                ax.plot(r[:, 0], r[:, 2], color=colour, linewidth=style["path_width"],
                        alpha=style["path_alpha"], zorder=_Z_PATH)
                ax.plot(r[:1, 0], r[:1, 2], linestyle="none", marker=style["start_marker"],
                        markersize=2.5 if small else 4.0, markerfacecolor=colour,
                        markeredgecolor="none", alpha=style["path_alpha"], zorder=_Z_PATH)
        else:
            if scene is not None:
                for o in scene.objects:
                    if o.kind != "obstacle":
                        continue
                    xy = _footprint_xy(o.footprint)
                    ax.add_patch(Rectangle((float(xy[:, 0].min()), o.y_min),
                                           float(np.ptp(xy[:, 0])), o.y_max - o.y_min,
                                           facecolor=style["obstacle"], edgecolor="none",
                                           alpha=style["silhouette_alpha"], zorder=1))
            ax.axhline(0.0, color=style["ground_line"], linewidth=0.8, zorder=2)
            for colour, r in runs:
                ax.plot(r[:, 0], r[:, 1], color=colour, linewidth=style["path_width"],
                        alpha=style["path_alpha"], zorder=_Z_PATH)
        ax.set_xlim(x0, x1)
        ax.set_ylim((y1, y0) if top else (y0, y1))     # from above, +z is down the picture
        ax.set_aspect("equal", adjustable="box")
        if small:
            ax.set_xlabel("")
            ax.set_ylabel("")
            ax.tick_params(labelsize=style["tick_size"], length=2, pad=1)
        else:
            ax.set_xlabel("x (scene units)")
            ax.set_ylabel("z (scene units)" if top else "y (scene units)")

    def _setup_3d(self, runs: Sequence[tuple[str, Points3]], lo: Floats,
                  hi: Floats, scene: Scene | None, style: Mapping[str, Any],
                  small: bool) -> None:
        import shapely
        from matplotlib.ticker import MaxNLocator
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        ax: Any = self.ax
        (x0, x1), (z0, z1) = limits(lo, hi, (0, 2))
        ground = min(0.0, float(lo[1]))
        span = max(x1 - x0, z1 - z0)
        y1 = max(float(hi[1]), ground + 1e-3 * span) + 0.04 * span
        # matplotlib's axes: X = world x, Y = world z (limits reversed, so that the
        # picture keeps the world's handedness: +z toward the camera, the bottom
        # of the picture, as in the top view), Z = world y (up)
        ax.add_collection3d(Poly3DCollection(
            [[(x0, z0, ground), (x1, z0, ground), (x1, z1, ground), (x0, z1, ground)]],
            facecolor=style["ground"], edgecolor="none", zorder=0, clip_on=False))
        if scene is not None:
            box = shapely.box(x0, z0, x1, z1)
            for o in scene.objects:
                if o.kind != "obstacle":
                    continue
                clipped = box.intersection(shapely.Polygon(_footprint_xy(o.footprint)))
                for poly in getattr(clipped, "geoms", [clipped]):
                    if poly.is_empty or poly.geom_type != "Polygon":
                        continue
                    xz = np.asarray(poly.exterior.coords, np.float64)[:-1]
                    h = max(o.y_min, ground)
                    ax.add_collection3d(Poly3DCollection(
                        [[(float(x), float(z), h) for x, z in xz]],
                        facecolor=style["obstacle"], alpha=style["footprint_alpha"],
                        edgecolor=style["outline"], linewidth=0.6, zorder=1, clip_on=False))
                cx, cz = o.center
                if x0 <= cx <= x1 and z0 <= cz <= z1 and not small:
                    ax.text(cx, cz, max(o.y_min, ground), o.name, ha="center", va="center",
                            fontsize=style["name_size"], color=style["name_colour"],
                            zorder=2, clip_on=False)
        for colour, r in runs:
            ax.plot(r[:, 0], r[:, 2], r[:, 1], color=colour, linewidth=style["path_width"],
                    alpha=style["path_alpha"], zorder=_Z_PATH, clip_on=False)
        ax.set_xlim(x0, x1)
        ax.set_ylim(z1, z0)
        ax.set_zlim(ground, y1)
        self.box_aspect = (x1 - x0, z1 - z0, y1 - ground)
        ax.set_box_aspect(self.box_aspect)
        ax.view_init(elev=CAMERA["elev"], azim=CAMERA["azim"])
        for a in (ax.xaxis, ax.yaxis, ax.zaxis):
            a.set_major_locator(MaxNLocator(5 if not small else 3))
        ax.zaxis.set_major_locator(MaxNLocator(2))
        ax.tick_params(labelsize=style["tick_size"] if small else 7, pad=0)
        if not small:
            ax.set_xlabel("x", fontsize=8, labelpad=-4)
            ax.set_ylabel("z", fontsize=8, labelpad=-4)
            ax.set_zlabel("y", fontsize=8, labelpad=-6)

    # the figures ------------------------------------------------------------

    def show(self, frames: Sequence[int] | Ints) -> None:
        """Pose each subject at its frame ``frames[i]``."""
        for i, s in enumerate(self.subjects):
            p = s.points[int(frames[i])]
            for tour, ln in zip(s.tours, self.lines[i], strict=True):
                q = p[tour]
                if self.view == "perspective":
                    ln.set_data_3d(q[:, 0], q[:, 2], q[:, 1])
                elif self.view == "top":
                    ln.set_data(q[:, 0], q[:, 2])
                else:
                    ln.set_data(q[:, 0], q[:, 1])
            if self.roots:
                self.roots[i].set_data([p[0, 0]], [p[0, 2]])

    def artists(self) -> list[Any]:
        """What :meth:`show` moves: the bone lines and the root dots."""
        return [ln for lines in self.lines for ln in lines] + self.roots


@dataclass(frozen=True, slots=True)
class Fit:
    """How a 3D axes was moved (figure fractions) and zoomed to fill its space."""
    zoom: float
    dx: float
    dy: float

    def apply(self, panel: Panel) -> None:
        pos = panel.ax.get_position()
        panel.ax.set_position((pos.x0 + self.dx, pos.y0 + self.dy, pos.width, pos.height))
        panel.ax.set_box_aspect(panel.box_aspect, zoom=self.zoom)


def _box_extent(ax: Any) -> Any:
    """Display-pixel bounds of a drawn 3D axes' box (its eight corners), ticks and
    axis labels; not of its 2D axes area, which is much larger."""
    from matplotlib.transforms import Bbox
    from mpl_toolkits.mplot3d import proj3d

    renderer = ax.figure.canvas.get_renderer()
    corners = np.array([(x, y, z) for x in ax.get_xlim() for y in ax.get_ylim()
                        for z in ax.get_zlim()], np.float64)
    px, py, _ = proj3d.proj_transform(corners[:, 0], corners[:, 1], corners[:, 2], ax.M)
    xy = ax.transData.transform(np.column_stack([px, py]))
    boxes = [Bbox.from_extents(xy[:, 0].min(), xy[:, 1].min(), xy[:, 0].max(),
                               xy[:, 1].max())]
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        b = axis.get_tightbbox(renderer)
        if b is not None and np.isfinite(b.extents).all():
            boxes.append(b)
    return Bbox.union(boxes)


def fit_3d(fig: Figure, panel: Panel, target: tuple[float, float, float, float]) -> Fit:
    """Zoom and move ``panel``'s 3D axes so that its box, ticks and labels fill
    ``target`` (x0, y0, x1, y1 in figure fractions): matplotlib centres the box in
    its axes with much room to spare, and the room depends on the box's shape."""
    ax = panel.ax
    zoom, dx, dy = 1.0, 0.0, 0.0
    w, h = fig.bbox.width, fig.bbox.height
    tx, ty = (target[0] + target[2]) / 2, (target[1] + target[3]) / 2
    for _ in range(3):                   # text does not scale with the zoom: iterate
        fig.draw_without_rendering()
        bb = _box_extent(ax)
        pos = ax.get_position()
        if bb.width <= 0 or bb.height <= 0:
            break
        f = min((target[2] - target[0]) * w / bb.width, (target[3] - target[1]) * h / bb.height)
        ax_cx, ax_cy = pos.x0 + pos.width / 2, pos.y0 + pos.height / 2
        bcx, bcy = (bb.x0 + bb.x1) / 2 / w, (bb.y0 + bb.y1) / 2 / h
        shift_x = tx - ax_cx - f * (bcx - ax_cx)
        shift_y = ty - ax_cy - f * (bcy - ax_cy)
        zoom *= f
        dx += shift_x
        dy += shift_y
        ax.set_position((pos.x0 + shift_x, pos.y0 + shift_y, pos.width, pos.height))
        ax.set_box_aspect(panel.box_aspect, zoom=zoom)
    return Fit(zoom, dx, dy)


def legend(target: Any, subjects: Sequence[StickFigure], style: Mapping[str, Any],
           small: bool, **kw: Any) -> None:
    """A line in each subject's colour with its name, on ``target`` (a figure or
    an axes; ``kw`` places it)."""
    from matplotlib.lines import Line2D

    seen: dict[str, str] = {}
    for s in subjects:
        seen.setdefault(s.name, s.colour)
    handles = [Line2D([], [], color=c, linewidth=style["bone_width"], label=n)
               for n, c in seen.items()]
    target.legend(handles=handles, fontsize=6 if small else 8, frameon=small,
                  framealpha=0.8, handlelength=1.2 if small else 2.0, borderaxespad=0.3,
                  **kw)


# ---------------------------------------------------------------------------
# the pictures

def even(inches: float, dpi: int) -> float:
    """``inches`` rounded so that it is an even number of pixels (H.264 needs that)."""
    return max(2, 2 * round(inches * dpi / 2)) / dpi


def animation_figure(su: Setup) -> tuple[Figure, Panel, Any]:
    """The animation's figure (:data:`padlc.draw.preview.PREVIEW_STYLE`'s ``width``, as tall as the view
    asks, an even number of pixels), its panel and its (empty) frame caption."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    st = su.style
    dpi = int(st["dpi"])
    width = float(st["width"])
    if su.view == "perspective":
        height = even(width * 0.66, dpi)
        fig = Figure(figsize=(width, height), dpi=dpi)
        FigureCanvasAgg(fig)
        rect = (0.0, 0.0, 1.0, 1.0 - 0.3 / height)
    else:
        left, right, bottom, top = 0.75, 0.25, 0.55, 0.45
        ax_w = width - left - right
        ax_h = min(max(ax_w * su.aspect(), 1.6), 7.0)
        height = even(ax_h + bottom + top, dpi)
        fig = Figure(figsize=(width, height), dpi=dpi)
        FigureCanvasAgg(fig)
        rect = (left / width, bottom / height, ax_w / width, ax_h / height)
    panel = Panel(fig, rect, su, small=False, animated=True)
    if su.view == "perspective":
        fit_3d(fig, panel, (0.01, 0.01, 0.99, 1.0 - 0.35 / height))
    pad_y = 1.0 - 0.12 / height
    title = fig.text(0.1 / width, pad_y, "", ha="left", va="top", fontsize=st["label_size"],
                     animated=True)
    legend(fig, su.figures, st, small=False, loc="upper right",
           bbox_to_anchor=(1.0 - 0.05 / width, 1.0 - 0.02 / height),
           ncols=min(len({s.name for s in su.figures}), 6))
    return fig, panel, title


def sheet_layout(n: int) -> tuple[int, int]:
    """(rows, columns) of a contact sheet of ``n`` panels: the fewest empty panels
    with between 3:4 and 3:1 columns to rows, then the nearest to 4:3."""
    if n < 1:
        raise ValueError(f"a contact sheet needs at least one panel, not {n}")
    best: tuple[int, float, int, int] | None = None
    for cols in range(1, n + 1):
        rows = math.ceil(n / cols)
        ratio = cols / rows
        if not 0.75 <= ratio <= 3.0 and n > 1:
            continue
        key = (rows * cols - n, abs(math.log(ratio * 0.75)), rows, cols)
        if best is None or key < best:
            best = key
    assert best is not None
    return best[2], best[3]


def panel_size(su: Setup) -> tuple[float, float]:
    """(width, height) in inches of one contact-sheet panel: a 2D view's panel is as
    tall as its data's aspect asks (within limits), a perspective panel 4:3-ish."""
    pw, ph = su.style["panel"]
    if su.view == "perspective":
        return float(pw), float(ph)
    ax_h = min(max((pw - 0.48) * su.aspect(), 0.9), 3.0)
    return float(pw), even(ax_h + 0.55, int(su.style["dpi"]))
