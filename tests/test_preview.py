"""The stick-figure preview: GIF, contact-sheet PNG, MP4 (or its clear failure), the views."""

from __future__ import annotations

import io
import math
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from PIL import Image, ImageSequence

from padlc import pcal
from padlc.draw.encode import ffmpeg_path, gif_durations
from padlc.draw.layout import sheet_layout
from padlc.draw.prepare import bone_tours, skeleton_points
from padlc.draw.preview import PREVIEW_STYLE, VIEWS, preview
from padlc.errors import DrawError, PadlcError
from padlc.model import Body
from padlc.motion.skeleton import Motion, Skeleton, qmul
from padlc.scene.model import Circle, Rect, Scene, SceneObject

ROOT = Path(__file__).resolve().parents[1]
CMU = ROOT.parent / "shared" / "mocap" / "cmu"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

# hips -> spine -> head; hips -> left hip -> left knee; hips -> right hip -> right knee
NAMES = ("hips", "spine", "head", "lhip", "lknee", "rhip", "rknee")
PARENTS = np.array([-1, 0, 1, 0, 3, 0, 5], np.int64)
OFFSETS = np.array([[0, 0, 0], [0, 5, 0], [0, 6, 0], [2, 0, 0], [0, -7, 0], [-2, 0, 0],
                    [0, -7, 0]], np.float64)
ENDS = (None, None, (0.0, 3.0, 0.0), None, (0.0, -7.0, 0.0), None, (0.0, -7.0, 0.0))


def _xrot(angle: np.ndarray) -> np.ndarray:
    z = np.zeros_like(angle)
    return np.stack([np.cos(angle / 2), np.sin(angle / 2), z, z], axis=-1)


def walker(frames: int = 60, start: tuple[float, float] = (0.0, 0.0), speed: float = 1.0,
           fps: float = 30.0, swing: float = 0.5) -> Motion:
    """A 7-joint figure 14 high walking along +x, legs swinging about x."""
    rot_y = np.array([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])  # face +x
    skel = Skeleton(NAMES, PARENTS.copy(), OFFSETS.copy(),
                    (("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation",
                      "Yrotation"),) + (("Zrotation", "Xrotation", "Yrotation"),) * 6, ENDS)
    t = np.arange(frames, dtype=np.float64)
    trans = np.broadcast_to(OFFSETS, (frames, 7, 3)).copy()
    trans[:, 0] = np.column_stack([start[0] + speed * t, np.full(frames, 14.0),
                                   np.full(frames, start[1])])
    rot = np.zeros((frames, 7, 4))
    rot[..., 0] = 1.0
    rot[:, 0] = rot_y
    swing = swing * np.sin(t * 2 * math.pi / 30)
    rot[:, 3] = _xrot(swing)
    rot[:, 5] = _xrot(-swing)
    rot[:, 4] = _xrot(np.abs(swing) * 0.6)
    rot[:, 6] = _xrot(np.abs(swing) * 0.6)
    if speed:
        rot[:, 0] = qmul(rot[:, 0], _xrot(0.05 * np.sin(t)))   # a little sway
    return Motion(skel, fps, trans, rot)


def walk_doc(frames: int = 60) -> pcal.Document:
    body = Body("human", 14.0, 4.0, 5.0)
    subjects = (pcal.Subject(1, "alice", body), pcal.Subject(2, "bob", body))
    paths = (pcal.Path(1, (0.0, 0.0, 0.0), (float(frames - 1), 0.0, 0.0), 0, frames - 1,
                       "walk"),
             pcal.Path(2, (10.0, 0.0, 20.0), (30.0, 0.0, 20.0), 0, 19, "walk"),
             pcal.Path(2, (30.0, 0.0, 20.0), (30.0, 0.0, 20.0), 20, 40, "wave"))
    return pcal.Document(30.0, subjects, paths, story="walk.padl", seed=0)


