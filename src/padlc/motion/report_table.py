"""The quality report as a text table (``padlc stats``, ``render --report``).

:func:`format_report` prints each :class:`padlc.motion.stats.QualityReport`
as a heading line, a column header and one row per segment; the JSON form is
:meth:`QualityReport.to_dict`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .stats import QualityReport

_COLUMNS = ("stmt", "action", "frames", "moving", "dev mean", "dev max", "late",
            "skate/s", "seam", "obstacle", "pop", "at")


def _fmt(x: float, digits: int = 3) -> str:
    return "-" if not math.isfinite(x) else f"{x:.{digits}f}"


def _row(cells: Sequence[str], widths: Sequence[int]) -> str:
    """One table line: action, frames and moving left-aligned, numbers right-aligned."""
    return "  " + "  ".join(c.ljust(w) if i in (1, 2, 3) else c.rjust(w)
                            for i, (c, w) in enumerate(zip(cells, widths, strict=True))).rstrip()


def format_report(reports: Sequence[QualityReport]) -> str:
    """A readable table per report: a heading line, a column header, then one row
    per segment (distances in units, skate in units/s, ``late`` in frames)."""
    out: list[str] = []
    for r in reports:
        rel = r.foot_skate / r.height if r.height > 0 else math.nan
        out.append(f"{r.subject}: {r.frames} frames at {r.fps:g} fps, height {r.height:g}; "
                   f"foot skate {_fmt(r.foot_skate)} units/s ({_fmt(rel, 4)} heights/s); "
                   f"clip step p99 {_fmt(r.clip_step_p99)}; largest pop {_fmt(r.pop)} at "
                   f"frame {r.pop_frame} (clips' p99 {_fmt(r.clip_pop_p99)})")
        rows = [[str(s.statement), s.action, f"{s.start_frame}-{s.end_frame}",
                 "yes" if s.moving else "no", _fmt(s.deviation_mean), _fmt(s.deviation_max),
                 str(s.arrival_error), _fmt(s.foot_skate), _fmt(s.seam_jump),
                 "-" if s.obstacle_frames < 0 else str(s.obstacle_frames), _fmt(s.pop),
                 "-" if s.pop_frame < 0 else str(s.pop_frame)]
                for s in r.segments]
        widths = [max([len(c)] + [len(row[i]) for row in rows]) for i, c in enumerate(_COLUMNS)]
        out.append(_row(_COLUMNS, widths))
        out.extend(_row(row, widths) for row in rows)
        if not rows:
            out.append("  (no paths)")
    return "\n".join(out) + ("\n" if out else "")
