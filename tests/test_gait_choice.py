"""The built-in library plays its gaits near their own pace (issue 13: a time-warp
band of about 0.8-1.25x): it has three walks and three runs
(:data:`padlc.motion.library.GAITS`), and the synthesiser picks, for each
statement, the variant nearest the speed the statement holds
(:meth:`padlc.motion.pieces.Synthesiser._pick`, :func:`padlc.motion.pieces.cruise_speed`).

Stories are planned by padlc (natural timing: ramps in and out, cruise speeds
inside the walk's 0.6-1.4 and the run's 1.4-3.2 heights/s) on an open ground,
rendered by ``padlc render`` without a clip database, and the playback rate read
back from what the render wrote: the runs of ``OUT.provenance.json`` (each run's
``rate``, source seconds per second) and the sidecar's ``rates``.  A frame counts
where the subject moves at its statement's cruise: on a PCAL path whose speed is
within 1% of the statement's fastest path (the ramps of a start and a stop are
left out: PCAL samples them, a knot every frame or few, and their last frames come
within 3% of the cruise) and inside the action's natural range.  The provenance's rate of the
frame before a clip join and of the join itself is left out too: a looping clip's
last frame is the next one's first pose, which the join plays twice (one source
frame, 1/60 s), so the provenance sees those two frames play slower (0.5-0.75x);
the sidecar's rates, the time warp's, are checked there as everywhere.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from padlc import pcal
from padlc.cli import cli
from padlc.config import DEFAULT, RenderConfig
from padlc.motion.graph import build_graph
from padlc.motion.library import GAITS, builtin_database, clip_name
from padlc.motion.pieces import Synthesiser
from padlc.motion.render import render
from padlc.padl import read_story
from padlc.plan import plan_story
from shots import OPEN_SCENE

H = 30.0
BAND = (0.8, 1.25)
NATURAL = {"walk": (DEFAULT.plan.walk_speed_min, DEFAULT.plan.walk_speed_max),
           "run": (DEFAULT.plan.run_speed_min, DEFAULT.plan.run_speed_max)}
#: The speed weight this test renders with: the one that keeps the band at the
#: speeds halfway between two variants (RenderConfig.speed_weight's recommended
#: default; at 2 a transition's cost can keep a variant up to 1.29x).
WEIGHT = 8.0


#: subject -> (action, cruise speed asked, heights/s): a stroll, a walk, a brisk
#: walk, a jog, a run, a fast run, each on its own straight line.
STRAIGHTS = {"sam": ("walk", 0.62), "wes": ("walk", 0.82), "bea": ("walk", 1.2),
             "jo": ("run", 1.6), "ray": ("run", 2.2), "fay": ("run", 2.9)}
#: Speeds between two variants, where a transition cost could tip the choice.
BETWEEN = {"ann": ("walk", 0.7), "ben": ("walk", 0.97), "cal": ("run", 1.9),
           "dan": ("run", 2.55)}


def _story(subjects: dict[str, tuple[str, float]]) -> str:
    lines = ['scene "open.toml".', "fps 30."]
    lines += [f"character {n}: human, height 30, width 4, arm 10." for n in subjects]
    for k, (name, (action, speed)) in enumerate(subjects.items()):
        dist = 380 if action == "run" else 300
        # the seconds the ramps from rest and to a stop add at the config's accelerations
        accel = DEFAULT.plan.run_accel if action == "run" else DEFAULT.plan.accel
        ramp = speed / accel + 0.1
        end = int((dist / H / speed + ramp) * 30)
        z = 30 + 60 * k
        lines.append(f"{action}, {name}, 0-{end}, (10, 0, {z}), target: ({10 + dist}, 0, {z}).")
    return "\n".join(lines) + "\n"


def cruise_frames(doc: pcal.Document, subject: str) -> dict[int, str]:
    """PCAL frame -> action, for the frames ``subject`` moves at its statement's
    cruise (see the module notes)."""
    sid = doc.subject(subject).id
    paths = [p for p in doc.paths if p.subject == sid]
    out: dict[int, str] = {}
    for st in {p.param("statement") for p in paths}:
        mine = [p for p in paths if p.param("statement") == st and p.action in NATURAL]
        speeds = [math.hypot(p.end[0] - p.start[0], p.end[2] - p.start[2])
                  / max(p.end_frame - p.start_frame + 1, 1) * doc.fps / H for p in mine]
        if not mine:
            continue
        top = max(speeds)
        for p, v in zip(mine, speeds, strict=True):
            lo, hi = NATURAL[p.action]
            if v >= 0.99 * top and lo <= v <= hi:      # (its first frame: the knot)
                out.update({f: p.action for f in range(p.start_frame + 1, p.end_frame + 1)})
    return out


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The straight story compiled and rendered by the CLI, in its folder."""
    folder = tmp_path_factory.mktemp("gaits")
    (folder / "open.toml").write_text(OPEN_SCENE, encoding="utf-8")
    (folder / "gaits.padl").write_text(_story(STRAIGHTS), encoding="utf-8")
    runner = CliRunner()
    for args in (["compile", str(folder / "gaits.padl"), "-o", str(folder / "gaits.pcal")],
                 ["render", str(folder / "gaits.pcal"), "-o", str(folder) + "/"]):
        result = runner.invoke(cli, args, catch_exceptions=False)
        assert result.exit_code == 0, result.output
    return folder


