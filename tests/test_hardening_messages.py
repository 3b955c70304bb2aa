"""Hardening, round two (issue 16): messages and tracebacks found in scenes and clips.

glTF extras of the wrong type, mesh files trimesh cannot read (a missing
optional module, an empty message), clip databases holding a link to a device
or a FIFO (skipped without a word), a skeleton without height (NaN in the
synthesis): each is a clear error or warning, never a traceback.  Runs that
could hang (a FIFO) go through a subprocess under a time and memory limit.

These need the fixes in ``scene/mesh.py``, ``motion/database.py`` and
``motion/clipindex.py`` of the issue-16 round-two report.
"""

from __future__ import annotations

import json
import os
import re
import resource
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import trimesh
from click.testing import CliRunner

from padlc.cli import cli
from padlc.motion.bvh import dumps_bvh
from padlc.motion.library import library_motions

CHARACTER = "character a: human, height 30, width 4, arm 10."
STORY = f"fps 30.\n{CHARACTER}\nwalk, a, 0-60, (0, 0, 0), target: (20, 0, 0).\n"
PCAL = ("pcal 1.\nfps 30.\nsubject 1 a: human, height 30, width 4, arm 10.\n"
        "path 1: (0, 0, 0), (30, 0, 0), 0, 40, walk.\n")
MEMORY = 3 << 30
posix_only = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs POSIX")


def invoke(*args: str) -> Any:
    try:
        runner = CliRunner(mix_stderr=False)    # type: ignore[call-arg]  # click < 8.2
    except TypeError:
        runner = CliRunner()
    return runner.invoke(cli, list(args), catch_exceptions=False)


def bounded(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY, MEMORY))

    return subprocess.run([sys.executable, "-m", "padlc", *args], capture_output=True,
                          text=True, timeout=timeout, preexec_fn=limit, check=False,
                          env={**os.environ, "PADLC_NO_CACHE": "1"})


def story_with(folder: Path, scene: str) -> Path:
    p = folder / "s.padl"
    p.write_text(f'scene "{scene}".\n' + STORY, encoding="utf-8")
    return p


def glb_with_extras(extras: dict[str, Any]) -> bytes:
    """A one-box GLB whose node 'crate' has ``extras``."""
    s = trimesh.Scene()
    box = trimesh.creation.box(extents=(2, 2, 2))
    box.apply_translation([5, 1, 5])
    s.add_geometry(box, node_name="crate", geom_name="crate")
    glb = s.export(file_type="glb")
    n = struct.unpack_from("<I", glb, 12)[0]
    doc = json.loads(glb[20:20 + n])
    for node in doc["nodes"]:
        if node.get("name") == "crate":
            node["extras"] = extras
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text + glb[20 + n:]
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


# glTF extras ---------------------------------------------------------------------------

@pytest.mark.parametrize("extras, words", [
    ({"padlc_front": ["x"]}, ["padlc_front must be one of", '["x"]']),
    ({"padlc_front": 3}, ["padlc_front must be one of", "not 3"]),
    ({"padlc_front": {"a": 1}}, ["padlc_front must be one of"]),
    ({"padlc_kind": 7}, ["padlc_kind must be terrain or obstacle", "not 7"]),
    ({"padlc_kind": "decor"}, ["padlc_kind must be terrain or obstacle", "'decor'"]),
])
def test_gltf_extras_of_the_wrong_type_are_errors(tmp_path: Path, extras: dict[str, Any],
                                                  words: list[str]) -> None:
    (tmp_path / "x.glb").write_bytes(glb_with_extras(extras))
    r = invoke("check", str(story_with(tmp_path, "x.glb")))
    assert r.exit_code == 1, r.output
    assert "object 'crate'" in r.stderr
    for w in words:
        assert w in r.stderr, r.stderr


def test_gltf_extras_of_the_right_type_still_work(tmp_path: Path) -> None:
    (tmp_path / "x.glb").write_bytes(glb_with_extras({"padlc_front": "-x",
                                                      "padlc_kind": "obstacle"}))
    r = invoke("check", str(story_with(tmp_path, "x.glb")))
    assert r.exit_code == 0, r.stderr


# mesh files trimesh cannot read --------------------------------------------------------

@pytest.mark.parametrize("name, data", [
    ("bad.obj", bytes(range(256)) * 4),         # not UTF-8: trimesh wants charset_normalizer
    ("bad.stl", b"\xff\xfe" * 300),
    ("empty.glb", b""),                         # an IndexError inside trimesh
    ("zero.glb", b"glTF" + b"\0" * 40),
])
def test_a_mesh_trimesh_cannot_read_gets_a_plain_message(tmp_path: Path, name: str,
                                                         data: bytes) -> None:
    (tmp_path / name).write_bytes(data)
    r = invoke("check", str(story_with(tmp_path, name)))
    assert r.exit_code == 1, r.output
    assert "No module named" not in r.stderr
    assert "charset_normalizer" not in r.stderr
    said = re.search(r"cannot load scene: (.*)", r.stderr)
    assert said and said.group(1).strip(), r.stderr       # never an empty reason
    if name.endswith((".obj", ".stl")):
        assert "not UTF-8 text" in said.group(1)


