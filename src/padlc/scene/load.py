"""Loading scenes: a TOML scene description or any mesh file trimesh reads.

A TOML description lists its objects (``[[object]]`` tables: a box, a
cylinder or a mesh file, placed and turned).  A mesh file's objects are its
named nodes (:mod:`padlc.scene.nodes`), their kinds and fronts as
:mod:`padlc.scene.mesh` says.
"""

from __future__ import annotations

import math
import os
import re
import stat
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..arrays import Floats
from ..config import DEFAULT, Config
from ..errors import SceneError
from ..fileio import resolve_reference
from ..hints import did_you_mean
from ..numbers import fmt_number
from ..source import Source
from .catalog import SCENE_SUFFIXES, read_toml
from .mesh import AXES as _AXES
from .mesh import footprint_of, mesh_scene
from .mesh import make_object as _object
from .model import MAX_COORD, Circle, Footprint, Kind, Scene, SceneObject, axes_from_yaw

__all__ = ["MAX_COORD", "footprint_of", "load_scene", "object_names"]

_RANGE = f"from -{fmt_number(MAX_COORD)} to {fmt_number(MAX_COORD)}"


def load_scene(path: str | Path, display: str | None = None, config: Config = DEFAULT) -> Scene:
    """Read the scene at ``path``; errors name the file (and line, for TOML)."""
    path = Path(path)
    display = display or str(path)
    try:
        found = path.exists()
    except (OSError, ValueError) as exc:
        raise SceneError.in_file(display, None, f"cannot use this scene file name: {exc}") \
            from None
    if not found and not path.is_symlink():
        raise SceneError.in_file(display, None, "no such scene file")
    # a FIFO, a device, a folder or a link loop: the capped reader says which
    suffix = path.suffix.lower()
    if suffix not in SCENE_SUFFIXES:
        raise SceneError.in_file(display, None, f"unknown scene format '{path.suffix}' "
                                 f"(padlc reads {', '.join(SCENE_SUFFIXES)})")
    aliases: tuple[tuple[str, str], ...] = ()
    if suffix == ".toml":
        objects = _from_toml(path, display, config)
    else:
        read = mesh_scene(path, display, config)
        objects, aliases = read.objects or [], read.aliases
    counts = Counter(o.name for o in objects)
    dup = sorted(n for n, k in counts.items() if k > 1)
    if dup:
        raise SceneError.in_file(display, None, f"object names must be unique: {', '.join(dup)}")
    return Scene(display, tuple(objects), aliases)


# TOML scene descriptions -------------------------------------------------------

#: The keys a TOML scene description may use: at the top, in ``[scene]``, in ``[[object]]``.
TOP_KEYS = ("scene", "object")
SCENE_KEYS = ("version", "name")
OBJECT_KEYS = ("name", "kind", "shape", "size", "radius", "height", "file", "position", "yaw",
               "scale", "front")

# a table header alone on its line ("[a.b]", "[[a]]"), a comment may follow
_HEADER = re.compile(r"""\s*(\[\[?)\s*([\w\-."' ]+?)\s*\]\]?\s*(?:#.*)?$""")


