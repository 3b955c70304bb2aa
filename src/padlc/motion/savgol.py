"""Savitzky-Golay filtering: a polynomial least-squares fit over a sliding window.

Written by hand, after ``scipy.signal.savgol_filter`` (whose ``mode="interp"`` it
follows): importing ``scipy.signal`` takes 0.6 s here, because it imports
``scipy.stats``, and a render needs one fixed-window linear filter from it -- a
quarter of the whole run of ``padlc render`` on the built-in library.  The filter
is linear with fixed weights for each window length, polynomial order and
derivative: the interior is one correlation with the fit's weights at the window's
centre (``scipy.ndimage.correlate1d``); the first and last half-windows take the
fit of the first and last whole window evaluated where they lie (scipy's "interp"
mode), as small matrix products.  The weights come from the pseudo-inverse of the
window's Vandermonde matrix, so the values agree with scipy's to round-off
(tests/test_savgol.py).

Glossary: ``w`` the window length (odd), ``m = w // 2``, ``p`` the polynomial order,
``d`` the derivative.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ..arrays import Floats


@functools.lru_cache(maxsize=32)
def _weights(w: int, p: int, d: int) -> tuple[Floats, Floats, Floats]:
    """``(w,)`` the centre's weights and ``(m, w)`` those of the first and the last
    ``m`` samples (each row: the ``d``-th derivative, per sample, of the order-``p``
    least-squares fit of a window of ``w`` unit-spaced samples)."""
    t = np.arange(w, dtype=np.float64)
    fit = np.linalg.pinv(np.vander(t, p + 1, increasing=True))       # (p + 1, w)
    powers = np.arange(p + 1)
    scale = np.array([math.perm(int(j), d) for j in powers], np.float64)   # j! / (j - d)!
    exps = np.maximum(powers - d, 0)

    def at(s: Floats) -> Floats:
        basis = scale * np.where(powers >= d, s[:, None] ** exps, 0.0)   # (len(s), p + 1)
        rows: Floats = basis @ fit
        return rows

    m = w // 2
    centre = at(np.array([float(m)]))[0]
    return centre, at(t[:m]), at(t[m + 1:])


def savgol(x: Floats, window: int, order: int, deriv: int = 0, delta: float = 1.0,
           axis: int = 0) -> Floats:
    """``x`` filtered along ``axis``: at each sample, the ``deriv``-th derivative (per
    ``delta`` units of spacing) of the order-``order`` least-squares polynomial over
    the ``window`` samples about it (odd, more than ``order``, at most the samples);
    within half a window of either end, of the polynomial over the first or last
    whole window (``scipy.signal.savgol_filter(..., mode="interp")``)."""
    if window % 2 != 1 or not order < window:
        raise ValueError(f"savgol: window {window} must be odd and more than order {order}")
    a = np.moveaxis(np.asarray(x, dtype=np.float64), axis, 0)
    n = a.shape[0]
    if n < window:
        raise ValueError(f"savgol: {n} samples, fewer than the window of {window}")
    from scipy.ndimage import correlate1d

    centre, first, last = _weights(window, order, deriv)
    out = correlate1d(a, centre, axis=0, mode="constant")
    m = window // 2
    flat = a.reshape(n, -1)
    out.reshape(n, -1)[:m] = first @ flat[:window]
    out.reshape(n, -1)[n - m:] = last @ flat[n - window:]
    if deriv:
        out /= delta ** deriv
    result: Floats = np.moveaxis(out, 0, axis)
    return result
