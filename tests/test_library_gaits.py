"""The built-in clip library moves like a body: no joint under the floor, the
pelvis of the gaits near its standing height, no joint leaping between frames,
feet planted while they carry the body, gaits that go forward and loop; and its
gaits (three walks: stroll, walk, brisk; three runs: jog, run, fast) measure like
the shared CMU walks and runs at similar speeds (stance knee bend, flight,
double support, cadence, pelvis bob and sway, foot skating), measured the same
way on both by an independent reader (``tests/indep.py``) on the BVH files that
``padlc clips synth`` writes; and across each action's variants, cadence and
step length grow with speed while the share of time on the ground falls, as in
people.

Every clip is made by the library itself (``library_motions``: the clips
``padlc clips synth`` writes and ``padlc render`` uses without ``--bvh-db``),
30 units tall at 60 fps.  The standing pelvis height is the idle clip's, the
body's height the idle clip's standing height (head top to soles).
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import minimum_filter1d

from padlc.motion import contacts, library
from padlc.motion.bvh import read_bvh
from padlc.motion.skeleton import Motion

sys.path.insert(0, str(Path(__file__).resolve().parent))
import indep  # noqa: E402

HEIGHT = 30.0
FPS = 60.0
GAITS = library.GAITS                 # stem -> Gait: walk, stroll, brisk, run, jog, fast
KIND = {stem: library.CLIPS[stem][0] for stem in GAITS}        # stem -> walk | run
GROUND = 0.002 * HEIGHT              # a toe this low is on the ground
CMU = Path("/work/shared/mocap/cmu")
#: The reference clips: the shared CMU walks and runs, but not 08_07 ("walk,
#: exaggerated stride", whose floor sinks by 6% of height).  The walk and the run
#: are compared with all of them (walk/ and run/); the other variants with the
#: clips of their kind (walks: walk/ and walk_slow/) whose speed is within
#: ``NEAR`` of theirs, or all the clips of their kind where fewer than 3 are (the
#: jog: the CMU set has one run slower than 2.2 heights/s).
REFERENCE = {"walk": [p for p in sorted((CMU / "walk").glob("*.bvh")) if p.stem != "08_07"],
             "run": sorted((CMU / "run").glob("*.bvh"))}
POOL = {"walk": REFERENCE["walk"] + sorted((CMU / "walk_slow").glob("*.bvh")),
        "run": REFERENCE["run"]}
NEAR = 0.3
needs_cmu = pytest.mark.skipif(not CMU.is_dir(), reason="the shared mocap set is not here")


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


# gait measures, as an independent reader takes them (the same on CMU and on ours) -------

LEGS = {"cmu": ("{s}Thigh", "{s}Shin", "{s}Foot", ("l", "r")),
        "padlc": ("{s}UpLeg", "{s}Leg", "{s}Foot", ("Left", "Right"))}


def _side_points(take: indep.Take, side: str) -> np.ndarray:
    names = take.names + [take.names[j] for j in take.end_parents]
    want = side[0].lower()
    return np.array([i for i in indep.foot_points(take) if indep.side(names[i]) == want])


def gait_measures(take: indep.Take, height: float, near: float = 0.02) -> dict[str, float]:
    """Stance knee bend, flight and double support of a gait take.

    A foot is down where one of its points (:func:`indep.foot_points` of its side)
    is within ``near`` x height of that point's lowest over the surrounding 1.5 s
    (CMU floors drift a little); its stance frames are those where a point that is
    down also moves slower than half the body's speed (at least 0.3 heights/s).
    The knee bend is the angle between the thigh (hip joint to knee) and the shin
    (knee to ankle) in degrees; ``knee_p5``, ``knee_median``, ``knee_p95`` are over
    the stance frames of both legs.  ``flight``: share of frames with neither foot
    down; ``double``: both down."""
    hip, knee, ankle, sides = LEGS["cmu" if "hip" in take.names else "padlc"]
    points = take.points()
    root = indep.horizontal(take, take.positions[:, indep.root_joint(take)])
    speed = float(np.linalg.norm(root[-1] - root[0]) / ((take.frames - 1) / take.fps) / height)
    window = int(round(1.5 * take.fps)) | 1
    downs, bends = [], []
    for s in sides:
        pts = _side_points(take, s)
        h = indep.heights(take, points[:, pts]) / height
        down = h - minimum_filter1d(h, window, axis=0, mode="nearest") < near        # (F, k)
        v = np.linalg.norm(np.gradient(indep.horizontal(take, points[:, pts]), axis=0),
                           axis=2) * take.fps / height
        slow = np.where(down, v, np.inf).min(axis=1) < max(0.3, 0.5 * speed)
        a, b, c = (take.positions[:, take.index(n.format(s=s))] for n in (hip, knee, ankle))
        thigh, shin = b - a, c - b
        cos = np.sum(thigh * shin, 1) / np.linalg.norm(thigh, axis=1) / np.linalg.norm(shin, axis=1)
        bend = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        downs.append(down.any(axis=1))
        bends.append(bend[downs[-1] & slow])
    down = np.array(downs)
    k = np.concatenate(bends)
    return {"knee_p5": float(np.percentile(k, 5)), "knee_median": float(np.median(k)),
            "knee_p95": float(np.percentile(k, 95)), "flight": float((~down.any(axis=0)).mean()),
            "double": float(down.all(axis=0).mean()), "speed": speed}


def pelvis_motion(take: indep.Take, height: float) -> dict[str, float]:
    """How much the hips bob (up and down) and sway (sideways), as fractions of
    ``height``: the 2nd to 98th percentile range of the hips' height less its
    linear trend (CMU floors drift), and of their offset across the line from the
    first to the last frame less its quadratic trend (CMU walks curve a little)."""
    root = take.positions[:, indep.root_joint(take)]
    x = np.arange(take.frames, dtype=float)
    y = indep.heights(take, root) / height
    ground = indep.horizontal(take, root) / height
    way = ground[-1] - ground[0]
    across = (ground - ground[0]) @ (np.array([-way[1], way[0]]) / np.linalg.norm(way))

    def spread(v: np.ndarray, degree: int) -> float:
        v = v - np.polyval(np.polyfit(x, v, degree), x)
        return float(np.percentile(v, 98) - np.percentile(v, 2))

    return {"bob": spread(y, 1), "sway": spread(across, 2)}


def hips_surge(take: indep.Take, height: float) -> dict[str, float]:
    """How the hips' travel speeds up and slows down within a step, at 30 fps: ``acc``,
    the 99th percentile of their horizontal acceleration in heights/s^2 (second
    derivative of a quadratic Savitzky-Golay fit over 0.2 s, as bench/quality.py
    takes it; raw differences of capture are marker noise); ``apart`` and
    ``together``, their forward speed band-passed to 1-4 Hz (the step rate) as a share
    of the mean speed, averaged over the frames where the ankles are furthest apart
    along the way (the fifth of the frames: double support) and closest (mid-stance).
    The CMU walks are fastest with the feet apart (+0.10 to +0.24) and slowest with
    them together (-0.05 to -0.14)."""
    from scipy.signal import butter, filtfilt, savgol_filter

    pos = indep.resample(take, take.positions)                  # (F, J, 3) at 30 fps
    xz = indep.horizontal(take, pos[:, indep.root_joint(take)])
    acc = savgol_filter(xz, 7, 2, deriv=2, delta=1 / 30, axis=0, mode="interp")
    way = (xz[-1] - xz[0]) / np.linalg.norm(xz[-1] - xz[0])
    v = np.gradient(xz @ way) * 30.0
    b, a = butter(2, [1.0 / 15.0, 4.0 / 15.0], "band")
    vb = filtfilt(b, a, v) / v.mean()
    ankles = [i for i, n in enumerate(take.names) if n.lower() in ("lfoot", "rfoot",
                                                                      "leftfoot", "rightfoot")]
    gap = np.abs((indep.horizontal(take, pos[:, ankles[0]])
                  - indep.horizontal(take, pos[:, ankles[1]])) @ way)
    return {"acc": float(np.percentile(np.linalg.norm(acc, axis=1), 99) / height),
            "apart": float(vb[gap >= np.percentile(gap, 80)].mean()),
            "together": float(vb[gap <= np.percentile(gap, 20)].mean())}


def looped(take: indep.Take, per_cycle: int, cycles: int = 8) -> indep.Take:
    """The take's first cycle (``per_cycle`` frames) played ``cycles`` times, from a
    quarter cycle in (so no strike falls on the first frame): for counting strikes
    per second without the edge effects of a two-cycle clip.  Heights only: the
    ground-plane travel is not carried on."""
    idx = (np.arange(cycles * per_cycle) + per_cycle // 4) % per_cycle
    return indep.Take(take.path, take.names, take.parents, take.fps, take.offsets,
                      take.channels, take.motion[idx], take.positions[idx],
                      take.rotations[idx], take.end_parents, take.end_offsets,
                      take.end_positions[idx])


def per_cycle(gait: library.Gait) -> int:
    return int(round(2.0 / gait.cadence * FPS))


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> dict[str, indep.Take]:
    """The library as ``padlc clips synth`` writes it, read back by the independent reader."""
    folder = tmp_path_factory.mktemp("library")
    library.write_library(folder, HEIGHT, FPS)
    return {name: indep.load(folder / action / f"{name}.bvh")
            for name, (action, _) in library.CLIPS.items()}


@pytest.fixture(scope="module")
def body(written: dict[str, indep.Take]) -> float:
    return indep.standing_height(written["idle"])


def _measure_reference(path: Path) -> dict[str, float]:
    take = indep.load(path).cut(5)
    h = indep.standing_height(take)
    row = gait_measures(take, h) | pelvis_motion(take, h)
    row["skating"] = indep.skating_ratio(take, h)["ratio"]
    row |= hips_surge(take, h)
    row["cadence"] = indep.cadence(take, h)
    return row


@pytest.fixture(scope="module")
def reference() -> Iterator[dict[str, dict[str, list[float]]]]:
    """Per gait (walk, stroll, ... by stem), each measure over its CMU reference
    clips (T-pose lead-in cut off), each clip measured at its own standing height:
    the walk's and the run's are REFERENCE's, the other variants' the clips of
    their kind's POOL within NEAR of their speed (all of them where fewer than 3)."""
    rows = {p: _measure_reference(p) for kind in POOL for p in POOL[kind]}
    out: dict[str, dict[str, list[float]]] = {}
    for stem, g in GAITS.items():
        kind = KIND[stem]
        if stem == kind:
            paths = REFERENCE[kind]
        else:
            paths = [p for p in POOL[kind] if abs(rows[p]["speed"] / g.speed - 1) <= NEAR]
            paths = paths if len(paths) >= 3 else POOL[kind]
        out[stem] = {k: [rows[p][k] for p in paths] for k in rows[paths[0]]}
    yield out


