"""Frame-to-frame measures of a motion: how far the joints move each step, and how
much of that the root's travel does not explain (a pop).  Used by the quality
report (:mod:`padlc.motion.stats`) on a rendering and on the source clips it is
compared with.

Glossary: ``positions: (F, J, 3) float64`` world joint positions, +Y up; a
*step* is the move from frame ``f`` to ``f + 1``, so per-step arrays are
``(F - 1,)``, step ``k`` joining frames ``k`` and ``k + 1``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..arrays import Floats, Positions
from ..config import DEFAULT
from .database import standing_height
from .measures import resample
from .skeleton import Motion

#: Steps on each side of a step whose median is the root's steady travel
#: (and of a transition, in the report): :class:`padlc.config.MeasureConfig`'s default.
SEAM_FRAMES = DEFAULT.measure.seam_frames


def frame_steps(positions: Positions) -> Floats:
    """``(F - 1,)``: the largest 3-D joint displacement of each step (units)."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.shape[0] < 2 or positions.shape[1] == 0:
        return np.zeros(max(positions.shape[0] - 1, 0))
    steps: Floats = np.linalg.norm(np.diff(positions, axis=0), axis=-1).max(axis=1)
    return steps


def joint_jumps(positions: Positions, cuts: Sequence[int] = ()) -> Floats:
    """``(F - 1,)``: the largest 3-D joint displacement of each step beyond what the
    root's travel explains (units).

    The root's *steady* travel at step ``k``: across the floor, the median (x and z
    apart) of its steps over the ``2 * SEAM_FRAMES + 1`` steps centred on ``k``; up,
    its mean rise per step over them.  Each joint's step less that travel is its
    jump.  A body carried along at any speed, up a slope as on the flat, scores its
    own limb motion only (counting the climb, a run up the shared truck town's 1 m
    bank scored 1.6 x its clips' 99th percentile in three frames of steady
    climbing), while a pop of any joint, the root included (a teleport of one or two
    frames is outvoted by its neighbours), scores in full (a jump up or down of the
    whole body, less the share of it the mean takes: 1 / (2 * SEAM_FRAMES + 1), more
    within SEAM_FRAMES of either end, where the window is cut short).  ``cuts``: steps ``k`` (frame ``k`` to ``k + 1``) where the story
    itself moves the character (a PADL cut); there the root's own step is taken as
    its travel, so only the pose change counts.
    """
    from scipy.ndimage import median_filter

    positions = np.asarray(positions, dtype=np.float64)
    f = positions.shape[0]
    if f < 2 or positions.shape[1] == 0:
        return np.zeros(max(f - 1, 0))
    d = np.diff(positions, axis=0)                           # (F - 1, J, 3)
    travel = np.zeros((f - 1, 3))
    travel[:, [0, 2]] = median_filter(d[:, 0][:, [0, 2]], size=(2 * SEAM_FRAMES + 1, 1),
                                      mode="nearest")
    # (the climb, as the mean rise per step over those steps: a root bobbing in step
    # averages out, where the median of its alternating rises and falls is one of them;
    # a cut's own rise is left out of its neighbours')
    rise = d[:, 0, 1].copy()
    counted = np.ones(f - 1)
    inside = [k for k in cuts if 0 <= k < f - 1]
    rise[inside], counted[inside] = 0.0, 0.0
    climbed = np.r_[0.0, np.cumsum(rise)]                    # (F,)
    steps = np.r_[0.0, np.cumsum(counted)]
    at = np.arange(f - 1)
    lo, hi = np.maximum(at - SEAM_FRAMES, 0), np.minimum(at + 1 + SEAM_FRAMES, f - 1)
    travel[:, 1] = (climbed[hi] - climbed[lo]) / np.maximum(steps[hi] - steps[lo], 1.0)
    for k in cuts:
        if 0 <= k < f - 1:
            travel[k] = d[k, 0]
    jumps: Floats = np.linalg.norm(d - travel[:, None, :], axis=-1).max(axis=1)
    return jumps


def clip_steps(reference: Sequence[Motion], height: float, fps: float) -> Floats:
    """Frame steps (units) of the clips ``reference``, each scaled from its
    its standing height (End Sites included, as the renderer scales) to ``height``
    and resampled to ``fps``; concatenated.

    Pass clips without their T-pose lead-in (CMU: drop the first 5 frames): its
    steps are far above anything in a take and move the 99th percentile.
    """
    return clip_measures(reference, height, fps)[0]


def clip_jumps(reference: Sequence[Motion], height: float, fps: float) -> Floats:
    """:func:`joint_jumps` of the clips ``reference``, scaled and resampled as
    :func:`clip_steps` does; concatenated."""
    return clip_measures(reference, height, fps)[1]


def clip_measures(reference: Sequence[Motion], height: float, fps: float,
                  clip_height: float | None = None) -> tuple[Floats, Floats]:
    """:func:`clip_steps` and :func:`clip_jumps` (one forward kinematics per clip);
    ``clip_height``: the database's measured standing height, the renderer's
    scaling reference (without it, the rest pose's)."""
    steps, jumps = [np.zeros(0)], [np.zeros(0)]
    for clip in reference:
        h = clip_height if clip_height else standing_height(clip.skeleton)
        scale = height / h if h > 0 else 1.0
        pos = resample(clip.positions() * scale, clip.fps, fps)
        steps.append(frame_steps(pos))
        jumps.append(joint_jumps(pos))
    return np.concatenate(steps), np.concatenate(jumps)
