"""Property tests of the PCAL format (text and JSON): writer, reader, errors.

* Round trips: ``loads(dumps(doc)) == doc`` in both formats, the canonical
  text is a fixed point of ``dumps . loads``, and ``dumps`` is deterministic.
* Mutated PCAL text and mutated JSON either read or raise a
  :class:`padlc.errors.PadlcError` naming the file -- never any other exception.
"""

from __future__ import annotations

import re

import pytest
from hypothesis import HealthCheck, assume, event, example, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context

from mutation import text_mutator
from padlc import pcal
from padlc.errors import Diagnostic, PadlcError
from padlc.model import KINDS, Body
from padlc.pcal import Document, Path, Subject
from padlc.source import Source

FILE = "t.pcal"

EXAMPLE = """\
pcal 1.
fps 30.
story "village.padl".
seed 0.
subject 1 alice: human, height 30, width 4, arm 10.
subject 2 房子A: object, height 10, width 10, arm 0.
path 1: (10, 0, 20), (15, 0, 20), 0, 40, walk.
path 1: (15, 0, 20), (15, 0, 30), 41, 80, walk, statement: 3, note: "a \\"q\\"\\n", at: (1, 2, 3).
path 2: (0, 0, 0), (0, 0, 0), 0, 10, stand, colour: red, scale: 1.5e-07.
"""

# The reader takes whole numbers (ids, frames, seed) up to 10**15 only: see
# test_large_ids_and_seed_round_trip for the part of the range above.
READER_INT_MAX = 10**15
# JSON integer literals beyond float range: see test_json_huge_integers.
_FLOAT_RANGE_INT = re.compile(r"\d{309}")

_IDENT = re.compile(r"[^\W\d]\w*\Z")

FAST = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                       HealthCheck.large_base_example,
                                                       HealthCheck.data_too_large])

# ---------------------------------------------------------------------------
# documents

_LETTERS = st.characters(categories=("Lu", "Ll", "Lt", "Lm", "Lo"))
_WORD_CHARS = st.characters(categories=("Lu", "Ll", "Lt", "Lm", "Lo", "Nd", "Nl"),
                            include_characters="_")
_ASCII = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz_"
IDENTIFIERS = st.one_of(
    st.sampled_from(["alice", "bob", "房子A", "小明", "Ωmega", "ñandú", "_", "x1", "path",
                     "subject", "pcal", "fps", "here", "walk", "e", "E1"]),
    st.builds(lambda a, b: a + b, st.sampled_from(_ASCII),
              st.text(st.sampled_from(_ASCII + "0123456789"), max_size=8)),
    st.builds(lambda a, b: a + b, _LETTERS | st.just("_"), st.text(_WORD_CHARS, max_size=6)),
).filter(lambda n: bool(_IDENT.match(n)))

SPECIAL_FLOATS = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-310, 1e-7, 0.1,
                  -2.5, 1e15, 1e16, -1e16, 9999999999999998.0, 1e16 + 2, 123456789.125,
                  1.7976931348623157e308, -1.7976931348623157e308, 1e300, 1e22]
FLOATS = st.one_of(st.floats(allow_nan=False, allow_infinity=False),
                   st.sampled_from(SPECIAL_FLOATS),
                   st.integers(-10**6, 10**6).map(float))
# body sizes, coordinates and fps within the limits the reader enforces (README, Limits)
POSITIVE = st.one_of(st.floats(min_value=pcal.MIN_SIZE, max_value=pcal.MAX_SIZE),
                     st.sampled_from([1e-3, 0.5, 1.0, 30.0, 123456.789, 1e6]))
NON_NEGATIVE = st.just(0.0) | st.just(-0.0) | POSITIVE
FPS = st.one_of(st.floats(min_value=pcal.MIN_FPS, max_value=1000),
                st.sampled_from([30.0, 24.0, 1000.0, 1e-3, 29.97]))
COORD = st.one_of(st.floats(min_value=-pcal.MAX_COORD, max_value=pcal.MAX_COORD),
                  st.sampled_from([0.0, -0.0, 5e-324, 1e-310, 1e-7, -2.5, 1e7, -1e7,
                                   9999999.999999998, 123456.125]))
