"""Real motion-capture databases of other shapes: several performers, root OFFSETs,
a static Root above the hips, Z-up files, rest poses that are not standing, small
databases, clips too short to use, and the other rigs of ../shared/mocap/other.

The databases are made from the shared CMU clips by editing BVH text
(tests/mocap_fixtures.py, no padlc code), rendered along the example story, and
measured by tests/indep.py: a second BVH reader (bvhio) and its own forward
kinematics, positions against the PCAL's at each frame.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

import indep
import mocap_fixtures as fx
from padlc import pipeline
from padlc.errors import MotionError
from padlc.motion.bvh import write_bvh
from padlc.motion.database import load_database
from padlc.motion.graph import build_graph

SHARED = Path(__file__).resolve().parents[2] / "shared" / "mocap"
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
needs_mocap = pytest.mark.skipif(not (SHARED / "cmu").is_dir(),
                                 reason=f"no shared mocap at {SHARED}")
pytestmark = needs_mocap

BUILDERS: dict[str, Callable[[Path], Path]] = {
    "performers": fx.performers_db,
    "root_offsets": fx.root_offset_db,
    "static_root": fx.static_root_db,
    "z_up": fx.z_up_db,
    "rest_pose": fx.rest_pose_db,
}


@pytest.fixture(scope="module")
def plan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The square example planned once (walks, a run, a wave, a group walk)."""
    out = tmp_path_factory.mktemp("plan") / "square.pcal"
    pipeline.write_plan(pipeline.compile_story(pipeline.read_story(str(EXAMPLES /
                                                                   "square.padl"))), out)
    return out


def _render(plan: Path, db: Path, out: Path) -> dict[str, Path]:
    planned = pipeline.read_plan(str(plan))
    rendering = pipeline.render_document(planned.document, planned.config, str(db),
                                         cache=False)
    paths = {}
    for name, motion in rendering.motions:
        paths[name] = out / f"{name}.bvh"
        write_bvh(str(paths[name]), motion)
    return paths


def _check_render(plan: Path, db: Path, out: Path, deviation: float = 0.05) -> None:
    doc = pipeline.read_plan(str(plan)).document
    for name, bvh in _render(plan, db, out).items():
        take = indep.load(bvh)
        height = doc.subject(name).body.height
        assert indep.up_axis(take) == "y", (name, "the figure must stand upright")
        measured = indep.standing_height(take)
        assert abs(measured / height - 1) <= 0.03, (name, measured, height)
        dev = indep.root_deviation(take, doc, name)
        assert float(dev["mean"]) <= deviation * height, (name, dev["mean"] / height)  # type: ignore[operator]
        floor = indep.floor_height(take, height)
        assert floor["lowest_min"] > -0.03, (name, floor)


@pytest.mark.parametrize("kind", sorted(BUILDERS))
def test_database_kind_renders_upright_at_height_on_the_path(kind: str, plan: Path,
                                                             tmp_path: Path) -> None:
    db = BUILDERS[kind](tmp_path / "db")
    _check_render(plan, db, tmp_path)


def test_performers_are_retargeted_not_refused(tmp_path: Path) -> None:
    db = load_database(fx.performers_db(tmp_path / "db"), cache=False)
    scales = sorted({round(c.info.scale, 3) for c in db.clips if c.info})
    # the reference is the first clip, 02_01_p085: the others are scaled onto its legs
    assert scales == [pytest.approx(0.85 / k, abs=2e-3) for k in (1.15, 1.0, 0.85)]
    assert any("other performers" in w.message for w in db.warnings)
    heights = [c.info.height for c in db.clips if c.info]
    assert max(heights) / min(heights) < 1.05        # one body after retargeting


def test_root_offset_alone_is_not_a_different_skeleton(tmp_path: Path) -> None:
    db = load_database(fx.root_offset_db(tmp_path / "db"), cache=False)
    assert all(c.info is not None and c.info.scale == 1.0 for c in db.clips)


def test_static_root_is_dropped_and_the_hips_carry_the_motion(tmp_path: Path) -> None:
    db = load_database(fx.static_root_db(tmp_path / "db"), cache=False)
    assert db.skeleton.names[0] == "hip"
    assert all(c.info is not None and c.info.dropped == ("Root",) for c in db.clips)
    assert all(c.speed > 10 for c in db.clips)       # walks and runs travel
    assert any("re-rooted" in w.message for w in db.warnings)


def test_z_up_is_found_and_said(tmp_path: Path) -> None:
    db = load_database(fx.z_up_db(tmp_path / "db"), cache=False)
    assert all(c.info is not None and c.info.up == "z" for c in db.clips)
    assert any("stand along z" in w.message for w in db.warnings)
    forced = load_database(tmp_path / "db", cache=False, up="z")
    assert not any("stand along" in w.message for w in forced.warnings)


def test_rest_pose_does_not_make_the_figure_taller(tmp_path: Path) -> None:
    plain = load_database(fx.performers_db(tmp_path / "plain", factors=(1.0,)), cache=False)
    db = load_database(fx.rest_pose_db(tmp_path / "db"), cache=False)
    take = indep.load(next((tmp_path / "db" / "walk").glob("*.bvh")))
    assert indep.rest_extent(take) > 1.15 * indep.standing_height(take)   # the trap is set
    assert db.height == pytest.approx(indep.standing_height(take), rel=0.03)
    assert db.height == pytest.approx(plain.height, rel=0.01)


