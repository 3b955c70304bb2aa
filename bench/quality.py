"""Motion quality matrix (issue 13): every story kind on every clip library, measured
the way an independent reader would, against the source clips measured the same way.

Stories: the example stories (``examples/*.padl``) and generated ones over an open
ground (``--stories``): a stroll, a brisk walk, a run, a walk that starts, stops, waits
and walks back, a zig-zag of corners, a long straight with time to spare, and a group
of three; and a walk and a run over a hill (``tests/shots.write_hill``).  Libraries (``--libraries``): the built-in one (``builtin``), the shared CMU
clips (``cmu``, ``../shared/mocap/cmu``, read in place) and a second rig (``pymo``: the
PyMO figure-8 walk of ``../shared/mocap/other``, linked into a temporary ``walk/``
folder).  Each story is compiled and rendered by padlc's command line
(``padlc compile``, ``padlc render -o DIR/ [--bvh-db DB] --method M``) and every
written BVH is read back by the test suite's independent reader (``tests/indep.py``:
its own BVH parser and forward kinematics, nothing of padlc's).

Measured per subject (H: the subject's height in the PCAL), the issue's "done means":

| column   | what                                                          | bar                 |
|----------|---------------------------------------------------------------|---------------------|
| `pos`    | hips against the PCAL position at each frame, mean / max, % H | <= 3 / <= 10        |
| `skate`  | share of 1/30 s steps with a foot joint below 5 % H (hysteresis 1 % H) sliding over 1.4 % H, no speed cap; a render's steps on moving PCAL paths only | <= the played frames' |
| `pop`    | largest per-frame joint move relative to the hips, % H (at 30 fps) | <= 1.5 x sources' p99 |
| `rate`   | playback rates of clip frames (the provenance's runs, joins and blended frames left out): min-max, share outside the band | 0.8 - 1.25 |
| `frozen` | frames whose every joint equals the previous frame's           | 0                   |
| `toe`    | lowest foot point below the ground under it, % H (a mesh scene's triangles, read by ``indep.SceneGround``; a TOML scene's: the PCAL's heights) | >= -1 |
| `acc`    | hips' horizontal acceleration p99, H/s^2 (30 fps, quadratic Savitzky-Golay over 0.2 s, as padlc's report) | <= 1.5 x sources' |
| `plant`  | median height of the ankles where they stand still (under 0.3 % H a 1/30 s step), % H, and the sources' (``indep.planted_height``) | reported (tests: within 1.25) |

Sources: the clips padlc plays for walks and runs (the database's own entries of those
actions: its folders, pace folders such as ``walk_slow/`` as their action), each
measured at its own standing height, at 30 fps, by the same functions; per kind (walk,
run) the bar uses the pooled per-frame p99 of pop and root acceleration, and a
subject's frames are held to the bars of the kind of PCAL path under them.  The skating
bar is the played frames' own: per moving frame, whether the source clip's own 1/30 s
step at the frame it played skates (:func:`_played_skate`, from the provenance), at each
phase of the take's frames against the 30 fps samples, averaged (two at 60 fps: the
built-in stroll's two equal cycles, of an odd number of 60 fps frames, read 0.184 and
0.154 at one phase), read as a render at the story's frame rate holds it
(:func:`played_steps`: the clip sampled at that rate, then on 30 fps samples; at 30
fps, the clip's own frames; the courtyard's 24 fps reads the built-in runs 0.154 of
their steps skating where their own frames read 0.132, the CMU runs 0.070 where 0.095;
the JSON keeps the reading at the clips' own frames as ``skate_own_fps_bar``), as a
share (the share moves with how low a rig's ankle joints sit against the 5 % contact
height: CMU walks whose planted ankles sit at 2.5-3 % H skate 0.10-0.20 of steps,
those at 4.5 % and more 0.00-0.03; and with the part of a take played: the PyMO
figure-8's first second skates 0.53 of its steps, the take 0.27); the JSON keeps the
whole clips' share, frame-weighted, as ``skate_clip_bar`` and the kind median as
``skate_median``.  A source's floor is :func:`source_floor`, the lower envelope of its
feet; a render's, the ground under each foot point (the scene's triangles; the
PCAL's heights for a flat TOML scene).  ``plant`` says whether a render's feet stand
where its sources' stood: a foot that hovers a few % H over the floor skates no step.  A cell that misses its bar is marked ``*``; the last
line counts the misses per column.  Renders are measured at the PCAL's height of the
subject, sources at their own measured standing height.

Run from the repository root in the project's virtualenv::

    python bench/quality.py [--libraries builtin,cmu,pymo] [--stories all|examples|generated]
                            [--only NAMES] [--method graph|matching]
                            [--set SECTION.FIELD=VALUE ...] [--tiny] [--keep DIR] [--json FILE]

The whole matrix takes about a minute (the CMU database is loaded from padlc's cache
after its first build).  ``--set render.min_play_rate=0.8`` renders with a changed
config field, to compare a setting; the table's first line names the sources'
figures the bars come from.
"""

