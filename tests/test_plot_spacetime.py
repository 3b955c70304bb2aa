"""The space-time view (--plot-view spacetime): the numbers it draws, formats,
determinism, the colourbar, the subjects filter, and awkward documents."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from padlc import pcal
from padlc.draw.spacetime import (
    LEGEND_SUBJECTS,
    MAX_PAIR_LINES,
    plot_spacetime,
    render_spacetime,
    spacetime,
    spacetime_figure,
)
from padlc.draw.style import drawing
from padlc.errors import DrawError, PadlcError
from padlc.model import Body
from padlc.padl import read_story
from padlc.pcal import Document, Subject
from padlc.pcal import Path as PcalPath
from padlc.plan import Plan, plan_story
from padlc.scene.model import Rect, Scene, SceneObject

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "square.padl"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
RADII = {"alice": 3.0, "bob": 3.0, "carol": 3.0}


def _walk(sid: int, a: tuple[float, float], b: tuple[float, float], f0: int, f1: int,
          action: str = "walk", statement: int = 1) -> PcalPath:
    return PcalPath(sid, (a[0], 0.0, a[1]), (b[0], 0.0, b[1]), f0, f1, action,
                    (("statement", float(statement)),))


def crossing() -> Document:
    """alice walks east along z = 0 and bob south along x = 0, frames 0-100, both
    through (0, 0) at frame 50 (bob one frame later); carol stands still at
    (30, 30) for frames 0-59 (a wait), then walks to (60, 30) by frame 100."""
    body = Body("human", 30.0, 4.0, 10.0)
    subjects = (Subject(1, "alice", body), Subject(2, "bob", body), Subject(3, "carol", body))
    paths = (
        _walk(1, (-50.0, 0.0), (50.0, 0.0), 0, 100),
        _walk(2, (0.0, -51.0), (0.0, 49.0), 0, 100, statement=2),
        _walk(3, (30.0, 30.0), (30.0, 30.0), 0, 59, action="stand", statement=3),
        _walk(3, (30.0, 30.0), (60.0, 30.0), 60, 100, statement=4),
    )
    return Document(30.0, subjects, paths, story="crossing.padl")


@pytest.fixture(scope="module")
def doc() -> Document:
    d = crossing()
    assert pcal.validate(d) == []
    return d


@pytest.fixture(scope="module")
def plan() -> Plan:
    return plan_story(read_story(EXAMPLE))


# ---------------------------------------------------------------------------
# the numbers

def test_tracks_follow_the_pcal(doc: Document) -> None:
    st = spacetime(doc, radii=RADII)
    assert [t.name for t in st.tracks] == ["alice", "bob", "carol"]
    assert st.frames == 101
    alice, bob, carol = st.tracks
    assert np.allclose(alice.xz[50], (0.0, 0.0))
    assert np.allclose(alice.arc[[0, 50, 100]], (0.0, 50.0, 100.0))
    # carol's wait: one stationary segment, flat in the x-t panel, then a slope
    assert carol.waits == ((30.0, 30.0, 0, 59),)
    assert np.allclose(carol.arc[:60], 0.0)
    assert carol.arc[100] == pytest.approx(30.0)
    assert np.all(np.diff(carol.arc[60:]) > 0)            # the walk starts at frame 60


def test_closest_approach(doc: Document) -> None:
    st = spacetime(doc, radii=RADII)
    c = st.closest
    assert c is not None
    assert (c.a, c.b) == ("alice", "bob")
    # alice at (-50 + f, 0), bob at (0, -51 + f): frames 50 and 51 tie, the first wins
    assert c.frame == 50
    assert c.distance == pytest.approx(1.0)
    assert (c.pa, c.pb) == ((0.0, 0.0), (0.0, -1.0))
    assert c.ratio == pytest.approx(c.distance / 6.0)
    names = {(a, b) for a, b, _ in st.pairs}
    assert names == {("alice", "bob"), ("alice", "carol"), ("bob", "carol")}
    for _, _, ratio in st.pairs:
        assert np.nanmin(ratio) >= c.ratio
    assert np.nanmin(st.nearest) == pytest.approx(c.ratio)


def test_radii_default_to_half_the_min_pose(doc: Document) -> None:
    st = spacetime(doc)
    assert [t.radius for t in st.tracks] == [3.0, 3.0, 3.0]       # 1.5 * width 4, halved
    wide = spacetime(doc, radii={"alice": 10.0, "bob": 5.0})
    assert wide.tracks[0].radius == 10.0 and wide.tracks[2].radius == 3.0
    assert wide.closest is not None and wide.closest.ratio == pytest.approx(
        wide.closest.distance / 15.0)


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_bad_radius(doc: Document, bad: float) -> None:
    with pytest.raises(DrawError, match="radius of 'bob'"):
        spacetime(doc, radii={"bob": bad})


def test_a_cut_breaks_the_line() -> None:
    """A jump to a new start on the next frame (a cut) is not walked: no arc length."""
    body = Body()
    d = Document(30.0, (Subject(1, "alice", body),), (
        _walk(1, (0.0, 0.0), (10.0, 0.0), 0, 10),
        _walk(1, (100.0, 0.0), (110.0, 0.0), 11, 21, statement=2),
    ))
    (t,) = spacetime(d).tracks
    assert t.breaks[11] and not t.breaks[10]
    assert t.arc[21] == pytest.approx(20.0)


# ---------------------------------------------------------------------------
# the pictures

@pytest.fixture(scope="module")
def drawn(doc: Document) -> dict[str, bytes]:
    return {f"{fmt}{run}": render_spacetime(doc, fmt, radii=RADII)
            for run in (1, 2) for fmt in ("png", "svg")}


def test_png_and_svg(drawn: dict[str, bytes]) -> None:
    png = drawn["png1"]
    assert png.startswith(PNG_SIGNATURE)
    width = int.from_bytes(png[16:20], "big")
    height = int.from_bytes(png[20:24], "big")
    assert 1500 < width < 3500 and 700 < height < 2000
    root = ET.fromstring(drawn["svg1"])
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    assert b"<dc:date>" not in drawn["svg1"]


def test_deterministic(drawn: dict[str, bytes]) -> None:
    assert drawn["svg1"] == drawn["svg2"]
    assert drawn["png1"] == drawn["png2"]


def _colourbar(doc: Document, **kw: object) -> tuple[float, float]:
    with drawing(["x"]):
        fig = spacetime_figure(doc, **kw)  # type: ignore[arg-type]
        (cax,) = [ax for ax in fig.axes if ax.get_ylabel() == "frame"]
        lo, hi = cax.get_ylim()
    return lo, hi


def test_colourbar_spans_the_frames(doc: Document) -> None:
    assert _colourbar(doc) == (0.0, 100.0)
    # one colour scale for any choice of subjects: frames 0 .. the document's last
    assert _colourbar(doc, subjects=["carol"]) == (0.0, 100.0)


def test_colourbar_of_the_paths_is_the_same_scale(doc: Document) -> None:
    from matplotlib.collections import LineCollection

    with drawing(["x"]):
        fig = spacetime_figure(doc)
        top = fig.axes[0]
        lines = [c for c in top.collections if isinstance(c, LineCollection)]
        assert len(lines) == 1
        for lc in lines:
            assert (lc.norm.vmin, lc.norm.vmax) == (0.0, 100.0)
            values = np.asarray(lc.get_array())
            assert values.min() >= 0.0 and values.max() <= 100.0


def test_subjects_filter(doc: Document, drawn: dict[str, bytes]) -> None:
    assert [t.name for t in spacetime(doc, ["carol", "alice"]).tracks] == ["alice", "carol"]
    assert [t.name for t in spacetime(doc, ["bob", "bob"]).tracks] == ["bob"]
    assert [t.name for t in spacetime(doc, []).tracks] == ["alice", "bob", "carol"]
    one = render_spacetime(doc, "svg", ["alice"], radii=RADII)
    assert one.count(b"<path") < drawn["svg1"].count(b"<path")
    # the order asked for does not matter: subjects are drawn in document order
    assert render_spacetime(doc, "svg", ["bob", "alice"], radii=RADII) == \
        render_spacetime(doc, "svg", ["alice", "bob"], radii=RADII)
    # two of three: their closest approach only
    st = spacetime(doc, ["alice", "carol"])
    assert st.closest is not None and (st.closest.a, st.closest.b) == ("alice", "carol")


def test_unknown_subject(doc: Document, tmp_path: Path) -> None:
    with pytest.raises(DrawError, match=r"no subject 'carl' \(subjects: alice, bob, carol\)") \
            as info:
        plot_spacetime(doc, tmp_path / "st.png", subjects=["alice", "carl"])
    assert isinstance(info.value, PadlcError)               # the CLI shows it, exit 1
    assert info.value.first.hint == "did you mean 'carol'?"
    assert "error: the PCAL has no subject 'carl'" in info.value.render()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["st.pdf", "st", "st.png.txt"])
def test_bad_suffix(doc: Document, tmp_path: Path, name: str) -> None:
    with pytest.raises(ValueError, match=r"space-time view .*\.png or \.svg"):
        plot_spacetime(doc, tmp_path / name)
    assert list(tmp_path.iterdir()) == []


def test_unknown_format(doc: Document) -> None:
    with pytest.raises(ValueError, match="use png or svg"):
        render_spacetime(doc, "pdf")


def test_written_atomically(doc: Document, tmp_path: Path, drawn: dict[str, bytes]) -> None:
    out = tmp_path / "ST.SVG"
    plot_spacetime(doc, out)
    ET.fromstring(out.read_bytes())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ST.SVG"]


# ---------------------------------------------------------------------------
# the compiled example

def test_compiled_example(plan: Plan, tmp_path: Path) -> None:
    for run in (1, 2):
        for suffix in (".png", ".svg"):
            plot_spacetime(plan, tmp_path / f"st{run}{suffix}")
    assert (tmp_path / "st1.png").read_bytes().startswith(PNG_SIGNATURE)
    assert (tmp_path / "st1.svg").read_bytes() == (tmp_path / "st2.svg").read_bytes()
    assert (tmp_path / "st1.png").read_bytes() == (tmp_path / "st2.png").read_bytes()
    ET.fromstring((tmp_path / "st1.svg").read_bytes())
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    # bob waves in place first (a stationary path): a wait of frames 0-60
    bob = spacetime(plan.document, ["bob"]).tracks[0]
    assert bob.waits[0][2:] == (0, 60)
    assert np.allclose(bob.arc[:61], 0.0)
    doc = plan.document
    assert _colourbar(doc, subjects=["bob"]) == (0.0, float(doc.frame_count - 1))


def test_compiled_example_one_subject(plan: Plan, tmp_path: Path) -> None:
    plot_spacetime(plan, tmp_path / "alice.png", subjects=["alice"])
    plot_spacetime(plan, tmp_path / "all.png")
    assert (tmp_path / "alice.png").read_bytes() != (tmp_path / "all.png").read_bytes()
    with pytest.raises(DrawError, match="no subject 'carol'"):
        plot_spacetime(plan, tmp_path / "x.png", subjects=["carol"])


def test_the_document_read_back_draws_the_same(plan: Plan) -> None:
    """From the PCAL text, as padlc reads it, the same picture (no scene: the document)."""
    back = pcal.loads(pcal.dumps(plan.document))
    assert render_spacetime(back, "svg") == render_spacetime(plan.document, "svg")


# ---------------------------------------------------------------------------
# awkward documents

def test_one_subject_that_never_moves(tmp_path: Path) -> None:
    d = Document(24.0, (Subject(1, "statue", Body()),),
                 (_walk(1, (5.0, 5.0), (5.0, 5.0), 0, 47, action="stand"),))
    st = spacetime(d)
    assert st.closest is None and st.pairs == ()
    assert np.allclose(st.tracks[0].arc, 0.0)
    for suffix in (".png", ".svg"):
        plot_spacetime(d, tmp_path / f"s{suffix}")
        assert (tmp_path / f"s{suffix}").stat().st_size > 1000


def test_no_paths_and_no_subjects(tmp_path: Path) -> None:
    d = Document(30.0, (Subject(1, "alice", Body()), Subject(2, "bob", Body())), ())
    assert spacetime(d).frames == 0
    plot_spacetime(d, tmp_path / "empty.png")
    plot_spacetime(Document(30.0, (), ()), tmp_path / "none.svg")
    ET.fromstring((tmp_path / "none.svg").read_bytes())


def test_a_subject_without_paths_beside_one_with() -> None:
    d = Document(30.0, (Subject(1, "alice", Body()), Subject(2, "ghost", Body())),
                 (_walk(1, (0.0, 0.0), (10.0, 0.0), 5, 20),))
    st = spacetime(d)
    assert st.closest is None
    assert not st.tracks[1].covered.any()
    assert np.isnan(st.tracks[0].arc[:5]).all()          # before its first path: nothing
    assert render_spacetime(d, "png").startswith(PNG_SIGNATURE)


def test_a_single_frame() -> None:
    d = Document(30.0, (Subject(1, "a", Body()), Subject(2, "b", Body())),
                 (_walk(1, (0.0, 0.0), (0.0, 0.0), 0, 0, action="stand"),
                  _walk(2, (9.0, 0.0), (9.0, 0.0), 0, 0, action="stand")))
    st = spacetime(d)
    assert st.frames == 1 and st.closest is not None and st.closest.frame == 0
    assert render_spacetime(d, "svg").startswith(b"<?xml")


def test_over_a_scene_without_a_grid(doc: Document) -> None:
    scene = Scene("test", (SceneObject("box", "obstacle", Rect((20.0, -20.0), (6.0, 4.0), 0.0),
                                       0.0, 5.0, (0.0, 1.0), (1.0, 0.0), "test"),))
    with drawing(["box"]):
        fig = spacetime_figure(doc, scene=scene)
        top = fig.axes[0]
        assert [t.get_text() for t in top.texts if t.get_text() == "box"] == ["box"]
        assert top.images                                   # the grid, drawn as the map does


def test_many_subjects(tmp_path: Path) -> None:
    """200 subjects crossing a square: it draws, no legend of names, quickly enough."""
    n, frames = 200, 120
    rng = np.random.default_rng(7)
    subjects = tuple(Subject(k + 1, f"s{k}", Body()) for k in range(n))
    paths = []
    for k in range(n):
        a, b = rng.uniform(-200, 200, 2), rng.uniform(-200, 200, 2)
        if k % 10 == 0:                                     # some wait, then walk
            paths.append(_walk(k + 1, (a[0], a[1]), (a[0], a[1]), 0, 29, action="stand"))
            paths.append(_walk(k + 1, (a[0], a[1]), (b[0], b[1]), 30, frames - 1,
                               statement=2))
        else:
            paths.append(_walk(k + 1, (a[0], a[1]), (b[0], b[1]), 0, frames - 1))
    d = Document(30.0, subjects, tuple(paths))
    st = spacetime(d)
    # the closest approach, brute force over every pair and frame from the PCAL
    from padlc.motion.measures import plan_track

    xz = np.stack([plan_track(d.paths_of(s.id), frames)[0][:, [0, 2]] for s in subjects])
    dist = np.hypot(*np.moveaxis(xz[:, None] - xz[None, :], -1, 0))      # (n, n, F)
    dist[np.arange(n), np.arange(n)] = np.inf
    ratio = dist / 6.0                               # radii 3 + 3: half the MIN pose of Body()
    assert st.closest is not None
    assert st.closest.ratio == pytest.approx(float(ratio.min()))
    i, j = int(st.closest.a[1:]), int(st.closest.b[1:])
    assert ratio[i, j, st.closest.frame] == pytest.approx(float(ratio.min()))
    assert np.allclose(st.nearest, ratio.min(axis=(0, 1)))
    assert st.pair_count == n * (n - 1) // 2
    assert len(st.pairs) == MAX_PAIR_LINES            # the first pairs only are kept
    with drawing(["x"]):
        fig = spacetime_figure(d)
        legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
        labels = {t.get_text() for lg in legends for t in lg.get_texts()}
        assert not labels & {s.name for s in subjects}
    few = spacetime_figure(crossing())
    labels = {t.get_text() for ax in few.axes if ax.get_legend() is not None
              for t in ax.get_legend().get_texts()}
    assert {"alice", "bob", "carol"} <= labels
    assert LEGEND_SUBJECTS >= 3
    plot_spacetime(d, tmp_path / "many.png")
    assert (tmp_path / "many.png").stat().st_size > 10_000


def test_lines_through_the_path_ends_are_the_lines_through_every_frame(plan: Plan) -> None:
    """The drawn lines keep only the frames where a path starts or ends (and the
    ends of each run): between them the PCAL position and the arc length are
    linear in the frame, so nothing is lost."""
    from padlc.draw.spacetime import _frames, _runs

    st = spacetime(plan.document)
    for t in st.tracks:
        for a, b in _runs(t, st.frames):
            kept = _frames(t, a, b - 1)
            every = np.arange(a, b)
            for values in (t.xz[:, 0], t.xz[:, 1], t.arc):
                assert np.allclose(np.interp(every, kept, values[kept]), values[a:b],
                                   atol=1e-9)
