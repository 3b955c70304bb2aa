"""A quick look at rendered animations: stick figures as a GIF, an MP4 or a contact sheet.

``preview([("alice", m1), ("bob", m2)], "out.gif", doc=doc, grid=plan.grid,
scene=plan.scene, view="top")`` draws every subject's skeleton as a stick
figure (a line from each joint, and each BVH end site, to its parent) in its
subject's colour, all subjects in one picture, over the scene and the PCAL
paths, in the drawing style of the planner's map (:mod:`padlc.draw.map`).

Outputs, by the file's suffix:

- ``.gif``: an animation (at most ``max_frames`` frames, evenly subsampled);
- ``.mp4``: the same frames as H.264 video, through ffmpeg (matplotlib's
  ``animation.ffmpeg_path``); without ffmpeg a :class:`PadlcError` says so;
- ``.png``: a contact sheet of ``sheet`` evenly spaced frames in a grid of
  small panels (:func:`sheet_layout`), each titled with its frame number.

Views (world +Y up):

- ``"top"``: x to the right, z up in the image (the planner map's axes), the
  grid and obstacle footprints under the figures, each subject's PCAL path as
  a thin polyline in its colour;
- ``"side"``: x to the right, y up, looking along -Z; obstacles as faint
  silhouettes (their x extent from ``y_min`` to ``y_max``);
- ``"perspective"``: a 3D view from a fixed camera (:data:`CAMERA`), the
  ground, the footprints and the PCAL paths drawn on the ground.  Unlike the
  top view (which, like the planner's map, shows z up and so is the scene seen
  from below), the perspective keeps the world's handedness: z grows toward
  the camera, so a right hand is on the right.

The axis limits are fixed for the whole animation (all frames of all
subjects, plus the PCAL paths), with equal aspect.  Motions of different
lengths play together; a shorter one holds its last frame.  Motions are
sampled on one time line (by their own fps), so they may differ in fps too.

Timing: ``fps`` is the frame rate of the written animation; by default it is
the motions' fps divided by the subsampling step, so that the animation plays
in real time.  GIF frame durations are whole centiseconds; they are rounded so
that the total time stays right, and never below 2 cs (browsers slow shorter
frames down), so a GIF plays at most at 50 fps.

Speed: the static picture (scene, paths, legend) is drawn once and the stick
figures are blitted over it, frame by frame; a 391-frame two-subject animation
is written in a few seconds.  Deterministic: the same inputs give
byte-identical PNG and GIF files.  Everything is drawn on
:class:`matplotlib.figure.Figure` objects with the Agg canvas inside a
``style.context("default")``: nothing global is touched.
"""

from __future__ import annotations

import io
import math
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..errors import PadlcError
from ..fileio import check_writable, write_bytes
from ..motion.skeleton import Motion, qrot, world_transforms
from ..scene.model import Circle, Rect, Scene
from .style import STYLE, draw_scene, subject_colour

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..pcal import Document
    from ..scene.grid import Grid

#: Output formats, by file suffix (lower case).
FORMATS: Mapping[str, str] = MappingProxyType({".gif": "gif", ".mp4": "mp4", ".png": "png"})

#: The views, in the order the CLI lists them.
VIEWS: tuple[str, ...] = ("top", "side", "perspective")

#: The perspective view's camera: degrees above the ground, and the azimuth
#: (matplotlib's: -90 looks from the +z side straight on, -60 from front right).
CAMERA: Mapping[str, float] = MappingProxyType({"elev": 24.0, "azim": -58.0})

#: What the preview adds to :data:`padlc.draw.map.STYLE`.
PREVIEW_STYLE: Mapping[str, Any] = MappingProxyType({
    "dpi": 100,
    "width": 8.0,                  # inches, the animation's figure width
    "bone_width": 2.0,             # stick figure lines (side and perspective)
    "bone_width_top": 1.6,
    "root_size": 4.5,              # the root's dot in the top view
    "path_width": 1.0,             # PCAL paths
    "path_alpha": 0.8,
    "ground": "#f4f1e8",           # the perspective's ground plane
    "footprint_alpha": 0.6,
    "silhouette_alpha": 0.14,      # obstacles in the side view
    "ground_line": "#8a8a8a",
    "label_size": 9.0,             # the frame number of an animation
    "panel": (3.2, 2.6),           # inches, one contact-sheet panel
    "panel_title_size": 8.0,
    "tick_size": 6.0,
})

_Z_PATH, _Z_FIGURE = 3.5, 7.0      # above plot.py's grid / outline, below nothing


