"""The honest measures of a motion: what an independent reader of the BVH and the
PCAL would measure (issue 13, "the report, honest").

Nothing here uses the synthesiser's own timing or contacts: the plan's position
at each frame comes from the PCAL points and frame numbers as the PCAL
specification defines them (:func:`plan_track`), the floor is the PCAL's ground
height, and every foot measure is taken on 30 fps samples (:func:`resample`) so
that a 120 fps source clip and a 30 fps render are measured alike.  The same
functions measure the source clips (:func:`source_figures`), so the report can
say "render X against sources Y".

Glossary (units are the scene's; ``H`` the character's height):

- ``F`` frames at the motion's fps; ``G`` samples at ``SAMPLE_FPS`` (30).
- ``positions: (F, J, 3) float64`` world joint positions, +Y up.
- ``points: (F, P, 3) float64`` world *foot points*: the foot joints
  (:func:`padlc.motion.contacts.foot_joints`, ankles and toes) and the End
  Sites below them (toe tips); ``legs: (P,) int64`` the leg of each point
  (0, 1, ...: foot joints on one chain share a leg).
- ``floor: (F,) float64`` the floor height under the character at each frame.
- ``height: (F, P) float64`` foot point heights above the floor.
- ``contact: (G, P) bool`` ground contact of each point (hysteresis,
  :func:`hysteresis`); ``stance: (G, L) bool`` a leg standing (low and slow).
- a *step* joins sample ``k`` and ``k + 1``: per-step arrays are ``(G - 1,)``.

Definitions (thresholds: :class:`padlc.config.MeasureConfig`, fractions of ``H``):

- *position error*: the horizontal distance of the root joint from the PCAL's
  position at the same frame.
- *skating ratio*: the fraction of steps in which some ankle or toe joint (the
  foot joints; End Sites left out: a toe tip clears the floor by less than
  ``skate_height`` in every swing) in ground contact (below ``skate_height``
  above the floor at both samples, with hysteresis) slides more than
  ``skate_distance`` horizontally in that 1/30 s; no speed cap (the standard
  foot skating ratio of trajectory-controlled motion synthesis).
- the floor is the PCAL's ground height at each frame for a rendering (with the
  planner's grid, the scene's ground under each foot point: on a slope the
  uphill foot stands above the ground under the body, the downhill one below),
  and a source clip's own lowest foot point (End Sites included) for a source clip.
- *floor*: the lowest foot point less the floor, per frame; its minimum and the
  frames below ``-floor_tolerance``.
- *planted height*: the height of a standing leg's lowest point above the floor.
- *cadence*: foot strikes (onsets of a leg's stance) per second.
- *frozen frames*: frames in runs longer than ``frozen_seconds`` in which the
  pose (every joint relative to the root) does not change by ``frozen_tolerance``.
- *root acceleration*: the norm of the root joint's 3-D acceleration on the
  30 fps samples (a quadratic Savitzky-Golay fit over ``accel_window`` seconds).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from ..arrays import Bools, Floats, Ints, Positions
from ..config import DEFAULT, MeasureConfig
from ..pcal import Path
from ..pcal.track import positions as track_positions
from .contacts import hysteresis as hysteresis  # re-exported: the contact rule
from .database import ClipDatabase, standing_height
from .floor import Terrain
from .savgol import savgol
from .segments import segments_of
from .skeleton import Motion, Skeleton, qrot, qslerp, world_transforms

#: The rate every foot and acceleration measure is taken at (frames per second).
SAMPLE_FPS = 30.0


# the plan ------------------------------------------------------------------------

plan_track = track_positions          # PCAL's own reading (padlc.pcal.track)


# foot points ---------------------------------------------------------------------

def legs_of(skel: Skeleton, feet: Sequence[int]) -> Ints:
    """``(K,) int64``: the leg of each foot joint: joints on one chain (one an
    ancestor of the other) share a leg, numbered in order of first appearance."""
    feet = [int(j) for j in feet]
    top: dict[int, int] = {}
    for j in feet:
        a, root = j, j
        while a >= 0:
            if a in feet:
                root = a
            a = int(skel.parents[a])
        top[j] = root
    order: dict[int, int] = {}
    for j in feet:
        order.setdefault(top[j], len(order))
    return np.array([order[top[j]] for j in feet], np.int64)


def foot_points(motion: Motion, feet: Sequence[int]) -> tuple[Positions, Ints]:
    """``(F, P, 3)`` world positions of the foot joints ``feet`` (the first ``K``
    points) and of their End Sites (toe tips), and ``(P,)`` each point's leg
    (:func:`legs_of`)."""
    skel = motion.skeleton
    feet = [int(j) for j in feet]
    legs = legs_of(skel, feet)
    if not feet:
        return np.zeros((motion.frames, 0, 3)), np.zeros(0, np.int64)
    wq, wp = world_transforms(skel, motion.trans, motion.rot)
    pts = [wp[:, feet]]
    leg_ids = list(legs)
    for k, j in enumerate(feet):
        e = skel.end_sites[j]
        if e is not None:
            pts.append((wp[:, j] + qrot(wq[:, j], np.asarray(e, np.float64)))[:, None])
            leg_ids.append(legs[k])
    return np.concatenate(pts, axis=1), np.array(leg_ids, np.int64)


def resample(x: Floats, fps_from: float, fps_to: float = SAMPLE_FPS) -> Floats:
    """``(F, ...)`` samples at ``fps_from`` -> ``(G, ...)`` at ``fps_to``, linearly
    interpolated, from the first frame to the last whole sample before the end."""
    x = np.asarray(x, np.float64)
    f = x.shape[0]
    if f < 2 or abs(fps_from - fps_to) <= 1e-9 * fps_to:
        return x
    duration = (f - 1) / fps_from
    t = np.arange(int(math.floor(duration * fps_to + 1e-9)) + 1) * (fps_from / fps_to)
    i = np.minimum(np.floor(t).astype(np.int64), f - 2)
    w = (t - i).reshape((-1,) + (1,) * (x.ndim - 1))
    out: Floats = (1.0 - w) * x[i] + w * x[i + 1]
    return out


def sample_frames(samples: int, fps: float) -> Ints:
    """``(G,)``: the frame (at ``fps``) each 30 fps sample falls in (rounded down)."""
    frames: Ints = np.floor(np.arange(samples) * (fps / SAMPLE_FPS) + 1e-9).astype(np.int64)
    return frames


# contact ---------------------------------------------------------------------------

def ground_contact(height: Floats, body: float, config: MeasureConfig = DEFAULT.measure
                   ) -> Bools:
    """``(G, P) bool``: foot points in ground contact: entering below
    ``skate_height * body`` above the floor, leaving above
    ``(skate_height + contact_band) * body``."""
    lo = config.skate_height * body
    hi = (config.skate_height + config.contact_band) * body
    return hysteresis(height < lo, height > hi)


def _per_point(floor: Floats) -> Floats:
    """A floor of ``(G,)`` (one height a sample) or ``(G, P)`` (one under each point),
    to subtract from ``(G, P)`` heights."""
    floor = np.asarray(floor, np.float64)
    out: Floats = floor if floor.ndim == 2 else floor[:, None]
    return out


def skating_steps(points: Positions, floor: Floats, body: float,
                  config: MeasureConfig = DEFAULT.measure) -> Bools:
    """``(G - 1,) bool``: the steps (30 fps samples ``points (G, P, 3)``, ``floor
    (G,)``) in which some foot point in contact at both ends slides horizontally
    more than ``skate_distance * body``."""
    g = points.shape[0]
    if g < 2 or points.shape[1] == 0:
        return np.zeros(max(g - 1, 0), bool)
    contact = ground_contact(points[..., 1] - _per_point(floor), body, config)   # (G, P)
    both = contact[1:] & contact[:-1]
    slide = np.linalg.norm(np.diff(points[..., [0, 2]], axis=0), axis=-1)      # (G - 1, P)
    skating: Bools = np.any(both & (slide > config.skate_distance * body), axis=1)
    return skating


def stance(points: Positions, legs: Ints, floor: Floats, body: float,
           config: MeasureConfig = DEFAULT.measure) -> Bools:
    """``(G, L) bool``: where each leg stands (30 fps samples): its lowest point
    in ground contact (:func:`ground_contact`) and its points' mean horizontal
    speed (central differences) below ``stance_speed * body`` per second, with
    hysteresis (leaving above ``stance_speed_leave * body``); stances shorter
    than ``min_stance`` seconds, and swings shorter than it, are dropped."""
    g = points.shape[0]
    n_legs = int(legs.max()) + 1 if legs.size else 0
    out = np.zeros((g, n_legs), bool)
    if g < 3:
        return out
    xz = points[..., [0, 2]]
    v = np.gradient(xz, 1.0 / SAMPLE_FPS, axis=0)                               # (G, P, 2)
    sp = np.linalg.norm(v, axis=-1)                                            # (G, P)
    under = np.broadcast_to(_per_point(floor), points.shape[:2])                 # (G, P)
    low = np.stack([(points[:, legs == k, 1] - under[:, legs == k]).min(axis=1)
                    for k in range(n_legs)], axis=1)                           # (G, L)
    speed = np.stack([sp[:, legs == k].mean(axis=1) for k in range(n_legs)], axis=1)
    down = ground_contact(low, body, config)
    slow = hysteresis(speed < config.stance_speed * body,
                      speed > config.stance_speed_leave * body)
    out = down & slow
    keep = max(int(round(config.min_stance * SAMPLE_FPS)), 1)
    for k in range(n_legs):
        out[:, k] = _drop_short(_drop_short(out[:, k], keep, True), keep, False)
    return out


def runs(mask: Bools, value: bool) -> list[tuple[int, int]]:
    """Half-open runs ``[a, b)`` of ``value`` in ``mask (G,)``."""
    m = np.concatenate([[0], (mask == value).astype(np.int8), [0]])
    d = np.diff(m)
    starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]


def _drop_short(mask: Bools, keep: int, value: bool) -> Bools:
    """``mask`` with inner runs of ``value`` shorter than ``keep`` flipped."""
    out = mask.copy()
    n = mask.shape[0]
    for a, b in runs(mask, value):
        if b - a < keep and a > 0 and b < n:
            out[a:b] = not value
    return out


def strikes(stand: Bools, gap: int = 1) -> Ints:
    """``(S,)`` the samples where a foot strikes, from ``stand (G, L)``: a leg's
    stance begins, the last strike was another leg's (a leg that lifts and lands
    again before the other has struck is shuffling within one step, not taking
    two), and at least ``gap`` samples after it (feet landing together, as from
    a jump, are one strike); a stance under way at sample 0 is no strike."""
    if stand.shape[0] < 2:
        return np.zeros(0, np.int64)
    on = stand[1:] & ~stand[:-1]                                               # (G - 1, L)
    at, leg = np.nonzero(on)
    kept: list[int] = []
    last = -1
    for k in np.argsort(at, kind="stable"):
        t = int(at[k]) + 1
        if kept and t - kept[-1] < gap:
            last = -1                       # landed together: either leg strikes next
        elif int(leg[k]) != last:
            kept.append(t)
            last = int(leg[k])
    return np.array(kept, np.int64)


def cadence_of(strike_at: Ints, samples: int | None = None) -> float:
    """Foot strikes per second from the sorted samples ``strike_at (S,)`` (30 fps):
    ``(S - 1)`` over the time from the first strike to the last, so that a clip's
    length does not bias it; with fewer than two strikes, ``S`` over the
    ``samples``' duration (0 without ``samples``)."""
    n = strike_at.shape[0]
    if n >= 2 and strike_at[-1] > strike_at[0]:
        return float((n - 1) * SAMPLE_FPS / (strike_at[-1] - strike_at[0]))
    if samples is not None and samples > 1:
        return float(n * SAMPLE_FPS / (samples - 1))
    return 0.0