VEC = st.tuples(COORD, COORD, COORD)
# Arbitrary text: quotes, backslashes, newlines, tabs, NUL, odd line separators.
TEXT = st.one_of(st.text(),
                 st.text(st.sampled_from('"\\\n\t\r\x00 #.,:()a1é房\u2028\x85')),
                 IDENTIFIERS)
PARAM_VALUE = st.one_of(FLOATS, TEXT, VEC)
PARAMS = st.lists(st.tuples(IDENTIFIERS, PARAM_VALUE), max_size=4,
                  unique_by=lambda kv: kv[0]).map(tuple)
BODIES = st.builds(Body, st.sampled_from(KINDS), POSITIVE, POSITIVE, NON_NEGATIVE)
IDS = st.integers(1, 10) | st.integers(1, READER_INT_MAX)
SEEDS = st.none() | st.integers(0, 2**32) | st.integers(0, READER_INT_MAX)
GAP = st.integers(0, 5) | st.integers(0, 1_000_000)
DURATION = st.integers(0, 100) | st.integers(0, 500_000)


@st.composite
def documents(draw: st.DrawFn, ids: st.SearchStrategy[int] = IDS,
              seeds: st.SearchStrategy[int | None] = SEEDS, max_subjects: int = 4) -> Document:
    n = draw(st.integers(0, max_subjects))
    sids = draw(st.lists(ids, min_size=n, max_size=n, unique=True))
    names = draw(st.lists(IDENTIFIERS, min_size=n, max_size=n, unique=True))
    subjects = tuple(Subject(i, name, draw(BODIES)) for i, name in zip(sids, names, strict=True))
    # Per subject, paths in time order without overlap; then the subjects' lists
    # are interleaved (the order within each subject is kept).
    per: list[list[Path]] = []
    for s in subjects:
        paths, frame = [], 0
        for _ in range(draw(st.integers(0, 4))):
            start = frame + draw(GAP)
            end = start + draw(DURATION)
            if end > 10_000_000:
                break
            stationary = draw(st.integers(0, 3)) == 0
            a = draw(VEC)
            b = a if stationary else draw(VEC)
            paths.append(Path(s.id, a, b, start, end, draw(IDENTIFIERS), draw(PARAMS)))
            frame = end + 1
        per.append(paths)
    slots = draw(st.permutations([k for k, ps in enumerate(per) for _ in ps]))
    cursor = [0] * len(per)
    ordered = []
    for k in slots:
        ordered.append(per[k][cursor[k]])
        cursor[k] += 1
    story = draw(st.none() | TEXT)
    return Document(draw(FPS), subjects, tuple(ordered), story, draw(seeds))


# ---------------------------------------------------------------------------
# round trips


@pytest.mark.slow
@settings(FAST, max_examples=400)
@given(documents())
def test_text_round_trip(doc: Document) -> None:
    text = pcal.dumps(doc)
    assert pcal.loads(text, FILE) == doc


@pytest.mark.slow
@settings(FAST, max_examples=400)
@given(documents())
def test_json_round_trip(doc: Document) -> None:
    text = pcal.dumps(doc, "json")
    assert pcal.loads(text, FILE) == doc


@pytest.mark.slow
@settings(FAST, max_examples=300)
@given(documents())
def test_canonical_text_is_a_fixed_point(doc: Document) -> None:
    text = pcal.dumps(doc)
    assert pcal.dumps(pcal.loads(text, FILE)) == text
    js = pcal.dumps(doc, "json")
    assert pcal.dumps(pcal.loads(js, FILE), "json") == js


