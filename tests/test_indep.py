"""tests/indep.py, the independent BVH measure, checked on the shared clips (read in place).

The FK is compared with bvhio's own world positions (``readAsHierarchy`` + ``loadPose``) and its
per-joint rotations (``readAsBvh`` keyframes); the measures with what is known of the clips
(/work/shared/mocap/README.md): CMU Daz skeleton, Y up, about 140-150 units tall; the pybvh
examples are Z up; frame 0 of a CMU clip is a T-pose that blends into the take over frames 1-4.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import indep  # noqa: E402

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "mocap"
CMU = MOCAP / "cmu"
OTHER = MOCAP / "other"
pytestmark = pytest.mark.skipif(not CMU.is_dir(), reason="the shared mocap set is not here")

WALKS = sorted((CMU / "walk").glob("*.bvh"))
RUNS = sorted((CMU / "run").glob("*.bvh"))


def cmu(name: str) -> indep.Take:
    """A CMU clip without its T-pose lead-in (frames 0-4)."""
    return indep.load(CMU / name).cut(5)


# forward kinematics ------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["pybvh/bvh_example.bvh", "pybvh/bvh_test2.bvh",
                                  "threejs/pirouette.bvh", "pymo/AV_8Walk_Meredith_HVHA_Rep1.bvh"])
def test_fk_equals_bvhio_world_positions(name: str) -> None:
    """Z-up XZY, YXZ, Poser ZXY and a root with a non-zero OFFSET (XYZ order)."""
    bvhio = indep.import_bvhio()
    path = OTHER / name
    take = indep.load(path)
    root = bvhio.readAsHierarchy(str(path))
    joints = {j.Name: j for j, _, _ in root.layout()}
    scale = np.ptp(take.positions.reshape(-1, 3), axis=0).max()
    worst = 0.0
    for f in range(0, take.frames, max(1, take.frames // 25)):
        root.loadPose(f)
        got = np.array([list(joints[n].PositionWorld) for n in take.names])
        worst = max(worst, float(np.abs(got - take.positions[f]).max()))
    assert worst < 1e-5 * scale + 1e-4, worst


def test_local_rotations_equal_bvhio_keyframes() -> None:
    """The CMU root's ZYX and the other joints' ZXY Euler angles, intrinsic in channel order."""
    bvhio = indep.import_bvhio()
    from scipy.spatial.transform import Rotation

    path = CMU / "walk" / "02_01.bvh"
    take = indep.load(path)
    layout = [j for j, _, _ in bvhio.readAsBvh(str(path)).Root.layout()]
    assert [j.Name for j in layout] == take.names
    parents = take.parents
    for k, joint in enumerate(layout):
        q = np.array([[r.x, r.y, r.z, r.w] for r in
                      (joint.Keyframes[f].Rotation for f in range(0, take.frames, 10))])
        theirs = Rotation.from_quat(q).as_matrix()
        ours = take.rotations[::10, k]
        if parents[k] >= 0:
            ours = np.swapaxes(take.rotations[::10, parents[k]], 1, 2) @ ours
        assert np.abs(theirs - ours).max() < 1e-5, joint.Name


def test_end_sites_and_rest_pose() -> None:
    take = indep.load(CMU / "walk" / "02_01.bvh")
    assert len(take.names) == 43 and take.fps == pytest.approx(120.0, rel=1e-5)
    assert take.positions.shape == (344, 43, 3) and take.end_positions.shape[0] == 344
    foot = take.index("rFoot")
    e = list(take.end_parents).index(foot)
    bone = np.linalg.norm(take.end_positions[:, e] - take.positions[:, foot], axis=1)
    assert np.allclose(bone, np.linalg.norm(take.end_offsets[e]))
    rest = indep.rest_points(take)
    assert rest.shape == (43 + len(take.end_parents), 3)
    assert np.allclose(rest[0], 0.0) and rest[:, 1].max() - rest[:, 1].min() == \
        pytest.approx(152.69, abs=0.05)


def test_short_file_is_refused_before_bvhio_sees_it(tmp_path: Path) -> None:
    text = (CMU / "walk" / "02_01.bvh").read_text()
    head, _, body = text.partition("MOTION")
    rows = body.strip().splitlines()[2:]
    bad = tmp_path / "short.bvh"
    bad.write_text(head + "MOTION\nFrames: 20\nFrame Time: 0.00833333\n" + "\n".join(rows[:5]))
    with pytest.raises(ValueError, match="Frames: 20, but 5 motion lines"):
        indep.load(bad)


# posture -----------------------------------------------------------------------------------

@pytest.mark.parametrize("path", WALKS + RUNS, ids=lambda p: p.stem)
def test_cmu_is_y_up_and_140_to_150_tall(path: Path) -> None:
    take = indep.load(path).cut(5)
    assert indep.up_axis(take) == "y"
    assert 139 <= indep.standing_height(take) <= 150
    assert indep.root_joint(take) == take.index("hip")


@pytest.mark.parametrize("name, up", [("pybvh/bvh_example.bvh", "z"), ("pybvh/bvh_test3.bvh", "z"),
                                      ("pybvh/bvh_test2.bvh", "y"), ("threejs/pirouette.bvh", "y"),
                                      ("pymo/AV_8Walk_Meredith_HVHA_Rep1.bvh", "y")])
def test_up_axis_of_the_other_rigs(name: str, up: str) -> None:
    take = indep.load(OTHER / name)
    assert indep.up_axis(take) == up
    assert indep.root_joint(take) == 0


def test_rest_pose_ratio_tells_a_lying_rest_pose() -> None:
    """The CMU T-pose is a standing rest pose (rest extent / standing height about 1.04);
    pybvh's bvh_test3 has its rest pose along Y while it moves Z up (ratio about 0.17)."""
    walk = cmu("walk/02_01.bvh")
    assert 1.0 < indep.rest_extent(walk) / indep.standing_height(walk) < 1.1
    lying = indep.load(OTHER / "pybvh" / "bvh_test3.bvh")
    assert indep.rest_extent(lying) / indep.standing_height(lying) < 0.3