from __future__ import annotations

import argparse
import ast
import json
import math
import os
import re
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from click.testing import CliRunner

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import indep  # noqa: E402
from padlc import pcal, pipeline  # noqa: E402
from padlc.cli import cli  # noqa: E402
from padlc.config import DEFAULT, Config  # noqa: E402
from padlc.motion import provenance  # noqa: E402
from padlc.motion.provenance import statement_story  # noqa: E402
from shots import HILL_STORY, write_hill  # noqa: E402  (the terrain tests' hill)
from shots import OPEN_SCENE as OPEN  # noqa: E402  (the tests' open ground)

SHARED = ROOT.parent / "shared"
CMU = SHARED / "mocap" / "cmu"
PYMO = SHARED / "mocap" / "other" / "pymo" / "AV_8Walk_Meredith_HVHA_Rep1.bvh"
H = 30.0
BAND = 0.01          # contact hysteresis of the skating measure, heights (the same for all)

HEAD = 'scene "open.toml".\nfps 30.\n'


def _who(*names: str) -> str:
    return "".join(f"character {n}: human, height 30, width 4, arm 10.\n" for n in names)


def _frames(dist: float, speed: float, ramp: float = 0.8) -> int:
    return int(math.ceil((dist / H / speed + ramp) * 30))


#: name -> story text over the open ground (H = 30 units; speeds in heights/s).
GENERATED = {
    "stroll": HEAD + _who("sam")
    + f"walk, sam, 0-{_frames(240, 0.65)}, (30, 0, 100), target: (270, 0, 100).\n",
    "brisk": HEAD + _who("bea")
    + f"walk, bea, 0-{_frames(300, 1.3)}, (30, 0, 100), target: (330, 0, 100).\n",
    "run": HEAD + _who("ray")
    + f"run, ray, 0-{_frames(360, 2.3, 1.0)}, (20, 0, 100), target: (380, 0, 100).\n",
    "startstop": HEAD + _who("sid")
    + "walk, sid, 0-200, (40, 0, 200), target: (220, 0, 200).\n"
    + "walk, sid, 290-480, here, target: (40, 0, 200).\n",
    "corners": HEAD + _who("cora")
    + "walk, cora, 0-110, (60, 0, 60), target: (160, 0, 60).\n"
    + "walk, cora, 111-220, here, target: (160, 0, 160).\n"
    + "walk, cora, 221-330, here, target: (260, 0, 160).\n"
    + "walk, cora, 331-440, here, target: (260, 0, 260).\n",
    "longstraight": HEAD + _who("lou")
    + "walk, lou, 0-900, (20, 0, 300), target: (400, 0, 300).\n",
    "group": HEAD + _who("ann", "ben", "cal")
    + "walk, {ann, ben, cal}, 0-300, (60, 0, 80), target: (300, 0, 320).\n",
    # over a 3 m hill (slopes up to 13 degrees), in metres: its own glTF scene
    "hill": HILL_STORY,
}


def _at30(take: indep.Take) -> indep.Take:
    """The take's joint and End Site positions resampled to 30 fps (rotations dropped)."""
    pos = indep.resample(take, take.positions)
    ends = indep.resample(take, take.end_positions)
    n = pos.shape[0]
    return replace(take, fps=30.0, positions=pos, end_positions=ends,
                   motion=np.zeros((n, 0)), rotations=np.zeros((n, 0, 3, 3)), cache={})


def _acc(t30: indep.Take, h: float) -> np.ndarray:
    """(F,) the hips' horizontal acceleration at each 30 fps sample, heights/s^2: the
    second derivative of a quadratic Savitzky-Golay fit over 7 samples (0.2 s, the
    window padlc's report uses; raw second differences of capture are mostly marker
    noise)."""
    from scipy.signal import savgol_filter

    p = indep.horizontal(t30, t30.positions[:, indep.root_joint(t30)])
    if len(p) < 7:
        return np.zeros(len(p))
    a = savgol_filter(p, 7, 2, deriv=2, delta=1.0 / 30.0, axis=0, mode="interp")
    out: np.ndarray = np.linalg.norm(a, axis=1) / h
    return out