def small_scene() -> Scene:
    box = Rect((25.0, 10.0), (4.0, 3.0), 0.3)
    well = Circle((45.0, 25.0), 3.0)
    return Scene("walk.toml", (
        SceneObject("house", "obstacle", box, 0.0, 12.0, (0.0, 1.0), (1.0, 0.0), "t:1"),
        SceneObject("well", "obstacle", well, 0.0, 4.0, (0.0, 1.0), (1.0, 0.0), "t:2"),
    ))


@pytest.fixture(scope="module")
def pair() -> list[tuple[str, Motion]]:
    """Two subjects of different lengths: bob's motion ends first and holds."""
    return [("alice", walker(60)), ("bob", walker(41, start=(10.0, 20.0), speed=0.5))]


def _frames(path: Path) -> list[Image.Image]:
    with Image.open(path) as im:
        return [f.convert("RGB") for f in ImageSequence.Iterator(im)]


def _png_size(data: bytes) -> tuple[int, int]:
    assert data.startswith(PNG_SIGNATURE)
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


# the geometry ----------------------------------------------------------------

def test_points_include_end_sites_and_tours_cover_every_bone() -> None:
    m = walker(5)
    pts, parents = skeleton_points(m)
    assert pts.shape == (5, 10, 3)
    np.testing.assert_allclose(pts[:, :7], m.positions(), atol=1e-12)
    assert list(parents[7:]) == [2, 4, 6]
    # the head's end site: 3 above the head, the figure stands upright
    np.testing.assert_allclose(pts[0, 7] - pts[0, 2], [0, 3, 0], atol=0.2)
    (tour,) = bone_tours(parents)
    bones = {frozenset(e) for e in zip(tour[:-1], tour[1:], strict=True)}
    assert bones == {frozenset((k, int(p))) for k, p in enumerate(parents) if p >= 0}
    assert tour[0] == tour[-1] == 0


def test_gif_durations_keep_the_total() -> None:
    d = gif_durations(30, 1 / 30)
    assert all(x in (30, 40) for x in d)
    assert sum(d) == 1000
    assert gif_durations(4, 1 / 200) == [20, 20, 20, 20]    # never below 2 cs


def test_sheet_layout() -> None:
    assert sheet_layout(12) == (3, 4)
    assert sheet_layout(1) == (1, 1)
    assert sheet_layout(2) == (1, 2)
    rows, cols = sheet_layout(7)
    assert rows * cols >= 7
    assert (rows - 1) * cols < 7
    with pytest.raises(ValueError):
        sheet_layout(0)


# the outputs -------------------------------------------------------------------

def test_gif_is_animated(tmp_path: Path, pair: list[tuple[str, Motion]]) -> None:
    out = tmp_path / "walk.gif"
    preview(pair, out, doc=walk_doc(), scene=small_scene(), view="top")
    data = out.read_bytes()
    assert data.startswith(b"GIF89a")
    frames = _frames(out)
    assert len(frames) == 60                          # every frame (<= max_frames)
    assert not np.array_equal(np.asarray(frames[0]), np.asarray(frames[30]))
    with Image.open(out) as im:
        assert im.info["loop"] == 0
        assert im.info["duration"] in (30, 40)          # real time at 30 fps
    assert [p.name for p in tmp_path.iterdir()] == ["walk.gif"]     # no temporary left


def test_gif_subsamples_and_times_frames(tmp_path: Path, pair: list[tuple[str, Motion]]
                                         ) -> None:
    out = tmp_path / "few.gif"
    preview(pair, out, view="side", max_frames=10)
    with Image.open(out) as im:
        n = sum(1 for _ in ImageSequence.Iterator(im))
        im.seek(0)
        first = im.info["duration"]
    assert n == 10
    # 59 source frames in 9 steps at 30 fps: about 0.22 s a frame
    assert 200 <= first <= 230
    preview(pair, out, view="side", max_frames=10, fps=5)
    with Image.open(out) as im:
        assert im.info["duration"] == 200