# feet --------------------------------------------------------------------------------------

def test_floor_of_a_real_walk() -> None:
    take = cmu("walk/06_01.bvh")
    h = indep.standing_height(take)
    fl = indep.floor_height(take, h)
    assert 0.0 < fl["planted_median"] < 0.08 and fl["planted_p95"] < 0.12
    assert fl["lowest_min"] > -0.01 and fl["below_1pct"] == 0
    assert 0.1 < fl["contact_fraction"] < 0.6


def test_floor_penetration_is_counted() -> None:
    """walk/08_07 (exaggerated stride) sinks below its start floor, by up to 6 % of height."""
    take = cmu("walk/08_07.bvh")
    fl = indep.floor_height(take, indep.standing_height(take))
    assert fl["lowest_min"] < -0.04 and fl["below_1pct"] > 200


def test_skating_ratio_is_small_on_real_walks() -> None:
    ratios = []
    for path in WALKS:
        take = indep.load(path).cut(5)
        ratios.append(indep.skating_ratio(take, indep.standing_height(take))["ratio"])
    assert np.median(ratios) < 0.2, ratios
    take = cmu("walk/06_01.bvh")
    sk = indep.skating_ratio(take, indep.standing_height(take))
    assert sk["ratio"] < 0.1 and sk["contact_steps"] > 50 and sk["of_all"] < 0.02


def test_skating_steps_at_a_phase_read_the_takes_other_frames() -> None:
    """``phase``: the 30 fps samples start that far into the take; on a 120 fps CMU
    walk, a phase of k frames reads every fourth frame from frame k (to 1e-5 H: the
    file's frame time is rounded, 0.0083333 s), and the
    phases' steps are the same motion seen on other samples (their shares close)."""
    take = cmu("walk/06_01.bvh")
    h = indep.standing_height(take)
    feet = take.positions[:, :3]
    for k in range(4):
        got = indep.resample(take, feet, start=k / take.fps)
        assert np.allclose(got, feet[k::4][:len(got)], rtol=0.0, atol=1e-5 * h)
    low = float(take.points()[:, indep.foot_points(take)][..., 1].min())
    shares = [indep.skating_steps(take, h, floor=low, phase=k / take.fps).mean()
              for k in range(4)]
    # (0.164, 0.165, 0.141, 0.124: one phase alone is a noisy reading of the take)
    assert len({round(float(x), 12) for x in shares}) > 1         # other samples ...
    assert 0.05 < min(shares) and max(shares) - min(shares) < 0.06  # ... of one motion


def test_skating_ratio_sees_a_sliding_body() -> None:
    """The same walk, every point dragged 3 % of height per 1/30 s sideways: all contact steps
    skate."""
    take = cmu("walk/06_01.bvh")
    h = indep.standing_height(take)
    drift = (np.arange(take.frames) * 0.03 * h * 30 / take.fps)[:, None]
    slid = dataclasses.replace(take, positions=take.positions + drift[..., None] * [1, 0, 0],
                               end_positions=take.end_positions + drift[..., None] * [1, 0, 0],
                               cache={})
    sk = indep.skating_ratio(slid, h)
    assert sk["ratio"] > 0.95 and sk["contact_steps"] > 50


