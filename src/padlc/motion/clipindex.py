"""A clip database's entries: its folders, or its index file ``clips.toml``.

Without an index a clip's action is its sub-folder (``walk/02_01.bvh`` is a
walk); a sub-folder named for a pace of an action (``walk_slow/``, ``run_fast/``:
:data:`PACES`) holds more clips of that action, among which the synthesiser picks by
speed (a stroll plays the slow walks), and its name is an alias of the action.  A
sub-folder ``<action>_start/`` or ``<action>_stop/`` is an action of its own, the
action's transition material: clips that start from standing or come to a stand, whose
transitions motion matching searches with the action's clips
(:data:`padlc.motion.database.TRANSITIONS`).  An index lists the clips, cuts named clips out of longer takes, maps
action names, and says what the loader cannot guess about the rig::

    [[clip]]
    file = "reach/13_10.bvh"
    action = "wave"
    frames = [120, 480]          # inclusive range of source frames (optional)

    [aliases]
    idle = "stand"                # an action name -> the action that plays it

    [skeleton]
    reference = "walk/02_01.bvh"  # the skeleton every clip is retargeted onto
    up = "z"                      # the files' up axis (default: found per clip)
    hips = "pelvis"               # any role of padlc.motion.roles.ROLE_NAMES
    left_ankle = "L_Ankle"

An index without ``[[clip]]`` tables keeps the folder layout and only adds
aliases and ``[skeleton]``.  Errors name the index file and line.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import MotionError, toml_error
from ..fileio import read_capped, resolve_reference
from .retarget import AXES
from .roles import ROLE_NAMES

INDEX_NAME = "clips.toml"               # a database folder's optional clip index
INDEX_CAP = 16 << 20                    # bytes of an index read at most
PACES = ("slow", "fast")                # <action>_<pace>/ folders hold <action> clips
_PACED = re.compile(r"(.+)_(" + "|".join(PACES) + r")")


@dataclass(frozen=True, slots=True)
class Entry:
    path: Path
    action: str
    name: str
    frames: tuple[int, int] | None       # inclusive source frame range


@dataclass(frozen=True, slots=True)
class Index:
    entries: tuple[Entry, ...]
    aliases: tuple[tuple[str, str], ...] = ()
    reference: Path | None = None        # [skeleton] reference
    up: str | None = None                # [skeleton] up
    roles: tuple[tuple[str, str], ...] = field(default=())   # role -> joint name


def _line_of(text: str, pattern: str) -> int | None:
    for i, ln in enumerate(text.split("\n"), 1):          # as tomllib counts
        if re.match(pattern, ln):
            return i
    return None


def _folder_entries(folder: Path) -> tuple[Entry, ...]:
    # everything but folders: a link to a device, a FIFO or a dangling link is
    # refused by the loader with a warning instead of vanishing without one
    files = sorted(p for p in folder.rglob("*.bvh") if not p.is_dir())
    out = []
    for p in files:
        rel = p.relative_to(folder)
        action = rel.parts[0] if len(rel.parts) > 1 else p.stem
        paced = _PACED.fullmatch(action) if len(rel.parts) > 1 else None
        out.append(Entry(p, paced.group(1) if paced else action,
                         rel.with_suffix("").as_posix(), None))
    return tuple(out)


def _pace_aliases(folder: Path, entries: tuple[Entry, ...]) -> tuple[tuple[str, str], ...]:
    """``(walk_slow, walk)`` for each pace folder of ``entries``."""
    out = set()
    for e in entries:
        top = e.path.relative_to(folder).parts
        if len(top) > 1 and top[0] != e.action and _PACED.fullmatch(top[0]):
            out.add((top[0], e.action))
    return tuple(sorted(out))


def read_index(folder: Path) -> Index:
    """The entries of the database at ``folder`` (its ``clips.toml`` if it has one)."""
    index = folder / INDEX_NAME
    if not index.is_file():
        entries = _folder_entries(folder)
        return Index(entries, _pace_aliases(folder, entries))
    shown = str(index)
    try:
        text = read_capped(index, INDEX_CAP, "clip index").decode("utf-8")
        data = tomllib.loads(text)
    except (OSError, UnicodeDecodeError) as exc:
        raise MotionError.in_file(shown, None, f"cannot read the clip index: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise toml_error(MotionError, shown, exc) from None
    paces: tuple[tuple[str, str], ...] = ()
    if "clip" in data:
        entries = _clip_entries(folder, shown, text, data["clip"])
    else:
        entries = _folder_entries(folder)
        paces = _pace_aliases(folder, entries)
    table = data.get("aliases", {})
    if not isinstance(table, dict) or not all(isinstance(v, str) for v in table.values()):
        raise MotionError.in_file(shown, _line_of(text, r"\s*\[\s*aliases\s*\]"),
                                  '[aliases] must map action names to action names: '
                                  'idle = "stand"')
    given = {str(a): str(b) for a, b in table.items()}
    aliases = tuple(sorted({**dict(paces), **given}.items()))
    skel = data.get("skeleton", {})
    line = _line_of(text, r"\s*\[\s*skeleton\s*\]")
    if not isinstance(skel, dict):
        raise MotionError.in_file(shown, line, "[skeleton] must be a table")
    known = {"reference", "up", *ROLE_NAMES}
    for key, value in skel.items():
        if key not in known:
            raise MotionError.in_file(shown, line, f"[skeleton] has an unknown key '{key}'",
                                      "known keys: " + ", ".join(sorted(known)))
        if not isinstance(value, str) or not value:
            raise MotionError.in_file(shown, line, f"[skeleton] {key} must be a non-empty "
                                      "string")
    up = skel.get("up")
    if up is not None and up not in AXES:
        raise MotionError.in_file(shown, line, f"[skeleton] up = '{up}' is not an axis",
                                  "use one of " + ", ".join(AXES))
    ref = folder / skel["reference"] if "reference" in skel else None
    if ref is not None and not any(e.path == ref for e in entries):
        raise MotionError.in_file(shown, line, f"[skeleton] reference '{skel['reference']}' "
                                  "is not one of the database's clips")
    roles = tuple(sorted((k, v) for k, v in skel.items() if k in ROLE_NAMES))
    return Index(entries, aliases, ref, up, roles)


def _clip_entries(folder: Path, shown: str, text: str, table: object) -> tuple[Entry, ...]:
    lines = [i for i, ln in enumerate(text.split("\n"), 1)
             if re.match(r"\s*\[\[\s*clip\s*\]\]", ln)]
    if not isinstance(table, list):
        raise MotionError.in_file(shown, None, "'clip' must be an array of tables ([[clip]])")
    out = []
    for k, c in enumerate(table, 1):
        line = lines[k - 1] if k <= len(lines) else None
        if not isinstance(c, dict) or not isinstance(c.get("file"), str) \
                or not isinstance(c.get("action"), str):
            raise MotionError.in_file(shown, line, f"clip {k} needs 'file' and 'action' "
                                      "(strings)")
        fr = c.get("frames")
        rng = None
        if fr is not None:
            if not (isinstance(fr, list) and len(fr) == 2
                    and all(isinstance(v, int) and not isinstance(v, bool) for v in fr)
                    and 0 <= fr[0] <= fr[1]):
                raise MotionError.in_file(shown, line, f"clip {k} ({c['file']}): frames must "
                                          "be [first, last], whole numbers with 0 <= first "
                                          "<= last")
            rng = (fr[0], fr[1])
        name = c.get("name")
        if name is not None and not isinstance(name, str):
            raise MotionError.in_file(shown, line, f"clip {k}: name must be a string")
        name = name or f"{c['action']}/{Path(c['file']).stem}" + (
            f"@{rng[0]}-{rng[1]}" if rng else "")
        path = resolve_reference(folder, c["file"], shown, "clip")  # no escape above folder
        out.append(Entry(Path(path), c["action"], str(name), rng))
    return tuple(out)