class _Layout:
    """Where the tables and keys of a TOML text are, by line (tomllib keeps no positions).

    A plain scan: a table header is alone on its line, a key starts its line
    (``key = ...``).  Text that fools the scan (a header-like line inside a
    multi-line string) costs a line number: :meth:`objects` gives up (the errors
    name the file only) when its count disagrees with the parsed tables.
    """

    def __init__(self, source: Source) -> None:
        self.source = source
        self.count = source.line_count
        self.headers: list[tuple[int, str, bool]] = []     # (line, dotted name, [[array]])
        for i in range(1, self.count + 1):
            m = _HEADER.match(source.line(i))
            if m:
                name = ".".join(p.strip().strip("\"'") for p in m.group(2).split("."))
                self.headers.append((i, name, m.group(1) == "[["))

    @property
    def top(self) -> tuple[int, int]:
        """The lines before the first table header."""
        return 1, self.headers[0][0] if self.headers else self.count + 1

    def tables(self, name: str, array: bool) -> list[tuple[int, int]]:
        """The ``(header line, end line)`` of each table ``name``, its sub-tables included."""
        out = []
        for k, (line, n, arr) in enumerate(self.headers):
            if n == name and arr == array:
                end = next((ln for ln, n2, _ in self.headers[k + 1:]
                            if not n2.startswith(name + ".")), self.count + 1)
                out.append((line, end))
        return out

    def objects(self, count: int) -> list[tuple[int, int] | None]:
        found: list[tuple[int, int] | None] = list(self.tables("object", True))
        return found if len(found) == count else [None] * count

    def key_line(self, key: str, lines: tuple[int, int], headers: tuple[int, int],
                 table: str = "") -> int | None:
        """The line that sets ``key``: ``key = ...`` within ``lines``, else a header
        ``[table.key]`` (or ``[table.key.more]``) within ``headers``."""
        k = re.escape(key)
        pattern = re.compile(rf"""\s*(?:{k}|"{k}"|'{k}')\s*[=.]""")
        for i in range(lines[0], min(lines[1], self.count + 1)):
            if pattern.match(self.source.line(i)) and not _HEADER.match(self.source.line(i)):
                return i
        dotted = f"{table}.{key}" if table else key
        for line, n, _ in self.headers:
            if headers[0] <= line < headers[1] and (n == dotted or n.startswith(dotted + ".")):
                return line
        return None

    def error(self, line: int | None, word: str, message: str, hint: str | None = None,
              fallback: int | None = None, value: bool = False) -> SceneError:
        """An error at ``word`` on ``line`` (shown with the line; ``value``: the ``word``
        after its ``=``), else at line ``fallback``."""
        if line is None:
            return SceneError.in_file(self.source.name, fallback, message, hint)
        text = self.source.line(line)
        col = text.find(word, text.find("=") + 1 if value else 0) + 1 or 1
        return SceneError.at(self.source.span(line, col, line, col + len(word)), message, hint)


def _unknown_keys(table: dict[str, Any], known: tuple[str, ...], what: str, message: str,
                  where: Callable[[str], int | None], layout: _Layout,
                  fallback: int | None = None) -> None:
    """An error for the first key of ``table`` not in ``known`` (``message`` names the key)."""
    for key in table:
        if key not in known:
            hint = did_you_mean(key, known) or f"the keys of {what} are: {', '.join(known)}"
            raise layout.error(where(key), key, message.replace("{key}", key), hint, fallback)


def _toml_objects(path: Path, display: str) -> list[_Spec]:
    """The ``[[object]]`` tables of a TOML scene description, each with its line,
    checked for unknown keys, a name, and names used twice."""
    text, data = read_toml(path, display)
    layout = _Layout(Source(display, text))
    everywhere = (1, layout.count + 1)
    _unknown_keys(data, TOP_KEYS, "a scene description", "unknown table or key '{key}'",
                  lambda k: layout.key_line(k, layout.top, everywhere), layout)
    scene = data.get("scene", {})
    if not isinstance(scene, dict):
        raise layout.error(layout.key_line("scene", layout.top, everywhere), "scene",
                           "'scene' must be a table ([scene])")
    tables = layout.tables("scene", False)
    at = tables[0] if tables else (0, 0)       # (0, 0): not written as a [scene] header

    def in_scene(k: str) -> int | None:
        return layout.key_line(k, at, at, "scene")

    _unknown_keys(scene, SCENE_KEYS, "[scene]", "unknown key '{key}' in [scene]", in_scene,
                  layout, at[0] or None)
    raw = data.get("object", [])
    if not isinstance(raw, list):
        raise layout.error(layout.key_line("object", layout.top, everywhere), "object",
                           "'object' must be an array of tables ([[object]])")
    specs: list[_Spec] = []
    first_of: dict[str, int | None] = {}            # name -> the line of its first use
    for i, (table, lines) in enumerate(zip(raw, layout.objects(len(raw)), strict=True), 1):
        spec = _Spec(table, display, lines[0] if lines else None, i)

        def where(k: str, lines: tuple[int, int] | None = lines) -> int | None:
            return layout.key_line(k, lines, lines, "object") if lines else None

        spec.string("name")
        _unknown_keys(spec.t, OBJECT_KEYS, "an object", spec.label + ": unknown key '{key}'",
                      where, layout, spec.line)
        name, line = spec.name, where("name")
        if name in first_of:
            first = first_of[name]
            if line is None or first is None:
                raise SceneError.in_file(display, spec.line,
                                         f"object names must be unique: '{name}' is used twice")
            raise layout.error(line, name, f"object name '{name}' is already used on "
                               f"line {first}", "object names must be unique in a scene",
                               value=True)
        first_of[name] = line
        specs.append(spec)
    return specs


