"""Provenance: which statement, PCAL path and source made every frame of a render.

The synthesiser (:mod:`padlc.motion.synth`, :mod:`padlc.motion.pieces`) carries a
:class:`Track` beside the frames it makes: per frame, the *source* it played and
what was done to it.  :func:`padlc.motion.synth.render_subject` lays the pieces'
tracks on the subject's timeline, as it lays their frames, and the result is a
:class:`Provenance` on the :class:`~padlc.motion.synth.SynthMotion`.

A frame's source is one of

- ``clip``: a clip of the database (``clip``) at a source frame ``frame`` (fractional
  where the time warp or a rate change falls between two of its frames), played at
  ``rate`` (source seconds per second; negative: backwards);
- ``idle``: the database's standing material (its ``idle`` clip, or a standing
  stretch of another clip, :mod:`padlc.motion.idle`), also a clip and a frame, with
  ``why`` it stands: ``statement`` (an ``idle``/``stand`` segment: its statement, or
  the planner's wait), ``gap`` (no statement holds the frame), ``early`` (a walk
  arrived before its end frame), ``missing`` (the database has no clips of the
  action), ``no-paths`` (the subject has none);
- ``hold``: standing generated from the database's standing frame, which it has
  nothing else to stand with (:func:`padlc.motion.idle.breathing`: the spine breathes
  and leans; no clip frame to name).

A ``clip`` frame with ``why`` ``missing`` moves with the database's walk clips, which
play in place of the clips of an action it lacks.

Over the source, a frame may be *generated*: ``blend`` (the weight, in [0, 1], of the
pose it blends from: a clip join, a loop of an in-place clip, a statement or gap
starting) and ``lock`` (the leg IK's weight of each leg, in [0, 1]: the foot lock's
correction weight, :mod:`padlc.motion.footlock`, or how far the stride warp scaled
the step, :mod:`padlc.motion.stride`; where it is above zero the leg's hip, knee and
ankle rotations are re-solved).  A frame of source ``clip`` with no blend is that
clip's pose at ``frame`` up to the retargeting (the skeleton scaled to the subject),
the path (the root's translation and heading are the path's, never the clip's) and
the joints of the legs it locks.  In-place actions also say which repetition a frame
belongs to (``repeat`` [k, n]: the k-th play of ``repeat: n``).

The file ``OUT.provenance.json`` (one per BVH; the same object is the
``provenance`` of each character's ``extras.padlc`` in glTF and, as a JSON string,
of its ``customData["padlc"]`` in USD)::

    {"format": "padlc-provenance 1", "subject": "alice", "frames": 301, "fps": 30.0,
     "source_fps": 60.0, "story": "village.padl", "pcal": "village.pcal",
     "bvh_sha256": "...",                    (beside a BVH only)
     "idle": "idle/idle",                    the standing material, as idle.py names it
     "clips": [{"name": "walk/walk", "action": "walk", "file": "...", "frames": 144}],
     "segments": [{"statement": 1, "action": "walk", "frames": [0, 200], "repeat": 1,
                   "line": 7, "text": "walk, alice, 0-200, ...",     (with the story)
                   "paths": [[index, pcal_line, start, end], ...]}],
     "runs": [{"start": 0, "count": 9, "segment": 0, "source": "clip", "clip": 0,
               "frame": 12.25, "rate": 1.02}, ...,
              {"start": 201, "count": 40, "source": "idle", "why": "gap", "clip": 2,
               "frame": 0.25, "rate": -1.0},
              {"start": 241, "count": 30, "segment": 1, "source": "clip", "clip": 3,
               "frame": 0.0, "rate": 1.5, "repeat": [1, 2]}],
     "blends": [{"start": 201, "from": [0, 143.0], "weights": [[0.9721, 1], [0.8953, 1], ...]}],
     "legs": [["LeftUpLeg", "LeftLeg", "LeftFoot"], ["RightUpLeg", "RightLeg", "RightFoot"]],
     "locks": [{"leg": 0, "start": 3, "weights": [[0.1563, 1], [0.5, 1], [1.0, 40], ...]}]}

``clips`` lists the clips the subject plays (``clip`` and ``from`` index it); their
frame numbers are the database's (after a ``clips.toml`` frame range or the dropped
lead-in).  ``segments`` are the PCAL segments (:mod:`padlc.motion.segments`: one per
statement); a run without ``segment`` is between statements.  Each segment's
``paths`` are its PCAL paths: the index of the path among the document's (0-based,
the file's order), its line in the PCAL file (null: not read from a file) and its
frames.  ``runs`` cover the frames in order, each frame once: frame ``start + i``
of a run plays source frame ``frame + i * rate * source_fps / fps`` (within
:data:`TOLERANCE` frames of the exact one; ``hold`` runs have no frame and rate 0).
``blends`` and ``locks`` list only the frames that have one, in stretches of
consecutive frames (a blend stretch has one pose it blends from: ``[clip, frame]``,
``[null, null]`` for a held pose; a lock stretch is of one leg of ``legs``, its hip,
knee and ankle joints); ``weights`` are ``[weight, count]`` pairs, one per run of
equal weights, with four decimals (a weight above zero is never written as zero).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import stat
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ..arrays import Floats, Ints
from ..errors import InputError

if TYPE_CHECKING:
    from ..config import Config
    from ..padl.story import Story
    from ..pcal import Document
    from .database import ClipDatabase
    from .segments import Segment

FORMAT = "padlc-provenance 1"
#: The file beside ``OUT.bvh``: ``OUT.provenance.json``.
SUFFIX = ".provenance.json"
#: A run's source frames are within this many source frames of the exact ones.
TOLERANCE = 0.01

CLIP, IDLE, HOLD = 0, 1, 2
KINDS = ("clip", "idle", "hold")
PLAYS, STATEMENT, GAP, EARLY, MISSING, NO_PATHS = range(6)
WHYS = ("", "statement", "gap", "early", "missing", "no-paths")
#: What each standing reason means, for ``padlc why``.
WHY_TEXT = ("", "an idle or stand segment (its statement, or the planner's wait)",
            "no statement holds the frame", "arrived before the end frame",
            "the database has no clips of the action", "the subject has no paths")


def _readonly(a: Any) -> Any:
    a = np.ascontiguousarray(a)
    a.flags.writeable = False
    return a


# the synthesiser's per-frame columns ---------------------------------------------------

@dataclass(slots=True, eq=False)
class Track:
    """The source of ``n`` frames (mutable: the synthesiser fills it in as it goes).

    ``kind (n,)`` CLIP/IDLE/HOLD, ``why (n,)`` the standing reason (PLAYS: none),
    ``clip (n,)`` database clip index (-1: none), ``frame (n,)`` source frame (nan:
    none), ``rep (n,)`` / ``reps (n,)`` repetition k of n (0: not an in-place clip),
    ``blend (n,)`` the weight of the pose blended from, ``bclip (n,)`` / ``bframe (n,)``
    that pose's source."""

    kind: Ints
    why: Ints
    clip: Ints
    frame: Floats
    rep: Ints
    reps: Ints
    blend: Floats
    bclip: Ints
    bframe: Floats

    @staticmethod
    def of(kind: int, why: int, clip: int, frames: npt.ArrayLike, rep: Ints | None = None,
           reps: int = 0) -> Track:
        """Frames ``frames (n,)`` of ``clip``, unblended."""
        f = np.asarray(frames, np.float64)
        n = len(f)
        return Track(np.full(n, kind, np.int64), np.full(n, why, np.int64),
                     np.full(n, clip, np.int64), f.copy(),
                     np.zeros(n, np.int64) if rep is None else np.asarray(rep, np.int64),
                     np.full(n, reps, np.int64), np.zeros(n), np.full(n, -1, np.int64),
                     np.full(n, np.nan))

    @staticmethod
    def concat(parts: Sequence[Track]) -> Track:
        return Track(*(np.concatenate([getattr(p, k) for p in parts]) for k in _COLUMNS))

    def __len__(self) -> int:
        return len(self.kind)

    def first(self, n: int) -> Track:
        """The first ``n`` frames (a copy)."""
        return Track(*(getattr(self, k)[:n].copy() for k in _COLUMNS))

    def put(self, a: int, other: Track) -> None:
        """Frames ``a, a + 1, ...`` become ``other``'s."""
        b = a + len(other)
        for k in _COLUMNS:
            getattr(self, k)[a:b] = getattr(other, k)

    def blended(self, t0: int, w: Floats) -> None:
        """Frames ``t0 + p`` blend from frame ``t0 - 1``'s pose with weight ``w[p]``
        (:func:`padlc.motion.pieces.blend_seam`); where a frame already blends from
        another pose, the stronger blend is kept."""
        src_clip, src_frame = int(self.clip[t0 - 1]), float(self.frame[t0 - 1])
        for p, wp in enumerate(w):
            if wp >= self.blend[t0 + p]:
                self.blend[t0 + p] = wp
                self.bclip[t0 + p] = src_clip
                self.bframe[t0 + p] = src_frame

    def junction(self, n: int, w: Floats, src_clip: int, src_frame: float) -> None:
        """The first ``n`` frames blend from ``src_clip``'s ``src_frame`` by ``w (n,)``
        (a clip joined to the one before, :meth:`padlc.motion.pieces.Synthesiser._join`)."""
        self.blend[:n] = w[:n]
        self.bclip[:n] = src_clip
        self.bframe[:n] = src_frame

    def sample(self, tau: Floats) -> Track:
        """The track of frames sampled at fractional positions ``tau (m,)`` (as
        :meth:`padlc.motion.pieces.Synthesiser._sample` samples the poses): between two
        frames of one source, its frame in between; between the last frame of one clip
        and the first of the next, the next clip's first frame blended from the last
        one by the weight of the one before."""
        n = len(self)
        tau = np.clip(tau, 0, n - 1)
        a = np.floor(tau).astype(np.int64)
        b = np.minimum(a + 1, n - 1)
        f = tau - a
        # one source: one clip, frames in order (a clip joined to itself is two)
        same = (self.clip[a] == self.clip[b]) & (self.kind[a] == self.kind[b]) & (
            (a == b) | (np.abs(self.frame[b] - self.frame[a] - 1.0) < 1e-9))
        cross = ~same & (f > 0)
        out = Track(*(getattr(self, k)[a].copy() for k in _COLUMNS))
        out.frame = self.frame[a] + f * (self.frame[b] - self.frame[a])
        out.blend = (1 - f) * self.blend[a] + f * self.blend[b]
        take_b = same & (self.blend[a] <= 0) & (self.blend[b] > 0)
        out.bclip[take_b], out.bframe[take_b] = self.bclip[b][take_b], self.bframe[b][take_b]
        if cross.any():
            bc = b[cross]
            for k in ("kind", "why", "clip", "frame", "rep", "reps"):
                getattr(out, k)[cross] = getattr(self, k)[bc]
            out.blend[cross] = (1 - f[cross]) + f[cross] * self.blend[bc]
            out.bclip[cross] = self.clip[a[cross]]
            out.bframe[cross] = self.frame[a[cross]]
        return out


