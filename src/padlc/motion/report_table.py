"""The quality report as a text table (``padlc stats``, ``render --report``).

:func:`format_report` prints each :class:`padlc.motion.stats.QualityReport`
as heading lines (the whole animation against its source clips), a column
header and one row per segment; the JSON form is :meth:`QualityReport.to_dict`.
The headline figures are the honest ones (:mod:`padlc.motion.measures`):
distances as percentages of the character's height, skating as the share of
30 fps steps, each beside the source clips' own figure in brackets.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .stats import QualityReport, SegmentStats

_COLUMNS = ("stmt", "action", "frames", "moving", "err mean", "err max", "skate",
            "floor min", "<floor", "planted", "speed", "cadence", "rate", "frozen",
            "accel p99", "pop", "at", "late", "obstacle")
_LEFT = (1, 2, 3)           # action, frames and moving are left-aligned


def _fmt(x: float, digits: int = 3) -> str:
    return "-" if not math.isfinite(x) else f"{x:.{digits}f}"


def _pct(x: float, h: float, digits: int = 1) -> str:
    """``x`` as a percentage of ``h``."""
    return "-" if not (math.isfinite(x) and h > 0) else f"{100 * x / h:.{digits}f}%"


def _vs(mine: str, theirs: str) -> str:
    return mine if theirs == "-" else f"{mine} ({theirs})"


def _row(cells: Sequence[str], widths: Sequence[int]) -> str:
    return "  " + "  ".join(c.ljust(w) if i in _LEFT else c.rjust(w)
                            for i, (c, w) in enumerate(zip(cells, widths, strict=True))).rstrip()


def _heading(r: QualityReport) -> list[str]:
    h, src = r.height, r.sources
    per_h = (lambda x: x / h) if h > 0 else (lambda x: math.nan)
    rate = ("unknown" if not math.isfinite(r.rate_min)
            else f"{r.rate_min:.2f}-{r.rate_max:.2f}x")
    s_med = _pct(src.planted_median, h) if src else "-"
    s_p95 = _pct(src.planted_p95, h) if src else "-"
    s_acc = _fmt(per_h(src.accel_p99), 2) if src else "-"
    skate = _vs(_pct(r.skate_ratio, 1.0), _pct(r.source_skate_ratio, 1.0))
    return [
        f"{r.subject}: {r.frames} frames at {r.fps:g} fps, height {r.height:g} (% are of it); "
        + ("no source clips to compare with" if src is None
           else f"in brackets, the {src.clips} source clips' own figures"),
        f"  position error vs the PCAL mean {_pct(r.error_mean, h)}, max "
        f"{_pct(r.error_max, h)}; skating {skate} of steps; lowest foot point vs the "
        f"floor: min {_pct(r.floor_min, h)}, median {_pct(r.floor_median, h)}, "
        f"{r.floor_frames} frames more than {_pct(r.floor_tolerance, 1.0)} below",
        f"  planted feet median {_vs(_pct(r.planted_median, h), s_med)}, p95 "
        f"{_vs(_pct(r.planted_p95, h), s_p95)}; cadence {_fmt(r.cadence, 2)}/s; playback "
        f"rate {rate}; frozen frames {r.frozen_frames} (longest run {r.frozen_longest})",
        f"  largest pop {_fmt(r.pop)} at frame {r.pop_frame} ({_fmt(r.clip_pop_p99)} p99); "
        f"root acceleration p99 {_vs(_fmt(per_h(r.accel_p99), 2), s_acc)} heights/s², max "
        f"{_fmt(per_h(r.accel_max), 2)}",
    ]


def _cells(s: SegmentStats, h: float) -> list[str]:
    rate = "-" if not math.isfinite(s.rate_median) else f"{s.rate_median:.2f}x"
    return [str(s.statement), s.action, f"{s.start_frame}-{s.end_frame}",
            "yes" if s.moving else "no", _pct(s.error_mean, h), _pct(s.error_max, h),
            _vs(_pct(s.skate_ratio, 1.0, 0), _pct(s.source_skate_ratio, 1.0, 0)),
            _pct(s.floor_min, h), str(s.floor_frames), _pct(s.planted_median, h),
            _fmt(s.speed / h if h > 0 else math.nan, 2),
            _vs(_fmt(s.cadence, 2), _fmt(s.source_cadence, 2)), rate, str(s.frozen_frames),
            _fmt(s.accel_p99 / h if h > 0 else math.nan, 2), _fmt(s.pop),
            "-" if s.pop_frame < 0 else str(s.pop_frame), str(s.arrival_error),
            "-" if s.obstacle_frames < 0 else str(s.obstacle_frames)]


def format_report(reports: Sequence[QualityReport]) -> str:
    """A readable table per report: heading lines, a column header, then one row
    per segment.  Percentages are of the character's height (skating: of the
    30 fps steps); ``speed`` (the plan's) in heights/s, ``cadence`` in foot
    strikes/s, ``accel p99`` the root's in heights/s², ``pop`` in units, ``late``
    in frames; the source clips' figure follows in brackets."""
    out: list[str] = []
    for r in reports:
        out.extend(_heading(r))
        rows = [_cells(s, r.height) for s in r.segments]
        widths = [max([len(c)] + [len(row[i]) for row in rows]) for i, c in enumerate(_COLUMNS)]
        out.append(_row(_COLUMNS, widths))
        out.extend(_row(row, widths) for row in rows)
        if not rows:
            out.append("  (no paths)")
    return "\n".join(out) + ("\n" if out else "")
