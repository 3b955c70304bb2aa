"""Natural speed ranges refined from a clip database (padlc.motion.speeds,
pipeline.speeds_from_clips): the ranges are what the database's clips cover within
the 0.8-1.25 playback band, they reach the PCAL's options, and the planner keeps to
them (measured on the PCAL at every frame)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import indep
from padlc import pipeline
from padlc.config import DEFAULT
from padlc.motion.library import builtin_database
from padlc.motion.speeds import PLAY_BAND, clip_speeds, refine

ROOT = Path(__file__).resolve().parents[1]
CMU = ROOT.parent / "shared" / "mocap" / "cmu"


def test_ranges_are_the_clips_within_the_band() -> None:
    db = builtin_database()
    walks = clip_speeds(db, ("walk",))
    runs = clip_speeds(db, ("run", "jog"))
    assert len(walks) >= 2 and len(runs) >= 2
    cfg, notes = refine(DEFAULT, db)
    p = cfg.plan
    assert p.walk_speed_min == pytest.approx(min(walks) * PLAY_BAND[0], abs=1e-4)
    assert p.walk_speed_max == pytest.approx(max(walks) * PLAY_BAND[1], abs=1e-4)
    assert p.run_speed_min == pytest.approx(min(runs) * PLAY_BAND[0], abs=1e-4)
    assert p.run_speed_max == pytest.approx(max(runs) * PLAY_BAND[1], abs=1e-4)
    assert len(notes) == 2 and all("from the database" in n for n in notes)
    # every clip's own speed lies inside its action's range
    assert all(p.walk_speed_min <= s <= p.walk_speed_max for s in walks)


def test_a_database_without_runs_keeps_the_run_range(tmp_path: Path) -> None:
    from dataclasses import replace
    db = builtin_database()
    walk_only = replace(db, clips=tuple(c for c in db.clips if c.action == "walk"),
                        aliases=())
    cfg, notes = refine(DEFAULT, walk_only)
    assert (cfg.plan.run_speed_min, cfg.plan.run_speed_max) == \
        (DEFAULT.plan.run_speed_min, DEFAULT.plan.run_speed_max)
    assert any("no moving run clips" in n for n in notes)


@pytest.mark.skipif(not (CMU / "walk").is_dir(), reason="shared CMU mocap not present")
def test_the_refined_ranges_reach_the_pcal_and_hold(tmp_path: Path) -> None:
    cfg, _ = pipeline.speeds_from_clips(DEFAULT, str(CMU))
    scene = ROOT / "examples" / "square.toml"
    story = tmp_path / "s.padl"
    story.write_text(f'scene "{scene}".\nfps 30.\ncharacter alice: human, height 30, width 4, '
                     "arm 10.\nwalk, alice, 0-600, (40, 0, 20), target: (40, 0, 160).\n",
                     encoding="utf-8")
    out = tmp_path / "s.pcal"
    pipeline.write_plan(pipeline.compile_story(pipeline.read_story(story, cfg), cfg), out)
    planned = pipeline.read_plan(str(out))
    assert planned.config.plan.walk_speed_min == cfg.plan.walk_speed_min
    assert planned.config.plan.walk_speed_max == cfg.plan.walk_speed_max
    doc = planned.document
    p = indep.plan_positions(doc, "alice", np.arange(0, 601, dtype=float))[:, [0, 2]]
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) * 30.0 / 30.0      # heights/s
    cruise = np.median(v[v > 0.5 * v.max()])
    # a long window: it cruises at the slowest pace the clips allow, then stands
    assert cruise == pytest.approx(cfg.plan.walk_speed_min, rel=0.05)
    assert any(q.action == "stand" for q in doc.paths)


def test_compile_speeds_from_option(tmp_path: Path) -> None:
    """``padlc compile --speeds-from builtin``: the ranges reach the PCAL's options and
    --explain says where they came from; a path that is no folder is a usage error."""
    from click.testing import CliRunner

    from padlc.cli import cli
    runner = CliRunner()
    out = tmp_path / "s.pcal"
    r = runner.invoke(cli, ["compile", str(ROOT / "examples" / "square.padl"), "-o", str(out),
                            "--speeds-from", "builtin", "--explain"])
    assert r.exit_code == 0, r.output
    assert "speeds: walk:" in r.output and "from the database's clips" in r.output
    want, _ = refine(DEFAULT, builtin_database())
    got = pipeline.read_plan(str(out)).config.plan
    assert (got.walk_speed_min, got.walk_speed_max, got.run_speed_min, got.run_speed_max) == \
        (want.plan.walk_speed_min, want.plan.walk_speed_max, want.plan.run_speed_min,
         want.plan.run_speed_max)
    r = runner.invoke(cli, ["compile", str(ROOT / "examples" / "square.padl"), "-o", str(out),
                            "--speeds-from", str(tmp_path / "none")])
    assert r.exit_code == 2 and "not a folder of clips" in r.output