_COLUMNS = ("kind", "why", "clip", "frame", "rep", "reps", "blend", "bclip", "bframe")


# the record ---------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class ClipRef:
    """A clip as the database knows it: its name, action, file and frames."""

    name: str
    action: str
    file: str
    frames: int


@dataclass(frozen=True, slots=True)
class PathRef:
    """A PCAL path: its index among the document's paths, its line in the PCAL file
    (None: not read from a file) and its frames."""

    index: int
    line: int | None
    start: int
    end: int


@dataclass(frozen=True, slots=True)
class SegmentRef:
    """A PCAL segment (one statement's paths) and, when the story is known, the
    statement's line and text."""

    statement: int              # the "statement" parameter; -1: none
    action: str
    start: int
    end: int
    repeat: int
    paths: tuple[PathRef, ...]
    line: int | None = None
    text: str | None = None

    def path_at(self, frame: int) -> PathRef | None:
        return next((p for p in self.paths if p.start <= frame <= p.end), None)


@dataclass(frozen=True, slots=True)
class FrameSource:
    """Where one frame of one subject came from (see the module notes)."""

    subject: str
    frame: int
    segment: SegmentRef | None          # None: between statements
    path: PathRef | None
    source: str                         # "clip" | "idle" | "hold"
    why: str | None                     # why it stands (idle, hold); None: it plays
    clip: ClipRef | None
    source_frame: float | None
    rate: float                         # source seconds per second (negative: backwards)
    repeat: tuple[int, int] | None      # repetition k of n (an in-place clip)
    blend: float                        # weight of the pose it blends from
    blend_from: tuple[ClipRef | None, float | None] | None
    lock: float                         # the foot lock's largest correction weight
    locks: tuple[tuple[tuple[str, ...], float], ...] = ()   # (leg joints, weight) above 0
    story: str | None = None
    pcal: str | None = None

    @property
    def generated(self) -> bool:
        """Made by padlc rather than played from a clip of the action."""
        return self.source != "clip" or self.blend > 0 or self.lock > 0

    def to_dict(self) -> dict[str, Any]:
        seg = self.segment
        return {"subject": self.subject, "frame": self.frame,
                "statement": None if seg is None else {
                    "statement": seg.statement, "action": seg.action,
                    "frames": [seg.start, seg.end], "story": self.story, "line": seg.line,
                    "text": seg.text},
                "pcal": None if self.path is None else {
                    "file": self.pcal, "index": self.path.index, "line": self.path.line,
                    "frames": [self.path.start, self.path.end]},
                "source": self.source, "why": self.why,
                "clip": None if self.clip is None else self.clip.name,
                "file": None if self.clip is None else self.clip.file,
                "source_frame": _round(self.source_frame, 4), "rate": _round(self.rate, 6),
                "repeat": None if self.repeat is None else list(self.repeat),
                "blend": _round(self.blend, 4),
                "blend_from": None if self.blend_from is None else {
                    "clip": None if self.blend_from[0] is None else self.blend_from[0].name,
                    "frame": _round(self.blend_from[1], 4)},
                "lock": _round(self.lock, 4),
                "locks": [{"leg": list(leg), "weight": _round(w, 4)} for leg, w in self.locks],
                "generated": self.generated}