def _frame_rates(prov: dict) -> tuple[np.ndarray, list[str]]:
    """(frames,) the rate of each frame from the provenance runs, and each frame's
    clip name ('' where none)."""
    rate = np.full(prov["frames"], np.nan)
    clip = [""] * prov["frames"]
    for run in prov["runs"]:
        a, b = run["start"], run["start"] + run["count"]
        if run["source"] == "clip":
            rate[a:b] = run["rate"]
            clip[a:b] = [prov["clips"][run["clip"]]["name"]] * run["count"]
    return rate, clip


@pytest.mark.parametrize("subject", sorted(STRAIGHTS))
def test_cruising_gaits_play_within_the_band(rendered: Path, subject: str) -> None:
    """On every frame at cruise, the clip plays within 0.8-1.25x of its own pace, by
    the provenance file's runs and by the sidecar's rates alike; and the clip is
    the variant nearest the statement's speed (until the stop is in sight)."""
    doc = pcal.read(str(rendered / "gaits.pcal"))
    prov = json.loads((rendered / f"{subject}.provenance.json").read_text(encoding="utf-8"))
    side = json.loads((rendered / f"{subject}.bvh.padlc.json").read_text(encoding="utf-8"))
    rate, clip = _frame_rates(prov)
    frames = sorted(cruise_frames(doc, subject))
    assert len(frames) >= 60, subject                   # two seconds or more at cruise
    seams = {f for j in side["joins"] for f in (j - 1, j)}
    r = rate[[f for f in frames if f not in seams]]
    side_r = np.array([side["rates"][f] for f in frames], dtype=float)
    for rates in (r, side_r):                           # (they differ a little at joins)
        assert BAND[0] <= rates.min() and rates.max() <= BAND[1], (subject, rates)
    action, speed = STRAIGHTS[subject]
    nearest = min((s for s in GAITS if clip_name(s).startswith(action + "/")),
                  key=lambda s: abs(math.log(GAITS[s].speed / speed)))
    # (motion matching sees max(match_horizons) seconds ahead: in the cruise's last such
    # stretch the stop's ramp is in its query, and a slower variant may take over)
    ahead = int(math.ceil(max(DEFAULT.render.match_horizons) * doc.fps))
    steady = [f for f in frames if f <= frames[-1] - ahead]
    assert len(steady) >= 30, subject
    assert {clip[f] for f in steady} == {clip_name(nearest)}, subject


def test_speeds_between_variants_stay_in_the_band() -> None:
    """Halfway (in rate) between two variants, and on a start, stop and corner story:
    still within the band at cruise."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "open.toml").write_text(OPEN_SCENE, encoding="utf-8")
        story = _story(BETWEEN) + (
            "walk, ann, 460-620, here, target: (200, 0, 60).\n"       # a corner, then a stop
            "run, cal, 230-350, here, target: (150, 0, 300).\n")
        (folder / "between.padl").write_text(story, encoding="utf-8")
        plan = plan_story(read_story(folder / "between.padl"))
    doc = plan.document
    db = builtin_database()
    results, _ = render(doc, db, build_graph(db), RenderConfig(speed_weight=WEIGHT))
    for name, motion in results:
        frames = sorted(cruise_frames(doc, name))
        assert len(frames) >= 30, name
        r = np.asarray(motion.rates)[frames]
        assert BAND[0] <= r.min() and r.max() <= BAND[1], (name, r.min(), r.max())


@pytest.mark.parametrize("action", ["walk", "run"])
def test_pick_chooses_the_variant_nearest_the_speed(action: str) -> None:
    """At every speed of the action's natural range, from standing and from each of
    its variants (the motion graph's transitions between them), the clip chosen
    plays within the band; away from the halfway points, from standing, it is the
    nearest variant (from another variant, the graph's edges may keep the next but
    one out of reach: the fast run goes on into the run only through the jog)."""
    db = builtin_database(H, 60.0)
    graph = build_graph(db)
    syn = Synthesiser(db, graph, 1.0, 30.0, RenderConfig(speed_weight=WEIGHT))
    idle = [c.name for c in db.clips].index("idle/idle")
    variants = [int(i) for i in db.indices(action)]
    lo, hi = NATURAL[action]
    pace = {i: db.clips[i].speed for i in variants}
    for v in np.linspace(lo, hi, 41) * H:
        ranked = sorted(variants, key=lambda i: abs(math.log(pace[i] / v)))
        clear = abs(math.log(pace[ranked[1]] / v)) - abs(math.log(pace[ranked[0]] / v)) > 0.1
        for prev in [None, idle, *variants]:
            got = syn._pick(action, prev, float(v))
            assert BAND[0] <= v / pace[got] <= BAND[1], (action, v / H, prev, db.clips[got].name)
            if clear and prev in (None, idle):
                assert got == ranked[0], (action, v / H, prev, db.clips[got].name)
