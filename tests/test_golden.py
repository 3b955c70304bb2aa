"""Golden tests: stories -> exact `padlc check` output, bad inputs -> exact errors.

tests/golden/<case>.padl            -> <case>.out  (exit 0; warnings then summary)
tests/golden/invalid/<case>.padl    -> <case>.err  (exit 1; the rendered errors)
tests/golden/pcal/<case>.pcal       -> itself      (canonical PCAL is a fixed point)
tests/golden/pcal/invalid/<case>.pcal -> <case>.err

Regenerate with `pytest tests/test_golden.py --update-golden` and review the diff.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from padlc.cli import cli

GOLDEN = Path(__file__).resolve().parent / "golden"

VALID = sorted(GOLDEN.glob("*.padl"))
INVALID = sorted((GOLDEN / "invalid").glob("*.padl"))
PCAL_VALID = sorted((GOLDEN / "pcal").glob("*.pcal"))
PCAL_INVALID = sorted((GOLDEN / "pcal" / "invalid").glob("*.pcal"))


def _run(folder: Path, args: list[str], monkeypatch: pytest.MonkeyPatch) -> tuple[int, str]:
    monkeypatch.chdir(folder)
    result = CliRunner().invoke(cli, args, catch_exceptions=False)
    return result.exit_code, result.output


def _compare(expected_file: Path, actual: str, update: bool) -> None:
    if update:
        expected_file.write_text(actual, encoding="utf-8")
        return
    assert expected_file.exists(), f"missing {expected_file.name}; run with --update-golden"
    assert actual == expected_file.read_text(encoding="utf-8")


@pytest.mark.parametrize("story", VALID, ids=lambda p: p.stem)
def test_check_output(story: Path, monkeypatch: pytest.MonkeyPatch, update_golden: bool) -> None:
    code, out = _run(story.parent, ["check", story.name], monkeypatch)
    assert code == 0, out
    _compare(story.with_suffix(".out"), out, update_golden)


@pytest.mark.parametrize("story", INVALID, ids=lambda p: p.stem)
def test_check_errors(story: Path, monkeypatch: pytest.MonkeyPatch, update_golden: bool) -> None:
    code, out = _run(story.parent, ["check", story.name], monkeypatch)
    assert code == 1, out
    assert "Traceback" not in out
    _compare(story.with_suffix(".err"), out, update_golden)


def test_enough_kinds_of_error() -> None:
    assert len(INVALID) >= 20
    kinds = set()
    for err in (GOLDEN / "invalid").glob("*.err"):
        for line in err.read_text(encoding="utf-8").splitlines():
            if ": error: " in line:
                kinds.add(line.split(": error: ", 1)[1].split("'")[0].split(" ")[0:3].__str__())
    assert len(kinds) >= 20, kinds


@pytest.mark.parametrize("doc", PCAL_VALID, ids=lambda p: p.stem)
def test_pcal_canonical(doc: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    code, out = _run(doc.parent, ["pcal", doc.name, "-o", "-"], monkeypatch)
    assert code == 0, out
    assert out == doc.read_text(encoding="utf-8")


@pytest.mark.parametrize("doc", PCAL_INVALID, ids=lambda p: p.stem)
def test_pcal_errors(doc: Path, monkeypatch: pytest.MonkeyPatch, update_golden: bool) -> None:
    code, out = _run(doc.parent, ["pcal", doc.name], monkeypatch)
    assert code == 1, out
    assert "Traceback" not in out
    _compare(doc.with_suffix(".err"), out, update_golden)


PLAN = sorted((GOLDEN / "plan").glob("*.padl"))


@pytest.mark.parametrize("story", PLAN, ids=lambda p: p.stem)
def test_compile_output(story: Path, monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                        update_golden: bool) -> None:
    """PADL -> PCAL on the golden scenes, with the terminal output of --explain.  The
    PCAL file names its story relative to itself: it is written in a copy of the
    folder, beside its story, as a user would (``story "paper.padl"``)."""
    work = tmp_path / "plan"
    shutil.copytree(story.parent, work, ignore=shutil.ignore_patterns("*.pcal", "*.out",
                                                                     "*.args"))
    out_file = work / "out.pcal"
    args = story.with_suffix(".args")       # extra options of a case, one line
    extra = args.read_text(encoding="utf-8").split() if args.exists() else []
    code, out = _run(work, [story.name, "-o", str(out_file), "--explain", *extra], monkeypatch)
    assert code == 0, out
    _compare(story.with_suffix(".out"), out, update_golden)
    _compare(story.with_suffix(".pcal"), out_file.read_text(encoding="utf-8"), update_golden)