def within(value: float, values: list[float]) -> bool:
    return min(values) <= value <= max(values)


def test_the_library_has_the_clips_under_test(motions: dict[str, Motion]) -> None:
    assert set(motions) == set(library.CLIPS)
    assert {"walk", "run", "idle", "jump", "turn_left", "turn_right"} <= set(motions)
    # three variants of each gait, named action/stem; the old names kept
    assert {library.clip_name(s) for s in GAITS} == {
        "walk/stroll", "walk/walk", "walk/brisk", "run/jog", "run/run", "run/fast"}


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


@pytest.mark.parametrize("name", sorted(library.CLIPS))
def test_no_foot_point_goes_through_the_floor(written: dict[str, indep.Take], body: float,
                                              name: str) -> None:
    """Toe tips (End Sites) included, read back from the written file; the gaits'
    soles are exactly on the floor when planted (the issue's bar is 1% below)."""
    take = written[name]
    h = indep.heights(take, take.points()[:, indep.foot_points(take)]) / body
    assert h.min() >= -0.001, (name, h.min())
    if name in GAITS:
        assert h.min() <= 0.001, (name, h.min())


@pytest.mark.parametrize("name", sorted(GAITS))
def test_gait_pelvis_stays_near_its_standing_height(motions: dict[str, Motion],
                                                    standing_pelvis: float, name: str) -> None:
    y = motions[name].positions()[:, 0, 1] / standing_pelvis      # (F,)
    # (the CMU walks' pelvis ranges over 0.90-1.05 of its T-pose height, the runs'
    # over 0.85-1.05, up in flight; the built-in walk rides at 0.92-0.96, the run
    # at 0.89-1.02; how much they bob is compared with the CMU clips' below)
    assert 0.85 <= y.min(), (name, y.min(), y.max())
    assert y.max() <= (1.05 if GAITS[name].flight else 1.0), (name, y.min(), y.max())