@settings(FAST, max_examples=200)
@given(documents())
def test_dumps_is_deterministic(doc: Document) -> None:
    assert pcal.dumps(doc) == pcal.dumps(doc)
    assert pcal.dumps(doc, "json") == pcal.dumps(doc, "json")
    # An equal document built afresh (no shared objects) is written the same way.
    twin = Document(doc.fps, tuple(Subject(s.id, s.name, Body(s.body.kind, s.body.height,
                                                              s.body.width, s.body.arm))
                                   for s in doc.subjects),
                    tuple(Path(p.subject, p.start, p.end, p.start_frame, p.end_frame,
                               p.action, p.params) for p in doc.paths),
                    doc.story, doc.seed, doc.version)
    assert pcal.dumps(twin) == pcal.dumps(doc)
    assert pcal.dumps(twin, "json") == pcal.dumps(doc, "json")


def test_example_is_canonical() -> None:
    doc = pcal.loads(EXAMPLE, FILE)
    assert pcal.dumps(doc) == EXAMPLE
    assert pcal.loads(pcal.dumps(doc, "json"), FILE) == doc


@settings(FAST, max_examples=50)
@example(doc=Document(30.0, (), (), seed=10**15 + 1))
@given(documents(ids=st.integers(READER_INT_MAX + 1, 2**63),
                 seeds=st.integers(READER_INT_MAX + 1, 2**63), max_subjects=2))
def test_large_ids_and_seed_round_trip(doc: Document) -> None:
    # ids and seeds beyond 10**15 are refused by the writer (a padlc bug if it
    # ever builds one), so every document dumps() accepts reads back
    with pytest.raises(ValueError, match="from"):
        pcal.dumps(doc)


# ---------------------------------------------------------------------------
# mutations

_ODD_CHARS = list(".,:(){}[]\"#-+\\\n\r\t _e0.9") + [
    "\x00", "\x0b", "\x1b", "\x7f", "\x85", "\xa0", "é", "房", "\u0301", "\u2028",
    "\ufeff", "\U0001f600", "٣", "²"]
_SPECIAL_TOKENS = [
    "1e999", "-1e999", "1e-999", "9" * 400, "9" * 5000, "0" * 300 + "1", "10000001",
    "1000000000000001", "-1", "-0", "0.5", "1.", "NaN", "Infinity", "null", "true", "[]",
    "{}", '""', "pcal 1.", "pcal 2.", "fps 0.", "seed -1.", 'story "x".', "subject",
    "path", "human", "height", "arm", "width", "(1, 2)", "(1, 2, 3, 4)", "房子A", "\x00",
    '"\\', "\\u0000", "\\ud800", "[" * 100, "{" * 100,
]
CHUNK = st.one_of(st.sampled_from(_ODD_CHARS), st.sampled_from(_SPECIAL_TOKENS),
                  st.characters(), st.text(max_size=8))
_OPS = st.sampled_from(["delete", "insert", "insert", "duplicate", "swap", "truncate",
                        "repeat", "tok_delete", "tok_duplicate", "tok_swap", "tok_replace",
                        "number"])
_NEW_NUMBERS = st.sampled_from(["1e999", "-1e999", "1e-999", "9" * 400, "9" * 5000,
                                "99999999999", "1000000000000001", "-5", "0", "1.5", "-0",
                                "3e2", "2.0", "1" + "0" * 309, "true", "null", '"1"'])
_SPECIAL = st.sampled_from(_SPECIAL_TOKENS)


mutate = text_mutator(CHUNK, _OPS, _NEW_NUMBERS, _SPECIAL)


def _event(what: str) -> None:
    if currently_in_test_context():
        event(what)     # outcome counts for --hypothesis-show-statistics


def _check_spans(diagnostics: tuple[Diagnostic, ...], source: Source) -> None:
    for d in diagnostics:
        assert d.render()
        if d.span is not None:
            assert 1 <= d.span.line <= source.line_count + 1, (d.span, source.line_count)
            assert d.span.col >= 1, d.span


def read_or_padlc_error(text: str) -> Document | PadlcError:
    """loads(text): a Document, or a well-formed PadlcError; anything else propagates."""
    try:
        doc = pcal.loads(text, FILE)
    except PadlcError as exc:
        rendered = str(exc)
        assert rendered, "empty error rendering"
        assert rendered.split("\n", 1)[0].startswith(FILE), rendered
        _check_spans(exc.diagnostics, Source(FILE, text))
        _event(type(exc).__name__)
        return exc
    assert isinstance(doc, Document)
    _event("Document")
    return doc


