"""The preview's encoders: a GIF, an MP4 (through ffmpeg) or a PNG contact sheet.

An animation (:func:`write_gif`, :func:`write_mp4`) draws the static picture
(scene, paths, legend) once and blits the stick figures and the frame number
over it, frame by frame (:class:`Animator`); a 391-frame two-subject animation
is written in a few seconds.  GIF frame durations are whole centiseconds
(:func:`gif_durations`); they are rounded so that the total time stays right,
and never below 2 cs (browsers slow shorter frames down), so a GIF plays at
most at 50 fps.  The MP4 is H.264 from ffmpeg (matplotlib's
``animation.ffmpeg_path``), fed raw RGBA frames on a pipe.  A contact sheet
(:func:`write_sheet`) is a grid of small panels, each titled with its frame
number.

Deterministic: the same inputs give byte-identical PNG and GIF files (one
palette for all GIF frames, no dates or software names in the files).
"""

from __future__ import annotations

import io
import subprocess
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, cast

import numpy as np

from ..errors import DrawError
from .layout import Fit, Panel, animation_figure, fit_3d, legend, panel_size, sheet_layout
from .prepare import Setup, Timeline

if TYPE_CHECKING:
    from matplotlib.transforms import BboxBase

    from ..arrays import Pixels


def gif_durations(n: int, seconds: float) -> list[int]:
    """Milliseconds of each of ``n`` GIF frames ``seconds`` apart: whole centiseconds,
    rounded on the running total (so the animation's length stays right), at least 2."""
    edges = np.round(np.arange(n + 1) * seconds * 100.0).astype(np.int64)
    return [int(max(d, 2)) * 10 for d in np.diff(edges)]


class _AggCanvas(Protocol):
    """What the animator uses of matplotlib's Agg canvas (its blitting methods are
    not annotated in matplotlib)."""

    def draw(self) -> None: ...
    def copy_from_bbox(self, bbox: BboxBase) -> object: ...
    def restore_region(self, region: object) -> None: ...
    def buffer_rgba(self) -> memoryview: ...
    def get_width_height(self, *, physical: bool = False) -> tuple[int, int]: ...


class Animator:
    """Renders animation frames: the static picture (scene, paths, legend) is drawn
    once, and each frame blits the stick figures and the frame number over it."""

    def __init__(self, su: Setup, tl: Timeline) -> None:
        self.fig, self.panel, self.title = animation_figure(su)
        self.tl = tl
        self.canvas = cast(_AggCanvas, self.fig.canvas)       # animation_figure's: Agg
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)
        self.moving = self.panel.artists() + [self.title]
        self.size: tuple[int, int] = self.canvas.get_width_height()

    def __len__(self) -> int:
        return int(self.tl.frames.shape[1])

    def rgba(self, k: int) -> Pixels:
        """Frame ``k`` as ``(H, W, 4) uint8`` RGBA: a view of the canvas's own
        buffer, valid until the next call."""
        self.canvas.restore_region(self.background)
        self.panel.show(self.tl.frames[:, k])
        self.title.set_text(self.tl.label(k))
        for a in self.moving:
            self.fig.draw_artist(a)
        return np.asarray(self.canvas.buffer_rgba(), np.uint8)

    def image(self, k: int) -> Any:
        from PIL import Image
        return Image.frombuffer("RGBA", self.size, self.rgba(k), "raw", "RGBA", 0,
                                1).convert("RGB")


def write_gif(su: Setup, tl: Timeline, seconds: float) -> bytes:
    """The frames of ``tl``, ``seconds`` apart, as an endlessly looping GIF."""
    from PIL import Image

    anim = Animator(su, tl)
    n = len(anim)
    # one palette for every frame, from the first, middle and last frames (the
    # static picture and each subject's colour), so that colours do not flicker
    picks = sorted({0, n // 2, n - 1})
    w, h = anim.size
    sample = Image.new("RGB", (w, h * len(picks)))
    for i, k in enumerate(picks):
        sample.paste(anim.image(k), (0, h * i))
    palette = sample.quantize(colors=256, method=Image.Quantize.MEDIANCUT,
                              dither=Image.Dither.NONE)
    # frames are kept as palette images only (a byte a pixel): Pillow holds them all
    frames = [anim.image(k).quantize(palette=palette, dither=Image.Dither.NONE)
              for k in range(n)]
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:],
                   duration=gif_durations(n, seconds), loop=0, optimize=False)
    return buf.getvalue()


