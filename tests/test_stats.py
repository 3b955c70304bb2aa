"""The quality report of a rendered animation (padlc.motion.stats).

Synthetic motions use a five-joint skeleton (root, two legs, two feet) whose
rotations are all the identity, so every joint's world position is the sum of
the translations down its chain and a test can place each joint exactly.
Scene units: a character 100 high at 30 fps; the skeleton's feet hang 50 below
the root.
"""

from __future__ import annotations

import json
import math
from pathlib import Path as FilePath

import numpy as np
import pytest

from padlc.errors import PadlcError
from padlc.model import Body
from padlc.motion import contacts, stats, steps
from padlc.motion.bvh import read_bvh
from padlc.motion.skeleton import Motion, Skeleton
from padlc.pcal import Document, Path, Subject
from padlc.scene.grid import Grid

FPS = 30.0
HEIGHT = 100.0
NAMES = ("root", "l_leg", "l_foot", "r_leg", "r_foot")
PARENTS = np.array([-1, 0, 1, 0, 3], np.int64)
OFFSETS = np.array([[0, 0, 0], [10, -5, 0], [0, -45, 0], [-10, -5, 0], [0, -45, 0]], float)
FEET = (2, 4)
LEG_OFFSET = np.array([[10.0, -5.0, 0.0], [-10.0, -5.0, 0.0]])    # (2, 3) left, right


def skeleton() -> Skeleton:
    chans = (("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"),
             ) + (("Zrotation", "Xrotation", "Yrotation"),) * 4
    ends = (None, None, (0.0, -5.0, 10.0), None, (0.0, -5.0, 10.0))
    return Skeleton(NAMES, PARENTS.copy(), OFFSETS.copy(), chans, ends)


def motion(root: np.ndarray, feet: np.ndarray | None = None, fps: float = FPS) -> Motion:
    """``root (F, 3)`` world root positions; ``feet (F, 2, 3)`` world positions of
    the left and right foot (default: hanging below the legs, 50 under the root)."""
    root = np.asarray(root, float)
    f = root.shape[0]
    trans = np.broadcast_to(OFFSETS, (f, 5, 3)).copy()
    trans[:, 0] = root
    if feet is not None:
        legs = root[:, None, :] + LEG_OFFSET[None]               # (F, 2, 3)
        trans[:, [2, 4]] = np.asarray(feet, float) - legs
    rot = np.zeros((f, 5, 4))
    rot[..., 0] = 1.0
    return Motion(skeleton(), fps, trans, rot)


def line(x0: float, x1: float, frames: int, z: float = 0.0, y: float = 50.0) -> np.ndarray:
    """``(frames, 3)`` root positions from x0 to x1 at constant speed."""
    x = np.linspace(x0, x1, frames)
    return np.column_stack([x, np.full(frames, y), np.full(frames, z)])


def doc(*paths: tuple, width: float = 4.0) -> Document:
    """paths: (start_xz, end_xz, start_frame, end_frame, action, statement)."""
    out = []
    for (sx, sz), (ex, ez), f0, f1, action, statement in paths:
        out.append(Path(1, (float(sx), 0.0, float(sz)), (float(ex), 0.0, float(ez)), f0, f1,
                        action, (("statement", float(statement)),)))
    subject = Subject(1, "alice", Body("human", HEIGHT, width, 10.0))
    return Document(FPS, (subject,), tuple(out))


def gait(frames: int, stride: float = 30.0, slide: float = 0.0, lift: float = 10.0
         ) -> np.ndarray:
    """``(frames, 2, 3)`` world foot positions of alternating steps: a 30-frame
    cycle of 15 frames standing (sliding at ``slide`` units/s along +X) and 15
    frames swinging ``stride`` forward, up to ``lift`` high; the right foot half a
    cycle after the left.  The central-difference speed of the first and last
    stance frames mixes in the swing (over 25 units/s), so the contact frames are
    the other 14 of each stance, where the foot moves at exactly ``slide``."""
    out = np.zeros((frames, 2, 3))
    for k, phase in enumerate((0, 15)):
        t = (np.arange(frames) + phase) % 30                  # (F,) phase of the cycle
        swing = t >= 15
        dx = np.where(swing, stride / 15, slide / FPS)
        dx[0] = 0.0
        out[:, k, 0] = np.cumsum(dx)
        out[:, k, 1] = np.where(swing, lift * np.sin(np.pi * (t - 14) / 16), 0.0)
        out[:, k, 2] = LEG_OFFSET[k, 0]
    return out


