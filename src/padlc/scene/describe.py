"""A scene in words: its objects, kinds, sizes and fronts (``padlc scene``)."""

from __future__ import annotations

import math
from typing import Any

from .model import Circle, Rect, Scene, SceneObject


def _size(o: SceneObject) -> tuple[float, float, float]:
    """(x extent, height, z extent) of the object's footprint box and vertical range."""
    fp = o.footprint
    if isinstance(fp, Circle):
        w = d = 2 * fp.radius
    else:
        assert isinstance(fp, Rect)
        w, d = 2 * fp.half[0], 2 * fp.half[1]
    return (w, o.y_max - o.y_min, d)


def _facing(o: SceneObject) -> float:
    """Degrees of the object's front from +Z, about +Y (0: it faces +Z)."""
    return math.degrees(math.atan2(o.front[0], o.front[1])) % 360.0


def scene_records(scene: Scene) -> list[dict[str, Any]]:
    """One JSON-ready record per object, in scene order."""
    out = []
    for o in scene.objects:
        w, h, d = _size(o)
        fp = o.footprint
        out.append({"name": o.name, "kind": o.kind,
                    "footprint": "circle" if isinstance(fp, Circle) else "box",
                    "center": [round(fp.center[0], 4) + 0.0, round(fp.center[1], 4) + 0.0],
                    "size": [round(w, 4) + 0.0, round(h, 4) + 0.0, round(d, 4) + 0.0],
                    "y": [round(o.y_min, 4) + 0.0, round(o.y_max, 4) + 0.0],
                    "front_degrees": round(_facing(o), 2) + 0.0,
                    "triangles": 0 if o.triangles is None else int(len(o.triangles)),
                    "aliases": list(scene.aliases_of(o.name)),
                    "origin": o.origin})
    return out


def describe_scene(scene: Scene) -> str:
    """A table: name, kind, footprint, centre (x, z), size (x, y, z), front, triangles,
    and the other names of each object when the scene has aliases."""
    also = bool(scene.aliases)
    rows = [["name", "kind", "shape", "centre x, z", "size x, y, z", "y range", "front",
             "triangles"] + (["also named"] if also else [])]
    for r in scene_records(scene):
        rows.append([r["name"], r["kind"], r["footprint"],
                     f"{r['center'][0]:g}, {r['center'][1]:g}",
                     ", ".join(f"{v:g}" for v in r["size"]),
                     f"{r['y'][0]:g} .. {r['y'][1]:g}", f"{r['front_degrees']:g} deg",
                     str(r["triangles"])] + ([", ".join(r["aliases"])] if also else []))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    head = f"{scene.name}: {len(scene.objects)} objects"
    lines = ["  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)).rstrip()
             for row in rows]
    lines.insert(1, "-" * len(lines[0]))
    return head + "\n" + "\n".join(lines) + "\n"
