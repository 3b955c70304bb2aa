"""Semantic checks: syntax tree -> :class:`~padlc.padl.story.Story`.

One pass over the story collects every problem; if any is an error, a single
:class:`PadlCheckError` carries them all (sorted by position), warnings
included.  Rules decided here (documented in the README):

* Undeclared subjects get a warning and the default body of a human.
* A statement with only a start frame runs until the subject's next statement
  starts; for the subject's last statement the planner chooses the end.
* Continuity: ``here`` continues from where the subject's previous statement
  ended.  An explicit initial position equal to that end continues too; any
  other explicit position is a *cut* (the subject is placed there), reported
  as a warning.
"""

from __future__ import annotations

import errno
import math
import os
import stat
import sys
from collections.abc import Callable
from pathlib import Path

from ..config import DEFAULT, Config
from ..errors import Diagnostic, PadlcError, PadlCheckError, error, warning
from ..hints import did_you_mean
from ..model import DISTANCE_WORDS, KINDS, RELATION_WORDS, Body, Relation
from ..numbers import fmt_number
from ..pcal.model import MAX_COORD, MAX_SIZE, MIN_SIZE, fps_problem
from ..source import Span
from . import syntax as s
from .story import (
    Absolute,
    Action,
    Character,
    Extra,
    ExtraValue,
    Here,
    Position,
    RelativeTo,
    Story,
)

#: Parameters padlc interprets; any other key is kept (for later stages) and warned about.
KNOWN_KEYS = ("target", "object", "repeat", "transparency", "scale", "colour", "color")
BODY_ATTRS = ("height", "width", "arm")
DECLARATIONS = ("scene", "fps", "character")

NAMED_COLOURS = {
    "black": "#000000", "white": "#ffffff", "red": "#ff0000", "green": "#008000",
    "blue": "#0000ff", "yellow": "#ffff00", "cyan": "#00ffff", "magenta": "#ff00ff",
    "orange": "#ffa500", "purple": "#800080", "brown": "#a52a2a", "grey": "#808080",
    "gray": "#808080", "pink": "#ffc0cb",
}

ObjectLoader = Callable[[Path, str], tuple[str, ...]]


