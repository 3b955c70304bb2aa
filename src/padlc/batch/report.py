"""What a batch tells: a progress line per story, the closing table, ``summary.json``.

``summary.json`` (:func:`write_summary`) lists every story's result
(:meth:`padlc.batch.jobs.JobResult.to_dict`): its status, outputs, error (the
same ``file:line:col`` message the CLI prints), timings, quality reports,
attempts and warnings.  The table (:func:`summary_table`) counts them and
names each failed story with its first error.
"""

from __future__ import annotations

import json
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..version import padlc_version
from .jobs import SUMMARY, JobResult


class Progress:
    """A progress bar on a terminal (tqdm), plain log lines otherwise; nothing at
    all when ``quiet`` (it still counts)."""

    def __init__(self, total: int, stream: Any = None, quiet: bool = False) -> None:
        self.stream = stream or sys.stderr
        self.total = total
        self.done = 0
        self.failed = 0
        self.quiet = quiet
        self.start = time.perf_counter()
        self.bar = None
        if not quiet and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm
            self.bar = tqdm(total=total, file=self.stream, unit="story", dynamic_ncols=True)

    def __call__(self, r: JobResult) -> None:
        self.done += 1
        self.failed += r.status == "failed"
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.set_postfix(failed=self.failed, refresh=False)
            self.bar.update(1)
            if r.status == "failed":
                self.bar.write(f"failed: {r.story}")
            return
        rate = self.done / max(time.perf_counter() - self.start, 1e-9) * 60
        self.stream.write(f"[{self.done}/{self.total}] {r.status} {r.story} "
                          f"({rate:.0f} stories/min)\n")
        self.stream.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# a diagnostic's first line: "LOCATION: SEVERITY: message" or "SEVERITY: message"
# (the non-greedy location stops at the first severity, not at one quoted in the message)
_HEAD = re.compile(r"^(?:\S.*?: )?(error|warning): ")


def first_error(error: str | None) -> str:
    """The first line of the first *error* of a rendered error: warnings come
    before it when they are about earlier lines.  Other text (an internal error,
    a lost worker): its first line."""
    lines = (error or "").splitlines()
    for line in lines:
        m = _HEAD.match(line)
        if m and m.group(1) == "error":
            return line
    return lines[0] if lines else ""


def summary_table(results: Sequence[JobResult], warnings: bool = True) -> str:
    """The closing table: the counts, then each failed story with its first error.
    ``warnings``: the counts end with how many warnings the stories gave (False:
    left out, as under ``-q``; ``summary.json`` has them either way)."""
    counts = {s: sum(r.status == s for r in results)
              for s in ("ok", "skipped", "failed", "interrupted")}
    head = (f"{len(results)} stories: {counts['ok']} done, {counts['skipped']} up to date, "
            f"{counts['failed']} failed")
    if counts["interrupted"]:
        head += f", {counts['interrupted']} not run (interrupted)"
    warned = [r for r in results if r.warnings]
    if warned and warnings:
        n = sum(len(r.warnings) for r in warned)
        head += (f"; {n} warning{'s' if n != 1 else ''} in {len(warned)} "
                 f"stor{'ies' if len(warned) != 1 else 'y'} (see {SUMMARY})")
    lines = [head]
    for r in results:
        if r.status == "failed":
            lines.append(f"  failed  {r.story}: {first_error(r.error)}")
    return "\n".join(lines) + "\n"


def write_summary(out_dir: str, results: Sequence[JobResult]) -> Path:
    from ..fileio import write_text
    path = Path(out_dir) / SUMMARY
    write_text(path, json.dumps({"padlc": padlc_version(),
                                 "stories": [r.to_dict() for r in results]},
                                indent=2, ensure_ascii=False, allow_nan=False) + "\n")
    return path