def _round(x: float | None, nd: int) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), nd) + 0.0


@dataclass(frozen=True, slots=True, eq=False)
class Provenance:
    """The source of every frame of one subject's render: the tables (``clips``,
    ``segments``) and one column per frame (``(T,)`` arrays, read-only), as the
    module notes describe; ``segment`` indexes ``segments`` (-1: between
    statements), ``clip`` and ``bclip`` index ``clips`` (-1: none), ``lock (T, L)``
    has a column per leg of ``legs`` (its joints' names, hip to ankle)."""

    subject: str
    fps: float
    source_fps: float
    idle: str
    clips: tuple[ClipRef, ...]
    segments: tuple[SegmentRef, ...]
    segment: Ints
    kind: Ints
    why: Ints
    clip: Ints
    frame: Floats
    rate: Floats
    rep: Ints
    reps: Ints
    blend: Floats
    bclip: Ints
    bframe: Floats
    legs: tuple[tuple[str, ...], ...]
    lock: Floats
    story: str | None = None
    pcal: str | None = None
    bvh_sha256: str | None = None       # as read from a file beside a BVH

    @property
    def frames(self) -> int:
        return len(self.kind)

    def at(self, t: int) -> FrameSource:
        """Frame ``t``'s source (``0 <= t < frames``)."""
        s = int(self.segment[t])
        seg = self.segments[s] if s >= 0 else None
        kind, c, bc = int(self.kind[t]), int(self.clip[t]), int(self.bclip[t])
        frame = float(self.frame[t])
        blend = float(self.blend[t])
        locks = tuple((leg, float(w)) for leg, w in zip(self.legs, self.lock[t], strict=True)
                      if w > 0)
        return FrameSource(
            self.subject, t, seg, seg.path_at(t) if seg is not None else None, KINDS[kind],
            WHYS[int(self.why[t])] or None, self.clips[c] if c >= 0 else None,
            frame if math.isfinite(frame) else None, float(self.rate[t]),
            (int(self.rep[t]), int(self.reps[t])) if self.rep[t] > 0 else None, blend,
            (self.clips[bc] if bc >= 0 else None,
             float(self.bframe[t]) if math.isfinite(self.bframe[t]) else None)
            if blend > 0 else None, max((w for _, w in locks), default=0.0), locks,
            self.story, self.pcal)

    def with_story(self, story: Story | None, pcal: str | None = None) -> Provenance:
        """The record with each statement's line and text from ``story`` and the PCAL
        file's name ``pcal`` (default: the one its paths were read from)."""
        pcal = pcal if pcal is not None else self.pcal
        if story is None:
            return replace(self, pcal=pcal)
        actions = {a.index: a for a in story.actions}
        segs = []
        for s in self.segments:
            a = actions.get(s.statement)
            segs.append(s if a is None else replace(
                s, line=a.line, text=story.source.line(a.line).strip()))
        return replace(self, segments=tuple(segs), story=story.source.name, pcal=pcal)


