"""Display options and provenance of one subject, from its PCAL paths.

PADL's display options (``colour``, ``transparency``, ``scale``) are statement
parameters; the planner copies them, with the statement's number
(``statement``), onto every PCAL path the statement made.  The character's
material takes the first value each option is given in time order (the
subject's palette colour and opaque when none is); where a statement changes it,
:func:`material_keys` gives the samples that animate it (glTF with
KHR_animation_pointer, USD with time samples); every statement's own values are
kept in the provenance (:func:`statements`) too.  ``scale`` is not a material: it
sizes the skeleton (:mod:`padlc.export.scaling`); ``Display.scale`` is its first
value, as recorded.

Colours: PADL's ``#rrggbb`` is sRGB; glTF's ``baseColorFactor`` is linear, so
the channels are converted (the sRGB transfer function), and the alpha is
``1 - transparency``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from ..padl.story import Story
from ..pcal import Document, Path

#: A linear colour and its alpha, each in [0, 1].
RGBA = tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class Display:
    """A character's material: ``rgba`` linear, in [0, 1]; ``colour`` as given."""

    colour: str
    rgba: RGBA
    scale: float | None

    @property
    def transparent(self) -> bool:
        return self.rgba[3] < 1.0


def srgb_to_linear(c: float) -> float:
    """One sRGB channel in [0, 1] as linear light."""
    return c / 12.92 if c <= 0.04045 else float(((c + 0.055) / 1.055) ** 2.4)


def hex_rgb(colour: str) -> tuple[float, float, float]:
    """``#rrggbb`` -> sRGB channels in [0, 1]."""
    h = colour.lstrip("#")
    return (int(h[0:2], 16) / 255, int(h[2:4], 16) / 255, int(h[4:6], 16) / 255)


_HEX = re.compile(r"#[0-9a-fA-F]{6}")


def _first(paths: tuple[Path, ...], key: str) -> Any:
    return next((p.param(key) for p in paths if p.param(key) is not None), None)


def display_of(paths: tuple[Path, ...], default_colour: str) -> Display:
    """The material of a subject whose PCAL paths are ``paths`` (time order)."""
    colour = _first(paths, "colour")
    # a hand-written PCAL may carry any string: only #rrggbb is a colour here
    colour = colour if isinstance(colour, str) and _HEX.fullmatch(colour) else default_colour
    transparency = _first(paths, "transparency")
    alpha = 1.0 - float(transparency) if isinstance(transparency, int | float) else 1.0
    scale = _first(paths, "scale")
    r, g, b = (srgb_to_linear(c) for c in hex_rgb(colour))
    return Display(colour, (r, g, b, min(max(alpha, 0.0), 1.0)),
                   float(scale) if isinstance(scale, int | float) else None)


def statements(doc: Document, subject: int, story: Story | None) -> list[dict[str, Any]]:
    """Per statement of ``subject`` (time order): its number, action, frame range,
    line in the story (when known) and PCAL file, and display options.
    Consecutive paths of one statement are merged into one record."""
    lines = {a.index: (a.span.source.name if a.span.source is not None else None, a.line)
             for a in story.actions} if story is not None else {}
    out: list[dict[str, Any]] = []
    for p in doc.paths_of(subject):
        num = p.param("statement")
        n = int(num) if isinstance(num, int | float) else None
        if out and out[-1]["statement"] == n and n is not None:
            out[-1]["frames"][1] = p.end_frame
            continue
        rec: dict[str, Any] = {"statement": n, "action": p.action,
                               "frames": [p.start_frame, p.end_frame]}
        if n in lines:
            rec["file"], rec["line"] = lines[n]
        if p.span is not None:
            rec["pcal_line"] = p.span.line
        for key in ("colour", "transparency", "scale", "repeat"):
            v = p.param(key)
            if v is not None:
                rec[key] = v
        out.append(rec)
    return out


def _statement_groups(paths: tuple[Path, ...]) -> list[tuple[Path, ...]]:
    """The subject's paths grouped by statement (consecutive paths of one statement
    together, as :func:`padlc.export.display.statements` merges them)."""
    groups: list[list[Path]] = []
    for p in paths:
        num = p.param("statement")
        if groups and num is not None and groups[-1][0].param("statement") == num:
            groups[-1].append(p)
        else:
            groups.append([p])
    return [tuple(g) for g in groups]


def material_keys(paths: tuple[Path, ...], look: Display,
                  per_frame: float = 1.0) -> list[tuple[float, RGBA]]:
    """Time samples ``(time code, rgba)`` of the material of a subject whose PCAL paths
    are ``paths`` and whose constant material is ``look``: none when no statement
    changes it, else one at frame 0 and two at each change (the last frame of the old
    value, the first of the new).  ``per_frame``: time codes per frame."""
    changes: list[tuple[int, RGBA]] = [(0, look.rgba)]
    colour, alpha = look.colour, look.rgba[3]
    for group in _statement_groups(paths):
        shown = display_of(group, colour)          # no colour given: the one before
        colour = shown.colour
        if any(isinstance(p.param("transparency"), int | float) for p in group):
            alpha = shown.rgba[3]
        rgba = (*shown.rgba[:3], alpha)
        if rgba != changes[-1][1]:
            start = group[0].start_frame
            if start <= changes[-1][0]:            # a change at frame 0: the first value
                changes[-1] = (changes[-1][0], rgba)
            else:
                changes.append((start, rgba))
    if len(changes) == 1:
        return []
    keys: dict[int, RGBA] = {0: changes[0][1]}
    for (_, before), (start, after) in zip(changes, changes[1:], strict=False):
        keys[start - 1] = before
        keys[start] = after
    return [(f * per_frame, v) for f, v in sorted(keys.items())]
