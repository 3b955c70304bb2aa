"""Scene files padlc reads, and their TOML form read with file-and-line errors.

Two kinds of scene file: a scene description (``.toml``: ``[[object]]`` tables,
each with a ``name``) and a mesh file trimesh reads (``.glb``, ``.gltf``,
``.obj``, ``.ply``, ``.stl``).  :func:`padlc.scene.load.object_names` lists a
scene's object names for checking a story before planning.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from ..errors import SceneError, toml_error
from ..fileio import read_capped

SCENE_SUFFIXES = (".toml", ".glb", ".gltf", ".obj", ".ply", ".stl")


def read_toml(path: Path, display: str) -> tuple[str, dict[str, Any]]:
    """The text of the TOML file at ``path`` and its tables; errors name the file (and line)."""
    try:
        text = read_capped(path, 16 << 20, "scene", display).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError.in_file(display, None, f"cannot read scene file: {exc}") from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise toml_error(SceneError, display, exc) from None
