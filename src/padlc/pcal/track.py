"""A subject's position at every frame, read from its PCAL paths as the PCAL
specification says (one reading for the planner, the renderer's report, the
measures and the plots)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ..arrays import Bools, Points3
from .model import Path


def positions(paths: Iterable[Path], frames: int) -> tuple[Points3, Bools]:
    """``(F, 3)`` the PCAL position of a subject at each frame, and ``(F,) bool``
    whether a path covers that frame.

    As the PCAL specification says: the subject is at a path's ``start`` at its
    start frame and moves at constant speed to its ``end``, which it reaches at
    its end frame -- or, when the next path of the same statement and action
    starts there on the next frame (the runs of one walk), as that path starts:
    it walks through, never stopping for a frame at a knot.  Frames no path covers hold the position of the last path
    before (the first path's start before any path): the plan says nothing there,
    and they are left out of the position error.
    """
    pos = np.zeros((frames, 3))
    covered = np.zeros(frames, bool)
    known = np.full(frames, -1, np.int64)           # frame whose position a frame holds
    ordered = sorted(paths, key=lambda p: p.start_frame)
    for k, p in enumerate(ordered):
        a, b = max(p.start_frame, 0), min(p.end_frame, frames - 1)
        if b < a:
            continue
        f = np.arange(a, b + 1, dtype=np.float64)
        nxt = ordered[k + 1] if k + 1 < len(ordered) else None
        through = (nxt is not None and nxt.start_frame == p.end_frame + 1
                   and tuple(nxt.start) == tuple(p.end) and nxt.action == p.action
                   and nxt.param("statement") == p.param("statement"))
        span = p.end_frame - p.start_frame + (1 if through else 0)
        t = (f - p.start_frame) / span if span > 0 else np.ones_like(f)
        s, e = np.asarray(p.start, np.float64), np.asarray(p.end, np.float64)
        pos[a:b + 1] = s[None] + t[:, None] * (e - s)[None]
        covered[a:b + 1] = True
    if frames and covered.any():
        idx = np.where(covered, np.arange(frames), -1)
        known = np.maximum.accumulate(idx)
        first = int(np.argmax(covered))
        known[known < 0] = first
        pos = pos[known]
    return pos, covered
