"""A space-time view of a PCAL document: where each subject is, and when.

``plot_spacetime(plan, "st.png", subjects=["alice", "bob"])`` draws two panels:

1. **The top view** (as the planner's map, :mod:`padlc.draw.map`: x to the
   right, +z toward the bottom, the scene's grid and obstacles when a grid or
   scene is given): each chosen subject's path as a line coloured by frame (one
   colormap for every subject, its colourbar in frames and seconds) over a
   faint underlay in the subject's colour, a circle at its first position;
   every wait (a stationary PCAL path, ``start == end``, e.g. ``stand``;
   consecutive ones at one place count as one) a dot whose area grows with its
   duration; and the closest approach of any two chosen subjects: a dashed line
   between their positions at that frame, named in the panel's note.
2. **Distance along the path against frame** (an x-t view): each subject's arc
   length along its own path, so a wait is flat and a speed change a change of
   slope; below it, for the pairs of chosen subjects, their centre distance over
   the sum of their radii against frame, with a line at 1 (touching: below it
   the bodies overlap).  Up to 10 pairs each get a colour; more are thin grey
   lines under the smallest value over all pairs at each frame; beyond 200
   pairs only that smallest value is drawn.

Positions come from the PCAL as padlc reads it,
:func:`padlc.pcal.track.positions`: frames no path of a subject covers
(before its first path, between statements) are left out of lines, arc
lengths and distances.  Distances are horizontal, (x, z), between body centres;
a body is a disc of radius ``radii[name]`` (by default half the subject's MIN
pose, :func:`padlc.plan.planner.poses_of`, under the document's options).

Subjects are drawn in document order whatever the order of ``subjects``, in
the map's subject colours (line styles vary beyond the palette's 8 colours);
the legend names them when there are at most :data:`LEGEND_SUBJECTS`.  Lines
go through the frames where a path starts or ends (exact: between them a PCAL
position is linear in the frame); the time colours change every frame up to
8,000 frames of all subjects together, every few frames beyond, so 200
subjects over a minute still give a small file.  The same inputs give
byte-identical PNG and SVG files (:func:`padlc.draw.map.figure_bytes`).

:func:`spacetime` gives the numbers without drawing (the tracks, the pairs,
the closest approach), for tests and reports.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..arrays import Bools, Floats, Ints, Points2
from ..errors import DrawError
from ..fileio import write_bytes
from ..hints import did_you_mean
from ..pcal import Document
from ..scene.grid import Grid
from ..scene.model import Scene
from .map import FORMATS, _format, figure_bytes
from .style import HASHSALT, STYLE, Z_CHOSEN, Z_MARK, Z_TEXT, draw_scene, drawing, subject_colour

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..plan.planner import Plan

__all__ = ["LEGEND_SUBJECTS", "SpaceTime", "plot_spacetime", "render_spacetime",
           "spacetime", "spacetime_figure"]

#: The legend names the subjects when at most this many are drawn.
LEGEND_SUBJECTS = 12
#: Pairs drawn each in its own colour in the distance panel, at most.
PAIR_COLOURS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02",
                "#a6761d", "#666666", "#1f78b4", "#b15928")
#: Pairs drawn as thin grey lines under the per-frame minimum, at most.
MAX_PAIR_LINES = 200
#: The colormap of time.
CMAP = "viridis"
#: Line pieces of the time-coloured paths, about at most (longer pieces beyond).
_PIECES = 8_000
#: The distance panel's axis ends at this many radii sums (the interesting part is near 1).
_RATIO_TOP = 6.0
_LINESTYLES = ("-", "--", ":", "-.")
_CLOSEST = "#d62728"
_TOL = 1e-9


@dataclass(frozen=True, slots=True, eq=False)
class Track:
    """One subject's PCAL positions at every frame of the document."""

    name: str
    index: int                  # its place among the document's subjects (its colour)
    xz: Points2                 # (F, 2) horizontal position at each frame
    covered: Bools              # (F,) whether a path covers the frame
    breaks: Bools               # (F,) True at frame f: no line from f - 1 to f (a cut)
    arc: Floats                 # (F,) distance along its own path (NaN where not covered)
    waits: tuple[tuple[float, float, int, int], ...]   # (x, z, first frame, last frame)
    radius: float
    knots: Ints                 # (K,) sorted frames where a path starts or ends


