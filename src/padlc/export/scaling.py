"""PADL's ``scale:`` applied: a character drawn that much larger during its statement.

Glossary (``F`` frames of the rendered motion, the PCAL's units, +Y up):

- ``scales: (F,) float64`` the character's scale at each frame;
- ``ground: (F,) float64`` the floor's height under the character (the PCAL's
  path heights, as the renderer keeps the feet above them);
- ``root: (F, 3) float64`` the root joint's translation as written.

Which frames: a path's ``scale`` (the planner copies a statement's parameters
onto each of its paths) holds on that path's frames; a statement without one,
and a frame on no statement, is at scale 1.  That is the planner's rule: it
clears space for a statement's body times its ``scale``
(:func:`padlc.plan.planner.poses_of`) and for the body's own size everywhere
else (the gaps' wait tracks, :mod:`padlc.plan.proximity`), so a character kept
large through a gap could stand inside a neighbour the planner kept clear of the
normal-sized one.

How: the root joint is scaled by ``s`` (every bone below it, and the skinned
body with them, grow uniformly), and the root's height above the floor is
scaled by ``s`` too, its ``x`` and ``z`` left on the PCAL path: every joint is
then ``floor + s * (joint - floor)`` about the floor point under the root, so a
foot on the floor stays on it.  A change of scale is keyed on the last frame of
the old value and the first of the new (interpolated linearly between them, as
USD interpolates every time sample and as the root's translation is), so at
every frame the feet are on the floor; between those two frames the scale and
the height move together.

What it does not do: the motion was synthesised for the body's own size, so a
scaled walk's stride is ``s`` times longer on the same path at the same
cadence, and a planted foot slides by ``(s - 1)`` times the root's speed.  BVH
files keep one skeleton for the shot and do not show ``scale`` at all
(:func:`bvh_warnings` says so).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..arrays import Floats
from ..errors import Diagnostic, warning
from ..motion.segments import segments_of
from ..motion.skeleton import Motion
from ..pcal import Document, Path


def _pcal_frames(frames: int, per_frame: float) -> np.ndarray:
    """The PCAL frame of each of ``frames`` motion frames (``per_frame``: motion frames
    per PCAL frame; 1 when the motion is at the PCAL's fps, as rendered)."""
    return np.floor(np.arange(frames) / per_frame + 1e-9).astype(np.int64)


def frame_scales(paths: Sequence[Path], frames: int, per_frame: float = 1.0) -> Floats:
    """``(frames,)`` the scale of a subject whose PCAL paths are ``paths`` at each
    motion frame (see the module docstring)."""
    at = _pcal_frames(frames, per_frame)
    last = int(at[-1]) + 1 if frames else 0
    s = np.ones(max(last, 1))
    for p in paths:
        v = p.param("scale")
        if isinstance(v, int | float) and math.isfinite(v) and v > 0:
            s[max(p.start_frame, 0):max(p.end_frame + 1, 0)] = float(v)
    out: Floats = s[np.minimum(at, len(s) - 1)] if frames else np.ones(0)
    return out


def ground_line(paths: Sequence[Path], frames: int, per_frame: float = 1.0) -> Floats:
    """``(frames,)`` the PCAL's ground height under the subject at each motion frame:
    along each statement's knots, held before the first, between and after (the
    renderer's floor, :func:`padlc.motion.synth._ground_line`)."""
    segs = segments_of(paths)
    at = _pcal_frames(frames, per_frame).astype(np.float64)
    if not segs:
        return np.zeros(frames)
    knots = np.concatenate([s.knots for s in segs])
    ys = np.concatenate([s.points[:, 1] for s in segs])
    order = np.argsort(knots, kind="stable")
    line: Floats = np.interp(at, knots[order], ys[order])
    return line


def scaled_root(motion: Motion, scales: Floats, ground: Floats) -> Floats:
    """``(F, 3)`` the root's translation of ``motion`` with its height above ``ground``
    times ``scales`` (exactly the motion's where the scale is 1)."""
    root = np.array(motion.trans[:, 0], np.float64)
    y = root[:, 1]
    root[:, 1] = np.where(scales == 1.0, y, ground + scales * (y - ground))
    return root


def scale_keys(scales: Floats) -> list[tuple[int, float]]:
    """``(frame, scale)`` keys of ``scales (F,)``: none when it is 1 throughout, else
    frame 0 and, at each change, the last frame of the old value and the first of
    the new."""
    if not len(scales) or bool(np.all(scales == 1.0)):
        return []
    keys = [(0, float(scales[0]))]
    for k in np.flatnonzero(scales[1:] != scales[:-1]) + 1:
        if keys[-1][0] != k - 1:
            keys.append((int(k) - 1, float(scales[k - 1])))
        keys.append((int(k), float(scales[k])))
    return keys


def bvh_warnings(doc: Document, source: str | None = None) -> list[Diagnostic]:
    """A warning per subject of ``doc`` whose statements have a ``scale`` other than 1,
    for a render to BVH files, which cannot show it (``source``: the PCAL file)."""
    out = []
    for subj in doc.subjects:
        scaled = sorted({(int(st) if isinstance(st, int | float) else -1, float(v))
                         for p in doc.paths_of(subj.id)
                         if isinstance(v := p.param("scale"), int | float) and v != 1.0
                         for st in [p.param("statement")]})
        if scaled:
            which = ", ".join(f"statement {n}: {v:g}" if n >= 0 else f"{v:g}"
                              for n, v in scaled)
            out.append(warning(f"'{subj.name}' has a scale ({which}) that a BVH file cannot "
                               "show: its skeleton keeps one size for the whole shot",
                               hint="render to OUT.glb or OUT.usd to see it", file=source))
    return out
