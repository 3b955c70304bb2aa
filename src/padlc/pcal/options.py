"""The scene and plan options a PCAL document was planned with.

The planner records them in the document's ``options`` entry; whoever reads
the document (``render --report``, ``stats``, ``preview``) applies them to
its :class:`~padlc.config.Config` so that it rebuilds the grid the story was
planned on, not one with the defaults.  Always written: the options a user
sets on the command line (``cell``, ``up``, ``terrain``, ``footprints``, ``connectivity``,
``candidates``, ``max_detour``, ``spread``, ``correction``); every other
scene or plan number only when it differs from its default (a library user's
``Config``).  ``terrain`` is repeated, one glob per entry; an empty string
stands for "no terrain patterns".  ``ground_plane`` is written only when it is not
"auto": a PCAL written before it existed (when a mesh scene without terrain always
stood on a plane) is read back as "auto", whose grid differs from the one it was
planned on only around a scene that brings its own floors.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import fields, replace
from typing import Any

from ..config import DEFAULT, Config, PlanConfig, SceneConfig
from ..model import ParamValue

Options = tuple[tuple[str, ParamValue], ...]

# key -> (config section, field); the key is the field's name except for terrain
_FIELDS: dict[str, tuple[str, str]] = {
    **{f.name: ("scene", f.name) for f in fields(SceneConfig) if f.name != "terrain_patterns"},
    "terrain": ("scene", "terrain_patterns"),
    **{f.name: ("plan", f.name) for f in fields(PlanConfig) if f.name != "max_cells"},
}
ALWAYS = ("cell", "up", "terrain", "footprints", "connectivity", "candidates", "max_detour",
          "spread", "correction")
_WORDS: dict[str, tuple[str, ...]] = {"up": ("y", "z"), "correction": ("clearance", "paper"),
                                      "footprints": ("surface", "hull"),
                                      "ground_plane": ("auto", "always", "never"),
                                      "simplify": ("true", "false"),
                                      "timing": ("natural", "even"),
                                      "crowd": ("spacetime", "off")}
KEYS: tuple[str, ...] = ALWAYS + tuple(k for k in _FIELDS if k not in ALWAYS)


def _get(config: Config, key: str) -> Any:
    section, name = _FIELDS[key]
    return getattr(getattr(config, section), name)


def options_of(config: Config) -> Options:
    """The options entry for ``config``, in a fixed order (byte-identical outputs)."""
    out: list[tuple[str, ParamValue]] = []
    for key in KEYS:
        value, default = _get(config, key), _get(DEFAULT, key)
        if key not in ALWAYS and value == default:
            continue
        if key == "terrain":
            out.extend(("terrain", p) for p in (value or ("",)))
        elif value is None:
            continue
        elif isinstance(value, bool):
            out.append((key, "true" if value else "false"))
        elif isinstance(value, str):
            out.append((key, value))
        else:
            out.append((key, float(value)))
    return tuple(out)


#: The range of the grid cell size (scene units): one for ``--cell`` and for PCAL's
#: ``options cell:``.  Beyond the coordinate range a cell means nothing; below the
#: low end every scene exceeds the grid's cell limit anyway.
MIN_CELL, MAX_CELL = 1e-6, 1e7


def problem(key: str, value: ParamValue) -> str | None:
    """Why ``key: value`` is not a valid option (None if it is)."""
    if key not in _FIELDS:
        return f"unknown option '{key}'"
    default = _get(DEFAULT, key)
    if key in _WORDS:
        if value not in _WORDS[key]:
            return f"option '{key}' is one of {', '.join(_WORDS[key])}, not {value!r}"
        return None
    if key == "terrain":
        return None if isinstance(value, str) else "option 'terrain' takes a string (a glob)"
    if not isinstance(value, float) or not math.isfinite(value):
        return f"option '{key}' takes a number"
    if isinstance(default, int) and not value.is_integer():
        return f"option '{key}' takes a whole number, not {value:g}"
    if key == "cell" and value <= 0:
        return "option 'cell' must be above 0"
    if key == "cell" and not MIN_CELL <= value <= MAX_CELL:
        return f"option 'cell' must be from {MIN_CELL:g} to {MAX_CELL:g}"
    if key == "connectivity" and value not in (4, 8):
        return "option 'connectivity' is 4 or 8"
    if key == "candidates" and not 1 <= value <= 64:
        return "option 'candidates' is from 1 to 64"
    if value < 0:
        return f"option '{key}' must be 0 or more"
    return None


def apply_options(config: Config, options: Iterable[tuple[str, ParamValue]]) -> Config:
    """``config`` with the recorded options (valid ones: the readers checked them)."""
    sections: dict[str, dict[str, Any]] = {"scene": {}, "plan": {}}
    terrain: list[str] = []
    seen_terrain = False
    for key, value in options:
        if key not in _FIELDS:
            continue
        section, name = _FIELDS[key]
        if key == "terrain":
            seen_terrain = True
            if value:
                terrain.append(str(value))
            continue
        default = _get(DEFAULT, key)
        if isinstance(default, bool):
            sections[section][name] = value == "true"
        elif isinstance(default, str):
            sections[section][name] = str(value)
        elif isinstance(default, int):
            sections[section][name] = int(float(value))     # type: ignore[arg-type]
        else:
            sections[section][name] = float(value)          # type: ignore[arg-type]
    if seen_terrain:
        sections["scene"]["terrain_patterns"] = tuple(terrain)
    return replace(config, scene=replace(config.scene, **sections["scene"]),
                   plan=replace(config.plan, **sections["plan"]))
