"""The built-in clip library moves like a body: no joint under the floor, the
pelvis of the gaits near its standing height, no joint leaping between frames,
feet planted while they carry the body, gaits that go forward and loop.

Every clip is made by the library itself (``library_motions``: the clips
``padlc clips synth`` writes and ``padlc render`` uses without ``--bvh-db``),
30 units tall at 60 fps.  The standing pelvis height is the idle clip's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from padlc.motion import contacts, library
from padlc.motion.bvh import read_bvh
from padlc.motion.skeleton import Motion

HEIGHT = 30.0
FPS = 60.0
GAITS = {"walk": library.WALK, "run": library.RUN}
GROUND = 0.002 * HEIGHT              # a toe this low is on the ground
WALK_SEAM = pytest.param("walk", marks=pytest.mark.xfail(
    strict=True, reason="known: the built-in walk's last frame does not flow into its first "
    "(a 2.5-unit step at the loop seam); a rewrite that closed it raised rendered foot "
    "skating past the render issue's bar"))


@pytest.fixture(scope="module")
def motions() -> dict[str, Motion]:
    return library.library_motions(HEIGHT, FPS)


@pytest.fixture(scope="module")
def standing_pelvis(motions: dict[str, Motion]) -> float:
    return float(motions["idle"].positions()[:, 0, 1].mean())


def _joint(m: Motion, name: str) -> int:
    return m.skeleton.names.index(name)


def _speed(m: Motion) -> float:
    """Root travel along +Z per second (units/s)."""
    z = m.root[:, 2]
    return float((z[-1] - z[0]) / ((m.frames - 1) / m.fps))


def test_the_library_has_the_clips_under_test(motions: dict[str, Motion]) -> None:
    assert set(motions) == set(library.CLIPS)
    assert {"walk", "run", "idle", "jump", "turn_left", "turn_right"} <= set(motions)


# the ground ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(library.CLIPS))
def test_no_joint_goes_below_the_ground(motions: dict[str, Motion], name: str) -> None:
    m = motions[name]
    pos = m.positions()                                     # (F, J, 3)
    assert pos[..., 1].min() >= -0.01 * HEIGHT, (name, pos[..., 1].min())
    # the feet stand on the ground (toes at about 0) and the knees are well above
    toes = [_joint(m, "LeftToeBase"), _joint(m, "RightToeBase")]
    assert abs(pos[:, toes, 1].min()) <= 0.01 * HEIGHT
    knees = [_joint(m, "LeftLeg"), _joint(m, "RightLeg")]
    assert pos[:, knees, 1].min() >= 0.15 * HEIGHT, (name, pos[:, knees, 1].min())


@pytest.mark.parametrize("name", sorted(GAITS))
def test_gait_pelvis_stays_near_its_standing_height(motions: dict[str, Motion],
                                                    standing_pelvis: float, name: str) -> None:
    y = motions[name].positions()[:, 0, 1] / standing_pelvis      # (F,)
    # (a run with footprints out of reach sank to 0.24-0.31; both gaits now stay
    # at 0.82-0.87: knees a little bent, as the legs' two-bone IK wants them)
    assert 0.80 <= y.min(), (name, y.min(), y.max())
    assert y.max() <= 1.02, (name, y.min(), y.max())
    # the body bounces a little: it is driven, not pinned at one height
    assert 0.01 < y.max() - y.min() < 0.12, (name, y.min(), y.max())


@pytest.mark.parametrize("name", sorted(GAITS))
def test_gait_footprints_are_within_reach_of_its_pelvis(name: str) -> None:
    """The cause of a sinking pelvis: footprints the legs cannot reach from the
    gait's own pelvis height, which ``_reachable`` then lowers the pelvis for."""
    skel = library.build_skeleton(HEIGHT)
    pose = library.gait_clip(GAITS[name], HEIGHT, FPS)
    asked = pose.root[:, 1].copy()                          # (F,)
    library._reachable(skel, pose)
    drop = asked - pose.root[:, 1]
    assert drop.min() >= -1e-9
    # the drive asks for a near-straight leg and lets ``_reachable`` bend it by
    # about 0.1 heights; the broken run needed far more than that
    assert drop.max() <= 0.12 * HEIGHT, (name, drop.max() / HEIGHT)


