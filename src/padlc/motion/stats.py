"""Quality report of a rendered animation: does the BVH do what the PCAL plans?

:func:`measure` compares one subject's rendered :class:`Motion` with its PCAL
paths, statement by statement (the segments of :mod:`padlc.motion.segments`),
and with the source clips the database plays them from.

The headline figures are the *honest* ones, what an independent reader of the
BVH and the PCAL would measure (:mod:`padlc.motion.measures` defines them):
position error against the PCAL position at each frame, the foot skating ratio
on 30 fps samples, floor penetration against the floor (the PCAL's heights, plus
the scene's ground's rise under each foot where ``grid`` is given), planted-foot
height, cadence against the sources' cadence at the statement's speed, the
playback rate (when the synthesiser says), frozen frames, the largest pop and
the root's acceleration, each beside the same measure on the source clips.

The older measures are kept beside them: path deviation (distance from the
polyline, timing ignored), late arrival, foot skate as a mean speed over
contact frames (capped by the contact speed, so gliding feet are not counted),
pops at transitions (every statement start and every clip join the
synthesiser made) and anywhere else, and walking through obstacles.
:meth:`QualityReport.to_dict` gives the result as JSON-ready data;
:func:`padlc.motion.report_table.format_report` prints it as a table.

Glossary (as in :mod:`padlc.motion.skeleton`; units are the scene's):

- ``F`` frames, ``J`` joints, ``K`` foot joints (``feet``: ``(K,)`` joint indices).
- ``positions: (F, J, 3) float64`` world joint positions, +Y up, ground plane XZ.
- ``xz: (..., 2)`` horizontal coordinates (x, z) of points.
- a *step* is the move from frame ``f`` to ``f + 1``: ``F - 1`` steps; per-step
  arrays are ``(F - 1, ...)``, step ``k`` joins frames ``k`` and ``k + 1``.
- ``speed: (F, K) float64`` horizontal foot speeds, units/s
  (:func:`padlc.motion.contacts.foot_speeds`).
- ``contact: (F, K) bool`` True where a foot is planted
  (:func:`padlc.motion.contacts.contacts`; the older measure's).
- ``height``: the character's standing height (the PCAL body height); the
  thresholds are fractions of it so that they work at any scale.

The older foot contact (:mod:`padlc.motion.contacts`; the thresholds are
:class:`padlc.config.MeasureConfig`'s): a foot joint is in contact at frame
``f`` when its height above the *ground* (the lowest foot joint within a
centred window of ``GROUND_WINDOW`` seconds) is below ``CONTACT_HEIGHT *
height`` and its horizontal speed (fitted over ``SPEED_WINDOW`` seconds) is
below ``CONTACT_SPEED * height`` per second; ``foot_skate`` is the mean
horizontal foot speed over those frames.  The CMU source clips score about
0.10-0.14 heights/s (walks, 0.15-0.21 runs) as their ankles roll over heel and
toe.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..arrays import Bools, Floats, Points2
from ..config import DEFAULT, MeasureConfig
from ..errors import MotionError
from ..pcal import Document, Subject
from ..scene.grid import Grid
from .contacts import (
    contact_skate,
    contacts,
    foot_joints,
    foot_speeds,
)
from .floor import GroundField, Terrain, foot_positions
from .measures import SourceCache, SourceFigures, Track, plan_track, source_figures, track
from .report_table import format_report as format_report  # re-exported, beside measure
from .segments import Segment, segments_of
from .segments import cuts as story_cuts
from .skeleton import Motion
from .steps import SEAM_FRAMES as SEAM_FRAMES  # re-exported: one of the documented names
from .steps import clip_measures, frame_steps, joint_jumps
from .terrain import FLAT, TRUST

# The defaults of MeasureConfig (padlc.config), by their documented names.
ARRIVE_TOL = DEFAULT.measure.arrive_tol
CLIP_STEP_PERCENTILE = DEFAULT.measure.clip_step_percentile


@dataclass(frozen=True)
class SegmentStats:
    """The measures of one PADL statement of the subject (see :func:`measure`)."""

    statement: int             # the paths' "statement" parameter; -1 if they have none
    action: str
    start_frame: int
    end_frame: int             # inclusive
    moving: bool               # any path with start != end
    deviation_mean: float      # xz distance of the root from the segment's polyline
    deviation_max: float
    arrival_error: int         # frames late at the end point (0: on time or early)
    foot_skate: float          # units/s, mean foot speed over contact frames
    seam_jump: float           # units, largest joint step near any transition in it
    obstacle_frames: int       # frames whose footprint overlaps a blocked cell; -1: no grid
    seam_frame: int = -1       # the frame that step lands on; -1: no transition
    seams: int = 0             # transitions measured (its start unless frame 0, clip joins)
    pop: float = 0.0           # units, largest joint jump beyond the root's travel, any step
    pop_frame: int = -1        # the frame that jump lands on; -1: no step
    # the honest measures (padlc.motion.measures); units, per second, per second²
    error_mean: float = 0.0    # root xz distance from the PCAL position at the same frame
    error_max: float = 0.0
    skate_ratio: float = 0.0   # fraction of its 30 fps steps with a planted foot sliding
    source_skate_ratio: float = math.nan   # the same on its action's source clips
    floor_min: float = 0.0     # lowest foot point less the floor (negative: below it)
    floor_frames: int = 0      # frames whose lowest foot point is below -floor_tolerance
    planted_median: float = math.nan   # a standing leg's lowest point above the floor
    planted_p95: float = math.nan
    speed: float = 0.0         # the plan's speed, units/s (path length / duration)
    cadence: float = 0.0       # foot strikes per second
    source_cadence: float = math.nan   # the sources' cadence at that speed; nan: none
    rate_median: float = math.nan      # clip playback rate (synthesiser's); nan: unknown
    rate_min: float = math.nan
    rate_max: float = math.nan
    frozen_frames: int = 0     # frames in runs of an unchanging pose
    accel_p99: float = 0.0     # root acceleration, units/s² (cuts left out)
    accel_max: float = 0.0

    def to_dict(self, height: float = math.nan) -> dict[str, Any]:
        """JSON-ready data; ``height`` adds the distances as fractions of it (``*_h``)."""
        return {"statement": self.statement, "action": self.action,
                "start_frame": self.start_frame, "end_frame": self.end_frame,
                "moving": self.moving,
                "error_mean": _num(self.error_mean), "error_max": _num(self.error_max),
                "error_mean_h": _rel(self.error_mean, height),
                "error_max_h": _rel(self.error_max, height),
                "skate_ratio": _num(self.skate_ratio),
                "source_skate_ratio": _num(self.source_skate_ratio),
                "floor_min": _num(self.floor_min), "floor_min_h": _rel(self.floor_min, height),
                "floor_frames": self.floor_frames,
                "planted_median": _num(self.planted_median),
                "planted_median_h": _rel(self.planted_median, height),
                "planted_p95": _num(self.planted_p95),
                "planted_p95_h": _rel(self.planted_p95, height),
                "speed": _num(self.speed), "speed_h": _rel(self.speed, height),
                "cadence": _num(self.cadence), "source_cadence": _num(self.source_cadence),
                "rate_median": _num(self.rate_median), "rate_min": _num(self.rate_min),
                "rate_max": _num(self.rate_max), "frozen_frames": self.frozen_frames,
                "accel_p99": _num(self.accel_p99), "accel_p99_h": _rel(self.accel_p99, height),
                "accel_max": _num(self.accel_max), "accel_max_h": _rel(self.accel_max, height),
                "deviation_mean": _num(self.deviation_mean),
                "deviation_max": _num(self.deviation_max),
                "arrival_error": self.arrival_error, "foot_skate": _num(self.foot_skate),
                "seam_jump": _num(self.seam_jump), "seam_frame": self.seam_frame,
                "seams": self.seams, "pop": _num(self.pop), "pop_frame": self.pop_frame,
                "obstacle_frames": self.obstacle_frames}


@dataclass(frozen=True)
class QualityReport:
    """The quality of one subject's animation: per segment, and overall."""

    subject: str
    height: float
    fps: float
    frames: int
    segments: tuple[SegmentStats, ...]
    foot_skate: float          # units/s over the whole animation
    clip_step_p99: float       # units; nan without reference clips
    pop: float = 0.0           # units, largest joint_jumps value of the whole animation
    pop_frame: int = -1        # the frame it lands on; -1: fewer than 2 frames
    clip_pop_p99: float = math.nan     # the same measure on the reference clips (p99)
    joins: tuple[int, ...] | None = None   # the synthesiser's transition frames; None: unknown
    # the honest measures, over the whole animation (see SegmentStats)
    error_mean: float = 0.0    # over the frames a path covers
    error_max: float = 0.0
    skate_ratio: float = 0.0
    source_skate_ratio: float = math.nan   # the sources' ratio of each statement's action,
                                           # weighted by the statements' steps
    floor_min: float = 0.0
    floor_median: float = 0.0  # the median frame's lowest foot point less the floor
    floor_frames: int = 0
    planted_median: float = math.nan
    planted_p95: float = math.nan
    cadence: float = 0.0       # strikes per second over the moving statements
    rate_min: float = math.nan
    rate_max: float = math.nan
    frozen_frames: int = 0
    frozen_longest: int = 0    # frames of the longest frozen run
    accel_p99: float = 0.0
    accel_max: float = 0.0
    sources: SourceFigures | None = None   # the same measures on the source clips
    floor_tolerance: float = 0.01          # floor_frames: below -this x height

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready data: floats rounded to 1e-6, nan and infinities as ``None``;
        distances also as fractions of the height (``*_h``)."""
        h = self.height
        src = self.sources
        return {"subject": self.subject, "height": _num(self.height), "fps": _num(self.fps),
                "frames": self.frames,
                "error_mean": _num(self.error_mean), "error_max": _num(self.error_max),
                "error_mean_h": _rel(self.error_mean, h), "error_max_h": _rel(self.error_max, h),
                "skate_ratio": _num(self.skate_ratio),
                "source_skate_ratio": _num(self.source_skate_ratio),
                "floor_min": _num(self.floor_min), "floor_min_h": _rel(self.floor_min, h),
                "floor_median": _num(self.floor_median),
                "floor_median_h": _rel(self.floor_median, h), "floor_frames": self.floor_frames,
                "floor_tolerance": _num(self.floor_tolerance),
                "planted_median": _num(self.planted_median),
                "planted_median_h": _rel(self.planted_median, h),
                "planted_p95": _num(self.planted_p95), "planted_p95_h": _rel(self.planted_p95, h),
                "cadence": _num(self.cadence), "rate_min": _num(self.rate_min),
                "rate_max": _num(self.rate_max), "frozen_frames": self.frozen_frames,
                "frozen_longest": self.frozen_longest,
                "accel_p99": _num(self.accel_p99), "accel_p99_h": _rel(self.accel_p99, h),
                "accel_max": _num(self.accel_max), "accel_max_h": _rel(self.accel_max, h),
                "sources": None if src is None else _sources_dict(src, h),
                "foot_skate": _num(self.foot_skate),
                "clip_step_p99": _num(self.clip_step_p99), "pop": _num(self.pop),
                "pop_frame": self.pop_frame, "clip_pop_p99": _num(self.clip_pop_p99),
                "joins": None if self.joins is None else list(self.joins),
                "segments": [s.to_dict(h) for s in self.segments]}


def _sources_dict(src: SourceFigures, height: float) -> dict[str, Any]:
    return {"clips": src.clips, "skate_ratio": _num(src.skate_ratio),
            "floor_min": _num(src.floor_min), "floor_min_h": _rel(src.floor_min, height),
            "planted_median": _num(src.planted_median),
            "planted_median_h": _rel(src.planted_median, height),
            "planted_p95": _num(src.planted_p95),
            "planted_p95_h": _rel(src.planted_p95, height),
            "accel_p99": _num(src.accel_p99), "accel_p99_h": _rel(src.accel_p99, height),
            "frozen_frames": src.frozen_frames,
            "cadence": [{"action": a, "speed": _num(v), "cadence": _num(c)}
                        for a, v, c in src.cadence]}


def _rel(x: float, height: float) -> float | None:
    return _num(x / height) if height > 0 else None


def _num(x: float) -> float | None:
    x = float(x)
    if not math.isfinite(x):
        return None
    return round(x, 6) + 0.0          # +0.0 turns -0.0 into 0.0


# geometry ------------------------------------------------------------------------

def _polyline_distance(points: Points2, a: Points2, b: Points2) -> Floats:
    """``(n,)`` distance of ``points (n, 2)`` from the nearest segment ``a[m] -> b[m]``
    (``a, b: (m, 2)``; zero-length segments are points)."""
    ab = b - a                                               # (m, 2)
    ap = points[:, None, :] - a[None]                        # (n, m, 2)
    len2 = np.sum(ab * ab, axis=-1)                          # (m,)
    t = np.sum(ap * ab[None], axis=-1) / np.where(len2 > 0, len2, 1.0)
    t = np.clip(np.where(len2 > 0, t, 0.0), 0.0, 1.0)        # (n, m)
    d = ap - t[..., None] * ab[None]
    dist: Floats = np.linalg.norm(d, axis=-1).min(axis=1)
    return dist


def _blocked_frames(grid: Grid, xz: Points2, radius: float) -> Bools:
    """``(n,) bool``: where a disc of ``radius`` at ``xz (n, 2)`` overlaps the
    interior of a blocked cell.  Cells outside the grid are not blocked."""
    n = xz.shape[0]
    h, w = grid.shape
    if n == 0 or h == 0 or w == 0 or radius <= 0:
        return np.zeros(n, bool)
    c = grid.cell
    reach = int(math.ceil(radius / c)) + 1
    off = np.arange(-reach, reach + 1)
    dr, dc = (a.ravel() for a in np.meshgrid(off, off, indexing="ij"))    # (m,)
    row0 = np.floor((xz[:, 1] - grid.z0) / c).astype(np.int64)
    col0 = np.floor((xz[:, 0] - grid.x0) / c).astype(np.int64)
    rows = row0[:, None] + dr[None]                          # (n, m)
    cols = col0[:, None] + dc[None]
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    blocked = np.zeros(rows.shape, bool)
    blocked[inside] = grid.blocked[rows[inside], cols[inside]]
    x_lo = grid.x0 + cols * c
    z_lo = grid.z0 + rows * c
    px, pz = xz[:, :1], xz[:, 1:]
    dx = np.maximum(np.maximum(x_lo - px, px - (x_lo + c)), 0.0)
    dz = np.maximum(np.maximum(z_lo - pz, pz - (z_lo + c)), 0.0)
    overlap = dx * dx + dz * dz < radius * radius
    hit: Bools = np.any(blocked & overlap, axis=1)
    return hit


# the measures --------------------------------------------------------------------

def _seam(steps: Floats, marks: Sequence[int], window: int) -> tuple[float, int]:
    """The largest of ``steps (F - 1,)`` within ``window`` steps of the transitions
    ``marks``, and the frame that step lands on (-1: no transition)."""
    n = steps.shape[0] + 1
    val, at = 0.0, -1
    for t in marks:
        lo, hi = max(t - window, 0), min(t + window, n - 1)
        if hi > lo:
            k = lo + int(np.argmax(steps[lo:hi]))
            if steps[k] > val or at < 0:
                val, at = float(steps[k]), k + 1
    return val, at


def _pop(jumps: Floats, s0: int, s1: int) -> tuple[float, int]:
    """The largest of ``jumps (F - 1,)`` landing on frames ``s0..s1``, and its frame."""
    lo, hi = max(s0 - 1, 0), min(s1, jumps.shape[0])
    if hi <= lo:
        return 0.0, -1
    k = lo + int(np.argmax(jumps[lo:hi]))
    return float(jumps[k]), k + 1


def _arrival_error(dist: Floats, end_frame: int, tol: float) -> int:
    """Frames after ``end_frame`` until the root first comes within ``tol`` of the
    end point (``dist (F,)``): 0 when it is there at ``end_frame``, and
    ``F - end_frame`` when it never gets there."""
    if dist[end_frame] <= tol:
        return 0
    later = np.nonzero(dist[end_frame + 1:] <= tol)[0]
    return int(later[0]) + 1 if later.size else int(dist.shape[0] - end_frame)


def measure(motion: Motion, doc: Document, subject: str | int, grid: Grid | None = None,
            feet: tuple[int, ...] | None = None, reference: Sequence[Motion] | None = None,
            arrive_tol: float | None = None, joins: Sequence[int] | None = None,
            config: MeasureConfig = DEFAULT.measure,
            sources: Mapping[str, Sequence[Motion]] | None = None,
            rates: Floats | None = None, source_cache: SourceCache | None = None,
            source_height: float | None = None) -> QualityReport:
    """Compare ``motion`` (one subject's rendered animation, in scene units, frame
    ``f`` of the BVH = frame ``f`` of ``doc``) with the subject's PCAL paths.

    ``subject``: its name or id.  ``grid``: the planner's grid, for
    ``obstacle_frames``.  ``feet``: foot joint indices (default
    :func:`padlc.motion.contacts.foot_joints`).  ``reference``: the source clips, for
    ``clip_step_p99`` (see :func:`padlc.motion.steps.clip_steps`).  ``arrive_tol``: units
    (default ``ARRIVE_TOL * height``).

    Per segment: ``deviation`` is the xz distance of the root from the polyline
    of the segment's paths over its frames; ``arrival_error`` the frames after
    the segment's end frame until the root is within ``arrive_tol`` (xz) of its
    end point (0 if it is there by the end frame, also when early; if it never
    gets there, the frames left after the end frame; 0 for stationary
    segments); ``foot_skate`` counts the contact frames inside the
    segment; ``obstacle_frames`` counts the frames whose footprint (a disc of
    diameter ``body.width`` at the root) overlaps the interior of a blocked
    cell (cells off the grid are free).

    Pops.  A *transition* is a segment's first frame (not frame 0: nothing to
    pop from) and every frame where the synthesiser joined two clips, looped a
    clip or started a standing pose: ``joins``, by default the motion's own
    ``joins`` attribute (:func:`padlc.motion.synth.render_subject` sets it; a
    BVH read from a file has none, and then only the segment starts are
    transitions).  A join belongs to the last segment starting before it.
    ``seam_jump`` is the largest :func:`~padlc.motion.steps.frame_steps` value over the steps
    between frames ``t - SEAM_FRAMES`` and ``t + SEAM_FRAMES`` of each
    transition ``t`` of the segment (``seam_frame`` the frame that step lands
    on, ``seams`` how many transitions); it compares with ``clip_step_p99``.
    ``pop`` is the largest :func:`~padlc.motion.steps.joint_jumps` value of the steps landing on the
    segment's frames, wherever they are (``pop_frame`` that frame); the
    report's ``pop`` is the largest of the whole animation, gaps included; it
    compares with ``clip_pop_p99``, the same measure on the reference clips.
    At a cut (a segment starting away from where the one before ended) the
    root's own step is the travel the story asks for, not a pop: only the
    pose change counts, in both measures.

    The honest measures (:mod:`padlc.motion.measures`, whose notes define
    them): ``error_*`` against the PCAL position at each frame, ``skate_ratio``,
    ``floor_*`` (the floor is the PCAL height at each frame, and with ``grid`` the
    ground's rise to under each foot, :class:`padlc.motion.floor.Terrain`), ``planted_*``,
    ``cadence``, ``frozen_frames``, ``accel_*`` (the root's; steps near a cut
    left out) and the playback rate ``rate_*``: ``rates (F,)``, the clip
    playback rate at each frame (nan where no clip plays), by default the
    motion's own ``rates`` attribute if the synthesiser set one, else unknown
    (nan).  ``sources`` maps each action of the subject's statements to the
    source clips that play it: their own figures (``sources``, and
    ``source_cadence`` at each statement's speed) are the yardsticks; without
    it, the ``reference`` clips serve every action.  ``source_cache``: the
    source clips' measures kept from an earlier call (several subjects).
    """
    subj = _find_subject(doc, subject)
    fps = float(doc.fps)
    if motion.frames != doc.frame_count:
        raise MotionError(f"the motion of '{subj.name}' has {motion.frames} frames but the "
                         f"PCAL document has {doc.frame_count}")
    if abs(motion.fps - fps) > 1e-4 * fps:
        raise MotionError(f"the motion of '{subj.name}' runs at {motion.fps:g} fps but the "
                         f"PCAL document at {fps:g}")
    height = float(subj.body.height)
    tol = config.arrive_tol * height if arrive_tol is None else float(arrive_tol)
    feet = foot_joints(motion.skeleton) if feet is None else tuple(int(j) for j in feet)
    if any(not 0 <= j < motion.skeleton.size for j in feet):
        raise ValueError(f"foot joint indices {feet} out of range for "
                         f"{motion.skeleton.size} joints")
    pos = motion.positions()                                   # (F, J, 3)
    n = pos.shape[0]
    root = pos[:, 0, :][:, [0, 2]] if motion.skeleton.size else np.zeros((n, 2))   # (F, 2)
    speed = foot_speeds(pos, feet, fps, config.speed_window)   # (F, K)
    contact = contacts(pos, feet, fps, height, height_tol=config.contact_height,
                       speed_tol=config.contact_speed, ground_window=config.ground_window,
                       speed_window=config.speed_window)       # (F, K)
    segs = segments_of(doc.paths_of(subj.id))
    cuts = [k for k in (f - 1 for f in story_cuts(segs)) if 0 <= k < n - 1]
    jumps = joint_jumps(pos, cuts)                             # (F - 1,)
    steps = frame_steps(pos)                                   # (F - 1,)
    steps[cuts] = jumps[cuts]
    if joins is None:
        joins = getattr(motion, "joins", None)
    known = None if joins is None else tuple(sorted({int(j) for j in joins if 0 < j < n}))
    starts = [seg.start_frame for seg in segs]
    blocked = (_blocked_frames(grid, root, subj.body.width / 2) if grid is not None
               else None)                                      # (F,)
    segments = []
    for gi, seg in enumerate(segs):
        s0, s1 = seg.start_frame, seg.end_frame
        until = starts[gi + 1] if gi + 1 < len(segs) else n
        marks = sorted(({s0} if s0 > 0 else set())
                       | {j for j in (known or ()) if s0 < j < until})
        seam_val, seam_at = _seam(steps, marks, config.seam_frames)
        pop_val, pop_at = _pop(jumps, s0, s1)
        a = np.array([p.start for p in seg.paths])[:, [0, 2]]
        b = np.array([p.end for p in seg.paths])[:, [0, 2]]
        dev = _polyline_distance(root[s0:s1 + 1], a, b)
        arrival = (_arrival_error(np.linalg.norm(root - b[-1], axis=1), s1, tol)
                   if seg.moving else 0)
        segments.append(SegmentStats(
            statement=seg.statement, action=seg.action,
            start_frame=s0, end_frame=s1, moving=seg.moving,
            deviation_mean=float(dev.mean()), deviation_max=float(dev.max()),
            arrival_error=arrival,
            foot_skate=contact_skate(speed[s0:s1 + 1], contact[s0:s1 + 1]),
            seam_jump=seam_val, seam_frame=seam_at, seams=len(marks),
            pop=pop_val, pop_frame=pop_at,
            obstacle_frames=int(blocked[s0:s1 + 1].sum()) if blocked is not None else -1))
    p99 = pop99 = math.nan
    if reference is None and sources:
        reference = _union(sources.values())
    if reference:
        ref_steps, ref_jumps = clip_measures(reference, height, fps, source_height)
        if ref_steps.size:
            p99 = float(np.percentile(ref_steps, config.clip_step_percentile))
        if ref_jumps.size:
            pop99 = float(np.percentile(ref_jumps, config.clip_step_percentile))
    top = int(np.argmax(jumps)) if jumps.size else -1
    honest = _Honest(motion, subj, segs, story_cuts(segs), feet, pos, root, config,
                     _sources(sources, reference, segs), rates,
                     {} if source_cache is None else source_cache, source_height,
                     None if grid is None else grid.floor_under)
    segments = [replace(st, **honest.segment(seg)) for st, seg in zip(segments, segs,
                                                                       strict=True)]
    return QualityReport(subject=subj.name, height=height, fps=fps, frames=n,
                         segments=tuple(segments), foot_skate=contact_skate(speed, contact),
                         clip_step_p99=p99, pop=float(jumps[top]) if top >= 0 else 0.0,
                         pop_frame=top + 1 if top >= 0 else -1, clip_pop_p99=pop99,
                         joins=known, **honest.overall())


# the honest measures ------------------------------------------------------------------

def _union(groups: Iterable[Sequence[Motion]]) -> list[Motion]:
    """The motions of ``groups``, each once (by identity), in first-seen order."""
    seen: dict[int, Motion] = {}
    for g in groups:
        for m in g:
            seen.setdefault(id(m), m)
    return list(seen.values())


def _sources(sources: Mapping[str, Sequence[Motion]] | None,
             reference: Sequence[Motion] | None, segs: Sequence[Segment]
             ) -> dict[str, Sequence[Motion]] | None:
    """Each statement action's source clips: ``sources``, else ``reference`` for all."""
    if sources is not None:
        return dict(sources)
    if reference:
        return {seg.action: reference for seg in segs}
    return None


def _stat(x: Floats, q: float | None = None) -> float:
    """max (``q`` None) or the ``q`` percentile of the finite values of ``x``; nan: none."""
    x = x[np.isfinite(x)]
    if not x.size:
        return math.nan
    return float(x.max() if q is None else np.percentile(x, q))


class _Honest:
    """The honest measures of one subject, per segment and overall."""

    def __init__(self, motion: Motion, subj: Subject, segs: Sequence[Segment],
                 cut_frames: Sequence[int], feet: Sequence[int], pos: Floats, root: Floats,
                 config: MeasureConfig, sources: Mapping[str, Sequence[Motion]] | None,
                 rates: Floats | None, cache: SourceCache,
                 source_height: float | None = None, ground: GroundField | None = None
                 ) -> None:
        n = motion.frames
        self.n, self.fps, self.h, self.cfg = n, motion.fps, float(subj.body.height), config
        plan, self.covered = plan_track((p for s in segs for p in s.paths), n)
        self.error = np.linalg.norm(root - plan[:, [0, 2]], axis=1)                # (F,)
        # (the floor: the ground under each foot where the scene is known and uneven
        # there, as the render stood them, else the PCAL's height under the body)
        floor: Floats | Terrain = plan[:, 1]
        if ground is not None:
            under = Terrain.of(ground, plan[:, 1], plan[:, [0, 2]], FLAT * self.h,
                               TRUST * self.h)
            if under.uneven(foot_positions(motion, feet)):
                floor = under
        self.t: Track = track(motion, feet, self.h, floor, config, positions=pos)
        # root acceleration: the samples whose fit window reaches over a cut are the
        # story's own jump, not the motion's
        acc = self.t.accel.copy()
        reach = int(round(config.accel_window * 30.0 / 2)) + 1
        for c in cut_frames:
            k = int(np.searchsorted(self.t.frame_of, c))
            acc[max(k - reach, 0):k + reach] = np.nan
        self.accel = acc
        if rates is None:
            rates = getattr(motion, "rates", None)
        self.rates = (np.full(n, np.nan) if rates is None
                      else np.asarray(rates, np.float64).reshape(n))
        self.sources = sources
        self.figures: dict[str, SourceFigures] = {}
        self.overall_sources: SourceFigures | None = None
        if sources:
            labelled: dict[int, tuple[str, Motion]] = {}
            for action, clips in sources.items():
                for m in clips:
                    labelled.setdefault(id(m), (action, m))
            if labelled:
                self.overall_sources = source_figures(list(labelled.values()), feet, self.h,
                                                      config, cache, source_height, motion.fps)
            done: dict[tuple[int, ...], SourceFigures] = {}
            for action, clips in sources.items():
                key = tuple(id(m) for m in clips)
                if clips and key not in done:
                    done[key] = source_figures([(action, m) for m in clips], feet, self.h,
                                               config, cache, source_height, motion.fps)
                if clips:
                    fig = done[key]
                    # the cadence table under this action's name (one set of clips may
                    # serve several actions)
                    self.figures[action] = replace(fig, cadence=tuple(
                        (action, v, c) for _, v, c in fig.cadence))
        self.moving = [s for s in segs if s.moving]
        self.segs = segs

    def _samples(self, s0: int, s1: int) -> Bools:
        fo = self.t.frame_of
        inside: Bools = (fo >= s0) & (fo <= s1)
        return inside

    def _steps(self, seg: Segment) -> Bools:
        inside = self._samples(seg.start_frame, seg.end_frame)
        both: Bools = inside[1:] & inside[:-1]
        return both

    def _cadence(self, s0: int, s1: int) -> float:
        from .measures import cadence_of

        inside = self._samples(s0, s1)
        frames = self.t.frame_of[self.t.strike_at]
        at = self.t.strike_at[(frames >= s0) & (frames <= s1)]
        return cadence_of(at, int(inside.sum()))

    def segment(self, seg: Segment) -> dict[str, Any]:
        s0, s1 = seg.start_frame, seg.end_frame
        t, fr = self.t, slice(s0, s1 + 1)
        inside = self._samples(s0, s1)
        steps = self._steps(seg)
        planted = t.planted[inside]
        lengths = np.linalg.norm(np.diff(seg.points[:, [0, 2]], axis=0), axis=1).sum() \
            if seg.moving else 0.0
        seconds = (s1 - s0) / self.fps
        speed = float(lengths / seconds) if seconds > 0 else 0.0
        fig = self.figures.get(seg.action)
        rates = self.rates[fr]
        rates = rates[np.isfinite(rates)]
        return {"error_mean": float(self.error[fr].mean()),
                "error_max": float(self.error[fr].max()),
                "skate_ratio": float(t.skating[steps].mean()) if steps.any() else 0.0,
                "source_skate_ratio": fig.skate_ratio if fig is not None else math.nan,
                "floor_min": float(t.lowest[fr].min()),
                "floor_frames": int((t.lowest[fr] < -self.cfg.floor_tolerance * self.h).sum()),
                "planted_median": _stat(planted, 50.0), "planted_p95": _stat(planted, 95.0),
                "speed": speed, "cadence": self._cadence(s0, s1),
                "source_cadence": (fig.cadence_at(seg.action, speed)
                                   if fig is not None and seg.moving else math.nan),
                "rate_median": float(np.median(rates)) if rates.size else math.nan,
                "rate_min": float(rates.min()) if rates.size else math.nan,
                "rate_max": float(rates.max()) if rates.size else math.nan,
                "frozen_frames": int(t.frozen[fr].sum()),
                "accel_p99": _stat(self.accel[inside], self.cfg.clip_step_percentile),
                "accel_max": _stat(self.accel[inside])}

    def overall(self) -> dict[str, Any]:
        t = self.t
        err = self.error[self.covered]
        from .measures import runs

        lengths = [b - a for a, b in runs(t.frozen, True)]
        strikes = [self._cadence(s.start_frame, s.end_frame) for s in self.moving]
        weights = [s.end_frame - s.start_frame for s in self.moving]
        finite = self.rates[np.isfinite(self.rates)]
        # the sources' skating ratio as the render's statements weigh it
        expect = [(self.figures[s.action].skate_ratio, int(self._steps(s).sum()))
                  for s in self.segs if s.action in self.figures]
        weight = sum(w for _, w in expect)
        src_skate = (sum(r * w for r, w in expect) / weight
                     if weight and all(math.isfinite(r) for r, _ in expect) else math.nan)
        return {"error_mean": float(err.mean()) if err.size else 0.0,
                "error_max": float(err.max()) if err.size else 0.0,
                "skate_ratio": float(t.skating.mean()) if t.skating.size else 0.0,
                "source_skate_ratio": src_skate,
                "floor_min": float(t.lowest.min()) if t.lowest.size else 0.0,
                "floor_median": float(np.median(t.lowest)) if t.lowest.size else 0.0,
                "floor_frames": int((t.lowest < -self.cfg.floor_tolerance * self.h).sum()),
                "planted_median": _stat(t.planted.ravel(), 50.0),
                "planted_p95": _stat(t.planted.ravel(), 95.0),
                "cadence": (float(np.average(strikes, weights=weights))
                            if strikes and sum(weights) > 0 else 0.0),
                "rate_min": float(finite.min()) if finite.size else math.nan,
                "rate_max": float(finite.max()) if finite.size else math.nan,
                "frozen_frames": int(t.frozen.sum()), "frozen_longest": max(lengths, default=0),
                "accel_p99": _stat(self.accel, self.cfg.clip_step_percentile),
                "accel_max": _stat(self.accel), "sources": self.overall_sources,
                "floor_tolerance": self.cfg.floor_tolerance}


def _find_subject(doc: Document, key: str | int) -> Subject:
    try:
        return doc.subject(key)
    except KeyError:
        pass
    if isinstance(key, str) and key.strip().isdigit():
        try:
            return doc.subject(int(key))
        except KeyError:
            pass
    known = ", ".join(f"{s.id} {s.name}" for s in doc.subjects) or "none"
    raise MotionError(f"no subject {key!r} in the PCAL document (subjects: {known})")
