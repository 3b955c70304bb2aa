"""PADL syntax tree: what the story says, before any meaning is checked.

Every node carries the :class:`~padlc.source.Span` of its text.  The parser
builds these directly (no intermediate lark tree); the checker in
:mod:`padlc.padl.check` turns them into :mod:`padlc.padl.story` objects.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..source import Source, Span


@dataclass(frozen=True, slots=True)
class Name:
    text: str
    span: Span


@dataclass(frozen=True, slots=True)
class Number:
    value: float
    text: str
    span: Span


@dataclass(frozen=True, slots=True)
class String:
    value: str          # with escapes resolved, without the quotes
    span: Span


@dataclass(frozen=True, slots=True)
class Vector:
    values: tuple[Number, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Word:
    """A bare word where a position or value may stand: ``here``, ``well``."""

    name: Name
    span: Span


@dataclass(frozen=True, slots=True)
class Relative:
    """``RELATION(object) [distance words]``, e.g. ``behind_of(houseA) very close``."""

    relation: Name
    object: Name
    distance: tuple[Name, ...]
    span: Span


Place = Vector | Word | Relative
Value = Place | Number | String


@dataclass(frozen=True, slots=True)
class Param:
    key: Name
    value: Value
    span: Span


@dataclass(frozen=True, slots=True)
class Frame:
    value: int
    span: Span


@dataclass(frozen=True, slots=True)
class Time:
    start: Frame
    end: Frame | None
    span: Span


@dataclass(frozen=True, slots=True)
class Subjects:
    names: tuple[Name, ...]
    group: bool
    span: Span


@dataclass(frozen=True, slots=True)
class Statement:
    action: Name
    subjects: Subjects
    time: Time
    place: Place
    params: tuple[Param, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class DeclString:
    """``KEYWORD "text".`` (``scene "village.glb".``)."""

    keyword: Name
    value: String
    span: Span


@dataclass(frozen=True, slots=True)
class DeclNumber:
    """``KEYWORD number.`` (``fps 30.``)."""

    keyword: Name
    value: Number
    span: Span


@dataclass(frozen=True, slots=True)
class Attr:
    key: Name
    value: Number
    span: Span


@dataclass(frozen=True, slots=True)
class DeclCharacter:
    """``KEYWORD name: kind, attr value, ... .`` (``character alice: human, height 30.``)."""

    keyword: Name
    name: Name
    kind: Name
    attrs: tuple[Attr, ...]
    span: Span


Item = Statement | DeclString | DeclNumber | DeclCharacter


@dataclass(frozen=True, slots=True)
class Story:
    source: Source
    items: tuple[Item, ...]
