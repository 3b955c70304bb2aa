"""What ``padlc check`` prints: a checked story, in plain words and columns."""

from __future__ import annotations

from ..errors import display_width
from ..model import Body
from ..numbers import fmt_number
from .story import Action, Story


def _n(v: float) -> str:
    """A number for the reader: six significant digits."""
    return fmt_number(v, digits=6)


def _body(b: Body) -> str:
    return f"{b.kind}, height {_n(b.height)}, width {_n(b.width)}, arm {_n(b.arm)}"


def _subjects(a: Action) -> str:
    return a.subjects[0] if len(a.subjects) == 1 else "{" + ", ".join(a.subjects) + "}"


def _options(a: Action) -> str:
    parts = []
    if a.object:
        parts.append(f"object {a.object}")
    if a.repeat != 1:
        parts.append(f"repeat {a.repeat}")
    if a.scale is not None:
        parts.append(f"scale {_n(a.scale)}")
    if a.colour:
        parts.append(f"colour {a.colour}")
    if a.transparency is not None:
        parts.append(f"transparency {_n(a.transparency)}")
    for e in a.extra:
        v = e.value
        shown = v.describe() if hasattr(v, "describe") else (
            "(" + ", ".join(_n(c) for c in v) + ")" if isinstance(v, tuple) else
            _n(v) if isinstance(v, float) else str(v))
        parts.append(f"{e.key} {shown}")
    return ", ".join(parts)


def _table(rows: list[list[str]], indent: str = "  ") -> list[str]:
    # pad by display width, so that CJK names keep the columns straight
    widths = [max(display_width(r[i]) for r in rows) for i in range(len(rows[0]))]
    return [(indent + "  ".join(c + " " * (w - display_width(c))
                                for c, w in zip(r, widths, strict=True))).rstrip()
            for r in rows]


def describe(story: Story, resolved: dict[int, list[str]] | None = None) -> str:
    """The human-readable summary of ``story`` (stable: golden tests compare it)."""
    out = [f"story {story.source.name}"]
    if story.scene is not None:
        n = f" ({len(story.scene_objects)} objects)" if story.scene_objects is not None else ""
        out.append(f"  scene  {story.scene.as_posix()}{n}")
    else:
        out.append("  scene  none declared")
    out.append(f"  fps    {_n(story.fps)}")
    out.append(f"characters ({len(story.characters)})")
    out += _table([[c.name, _body(c.body) + ("" if c.declared else "  (not declared)")]
                   for c in story.characters]) if story.characters else []
    out.append(f"statements ({len(story.actions)})")
    rows = []
    for a in story.actions:
        route = a.initial.describe()
        if a.target is not None:
            route += " -> " + a.target.describe()
        else:
            route += " (in place)"
        if not a.continues:
            route += "  [cut]"
        rows.append([str(a.index), f"line {a.line}", a.action, _subjects(a), a.frames(),
                     route, _options(a)])
    out += _table(rows) if rows else []
    out.append("timeline")
    tl = []
    for c in story.characters:
        acts = story.timeline(c.name)
        if acts:
            tl.append([c.name, ", ".join(f"{a.frames()} {a.action}" for a in acts)])
    out += _table(tl) if tl else []
    if resolved:
        out.append("resolved positions")
        rows = [[str(i), line] for i, lines in sorted(resolved.items()) for line in lines]
        out += _table(rows) if rows else []
    objs = story.objects_referenced()
    out.append(f"objects referenced ({len(objs)})" + (": " + ", ".join(objs) if objs else ""))
    return "\n".join(out) + "\n"