# foot joints and contacts ----------------------------------------------------------

def test_foot_joints_by_name_and_fallback() -> None:
    assert contacts.foot_joints(skeleton()) == FEET
    names = ("Hips", "LeftUpLeg", "LeftFoot", "LeftToeBase", "RightUpLeg", "RightFoot",
             "RightToe_End")
    parents = np.array([-1, 0, 1, 2, 0, 4, 5], np.int64)
    offsets = np.array([[0, 0, 0], [10, -5, 0], [0, -45, 0], [0, -3, 8], [-10, -5, 0],
                        [0, -45, 0], [0, -3, 8]], float)
    sk = Skeleton(names, parents, offsets, ((),) * 7, (None,) * 7)
    assert contacts.foot_joints(sk) == (2, 3, 5, 6)
    # no foot names: the two lowest leaves (not the head, a leaf too)
    names = ("pelvis", "a", "b", "c", "d", "head")
    parents = np.array([-1, 0, 1, 0, 3, 0], np.int64)
    offsets = np.array([[0, 0, 0], [10, -5, 0], [0, -45, 0], [-10, -5, 0], [0, -44, 0],
                        [0, 60, 0]], float)
    sk = Skeleton(names, parents, offsets, ((),) * 6, (None,) * 6)
    assert contacts.foot_joints(sk) == (2, 4)
    # a "FootRoll" joint with a shin below it is not a foot: fallback again
    names = ("root", "LFootRoll", "l_shin", "r_leg", "r_shin")
    sk = Skeleton(names, PARENTS.copy(), OFFSETS.copy(), ((),) * 5, (None,) * 5)
    assert contacts.foot_joints(sk) == (2, 4)


def test_rest_height() -> None:
    assert contacts.rest_height(skeleton()) == pytest.approx(50.0)


def test_planted_feet_do_not_skate() -> None:
    f = 120
    feet = gait(f)
    root = np.column_stack([feet[:, :, 0].mean(axis=1), np.full(f, 50.0), np.zeros(f)])
    m = motion(root, feet)
    pos = m.positions()
    c = contacts.contacts(pos, FEET, FPS, HEIGHT)
    assert c.shape == (f, 2)
    # each foot stands half the time (less the first and last frame of each stance)
    assert 0.35 <= c[:, 0].mean() <= 0.5
    assert 0.35 <= c[:, 1].mean() <= 0.5
    assert not np.any(c[:, 0] & c[:, 1])
    assert contacts.skate(pos, FEET, FPS, HEIGHT) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("fps", [30.0, 120.0])
def test_sliding_feet_skate_at_their_speed(fps: float) -> None:
    f = int(fps * 2)
    speed = 12.0                           # units/s, under 0.25 heights/s
    root = line(0, speed * (f - 1) / fps, f)
    m = motion(root, fps=fps)              # feet hang under the root: on the ground
    pos = m.positions()
    c = contacts.contacts(pos, FEET, fps, HEIGHT)
    assert c.all()
    assert contacts.skate(pos, FEET, fps, HEIGHT) == pytest.approx(speed, rel=1e-9)
    # faster than the contact speed: no contact at all, so no skate
    fast = motion(line(0, 40 * (f - 1) / fps, f), fps=fps).positions()
    assert not contacts.contacts(fast, FEET, fps, HEIGHT).any()
    assert contacts.skate(fast, FEET, fps, HEIGHT) == 0.0


def test_sliding_stance_in_a_gait() -> None:
    f = 120
    feet = gait(f, slide=6.0)
    root = np.column_stack([feet[:, :, 0].mean(axis=1), np.full(f, 50.0), np.zeros(f)])
    pos = motion(root, feet).positions()
    assert contacts.skate(pos, FEET, FPS, HEIGHT) == pytest.approx(6.0, rel=1e-9)