def _source_files(library: str, tmp: Path) -> list[tuple[Path, str]]:
    """(file, 'walk' or 'run', clip name) of the clips padlc plays for walks and runs:
    the database's own entries (its folders, pace folders as their action, start and
    stop folders as theirs) of those two."""
    from padlc.motion.clipindex import read_index
    from padlc.motion.database import transition_of

    if library == "pymo":
        return [(PYMO, "walk", f"walk/{PYMO.stem}")]
    if library == "builtin":
        from padlc.motion import library as lib
        folder = tmp / "builtin_clips"
        if not folder.is_dir():
            lib.write_library(folder, H, 60.0)    # as the renderer's built-in database
    else:
        folder = CMU
    # (an action's start and stop clips, which the matcher plays for it, count as it)
    kinds = [(e, (transition_of(e.action) or (e.action, ""))[0])
             for e in read_index(folder).entries]
    return [(e.path, kind, e.name) for e, kind in kinds if kind in ("walk", "run")]


def source_floor(take: indep.Take, seconds: float = 1.5) -> np.ndarray:
    """(F,) the floor under a source clip's feet: the lowest foot point's height per
    frame, its lower envelope over ``seconds`` (a grey opening: the highest curve of
    ``seconds``-wide flats that stays under it, so a swing's rise is cut and a tilt is
    followed).  A capture's floor drifts and tilts: the CMU walks' by 1.6-7.0 % of the
    height within a take, the PyMO figure-8's by 3.5 %.  Held to the clip's single
    lowest point, most of a take's contacts sat above the 5 % contact height and went
    uncounted (CMU walk 07_06 skated 0.05 of its steps against 0.21 under its feet).
    A plain moving minimum (the floor before) lags a tilt by half its window: the
    built-in walks and runs tilted to a 2 % grade read 0.9-3.1 % H under their floor
    with it, within 0.3 % with the opening (tests/test_motion_bar.py), and so too few
    of a tilted take's contacts counted.  A level clip's floor is its lowest point either way."""
    from scipy.ndimage import grey_opening

    low = indep.heights(take, take.points()[:, indep.foot_points(take)]).min(axis=1)
    out: np.ndarray = grey_opening(low, size=int(round(seconds * take.fps)) | 1,
                                   mode="nearest")
    return out


def source_figures(library: str, tmp: Path) -> dict[str, Any]:
    """The bars' source figures per kind (``walk`` and ``run``: the clips padlc plays
    for them, :func:`_source_files`; a kind without clips takes the walk's): median
    skating share; pooled p99 of per-frame pop and of root acceleration, at 30 fps,
    each clip at its own standing height; the median of the clips' planted ankle
    heights (``indep.planted_height``)."""
    rows: dict[str, list[tuple[float, np.ndarray, np.ndarray, float]]] = {"walk": [], "run": []}
    by_clip: dict[str, float] = {}
    steps: dict[str, tuple[indep.Take, float, np.ndarray, int]] = {}
    for f, kind, clip in _source_files(library, tmp):
        take = indep.load(f)
        full = take.frames
        cut = 5 if library == "cmu" else 0     # the CMU takes' T-pose lead-in (see its README)
        if cut:
            take = take.cut(cut)
        h = indep.standing_height(take)
        t30 = _at30(take)
        # the steps at every phase of the take's frames against the 30 fps samples (a
        # 60 fps take: two): a cycle of an odd number of frames starts on the other
        # phase from the one before, and the two read other steps as skating (the
        # built-in stroll's two equal cycles: 0.184 and 0.154 of their steps at one
        # phase), so a render that plays one or the other got another bar
        steps[clip] = (take, h, source_floor(take), full - cut)
        skate = indep.skating_steps_share(take, h, floor=source_floor(take), band=BAND)
        r = indep.root_joint(t30)
        rel = t30.positions - t30.positions[:, r:r + 1]
        pop = np.linalg.norm(np.diff(rel, axis=0), axis=2).max(axis=1) / h
        rows[kind].append((skate, pop, _acc(t30, h),
                           indep.planted_height(take, h, source_floor(take))))
        by_clip[clip] = skate
    out: dict[str, Any] = {"by_clip": by_clip, "steps": steps, "played": {}}
    for kind in ("walk", "run"):
        got = rows[kind] or rows["walk"]
        out[kind] = {"clips": len(rows[kind]),
                     "skate": float(np.median([g[0] for g in got])),
                     "pop_p99": float(np.percentile(np.concatenate([g[1] for g in got]), 99)),
                     "acc_p99": float(np.percentile(np.concatenate([g[2] for g in got]), 99)),
                     "plant": float(np.nanmedian([g[3] for g in got]))
                     if not np.isnan([g[3] for g in got]).all() else float("nan")}
    if np.isnan(out["run"]["plant"]):          # a run's ankles are never still: the walk's
        out["run"]["plant"] = out["walk"]["plant"]
    return out


