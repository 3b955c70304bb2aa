"""One shot for the export tests: a story over the example square, planned, read back
and rendered (tests/test_export.py, test_export_usd.py and test_provenance.py share
it; each writes the files it tests)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from padlc import pipeline
from padlc.padl.story import Story
from padlc.pipeline import Planned, Rendering
from padlc.plan.planner import load_story_scene
from padlc.scene.model import Scene

ROOT = Path(__file__).resolve().parents[1]

#: An open 420 x 420 ground and nothing on it (the gait and motion-matching tests' scene).
OPEN_SCENE = """\
[scene]
version = 1
name = "open"

[[object]]
name = "ground"
shape = "box"
size = [420, 1, 420]
position = [210, -1, 210]
kind = "terrain"
"""


@dataclass(frozen=True)
class Shot:
    tmp: Path
    story: Story
    pcal: Path
    planned: Planned
    rendering: Rendering
    scene: Scene


def make_shot(tmp: Path, text: str, db: str | None = None) -> Shot:
    """``text`` (a story naming scene "square.toml") in ``tmp``: compiled to
    ``shot.pcal``, read back, and rendered (``db``: a clip database; default: the
    built-in library)."""
    (tmp / "square.toml").write_bytes((ROOT / "examples" / "square.toml").read_bytes())
    (tmp / "shot.padl").write_text(text, encoding="utf-8")
    story = pipeline.read_story(tmp / "shot.padl")
    pcal = tmp / "shot.pcal"
    pipeline.write_plan(pipeline.compile_story(story), pcal)
    planned = pipeline.read_plan(str(pcal))
    rendering = pipeline.render_document(planned.document, planned.config, db)
    return Shot(tmp, story, pcal, planned, rendering, load_story_scene(story, planned.config))
