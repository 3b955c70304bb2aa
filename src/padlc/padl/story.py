"""A checked story: what the PADL text means, ready for planning.

Produced by :func:`padlc.padl.check.check`.  Positions are still qualitative
(``behind_of(houseA) close``); the planner's resolver turns them into cells.
Frames are inclusive: ``0-120`` is 121 frames.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import Diagnostic
from ..model import Body, Distance, Relation, Vec3
from ..numbers import fmt_number
from ..source import Source, Span, name_literal


@dataclass(frozen=True, slots=True)
class Absolute:
    point: Vec3
    span: Span

    def describe(self) -> str:
        return "(" + ", ".join(fmt_number(v) for v in self.point) + ")"

    def same_place(self, other: Position) -> bool:
        return isinstance(other, Absolute) and other.point == self.point


@dataclass(frozen=True, slots=True)
class RelativeTo:
    relation: Relation
    object: str
    distance: Distance | None
    span: Span
    object_span: Span

    def describe(self) -> str:
        d = f" {self.distance.value}" if self.distance else ""
        return f"{self.relation.value}({name_literal(self.object)}){d}"

    def same_place(self, other: Position) -> bool:
        return (isinstance(other, RelativeTo) and other.relation == self.relation
                and other.object == self.object and other.distance == self.distance)


@dataclass(frozen=True, slots=True)
class Here:
    """Where the subject is when the statement starts (its previous end)."""

    span: Span

    def describe(self) -> str:
        return "here"

    def same_place(self, other: Position) -> bool:
        return isinstance(other, Here)


Position = Absolute | RelativeTo | Here

#: Values of parameters that padlc does not interpret itself.
ExtraValue = float | str | tuple[float, ...] | Position


@dataclass(frozen=True, slots=True)
class Character:
    name: str
    body: Body
    declared: bool
    span: Span          # its declaration, or its first use when undeclared


@dataclass(frozen=True, slots=True)
class Extra:
    key: str
    value: ExtraValue
    span: Span


@dataclass(frozen=True, slots=True)
class Action:
    """One checked action statement.

    ``end`` is ``None`` when the story gives only a start frame and no later
    statement of the same subject bounds it: the planner then chooses it.
    ``continues`` is False for a *cut*: an explicit initial position that
    differs from where the subject's previous statement ended.
    """

    index: int                      # 1-based, in text order
    action: str
    subjects: tuple[str, ...]
    start: int
    end: int | None
    initial: Position
    target: Position | None
    object: str | None
    repeat: int
    transparency: float | None
    scale: float | None
    colour: str | None              # "#rrggbb"
    extra: tuple[Extra, ...]
    span: Span
    time_span: Span
    continues: bool

    @property
    def line(self) -> int:
        return self.span.line

    @property
    def stationary(self) -> bool:
        return self.target is None

    def frames(self) -> str:
        return f"{self.start}-{self.end}" if self.end is not None else f"{self.start}-?"


@dataclass(frozen=True, slots=True)
class Story:
    source: Source
    scene: Path | None              # resolved against the story's folder
    scene_span: Span | None
    scene_objects: tuple[str, ...] | None   # None: no scene, names not checked
    fps: float
    characters: tuple[Character, ...]
    actions: tuple[Action, ...]
    warnings: tuple[Diagnostic, ...]

    def character(self, name: str) -> Character:
        for c in self.characters:
            if c.name == name:
                return c
        raise KeyError(name)

    def timeline(self, subject: str) -> tuple[Action, ...]:
        """The subject's actions in time order."""
        return tuple(sorted((a for a in self.actions if subject in a.subjects),
                            key=lambda a: (a.start, a.index)))

    def objects_referenced(self) -> tuple[str, ...]:
        names: set[str] = set()
        for a in self.actions:
            for p in (a.initial, a.target):
                if isinstance(p, RelativeTo):
                    names.add(p.object)
            if a.object:
                names.add(a.object)
        return tuple(sorted(names))
