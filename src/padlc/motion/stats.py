"""Quality report of a rendered animation: does the BVH follow the PCAL plan?

:func:`measure` compares one subject's rendered :class:`Motion` with its PCAL
paths, statement by statement (the segments of :mod:`padlc.motion.segments`,
the same the synthesiser renders), and measures the usual artefacts of
motion-graph synthesis: path deviation, late arrival, foot skating, pops at
transitions (every statement start and every clip join the synthesiser made)
and anywhere else, and walking through obstacles.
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
  (:func:`padlc.motion.contacts.contacts`).
- ``height``: the character's standing height (the PCAL body height); the
  contact thresholds are fractions of it so that they work at any scale.

Foot contact (:mod:`padlc.motion.contacts`; the thresholds are
:class:`padlc.config.MeasureConfig`'s): a foot joint is in contact at frame
``f`` when

- its height above the *ground* is below ``CONTACT_HEIGHT * height``, where the
  ground at ``f`` is the lowest height of any foot joint within a centred
  window of ``GROUND_WINDOW`` seconds (so slopes and steps are followed, and a
  clip shorter than the window uses its lowest foot height), and
- its horizontal speed is below ``CONTACT_SPEED * height`` per second.

Speeds are fitted over ``SPEED_WINDOW`` seconds, not taken
frame to frame: at 120 fps the capture jitter of a planted CMU ankle alone reads
as 0.1-0.6 heights/s frame to frame, and a 30 fps render would not be
comparable with a 120 fps source clip.

Foot skate is the mean horizontal foot speed over the contact frames: 0 for a
planted foot, ``v`` for a foot sliding at ``v``.  The speed condition caps it: a
foot sliding faster than ``CONTACT_SPEED`` heights/s is not "in contact", so
skate measures the slow sliding of planted feet, not feet gliding fast; the
CMU source clips score about 0.10-0.14 heights/s (walks, 0.15-0.21 runs) as
their ankles roll over heel and toe, and retargeting adds some sliding.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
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
from .report_table import format_report as format_report  # re-exported, beside measure
from .segments import cuts as story_cuts
from .segments import segments_of
from .skeleton import Motion
from .steps import SEAM_FRAMES as SEAM_FRAMES  # re-exported: one of the documented names
from .steps import clip_measures, frame_steps, joint_jumps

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

    def to_dict(self) -> dict[str, Any]:
        return {"statement": self.statement, "action": self.action,
                "start_frame": self.start_frame, "end_frame": self.end_frame,
                "moving": self.moving, "deviation_mean": _num(self.deviation_mean),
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

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready data: floats rounded to 1e-6, nan and infinities as ``None``."""
        return {"subject": self.subject, "height": _num(self.height), "fps": _num(self.fps),
                "frames": self.frames, "foot_skate": _num(self.foot_skate),
                "clip_step_p99": _num(self.clip_step_p99), "pop": _num(self.pop),
                "pop_frame": self.pop_frame, "clip_pop_p99": _num(self.clip_pop_p99),
                "joins": None if self.joins is None else list(self.joins),
                "segments": [s.to_dict() for s in self.segments]}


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
            config: MeasureConfig = DEFAULT.measure) -> QualityReport:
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
    if reference:
        ref_steps, ref_jumps = clip_measures(reference, height, fps)
        if ref_steps.size:
            p99 = float(np.percentile(ref_steps, config.clip_step_percentile))
        if ref_jumps.size:
            pop99 = float(np.percentile(ref_jumps, config.clip_step_percentile))
    top = int(np.argmax(jumps)) if jumps.size else -1
    return QualityReport(subject=subj.name, height=height, fps=fps, frames=n,
                         segments=tuple(segments), foot_skate=contact_skate(speed, contact),
                         clip_step_p99=p99, pop=float(jumps[top]) if top >= 0 else 0.0,
                         pop_frame=top + 1 if top >= 0 else -1, clip_pop_p99=pop99,
                         joins=known)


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
