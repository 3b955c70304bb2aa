"""Feet on the ground under them (padlc.motion.terrain), judged by an independent reader.

A hill made here (3 m high, 40 m long, slopes up to 13 degrees, one glTF terrain mesh);
a walk and a run over it.  Each rendered BVH is read by tests/indep.py (its own forward
kinematics) and every foot point (joints and End Sites) is compared with the ground
under *that point*, read from the scene's own triangles (indep.SceneGround), not with
padlc's grid nor with the PCAL's height under the body.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import indep
from padlc import pipeline
from padlc.cli import cli
from shots import HILL_STORY as STORY
from shots import write_hill as make_hill

H = 1.75


def figures(take: indep.Take, ground: indep.SceneGround) -> dict[str, float]:
    pts = take.points()[:, indep.foot_points(take)]
    low = np.nanmin(indep.heights(take, pts) - ground.under(pts, 0.25 * H), axis=1) / H
    r = indep.root_joint(take)
    rel = take.positions - take.positions[:, r:r + 1]
    step = np.linalg.norm(np.diff(rel, axis=0), axis=2).max(axis=1) / H
    joints = take.positions[:, indep.foot_joints(take)]
    return {"lowest": float(low.min()), "below": int((low < -0.01).sum()),
            "step": float(step.max()),
            "skate": indep.skating_steps_share(take, H, ground.under(joints, 0.25 * H),
                                               band=0.01)}


@pytest.fixture(scope="module")
def hill(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """The hill's story compiled; rendered beside its story, and again from a PCAL
    copied where no story is (the feet on the PCAL's heights under the body)."""
    root = tmp_path_factory.mktemp("hill")
    make_hill(root / "hill.glb")
    (root / "hill.padl").write_text(STORY, encoding="utf-8")
    runner = CliRunner()
    r = runner.invoke(cli, [str(root / "hill.padl"), "-o", str(root / "hill.pcal"), "-q"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(cli, ["render", str(root / "hill.pcal"), "-o", str(root / "on") + "/",
                            "--report", str(root / "rep.json"), "-q"])
    assert r.exit_code == 0, r.output
    alone = root / "alone"
    alone.mkdir()
    shutil.copyfile(root / "hill.pcal", alone / "hill.pcal")
    r = runner.invoke(cli, ["render", str(alone / "hill.pcal"), "-o", str(root / "off") + "/"])
    assert r.exit_code == 0, r.output
    ground = indep.SceneGround(root / "hill.glb")
    out: dict[str, object] = {"root": root, "warned": r.output}
    for tag in ("on", "off"):
        for name in ("ann", "ben"):
            out[f"{tag}/{name}"] = figures(indep.load(root / tag / f"{name}.bvh"), ground)
    return out


@pytest.mark.parametrize("name", ["ann", "ben"])
def test_no_foot_goes_into_the_hill(hill: dict, name: str) -> None:
    on, off = hill[f"on/{name}"], hill[f"off/{name}"]
    assert on["below"] == 0 and on["lowest"] >= -0.01, on
    # on the PCAL's heights alone (the old render), the uphill foot went into the slope
    assert off["below"] > 50 and off["lowest"] < -0.04, off


@pytest.mark.parametrize("name", ["ann", "ben"])
def test_the_legs_do_not_pop_or_skate_more_for_it(hill: dict, name: str) -> None:
    """A leg re-solved to a raised ankle folded and its knee flipped over (0.45 heights
    in a frame) before swinging feet were carried with the body: the largest joint step
    stays about the render's without the ground's."""
    on, off = hill[f"on/{name}"], hill[f"off/{name}"]
    assert on["step"] <= max(1.25 * off["step"], 0.1), (on, off)
    assert on["skate"] <= off["skate"] + 0.01, (on, off)


def test_the_report_reads_the_ground_under_the_feet(hill: dict) -> None:
    import json

    rep = json.loads((hill["root"] / "rep.json").read_text(encoding="utf-8"))
    for subj in rep["subjects"]:
        assert subj["floor_frames"] == 0 and subj["floor_min_h"] >= -0.01, subj


def test_without_the_story_render_says_so(hill: dict) -> None:
    assert "the story is not found" in hill["warned"]
    assert "not on the ground under the foot" in hill["warned"]


def test_flat_ground_is_left_as_it_is(tmp_path: Path) -> None:
    """On flat ground the feet's ground is the body's: the same motion with the grid as
    without it, to the bit."""
    root = Path(__file__).resolve().parents[1] / "examples"
    for f in root.glob("square.*"):
        shutil.copyfile(f, tmp_path / f.name)
    r = CliRunner().invoke(cli, [str(tmp_path / "square.padl"), "-o", str(tmp_path / "s.pcal"),
                                 "-q"])
    assert r.exit_code == 0, r.output
    planned = pipeline.read_plan(str(tmp_path / "s.pcal"))
    assert pipeline.render_grid(planned) == (None, ())      # boxes on flat ground: no grid
    grid, notes = pipeline.render_grid(planned, report=True)
    assert grid is not None and not notes
    with_ground = pipeline.render_document(planned.document, planned.config, grid=grid)
    without = pipeline.render_document(planned.document, planned.config)
    for (_, a), (_, b) in zip(with_ground.motions, without.motions, strict=True):
        assert np.array_equal(a.trans, b.trans) and np.array_equal(a.rot, b.rot)


def test_ground_under_is_ground_at(hill: dict) -> None:
    """The grid's vectorised ground is its per-point one, exactly."""
    g = pipeline.read_plan(str(hill["root"] / "hill.pcal")).grid()
    assert g is not None
    rng = np.random.default_rng(3)
    x = rng.uniform(g.x0 - 2, g.x0 + g.shape[1] * g.cell + 2, 3000)
    z = rng.uniform(g.z0 - 2, g.z0 + g.shape[0] * g.cell + 2, 3000)
    assert np.array_equal(g.ground_under(x, z),
                          np.array([g.ground_at(a, b) for a, b in zip(x, z, strict=True)]))


def test_the_pcal_heights_are_kept(hill: dict, tmp_path: Path) -> None:
    """A PCAL whose heights are not the ground under its paths (edited by hand, or
    planned on a scene changed since) keeps its own heights, the feet standing on them
    plus the ground's rise, and render says so.  Raised by a metre, the hill's render is
    the same render a metre up, within about the planner's drape tolerance (its heights
    keep within 0.02 heights of the ground; the render's feet stand on the ground itself);
    placed by the grid's heights instead, the feet were pulled 0.3-0.44 m below the
    raised PCAL and the hips sank 0.36 m."""
    from dataclasses import replace

    from padlc import pcal

    root = hill["root"]
    doc = pcal.read(str(root / "hill.pcal"))
    up = replace(doc, paths=tuple(replace(p, start=(p.start[0], p.start[1] + 1.0, p.start[2]),
                                          end=(p.end[0], p.end[1] + 1.0, p.end[2]))
                                  for p in doc.paths))
    planned = pipeline.read_plan(str(root / "hill.pcal"))
    grid = planned.grid()
    normal = pipeline.render_document(doc, planned.config, grid=grid)
    raised = pipeline.render_document(up, planned.config, grid=grid)
    assert not [w for w in normal.warnings if "off the scene's ground" in w.message]
    said = [w for w in raised.warnings if "off the scene's ground" in w.message]
    assert len(said) == 2
    import re
    found = re.search(r"up to ([0-9.]+) heights", said[0].message)
    assert found and 0.55 <= float(found[1]) <= 0.6, said[0].message   # 1 m, a 1.75 m body
    for (_, m), (_, n) in zip(normal.motions, raised.motions, strict=True):
        # (the lock's pins come out a little otherwise here and there: a frame's joints
        # up to 0.05 heights apart, in 1 % of them more than 0.02)
        up_by = np.abs(n.positions()[..., 1] - 1.0 - m.positions()[..., 1]) / H
        assert np.median(up_by) <= 0.01 and np.percentile(up_by, 99) <= 0.03, up_by.max()
        assert up_by.max() <= 0.06


def test_a_raised_flat_floor_is_left_as_it_is(tmp_path: Path) -> None:
    """A flat floor at 7.3 (not 0): its grid's ground, a weighted mean of 7.3s, is an ulp
    off the PCAL's 7.3 in places, and that ulp flipped a foot-lock decision (the guard's
    feet moved by up to 0.16 % H over 28 frames); a rise within a ten-thousandth of the
    height is none, and the render is the one without the ground, to the bit."""
    import trimesh

    plane = trimesh.creation.box(extents=(60.0, 0.2, 60.0))
    plane.apply_translation((0.0, 7.2, 0.0))
    s = trimesh.Scene()
    s.add_geometry(plane, node_name="ground", geom_name="ground")
    (tmp_path / "flat.glb").write_bytes(s.export(file_type="glb"))
    (tmp_path / "flat.padl").write_text(
        'scene "flat.glb".\nfps 30.\ncharacter bob: human, height 1.75, width 0.4, arm 0.6.\n'
        "walk, bob, 0-300, (-10, 7.3, -3), target: (10, 7.3, 4).\n"
        "run, bob, 301-500, here, target: (-10, 7.3, 8).\n", encoding="utf-8")
    r = CliRunner().invoke(cli, [str(tmp_path / "flat.padl"), "-o", str(tmp_path / "f.pcal"),
                                 "-q"])
    assert r.exit_code == 0, r.output
    planned = pipeline.read_plan(str(tmp_path / "f.pcal"))
    grid = planned.grid()
    assert grid is not None
    free = ~grid.blocked
    assert np.allclose(grid.ground[free], 7.3)
    with_ground = pipeline.render_document(planned.document, planned.config, grid=grid)
    without = pipeline.render_document(planned.document, planned.config)
    for (_, a), (_, b) in zip(with_ground.motions, without.motions, strict=True):
        assert np.array_equal(a.trans, b.trans) and np.array_equal(a.rot, b.rot)


def test_no_floor_is_nan_not_zero() -> None:
    """Under a blocked cell centre's neighbourhood, or off the grid, the feet's ground is
    unknown (nan: the body's floor is taken), not the blocked cell's 0 (a floor at 7.3
    read as 7.3 units of ground missing under a toe)."""
    from padlc.scene.grid import Grid

    blocked = np.zeros((4, 4), bool)
    blocked[:, 2:] = True
    ground = np.where(blocked, 0.0, 7.3)
    g = Grid(0.0, 0.0, 1.0, blocked, np.full((4, 4), -1, np.int32), ground,
             np.ones((4, 4), np.float32))
    x = np.array([0.5, 1.9, 3.5, 9.0])
    z = np.array([0.5, 1.5, 1.5, 1.0])
    got = g.floor_under(x, z)
    assert got[:2] == pytest.approx([7.3, 7.3]) and np.isnan(got[2:]).all()
    assert g.ground_under(x, z)[2] == 0.0                 # (the planner's: the cell's own)


def test_stats_without_the_story_says_the_feet_are_read_otherwise(hill: dict,
                                                                  tmp_path: Path) -> None:
    root = hill["root"]
    for f in ("ann.bvh", "ann.bvh.padlc.json"):
        shutil.copyfile(root / "on" / f, tmp_path / f)
    shutil.copyfile(root / "hill.pcal", tmp_path / "hill.pcal")
    r = CliRunner().invoke(cli, ["stats", str(tmp_path / "ann.bvh"), "--pcal",
                                 str(tmp_path / "hill.pcal")])
    assert r.exit_code == 0, r.output
    assert "rendered standing on the scene's ground" in r.output
    side = json.loads((root / "on" / "ann.bvh.padlc.json").read_text(encoding="utf-8"))
    assert side["feet"] == "ground"


@pytest.mark.parametrize("case, level", [("slab", True), ("slope", False),
                                         ("slope_flipped", False), ("two_slabs", False)])
def test_render_skips_the_grid_only_on_level_ground(tmp_path: Path, case: str,
                                                    level: bool) -> None:
    """Render builds no grid for boxes on level ground (the feet's ground is the
    PCAL's); a slope is not level whichever way its faces are wound (a mirrored glTF
    node turns them over: taken by its upward faces only, it read as level and the
    render dropped the ground), nor are slabs at two heights."""
    import trimesh

    from padlc.pipeline import _flat
    from padlc.scene.load import load_scene

    s = trimesh.Scene()
    if case in ("slab", "two_slabs"):
        box = trimesh.creation.box(extents=(20.0, 0.5, 20.0))
        box.apply_translation((0.0, -0.25, 0.0))
        s.add_geometry(box, node_name="ground1", geom_name="ground1")
        if case == "two_slabs":
            step = trimesh.creation.box(extents=(5.0, 0.3, 5.0))
            step.apply_translation((0.0, 0.15, 0.0))
            s.add_geometry(step, node_name="ground2", geom_name="ground2")
    else:
        v = np.array([[-10, 0, -10], [10, 0, -10], [10, 5, 10], [-10, 5, 10]], float)
        f = np.array([[0, 2, 1], [0, 3, 2]]) if case == "slope" else np.array([[0, 1, 2],
                                                                               [0, 2, 3]])
        s.add_geometry(trimesh.Trimesh(v, f, process=False), node_name="ground1",
                       geom_name="ground1")
    (tmp_path / "g.glb").write_bytes(s.export(file_type="glb"))
    assert _flat(load_scene(tmp_path / "g.glb")) is level
