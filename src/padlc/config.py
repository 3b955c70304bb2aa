"""One configuration object for every tunable number of padlc.

Stages take a :class:`Config` argument instead of reading literals; the
defaults below are documented in the README.  ``Config`` is frozen: derive a
variant with :func:`dataclasses.replace`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .model import Body


@dataclass(frozen=True, slots=True)
class Limits:
    """Caps that keep bad or hostile input from using unbounded time or memory."""

    max_input_bytes: int = 64 * 1024 * 1024
    max_statements: int = 100_000
    max_subjects: int = 10_000
    max_frame: int = 10_000_000
    max_fps: float = 1000.0


def _default_bodies() -> tuple[Body, ...]:
    # human: the paper's experiment (height 30, torso width 4, arm 10).
    # animal / object: padlc's own choice, a low wide body and a box.
    return (Body("human", 30.0, 4.0, 10.0),
            Body("animal", 12.0, 6.0, 4.0),
            Body("object", 10.0, 10.0, 0.0))


@dataclass(frozen=True, slots=True)
class Config:
    fps: float = 30.0
    bodies: tuple[Body, ...] = field(default_factory=_default_bodies)
    limits: Limits = field(default_factory=Limits)

    def body(self, kind: str = "human") -> Body:
        """The default body of ``kind`` (``human``, ``animal`` or ``object``)."""
        for b in self.bodies:
            if b.kind == kind:
                return b
        raise KeyError(kind)


DEFAULT = Config()
