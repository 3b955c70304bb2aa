"""What the preview draws, before any drawing: stick figures, paths, time line, bounds.

:func:`stick_figures` turns each subject's :class:`Motion` into world points (its
joints, then its BVH end sites) and bone tours (one polyline a root that goes
down every bone and back), in the subject's colour; :func:`path_runs` turns the
PCAL paths into contiguous polylines; :func:`timeline` samples all subjects on
one time line; :func:`bounds` and :func:`limits` give the fixed axis limits of
the whole animation.  :class:`Setup` holds it all for the layout
(:mod:`padlc.draw.layout`) and the encoders (:mod:`padlc.draw.encode`).

Glossary: ``F`` frames of a motion, ``J`` joints, ``E`` end sites, ``P = J + E``
points; ``points: (F, P, 3) float64`` world positions (+Y up); a tour is an
``(m,) int64`` array of point indices; a run is a ``(k, 3) float64`` polyline.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..arrays import Floats, Ints, Points3, Positions
from ..motion.skeleton import Motion, qrot, world_transforms
from .style import subject_colour

if TYPE_CHECKING:
    from ..pcal import Document
    from ..scene.grid import Grid
    from ..scene.model import Scene


@dataclass(frozen=True, slots=True, eq=False)
class StickFigure:
    """One subject's skeleton over time, ready to draw."""

    name: str
    colour: str
    fps: float
    points: Positions              # (F, P, 3) world: joints, then end sites
    tours: tuple[Ints, ...]        # point indices: one line drawing every bone


def skeleton_points(motion: Motion) -> tuple[Positions, Ints]:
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


def bone_tours(parents: Ints) -> tuple[Ints, ...]:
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


def stick_figures(motions: Sequence[tuple[str, Motion]], doc: Document | None,
                  style: Mapping[str, Any]) -> list[StickFigure]:
    """A :class:`StickFigure` of each (name, motion), coloured by the subject's
    place in ``doc`` (the planner map's colours), else by its place in
    ``motions``.  Raises :class:`ValueError` for a motion without frames, with a
    bad fps or with non-finite positions."""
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
        out.append(StickFigure(name, colour, float(m.fps), pts, bone_tours(parents)))
    return out


def path_runs(doc: Document | None, style: Mapping[str, Any]
              ) -> list[tuple[str, Points3]]:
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
class Timeline:
    """The frames an animation or a contact sheet shows, all subjects together."""

    frames: Ints                   # (S, n) frame index of each subject at each output frame
    labels: Ints                   # (n,) the frame number shown (at the highest fps)
    times: Floats                  # (n,) seconds
    last: int                      # the last frame number
    step: float                    # seconds between output frames (real time)

    def label(self, k: int) -> str:
        """The caption of output frame ``k``."""
        return f"frame {int(self.labels[k])} / {self.last}   t = {float(self.times[k]):.2f} s"


def timeline(figures: Sequence[StickFigure], count: int) -> Timeline:
    """At most ``count`` evenly spaced frames over the longest motion; a shorter
    motion holds its last frame, and motions of another fps are sampled at the
    same times."""
    rate = max(s.fps for s in figures)
    duration = max((s.points.shape[0] - 1) / s.fps for s in figures)
    total = int(round(duration * rate)) + 1
    n = max(1, min(count, total))
    labels = np.round(np.linspace(0, total - 1, n)).astype(np.int64)
    times = labels / rate
    frames = np.stack([np.minimum(np.round(times * s.fps).astype(np.int64),
                                  s.points.shape[0] - 1) for s in figures])
    step = float(times[-1] - times[0]) / (n - 1) if n > 1 else 1.0 / rate
    return Timeline(frames, labels, times, total - 1, step)


# ---------------------------------------------------------------------------
# the limits

def bounds(figures: Sequence[StickFigure], runs: Sequence[tuple[str, Points3]]
           ) -> tuple[Floats, Floats]:
    """``(3,)`` lowest and highest world coordinates of every figure at every
    frame and of every path."""
    lo = np.min([s.points.min(axis=(0, 1)) for s in figures], axis=0)
    hi = np.max([s.points.max(axis=(0, 1)) for s in figures], axis=0)
    for _, r in runs:
        lo = np.minimum(lo, r.min(axis=0))
        hi = np.maximum(hi, r.max(axis=0))
    return lo, hi


def limits(lo: Floats, hi: Floats, axes: Sequence[int], pad: float = 0.06,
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


@dataclass(slots=True)
class Setup:
    """Everything one preview draws: the view, the figures, the paths, the fixed
    world bounds ``lo, hi (3,)``, the scene (optional) and the style."""

    view: str
    figures: list[StickFigure]
    runs: list[tuple[str, Points3]]
    lo: Floats                     # (3,)
    hi: Floats                     # (3,)
    grid: Grid | None
    scene: Scene | None
    style: Mapping[str, Any]

    def aspect(self) -> float:
        """Height / width of the 2D views' data area."""
        axes = (0, 2) if self.view == "top" else (0, 1)
        (x0, x1), (y0, y1) = limits(self.lo, self.hi, axes)
        return (y1 - y0) / (x1 - x0)