# the pose --------------------------------------------------------------------------

def frozen_frames(positions: Positions, fps: float, body: float,
                  config: MeasureConfig = DEFAULT.measure) -> Bools:
    """``(F,) bool``: frames in runs of more than ``frozen_seconds * fps`` frames
    whose pose (each joint less the root, ``positions (F, J, 3)``) moves less than
    ``frozen_tolerance * body`` from frame to frame."""
    f = positions.shape[0]
    out = np.zeros(f, bool)
    if f < 2 or positions.shape[1] < 2:
        return out
    rel = positions[:, 1:] - positions[:, :1]
    still = np.linalg.norm(np.diff(rel, axis=0), axis=-1).max(axis=1) \
        < config.frozen_tolerance * body                                       # (F - 1,)
    longest = max(int(round(config.frozen_seconds * fps)), 1)
    for a, b in runs(still, True):            # steps a..b-1 still: frames a..b identical
        if b - a + 1 > longest:
            out[a:b + 1] = True
    return out


def root_acceleration(root: Positions, fps: float, config: MeasureConfig = DEFAULT.measure
                      ) -> Floats:
    """``(G,)`` the root's acceleration (units/s², 3-D norm) on 30 fps samples of
    ``root (F, 3)``: the second derivative of a quadratic Savitzky-Golay fit over
    ``accel_window`` seconds."""
    r = resample(root, fps)
    g = r.shape[0]
    half = max(int(round(config.accel_window * SAMPLE_FPS / 2)), 1)
    window = 2 * half + 1
    if g < window:
        return np.zeros(g)
    a = savgol(r, window, 2, deriv=2, delta=1.0 / SAMPLE_FPS, axis=0)
    acc: Floats = np.linalg.norm(a, axis=-1)
    return acc