def test_frame_steps() -> None:
    pos = np.zeros((4, 2, 3))
    pos[2:, 1] = [3.0, 4.0, 0.0]
    assert steps.frame_steps(pos).tolist() == [0.0, 5.0, 0.0]
    assert steps.frame_steps(pos[:1]).shape == (0,)


# measure -----------------------------------------------------------------------------

def test_exact_path_has_no_deviation_and_is_on_time() -> None:
    d = doc(((0, 0), (60, 0), 0, 59, "walk", 1), ((60, 0), (60, 0), 60, 89, "stand", 2))
    root = np.concatenate([line(0, 60, 60), line(60, 60, 30)])
    r = stats.measure(motion(root), d, "alice")
    assert (r.subject, r.height, r.fps, r.frames) == ("alice", HEIGHT, FPS, 90)
    walk, stand = r.segments
    assert (walk.statement, walk.action, walk.start_frame, walk.end_frame, walk.moving) == \
        (1, "walk", 0, 59, True)
    assert (stand.statement, stand.action, stand.moving) == (2, "stand", False)
    for s in r.segments:
        assert s.deviation_mean == pytest.approx(0.0, abs=1e-9)
        assert s.deviation_max == pytest.approx(0.0, abs=1e-9)
        assert s.arrival_error == 0
        assert s.obstacle_frames == -1
    assert math.isnan(r.clip_step_p99)
    # by id, and by the id as text
    assert stats.measure(motion(root), d, 1).segments == r.segments
    assert stats.measure(motion(root), d, "1").segments == r.segments


def test_segments_are_the_synthesisers() -> None:
    """The report measures the segments the synthesiser renders (one definition,
    padlc.motion.segments): a gap in time splits paths of one statement."""
    from padlc.motion.segments import segments_of

    d = doc(((0, 0), (20, 0), 0, 19, "walk", 1), ((20, 0), (40, 0), 20, 39, "walk", 1),
            ((40, 0), (60, 0), 50, 69, "walk", 1), ((60, 0), (60, 0), 70, 89, "wave", 2))
    r = stats.measure(motion(line(0, 60, 90)), d, "alice")
    assert [(s.statement, s.action, s.start_frame, s.end_frame) for s in r.segments] == [
        (1, "walk", 0, 39), (1, "walk", 50, 69), (2, "wave", 70, 89)]
    assert [(s.statement, s.action, s.start_frame, s.end_frame) for s in r.segments] == [
        (s.statement, s.action, s.start_frame, s.end_frame) for s in segments_of(d.paths)]
    assert [s.moving for s in r.segments] == [True, True, False]


def test_offset_root_deviates_by_the_offset() -> None:
    d = doc(((0, 0), (40, 0), 0, 39, "walk", 1), ((40, 0), (40, 40), 40, 79, "walk", 1))
    root = np.concatenate([line(0, 40, 40, z=-2.0),
                           np.column_stack([np.full(40, 42.0), np.full(40, 50.0),
                                            np.linspace(0, 40, 40)])])
    (seg,) = stats.measure(motion(root), d, "alice").segments   # one statement, two paths
    assert (seg.start_frame, seg.end_frame) == (0, 79)
    # the first frames of the second leg lie 2 from the corner (40, 0) as well
    assert seg.deviation_mean == pytest.approx(2.0, abs=1e-9)
    assert seg.deviation_max == pytest.approx(2.0, abs=1e-9)
    assert seg.arrival_error == 0          # 2 is within 0.05 * 100 of the end


def test_late_arrival_counts_frames() -> None:
    d = doc(((0, 0), (60, 0), 0, 59, "walk", 1), ((60, 0), (60, 0), 60, 89, "stand", 2))
    late = np.concatenate([line(0, 60, 65), line(60, 60, 25)])    # there at frame 64
    r = stats.measure(motion(late), d, "alice", arrive_tol=0.5)
    assert r.segments[0].arrival_error == 5
    assert r.segments[1].arrival_error == 0      # stationary
    early = np.concatenate([line(0, 60, 50), line(60, 60, 40)])
    assert stats.measure(motion(early), d, "alice", arrive_tol=0.5).segments[0] \
        .arrival_error == 0
    never = np.concatenate([line(0, 30, 60), line(30, 30, 30)])
    assert stats.measure(motion(never), d, "alice").segments[0].arrival_error == 90 - 59


