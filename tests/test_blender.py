"""Blender as the client: our BVH imported by Blender gives our joint positions.

Blender's Python module (bpy 5.0.1, the newest build for Python 3.11) needs
numpy < 2, so it lives in its own virtual environment: ``.venv-bpy`` at the top
of the checkout (the README's test command makes it), or the Python named by
``PADLC_BPY_PYTHON``.  Without it the tests skip and say so -- except when
``PADLC_REQUIRE_BLENDER=1`` (set by CI), where they fail instead.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from blender_env import bpy_python
from padlc.motion.bvh import dumps_bvh, parse_bvh
from padlc.motion.graph import build_graph
from padlc.motion.render import render
from padlc.padl import read_story
from padlc.plan import plan_story

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tests" / "blender" / "import_bvh.py"
CMU = ROOT.parent / "shared" / "mocap" / "cmu"
pytestmark = pytest.mark.slow               # each test starts Blender in a subprocess




def _blender_positions(bvh: Path, frames: list[int], tmp: Path) -> dict:
    out = tmp / "blender.json"
    r = subprocess.run([bpy_python(), str(SCRIPT), str(bvh), json.dumps(frames), str(out)],
                       capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return json.loads(out.read_text(encoding="utf-8"))


def _compare(text: str, height: float, tmp: Path) -> None:
    path = tmp / "anim.bvh"
    path.write_text(text, encoding="utf-8")
    motion = parse_bvh(text, str(path))
    ours = motion.positions()                      # (F, J, 3), BVH axes
    frames = sorted({0, 1, motion.frames // 3, motion.frames // 2, motion.frames - 1})
    got = _blender_positions(path, frames, tmp)
    assert got["frame_end"] - got["frame_start"] + 1 == motion.frames
    assert abs(got["fps"] - motion.fps) < 1e-3 * motion.fps
    index = {n: k for k, n in enumerate(motion.skeleton.names)}
    for f in frames:
        pts = np.array(got["positions"][str(f)])          # Blender axes: (x, -z, y)
        bvh_axes = np.stack([pts[:, 0], pts[:, 2], -pts[:, 1]], axis=1)
        mine = ours[f, [index[n] for n in got["bones"]]]
        err = np.abs(bvh_axes - mine).max()
        assert err <= 1e-4 * height, (f, err)


@pytest.fixture(scope="module")
def village_plan():
    return plan_story(read_story(ROOT / "examples" / "village.padl"))


def test_blender_reads_builtin_library_render(village_plan, tmp_path: Path) -> None:
    from padlc.motion.library import builtin_database
    db = builtin_database()
    (name, motion), *_ = render(village_plan.document, db, build_graph(db))[0]
    _compare(dumps_bvh(motion), village_plan.document.subject(name).body.height, tmp_path)


def test_blender_reads_cmu_render(village_plan, tmp_path: Path,
                                  monkeypatch: pytest.MonkeyPatch) -> None:
    if not CMU.is_dir():
        pytest.skip(f"no CMU clips at {CMU}")
    monkeypatch.setenv("PADLC_CACHE", str(tmp_path / "cache"))
    from padlc.motion.database import load_database
    db = load_database(CMU)
    results, _ = render(village_plan.document, db, build_graph(db))
    name, motion = results[-1]
    _compare(dumps_bvh(motion), village_plan.document.subject(name).body.height, tmp_path)