class _Checker:
    def __init__(self, tree: s.Story, config: Config, objects: ObjectLoader | None) -> None:
        self.tree = tree
        self.config = config
        self.load_objects = objects
        self.diags: list[Diagnostic] = []
        self.scene: Path | None = None
        self.scene_span: Span | None = None
        self.scene_objects: tuple[str, ...] | None = None
        self.fps: float | None = None
        self.fps_span: Span | None = None
        self.characters: dict[str, Character] = {}
        self.used: set[str] = set()
        self.no_scene_warned = False

    # helpers ------------------------------------------------------------
    def err(self, span: Span | None, msg: str, hint: str | None = None) -> None:
        self.diags.append(error(msg, span, hint))

    def warn(self, span: Span | None, msg: str, hint: str | None = None) -> None:
        self.diags.append(warning(msg, span, hint))

    # declarations -------------------------------------------------------
    def declaration(self, item: s.DeclString | s.DeclNumber | s.DeclCharacter) -> None:
        kw = item.keyword
        expected = {s.DeclString: "scene", s.DeclNumber: "fps", s.DeclCharacter: "character"}
        want = expected[type(item)]
        if kw.text != want:
            # "walk alice: ..." reads as a character declaration: the likely mistake
            # is a statement without commas
            fallback = ("an action statement separates its fields with commas: walk, alice, "
                        "0-120, ..." if isinstance(item, s.DeclCharacter)
                        else f"the declarations are: {', '.join(DECLARATIONS)}")
            self.err(kw.span, f"unknown declaration '{kw.text}'",
                     did_you_mean(kw.text, [want]) or fallback)
            return
        if isinstance(item, s.DeclString):
            self.scene_decl(item)
        elif isinstance(item, s.DeclNumber):
            self.fps_decl(item)
        else:
            self.character_decl(item)

    def scene_decl(self, item: s.DeclString) -> None:
        if self.scene_span is not None:
            self.err(item.span, "duplicate scene declaration",
                     f"the scene is already declared on line {self.scene_span.line}")
            return
        self.scene_span = item.value.span
        name = item.value.value
        if not name.strip():
            self.err(item.value.span, "empty scene file name")
            return
        base = Path(self.tree.source.name).parent
        path = Path(name) if Path(name).is_absolute() else base / name
        self.scene = path
        try:
            mode: int | None = os.stat(path).st_mode
        except FileNotFoundError:
            mode = None
        except (OSError, ValueError) as exc:    # a name too long, a NUL byte, a link loop
            shown = name if len(name) <= 60 else name[:57] + "..."
            loop = isinstance(exc, OSError) and exc.errno == errno.ELOOP
            self.err(item.value.span, f"scene '{shown}' is a symbolic link loop" if loop
                     else f"cannot use '{shown}' as a scene file name",
                     None if loop else getattr(exc, "strerror", None) or str(exc))
            return
        if mode is None:
            self.err(item.value.span, f"scene file '{name}' not found", f"looked for {path}")
            return
        if not stat.S_ISREG(mode):
            what = ("a directory" if stat.S_ISDIR(mode) else "a FIFO (named pipe)"
                    if stat.S_ISFIFO(mode) else "a device"
                    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "not a regular file")
            self.err(item.value.span, f"scene '{name}' is not a file" +
                     (f": it is {what}" if what != "not a regular file" else ""))
            return
        if self.load_objects is None:
            return
        try:
            self.scene_objects = self.load_objects(path, str(path))
        except PadlcError as exc:
            for d in exc.diagnostics:
                said = f"{d.location}: {d.message}" if d.location else d.message
                self.err(item.value.span, f"cannot read scene '{name}'",
                         f"{said}; {d.hint}" if d.hint else said)

    def fps_decl(self, item: s.DeclNumber) -> None:
        if self.fps_span is not None:
            self.err(item.span, "duplicate fps declaration",
                     f"fps is already declared on line {self.fps_span.line}")
            return
        self.fps_span = item.span
        v = item.value.value
        why = fps_problem(v, self.config.limits.max_fps)
        if why is not None:
            self.err(item.value.span, f"{why}, not {item.value.text}")
            return
        self.fps = v

    def character_decl(self, item: s.DeclCharacter) -> None:
        name = item.name.text
        if name in self.characters:
            first = self.characters[name].span
            self.err(item.name.span, f"duplicate declaration of character '{name}'",
                     f"'{name}' is already declared on line {first.line}")
            return
        kind = item.kind.text
        if kind not in KINDS:
            self.err(item.kind.span, f"unknown kind of character '{kind}'",
                     did_you_mean(kind, KINDS) or f"the kinds are: {', '.join(KINDS)}")
            kind = "human"
        base = self.config.body(kind)
        given: dict[str, float] = {}
        for a in item.attrs:
            key, v = a.key.text, a.value.value
            if key not in BODY_ATTRS:
                self.err(a.key.span, f"unknown body size '{key}'",
                         did_you_mean(key, BODY_ATTRS) or f"a body has: {', '.join(BODY_ATTRS)}")
            elif key in given:
                self.err(a.key.span, f"'{key}' is given twice for '{name}'")
            elif not math.isfinite(v) or v < 0 or (v < MIN_SIZE and key != "arm") \
                    or v > MAX_SIZE:
                low = "0" if key == "arm" else f"{MIN_SIZE:g}"
                self.err(a.value.span, f"{key} must be from {low} to {MAX_SIZE:g}, "
                         f"not {a.value.text}")
            else:
                given[key] = v
        # Sizes not given keep the kind's proportions at the given height.
        body = base.scaled_to(given["height"]) if "height" in given else base
        body = Body(kind, given.get("height", body.height), given.get("width", body.width),
                    given.get("arm", body.arm))
        self.characters[name] = Character(name, body, True, item.name.span)

    # statements ---------------------------------------------------------
    def subject(self, n: s.Name) -> None:
        self.used.add(n.text)
        if n.text in self.characters:
            return
        body = self.config.body("human")
        declared = [c for c, ch in self.characters.items() if ch.declared]
        hint = did_you_mean(n.text, declared) or \
            f"declare it to choose its size: character {n.text}: human, height 30."
        self.warn(n.span, f"character '{n.text}' is not declared; it gets the default human "
                  f"body (height {fmt_number(body.height)}, width {fmt_number(body.width)}, "
                  f"arm {fmt_number(body.arm)})", hint)
        self.characters[n.text] = Character(n.text, body, False, n.span)

    def object_name(self, n: s.Name) -> None:
        if self.scene_objects is None:
            if self.scene_span is None and not self.no_scene_warned:
                self.no_scene_warned = True
                self.warn(n.span, "the story declares no scene, so object names are not checked",
                          'declare one: scene "village.toml".')
            return
        if n.text not in self.scene_objects:
            objs = self.scene_objects
            listing = (f"the scene's objects are: {', '.join(objs)}" if len(objs) <= 12 else
                       f"the scene has {len(objs)} objects, from {objs[0]} to {objs[-1]}")
            self.err(n.span, f"unknown object '{n.text}'",
                     did_you_mean(n.text, objs) or (listing if objs else "the scene is empty"))

    def position(self, p: s.Value, what: str) -> Position | None:
        if isinstance(p, s.Vector):
            vals = [v.value for v in p.values]
            if len(vals) != 3:
                self.err(p.span, f"a position has 3 coordinates (x, y, z), not {len(vals)}",
                         "y is the height; write (x, 0, z) for a point on the ground"
                         if len(vals) == 2 else None)
                return None
            if not all(math.isfinite(v) for v in vals):
                self.err(p.span, "coordinates must be finite numbers")
                return None
            if not all(abs(v) <= MAX_COORD for v in vals):
                self.err(p.span, f"coordinates must be from -{fmt_number(MAX_COORD)} to "
                         f"{fmt_number(MAX_COORD)}", "scenes are read within the same range")
                return None
            return Absolute((vals[0], vals[1], vals[2]), p.span)
        if isinstance(p, s.Word):
            if p.name.text == "here":
                return Here(p.span)
            hint = did_you_mean(p.name.text, ["here"]) or \
                f"write a relation, e.g. in_front_of({p.name.text}), or (x, y, z)"
            self.err(p.span, f"'{p.name.text}' is not a position", hint)
            return None
        if isinstance(p, s.Relative):
            rel = RELATION_WORDS.get(p.relation.text)
            ok = True
            if rel is None:
                self.err(p.relation.span, f"unknown relation '{p.relation.text}'",
                         did_you_mean(p.relation.text, [r.value for r in Relation])
                         or "the relations are: " + ", ".join(r.value for r in Relation))
                ok = False
            dist = None
            if p.distance:
                words = " ".join(w.text for w in p.distance)
                dist = DISTANCE_WORDS.get(words)
                dspan = p.distance[0].span.to(p.distance[-1].span)
                if dist is None:
                    self.err(dspan, f"unknown distance '{words}'",
                             did_you_mean(words, DISTANCE_WORDS)
                             or "the distances are: very close, close, far, very far")
                    ok = False
                elif rel is Relation.ON_TOP_OF:
                    self.warn(dspan, f"the distance '{words}' means nothing for on_top_of "
                              "and is ignored")
                    dist = None
            self.object_name(p.object)
            if not ok:
                return None
            assert rel is not None
            return RelativeTo(rel, p.object.text, dist, p.span, p.object.span)
        self.err(p.span, f"{what} must be a position: (x, y, z), RELATION(object) [distance] "
                 "or here")
        return None

    def statement(self, st: s.Statement, index: int) -> _Draft | None:
        names = [n.text for n in st.subjects.names]
        seen: set[str] = set()
        for n in st.subjects.names:
            if n.text in seen:
                self.err(n.span, f"'{n.text}' appears twice in the group")
            seen.add(n.text)
            self.subject(n)
        start, end = st.time.start, st.time.end
        ok = True
        lim = self.config.limits.max_frame
        for f in (start, end):
            if f is None:
                continue
            if f.value < 0:
                self.err(f.span, f"negative frame {f.value}", "frames count from 0")
                ok = False
            elif f.value > lim:
                self.err(f.span, f"frame {f.value} is beyond the limit of {lim} frames")
                ok = False
        if ok and end is not None and end.value < start.value:
            self.err(st.time.span, f"end frame {end.value} is before start frame {start.value}",
                     f"write {end.value}-{start.value}" if end.value >= 0 else None)
            ok = False
        initial = self.position(st.place, "the initial position")
        params = self.params(st)
        if not ok or initial is None or params is None:
            return None
        return _Draft(st, index, tuple(dict.fromkeys(names)), start.value,
                      end.value if end is not None else None, initial, params)

    def params(self, st: s.Statement) -> dict[str, object] | None:
        out: dict[str, object] = {"extra": []}
        seen: dict[str, Span] = {}
        ok = True
        for p in st.params:
            key = "colour" if p.key.text == "color" else p.key.text
            if key in seen:
                self.err(p.key.span, f"parameter '{p.key.text}' is given twice",
                         f"first given at column {seen[key].col}")
                ok = False
                continue
            seen[key] = p.key.span
            v = p.value
            if key == "target":
                pos = self.position(v, "target")
                if isinstance(pos, Here):
                    self.err(v.span, "a target cannot be 'here'",
                             "leave the target out for an action done in place")
                    pos = None
                ok &= pos is not None
                out["target"] = pos
            elif key == "object":
                if isinstance(v, s.Word):
                    self.object_name(v.name)
                    out["object"] = v.name.text
                else:
                    self.err(v.span, "object must be the name of a scene object")
                    ok = False
            elif key in ("repeat", "transparency", "scale"):
                n = self.number(v, key)
                if n is None:
                    ok = False
                elif key == "repeat" and not (n.value >= 1 and float(n.value).is_integer()):
                    self.err(v.span, f"repeat must be a whole number of at least 1, not {n.text}")
                    ok = False
                elif key == "transparency" and not 0 <= n.value <= 1:
                    self.err(v.span, f"transparency must be between 0 and 1, not {n.text}",
                             "0 is opaque, 1 is invisible")
                    ok = False
                elif key == "scale" and not n.value > 0:
                    self.err(v.span, f"scale must be above 0, not {n.text}")
                    ok = False
                else:
                    out[key] = int(n.value) if key == "repeat" else n.value
            elif key == "colour":
                c = self.colour(v)
                ok &= c is not None
                out["colour"] = c
            else:
                self.warn(p.key.span, f"unknown parameter '{key}' (kept for later stages)",
                          did_you_mean(key, KNOWN_KEYS))
                value = self.extra_value(v)
                if value is None:
                    ok = False
                else:
                    out["extra"].append(Extra(key, value, p.span))  # type: ignore[attr-defined]
        return out if ok else None

    def number(self, v: s.Value, key: str) -> s.Number | None:
        if isinstance(v, s.Number) and math.isfinite(v.value):
            return v
        self.err(v.span, f"{key} must be a number")
        return None

    def colour(self, v: s.Value) -> str | None:
        if isinstance(v, s.Word) and v.name.text.lower() in NAMED_COLOURS:
            return NAMED_COLOURS[v.name.text.lower()]
        text = v.value if isinstance(v, s.String) else None
        if text is not None:
            h = text.strip().lower()
            digits = h[1:]
            if h.startswith("#") and len(digits) in (3, 6) and \
                    all(c in "0123456789abcdef" for c in digits):
                return "#" + (digits if len(digits) == 6 else "".join(c * 2 for c in digits))
            if h in NAMED_COLOURS:
                return NAMED_COLOURS[h]
        shown = text if text is not None else getattr(getattr(v, "name", None), "text", "?")
        self.err(v.span, f"malformed colour '{shown}'",
                 'write "#rrggbb" or "#rgb" in quotes, or a colour name such as red')
        return None

    def extra_value(self, v: s.Value) -> ExtraValue | None:
        """A parameter padlc does not interpret, kept for the PCAL file: numbers
        must be finite (PCAL holds no others)."""
        if isinstance(v, s.Number):
            if not math.isfinite(v.value):
                self.err(v.span, f"{v.text} is beyond the largest number "
                         f"(about {sys.float_info.max:.3g})")
                return None
            return v.value
        if isinstance(v, s.String):
            return v.value
        if isinstance(v, s.Word):
            return v.name.text
        if isinstance(v, s.Vector):
            bad = [n for n in v.values if not math.isfinite(n.value)]
            if bad:
                self.err(bad[0].span, f"{bad[0].text} is beyond the largest number "
                         f"(about {sys.float_info.max:.3g})")
                return None
            return tuple(n.value for n in v.values)
        return self.position(v, "value")

    # whole story --------------------------------------------------------
    def run(self) -> Story:
        items = self.tree.items
        decls = [i for i in items if not isinstance(i, s.Statement)]
        stmts = [i for i in items if isinstance(i, s.Statement)]
        # Declarations first: they apply to the whole story wherever they stand.
        for d in decls:
            self.declaration(d)
        if len(stmts) > self.config.limits.max_statements:
            self.err(stmts[self.config.limits.max_statements].span,
                     f"the story has {len(stmts)} statements, more than the limit of "
                     f"{self.config.limits.max_statements}")
            stmts = stmts[: self.config.limits.max_statements]
        drafts = [dr for i, st in enumerate(stmts, 1) if (dr := self.statement(st, i))]
        if not stmts:
            self.diags.append(Diagnostic("error", "the story has no action statements",
                                         None, "a statement looks like: walk, alice, 0-120, "
                                         "(0, 0, 0), target: (10, 0, 0).",
                                         self.tree.source.name, None))
        for name, ch in self.characters.items():
            if ch.declared and name not in self.used:
                self.warn(ch.span, f"character '{name}' is declared but never used")
        actions = self.timelines(drafts)
        if len(self.characters) > self.config.limits.max_subjects:
            self.err(None, f"the story has {len(self.characters)} characters, more than "
                     f"the limit of {self.config.limits.max_subjects}")
        self.diags.sort(key=_order)
        errors = [d for d in self.diags if d.severity == "error"]
        if errors:
            raise PadlCheckError(self.diags)
        return Story(self.tree.source, self.scene, self.scene_span, self.scene_objects,
                     self.fps if self.fps is not None else self.config.fps,
                     tuple(self.characters.values()), actions,
                     tuple(self.diags))

    def timelines(self, drafts: list[_Draft]) -> tuple[Action, ...]:
        """Per-subject time order: overlaps, open ends, 'here', continuity."""
        by_subject: dict[str, list[_Draft]] = {}
        for d in drafts:
            for n in d.subjects:
                by_subject.setdefault(n, []).append(d)
        for name, ds in by_subject.items():
            ds.sort(key=lambda d: (d.start, d.index))
            prev: _Draft | None = None
            busy: _Draft | None = None      # the statement that ends latest so far
            place: Position | None = None   # where the subject is after `prev`
            for d in ds:
                if prev is None:
                    if isinstance(d.initial, Here):
                        self.err(d.initial.span, f"'here' refers to where '{name}' is, but "
                                 f"'{name}' has no position before frame {d.start}",
                                 "give the first statement a position: (x, y, z) or "
                                 "RELATION(object)")
                elif busy is not None and busy is not prev and busy.end is not None \
                        and busy.end >= d.start:
                    self.overlap(name, busy, busy.end, d)
                else:
                    self.follow(name, prev, d, place)
                prev = d
                place = d.end_place(place)
                if busy is None or (d.end is not None and (busy.end is None or d.end > busy.end)):
                    busy = d
        return tuple(d.finish() for d in drafts)

    def follow(self, name: str, prev: _Draft, d: _Draft, ended: Position | None) -> None:
        pend = prev.end if prev.end is not None else d.start - 1
        if pend >= d.start:
            self.overlap(name, prev, pend, d)
            return
        if prev.end is None:
            prev.open_end = min(prev.open_end if prev.open_end is not None else pend, pend)
        if isinstance(d.initial, Here):
            return
        if ended is not None and not d.initial.same_place(ended):
            d.cut = True
            self.warn(d.initial.span, f"'{name}' jumps: this statement starts at "
                      f"{d.initial.describe()}, but its statement on line "
                      f"{prev.st.span.line} ends at {ended.describe()}",
                      "write 'here' to start where the previous statement ended; "
                      "otherwise the character is cut to the new place")


    def overlap(self, name: str, prev: _Draft, pend: int, d: _Draft) -> None:
        self.err(d.st.time.span, f"'{name}' is busy: frames {d.start}-"
                 f"{d.end if d.end is not None else '?'} overlap its statement on line "
                 f"{prev.st.span.line} (frames {prev.start}-{pend})",
                 f"start this statement at frame {pend + 1} or later")