def test_pop_at_a_segment_start_is_the_seam_jump() -> None:
    d = doc(((0, 0), (0, 0), 0, 29, "stand", 1), ((0, 0), (0, 0), 30, 59, "stand", 2),
            ((0, 0), (0, 0), 60, 89, "stand", 3))
    root = line(0, 0, 90)
    feet = motion(root).positions()[:, FEET]
    feet[30:, 1] += [0.0, 3.0, 4.0]        # the right foot pops by 5 at frame 30
    r = stats.measure(motion(root, feet), d, "alice")
    assert [s.seam_jump for s in r.segments] == pytest.approx([0.0, 5.0, 0.0])


def test_obstacle_frames() -> None:
    # cells of 10 from (-20, -20); column 6 (x in [40, 50)) is a wall
    h, w = 4, 12
    blocked = np.zeros((h, w), bool)
    blocked[:, 6] = True
    owner = np.where(blocked, 0, -1).astype(np.int16)
    grid = Grid(-20.0, -20.0, 10.0, blocked, owner, np.zeros((h, w)),
                np.ones((h, w), np.float32))
    d = doc(((0, 0), (90, 0), 0, 90, "walk", 1))
    root = line(0, 90, 91)                 # x = frame
    r = stats.measure(motion(root), d, "alice", grid=grid)
    # a disc of radius 2 overlaps [40, 50) for 38 < x < 52: frames 39-51
    assert r.segments[0].obstacle_frames == 13
    wide = stats.measure(motion(root), doc(((0, 0), (90, 0), 0, 90, "walk", 1), width=10.0),
                         "alice", grid=grid)
    assert wide.segments[0].obstacle_frames == 19          # 35 < x < 55
    # off the grid nothing is blocked
    far = stats.measure(motion(line(0, 90, 91, z=100.0)), d, "alice", grid=grid)
    assert far.segments[0].obstacle_frames == 0


def test_reference_clip_steps_are_scaled_and_resampled() -> None:
    # a 60 fps clip moving 1 unit per frame, scaled from its standing height (End
    # Sites included, as the renderer scales) to a character 100 high, at 30 fps:
    # 2 frames per output frame times the scale
    from padlc.motion.database import standing_height
    ref = motion(line(0, 119, 120), fps=60.0)
    d = doc(((0, 0), (0, 0), 0, 29, "stand", 1))
    r = stats.measure(motion(line(0, 0, 30)), d, "alice", reference=[ref])
    assert r.clip_step_p99 == pytest.approx(2 * 100 / standing_height(ref.skeleton))


def test_frame_count_and_subject_errors() -> None:
    d = doc(((0, 0), (60, 0), 0, 59, "walk", 1))
    with pytest.raises(PadlcError, match=r"50 frames.*60"):
        stats.measure(motion(line(0, 60, 50)), d, "alice")
    with pytest.raises(PadlcError, match="bob"):
        stats.measure(motion(line(0, 60, 60)), d, "bob")
    with pytest.raises(PadlcError, match="fps"):
        stats.measure(motion(line(0, 60, 60), fps=25.0), d, "alice")


def test_report_dict_and_table() -> None:
    d = doc(((0, 0), (60, 0), 0, 59, "walk", 1), ((60, 0), (60, 0), 60, 89, "stand", 2),
            ((60, 0), (90, 0), 90, 119, "run", 3))
    root = np.concatenate([line(0, 60, 60), line(60, 60, 30), line(60, 90, 30)])
    r = stats.measure(motion(root), d, "alice", reference=[motion(line(0, 10, 20))])
    data = r.to_dict()
    json.dumps(data, allow_nan=False)
    assert data["subject"] == "alice"
    assert len(data["segments"]) == 3
    assert data["segments"][2]["action"] == "run"
    assert all(round(v, 6) == v for s in data["segments"] for v in s.values()
               if isinstance(v, float))
    assert json.loads(json.dumps(stats.measure(motion(root), d, "alice").to_dict())
                      )["clip_step_p99"] is None
    text = stats.format_report([r, r])
    lines = text.splitlines()
    assert len(lines) == 2 * (4 + 1 + 3)     # four heading lines, columns, one row a segment
    rows = [ln for ln in lines if ln.split()[0].isdigit()]
    assert [row.split()[1] for row in rows] == ["walk", "stand", "run"] * 2
    assert "0-59" in rows[0]
    assert "90-119" in rows[2]