#: A unit box's corners and triangles, in trimesh.creation.box's order (the same
#: object as before this shortcut): a scene of boxes needs no trimesh (0.4 s to import).
_BOX_VERTICES = np.array([[-0.5, -0.5, -0.5], [-0.5, -0.5, 0.5], [-0.5, 0.5, -0.5],
                          [-0.5, 0.5, 0.5], [0.5, -0.5, -0.5], [0.5, -0.5, 0.5],
                          [0.5, 0.5, -0.5], [0.5, 0.5, 0.5]])
_BOX_FACES = np.array([[1, 3, 0], [4, 1, 0], [0, 3, 2], [2, 4, 0], [1, 7, 3], [5, 1, 4],
                       [5, 7, 1], [3, 7, 2], [6, 4, 2], [2, 7, 6], [6, 5, 4], [7, 5, 6]])


@dataclass(frozen=True, slots=True)
class _Box:
    """A described box as the object builder reads a mesh: world ``vertices (8, 3)``
    and ``triangles (12, 3, 3)``."""

    vertices: Floats
    triangles: Floats


def _box(size: tuple[float, float, float], T: Floats) -> _Box:
    v = _BOX_VERTICES * np.asarray(size, np.float64) + (0.0, size[1] / 2, 0.0)
    v = v @ T[:3, :3].T + T[:3, 3]
    return _Box(v, v[_BOX_FACES])


def _yaw_transform(yaw: float, scale: Floats, pos: Floats) -> Floats:
    """4x4: scale, then turn ``yaw`` about +Y, then move to ``pos``."""
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]) @ np.diag(scale)
    T[:3, 3] = pos
    return T


def _from_toml(path: Path, display: str, config: Config) -> list[SceneObject]:
    out = []
    for spec in _toml_objects(path, display):
        name, line = spec.name, spec.line
        kind: Kind = "terrain" if spec.choice("kind", ("obstacle", "terrain"),
                                              "obstacle") == "terrain" else "obstacle"
        pos = spec.vector("position", (0.0, 0.0, 0.0))
        yaw = math.radians(spec.number("yaw", 0.0))
        scale = spec.scale()
        front = spec.choice("front", tuple(_AXES), "+z")
        shape = spec.choice("shape", ("box", "cylinder", "mesh"), "box")
        T = _yaw_transform(yaw, np.asarray(scale, np.float64), np.asarray(pos, np.float64))
        mesh: Any
        if shape == "box":
            mesh = _box(spec.vector("size", None, positive=True), T)
        elif shape == "cylinder":
            import trimesh

            r, h = spec.number("radius", None, True), spec.number("height", None, True)
            mesh = trimesh.creation.cylinder(radius=r, height=h, sections=64)
            # trimesh's cylinder runs along +Z around the origin: stand it up on its base
            mesh.apply_transform(trimesh.transformations.rotation_matrix(  # type: ignore[no-untyped-call]
            -math.pi / 2, [1, 0, 0]))
            mesh.apply_translation([0, h / 2, 0])
        else:
            import trimesh

            file = resolve_reference(path.parent, spec.string("file"), display, "mesh file")
            try:
                regular = stat.S_ISREG(os.stat(file).st_mode)   # a FIFO would hang trimesh
            except OSError as exc:
                raise SceneError.in_file(display, line, f"object '{name}': cannot load mesh "
                                         f"'{file}': {exc.strerror or exc}") from None
            if not regular:
                raise SceneError.in_file(display, line, f"object '{name}': mesh '{file}' is "
                                         "not a regular file")
            try:
                mesh = trimesh.load(str(file), force="mesh")
            except Exception as exc:
                raise SceneError.in_file(display, line, f"object '{name}': cannot load mesh "
                                         f"'{file}': {exc}") from None
        if shape != "box":
            mesh = mesh.copy()
            mesh.apply_transform(T)
        obj = _object(name, kind, mesh, yaw, spec.where)
        if shape != "mesh" and kind == "obstacle":
            # a described box or cylinder blocks its footprint (the paper's rule);
            # only a mesh's triangles go through the walkable-surface model
            obj = SceneObject(obj.name, obj.kind, obj.footprint, obj.y_min, obj.y_max,
                              obj.front, obj.left, obj.origin, None)
        if shape == "cylinder":   # exact circle, not the 64-gon's bounding circle
            obj = _replace_fp(obj, Circle((pos[0], pos[2]), r * max(scale[0], scale[2])))
        if front != "+z":
            f, left = axes_from_yaw(yaw + _AXES[front])
            obj = SceneObject(obj.name, obj.kind, obj.footprint, obj.y_min, obj.y_max, f, left,
                              obj.origin, obj.triangles)
        out.append(obj)
    return out


