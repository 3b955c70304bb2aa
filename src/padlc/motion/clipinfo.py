"""``padlc clips info DB``: what the loader found in each clip, and why it kept it.

Per clip: its action, frames and length, the up axis of its file (and whether
it was found or forced), the unit its height suggests, its standing height in
its own units and on the database's skeleton, the retargeting scale, the tilt of
its capture floor (levelled: ``retarget.Floor``), its travel
speed, the joint that carries its motion, and its place in the motion graph
(edges out and in, poor transitions).  Per database: the roles of the
skeleton's joints and how each was found, and the files that were skipped and
why.  As a table or as JSON (``--format json``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import display_width
from ..numbers import fmt_number
from .database import ClipDatabase
from .graph import MotionGraph, poor_limit


def info_data(db: ClipDatabase, graph: MotionGraph) -> dict[str, Any]:
    """JSON-ready data of ``padlc clips info``."""
    height = db.height
    roles = db.roles
    how = dict(roles.how) if roles is not None else {}
    names = roles.as_names(db.skeleton) if roles is not None else {}
    poor = _poor(db, graph)
    clips = []
    for i, c in enumerate(db.clips):
        info = c.info
        clips.append({
            "name": c.name, "action": c.action, "source": c.source, "frames": c.frames,
            "seconds": round(c.frames / db.fps, 4),
            "up": info.up if info else "y", "up_forced": info.up_forced if info else False,
            "units": info.units if info else "?",
            "source_height": round(info.source_height, 4) if info else None,
            "height": round(info.height, 4) if info else round(height, 4),
            "scale": round(info.scale, 6) if info else 1.0,
            "floor_grade": round(info.floor_grade, 6) if info else 0.0,
            "speed": round(c.speed, 4),
            "speed_heights": round(c.speed / height, 4) if height > 0 else None,
            "root": info.root if info else db.skeleton.names[0],
            "dropped_joints": list(info.dropped) if info else [],
            "graph": {"kept": bool(graph.alive[i]), "out": int(graph.edges[i].sum()),
                      "in": int(graph.edges[:, i].sum()), "poor": poor[i]},
        })
    return {"folder": db.folder, "fps": db.fps, "joints": db.skeleton.size,
            "height": round(height, 4),
            "roles": [{"role": r, "joint": j, "how": how.get(r, "")} for r, j in names.items()],
            "clips": clips,
            "skipped": [{"file": f, "why": why} for f, why in db.skipped],
            "warnings": [d.message for d in (*db.warnings, *graph.warnings)]}


def _poor(db: ClipDatabase, graph: MotionGraph) -> list[int]:
    """Per clip, its kept transitions (out and in) that the graph calls poor."""
    out = [0] * len(db.clips)
    thr = dict(graph.thresholds)
    for action in db.actions():
        idx = db.indices(action)
        sub = graph.cost[np.ix_(idx, idx)]
        limit = poor_limit(sub, thr.get(action, float(np.inf)))
        bad = graph.edges[np.ix_(idx, idx)] & (sub > limit)
        for k, i in enumerate(idx):
            out[int(i)] = int(bad[k].sum() + bad[:, k].sum())
    return out


def _table(rows: Sequence[tuple[str, ...]], left: set[int]) -> list[str]:
    widths = [max(display_width(r[i]) for r in rows) for i in range(len(rows[0]))]
    return [("  " + "  ".join(c + " " * (w - display_width(c)) if i in left else c.rjust(w)
                              for i, (c, w) in enumerate(zip(r, widths, strict=True)))).rstrip()
            for r in rows]


def describe_info(db: ClipDatabase, graph: MotionGraph) -> str:
    """The table ``padlc clips info`` prints."""
    data = info_data(db, graph)
    out = [f"clip database {db.folder}",
           f"  {len(db.clips)} clips, {fmt_number(db.fps, 6)} fps, {db.skeleton.size} joints, "
           f"standing height {fmt_number(data['height'], 4)} ("
           + ("measured from the motion)" if db.measured_height > 0 else "its rest pose)")]
    out.append("roles")
    out.extend(_table([("role", "joint", "found by")] + [
        (r["role"], r["joint"] or "-", r["how"] or "-") for r in data["roles"]], {0, 1, 2}))
    head = ("action", "clip", "frames", "up", "units", "src height", "height", "scale",
            "floor", "heights/s", "root", "graph")
    rows: list[tuple[str, ...]] = [head]
    for c in data["clips"]:
        g = c["graph"]
        graph_cell = (f"kept {g['out']} out {g['in']} in" if g["kept"] else "dropped") + (
            f", {g['poor']} poor" if g["poor"] else "")
        rows.append((c["action"], c["name"], str(c["frames"]),
                     c["up"] + ("!" if c["up_forced"] else ""), c["units"],
                     "-" if c["source_height"] is None else f"{c['source_height']:.4g}",
                     f"{c['height']:.4g}", f"{c['scale']:.4g}",
                     f"{100 * c['floor_grade']:.1f}%" if c["floor_grade"] else "level",
                     "-" if c["speed_heights"] is None else f"{c['speed_heights']:.2f}",
                     c["root"] + (f" (dropped {', '.join(c['dropped_joints'])})"
                                  if c["dropped_joints"] else ""), graph_cell))
    out.append(f"clips ({len(db.clips)}; up '!': forced)")
    out.extend(_table(rows, {0, 1, 3, 4, 10, 11}))
    if data["skipped"]:
        out.append(f"skipped ({len(data['skipped'])})")
        out.extend(f"  {s['file']}: {s['why']}" for s in data["skipped"])
    if data["warnings"]:
        out.append(f"warnings ({len(data['warnings'])})")
        out.extend(f"  {w}" for w in data["warnings"])
    return "\n".join(out) + "\n"