def ffmpeg_path() -> str | None:
    """The ffmpeg that matplotlib would use (``animation.ffmpeg_path``), or ``None``."""
    from matplotlib.animation import FFMpegWriter, writers

    if not writers.is_available("ffmpeg"):
        return None
    return str(FFMpegWriter.bin_path())


def no_ffmpeg(out: str | Path) -> DrawError:
    """The error for an .mp4 ``out`` without ffmpeg."""
    return DrawError.in_file(
        str(out), None, "cannot write an mp4: mp4 needs ffmpeg, which was not found (on "
        "PATH, or as matplotlib's animation.ffmpeg_path); write .gif or .png instead",
        hint="install ffmpeg (e.g. apt-get install ffmpeg), or give out.gif")


def write_mp4(su: Setup, tl: Timeline, seconds: float, ffmpeg: str,
               out: str | Path) -> bytes:
    """The frames of ``tl``, ``seconds`` apart, as H.264 in an MP4, encoded by
    ``ffmpeg``; its failure is a :class:`~padlc.errors.DrawError` about ``out``."""
    anim = Animator(su, tl)
    w, h = anim.size                                # even: see layout.even
    with tempfile.TemporaryDirectory(prefix="padlc-preview-") as tmp:
        target = Path(tmp) / "preview.mp4"
        cmd = [ffmpeg, "-nostdin", "-loglevel", "error", "-y",
               "-f", "rawvideo", "-pix_fmt", "rgba", "-s", f"{w}x{h}",
               "-framerate", f"{1.0 / seconds:.6g}", "-i", "pipe:0",
               "-an", "-c:v", "h264", "-pix_fmt", "yuv420p", "-movflags", "+faststart",
               "-map_metadata", "-1", "-fflags", "+bitexact", "-f", "mp4", str(target)]
        try:
            proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.PIPE)
        except OSError as e:
            raise DrawError.in_file(str(out), None,
                                    f"cannot run ffmpeg ({ffmpeg}): {e.strerror or e}") from None
        assert proc.stdin is not None
        try:
            for k in range(len(anim)):
                proc.stdin.write(anim.rgba(k).data)
        except BrokenPipeError:
            pass                                    # ffmpeg stopped: its message follows
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        try:
            _, err = proc.communicate()
        except BrokenPipeError:                     # closing the pipe it left
            _, err = b"", proc.stderr.read() if proc.stderr else b""
            proc.wait()
        if proc.returncode != 0 or not target.is_file():
            lines = err.decode("utf-8", "replace").strip().splitlines()
            tail = lines[-1] if lines else f"exit status {proc.returncode}"
            raise DrawError.in_file(str(out), None, f"ffmpeg could not write the mp4: {tail}")
        return target.read_bytes()


def write_sheet(su: Setup, tl: Timeline) -> bytes:
    """A PNG contact sheet: one small panel per frame of ``tl``, in
    :func:`sheet_layout`'s grid, each titled with its frame number."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    st = su.style
    n = tl.frames.shape[1]
    rows, cols = sheet_layout(n)
    pw, ph = panel_size(su)
    dpi = int(st["dpi"])
    width, height = round(cols * pw * dpi), round(rows * ph * dpi)
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    first: Panel | None = None
    fit: Fit | None = None
    for k in range(n):
        r, c = divmod(k, cols)
        x0, y0 = c * pw, (rows - 1 - r) * ph
        if su.view == "perspective":
            box = (x0, y0, pw, ph - 0.25)
        else:
            box = (x0 + 0.38, y0 + 0.25, pw - 0.48, ph - 0.55)
        rect = (box[0] * dpi / width, box[1] * dpi / height, box[2] * dpi / width,
                box[3] * dpi / height)
        panel = Panel(fig, rect, su, small=True, animated=False)
        if su.view == "perspective":
            if fit is None:              # every panel is alike: fit the first, alone
                mx, my = 4 / width, 4 / height         # 4 pixels
                fit = fit_3d(fig, panel, (rect[0] + mx, rect[1] + my,
                                          rect[0] + rect[2] - mx, rect[1] + rect[3] - my))
            else:
                fit.apply(panel)
        panel.show(tl.frames[:, k])
        fig.text((x0 + pw / 2) * dpi / width, (y0 + ph - 0.05) * dpi / height,
                 f"frame {int(tl.labels[k])}", ha="center", va="top",
                 fontsize=st["panel_title_size"])
        first = first or panel
    assert first is not None
    legend(first.ax, su.figures, st, small=True, loc="upper right")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()
