"""A subject's PCAL paths grouped by PADL statement: the unit that the synthesiser
renders (:mod:`padlc.motion.synth`) and the quality report measures
(:mod:`padlc.motion.stats`).

A *segment* is a run of consecutive paths of one subject with the same
``statement`` parameter and action, each starting on the frame after the one
before ends.  The planner writes a statement's paths that way, so on its
documents a segment is one statement; on a hand-written document without
``statement`` parameters, paths of one action run together into one segment
until a gap in time or another action.

Glossary: ``points: (k + 1, 3) float64`` the path knots (the first path's start,
then each path's end), ``knots: (k + 1,) float64`` the frame at which each knot is
reached.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..arrays import Floats, Points3
from ..pcal import Path


@dataclass(frozen=True, slots=True, eq=False)
class Segment:
    """One statement's paths (see the module notes)."""

    statement: int              # the paths' "statement" parameter; -1 if they have none
    action: str
    start_frame: int
    end_frame: int              # inclusive
    points: Points3             # (k + 1, 3) path knots
    knots: Floats               # (k + 1,) frames at which the knots are reached
    repeat: int                 # the "repeat" parameter of its first path (default 1)
    paths: tuple[Path, ...] = ()

    @property
    def moving(self) -> bool:
        """Whether any of its paths goes somewhere (start != end)."""
        return bool(np.any(np.abs(np.diff(self.points, axis=0)) > 1e-9))


def statement_of(p: Path) -> int:
    """The path's ``statement`` parameter as a whole number; -1 if it has none."""
    v = p.param("statement")
    if isinstance(v, (int, float)) and math.isfinite(v):
        return int(v)
    return -1


def segments_of(paths: Iterable[Path]) -> list[Segment]:
    """The segments of one subject's ``paths``, in time order."""
    groups: list[list[Path]] = []
    for p in sorted(paths, key=lambda p: p.start_frame):
        if groups:
            last = groups[-1][-1]
            if (statement_of(last), last.action) == (statement_of(p), p.action) \
                    and p.start_frame == last.end_frame + 1:
                groups[-1].append(p)
                continue
        groups.append([p])
    out = []
    for g in groups:
        pts = np.array([g[0].start] + [p.end for p in g], np.float64)
        # knot k is reached at the start frame of path k (the next path starts
        # where this one ends, one frame later); the last at the end frame
        knots = np.array([p.start_frame for p in g] + [g[-1].end_frame], np.float64)
        rep = g[0].param("repeat", 1.0)
        out.append(Segment(statement_of(g[0]), g[0].action, g[0].start_frame, g[-1].end_frame,
                           pts, knots, int(rep) if isinstance(rep, float) else 1, tuple(g)))
    return out


def continues(a: Segment, b: Segment) -> bool:
    """``b`` starts where ``a`` ended (x, z)."""
    return bool(np.hypot(*(b.points[0, [0, 2]] - a.points[-1, [0, 2]])) <= 1e-6)


def cuts(segs: list[Segment]) -> list[int]:
    """Start frames of the segments that start away from where the one before
    ended: the story's own cuts, where the character is moved, not walked."""
    return [b.start_frame for a, b in zip(segs, segs[1:], strict=False) if not continues(a, b)]