def test_png_contact_sheet(tmp_path: Path, pair: list[tuple[str, Motion]]) -> None:
    out = tmp_path / "sheet.png"
    preview(pair, out, view="perspective", sheet=12)
    data = out.read_bytes()
    pw, ph = PREVIEW_STYLE["panel"]
    dpi = PREVIEW_STYLE["dpi"]
    assert _png_size(data) == (round(4 * pw * dpi), round(3 * ph * dpi))   # 4 x 3 panels
    with Image.open(out) as im:
        im.load()
        assert im.mode in ("RGB", "RGBA")
        assert "Software" not in im.info
    # a sheet of 2D panels is as many panels wide; the side view of a walk is flat
    preview(pair, tmp_path / "side.png", view="side", sheet=6)
    w, h = _png_size((tmp_path / "side.png").read_bytes())
    rows, cols = sheet_layout(6)
    assert w == round(cols * pw * dpi)
    assert h % rows == 0
    assert h < w / 2


@pytest.mark.parametrize("view", VIEWS)
def test_each_view(tmp_path: Path, pair: list[tuple[str, Motion]], view: str) -> None:
    doc, scene = walk_doc(), small_scene()
    gif = tmp_path / f"{view}.gif"
    preview(pair, gif, doc=doc, scene=scene, view=view, max_frames=8)
    frames = _frames(gif)
    assert len(frames) == 8
    png = tmp_path / f"{view}.png"
    preview(pair, png, doc=doc, scene=scene, view=view, sheet=4)
    assert _png_size(png.read_bytes())[0] == round(2 * PREVIEW_STYLE["panel"][0] * 100)


def test_top_view_over_a_grid(tmp_path: Path, pair: list[tuple[str, Motion]]) -> None:
    from padlc.scene.grid import build_grid

    scene = small_scene()
    grid = build_grid(scene, extra_points=np.array([[-5.0, -5.0], [65.0, 35.0]]))
    out = tmp_path / "grid.gif"
    preview(pair, out, doc=walk_doc(), grid=grid, scene=scene, view="top", max_frames=5)
    assert len(_frames(out)) == 5


def _dark_where(a: Image.Image, b: Image.Image) -> tuple[float, float]:
    """(row, column) centre of the pixels much darker in ``a`` than in ``b``."""
    la = np.asarray(a.convert("L"), np.float64)
    lb = np.asarray(b.convert("L"), np.float64)
    rows, cols = np.nonzero(lb - la > 40)
    assert rows.size > 20, rows.size
    return float(np.median(rows)), float(np.median(cols))


@pytest.mark.parametrize("suffix", [".gif", ".png"])
@pytest.mark.parametrize("view", ["top", "perspective"])
def test_the_scene_is_seen_from_above(tmp_path: Path, view: str, suffix: str) -> None:
    """x to the right and +z toward the bottom, as a camera above the scene sees
    it (the planner's map too); the perspective is that view tilted toward the
    viewer.  Two pictures, an obstacle at (+x, +z) in one and at (-x, -z) in the
    other (the limits come from the figure and the path, not the obstacles)."""
    from padlc.scene.grid import build_grid

    body = Body("human", 14.0, 4.0, 5.0)
    doc = pcal.Document(30.0, (pcal.Subject(1, "alice", body),),
                        (pcal.Path(1, (-40.0, 0.0, -40.0), (40.0, 0.0, 40.0), 0, 9, "walk"),))
    pictures = []
    for sign in (1.0, -1.0):
        box = Rect((25.0 * sign, 25.0 * sign), (6.0, 6.0), 0.0)
        scene = Scene("t", (SceneObject("box", "obstacle", box, 0.0, 8.0, (0.0, 1.0),
                                        (1.0, 0.0), "t"),))
        grid = build_grid(scene, extra_points=np.array([[-45.0, -45.0], [45.0, 45.0]]))
        out = tmp_path / f"{sign:+.0f}{suffix}"
        preview([("alice", walker(10, speed=0.0))], out, doc=doc, grid=grid, scene=scene,
                view=view, max_frames=1, sheet=1)
        pictures.append(_frames(out)[0])
    plus_row, plus_col = _dark_where(pictures[0], pictures[1])
    minus_row, minus_col = _dark_where(pictures[1], pictures[0])
    assert plus_row > minus_row + 20                  # +z: lower in the picture
    assert plus_col > minus_col + 20                  # +x: to the right