def _moving(doc: pcal.Document, name: str, frames: int, fps: float) -> np.ndarray:
    """(frames,) bool: a PCAL path that moves lies under the take's frame (the sources
    are pure walks and runs: a render's waits are left out of its skating share)."""
    sid = doc.subject(name).id
    at = np.arange(frames) / fps * doc.fps
    out = np.zeros(frames, bool)
    for p in doc.paths:
        if p.subject == sid and tuple(p.start) != tuple(p.end):
            out[(at >= p.start_frame) & (at < p.end_frame + 1)] = True
    return out


def _kinds(doc: pcal.Document, name: str, frames: int, fps: float) -> np.ndarray:
    """(frames,) 'run' or 'walk' per frame of a take at ``fps``: the kind of the PCAL path
    under it (a run's frames are runs; everything else is held to the walk's bars)."""
    sid = doc.subject(name).id
    at = np.arange(frames) / fps * doc.fps
    out = np.full(frames, "walk", dtype=object)
    for p in doc.paths:
        if p.subject == sid and p.action == "run":
            out[(at >= p.start_frame) & (at < p.end_frame + 1)] = "run"
    return out


def _rates(data: dict[str, Any]) -> tuple[float, float, float]:
    """(min, max, share outside 0.8-1.25) of the playback rate of clip frames: per step
    between two frames played from the same clip (the provenance's runs, unrolled:
    source frame = run frame + k x rate x source fps / fps), its source seconds per
    second; steps that jump back in the clip or into another clip, and steps from or to
    a frame blended from another pose (a join: its provenance frame is the next play's
    first), are left out."""
    n = int(data["frames"])
    clip = np.full(n, -1)
    frame = np.full(n, np.nan)
    per = float(data["source_fps"]) / float(data["fps"])
    run = np.full(n, -1)
    for j, r in enumerate(data["runs"]):
        if r["source"] != "clip" or r.get("rate") is None:
            continue
        k = np.arange(r["count"])
        run[r["start"]:r["start"] + r["count"]] = j
        clip[r["start"]:r["start"] + r["count"]] = r["clip"]
        frame[r["start"]:r["start"] + r["count"]] = r["frame"] + k * r["rate"] * per
    blended = np.zeros(n, bool)             # a frame blended from another (a join):
    for b in data.get("blends", []):        # its source frame is the next play's
        k = sum(c for _, c in b["weights"])
        blended[b["start"]:b["start"] + k] = True
    same = (clip[1:] == clip[:-1]) & (clip[1:] >= 0) & ~blended[1:] & ~blended[:-1]
    step = np.diff(frame) / per
    keep = same & (step >= 0)
    v = step[keep]
    if not v.size:
        return math.nan, math.nan, math.nan
    # a step within one run has the run's rate (to 1e-6); a step from one run to the
    # next is known to twice the runs' tolerance (provenance.TOLERANCE source frames)
    tol = np.where((run[1:] == run[:-1])[keep], 1e-6, 2 * provenance.TOLERANCE / per)
    out = float(np.mean((v < 0.8 - tol) | (v > 1.25 + tol)))
    return float(v.min()), float(v.max()), out


def _phases(period: float, step: float, most: int = 8) -> list[float]:
    """The offsets (seconds, in [0, ``period``)) at which a grid of ``step`` falls
    against a grid of ``period`` (both from 0): ``j * step mod period`` over the
    first integers ``j``, at most ``most`` (30 fps samples against 24 fps frames: five,
    1/120 s apart; against 30 or 60 fps frames: one)."""
    out: list[float] = []
    for j in range(240):
        x = (j * step) % period
        if x > period - 1e-9:
            x = 0.0
        if all(abs(x - y) > 1e-9 for y in out):
            out.append(x)
    if len(out) > most:
        # no short common cycle (29.97 fps): the first offsets bunch in one part of
        # the frame; take ``most`` spread evenly across it instead
        return [k * period / most for k in range(most)]
    return sorted(out)