class _Draft:
    """A statement being checked, before its end frame is settled."""

    def __init__(self, st: s.Statement, index: int, subjects: tuple[str, ...], start: int,
                 end: int | None, initial: Position, params: dict[str, object]) -> None:
        self.st, self.index, self.subjects = st, index, subjects
        self.start, self.end, self.initial, self.params = start, end, initial, params
        self.open_end: int | None = None
        self.cut = False

    def end_place(self, before: Position | None) -> Position | None:
        """Where the subject is after this statement, given where it was before."""
        target = self.params.get("target")
        if isinstance(target, (Absolute, RelativeTo)):
            return target
        return before if isinstance(self.initial, Here) else self.initial

    def finish(self) -> Action:
        p = self.params
        return Action(
            index=self.index, action=self.st.action.text, subjects=self.subjects,
            start=self.start, end=self.end if self.end is not None else self.open_end,
            initial=self.initial, target=p.get("target"),  # type: ignore[arg-type]
            object=p.get("object"), repeat=p.get("repeat", 1),  # type: ignore[arg-type]
            transparency=p.get("transparency"), scale=p.get("scale"),  # type: ignore[arg-type]
            colour=p.get("colour"), extra=tuple(p["extra"]),  # type: ignore[arg-type]
            span=self.st.span, time_span=self.st.time.span, continues=not self.cut)


def _order(d: Diagnostic) -> tuple[int, int, int]:
    if d.span is None:
        return (1 << 30, 0, 0)
    return (d.span.line, d.span.col, 0 if d.severity == "error" else 1)


def check(tree: s.Story, config: Config = DEFAULT,
          objects: ObjectLoader | None = None) -> Story:
    """Check a parsed story.  ``objects`` lists a scene file's object names
    (default: :func:`padlc.scene.object_names`); pass a stub in tests."""
    if objects is None:
        from ..scene import object_names

        objects = object_names
    return _Checker(tree, config, objects).run()
