"""tests/mocap_fixtures.py: the temporary clip databases are what they claim, measured with
tests/indep.py (never with padlc's motion code).  Built under tmp_path from the shared CMU
clips, which are only read."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))
import indep  # noqa: E402
import mocap_fixtures as mf  # noqa: E402

pytestmark = pytest.mark.skipif(not mf.CMU.is_dir(), reason="the shared mocap set is not here")
TOL = 1e-3                     # units (about cm): six written decimals, float64 FK


@pytest.fixture(scope="module")
def walk() -> indep.Take:
    return indep.load(mf.CMU / "walk" / "02_01.bvh")


def _same_motion(take: indep.Take, ref: indep.Take, fn=lambda p: p) -> float:
    """Largest distance between ``take``'s joints and ``fn`` of ``ref``'s (a leading inserted
    joint of ``take`` skipped)."""
    skip = len(take.names) - len(ref.names)
    assert take.names[skip:] == ref.names
    return float(np.abs(take.positions[:, skip:] - fn(ref.positions)).max())


def _clips(db: Path) -> list[str]:
    return sorted(str(p.relative_to(db)) for p in db.rglob("*.bvh"))


def test_round_trip_keeps_the_motion(tmp_path: Path, walk: indep.Take) -> None:
    out = tmp_path / "copy.bvh"
    out.write_text(mf.dumps(mf.read(mf.CMU / "walk" / "02_01.bvh")))
    assert _same_motion(indep.load(out), walk) < TOL


def test_performers_scale_height(tmp_path: Path, walk: indep.Take) -> None:
    db = mf.performers_db(tmp_path / "db", (0.85, 1.0, 1.15))
    assert len(_clips(db)) == 2 * 2 * 3 and (db / "run").is_dir()
    h = indep.standing_height(walk.cut(5))
    for k in (0.85, 1.0, 1.15):
        take = indep.load(db / "walk" / f"02_01_p{round(k * 100):03d}.bvh")
        assert _same_motion(take, walk, lambda p, k=k: p * k) < TOL
        assert indep.standing_height(take.cut(5)) == pytest.approx(k * h, rel=1e-4)
        assert indep.up_axis(take) == "y"
    # every performer has the same topology, different bone lengths
    a, b = (mf.read(db / "walk" / f"02_01_p{p}.bvh") for p in ("085", "115"))
    assert a.joints == b.joints and a.channels == b.channels
    assert not np.allclose(a.offset(a.offset_lines[3][0]), b.offset(b.offset_lines[3][0]))


def test_root_offsets_differ_and_nothing_else(tmp_path: Path, walk: indep.Take) -> None:
    db = mf.root_offset_db(tmp_path / "db")
    offs = [indep.load(db / "walk" / f"02_01_o{k}.bvh").offsets[0] for k in range(3)]
    assert np.allclose(offs[2], [0, 85, 0]) and np.allclose(offs[1], [3, 0, -2])
    for k in range(3):
        a = (db / "walk" / f"02_01_o{k}.bvh").read_text().splitlines()
        b = (db / "walk" / "02_01_o0.bvh").read_text().splitlines()
        assert [i for i, (x, y) in enumerate(zip(a, b, strict=True)) if x != y] == \
            ([] if k == 0 else [3])
        # the root has position channels: for bvhio and indep the channels replace the OFFSET
        assert _same_motion(indep.load(db / "walk" / f"02_01_o{k}.bvh"), walk) < TOL


@pytest.mark.parametrize("channels, rotation, offset", [
    (0, (0, 0, 0), (0, 0, 0)),
    (3, (0, 0, 0), (0, 0, 0)),
    (6, (0, 0, 0), (0, 0, 0)),
    (0, (0, 0, 0), (12, 0, -7)),
    (6, (0, 30, 0), (10, 0, 0)),
    (3, (90, 0, 0), (0, 0, 0)),            # a Z-up take through a rotated static root
])
def test_static_root_above_hip(tmp_path: Path, walk: indep.Take, channels: int,
                               rotation: tuple, offset: tuple) -> None:
    db = mf.static_root_db(tmp_path / "db", channels, offset, rotation)
    take = indep.load(db / "walk" / "02_01.bvh")
    assert take.names[:2] == ["Root", "hip"] and len(take.channels[0]) == channels
    assert len(take.channels[1]) == 6
    assert indep.root_joint(take) == 1                      # the hips, by name
    r = Rotation.from_euler("ZXY", [rotation[2], rotation[0], rotation[1]], degrees=True)
    assert _same_motion(take, walk, lambda p: p @ r.as_matrix().T + offset) < TOL
    assert np.ptp(take.positions[:, 0], axis=0).max() == 0          # Root does not move
    assert indep.up_axis(take) == ("z" if rotation[0] == 90 else "y")


def test_z_up_copy(tmp_path: Path, walk: indep.Take) -> None:
    db = mf.z_up_db(tmp_path / "db")
    take = indep.load(db / "walk" / "02_01.bvh")
    assert indep.up_axis(take) == "z"
    assert _same_motion(take, walk, lambda p: p @ mf.Z_UP.as_matrix().T) < TOL
    assert indep.standing_height(take.cut(5)) == pytest.approx(
        indep.standing_height(walk.cut(5)), rel=1e-5)
    assert np.allclose(take.positions[0, 0], [walk.positions[0, 0, 0], -walk.positions[0, 0, 2],
                                              walk.positions[0, 0, 1]], atol=TOL)
    run = indep.load(db / "run" / "02_03.bvh")
    assert indep.up_axis(run) == "z"
    sk = indep.skating_ratio(take.cut(5), indep.standing_height(take.cut(5)))
    ref = indep.skating_ratio(walk.cut(5), indep.standing_height(walk.cut(5)))
    assert sk == ref                         # measured in the ground plane, whichever it is


def test_rest_pose_with_arms_up(tmp_path: Path, walk: indep.Take) -> None:
    """The same motion, a rest pose about 1.3 x as tall as the standing body (arms up)."""
    db = mf.rest_pose_db(tmp_path / "db")
    take = indep.load(db / "walk" / "02_01.bvh")
    assert _same_motion(take, walk) < TOL
    assert np.abs(take.end_positions - walk.end_positions).max() < TOL
    h = indep.standing_height(take.cut(5))
    assert h == pytest.approx(indep.standing_height(walk.cut(5)), rel=1e-5)
    assert indep.rest_extent(take) / h > 1.25
    assert indep.rest_extent(walk) / h < 1.05
    rest = indep.rest_points(take)
    hand = take.index("rHand")
    assert rest[hand, 1] - rest[take.index("rShldr"), 1] > 40          # the hand points up
    assert indep.load(db / "run" / "02_03.bvh").offsets[take.index("lForeArm"), 1] > 25


@pytest.mark.parametrize("rel", ["pybvh/bvh_example.bvh", "pybvh/bvh_test2.bvh",
                                 "pybvh/bvh_test3.bvh", "pymo/AV_8Walk_Meredith_HVHA_Rep1.bvh",
                                 "threejs/pirouette.bvh"])
def test_rest_pose_ratio_of_the_shared_rigs(rel: str) -> None:
    """Which shared files have a rest pose that is not standing along the take's up axis:
    only pybvh/bvh_test3 (its rest pose lies along Y, the take is Z up); the others' rest
    extent is 0.99-1.07 x the standing height."""
    take = indep.load(Path(__file__).resolve().parents[2] / "shared" / "mocap" / "other" / rel)
    ratio = indep.rest_extent(take) / indep.standing_height(take)
    if rel == "pybvh/bvh_test3.bvh":
        assert ratio < 0.3
    else:
        assert 0.95 < ratio < 1.1


def test_one_clip_per_action(tmp_path: Path) -> None:
    db = mf.one_per_action_db(tmp_path / "db")
    clips = _clips(db)
    actions = sorted(p.name for p in mf.CMU.iterdir() if p.is_dir())
    assert [c.split("/")[0] for c in clips] == actions
    for c in clips:
        assert (db / c).read_bytes() == (mf.CMU / c).read_bytes()


def test_short_walk_beside_good_clips(tmp_path: Path, walk: indep.Take) -> None:
    db = mf.short_walk_db(tmp_path / "db", frames=8)
    assert _clips(db) == ["jump/02_04.bvh", "jump/13_11.bvh", "run/02_03.bvh",
                          "run/09_01.bvh", "walk/02_01_short.bvh"]
    short = indep.load(db / "walk" / "02_01_short.bvh")
    assert short.frames == 8
    assert np.abs(short.positions - walk.positions[20:28]).max() < TOL


def test_root_deviation_of_the_z_up_copy_against_a_y_up_plan(tmp_path: Path,
                                                             walk: indep.Take) -> None:
    """indep maps a Y-up PCAL onto a Z-up BVH as the Z-up copy was made (+90 degrees about X):
    the deviation from the walk's own straight line is the same in both."""
    hip = walk.positions[:, walk.index("hip")]
    (x0, z0), (x1, z1) = hip[0, [0, 2]], hip[-1, [0, 2]]
    plan = tmp_path / "walk.pcal"
    plan.write_text(f"pcal 1.\nfps 120.\nsubject 1 w: human, height 150, width 30, arm 60.\n"
                    f"path 1: ({x0}, 0, {z0}), ({x1}, 0, {z1}), 0, {walk.frames - 1}, walk.\n")
    zup = indep.load(mf.z_up_db(tmp_path / "db") / "walk" / "02_01.bvh")
    a, b = indep.root_deviation(walk, plan, 1), indep.root_deviation(zup, plan, 1)
    assert np.allclose(a["distances"], b["distances"], atol=TOL)
    assert a["mean"] < 5