@pytest.mark.parametrize("name", sorted(GAITS))
def test_gait_footprints_are_within_reach_of_its_pelvis(name: str) -> None:
    """The pelvis rides its legs, so ``_reachable`` has nothing left to lower."""
    skel = library.build_skeleton(HEIGHT)
    pose = library.gait_clip(GAITS[name], HEIGHT, FPS)
    asked = pose.root[:, 1].copy()                          # (F,)
    library._reachable(skel, pose)
    drop = asked - pose.root[:, 1]
    assert drop.min() >= -1e-9
    assert drop.max() <= 0.002 * HEIGHT, (name, drop.max() / HEIGHT)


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

@pytest.mark.parametrize("name", sorted(library.CLIPS))
def test_no_joint_leaps_in_one_frame(motions: dict[str, Motion], name: str) -> None:
    m = motions[name]
    pos = m.positions()
    step = np.linalg.norm(np.diff(pos, axis=0), axis=-1)                   # (F-1, J)
    root_step = np.linalg.norm(np.diff(m.root, axis=0), axis=-1)           # (F-1,)
    beyond = step - root_step[:, None]
    assert beyond.max() <= 0.1 * HEIGHT, (name, beyond.max() / HEIGHT)
    if name in GAITS:
        # no faster than twice a swinging foot's mean speed (its stride, the body's
        # travel per cycle, over the swing's share of the cycle): a smooth,
        # minimum-jerk swing peaks at 1.875 times its mean (the gaits' toes at 1.6-1.75)
        swing = _speed(m) / (1 - GAITS[name].stance)
        bound = 2.0 * swing / m.fps
        assert step.max() <= bound, (name, step.max(), bound)