def played_steps(src: dict[str, Any], clip: str, fps: float
                 ) -> list[tuple[float, np.ndarray]]:
    """The source clip's skating steps as a render at ``fps`` plays it, at every
    phase: the take sampled at ``fps`` (its joints linearly interpolated between its
    frames, as a render at that rate holds a pose a frame), then measured as a render
    is (``indep.skating_steps``: 30 fps samples), for each offset of its frames against
    the take's (the take's own frames within one ``fps`` frame, or one 30 fps sample
    where ``fps`` is finer) and of the 30 fps
    samples against its frames (:func:`_phases`).  A 24 fps render's samples fall
    between its frames, and a toe that leaves the floor between two of them is
    interpolated low and moving, and the reading moves either way with the rig: played
    unchanged at 24 fps, the built-in run clips skate 0.133-0.158 of their steps (median
    0.154) where they skate 0.104-0.137 (0.132) at 30 fps; the CMU runs 0.070 in the
    median where they skate 0.095.  At 30 fps, and at 60 fps from each of its frames,
    this is the take's own steps at each phase of its frames.  Returns
    ``[(first sample's seconds into the take, (S - 1,) flags)]``; remembered in
    ``src["played"]``."""
    key = (clip, round(fps, 6))
    if key in src["played"]:
        return src["played"][key]
    take, h, floor, _ = src["steps"][clip]
    out: list[tuple[float, np.ndarray]] = []
    # the take's frames in one frame of fps, or in one 30 fps sample where fps is finer
    # (at 60 fps the samples fall on every other frame: on either, from any frame)
    own = max(int(math.ceil(take.fps / min(fps, 30.0) - 1e-3)), 1)
    for i in range(own):
        # (indep.resample: the take's frames linearly at fps from i, to its last frame)
        pos = indep.resample(take, take.positions, fps=fps, start=i / take.fps)
        if len(pos) < 3:
            continue
        ground = indep.resample(take, floor, fps=fps, start=i / take.fps) \
            if np.ndim(floor) else floor
        played = replace(take, positions=pos, fps=fps, motion=take.motion[:0],
                         rotations=take.rotations[:0], end_positions=take.end_positions[:0],
                         cache={"up": indep.up_axis(take)})
        for ph in _phases(1.0 / fps, 1.0 / 30.0):
            flags = indep.skating_steps(played, h, floor=ground, band=BAND, phase=ph)
            out.append((i / take.fps + ph, flags))
    src["played"][key] = out
    return out


def _played_skate(data: dict[str, Any], moving: np.ndarray, kind: np.ndarray,
                  src: dict[str, Any], frames: bool = True, at_fps: bool = True) -> float:
    """The skating share of the source material a render played: "no worse than the
    source clips' own".  Per moving frame, the source clip's own 1/30 s step at the
    frame it played (the provenance's runs, unrolled; a frame blended from two clips
    counts the one it blends into), skating or not, averaged over the phases of the
    take's frames against the 30 fps samples: the share of the *played frames*
    (a matcher that loops a take's first second plays its slowest, most sliding steps:
    the PyMO figure-eight's first second skates 0.53 of its steps, the whole take
    0.27).  ``frames=False``: each frame takes its whole clip's share instead (the bar
    before, kept in the JSON as ``skate_clip_bar``).  A moving frame from no walk or run
    clip (standing material) takes the median of its kind's clips."""
    names = [c["name"] for c in data["clips"]]
    lengths = [int(c["frames"]) for c in data["clips"]]
    per_f = float(data["source_fps"]) / float(data["fps"])
    per = np.array([src[k]["skate"] for k in kind], dtype=float)
    for r in data["runs"]:
        name = names[r["clip"]] if r["source"] == "clip" else None
        if name not in src["by_clip"]:
            continue
        a, n = r["start"], r["count"]
        if not frames or name not in src["steps"]:
            per[a:a + n] = src["by_clip"][name]
            continue
        take, _, _, take_frames = src["steps"][name]
        take_fps = take.fps
        phased = played_steps(src, name, float(data["fps"]) if at_fps else 30.0)
        # the database drops only a take's leading frames (a T-pose): its frame 0 is
        # the take's time (take's length - clip's length); the built-in library's
        # files, written at 30 fps, round a cycle to whole frames at that rate, so
        # their clips differ from the 60 fps database's by up to a frame
        fps = float(data["source_fps"])
        lead = (take_frames - 1) / take_fps - (lengths[r["clip"]] - 1) / fps
        if lead < -0.1:
            raise ValueError(f"{name}: the database's clip is longer than its take")
        lead = max(lead, 0.0)
        f = r["frame"] + np.arange(n) * (r.get("rate") or 0.0) * per_f
        t = f / fps + lead                                   # seconds into the take
        # (a frame on a sample is that sample's step: 1e-6 of a step over round-off)
        per[a:a + n] = np.mean([
            flags[np.clip(np.floor((t - first) * 30.0 + 1e-6).astype(int), 0,
                          len(flags) - 1)] for first, flags in phased], axis=0)
    return float(per[moving].mean()) if moving.any() else float(per.mean())