# ---------------------------------------------------------------------------
# the figures' geometry

@dataclass(frozen=True, slots=True, eq=False)
class _Subject:
    name: str
    colour: str
    fps: float
    points: np.ndarray             # (F, P, 3) world: joints, then end sites
    tours: tuple[np.ndarray, ...]  # point indices: one line drawing every bone


def skeleton_points(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """World positions of the joints and the BVH end sites, ``(F, J + E, 3)``, and the
    parent of each point ``(J + E,)`` (-1 for a root); end sites follow the joints."""
    skel = motion.skeleton
    f = motion.rot.shape[0]
    wq, wp = world_transforms(skel, motion.trans, motion.rot)
    ends = [(k, e) for k, e in enumerate(skel.end_sites) if e is not None]
    parents = [int(p) for p in skel.parents]
    if not ends:
        return wp, np.array(parents, np.int64)
    tips = np.empty((f, len(ends), 3))
    for i, (k, e) in enumerate(ends):
        tips[:, i] = wp[:, k] + qrot(wq[:, k], np.asarray(e, np.float64))
        parents.append(k)
    return np.concatenate([wp, tips], axis=1), np.array(parents, np.int64)


def bone_tours(parents: np.ndarray) -> tuple[np.ndarray, ...]:
    """For each root, the point indices of a walk over its tree that goes down every
    bone and back up: one polyline draws the whole skeleton, without gaps."""
    n = len(parents)
    children: list[list[int]] = [[] for _ in range(n)]
    roots = []
    for k, p in enumerate(parents):
        if p < 0:
            roots.append(k)
        else:
            children[int(p)].append(k)
    tours = []
    for r in roots:
        out = [r]
        stack = [(r, iter(children[r]))]
        while stack:
            node, it = stack[-1]
            c = next(it, None)
            if c is None:
                stack.pop()
                if stack:
                    out.append(stack[-1][0])
            else:
                out.append(c)
                stack.append((c, iter(children[c])))
        tours.append(np.array(out, np.int64))
    return tuple(tours)


def _subjects(motions: Sequence[tuple[str, Motion]], doc: Document | None,
              style: Mapping[str, Any]) -> list[_Subject]:
    names = [s.name for s in doc.subjects] if doc is not None else []
    out = []
    for k, (name, m) in enumerate(motions):
        if m.frames < 1:
            raise ValueError(f"the motion of '{name}' has no frames")
        if not (math.isfinite(m.fps) and m.fps > 0):
            raise ValueError(f"the motion of '{name}' has fps {m.fps!r}")
        pts, parents = skeleton_points(m)
        if not np.isfinite(pts).all():
            raise ValueError(f"the motion of '{name}' has non-finite joint positions")
        colour = subject_colour(names.index(name) if name in names else k, style)
        out.append(_Subject(name, colour, float(m.fps), pts, bone_tours(parents)))
    return out


def _path_runs(doc: Document | None, style: Mapping[str, Any]
               ) -> list[tuple[str, np.ndarray]]:
    """Each subject's PCAL paths as contiguous polylines ``(k, 3)`` with its colour."""
    if doc is None:
        return []
    out = []
    for k, s in enumerate(doc.subjects):
        colour = subject_colour(k, style)
        run: list[tuple[float, float, float]] = []
        for p in doc.paths_of(s.id):
            if run and math.dist(run[-1], p.start) > 1e-9:
                out.append((colour, np.array(run, np.float64)))
                run = []
            if not run:
                run.append(p.start)
            if math.dist(p.start, p.end) > 1e-9:
                run.append(p.end)
        if run:
            out.append((colour, np.array(run, np.float64)))
    return out


# ---------------------------------------------------------------------------
# time

@dataclass(frozen=True, slots=True)
class _Timeline:
    frames: np.ndarray             # (S, n) frame index of each subject at each output frame
    labels: np.ndarray             # (n,) the frame number shown (at the highest fps)
    times: np.ndarray              # (n,) seconds
    last: int                      # the last frame number
    step: float                    # seconds between output frames (real time)


def _timeline(subjects: Sequence[_Subject], count: int) -> _Timeline:
    rate = max(s.fps for s in subjects)
    duration = max((s.points.shape[0] - 1) / s.fps for s in subjects)
    total = int(round(duration * rate)) + 1
    n = max(1, min(count, total))
    labels = np.round(np.linspace(0, total - 1, n)).astype(np.int64)
    times = labels / rate
    frames = np.stack([np.minimum(np.round(times * s.fps).astype(np.int64),
                                  s.points.shape[0] - 1) for s in subjects])
    step = float(times[-1] - times[0]) / (n - 1) if n > 1 else 1.0 / rate
    return _Timeline(frames, labels, times, total - 1, step)


def gif_durations(n: int, seconds: float) -> list[int]:
    """Milliseconds of each of ``n`` GIF frames ``seconds`` apart: whole centiseconds,
    rounded on the running total (so the animation's length stays right), at least 2."""
    edges = np.round(np.arange(n + 1) * seconds * 100.0).astype(np.int64)
    return [int(max(d, 2)) * 10 for d in np.diff(edges)]


# ---------------------------------------------------------------------------
# the limits

def _bounds(subjects: Sequence[_Subject], runs: Sequence[tuple[str, np.ndarray]]
            ) -> tuple[np.ndarray, np.ndarray]:
    lo = np.min([s.points.min(axis=(0, 1)) for s in subjects], axis=0)
    hi = np.max([s.points.max(axis=(0, 1)) for s in subjects], axis=0)
    for _, r in runs:
        lo = np.minimum(lo, r.min(axis=0))
        hi = np.maximum(hi, r.max(axis=0))
    return lo, hi


def _limits(lo: np.ndarray, hi: np.ndarray, axes: Sequence[int], pad: float = 0.06,
            least: float = 0.2) -> list[tuple[float, float]]:
    """Padded (lo, hi) of the world axes ``axes``; each at least ``least`` of the widest."""
    span = max(float(hi[a] - lo[a]) for a in axes)
    span = max(span, 1e-6)
    out = []
    for a in axes:
        mid = (float(lo[a]) + float(hi[a])) / 2
        half = max(float(hi[a] - lo[a]), least * span) / 2 + pad * span
        out.append((mid - half, mid + half))
    return out


# ---------------------------------------------------------------------------
# drawing

def _footprint_xy(fp: Rect | Circle) -> np.ndarray:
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


class _Panel:
    """One view of the scene with a stick figure per subject; ``show`` poses them."""

    def __init__(self, fig: Figure, rect: tuple[float, float, float, float], view: str,
                 subjects: Sequence[_Subject], runs: Sequence[tuple[str, np.ndarray]],
                 lo: np.ndarray, hi: np.ndarray, grid: Grid | None, scene: Scene | None,
                 style: Mapping[str, Any], small: bool, animated: bool) -> None:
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

    def _setup_2d(self, runs: Sequence[tuple[str, np.ndarray]], lo: np.ndarray,
                  hi: np.ndarray, grid: Grid | None, scene: Scene | None,
                  style: Mapping[str, Any], small: bool) -> None:
        from matplotlib.patches import Rectangle

        ax = self.ax
        top = self.view == "top"
        axes = (0, 2) if top else (0, 1)
        (x0, x1), (y0, y1) = _limits(lo, hi, axes)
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
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal", adjustable="box")
        if small:
            ax.set_xlabel("")
            ax.set_ylabel("")
            ax.tick_params(labelsize=style["tick_size"], length=2, pad=1)
        else:
            ax.set_xlabel("x (scene units)")
            ax.set_ylabel("z (scene units)" if top else "y (scene units)")

    def _setup_3d(self, runs: Sequence[tuple[str, np.ndarray]], lo: np.ndarray,
                  hi: np.ndarray, scene: Scene | None, style: Mapping[str, Any],
                  small: bool) -> None:
        import shapely
        from matplotlib.ticker import MaxNLocator
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        ax: Any = self.ax
        (x0, x1), (z0, z1) = _limits(lo, hi, (0, 2))
        ground = min(0.0, float(lo[1]))
        span = max(x1 - x0, z1 - z0)
        y1 = max(float(hi[1]), ground + 1e-3 * span) + 0.04 * span
        # matplotlib's axes: X = world x, Y = world z (limits reversed, so that the
        # picture keeps the world's handedness), Z = world y (up)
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

    def show(self, frames: Sequence[int] | np.ndarray) -> None:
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
        return [ln for lines in self.lines for ln in lines] + self.roots


@dataclass(frozen=True, slots=True)
class _Fit:
    """How a 3D axes was moved (figure fractions) and zoomed to fill its space."""
    zoom: float
    dx: float
    dy: float

    def apply(self, panel: _Panel) -> None:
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


def _fit_3d(fig: Figure, panel: _Panel, target: tuple[float, float, float, float]) -> _Fit:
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
    return _Fit(zoom, dx, dy)


def _legend(target: Any, subjects: Sequence[_Subject], style: Mapping[str, Any],
            small: bool, **kw: Any) -> None:
    from matplotlib.lines import Line2D

    seen: dict[str, str] = {}
    for s in subjects:
        seen.setdefault(s.name, s.colour)
    handles = [Line2D([], [], color=c, linewidth=style["bone_width"], label=n)
               for n, c in seen.items()]
    target.legend(handles=handles, fontsize=6 if small else 8, frameon=small,
                  framealpha=0.8, handlelength=1.2 if small else 2.0, borderaxespad=0.3,
                  **kw)


def _label(tl: _Timeline, k: int) -> str:
    return f"frame {int(tl.labels[k])} / {tl.last}   t = {float(tl.times[k]):.2f} s"


# ---------------------------------------------------------------------------
# the pictures

@dataclass(slots=True)
class _Setup:
    view: str
    subjects: list[_Subject]
    runs: list[tuple[str, np.ndarray]]
    lo: np.ndarray
    hi: np.ndarray
    grid: Grid | None
    scene: Scene | None
    style: Mapping[str, Any]

    def aspect(self) -> float:
        """Height / width of the 2D views' data area."""
        axes = (0, 2) if self.view == "top" else (0, 1)
        (x0, x1), (y0, y1) = _limits(self.lo, self.hi, axes)
        return (y1 - y0) / (x1 - x0)


def _even(inches: float, dpi: int) -> float:
    """``inches`` rounded so that it is an even number of pixels (H.264 needs that)."""
    return max(2, 2 * round(inches * dpi / 2)) / dpi


def _animation_figure(su: _Setup) -> tuple[Figure, _Panel, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    st = su.style
    dpi = int(st["dpi"])
    width = float(st["width"])
    if su.view == "perspective":
        height = _even(width * 0.66, dpi)
        fig = Figure(figsize=(width, height), dpi=dpi)
        FigureCanvasAgg(fig)
        rect = (0.0, 0.0, 1.0, 1.0 - 0.3 / height)
    else:
        left, right, bottom, top = 0.75, 0.25, 0.55, 0.45
        ax_w = width - left - right
        ax_h = min(max(ax_w * su.aspect(), 1.6), 7.0)
        height = _even(ax_h + bottom + top, dpi)
        fig = Figure(figsize=(width, height), dpi=dpi)
        FigureCanvasAgg(fig)
        rect = (left / width, bottom / height, ax_w / width, ax_h / height)
    panel = _Panel(fig, rect, su.view, su.subjects, su.runs, su.lo, su.hi, su.grid,
                   su.scene, st, small=False, animated=True)
    if su.view == "perspective":
        _fit_3d(fig, panel, (0.01, 0.01, 0.99, 1.0 - 0.35 / height))
    pad_y = 1.0 - 0.12 / height
    title = fig.text(0.1 / width, pad_y, "", ha="left", va="top", fontsize=st["label_size"],
                     animated=True)
    _legend(fig, su.subjects, st, small=False, loc="upper right",
            bbox_to_anchor=(1.0 - 0.05 / width, 1.0 - 0.02 / height),
            ncols=min(len({s.name for s in su.subjects}), 6))
    return fig, panel, title


class _Animator:
    """Renders animation frames: the static picture (scene, paths, legend) is drawn
    once, and each frame blits the stick figures and the frame number over it."""

    def __init__(self, su: _Setup, tl: _Timeline) -> None:
        self.fig, self.panel, self.title = _animation_figure(su)
        self.tl = tl
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.canvas = cast(FigureCanvasAgg, self.fig.canvas)
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)
        self.moving = self.panel.artists() + [self.title]
        self.size: tuple[int, int] = self.canvas.get_width_height()

    def __len__(self) -> int:
        return int(self.tl.frames.shape[1])

    def rgba(self, k: int) -> np.ndarray:
        """Frame ``k`` as ``(H, W, 4) uint8`` RGBA: a view of the canvas's own
        buffer, valid until the next call."""
        self.canvas.restore_region(self.background)
        self.panel.show(self.tl.frames[:, k])
        self.title.set_text(_label(self.tl, k))
        for a in self.moving:
            self.fig.draw_artist(a)
        return np.asarray(self.canvas.buffer_rgba())

    def image(self, k: int) -> Any:
        from PIL import Image
        return Image.frombuffer("RGBA", self.size, self.rgba(k), "raw", "RGBA", 0,
                                1).convert("RGB")


def _write_gif(su: _Setup, tl: _Timeline, seconds: float) -> bytes:
    from PIL import Image

    anim = _Animator(su, tl)
    n = len(anim)
    # one palette for every frame, from the first, middle and last frames (the
    # static picture and each subject's colour), so that colours do not flicker
    picks = sorted({0, n // 2, n - 1})
    w, h = anim.size
    sample = Image.new("RGB", (w, h * len(picks)))
    for i, k in enumerate(picks):
        sample.paste(anim.image(k), (0, h * i))
    palette = sample.quantize(colors=256, method=Image.Quantize.MEDIANCUT,
                              dither=Image.Dither.NONE)
    # frames are kept as palette images only (a byte a pixel): Pillow holds them all
    frames = [anim.image(k).quantize(palette=palette, dither=Image.Dither.NONE)
              for k in range(n)]
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:],
                   duration=gif_durations(n, seconds), loop=0, optimize=False)
    return buf.getvalue()


def ffmpeg_path() -> str | None:
    """The ffmpeg that matplotlib would use (``animation.ffmpeg_path``), or ``None``."""
    from matplotlib.animation import FFMpegWriter, writers

    if not writers.is_available("ffmpeg"):
        return None
    return str(FFMpegWriter.bin_path())


def _no_ffmpeg(out: str | Path) -> PadlcError:
    return PadlcError.in_file(
        str(out), None, "cannot write an mp4: mp4 needs ffmpeg, which was not found (on "
        "PATH, or as matplotlib's animation.ffmpeg_path); write .gif or .png instead",
        hint="install ffmpeg (e.g. apt-get install ffmpeg), or give out.gif")


def _write_mp4(su: _Setup, tl: _Timeline, seconds: float, ffmpeg: str,
               out: str | Path) -> bytes:
    anim = _Animator(su, tl)
    w, h = anim.size                                # even: see _even
    with tempfile.TemporaryDirectory(prefix="padlc-preview-") as tmp:
        target = Path(tmp) / "preview.mp4"
        cmd = [ffmpeg, "-nostdin", "-loglevel", "error", "-y",
               "-f", "rawvideo", "-pix_fmt", "rgba", "-s", f"{w}x{h}",
               "-framerate", f"{1.0 / seconds:.6g}", "-i", "pipe:0",
               "-an", "-c:v", "h264", "-pix_fmt", "yuv420p", "-movflags", "+faststart",
               "-map_metadata", "-1", "-fflags", "+bitexact", "-f", "mp4", str(target)]
        try:
            proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.PIPE)
        except OSError as e:
            raise PadlcError.in_file(str(out), None,
                                     f"cannot run ffmpeg ({ffmpeg}): {e.strerror or e}") from None
        assert proc.stdin is not None
        try:
            for k in range(len(anim)):
                proc.stdin.write(anim.rgba(k).data)
        except BrokenPipeError:
            pass                                    # ffmpeg stopped: its message follows
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        try:
            _, err = proc.communicate()
        except BrokenPipeError:                     # closing the pipe it left
            _, err = b"", proc.stderr.read() if proc.stderr else b""
            proc.wait()
        if proc.returncode != 0 or not target.is_file():
            lines = err.decode("utf-8", "replace").strip().splitlines()
            tail = lines[-1] if lines else f"exit status {proc.returncode}"
            raise PadlcError.in_file(str(out), None, f"ffmpeg could not write the mp4: {tail}")
        return target.read_bytes()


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