def build(subject: str, doc: Document, db: ClipDatabase, segs: Sequence[Segment],
          segment: Ints, track: Track, lock: Mapping[int, Floats]) -> Provenance:
    """The :class:`Provenance` of a subject's timeline: ``segment (T,)`` the index in
    ``segs`` of each frame's segment (-1: none), ``track`` its sources (database clip
    indices), ``lock`` the foot lock's weights ``(T,)`` of each ankle joint
    (:func:`padlc.motion.footlock.lock_feet`)."""
    from .idle import idle_of

    index = {id(p): i for i, p in enumerate(doc.paths)}
    seg_refs = tuple(SegmentRef(s.statement, s.action, s.start_frame, s.end_frame, s.repeat,
                                tuple(PathRef(index.get(id(p), -1),
                                              p.span.line if p.span is not None else None,
                                              p.start_frame, p.end_frame) for p in s.paths))
                     for s in segs)
    used = sorted(set(track.clip[track.clip >= 0].tolist())
                  | set(track.bclip[track.bclip >= 0].tolist()))
    remap = np.full(len(db.clips) + 1, -1, np.int64)       # remap[-1] = -1
    remap[used] = np.arange(len(used))
    clips = tuple(ClipRef(db.clips[i].name, db.clips[i].action, db.clips[i].source,
                          db.clips[i].frames) for i in used)
    frame = np.where(track.kind == HOLD, np.nan, track.frame)
    pcal = next((p.span.source.name for s in segs for p in s.paths
                 if p.span is not None and p.span.source is not None), None)
    skel = db.skeleton
    ankles = sorted(lock)
    legs = tuple(tuple(skel.names[j] for j in (int(skel.parents[int(skel.parents[a])]),
                                               int(skel.parents[a]), a)) for a in ankles)
    weights = np.stack([lock[a] for a in ankles], axis=1) if ankles \
        else np.zeros((len(segment), 0))
    return Provenance(subject, float(doc.fps), float(db.fps), idle_of(db).source, clips,
                      seg_refs, _readonly(segment), _readonly(track.kind),
                      _readonly(track.why), _readonly(remap[track.clip]), _readonly(frame),
                      _readonly(_rates(segment, track, frame, db.fps / doc.fps)),
                      _readonly(track.rep), _readonly(track.reps),
                      _readonly(track.blend), _readonly(remap[track.bclip]),
                      _readonly(track.bframe), legs, _readonly(weights), doc.story, pcal)