# one motion, all measures ------------------------------------------------------------

@dataclass(frozen=True, slots=True, eq=False)
class Track:
    """The per-frame and per-sample measures of one motion (see the module notes)."""

    fps: float
    body: float
    lowest: Floats          # (F,) lowest foot point less the floor
    frozen: Bools           # (F,)
    frame_of: Ints          # (G,) the frame of each 30 fps sample
    skating: Bools          # (G - 1,)
    stand: Bools            # (G, L)
    planted: Floats         # (G, L) a standing leg's lowest point above the floor; nan: not
    strike_at: Ints         # (S,) samples where a stance begins
    accel: Floats           # (G,) root acceleration, units/s²


def track(motion: Motion, feet: Sequence[int], body: float,
          floor: Floats | float | Terrain = 0.0, config: MeasureConfig = DEFAULT.measure,
          positions: Positions | None = None) -> Track:
    """All the measures of ``motion`` (``body``: the character's height; ``floor``:
    ``(F,)`` or one height, or the :class:`~padlc.motion.floor.Terrain`, read under
    each foot point;
    ``positions``: its joint positions, if known)."""
    pos = motion.positions() if positions is None else positions
    f = pos.shape[0]
    pts, legs = foot_points(motion, feet)
    if isinstance(floor, Terrain):
        fl = floor.under(pts)                                                  # (F, P)
        lowest = (pts[..., 1] - fl).min(axis=1) if pts.shape[1] else np.zeros(f)
    else:
        fl = np.broadcast_to(np.asarray(floor, np.float64), (f,)).copy()
        lowest = pts[..., 1].min(axis=1) - fl if pts.shape[1] else np.zeros(f)
    p30 = resample(pts, motion.fps)
    f30 = resample(fl, motion.fps)
    g = p30.shape[0]
    stand = stance(p30, legs, f30, body, config)
    keep = max(int(round(config.min_stance * SAMPLE_FPS)), 1)
    joints = p30[:, :len(feet)]             # skating: on the ankle and toe joints
    n_legs = stand.shape[1]
    planted = np.full((g, n_legs), np.nan)
    for k in range(n_legs):
        low = (p30[:, legs == k, 1] - _per_point(f30)[:, legs == k]).min(axis=1) \
            if f30.ndim == 2 else p30[:, legs == k, 1].min(axis=1) - f30
        planted[stand[:, k], k] = low[stand[:, k]]
    root = pos[:, 0] if pos.shape[1] else np.zeros((f, 3))
    return Track(fps=motion.fps, body=body, lowest=lowest,
                 frozen=frozen_frames(pos, motion.fps, body, config),
                 frame_of=sample_frames(g, motion.fps),
                 skating=skating_steps(joints, f30[:, :len(feet)] if f30.ndim == 2 else f30,
                                       body, config), stand=stand,
                 planted=planted, strike_at=strikes(stand, keep),
                 accel=root_acceleration(root, motion.fps, config))


