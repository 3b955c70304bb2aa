"""A quick look at rendered animations: stick figures as a GIF, an MP4 or a contact sheet.

``preview([("alice", m1), ("bob", m2)], "out.gif", doc=doc, grid=plan.grid,
scene=plan.scene, view="top")`` draws every subject's skeleton as a stick
figure (a line from each joint, and each BVH end site, to its parent) in its
subject's colour, all subjects in one picture, over the scene and the PCAL
paths, in the drawing style of the planner's map (:mod:`padlc.draw.map`).

Outputs, by the file's suffix (:data:`FORMATS`; :mod:`padlc.draw.encode`):

- ``.gif``: an animation (at most ``max_frames`` frames, evenly subsampled);
- ``.mp4``: the same frames as H.264 video, through ffmpeg (matplotlib's
  ``animation.ffmpeg_path``); without ffmpeg a :class:`~padlc.errors.DrawError` says so;
- ``.png``: a contact sheet of ``sheet`` evenly spaced frames in a grid of
  small panels (:func:`padlc.draw.layout.sheet_layout`), each titled with its
  frame number.

Views (:data:`VIEWS`; :mod:`padlc.draw.layout`): ``"top"``, the scene seen
from above as the planner's map draws it (x to the right, +z toward the
bottom); ``"side"``, looking along -Z (x to the right, y up); and
``"perspective"``, the top view tilted toward a camera in front of the scene
and above it.

The axis limits are fixed for the whole animation (all frames of all
subjects, plus the PCAL paths), with equal aspect.  Motions of different
lengths play together; a shorter one holds its last frame.  Motions are
sampled on one time line (by their own fps), so they may differ in fps too
(:mod:`padlc.draw.prepare`).

Timing: ``fps`` is the frame rate of the written animation; by default it is
the motions' fps divided by the subsampling step, so that the animation plays
in real time.

Deterministic: the same inputs give byte-identical PNG and GIF files.
Everything is drawn on :class:`matplotlib.figure.Figure` objects with the Agg
canvas inside a ``style.context("default")``: nothing global is touched.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from ..fileio import check_writable, write_bytes
from ..motion.skeleton import Motion
from ..scene.model import Scene
from .encode import ffmpeg_path, no_ffmpeg, write_gif, write_mp4, write_sheet
from .prepare import Setup, bounds, path_runs, stick_figures, timeline
from .style import HASHSALT, STYLE, drawing

if TYPE_CHECKING:
    from ..pcal import Document
    from ..scene.grid import Grid

#: Output formats, by file suffix (lower case).
FORMATS: Mapping[str, str] = MappingProxyType({".gif": "gif", ".mp4": "mp4", ".png": "png"})

#: The views, in the order the CLI lists them.
VIEWS: tuple[str, ...] = ("top", "side", "perspective")

#: What the preview adds to :data:`padlc.draw.style.STYLE`.
PREVIEW_STYLE: Mapping[str, Any] = MappingProxyType({
    "dpi": 100,
    "width": 8.0,                  # inches, the animation's figure width
    "bone_width": 2.0,             # stick figure lines (side and perspective)
    "bone_width_top": 1.6,
    "root_size": 4.5,              # the root's dot in the top view
    "path_width": 1.0,             # PCAL paths
    "path_alpha": 0.8,
    "ground": "#f4f1e8",           # the perspective's ground plane
    "footprint_alpha": 0.6,
    "silhouette_alpha": 0.14,      # obstacles in the side view
    "ground_line": "#8a8a8a",
    "label_size": 9.0,             # the frame number of an animation
    "panel": (3.2, 2.6),           # inches, one contact-sheet panel
    "panel_title_size": 8.0,
    "tick_size": 6.0,
})


def _format(out: str | Path) -> str:
    suffix = Path(out).suffix.lower()
    fmt = FORMATS.get(suffix)
    if fmt is None:
        got = f"'{suffix}'" if suffix else "no suffix"
        raise ValueError(f"cannot write the preview as '{out}' ({got}): the file name must "
                         "end in .gif, .mp4 or .png")
    return fmt


def _check(view: str, motions: Sequence[tuple[str, Motion]], fps: float | None,
           max_frames: int, sheet: int) -> None:
    if view not in VIEWS:
        raise ValueError(f"unknown view '{view}': use {', '.join(VIEWS)}")
    if not motions:
        raise ValueError("nothing to preview: no motions")
    if isinstance(max_frames, bool) or not isinstance(max_frames, int) or max_frames < 1:
        raise ValueError(f"max_frames must be a whole number of at least 1, not {max_frames!r}")
    if isinstance(sheet, bool) or not isinstance(sheet, int) or sheet < 1:
        raise ValueError(f"sheet must be a whole number of at least 1, not {sheet!r}")
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a number above 0, not {fps!r}")


def preview(motions: Sequence[tuple[str, Motion]], out: str | Path, *,
            doc: Document | None = None, grid: Grid | None = None,
            scene: Scene | None = None, view: str = "perspective",
            fps: float | None = None, max_frames: int = 300, sheet: int = 12) -> None:
    """Draw ``motions`` (subject name, motion) to ``out`` (.gif, .mp4 or .png by its
    suffix), written atomically.

    ``doc`` adds each subject's PCAL paths (and gives the subjects their story
    order's colours, matching the planner's map); ``grid`` and ``scene`` add
    the ground and the obstacles.  ``view`` is ``"top"``, ``"side"`` or
    ``"perspective"``.  An animation has at most ``max_frames`` frames, evenly
    spaced, played at ``fps`` frames per second (default: real time); a .png is
    a contact sheet of ``sheet`` frames.

    Raises :class:`ValueError` for another suffix, an unknown view or a bad
    number (the CLI's usage errors), :class:`~padlc.errors.DrawError` for an .mp4
    without ffmpeg or that ffmpeg fails to write, :class:`~padlc.errors.InputError`
    for an output that cannot be written.
    """
    fmt = _format(out)
    _check(view, motions, fps, max_frames, sheet)
    ffmpeg = None
    if fmt == "mp4":
        ffmpeg = ffmpeg_path()
        if ffmpeg is None:
            raise no_ffmpeg(out)
    check_writable(out)

    style: Mapping[str, Any] = {**STYLE, **PREVIEW_STYLE}
    figures = stick_figures(motions, doc, style)
    runs = path_runs(doc, style)
    lo, hi = bounds(figures, runs)
    su = Setup(view, figures, runs, lo, hi, grid, scene, style)
    texts = [name for name, _ in motions] + [o.name for o in (scene.objects if scene else ())]
    with drawing(texts, style, {"svg.hashsalt": HASHSALT}):
        if fmt == "png":
            data = write_sheet(su, timeline(figures, sheet))
        else:
            tl = timeline(figures, max_frames)
            seconds = 1.0 / fps if fps is not None else tl.step
            if fmt == "gif":
                data = write_gif(su, tl, seconds)
            else:
                assert ffmpeg is not None
                data = write_mp4(su, tl, seconds, ffmpeg, out)
    write_bytes(out, data)