def _rates(segment: Ints, track: Track, frame: Floats, per_frame: float) -> Floats:
    """(T,) source seconds per second: each frame's step to the next one of the same
    source (the step from the one before for the last, and for a clip's last frame
    before it loops), 0 for held poses."""
    n = len(frame)
    rate = np.zeros(n)
    if n < 2:
        return rate
    same = ((segment[1:] == segment[:-1]) & (track.kind[1:] == track.kind[:-1])
            & (track.clip[1:] == track.clip[:-1]) & (track.rep[1:] == track.rep[:-1])
            & np.isfinite(frame[1:]) & np.isfinite(frame[:-1]))
    # a clip that goes back to an earlier frame of itself has looped (or a join
    # picked it again): a new play, not a step backwards (clips never play backwards)
    same &= ~((track.kind[1:] == CLIP) & (np.diff(frame) < 0))
    step = np.where(same, np.diff(frame), np.nan) / per_frame
    fwd = np.concatenate([step, [np.nan]])
    back = np.concatenate([[np.nan], step])
    rate = np.where(np.isfinite(fwd), fwd, np.where(np.isfinite(back), back, 0.0))
    out: Floats = np.where(np.isfinite(frame), rate, 0.0)
    return out


# the file -------------------------------------------------------------------------------

def to_dict(prov: Provenance, **extra: Any) -> dict[str, Any]:
    """The JSON object of ``prov`` (see the module notes); ``extra`` keys go after the
    header (``bvh_sha256``)."""
    head: dict[str, Any] = {"format": FORMAT, "subject": prov.subject, "frames": prov.frames,
                            "fps": prov.fps, "source_fps": prov.source_fps,
                            "story": prov.story, "pcal": prov.pcal}
    head.update(extra)
    head.update({
        "idle": prov.idle,
        "clips": [{"name": c.name, "action": c.action, "file": c.file, "frames": c.frames}
                  for c in prov.clips],
        "segments": [_segment_dict(s) for s in prov.segments],
        "runs": _runs(prov), "blends": _blends(prov), "legs": [list(g) for g in prov.legs],
        "locks": [{"leg": k, "start": a, "weights": _weights(prov.lock[a:b, k])}
                  for k in range(len(prov.legs)) for a, b in _stretches(prov.lock[:, k] > 0)]})
    return head


