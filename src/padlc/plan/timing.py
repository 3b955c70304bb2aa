"""Spreading a statement's frames along its path by arc length.

The subject is at a run's start point at the run's start frame and at its end
point at the run's end frame; consecutive runs take consecutive frames.  Frame
counts are proportional to the runs' lengths (largest remainder, at least one
frame each), so the speed is even along the whole statement.
"""

from __future__ import annotations

import numpy as np

from ..arrays import Points2


class FrameError(ValueError):
    pass


def spread_frames(polyline: Points2, start: int, end: int) -> list[tuple[int, int]]:
    """``polyline (k, 2)``, k >= 2 -> k - 1 inclusive (start, end) frame ranges."""
    seg = np.hypot(*np.diff(polyline, axis=0).T)
    n = len(seg)
    total = end - start + 1
    if total < n:
        raise FrameError(f"{total} frame{'s are' if total != 1 else ' is'} too few for a "
                         f"path of {n} straight runs: it needs at least {n}")
    length = float(seg.sum())
    share = seg / length * total if length > 0 else np.full(n, total / n)
    counts = np.maximum(np.floor(share).astype(np.int64), 1)
    while counts.sum() > total:              # the minimum of 1 overshot: take from the largest
        counts[int(np.argmax(counts))] -= 1
    rest = total - int(counts.sum())
    if rest > 0:                             # largest remainders first; ties to the earlier run
        order = np.lexsort((np.arange(n), -(share - np.floor(share))))
        for i in order[:rest]:
            counts[i] += 1
    out = []
    f = start
    for c in counts:
        out.append((f, f + int(c) - 1))
        f += int(c)
    return out