@dataclass(frozen=True, slots=True, eq=False)
class Closest:
    """The closest approach of two chosen subjects (``a`` before ``b`` in the document)."""

    a: str
    b: str
    frame: int
    distance: float             # centre distance, scene units
    ratio: float                # distance / (radius a + radius b)
    pa: tuple[float, float]
    pb: tuple[float, float]


@dataclass(frozen=True, slots=True, eq=False)
class SpaceTime:
    """What the space-time view draws: the tracks and the pairs' distances."""

    frames: int                 # the document's frame count (frames 0 .. frames - 1)
    fps: float
    tracks: tuple[Track, ...]
    pair_count: int             # pairs of chosen subjects that share a frame
    #: (a, b, (F,) distance / sum of radii; NaN where not both covered): the first
    #: MAX_PAIR_LINES pairs in document order
    pairs: tuple[tuple[str, str, Floats], ...]
    nearest: Floats             # (F,) smallest ratio over all pairs at each frame (NaN: none)
    closest: Closest | None


# ---------------------------------------------------------------------------
# the numbers

def _chosen(doc: Document, subjects: Sequence[str] | None) -> list[int]:
    """Indices into ``doc.subjects`` of the chosen subjects, in document order."""
    names = [s.name for s in doc.subjects]
    if not subjects:
        return list(range(len(names)))
    wanted: set[str] = set()
    for n in subjects:
        if n not in names:
            listed = ", ".join(names) if len(names) <= 20 else \
                ", ".join(names[:20]) + f", ... ({len(names)} in all)"
            raise DrawError.at(None, f"the PCAL has no subject '{n}' (subjects: "
                               f"{listed or 'none'})", did_you_mean(n, names))
        wanted.add(n)
    return [k for k, n in enumerate(names) if n in wanted]


def _default_radii(doc: Document) -> dict[str, float]:
    """Half each subject's MIN pose under the document's recorded options."""
    from ..config import DEFAULT
    from ..pcal.options import apply_options
    from ..plan.planner import poses_of

    config = apply_options(DEFAULT, doc.options)
    return {s.name: poses_of(s.body, config).min / 2 for s in doc.subjects}


def _track(doc: Document, k: int, frames: int, radius: float) -> Track:
    from ..pcal.track import positions as plan_track

    s = doc.subjects[k]
    paths = sorted(doc.paths_of(s.id), key=lambda p: p.start_frame)
    pos, covered = plan_track(paths, frames)
    xz = np.ascontiguousarray(pos[:, [0, 2]], np.float64)
    breaks = np.zeros(frames, bool)
    if frames:
        breaks[0] = True
        breaks[1:] = ~(covered[1:] & covered[:-1])
    for prev, p in zip(paths, paths[1:], strict=False):      # a cut: a jump to a new start
        if 0 < p.start_frame < frames and math.dist(prev.end, p.start) > _TOL:
            breaks[p.start_frame] = True
    step = np.zeros(frames)
    if frames > 1:
        step[1:] = np.hypot(*np.diff(xz, axis=0).T)
    step[breaks] = 0.0
    arc = np.cumsum(step)
    arc[~covered] = np.nan
    waits: list[tuple[float, float, int, int]] = []
    for p in paths:
        if math.dist(p.start, p.end) > _TOL:
            continue
        x, z = float(p.start[0]), float(p.start[2])
        if waits and waits[-1][3] + 1 == p.start_frame and \
                math.hypot(waits[-1][0] - x, waits[-1][1] - z) <= _TOL:
            waits[-1] = (waits[-1][0], waits[-1][1], waits[-1][2], p.end_frame)
        else:
            waits.append((x, z, p.start_frame, p.end_frame))
    ends = [f for p in paths for f in (p.start_frame, p.end_frame) if 0 <= f < frames]
    knots = np.unique(np.array(ends, np.int64))
    return Track(s.name, k, xz, covered, breaks, arc, tuple(waits), radius, knots)


