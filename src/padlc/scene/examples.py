"""The example scenes, built by padlc's own code (``examples/*.glb``).

``python -m padlc.scene.examples examples/`` rewrites them; a test checks the
committed files are exactly what this code builds.  Units are the paper's (a
30-unit-tall character); +Y is up; every object is one named glTF node whose
transform carries its position and yaw, so its front (+Z) turns with it.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np


def _tm() -> Any:
    import trimesh
    return trimesh


def _node(scene: Any, name: str, mesh: Any, pos: tuple[float, float, float],
          yaw_deg: float = 0.0, kind: str | None = None) -> None:
    tm = _tm()
    T = tm.transformations.rotation_matrix(math.radians(yaw_deg), [0, 1, 0])
    T[:3, 3] = pos
    if kind is not None:
        mesh.metadata["padlc_kind"] = kind
    scene.add_geometry(mesh, node_name=name, geom_name=name, transform=T)


def _box(x: float, y: float, z: float) -> Any:
    m = _tm().creation.box(extents=[x, y, z])
    m.apply_translation([0, y / 2, 0])
    return m


def _cylinder(r: float, h: float, sections: int = 32) -> Any:
    tm = _tm()
    m = tm.creation.cylinder(radius=r, height=h, sections=sections)
    m.apply_transform(tm.transformations.rotation_matrix(-math.pi / 2, [1, 0, 0]))
    m.apply_translation([0, h / 2, 0])
    return m


def _cone(r: float, h: float, base: float) -> Any:
    tm = _tm()
    m = tm.creation.cone(radius=r, height=h, sections=32)
    m.apply_transform(tm.transformations.rotation_matrix(-math.pi / 2, [1, 0, 0]))
    m.apply_translation([0, base, 0])
    return m


def _house(w: float, h: float, d: float) -> Any:
    """A box with a gable roof whose ridge runs along local x; its door faces +Z."""
    tm = _tm()
    body = _box(w, h, d)
    roof_h = 0.4 * h
    hw, hd = w / 2 + 1, d / 2 + 1
    prism = np.array([[x, y, z] for x in (-hw, hw)
                      for y, z in ((h, -hd), (h, hd), (h + roof_h, 0.0))])
    roof = tm.Trimesh(vertices=prism).convex_hull
    door = _box(4, 7, 0.5)
    door.apply_translation([0, 0, d / 2 + 0.25])
    return tm.util.concatenate([body, roof, door])


def _tree(trunk_h: float, crown_r: float) -> Any:
    tm = _tm()
    trunk = _cylinder(1.2, trunk_h, 16)
    crown = _cone(crown_r, crown_r * 2.2, trunk_h * 0.6)
    return tm.util.concatenate([trunk, crown])


def village() -> Any:
    """Houses, trees, a well and a tower around a square, on a ground plane."""
    tm = _tm()
    s = tm.Scene()
    _node(s, "ground", _box(200, 0.5, 200), (100, -0.5, 100), kind="terrain")
    _node(s, "plaza", _box(50, 0.3, 50), (100, 0, 100), kind="terrain")
    _node(s, "houseA", _house(30, 20, 22), (45, 0, 45), 0)
    _node(s, "houseB", _house(26, 18, 20), (155, 0, 50), 90)
    _node(s, "houseC", _house(28, 20, 20), (150, 0, 155), 200)
    _node(s, "tower", tm.util.concatenate([_cylinder(8, 60), _cone(10, 14, 60)]),
          (50, 0, 150))
    well = tm.util.concatenate([_cylinder(5, 4), _cylinder(0.5, 9, 8)])
    _node(s, "well", well, (100, 0.3, 100))
    for i, (x, z) in enumerate([(25, 100), (100, 25), (175, 105), (105, 175), (80, 60)], 1):
        _node(s, f"tree{i}", _tree(10 + 2 * i, 5), (x, 0, z))
    return s


def courtyard() -> Any:
    """A tight walled courtyard: corridors, a narrow gate and a fountain."""
    tm = _tm()
    s = tm.Scene()
    _node(s, "floor", _box(120, 0.5, 120), (60, -0.5, 60), kind="terrain")
    h = 12.0
    walls = {
        # outer wall, with an entrance on the south side (x 52-68)
        "wall_south_w": ((26, 0, 1.5), (52, h, 3)), "wall_south_e": ((94, 0, 1.5), (52, h, 3)),
        "wall_north": ((60, 0, 118.5), (120, h, 3)),
        "wall_west": ((1.5, 0, 60), (3, h, 114)), "wall_east": ((118.5, 0, 60), (3, h, 114)),
        # inner walls forming corridors about 18 units wide
        "inner_1": ((40, 0, 30), (56, h, 3)), "inner_2": ((80, 0, 54), (56, h, 3)),
        "inner_3": ((40, 0, 78), (56, h, 3)),
        # a gate only 10 units wide between two pillars: the MIN pose fits, turning does not
        "pillar_w": ((91, 0, 96), (22, h, 3)), "pillar_e": ((113, 0, 96), (4, h, 3)),
    }
    for name, (pos, size) in walls.items():
        _node(s, name, _box(*size), pos)
    _node(s, "fountain", _cylinder(7, 3), (30, 0, 100))
    _node(s, "bench", _box(10, 2, 3), (90, 0, 20), 30)
    return s


def _wedge(x0: float, x1: float, z0: float, z1: float, y0: float, y1: float) -> Any:
    """A solid ramp over x0..x1, z0..z1, its top rising from y0 at x0 to y1 at x1."""
    tm = _tm()
    pts = [[x, y, z] for z in (z0, z1) for x, y in ((x0, 0.0), (x1, 0.0), (x0, y0), (x1, y1))]
    return tm.Trimesh(vertices=np.array(pts, np.float64)).convex_hull


def _slab(x0: float, x1: float, z0: float, z1: float, y0: float, y1: float) -> Any:
    m = _tm().creation.box(extents=[x1 - x0, y1 - y0, z1 - z0])
    m.apply_translation([(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2])
    return m


def levels() -> Any:
    """Two levels over one floor, in metres for a 1.75 m character (not the paper's
    units; for tests, not in ``examples/``): a floor 30 x 24; a bridge (one mesh:
    a deck at 3 m over x 10-20, z 4-8, its underside at 2.8 m, and a solid ramp
    at each end, 6 m long, 27 degrees); a balcony at 3 m over x 10-20, z 16-22
    against a wall at z = 22, reached by 20 solid stairs (0.15 m risers, 0.3 m
    treads) from x = 4 up to x = 10 over z 17-19."""
    tm = _tm()
    s = tm.Scene()
    _node(s, "floor", _slab(0, 30, 0, 24, -0.2, 0), (0, 0, 0), kind="terrain")
    bridge = tm.util.concatenate([_slab(10, 20, 4, 8, 2.8, 3.0), _wedge(4, 10, 4, 8, 0.0, 3.0),
                                  _wedge(26, 20, 4, 8, 0.0, 3.0)])
    _node(s, "bridge", bridge, (0, 0, 0))
    _node(s, "balcony", _slab(10, 20, 16, 22, 2.8, 3.0), (0, 0, 0))
    _node(s, "wall", _slab(0, 30, 22, 22.2, 0, 4), (0, 0, 0))
    steps = [_slab(4 + 0.3 * i, 4.3 + 0.3 * i, 17, 19, 0, 0.15 * (i + 1)) for i in range(20)]
    _node(s, "stairs", tm.util.concatenate(steps), (0, 0, 0))
    return s


EXAMPLES = {"village.glb": village, "courtyard.glb": courtyard}


def write_examples(folder: Path) -> list[Path]:
    from ..fileio import write_bytes

    out = []
    for name, build in EXAMPLES.items():
        data = build().export(file_type="glb")
        write_bytes(folder / name, data)
        out.append(folder / name)
    return out


if __name__ == "__main__":  # pragma: no cover
    for p in write_examples(Path(sys.argv[1] if len(sys.argv) > 1 else "examples")):
        sys.stdout.write(f"wrote {p}\n")