def _panel_size(su: _Setup) -> tuple[float, float]:
    """(width, height) in inches of one contact-sheet panel: a 2D view's panel is as
    tall as its data's aspect asks (within limits), a perspective panel 4:3-ish."""
    pw, ph = su.style["panel"]
    if su.view == "perspective":
        return float(pw), float(ph)
    ax_h = min(max((pw - 0.48) * su.aspect(), 0.9), 3.0)
    return float(pw), _even(ax_h + 0.55, int(su.style["dpi"]))


def _write_sheet(su: _Setup, tl: _Timeline) -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    st = su.style
    n = tl.frames.shape[1]
    rows, cols = sheet_layout(n)
    pw, ph = _panel_size(su)
    dpi = int(st["dpi"])
    width, height = round(cols * pw * dpi), round(rows * ph * dpi)
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    first: _Panel | None = None
    fit: _Fit | None = None
    for k in range(n):
        r, c = divmod(k, cols)
        x0, y0 = c * pw, (rows - 1 - r) * ph
        if su.view == "perspective":
            box = (x0, y0, pw, ph - 0.25)
        else:
            box = (x0 + 0.38, y0 + 0.25, pw - 0.48, ph - 0.55)
        rect = (box[0] * dpi / width, box[1] * dpi / height, box[2] * dpi / width,
                box[3] * dpi / height)
        panel = _Panel(fig, rect, su.view, su.subjects, su.runs, su.lo, su.hi, su.grid,
                       su.scene, st, small=True, animated=False)
        if su.view == "perspective":
            if fit is None:              # every panel is alike: fit the first, alone
                mx, my = 4 / width, 4 / height         # 4 pixels
                fit = _fit_3d(fig, panel, (rect[0] + mx, rect[1] + my,
                                           rect[0] + rect[2] - mx, rect[1] + rect[3] - my))
            else:
                fit.apply(panel)
        panel.show(tl.frames[:, k])
        fig.text((x0 + pw / 2) * dpi / width, (y0 + ph - 0.05) * dpi / height,
                 f"frame {int(tl.labels[k])}", ha="center", va="top",
                 fontsize=st["panel_title_size"])
        first = first or panel
    assert first is not None
    _legend(first.ax, su.subjects, st, small=True, loc="upper right")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def _format(out: str | Path) -> str:
    suffix = Path(out).suffix.lower()
    fmt = FORMATS.get(suffix)
    if fmt is None:
        got = f"'{suffix}'" if suffix else "no suffix"
        raise ValueError(f"cannot write the preview as '{out}' ({got}): the file name must "
                         "end in .gif, .mp4 or .png")
    return fmt