_GROUNDS: dict[Path, indep.SceneGround] = {}


def scene_ground(doc: pcal.Document, folder: Path) -> indep.SceneGround | None:
    """The ground of the story's scene, read from its triangles (tests/indep.SceneGround),
    where the scene is a mesh file; None for a TOML scene (flat: the PCAL's heights)."""
    story = pipeline.locate_story(doc.story, folder / "plan.pcal")
    if story is None:
        return None
    found = re.search(r'^\s*scene\s+"([^"]+)"', Path(story).read_text(encoding="utf-8"), re.M)
    if found is None or not found[1].lower().endswith((".glb", ".gltf", ".obj")):
        return None
    scene = (Path(story).parent / found[1]).resolve()
    if scene not in _GROUNDS:
        _GROUNDS[scene] = indep.SceneGround(scene)
    return _GROUNDS[scene]


def measure(bvh: Path, doc: pcal.Document, name: str, src: dict[str, Any]
            ) -> dict[str, float]:
    """One rendered subject's row.  Its feet are measured over the ground under each
    foot point: the scene's triangles where it is a mesh (on a slope the downhill foot
    stands below the PCAL's height under the body), else the PCAL's heights."""
    take = indep.load(bvh)
    h = doc.subject(name).body.height
    dev = indep.root_deviation(take, doc, name)
    ground = indep.plan_positions(doc, name, np.arange(take.frames) / take.fps * doc.fps)[:, 1]
    reader = scene_ground(doc, bvh.parent)
    points = take.points()[:, indep.foot_points(take)]
    feet = indep.heights(take, points)
    if reader is None:
        toe = float(((feet - ground[:, None]).min(axis=1)).min() / h)
        skate_floor = plant_floor = ground
    else:
        # (a point with no surface within a quarter of the height above it, say a foot
        # deeper in the ground than that, is read against the PCAL's height: not hidden)
        def under(pts: np.ndarray) -> np.ndarray:
            out = reader.under(pts, 0.25 * h)
            return np.where(np.isnan(out), ground.reshape((-1,) + (1,) * (out.ndim - 1)), out)
        toe = float((feet - under(points)).min() / h)
        skate_floor = under(take.positions[:, indep.foot_joints(take)])
        plant_floor = under(take.positions[:, indep.ankle_joints(take)])
    t30 = _at30(take)
    kind = _kinds(doc, name, t30.frames, 30.0)
    r = indep.root_joint(t30)
    rel = t30.positions - t30.positions[:, r:r + 1]
    pop = np.linalg.norm(np.diff(rel, axis=0), axis=2).max(axis=1) / h        # (F - 1,)
    pop_bar = np.array([1.5 * src[k]["pop_p99"] for k in kind[1:]])
    worst = int(np.argmax(pop / pop_bar))
    acc = _acc(t30, h)                                                         # (F,)
    acc_ratio, acc_p99 = 0.0, 0.0
    for k in ("walk", "run"):
        mine = acc[kind == k]
        if mine.size >= 30:
            p99 = float(np.percentile(mine, 99))
            if p99 / (1.5 * src[k]["acc_p99"]) > acc_ratio:
                acc_ratio, acc_p99 = p99 / (1.5 * src[k]["acc_p99"]), p99
    runs = float(np.mean(kind == "run"))
    moving = _moving(doc, name, take.frames, take.fps)
    skate = indep.skating_steps_share(take, h, floor=skate_floor, band=BAND, frames=moving)
    prov = bvh.with_name(bvh.stem + ".provenance.json")
    kinds = _kinds(doc, name, take.frames, take.fps)
    data = json.loads(prov.read_text(encoding="utf-8"))      # the render's provenance
    lo, hi, out = _rates(data)
    return {"pos_mean": dev["mean"] / h, "pos_max": dev["max"] / h, "skate": skate,
            "skate_bar": _played_skate(data, moving, kinds, src),
            "skate_clip_bar": _played_skate(data, moving, kinds, src, frames=False),
            "skate_own_fps_bar": _played_skate(data, moving, kinds, src, at_fps=False),
            "skate_median": runs * src["run"]["skate"] + (1 - runs) * src["walk"]["skate"],
            "pop": float(pop[worst]), "pop_ratio": float(pop[worst] / pop_bar[worst]),
            "rate_min": lo, "rate_max": hi, "rate_out": out,
            "frozen": indep.frozen_frames(take)["frozen"], "toe": toe, "acc": acc_p99,
            "acc_ratio": acc_ratio, "plant": indep.planted_height(take, h, plant_floor),
            "plant_source": runs * src["run"]["plant"] + (1 - runs) * src["walk"]["plant"]}


