"""The names of a scene's objects, for checking a story before planning.

Two kinds of scene file:

* a scene description (``.toml``): ``[[object]]`` tables, each with a ``name``;
* a mesh file trimesh reads (``.glb``, ``.gltf``, ``.obj``, ``.ply``, ``.stl``):
  the names of the scene graph's nodes that hold geometry.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

from ..errors import SceneError

SCENE_SUFFIXES = (".toml", ".glb", ".gltf", ".obj", ".ply", ".stl")


def _toml_error(display: str, exc: tomllib.TOMLDecodeError) -> SceneError:
    m = re.search(r"\(at line (\d+), column (\d+)\)", str(exc))
    msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", str(exc))
    if m:
        return SceneError.in_file(display, int(m.group(1)),
                                  f"invalid TOML: {msg} (column {m.group(2)})")
    return SceneError.in_file(display, None, f"invalid TOML: {msg}")


def read_toml(path: Path, display: str) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError.in_file(display, None, f"cannot read scene file: {exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _toml_error(display, exc) from None


def object_names(path: Path, display: str | None = None) -> tuple[str, ...]:
    """The object names of the scene at ``path``, in file order.

    Raises :class:`SceneError` naming the file when it cannot be read.
    """
    display = display or str(path)
    suffix = path.suffix.lower()
    if suffix not in SCENE_SUFFIXES:
        raise SceneError.in_file(display, None, f"unknown scene format '{path.suffix}'"
                                 f" (padlc reads {', '.join(SCENE_SUFFIXES)})")
    if suffix == ".toml":
        data = read_toml(path, display)
        objs = data.get("object", [])
        if not isinstance(objs, list):
            raise SceneError.in_file(display, None, "'object' must be an array of tables "
                                     "([[object]])")
        names = []
        for i, o in enumerate(objs, 1):
            if not isinstance(o, dict) or not isinstance(o.get("name"), str):
                raise SceneError.in_file(display, None, f"object {i} has no name")
            names.append(o["name"])
        return tuple(names)
    return _mesh_names(path, display)


def _mesh_names(path: Path, display: str) -> tuple[str, ...]:
    from .load import mesh_scene    # here: load imports this module

    return mesh_scene(path, display, names_only=True)[0]
