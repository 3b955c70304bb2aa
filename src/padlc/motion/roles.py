"""Joint roles of a skeleton: which joint is the hips, the knees, the feet, the head.

Rigs name their joints in many ways.  Roles are found from names first, after
the name is normalised (lower case, a namespace such as ``mixamorig:`` or a
``Bip01`` prefix dropped, a side marker taken off), with these conventions in
mind:

============  ==========================  ==============================
convention    hips / thigh / knee          ankle / toe / head
============  ==========================  ==============================
CMU, Daz      hip / rThigh / rShin         rFoot / (End Site) / head
MotionBuilder Hips / RightUpLeg / RightLeg RightFoot / RightToeBase / Head
Mixamo        mixamorig:Hips / ...UpLeg    ...Foot / ...ToeBase / ...Head
3ds Max       Bip01 Pelvis / Bip01 R Thigh Bip01 R Foot / Bip01 R Toe0 / Bip01 Head
Xsens         Pelvis / RightUpperLeg       RightFoot / RightToe / Head
Bandai        Hips / UpperLeg_R / LowerLeg_R  Foot_R / Toes_R / Head
Poser         hip / rThigh / rShin         rFoot / rToe / head
SMPL-like     pelvis / L_Hip / L_Knee      L_Ankle / L_Foot / Head
some BVH      Hips / RightHip / RightKnee  RightAnkle / RightToe / Head
============  ==========================  ==============================

Where names fail, structure decides: the feet are the two lowest chain ends of
a standing frame, the hips the joint where their chains meet, the head the
highest chain end.  A ``[skeleton]`` table in ``clips.toml`` overrides any
role by joint name (see :mod:`padlc.motion.database`).

Glossary: ``J`` joints; ``pose (J, 3)`` world joint positions of one frame,
+Y up.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..arrays import Points3
from .skeleton import Skeleton

# side markers: (regex on the original name, the side); tried in order
_SIDES: tuple[tuple[re.Pattern[str], str], ...] = (
    (re.compile(r"(?i)(^|[\s_.:|-])left(?=$|[\s_.:|-]|[A-Z0-9])|^left|left$"), "l"),
    (re.compile(r"(?i)(^|[\s_.:|-])right(?=$|[\s_.:|-]|[A-Z0-9])|^right|right$"), "r"),
    (re.compile(r"(^|[\s_.:|-])[lL](?=$|[\s_.:|-])"), "l"),
    (re.compile(r"(^|[\s_.:|-])[rR](?=$|[\s_.:|-])"), "r"),
    (re.compile(r"^l(?=[A-Z])"), "l"),          # CMU/Daz/Poser: lThigh
    (re.compile(r"^r(?=[A-Z])"), "r"),
)
# role -> words of the side-less normalised name (the first match wins)
_WORDS: dict[str, tuple[str, ...]] = {
    "hips": ("hips", "hip", "pelvis"),
    "thigh": ("upleg", "upperleg", "thigh", "femur", "hip"),
    "knee": ("leg", "lowerleg", "knee", "shin", "calf", "loleg", "tibia"),
    "ankle": ("ankle", "foot"),
    "toe": ("toebase", "toe", "toes", "toe0", "ball", "toe_end", "foot"),
    "head": ("head",),
}
ROLE_NAMES = ("root", "hips", "head", "left_thigh", "left_knee", "left_ankle", "left_toe",
              "right_thigh", "right_knee", "right_ankle", "right_toe")


@dataclass(frozen=True, slots=True)
class Roles:
    """Joint indices of each role; ``toe`` may be -1 (the ankle's End Site is the
    toe).  ``how`` says per role whether it was found by "name", by "structure"
    or set by "clips.toml"."""

    root: int                     # the joint that carries the body's translation
    hips: int
    head: int
    left: tuple[int, int, int, int]      # thigh, knee, ankle, toe (-1: none)
    right: tuple[int, int, int, int]
    how: tuple[tuple[str, str], ...] = ()

    @property
    def feet(self) -> tuple[int, ...]:
        """Sorted ankle and toe joints of both legs."""
        return tuple(sorted({j for j in (*self.left[2:], *self.right[2:]) if j >= 0}))

    def as_names(self, skel: Skeleton) -> dict[str, str]:
        """Role -> joint name ('' where a role has no joint)."""
        idx = (self.root, self.hips, self.head, *self.left, *self.right)
        return {r: (skel.names[j] if j >= 0 else "") for r, j in zip(ROLE_NAMES, idx,
                                                                       strict=True)}

    def remapped(self, old_to_new: Mapping[int, int]) -> Roles:
        def m(j: int) -> int:
            return old_to_new.get(j, -1) if j >= 0 else -1

        left = (m(self.left[0]), m(self.left[1]), m(self.left[2]), m(self.left[3]))
        right = (m(self.right[0]), m(self.right[1]), m(self.right[2]), m(self.right[3]))
        return Roles(m(self.root), m(self.hips), m(self.head), left, right, self.how)


def side_of(name: str) -> tuple[str, str]:
    """(side 'l'/'r'/'', the normalised name without its side marker)."""
    base = re.split(r"[:|]", name)[-1]
    base = re.sub(r"(?i)^(bip0*1|bip|def|mixamorig|b|j|jnt)[\s_.-]+", "", base)
    for pat, side in _SIDES:
        m = pat.search(base)
        if m:
            rest = (base[:m.start()] + base[m.end():]) if m.group(0) else base
            return side, _flat(rest)
    return "", _flat(base)


def _flat(s: str) -> str:
    return re.sub(r"[\s_.\-]+", "", s).lower()


def _children(skel: Skeleton) -> list[list[int]]:
    out: list[list[int]] = [[] for _ in range(skel.size)]
    for j, p in enumerate(skel.parents):
        if p >= 0:
            out[int(p)].append(j)
    return out


def _ancestors(skel: Skeleton, j: int) -> list[int]:
    """j, its parent, ... the root."""
    out = []
    while j >= 0:
        out.append(j)
        j = int(skel.parents[j])
    return out


def _by_name(skel: Skeleton) -> dict[str, int]:
    """The roles (keys of :data:`ROLE_NAMES`) that joint names identify."""
    found: dict[str, int] = {}
    parsed = [side_of(n) for n in skel.names]
    sides = {"l": "left_", "r": "right_"}
    for role, words in _WORDS.items():
        for word in words:
            for j, (side, core) in enumerate(parsed):
                if core != word:
                    continue
                if role in ("hips", "head"):
                    if side == "" and role not in found:
                        found[role] = j
                elif side and sides[side] + role not in found:
                    found[sides[side] + role] = j
    children = _children(skel)
    for side in sides.values():
        k, a = found.get(side + "knee"), found.get(side + "ankle")
        if k is None and a is not None and int(skel.parents[a]) >= 0:
            k = found[side + "knee"] = int(skel.parents[a])
        # a side "hip" is the thigh only where the knee is its child (RightHip -> RightKnee)
        if k is not None and int(skel.parents[k]) >= 0:
            found[side + "thigh"] = int(skel.parents[k])
        toe = found.get(side + "toe")
        if a is not None and (toe is None or int(skel.parents[toe]) != a):
            found[side + "toe"] = children[a][0] if children[a] else -1
    return found


def find_roles(skel: Skeleton, pose: Points3,
               overrides: Mapping[str, str] | None = None) -> Roles:
    """The roles of ``skel``, from names, then structure in ``pose (J, 3)`` (a
    standing frame, +Y up), then ``overrides`` (role of :data:`ROLE_NAMES` -> joint
    name; the caller checks that the names exist)."""
    found = _by_name(skel)
    how = dict.fromkeys(found, "name")
    children = _children(skel)
    leaves = [j for j in range(skel.size) if not children[j]]
    if ("left_ankle" not in found or "right_ankle" not in found) and len(leaves) >= 2:
        ends = sorted(leaves, key=lambda j: (float(pose[j, 1]), j))[:2]
        meet = _meet(skel, ends[0], ends[1])
        feet = [_foot_of(skel, e, meet) for e in ends]
        # facing +Z with +Y up, the left foot is at +X; "forward" is where the toes point
        fwd = sum((pose[e] - pose[a] for a, e in zip((f[0] for f in feet), ends, strict=True)),
                  np.zeros(3))
        fwd[1] = 0.0
        if float(np.linalg.norm(fwd)) < 1e-9:
            fwd = np.array([0.0, 0.0, 1.0])
        left_dir = np.cross(np.array([0.0, 1.0, 0.0]), fwd)
        mid = (pose[ends[0]] + pose[ends[1]]) / 2
        first_left = float(np.dot(pose[ends[0]] - mid, left_dir)) >= 0
        for side, (ankle, toe) in zip(("left_", "right_"),
                                      feet if first_left else feet[::-1], strict=True):
            if side + "ankle" in found:
                continue
            p = int(skel.parents[ankle])
            for role, j in (("ankle", ankle), ("toe", toe), ("knee", p),
                            ("thigh", int(skel.parents[p]) if p >= 0 else -1)):
                found[side + role], how[side + role] = j, "structure"
    if "hips" not in found:
        found["hips"] = _meet(skel, found.get("left_ankle", 0), found.get("right_ankle", 0))
        how["hips"] = "structure"
    if "head" not in found:
        found["head"] = max(leaves, key=lambda j: (float(pose[j, 1]), -j)) if leaves else 0
        how["head"] = "structure"
    for role, name in (overrides or {}).items():
        found[role], how[role] = skel.names.index(name), "clips.toml"
    if "root" not in found:
        found["root"], how["root"] = motion_root_guess(skel, found["hips"]), "structure"

    def leg(side: str) -> tuple[int, int, int, int]:
        return (found.get(side + "thigh", -1), found.get(side + "knee", -1),
                found.get(side + "ankle", -1), found.get(side + "toe", -1))

    for role, j in found.items():
        if j < 0:
            how[role] = "none"        # a toe that is only the ankle's End Site
    return Roles(found["root"], found["hips"], found["head"], leg("left_"), leg("right_"),
                 tuple((r, how[r]) for r in ROLE_NAMES if r in how))


def motion_root_guess(skel: Skeleton, hips: int) -> int:
    """The topmost joint at or above ``hips`` whose channels translate it; the hips
    when none does.  :func:`padlc.motion.retarget.canonical` refines this with the
    motion itself (a ``Root`` whose position channels never change is static)."""
    for j in reversed(_ancestors(skel, hips)):
        if any(c.endswith("position") for c in skel.channels[j]):
            return j
    return hips


def _meet(skel: Skeleton, a: int, b: int) -> int:
    """The nearest common ancestor of joints a and b."""
    up = set(_ancestors(skel, a))
    for j in _ancestors(skel, b):
        if j in up:
            return j
    return 0


def _foot_of(skel: Skeleton, end: int, meet: int) -> tuple[int, int]:
    """(ankle, toe) of the chain from ``meet`` (the hips) down to the leaf ``end``:
    the leaf is the toe when the chain holds thigh, knee, ankle and toe."""
    below = _ancestors(skel, end)
    below = below[:below.index(meet)] if meet in below else below      # end ... hips' child
    if len(below) >= 4:
        return below[1], below[0]
    return below[0], -1


def leg_length(skel: Skeleton, roles: Roles) -> float:
    """Thigh plus shin length from the offsets (mean of both legs), in the
    skeleton's units: the scale the retargeting uses for root translation."""
    total = []
    for _thigh, knee, ankle, _toe in (roles.left, roles.right):
        if knee >= 0 and ankle >= 0:
            total.append(float(np.linalg.norm(skel.offsets[knee]) +
                               np.linalg.norm(skel.offsets[ankle])))
    return float(np.mean(total)) if total else 0.0
