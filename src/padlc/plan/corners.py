"""Rounded corners: the walked line turns along arcs, not at points.

A corrected path is a polyline whose corners are turns on the spot: walked as
written, the body's velocity changes direction within one frame (a 90-degree
corner at walking pace is about 30 heights/s² for that frame).  People round
corners.  :func:`fillet` replaces each corner by a circular arc tangent to
both runs (radius ``PlanConfig.corner_radius`` heights, smaller where the runs
are short), cut into chords of at most ``MAX_STEP`` degrees, and keeps an arc
only where every point of it still holds the MIN pose (the arc cuts the
inside of the corner; where that is too close to an obstacle, the radius is
halved, up to three times, then the corner stays sharp).  Where the runs are too
short for an arc of a quarter of the radius, the corner stays too.  The timing stage
(:mod:`padlc.plan.timing`) then slows the walk on the arcs, as people do.

Glossary: ``poly (k, 2)`` world (x, z) points; ``fits(points (n, 2)) -> (n,)
bool`` whether each point holds the MIN pose.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..arrays import Bools, Points2

MAX_STEP = 15.0             # degrees of arc per chord
MIN_TURN = 2.0              # corners deflecting less than this (degrees) stay
MIN_RADIUS = 0.25           # an arc smaller than this share of the radius asked stays a corner


def fillet(poly: Points2, radius: float, fits: Callable[[Points2], Bools],
           min_chord: float = 0.0,
           chord_ok: Callable[[Points2, Points2], bool] | None = None) -> Points2:
    """``poly`` with its corners rounded (see the module notes); no chord of an arc
    is shorter than ``min_chord`` (the planner passes 0: the timing walks through an
    arc's vertices, sampling it on whole frames, :func:`padlc.plan.timing.natural_timing`;
    when every vertex was a knot on its own rounded frame, chords of a couple of frames
    kept the speed between knots from jumping with the rounding).
    ``chord_ok(a, b)``: whether the straight chord a -> b (what PCAL walks) keeps
    the MIN pose clear all along, every cell it crosses (points alone can miss a
    chord clipping the corner of a wall)."""
    if len(poly) < 3 or radius <= 0:
        return poly
    out = [poly[0]]
    prev_t = 0.0                        # tangent length taken from the run before
    for i in range(1, len(poly) - 1):
        a, p, b = poly[i - 1], poly[i], poly[i + 1]
        d_in, d_out = p - a, b - p
        l_in, l_out = float(np.hypot(*d_in)), float(np.hypot(*d_out))
        if l_in < 1e-9 or l_out < 1e-9:
            out.append(p)
            continue
        u, v = d_in / l_in, d_out / l_out
        turn = math.atan2(u[0] * v[1] - u[1] * v[0], float(np.dot(u, v)))   # signed
        phi = abs(turn)
        if math.degrees(phi) < MIN_TURN or phi > math.radians(179):
            out.append(p)
            prev_t = 0.0
            continue
        tan_half = math.tan(phi / 2)
        # runs shared with neighbouring arcs: at most 45% of each for this one
        r = min(radius, 0.45 * (l_in - prev_t) / tan_half, 0.45 * l_out / tan_half)
        arc = None
        for _ in range(4):
            if r < MIN_RADIUS * radius:      # a tiny arc: many one-frame runs for nothing
                break
            cand = _arc(p, u, v, turn, r, min_chord)
            if bool(np.all(fits(cand))) and (chord_ok is None or all(
                    chord_ok(q0, q1) for q0, q1 in zip(cand[:-1], cand[1:], strict=True))):
                arc = cand
                break
            r /= 2
        if arc is None:
            out.append(p)
            prev_t = 0.0
        else:
            out.extend(arc)
            prev_t = r * tan_half
    out.append(poly[-1])
    return np.asarray(out, np.float64)


def sharp_corners(before: Points2, after: Points2) -> Points2:
    """``(n, 2)``: the corners of ``before`` that :func:`fillet` left sharp in
    ``after`` (a rounded corner's point is gone, replaced by its arc), turning by at
    least ``MIN_TURN`` degrees."""
    if len(before) < 3:
        return np.zeros((0, 2))
    d = np.diff(before, axis=0)
    ang = np.arctan2(d[:, 1], d[:, 0])
    turn = np.degrees(np.abs((np.diff(ang) + np.pi) % (2 * np.pi) - np.pi))
    inner = before[1:-1][turn >= MIN_TURN]
    if not len(inner) or not len(after):
        return np.zeros((0, 2))
    gap = np.min(np.linalg.norm(inner[:, None] - after[None], axis=2), axis=1)
    kept: Points2 = inner[gap <= 1e-9 * max(float(np.abs(before).max()), 1.0)]
    return kept


def _arc(p: Points2, u: Points2, v: Points2, turn: float, r: float,
         min_chord: float = 0.0) -> Points2:
    """The arc of radius ``r`` tangent to the run arriving along ``u`` and leaving
    along ``v`` at corner ``p``: its points from tangent to tangent, ``(n, 2)``."""
    phi = abs(turn)
    t = r * math.tan(phi / 2)
    start = p - t * u
    side = 1.0 if turn > 0 else -1.0                 # turn left: centre on the left
    normal = side * np.array([-u[1], u[0]])
    centre = start + r * normal
    n = max(int(math.ceil(math.degrees(phi) / MAX_STEP)), 1)
    if min_chord > 0:
        n = max(min(n, int(r * phi // min_chord)), 1)
    a0 = math.atan2(start[1] - centre[1], start[0] - centre[0])
    angles = a0 + side * phi * np.arange(n + 1) / n
    pts: Points2 = np.stack([centre[0] + r * np.cos(angles),
                             centre[1] + r * np.sin(angles)], axis=1)
    return pts