def _replace_fp(o: SceneObject, fp: Footprint) -> SceneObject:
    return SceneObject(o.name, o.kind, fp, o.y_min, o.y_max, o.front, o.left, o.origin,
                       o.triangles)


class _Spec:
    """Typed access to one ``[[object]]`` table, with errors naming file:line."""

    def __init__(self, table: Any, display: str, line: int | None, index: int) -> None:
        self.display, self.line = display, line
        if not isinstance(table, dict):
            raise SceneError.in_file(display, line, "an object must be a table")
        self.t: dict[str, Any] = table
        name = table.get("name")
        self.name: str = name if isinstance(name, str) and name else ""
        self.label = f"object '{name}'" if self.name else f"object {index}"

    @property
    def where(self) -> str:
        return f"{self.display}:{self.line}" if self.line else self.display

    def fail(self, msg: str) -> SceneError:
        return SceneError.in_file(self.display, self.line, f"{self.label}: {msg}")

    def string(self, key: str) -> str:
        v = self.t.get(key)
        if not isinstance(v, str) or not v:
            raise self.fail(f"'{key}' must be a non-empty string")
        return v

    def number(self, key: str, default: float | None, positive: bool = False) -> float:
        v = self.t.get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (positive and v <= 0):
            raise self.fail(f"'{key}' must be a {'positive ' if positive else ''}number")
        if not math.isfinite(v) or abs(v) > MAX_COORD:
            raise self.fail(f"'{key}' must be a number {_RANGE}, not {fmt_number(v)}")
        return float(v)

    def vector(self, key: str, default: tuple[float, float, float] | None,
               positive: bool = False) -> tuple[float, float, float]:
        v: Any = self.t.get(key, default)
        ok = isinstance(v, (list, tuple)) and len(v) == 3 and all(
            isinstance(c, (int, float)) and not isinstance(c, bool)
            and (not positive or c > 0) for c in v)
        if not ok:
            raise self.fail(f"'{key}' must be [x, y, z]" + (" with positive numbers"
                                                           if positive else ""))
        bad = [c for c in v if not math.isfinite(c) or abs(c) > MAX_COORD]
        if bad:
            raise self.fail(f"'{key}' must be [x, y, z] with numbers {_RANGE}, "
                            f"not {fmt_number(bad[0])}")
        return (float(v[0]), float(v[1]), float(v[2]))

    def scale(self) -> tuple[float, float, float]:
        v = self.t.get("scale", 1.0)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            v = [v, v, v]
        self.t = {**self.t, "scale": v}
        return self.vector("scale", None, positive=True)

    def choice(self, key: str, options: tuple[str, ...], default: str) -> str:
        v = self.t.get(key, default)
        if v not in options:
            raise self.fail(f"'{key}' must be one of {', '.join(options)}, not {v!r}")
        return str(v)


def object_names(path: Path, display: str | None = None) -> tuple[str, ...]:
    """The names a story may use for the objects of the scene at ``path``: for a TOML
    description its objects in file order; for a mesh file its objects in name
    order, then the aliases (inner node names of wrapper nodes, see
    :mod:`padlc.scene.nodes`).

    Raises :class:`SceneError` naming the file when it cannot be read.
    """
    display = display or str(path)
    suffix = path.suffix.lower()
    if suffix not in SCENE_SUFFIXES:
        raise SceneError.in_file(display, None, f"unknown scene format '{path.suffix}'"
                                 f" (padlc reads {', '.join(SCENE_SUFFIXES)})")
    if suffix == ".toml":
        return tuple(spec.name for spec in _toml_objects(path, display))
    return _mesh_names(path, display)


def _mesh_names(path: Path, display: str) -> tuple[str, ...]:
    return mesh_scene(path, display, names_only=True).names