def preview(motions: Sequence[tuple[str, Motion]], out: str | Path, *,
            doc: Document | None = None, grid: Grid | None = None,
            scene: Scene | None = None, view: str = "perspective",
            fps: float | None = None, max_frames: int = 300, sheet: int = 12) -> None:
    """Draw ``motions`` (subject name, motion) to ``out`` (.gif, .mp4 or .png by its
    suffix), written atomically.

    ``doc`` adds each subject's PCAL paths (and gives the subjects their story
    order's colours, matching the planner's map); ``grid`` and ``scene`` add
    the ground and the obstacles.  ``view`` is ``"top"``, ``"side"`` or
    ``"perspective"``.  An animation has at most ``max_frames`` frames, evenly
    spaced, played at ``fps`` frames per second (default: real time); a .png is
    a contact sheet of ``sheet`` frames.

    Raises :class:`ValueError` for another suffix, an unknown view or a bad
    number (the CLI's usage errors), :class:`PadlcError` for an .mp4 without
    ffmpeg or an output that cannot be written.
    """
    fmt = _format(out)
    if view not in VIEWS:
        raise ValueError(f"unknown view '{view}': use {', '.join(VIEWS)}")
    if not motions:
        raise ValueError("nothing to preview: no motions")
    if isinstance(max_frames, bool) or not isinstance(max_frames, int) or max_frames < 1:
        raise ValueError(f"max_frames must be a whole number of at least 1, not {max_frames!r}")
    if isinstance(sheet, bool) or not isinstance(sheet, int) or sheet < 1:
        raise ValueError(f"sheet must be a whole number of at least 1, not {sheet!r}")
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a number above 0, not {fps!r}")
    ffmpeg = None
    if fmt == "mp4":
        ffmpeg = ffmpeg_path()
        if ffmpeg is None:
            raise _no_ffmpeg(out)
    check_writable(out)

    import matplotlib
    import matplotlib.style

    style: Mapping[str, Any] = {**STYLE, **PREVIEW_STYLE}
    subjects = _subjects(motions, doc, style)
    runs = _path_runs(doc, style)
    lo, hi = _bounds(subjects, runs)
    su = _Setup(view, subjects, runs, lo, hi, grid, scene, style)
    with matplotlib.style.context("default"), matplotlib.rc_context(
            {"font.family": style["font"], "svg.hashsalt": "padlc"}):
        if fmt == "png":
            data = _write_sheet(su, _timeline(subjects, sheet))
        else:
            tl = _timeline(subjects, max_frames)
            seconds = 1.0 / fps if fps is not None else tl.step
            if fmt == "gif":
                data = _write_gif(su, tl, seconds)
            else:
                assert ffmpeg is not None
                data = _write_mp4(su, tl, seconds, ffmpeg, out)
    write_bytes(out, data)
