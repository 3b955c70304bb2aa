"""Joint roles, up axes, re-rooting and retargeting (padlc.motion.roles / retarget),
in memory: skeletons named after each convention, a CMU clip turned Z-up, a static
Root above moving hips, a performer with other bone lengths."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from padlc.motion.bvh import read_bvh
from padlc.motion.retarget import (
    canonical,
    detect_up,
    floor_and_height,
    retarget,
    same_bones,
    topology_key,
)
from padlc.motion.roles import find_roles, side_of
from padlc.motion.skeleton import Motion, Skeleton, qmul, qrot

CMU = Path(__file__).resolve().parents[2] / "shared" / "mocap" / "cmu"
needs_cmu = pytest.mark.skipif(not CMU.is_dir(), reason=f"no CMU clips at {CMU}")
ROT = ("Zrotation", "Xrotation", "Yrotation")
POS = ("Xposition", "Yposition", "Zposition")


def _biped(names: dict[str, str]) -> Skeleton:
    """A standing biped (Y up, facing +Z, left at +X) whose joints are named by
    ``names`` (role -> name; missing roles get anonymous names)."""
    layout = [  # role, parent role, offset
        ("hips", None, (0, 90, 0)), ("spine", "hips", (0, 10, 0)), ("head", "spine", (0, 50, 0)),
        ("left_thigh", "hips", (10, 0, 0)), ("left_knee", "left_thigh", (0, -42, 0)),
        ("left_ankle", "left_knee", (0, -42, 0)), ("left_toe", "left_ankle", (0, -6, 12)),
        ("right_thigh", "hips", (-10, 0, 0)), ("right_knee", "right_thigh", (0, -42, 0)),
        ("right_ankle", "right_knee", (0, -42, 0)), ("right_toe", "right_ankle", (0, -6, 12)),
    ]
    index = {r: i for i, (r, _, _) in enumerate(layout)}
    return Skeleton(tuple(names.get(r, f"j{i}") for i, (r, _, _) in enumerate(layout)),
                    np.array([-1 if p is None else index[p] for _, p, _ in layout], np.int64),
                    np.array([o for _, _, o in layout], np.float64),
                    tuple(POS + ROT if p is None else ROT for _, p, _ in layout),
                    tuple((0.0, 10.0, 0.0) if r == "head" else None for r, _, _ in layout))


CONVENTIONS = {
    "motionbuilder": {"hips": "Hips", "head": "Head", "left_thigh": "LeftUpLeg",
                      "left_knee": "LeftLeg", "left_ankle": "LeftFoot",
                      "left_toe": "LeftToeBase", "right_thigh": "RightUpLeg",
                      "right_knee": "RightLeg", "right_ankle": "RightFoot",
                      "right_toe": "RightToeBase"},
    "mixamo": {"hips": "mixamorig:Hips", "head": "mixamorig:Head",
               "left_thigh": "mixamorig:LeftUpLeg", "left_knee": "mixamorig:LeftLeg",
               "left_ankle": "mixamorig:LeftFoot", "left_toe": "mixamorig:LeftToeBase",
               "right_thigh": "mixamorig:RightUpLeg", "right_knee": "mixamorig:RightLeg",
               "right_ankle": "mixamorig:RightFoot", "right_toe": "mixamorig:RightToeBase"},
    "3dsmax": {"hips": "Bip01 Pelvis", "head": "Bip01 Head", "left_thigh": "Bip01 L Thigh",
               "left_knee": "Bip01 L Calf", "left_ankle": "Bip01 L Foot",
               "left_toe": "Bip01 L Toe0", "right_thigh": "Bip01 R Thigh",
               "right_knee": "Bip01 R Calf", "right_ankle": "Bip01 R Foot",
               "right_toe": "Bip01 R Toe0"},
    "smpl": {"hips": "pelvis", "head": "head", "left_thigh": "L_Hip", "left_knee": "L_Knee",
             "left_ankle": "L_Ankle", "left_toe": "L_Foot", "right_thigh": "R_Hip",
             "right_knee": "R_Knee", "right_ankle": "R_Ankle", "right_toe": "R_Foot"},
    "bandai": {"hips": "Hips", "head": "Head", "left_thigh": "UpperLeg_L",
               "left_knee": "LowerLeg_L", "left_ankle": "Foot_L", "left_toe": "Toes_L",
               "right_thigh": "UpperLeg_R", "right_knee": "LowerLeg_R",
               "right_ankle": "Foot_R", "right_toe": "Toes_R"},
    "poser": {"hips": "hip", "head": "head", "left_thigh": "lThigh", "left_knee": "lShin",
              "left_ankle": "lFoot", "left_toe": "lToe", "right_thigh": "rThigh",
              "right_knee": "rShin", "right_ankle": "rFoot", "right_toe": "rToe"},
    "xsens": {"hips": "Pelvis", "head": "Head", "left_thigh": "LeftUpperLeg",
              "left_knee": "LeftLowerLeg", "left_ankle": "LeftFoot", "left_toe": "LeftToe",
              "right_thigh": "RightUpperLeg", "right_knee": "RightLowerLeg",
              "right_ankle": "RightFoot", "right_toe": "RightToe"},
    "bvh_hip_knee": {"hips": "Hips", "head": "Head", "left_thigh": "LeftHip",
                     "left_knee": "LeftKnee", "left_ankle": "LeftAnkle",
                     "left_toe": "LeftToe", "right_thigh": "RightHip",
                     "right_knee": "RightKnee", "right_ankle": "RightAnkle",
                     "right_toe": "RightToe"},
}


def _rest(skel: Skeleton) -> np.ndarray:
    m = Motion(skel, 30.0, skel.offsets[None].copy(), _ident(1, skel.size))
    return m.positions()[0]


def _ident(f: int, j: int) -> np.ndarray:
    q = np.zeros((f, j, 4))
    q[..., 0] = 1.0
    return q


@pytest.mark.parametrize("convention", sorted(CONVENTIONS))
def test_roles_from_names(convention: str) -> None:
    names = CONVENTIONS[convention]
    skel = _biped(names)
    roles = find_roles(skel, _rest(skel))
    got = roles.as_names(skel)
    for role, name in names.items():
        assert got[role] == name, (convention, role)
    assert dict(roles.how)["left_ankle"] == "name"


def test_roles_from_structure_when_names_say_nothing() -> None:
    skel = _biped({})                      # j0 ... j10
    roles = find_roles(skel, _rest(skel))
    assert roles.hips == 0 and roles.head == 2
    assert roles.left == (3, 4, 5, 6) and roles.right == (7, 8, 9, 10)   # left at +X
    assert dict(roles.how)["left_ankle"] == "structure"


def test_clips_toml_overrides_win() -> None:
    skel = _biped(CONVENTIONS["motionbuilder"])
    roles = find_roles(skel, _rest(skel), {"head": "Hips"})
    assert roles.head == 0 and dict(roles.how)["head"] == "clips.toml"


def test_side_markers() -> None:
    assert side_of("LeftUpLeg") == ("l", "upleg")
    assert side_of("rThigh") == ("r", "thigh")
    assert side_of("Bip01 L Thigh") == ("l", "thigh")
    assert side_of("UpperLeg_R") == ("r", "upperleg")
    assert side_of("mixamorig:RightFoot") == ("r", "foot")
    assert side_of("Hips") == ("", "hips")
    assert side_of("leftEye") == ("l", "eye")


def _cmu_walk() -> Motion:
    return read_bvh(str(CMU / "walk" / "02_01.bvh")).slice(5, 200)


def _turned(m: Motion, q: np.ndarray) -> Motion:
    trans, rot = m.trans.copy(), m.rot.copy()
    trans[:, 0] = qrot(q[None], trans[:, 0])
    rot[:, 0] = qmul(q[None], rot[:, 0])
    return Motion(m.skeleton, m.fps, trans, rot)


@needs_cmu
@pytest.mark.parametrize("axis, quat", [
    ("z", (np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0)),      # +Y -> +Z: 90 deg about X
    ("-y", (0.0, 1.0, 0.0, 0.0)),                                  # upside down
    ("x", (np.cos(np.pi / 4), 0.0, 0.0, -np.sin(np.pi / 4))),     # +Y -> +X
])
def test_up_axis_found_and_undone(axis: str, quat: tuple[float, ...]) -> None:
    m = _cmu_walk()
    turned = _turned(m, np.array(quat))
    c = canonical(turned)
    assert c.up == axis and not c.up_forced
    # back upright: the same joint heights as the original (up to the yaw, ignored here)
    y0 = m.positions()[..., 1]
    y1 = c.motion.positions()[..., 1]
    np.testing.assert_allclose(y1 - y1.min(), y0 - y0.min(), atol=1e-6)
    assert detect_up(c.motion.skeleton, c.motion.positions(), c.roles) == "y"


@needs_cmu
def test_forced_up_axis_is_used_as_given() -> None:
    m = _cmu_walk()
    c = canonical(m, up="z")                 # wrong on purpose: the user said so
    assert c.up == "z" and c.up_forced
    assert detect_up(c.motion.skeleton, c.motion.positions(), c.roles) != "y"


@needs_cmu
def test_static_root_above_moving_hips_is_dropped() -> None:
    m = _cmu_walk()
    s = m.skeleton
    skel = Skeleton(("Root",) + s.names, np.concatenate([[-1], s.parents + 1]).astype(np.int64),
                    np.concatenate([[[0.0, 0.0, 0.0]], s.offsets]), (POS + ROT,) + s.channels,
                    (None,) + s.end_sites)
    f = m.frames
    trans = np.concatenate([np.zeros((f, 1, 3)), m.trans], axis=1)
    rot = np.concatenate([_ident(f, 1), m.rot], axis=1)
    c = canonical(Motion(skel, m.fps, trans, rot))
    assert c.dropped == ("Root",)
    assert c.motion.skeleton.names == s.names
    np.testing.assert_allclose(c.motion.positions(), m.positions(), atol=1e-9)


@needs_cmu
def test_moving_root_is_kept() -> None:
    m = _cmu_walk()
    c = canonical(m)
    assert c.dropped == () and c.motion.skeleton.names == m.skeleton.names


@needs_cmu
def test_retarget_other_performer() -> None:
    m = _cmu_walk()
    ref = canonical(m)
    s = m.skeleton
    big = Skeleton(s.names, s.parents.copy(), s.offsets * 1.2, s.channels,
                   tuple(None if e is None else tuple(1.2 * v for v in e) for e in s.end_sites))
    trans = m.trans * 1.2
    other = canonical(Motion(big, m.fps, trans, m.rot.copy()))
    assert topology_key(other.motion.skeleton) == topology_key(ref.motion.skeleton)
    assert not same_bones(ref.motion.skeleton, other.motion.skeleton)
    out, scale = retarget(other.motion, other.roles, ref.motion.skeleton, ref.roles)
    assert scale == pytest.approx(1 / 1.2)
    np.testing.assert_allclose(out.positions(), m.positions(), atol=1e-6)
    f0, h0 = floor_and_height(ref.motion, ref.roles)
    f1, h1 = floor_and_height(other.motion, other.roles)
    assert h1 == pytest.approx(1.2 * h0, rel=1e-6)


@needs_cmu
def test_height_is_the_motions_not_the_rest_pose() -> None:
    """The height is the head top above the floor in the motion's upright frames
    (the rest pose is not consulted)."""
    m = _cmu_walk()
    _, h = floor_and_height(m, canonical(m).roles)
    assert 140 < h < 160                      # the Daz figure: about 150 units head top