@pytest.mark.parametrize("name", sorted(GAITS))
def test_gait_loops_back_to_its_first_pose(motions: dict[str, Motion], name: str) -> None:
    """The last frame is the first one whole number of cycles on: the same pose
    about the root, the root the clip's travel further on."""
    m = motions[name]
    pos = m.positions()
    rel = pos - pos[:, :1]                                  # (F, J, 3) about the root
    assert np.abs(rel[-1] - rel[0]).max() <= 1e-6 * HEIGHT, name
    assert abs(pos[-1, 0, 1] - pos[0, 0, 1]) <= 1e-6 * HEIGHT
    assert abs(pos[-1, 0, 0] - pos[0, 0, 0]) <= 1e-6 * HEIGHT
    # and it flows on: the step into the seam is like the steps around it
    step = np.linalg.norm(np.diff(rel, axis=0), axis=-1).max(axis=1)       # (F-1,)
    seam = np.linalg.norm(rel[1] - rel[-1], axis=-1).max()     # frame -1 -> (repeat of 0) -> 1
    assert seam <= 2.5 * max(step[0], step[-1]), (name, seam, step[0], step[-1])


# travel -------------------------------------------------------------------------------

def test_run_is_faster_than_walk_and_both_go_steadily_forward(motions: dict[str, Motion]
                                                             ) -> None:
    speeds = {name: _speed(motions[name]) for name in GAITS}
    assert speeds["run"] > 1.5 * speeds["walk"] > 0, speeds
    order = ["stroll", "walk", "brisk", "jog", "run", "fast"]
    assert sorted(GAITS) == sorted(order)
    assert all(speeds[a] < speeds[b] for a, b in zip(order, order[1:], strict=False)), speeds
    for name, g in GAITS.items():
        assert speeds[name] == pytest.approx(g.speed * HEIGHT, rel=0.02)
        # forward all the time, the speed swinging by the gait's surge within a step
        dz = np.diff(motions[name].root[:, 2])
        assert dz.min() > (1 - g.surge - 0.05) * dz.mean() > 0, name
        assert dz.max() < (1 + g.surge + 0.05) * dz.mean(), name
        drift = np.abs(motions[name].root[:, 0]).max()
        assert drift < 0.05 * HEIGHT, (name, drift)


