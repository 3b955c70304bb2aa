"""How close the subjects of a PCAL document come to each other.

Read from the PCAL alone (positions at every frame, :mod:`padlc.pcal.track`),
so that ``padlc stats`` and ``--explain`` measure the plan as written, not as
the space-time stage (:mod:`padlc.plan.crowd`) believes it planned it.  Bodies
are discs of the MIN pose (scaled by a statement's ``scale``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import pcal
from ..config import DEFAULT, Config
from .planner import poses_of


@dataclass(frozen=True, slots=True)
class Approach:
    """The closest another subject comes to ``subject`` during one of its statements."""

    subject: str
    statement: int
    frames: tuple[int, int]           # the statement's frames
    other: str                        # "" when no other subject shares a frame
    frame: int
    distance: float                   # between centres, units
    need: float                       # the sum of the two radii

    @property
    def clear(self) -> bool:
        return self.distance >= self.need - 1e-6


def approaches(doc: pcal.Document, config: Config = DEFAULT) -> list[Approach]:
    """One :class:`Approach` per subject and statement, in subject order."""
    F = doc.frame_count
    # a subject with no paths is nowhere (not at the origin)
    subjects = [s for s in doc.subjects if any(p.subject == s.id for p in doc.paths)]
    if F <= 0 or len(subjects) < 2:
        return []
    pos = np.zeros((len(subjects), F, 2))
    rad = np.zeros((len(subjects), F))
    for k, s in enumerate(subjects):
        paths = [p for p in doc.paths if p.subject == s.id]
        xyz, _ = pcal.track_positions(paths, F)
        pos[k] = xyz[:, [0, 2]]
        base = poses_of(s.body, config).min / 2
        rad[k] = base
        for p in paths:
            scale = p.param("scale")
            if isinstance(scale, float) and scale > 0:
                rad[k, p.start_frame:p.end_frame + 1] = base * scale
    out: list[Approach] = []
    for k, s in enumerate(subjects):
        spans: dict[int, list[int]] = {}
        for p in doc.paths:
            if p.subject == s.id:
                st = p.param("statement")
                key = int(st) if isinstance(st, float) else -1
                span = spans.setdefault(key, [p.start_frame, p.end_frame])
                span[0], span[1] = min(span[0], p.start_frame), max(span[1], p.end_frame)
        others = [j for j in range(len(subjects)) if j != k]
        for st, (f0, f1) in sorted(spans.items(), key=lambda kv: kv[1][0]):
            d = np.hypot(*(pos[others, f0:f1 + 1] - pos[k, None, f0:f1 + 1]).transpose(2, 0, 1))
            gap = d - rad[others, f0:f1 + 1] - rad[k, None, f0:f1 + 1]
            j, f = np.unravel_index(int(np.argmin(gap)), gap.shape)
            o = others[int(j)]
            out.append(Approach(s.name, st, (f0, f1), subjects[o].name, f0 + int(f),
                                float(d[j, f]), float(rad[o, f0 + f] + rad[k, f0 + f])))
    return out


def format_approaches(rows: list[Approach]) -> str:
    """A table: per subject and statement, the nearest other subject, where and when."""
    if not rows:
        return ""
    table = [["subject", "statement", "frames", "nearest", "at frame", "distance", "need",
              "clear"]]
    for a in rows:
        table.append([a.subject, str(a.statement) if a.statement >= 0 else "-",
                      f"{a.frames[0]}-{a.frames[1]}", a.other, str(a.frame),
                      f"{a.distance:.2f}" if math.isfinite(a.distance) else "-",
                      f"{a.need:.2f}", "yes" if a.clear else "NO"])
    widths = [max(len(r[i]) for r in table) for i in range(len(table[0]))]
    lines = ["closest approach between subjects (PCAL positions at every frame; bodies: "
             "discs of the MIN pose):"]
    lines += ["  " + "  ".join(v.rjust(w) for v, w in zip(r, widths, strict=True)).rstrip()
              for r in table]
    return "\n".join(lines) + "\n"