# real data ------------------------------------------------------------------------

CLIP = FilePath(__file__).resolve().parents[2] / "shared" / "mocap" / "cmu" / "walk" / "02_01.bvh"


@pytest.mark.skipif(not CLIP.exists(), reason="shared CMU mocap not present")
def test_cmu_walk_contacts_alternate_and_barely_skate() -> None:
    m = read_bvh(str(CLIP))
    m = m.slice(5, m.frames)                          # frames 1-4 blend from the T-pose
    sk = m.skeleton
    feet = contacts.foot_joints(sk)
    assert [sk.names[j] for j in feet] == ["rFoot", "lFoot"]
    height = contacts.rest_height(sk)
    assert height == pytest.approx(149.0, abs=0.5)
    pos = m.positions()
    c = contacts.contacts(pos, feet, m.fps, height)
    assert np.all((c.mean(axis=0) >= 0.3) & (c.mean(axis=0) <= 0.7)), c.mean(axis=0)
    # plants alternate: the frames with one foot down, in order, collapse to
    # R L R L ... (a 2.8 s walk has five plants)
    label = np.where(c[:, 0] & ~c[:, 1], 1, np.where(c[:, 1] & ~c[:, 0], 2, 0))
    down = label[label > 0]
    plants = down[np.concatenate([[True], down[1:] != down[:-1]])].tolist()
    assert len(plants) >= 4
    assert plants.count(1) >= 2
    assert plants.count(2) >= 2
    # skate: measured 19.2 units/s = 0.129 heights/s (the ankles roll over heel
    # and toe while planted; retargeting adds sliding)
    s = contacts.skate(pos, feet, m.fps, height)
    assert 0.0 < s / height < 0.15
    # the same clip at 30 fps measures the same (speeds are fitted over 1/15 s)
    s30 = contacts.skate(pos[::4], feet, 30.0, height)
    assert s30 == pytest.approx(s, rel=0.1)


# pops anywhere --------------------------------------------------------------------

def test_a_pop_inside_a_statement_is_reported() -> None:
    # one walking statement, 0-89, the root moving 1 unit a frame along +X; the
    # right foot pops by 5 at frame 45, far from the statement's start
    d = doc(((0, 0), (89, 0), 0, 89, "walk", 1), ((89, 0), (89, 0), 90, 119, "stand", 2))
    root = np.concatenate([line(0, 89, 90), line(89, 89, 30)])
    feet = motion(root).positions()[:, FEET]
    feet[45:90, 1] += [0.0, 3.0, 4.0]
    m = motion(root, feet)
    r = stats.measure(m, d, "alice")
    walk, stand = r.segments
    # the pop is 5 beyond the root's travel, wherever it is ...
    assert walk.pop == pytest.approx(5.0, abs=1e-9)
    assert walk.pop_frame == 45
    assert (r.pop, r.pop_frame) == (pytest.approx(5.0, abs=1e-9), 45)
    # ... the foot springing back at the stand's start is that segment's
    assert stand.pop == pytest.approx(5.0, abs=1e-9)
    assert stand.pop_frame == 90
    # a clip join the synthesiser reports there is a seam: the raw step, root included
    r = stats.measure(m, d, "alice", joins=(44,))
    assert r.joins == (44,)
    assert r.segments[0].seams == 1
    assert r.segments[0].seam_jump == pytest.approx(math.hypot(1.0, 5.0), abs=1e-9)
    assert r.segments[0].seam_frame == 45
    # the joins can come with the motion (padlc.motion.synth.SynthMotion)
    from padlc.motion.synth import SynthMotion
    sm = SynthMotion(m.skeleton, m.fps, m.trans, m.rot, (44,))
    assert stats.measure(sm, d, "alice").segments == r.segments
    # and in the JSON report
    data = r.to_dict()
    assert data["pop"] == pytest.approx(5.0)
    assert data["pop_frame"] == 45
    assert data["joins"] == [44]
    assert data["segments"][0]["seam_frame"] == 45
    # without the pop: nothing beyond the limbs' own motion (here none)
    clean = stats.measure(motion(root), d, "alice", joins=(44,))
    assert clean.pop == pytest.approx(0.0, abs=1e-9)
    assert clean.segments[0].seam_jump == pytest.approx(1.0, abs=1e-9)     # the travel