# feet ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(GAITS))
def test_gait_feet_are_planted_in_stance(motions: dict[str, Motion], name: str) -> None:
    """By construction: from foot-flat to toe-off the toe joint does not move, from
    foot-flat to heel-off the ankle does not either (the roll turns about them)."""
    m = motions[name]
    g = GAITS[name]
    pos = m.positions()
    n = per_cycle(g)
    for side, off in (("Left", 0.0), ("Right", 0.5)):
        cyc = np.arange(m.frames) / n + off
        step, s = np.floor(cyc), (cyc % 1.0) / g.stance        # footprint, stance share
        for joint, lo, hi in (("ToeBase", g.flat, 1.0), ("Foot", g.flat, g.heel_off)):
            p = pos[:, _joint(m, f"{side}{joint}")]
            for k in np.unique(step):
                held = (step == k) & (s >= lo + 1e-9) & (s <= hi - 1e-9)
                if held.sum() > 1:
                    spread = np.ptp(p[held], axis=0).max()
                    assert spread < 1e-6 * HEIGHT, (name, side, joint, k, spread)
        toe = pos[:, _joint(m, f"{side}ToeBase")]
        down = toe[:, 1] < GROUND
        assert abs(down.mean() - g.stance * (1 - g.flat)) < 0.05, (name, side, down.mean())
    skate = contacts.skate(pos, contacts.foot_joints(m.skeleton), m.fps, HEIGHT)
    assert skate < 0.05 * HEIGHT, (name, skate)


@pytest.mark.parametrize("name", sorted(GAITS))
def test_run_has_flight_walk_has_double_support(motions: dict[str, Motion], name: str
                                                ) -> None:
    m = motions[name]
    pos = m.positions()
    toes = [_joint(m, "LeftToeBase"), _joint(m, "RightToeBase")]
    down = pos[:, toes, 1] < GROUND                                        # (F, 2)
    if GAITS[name].flight:
        assert (~down.any(axis=1)).mean() > 0.3, name       # both feet in the air
        assert not down.all(axis=1).any(), name             # never both down
    else:
        assert down.any(axis=1).all(), name                 # always a foot down
        assert down.all(axis=1).mean() > 0.05, name         # double support


