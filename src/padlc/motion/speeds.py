"""Natural speed ranges refined from a clip database's own clips.

The planner times walks and runs within natural ranges (``PlanConfig``'s
``walk_speed_min``/``max`` and ``run_speed_min``/``max``, heights per second).
Their defaults fit people in general; a clip database knows how fast *its*
clips move.  :func:`refine` narrows or widens each range to what the
database's clips of that action cover when played within ``PLAY_BAND`` of
their own pace (the time-warp band render keeps to: a clip plays no slower
than 0.8x and no faster than 1.25x), so that a planned cruise speed is one
some clip can play without slow motion or a rush.  A window longer than the
slowest such pace needs then arrives early and stands, as with the defaults.

Speeds are each clip's mean horizontal root speed (``Clip.speed``, database
units/s) over the database's standing height (``ClipDatabase.height``).  Clips
slower than ``MOVING`` heights/s (a walk clip that mostly stands) are left out.
An action the database lacks keeps the configured range.
"""

from __future__ import annotations

from dataclasses import replace

from ..config import Config
from .database import ClipDatabase

PLAY_BAND = (0.8, 1.25)       # the playback rates render keeps to (issue 13)
MOVING = 0.1                  # heights/s: slower clips do not set a range
WALKS = ("walk",)             # database actions whose clips set the walk range
RUNS = ("run", "jog")         # ... the run range (the planner's RUNS)


def clip_speeds(db: ClipDatabase, actions: tuple[str, ...]) -> list[float]:
    """Heights/s of the moving clips of the first of ``actions`` the database has."""
    height = float(db.height)
    if height <= 0:
        return []
    for action in actions:
        name = db.resolve(action)
        if name is None:
            continue
        out = [float(db.clips[int(i)].speed) / height for i in db.indices(name)]
        out = [s for s in out if s >= MOVING]
        if out:
            return sorted(out)
    return []


def band_of(speeds: list[float]) -> tuple[float, float] | None:
    """(slowest, fastest) heights/s that some clip of ``speeds`` plays within
    :data:`PLAY_BAND`; None without clips."""
    if not speeds:
        return None
    return round(min(speeds) * PLAY_BAND[0], 4), round(max(speeds) * PLAY_BAND[1], 4)


def refine(config: Config, db: ClipDatabase) -> tuple[Config, tuple[str, ...]]:
    """``config`` with its walk and run ranges set from ``db``'s clips, and one note
    per range changed (for ``--explain``)."""
    plan, notes = config.plan, []
    for label, actions, keys in (("walk", WALKS, ("walk_speed_min", "walk_speed_max")),
                                 ("run", RUNS, ("run_speed_min", "run_speed_max"))):
        got = band_of(clip_speeds(db, actions))
        if got is None:
            notes.append(f"{label}: the database has no moving {label} clips; the range "
                         f"stays {getattr(plan, keys[0]):g}-{getattr(plan, keys[1]):g} "
                         "heights/s")
            continue
        notes.append(f"{label}: {got[0]:g}-{got[1]:g} heights/s from the database's clips "
                     f"(was {getattr(plan, keys[0]):g}-{getattr(plan, keys[1]):g})")
        plan = (replace(plan, walk_speed_min=got[0], walk_speed_max=got[1]) if label == "walk"
                else replace(plan, run_speed_min=got[0], run_speed_max=got[1]))
    return replace(config, plan=plan), tuple(notes)