def misses(row: dict[str, float]) -> list[str]:
    bad = []
    if row["pos_mean"] > 0.03 or row["pos_max"] > 0.10:
        bad.append("pos")
    if row["skate"] > row["skate_bar"] + 1e-9:
        bad.append("skate")
    if row["pop_ratio"] > 1.0:
        bad.append("pop")
    # (rate_out allows for what the provenance's runs round: see _rates)
    if not row["rate_out"] == 0:
        bad.append("rate")
    if row["frozen"] > 0:
        bad.append("frozen")
    if row["toe"] < -0.01:
        bad.append("toe")
    if row["acc_ratio"] > 1.0:
        bad.append("acc")
    return bad


def _invoke(args: list[str]) -> str:
    r = CliRunner().invoke(cli, args, catch_exceptions=False)
    if r.exit_code != 0:
        raise SystemExit(f"padlc {' '.join(args)} failed:\n{r.output}")
    return r.output


def _override(config: Config, sets: list[str]) -> Config:
    """``config`` with each ``SECTION.FIELD=VALUE`` of ``sets`` (a Python literal)."""
    for item in sets:
        key, _, value = item.partition("=")
        section, _, name = key.partition(".")
        part = getattr(config, section)
        config = replace(config, **{section: replace(part, **{name: ast.literal_eval(value)})})
    return config


def render_story(path: Path, db: Path | None, method: str, out: Path, sets: list[str]
                 ) -> pcal.Document:
    """``padlc compile`` into ``OUT/plan.pcal``, then render as ``padlc render -o OUT/
    --method METHOD`` does (through the same pipeline calls, so that ``--set`` can change
    the render config, and a ``plan.`` one the plan's): OUT/<subject>.bvh, its sidecar and provenance."""
    out.mkdir(parents=True, exist_ok=True)
    plan = out / "plan.pcal"
    plan_sets = [s for s in sets if s.startswith("plan.")]
    if plan_sets:      # planned through the pipeline, so that --set can change the plan
        planning = _override(DEFAULT, plan_sets)
        pipeline.write_plan(pipeline.compile_story(pipeline.read_story(path, planning),
                                                   planning), plan)
    else:
        _invoke(["compile", str(path), "-o", str(plan), "-q"])
    planned = pipeline.read_plan(str(plan))
    config = replace(planned.config, render=replace(planned.config.render, synthesis=method))
    config = _override(config, [s for s in sets if s.startswith("render.")])
    doc = planned.document
    rendering = pipeline.render_document(doc, config, None if db is None else str(db),
                                         source=str(plan), grid=pipeline.render_grid(planned)[0])
    story = statement_story(planned.story_path, planned.config)
    paths = {s.name: out / f"{s.name}.bvh" for s in doc.subjects}
    pipeline.write_rendering(rendering, paths, config, None if db is None else str(db), story)
    return doc


def measure_story(out: Path, doc: pcal.Document, src: dict[str, Any]
                  ) -> list[tuple[str, dict[str, float]]]:
    """Each subject of ``doc`` that moves, measured (:func:`measure`) from OUT/."""
    return [(s.name, measure(out / f"{s.name}.bvh", doc, s.name, src))
            for s in doc.subjects if any(p.subject == s.id for p in doc.paths)]


def _db(library: str, tmp: Path) -> Path | None:
    if library == "builtin":
        return None
    if library == "cmu":
        return CMU
    folder = tmp / "pymo_db" / "walk"
    folder.mkdir(parents=True, exist_ok=True)
    link = folder / PYMO.name
    if not link.exists():
        link.symlink_to(PYMO)
    return folder.parent


def _stories(which: str, tmp: Path) -> list[Path]:
    out: list[Path] = []
    if which in ("all", "examples"):
        out += sorted((ROOT / "examples").glob("*.padl"))
    if which in ("all", "generated"):
        folder = tmp / "stories"
        folder.mkdir(exist_ok=True)
        (folder / "open.toml").write_text(OPEN, encoding="utf-8")
        write_hill(folder / "hill.glb")
        for name, text in GENERATED.items():
            (folder / f"{name}.padl").write_text(text, encoding="utf-8")
            out.append(folder / f"{name}.padl")
    return out