# clip databases ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def clip_text() -> str:
    return dumps_bvh(library_motions()["idle"].slice(0, 60))


def _db(tmp_path: Path, clip_text: str) -> Path:
    walk = tmp_path / "db" / "walk"
    walk.mkdir(parents=True)
    (walk / "good.bvh").write_text(clip_text, encoding="utf-8")
    (tmp_path / "s.pcal").write_text(PCAL, encoding="utf-8")
    return walk


@posix_only
@pytest.mark.parametrize("kind, said", [("device", "is a device"), ("fifo", "FIFO"),
                                        ("dangling", "broken symbolic link"), ("loop", "loop")])
def test_a_clip_that_is_not_a_file_is_skipped_with_a_warning(tmp_path: Path, clip_text: str,
                                                             kind: str, said: str) -> None:
    walk = _db(tmp_path, clip_text)
    bad = walk / "bad.bvh"
    if kind == "device":
        os.symlink("/dev/zero", bad)
    elif kind == "fifo":
        os.mkfifo(bad)
    elif kind == "dangling":
        os.symlink("nowhere.bvh", bad)
    else:
        os.symlink("bad.bvh", bad)
    r = bounded("render", str(tmp_path / "s.pcal"), "--bvh-db", str(tmp_path / "db"),
                "-o", str(tmp_path / "out") + "/")
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    [line] = [ln for ln in r.stderr.splitlines() if "bad.bvh" in ln]
    assert "warning: skipped a clip" in line and said in line, r.stderr
    assert (tmp_path / "out" / "a.bvh").is_file()


def _flat(text: str) -> str:
    """Every OFFSET moved into the floor plane (y = 0): a skeleton without height."""
    return re.sub(r"OFFSET (\S+) (\S+) (\S+)", r"OFFSET \1 0 \3", text)


def test_a_skeleton_without_height_is_skipped_not_a_traceback(tmp_path: Path,
                                                              clip_text: str) -> None:
    walk = _db(tmp_path, clip_text)
    (walk / "flat.bvh").write_text(_flat(clip_text), encoding="utf-8")
    r = bounded("render", str(tmp_path / "s.pcal"), "--bvh-db", str(tmp_path / "db"),
                "-o", str(tmp_path / "out") + "/")
    assert r.returncode == 0, r.stderr
    assert "flat.bvh: warning: skipped a bad clip: the skeleton has no height" in r.stderr


def test_a_database_of_skeletons_without_height_is_an_error(tmp_path: Path,
                                                            clip_text: str) -> None:
    walk = _db(tmp_path, clip_text)
    (walk / "good.bvh").write_text(_flat(clip_text), encoding="utf-8")
    r = bounded("render", str(tmp_path / "s.pcal"), "--bvh-db", str(tmp_path / "db"),
                "-o", str(tmp_path / "out") + "/")
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert "no usable clips" in r.stderr and "no height" in r.stderr


# a grid too large: blamed on its cause -------------------------------------------------

def test_a_grid_too_large_for_far_positions_names_the_far_position(tmp_path: Path) -> None:
    story = tmp_path / "far.padl"
    story.write_text(f"fps 30.\n{CHARACTER}\n"
                     "walk, a, 0-60, (0, 0, 0), target: (6000, 0, 6000).\n", encoding="utf-8")
    r = invoke(str(story), "-o", str(tmp_path / "far.pcal"))
    assert r.exit_code == 1, r.output
    assert r.stderr.startswith(f"{story}:3:35: error: the scene needs a grid of"), r.stderr
    assert "positions are too far apart" in r.stderr
    assert "border" not in r.stderr


def test_a_grid_too_large_for_the_border_names_the_tall_character(tmp_path: Path) -> None:
    story = tmp_path / "tall.padl"
    story.write_text("fps 30.\ncharacter a: human, height 30000, width 4, arm 10.\n"
                     "walk, a, 0-60, (0, 0, 0), target: (20, 0, 0).\n", encoding="utf-8")
    r = invoke(str(story), "-o", str(tmp_path / "tall.pcal"))
    assert r.exit_code == 1, r.output
    assert r.stderr.startswith(f"{story}:2:11: error: the scene needs a grid of"), r.stderr
    assert "a border of 105,000 units for 'a'" in r.stderr