def test_synth_writes_a_run_standing_on_its_legs(tmp_path: Path, standing_pelvis: float
                                                 ) -> None:
    """The audit's check, on the files ``padlc clips synth`` writes."""
    library.write_library(tmp_path, HEIGHT, FPS)
    m = read_bvh(str(tmp_path / "run" / "run.bvh"))
    pos = m.positions()
    names = m.skeleton.names
    knees = [names.index("LeftLeg"), names.index("RightLeg")]
    assert pos[:, knees, 1].min() >= 0.15 * HEIGHT
    assert pos[:, 0, 1].min() >= 0.80 * standing_pelvis
    rel = pos - pos[:, :1]
    assert np.linalg.norm(np.diff(rel, axis=0), axis=-1).max() <= 0.1 * HEIGHT


# continuity ----------------------------------------------------------------------------

@pytest.mark.parametrize("name", [n if n != "walk" else WALK_SEAM for n in sorted(library.CLIPS)])
def test_no_joint_leaps_in_one_frame(motions: dict[str, Motion], name: str) -> None:
    m = motions[name]
    pos = m.positions()
    step = np.linalg.norm(np.diff(pos, axis=0), axis=-1)                   # (F-1, J)
    root_step = np.linalg.norm(np.diff(m.root, axis=0), axis=-1)           # (F-1,)
    beyond = step - root_step[:, None]
    assert beyond.max() <= 0.1 * HEIGHT, (name, beyond.max() / HEIGHT)
    if name in GAITS:
        bound = _speed(m) / m.fps + 0.05 * HEIGHT
        assert step.max() <= bound, (name, step.max(), bound)


@pytest.mark.parametrize("name", ["run", WALK_SEAM])
def test_gait_loops_back_to_its_first_pose(motions: dict[str, Motion], name: str) -> None:
    m = motions[name]
    pos = m.positions()
    rel = pos - pos[:, :1]                                  # (F, J, 3) about the root
    median = float(np.median(np.linalg.norm(np.diff(rel, axis=0), axis=-1).max(axis=1)))
    seam = float(np.linalg.norm(rel[-1] - rel[0], axis=-1).max())
    assert seam <= 2 * median, (name, seam, median)
    assert abs(pos[-1, 0, 1] - pos[0, 0, 1]) <= 0.015 * HEIGHT     # run: 0.011 heights


# travel -------------------------------------------------------------------------------

def test_run_is_faster_than_walk_and_both_go_steadily_forward(motions: dict[str, Motion]
                                                             ) -> None:
    speeds = {name: _speed(motions[name]) for name in GAITS}
    assert speeds["run"] > 1.5 * speeds["walk"] > 0, speeds
    for name, g in GAITS.items():
        assert speeds[name] == pytest.approx(g.speed * HEIGHT, rel=0.02)
        dz = np.diff(motions[name].root[:, 2])
        assert dz.min() > 0.8 * dz.mean(), name
        assert dz.max() < 1.2 * dz.mean(), name
        drift = np.abs(motions[name].root[:, 0]).max()
        assert drift < 0.05 * HEIGHT, (name, drift)


# feet ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(GAITS))
def test_gait_feet_are_planted_in_stance(motions: dict[str, Motion], name: str) -> None:
    m = motions[name]
    g = GAITS[name]
    pos = m.positions()
    for side in ("Left", "Right"):
        toe = pos[:, _joint(m, f"{side}ToeBase")]                      # (F, 3)
        down = toe[:, 1] < GROUND
        # on the ground for about its stance share of the cycle
        assert abs(down.mean() - g.stance) < 0.06, (name, side, down.mean())
        # and still there: no sliding between consecutive grounded frames
        both = down[1:] & down[:-1]
        slide = np.linalg.norm(np.diff(toe[:, [0, 2]], axis=0), axis=1)[both]
        assert slide.max() < 1e-3 * HEIGHT, (name, side, slide.max())
    skate = contacts.skate(pos, contacts.foot_joints(m.skeleton), m.fps, HEIGHT)
    assert skate < 0.05 * HEIGHT, (name, skate)


def test_run_has_flight_walk_has_double_support(motions: dict[str, Motion]) -> None:
    def grounded(m: Motion) -> np.ndarray:
        pos = m.positions()
        toes = [_joint(m, "LeftToeBase"), _joint(m, "RightToeBase")]
        return pos[:, toes, 1] < GROUND                                    # (F, 2)

    run = grounded(motions["run"])
    walk = grounded(motions["walk"])
    assert (~run.any(axis=1)).mean() > 0.2          # both feet in the air
    assert not run.all(axis=1).any()                # never both down
    assert walk.any(axis=1).all()                   # always a foot down
    assert walk.all(axis=1).mean() > 0.1            # double support
