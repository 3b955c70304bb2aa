"""Path following: PCAL paths + motion graph -> one animation per subject.

:func:`render_subject` groups a subject's PCAL paths into segments (one per PADL
statement, :mod:`padlc.motion.segments`), makes each segment's frames from the
clips (:mod:`padlc.motion.pieces`: a walk along its path, or an action in
place) and lays them on the subject's timeline.  Frames without a statement
stand where the subject is (the end of the segment before, else the start of
the one after).  The body's heading over the whole timeline is then held to
``max_turn_rate`` (:mod:`padlc.motion.heading`), and where segments and gaps
meet, the difference between the last pose and the new one is decayed over
``blend_seconds`` (an ease-out weight on a slerp of every joint rotation, and
on the root height), never a pop.  Last, the feet are pinned where they stand
(:mod:`padlc.motion.footlock`) and the body is raised wherever a foot would go
below the floor (:mod:`padlc.motion.floor`); given the scene's ground, each foot
stands on the ground under it first (:mod:`padlc.motion.terrain`).  ``rates`` records, per frame, how
fast the clips play (source seconds per second), and ``provenance`` which
statement, PCAL path and clip frame made each frame, or what generated it
(:mod:`padlc.motion.provenance`).

Every frame where the output switches from one source to another (a clip
join inside a statement, an in-place clip looping, an early arrival standing,
a statement or a gap starting) is listed in the result's ``joins``
(:class:`SynthMotion`), for the quality report to look for pops there.

Glossary: ``T`` frames of the document, ``J`` joints; ``trans (T, J, 3)`` and
``rot (T, J, 4)`` the timeline's joint translations and rotations (quaternions
w, x, y, z); headings are radians about +Y (0 = facing +Z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..arrays import Bools, Floats, Points2, Positions, Quats
from ..config import DEFAULT, RenderConfig
from ..errors import Diagnostic, warning
from ..pcal import Document
from .contacts import foot_joints
from .database import ClipDatabase
from .floor import GroundField, Terrain, foot_positions, keep_above_floor
from .footclear import source_plants
from .graph import MotionGraph
from .heading import chains, turn_smoothly
from .pieces import MovingMaker, Synthesiser, blend_seam, ease
from .provenance import CLIP, GAP, HOLD, NO_PATHS, Provenance, Track, build
from .segments import Segment, cuts, segments_of
from .skeleton import Motion
from .skeleton import heading as body_heading
from .stride import warp_strides
from .terrain import FLAT, TRUST, fit_terrain

#: A moving statement whose clips play at their top rate on more than this share of
#: its frames is warned of (:func:`_too_fast`).
CAPPED_SHARE = 0.25
FLOOR_SECONDS = 0.15        # the floor lift is smoothed over this either side
STILL_TURN = 20.0           # degrees/s: a standing body turning faster moves its feet


@dataclass(frozen=True, slots=True, eq=False)
class SynthMotion(Motion):
    """A rendered :class:`Motion` that knows where the synthesiser switched source:
    ``joins`` are the frames ``t`` (ascending) for which the step ``t - 1 -> t``
    crosses a clip join, a loop of an in-place clip, the start of a standing
    pose, or the start of a statement or a gap."""

    joins: tuple[int, ...] = ()
    rates: Floats | None = None     # (T,) source seconds played per second; None: unknown
    provenance: Provenance | None = None    # the source of every frame; None: unknown
    terrain: bool = False           # its feet stand on the scene's uneven ground (terrain.py)


def render_subject(db: ClipDatabase, graph: MotionGraph, doc: Document, subject: int,
                   config: RenderConfig | None = None, ground: GroundField | None = None
                   ) -> tuple[SynthMotion, list[Diagnostic]]:
    """The animation of one subject, at the document's fps, skeleton scaled to its height.
    ``ground``: the scene's ground, for the feet to stand on (None: the PCAL's height
    under the body is every foot's floor).

    The motion is a :class:`SynthMotion`: its ``joins`` list every frame where a
    new source starts (see the module notes)."""
    cfg = config or DEFAULT.render
    subj = doc.subject(subject)
    height = subj.body.height
    scale = height / db.height
    synth = Synthesiser(db, graph, scale, doc.fps, cfg, _maker(db, scale, doc.fps, cfg))
    skel = db.skeleton.scaled(scale)
    total = doc.frame_count
    jn = skel.size
    trans = np.zeros((total, jn, 3))
    rot = np.zeros((total, jn, 4))
    filled = np.zeros(total, bool)
    rates = np.ones(total)                  # gaps stand, playing idle material at 1x
    stride = np.ones(total)                 # the steps' length over the clips' (stride.py)
    head = np.zeros(total)                  # the heading each frame was given
    pivot = np.zeros((total, 2))            # the point each frame turns about
    steer = np.zeros(total, bool)           # frames whose heading follows the path
    joins: set[int] = set()
    track = Track.of(HOLD, GAP, -1, np.full(total, np.nan))     # every frame filled below
    seg_of = np.full(total, -1, np.int64)               # (T,) the segment of each frame
    segs = segments_of(doc.paths_of(subj.id))
    links = chains(segs)
    heading = 0.0
    prev: int | None = None
    nb = max(int(round(cfg.blend_seconds * doc.fps)), 1)
    starts = []
    tempo = 1.0
    for k, (seg, chain) in enumerate(zip(segs, links, strict=True)):
        piece = synth.piece(seg, subj.name, prev, heading, height, chain)
        prev = piece.last_clip
        a, b = seg.start_frame, seg.end_frame + 1
        trans[a:b], rot[a:b] = piece.trans, piece.rot
        head[a:b], pivot[a:b], steer[a:b] = piece.head, piece.pivot, piece.steer
        joins.update(a + j for j in piece.joins)
        rates[a:b] = piece.rates if piece.rates is not None else np.nan
        if piece.stride is not None:
            stride[a:b] = piece.stride
        filled[a:b] = True
        seg_of[a:b] = k
        if piece.provenance is not None:
            track.put(a, piece.provenance)
        heading = float(piece.head[-1])
        tempo = max(tempo, piece.tempo)
        starts.append(a)
    if not segs and total:
        # a subject with no paths at all: it stands at the origin the whole time
        synth.warnings.append(warning(f"'{subj.name}' has no paths; it stands at the origin"))
        t, r, _ = synth.idle_frames(total, np.zeros(3), synth.stand_heading())
        trans[:], rot[:] = t, r
        track.put(0, synth.idle_track(total, NO_PATHS))
        filled[:] = True
    synth.warnings.extend(_too_fast(segs, rates, cfg, subj.name, height, doc.fps))
    # frames without a statement: stand where the subject is
    gaps = _gap_starts(filled)
    _fill_gaps(synth, trans, rot, filled, segs, head, pivot, track)
    seams = sorted(set(starts) | set(gaps))
    lock: dict[int, Floats] = {}            # ankle -> (T,) the leg IK's weights
    if cfg.stride_warp:
        # each piece's steps as long as its travel, before the seams blend one piece's
        # last pose into the next (a stop's short last step into the stand)
        rot = warp_strides(Motion(skel, doc.fps, trans, rot), stride, head, lock).rot
    story_cuts = cuts(segs)
    if segs and cfg.root_smooth_seconds > 0:
        smooth_path(trans, pivot, cfg.root_smooth_seconds * doc.fps, story_cuts,
                    _turn_backs(segs))
    steered = None                      # (no turn limit: no steered heading, no steps)
    if segs and cfg.max_turn_rate > 0:
        steered = turn_smoothly(trans, rot, head, pivot, steer, seams, story_cuts,
                                math.radians(cfg.max_turn_rate) / doc.fps, nb)
    for t0 in seams:
        blend_seam(trans, rot, t0, nb, track)
        if t0 not in story_cuts:
            _blend_sway(trans, pivot, t0, nb)
        if 0 < t0 < total:
            # a seam blends the warped legs of the frame before into the next piece
            w = ease(min(nb, total - t0))
            for weight in lock.values():
                np.maximum(weight[t0:t0 + len(w)], weight[t0 - 1] * w,
                           out=weight[t0:t0 + len(w)])
    joins.update(seams)
    out = Motion(skel, doc.fps, trans, rot)
    line = _ground_line(segs, total) if segs else None
    feet = db.roles.feet if db.roles is not None else foot_joints(skel)
    terrain = None                      # flat ground under the feet: the PCAL's heights
    if ground is not None and line is not None and cfg.terrain_seconds > 0:
        # (the ground under the body: its path's point, where it turns about)
        under = Terrain.of(ground, line, pivot, FLAT * height, TRUST * height)
        off = under.disagrees()
        if off > 0:
            synth.warnings.append(warning(
                f"'{subj.name}': the PCAL's heights are up to {off / height:.2f} heights off "
                "the scene's ground under its paths; there its feet keep the PCAL's heights",
                hint="was the PCAL edited, or the story's scene changed since it was planned? "
                     "compile it again"))
        if under.uneven(foot_positions(out, feet)):
            terrain = under
            out = fit_terrain(out, terrain, height,
                              max(int(round(cfg.terrain_seconds * doc.fps)), 1))
    # the turns on the spot whose feet step (turnstep), found before the lock, which
    # leaves what they read (the root, the steered heading) as it is: the lock takes
    # each foot's heading from where a turn ends
    stepped: list[tuple[int, int]] = []
    if segs and cfg.lock_feet and cfg.step_turns and steered is not None:
        from .turnstep import steps_feet, turns
        if steps_feet(skel):
            stepped = turns(out, height, steered, story_cuts)
    if cfg.lock_feet:
        from .footlock import lock_feet
        # A gait played faster than its clips swings its feet in fewer frames:
        # blending into and out of a pin over the clips' own 0.15 s would eat
        # into the swing and let the foot go in one frame (a pop).  The blend
        # follows the fastest tempo of the subject's statements.
        lock_blend = max(int(round(cfg.lock_blend_seconds * doc.fps / max(tempo, 1.0))), 2)
        plants = source_plants(db, track) & (rates <= cfg.max_rate)[:, None]
        # (an action that goes nowhere stands where its clip has every foot planted:
        # a wave does, a dance's footwork does not)
        standing = _in_place(segs, total) & plants.all(axis=1) if plants.shape[1] else None
        out = lock_feet(out, height, blend=lock_blend, config=cfg, weights=lock,
                        still=_standing(track, rot, doc.fps, standing),
                        cuts=story_cuts, turned=[b for _, b in stepped], planted=plants,
                        floor=line, ground=terrain)
    if stepped and steered is not None:
        from .turnstep import step_turns
        out = step_turns(out, height, steered, story_cuts, cfg, lock, found=stepped)
    if line is not None:
        out = keep_above_floor(out, line if terrain is None else terrain, feet,
                               max(int(round(FLOOR_SECONDS * doc.fps)), 1))
    marks = tuple(sorted(t for t in joins if 0 < t < total))
    prov = build(subj.name, doc, db, segs, seg_of, track, lock)
    return (SynthMotion(out.skeleton, out.fps, out.trans, out.rot, marks, rates, prov,
                        terrain is not None),
            synth.warnings)


def _turn_backs(segs: list[Segment]) -> list[int]:
    """End frames of the statements after which the path turns back by more than 90
    degrees (the next statement starts where this one ends): there the character
    reaches its target before it turns, rather than cutting the reversal short."""
    def steps(seg: Segment) -> Points2:
        d = np.diff(seg.points[:, [0, 2]], axis=0)
        moved: Points2 = d[np.linalg.norm(d, axis=1) > 1e-9]
        return moved

    out = []
    for a, b in zip(segs, segs[1:], strict=False):
        da, db_ = steps(a), steps(b)
        if len(da) and len(db_) and b.start_frame == a.end_frame + 1 \
                and float(da[-1] @ db_[0]) < 0:
            out.append(a.end_frame)
    return out


def _blend_sway(trans: Positions, pivot: Points2, t0: int, n: int) -> None:
    """Where a new piece starts at ``t0``, decay the jump of the hips' sway (the root's
    x, z less the path point ``pivot (T, 2)``) from the frame before over ``n`` frames,
    in place: the pieces' sways are their own clips', and one that starts on the other
    side of the path stepped the hips sideways in one frame (24 heights/s^2 where a
    wave turned into a walk)."""
    if t0 <= 0 or t0 >= len(trans):
        return
    n = min(n, len(trans) - t0)
    w = ease(n)                                          # 1 -> 0, as the pose's blend
    jump = (trans[t0 - 1, 0, [0, 2]] - pivot[t0 - 1]) - (trans[t0, 0, [0, 2]] - pivot[t0])
    trans[t0:t0 + n, 0, 0] += w * jump[0]
    trans[t0:t0 + n, 0, 2] += w * jump[1]


def smooth_path(trans: Positions, pivot: Points2, sigma: float, cut_at: list[int],
                keep_at: list[int] | None = None) -> None:
    """Round the path's kinks, in place: PCAL's runs are straight at constant speed, so
    the velocity it gives steps at every knot (a ramp's speed steps, an arc's chords, a
    corner) and the root's acceleration there is the step times the frame rate (a
    0.27 heights/s ramp step at 30 fps: 8 heights/s^2, three times mocap's 99th
    percentile).  ``pivot (T, 2)`` (the path point of each frame) is smoothed by a
    Gaussian of ``sigma`` frames, and the root's x, z ``trans[:, 0]`` moved with it (the
    clip's sway about the path stays).  ``cut_at``: the frames where a statement starts
    away from where the one before ended (:func:`padlc.motion.segments.cuts`): each side
    of a cut is smoothed alone.  The shift is at most about 0.4 x the velocity step x
    sigma (1 % of the height for a ramp step): inside the position error the report
    bounds.  ``keep_at``: frames where the path keeps its own point (the end of a
    statement after which it turns back, :func:`_turn_backs`: it arrives where and
    when the PCAL says before it turns); the smoothing's shift is taken back there by
    a Gaussian bump of the same sigma, so the velocity stays smooth."""
    from scipy.ndimage import gaussian_filter1d

    t = len(pivot)
    if t < 3 or sigma <= 0:
        return
    edges = [0, *sorted(c for c in set(cut_at) if 0 < c < t), t]
    new = pivot.copy()
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if b - a >= 3:
            new[a:b] = gaussian_filter1d(pivot[a:b], sigma, axis=0, mode="nearest",
                                         truncate=3.0)
            reach = int(math.ceil(4 * sigma))     # a bump is nothing 4 sigma away
            for _ in range(2):              # bumps of neighbouring ends overlap a little
                for k in sorted(k for k in set(keep_at or []) if a <= k < b):
                    lo, hi = max(k - reach, a), min(k + reach + 1, b)
                    bump = np.exp(-0.5 * ((np.arange(lo, hi) - k) / sigma) ** 2)
                    new[lo:hi] += bump[:, None] * (pivot[k] - new[k])
    shift = new - pivot
    trans[:, 0, 0] += shift[:, 0]
    trans[:, 0, 2] += shift[:, 1]
    pivot[:] = new


def _in_place(segs: list[Segment], total: int) -> Bools:
    """``(T,)``: the frames of statements that go nowhere (a wave, a wait)."""
    out = np.zeros(total, bool)
    for seg in segs:
        if not seg.moving:
            out[max(seg.start_frame, 0):min(seg.end_frame + 1, total)] = True
    return out


def _standing(track: Track, rot: Quats, fps: float, in_place: Bools | None = None) -> Bools:
    """``(T,)``: the frames where the body stands still (idle or held material, and
    the blend into it; ``in_place (T,)``: the frames of statements that go nowhere, a
    wave's: the built-in village's alice waved 2 s with her feet 2.2 and 2.8 % H in the
    air, the lock holding them where her walk's last steps came down, out of reach)
    and does not turn faster than ``STILL_TURN`` degrees a
    second (over a 0.5 s window): there the foot lock keeps the feet where they came
    down (:func:`padlc.motion.footlock.lock_feet`); a body turning on the spot moves
    its feet with it."""
    still: Bools = track.kind != CLIP
    if in_place is not None:
        still = still | in_place
    if len(rot) < 3 or not still.any():
        return still
    yaw = np.unwrap(body_heading(rot[:, 0]))                  # (T,) the root's yaw
    w = max(int(round(0.25 * fps)), 1)
    ahead = np.r_[yaw[w:], np.repeat(yaw[-1], w)]
    behind = np.r_[np.repeat(yaw[0], w), yaw[:-w]]
    turning = np.abs(ahead - behind) > math.radians(STILL_TURN) * (2 * w / fps)
    out: Bools = still & ~turning
    return out


def _maker(db: ClipDatabase, scale: float, fps: float, cfg: RenderConfig
           ) -> MovingMaker | None:
    """What makes the moving segments other than the motion graph
    (``RenderConfig.synthesis``): None for "graph", a matcher for "matching"."""
    if cfg.synthesis == "graph":
        return None
    if cfg.synthesis == "matching":
        from .matching import Matcher
        return Matcher(db, scale, fps, cfg)
    raise ValueError(f"unknown synthesis {cfg.synthesis!r} (graph, matching)")


def _too_fast(segs: list[Segment], rates: Floats, cfg: RenderConfig, who: str,
              height: float, fps: float) -> list[Diagnostic]:
    """A warning per moving statement that plays its clips at the top of their band
    (``match_rate_band``'s; the motion graph's ``max_play_rate``, past which it
    lengthens the stride) on more than :data:`CAPPED_SHARE` of its frames: its PCAL
    is faster than its clips go (the shared truck town's run, planned at the default
    run speeds, at 3.1 heights/s over CMU runs of 2.3-2.6: at 1.25x on 60 % of its
    frames, the matcher switching clips five times a second)."""
    top = cfg.match_rate_band[1] if cfg.synthesis == "matching" else cfg.max_play_rate
    out: list[Diagnostic] = []
    for seg in segs:
        if not seg.moving or seg.end_frame < seg.start_frame:
            continue
        r = rates[seg.start_frame:seg.end_frame + 1]
        capped = float(np.mean(np.nan_to_num(r) >= top - 1e-6))
        if capped <= CAPPED_SHARE:
            continue
        # (its PCAL's fastest run of at least a frame: a one-frame last path puts two
        # knots on one frame, a span of none, no speed of its own)
        steps = np.linalg.norm(np.diff(seg.points[:, [0, 2]], axis=0), axis=1)
        spans = np.diff(seg.knots)
        whole = spans >= 1.0 - 1e-9
        fastest = float((steps[whole] / spans[whole]).max()) * fps / height \
            if whole.any() else 0.0
        out.append(warning(
            f"'{who}' {seg.action}s faster than its clips go: it plays them at the top "
            f"of their band ({top:g}x) on {100 * capped:.0f} % of frames "
            f"{seg.start_frame}-{seg.end_frame}, its PCAL up to {fastest:.2f} heights/s",
            hint="give the statement more frames, or plan with the clips' own speeds "
                 "(padlc STORY -o OUT.pcal --speeds-from DIR)"))
    return out


def _ground_line(segs: list[Segment], total: int) -> Floats:
    """(T,) the PCAL's ground height under the subject at each frame: along each
    segment's knots, held before the first and between and after segments."""
    frames = np.arange(total, dtype=np.float64)
    knots = np.concatenate([s.knots for s in segs])
    ys = np.concatenate([s.points[:, 1] for s in segs])
    order = np.argsort(knots, kind="stable")
    line: Floats = np.interp(frames, knots[order], ys[order])
    return line


def _gap_starts(filled: Bools) -> list[int]:
    return [int(i) for i in range(1, len(filled)) if filled[i - 1] != filled[i]]


def _fill_gaps(synth: Synthesiser, trans: Positions, rot: Quats, filled: Bools,
               segs: list[Segment], head: Floats, pivot: Points2,
               track: Track | None = None) -> None:
    """Frames without a statement stand where the subject is (the end of the
    segment before, else the start of the one after), facing the way it was
    given there, playing the idle material; ``head``, ``pivot`` and ``track``
    are filled in for them."""
    total = len(filled)
    if filled.all() or not segs:
        return
    i = 0
    while i < total:
        if filled[i]:
            i += 1
            continue
        j = i
        while j < total and not filled[j]:
            j += 1
        # where: the end of the segment before, else the start of the one after (its
        # path point, not its hips: a walk ends mid-stride with the hips swayed off the
        # path, and the seam's blend takes the sway away)
        ref = i - 1 if i > 0 else j
        x, z = pivot[ref]
        heading = float(head[ref])
        ground = _ground_of(segs, ref)
        t, r, hh = synth.idle_frames(j - i, np.array([x, ground, z]), heading)
        trans[i:j], rot[i:j] = t, r
        head[i:j] = hh
        if track is not None:
            track.put(i, synth.idle_track(j - i, GAP))
        pivot[i:j] = (x, z)
        i = j


def _ground_of(segs: list[Segment], frame: int) -> float:
    best = segs[0]
    for s in segs:
        if s.start_frame <= frame:
            best = s
    return float(best.points[-1, 1] if frame >= best.end_frame else best.points[0, 1])
