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


#: A walk and a run over :func:`write_hill`'s hill, in metres (tests/test_terrain_feet.py,
#: bench/quality.py).
HILL_STORY = ('scene "hill.glb".\nfps 30.\n'
              "character ann: human, height 1.75, width 0.4, arm 0.6.\n"
              "character ben: human, height 1.75, width 0.4, arm 0.6.\n"
              "walk, ann, 0-900, (-2, 0, 1), target: (-2, 0, 39).\n"
              "run, ben, 0-420, (2, 0, 1), target: (2, 0, 39).\n")


def write_hill(path: Path, amp: float = 3.0, length: float = 40.0) -> None:
    """A glTF scene: a cosine hill ``amp`` metres high along +Z from z = 0 to ``length``
    (slopes up to 13 degrees), flat ground either side, x from -10 to 10, one terrain
    mesh 'ground' on a 0.5 m grid, its faces' normals up."""
    import numpy as np
    import trimesh

    xs, zs = np.arange(-10, 10.01, 0.5), np.arange(-5, length + 5.01, 0.5)
    X, Z = np.meshgrid(xs, zs)
    Y = np.where((Z > 0) & (Z < length), amp * (1 - np.cos(2 * np.pi * Z / length)) / 2, 0.0)
    n = len(xs)
    faces = []
    for r in range(len(zs) - 1):
        for c in range(n - 1):
            a, b, d, e = r * n + c, r * n + c + 1, (r + 1) * n + c, (r + 1) * n + c + 1
            faces += [[a, d, b], [b, d, e]]
    mesh = trimesh.Trimesh(np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1),
                           np.array(faces), process=False)
    s = trimesh.Scene()
    s.add_geometry(mesh, node_name="ground", geom_name="ground")
    path.write_bytes(s.export(file_type="glb"))
