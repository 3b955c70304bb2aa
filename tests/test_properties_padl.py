"""Property tests of the PADL front end (parser + checker).

* Generated *valid* stories check without errors, and the checked story holds
  the statements, subjects, frames, positions and parameters that were written.
* Mutated stories (characters and tokens deleted, inserted, duplicated,
  swapped; truncation; odd Unicode; NUL bytes; huge numbers; repetition) and
  arbitrary text either check or raise a :class:`padlc.errors.PadlcError`
  whose rendering names the file -- never any other exception.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import pytest
from hypothesis import HealthCheck, assume, event, example, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context

from mutation import text_mutator
from padlc.errors import Diagnostic, PadlcError
from padlc.model import DISTANCE_WORDS, KINDS, RELATION_WORDS, Relation
from padlc.numbers import fmt_number
from padlc.padl import check_source
from padlc.padl.check import BODY_ATTRS, KNOWN_KEYS, NAMED_COLOURS
from padlc.padl.story import Absolute, Here, RelativeTo, Story
from padlc.source import Source, quote

FILE = "t.padl"

EXAMPLE = """\
# comments run to the end of the line
fps 30.
character alice: human, height 30, width 4, arm 10.
character rex: animal, height 8, width 3.
walk, alice, 0-120, behind_of(houseA) close, target: in_front_of(tower) far.
run, alice, 121-200, (40.0, 0, 12.5), target: on_left_of(tree1) very close.
wave, bob, 30-60, on_right_of(well), object: well, repeat: 2.
walk, {alice, bob}, 210-300, here, target: (5, 0, 5), scale: 1.2, colour: "#ff8800", transparency: 0.3.
jump, rex, 0, (1, 0, 1).
"""

UNICODE_STORY = """\
fps 24.   # 每秒帧数
character 小明: human, height 1.7e1, arm 0.
character ñandú: animal.
散步, 小明, 0-10, behind_of(房子A) very close, target: (1e3, -0.0, +2.5).
散步, 小明, 11, here, target: on_top_of(房子A), note: "say \\"hi\\"\\n\\tand go", tags: (1, 2).
run, {ñandú, 小明}, 20-30, in_front(Ωmega) far, color: Red, speed: -3E-2.
"""

MINIMAL_STORY = "a, b, 0, (0, 0, 0)."

SEEDS = (EXAMPLE, UNICODE_STORY, MINIMAL_STORY)

_NAME = re.compile(r"[^\W\d]\w*\Z")
_NUMBER = re.compile(r"[+-]?\d+(\.\d+)?([eE][+-]?\d+)?\Z")
# A digit run longer than Python's int-from-string limit (see test_huge_frame_numbers...).
_INT_LIMIT_RUN = re.compile(r"\d{4301}")

FAST = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                       HealthCheck.large_base_example,
                                                       HealthCheck.data_too_large])


# ---------------------------------------------------------------------------
# the shared oracle


def _check_spans(diagnostics: tuple[Diagnostic, ...], source: Source) -> None:
    for d in diagnostics:
        assert d.render()
        if d.span is not None:
            assert 1 <= d.span.line <= source.line_count + 1, (d.span, source.line_count)
            assert d.span.col >= 1, d.span


def _event(what: str) -> None:
    if currently_in_test_context():
        event(what)     # outcome counts for --hypothesis-show-statistics


def check_or_padlc_error(text: str) -> Story | PadlcError:
    """check_source(text): a Story, or a well-formed PadlcError; anything else propagates."""
    source = Source(FILE, text)
    try:
        story = check_source(source)
    except PadlcError as exc:
        rendered = str(exc)
        assert rendered, "empty error rendering"
        first = rendered.split("\n", 1)[0]
        assert first.startswith(FILE), rendered
        assert exc.diagnostics
        assert any(d.severity == "error" for d in exc.diagnostics)
        _check_spans(exc.diagnostics, source)
        _event(type(exc).__name__)
        return exc
    assert isinstance(story, Story)
    _check_spans(story.warnings, source)
    _event("Story")
    return story


# ---------------------------------------------------------------------------
# valid stories

# Strategies are built once, at module level: hypothesis validates each new
# strategy object, and that (not padlc) would dominate the run time otherwise.
_LETTERS = st.characters(categories=("Lu", "Ll", "Lt", "Lm", "Lo"))
_WORD_CHARS = st.characters(categories=("Lu", "Ll", "Lt", "Lm", "Lo", "Nd", "Nl"),
                            include_characters="_")
_ASCII_FIRST = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz_"
_FIXED_NAMES = ["alice", "bob", "rex", "房子A", "小明", "Ωmega", "здание", "ñandú", "_x1",
                "x", "here", "fps", "character", "walk", "close", "scene"]

IDENTIFIERS = st.one_of(
    st.sampled_from(_FIXED_NAMES),
    st.builds(lambda a, b: a + b, st.sampled_from(_ASCII_FIRST),
              st.text(st.sampled_from(_ASCII_FIRST + "0123456789"), max_size=8)),
    st.builds(lambda a, b: a + b, _LETTERS | st.just("_"), st.text(_WORD_CHARS, max_size=6)),
).filter(lambda n: bool(_NAME.match(n)))
UNKNOWN_KEYS = IDENTIFIERS.filter(lambda k: k not in KNOWN_KEYS)

_STYLES = st.sampled_from(["repr", "fmt", "exp", "EXP", "fixed", "plus", "zeros"])

FINITE = st.floats(allow_nan=False, allow_infinity=False)
COORDS = st.one_of(FINITE, st.sampled_from([0.0, -0.0, 5e-324, -1e-310, 1e308, -1e16, 0.1]),
                   st.integers(-1000, 1000).map(float))
# positions: coordinates of magnitude up to 1e7, the scenes' range (README, Limits)
PLACE_COORDS = st.one_of(st.floats(min_value=-1e7, max_value=1e7),
                         st.sampled_from([0.0, -0.0, 5e-324, -1e-310, 1e7, -1e7, 0.1]),
                         st.integers(-1000, 1000).map(float))
POSITIVE = st.one_of(st.floats(min_value=0, max_value=1e300, exclude_min=True),
                     st.integers(1, 100).map(float))
# body sizes: padlc accepts heights and widths from 1e-3 to 1e6, arms from 0
SIZE = st.one_of(st.floats(min_value=1e-3, max_value=1e6), st.integers(1, 100).map(float))
ARM = st.just(0.0) | SIZE
FPS = st.one_of(st.integers(1, 1000).map(float), st.floats(0.001, 1000))
REPEAT = st.integers(1, 1000).map(float)
UNIT = st.floats(0, 1)
KIND = st.sampled_from(KINDS)
ATTRS = st.lists(st.sampled_from(BODY_ATTRS), unique=True)
RELATIONS = st.sampled_from(sorted(RELATION_WORDS))
DISTANCES = st.none() | st.sampled_from(sorted(DISTANCE_WORDS))
KNOWN = st.lists(st.sampled_from(["target", "object", "repeat", "transparency", "scale",
                                  "colour"]), unique=True, max_size=6)
UNKNOWN = st.lists(UNKNOWN_KEYS, unique=True, max_size=2)
HEX = st.sampled_from("0123456789abcdefABCDEF")
HEX3 = st.text(HEX, min_size=3, max_size=3)
HEX6 = st.text(HEX, min_size=6, max_size=6)
PAD = st.sampled_from(["", " ", "  "])
COLOUR_NAMES = st.sampled_from(sorted(NAMED_COLOURS))
COLOUR_STYLE = st.sampled_from(["hex6", "hex3", "word", "string"])
COLOUR_KEY = st.sampled_from(["colour", "color"])
EXTRA_KIND = st.sampled_from(["number", "string", "word", "vector", "rel"])
SHORT_TEXT = st.text(max_size=10)
COMMENT = st.text(st.characters(exclude_characters="\n"), max_size=20)
VEC_LEN = st.integers(1, 5)
GAP = st.integers(0, 30) | st.integers(0, 1_000_000)
DURATION = st.integers(0, 300) | st.integers(0, 100_000)
BOOL = st.booleans()
_SEPS = [" ", "  ", "\t", "\n", "\r\n", "\f", " \n\n ", " ", " ", "\n"]
SEP_ANY = st.integers(0, len(_SEPS) + 5)          # indexes past the end: no blank at all
SEP_REQUIRED = st.integers(0, len(_SEPS) - 1)
COMMENT_ODDS = st.integers(0, 11)
PLACE3 = st.sampled_from(["vec", "rel", "here"])
PLACE2 = st.sampled_from(["vec", "rel"])


def number_text(draw: st.DrawFn, values: st.SearchStrategy[float],
                ok=lambda v: True) -> tuple[str, float]:
    """A NUMBER token for a value drawn from ``values``, in one of several spellings."""
    f = float(draw(values))
    style = draw(_STYLES)
    if style == "repr":
        text = repr(f)
    elif style == "fmt":
        text = fmt_number(f)
    elif style == "exp":
        text = f"{f:.3e}"
    elif style == "EXP":
        text = f"{f:.5E}"
    elif style == "fixed":
        text = f"{f:.4f}"
    elif style == "plus":
        text = fmt_number(f) if fmt_number(f).startswith("-") else "+" + fmt_number(f)
    else:
        t = fmt_number(f)
        text = ("-00" + t[1:]) if t.startswith("-") else "00" + t
    if not _NUMBER.match(text) or not math.isfinite(float(text)) or not ok(float(text)):
        text = repr(f)
    assert _NUMBER.match(text), text
    return text, float(text)


@dataclass
class Gen:
    """A generated story and what the checker must make of it."""

    text: str = ""
    fps: float | None = None
    declared: list[str] = field(default_factory=list)
    statements: list[dict] = field(default_factory=list)   # in text order


def separator(draw: st.DrawFn, required: bool) -> str:
    k = draw(SEP_REQUIRED if required else SEP_ANY)
    sep = _SEPS[k] if k < len(_SEPS) else ""
    if draw(COMMENT_ODDS) == 0:
        sep = f"{sep}#{draw(COMMENT)}\n"
    return sep


_WORDY = re.compile(r"\w")


def join_tokens(draw: st.DrawFn, tokens: list[str]) -> str:
    out = [tokens[0]]
    for prev, tok in zip(tokens, tokens[1:], strict=False):
        out.append(separator(draw, bool(_WORDY.match(prev[-1]) and _WORDY.match(tok[0]))))
        out.append(tok)
    return "".join(out)


def _vector(draw: st.DrawFn, n: int = 3, coords: st.SearchStrategy[float] = PLACE_COORDS
            ) -> tuple[list[str], tuple[float, ...]]:
    parts = [number_text(draw, coords) for _ in range(n)]
    toks = ["("]
    for i, (t, _) in enumerate(parts):
        toks += ([","] if i else []) + [t]
    return toks + [")"], tuple(v for _, v in parts)


def _relative(draw: st.DrawFn) -> tuple[list[str], tuple]:
    rel = draw(RELATIONS)
    obj = draw(IDENTIFIERS)
    dist = draw(DISTANCES)
    toks = [rel, "(", obj, ")"] + (dist.split() if dist else [])
    relation = RELATION_WORDS[rel]
    distance = None if dist is None or relation is Relation.ON_TOP_OF else DISTANCE_WORDS[dist]
    return toks, ("rel", relation, obj, distance)


def _place(draw: st.DrawFn, here_ok: bool) -> tuple[list[str], tuple]:
    kind = draw(PLACE3 if here_ok else PLACE2)
    if kind == "vec":
        toks, vals = _vector(draw)
        return toks, ("abs", vals)
    if kind == "rel":
        return _relative(draw)
    return ["here"], ("here",)


def _colour(draw: st.DrawFn) -> tuple[str, str]:
    style = draw(COLOUR_STYLE)
    if style in ("hex6", "hex3"):
        digits = draw(HEX6 if style == "hex6" else HEX3)
        pad = draw(PAD)
        low = digits.lower()
        return (quote(f"{pad}#{digits}{pad}"),
                "#" + (low if len(low) == 6 else "".join(c * 2 for c in low)))
    name = draw(COLOUR_NAMES)
    spelled = [name, name.upper(), name.capitalize()][draw(st.integers(0, 2))]
    return (spelled if style == "word" else quote(spelled)), NAMED_COLOURS[name]


def _extra_value(draw: st.DrawFn) -> tuple[list[str], object]:
    kind = draw(EXTRA_KIND)
    if kind == "number":
        t, v = number_text(draw, COORDS)
        return [t], v
    if kind == "string":
        s = draw(SHORT_TEXT)
        return [quote(s)], s
    if kind == "word":
        w = draw(IDENTIFIERS)
        return [w], w
    if kind == "vector":
        return _vector(draw, draw(VEC_LEN), COORDS)
    return _relative(draw)


def _params(draw: st.DrawFn) -> tuple[list[list[str]], dict]:
    keys = draw(st.permutations(draw(KNOWN) + draw(UNKNOWN)))
    params: list[list[str]] = []
    exp: dict = {"extra": []}
    for key in keys:
        if key == "target":
            toks, e = _place(draw, here_ok=False)
        elif key == "object":
            w = draw(IDENTIFIERS)
            toks, e = [w], w
        elif key == "repeat":
            t, v = number_text(draw, REPEAT, ok=lambda v: v >= 1 and v.is_integer())
            toks, e = [t], int(v)
        elif key == "transparency":
            t, v = number_text(draw, UNIT, ok=lambda v: 0 <= v <= 1)
            toks, e = [t], v
        elif key == "scale":
            t, v = number_text(draw, POSITIVE, ok=lambda v: v > 0)
            toks, e = [t], v
        elif key == "colour":
            t, e = _colour(draw)
            toks = [t]
            key = draw(COLOUR_KEY)
        else:
            toks, e = _extra_value(draw)
            exp["extra"].append((key, e))
            params.append([key, ":"] + toks)
            continue
        exp["colour" if key == "color" else key] = e
        params.append([key, ":"] + toks)
    return params, exp


NAMES = st.lists(IDENTIFIERS, min_size=1, max_size=4, unique=True)


@st.composite
def valid_stories(draw: st.DrawFn, max_statements: int = 8) -> Gen:
    gen = Gen()
    names = draw(NAMES)
    pick_name = st.sampled_from(names)
    items: list[list[str]] = []
    if draw(BOOL):
        t, v = number_text(draw, FPS, ok=lambda v: 0 < v <= 1000)
        gen.fps = v
        items.append(["fps", t, "."])
    for n in names:
        if not draw(BOOL):
            continue
        gen.declared.append(n)
        toks = ["character", n, ":", draw(KIND)]
        for a in draw(ATTRS):
            if a == "arm":
                t, _ = number_text(draw, ARM, ok=lambda v: 0 <= v <= 1e6)
            else:
                t, _ = number_text(draw, SIZE, ok=lambda v: 1e-3 <= v <= 1e6)
            toks += [",", a, t]
        items.append(toks + ["."])

    next_free: dict[str, int] = {}
    starts: dict[str, list[int]] = {}
    stmts: list[tuple[list[str], dict]] = []
    for _ in range(draw(st.integers(1, max_statements))):
        if draw(BOOL):
            subjects = draw(st.lists(pick_name, min_size=1, max_size=len(names), unique=True))
            subj_toks = ["{"] + [t for i, n in enumerate(subjects)
                                 for t in ([","] if i else []) + [n]] + ["}"]
        else:
            subjects = [draw(pick_name)]
            subj_toks = subjects[:]
        start = max(next_free.get(n, 0) for n in subjects) + draw(GAP)
        end = start + draw(DURATION) if draw(BOOL) else None
        here_ok = all(n in starts for n in subjects)
        for n in subjects:
            next_free[n] = (end if end is not None else start) + 1
            starts.setdefault(n, []).append(start)
        zero = "0" if draw(COMMENT_ODDS) == 0 else ""   # leading zeros are allowed
        time_toks = [zero + str(start)] + (["-", str(end)] if end is not None else [])
        place_toks, initial = _place(draw, here_ok)
        params, exp = _params(draw)
        action = draw(IDENTIFIERS)
        toks = [action, ","] + subj_toks + [","] + time_toks + [","] + place_toks
        for p in params:
            toks += [","] + p
        exp.update(action=action, subjects=tuple(subjects), start=start, end=end,
                   initial=initial)
        stmts.append((toks + ["."], exp))

    # A statement with only a start frame ends where the subjects' next one begins.
    for _, exp in stmts:
        if exp["end"] is None:
            later = [s - 1 for n in exp["subjects"] for s in starts[n] if s > exp["start"]]
            exp["open_end"] = min(later) if later else None

    # Text order is free: the checker orders each subject's statements by time;
    # declarations may stand anywhere, first or mixed in with the statements.
    entries: list[tuple[list[str], dict | None]] = [(t, None) for t in items] + stmts
    if draw(BOOL):
        entries = draw(st.permutations(entries))
    else:
        entries = draw(st.permutations(entries[:len(items)])) + \
            draw(st.permutations(entries[len(items):]))
    gen.statements = [exp for _, exp in entries if exp is not None]
    pieces = [separator(draw, False)]
    for toks, _ in entries:
        pieces.append(join_tokens(draw, toks))
        pieces.append(separator(draw, False))
    if draw(COMMENT_ODDS) < 3:
        pieces.insert(0, f"# {draw(COMMENT)}\n")
    if draw(COMMENT_ODDS) < 3:
        pieces.append("# trailing comment, no newline")
    gen.text = "".join(pieces)
    return gen


def _same_position(got, exp) -> bool:
    if exp[0] == "abs":
        return isinstance(got, Absolute) and got.point == exp[1]
    if exp[0] == "rel":
        return (isinstance(got, RelativeTo) and got.relation is exp[1]
                and got.object == exp[2] and got.distance is exp[3])
    return isinstance(got, Here)


def _same_extra(got, exp) -> bool:
    if isinstance(exp, tuple) and exp and exp[0] == "rel":
        return _same_position(got, exp)
    return got == exp and type(got) is type(exp)


@pytest.mark.slow
@settings(FAST, max_examples=300)
@given(valid_stories())
def test_valid_stories_check(gen: Gen) -> None:
    result = check_or_padlc_error(gen.text)
    assert isinstance(result, Story), f"{gen.text!r}\n{result}"
    story = result
    assert story.fps == (gen.fps if gen.fps is not None else 30.0)
    assert len(story.actions) == len(gen.statements)
    used = {n for exp in gen.statements for n in exp["subjects"]}
    assert {c.name for c in story.characters} == used | set(gen.declared)
    for c in story.characters:
        assert c.declared == (c.name in gen.declared)
    for i, (a, exp) in enumerate(zip(story.actions, gen.statements, strict=True), 1):
        assert a.index == i
        assert a.action == exp["action"]
        assert a.subjects == exp["subjects"]
        assert a.start == exp["start"]
        assert a.end == (exp["end"] if exp["end"] is not None else exp["open_end"])
        assert _same_position(a.initial, exp["initial"]), (a.initial, exp["initial"])
        if "target" in exp:
            assert _same_position(a.target, exp["target"]), (a.target, exp["target"])
        else:
            assert a.target is None
        assert a.object == exp.get("object")
        assert a.repeat == exp.get("repeat", 1)
        assert a.transparency == exp.get("transparency")
        assert a.scale == exp.get("scale")
        assert a.colour == exp.get("colour")
        assert [e.key for e in a.extra] == [k for k, _ in exp["extra"]]
        for e, (_, v) in zip(a.extra, exp["extra"], strict=True):
            assert _same_extra(e.value, v), (e.value, v)


@pytest.mark.parametrize("text", SEEDS, ids=["example", "unicode", "minimal"])
def test_seed_stories_are_valid(text: str) -> None:
    assert isinstance(check_or_padlc_error(text), Story)


# ---------------------------------------------------------------------------
# mutations

_ODD_CHARS = list(".,:(){}\"#-+\\\n\r\t\f _e0.9") + [
    "\x00", "\x0b", "\x1b", "\x7f", "\x85", "\xa0", "\u00e9", "房", "\u0301", "\u200b",
    "\u2028", "\u2029", "\ufeff", "\uffff", "\U0001f600", "\U0010ffff", "٣", "²", "Ⅻ"]
_SPECIAL_TOKENS = [
    "1e999", "-1e999", "1e-999", "9" * 400, "0" * 300 + "1", "99999999999999999999",
    "10000001", "10000000", "-1", "-0", "+0", "0.0", "1.", ".5", "1e", "NaN", "inf",
    "here", "very", "close", "far", "on_top_of", "behind_of", "target", "repeat",
    "colour", "color", "object", "scale", "transparency", "fps", "character",
    "scene", 'scene "nowhere.toml".', 'scene "".', "fps 0.", "fps 30.", "human",
    "height", "arm", "(", ")", "{", "}", "{}", "()", '"', '"\\', "\\", "#", "..", ",,",
    "::", "\x00\x00\x00", "\r", "\n\n\n", "房子A", "(1, 2)", "(1, 2, 3, 4)",
]


CHUNK = st.one_of(
    st.sampled_from(_ODD_CHARS),
    st.sampled_from(_SPECIAL_TOKENS),
    st.characters(),
    st.text(max_size=8),
    st.text(st.sampled_from(_ODD_CHARS), min_size=1, max_size=8),
)
_OPS = st.sampled_from([
    "delete", "insert", "insert", "duplicate", "swap", "truncate", "repeat",
    "tok_delete", "tok_duplicate", "tok_swap", "tok_replace", "number", "nul",
])
_NEW_NUMBERS = st.sampled_from(["1e999", "-1e999", "1e-999", "9" * 400, "99999999999",
                                "10000001", "-5", "0", "1.5", "3e2", "+7", "0" * 50 + "1"])
_SPECIAL = st.sampled_from(_SPECIAL_TOKENS)


mutate = text_mutator(CHUNK, _OPS, _NEW_NUMBERS, _SPECIAL)


def _mutated_seed() -> st.SearchStrategy[str]:
    return st.sampled_from(SEEDS).flatmap(mutate)


def _avoid_int_limit(text: str) -> None:
    # Frames longer than 4300 digits crash the parser (ValueError); that bug has
    # its own xfail test below, so keep it out of the general mutation tests.
    assume(not _INT_LIMIT_RUN.search(text))


@pytest.mark.slow
@settings(FAST, max_examples=2000)
@example(text=EXAMPLE.replace("0-120", "0-99999999999"))
@example(text=EXAMPLE.replace("(40.0, 0, 12.5)", "(1e999, 0, 12.5)"))
@example(text=EXAMPLE.replace("fps 30.", "fps 1e999."))
@example(text=EXAMPLE.replace("height 30", "height " + "9" * 400))
@example(text=EXAMPLE.replace("repeat: 2", "repeat: 1e999"))
@example(text=EXAMPLE.replace("\n", "\x00\n"))
@example(text=EXAMPLE * 200)
@example(text="walk, a, 0, " + "(" * 2000)
@example(text="walk, {" + "a, " * 3000 + "a}, 0, (0, 0, 0).")
@example(text="")
@example(text="\ufeff" + EXAMPLE)
@example(text=EXAMPLE[:-2])
@given(text=_mutated_seed())
def test_mutated_seed_stories_raise_only_padlc_errors(text: str) -> None:
    _avoid_int_limit(text)
    check_or_padlc_error(text)


@pytest.mark.slow
@settings(FAST, max_examples=500)
@given(text=valid_stories(max_statements=5).flatmap(lambda g: mutate(g.text)))
def test_mutated_generated_stories_raise_only_padlc_errors(text: str) -> None:
    _avoid_int_limit(text)
    check_or_padlc_error(text)


@settings(FAST, max_examples=600)
@given(text=st.text() | st.text(st.sampled_from(_ODD_CHARS))
       | st.lists(st.sampled_from(_ODD_CHARS + _SPECIAL_TOKENS)).map("".join))
def test_random_text_raises_only_padlc_errors(text: str) -> None:
    check_or_padlc_error(text)


@st.composite
def _huge_frames(draw: st.DrawFn) -> str:
    text = draw(st.sampled_from(SEEDS))
    frames = [m.start() for m in re.finditer(r"(?<=, )\d", text)]
    at = draw(st.sampled_from(frames))
    digits = draw(st.sampled_from(["0", "9", "1"])) * draw(st.integers(4301, 6000))
    return text[:at] + digits + text[at:]


@settings(FAST, max_examples=30)
@example(text="a, b, " + "1" * 4301 + ", here.")
@given(text=_huge_frames())
def test_huge_frame_numbers_raise_only_padlc_errors(text: str) -> None:
    check_or_padlc_error(text)