def test_cadence_of_walks_and_runs() -> None:
    walks = [indep.cadence(t, indep.standing_height(t)) for t in map(cmu, (
        "walk/02_01.bvh", "walk/06_01.bvh", "walk/07_02.bvh", "walk/12_01.bvh"))]
    runs = [indep.cadence(t, indep.standing_height(t)) for t in map(cmu, (
        "run/02_03.bvh", "run/09_01.bvh", "run/09_03.bvh", "run/09_11.bvh"))]
    assert all(1.3 < c < 2.7 for c in walks), walks
    assert all(2.3 < c < 3.6 for c in runs), runs
    assert np.mean(runs) > np.mean(walks) + 0.5


# smoothness --------------------------------------------------------------------------------

def test_frozen_frames() -> None:
    take = cmu("walk/06_01.bvh")
    assert indep.frozen_frames(take) == {"frozen": 0, "longest": 1, "runs": 0}
    held = np.concatenate([take.positions[:50], np.repeat(take.positions[50:51], 10, axis=0),
                           take.positions[50:]])
    fz = indep.frozen_frames(dataclasses.replace(take, positions=held))
    assert fz == {"frozen": 10, "longest": 11, "runs": 1}
    # walk_uneven/03_02's tracking glitch (README: frames 48-51) holds some frames
    assert indep.frozen_frames(cmu("walk_uneven/03_02.bvh"))["frozen"] > 0


def test_pops_and_root_acceleration() -> None:
    """A real walk has no pop beyond 5 % of height per frame; the T-pose lead-in does."""
    take = cmu("walk/06_01.bvh")
    h = indep.standing_height(take)
    assert indep.joint_pop(take, h)["pop"] < 0.05
    lead = indep.load(CMU / "walk" / "06_01.bvh")
    pop = indep.joint_pop(lead, h)
    assert pop["pop"] > 0.1 and pop["frame"] < 5
    assert 2.0 < indep.root_acceleration_p99(take, h) < 20.0
    run = cmu("run/09_01.bvh")
    assert indep.root_acceleration_p99(run, h) > indep.root_acceleration_p99(take, h)


# the plan ----------------------------------------------------------------------------------

PCAL = """pcal 1.
fps {fps}.
subject 1 walker: human, height 150, width 30, arm 60.
subject 2 other: human, height 150, width 30, arm 60.
path 1: ({x0}, 0, {z0}), ({x1}, 0, {z1}), 0, {last}, walk, statement: 1.
path 2: (0, 0, 0), (10, 0, 0), 10, 20, walk, statement: 2.
path 2: (10, 0, 10), (10, 0, 10), 30, 30, wave, statement: 3.
path 2: (20, 0, 10), (30, 0, 10), 40, 50, walk, statement: 4.
"""


def _plan(tmp: Path, fps: float = 120.0, a=(0.0, 0.0), b=(1.0, 1.0), last: int = 100,
          name: str = "plan") -> Path:
    p = tmp / f"{name}.pcal"
    p.write_text(PCAL.format(fps=fps, x0=a[0], z0=a[1], x1=b[0], z1=b[1], last=last))
    return p


def test_plan_positions_follow_the_pcal_timing(tmp_path: Path) -> None:
    import padlc

    doc = padlc.read_plan(str(_plan(tmp_path))).document
    got = indep.plan_positions(doc, "other", np.array([0, 10, 15, 20, 25, 30, 35, 40, 45, 60]))
    want = [0, 0, 5, 10, 10, 10, 10, 20, 25, 30]
    assert np.allclose(got[:, 0], want) and np.allclose(got[:, 1], 0)
    assert np.allclose(got[:, 2], [0, 0, 0, 0, 0, 10, 10, 10, 10, 10])


def test_root_deviation_of_a_walk_against_its_own_straight_line(tmp_path: Path) -> None:
    """The PCAL path from the hips' first to last ground position at the clip's fps: the
    walk's sway and speed changes stay within a few percent of height; shifted by 10 units,
    the deviation grows by 10."""
    take = cmu("walk/02_01.bvh")
    hip = take.positions[:, take.index("hip")]
    a, b = hip[0, [0, 2]], hip[-1, [0, 2]]
    plan = _plan(tmp_path, 120.0, a, b, take.frames - 1)
    dev = indep.root_deviation(take, plan, "walker")
    h = indep.standing_height(take)
    assert dev["distances"].shape == (take.frames,)
    assert dev["distances"][0] == pytest.approx(0, abs=1e-3)
    assert dev["mean"] < 0.04 * h and dev["max"] < 0.08 * h
    shifted = _plan(tmp_path, 120.0, a + [0, 10], b + [0, 10], take.frames - 1, "shifted")
    # the same plan at 30 fps: BVH frame i is PCAL frame i / 4
    slow = _plan(tmp_path, 30.0, a, b, (take.frames - 1) // 4, "slow")
    far = indep.root_deviation(take, shifted, 1)
    assert far["mean"] > dev["mean"] + 5
    assert indep.root_deviation(take, slow, 1)["mean"] < 0.05 * h