def _colour_pixels(img: Image.Image, colour: str, tol: int = 40) -> int:
    from matplotlib.colors import to_rgb
    target = np.array(to_rgb(colour)) * 255
    a = np.asarray(img, np.float64)
    return int((np.abs(a - target).max(axis=-1) < tol).sum())


def test_two_subjects_in_one_picture(tmp_path: Path, pair: list[tuple[str, Motion]]) -> None:
    from padlc.draw.style import subject_colour

    out = tmp_path / "two.gif"
    preview(pair, out, view="side", max_frames=4)
    last = _frames(out)[-1]
    for k in (0, 1):
        assert _colour_pixels(last, subject_colour(k)) > 50, k
    # one subject alone: the other colour is not drawn (beyond the legend's sample)
    preview(pair[:1], out, view="side", max_frames=4)
    alone = _frames(out)[-1]
    assert _colour_pixels(alone, subject_colour(1)) < 10


def test_shorter_motion_holds_its_last_frame(tmp_path: Path) -> None:
    short = [("alice", walker(20))]
    both = [("alice", walker(20)), ("bob", walker(60, start=(0.0, 200.0), speed=0.0,
                                                             swing=0.0))]
    a, b = tmp_path / "a.gif", tmp_path / "b.gif"
    preview(both, a, view="side", max_frames=60)
    frames = _frames(a)
    assert len(frames) == 60
    # alice ends at frame 19: after it, the side-view picture no longer changes
    # (bob stands still), apart from the frame counter at the top
    crop = (0, 60, frames[0].width, frames[0].height)
    late = [np.asarray(f.crop(crop)) for f in frames[25:]]
    assert all(np.array_equal(late[0], x) for x in late[1:])
    assert not np.array_equal(np.asarray(frames[0].crop(crop)), late[0])
    preview(short, b, view="side", max_frames=60)
    assert len(_frames(b)) == 20


def test_cjk_names_draw_without_glyph_warnings(tmp_path: Path) -> None:
    """A subject 小明 (the legend) and an obstacle 房子 (its name): drawn in a font
    that has the glyphs if one is installed, else quietly as empty boxes
    (pytest turns any warning into an error)."""
    box = Rect((25.0, 10.0), (4.0, 3.0), 0.3)
    scene = Scene("t", (SceneObject("房子", "obstacle", box, 0.0, 12.0, (0.0, 1.0), (1.0, 0.0),
                                    "t"),))
    for view in VIEWS:
        for suffix in (".gif", ".png"):
            out = tmp_path / f"{view}{suffix}"
            preview([("小明", walker(10))], out, scene=scene, view=view, max_frames=2, sheet=2)
            assert out.stat().st_size > 1000


def test_deterministic(tmp_path: Path, pair: list[tuple[str, Motion]]) -> None:
    doc, scene = walk_doc(), small_scene()
    for suffix, view in ((".gif", "top"), (".png", "perspective"), (".gif", "perspective")):
        one, two = tmp_path / f"one{suffix}", tmp_path / f"two{suffix}"
        preview(pair, one, doc=doc, scene=scene, view=view, max_frames=12, sheet=6)
        preview(pair, two, doc=doc, scene=scene, view=view, max_frames=12, sheet=6)
        assert one.read_bytes() == two.read_bytes(), (suffix, view)