def _fmt(row: dict[str, float], bad: list[str]) -> str:
    def m(col: str) -> str:
        return "*" if col in bad else " "
    return (f"{100 * row['pos_mean']:5.2f}/{100 * row['pos_max']:5.2f}{m('pos')} "
            f"{row['skate']:5.3f}/{row['skate_bar']:5.3f}{m('skate')} "
            f"{100 * row['pop']:5.1f}/{100 * row['pop'] / row['pop_ratio']:4.1f}{m('pop')} "
            f"{row['rate_min']:4.2f}-{row['rate_max']:4.2f} {100 * row['rate_out']:3.0f}%{m('rate')} "
            f"{row['frozen']:5d}{m('frozen')} {100 * row['toe']:6.2f}{m('toe')} "
            f"{row['acc']:5.2f} {row['acc_ratio']:4.2f}x{m('acc')} "
            f"{100 * row['plant']:4.1f}/{100 * row['plant_source']:3.1f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--libraries", default="builtin,cmu,pymo")
    ap.add_argument("--stories", default="all", choices=["all", "examples", "generated"])
    ap.add_argument("--only", default="", help="comma-separated story names to run")
    ap.add_argument("--method", default=DEFAULT.render.synthesis, choices=["graph", "matching"],
                    help="synthesis method (default: the renderer's, RenderConfig.synthesis)")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                    help="plan or render with this config field changed (e.g. render.lock_feet=False, plan.run_accel=3.0)")
    ap.add_argument("--keep", type=Path, help="keep the renders in this folder")
    ap.add_argument("--json", type=Path, help="also write the results as JSON")
    ap.add_argument("--tiny", action="store_true",
                    help="the built-in library and the stroll only (the smoke test's size)")
    a = ap.parse_args()
    if a.tiny:
        a.libraries, a.stories, a.only = "builtin", "generated", "stroll"
    with tempfile.TemporaryDirectory(prefix="padlc-quality-") as t:
        tmp = a.keep or Path(t)
        tmp.mkdir(parents=True, exist_ok=True)
        os.environ.setdefault("PADLC_CACHE", str(Path.home() / ".cache" / "padlc"))
        results: list[dict[str, object]] = []
        counts: dict[str, int] = {}
        for library in a.libraries.split(","):
            if library == "cmu" and not CMU.is_dir() or library == "pymo" and not PYMO.is_file():
                print(f"# {library}: no clips here, skipped")
                continue
            src = source_figures(library, tmp)
            print(f"\n## {library}: sources, walk / run ({src['walk']['clips']} / "
                  f"{src['run']['clips']} clips): skate {src['walk']['skate']:.3f} / "
                  f"{src['run']['skate']:.3f}, pop p99 {100 * src['walk']['pop_p99']:.2f} / "
                  f"{100 * src['run']['pop_p99']:.2f} % H, root acc p99 "
                  f"{src['walk']['acc_p99']:.2f} / {src['run']['acc_p99']:.2f} H/s^2, "
                  f"planted ankles {100 * src['walk']['plant']:.2f} / "
                  f"{100 * src['run']['plant']:.2f} % H")
            head = (f"{'story':13s} {'subject':8s} {'pos mean/max %':15s} {'skate/bar':12s}"
                    f"{'pop/bar %':11s} {'rate, out':15s} {'frozen':6s} {'toe %':7s} "
                    f"{'acc p99, /bar':13s}  {'plant/src %'}")
            print(head)
            print("-" * len(head))
            db = _db(library, tmp)
            for story in _stories(a.stories, tmp):
                if a.only and story.stem not in a.only.split(","):
                    continue
                folder = tmp / library / story.stem
                rows = measure_story(folder, render_story(story, db, a.method, folder, a.set),
                                     src)
                for name, row in rows:
                    bad = misses(row)
                    for b in bad:
                        counts[f"{library}:{b}"] = counts.get(f"{library}:{b}", 0) + 1
                    print(f"{story.stem:13s} {name:8s} {_fmt(row, bad)}")
                    results.append({"library": library, "story": story.stem,
                                    "subject": name, **row, "misses": bad,
                                    "sources": {k: v for k, v in src.items()
                                                if k not in ("steps", "played")}})
        print("\nmisses (subject rows):", ", ".join(f"{k} {v}" for k, v in
                                                   sorted(counts.items())) or "none")
        if a.json:
            a.json.write_text(json.dumps({"method": a.method, "rows": results}, indent=1),
                              encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