def test_small_database_keeps_every_clip(tmp_path: Path) -> None:
    db = load_database(fx.one_per_action_db(tmp_path / "db"), cache=False)
    g = build_graph(db)
    assert g.alive.all()
    assert len(db.clips) == len(list((tmp_path / "db").rglob("*.bvh")))
    folder = tmp_path / "two"
    for action in ("walk", "run"):
        (folder / action).mkdir(parents=True)
        for f in sorted((SHARED / "cmu" / action).glob("*.bvh"))[:2]:
            shutil.copy(f, folder / action / f.name)
    g = build_graph(load_database(folder, cache=False))
    assert g.alive.all()                 # median pruning used to drop 1 of 2 per action


def test_short_clip_is_skipped_with_its_reason(tmp_path: Path) -> None:
    db = load_database(fx.short_walk_db(tmp_path / "db"), cache=False)
    assert len(db.skipped) == 1
    file, why = db.skipped[0]
    assert "_short" in file and "frames, fewer than the 10" in why
    only = tmp_path / "only"
    (only / "walk").mkdir(parents=True)
    shutil.copy(next((tmp_path / "db" / "walk").glob("*.bvh")), only / "walk")
    with pytest.raises(MotionError) as info:
        load_database(only, cache=False)
    text = str(info.value)
    assert "no usable clips" in text and "_short" in text and "fewer than the 10" in text
    assert "sub-folders" not in text     # the folder layout was right: do not blame it


def test_different_hierarchies_name_both_files_and_the_joint(tmp_path: Path) -> None:
    folder = tmp_path / "db"
    (folder / "walk").mkdir(parents=True)
    shutil.copy(SHARED / "cmu" / "walk" / "02_01.bvh", folder / "walk")
    shutil.copy(SHARED / "other" / "pymo" / "AV_8Walk_Meredith_HVHA_Rep1.bvh", folder / "walk")
    with pytest.raises(MotionError) as info:
        load_database(folder, cache=False)
    text = str(info.value)
    assert "02_01.bvh" in text and "AV_8Walk" in text
    assert "joint 1 is 'hip'" in text and "'Hips'" in text


OTHER = {  # file, up axis of the file
    "pymo/AV_8Walk_Meredith_HVHA_Rep1.bvh": "y",
    "pybvh/bvh_example.bvh": "z",
    "pybvh/bvh_test3.bvh": "z",
    "pybvh/bvh_test2.bvh": "y",
    "threejs/pirouette.bvh": "y",
}


@pytest.mark.parametrize("name", sorted(OTHER))
def test_other_rigs_load_upright_with_their_roles(name: str, tmp_path: Path) -> None:
    folder = tmp_path / "db"
    (folder / "walk").mkdir(parents=True)
    shutil.copy(SHARED / "other" / name, folder / "walk")
    db = load_database(folder, cache=False)
    c = db.clips[0]
    assert c.info is not None and c.info.up == OTHER[name]
    roles = dict(c.info.roles)
    for role in ("hips", "head", "left_ankle", "right_ankle", "left_knee", "right_knee"):
        assert roles[role], role
    take = indep.load(SHARED / "other" / name)
    assert indep.up_axis(take) == OTHER[name]
    assert db.height == pytest.approx(indep.standing_height(take), rel=0.03)


@pytest.mark.parametrize("name", ["pymo/AV_8Walk_Meredith_HVHA_Rep1.bvh",
                                  "pybvh/bvh_example.bvh"])    # walks (the pirouette is not)
def test_other_rigs_render_upright_at_height(name: str, plan: Path, tmp_path: Path) -> None:
    folder = tmp_path / "db"
    (folder / "walk").mkdir(parents=True)
    shutil.copy(SHARED / "other" / name, folder / "walk")
    doc = pipeline.read_plan(str(plan)).document
    for subject, bvh in _render(plan, folder, tmp_path).items():
        take = indep.load(bvh)
        height = doc.subject(subject).body.height
        assert indep.up_axis(take) == "y"
        assert abs(indep.standing_height(take) / height - 1) <= 0.03


@pytest.mark.parametrize("kind", ["performers", "z_up", "static_root"])
def test_report_agrees_with_the_independent_measure(kind: str, plan: Path,
                                                    tmp_path: Path) -> None:
    """The quality report's position error, floor and frozen frames against the same
    figures measured by tests/indep.py on the written BVH (a second reader, its own
    forward kinematics and its own reading of the PCAL's timing): within 10%, or
    0.5% of height where the figure is near 0.

    The skating ratios are not compared: the report counts ankle and toe joints with
    hysteresis, indep.py also the toe tips' End Sites without it, and they differ 2-3x
    on these renders (issue 13)."""
    db = BUILDERS[kind](tmp_path / "db")
    planned = pipeline.read_plan(str(plan))
    rendering = pipeline.render_document(planned.document, planned.config, str(db),
                                         cache=False)
    reports = {r.subject: r for r in pipeline.measure_rendering(rendering)}
    for name, motion in rendering.motions:
        bvh = tmp_path / f"{name}.bvh"
        write_bvh(str(bvh), motion)
        take = indep.load(bvh)
        rep = reports[name]
        h = planned.document.subject(name).body.height
        dev = indep.root_deviation(take, planned.document, name)
        assert rep.error_mean == pytest.approx(float(dev["mean"]), rel=0.1, abs=0.005 * h)  # type: ignore[arg-type]
        floor = indep.floor_height(take, h)
        assert rep.floor_min == pytest.approx(floor["lowest_min"] * h, abs=0.005 * h)
        # frozen: "no joint moves 1e-4 of height for 0.1 s" against "identical poses":
        # the run ends may differ by a frame each
        assert rep.frozen_frames == pytest.approx(indep.frozen_frames(take)["frozen"],
                                                  rel=0.05, abs=3)
