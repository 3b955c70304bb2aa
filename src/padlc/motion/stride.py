"""Stride warping: a walk's steps as long as the body's travel needs.

The time warp plays a gait's clips within a band of their own pace (about
0.8-1.25x, :class:`padlc.config.RenderConfig`), so where the path goes slower
(starting, stopping) or faster than the clip at that rate, the clip's feet travel
a different distance per step than the body does: a planted foot slides, and the
foot lock has to hold it against a pose that walks off it, letting go late with a
jump.  As game engines do for locomotion (Unreal's "stride warping"), the feet are
moved toward or away from the hips along the body's forward axis by the ratio of
the body's travel to the clip's (:class:`padlc.motion.pieces.Piece`'s ``stride``),
and the legs reach them by the foot lock's two-bone IK: a planted foot then stands
still, a swinging foot makes a step of the body's length.  Sideways offsets, heights
and the feet's orientation stay as captured.

The time warp's other side effect is on the hips: played faster than captured, their
sway about the path swings faster too; :func:`sway_scale` keeps its speed as captured.
"""
from __future__ import annotations

import numpy as np

from ..arrays import Floats
from .contacts import foot_joints
from .footlock import ankles, below, leg_world, separate_chains, solve_leg
from .heading import smooth
from .skeleton import Motion

#: Frames whose stride ratio is within this of 1 are left as they are.
STILL = 1e-3
#: The stride ratio (:func:`stride_ratio`) is smoothed over this many seconds and never
#: shortens a step below STRIDE_MIN of the clip's.
STRIDE_SECONDS = 0.2
STRIDE_MIN = 0.2


def stride_ratio(body: Floats, clip: Floats, fps: float, top: float) -> Floats:
    """(n,) the body's travel per frame ``body (n,)`` over the played clip's ``clip
    (n,)`` (any one unit), each smoothed over STRIDE_SECONDS at ``fps``, bounded by
    STRIDE_MIN and ``top``; 1 where the clip hardly moves."""
    k = max(int(round(STRIDE_SECONDS * fps)), 1)
    b, c = smooth(np.asarray(body, np.float64), k), smooth(np.asarray(clip, np.float64), k)
    ok = c > 1e-9
    ratio: Floats = np.clip(np.where(ok, b / np.where(ok, c, 1.0), 1.0), STRIDE_MIN,
                            max(top, 1.0))
    return ratio


def warp_strides(motion: Motion, stride: Floats, head: Floats,
                 weights: dict[int, Floats] | None = None) -> Motion:
    """``motion`` with each leg's ankle moved, per frame, to ``stride (T,)`` times its
    forward offset from the root (along the heading ``head (T,)``, radians: forward
    is (sin, 0, cos)), reached by the leg's IK; frames with a ratio of 1 untouched.
    ``weights``: ankle -> (T,), raised (in place) to ``min(|1 - stride|, 1)`` where the
    leg was changed, as the foot lock marks its legs for the provenance."""
    idx = np.flatnonzero(np.abs(stride - 1.0) > STILL)
    legs = ankles(motion)
    if not len(idx) or not legs:
        return motion
    if weights is not None:
        for a in legs:
            w = weights.setdefault(a, np.zeros(motion.frames))
            w[idx] = np.maximum(w[idx], np.minimum(np.abs(stride[idx] - 1.0), 1.0))
    skel = motion.skeleton
    rot = motion.rot.copy()
    feet = foot_joints(skel)
    fwd = np.stack([np.sin(head[idx]), np.zeros(len(idx)), np.cos(head[idx])], -1)   # (n, 3)
    wq, wp = leg_world(motion)     # (the legs are all the IK reads)
    separate = separate_chains(skel, legs)      # (then one leg's IK moves no other)
    for a in legs:
        k = int(skel.parents[a])
        h = int(skel.parents[k])
        if not separate:
            wq, wp = leg_world(Motion(skel, motion.fps, motion.trans, rot))
        rel = wp[idx, a] - wp[idx, 0]
        ahead = np.sum(rel * fwd, axis=1)                                   # (n,)
        target = wp[idx, a] + ((stride[idx] - 1.0) * ahead)[:, None] * fwd
        toes = [f for f in feet if f != a and below(skel, f, a)]
        solve_leg(skel, rot, wq[idx], wp[idx], idx, h, k, a, target,
                  np.zeros(len(idx)), toes[0] if toes else -1)
    return Motion(skel, motion.fps, motion.trans.copy(), rot)


def sway_scale(rates: Floats, fps: float) -> Floats:
    """(n,) the factor on the root's sway (its offset from the smoothed path) of frames
    played at ``rates (n,)`` times the clip's own pace: ``1 / rate`` above 1, 1 below,
    its steps smoothed over 0.2 s.  A time warp of ``r`` multiplies the sway's velocity
    by ``r`` and its acceleration by ``r²``: the built-in walk's surge, 2.7 heights/s²
    as captured, read 4.2 at 1.25x and, with the path's own slowing, 4.8 -- past 1.5 x
    the clips' 99th percentile (bench/quality.py).  Scaled so, the sway moves at its
    captured speed (its acceleration grows as ``r``, not ``r²``); it is a few
    hundredths of a height.  (``1 / r²`` passed two more rows' acceleration on the
    matrix, but the planted feet, pinned where the body's sway no longer carries them,
    caught up at the lock's release: pops rose on four rows, 0.95 -> 1.10 x the bar on
    the built-in brisk walk.)"""
    from scipy.ndimage import uniform_filter1d

    f = 1.0 / np.maximum(rates, 1.0)
    out: Floats = uniform_filter1d(f, 2 * max(int(round(0.1 * fps)), 1) + 1, mode="nearest")
    return out