@pytest.mark.parametrize("name", sorted(GAITS))
def test_toes_clear_the_floor_in_swing(written: dict[str, indep.Take], body: float,
                                       name: str) -> None:
    """Off the ground (toe-off to the toes' landing after the heel's), the toe joints
    rise well clear of the floor (the old walk's never rose above 2.3% of height, so
    the standard skating ratio, which counts a foot point below 5% as in contact,
    counted every swing as skating), and for half that time or more the whole foot
    is above that 5%."""
    take = written[name]
    h = indep.heights(take, take.points()) / body
    for side in ("Left", "Right"):
        toe = h[:, take.index(f"{side}ToeBase")]
        foot = h[:, _side_points(take, side)].min(axis=1)
        swing = toe > GROUND / HEIGHT
        edges = np.diff(np.concatenate([[0], swing.astype(int), [0]]))
        for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
            if a == 0 or b == take.frames:
                continue                                # a swing cut by the clip's ends
            # (walk: up to 0.12 of height, above 5% for 55% of the time the toes are up;
            # run: 0.25 and 81%)
            assert toe[a:b].max() >= 0.08, (name, side, a, toe[a:b].max())
            assert (toe[a:b] > 0.05).mean() >= 0.5, (name, side, a)
            assert (foot[a:b] > 0.05).mean() >= 0.5, (name, side, a)


# against the CMU walks and runs -------------------------------------------------------

@needs_cmu
@pytest.mark.parametrize("name", sorted(GAITS))
def test_stance_knee_within_the_mocap_range(written: dict[str, indep.Take], body: float,
                                            reference: dict[str, dict[str, list[float]]],
                                            name: str) -> None:
    """The stance knee bend's 5th percentile, median and 95th percentile each lie
    within the range of the CMU clips' (the old walk's median was 59 degrees, a
    crouch, against 30-42 in the walks)."""
    ours = gait_measures(written[name], body)
    for key in ("knee_p5", "knee_median", "knee_p95"):
        ref = reference[name][key]
        assert within(ours[key], ref), (name, key, ours[key], min(ref), max(ref))


@needs_cmu
@pytest.mark.parametrize("name", sorted(GAITS))
def test_pelvis_bobs_and_sways_like_the_mocap(written: dict[str, indep.Take], body: float,
                                              reference: dict[str, dict[str, list[float]]],
                                              name: str) -> None:
    """(The CMU walks bob 0.016-0.036 of height and sway 0.032-0.068, the runs 0.061-0.083
    and 0.022-0.028; the old built-in walk bobbed 0.010 and swayed 0.024.)"""
    ours = pelvis_motion(written[name], body)
    for key in ("bob", "sway"):
        ref = reference[name][key]
        assert within(ours[key], ref), (name, key, ours[key], min(ref), max(ref))


@needs_cmu
@pytest.mark.parametrize("name", sorted(GAITS))
def test_hips_surge_like_the_mocap(written: dict[str, indep.Take], body: float,
                                   reference: dict[str, dict[str, list[float]]],
                                   name: str) -> None:
    """The hips' horizontal acceleration (99th percentile) within the CMU clips' range
    (the old gaits moved at constant speed: 0.6-1.0 heights/s^2, against the CMU walks'
    1.7-3.2 and runs' 3.3-4.6, so any start or turn of a render measured against them
    looked 2-8x too abrupt); and a walk vaults over its stance leg as the CMU walks do:
    slowest with the feet together, faster with them apart.  (Weaker than in the CMU
    walks: apart less together 0.07-0.16 against their 0.16-0.38, as our speed peaks
    at toe-off, where the trailing leg's reach allows it, rather than mid-way through
    double support.)"""
    ours = hips_surge(written[name], body)
    assert within(ours["acc"], reference[name]["acc"]), (name, ours, reference[name]["acc"])
    if KIND[name] == "walk":
        assert ours["together"] < -0.05 and ours["apart"] - ours["together"] > 0.05, (name, ours)
        assert min(reference[name]["apart"]) > 0.05, reference[name]["apart"]
        assert max(reference[name]["together"]) < -0.04, reference[name]["together"]