def spacetime(doc: Document, subjects: Sequence[str] | None = None,
              radii: Mapping[str, float] | None = None) -> SpaceTime:
    """The tracks of the chosen ``subjects`` (all when None or empty; document
    order) and their pairs' distances.  Raises :class:`~padlc.errors.DrawError`
    for a subject the document lacks or a radius that is not a finite number
    of 0 or more."""
    chosen = _chosen(doc, subjects)
    given = dict(radii or {})
    missing = [doc.subjects[k].name for k in chosen if doc.subjects[k].name not in given]
    if missing:
        defaults = _default_radii(doc)
        given.update({n: defaults[n] for n in missing})
    for k in chosen:
        n = doc.subjects[k].name
        r = float(given[n])
        if not (math.isfinite(r) and r >= 0):
            raise DrawError(f"the radius of '{n}' must be a finite number of 0 or more, "
                            f"not {r!r}")
    frames = doc.frame_count
    tracks = tuple(_track(doc, k, frames, float(given[doc.subjects[k].name])) for k in chosen)
    return _pairs(tracks, frames, doc.fps)


def _pairs(tracks: tuple[Track, ...], frames: int, fps: float) -> SpaceTime:
    """The pairs' distance ratios, their per-frame minimum and the closest approach:
    ``n (n - 1) / 2`` pairs, a block of rows at a time (bounded memory); the
    ratios of the first :data:`MAX_PAIR_LINES` pairs kept for drawing."""
    n = len(tracks)
    xz = np.stack([t.xz for t in tracks]) if n else np.zeros((0, frames, 2))
    # a subject is where PCAL holds it on frames no path covers (before its first
    # statement, between two, after its last): the render shows it standing there
    cov = (np.stack([np.full(frames, bool(t.covered.any())) for t in tracks]) if n
           else np.zeros((0, frames), bool))
    radius = np.array([t.radius for t in tracks], np.float64)
    rows = max(1, 4_000_000 // max(frames, 1))
    kept: list[tuple[str, str, Floats]] = []
    count = 0
    nearest = np.full(frames, np.nan)
    best: tuple[float, int, int, int] | None = None          # ratio, frame, i, j
    for i in range(n):
        if not cov[i].any():
            continue
        for j0 in range(i + 1, n, rows):
            js = np.arange(j0, min(j0 + rows, n))
            both = cov[js] & cov[i][None]
            share = both.any(axis=1)
            if not share.any():
                continue
            js, both = js[share], both[share]
            d = np.hypot(*np.moveaxis(xz[js] - xz[i][None], -1, 0))
            sums = np.maximum(radius[js] + radius[i], _TOL)
            ratio = np.where(both, d / sums[:, None], np.nan)
            nearest = np.fmin(nearest, np.fmin.reduce(ratio, axis=0))
            flat = int(np.argmin(np.where(both, ratio, np.inf)))   # first row, first frame
            r, f = divmod(flat, frames)
            if best is None or float(ratio[r, f]) < best[0]:
                best = (float(ratio[r, f]), f, i, int(js[r]))
            for r, j in enumerate(js):
                if len(kept) < MAX_PAIR_LINES:
                    kept.append((tracks[i].name, tracks[int(j)].name, ratio[r].copy()))
            count += len(js)
    closest = None
    if best is not None:
        ratio_, f, i, j = best
        a, b = tracks[i], tracks[j]
        pa = (float(a.xz[f, 0]), float(a.xz[f, 1]))
        pb = (float(b.xz[f, 0]), float(b.xz[f, 1]))
        closest = Closest(a.name, b.name, f, math.hypot(pa[0] - pb[0], pa[1] - pb[1]),
                          ratio_, pa, pb)
    return SpaceTime(frames, fps, tracks, count, tuple(kept), nearest, closest)


# ---------------------------------------------------------------------------
# panel 1: the top view

def _step(st: SpaceTime) -> int:
    """Frames per time-coloured piece: 1 (a colour per frame) up to
    :data:`_PIECES` frames of all subjects together, more beyond (many subjects
    over long animations), so that a picture stays small."""
    total = sum(int(t.covered.sum()) for t in st.tracks)
    return max(1, math.ceil(total / _PIECES))


def _runs(t: Track, frames: int) -> list[tuple[int, int]]:
    """``(a, b)``: frames ``a .. b - 1`` of ``t`` drawn as one line (no gap, no cut)."""
    out = []
    for a in np.flatnonzero(t.breaks & t.covered):
        b = int(a) + 1
        while b < frames and not t.breaks[b]:
            b += 1
        out.append((int(a), b))
    return out


def _frames(t: Track, a: int, b: int) -> Ints:
    """The frames from ``a`` to ``b`` (inclusive) a line needs: the two ends and the
    path ends between.  Positions (and arc lengths) are linear in the frame along
    a path, so the line through these frames is the line through every frame."""
    k = t.knots[np.searchsorted(t.knots, a, "right"):np.searchsorted(t.knots, b, "left")]
    return np.concatenate(([a], k, [b])).astype(np.int64) if b > a else \
        np.array([a], np.int64)


def _pieces(st: SpaceTime, step: int) -> tuple[list[Points2], list[float]]:
    """The time-coloured line pieces: polylines over ``step`` frames of one subject
    (no cut inside), each with the frame its colour stands for."""
    lines: list[Points2] = []
    colour_at: list[float] = []
    for t in st.tracks:
        for a, b in _runs(t, st.frames):
            for f0 in range(a, b - 1, step):
                f1 = min(f0 + step, b - 1)
                lines.append(t.xz[_frames(t, f0, f1)])
                colour_at.append((f0 + f1) / 2)
    return lines, colour_at


def _limits(st: SpaceTime) -> tuple[float, float, float, float]:
    """(x_min, x_max, z_min, z_max) around every drawn position, with a margin."""
    pts = [t.xz[t.covered] for t in st.tracks if t.covered.any()]
    if not pts:
        return (-1.0, 1.0, -1.0, 1.0)
    xz = np.concatenate(pts)
    lo, hi = xz.min(axis=0), xz.max(axis=0)
    pad = max(0.06 * float((hi - lo).max()), max(t.radius for t in st.tracks) * 2, 1.0)
    return (float(lo[0]) - pad, float(hi[0]) + pad, float(lo[1]) - pad, float(hi[1]) + pad)


def _wait_scale(st: SpaceTime) -> float:
    """Dot area (points squared) per second of wait: the longest wait is 260 pt²."""
    longest = max(((w[3] - w[2] + 1) / st.fps for t in st.tracks for w in t.waits), default=0.0)
    return 260.0 / longest if longest > 0 else 0.0


def _draw_top(ax: Axes, st: SpaceTime, grid: Grid | None, scene: Scene | None,
              norm: Any, cmap: Any, style: Mapping[str, Any]) -> None:
    from matplotlib.collections import LineCollection

    if grid is not None:
        draw_scene(ax, grid, scene if scene is not None else Scene("(no scene)", ()), style)
    else:
        x0, x1, z0, z1 = _limits(st)
        ax.set_xlim(x0, x1)
        ax.set_ylim(z1, z0)                         # seen from above: +z down the picture
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (scene units)")
        ax.set_ylabel("z (scene units)")
        ax.set_facecolor(style["free"])
    many = len(st.tracks) > LEGEND_SUBJECTS
    under = style["chosen_width"] * (0.8 if many else 1.4)
    for t in st.tracks:
        colour = subject_colour(t.index, style)
        for a, b in _runs(t, st.frames):
            if b - a > 1:
                idx = _frames(t, a, b - 1)
                ax.plot(t.xz[idx, 0], t.xz[idx, 1], color=colour, linewidth=under,
                        alpha=0.3, solid_capstyle="round", solid_joinstyle="round",
                        zorder=Z_CHOSEN)
    lines, at = _pieces(st, _step(st))
    if lines:
        lc = LineCollection(lines, cmap=cmap, norm=norm, linewidths=1.0 if many else 1.8,
                            capstyle="round", joinstyle="round", zorder=Z_CHOSEN + 0.5)
        lc.set_array(np.asarray(at, np.float64))
        ax.add_collection(lc)
    scale = _wait_scale(st)
    dots = [((w[3] - w[2] + 1) / st.fps, w, t) for t in st.tracks for w in t.waits]
    label_waits = len(dots) <= 30
    # the longest first, so that a short wait at the same place stays visible on top
    for seconds, w, t in sorted(dots, key=lambda d: (-d[0], d[1][2], d[2].index)):
        colour = subject_colour(t.index, style)
        ax.scatter([w[0]], [w[1]], s=[max(seconds * scale, 12.0)],
                   c=[cmap(norm((w[2] + w[3]) / 2))], edgecolors=[colour], linewidths=1.4,
                   zorder=Z_MARK)
        if label_waits:
            ax.annotate(f"{seconds:.1f} s", (w[0], w[1]), xytext=(0, -9),
                        textcoords="offset points", ha="center", va="top", fontsize=6,
                        color=colour, zorder=Z_TEXT, annotation_clip=True)
    for t in st.tracks:
        if not t.covered.any():
            continue
        colour = subject_colour(t.index, style)
        f = int(np.argmax(t.covered))
        ax.plot([t.xz[f, 0]], [t.xz[f, 1]], linestyle="none", marker=style["start_marker"],
                markersize=style["start_size"] * (0.6 if many else 1.0),
                markerfacecolor=colour, markeredgecolor=style["marker_edge"],
                markeredgewidth=0.6, zorder=Z_MARK)
        if not many:
            ax.annotate(t.name, (t.xz[f, 0], t.xz[f, 1]), xytext=(5, 5),
                        textcoords="offset points", color=colour,
                        fontsize=style["statement_label_size"], fontweight="bold",
                        zorder=Z_TEXT, annotation_clip=True)
    c = st.closest
    if c is not None:
        ax.plot([c.pa[0], c.pb[0]], [c.pa[1], c.pb[1]], color=_CLOSEST, linewidth=1.4,
                linestyle=(0, (3, 1.5)), marker="x", markersize=6, markeredgewidth=1.6,
                zorder=Z_TEXT)


# ---------------------------------------------------------------------------
# panel 2: distance along the path, and the pairs' distances, against frame

def _seconds(fps: float) -> tuple[Callable[[Any], Any], Callable[[Any], Any]]:
    """Frames to seconds and back, for a secondary axis."""
    def to_seconds(f: Any) -> Any:
        return np.asarray(f, np.float64) / fps

    def to_frames(s: Any) -> Any:
        return np.asarray(s, np.float64) * fps

    return to_seconds, to_frames


def _subject_style(t: Track, style: Mapping[str, Any]) -> tuple[str, Any]:
    n = len(style["subject_colours"])
    return subject_colour(t.index, style), _LINESTYLES[(t.index // n) % len(_LINESTYLES)]


def _draw_arc(ax: Axes, st: SpaceTime, style: Mapping[str, Any]) -> None:
    many = len(st.tracks) > LEGEND_SUBJECTS
    for t in st.tracks:
        if not t.covered.any():
            continue
        colour, ls = _subject_style(t, style)
        # one line, broken (NaN) between runs: at a cut or a gap
        x: list[float] = []
        y: list[float] = []
        for a, b in _runs(t, st.frames):
            idx = _frames(t, a, b - 1)
            x += [*idx.astype(np.float64).tolist(), math.nan]
            y += [*t.arc[idx].tolist(), math.nan]
        ax.plot(x, y, color=colour, linestyle=ls, linewidth=0.8 if many else 1.6,
                alpha=0.8 if many else 1.0)
        for w in t.waits:
            a, b = max(w[2], 0), min(w[3], st.frames - 1)
            ax.plot([a, b], [t.arc[a], t.arc[b]], color=colour, linewidth=3.5 if not many
                    else 1.5, alpha=0.35, solid_capstyle="butt")
    ax.set_ylabel("distance along own path\n(scene units)")
    ax.set_xlim(0, max(st.frames - 1, 1))
    longest = max((float(np.nanmax(t.arc)) for t in st.tracks if t.covered.any()), default=0.0)
    ax.set_ylim(0.0, max(longest * 1.05, 1.0))     # subjects that never move: a flat line at 0
    ax.grid(True, linewidth=0.4, alpha=0.5)
    ax.tick_params(labelbottom=False)
    sec = ax.secondary_xaxis("top", functions=_seconds(st.fps))
    sec.set_xlabel("seconds")


def _draw_pairs(ax: Axes, st: SpaceTime) -> None:
    frames = np.arange(st.frames, dtype=np.float64)
    ax.axhline(1.0, color="#000000", linewidth=1.0, linestyle="--", zorder=Z_MARK)
    ax.annotate("touching", (0.0, 1.0), xycoords=("axes fraction", "data"), xytext=(3, 2),
                textcoords="offset points", fontsize=6.5, va="bottom")
    n = st.pair_count
    if n == 0:
        ax.text(0.5, 0.6, "one subject: no pairs" if len(st.tracks) < 2 else
                "no two subjects share a frame", transform=ax.transAxes, ha="center",
                va="center", fontsize=8, color="#555555")
    elif n <= len(PAIR_COLOURS):
        for k, (a, b, ratio) in enumerate(st.pairs):
            ax.plot(frames, ratio, color=PAIR_COLOURS[k], linewidth=0.9, label=f"{a}–{b}")
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0,
                  fontsize=7, frameon=True, title="pairs", title_fontsize=7)
    else:
        if n <= MAX_PAIR_LINES:
            for _, _, ratio in st.pairs:
                ax.plot(frames, ratio, color="#9a9a9a", linewidth=0.4, alpha=0.5)
        ax.plot(frames, st.nearest, color="#000000", linewidth=1.0,
                label=f"closest of {n} pairs")
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0,
                  fontsize=7, frameon=True)
    c = st.closest
    top = _RATIO_TOP
    if n:
        most = float(np.nanmax(st.nearest)) if n > len(st.pairs) else \
            max(float(np.nanmax(r)) for _, _, r in st.pairs)
        top = min(max(most, 1.5), _RATIO_TOP)
    if c is not None:
        ax.plot([c.frame], [min(c.ratio, top)], linestyle="none", marker="x", markersize=7,
                markeredgewidth=1.6, color=_CLOSEST, zorder=Z_TEXT)
    ax.set_ylim(0, top * 1.08)
    ax.set_xlim(0, max(st.frames - 1, 1))
    ax.set_xlabel("frame")
    ax.set_ylabel("centre distance /\nsum of radii")
    ax.grid(True, linewidth=0.4, alpha=0.5)


def _legend(ax: Axes, st: SpaceTime, style: Mapping[str, Any]) -> None:
    from matplotlib.lines import Line2D

    handles: list[Any] = []
    if len(st.tracks) <= LEGEND_SUBJECTS:
        for t in st.tracks:
            colour, ls = _subject_style(t, style)
            label = t.name if t.covered.any() else f"{t.name} (no paths)"
            handles.append(Line2D([], [], color=colour, linestyle=ls, linewidth=1.8,
                                  label=label))
    handles.append(Line2D([], [], linestyle="none", marker=style["start_marker"],
                          markersize=style["start_size"], markerfacecolor="white",
                          markeredgecolor=style["marker_edge"], label="first position"))
    if any(t.waits for t in st.tracks):
        longest = max((w[3] - w[2] + 1) / st.fps for t in st.tracks for w in t.waits)
        handles.append(Line2D([], [], linestyle="none", marker="o", markersize=8,
                              markerfacecolor="white", markeredgecolor="#333333",
                              label=f"wait (area ~ duration,\nlongest {longest:.1f} s)"))
    if st.closest is not None:
        handles.append(Line2D([], [], color=_CLOSEST, linestyle=(0, (3, 1.5)), marker="x",
                              label="closest approach"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0),
              borderaxespad=0.0, fontsize=7, frameon=True)


# ---------------------------------------------------------------------------
# the figure

def _title(doc: Document, st: SpaceTime, total: int) -> str:
    name = Path(doc.story).name if doc.story else "PCAL"
    if len(st.tracks) == total:
        who = "all subjects" if total != 1 else st.tracks[0].name
    elif len(st.tracks) <= 4:
        who = ", ".join(t.name for t in st.tracks)
    else:
        who = f"{len(st.tracks)} of {total} subjects"
    return f"{name}: space-time ({who})"


def _note(st: SpaceTime) -> str:
    c = st.closest
    if c is None:
        return "closest approach: no two chosen subjects share a frame" \
            if len(st.tracks) > 1 else ""
    overlap = " (overlap)" if c.ratio < 1.0 else ""
    return (f"closest approach: {c.a}–{c.b} at frame {c.frame} ({c.frame / st.fps:.2f} s), "
            f"{c.distance:.3g} units apart = {c.ratio:.2f} × sum of radii{overlap}")


def spacetime_figure(doc: Document, subjects: Sequence[str] | None = None,
                     grid: Grid | None = None, scene: Scene | None = None,
                     radii: Mapping[str, float] | None = None,
                     style: Mapping[str, Any] = STYLE) -> Figure:
    """The space-time view as a :class:`matplotlib.figure.Figure` (Agg canvas).
    Draw it inside :func:`~padlc.draw.style.drawing` for the fonts; see
    :func:`render_spacetime`."""
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    st = spacetime(doc, subjects, radii)
    if scene is not None and grid is None and any(o.kind == "obstacle" for o in scene.objects):
        grid = _scene_grid(scene, st)
    last = max(st.frames - 1, 0)
    norm = Normalize(vmin=0.0, vmax=float(last) if last > 0 else 1.0)
    cmap = colormaps[CMAP]
    fig = Figure(figsize=(15.0, 7.5), dpi=style["dpi"])
    FigureCanvasAgg(fig)
    top = fig.add_axes((0.04, 0.10, 0.40, 0.80))
    top.set_anchor("E")
    _draw_top(top, st, grid, scene, norm, cmap, style)
    top.set_title("top view, paths coloured by frame", fontsize=9)
    top.apply_aspect()
    box = top.get_position()
    cax = fig.add_axes((box.x1 + 0.040, box.y0, 0.011, box.height))
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), cax=cax)
    bar.set_label("frame", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    sec = cax.secondary_yaxis("left", functions=_seconds(doc.fps))
    sec.tick_params(labelsize=7)
    sec.set_ylabel("seconds", fontsize=8)
    arc = fig.add_axes((0.60, 0.42, 0.27, 0.48))
    pairs = fig.add_axes((0.60, 0.10, 0.27, 0.27), sharex=arc)
    _draw_arc(arc, st, style)
    _draw_pairs(pairs, st)
    _legend(arc, st, style)
    if st.frames == 0:
        arc.text(0.5, 0.5, "the PCAL has no paths", transform=arc.transAxes, ha="center",
                 va="center", fontsize=9, color="#555555")
    fig.suptitle(_title(doc, st, len(doc.subjects)), fontsize=style["title_size"], y=0.99)
    note = _note(st)
    if note:
        fig.text(0.04, 0.015, note, fontsize=8, color=_CLOSEST, ha="left", va="bottom")
    return fig


def _scene_grid(scene: Scene, st: SpaceTime) -> Grid | None:
    """A grid of ``scene`` around the drawn positions (a scene given without its grid)."""
    from ..scene.grid import build_grid

    pts = [t.xz[t.covered] for t in st.tracks if t.covered.any()]
    extra = np.concatenate(pts) if pts else None
    return build_grid(scene, extra_points=extra)


def render_spacetime(doc: Document, fmt: str, subjects: Sequence[str] | None = None,
                     grid: Grid | None = None, scene: Scene | None = None,
                     radii: Mapping[str, float] | None = None,
                     style: Mapping[str, Any] = STYLE) -> bytes:
    """The space-time view of ``doc`` as PNG or SVG bytes (``fmt`` ``"png"`` or
    ``"svg"``): the chosen ``subjects`` (names; all when None or empty), over
    ``grid`` and ``scene`` when given (a scene without a grid gets one built
    with the default config), bodies of ``radii[name]`` (default: half the MIN
    pose).  Raises :class:`~padlc.errors.DrawError` for an unknown subject,
    :class:`ValueError` for an unknown format."""
    if fmt not in FORMATS.values():
        raise ValueError(f"unknown picture format '{fmt}': use png or svg")
    names = [s.name for s in doc.subjects]
    objects = [o.name for o in scene.objects] if scene is not None else []
    texts = [Path(doc.story).name if doc.story else "PCAL", *names, *objects,
             "space-time × – ~"]
    with drawing(texts, style, {"svg.hashsalt": HASHSALT, "svg.fonttype": "path"}):
        fig = spacetime_figure(doc, subjects, grid, scene, radii, style)
        return figure_bytes(fig, fmt, style)


def plot_spacetime(plan_or_doc: Plan | Document, path: str | Path,
                   subjects: Sequence[str] | None = None) -> None:
    """Draw the space-time view of a plan (over its grid and scene, radii from its
    config) or of a PCAL document (no scene) to ``path`` (.png or .svg, by its
    suffix), written atomically.  Raises :class:`ValueError` for another suffix
    and :class:`~padlc.errors.DrawError` for a subject the document lacks;
    nothing is written then."""
    fmt = _format(path, "the space-time view")
    if isinstance(plan_or_doc, Document):
        data = render_spacetime(plan_or_doc, fmt, subjects)
    else:
        from ..plan.planner import poses_of

        plan = plan_or_doc
        doc = plan.document
        radii = {s.name: poses_of(s.body, plan.config).min / 2 for s in doc.subjects}
        data = render_spacetime(doc, fmt, subjects, plan.grid, plan.scene, radii)
    write_bytes(path, data)