def test_bad_arguments(tmp_path: Path, pair: list[tuple[str, Motion]]) -> None:
    for name in ("out.jpg", "out", "out.svg"):
        with pytest.raises(ValueError, match=r"\.gif, \.mp4 or \.png"):
            preview(pair, tmp_path / name)
    with pytest.raises(ValueError, match="unknown view"):
        preview(pair, tmp_path / "x.gif", view="front")
    with pytest.raises(ValueError):
        preview([], tmp_path / "x.gif")
    with pytest.raises(ValueError):
        preview(pair, tmp_path / "x.gif", max_frames=0)
    with pytest.raises(ValueError):
        preview(pair, tmp_path / "x.png", sheet=0)
    with pytest.raises(ValueError):
        preview(pair, tmp_path / "x.gif", fps=0.0)
    with pytest.raises(PadlcError, match="folder"):
        preview(pair, tmp_path / "missing" / "x.gif")
    assert list(tmp_path.iterdir()) == []


def test_mp4_writes_or_says_it_needs_ffmpeg(tmp_path: Path,
                                           pair: list[tuple[str, Motion]]) -> None:
    out = tmp_path / "walk.mp4"
    if ffmpeg_path() is None:
        with pytest.raises(DrawError, match=r"mp4 needs ffmpeg.*\.gif or \.png"):
            preview(pair, out, max_frames=6)
        assert not out.exists()
    else:
        preview(pair, out, max_frames=6)
        assert out.read_bytes()[4:8] == b"ftyp"


def test_mp4_without_ffmpeg(tmp_path: Path, pair: list[tuple[str, Motion]]) -> None:
    with matplotlib.rc_context({"animation.ffmpeg_path": str(tmp_path / "no-ffmpeg")}):
        assert ffmpeg_path() is None
        with pytest.raises(DrawError) as e:
            preview(pair, tmp_path / "walk.mp4")
    assert "walk.mp4" in str(e.value)
    assert "needs ffmpeg" in str(e.value)


def test_mp4_when_ffmpeg_fails(tmp_path: Path, pair: list[tuple[str, Motion]]) -> None:
    fake = tmp_path / "ffmpeg"
    fake.write_text("#!/bin/sh\necho 'broken encoder' >&2\nexit 3\n")
    fake.chmod(0o755)
    with matplotlib.rc_context({"animation.ffmpeg_path": str(fake)}):
        with pytest.raises(DrawError, match="ffmpeg could not write the mp4: broken encoder"):
            preview(pair, tmp_path / "walk.mp4", max_frames=4)
    assert not (tmp_path / "walk.mp4").exists()


# a real animation ----------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.skipif(not CMU.is_dir(), reason=f"no CMU clips at {CMU}")
def test_cmu_village_top_view(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from padlc.draw.style import subject_colour
    from padlc.motion.render import prepare, render
    from padlc.padl import read_story
    from padlc.plan import plan_story

    monkeypatch.setenv("PADLC_CACHE", str(tmp_path / "cache"))
    plan = plan_story(read_story(ROOT / "examples" / "village.padl"))
    doc = plan.document
    db, graph = prepare(str(CMU))
    motions, _ = render(doc, db, graph)
    assert [n for n, _ in motions] == ["alice", "bob"]
    out = tmp_path / "village.gif"
    preview(motions, out, doc=doc, grid=plan.grid, scene=plan.scene, view="top",
            max_frames=100)
    frames = _frames(out)
    assert len(frames) == 100                         # 391 frames, subsampled
    for k in (0, 1):
        assert _colour_pixels(frames[50], subject_colour(k)) > 30
    sheet = tmp_path / "village.png"
    preview(motions, sheet, doc=doc, grid=plan.grid, scene=plan.scene, view="top")
    with Image.open(io.BytesIO(sheet.read_bytes())) as im:
        assert im.size[0] == round(4 * PREVIEW_STYLE["panel"][0] * 100)