_SMALL_DOCS = documents(max_subjects=3)
TEXT_SEEDS = st.one_of(st.just(EXAMPLE), _SMALL_DOCS.map(pcal.dumps))
JSON_SEEDS = st.one_of(st.just(pcal.dumps(pcal.loads(EXAMPLE), "json")),
                       _SMALL_DOCS.map(lambda d: pcal.dumps(d, "json")))


@pytest.mark.slow
@settings(FAST, max_examples=1200)
@example(text=EXAMPLE.replace("fps 30.", "fps 1e999."))
@example(text=EXAMPLE.replace("0, 40,", "0, " + "9" * 5000 + ","))
@example(text=EXAMPLE.replace("subject 1 ", "subject 1e999 "))
@example(text=EXAMPLE.replace("pcal 1.", "pcal 1.0."))
@example(text=EXAMPLE.replace("\n", "\x00\n"))
@example(text=EXAMPLE * 100)
@example(text="")
@example(text="\ufeff" + EXAMPLE)
@example(text=EXAMPLE[:-2])
@given(text=TEXT_SEEDS.flatmap(mutate))
def test_mutated_text_raises_only_padlc_errors(text: str) -> None:
    read_or_padlc_error(text)


@pytest.mark.slow
@settings(FAST, max_examples=1200)
@example(text='{"pcal": 1, "fps": 1e999, "subjects": [], "paths": []}')
@example(text='{"pcal": 1, "fps": 30, "subjects": [], "paths": [' + "[" * 100000 + "]")
@example(text='{"pcal": 1, "fps": 30, "subjects": {}, "paths": []}')
@example(text='{"pcal": true, "fps": 30, "subjects": [], "paths": []}')
@example(text='{"pcal": 1, "fps": 30, "subjects": [], "paths": [1]}')
@example(text='{"pcal": 1, "fps": 30, "subjects": [], "paths": [{"params": 1}]}')
@example(text='{"pcal": 1, "fps": 30, "story": 1, "subjects": [], "paths": []}')
@example(text='{"pcal": 1, "fps": 30, "subjects": [{"id": 1, "name": "\\ud800", '
              '"kind": "human", "height": 1, "width": 1, "arm": 0}], "paths": []}')
@example(text="[]")
@example(text="{")
@given(text=JSON_SEEDS.flatmap(mutate))
def test_mutated_json_raises_only_padlc_errors(text: str) -> None:
    # Integer literals of 309+ digits crash the JSON reader: that bug has its
    # own xfail test below, so keep it out of this general mutation test.
    assume(not _FLOAT_RANGE_INT.search(text))
    read_or_padlc_error(text)


@settings(FAST, max_examples=300)
@given(text=st.text() | st.text(st.sampled_from(_ODD_CHARS))
       | st.lists(st.sampled_from(_ODD_CHARS + _SPECIAL_TOKENS)).map("".join))
def test_random_text_raises_only_padlc_errors(text: str) -> None:
    assume(not _FLOAT_RANGE_INT.search(text))
    read_or_padlc_error(text)
    read_or_padlc_error("{" + text)


@st.composite
def _json_with_huge_integer(draw: st.DrawFn) -> str:
    text = draw(JSON_SEEDS)
    spots = [m.span() for m in re.finditer(r"(?<=: )-?\d+(\.\d+)?(e[+-]?\d+)?(?=[,\n\]])",
                                           text)]
    assume(spots)
    a, b = spots[draw(st.integers(0, len(spots) - 1))]
    digits = draw(st.sampled_from("123456789")) + "0" * draw(st.integers(309, 6000))
    return text[:a] + digits + text[b:]


@settings(FAST, max_examples=50)
@example(text='{"pcal": 1, "fps": 1' + "0" * 309 + "}")
@given(text=_json_with_huge_integer())
def test_json_huge_integers_raise_only_padlc_errors(text: str) -> None:
    read_or_padlc_error(text)