# the sources -----------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class SourceFigures:
    """The same measures on source clips, each scaled to the character's height
    and standing on its own floor (its lowest foot point)."""

    clips: int
    skate_ratio: float          # skating steps / steps, all clips
    floor_min: float            # units, lowest foot point less the clip's floor (<= 0)
    planted_median: float       # units
    planted_p95: float
    accel_p99: float            # units/s²
    frozen_frames: int
    cadence: tuple[tuple[str, float, float], ...]   # (action, speed units/s, strikes/s) a clip

    def cadence_at(self, action: str, speed: float) -> float:
        """The sources' cadence at ``speed`` for ``action``: interpolated linearly
        between the clips of that action by their speed (held beyond the slowest
        and the fastest); nan without clips of ``action``."""
        pts = sorted((s, c) for a, s, c in self.cadence if a == action)
        if not pts:
            return math.nan
        return float(np.interp(speed, [p[0] for p in pts], [p[1] for p in pts]))


def clip_speed(root: Positions, fps: float, window: float = 1.0) -> float:
    """Mean horizontal travel speed (units/s) of ``root (F, 3)``: the length of its
    path smoothed over ``window`` seconds (the sway left out) over the duration."""
    f = root.shape[0]
    if f < 2:
        return 0.0
    from scipy.ndimage import uniform_filter1d

    n = max(int(round(window * fps)), 1)
    xz = uniform_filter1d(root[:, [0, 2]], size=min(n, f), axis=0, mode="nearest")
    return float(np.linalg.norm(np.diff(xz, axis=0), axis=1).sum() / ((f - 1) / fps))