def _segment_dict(s: SegmentRef) -> dict[str, Any]:
    d: dict[str, Any] = {"statement": s.statement, "action": s.action,
                         "frames": [s.start, s.end], "repeat": s.repeat}
    if s.line is not None:
        d["line"], d["text"] = s.line, s.text
    d["paths"] = [[p.index, p.line, p.start, p.end] for p in s.paths]
    return d


def _stretches(mask: Any) -> list[tuple[int, int]]:
    """``[a, b)`` of each run of True in ``mask (T,)``."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _weights(w: Floats) -> list[list[float | int]]:
    """``w (n,)`` (all above zero) as [weight, count] pairs of equal rounded weights."""
    out: list[list[float | int]] = []
    for x in w:
        v = max(round(float(x), 4), 1e-4) + 0.0
        if out and out[-1][0] == v:
            out[-1][1] += 1
        else:
            out.append([v, 1])
    return out


def _unweights(pairs: Any) -> Floats:
    """The inverse of :func:`_weights`."""
    parts = [np.full(int(c), float(v)) for v, c in pairs if int(c) > 0 and 0 < float(v) <= 1]
    if len(parts) != len(pairs):
        raise ValueError("weights")
    return np.concatenate(parts) if parts else np.zeros(0)


def _runs(p: Provenance) -> list[dict[str, Any]]:
    n = p.frames
    if n == 0:
        return []
    keys = np.stack([p.segment, p.kind, p.why, p.clip, p.rep, p.reps])
    cut = np.flatnonzero((keys[:, 1:] != keys[:, :-1]).any(axis=0)) + 1
    bounds = [0, *cut.tolist(), n]
    per_frame = p.source_fps / p.fps
    out: list[dict[str, Any]] = []
    for a, b in zip(bounds, bounds[1:], strict=False):
        s = a
        while s < b:
            k = b - s
            first = rate = None
            if p.kind[s] != HOLD:
                first = round(float(p.frame[s]), 4) + 0.0
                rate = round(float(p.rate[s]), 6) + 0.0
                pred = first + np.arange(k) * (rate * per_frame)
                bad = np.abs(pred - p.frame[s:b]) > TOLERANCE
                if bad.any():
                    k = max(int(np.argmax(bad)), 1)
            out.append(_run(p, s, k, first, rate))
            s += k
    return out


def _run(p: Provenance, s: int, k: int, first: float | None, rate: float | None
         ) -> dict[str, Any]:
    d: dict[str, Any] = {"start": s, "count": k}
    if p.segment[s] >= 0:
        d["segment"] = int(p.segment[s])
    d["source"] = KINDS[int(p.kind[s])]
    if p.why[s] != PLAYS:
        d["why"] = WHYS[int(p.why[s])]
    if p.clip[s] >= 0:
        d["clip"] = int(p.clip[s])
    if first is not None:
        d["frame"], d["rate"] = first, rate
    if p.rep[s] > 0:
        d["repeat"] = [int(p.rep[s]), int(p.reps[s])]
    return d


def _blends(p: Provenance) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for a, b in _stretches(p.blend > 0):
        # one record per pose blended from
        src = np.stack([p.bclip[a:b].astype(np.float64), np.nan_to_num(p.bframe[a:b], nan=-1)])
        cut = np.flatnonzero((src[:, 1:] != src[:, :-1]).any(axis=0)) + 1
        for s, e in zip([0, *cut.tolist()], [*cut.tolist(), b - a], strict=True):
            c, f = int(p.bclip[a + s]), float(p.bframe[a + s])
            out.append({"start": a + s,
                        "from": [c if c >= 0 else None, _round(f, 4) if c >= 0 else None],
                        "weights": _weights(p.blend[a + s:a + e])})
    return out


def from_dict(data: object, where: str) -> Provenance:
    """The :class:`Provenance` a JSON object holds (``where``: its file, for errors);
    raises :class:`InputError` if it is not one."""
    try:
        return _decode(data)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise InputError.in_file(where, None, f"not a padlc provenance record ({exc!r})"
                                 ) from None


def _decode(d: Any) -> Provenance:
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ValueError(f"format is not {FORMAT!r}")
    n, fps, sfps = int(d["frames"]), float(d["fps"]), float(d["source_fps"])
    if n < 0 or not (fps > 0 and sfps > 0):
        raise ValueError("frames or fps")
    clips = tuple(ClipRef(str(c["name"]), str(c["action"]), str(c["file"]), int(c["frames"]))
                  for c in d["clips"])
    segs = tuple(SegmentRef(int(s["statement"]), str(s["action"]), int(s["frames"][0]),
                            int(s["frames"][1]), int(s["repeat"]),
                            tuple(PathRef(int(i), None if ln is None else int(ln), int(a),
                                          int(b)) for i, ln, a, b in s["paths"]),
                            s.get("line"), s.get("text")) for s in d["segments"])
    cols = {"segment": np.full(n, -1, np.int64), "kind": np.zeros(n, np.int64),
            "why": np.zeros(n, np.int64), "clip": np.full(n, -1, np.int64),
            "frame": np.full(n, np.nan), "rate": np.zeros(n), "rep": np.zeros(n, np.int64),
            "reps": np.zeros(n, np.int64), "blend": np.zeros(n),
            "bclip": np.full(n, -1, np.int64), "bframe": np.full(n, np.nan)}
    at = 0
    for r in d["runs"]:
        s, k = int(r["start"]), int(r["count"])
        if s != at or k < 1 or s + k > n:
            raise ValueError(f"the runs do not cover the frames in order (at frame {at})")
        sl = slice(s, s + k)
        seg, clip = int(r.get("segment", -1)), int(r.get("clip", -1))
        if not (-1 <= seg < len(segs) and -1 <= clip < len(clips)):
            raise IndexError("segment or clip")
        cols["segment"][sl], cols["clip"][sl] = seg, clip
        cols["kind"][sl] = KINDS.index(r["source"])
        cols["why"][sl] = WHYS.index(r.get("why", ""))
        if "frame" in r:
            rate = float(r["rate"])
            cols["rate"][sl] = rate
            cols["frame"][sl] = float(r["frame"]) + np.arange(k) * (rate * sfps / fps)
        if "repeat" in r:
            cols["rep"][sl], cols["reps"][sl] = int(r["repeat"][0]), int(r["repeat"][1])
        at = s + k
    if at != n:
        raise ValueError(f"the runs end at frame {at}, not {n}")
    for b in d["blends"]:
        s, w = int(b["start"]), _unweights(b["weights"])
        c, f = b["from"]
        sl = slice(s, s + len(w))
        if s < 0 or s + len(w) > n or not (c is None or 0 <= int(c) < len(clips)):
            raise IndexError("blend")
        cols["blend"][sl] = w
        cols["bclip"][sl] = -1 if c is None else int(c)
        cols["bframe"][sl] = np.nan if f is None else float(f)
    legs = tuple(tuple(str(j) for j in g) for g in d["legs"])
    lock = np.zeros((n, len(legs)))
    for lk in d["locks"]:
        s, w, k = int(lk["start"]), _unweights(lk["weights"]), int(lk["leg"])
        if s < 0 or s + len(w) > n or not 0 <= k < len(legs):
            raise IndexError("lock")
        lock[s:s + len(w), k] = w
    story, pcal, sha = d.get("story"), d.get("pcal"), d.get("bvh_sha256")
    return Provenance(str(d["subject"]), fps, sfps, str(d.get("idle", "")), clips, segs,
                      **{k: _readonly(v) for k, v in cols.items()},
                      legs=legs, lock=_readonly(lock), story=None if story is None else str(story),
                      pcal=None if pcal is None else str(pcal),
                      bvh_sha256=sha if isinstance(sha, str) else None)


# writing and embedding ---------------------------------------------------------------------

def provenance_path(output: str | Path) -> Path:
    """Where the provenance of the BVH file ``output`` goes: ``OUT.bvh`` ->
    ``OUT.provenance.json``."""
    p = Path(output)
    return p.with_name(p.stem + SUFFIX if p.suffix else p.name + SUFFIX)


def goes_beside(output: str | Path) -> bool:
    """Whether a BVH written to ``output`` gets a provenance file beside it: not for
    standard output, a device or a FIFO (``-o /dev/null``), which are not files to
    be beside."""
    if str(output) == "-":
        return False
    try:
        return stat.S_ISREG(os.stat(output).st_mode)
    except OSError:                         # not there yet: a file to be made
        return True


def embedded(motion: object, story: Story | None = None, pcal: str | None = None,
             **extra: Any) -> dict[str, Any] | None:
    """The provenance object of a rendered ``motion`` (None: it has none), with the
    statements' lines from ``story``; ``pcal``: the PCAL file's name."""
    prov = getattr(motion, "provenance", None)
    if not isinstance(prov, Provenance):
        return None
    return to_dict(prov.with_story(story, pcal), **extra)


def dumps(data: dict[str, Any]) -> str:
    """``data`` as the provenance file's text."""
    return json.dumps(data, ensure_ascii=False, allow_nan=False) + "\n"


def write_beside(output: str | Path, motion: object, bvh_text: str,
                 story: Story | None = None) -> Path | None:
    """Write the provenance of ``motion`` (whose BVH text ``bvh_text`` went to
    ``output``) beside it, atomically; its path (None: the motion has none, or
    ``output`` is not a file, :func:`goes_beside`)."""
    from ..fileio import write_text

    if not goes_beside(output):
        return None
    data = embedded(motion, story,
                    bvh_sha256=hashlib.sha256(bvh_text.encode("utf-8")).hexdigest())
    if data is None:
        return None
    path = provenance_path(output)
    write_text(path, dumps(data))
    return path


def statement_story(path: str | None, config: Config) -> Story | None:
    """The story at ``path``, read for its statements' lines; None when there is none
    or it no longer reads (the provenance then has no lines: no reason to fail a
    render)."""
    from ..errors import PadlcError
    from ..padl import read_story

    if path is None:
        return None
    try:
        return read_story(path, config)
    except PadlcError:
        return None
