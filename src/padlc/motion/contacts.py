"""Foot contact: which joints are feet, how fast they move, when they are planted.

Shared by the quality report (:mod:`padlc.motion.stats`) and the foot lock
(:mod:`padlc.motion.footlock`); the thresholds are :class:`padlc.config.MeasureConfig`.

- ``positions: (F, J, 3) float64`` world joint positions, +Y up, ground plane XZ.
- ``feet: (K,)`` joint indices; ``speed: (F, K) float64`` horizontal foot speeds,
  units/s; ``contact: (F, K) bool`` True where a foot is planted.
- ``height``: the character's standing height; thresholds are fractions of it.

:func:`hysteresis` is the rule that keeps contact decisions stable under
round-off (enter below one threshold, leave above a higher one); the quality
report's measures (:mod:`padlc.motion.measures`) decide every contact with it.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from ..arrays import Bools, Floats, Points3, Positions
from ..config import DEFAULT
from .savgol import savgol
from .skeleton import Skeleton, forward_kinematics

#: A foot is low enough for contact below this fraction of the height above the ground.
CONTACT_HEIGHT = DEFAULT.measure.contact_height
#: A foot is slow enough for contact below this many heights per second (horizontal).
CONTACT_SPEED = DEFAULT.measure.contact_speed
#: Seconds of the centred window in which the lowest foot height is the ground.
GROUND_WINDOW = DEFAULT.measure.ground_window
#: Seconds spanned by the window that foot velocities are fitted over (see foot_speeds).
SPEED_WINDOW = DEFAULT.measure.speed_window

_FOOT_WORDS = ("foot", "toe", "ankle")

# skeleton helpers ---------------------------------------------------------------

def rest_pose(skel: Skeleton) -> Points3:
    """``(J, 3)`` world joint positions with every rotation the identity."""
    rot = np.zeros((1, skel.size, 4))
    rot[..., 0] = 1.0
    pose: Points3 = forward_kinematics(skel, skel.offsets[None].copy(), rot)[0]
    return pose


def rest_height(skel: Skeleton) -> float:
    """Standing height of a skeleton: the vertical extent of its joints in the rest
    pose (End Sites left out; the CMU/Daz skeleton gives 149.0, ankle to eyes)."""
    if skel.size == 0:
        return 0.0
    y = rest_pose(skel)[:, 1]
    return float(y.max() - y.min())


@functools.lru_cache(maxsize=64)
def foot_joints(skel: Skeleton) -> tuple[int, ...]:
    """Sorted indices of the foot joints of ``skel`` (remembered per skeleton object:
    a render asks a hundred times).

    A joint is a foot when its name contains foot, toe or ankle (any case) and it
    is a leaf or all its children are feet too (so ``LeftFoot -> LeftToeBase``
    gives both, but ``FootRoll`` with a leg below it gives none).  Without any,
    the two lowest leaf joints of the rest pose.
    """
    n = skel.size
    children: list[list[int]] = [[] for _ in range(n)]
    for j, p in enumerate(skel.parents):
        if p >= 0:
            children[int(p)].append(j)
    named = [any(w in name.lower() for w in _FOOT_WORDS) for name in skel.names]
    foot = [False] * n
    for j in range(n - 1, -1, -1):          # children come after their parents
        foot[j] = named[j] and all(foot[c] for c in children[j])
    found = [j for j in range(n) if foot[j]]
    if found:
        return tuple(found)
    leaves = np.array([j for j in range(n) if not children[j]], dtype=np.int64)
    if leaves.size == 0:
        return ()
    y = rest_pose(skel)[leaves, 1]
    lowest = leaves[np.argsort(y, kind="stable")[:2]]
    return tuple(sorted(int(j) for j in lowest))


# per-frame measures -----------------------------------------------------------------

def foot_speeds(positions: Positions, feet: Sequence[int], fps: float,
                window_seconds: float = SPEED_WINDOW) -> Floats:
    """``(F, K)`` horizontal speed (units/s) of each foot at each frame.

    The velocity is the derivative of a Savitzky-Golay fit (quadratic) over a
    centred window spanning ``SPEED_WINDOW`` seconds (3 frames at 30 fps, 9 at
    120 fps): exact for feet that stand still or slide at a constant (or
    constantly changing) velocity, and it keeps the frame-to-frame jitter of
    120 fps capture from reading as sliding, so clips and renders at different
    frame rates compare fairly.
    """
    positions = np.asarray(positions, dtype=np.float64)
    f, k = positions.shape[0], len(feet)
    xz = positions[:, list(feet)][..., [0, 2]]              # (F, K, 2)
    if f < 2 or k == 0:
        return np.zeros((f, k))
    if f == 2:
        v = np.repeat(np.diff(xz, axis=0), 2, axis=0) * fps
    else:
        half = max(int(round(window_seconds * fps / 2)), 1)
        window = min(2 * half + 1, f if f % 2 else f - 1)
        v = savgol(xz, window, 2, deriv=1, delta=1.0 / fps, axis=0)
    speed: Floats = np.linalg.norm(v, axis=-1)
    return speed


def contacts(positions: Positions, feet: Sequence[int], fps: float, height: float,
             *, height_tol: float = CONTACT_HEIGHT, speed_tol: float = CONTACT_SPEED,
             ground_window: float = GROUND_WINDOW, speed_window: float = SPEED_WINDOW,
             band: float = 0.0) -> Bools:
    """``(F, K) bool``: where each foot of ``feet`` is planted.

    ``positions (F, J, 3)``; a foot is planted when it is less than
    ``height_tol * height`` above the ground (the lowest foot height within
    ``GROUND_WINDOW`` seconds) and its horizontal speed (:func:`foot_speeds`) is
    below ``speed_tol * height`` per second.  With ``band > 0`` the decision has
    hysteresis (:func:`hysteresis`): a foot plants below ``(1 - band)`` times
    both thresholds and lifts above ``(1 + band)`` times either, so that
    round-off cannot flip it (the built-in library's planted ankle sits exactly
    ``CONTACT_HEIGHT`` above its toe).
    """
    positions = np.asarray(positions, dtype=np.float64)
    f, k = positions.shape[0], len(feet)
    if f == 0 or k == 0:
        return np.zeros((f, k), bool)
    up, speed = lows_and_speeds(positions, feet, fps, ground_window, speed_window)
    if band <= 0:
        planted: Bools = (up < height_tol * height) & (speed < speed_tol * height)
        return planted
    lo, hi = 1.0 - band, 1.0 + band
    return hysteresis((up < lo * height_tol * height) & (speed < lo * speed_tol * height),
                      (up > hi * height_tol * height) | (speed > hi * speed_tol * height))


def lows_and_speeds(positions: Positions, feet: Sequence[int], fps: float,
                    ground_window: float = GROUND_WINDOW, speed_window: float = SPEED_WINDOW
                    ) -> tuple[Floats, Floats]:
    """``(F, K)`` each foot's height over the ground (the lowest foot height within
    ``ground_window`` seconds) and ``(F, K)`` its horizontal speed (:func:`foot_speeds`):
    what :func:`contacts` compares with its thresholds (``positions (F, J, 3)``, at
    least one frame and one foot)."""
    from scipy.ndimage import minimum_filter1d

    positions = np.asarray(positions, dtype=np.float64)
    y = positions[:, list(feet), 1]                         # (F, K)
    window = max(int(round(ground_window * fps)), 1)
    ground = minimum_filter1d(y.min(axis=1), size=window, mode="nearest")   # (F,)
    up: Floats = y - ground[:, None]
    return up, foot_speeds(positions, feet, fps, speed_window)


def hysteresis(enter: Bools, leave: Bools) -> Bools:
    """``(G, ...) bool``: a state switched on where ``enter`` and off where ``leave``
    (``enter`` wins where both hold), held in between; before the first decision
    it takes that decision's value.

    With ``enter`` = "below a low threshold" and ``leave`` = "above a higher
    one", a value wandering by round-off around either threshold cannot flip
    the state: it takes a move across the whole band.
    """
    enter = np.asarray(enter, bool)
    leave = np.asarray(leave, bool) & ~enter
    decided = enter | leave
    g = enter.shape[0]
    if g == 0:
        return enter.copy()
    idx = np.where(decided, np.arange(g).reshape((-1,) + (1,) * (enter.ndim - 1)), -1)
    last = np.maximum.accumulate(idx, axis=0)
    # before the first decision: that first decision
    first = np.where(decided.any(axis=0), np.argmax(decided, axis=0), 0)
    last = np.where(last < 0, first[None], last)
    state: Bools = np.take_along_axis(enter, last, axis=0)
    return state


def contact_skate(speed: Floats, contact: Bools) -> float:
    """Mean of ``speed (F, K)`` over the frames in ``contact (F, K)``; 0 without any."""
    return float(speed[contact].mean()) if contact.any() else 0.0


def skate(positions: Positions, feet: Sequence[int], fps: float, height: float) -> float:
    """Foot skate (units/s): the mean horizontal speed (:func:`foot_speeds`) of the
    feet over their contact frames (:func:`contacts`); 0 without contacts.
    ``positions (F, J, 3)``."""
    positions = np.asarray(positions, dtype=np.float64)
    return contact_skate(foot_speeds(positions, feet, fps), contacts(positions, feet, fps, height))