@needs_cmu
@pytest.mark.parametrize("name", sorted(GAITS))
def test_run_flies_like_the_mocap_runs(written: dict[str, indep.Take], body: float,
                                       reference: dict[str, dict[str, list[float]]],
                                       name: str) -> None:
    """A run's flight (both feet off the ground) within its CMU runs'; a walk never
    flies and has both feet down a fifth of the time or more."""
    ours = gait_measures(written[name], body)
    if not GAITS[name].flight:
        assert ours["flight"] == 0.0 and ours["double"] > 0.2, (name, ours)
        return
    assert ours["double"] == 0.0
    ref = reference[name]["flight"]
    assert within(ours["flight"], ref), (name, ours, ref)
    assert ours["flight"] >= 0.25
    # with a fixed floor: every point of both feet above 1% of height, 40% of the time
    take = written[name]
    h = indep.heights(take, take.points()[:, indep.foot_points(take)]) / body
    assert (h.min(axis=1) > 0.01).mean() >= 0.35, name


@needs_cmu
@pytest.mark.parametrize("name", sorted(GAITS))
def test_gait_skates_no_more_than_the_mocap(written: dict[str, indep.Take], body: float,
                                            reference: dict[str, dict[str, list[float]]],
                                            name: str) -> None:
    """The standard foot skating ratio of the clip itself is at most the CMU clips'
    median (walks 0.16, runs 0.27)."""
    ours = indep.skating_ratio(written[name], body)
    ref = float(np.median(reference[name]["skating"]))
    assert ours["contact_steps"] > 20
    assert ours["ratio"] <= ref, (name, ours, ref)


#: The usual band of each gait's cadence (strikes per second) at its speed.
CADENCE_BAND = {"stroll": (1.3, 1.8), "walk": (1.5, 2.0), "brisk": (1.9, 2.5),
                "jog": (2.4, 2.9), "run": (2.5, 2.9), "fast": (2.8, 3.4)}


@needs_cmu
@pytest.mark.parametrize("name", sorted(GAITS))
def test_cadence_and_speed_in_the_mocap_range(written: dict[str, indep.Take], body: float,
                                              reference: dict[str, dict[str, list[float]]],
                                              name: str) -> None:
    """Foot strikes per second (``indep.cadence``, on the clip looped) within the
    CMU clips' range and the usual band; the walk's and the run's speed within their
    CMU clips' range, the other variants' within NEAR of a real clip's (the brisk
    walk, jog and fast run reach beyond the CMU set's speeds: the planner's natural
    ranges do)."""
    take = written[name]
    band = CADENCE_BAND[name]
    cadence = indep.cadence(looped(take, per_cycle(GAITS[name])), body)
    assert band[0] <= cadence <= band[1], (name, cadence)
    assert within(cadence, reference[name]["cadence"]), (name, cadence)
    speed = gait_measures(take, body)["speed"]
    if name == KIND[name]:
        assert within(speed, reference[name]["speed"]), (name, speed)
    else:
        near = min(abs(speed / r - 1) for r in reference[name]["speed"])
        assert near <= NEAR, (name, speed, reference[name]["speed"])


@pytest.mark.parametrize("kind", ["walk", "run"])
def test_gait_changes_with_speed_as_people_do(written: dict[str, indep.Take], body: float,
                                              kind: str) -> None:
    """Across an action's variants, slowest to fastest (independent measures): the
    cadence and the step length (speed / cadence) both grow, and the share of time
    on the ground falls (walks: less double support; runs: more flight)."""
    stems = sorted((s for s in GAITS if KIND[s] == kind), key=lambda s: GAITS[s].speed)
    rows = []
    for stem in stems:
        m = gait_measures(written[stem], body)
        cadence = indep.cadence(looped(written[stem], per_cycle(GAITS[stem])), body)
        rows.append((cadence, m["speed"] / cadence, m["double"] - m["flight"]))
    for (c0, l0, g0), (c1, l1, g1), a, b in zip(rows, rows[1:], stems, stems[1:], strict=False):
        assert c1 > c0 and l1 > l0, (a, b, rows)
        assert g1 < g0, (a, b, rows)
