"""The exact Euclidean distance transform of the grid's clearance, compiled with numba.

``scipy.ndimage.distance_transform_edt`` gave the clearance before: 93 ms on a
1024 x 1024 grid and 420 ms on a 2048 x 2048 one, plus 60 ms to import
``scipy.ndimage`` where nothing else needs it (a TOML scene).  This is
Felzenszwalb and Huttenlocher's two passes (2012): per column the distance
to the nearest feature cell, then per row the lower envelope of the parabolas
``(x - p)^2 + f(p)``.  Both compute the *exact* squared distance, an integer,
and its square root in float64, so the values are the same bits as scipy's
(``sqrt(dx*dx + dy*dy)``, the sum exact in float64 below 2^53).
"""

from __future__ import annotations

import numba
import numpy as np

from ..arrays import CellValues, Mask


@numba.njit(cache=True, nogil=True)
def _edt(free: Mask, out: CellValues) -> None:  # pragma: no cover
    h, w = free.shape
    far = (h + w) * (h + w)         # squared distance beyond any in the grid
    f = np.empty((h, w), np.int64)
    for c in range(w):              # per column: distance to the nearest feature, squared
        d = -1
        for r in range(h):
            if not free[r, c]:
                d = 0
            elif d >= 0:
                d += 1
            f[r, c] = d
        d = -1
        for r in range(h - 1, -1, -1):
            if not free[r, c]:
                d = 0
            elif d >= 0:
                d += 1
            if d >= 0 and (f[r, c] < 0 or d < f[r, c]):
                f[r, c] = d
        for r in range(h):
            f[r, c] = far if f[r, c] < 0 else f[r, c] * f[r, c]
    v = np.empty(w, np.int64)       # the envelope's parabolas ...
    z = np.empty(w + 1, np.float64)  # ... and where each one starts
    for r in range(h):
        k = 0
        v[0] = 0
        z[0] = -np.inf
        z[1] = np.inf
        for q in range(1, w):
            fq = f[r, q] + q * q
            while True:
                p = v[k]
                s = (fq - (f[r, p] + p * p)) / (2.0 * (q - p))
                if s > z[k]:
                    break
                k -= 1
            k += 1
            v[k] = q
            z[k] = s
            z[k + 1] = np.inf
        k = 0
        for q in range(w):
            while z[k + 1] < q:
                k += 1
            p = v[k]
            out[r, q] = np.sqrt(np.float64((q - p) * (q - p) + f[r, p]))


def distance_to_blocked(free: Mask) -> CellValues:
    """``(H, W) float64``: each cell's distance (in cells) to the nearest cell where
    ``free`` is False (0 there), as ``scipy.ndimage.distance_transform_edt(free)``.
    Every column must hold a False cell (padlc pads the grid with a blocked border)."""
    free = np.ascontiguousarray(free, np.bool_)
    if free.ndim != 2 or not (~free).any(axis=0).all():
        raise ValueError("every column needs a blocked cell")
    out = np.empty(free.shape, np.float64)
    _edt(free, out)
    return out