#: Source clip measures already taken: ``(id(clip), body) -> (track, speed)``; the
#: caller keeps the clips alive while it keeps the cache.
SourceCache = dict[tuple[int, float, float | None, float | None],
                   tuple[tuple[Track, ...], float]]


def frames_fall_on_samples(fps: float) -> bool:
    """Whether the 30 fps samples the measures read fall on frames of a motion at
    ``fps`` (30, 60, 120 fps: each sample is a frame; 24 or 25: they fall between)."""
    k = fps / SAMPLE_FPS
    return k >= 1.0 - 1e-9 and abs(k - round(k)) <= 1e-6


def _source_track(clip: Motion, feet: Sequence[int], body: float, config: MeasureConfig,
                  clip_height: float | None = None, fps: float | None = None
                  ) -> tuple[tuple[Track, ...], float]:
    """The :class:`Track` of a source clip scaled to ``body`` (from ``clip_height``,
    the database's measured standing height, as the renderer scales; without it the
    rest pose's), standing on its own lowest foot point, and its travel speed
    (units/s).  With ``fps`` (a render's rate) on which the 30 fps samples do not fall
    (:func:`frames_fall_on_samples`), the clip as a render at that rate holds it: its
    poses at that rate (joint rotations slerped between its frames, as the renderer
    samples a clip), from each of its frames within one frame at that rate, one
    track each.  A 24 fps render is read on 30 fps samples between its frames, where
    a toe leaving the floor is interpolated low and moving: read so, the built-in jog
    skates 0.163 of its steps where its own frames skate 0.130."""
    h = clip_height if clip_height else standing_height(clip.skeleton)
    scale = body / h if h > 0 else 1.0
    m = Motion(clip.skeleton.scaled(scale), clip.fps, clip.trans * scale, clip.rot)
    pos = m.positions()
    pts, _ = foot_points(m, feet)
    floor = float(pts[..., 1].min()) if pts.size else 0.0
    speed = clip_speed(pos[:, 0], m.fps)
    if fps is None or frames_fall_on_samples(fps) or clip.frames < 2:
        return (track(m, feet, body, floor, config, positions=pos),), speed
    tracks: list[Track] = []
    last = clip.frames - 1
    for i in range(max(int(math.ceil(clip.fps / fps - 1e-3)), 1)):
        tau = np.arange(float(i), last + 1e-9, clip.fps / fps)        # (G,) clip frames
        if len(tau) < 3:
            continue
        a = np.minimum(np.floor(tau).astype(np.int64), last)
        b = np.minimum(a + 1, last)
        f = tau - a
        held = Motion(m.skeleton, fps, m.trans[a] * (1 - f)[:, None, None]
                      + m.trans[b] * f[:, None, None],
                      qslerp(m.rot[a], m.rot[b], f[:, None]))
        tracks.append(track(held, feet, body, floor, config))
    if not tracks:
        return (track(m, feet, body, floor, config, positions=pos),), speed
    return tuple(tracks), speed