def test_joint_jumps_discount_a_climb_but_not_a_hop() -> None:
    # a body carried up a slope (4 up for every 10 along, a frame) does not pop ...
    climb = line(0, 990, 100)
    climb[:, 1] += np.arange(100) * 4.0
    assert steps.joint_jumps(motion(climb).positions()).max() == pytest.approx(0.0, abs=1e-9)
    # ... a root bobbing 2 up and down a frame scores no more than its bob (a median
    # of its rises and falls, taken for a climb, would have made it 4) ...
    bob = line(0, 990, 100)
    bob[:, 1] += 2.0 * (np.arange(100) % 2)
    assert steps.joint_jumps(motion(bob).positions()).max() <= 2.0 + 1e-9
    # ... and a hop of 10 up for one frame on the climb scores in full (its neighbours
    # the share of it the mean climb over their steps takes)
    hop = climb.copy()
    hop[60, 1] += 10.0
    jumps = steps.joint_jumps(motion(hop).positions())
    assert jumps[59] == pytest.approx(10.0) and jumps[60] == pytest.approx(10.0)
    assert np.delete(jumps, [59, 60]).max() <= 10.0 / (2 * steps.SEAM_FRAMES + 1) + 1e-9
    # a cut the story asks for up onto a ledge 50 higher: no step about it pops
    ledge = line(0, 990, 100)
    ledge[60:, 1] += 50.0
    cut = steps.joint_jumps(motion(ledge).positions(), cuts=[59])
    assert cut.max() == pytest.approx(0.0, abs=1e-9)
    # ... nor one on a climb: the cut's own rise is no part of its neighbours' climb
    ledge = climb.copy()
    ledge[60:, 1] += 50.0
    cut = steps.joint_jumps(motion(ledge).positions(), cuts=[59])
    assert cut.max() == pytest.approx(0.0, abs=1e-9)


def test_joint_jumps_discount_travel_but_not_a_teleport() -> None:
    # a body carried at 10 units a frame does not pop ...
    fast = motion(line(0, 990, 100)).positions()
    assert steps.frame_steps(fast).max() == pytest.approx(10.0)
    assert steps.joint_jumps(fast).max() == pytest.approx(0.0, abs=1e-9)
    # ... but the whole body jumping 10 ahead for a frame does, root included
    root = line(0, 99, 100)
    root[60:, 0] += 10.0
    jumps = steps.joint_jumps(motion(root).positions())
    assert jumps.argmax() == 59
    assert jumps.max() == pytest.approx(10.0, abs=1e-9)
    d = doc(((0, 0), (109, 0), 0, 99, "walk", 1))
    r = stats.measure(motion(root), d, "alice")
    assert (r.segments[0].pop, r.segments[0].pop_frame) == (pytest.approx(10.0), 60)
    # a cut the story asks for (a statement starting elsewhere) is not a pop
    cut = doc(((0, 0), (59, 0), 0, 59, "walk", 1), ((70, 0), (109, 0), 60, 99, "walk", 2))
    r = stats.measure(motion(root), cut, "alice")
    assert r.pop == pytest.approx(0.0, abs=1e-9)
    assert r.segments[1].seam_jump == pytest.approx(1.0, abs=1e-9)


def test_clip_pop_p99_is_the_same_measure_on_the_clips() -> None:
    ref = motion(line(0, 119, 120), fps=60.0)          # moves, but never pops
    d = doc(((0, 0), (0, 0), 0, 29, "stand", 1))
    r = stats.measure(motion(line(0, 0, 30)), d, "alice", reference=[ref])
    assert r.clip_pop_p99 == pytest.approx(0.0, abs=1e-9)
    assert r.clip_step_p99 > 0
    assert math.isnan(stats.measure(motion(line(0, 0, 30)), d, "alice").clip_pop_p99)
