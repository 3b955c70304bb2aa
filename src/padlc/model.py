"""Small value types shared by the stages: vectors, bodies, relations, distances.

Coordinates are world units, +Y up (glTF convention).  ``Vec3`` is a plain
``(x, y, z)`` tuple of floats so that frozen stage objects stay hashable.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

Vec3 = tuple[float, float, float]
#: A value of a PCAL path parameter or option: a number, a word or string, a point.
ParamValue = float | str | Vec3

KINDS = ("human", "animal", "object")


@dataclass(frozen=True, slots=True)
class Body:
    """A character's size, the paper's body constants (§2.3).

    ``height``: standing height; ``width``: torso width; ``arm``: arm length.
    The planner derives its MAX / rotation / MIN pose sizes from these.
    """

    kind: str = "human"
    height: float = 30.0
    width: float = 4.0
    arm: float = 10.0

    def scaled_to(self, height: float) -> Body:
        """The same proportions at another height."""
        f = height / self.height
        return Body(self.kind, height, self.width * f, self.arm * f)


class Relation(enum.Enum):
    """Orientation words of a relative position, along the object's own axes."""

    IN_FRONT_OF = "in_front_of"
    BEHIND_OF = "behind_of"
    ON_LEFT_OF = "on_left_of"
    ON_RIGHT_OF = "on_right_of"
    ON_TOP_OF = "on_top_of"


#: Spellings accepted for each relation (the paper writes ``on_behind_of``).
RELATION_WORDS: dict[str, Relation] = {r.value: r for r in Relation} | {
    "on_behind_of": Relation.BEHIND_OF,
    "behind": Relation.BEHIND_OF,
    "in_front": Relation.IN_FRONT_OF,
}


class Distance(enum.Enum):
    """Distance words of a relative position; their sizes live in the config."""

    VERY_CLOSE = "very close"
    CLOSE = "close"
    FAR = "far"
    VERY_FAR = "very far"


DISTANCE_WORDS: dict[str, Distance] = {d.value: d for d in Distance}