def source_figures(clips: Sequence[tuple[str, Motion]], feet: Sequence[int], body: float,
                   config: MeasureConfig = DEFAULT.measure, cache: SourceCache | None = None,
                   clip_height: float | None = None, fps: float | None = None
                   ) -> SourceFigures:
    """:class:`SourceFigures` of ``clips`` (``(action, motion)`` pairs; ``feet``
    the foot joints of their skeleton, ``body`` the character's height), read as a
    render at ``fps`` holds them (None: at their own frames; see :func:`_source_track`:
    each figure pools the readings from each of a clip's frames, the cadence and the
    frozen frames from its first frame); ``cache`` keeps each clip's measures for the
    next call."""
    skate_n = steps_n = frozen = 0
    low_min = math.inf
    planted: list[Floats] = [np.zeros(0)]
    accel: list[Floats] = [np.zeros(0)]
    cadence: list[tuple[str, float, float]] = []
    for action, clip in clips:
        key = (id(clip), float(body), clip_height, fps)
        got = cache.get(key) if cache is not None else None
        if got is None:
            got = _source_track(clip, feet, body, config, clip_height, fps)
            if cache is not None:
                cache[key] = got
        tracks, speed = got
        for t in tracks:
            skate_n += int(t.skating.sum())
            steps_n += t.skating.shape[0]
            low_min = min(low_min, float(t.lowest.min()) if t.lowest.size else 0.0)
            planted.append(t.planted[np.isfinite(t.planted)])
            accel.append(t.accel)
        frozen += int(tracks[0].frozen.sum())
        if clip.frames > 1:
            cadence.append((action, speed, cadence_of(tracks[0].strike_at)))
    pl, ac = np.concatenate(planted), np.concatenate(accel)
    return SourceFigures(
        clips=len(clips), skate_ratio=skate_n / steps_n if steps_n else math.nan,
        floor_min=low_min if math.isfinite(low_min) else math.nan,
        planted_median=float(np.median(pl)) if pl.size else math.nan,
        planted_p95=float(np.percentile(pl, 95)) if pl.size else math.nan,
        accel_p99=float(np.percentile(ac, config.clip_step_percentile)) if ac.size else math.nan,
        frozen_frames=frozen, cadence=tuple(cadence))


# what the measures need from a rendering ---------------------------------------------

@dataclass(frozen=True, slots=True, eq=False)
class Rendered(Motion):
    """A motion read back from a BVH with what the BVH does not hold (from the
    render's sidecar file): ``joins``, the synthesiser's transition frames (None:
    unknown), and ``rates (F,)``, the clip playback rate at each frame (None:
    unknown; nan where no clip plays)."""

    joins: tuple[int, ...] | None = None
    rates: Floats | None = None


def sources_of(db: ClipDatabase, paths: Iterable[Path]) -> dict[str, tuple[Motion, ...]]:
    """The source clips of each action of ``paths``: the database's clips of the
    action it resolves to (an alias; a moving one's start and stop clips with them), a
    moving action the database lacks the walk clips that play it, an action with no
    clips none."""
    out: dict[str, tuple[Motion, ...]] = {}
    for seg in segments_of(paths):
        if seg.action in out and (out[seg.action] or not seg.moving):
            continue
        action = db.resolve(seg.action)
        if action is None and seg.moving:
            action = db.resolve("walk")
        # (a walk's and a run's start and stop clips too, which matching plays for them)
        idx = [] if action is None else [*db.indices(action),
                                         *(db.transitions(action) if seg.moving else ())]
        out[seg.action] = tuple(db.clips[int(i)].motion for i in idx)
    return out
